"""The approach's reaction to a kiss point that the touch-point adaptation moves in behind it
(issue 11 sec 3: a real touch point earlier than the map, met by the launch's fast approach).

Physics checked, on the reference pack + actuator (tests/_reference_pack.py), whose real disk lies
where the map says until the map is moved: the actuator runs in at ~0.1 m/s of release travel
(approach profile); the map's kiss point is then moved 0.3 mm behind it, as
``TouchPointAdaptation`` does when the force leaves the spring curve early. The actuator must stop
within its full-current braking distance v^2 / (2 I_max k_F / m_eq) (plus two ticks of detection
and current lag), not within the profile's approach_decel braking distance, which is ~2.8 times
longer and is what pushed the launch clutch ~1.4-1.9 mm into the cushion. A move inside the kiss
band (the rate-limited LAUNCH / eq-10 tracking, a few um per tick at most) leaves the profile
alone.
"""
from __future__ import annotations

import pytest

from _reference_pack import ReferenceBench, reference_calibration
from firmware_py.actuator_control import ClutchActuatorController

DT = 0.0005


def _approach_then_move_kiss(variant: str, jump_back_m: float, step_m: float | None = None, chk=None):
    """Standby approach (|T*| below torque_zero: the launch's first ticks) from open; when the
    actuator is 1.4 mm of release travel before the map's kiss point the map's kiss point is put
    ``jump_back_m`` behind the actuator, at once or (``step_m``) by that much per tick. Returns
    (speed at the move [m/s], travel after it [m], the controller, the profile speed one tick
    after the move started [m/s])."""
    cal = reference_calibration(variant)
    bench = ReferenceBench(variant)
    ctl = ClutchActuatorController(cal, 1)
    t_star = 0.5 * cal.control.torque_zero_Nm
    x_move = ctl.x_touch - 1.4e-3
    moved = False
    v0 = x0 = v_ref_after = 0.0
    x_max = 0.0
    x_goal = 0.0
    for k in range(int(0.3 / DT)):
        ctl.set_torque(t_star)
        if moved and ctl.x_touch > x_goal:
            _set_kiss(ctl, max(x_goal, ctl.x_touch - step_m))
        if chk is not None and moved and k <= k_move + 3:
            # the ticks that see the jump, traced (hot path: no transient containers)
            i = chk.check(ctl.step, bench.encoder_count(), bench.force_measured(), DT, full=True)
        else:
            i = ctl.step(bench.encoder_count(), bench.force_measured(), DT)
        if moved and v_ref_after == 0.0 and k == k_move + 1:
            v_ref_after = ctl.position_v_ref
        bench.step(i, DT)
        if not moved and bench.x >= x_move:
            moved = True
            k_move = k
            v0, x0 = bench.v, bench.x
            x_goal = x0 - jump_back_m
            if step_m is None:
                _set_kiss(ctl, x_goal)
        if moved:
            x_max = max(x_max, bench.x)
    assert moved
    return v0, x_max - x0, ctl, v_ref_after


def _set_kiss(ctl, x_r_touch: float) -> None:
    """What TouchPointAdaptation._set_q_touch writes between ticks."""
    m = ctl.maps
    m.q_touch = x_r_touch / m.release_travel_per_q
    m.x_r_touch = m.q_touch * m.release_travel_per_q
    ctl.x_touch = m.x_r_touch


@pytest.mark.parametrize("variant", ["brdct", "conventional"])
def test_kiss_point_moved_behind_the_approach_stops_it_at_full_current(variant):
    v0, travel, ctl, _ = _approach_then_move_kiss(variant, 0.3e-3)
    assert v0 > 0.08                      # a fast approach, not the creep at the kiss point
    a_motor = ctl.current_limit * ctl.kF / ctl.mass
    a_profile = ctl.g.approach_decel_m_per_s2
    assert a_motor > 2.0 * a_profile      # the two braking distances are distinguishable
    assert travel <= v0 * v0 / (2.0 * a_motor) + 2.0 * v0 * DT
    assert travel < 0.6 * v0 * v0 / (2.0 * a_profile)


def test_the_stop_on_a_kiss_point_jump_is_allocation_free():
    from _alloc import TickAllocationChecker
    chk = TickAllocationChecker()
    v0, travel, ctl, _ = _approach_then_move_kiss("brdct", 0.3e-3, chk=chk)
    assert travel < 0.6 * v0 * v0 / (2.0 * ctl.g.approach_decel_m_per_s2)   # the stop ran
    assert chk.stats.full_calls == 3      # the jump tick and the two after it
    chk.assert_clean()


@pytest.mark.parametrize("variant", ["brdct", "conventional"])
def test_kiss_point_moved_inside_the_band_per_tick_keeps_the_profile(variant):
    """Tracking-like moves (less than the kiss band per tick) are not taken for a jump: the
    reference keeps running in on its profile (and brakes at approach_decel)."""
    band = reference_calibration(variant).control.kiss_band_m
    v0, travel, ctl, v_ref_after = _approach_then_move_kiss(variant, 0.3e-3, step_m=0.5 * band)
    assert v_ref_after > 0.5 * v0
    assert travel > v0 * v0 / (2.0 * ctl.current_limit * ctl.kF / ctl.mass) + 2.0 * v0 * DT
