"""Eq-10 kiss-point tracking of the conventional pack (firmware_py.touch_point_adaptation,
``TouchPointAdaptation._track_eq10``; paper sec 4: facing wear moves the touch point).

The conventional pack does not self-energise (eq 10: F_a = N + F_s), so its force sensor reads the
normal force of a loaded clutch whatever its torque and mu. The tracker turns N_meas = F_a - F_s
into a touch point through the inverted cushion map on every tick the map claims contact, and:

- leaves the map of a pack that is as modelled alone (force noise of the size the bench's part
  friction gives stays inside the deadband), with no TOUCH_POINT warning;
- follows a worn (later) touch point of a loaded, standing clutch at the rate limit, never faster,
  to within the stop band, raising the warning at the start and logging the episode at its end;
- on a clutch moving towards the disk without feeling contact where the map claims some, moves
  the map at once past the actuator (a kiss-point search), so an engagement is not held open for
  the time the rate limit would take;
- never moves the map beyond the calibration + max_offset (a broken force sensor cannot walk it);
- on the bench: with the fault campaign's 0.84 mm wear step in the launch, the standstill lock-up
  locks up and the map lands on the worn touch point; the same run without the tracker times out
  in LOCKUP (code 2, FAULT_SAFE), as on main before it.

Synthetic observers carry the real pack's force (cushion of the calibration at the true touch
point) and the map's N, as the torque observer computes them.
"""
from __future__ import annotations

import math

import pytest

from firmware_py.actuator_control import ClutchActuatorController
from firmware_py.calibration import default_calibration_path, load_calibration
from firmware_py.fault_monitor import FAULT_PHASE_TIMEOUT, WARN_TOUCH_POINT
from firmware_py.phases import Phase
from firmware_py.torque_observer import ClutchTorqueObserver
from firmware_py.touch_point_adaptation import TouchPointAdaptation

DT = 5e-4
WEAR_XP = 0.21e-3          # plate travel of the campaign's default wear (0.84 mm of release travel)


class _Obs:
    """A real torque observer driven by hand: the map's N at q, the real pack's F_a = N_true +
    F_s (eq 10). Real objects, not stand-ins: the compiled build checks the types it is given."""

    def __init__(self, cal, k: int, q_shift: float):
        self.obs = ClutchTorqueObserver(cal, k)
        self.obs.N_min = 200.0
        self.maps = self.obs.maps
        self.q_true = self.maps.q_touch + q_shift

    def at(self, q: float, noise_N: float = 0.0) -> None:
        m = self.maps
        o = self.obs
        d = m.compression_per_q * (q - self.q_true)
        n_true = d * (m.k1 + m.k3 * d * d) if d > 0.0 else 0.0
        o.theta_br = q
        o.F_s = m.spring_force(q)
        o.F_a = n_true + o.F_s + noise_N
        o.N = m.normal_force(q)


def _setup(q_shift: float):
    cal = load_calibration(default_calibration_path("conventional"))
    o1, o2 = _Obs(cal, 1, q_shift), _Obs(cal, 2, q_shift)
    tpa = TouchPointAdaptation(o1.obs, o2.obs, (ClutchActuatorController(cal, 1, observer=o1.obs),),
                               (ClutchActuatorController(cal, 2, observer=o2.obs),),
                               cal.friction_model.mu_model)
    for o in (o1, o2):
        o.at(0.0)
    return tpa, o1, o2


def _tick(tpa, k: int) -> None:
    tpa.update(k, False, False, False)
    tpa.update_launch(False, False, 100.0, 20.0, 0.05, DT, k)


