"""The paper's experiment figures (tools.analysis.experiments): on a real two-process up-shift run, and
the building blocks (jerk, settling time, eq 33 gains, tie-up figures) on synthetic signals
with known answers."""
from __future__ import annotations

import math
import os

import numpy as np
import pytest

from tools.analysis import experiments as ex
from tools.run.launcher import run_bench

DT = 0.0005


@pytest.fixture(scope="module")
def upshift_run(tmp_path_factory):
    """One `brdct bench upshift-validation` (plant + firmware over brdct_unix, lockstep).

    Retried once if the two processes never exchanged tick 0 (a start-up race of the launcher,
    reported to the integrator); any other failure fails the tests."""
    out = tmp_path_factory.mktemp("upshift")
    for attempt in (1, 2):
        result = run_bench("upshift-validation", out, bus="brdct_unix",
                           channel=f"test-exp-{os.getpid()}-{attempt}", quiet=True)
        if result["success"] or result.get("plant", {}).get("sim_time_s", 1.0) != 0.0:
            break
    assert result["success"], result.get("plant", {}).get("reason")
    return out, result, ex.analyse_run(out, result)


def test_upshift_keys_finite_and_physical(upshift_run):
    """Table 3 figures exist per model, are finite, errors >= 0, rms <= max (an RMS can never
    exceed the largest error), and the window holds samples of both clutches."""
    _, _, a = upshift_run
    assert "error" not in a, a.get("error")
    for model in ("brdct", "conventional"):
        m = a[model]
        for key in ("rms_error_Nm", "max_error_Nm", "rms_error_slipping_Nm", "max_error_slipping_Nm",
                    "clutch1_rms_error_Nm", "clutch2_rms_error_Nm"):
            assert m[key] is not None and math.isfinite(m[key]) and m[key] >= 0.0, (model, key, m[key])
        assert m["rms_error_Nm"] <= m["max_error_Nm"] + 1e-12
        assert m["rms_error_slipping_Nm"] <= m["max_error_slipping_Nm"] + 1e-12
        # pooled RMS lies between the two clutches' RMS (same sample count per clutch)
        lo, hi = sorted((m["clutch1_rms_error_Nm"], m["clutch2_rms_error_Nm"]))
        assert lo - 1e-9 <= m["rms_error_Nm"] <= hi + 1e-9
        assert m["samples"] > 100 and m["samples_slipping"] <= m["samples"]
    t0, t1 = a["shift_window_s"]
    assert t1 > t0


def test_upshift_paper_values_beside(upshift_run):
    """Every Table 3 figure carries the paper's value from reported.toml, and the comparison
    rows' differences are sim - paper and (sim - paper)/|paper|."""
    _, _, a = upshift_run
    paper, _ = ex.load_paper()
    if paper is None:
        pytest.skip("reported.toml not present")
    for model in ("brdct", "conventional"):
        for key in ("rms_error_Nm", "max_error_Nm"):
            assert a[model][f"{key}_paper"] == paper["upshift_validation"][model][ex.paper_key(key)]
    rows = [r for r in a["comparison"] if r["key"] == "rms_error_Nm"]
    assert {r["group"] for r in rows} == {"brdct", "conventional"}
    for r in rows:
        assert r["abs_diff"] == pytest.approx(r["sim"] - r["paper"])
        assert r["rel_diff"] == pytest.approx((r["sim"] - r["paper"]) / abs(r["paper"]))


def test_shift_window_follows_the_phases(upshift_run):
    """The window starts at the first TORQUE_PHASE sample and ends where the LOCKUP after the
    inertia phase ends; the inertia phase lies inside, has positive duration, and the up-shift
    passes TORQUE -> INERTIA -> LOCKUP in that order."""
    out, _, a = upshift_run
    tr = ex.load_run(out).truth
    ph = np.rint(tr["fw_phase"]).astype(int)
    win = ex.shift_window(tr["fw_phase"])
    assert ph[win.start] == ex.PH_TORQUE and (win.start == 0 or ph[win.start - 1] != ex.PH_TORQUE)
    assert win.inertia is not None and win.lockup is not None
    assert win.start < win.inertia[0] < win.lockup[0] < win.end
    assert np.all(ph[win.inertia[0]:win.inertia[1]] == ex.PH_INERTIA)
    assert np.all(ph[win.lockup[0]:win.lockup[1]] == ex.PH_LOCKUP)
    assert win.end == win.lockup[1]
    ip = a["inertia_phase"]
    assert ip["duration_s"] > 0.0
    assert ip["duration_s"] == pytest.approx((win.inertia[1] - win.inertia[0]) * DT, abs=2 * DT)
    assert ip["drive_torque_rms_error_Nm"] <= ip["drive_torque_max_error_Nm"]
    assert 0.0 <= a["max_jerk_shift_m_per_s3"] < 1e3


