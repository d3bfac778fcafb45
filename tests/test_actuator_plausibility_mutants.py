"""Actuator plausibility (firmware_py/actuator_plausibility.py), the behaviour the mutation run
(scripts/mutation.sh, docs/faults.md "Mutation results") found unpinned: the exact equations of
the two model screws (the encoder-speed observer and the seize check's lower-bound screw) on both
sides of zero speed, the window mean of the speed residual (ring buffer, fill, restart on stale
frames or an unknown current), the force band's edge with the calibration's mu bound and
tolerances, the thresholds (static-friction band, frozen-count window, end-stop zone, travel),
the first-order current estimate, what an invalid-sensor tick leaves behind and clutch 2.

Expected values come from the physics written out here with the calibration's parameters
(m_eq, F_c, c_v, k_F, tau, thresholds), never from the object's own derived attributes."""
from __future__ import annotations

import collections
import math

import pytest

from firmware_py.actuator_control import ActuatorMode, ClutchActuatorController
from firmware_py.actuator_plausibility import ActuatorPlausibility
from firmware_py.calibration import default_calibration_path, load_calibration
from firmware_py.torque_observer import ClutchTorqueObserver

TICK = 0.0005
VARIANTS = ("brdct", "conventional")
ENDSTOP_COUNTS = 30        # the seize check's retracted end-stop zone (module docstring)


def _parts(variant, clutch=1):
    cal = load_calibration(default_calibration_path(variant))
    obs = ClutchTorqueObserver(cal, clutch)
    ctrl = ClutchActuatorController(cal, clutch, observer=obs)
    return cal, obs, ctrl, ActuatorPlausibility(cal, TICK)


def _tpc(cal):
    return cal.actuator.screw_lead_m / cal.encoder.counts_per_rev


def _engaged(obs, normal_force_N=3000.0):
    m = obs.maps
    q = m.q_from_normal_force(normal_force_N)
    enc = int(round(m.travel_from_q(q) / m.travel_per_count))
    f = m.actuator_force_model(q, 0.0) / m.force_lever
    return enc, f


# --- the encoder-speed observer's screw: m_eq dv/dt = k_F i - F - (F_c + c_v |v|) sgn v -------
def _observer_step(cal, v, net):
    """One tick of the firmware's screw model written out: friction against the motion, static
    friction holding a resting screw within +-F_c, no reversal within a tick, the speed cap at
    1.2 x the approach speed."""
    a = cal.actuator
    fc, c_v, m = a.coulomb_friction_N, a.viscous_friction_Ns_per_m, a.equivalent_mass_kg
    if v > 0.0:
        f = net - fc - c_v * v
    elif v < 0.0:
        f = net + fc - c_v * v
    elif abs(net) <= fc:
        f = 0.0
    else:
        f = net - math.copysign(fc, net)
    v_new = v + f / m * TICK
    if v * v_new < 0.0:
        v_new = 0.0
    cap = 1.2 * cal.control.approach_speed_m_per_s
    return max(-cap, min(cap, v_new))


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("v,net", [
    (0.01, 100.0), (-0.01, -100.0),          # driven along the motion (friction and damping oppose)
    (0.01, -100.0), (-0.01, 100.0),          # braking
    (0.0, 3.0), (0.0, -3.0),                 # inside static friction: held (|net| <= F_c)
    (0.0, 300.0), (0.0, -300.0),             # breaking away either way (less F_c)
    (1e-4, -5000.0), (-1e-4, 5000.0),        # friction and force cannot reverse it within a tick
    (0.179, 20000.0), (-0.179, -20000.0),    # the speed cap, both directions
], ids=lambda x: f"{x:g}")
def test_observer_screw_follows_its_equation_of_motion_both_ways(variant, v, net):
    """The model speed of one judged tick from a known state (speed v, unbalance net) is the
    written-out equation of motion's, on the positive and the negative side, and the residual is
    the encoder speed less it (encoder at rest here; a resting encoder is left to the seize check,
    so the per-tick condition is not raised whatever the residual)."""
    cal, obs, ctrl, pl = _parts(variant)
    pl.v_model[0] = v
    pl.net_force_N[0] = net
    bad = pl._encoder_speed(0, 0.0, True, False)
    v_new = _observer_step(cal, v, net)
    assert pl.v_residual[0] == pytest.approx(-v_new, rel=1e-12, abs=1e-15)
    assert not bad


@pytest.mark.parametrize("variant", VARIANTS)
def test_observer_is_pulled_to_the_encoder_with_its_time_constant(variant):
    """After the model step the model speed moves toward the encoder speed by dt / tau of the
    residual (``encoder_observer_tau_s``), only while the current is known; an unknown current
    restarts the model at the encoder speed itself (no residual)."""
    cal, obs, ctrl, pl = _parts(variant)
    tau = cal.fault_detection.encoder_observer_tau_s
    pl.v_model[0] = 0.02
    pl.net_force_N[0] = 0.0
    v_enc = 0.03
    pl._encoder_speed(0, v_enc, True, False)
    v_new = _observer_step(cal, 0.02, 0.0)
    assert pl.v_residual[0] == pytest.approx(v_enc - v_new, rel=1e-12)
    assert pl.v_model[0] == pytest.approx(v_new + (v_enc - v_new) * TICK / tau, rel=1e-12)
    pl._encoder_speed(0, -0.04, False, False)
    assert pl.v_model[0] == -0.04 and pl.v_residual[0] == 0.0


