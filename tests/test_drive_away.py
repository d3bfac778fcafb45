"""Drive-away from rest on the bench (issue 11, section 3): the engine-like power source idles in
NEUTRAL on its governor, the driver's pedal step starts LAUNCH, and the firmware slips clutch 1
(launch torque, then a planned slip to zero) and locks up without a lock-up shock, stalling
neither the source nor the vehicle. Figures from the plant's truth (tools.analysis.drive_away)."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from brdct_common.paramfile import ParamError
from plant_sim.params import VARIANT_FILES, load_bench_params, load_variant
from plant_sim.power_source import EngineLikeSource
from tools.analysis.drive_away import LOCKUP_JERK_LIMIT_MPS3, RPM, analyse_drive_away
from tools.run.inprocess import InProcessBench


def _drive(scenario, variant):
    b = InProcessBench(scenario, variant=variant)
    p = b.plant.bench
    rows = []
    try:
        while b.step():
            rows.append((p.t, p.w_ps, p.w_c1, p.w_v, p.T_c1, float(p.stuck1)))
        summary = b.plant.finish(b.tick, None, 0.0)
    finally:
        b.close()
    a = np.array(rows)
    tr = dict(zip(("time_s", "w_ps", "w_c1", "w_v", "T_c1", "stuck1"), a.T))
    fig = analyse_drive_away(tr, p.params.drivetrain.wheel_radius, summary["shift_start_s"])
    return summary, fig, tr, p.params


@pytest.mark.parametrize("variant", ["brdct", "conventional"])
def test_launch_slips_then_locks_up_without_shock(variant):
    summary, fig, tr, params = _drive("launch", variant)
    assert summary["success"], summary["reason"]
    assert summary["phases"][-4:] == ["NEUTRAL", "LAUNCH", "LOCKUP", "ENGAGED"]
    # a real slip launch: the clutch slipped for a while and did friction work
    assert fig["slip_duration_s"] > 0.5 and fig["clutch_energy_J"] > 500.0
    assert fig["lockup_jerk_mps3"] <= LOCKUP_JERK_LIMIT_MPS3
    # the engine is pulled down but nowhere near its stall speed; the vehicle drives away
    stall_rpm = params.engine_like.stall_speed / RPM
    assert stall_rpm < 0.8 * fig["min_ps_speed_rpm"]
    assert fig["vehicle_speed_end_mps"] > 1.0 and fig["rollback_m"] == 0.0
    # idle held in NEUTRAL before the pedal step (governor, zero torque request)
    pre = tr["time_s"] < fig["t_pedal_s"]
    assert np.all(np.abs(tr["w_ps"][pre] - params.engine_like.idle_speed) < 1.0)


def test_creep_moves_the_vehicle_on_the_slipping_clutch():
    summary, fig, tr, params = _drive("creep", "brdct")
    assert summary["success"], summary["reason"]
    assert summary["phases"][-1] == "LAUNCH" and fig["t_lockup_s"] is None
    assert fig["vehicle_speed_end_mps"] > 0.1
    assert fig["min_ps_speed_rpm"] > params.engine_like.stall_speed / RPM


def test_hill_start_locks_up_with_little_rollback():
    summary, fig, tr, params = _drive("hill-start", "conventional")
    assert summary["success"], summary["reason"]
    assert summary["settings"]["grade"] > 0.0
    assert fig["rollback_m"] < 0.05 and fig["lockup_jerk_mps3"] <= LOCKUP_JERK_LIMIT_MPS3
    # harder than on the flat: longer slip, more friction work
    _, flat, _, _ = _drive("launch", "conventional")
    assert fig["slip_duration_s"] > flat["slip_duration_s"] and fig["clutch_energy_J"] > flat["clutch_energy_J"]


def _engine(**kw):
    p = load_variant("brdct").engine_like
    return EngineLikeSource(dataclasses.replace(p, **kw)), p


def test_engine_governor_holds_idle_against_a_load_and_stalls_below_stall_speed():
    """J dw/dt = T_demand - T_load with a 10 Nm load from idle: the PI governor brings the speed
    back to idle (integral action) with 10 Nm of governor torque; dragged below the stall speed
    the source gives no torque any more, latched."""
    eng, p = _engine()
    J, h, w = 0.15, 1e-4, p.idle_speed
    for _ in range(int(5.0 / h)):
        w += h * (eng.torque_demand(0.0, w, h) - 10.0) / J
    assert w == pytest.approx(p.idle_speed, abs=0.2)
    assert eng.governor_torque == pytest.approx(10.0, abs=0.2)
    assert eng.torque_demand(0.0, 0.5 * p.stall_speed, h) == 0.0 and eng.stalled
    assert eng.torque_demand(50.0, p.idle_speed, h) == 0.0          # stays stalled


def test_engine_request_lag_and_no_motoring():
    eng, p = _engine(idle_ki=0.0)
    w = 2.0 * p.idle_speed            # above idle: governor silent
    h = 1e-4
    T = 0.0
    for _ in range(int(p.request_tau / h)):
        T = eng.torque_demand(30.0, w, h)
    assert T == pytest.approx(30.0 * (1.0 - math.exp(-1.0)), rel=0.01)   # first-order lag, one tau
    eng.reset()
    assert eng.torque_demand(-20.0, w, h) == 0.0


def test_engine_section_is_validated_on_load(tmp_path):
    text = open(VARIANT_FILES["brdct"]).read()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("stall_speed_rad_s = 30.0", "stall_speed_rad_s = 90.0"))
    with pytest.raises(ParamError, match=r"engine_like_source\].*idle_speed_rad_s"):
        load_bench_params(bad)
    bad.write_text(text.replace("request_tau_s = 0.08", "request_tau_s = -1"))
    with pytest.raises(ParamError, match=r"request_tau_s"):
        load_bench_params(bad)
