"""Online mu adaptation (firmware_py/mu_adaptation.py): the factor mu_true / mu_model moves
toward the slip-phase observation, rate limited and bounded; it reaches the mu-based models
(eq 34 inverse, the engaged clamp's mu_hold); it survives a restart through the adaptation
file; a corrupt file falls back to the calibration, says why, and the firmware still starts."""
from __future__ import annotations

import json
from dataclasses import dataclass

import pytest

from firmware_py.calibration import default_calibration_path, load_calibration
from firmware_py.mu_adaptation import SCHEMA
from firmware_py.phases import Phase
from plant_sim.scenarios import PH_FAULT, PH_NEUTRAL, REQ_RESET_FAULT, UpshiftScenario
from test_downshift import UpThenDown
from tools.run.inprocess import InProcessBench

DT = 0.0005


def _app(variant="conventional"):
    bench = InProcessBench("upshift-validation", variant=variant)
    return bench, bench.app


def test_episode_step_is_limited_and_bounded():
    """One episode moves the factor by episode_gain of its error, at most episode_step_max;
    repeated far observations end at the bounds."""
    bench, app = _app()
    try:
        ad = app.control.mu_adapt
        c = app.cal.closed_loop
        assert ad._step(1.0, 10.0) - 1.0 == pytest.approx(c.mu_adapt_episode_step_max)
        assert ad._step(1.0, 0.01) - 1.0 == pytest.approx(-c.mu_adapt_episode_step_max)
        k = 1.0
        for _ in range(40):
            k = ad._step(k, 10.0)
        assert k == c.mu_adapt_factor_max
        for _ in range(40):
            k = ad._step(k, 0.01)
        assert k == c.mu_adapt_factor_min
        # small errors: the episode gain's share of the difference
        assert ad._step(1.0, 1.01) - 1.0 == pytest.approx(c.mu_adapt_episode_gain * 0.01)
    finally:
        bench.close()


def _true_factor(bench, clutch):
    """mu the bench's facing has at its present state over the firmware's model mu (test side:
    the firmware never sees the first)."""
    p = bench.plant.bench
    fr, temp, n = (p.friction1, p.temp1, p.N1) if clutch == 1 else (p.friction2, p.temp2, p.N2)
    ctrl = bench.app.control.act1 if clutch == 1 else bench.app.control.act2
    return fr.kinetic(10.0, temp, n) / ctrl.model_mu()


def test_conventional_balance_observation_reads_the_bench_mu():
    """Conventional pack, bench mu x 1.31 (mu 0.5), no model error: the first slip episode of
    each clutch (clutch 1 in the start-up lock-up, clutch 2 in the up-shift's inertia phase)
    observes a factor within 12 % of the bench's mu over the model's; clutch 2's first slip
    phase (the mean of its episodes until the inertia phase ends) too. With the PS command
    and the clamp force unfiltered beside the filtered acceleration (the first form) single ticks
    read 0.53-0.69 (clutch 1) and 0.3-3.3 (clutch 2) for a true ~1.3: the factors went the wrong
    way or nowhere. The factor changes only when an episode ends, never inside one.

    Clutch 2 is judged over its slip phase, not by its first episode alone, since 2026-12-25 (the
    conventional slip guard's correction cap 40 -> 15 Nm): the first episode then falls into the
    H-inf controller's first PS command swings (15 -> 148 Nm within 10 ms), where the PS's own lag
    behind its command, which the firmware does not know, biases eq 17: it read 1.66 for a true
    1.32 (the phase: within 12 %). Gating the observation on a steady command was tried and not
    kept (docs/experiments.md, "The slip guard's correction cap")."""
    bench = InProcessBench("upshift-validation", variant="conventional", mu_physical_scale=1.31,
                           disk_temp_c=40.0)
    try:
        ad = bench.app.control.mu_adapt
        seen = {1: None, 2: None}
        truth = {1: None, 2: None}
        phase2 = []                                  # k_obs of clutch 2's episodes in its first slip phase
        eps2_prev = 0
        k_prev = (ad.k1, ad.k2)
        ip = int(Phase.INERTIA_PHASE)
        ip_seen = ip_done = False
        while bench.step():
            for c, n_open, eps, k_obs in ((1, ad._n1, ad.episodes1, ad.k_obs1), (2, ad._n2, ad.episodes2, ad.k_obs2)):
                if n_open and truth[c] is None:
                    truth[c] = _true_factor(bench, c)
                if eps == 1 and seen[c] is None:
                    seen[c] = k_obs
            ph = bench.app.state.pout.phase
            ip_seen = ip_seen or ph == ip
            ip_done = ip_done or (ip_seen and ph != ip)
            if ad.episodes2 != eps2_prev and not ip_done:
                phase2.append(ad.k_obs2)
            eps2_prev = ad.episodes2
            k_now = (ad.k1, ad.k2)
            for c in (0, 1):
                if k_now[c] != k_prev[c]:           # a change: only on an episode's last tick
                    assert (ad._n1, ad._n2)[c] == 0
            k_prev = k_now
        summary = bench.plant.finish(bench.tick, None, 0.0)
    finally:
        bench.close()
    assert summary["success"], summary["reason"]
    for c in (1, 2):
        assert seen[c] is not None and truth[c] is not None, (c, seen, truth)
    assert seen[1] == pytest.approx(truth[1], rel=0.12), (seen[1], truth[1])
    assert len(phase2) >= 2, phase2
    k_phase2 = sum(phase2) / len(phase2)
    assert k_phase2 == pytest.approx(truth[2], rel=0.12), (k_phase2, truth[2], phase2)