@pytest.mark.parametrize("variant", VARIANTS)
def test_the_retracted_stop_holds_the_model_screw_one_way_only(variant):
    """On the stop (``on_stop``) a force pulling back cannot move the model screw (speed 0, also
    when the current is unknown and the encoder steps back); off the stop the same force drives
    it backwards, and on the stop a forward speed is kept."""
    cal, obs, ctrl, pl = _parts(variant)
    for judged, v_enc in ((True, 0.0), (False, -0.01)):
        pl.v_model[0] = 0.0
        pl.net_force_N[0] = -300.0
        pl._encoder_speed(0, v_enc, judged, True)
        assert pl.v_model[0] == 0.0
        assert pl.v_residual[0] == pytest.approx(v_enc)
    pl.v_model[0] = 0.0
    pl._encoder_speed(0, 0.0, True, False)
    assert pl.v_residual[0] == pytest.approx(-_observer_step(cal, 0.0, -300.0)) and pl.v_residual[0] > 0.0
    pl.v_model[0] = 0.0
    pl.net_force_N[0] = 300.0
    pl._encoder_speed(0, 0.0, True, True)
    assert pl.v_residual[0] == pytest.approx(-_observer_step(cal, 0.0, 300.0)) and pl.v_residual[0] < 0.0


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("sign", (1.0, -1.0))
def test_per_tick_residual_limit_is_the_calibrated_one_both_signs(variant, sign):
    """A moving encoder whose speed differs from a resting, balanced model by more than
    ``encoder_speed_residual_m_per_s`` is implausible at once, faster or slower (sign); 2 % below
    the limit it is not (the window is not yet full)."""
    cal, obs, ctrl, pl = _parts(variant)
    lim = cal.fault_detection.encoder_speed_residual_m_per_s
    for scale, expected in ((1.02, True), (0.98, False)):
        pl.v_model[0] = 0.0
        pl.net_force_N[0] = 0.0
        pl._clear_window(0)
        assert pl._encoder_speed(0, sign * scale * lim, True, False) is expected


# --- the window mean of the speed residual -----------------------------------------------------
@pytest.mark.parametrize("variant", VARIANTS)
def test_window_mean_is_the_mean_of_the_last_n_residuals(variant):
    """The window holds the last ``encoder_speed_mean_ticks`` residuals: while it fills the mean
    reads 0 and nothing is judged (even a large residual); from the n-th sample on the mean is
    that of the last n samples (the ring buffer drops the oldest), judged against
    ``encoder_speed_mean_m_per_s`` either sign."""
    cal, obs, ctrl, pl = _parts(variant)
    n = cal.fault_detection.encoder_speed_mean_ticks
    lim = cal.fault_detection.encoder_speed_mean_m_per_s
    seq = [0.05] * (n - 1) + [0.001] * n + [0.3 * lim] * 3 + [-2.5 * lim] * (n + 2) + [0.0] * n
    last = collections.deque(maxlen=n)
    for j, r in enumerate(seq):
        got = pl._window(0, r, True)
        last.append(r)
        if len(last) < n:
            assert pl.v_residual_mean[0] == 0.0 and got is False, j
            assert pl._r_count[0] == j + 1
        else:
            mean = sum(last) / n
            assert pl.v_residual_mean[0] == pytest.approx(mean, rel=1e-9, abs=1e-15), j
            assert got is (abs(mean) > lim), (j, mean)
    assert any(pl._window(0, -2.5 * lim, True) for _ in range(n))    # a negative mean trips too


@pytest.mark.parametrize("variant", VARIANTS)
def test_window_restarts_on_an_unknown_current_and_refills_from_empty(variant):
    """An unjudged tick (current unknown) empties the window: the next n - 1 judged samples are a
    filling window again (mean 0, not judged), the n-th is judged on those n alone."""
    cal, obs, ctrl, pl = _parts(variant)
    n = cal.fault_detection.encoder_speed_mean_ticks
    lim = cal.fault_detection.encoder_speed_mean_m_per_s
    for _ in range(n + 3):
        pl._window(0, 3.0 * lim, True)
    assert pl.v_residual_mean[0] == pytest.approx(3.0 * lim)
    assert pl._window(0, 3.0 * lim, False) is False
    assert pl.v_residual_mean[0] == 0.0 and pl._r_count[0] == 0
    for _ in range(n - 1):
        assert pl._window(0, 0.5 * lim, True) is False
        assert pl.v_residual_mean[0] == 0.0
    assert pl._window(0, 0.5 * lim, True) is False
    assert pl.v_residual_mean[0] == pytest.approx(0.5 * lim)