def test_missing_paper_file_gives_note_and_none(upshift_run, tmp_path):
    """Without reported.toml the analysis still computes everything, with None as the paper
    value and a note naming the missing file."""
    out, _, _ = upshift_run
    paper, note = ex.load_paper(tmp_path / "nope.toml")
    assert paper is None and "not found" in note and "nope.toml" in note
    a, _ = ex.analyse_upshift(ex.load_run(out), "brdct", paper)
    assert a["brdct"]["rms_error_Nm_paper"] is None
    assert a["brdct"]["rms_error_Nm"] is not None
    assert all(r["abs_diff"] is None for r in a["comparison"])


# ------------------------------------------------------------------------------------------
# synthetic signals with known answers
def test_jerk_of_a_cubic_speed_is_the_constant_jerk():
    """v = v0 + j t^2 / 2 has a = j t and constant jerk j: the unfiltered jerk equals it in the
    interior, and the zero-phase filtered one too away from the ends (a low-order polynomial
    passes the low-pass unchanged up to edge effects)."""
    r_w, j = 0.3, 7.5
    t = np.arange(0.0, 2.0, DT)
    w = (5.0 + j * t ** 2 / 2.0) / r_w
    accel, jerk = ex.vehicle_jerk(t, w, r_w, cutoff_hz=None)
    assert np.allclose(jerk[2:-2], j, rtol=1e-6)
    assert np.allclose(accel[1:-1], j * t[1:-1], atol=1e-6)
    _, jerk_f = ex.vehicle_jerk(t, w, r_w)
    mid = (t > 0.5) & (t < 1.5)
    assert np.allclose(jerk_f[mid], j, rtol=2e-3)


def test_jerk_filter_keeps_shuffle_band_and_removes_high_frequency():
    """A 2 Hz vehicle-speed oscillation v = A sin(2 pi f t) has jerk amplitude A (2 pi f)^2;
    the 10 Hz filter keeps it within 1 %, while a 60 Hz ripple of the same speed amplitude
    (whose raw jerk is 900x larger) is attenuated below 1 % of the 2 Hz jerk."""
    r_w, amp = 0.3, 0.01
    t = np.arange(0.0, 3.0, DT)
    w = amp * np.sin(2 * np.pi * 2.0 * t) / r_w
    _, jerk = ex.vehicle_jerk(t, w, r_w)
    mid = (t > 0.5) & (t < 2.5)
    expect = amp * (2 * np.pi * 2.0) ** 2
    assert np.max(np.abs(jerk[mid])) == pytest.approx(expect, rel=0.01)
    ripple = amp * np.sin(2 * np.pi * 60.0 * t) / r_w
    _, jerk_r = ex.vehicle_jerk(t, ripple, r_w)
    assert np.max(np.abs(jerk_r[mid])) < 0.01 * expect


def test_the_jerk_near_a_records_end_is_the_drive_lines():
    """A wheel speed that accelerates along a 2 Hz shuffle and is cut off mid-swing (a record
    ending after the shift). Up to jerk_edge_index the filtered jerk's maximum is the shuffle's
    true jerk amplitude (within 12 %): the record is padded with JERK_PAD_S of odd extension.
    With scipy's default 13.5 ms pad the filter's start-up set the maximum (7x the amplitude at
    the end, +20 % still 0.1 s before it)."""
    from scipy.signal import butter, sosfiltfilt
    r_w, amp, f = 0.3, 0.01, 2.0
    t = np.arange(0.0, 1.83, DT)               # ends between two shuffle extremes
    v = 2.0 + 0.6 * t + amp * np.sin(2 * np.pi * f * t)
    true_amp = amp * (2 * np.pi * f) ** 2      # 1.58 m/s^3
    i1 = ex.jerk_edge_index(t)
    assert t[i1 - 1] <= t[-1] - ex.JERK_EDGE_S < t[i1]
    body = slice(int(0.3 / DT), i1)
    _, jerk = ex.vehicle_jerk(t, v / r_w, r_w)
    assert np.max(np.abs(jerk[body])) == pytest.approx(true_amp, rel=0.12)
    sos = butter(ex.JERK_ORDER, ex.JERK_CUTOFF_HZ, btype="low", fs=1 / DT, output="sos")
    w_default = sosfiltfilt(sos, v / r_w)
    jerk_default = np.gradient(r_w * np.gradient(w_default, t), t)
    assert np.max(np.abs(jerk_default[body])) > 1.15 * true_amp
    assert np.max(np.abs(jerk_default)) > 5 * true_amp
    assert ex.jerk_edge_index(t[:0]) == 0 and ex.jerk_edge_index(t[:10]) == 0