def test_repeated_shifts_learn_the_facings():
    """A TCU that keeps its adaptation across runs (the adaptation file): conventional pack, bench
    mu x 1.31, three up-shifts in a row. After the second run both factors are within 15 % of the
    bench's mu over the model's at the first observation (the facing's mu moves with slip speed and
    temperature within a slip phase; clutch 2 is at 1.17 for 1.31 there, clutch 1 at 1.26), and
    stay bounded; the third shift completes. Before the delay-matched observation and the
    episode law they were 0.99 / 1.01 after two runs."""
    doc = None
    truth = {}
    for run in range(3):
        bench = InProcessBench("upshift-validation", variant="conventional", mu_physical_scale=1.31,
                               disk_temp_c=40.0)
        try:
            ad = bench.app.control.mu_adapt
            if doc is not None:
                ad.load_document(doc, f"run {run}")
            if run == 2:
                assert ad.k1 == pytest.approx(truth[1], rel=0.15), (ad.k1, truth)
                assert ad.k2 == pytest.approx(truth[2], rel=0.15), (ad.k2, truth)
            while bench.step():
                # the truth where the firmware observes: at the first tick of each clutch's episode
                for c, n_open in ((1, ad._n1), (2, ad._n2)):
                    if n_open and c not in truth:
                        truth[c] = _true_factor(bench, c)
            summary = bench.plant.finish(bench.tick, None, 0.0)
            doc = ad.document()
        finally:
            bench.close()
        assert summary["success"], (run, summary["reason"])
        c = bench.app.cal.closed_loop
        assert c.mu_adapt_factor_min <= ad.k1 <= c.mu_adapt_factor_max
        assert c.mu_adapt_factor_min <= ad.k2 <= c.mu_adapt_factor_max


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
    ad = bench.app.control.mu_adapt
    truth = []
    try:
        while bench.step():
            if ad._n2 == 1:                       # first tick of a clutch-2 episode
                truth.append(_true_factor(bench, 2))
        summary = bench.plant.finish(bench.tick, None, 0.0)
    finally:
        bench.close()
    assert summary["success"], summary["reason"]
    assert ad.episodes2 >= 2 and ad.observed_s2 > 0.01, (ad.episodes2, ad.observed_s2)   # it did observe slip
    # the bench's mu over the model's where clutch 2 was observed (~1/(1+err): the bench mu is
    # ~1.0 x the calibration's model at 80 degC)
    target = sum(truth) / len(truth)
    assert target == pytest.approx(1.0 / (1.0 + err), rel=0.15)
    # a few episodes (start-up lock-up, both inertia phases), each taking episode_gain of its
    # error, at most episode_step_max: at least a third of the way, not past it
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


@dataclass
class _ResetAfterFault(UpshiftScenario):
    """The up-shift; on FAULT_SAFE the facings recover (bench mu back to its nominal) and the
    driver sends RESET_FAULT; finished once the firmware is back in NEUTRAL, or at the time
    limit with the reset refused."""
    fault_code_seen: int = 0
    mu_factor_at_fault: tuple = ()

    def update(self, t, bench, fw):
        if not self.fault_code_seen:
            if fw.valid and fw.phase == PH_FAULT:
                self._track(t, fw)
                self.fault_code_seen = fw.fault_code
                bench.friction1.scale = bench.friction2.scale = 1.0
                self.requests.request = REQ_RESET_FAULT
                return
            super().update(t, bench, fw)
            return
        self._track(t, fw)
        if fw.valid and fw.phase == PH_NEUTRAL and fw.fault_code == 0:
            self.finish(t, True, "RESET_FAULT accepted")
        elif t > self.time_limit_s:
            self.finish(t, False, "time limit: RESET_FAULT refused")