@pytest.mark.parametrize("variant", VARIANTS)
def test_window_counts_consecutive_sensor_frames_from_frame_zero(variant):
    """With sensor ticks 0, 1, 2, ... (the bench's counter from power-on) every frame is fresh: the
    window fills in n frames and judges. Frame 0 repeated, or a frame skipped, restarts it."""
    cal, obs, ctrl, pl = _parts(variant)
    n = cal.fault_detection.encoder_speed_mean_ticks
    lim = cal.fault_detection.encoder_speed_mean_m_per_s
    for st in range(n):
        pl.sensor_tick = st
        got = pl._window(0, 2.0 * lim, True)
    assert got is True and pl._r_count[0] == n
    _, _, _, pl = _parts(variant)
    for _ in range(n + 2):
        pl.sensor_tick = 0                       # the same frame 0 again and again
        assert pl._window(0, 2.0 * lim, True) is False
        assert pl._r_count[0] <= 1
    _, _, _, pl = _parts(variant)
    for st in range(0, 3 * n, 2):               # every other frame lost
        pl.sensor_tick = st
        assert pl._window(0, 2.0 * lim, True) is False


# --- update: the current estimate, a sensor gap, the clutch index ------------------------------
@pytest.mark.parametrize("variant", VARIANTS)
def test_current_estimate_is_the_drivers_first_order_loop(variant):
    """The driver's current follows the command through a first-order loop (``current_loop_tau_s``):
    after k judged ticks of a constant command i0 the estimate is i0 (1 - exp(-k dt / tau)), and
    the unbalance is k_F i_est - F (the first update has no previous encoder count: not judged)."""
    cal, obs, ctrl, pl = _parts(variant)
    a = cal.actuator
    enc, f = _engaged(obs)
    ctrl.mode = int(ActuatorMode.TORQUE)
    i0 = 0.4 * a.current_limit_A
    ctrl.current_cmd_A = i0
    obs.update(enc, f)
    pl.update(0, obs, ctrl, True, True)
    assert not pl.judged[0] and pl.i_est[0] == 0.0 and pl.net_force_N[0] == 0.0
    for k in range(1, 6):
        obs.update(enc, f)
        pl.update(0, obs, ctrl, True, True, f)
        assert pl.judged[0]
        i_k = i0 * (1.0 - math.exp(-k * TICK / a.current_loop_tau_s))
        assert pl.i_est[0] == pytest.approx(i_k, rel=1e-9)
        assert pl.net_force_N[0] == pytest.approx(a.force_per_amp_N_per_A * i_k - f, rel=1e-9)


@pytest.mark.parametrize("variant", VARIANTS)
def test_after_invalid_sensors_the_first_valid_tick_has_no_encoder_speed(variant):
    """Invalid sensors: nothing is judged, and the next valid tick has no previous count (the
    encoder moved 3000 counts on during the gap: no speed, no residual, no condition, current not
    judged yet); the tick after it is judged again."""
    cal, obs, ctrl, pl = _parts(variant)
    enc, f = _engaged(obs)
    ctrl.mode = int(ActuatorMode.TORQUE)
    ctrl.current_cmd_A = f / pl.kF
    for _ in range(20):
        obs.update(enc, f)
        pl.update(0, obs, ctrl, True, True)
    assert pl.judged[0]
    pl.update(0, obs, ctrl, False, True)
    assert not pl.judged[0] and not pl.encoder_bad[0] and not pl.seized[0]
    obs.update(enc + 3000, f)
    pl.update(0, obs, ctrl, True, True)
    assert not pl.judged[0] and not pl.encoder_bad[0]
    assert pl.v_residual[0] == 0.0 and pl.net_force_N[0] == 0.0
    obs.update(enc + 3000, f)
    pl.update(0, obs, ctrl, True, True)
    assert pl.judged[0] and not pl.encoder_bad[0]


@pytest.mark.parametrize("variant", VARIANTS)
def test_without_a_raw_reading_the_observers_force_is_judged(variant):
    """``force_N`` omitted: the unbalance is taken against the observer's measured force."""
    cal, obs, ctrl, pl = _parts(variant)
    enc, f = _engaged(obs)
    ctrl.mode = int(ActuatorMode.TORQUE)
    ctrl.current_cmd_A = 10.0
    for _ in range(3):
        obs.update(enc, f)
        pl.update(0, obs, ctrl, True, True)
    assert pl.net_force_N[0] == pytest.approx(pl.kF * pl.i_est[0] - obs.F_measured, rel=1e-12)


def _hold(pl, obs, ctrl, k, enc_of_tick, f, net_N, ticks, sensor_ticks=None, settle=0):
    """Hold clutch k's encoder at enc_of_tick(t) with a current that leaves net_N of unbalance
    against the reading f; returns the first seized tick (-1: never). ``settle``: the first ticks
    come as lost frames (sensor tick +2: the seize window restarts from rest) while the current
    estimate rises from 0 (its rise alone is an unbalance of -F)."""
    ctrl.mode = int(ActuatorMode.TORQUE)
    ctrl.current_cmd_A = (f + net_N) / pl.kF
    first = -1
    for t in range(ticks):
        if t < settle:
            pl.sensor_tick = 2 * t
        elif settle:
            pl.sensor_tick = settle + t
        elif sensor_ticks is not None:
            pl.sensor_tick = sensor_ticks(t)
        obs.update(enc_of_tick(t), f)
        pl.update(k, obs, ctrl, True, True, f)
        if pl.seized[k] and first < 0:
            first = t
    return first