def test_nominal_pack_is_left_alone_under_force_noise():
    """A loaded clutch on the modelled pack, +-60 N of force error (the bench's part friction is
    ~35 N): no map change, no warning in 1 s."""
    tpa, o1, o2 = _setup(0.0)
    q0 = (o1.maps.q_touch, o2.maps.q_touch)
    warned = False
    for k in range(2000):
        noise = 60.0 * math.sin(2.0 * math.pi * 37.0 * k * DT)
        o1.at(q0[0] + 0.25e-3, noise)
        o2.at(q0[1] + 0.15e-3, -noise)
        _tick(tpa, k)
        warned = warned or tpa.adapted
    assert (o1.maps.q_touch, o2.maps.q_touch) == q0
    assert not warned and tpa.log == []


def test_worn_loaded_clutch_is_followed_at_the_rate_limit_to_the_true_touch_point():
    """A standing, loaded clutch whose kiss point moved 0.21 mm of plate travel later: the map
    follows at no more than eq10_rate per tick, ends within the stop band (+ the filter's
    lag) of the true touch point, warns once at the start and logs the episode at its end."""
    tpa, o1, o2 = _setup(WEAR_XP)
    m = o1.maps
    q_cal = m.q_touch
    q = q_cal + 0.35e-3                      # still in contact with the worn disk
    rate = tpa.lim.eq10_rate_q_per_s * DT
    warnings, prev = 0, m.q_touch
    for k in range(2000):
        o1.at(q)
        o2.at(0.0)
        _tick(tpa, k)
        warnings += tpa.adapted
        assert m.q_touch - prev <= rate * (1.0 + 1e-9)
        prev = m.q_touch
    assert m.q_touch == pytest.approx(o1.q_true, abs=2.0 * tpa.lim.eq10_stop_q)
    assert warnings == 1
    o1.at(0.0)                               # released: the episode ends and is logged
    _tick(tpa, 2000)
    assert len(tpa.log) == 1 and tpa.log[0][1] == 1 and tpa.log[0][3] == m.q_touch
    assert o2.maps.q_touch == o2.q_true - WEAR_XP     # clutch 2 never claimed contact: untouched


def test_engagement_without_contact_searches_the_kiss_point_at_once():
    """Clutch approaching at 60 mm/s of release travel into a disk 0.21 mm (plate) further than
    the map: once the map claims contact with none felt for confirm_ticks, the map moves past
    the actuator at once (steps far above the rate limit); when contact shows, the map is within
    the stop band of the true touch point after the clutch has stopped on the disk."""
    tpa, o1, _ = _setup(WEAR_XP)
    m = o1.maps
    v = 0.06 / m.release_travel_per_q        # 60 mm/s of release travel, in q [m/s of plate]
    q = m.q_touch - 0.1e-3
    steps = []
    k = 0
    while q < o1.q_true + 0.15e-3:
        before = m.q_touch
        o1.at(q)
        _tick(tpa, k)
        steps.append(m.q_touch - before)
        q += v * DT
        k += 1
    for j in range(1000):                    # stands on the disk
        o1.at(q)
        _tick(tpa, k + j)
    assert max(steps) > 10.0 * tpa.lim.eq10_rate_q_per_s * DT
    assert m.q_touch == pytest.approx(o1.q_true, abs=2.0 * tpa.lim.eq10_stop_q)


def test_a_broken_force_reading_cannot_walk_the_map_beyond_max_offset():
    """Force sensor reading no contact at all on a clutch pressed far into the disk: the map stops
    at the calibration + max_offset."""
    tpa, o1, _ = _setup(5e-3)                # "touch point" beyond the stroke: no force ever
    m = o1.maps
    q_cal = m.q_touch
    for k in range(4000):
        o1.at(q_cal + 0.3e-3 + k * 1e-7)     # creeping in
        _tick(tpa, k)
    assert m.q_touch <= q_cal + tpa.lim.max_offset_q * (1.0 + 1e-12)
    assert m.q_touch == pytest.approx(q_cal + tpa.lim.max_offset_q)


def _launch_row(track: bool, monkeypatch, value=None):
    from tools.analysis import fault_campaign as fc
    if not track:
        monkeypatch.setattr(TouchPointAdaptation, "_track_eq10", lambda self, k, dt, tick: None)
    return fc.run_case("clutch_wear", "launch", "conventional", value=value)