def test_settling_time_of_first_order_approach_is_tau_ln4():
    """y = y_f (1 - exp(-t/tau)): |e| = y_f exp(-t/tau) falls to 25 % of its peak at tau ln 4."""
    tau, y_f = 0.2, 150.0
    t = np.arange(0.0, 3.0, DT)
    y = y_f * (1.0 - np.exp(-t / tau))
    st = ex.settling_time(t, y, 0.0, tail_s=0.2)
    assert st["settling_s"] == pytest.approx(tau * math.log(4.0), abs=2 * DT)
    assert not st["censored"]
    assert st["peak_deviation"] == pytest.approx(y_f, rel=1e-6)


def test_settling_time_of_damped_oscillation_and_censoring():
    """e = A exp(-s t) cos(w t): the envelope reaches 25 % at t* = ln4/s, so the last sample
    above 25 % of the peak lies within the half period before t*. An undamped oscillation never
    settles: the result is flagged censored (a lower bound)."""
    s, f, A, y_f, t0 = 3.0, 4.0, 80.0, 160.0, 0.5
    t = np.arange(0.0, 4.0, DT)
    tt = np.clip(t - t0, 0.0, None)
    y = y_f + A * np.exp(-s * tt) * np.cos(2 * np.pi * f * tt)
    st = ex.settling_time(t, y, t0)
    t_star = math.log(4.0) / s
    assert t_star - 0.5 / f - DT <= st["settling_s"] <= t_star + DT
    assert st["final_value"] == pytest.approx(y_f, abs=1e-3)
    y_undamped = y_f + A * np.cos(2 * np.pi * f * tt)
    assert ex.settling_time(t, y_undamped, t0)["censored"]


def test_error_stats_known_values():
    """RMS of errors (3, -4) is sqrt(12.5) and the maximum |error| is 4; the mask selects."""
    true = np.array([0.0, 0.0, 10.0])
    est = np.array([3.0, -4.0, 100.0])
    s = ex.error_stats(true, est, np.array([True, True, False]))
    assert s["rms"] == pytest.approx(math.sqrt(12.5)) and s["max"] == 4.0 and s["n"] == 2


def _launch_truth(pack, direction: int, mu: float) -> dict:
    """A launch run built from the bench pack model with an ideal force sensor."""
    p = pack.p
    t = np.arange(0.0, 2.0, DT)
    theta = p.theta_touch + 0.003 + 0.004 * t / t[-1]
    x = theta * p.release_travel_per_rad
    N = np.array([pack.normal_force(float(v)) for v in x])
    T = direction * mu * p.R_c * N
    F = np.array([pack.actuator_force(float(v), float(tq)) for v, tq in zip(x, T)]) / p.force_sensor_lever
    n = t.size
    return {"time_s": t, "x1": x, "N1": N, "T_c1": T, "F1_meas": F, "w_ps": np.full(n, 40.0 * direction),
            "w_c1": np.zeros(n), "fw_phase": np.full(n, float(ex.PH_EXPERIMENT)), "mu1_est": np.full(n, mu)}


@pytest.mark.parametrize("direction", [+1, -1])
def test_eq33_both_sides_agree_with_an_ideal_force_sensor(direction):
    """On a pack obeying R_b tan(a) N = F_a A + T_c - F_s B with T_c = +-mu R_c N, the gain by
    position and mu (eq 33 left / eq 12 form) equals the gain by force and position (eq 33
    right) and the pack's eq 9 / eq 12 gain, and mu = T_c/(R_c N) is recovered."""
    from plant_sim.clutch_pack import make_pack
    from plant_sim.params import load_variant
    pack = make_pack(load_variant("brdct"))
    mu = 0.38
    run = ex.RunData(_launch_truth(pack, direction, mu), None)
    m = ex.launch_measurement(run, pack, direction)
    assert m["mu"].size > 1000
    assert np.allclose(m["mu"], mu, rtol=1e-9)
    assert np.allclose(m["gain_force"], m["gain_pos_mu"], rtol=1e-9)
    theta = run.truth["x1"][m["i0"]] / pack.p.release_travel_per_rad
    expect = pack.gain(mu, theta) if direction > 0 else pack.gain_inv(mu, theta)
    assert m["gain_pos_mu"][0] == pytest.approx(expect, rel=1e-9)


