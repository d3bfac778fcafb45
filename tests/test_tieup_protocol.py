"""The paper's tie-up experiment (sec 3.2, 3.4): the mu error only in the on-coming clutch's
model on both variants, the off-going clutch holds its engaged clamp until its estimated torque
(eq 15 on the BR-DCT, the torque balance on the conventional pack) reaches zero; the legacy
protocol only on request."""
from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from brdct_common.generated.dbc_values import TieupProtocol
from firmware_py.tick_state import TIEUP_LEGACY, TIEUP_PAPER
from firmware_py.offgoing_torque_estimator import OffgoingTorqueEstimator
from firmware_py.phases import ClutchRole, Phase
from plant_sim.scenarios import make_scenario
from tests._alloc import assert_allocation_free
from tools.analysis.experiments import analyse_run
from tools.run.inprocess import InProcessBench

DT = 0.0005


# --- torque-balance estimator ---------------------------------------------------------------

def _synthetic(estimator, T_ps, T_off, T_on_true, T_on_model, J, n=2000, w0=100.0):
    """PS shaft integrated with J dw/dt = T_ps - T_off - T_on (eq 17 with both clutches)."""
    w = w0
    for k in range(n):
        t = k * DT
        est = estimator.update(w, T_ps(t), T_on_model(t), DT)
        w += DT * (T_ps(t) - T_off(t) - T_on_true(t)) / J
    return est, t


def test_torque_balance_recovers_offgoing_torque():
    J = 0.15
    T_ps = lambda t: 21.0                        # noqa: E731
    T_on = lambda t: 10.0 + 5.0 * t              # noqa: E731  on-coming ramps up
    T_off = lambda t: 4.0 - 3.0 * t              # noqa: E731
    est, t = _synthetic(OffgoingTorqueEstimator(J), T_ps, T_off, T_on, T_on, J)
    # the PS accelerates with (21 - 14 - 2t)/J; the 20 Hz filter lags a ramp of dT/dt = -2 Nm/s
    # by 1/(2 pi 20) s, i.e. 0.016 Nm: well inside 0.05 Nm
    assert est == pytest.approx(T_off(t), abs=0.05)


def test_torque_balance_biased_by_exactly_the_oncoming_model_error():
    J = 0.15
    T_ps = lambda t: 21.0                        # noqa: E731
    T_on_true = lambda t: 20.0 + 10.0 * t        # noqa: E731
    T_on_model = lambda t: 0.6 * T_on_true(t)    # noqa: E731  mu model 40 % low
    T_off = lambda t: -2.0 - 4.0 * t             # noqa: E731
    right, _ = _synthetic(OffgoingTorqueEstimator(J), T_ps, T_off, T_on_true, T_on_true, J)
    wrong, t = _synthetic(OffgoingTorqueEstimator(J), T_ps, T_off, T_on_true, T_on_model, J)
    assert wrong - right == pytest.approx(T_on_true(t) - T_on_model(t), abs=1e-9)
    assert wrong - T_off(t) == pytest.approx(0.4 * T_on_true(t), abs=0.05)


def test_torque_balance_estimator_rejects_bad_inertia_and_is_allocation_free():
    with pytest.raises(ValueError, match="J_ps"):
        OffgoingTorqueEstimator(0.0)
    with pytest.raises(ValueError, match="accel_filter_hz"):
        OffgoingTorqueEstimator(0.15, accel_filter_hz=float("nan"))
    est = OffgoingTorqueEstimator(0.15)
    assert_allocation_free(lambda k: est.update(100.0 + 0.02 * (k % 7), 21.0, 3.0, DT))


# --- firmware, closed loop (in-process lockstep bench) ------------------------------------

def _run_tieup(variant, tmp_path, protocol="paper", err=-0.4, probe=None):
    out = tmp_path / f"tieup-{protocol}-{variant}"
    out.mkdir()
    bench = InProcessBench("tieup", variant, out_dir=out, record=True, mu_model_error=err,
                           tieup_protocol=protocol)
    app = bench.app

    def hook(fw, t, k):
        bench.fw_node.drain(t)
        fw._one_tick(t, k, 0.0)
        if probe is not None:
            probe(app)

    try:
        summary = bench.run(max_ticks=40000, fw_hook=hook)
        bench.fw._write_summary(bench.tick, None, "test", 0.0)
    finally:
        bench.close()
    return out, summary, app