def test_reset_fault_is_accepted_after_mu_low():
    """Both facings at the plant's floor (bench mu x 0.2, ~0.15: half the design minimum) end
    the up-shift in FAULT_MU_LOW2 (envelope test). FAULT_SAFE has no slip phase that could
    judge the facings again, so the condition must not outlive a RESET_FAULT: the reset is
    accepted (NEUTRAL, code 0), the learned factors are kept, and the judgement starts afresh.
    (Before, mu_low1/2 never cleared and the reset was refused until a restart.)"""
    bench = InProcessBench("upshift-validation", variant="brdct")
    sc = _ResetAfterFault("mu-low-reset", 3, 12.0, mu_physical_scale=0.2)
    bench.plant.scenario = sc
    sc.start(bench.plant.bench)
    ad = bench.app.control.mu_adapt
    try:
        k_at_fault = None
        while bench.tick < 40000 and bench.step():
            if sc.fault_code_seen and k_at_fault is None:
                k_at_fault = (ad.k1, ad.k2)
                assert ad.mu_low2 and ad.last_low1 and ad.last_low2
        summary = bench.plant.finish(bench.tick, None, 0.0)
    finally:
        bench.close()
    assert sc.fault_code_seen == 36, sc.fault_code_seen       # FAULT_MU_LOW2
    assert summary["success"], summary["reason"]
    assert summary["phases"][-2:] == ["FAULT_SAFE", "NEUTRAL"]
    assert not (ad.mu_low1 or ad.mu_low2 or ad.last_low1 or ad.last_low2)
    assert (ad.k1, ad.k2) == k_at_fault and ad.k1 < 1.0      # what was learned stays
    assert bench.app.supervision.faults.latched == 0


def test_a_slip_phase_in_range_clears_the_mu_low_condition():
    """The condition is 'the latest slip phases of both clutches were low': one judged in range
    clears it (the latched code still needs RESET_FAULT)."""
    bench, app = _app("brdct")
    try:
        ad = app.control.mu_adapt
        ad.last_low1 = ad.last_low2 = True
        ad._judge(2)
        assert ad.mu_low2 and not ad.mu_low1
        ad.last_low1 = False
        ad._judge(1)
        assert not (ad.mu_low1 or ad.mu_low2)
    finally:
        bench.close()


def _prior_app(shared: bool):
    """The conventional up-shift bench, bench mu x 0.84 (the start-up lock-up teaches clutch 1),
    with the shared prior as asked (``mu_adapt_shared_prior``, read at start-up: set on the
    adaptation object here, before the first tick)."""
    bench = InProcessBench("upshift-validation", variant="conventional", mu_physical_scale=0.84)
    bench.app.control.mu_adapt.shared_prior = shared
    return bench, bench.app


@pytest.mark.parametrize("shared", [False, True])
def test_shared_prior_hands_clutch_1s_factor_to_the_unobserved_clutch_2(shared):
    """In the start-up lock-up only clutch 1 slips. With the shared prior clutch 2's models take
    clutch 1's learned factor until clutch 2's own first episode (then each clutch keeps its own);
    without it clutch 2 stays at the calibration's 1 until it slips itself."""
    bench, app = _prior_app(shared)
    try:
        ad = app.control.mu_adapt
        while bench.tick < 40000 and bench.step():
            if ad.episodes1 and not ad.episodes2:
                break
        assert ad.episodes1 >= 1 and ad.episodes2 == 0 and ad.k1 != 1.0
        assert ad.own1 and not ad.own2
        if shared:
            assert ad.k2 == ad.k1 and app.control.act2.mu_factor == ad.k1
        else:
            assert ad.k2 == 1.0 and app.control.act2.mu_factor == 1.0
        while bench.tick < 40000 and bench.step():
            if ad.episodes2:
                break
        assert ad.own2
        k1 = ad.k1
        while bench.tick < 40000 and bench.step():
            pass
        assert ad.k1 == k1 or ad.episodes1 > 1        # clutch 2's learning no longer moves k1
    finally:
        bench.close()


def test_which_factors_are_a_clutchs_own_survives_a_restart(tmp_path):
    """The file's observed_slip_s adds up across restarts, and a clutch that had slipped is its
    own after a restart: the prior never overwrites what a clutch learned itself. A file without
    the field counts a factor other than 1 as learned."""
    path = tmp_path / "mu_adaptation.json"
    bench, app = _app()
    try:
        ad = app.control.mu_adapt
        ad.observed_s1, ad.observed_s2 = 0.4, 0.0
        ad.k1, ad.k2 = 0.8, 1.0
        app.save_adaptation(path)
    finally:
        bench.close()
    bench, app = _app()
    try:
        ad = app.control.mu_adapt
        app.load_adaptation(path)
        assert (ad.own1, ad.own2) == (True, False)
        assert ad.observed_s1 == 0.4                     # totals carried on
        doc = json.loads(path.read_text())
        del doc["observed_slip_s"]
        doc["mu_factor"] = [1.0, 1.2]
        ad.load_document(doc, "hand-written")
        assert (ad.own1, ad.own2) == (False, True)
    finally:
        bench.close()


def test_the_shipped_calibrations_leave_the_shared_prior_off():
    """Measured on the fine envelope (docs/experiments.md, "A shared prior"): it lowers the
    first shift's tie-ups when both facings are alike and raises them when they differ."""
    for v in ("brdct", "conventional"):
        assert load_calibration(default_calibration_path(v)).closed_loop.mu_adapt_shared_prior is False