@pytest.mark.slow
@pytest.mark.pure_only("switches the tracking off by monkeypatching a method of TouchPointAdaptation, which a compiled build does not look up again")
def test_campaign_wear_in_the_launch_locks_up_only_with_the_tracking(monkeypatch):
    """Fault campaign row clutch_wear/launch, conventional (0.84 mm of release travel 30 ms into
    the launch, both clutches): with the tracking, warning 46 and no FAULT_SAFE. At 1.2 mm (0.3 mm
    of plate travel) the lock-up times out without the tracking (code 2, FAULT_SAFE) and completes
    with it (warning 46). (At the default 0.84 mm it completed without the tracking too once the
    position loop stopped feeding forward its creep restarts, fc3335c..: the loop's 0.4 mm
    overshoot had been part of what a late touch point cost.)"""
    row = _launch_row(True, monkeypatch)
    assert row.code == WARN_TOUCH_POINT and row.reaction == "warning, continue", row
    assert row.peak_negative_torque_Nm > -1.0
    worn = _launch_row(True, monkeypatch, value=1.2e-3)
    assert worn.code == WARN_TOUCH_POINT and worn.reaction == "warning, continue", worn
    monkeypatch.undo()
    off = _launch_row(False, monkeypatch, value=1.2e-3)
    assert off.code == FAULT_PHASE_TIMEOUT and off.reaction.startswith("FAULT_SAFE"), off


@pytest.mark.slow
def _launch_wear_bench():
    """The campaign's conventional launch wear row (the bench's default wear, 30 ms into the
    launch on clutch 1) as a started in-process bench."""
    from plant_sim.fault_injection import FaultEvent
    from tools.analysis.fault_campaign import start_campaign_bench
    return start_campaign_bench([FaultEvent("clutch_wear", trigger="launch", delay_s=0.03,
                                            clutch=1, value=math.nan)], "conventional")


def test_bench_wear_in_the_launch_moves_the_map_onto_the_worn_touch_point():
    """In-process bench, wear injected 30 ms into the launch: LOCKUP ends in ENGAGED within its
    limit and the clutch-1 map sits within 0.03 mm (plate) of the worn touch point (the bench's
    0.21 mm is the test's reference, not the firmware's)."""
    b = _launch_wear_bench()
    m = b.app.control.act1.maps
    q_cal = m.q_touch
    engaged = False
    try:
        while b.step():
            ph = b.app.state.pout.phase
            assert ph != int(Phase.FAULT_SAFE)
            if ph == int(Phase.ENGAGED):
                engaged = True
                break
    finally:
        b.close()
    assert engaged
    assert m.q_touch - q_cal == pytest.approx(WEAR_XP, abs=0.03e-3)


def test_the_tracking_ticks_are_allocation_free():
    """The campaign's launch wear row, every firmware tick traced by the allocation checker
    (tests/_alloc.py, as tests/test_tick_allocation_trace.py) until ENGAGED: the kiss-point
    search, the rate-limited tracking and the episode bookkeeping create nothing in the tick
    but the one log tuple per episode the adaptation documents (KNOWN allows it)."""
    from _alloc import TickAllocationChecker, register_codec_sources
    from test_tick_allocation_trace import KNOWN, TracedRun

    chk = TickAllocationChecker(allow=KNOWN)     # KNOWN allows the adaptation's log tuple
    run = TracedRun(chk)
    b = _launch_wear_bench()
    register_codec_sources(b.fw_node.codebook)
    st = b.app.state
    m = b.app.control.act1.maps
    q0 = m.q_touch
    hook = lambda fw, t, k: run.tick(b, t, k)  # noqa: E731
    try:
        while b.step(hook) and st.pout.phase != int(Phase.ENGAGED):
            pass
    finally:
        b.close()
    assert m.q_touch - q0 > 0.15e-3                 # the search and the tracking ran
    chk.assert_clean()