def test_tieup_figures_on_a_synthetic_shift():
    """A shift with TORQUE_PHASE 0.30 s and a clutch-1 dip to -7 Nm: peak_negative_torque_Nm is
    7 (a positive magnitude), torque_phase_s 0.30; a drive torque settling like
    y_f (1 - exp(-t/tau)) after the shift gives tau ln 4; values sit beside Table 4's."""
    t = np.arange(0.0, 3.0, DT)
    n = t.size
    phase = np.full(n, float(ex.PH_ENGAGED))
    phase[(t >= 1.0) & (t < 1.3)] = ex.PH_TORQUE
    phase[(t >= 1.3) & (t < 1.5)] = ex.PH_INERTIA
    phase[(t >= 1.5) & (t < 1.6)] = ex.PH_LOCKUP
    T_c1 = np.where(t < 1.0, 20.0, 0.0) - 7.0 * np.exp(-((t - 1.2) / 0.03) ** 2)
    tau = 0.15
    T_d = 250.0 - 100.0 * (1.0 - np.exp(-np.clip(t - 1.0, 0.0, None) / tau))
    w_v = np.full(n, 20.0)
    truth = {"time_s": t, "fw_phase": phase, "T_c1": T_c1, "T_d": T_d, "w_v": w_v}
    a, _ = ex.analyse_tieup(ex.RunData(truth, None), "conventional", ex.load_paper()[0])
    m = a["conventional"]
    assert m["peak_negative_torque_Nm"] == pytest.approx(7.0, rel=1e-3)
    assert m["torque_phase_s"] == pytest.approx(0.30, abs=2 * DT)
    assert m["settling_25_s"] == pytest.approx(tau * math.log(4.0), abs=2 * DT)
    assert m["max_jerk_m_per_s3"] == pytest.approx(0.0, abs=1e-6)   # constant speed: no jerk
    assert [r["key"] for r in a["comparison"]] == [k for k, _ in ex.TIEUP_QUANTITIES]


def test_compare_row_arithmetic():
    """compare() gives sim - paper and the relative difference against |paper|; None-safe."""
    r = ex.compare("Table 4", "q", "k", 12.0, 16.0, "brdct")
    assert r["abs_diff"] == -4.0 and r["rel_diff"] == -0.25
    r = ex.compare("Table 4", "q", "k", 12.0, None)
    assert r["abs_diff"] is None and r["rel_diff"] is None


def test_paper_range_rows_say_inside_or_outside_with_distance():
    """A measured range against a paper range (mu 0.3-0.5): inside, partly outside with the
    distance of the offending end, outside; and the covered fraction of the paper range. No
    relative error against one end of the range (the old '+38 %' for mu = 0.415)."""
    r = ex.compare_range("Fig 15", "mu", "mu_range", (0.415, 0.419), (0.3, 0.5))
    assert r["range_status"] == "inside" and r["rel_diff"] is None
    assert r["paper_range_covered"] == pytest.approx(0.004 / 0.2)
    r = ex.compare_range("Fig 15", "mu", "mu_range", (0.25, 0.45), (0.3, 0.5))
    assert r["range_status"] == "partly outside" and r["below_paper_by"] == pytest.approx(0.05)
    assert "min 0.050 below" in ex.range_cell(r)
    r = ex.compare_range("Fig 15", "mu", "mu_range", (0.55, 0.6), (0.5, 0.3))
    assert r["range_status"] == "outside" and r["above_paper_by"] == pytest.approx(0.1)
    assert ex.row_cells(r)[4] == "0.300–0.500"
    assert ex.compare_range("Fig 15", "mu", "mu_range", (None, None), (0.3, 0.5))["range_status"] is None


def test_upshift_slipping_rows_count_only_transmitting_samples(upshift_run):
    """Table 3's 'slipping' rows count a clutch only while it slips AND transmits (|T_c| > 1 Nm),
    so an opened clutch slipping at 0 Nm does not dilute the error; they carry no paper value
    (the paper has none), while the whole-window rows do."""
    out, _, a = upshift_run
    run = ex.load_run(out)
    tr = run.truth
    win = ex.shift_window(tr["fw_phase"])
    n = 0
    for k in (1, 2):
        slip = np.abs(tr["w_ps"] - tr[f"w_c{k}"])[win.start:win.end]
        torque = np.abs(tr[f"T_c{k}"])[win.start:win.end]
        n += int(np.sum((slip > ex.SLIP_MIN_RAD_S) & (torque > ex.TRANSMIT_MIN_NM)))
        assert np.sum((slip > ex.SLIP_MIN_RAD_S) & (torque <= ex.TRANSMIT_MIN_NM)) > 0   # opened clutch exists
    assert a["brdct"]["samples_slipping"] == n
    rows = {(r["group"], r["key"]): r for r in a["comparison"]}
    assert rows[("brdct", "rms_error_slipping_Nm")]["paper"] is None
    assert rows[("brdct", "rms_error_Nm")]["paper"] is not None or ex.load_paper()[0] is None
