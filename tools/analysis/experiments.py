"""The paper's experiments (sec 3.3-3.4, Tables 3-4, Figs 15-20) computed from a bench run.

``analyse_run(out_dir, result)`` reads the recordings a ``brdct bench`` run left in ``out_dir``
(plant_truth.csv, firmware_signals.csv) and returns the figures of that scenario, each with the
paper's value beside it (``<key>_paper``) and a ``comparison`` list (simulation, paper, absolute
and relative difference) that the report and the demo print. It only measures: nothing here
tunes the plant or the firmware. Definitions (compression start, shift window, jerk filter,
settling time) are in the docstrings below and in docs/experiments.md.

``brdct experiments DIR [DIR ...]`` re-analyses existing run directories (updates result.json)
and prints the side-by-side tables; without a directory ``brdct experiments`` runs the demo set (tools.cli.demo).
"""
from __future__ import annotations

import json
import math
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.signal import butter, sosfiltfilt

from brdct_common.generated.dbc_values import Phase
from brdct_common.recording import read_signals

REPO_ROOT = Path(__file__).resolve().parents[2]
REPORTED_TOML = REPO_ROOT.parent / "shared" / "paper" / "reported.toml"

# DBC TCU_STATUS.Phase value table, from the generated module (brdct_common/generated/dbc_values.py)
PH_NEUTRAL, PH_LAUNCH, PH_ENGAGED, PH_PRESELECT, PH_TORQUE, PH_INERTIA, PH_LOCKUP, PH_FAULT, \
    PH_EXPERIMENT, PH_INIT = (int(Phase.NEUTRAL), int(Phase.LAUNCH), int(Phase.ENGAGED), int(Phase.PRESELECT),
                              int(Phase.TORQUE_PHASE), int(Phase.INERTIA_PHASE), int(Phase.LOCKUP),
                              int(Phase.FAULT_SAFE), int(Phase.EXPERIMENT), int(Phase.INIT))

# Analysis settings (explicit, documented in docs/experiments.md)
COMPRESSION_FRACTION = 0.05      # compression start: N above 5 % of the run's peak N ...
COMPRESSION_MIN_N = 50.0         # ... and above 50 N (contact without compression below)
SLIP_MIN_RAD_S = 1.0             # a clutch is "slipping" when |w_in - w_out| > 1 rad/s (~10 rpm)
TRANSMIT_MIN_NM = 1.0            # ... and "transmitting" when |T_c| (torque sensor) > 1 Nm: an opened
                                 # clutch slips at 0 Nm, where every model is trivially right
JERK_CUTOFF_HZ = 10.0            # zero-phase Butterworth low-pass on the wheel speed
JERK_ORDER = 4
# The zero-phase filter's end effects. sosfiltfilt's default pad is 27 samples (13.5 ms), much
# shorter than the 10 Hz filter's transient (~0.2 s): within 0.1 s of a record's end the jerk
# was the filter's start-up, not the drive line's (the flat launch: 19.0 m/s^3 in its last
# 0.1 s, ~2 in the wheel acceleration). So the record is padded with JERK_PAD_S of its odd
# extension (the trend continued through the end point), and maxima still leave out the last
# JERK_EDGE_S, where the extension's mirrored curvature remains (test_experiments: a 1.6 m/s^3
# shuffle cut mid-swing reads within 12 % up to there, 7x too high at the very end unpadded).
JERK_PAD_S = 3.0 / JERK_CUTOFF_HZ
JERK_EDGE_S = 1.0 / JERK_CUTOFF_HZ
SETTLING_FRACTION = 0.25         # Table 4's "25 % settling time"
SETTLING_TAIL_S = 0.2            # final value = mean drive torque over the last 0.2 s
COMFORT_JERK_M_PER_S3 = 18.0         # fallback when reported.toml is absent (Gillespie, paper [36])


# ------------------------------------------------------------------------------------------
# paper values
def load_paper(path: Path | None = None) -> tuple[dict | None, str]:
    """The paper's reported figures (../shared/paper/reported.toml) and a note.

    Returns (None, note) when the file is absent or unreadable; the analysis then carries
    ``None`` as every paper value and says why in ``paper_note``.
    """
    p = Path(path) if path is not None else REPORTED_TOML
    try:
        with open(p, "rb") as f:
            return tomllib.load(f), f"paper values from {p}"
    except FileNotFoundError:
        return None, f"paper values unavailable: {p} not found"
    except (OSError, tomllib.TOMLDecodeError) as exc:
        return None, f"paper values unavailable: {p}: {exc}"


def paper_key(key: str) -> str:
    """The key of ../shared/paper/reported.toml for one of our result keys: the paper file
    spells units ``_nm`` and ``_mps3``; our results spell them ``_Nm`` and ``_m_per_s3`` (``_nm``
    reads as nanometres)."""
    return key.replace("_Nm", "_nm").replace("_m_per_s3", "_mps3")


def _paper_get(paper: dict | None, *keys):
    """A value of the paper's reported figures by our key names (None where absent)."""
    node = paper
    keys = tuple(paper_key(k) for k in keys)
    for k in keys:
        if not isinstance(node, dict) or k not in node:
            return None
        node = node[k]
    return node


def compare(table: str, quantity: str, key: str, sim, paper_value, group: str = "") -> dict:
    """One comparison row: simulation, paper, sim - paper and (sim - paper)/|paper|."""
    row = {"table": table, "group": group, "quantity": quantity, "key": key,
           "sim": _num(sim), "paper": _num(paper_value), "abs_diff": None, "rel_diff": None}
    if row["sim"] is not None and row["paper"] is not None:
        row["abs_diff"] = row["sim"] - row["paper"]
        if row["paper"] != 0.0:
            row["rel_diff"] = row["abs_diff"] / abs(row["paper"])
    return row