@pytest.mark.parametrize("variant", VARIANTS)
def test_clutch_2_is_judged_on_its_own_state(variant):
    """Clutch 2 (index 1) with its own observer: a still encoder under 400 N of unbalance is
    seized, lost pulses (a 20-count backward step per tick) are implausible, and neither touches
    clutch 1's flags or state; a clutch-1 sensor gap leaves clutch 2 judged."""
    cal, obs2, ctrl2, pl = _parts(variant, clutch=2)
    _, obs1, ctrl1, _ = _parts(variant, clutch=1)
    enc, f = _engaged(obs2)
    first = _hold(pl, obs2, ctrl2, 1, lambda t: enc, f, 400.0, 60)
    assert 0 < first < 40 and pl.seized[1] and not pl.seized[0]
    assert pl.judged[1] and not pl.judged[0] and pl.i_est[0] == 0.0
    pl.update(0, obs1, ctrl1, False, True)
    assert pl.judged[1] and pl.seized[1]
    _, obs2, ctrl2, pl = _parts(variant, clutch=2)
    ctrl2.mode = int(ActuatorMode.TORQUE)
    ctrl2.current_cmd_A = f / pl.kF
    flags = []
    for t in range(12):
        obs2.update(enc - (20 * (t - 5) if t > 5 else 0), f)
        pl.update(1, obs2, ctrl2, True, True, f)
        flags.append(pl.encoder_bad[1])
        assert not pl.encoder_bad[0]
    assert not any(flags[:6]) and all(flags[6:]), flags
    assert pl.v_residual[0] == 0.0 and pl.v_model[0] == 0.0


# --- the force band ---------------------------------------------------------------------------
def _band_edge(cal, m, q):
    """The largest plausible reading at q: F_a(q, -mu_bound) plus the tolerance, solved for the
    reading (F - F_hi - (tol_rel F + tol_N) = 0), divided by the force lever."""
    fd = cal.fault_detection
    f_hi = m.actuator_force_model(q, -fd.encoder_force_mu_bound)
    return (f_hi + fd.encoder_force_tol_N) / (1.0 - fd.encoder_force_tol_rel) / m.force_lever


@pytest.mark.parametrize("variant", VARIANTS)
def test_force_band_edge_is_the_calibrated_mu_bound_plus_tolerance(variant):
    """At an engaged encoder position a reading 0.2 % below the band edge (eq 8/12 at -mu_bound,
    eq 10 conventional, plus ``encoder_force_tol_rel`` |F| + ``encoder_force_tol_N``) passes with
    that margin as the (negative) excess; 0.2 % above it is implausible, and so is a reading only
    10 ppm above it (the excess is then a fraction of a newton). A tension reading (the
    sensor pulled) is far inside, its tolerance taken on |F|."""
    cal, obs, ctrl, pl = _parts(variant)
    fd = cal.fault_detection
    m = obs.maps
    enc, _ = _engaged(obs)
    q = m.q_from_travel(enc * m.travel_per_count)
    edge = _band_edge(cal, m, q)
    f_hi = m.actuator_force_model(q, -fd.encoder_force_mu_bound)
    for scale, bad in ((0.998, False), (1.002, True), (1.0 - 1e-5, False), (1.0 + 1e-5, True)):
        obs.update(enc, scale * edge)
        pl.update(0, obs, ctrl, True, False)
        fa = scale * edge * m.force_lever
        assert pl.encoder_bad[0] is bad
        assert pl.excess_N[0] == pytest.approx(fa - f_hi - (fd.encoder_force_tol_rel * fa + fd.encoder_force_tol_N),
                                               rel=1e-9)
    obs.update(enc, 0.5 / m.force_lever)            # ~0 N: 0.5 N at the pack
    pl.update(0, obs, ctrl, True, False)
    assert pl.excess_N[0] == pytest.approx(0.5 - f_hi - (fd.encoder_force_tol_rel * 0.5 + fd.encoder_force_tol_N),
                                           rel=1e-9)
    obs.update(enc, -500.0)
    pl.update(0, obs, ctrl, True, False)
    fa = -500.0 * m.force_lever
    assert not pl.encoder_bad[0]
    assert pl.excess_N[0] == pytest.approx(fa - f_hi - (fd.encoder_force_tol_rel * -fa + fd.encoder_force_tol_N),
                                           rel=1e-9)


@pytest.mark.parametrize("variant", VARIANTS)
def test_force_band_of_the_as_built_pack_when_the_adapted_touch_point_is_later(variant):
    """The adaptation moved the touch point 2 % later (wear): the band still takes the as-built
    touch point, whose cushion force is the model's at the earlier touch point (the normal-force
    shift through dF_a/dN; 1 on the conventional pack): the as-built band edge holds to 10 ppm."""
    cal, obs, ctrl, pl = _parts(variant)
    m = obs.maps
    enc, _ = _engaged(obs)
    q = m.q_from_travel(enc * m.travel_per_count)
    edge = _band_edge(cal, m, q)              # the maps still carry the as-built touch point
    m.q_touch = 1.02 * m.q_touch
    for scale, bad in ((1.0 - 1e-5, False), (1.0 + 1e-5, True)):
        obs.update(enc, scale * edge)
        pl.update(0, obs, ctrl, True, False)
        assert pl.encoder_bad[0] is bad, (scale, pl.excess_N[0])


