"""Touch-point adaptation on the slow, torque-controlled launch engagement (issue 11 sec 3, last
line). The bench's clutch-1 touch point is moved (``params.pack``: the plant only; the firmware
loads its own calibration, whose touch point is the nominal one, and must learn the bench's).

Physics checked: with the real touch point *later* than the map, eq 15 (which reads the map's
N(theta)) reports the target torque while the clutch carries almost none and the power source
runs away; the PS-shaft torque balance T_ps - J_ps dw/dt shows it, and the adaptation moves the
map until eq 15 and the balance agree. With the real touch point *earlier*, the approach crosses
the real kiss point first and the force leaves the return-spring curve there (the approach
estimate), applied at once in LAUNCH; the fast approach (~0.1-0.15 m/s of release travel there
for -0.5 / -0.6 mm) must then stop at full current, within the cushion's first tenths of a mm. On the conventional pack (no eq 15) the force sensor reads
N + F_s directly (eq 10), which gives the same estimate without the balance. Either way the launch must lock up without FAULT_SAFE and
the map must end near the bench's touch point, while the nominal pack's map is left alone.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from plant_sim.params import load_variant
from tools.analysis.drive_away import LOCKUP_JERK_LIMIT_MPS3, analyse_drive_away
from tools.run.inprocess import InProcessBench


def _launch_with_touch_shift(dxp_m: float, variant: str = "brdct"):
    """In-process ``launch`` with the bench's touch point moved by dxp_m of pressure-plate travel;
    returns the summary, the drive-away figures, the firmware's adaptation and the bench's true
    clutch-1 touch point in the firmware's pack coordinate (theta_BR [rad]; x_p [m] on the
    conventional pack)."""
    P = load_variant(variant)
    pk = P.pack
    if variant == "brdct":
        q_true = pk.theta_touch + dxp_m / (pk.R_b * math.tan(pk.alpha))
        pk = dataclasses.replace(pk, theta_touch=q_true)
    else:
        q_true = pk.xp_touch + dxp_m
        pk = dataclasses.replace(pk, xp_touch=q_true)
    P = dataclasses.replace(P, pack=pk)
    b = InProcessBench("launch", variant=variant, params=P)
    p = b.plant.bench
    rows = []
    try:
        while b.step():
            rows.append((p.t, p.w_ps, p.w_c1, p.w_v, p.T_c1, float(p.stuck1)))
        summary = b.plant.finish(b.tick, None, 0.0)
        tpa = b.app.supervision.tpa
    finally:
        b.close()
    a = np.array(rows)
    tr = dict(zip(("time_s", "w_ps", "w_c1", "w_v", "T_c1", "stuck1"), a.T))
    fig = analyse_drive_away(tr, p.params.drivetrain.wheel_radius, summary["shift_start_s"])
    return summary, fig, tpa, q_true


# -0.5 / -0.6 mm: the fast approach (up to 0.15 m/s of release travel) meets the disk ~1.4-1.7 mm
# of release travel before the map's kiss point, still at ~0.1-0.15 m/s; the adaptation moves the
# map there at once, and the actuator must stop within the cushion's first tenths of a millimetre
# (a profile braking at approach_decel went ~1.4-1.9 mm further: ~100 Nm step, engine stall on
# the BR-DCT, a 40 m/s^3 lock-up on the conventional pack)
@pytest.mark.parametrize("variant,dxp_m", [("brdct", 0.5e-3), ("brdct", -0.4e-3), ("brdct", -0.5e-3),
                                           ("brdct", -0.6e-3), ("conventional", 0.5e-3),
                                           ("conventional", -0.4e-3), ("conventional", -0.5e-3),
                                           ("conventional", -0.6e-3)])
def test_launch_learns_a_shifted_touch_point_and_locks_up(variant, dxp_m):
    summary, fig, tpa, theta_true = _launch_with_touch_shift(dxp_m, variant)
    e = tpa.est[0]
    c = e.maps.compression_per_q          # plate travel per pack coordinate
    err0 = e.q_touch_cal - theta_true
    # the firmware started with its calibration, twice the +-0.2 mm tolerance and more away
    assert abs(err0) * c > 0.39e-3
    assert summary["success"], summary["reason"]
    assert "FAULT_SAFE" not in summary["phases"]
    assert summary["phases"][-3:] == ["LAUNCH", "LOCKUP", "ENGAGED"]
    # learned: within 10 % of the initial error and within 50 um of plate travel (a quarter of the
    # +-0.2 mm tolerance; eq 15 and the PS balance agree to ~3-5 Nm, ~25 um of cushion travel)
    assert abs(e.maps.q_touch - theta_true) < 0.1 * abs(err0)
    assert abs(e.maps.q_touch - theta_true) * c < 50e-6
    assert tpa.log and tpa.log[-1][1] == 1
    assert fig["lockup_jerk_mps3"] <= LOCKUP_JERK_LIMIT_MPS3
    # the engagement does not pull the engine down: no contact torque step beyond what the idle
    # governor and the driver's torque carry (the nominal launch dips ~4 % below idle)
    idle_rpm = load_variant(variant).engine_like.idle_speed * 30.0 / math.pi
    assert fig["min_ps_speed_rpm"] > 0.9 * idle_rpm


def test_nominal_launch_leaves_the_touch_point_alone():
    """Eq 15 and the torque balance agree within the launch deadband on the nominal pack."""
    summary, fig, tpa, theta_true = _launch_with_touch_shift(0.0)
    assert summary["success"], summary["reason"]
    e = tpa.est[0]
    assert e.maps.q_touch == e.q_touch_cal and tpa.log == []
    assert tpa.w_idle == pytest.approx(load_variant("brdct").engine_like.idle_speed, abs=0.5)