def compare_range(table: str, quantity: str, key: str, sim_range, paper_range, group: str = "") -> dict:
    """One comparison row of a measured range [lo, hi] against a paper range [lo, hi].

    A paper range (e.g. mu in 0.3-0.5) is not a point: a relative error against one of its ends
    means nothing. The row says whether the measured range lies inside (``range_status``), by
    how much each end lies outside (distance to the nearer paper end, 0 inside) and which
    fraction of the paper range the measurement covers (``paper_range_covered``).
    """
    lo, hi = (_num(x) for x in (sim_range or (None, None)))
    plo, phi = (_num(x) for x in (paper_range or (None, None)))
    row = {"table": table, "group": group, "quantity": quantity, "key": key, "sim": None, "paper": None,
           "abs_diff": None, "rel_diff": None, "sim_range": [lo, hi], "paper_range": [plo, phi],
           "range_status": None, "below_paper_by": None, "above_paper_by": None,
           "paper_range_covered": None}
    if None in (lo, hi, plo, phi):
        return row
    plo, phi = min(plo, phi), max(plo, phi)       # G_inv's range is quoted high to low
    row["paper_range"] = [plo, phi]
    below = max(0.0, plo - lo)
    above = max(0.0, hi - phi)
    row["below_paper_by"], row["above_paper_by"] = below, above
    overlap = max(0.0, min(hi, phi) - max(lo, plo))
    row["paper_range_covered"] = overlap / (phi - plo) if phi > plo else None
    if below == 0.0 and above == 0.0:
        row["range_status"] = "inside"
    elif hi < plo or lo > phi:
        row["range_status"] = "outside"
    else:
        row["range_status"] = "partly outside"
    return row


def range_cell(row: dict) -> str:
    """The difference column of a range row: inside, or the distance of each end outside."""
    status = row.get("range_status")
    if status is None:
        return "-"
    parts = []
    if row["below_paper_by"]:
        parts.append(f"min {_fmt(row['below_paper_by'])} below")
    if row["above_paper_by"]:
        parts.append(f"max {_fmt(row['above_paper_by'])} above")
    cov = row.get("paper_range_covered")
    cover = f"; covers {100 * cov:.0f} % of the paper range" if cov is not None else ""
    return (status + (": " + ", ".join(parts) if parts else "") + cover)


def _num(x):
    if x is None:
        return None
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    x = float(x)
    return x if math.isfinite(x) else None


# ------------------------------------------------------------------------------------------
# run data and phase windows
@dataclass
class RunData:
    truth: dict                  # plant_truth.csv columns (numpy arrays)
    firmware: dict | None        # firmware_signals.csv columns, or None


def load_run(out_dir: Path) -> RunData:
    """Read plant_truth.csv (required) and firmware_signals.csv (optional) of a run."""
    out_dir = Path(out_dir)
    truth_path = out_dir / "plant_truth.csv"
    if not truth_path.exists():
        raise FileNotFoundError(f"{truth_path}: no plant truth recording in the run directory")
    truth = read_signals(truth_path)
    if truth["time_s"].size < 4:
        raise ValueError(f"{truth_path}: only {truth['time_s'].size} rows recorded")
    fw_path = out_dir / "firmware_signals.csv"
    fw = read_signals(fw_path) if fw_path.exists() else None
    return RunData(truth, fw)


def phase_segments(phase: np.ndarray) -> list[tuple[int, int, int]]:
    """Runs of equal phase code as (code, first index, last index + 1)."""
    code = np.rint(phase).astype(int)
    if code.size == 0:
        return []
    edges = np.flatnonzero(np.diff(code)) + 1
    starts = np.concatenate(([0], edges))
    ends = np.concatenate((edges, [code.size]))
    return [(int(code[s]), int(s), int(e)) for s, e in zip(starts, ends)]


@dataclass
class ShiftWindow:
    """Index ranges of the up-shift phases in the truth recording (half-open [i0, i1))."""
    start: int                   # first TORQUE_PHASE sample
    end: int                     # end of the LOCKUP after the inertia phase (or of the data)
    torque: tuple[int, int]
    inertia: tuple[int, int] | None
    lockup: tuple[int, int] | None


def shift_window(phase: np.ndarray) -> ShiftWindow | None:
    """The shift window: from the first TORQUE_PHASE sample until the end of the LOCKUP phase
    that follows it (the firmware's phase as the plant decoded it from TCU_STATUS).

    If the recording ends before lock-up ends, the window ends with the recording. Returns
    None when no torque phase was recorded.
    """
    segs = phase_segments(phase)
    first = next((k for k, s in enumerate(segs) if s[0] == PH_TORQUE), None)
    if first is None:
        return None
    torque = (segs[first][1], segs[first][2])
    inertia = lockup = None
    end = segs[-1][2]
    for code, s, e in segs[first + 1:]:
        if code == PH_INERTIA and inertia is None:
            inertia = (s, e)
        elif code == PH_LOCKUP and lockup is None:
            lockup = (s, e)
            end = e
            break
        elif code in (PH_ENGAGED, PH_FAULT, PH_NEUTRAL):
            end = s
            break
    return ShiftWindow(torque[0], end, torque, inertia, lockup)


# ------------------------------------------------------------------------------------------
# comfort figures
def jerk_edge_index(t: np.ndarray, edge_s: float = JERK_EDGE_S) -> int:
    """End index (exclusive) of the samples at least ``edge_s`` [s] before the record's last one:
    ``jerk[i0:jerk_edge_index(t)]`` leaves out the filter's end effect (JERK_EDGE_S)."""
    t = np.asarray(t, float)
    if t.size == 0:
        return 0
    return int(np.searchsorted(t, t[-1] - edge_s, side="right"))


def peak_jerk(t: np.ndarray, jerk: np.ndarray, i0: int) -> tuple[float, int]:
    """max |jerk| [m/s^3] from sample ``i0`` up to the filter's end effect (jerk_edge_index; at
    least sample i0 itself) and the index of that maximum: every max-jerk figure's window."""
    i1 = max(i0 + 1, jerk_edge_index(t))
    aj = np.abs(np.asarray(jerk)[i0:i1])
    m = int(np.argmax(aj))
    return float(aj[m]), i0 + m