def test_an_earlier_adapted_touch_point_starts_the_band_earlier():
    """BR-DCT: an adapted touch point 2 % earlier than as built is the earliest one: between the
    two the force band is checked (a reading far above the spring force is implausible); below
    the adapted one it is the zero-torque residual's (excess 0)."""
    cal, obs, ctrl, pl = _parts("brdct")
    m = obs.maps
    q_cal = m.q_touch
    m.q_touch = 0.98 * q_cal
    between = int(round(m.travel_from_q(0.99 * q_cal) / m.travel_per_count))
    below = int(round(m.travel_from_q(0.97 * q_cal) / m.travel_per_count))
    obs.update(between, 3000.0)
    pl.update(0, obs, ctrl, True, False)
    assert pl.encoder_bad[0] and pl.excess_N[0] > 0.0
    obs.update(below, 3000.0)
    pl.update(0, obs, ctrl, True, False)
    assert not pl.encoder_bad[0] and pl.excess_N[0] == 0.0


# --- the seize check's model screw -----------------------------------------------------------
def _seize_model(cal, f, net, v0, ticks):
    """The seize check's lower-bound screw written out: friction F_c + margin + c_v |v| against
    the motion (margin ``seize_net_force_N`` + ``seize_net_force_rel`` |F|), no reversal, held
    while |net| <= F_c + margin. Returns the speeds and travels per tick."""
    a, fd = cal.actuator, cal.fault_detection
    thr = a.coulomb_friction_N + fd.seize_net_force_N + fd.seize_net_force_rel * abs(f)
    c_v, m = a.viscous_friction_Ns_per_m, a.equivalent_mass_kg
    v, s = v0, 0.0
    out = []
    for _ in range(ticks):
        if v > 0.0:
            v = max(0.0, v + (net - thr - c_v * v) / m * TICK)
        elif v < 0.0:
            v = min(0.0, v + (net + thr - c_v * v) / m * TICK)
        elif abs(net) > thr:
            v = (net - math.copysign(thr, net)) / m * TICK
        s += v * TICK
        out.append((v, s))
    return out


def _far_model(cal, f, net, d_counts, ticks):
    """The window's far model written out (a step of one count or more: started at (|d| + 1)
    counts per tick in the step's direction, the same equation of motion as ``_seize_model``,
    held inside the encoder band of frozen + 1 counts with its speed stopped at the edge).
    Returns its furthest point against the step per tick, or None for d = 0 (no far model)."""
    if d_counts == 0:
        return None
    fd = cal.fault_detection
    tpc = _tpc(cal)
    sgn = 1.0 if d_counts > 0 else -1.0
    band = (fd.seize_frozen_counts + 1) * tpc
    v0 = (d_counts + sgn) * tpc / TICK
    out = []
    ext = 0.0
    v_prev = v0
    s_f = 0.0
    # step by step with the clamp (the clamp changes the speed the next tick starts from)
    for _ in range(ticks):
        (v, _), = _seize_model(cal, f, net, v_prev, 1)
        s_f += v * TICK
        if sgn * s_f > band:
            s_f = sgn * band
            if sgn * v > 0.0:
                v = 0.0
        ext = min(ext, s_f) if sgn > 0 else max(ext, s_f)
        v_prev = v
        out.append(ext)
    return out