@pytest.mark.parametrize("variant", ["brdct", "conventional"])
def test_paper_protocol_oncoming_error_only_offgoing_holds_clamp_until_estimate_zero(variant, tmp_path):
    seen = {"tp_ticks": 0, "hold_changes": 0, "released_above_zero": 0, "release_est": None}
    last = {}

    def probe(app):
        p = app.state.pout
        if p.phase != Phase.TORQUE_PHASE or p.offgoing != 1:
            return
        # mu error: only in the on-coming clutch's model, on both variants
        assert app.state.tieup == TIEUP_PAPER
        assert app.control.a2 is app.control.act2_mu and app.control.act2_mu.mu_model_error == pytest.approx(-0.4, abs=1e-3)
        assert app.control.act1.mu_model_error == 0.0 and app.control.act2.mu_model_error == 0.0
        ctrl = app.control.a1
        if p.clutch1_role == ClutchRole.TORQUE_RAMP_DOWN:
            seen["tp_ticks"] += 1
            # the held clamp: the same HOLD command every tick, no ramp-down
            value = ctrl.force_target if variant == "brdct" else ctrl.torque_target
            if "hold" in last and value != last["hold"]:
                seen["hold_changes"] += 1
            last["hold"] = value
            assert ctrl.mode == (4 if variant == "brdct" else 2)     # FORCE / TORQUE (eq-34 clamp)
            # the estimate the release decision sees is the variant's own
            expected = app.estimation.obs1.T_mufree if variant == "brdct" else app.state.T_off_tb
            assert app.state.pin.T_c1_est == expected
        elif p.clutch1_role == ClutchRole.RELEASE_OPEN_LOOP and seen["release_est"] is None:
            seen["release_est"] = app.state.pin.T_c1_est

    out, summary, app = _run_tieup(variant, tmp_path, probe=probe)
    assert summary["success"], summary["reason"]
    assert seen["tp_ticks"] > 50
    assert seen["hold_changes"] == 0
    # released on the tick its estimate reached the phase machine's torque_zero
    assert seen["release_est"] is not None and seen["release_est"] <= app.supervision.pm.limits.torque_zero_Nm
    # analysis names the protocol from what ran, and gives the tie-up figures
    result = {"scenario": "tieup", "variant": variant,
              "plant": json.loads((out / "plant_summary.json").read_text())}
    m = analyse_run(out, result)[variant]
    assert m["tieup_protocol"] == "paper" and m["protocol_consistent"] is True
    assert m["mu_error_on"] == "oncoming" and m["mu_model_error"] == pytest.approx(-0.4, abs=1e-3)
    assert m["offgoing_hold"] == "clamp"
    assert m["offgoing_estimate"] == ("eq15" if variant == "brdct" else "torque_balance")
    assert m["peak_negative_torque_Nm"] > 1.0
    assert m["release_delay_ms"] is not None and m["release_delay_ms"] > 0.0
    ratio = m["offgoing_neg_to_pos_capacity_ratio_at_zero_crossing"]
    if variant == "brdct":
        assert ratio < 0.5                      # G_inv < G at the held force (sec 2.2.2)
    else:
        assert ratio == pytest.approx(1.0)      # eq 10: symmetric


def test_legacy_protocol_still_selectable(tmp_path):
    seen = {"ramp": False}

    def probe(app):
        p = app.state.pout
        if p.phase == Phase.TORQUE_PHASE and p.clutch1_role == ClutchRole.TORQUE_RAMP_DOWN:
            assert app.state.tieup == TIEUP_LEGACY
            assert app.control.act1.mu_model_error == pytest.approx(-0.4, abs=1e-3)   # error also off-going
            assert app.state.pin.T_c1_est != app.state.T_off_tb or app.state.T_off_tb == 0.0
            seen["ramp"] = True

    out, summary, _ = _run_tieup("conventional", tmp_path, protocol="legacy", probe=probe)
    assert seen["ramp"]
    result = {"scenario": "tieup", "variant": "conventional",
              "plant": json.loads((out / "plant_summary.json").read_text())}
    m = analyse_run(out, result)["conventional"]
    assert m["tieup_protocol"] == "legacy"
    assert m["mu_error_on"] == "oncoming+offgoing" and m["offgoing_hold"] == "ramp_down"
    assert m["offgoing_estimate"] == "eq34"


def test_default_scenario_is_paper_protocol_and_bad_values_refused():
    assert make_scenario("tieup").requests.tieup_protocol == TieupProtocol.PAPER   # filled on start
    sc = make_scenario("tieup")
    assert sc.tieup_protocol == "paper"
    with pytest.raises(ValueError, match="tieup_protocol 'nope' unknown"):
        make_scenario("tieup", tieup_protocol="nope")
    with pytest.raises(ValueError, match="applies to scenario 'tieup' only"):
        make_scenario("demo", tieup_protocol="legacy")


@pytest.mark.parametrize("argv, needle", [
    (["tieup", "--tieup-protocol", "bogus"], "invalid choice: 'bogus'"),
    (["upshift-validation", "--tieup-protocol", "legacy"], "apply to scenario 'tieup' only"),
    (["tieup", "--mu-model-error", "1.5"], "outside the DBC range"),
])
def test_bench_cli_bad_tieup_options_exit_2(argv, needle, tmp_path):
    r = subprocess.run([sys.executable, "-m", "tools.cli", "bench", *argv, "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    assert needle in r.stderr
    assert not (tmp_path / "o" / "result.json").exists()


def test_capacity_model_brdct_negative_below_positive():
    from plant_sim.clutch_capacity import capacities
    from plant_sim.clutch_pack import make_pack
    from plant_sim.params import load_variant
    pack = make_pack(load_variant("brdct"))
    x = 6.5e-3
    n = pack.normal_force(x)
    fa = pack.actuator_force(x, 0.0)
    pos, neg, clamp = capacities(pack, x, fa, n, 0.4)
    # at zero torque the balance gives F_a A - F_s B = R_b tan(a) N, so the ratios are exact
    mrc = 0.4 * pack.R_c
    assert neg / clamp == pytest.approx(pack.rb_tan / (pack.rb_tan + mrc), rel=1e-9)
    assert neg / pos == pytest.approx((pack.rb_tan - mrc) / (pack.rb_tan + mrc), rel=1e-9)
    conv = make_pack(load_variant("conventional"))
    xc = 9.3e-3
    c = capacities(conv, xc, 123.0, conv.normal_force(xc), 0.4)
    assert c[0] == c[1] == c[2] and not math.isinf(c[0])
