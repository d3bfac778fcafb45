"""Figures of a drive-away run (scenarios ``launch``, ``creep``, ``hill-start``) from the
plant's ground truth (plant_truth.csv, or the same columns sampled in process):

- ``slip_duration_s``: from the first sample after the pedal step at which clutch 1 transmits
  more than ``TORQUE_ON_NM`` to lock-up (the plant's clutch 1 stuck and staying stuck for
  ``LOCK_HOLD_S``); None if it never locks up (creep);
- ``lockup_jerk_mps3``: max |vehicle jerk| (tools.analysis.experiments.vehicle_jerk, the same
  filter as every jerk figure of the bench) from ``LOCK_WINDOW_S[0]`` before to
  ``LOCK_WINDOW_S[1]`` after lock-up; the issue's limit is 10 m/s^3;
- ``slip_start_jerk_mps3``: max |jerk| from the pedal step to the start of the lock-up window
  (``LOCK_WINDOW_S[0]`` before lock-up; the end of the run if it never locks up): the shock of
  the clutch starting to carry torque and the slip phase, held to the same 10 m/s^3;
- ``max_jerk_mps3``: max |jerk| from the pedal step to the end of the run;
- ``clutch_energy_J``: friction work of clutch 1, integral of T_c1 (w_ps - w_c1) dt from the
  pedal step to lock-up (or the end of the run);
- ``min_ps_speed_rpm``: lowest power-source speed after the pedal step;
- ``vehicle_speed_end_mps``, ``rollback_m`` (largest backward travel after the pedal step).
"""
from __future__ import annotations

import math

import numpy as np

RPM = 2.0 * math.pi / 60.0
TORQUE_ON_NM = 1.0
LOCK_HOLD_S = 0.1
LOCK_WINDOW_S = (0.05, 0.25)
LOCKUP_JERK_LIMIT_MPS3 = 10.0


def analyse_drive_away(tr: dict, wheel_radius_m: float, t_pedal_s: float) -> dict:
    """Figures (see module doc) from arrays ``time_s, w_ps, w_c1, w_v, T_c1, stuck1``."""
    from tools.analysis.experiments import peak_jerk, vehicle_jerk
    t = np.asarray(tr["time_s"], float)
    if t.size < 10 or not math.isfinite(t_pedal_s):
        raise ValueError(f"analyse_drive_away: {t.size} samples, pedal at {t_pedal_s!r} s")
    w_ps = np.asarray(tr["w_ps"], float)
    w_c1 = np.asarray(tr["w_c1"], float)
    w_v = np.asarray(tr["w_v"], float)
    T_c1 = np.asarray(tr["T_c1"], float)
    stuck = np.asarray(tr["stuck1"], float) > 0.5
    i0 = int(np.searchsorted(t, t_pedal_s))
    dt = float(np.median(np.diff(t)))
    hold = max(1, int(round(LOCK_HOLD_S / dt)))
    on = np.nonzero(T_c1[i0:] > TORQUE_ON_NM)[0]
    i_on = i0 + int(on[0]) if on.size else None
    i_lock = None
    if i_on is not None:
        s = stuck[i_on:]
        for k in np.nonzero(s)[0]:
            if k + hold <= s.size and s[k:k + hold].all():
                i_lock = i_on + int(k)
                break
    _, jerk = vehicle_jerk(t, w_v, wheel_radius_m)
    out = {"t_pedal_s": float(t_pedal_s), "t_lockup_s": None, "slip_duration_s": None,
           "lockup_jerk_mps3": None, "lockup_jerk_limit_mps3": LOCKUP_JERK_LIMIT_MPS3,
           "slip_start_jerk_mps3": None,
           "max_jerk_mps3": peak_jerk(t, jerk, i0)[0] if t.size - i0 > 2 else None}
    i_end = i_lock if i_lock is not None else t.size - 1
    slip = w_ps - w_c1
    p = T_c1[i0:i_end + 1] * slip[i0:i_end + 1]
    out["clutch_energy_J"] = float(np.sum(0.5 * (p[1:] + p[:-1]) * np.diff(t[i0:i_end + 1]))) if p.size > 1 else 0.0
    out["min_ps_speed_rpm"] = float(np.min(w_ps[i0:]) / RPM)
    out["vehicle_speed_end_mps"] = float(w_v[-1] * wheel_radius_m)
    x = np.concatenate(([0.0], np.cumsum(0.5 * (w_v[i0 + 1:] + w_v[i0:-1]) * np.diff(t[i0:]) * wheel_radius_m)))
    out["rollback_m"] = float(max(0.0, -np.min(x)))
    i_ss = int(np.searchsorted(t, t[i_lock] - LOCK_WINDOW_S[0])) if i_lock is not None else t.size
    if i_ss - i0 > 2:
        out["slip_start_jerk_mps3"] = float(np.max(np.abs(jerk[i0:i_ss])))
    if i_lock is not None:
        out["t_lockup_s"] = float(t[i_lock])
        out["slip_duration_s"] = float(t[i_lock] - t[i_on])
        w = (t >= t[i_lock] - LOCK_WINDOW_S[0]) & (t <= t[i_lock] + LOCK_WINDOW_S[1])
        out["lockup_jerk_mps3"] = float(np.max(np.abs(jerk[w])))
    return out