def _start_speed(cal, f, net, d_counts):
    """The slowest speed a d-count step in one tick proves: (|d| - 1) counts per tick, less half
    a tick of the model's braking (thr + c_v |v| against the motion, the unbalance along it)."""
    a, fd = cal.actuator, cal.fault_detection
    thr = a.coulomb_friction_N + fd.seize_net_force_N + fd.seize_net_force_rel * abs(f)
    tpc = _tpc(cal)
    v_enc = d_counts * tpc / TICK
    q = tpc / TICK
    if v_enc > q:
        return max(0.0, v_enc - q - (thr + a.viscous_friction_Ns_per_m * v_enc - net) / a.equivalent_mass_kg * TICK / 2)
    if v_enc < -q:
        return min(0.0, v_enc + q + (thr - a.viscous_friction_Ns_per_m * v_enc + net) / a.equivalent_mass_kg * TICK / 2)
    return 0.0


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("d,net,reading", [
    (8, -400.0, None), (-8, 400.0, None),      # braking from a proven speed, each direction
    (8, 400.0, None), (-8, -400.0, None),      # driven on (the model screw accelerates)
    (0, 400.0, None), (0, -400.0, None),       # from rest (a lost frame), each direction
    (1, -400.0, None), (-1, 400.0, None),      # one count proves no speed, braked ...
    (1, 400.0, None), (-1, -400.0, None),      # ... or driven on
    (8, -400.0, -200.0), (0, 400.0, 0.5),      # the margin takes |F| (a pulled sensor, ~0 N)
    (2, -4000.0, 3000.0),                      # braking beyond the proven speed: starts at rest
    (-2, 3000.0, -1500.0),                     # (backwards: a pulled sensor lets the current brake so hard)
])
def test_seize_model_screw_path_is_the_lower_bound_screws(variant, d, net, reading):
    """After an encoder step of d counts in one tick (out of a window 3 or more counts back) the
    window restarts at the start speed the step proves (d = 0: a lost frame restarts it from rest),
    and the model screw then follows its equation of motion per tick (speed and travel written
    out above) while the encoder stays still, until its travel range exceeds
    ``seize_travel_counts``: seized exactly from that tick on. Before, lost frames (sensor tick
    +2) restart the window every tick while the current estimate settles."""
    cal, obs, ctrl, pl = _parts(variant)
    enc, f = _engaged(obs)
    if reading is not None:
        f = reading
    tpc = _tpc(cal)
    s_lim = cal.fault_detection.seize_travel_counts * tpc
    ctrl.mode = int(ActuatorMode.TORQUE)
    ctrl.current_cmd_A = (f + net) / pl.kF
    s = 1 if d >= 0 else -1
    ref = enc - max(abs(d), 3) * s if d else enc
    st = 0
    for _ in range(40):
        st += 2
        pl.sensor_tick = st
        obs.update(ref, f)
        pl.update(0, obs, ctrl, True, True, f)
    net_est = pl.net_force_N[0]
    assert net_est == pytest.approx(net, rel=1e-6, abs=1e-6)
    if d:
        for c in ((enc - d,) if enc - d != ref else ()) + (enc,):
            st += 1
            pl.sensor_tick = st
            obs.update(c, f)
            pl.update(0, obs, ctrl, True, True, f)
    else:
        st += 2
        pl.sensor_tick = st
        obs.update(enc, f)
        pl.update(0, obs, ctrl, True, True, f)
    v0 = _start_speed(cal, f, net_est, d)
    assert pl.enc_ref[0] == enc and not pl.seized[0]
    assert pl.v_exp[0] == pytest.approx(v0, rel=1e-9, abs=1e-12)
    lo = hi = 0.0
    far = _far_model(cal, f, net_est, d, 120)
    for t, (v, s_t) in enumerate(_seize_model(cal, f, net_est, v0, 120)):
        st += 1
        pl.sensor_tick = st
        obs.update(enc, f)
        pl.update(0, obs, ctrl, True, True, f)
        lo, hi = min(lo, s_t), max(hi, s_t)
        assert pl.v_exp[0] == pytest.approx(v, rel=1e-9, abs=1e-12), t
        assert pl.s_exp[0] == pytest.approx(s_t, rel=1e-9, abs=1e-15), t
        assert pl.s_max[0] - pl.s_min[0] == pytest.approx(hi - lo, rel=1e-9, abs=1e-15), t
        # travel against the step counts as far as the far model runs back (docs/faults.md)
        rng = hi - lo if far is None else (hi - far[t] if d > 0 else far[t] - lo)
        assert pl.seized[0] is (rng > s_lim), (t, rng)
    assert pl.seized[0]                         # every case is found within the 60 ms
    if d in (1, -1, 2, -2):
        assert v0 == 0.0                        # (the cases meant to start at rest do)
    elif d:
        assert v0 * d > 0.0


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("sign", (1.0, -1.0))
def test_static_friction_band_of_the_seize_check_is_the_calibrated_one(variant, sign):
    """Once the current estimate has settled, an unbalance 3 % inside F_c + ``seize_net_force_N`` +
    ``seize_net_force_rel`` |F| holds the model screw (never seized, expected speed 0); 3 % outside
    it moves it: seized within 400 ticks."""
    cal, obs, ctrl, pl = _parts(variant)
    a, fd = cal.actuator, cal.fault_detection
    enc, f = _engaged(obs)
    thr = a.coulomb_friction_N + fd.seize_net_force_N + fd.seize_net_force_rel * f
    assert _hold(pl, obs, ctrl, 0, lambda t: enc, f, sign * 0.97 * thr, 400, settle=40) == -1
    assert pl.v_exp[0] == 0.0
    _, obs, ctrl, pl = _parts(variant)
    assert _hold(pl, obs, ctrl, 0, lambda t: enc, f, sign * 1.03 * thr, 400, settle=40) > 40


@pytest.mark.parametrize("variant", VARIANTS)
def test_encoder_jitter_within_the_frozen_counts_keeps_the_window(variant):
    """An encoder dithering by ``seize_frozen_counts`` around its window start is still frozen: the
    400 N unbalance seizes it (either side); one count more each tick is motion: the window restarts, never
    seized."""
    cal, obs, ctrl, pl = _parts(variant)
    n = cal.fault_detection.seize_frozen_counts
    enc, f = _engaged(obs)
    assert _hold(pl, obs, ctrl, 0, lambda t: enc + n * (t % 2), f, 400.0, 80) > 0
    _, obs, ctrl, pl = _parts(variant)
    assert _hold(pl, obs, ctrl, 0, lambda t: enc - n * (t % 2), f, 400.0, 80) > 0
    _, obs, ctrl, pl = _parts(variant)
    assert _hold(pl, obs, ctrl, 0, lambda t: enc + (n + 1) * (t % 2), f, 400.0, 200) == -1