def vehicle_jerk(t: np.ndarray, w_wheel: np.ndarray, wheel_radius_m: float,
                 cutoff_hz: float | None = JERK_CUTOFF_HZ, order: int = JERK_ORDER
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Vehicle acceleration a = r_w dw_v/dt [m/s^2] and jerk da/dt [m/s^3] from the wheel speed.

    The wheel speed w_v [rad/s] is first low-passed with a zero-phase Butterworth filter
    (scipy sosfiltfilt, ``order`` per pass, ``cutoff_hz``; None = unfiltered; the ends padded
    with JERK_PAD_S of odd extension, see JERK_EDGE_S for what remains there), then
    differentiated twice with second-order central differences (numpy.gradient). Why filter:
    differentiating twice multiplies a component at f by (2 pi f)^2, so the stick/slip torque
    steps and the actuator mode (~25 Hz) would dominate an unfiltered jerk through the 0.5 ms
    sampling, not through anything a passenger feels; longitudinal shift-shock evaluation looks
    at the drive-line shuffle band (2-6 Hz here). 10 Hz with 4th order, applied forwards and
    backwards, passes the 5.9 Hz shuffle mode at 98.5 % amplitude, has no phase lag (jerk peaks
    stay where the torque events are) and removes > 99 % at 25 Hz.
    """
    t = np.asarray(t, float)
    w = np.asarray(w_wheel, float)
    if t.size < 3:
        raise ValueError(f"vehicle_jerk: need at least 3 samples, got {t.size}")
    if cutoff_hz is not None:
        dt = float(np.median(np.diff(t)))
        fs = 1.0 / dt
        if cutoff_hz >= 0.5 * fs:
            raise ValueError(f"vehicle_jerk: cutoff {cutoff_hz} Hz not below Nyquist {0.5 * fs} Hz")
        sos = butter(order, cutoff_hz, btype="low", fs=fs, output="sos")
        w = sosfiltfilt(sos, w, padtype="odd", padlen=min(t.size - 1, int(round(JERK_PAD_S * fs))))
    accel = wheel_radius_m * np.gradient(w, t)
    jerk = np.gradient(accel, t)
    return accel, jerk


def settling_time(t: np.ndarray, y: np.ndarray, t0: float, fraction: float = SETTLING_FRACTION,
                  tail_s: float = SETTLING_TAIL_S) -> dict:
    """Settling time of an oscillation to ``fraction`` of its peak deviation (Table 4 "25 %").

    Definition (the paper gives none): the final value y_f is the mean of y over the last
    ``tail_s`` seconds of the recording; the deviation is e(t) = y(t) - y_f; its peak is
    P = max |e| over t >= t0. The settling time is t_s - t0 where t_s is the last sample with
    |e| > fraction * P, i.e. from t_s on the envelope |e| stays within fraction * P until the
    end of the recording. ``censored`` is True when t_s falls inside the final-value window
    (the recording ended before the oscillation could be seen to stay settled), in which case
    the value is a lower bound.

    Returns {"settling_s", "censored", "final_value", "peak_deviation", "t_settled_s"}.
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    after = t >= t0
    if not np.any(after):
        raise ValueError(f"settling_time: t0 = {t0} s is after the end of the recording ({t[-1]} s)")
    tail = t >= t[-1] - tail_s
    y_f = float(np.mean(y[tail]))
    e = np.abs(y[after] - y_f)
    peak = float(np.max(e))
    ta = t[after]
    outside = np.flatnonzero(e > fraction * peak)
    t_s = float(ta[outside[-1]]) if outside.size else float(ta[0])
    return {"settling_s": t_s - t0, "censored": bool(t_s >= t[-1] - tail_s),
            "final_value": y_f, "peak_deviation": peak, "t_settled_s": t_s}


def error_stats(true: np.ndarray, est: np.ndarray, mask: np.ndarray | None = None) -> dict:
    """RMS and maximum absolute error of ``est`` against ``true`` over ``mask`` [same unit]."""
    true = np.asarray(true, float)
    est = np.asarray(est, float)
    m = np.ones(true.shape, bool) if mask is None else np.asarray(mask, bool)
    m = m & np.isfinite(true) & np.isfinite(est)
    if not np.any(m):
        return {"rms": None, "max": None, "n": 0}
    e = est[m] - true[m]
    return {"rms": float(np.sqrt(np.mean(e * e))), "max": float(np.max(np.abs(e))), "n": int(m.sum())}


# ------------------------------------------------------------------------------------------
# bench parameters (analysis may use plant_sim: it is the bench's own model)
def _bench(variant: str):
    """(params, pack model, note) for a variant's shipped bench parameter file."""
    from plant_sim.clutch_pack import make_pack
    from plant_sim.params import load_variant
    params = load_variant(variant)
    return params, make_pack(params), f"{params.source} (sha256 {params.sha256[:12]})"


def compression_start(N: np.ndarray, fraction: float = COMPRESSION_FRACTION,
                      minimum_n: float = COMPRESSION_MIN_N) -> tuple[int | None, float]:
    """(index, threshold [N]): first sample where the normal force N exceeds the threshold
    max(minimum_n, fraction * max N).

    Sec 3.3.1: at first contact the disk touches "without compression" and mu = T_c/(R_c N)
    is not measurable (N ~ 0); the paper measures from the start of compression. Samples
    after it are used only while N stays above the threshold.
    """
    N = np.asarray(N, float)
    if N.size == 0 or not np.any(np.isfinite(N)):
        return None, math.nan
    threshold = max(minimum_n, fraction * float(np.nanmax(N)))
    idx = np.flatnonzero(N > threshold)
    return (int(idx[0]) if idx.size else None), threshold


def _range(x: np.ndarray) -> tuple[float | None, float | None]:
    x = x[np.isfinite(x)]
    return (float(np.min(x)), float(np.max(x))) if x.size else (None, None)


def _rel_err(a: np.ndarray, b: np.ndarray) -> tuple[float | None, float | None]:
    ok = np.isfinite(a) & np.isfinite(b) & (np.abs(b) > 0)
    if not np.any(ok):
        return None, None
    r = np.abs(a[ok] - b[ok]) / np.abs(b[ok])
    return float(np.mean(r)), float(np.max(r))


def launch_measurement(run: RunData, pack, direction: int) -> dict:
    """Eqs 14, 33 (direction +1, G) and the eq 12 form (direction -1, G_inv) on a launch run.

    From compression start while clutch 1 slips and the firmware is in EXPERIMENT:
      mu = |T_c1| / (R_c N), the verification torque sensor (truth T_c1) and the normal force
        (truth N1; the same N the cushion model gives from the actuator position - the
        recorded x1 is rounded, so N recomputed from it differs by the few N reported as
        N_position_model_max_dev_N);
      gain by position and mu (left side of eq 33; eq 12 form for backward):
        G = A(theta) / (R_b tan(alpha) - mu R_c),  G_inv = A(theta) / (R_b tan(alpha) + mu R_c),
        A = R_b tan(alpha) + L(theta) R_a;
      gain by force and position (right side of eq 33):
        G = (N + G_s F_s) / F_a,  G_inv = (N + G_s,inv F_s) / F_a,
        with F_a = force_sensor_lever * F_meas (the actuator-output force sensor).
    Returns arrays (time, mu, gain_pos_mu, gain_force, mu_est) over the window.
    """
    tr = run.truth
    p = pack.p
    theta = tr["x1"] / p.release_travel_per_rad
    N = tr["N1"]
    N_model = np.array([pack.normal_force(float(x)) for x in tr["x1"]])
    slip = np.abs(tr["w_ps"] - tr["w_c1"])
    i0, threshold = compression_start(N)
    ok = np.zeros(N.size, bool)
    if i0 is not None:
        ok[i0:] = True
    ok &= N > threshold
    ok &= slip > SLIP_MIN_RAD_S
    ok &= np.abs(tr["fw_phase"] - PH_EXPERIMENT) < 0.5
    mu = np.abs(tr["T_c1"][ok]) / (p.R_c * N[ok])
    th = theta[ok]
    A = pack.rb_tan + (p.lever_L0 + p.lever_L_slope * th) * p.R_a
    beta = p.beta_max + (p.beta_min - p.beta_max) / p.theta_max * th
    B = p.R_s * np.sin(beta) + pack.rb_tan * np.cos(beta)
    F_s = p.spring_preload + p.spring_rate * th
    den = pack.rb_tan - mu * p.R_c if direction > 0 else pack.rb_tan + mu * p.R_c
    with np.errstate(divide="ignore", invalid="ignore"):
        gain_pos = np.where(den > 0, A / den, np.nan)
        gs = np.where(den > 0, B / den, np.nan)
        f_a = p.force_sensor_lever * tr["F1_meas"][ok]
        gain_force = np.where(f_a > 0, (N[ok] + gs * F_s) / f_a, np.nan)
    return {"t": tr["time_s"][ok], "mu": mu, "gain_pos_mu": gain_pos, "gain_force": gain_force, "theta": th,
            "mu_est": tr["mu1_est"][ok], "N": N[ok], "i0": i0,
            "t_compression_s": float(tr["time_s"][i0]) if i0 is not None else None,
            "N_model_max_dev": float(np.max(np.abs(N_model - N)[ok])) if np.any(ok) else None}


def analyse_launch(run: RunData, variant: str, paper: dict | None, direction: int) -> tuple[dict, dict]:
    """Sec 3.3.1 (direction +1: mu, G) / 3.3.2 (direction -1: mu, G_inv) figures of a run and
    the series behind them. G_inv < G is shown against eq 9 at the measured mu within the run;
    against a forward run's measured G only in an explicit comparison (:func:`compare_runs`)."""
    params, pack, param_note = _bench(variant)
    out: dict = {"parameters": param_note}
    section = "launch_forward" if direction > 0 else "launch_backward"
    table = "Fig 15" if direction > 0 else "Figs 16-17"
    mu_range_paper = _paper_get(paper, section, "mu_range") or [None, None]
    if variant != "brdct":
        out["note"] = "conventional pack: G = G_s = 1 by eq 10; only mu is measured"
    m = launch_measurement(run, pack, direction) if variant == "brdct" else None
    if m is None:
        tr = run.truth
        i0, threshold = compression_start(tr["N1"])
        ok = np.zeros(tr["N1"].size, bool)
        if i0 is not None:
            ok[i0:] = True
        ok &= tr["N1"] > threshold
        ok &= np.abs(tr["w_ps"] - tr["w_c1"]) > SLIP_MIN_RAD_S
        mu = np.abs(tr["T_c1"][ok]) / (params.pack.R_c * tr["N1"][ok])
        m = {"mu": mu, "mu_est": tr["mu1_est"][ok], "t_compression_s":
             float(tr["time_s"][i0]) if i0 is not None else None}
    out["compression_start_s"] = m["t_compression_s"]
    out["samples"] = int(m["mu"].size)
    out["mu_min"], out["mu_max"] = _range(m["mu"])
    out["mu_min_paper"], out["mu_max_paper"] = mu_range_paper
    est = m["mu_est"]
    valid = est > 0
    if np.any(valid):
        d = est[valid] - m["mu"][valid]
        out["mu_est_mean_abs_error"] = float(np.mean(np.abs(d)))
        out["mu_est_max_abs_error"] = float(np.max(np.abs(d)))
        out["mu_est_mean_bias"] = float(np.mean(d))
    else:
        out["mu_est_mean_abs_error"] = out["mu_est_max_abs_error"] = out["mu_est_mean_bias"] = None
    rows = [compare_range(table, "mu over the ramp", "mu_range", (out["mu_min"], out["mu_max"]),
                          mu_range_paper)]
    if variant == "brdct":
        p_ = pack.p
        g = "G" if direction > 0 else "G_inv"
        g_range = _paper_get(paper, section, f"{g}_range") or [None, None]
        lo, hi = sorted(g_range) if None not in g_range else g_range
        out[f"{g}_min"], out[f"{g}_max"] = _range(m["gain_pos_mu"])
        out[f"{g}_force_min"], out[f"{g}_force_max"] = _range(m["gain_force"])
        out[f"{g}_min_paper"], out[f"{g}_max_paper"] = lo, hi
        mean_rel, max_rel = _rel_err(m["gain_force"], m["gain_pos_mu"])
        out[f"{g}_rel_error_mean"], out[f"{g}_rel_error_max"] = mean_rel, max_rel
        # eq 33 evaluated both ways (force+position vs position+mu), relative to the latter
        out["eq33_two_way_rel_error_mean"], out["eq33_two_way_rel_error_max"] = mean_rel, max_rel
        out["N_position_model_max_dev_N"] = m["N_model_max_dev"]
        if lo is not None and out[f"{g}_min"] is not None:
            out[f"{g}_inside_paper_range"] = bool(lo <= out[f"{g}_min"] and out[f"{g}_max"] <= hi)
        rows.append(compare_range(table, f"{g} over the ramp (position+mu, eq 33 left)", f"{g}_range",
                                  (out[f"{g}_min"], out[f"{g}_max"]), (lo, hi)))
        rows.append(compare_range(table, f"{g} over the ramp (force+position, eq 33 right)",
                                  f"{g}_force_range", (out[f"{g}_force_min"], out[f"{g}_force_max"]), (lo, hi)))
        if direction < 0:
            # G by eq 9 at the same measured mu and theta, sample by sample: same numerator A,
            # so G = G_inv * (R_b tan(alpha) + mu R_c) / (R_b tan(alpha) - mu R_c)
            den_fwd = pack.rb_tan - m["mu"] * p_.R_c
            g_same = np.where(den_fwd > 0, m["gain_pos_mu"] * (pack.rb_tan + m["mu"] * p_.R_c)
                              / np.where(den_fwd > 0, den_fwd, 1.0), np.inf)  # inf: self-locking
            out["G_eq9_at_measured_mu_min"], out["G_eq9_at_measured_mu_max"] = _range(g_same)
            out["G_inv_below_G_eq9"] = bool(np.all(m["gain_pos_mu"] < g_same)) if g_same.size else None
    out["comparison"] = rows
    series = {"t": m.get("t"), "mu": m["mu"], "mu_est": m["mu_est"], "theta": m.get("theta"),
              "gain_pos_mu": m.get("gain_pos_mu"), "gain_force": m.get("gain_force")}
    return out, series


def _slip(tr: dict, k: int) -> np.ndarray:
    return tr["w_ps"] - tr["w_c1" if k == 1 else "w_c2"]


def analyse_upshift(run: RunData, variant: str, paper: dict | None) -> tuple[dict, dict]:
    """Sec 3.3.3 / Table 3: torque of each clutch by eq 15 (mu-free) and eq 34 (conventional)
    against the true clutch torque over the shift window, plus inertia-phase figures.

    Per model: errors e_k = T_k,est - T_c,k of both clutches k = 1, 2 over every sample of the
    shift window (torque-phase start until lock-up end, :func:`shift_window`);
    rms_error_Nm = sqrt(mean(e^2)) over the pooled samples of both clutches, max_error_Nm =
    max |e|. Eq 34 (mu R_c N) is the torque of a *slipping* clutch; on a stuck clutch it is the
    capacity, above the transmitted torque by the clamp margin. The ``*_slipping_Nm`` figures
    repeat the statistics over the window samples in which the clutch slips and transmits
    (|w_ps - w_ck| > SLIP_MIN_RAD_S and |T_ck| > TRANSMIT_MIN_NM) to separate that effect from
    model error; the paper has no such figure, so they carry no paper value. The facing
    temperature at the shift start is reported from the plant truth (``disk_temp_at_shift_C``).
    """
    tr = run.truth
    t = tr["time_s"]
    win = shift_window(tr["fw_phase"])
    out: dict = {}
    if win is None:
        out["note"] = "no TORQUE_PHASE in the recording: no shift window"
        return out, {}
    sel = np.zeros(t.size, bool)
    sel[win.start:win.end] = True
    out["shift_window_s"] = [float(t[win.start]), float(t[min(win.end, t.size - 1)])]
    out["disk_temp_at_shift_C"] = {f"clutch{k}": float(tr[f"temp{k}"][win.start])
                                   for k in (1, 2) if f"temp{k}" in tr}
    models = {"brdct": ("T1_est_mufree", "T2_est_mufree"), "conventional": ("T1_est_conv", "T2_est_conv")}
    for model, (c1, c2) in models.items():
        stats = {}
        pooled_true, pooled_est, pooled_true_all, pooled_est_all = [], [], [], []
        for k, col in ((1, c1), (2, c2)):
            true_col = tr[f"T_c{k}"]
            slipping = sel & (np.abs(_slip(tr, k)) > SLIP_MIN_RAD_S) & (np.abs(true_col) > TRANSMIT_MIN_NM)
            s = error_stats(true_col, tr[col], sel)
            stats[f"clutch{k}_rms_error_Nm"], stats[f"clutch{k}_max_error_Nm"] = s["rms"], s["max"]
            s = error_stats(true_col, tr[col], slipping)
            stats[f"clutch{k}_rms_error_slipping_Nm"] = s["rms"]
            pooled_true.append(true_col[slipping]); pooled_est.append(tr[col][slipping])
            pooled_true_all.append(true_col[sel]); pooled_est_all.append(tr[col][sel])
        s = error_stats(np.concatenate(pooled_true), np.concatenate(pooled_est))
        a = error_stats(np.concatenate(pooled_true_all), np.concatenate(pooled_est_all))
        stats.update(rms_error_Nm=a["rms"], max_error_Nm=a["max"], samples=a["n"],
                     rms_error_slipping_Nm=s["rms"], max_error_slipping_Nm=s["max"],
                     samples_slipping=s["n"])
        for key in ("rms_error_Nm", "max_error_Nm"):
            stats[f"{key}_paper"] = _paper_get(paper, "upshift_validation", model, key)
        out[model] = stats
    if variant != "brdct":
        out["note"] = ("conventional bench: the mu-free observer (eq 15) assumes the ball-ramp "
                       "pack; its figures here are not meaningful")
    rows = []
    for model in models:
        for key, q in (("rms_error_Nm", "RMS error [Nm]"), ("max_error_Nm", "Maximum error [Nm]")):
            rows.append(compare("Table 3", q, key, out[model][key], out[model][f"{key}_paper"], model))
    for model in models:
        # the paper gives whole-window figures only: no paper value beside these rows
        for key, q in (("rms_error_slipping_Nm", "RMS error, slipping and transmitting samples [Nm]"),
                       ("max_error_slipping_Nm", "Maximum error, slipping and transmitting samples [Nm]")):
            rows.append(compare("Table 3", q, key, out[model][key], None, model))
    # relative reduction of the RMS error, mu-free vs conventional (paper: 48 %)
    rb, rc = out["brdct"]["rms_error_Nm"], out["conventional"]["rms_error_Nm"]
    out["rms_reduction"] = (1.0 - rb / rc) if (rb is not None and rc) else None
    pb, pc = (_paper_get(paper, "upshift_validation", m, "rms_error_Nm") for m in models)
    out["rms_reduction_paper"] = (1.0 - pb / pc) if (pb is not None and pc) else None
    rows.append(compare("Table 3", "RMS error reduction mu-free vs conv. [-]", "rms_reduction",
                        out["rms_reduction"], out["rms_reduction_paper"]))
    out["comparison"] = rows
    # inertia phase
    params, _, param_note = _bench(variant)
    out["parameters"] = param_note
    r_w = params.drivetrain.wheel_radius
    _, jerk = vehicle_jerk(t, tr["w_v"], r_w)
    ip: dict = {"duration_s": None}
    if win.inertia is not None:
        i0, i1 = win.inertia
        ip["duration_s"] = float(t[min(i1, t.size - 1)] - t[i0])
        if run.firmware is not None and "ref_Td" in run.firmware:
            fw = run.firmware
            ref = np.interp(t[i0:i1], fw["time_s"], fw["ref_Td"])
            s = error_stats(ref, tr["T_d"][i0:i1])
            ip["drive_torque_rms_error_Nm"], ip["drive_torque_max_error_Nm"] = s["rms"], s["max"]
            ref_slip = np.interp(t[i0:i1], fw["time_s"], fw["ref_slip"])
            s = error_stats(ref_slip, _slip(tr, 2)[i0:i1])
            ip["slip_rms_error_rad_s"], ip["slip_max_error_rad_s"] = s["rms"], s["max"]
            est = np.interp(t[i0:i1], fw["time_s"], fw["Td_est"])
            s = error_stats(tr["T_d"][i0:i1], est)
            ip["drive_torque_estimate_rms_error_Nm"] = s["rms"]
        else:
            ip["note"] = "no firmware_signals.csv with ref_Td: drive-torque reference unavailable"
    out["inertia_phase"] = ip
    out["max_jerk_shift_m_per_s3"] = float(np.max(np.abs(jerk[win.start:win.end])))
    series = {"jerk": jerk, "window": (win.start, win.end)}
    return out, series


def _tieup_protocol(out_dir: Path | None, result: dict | None, variant: str) -> dict:
    """The tie-up protocol that was actually run: the firmware's ``tieup_protocol`` event in
    firmware_events.jsonl (what the TCU latched and ran), cross-checked against the settings the
    plant's scenario sent (plant_summary ``settings``, recorded by the launcher in result.json).
    Recordings from before the protocol existed carry neither: then the keys say "unknown"."""
    fw_ev = None
    if out_dir is not None:
        p = Path(out_dir) / "firmware_events.jsonl"
        try:
            for line in p.read_text().splitlines():
                ev = json.loads(line)
                if ev.get("event") == "tieup_protocol":
                    fw_ev = ev
                    break
        except (OSError, ValueError):
            fw_ev = None
    settings = ((result or {}).get("plant") or {}).get("settings") or {}
    out: dict = {}
    if fw_ev is not None:
        for k in ("protocol", "mu_error_on", "mu_model_error", "offgoing_estimate", "offgoing_hold",
                  "oncoming_model", "offgoing_model", "torque_zero_Nm"):
            out[k if k != "protocol" else "tieup_protocol"] = fw_ev.get(k)
        out["protocol_source"] = "firmware_events.jsonl (tieup_protocol event)"
    else:
        out.update(tieup_protocol=settings.get("tieup_protocol", "unknown"), mu_error_on="unknown",
                   mu_model_error=settings.get("mu_model_error"), offgoing_estimate="unknown",
                   offgoing_hold="unknown")
        out["protocol_source"] = ("plant scenario settings only (no tieup_protocol event in "
                                  "firmware_events.jsonl)") if settings else "not recorded"
    if settings:
        out["scenario_tieup_protocol"] = settings.get("tieup_protocol")
        out["scenario_mu_model_error"] = settings.get("mu_model_error")
        if fw_ev is not None:
            sent_err = settings.get("mu_model_error")
            out["protocol_consistent"] = (settings.get("tieup_protocol") == fw_ev.get("protocol")
                                          and sent_err is not None and fw_ev.get("mu_model_error") is not None
                                          and abs(sent_err - fw_ev["mu_model_error"]) <= 1e-3)  # DBC 0.001
    return out


def _first(mask: np.ndarray, i0: int) -> int | None:
    """First index >= i0 where mask is True, else None."""
    k = np.flatnonzero(mask[i0:])
    return int(i0 + k[0]) if k.size else None


def _tieup_timing(run: RunData, win: ShiftWindow) -> dict:
    """Release timing and the off-going clutch's capacities (sec 3.2, Fig 6); docs/experiments.md."""
    tr = run.truth
    t = tr["time_s"]
    i0, i1 = win.torque
    T1 = tr["T_c1"]
    out: dict = {}
    iz = _first(T1 <= 0.0, i0)
    out["offgoing_true_zero_crossing_s"] = float(t[iz]) if iz is not None else None
    fw = run.firmware
    t_rel = t_est = None
    if fw is not None and "role1" in fw:
        ft = fw["time_s"]
        j0 = int(np.searchsorted(ft, t[i0]))
        jr = _first(np.rint(fw["role1"]) == 5, j0)               # ClutchRole.RELEASE_OPEN_LOOP
        t_rel = float(ft[jr]) if jr is not None else None
        je = _first(fw["T1_est"] <= 0.0, j0) if "T1_est" in fw else None
        t_est = float(ft[je]) if je is not None else None
        if iz is not None and "T1_est" in fw:
            jz = min(int(np.searchsorted(ft, t[iz])), ft.size - 1)
            out["offgoing_estimate_at_true_zero_Nm"] = float(fw["T1_est"][jz])
    else:
        out["timing_note"] = "no firmware_signals.csv with role1: release instant unavailable"
    out["offgoing_estimate_zero_crossing_s"] = t_est
    out["offgoing_release_s"] = t_rel
    if iz is not None:
        out["estimate_zero_crossing_delay_ms"] = 1e3 * (t_est - t[iz]) if t_est is not None else None
        out["release_delay_ms"] = 1e3 * (t_rel - t[iz]) if t_rel is not None else None
        islip = _first((tr["stuck1"] < 0.5) & (T1 < 0.0), iz) if "stuck1" in tr else None
        out["offgoing_slip_onset_s"] = float(t[islip]) if islip is not None else None
        if islip is not None and t_rel is not None:
            out["slip_onset_after_release_ms"] = 1e3 * (t[islip] - t_rel)
    if all(c in tr for c in ("cap1_pos", "cap1_neg", "cap1_clamp")):
        # the held clamp at torque-phase start (before the exchange) and at the true zero crossing
        for tag, k in (("at_torque_phase_start", i0), ("at_zero_crossing", iz)):
            if k is None:
                continue
            pos, neg, clamp = (float(tr[c][k]) for c in ("cap1_pos", "cap1_neg", "cap1_clamp"))
            out[f"offgoing_capacity_pos_{tag}_Nm"] = pos
            out[f"offgoing_capacity_neg_{tag}_Nm"] = neg
            out[f"offgoing_capacity_clamp_{tag}_Nm"] = clamp
            out[f"offgoing_neg_to_pos_capacity_ratio_{tag}"] = neg / pos if pos > 0.0 and math.isfinite(pos) else None
            out[f"offgoing_neg_to_clamp_capacity_ratio_{tag}"] = neg / clamp if clamp > 0.0 else None
    else:
        out["capacity_note"] = "plant_truth.csv has no cap1_* columns (older recording)"
    return out


def analyse_tieup(run: RunData, variant: str, paper: dict | None, out_dir: Path | None = None,
                  result: dict | None = None) -> tuple[dict, dict]:
    """Sec 3.4 / Table 4 figures of one tie-up run (one bench variant).

    peak_negative_torque_Nm: -min(T_c1) over the shift window (magnitude of the most negative
      off-going clutch torque; 0 if T_c1 never goes negative);
    torque_phase_s: duration of the firmware's TORQUE_PHASE (4);
    max_jerk_m_per_s3: max |jerk| from the torque-phase start to the end of the recording (jerk
      by :func:`vehicle_jerk`); also without the filter (max_jerk_unfiltered_m_per_s3);
    settling_25_s: :func:`settling_time` of the drive torque T_d from the torque-phase start.

    The protocol that ran (:func:`_tieup_protocol`: tieup_protocol, mu_error_on, mu_model_error,
    offgoing_estimate, offgoing_hold) and the release timing and capacities
    (:func:`_tieup_timing`): offgoing_true_zero_crossing_s (first T_c1 <= 0 in the torque
    phase), offgoing_estimate_zero_crossing_s (first firmware T1_est <= 0),
    offgoing_release_s (first tick of role RELEASE_OPEN_LOOP), release_delay_ms and
    estimate_zero_crossing_delay_ms (against the true crossing), offgoing_slip_onset_s (first
    slipping sample with T_c1 < 0), and the off-going clutch's maximum transmissible torque
    in both directions at the held actuator force (plant truth cap1_*), at torque-phase start
    and at the true zero crossing, with the ratios negative/positive and negative/clamp.
    """
    tr = run.truth
    t = tr["time_s"]
    win = shift_window(tr["fw_phase"])
    if win is None:
        return {"note": "no TORQUE_PHASE in the recording"}, {}
    params, _, param_note = _bench(variant)
    r_w = params.drivetrain.wheel_radius
    _, jerk = vehicle_jerk(t, tr["w_v"], r_w)
    _, jerk_raw = vehicle_jerk(t, tr["w_v"], r_w, cutoff_hz=None)
    t0 = float(t[win.start])
    i_end = min(win.torque[1], t.size - 1)
    st = settling_time(t, tr["T_d"], t0)
    m = {"peak_negative_torque_Nm": max(0.0, -float(np.min(tr["T_c1"][win.start:win.end]))),
         "torque_phase_s": float(t[i_end] - t[win.torque[0]]),
         "max_jerk_m_per_s3": peak_jerk(t, jerk, win.start)[0],
         "settling_25_s": st["settling_s"],
         "settling_25_censored": st["censored"],
         "drive_torque_final_Nm": st["final_value"],
         "drive_torque_peak_deviation_Nm": st["peak_deviation"],
         "max_jerk_unfiltered_m_per_s3": float(np.max(np.abs(jerk_raw[win.start:]))),
         "record_after_shift_s": float(t[-1] - t[min(win.end, t.size - 1)])}
    m.update(_tieup_protocol(out_dir, result, variant))
    m.update(_tieup_timing(run, win))
    comfort = _paper_get(paper, "tieup", "comfort_jerk_limit_m_per_s3") or COMFORT_JERK_M_PER_S3
    m["comfort_jerk_limit_m_per_s3"] = comfort
    m["jerk_over_comfort_limit"] = m["max_jerk_m_per_s3"] / comfort
    for key in ("peak_negative_torque_Nm", "torque_phase_s", "max_jerk_m_per_s3", "settling_25_s"):
        m[f"{key}_paper"] = _paper_get(paper, "tieup", variant, key)
    out = {variant: m, "parameters": param_note, "shift_window_s": [t0, float(t[min(win.end, t.size - 1)])]}
    # the protocol is named at the top of the analysis too (what a reader checks first)
    out.update({k: m.get(k) for k in ("tieup_protocol", "mu_error_on", "mu_model_error",
                                      "offgoing_estimate", "offgoing_hold")})
    out["comparison"] = tieup_rows(variant, m)
    return out, {"jerk": jerk, "window": (win.start, win.end), "settling": st}


TIEUP_QUANTITIES = (("peak_negative_torque_Nm", "Peak negative clutch-1 torque [Nm]"),
                    ("torque_phase_s", "Torque phase duration [s]"),
                    ("max_jerk_m_per_s3", "Maximum jerk [m/s^3]"),
                    ("settling_25_s", "25 % settling time [s]"),
                    ("release_delay_ms", "Off-going release after its true zero crossing [ms]"),
                    ("offgoing_neg_to_clamp_capacity_ratio_at_zero_crossing",
                     "Off-going negative capacity / clamp capacity at zero crossing [-]"))


def tieup_rows(variant: str, m: dict) -> list[dict]:
    """Table 4 comparison rows of one variant's tie-up figures (the paper has no release-delay
    or capacity figures: those rows carry no paper value). The group names the protocol."""
    proto = m.get("tieup_protocol")
    group = variant if proto in (None, "paper") else f"{variant} ({proto} protocol)"
    return [compare("Table 4", q, k, m.get(k), m.get(f"{k}_paper"), group) for k, q in TIEUP_QUANTITIES]


TIEUP_REDUCTIONS = (("peak_negative_torque_Nm", "Peak negative torque reduction BR-DCT vs conv. [-]"),
                    ("max_jerk_m_per_s3", "Maximum jerk reduction BR-DCT vs conv. [-]"),
                    ("settling_25_s", "25 % settling time reduction BR-DCT vs conv. [-]"))
PROTOCOL_KEYS = ("tieup_protocol", "mu_error_on", "mu_model_error", "offgoing_hold")


def compare_runs(a: tuple[str, dict], b: tuple[str, dict], paper: dict | None = None) -> dict:
    """An explicit comparison of two analysed runs, each given as (name, analysis).

    - two tie-up runs, one per variant: Table 4 side by side and the BR-DCT's reductions
      (1 - BR-DCT / conventional) against the paper's; the runs must share the protocol
      (``PROTOCOL_KEYS``), else ``protocol_mismatch`` lists the keys that differ;
    - a forward and a backward launch run: G_inv < G across the two runs (the backward run's
      largest G_inv against the forward run's smallest G, sec 3.3.2 / Fig 17);
    - anything else: both runs' comparison rows, grouped by run name.
    Nothing is read from disk here: the caller names both runs.
    """
    (name_a, an_a), (name_b, an_b) = a, b
    out: dict = {"runs": [name_a, name_b], "kind": "generic", "comparison": []}
    scen = {an_a.get("scenario"), an_b.get("scenario")}
    variants = {an_a.get("variant"), an_b.get("variant")}
    if scen == {"tieup"} and variants == {"brdct", "conventional"}:
        out["kind"] = "tieup"
        by_variant = {an_a["variant"]: an_a, an_b["variant"]: an_b}
        out["protocol_mismatch"] = [k for k in PROTOCOL_KEYS
                                    if by_variant["brdct"].get(k) != by_variant["conventional"].get(k)]
        rows = []
        for v in ("conventional", "brdct"):
            rows += tieup_rows(v, by_variant[v].get(v, {}))
        conv, br = by_variant["conventional"].get("conventional", {}), by_variant["brdct"].get("brdct", {})
        for key, q in TIEUP_REDUCTIONS:
            sim = (1.0 - br[key] / conv[key]) if br.get(key) is not None and conv.get(key) else None
            pc, pb = _paper_get(paper, "tieup", "conventional", key), _paper_get(paper, "tieup", "brdct", key)
            ref = (1.0 - pb / pc) if pb is not None and pc else None
            out[f"{key}_reduction"], out[f"{key}_reduction_paper"] = sim, ref
            rows.append(compare("Table 4", q, f"{key}_reduction", sim, ref))
        out["comparison"] = rows
    elif scen == {"launch-forward", "launch-backward"}:
        out["kind"] = "launch"
        fwd = an_a if an_a.get("scenario") == "launch-forward" else an_b
        bwd = an_b if fwd is an_a else an_a
        out["G_forward_run_min"], out["G_forward_run_max"] = fwd.get("G_min"), fwd.get("G_max")
        out["G_inv_backward_run_min"], out["G_inv_backward_run_max"] = bwd.get("G_inv_min"), bwd.get("G_inv_max")
        if fwd.get("G_min") is not None and bwd.get("G_inv_max") is not None:
            out["G_inv_below_G_across_runs"] = bool(bwd["G_inv_max"] < fwd["G_min"])
        out["comparison"] = list(fwd.get("comparison", [])) + list(bwd.get("comparison", []))
    else:
        for name, an in (a, b):
            out["comparison"] += [dict(r, group=f"{name}: {r.get('group') or ''}".rstrip(": "))
                                  for r in an.get("comparison", [])]
    return _clean(out)


def analyse_series(out_dir: Path, result: dict) -> tuple[dict, dict]:
    """(analysis, time series for the plots) of one run directory."""
    scenario = result.get("scenario")
    variant = result.get("variant", "brdct")
    paper, note = load_paper()
    run = load_run(Path(out_dir))
    if scenario == "launch-forward":
        a, s = analyse_launch(run, variant, paper, +1)
    elif scenario == "launch-backward":
        a, s = analyse_launch(run, variant, paper, -1)
    elif scenario in ("upshift-validation", "demo", "e2e"):
        a, s = analyse_upshift(run, variant, paper)
    elif scenario == "tieup":
        a, s = analyse_tieup(run, variant, paper, out_dir=out_dir, result=result)
    else:
        a, s = {"note": f"no paper experiment for scenario {scenario!r}"}, {}
    a = {"scenario": scenario, "variant": variant, "paper_note": note, **a}
    return a, s


def analyse_run(out_dir, result: dict) -> dict:
    """The paper's figures of one bench run (called by tools.run.launcher after each run).

    Never raises for a run whose recordings are missing or broken: the returned dict then
    carries ``error`` naming the file and the problem.
    """
    try:
        return _clean(analyse_series(Path(out_dir), result)[0])
    except (OSError, ValueError, KeyError) as exc:
        return {"scenario": result.get("scenario"), "variant": result.get("variant"),
                "error": f"{type(exc).__name__}: {exc}"}


def _clean(x):
    """JSON-safe copy: numpy scalars to Python, non-finite floats to None."""
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(float(x)) else None
    return x


# ------------------------------------------------------------------------------------------
# text tables
def _fmt(x) -> str:
    """Number for a table cell: 3 significant digits, at most 3 decimals."""
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if x == 0.0:
        return "0"
    if abs(x) >= 1000 or abs(x) < 1e-3:
        return f"{x:.3g}"
    decimals = max(0, min(3, 2 - int(math.floor(math.log10(abs(x))))))
    return f"{x:.{decimals}f}"


def _span(pair) -> str:
    lo, hi = pair
    return "-" if lo is None or hi is None else f"{_fmt(lo)}–{_fmt(hi)}"


def row_cells(r: dict) -> tuple[str, ...]:
    """Table, model/variant, quantity, simulation, paper, difference, relative difference of a
    comparison row; range rows show both ranges and inside/outside instead of a difference."""
    if "paper_range" in r:
        return (r["table"], r.get("group") or "", r["quantity"], _span(r["sim_range"]),
                _span(r["paper_range"]), range_cell(r), "-")
    rel = "-" if r.get("rel_diff") is None else f"{100 * r['rel_diff']:+.0f} %"
    return (r["table"], r.get("group") or "", r["quantity"], _fmt(r["sim"]), _fmt(r["paper"]),
            _fmt(r["abs_diff"]), rel)


def format_rows(rows: list[dict], markdown: bool = False) -> str:
    """Comparison rows as a plain-text (or Markdown) table: sim, paper, diff, rel. diff."""
    head = ("Table", "Model/variant", "Quantity", "Simulation", "Paper", "Sim - paper", "Rel. diff")
    body = []
    for r in rows:
        body.append(row_cells(r))
    if markdown:
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        lines += ["| " + " | ".join(b) + " |" for b in body]
        return "\n".join(lines)
    widths = [max(len(h), *(len(b[i]) for b in body)) if body else len(h) for i, h in enumerate(head)]
    line = lambda cells: "  ".join(c.ljust(w) for c, w in zip(cells, widths))  # noqa: E731
    return "\n".join([line(head), line(tuple("-" * w for w in widths))] + [line(b) for b in body])


def main(argv=None, *, run_demo=None) -> int:
    """``brdct experiments [DIR ...]``: re-analyse run directories and print the tables.

    Without a directory it calls ``run_demo()`` (``brdct experiments`` passes the demo, see
    tools.cli.demo.experiments_main); the analysis itself never imports the demo or the launcher.
    """
    import argparse
    ap = argparse.ArgumentParser(prog="brdct experiments", description=__doc__.split("\n\n")[0])
    ap.add_argument("dirs", nargs="*", help="bench output directories (default: run the demo set)")
    args = ap.parse_args(argv)
    if not args.dirs:
        if run_demo is None:
            ap.error("no bench output directory given (`brdct experiments` without one runs the demo)")
        return run_demo()
    rc = 0
    for d in map(Path, args.dirs):
        rpath = d / "result.json"
        try:
            result = json.loads(rpath.read_text())
        except (OSError, ValueError) as exc:
            print(f"brdct experiments: cannot read {rpath}: {exc}", file=sys.stderr)
            rc = 2
            continue
        result["analysis"] = analyse_run(d, result)
        rpath.write_text(json.dumps(result, indent=2, default=str))
        a = result["analysis"]
        if "error" in a:
            print(f"{d}: analysis failed: {a['error']}", file=sys.stderr)
            rc = 1
            continue
        print(f"{d} ({a['scenario']}, {a['variant']}):")
        print(format_rows(a.get("comparison", [])))
        print()
    return rc


if __name__ == "__main__":
    sys.exit(main())
