"""The firmware's shift-strategy file is validated on load: every error names file, section, key."""
from __future__ import annotations

import pytest

from brdct_common.paramfile import ParamError
from firmware_py.cli import DEFAULT_STRATEGY
from firmware_py.strategy import load_strategy


def test_shipped_strategy_loads_and_matches_the_bench_drivetrain():
    s = load_strategy(DEFAULT_STRATEGY)
    from plant_sim.params import load_variant
    d = load_variant("brdct").drivetrain
    assert s.i1 == pytest.approx(d.i1) and s.i2 == pytest.approx(d.i2)
    assert s.J_out == pytest.approx(d.J_out) and s.J_v == pytest.approx(d.J_v)
    assert s.plausibility.stuck_ticks == 40


@pytest.mark.parametrize("old, new, expected", [
    ("stuck_ticks = 40", "", "[plausibility].stuck_ticks: missing"),
    ("stuck_ticks = 40", "stuck_ticks = 0", "[plausibility].stuck_ticks: must be >= 1"),
    ("mu_deviation = 0.12", "mu_deviation = 0.12\nmu_devation = 0.1", "[plausibility].mu_devation: unknown parameter"),
    ("torque_phase_ramp_s = 0.30", "torque_phase_ramp_s = 2.0", "[shift].torque_phase_ramp_s: must be <= 0.9"),
    ("r1 = 3.786", "r1 = 1.0", "[drivetrain].r1: gear 1 must have the larger overall ratio"),
    ("lock_ticks = 10", "lock_ticks = 0", "[safe_state].lock_ticks: must be >= 1"),
    ("ramp_s = 0.5", "ramp_s = -0.5", "[safe_state].ramp_s: must be > 0.0"),
    ("sync_tau_s = 0.08", "", "[safe_state].sync_tau_s: missing"),
])
def test_bad_strategy_names_the_field(tmp_path, old, new, expected):
    text = DEFAULT_STRATEGY.read_text()
    assert old in text
    p = tmp_path / "strategy.toml"
    p.write_text(text.replace(old, new, 1))
    with pytest.raises(ParamError) as exc:
        load_strategy(p)
    assert expected in str(exc.value) and str(p) in str(exc.value)