@pytest.mark.parametrize("variant", VARIANTS)
def test_end_stop_zone_ends_at_30_counts_for_a_retract_only(variant):
    """Within 30 counts of the retracted stop a retracting force meets the stop: never seized. At
    31 counts, or pushed forward on the stop, a still encoder under 400 N is seized."""
    cal, obs, ctrl, pl = _parts(variant)
    m = obs.maps
    f = m.actuator_force_model(0.0, 0.0) / m.force_lever
    assert _hold(pl, obs, ctrl, 0, lambda t: ENDSTOP_COUNTS, f, -400.0, 200) == -1
    _, obs, ctrl, pl = _parts(variant)
    assert _hold(pl, obs, ctrl, 0, lambda t: ENDSTOP_COUNTS + 1, f, -400.0, 200) > 0
    _, obs, ctrl, pl = _parts(variant)
    assert _hold(pl, obs, ctrl, 0, lambda t: ENDSTOP_COUNTS, f, 400.0, 200) > 0


@pytest.mark.parametrize("variant", VARIANTS)
def test_a_backward_step_into_the_end_stop_zone_starts_at_rest(variant):
    """A backward encoder step that ends within 30 counts of the stop proves no speed (the stop may
    be what stopped it): the window starts at rest; the same step ending further out starts at the
    proven backward speed."""
    cal, obs, ctrl, pl = _parts(variant)
    m = obs.maps
    f = m.actuator_force_model(0.0, 0.0) / m.force_lever
    for end, expect_rest in ((ENDSTOP_COUNTS, True), (ENDSTOP_COUNTS + 1, False)):
        _, obs, ctrl, pl = _parts(variant)
        _hold(pl, obs, ctrl, 0, lambda t: end + 10, f, -100.0, 40)
        _hold(pl, obs, ctrl, 0, lambda t: end, f, -100.0, 1)
        assert pl.enc_ref[0] == end
        if expect_rest:
            assert pl.v_exp[0] == 0.0
        else:
            assert pl.v_exp[0] == pytest.approx(_start_speed(cal, f, pl.net_force_N[0], -10), rel=1e-9)
            assert pl.v_exp[0] < 0.0


# --- the seize check's frames ----------------------------------------------------------------
@pytest.mark.parametrize("variant", VARIANTS)
def test_seize_check_counts_sensor_frames_from_frame_zero(variant):
    """Sensor ticks 0, 1, 2, ... are consecutive frames: the model screw's travel is the same tick
    by tick as without frame numbers (no restart after frame 0), and so is the detection tick."""
    def run(sensor_ticks):
        cal, obs, ctrl, pl = _parts(variant)
        enc, f = _engaged(obs)
        ctrl.mode = int(ActuatorMode.TORQUE)
        ctrl.current_cmd_A = (f + 400.0) / pl.kF
        path = []
        for t in range(80):
            if sensor_ticks:
                pl.sensor_tick = t
            obs.update(enc, f)
            pl.update(0, obs, ctrl, True, True, f)
            path.append((pl.s_exp[0], pl.seized[0]))
        return path
    ref = run(False)
    assert any(s for _, s in ref) and any(x != 0.0 for x, _ in ref[:3])
    assert run(True) == ref


@pytest.mark.parametrize("variant", VARIANTS)
def test_a_repeated_frame_keeps_the_window_a_lost_or_backward_frame_restarts_it(variant):
    """Mid-window: the same sensor frame again changes nothing (speed, travel, flag kept); a frame
    number that jumps by 2 (lost frame) or goes back (bench restart) restarts the window from rest;
    an unknown current on a repeated frame restarts it too."""
    cal, obs, ctrl, pl = _parts(variant)
    enc, f = _engaged(obs)
    _hold(pl, obs, ctrl, 0, lambda t: enc, f, 400.0, 12, sensor_ticks=lambda t: 100 + t)
    v, s = pl.v_exp[0], pl.s_exp[0]
    assert v > 0.0 and s > 0.0
    _hold(pl, obs, ctrl, 0, lambda t: enc, f, 400.0, 3, sensor_ticks=lambda t: 111)
    assert pl.v_exp[0] == v and pl.s_exp[0] == s
    for jump in (113, 50):
        _hold(pl, obs, ctrl, 0, lambda t: enc, f, 400.0, 12, sensor_ticks=lambda t: 100 + t)
        assert pl.s_exp[0] > 0.0
        pl.sensor_tick = jump
        obs.update(enc, f)
        pl.update(0, obs, ctrl, True, True, f)
        assert pl.v_exp[0] == 0.0 and pl.s_exp[0] == 0.0 and not pl.seized[0], jump
    _hold(pl, obs, ctrl, 0, lambda t: enc, f, 400.0, 12, sensor_ticks=lambda t: 200 + t)
    assert pl.s_exp[0] > 0.0
    ctrl.mode = int(ActuatorMode.OPEN)
    obs.update(enc, f)
    pl.update(0, obs, ctrl, True, True, f)          # same frame 211, current now unknown
    assert pl.v_exp[0] == 0.0 and pl.s_exp[0] == 0.0 and pl.enc_ref[0] == enc


