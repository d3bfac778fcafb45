"""Online mu adaptation (firmware_py/mu_adaptation.py): the factor mu_true / mu_model moves
toward the slip-phase observation, rate limited and bounded; it reaches the mu-based models
(eq 34 inverse, the engaged clamp's mu_hold); it survives a restart through the adaptation
file; a corrupt file falls back to the calibration, says why, and the firmware still starts."""
from __future__ import annotations

import json

import pytest

from firmware_py.calibration import default_calibration_path, load_calibration
from firmware_py.mu_adaptation import SCHEMA
from test_downshift import UpThenDown
from tools.run.inprocess import InProcessBench

DT = 0.0005


def _app(variant="conventional"):
    bench = InProcessBench("upshift-validation", variant=variant)
    return bench, bench.app


def test_step_is_rate_limited_and_bounded():
    """One tick moves the factor by at most rate * dt; far observations end at the bounds."""
    bench, app = _app()
    try:
        ad = app.control.mu_adapt
        c = app.cal.closed_loop
        k = ad._step(1.0, 10.0)
        assert k - 1.0 == pytest.approx(c.mu_adapt_rate_per_s * DT)
        k = 1.0
        for _ in range(int(10.0 / DT)):
            k = ad._step(k, 10.0)
        assert k == c.mu_adapt_factor_max
        for _ in range(int(10.0 / DT)):
            k = ad._step(k, 0.01)
        assert k == c.mu_adapt_factor_min
        # small errors: first order, gain * dt of the difference
        assert ad._step(1.0, 1.001) - 1.0 == pytest.approx(c.mu_adapt_gain_per_s * DT * 0.001)
    finally:
        bench.close()


@pytest.mark.parametrize("variant, err", [("conventional", 0.4), ("conventional", -0.4), ("brdct", 0.4)])
def test_adaptation_learns_the_model_error_in_the_slip_phases(variant, err):
    """MuModelError err in every mu-based model: after an up-shift and a power-on down-shift the
    factor of clutch 2 (slipping in both inertia phases) has moved from 1 toward 1/(1+err),
    i.e. the adapted model mu moved toward the bench mu (the bench mu itself is ~1.0 x the
    calibration at 80 degC); clutch 2's controller and pack use it."""
    bench = InProcessBench("upshift-validation", variant=variant)
    sc = UpThenDown("up-down", 3, 12.0, settle_after_s=0.3, mu_model_error=err)
    bench.plant.scenario = sc
    sc.start(bench.plant.bench)
    try:
        while bench.step():
            pass
        summary = bench.plant.finish(bench.tick, None, 0.0)
    finally:
        bench.close()
    assert summary["success"], summary["reason"]
    ad = bench.app.control.mu_adapt
    assert ad.observed_s2 > 0.05                       # it did observe slip
    target = 1.0 / (1.0 + err)
    # rate limited (mu_adapt_rate_per_s) over < 1 s of slip: at least a third of the way, not past it
    frac = (ad.k2 - 1.0) / (target - 1.0)
    assert 0.33 < frac < 1.15, (ad.k2, target, ad.observed_s2)
    assert bench.app.control.act2.mu_factor == ad.k2
    mu_hold = bench.app.estimation.pack2.mu_hold
    assert mu_hold == pytest.approx(min(bench.app.cal.friction_model.mu_design_min,
                                        ad.k2 * bench.app.cal.friction_model.mu_model * (1.0 + err)))


def test_adaptation_file_round_trip(tmp_path):
    """Saved factors come back after a restart and are in the models from the first tick."""
    path = tmp_path / "mu_adaptation.json"
    bench, app = _app()
    try:
        ad = app.control.mu_adapt
        ad.k1, ad.k2 = 0.8, 1.3
        app.save_adaptation(path)
    finally:
        bench.close()
    doc = json.loads(path.read_text())
    assert doc["schema"] == SCHEMA and doc["variant"] == "conventional"
    bench, app = _app()
    try:
        ev = app.load_adaptation(path)
        assert ev["status"] == "loaded" and ev["error"] == ""
        ad = app.control.mu_adapt
        assert (ad.k1, ad.k2) == (0.8, 1.3)
        assert app.control.act1.mu_factor == 0.8 and app.control.act2.mu_factor == 1.3
        bench.run(max_ticks=400)                       # INIT/NEUTRAL: the selection keeps them
        assert app.control.act2.mu_factor == 1.3
    finally:
        bench.close()


@pytest.mark.parametrize("content, field", [
    ("{not json", "mu_adaptation.json"),
    (json.dumps({"schema": "other/1", "variant": "conventional", "mu_factor": [1.0, 1.0]}), "'schema'"),
    (json.dumps({"schema": SCHEMA, "variant": "brdct", "mu_factor": [1.0, 1.0]}), "'variant'"),
    (json.dumps({"schema": SCHEMA, "variant": "conventional", "mu_factor": [1.0]}), "'mu_factor'"),
    (json.dumps({"schema": SCHEMA, "variant": "conventional", "mu_factor": [1.0, 7.5]}), "'mu_factor[1]'"),
    (json.dumps({"schema": SCHEMA, "variant": "conventional", "mu_factor": [1.0, "x"]}), "'mu_factor[1]'"),
    (json.dumps([1, 2]), "top level"),
])
def test_corrupt_file_falls_back_to_the_calibration_and_still_starts(tmp_path, content, field):
    """Each corruption: status 'rejected', the reason names the file and the field, factors 1
    in every model, and the firmware starts (INIT -> NEUTRAL; the first corruption runs the whole
    up-shift)."""
    path = tmp_path / "mu_adaptation.json"
    path.write_text(content)
    bench, app = _app()
    try:
        app.control.mu_adapt.k2 = 1.4                 # a value that must not survive the fallback
        ev = app.load_adaptation(path)
        assert ev["status"] == "rejected"
        assert str(path) in ev["error"] and field in ev["error"], ev["error"]
        ad = app.control.mu_adapt
        assert (ad.k1, ad.k2) == (1.0, 1.0)
        assert app.control.act1.mu_factor == 1.0 and app.control.act2.mu_factor == 1.0
        if content.startswith("{not"):
            summary = bench.run(max_ticks=40000)
            assert summary["success"], summary["reason"]
        else:
            bench.run(max_ticks=600)
            assert app.state.pout.phase != 7 and app.state.ticks > 500      # not FAULT_SAFE
    finally:
        bench.close()


def test_missing_file_is_a_fresh_start(tmp_path):
    bench, app = _app()
    try:
        ev = app.load_adaptation(tmp_path / "none.json")
        assert ev["status"] == "absent" and ev["error"] == ""
    finally:
        bench.close()


def test_calibration_rejects_impossible_bounds():
    """factor_max < 1 would forbid the calibration itself: refused, naming section and field."""
    import tomllib
    from firmware_py.calibration import CalibrationError, calibration_from_dict
    with default_calibration_path("brdct").open("rb") as fh:
        data = tomllib.load(fh)
    data["closed_loop"]["mu_adapt_factor_max"] = 0.9
    with pytest.raises(CalibrationError, match="closed_loop.*mu_adapt_factor_max"):
        calibration_from_dict(data, "x.toml")
    del data["closed_loop"]
    with pytest.raises(CalibrationError, match="closed_loop"):
        calibration_from_dict(data, "x.toml")
    assert load_calibration(default_calibration_path("conventional")).closed_loop.mu_adapt_enabled