@pytest.mark.parametrize("variant", VARIANTS)
def test_a_screw_moving_off_the_stop_zone_that_freezes_there_is_seized(variant):
    """Inside the end-stop zone only a retracting force is the stop's: a screw that stepped forward
    8 counts in a tick (20 mm/s) to count 30 and then stands still with a forward unbalance of
    only 0.5 N should have braked through more than ``seize_travel_counts``: seized."""
    cal, obs, ctrl, pl = _parts(variant)
    m = obs.maps
    f = m.actuator_force_model(0.0, 0.0) / m.force_lever
    first = _hold(pl, obs, ctrl, 0, lambda t: ENDSTOP_COUNTS - 8 if t < 41 else ENDSTOP_COUNTS, f, 0.5, 200,
                  settle=40)
    assert first > 41


@pytest.mark.parametrize("variant", VARIANTS)
def test_still_encoder_ticks_fill_the_window(variant):
    """A slow screw shows ticks without a count between its counts: those ticks are judged in the
    window too (their residual counts; per tick they are left to the seize check), so n still
    ticks fill it and a model running away from a still encoder is a mean beyond the limit."""
    cal, obs, ctrl, pl = _parts(variant)
    n = cal.fault_detection.encoder_speed_mean_ticks
    for _ in range(n):
        pl.v_model[0] = 0.05
        pl.net_force_N[0] = 0.0
        pl._encoder_speed(0, 0.0, True, False)
    assert pl._r_count[0] == n
    assert pl.v_residual_mean[0] < -cal.fault_detection.encoder_speed_mean_m_per_s


@pytest.mark.parametrize("variant", VARIANTS)
def test_the_stop_zone_of_the_observer_includes_its_last_count(variant):
    """At exactly ``encoder_stop_counts`` the screw is on the stop: a current pulling back into it
    leaves the model speed at 0 (no residual, no condition) however long it lasts; one count
    further out the same current drives the model screw backwards."""
    cal, obs, ctrl, pl = _parts(variant)
    n = cal.fault_detection.encoder_stop_counts
    m = obs.maps
    f = m.actuator_force_model(0.0, 0.0) / m.force_lever
    ctrl.mode = int(ActuatorMode.TORQUE)
    ctrl.current_cmd_A = (f - 300.0) / pl.kF
    for _ in range(100):
        obs.update(n, f)
        pl.update(0, obs, ctrl, True, True, f)
        assert pl.v_model[0] == 0.0 and not pl.encoder_bad[0]
    _, obs, ctrl, pl = _parts(variant)
    ctrl.mode = int(ActuatorMode.TORQUE)
    ctrl.current_cmd_A = (f - 300.0) / pl.kF
    for _ in range(5):
        obs.update(n + 1, f)
        pl.update(0, obs, ctrl, True, True, f)
    assert pl.v_model[0] < 0.0


@pytest.mark.parametrize("variant", VARIANTS)
def test_the_far_model_runs_only_after_a_proven_step_outside_the_stop_zone(variant):
    """The window's far model (docs/faults.md, "a reversal from a slow step") starts after a
    step of one count or more, at (|d| + 1) counts per tick in the step's direction; never after
    a restart from rest (lost frames), and not after a backward step into the end-stop zone
    (count <= 30: the stop may be what stopped the screw, as for the near model's start speed).
    Then a forward unbalance on a screw frozen at count 30 is judged by the near model alone:
    seized on the tick its written-out path passes ``seize_travel_counts``."""
    cal, obs, ctrl, pl = _parts(variant)
    m = obs.maps
    f = m.actuator_force_model(0.0, 0.0) / m.force_lever
    q = _tpc(cal) / TICK
    ctrl.mode = int(ActuatorMode.TORQUE)
    ctrl.current_cmd_A = (f + 400.0) / pl.kF
    st = 0
    for _ in range(40):                        # lost frames at count 100: restarts from rest
        st += 2
        pl.sensor_tick = st
        obs.update(100, f)
        pl.update(0, obs, ctrl, True, True, f)
        assert pl.far_dir[0] == 0
    for c, far, v_far in ((101, 0, None), (102, 0, None), (103, 1, 2 * q), (99, -1, -5 * q)):
        st += 1
        pl.sensor_tick = st
        obs.update(c, f)
        pl.update(0, obs, ctrl, True, True, f)
        assert pl.far_dir[0] == far, c
        if v_far is not None:
            assert pl.enc_ref[0] == c
            assert pl.v_far[0] == pytest.approx(v_far, rel=1e-12)   # set at the restart, not yet stepped
    # into the stop zone: a 3-count step back to count 30 (the zone's last count) runs none
    for c in (35, 33):
        st += 1
        pl.sensor_tick = st
        obs.update(c, f)
        pl.update(0, obs, ctrl, True, True, f)
    st += 1
    pl.sensor_tick = st
    obs.update(ENDSTOP_COUNTS, f)
    pl.update(0, obs, ctrl, True, True, f)
    assert pl.enc_ref[0] == ENDSTOP_COUNTS and pl.far_dir[0] == 0 and pl.v_exp[0] == 0.0
    s_lim = cal.fault_detection.seize_travel_counts * _tpc(cal)
    for t, (v, s_t) in enumerate(_seize_model(cal, f, pl.net_force_N[0], 0.0, 120)):
        st += 1
        pl.sensor_tick = st
        obs.update(ENDSTOP_COUNTS, f)
        pl.update(0, obs, ctrl, True, True, f)
        assert pl.seized[0] is (s_t > s_lim), t
