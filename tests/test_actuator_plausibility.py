"""Actuator plausibility (firmware_py/actuator_plausibility.py, docs/faults.md): the encoder
against the force sensor and the pack kinematics, and the actuator's motion against its motor
current, on the shipped calibrations of both variants, with the real torque observer and actuator
controller objects the firmware uses. Then the fault monitor's debounce/latch of the new codes
and the calibration's validation of the new [fault_detection] section."""
from __future__ import annotations

import copy
import math
import tomllib

import pytest

from firmware_py import fault_monitor as fm
from firmware_py.actuator_control import ActuatorMode, ClutchActuatorController
from firmware_py.actuator_plausibility import ActuatorPlausibility
from firmware_py.calibration import (CalibrationError, calibration_from_dict, default_calibration_path,
                                     load_calibration)
from firmware_py.cli import DEFAULT_STRATEGY
from firmware_py.strategy import load_strategy
from firmware_py.torque_observer import ClutchTorqueObserver

TICK = 0.0005
VARIANTS = ("brdct", "conventional")


def _parts(variant):
    cal = load_calibration(default_calibration_path(variant))
    obs = ClutchTorqueObserver(cal, 1)
    ctrl = ClutchActuatorController(cal, 1, observer=obs)
    return cal, obs, ctrl, ActuatorPlausibility(cal, TICK)


def _count_of(obs, q):
    m = obs.maps
    return int(round(m.travel_from_q(q) / m.travel_per_count))


def _engaged_q(obs, normal_force_N=3000.0):
    return obs.maps.q_from_normal_force(normal_force_N)


# --- encoder against force ------------------------------------------------------------------
@pytest.mark.parametrize("variant", VARIANTS)
def test_consistent_force_at_any_facing_mu_is_plausible(variant):
    """At an engaged position the force the pack carries for any mu within the design range
    (eq 8/12; eq 10 on the conventional pack) is accepted: no fault from a healthy clutch."""
    cal, obs, ctrl, pl = _parts(variant)
    q = _engaged_q(obs)
    enc = _count_of(obs, q)
    q_enc = obs.maps.q_from_travel(enc * obs.maps.travel_per_count)
    for mu in (-cal.friction_model.mu_design_max, 0.0, cal.friction_model.mu_design_max):
        f = obs.maps.actuator_force_model(q_enc, mu) / obs.maps.force_lever
        obs.update(enc, f)
        pl.update(0, obs, ctrl, True, False)
        assert not pl.encoder_bad[0], (mu, pl.excess_N[0])
        assert pl.excess_N[0] < 0.0


@pytest.mark.parametrize("variant,max_lost", [("conventional", 300), ("brdct", 1500)])
def test_lost_pulses_under_a_loaded_pack_leave_the_force_band(variant, max_lost):
    """The encoder under-reads while the force sensor still reads the pack's force at the true
    position (slipping at mu 0.37): from some number of lost counts on, the force exceeds what the
    encoder position allows at any facing mu. The conventional lever model gives one force per
    position (tolerance only: a few tens of counts); the ball ramp lets the torque move the force by
    +-mu R_c N / K at a position, so the BR-DCT band is wide (hundreds of counts: the encoder speed
    check below is what detects lost pulses fast there)."""
    cal, obs, ctrl, pl = _parts(variant)
    q = _engaged_q(obs)
    f = obs.maps.actuator_force_model(q, -0.37) / obs.maps.force_lever
    enc = _count_of(obs, q)
    first = None
    for lost in range(0, max_lost + 1, 5):
        obs.update(enc - lost, f)
        pl.update(0, obs, ctrl, True, False)
        if pl.encoder_bad[0]:
            first = lost
            break
    assert first is not None and first > 0, first


def _screw(variant, net_N, ticks, lost_counts_per_tick=0.0, start_tick=0):
    """A free screw (the model's own friction) pushed by ``net_N`` of unbalanced force from rest,
    the encoder losing ``lost_counts_per_tick`` from ``start_tick`` on; returns the first tick with
    encoder_bad (or -1) and the plausibility object."""
    cal, obs, ctrl, pl = _parts(variant)
    q = _engaged_q(obs)
    f = obs.maps.actuator_force_model(q, 0.0) / obs.maps.force_lever
    ctrl.mode = int(ActuatorMode.TORQUE)
    ctrl.current_cmd_A = (f + net_N) / pl.kF
    x = obs.maps.travel_from_q(q)
    v = 0.0
    a = (net_N - cal.actuator.coulomb_friction_N) / cal.actuator.equivalent_mass_kg
    lost = 0.0
    first = -1
    for t in range(ticks):
        v += a * TICK
        x += v * TICK
        if t >= start_tick:
            lost += lost_counts_per_tick
        obs.update(int(math.floor(x / obs.maps.travel_per_count - lost)), f)
        pl.update(0, obs, ctrl, True, True)
        if pl.encoder_bad[0] and first < 0:
            first = t
    return first, pl


@pytest.mark.parametrize("variant", VARIANTS)
def test_encoder_speed_explained_by_current_and_force_is_plausible(variant):
    """An actuator accelerating as its motor current and measured force say (400 N unbalance,
    ~2 m/s^2) keeps the encoder speed residual small: no fault."""
    first, pl = _screw(variant, 400.0, 60)
    assert first < 0
    assert abs(pl.v_residual[0]) < pl.v_residual_max


@pytest.mark.parametrize("variant", VARIANTS)
def test_lost_pulses_shift_the_encoder_speed_beyond_any_force(variant):
    """40 000 lost counts/s (20 per tick) shift the encoder speed by 67 mm/s at once; no force
    explains it: encoder implausible within the first ticks (the fault monitor then debounces)."""
    first, pl = _screw(variant, 200.0, 60, lost_counts_per_tick=20.0, start_tick=20)
    assert 20 <= first <= 22, first


@pytest.mark.parametrize("variant", VARIANTS)
def test_check_is_one_sided_wear_and_spring_ageing_read_low(variant):
    """A pack carrying less force than modelled at its position (worn facing: the touch point moved
    out; an aged return spring) is not a fault of this check (those are the warnings 45/47)."""
    cal, obs, ctrl, pl = _parts(variant)
    q = _engaged_q(obs)
    obs.update(_count_of(obs, q) + 600, obs.maps.actuator_force_model(q, 0.0) / obs.maps.force_lever)
    pl.update(0, obs, ctrl, True, False)
    assert not pl.encoder_bad[0]


def test_below_the_touch_point_left_to_the_zero_torque_residual_on_the_brdct():
    """Below the touch point the BR-DCT's eq-15 zero-torque residual (fault monitor) covers the
    force; this check is off there."""
    cal, obs, ctrl, pl = _parts("brdct")
    obs.update(_count_of(obs, 0.5 * obs.maps.q_touch), 1900.0)
    pl.update(0, obs, ctrl, True, False)
    assert not pl.encoder_bad[0] and pl.excess_N[0] == 0.0 and pl.v_residual[0] == 0.0


def test_below_the_touch_point_the_lever_model_holds_on_the_conventional_pack():
    """The conventional pack has no eq 15: below the touch point the lever model F_a = F_s is
    this check's (a drifting force sensor on the open clutch); the spring force itself passes."""
    cal, obs, ctrl, pl = _parts("conventional")
    q = 0.5 * obs.maps.q_touch
    enc = _count_of(obs, q)
    q_e = obs.maps.q_from_travel(enc * obs.maps.travel_per_count)
    f_s = obs.maps.actuator_force_model(q_e, 0.0) / obs.maps.force_lever
    obs.update(enc, f_s)
    pl.update(0, obs, ctrl, True, False)
    assert not pl.encoder_bad[0]
    obs.update(enc, 1900.0)
    pl.update(0, obs, ctrl, True, False)
    assert pl.encoder_bad[0]


def test_invalid_sensors_clear_both_conditions():
    cal, obs, ctrl, pl = _parts("brdct")
    pl.encoder_bad[0] = pl.seized[0] = True
    pl.update(0, obs, ctrl, False, True)
    assert not pl.encoder_bad[0] and not pl.seized[0]


def _from_stop(variant, ticks, open_ticks=0, net_N=400.0, lost_counts_per_tick=0.0, lost_from=0,
               into_stop_ticks=0):
    """A screw on the retracted end stop (count 0): ``open_ticks`` of open-loop retract (mode OPEN:
    the current is unknown, the screw rests on the stop), then ``into_stop_ticks`` of closed-loop
    current pushing it into the stop with 500 N (it stays), then a current that leaves ``net_N``
    to push it off (a free screw with the model's Coulomb friction; the stop holds it at x >= 0).
    The encoder loses ``lost_counts_per_tick`` from tick ``lost_from`` on. The force reading is the
    return spring's (below the touch point). Returns the per-tick encoder_bad flags and pl."""
    cal, obs, ctrl, pl = _parts(variant)
    m = obs.maps
    f = m.actuator_force_model(0.0, 0.0) / m.force_lever
    fc = cal.actuator.coulomb_friction_N
    x = v = lost = 0.0
    flags = []
    for t in range(ticks):
        if t < open_ticks:
            ctrl.mode = int(ActuatorMode.OPEN)
            ctrl.current_cmd_A = 0.0
        elif t < open_ticks + into_stop_ticks:
            ctrl.mode = int(ActuatorMode.TORQUE)
            ctrl.current_cmd_A = (f - 500.0) / pl.kF
        else:
            ctrl.mode = int(ActuatorMode.TORQUE)
            ctrl.current_cmd_A = (f + net_N) / pl.kF
            if net_N > fc:
                v += (net_N - fc) / cal.actuator.equivalent_mass_kg * TICK
                x += v * TICK
        if t >= lost_from:
            lost += lost_counts_per_tick
        obs.update(int(math.floor(x / m.travel_per_count - lost)), f)
        pl.update(0, obs, ctrl, True, True)
        flags.append(pl.encoder_bad[0])
    return flags, pl


def _longest_run(flags):
    best = run = 0
    for b in flags:
        run = run + 1 if b else 0
        best = max(best, run)
    return best


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("open_ticks", [0, 20], ids=["pushed-off-the-stop", "resting-open-loop"])
def test_pulses_lost_on_the_retracted_stop_are_seen_at_once(variant, open_ticks):
    """20 000 lost counts/s (10 per tick, 33 mm/s: the lowest rate the fault property test draws)
    starting while the on-coming clutch's screw is on or just off its retracted stop (the phase
    trigger of the launch and torque phases): the stop holds the screw one way, so an encoder
    counting back below it (resting, current unknown) or a step of the encoder speed that no
    force explains (pushed off, 15 counts up) is implausible at once, for longer than the
    debounce. (Before: the model speed restarted from the encoder within 30 counts of the stop and
    while the current was unknown, took the loss in, and never saw it: 37-69 ms by other checks.)"""
    flags, pl = _from_stop(variant, 40, open_ticks=open_ticks, lost_counts_per_tick=10.0, lost_from=10)
    assert not any(flags[:10])
    assert flags[10], pl.v_residual[0]
    assert _longest_run(flags[10:]) >= pl.encoder_ticks


@pytest.mark.parametrize("variant", VARIANTS)
def test_a_screw_held_on_the_stop_and_pushed_off_it_is_plausible(variant):
    """Healthy encoder: open-loop retract onto the stop, then 50 ms of current pushing the screw
    into the stop (it does not move: the stop's reaction, which the model does not know, holds it
    and the model speed stays at 0 instead of running backwards), then a push off the stop that
    moves the screw as the current says: never a plausibility condition."""
    flags, pl = _from_stop(variant, 260, open_ticks=20, into_stop_ticks=100)
    assert not any(flags)
    assert abs(pl.v_residual[0]) < pl.v_residual_max
    assert pl.v_model[0] > 0.0


@pytest.mark.parametrize("variant", VARIANTS)
def test_open_loop_retract_arriving_on_the_stop_is_plausible(variant):
    """An open-loop retract (current unknown) arriving at 150 mm/s on the stop: the screw was above
    the stop until the tick it arrives, so its backward speed then is real motion; on the stop it
    stands still. Never a plausibility condition."""
    cal, obs, ctrl, pl = _parts(variant)
    m = obs.maps
    ctrl.mode = int(ActuatorMode.OPEN)
    step = 0.15 * TICK / m.travel_per_count
    x = 2000.0
    flags = []
    for _ in range(80):
        x = max(0.0, x - step)
        obs.update(int(round(x)), m.actuator_force_model(0.0, 0.0) / m.force_lever)
        pl.update(0, obs, ctrl, True, True)
        flags.append(pl.encoder_bad[0])
    assert x == 0.0
    assert not any(flags), flags


def test_force_band_takes_the_earliest_touch_point_when_the_adaptation_lands_late():
    """The BR-DCT engages with negative torque (power-on down-shift: the largest actuator force at a
    position) just past an adapted touch point that lies 1 mrad behind the real one (the kiss
    estimate at a physical mu near 0.5, issue 11). The pack's force is that of the calibrated
    touch point and passes: the band's upper bound takes the earliest touch point, and a pack
    never touches earlier than as built (wear moves it later). With the adapted touch point alone
    the same force is outside the band: that was the false code 31 of the down-shift."""
    cal, obs, ctrl, pl = _parts("brdct")
    m = obs.maps
    q_cal = m.q_touch
    enc = _count_of(obs, q_cal + 0.0012)
    q_e = m.q_from_travel(enc * m.travel_per_count)
    f = m.actuator_force_model(q_e, -cal.friction_model.mu_design_max) / m.force_lever
    m.q_touch = q_cal + 0.001                  # the adaptation's late estimate
    obs.update(enc, f)
    pl.update(0, obs, ctrl, True, False)
    assert not pl.encoder_bad[0], pl.excess_N[0]
    # the adapted band alone (same position, same force) is exceeded: that was the false trip
    assert f * m.force_lever > m.actuator_force_model(q_e, -pl.mu_bound) * (1.0 + pl.tol_rel) + pl.tol_N


# --- seized actuator -----------------------------------------------------------------------
def _hold(variant, net_N, ticks, enc_step=0, mode=ActuatorMode.TORQUE, commanding=True, velocity=0.0):
    """Hold the encoder (or step it by enc_step counts per tick) at an engaged position with a
    motor current that leaves ``net_N`` of unbalanced force; returns (first seized tick or -1, pl)."""
    cal, obs, ctrl, pl = _parts(variant)
    q = _engaged_q(obs)
    enc = _count_of(obs, q)
    f = obs.maps.actuator_force_model(q, 0.0) / obs.maps.force_lever
    ctrl.mode = int(mode)
    ctrl.current_cmd_A = (f + net_N) / pl.kF
    ctrl.velocity = velocity
    first = -1
    for t in range(ticks):
        obs.update(enc + t * enc_step, f)
        pl.update(0, obs, ctrl, True, commanding)
        if pl.seized[0] and first < 0:
            first = t
    return first, pl


@pytest.mark.parametrize("variant", VARIANTS)
def test_unbalanced_motor_force_with_a_still_encoder_is_a_seized_actuator(variant):
    """400 N of unbalanced force (motor k_F i minus the measured output force) accelerates the
    200 kg equivalent screw mass at ~1.5 m/s^2 after friction and margin; a free screw would
    have moved the 20-count threshold (33 um) within ~8 ms. The encoder stands still: seized,
    detected within 20 ms (the issue's limit) and not before the physics allows (> 2 ms)."""
    first, pl = _hold(variant, 400.0, 60)
    assert first > 0
    t_s = first * TICK
    assert 0.002 < t_s < 0.020, t_s
    assert abs(pl.s_exp[0]) > pl.seize_travel_m


@pytest.mark.parametrize("variant", VARIANTS)
def test_balanced_or_friction_sized_force_never_trips(variant):
    """A force balance within static friction plus the margin holds a healthy screw still: no
    seize however long it lasts (a stiff pack held by the force loop)."""
    cal = load_calibration(default_calibration_path(variant))
    thr = cal.fault_detection.seize_net_force_N + cal.actuator.coulomb_friction_N
    first, pl = _hold(variant, 0.9 * thr, 400)
    assert first < 0
    first, _ = _hold(variant, -30.0, 400)
    assert first < 0


@pytest.mark.parametrize("variant", VARIANTS)
def test_seize_is_detected_in_the_retract_direction_too(variant):
    """An actuator seized closed (issue 11 sec 4): the motor pulls back with 400 N more than the
    pack pushes, the encoder stands still at an engaged position. The expected travel grows
    negative like the forward case, mirrored: seized within 20 ms and not before 2 ms."""
    first, pl = _hold(variant, -400.0, 60)
    assert first > 0
    assert 0.002 < first * TICK < 0.020, first * TICK
    assert pl.s_exp[0] < -pl.seize_travel_m


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("sign", (1.0, -1.0))
def test_force_inside_the_friction_band_builds_no_expected_speed(variant, sign):
    """Static friction plus the margin holds the screw: a net force inside that band, either
    direction, leaves the expected speed exactly zero once the current estimate has settled (the
    travel integrated while it rose from 0 stays far below the seize threshold): no slow drift."""
    cal = load_calibration(default_calibration_path(variant))
    thr = cal.fault_detection.seize_net_force_N + cal.actuator.coulomb_friction_N
    first, pl = _hold(variant, sign * 0.5 * thr, 100)
    assert first < 0
    assert pl.v_exp[0] == 0.0
    assert abs(pl.s_exp[0]) < 0.1 * pl.seize_travel_m


def test_moving_encoder_restarts_the_window():
    """An encoder that keeps stepping (3 counts per tick, ~10 mm/s) is a moving actuator, whatever
    the current: never seized."""
    first, pl = _hold("brdct", 800.0, 200, enc_step=3)
    assert first < 0 and pl.s_exp[0] == 0.0


@pytest.mark.parametrize("mode,commanding", [(ActuatorMode.OPEN, True), (ActuatorMode.TORQUE, False)])
def test_open_loop_retract_or_safe_state_is_not_judged(mode, commanding):
    """While the driver retracts open-loop (mode OPEN) or nothing is commanded (FAULT_SAFE) the
    current is unknown: no seize condition, current estimate 0."""
    first, pl = _hold("brdct", 800.0, 200, mode=mode, commanding=commanding)
    assert first < 0 and pl.i_est[0] == 0.0


def test_current_command_is_clamped_to_the_driver_limit():
    """A command beyond the calibration's current limit is not believed: the estimate saturates."""
    cal, obs, ctrl, pl = _parts("brdct")
    ctrl.mode = int(ActuatorMode.TORQUE)
    for sign in (1.0, -1.0):
        ctrl.current_cmd_A = sign * 10.0 * cal.actuator.current_limit_A
        for _ in range(40):
            obs.update(2000, 0.0)
            pl.update(0, obs, ctrl, True, True)
        assert abs(pl.i_est[0]) <= cal.actuator.current_limit_A + 1e-9
        # saturated at the limit of the commanded sign (a reversed clamp would seize the wrong way)
        assert math.isclose(pl.i_est[0], sign * cal.actuator.current_limit_A, rel_tol=1e-6)


def test_end_stop_is_not_judged():
    """On the retracted end stop the screw rests on the stop: no seize condition."""
    cal, obs, ctrl, pl = _parts("brdct")
    ctrl.mode = int(ActuatorMode.TORQUE)
    ctrl.current_cmd_A = -5.0
    for _ in range(200):
        obs.update(10, 100.0)
        pl.update(0, obs, ctrl, True, True)
        assert not pl.seized[0]


# --- fault monitor: debounce, latch, flags ------------------------------------------------
def _monitor():
    s = load_strategy(DEFAULT_STRATEGY)
    f = fm.FaultMonitor(s, TICK)
    return f


def _tick(f, k=0, enc_bad=False, seized=False, ticks=4, reset=False):
    f.reset_requested = reset
    f.update(True, 1000, 1000, 100.0 + (f.ticks % 3), 100.0 + (f.ticks % 2), 10.0, True)
    f.check_actuator_plausibility(k, enc_bad, seized, ticks)
    return f.finish_tick()


@pytest.mark.parametrize("k", [0, 1])
def test_encoder_force_condition_latches_after_its_debounce(k):
    """Code 31/32 latches after ``encoder_force_ticks`` consecutive ticks, not before; an
    interruption restarts the count; the FaultFlags bit is the encoder/force group's."""
    f = _monitor()
    for _ in range(3):
        assert _tick(f, k, enc_bad=True) == 0
    _tick(f, k)
    for _ in range(3):
        assert _tick(f, k, enc_bad=True) == 0
    assert _tick(f, k, enc_bad=True) == fm.FAULT_ENC_FORCE1 + k
    assert f.flags & (256 << k)
    assert f.status_code == fm.FAULT_ENC_FORCE1 + k


@pytest.mark.parametrize("k", [0, 1])
def test_seize_condition_latches_at_once_and_recovers_by_reset_only(k):
    """Code 33/34 latches on the first seized tick (the expected travel is the debounce); it
    stays latched when the condition goes, and RESET_FAULT clears it only then."""
    f = _monitor()
    assert _tick(f, k, seized=True) == fm.FAULT_ACT_SEIZED1 + k
    assert f.flags & (1024 << k)
    assert _tick(f, k, seized=True, reset=True) == fm.FAULT_ACT_SEIZED1 + k   # still active
    assert _tick(f, k) == fm.FAULT_ACT_SEIZED1 + k                            # gone, no reset
    assert _tick(f, k, reset=True) == 0
    assert f.flags == 0


def test_new_codes_are_safety_codes_with_names():
    for c in (fm.FAULT_ENC_FORCE1, fm.FAULT_ENC_FORCE2, fm.FAULT_ACT_SEIZED1, fm.FAULT_ACT_SEIZED2):
        assert c in fm.SAFETY_CODES and c < 40 and fm.FAULT_NAMES[c]


# --- calibration ---------------------------------------------------------------------------
def _raw(variant="brdct"):
    with default_calibration_path(variant).open("rb") as fh:
        return tomllib.load(fh)


@pytest.mark.parametrize("key,value,match", [
    ("encoder_force_mu_bound", 0.4, "mu_design_max"),
    ("encoder_force_mu_bound", 1.5, "encoder_force_mu_bound"),
    ("encoder_force_ticks", 0, "encoder_force_ticks"),
    ("encoder_stop_counts", -1, "encoder_stop_counts"),
    ("encoder_stop_counts", 2.5, "encoder_stop_counts"),
    ("seize_travel_counts", 0.0, "seize_travel_counts"),
    ("seize_net_force_N", -1.0, "seize_net_force_N"),
    ("encoder_speed_mean_m_per_s", 0.0, "encoder_speed_mean_m_per_s"),
    ("encoder_speed_mean_ticks", 1, "encoder_speed_mean_ticks"),      # a mean of one tick is the per-tick check
    ("encoder_speed_mean_ticks", 10.5, "encoder_speed_mean_ticks"),
])
def test_fault_detection_section_is_validated(key, value, match):
    """Bad thresholds are refused with the file, section and field named."""
    d = copy.deepcopy(_raw())
    d["fault_detection"][key] = value
    with pytest.raises(CalibrationError, match=match) as ei:
        calibration_from_dict(d, "cal.toml")
    assert "cal.toml" in str(ei.value) and "fault_detection" in str(ei.value)


def test_fault_detection_section_is_required_and_closed():
    d = copy.deepcopy(_raw())
    del d["fault_detection"]
    with pytest.raises(CalibrationError, match="fault_detection"):
        calibration_from_dict(d, "cal.toml")
    d = copy.deepcopy(_raw())
    d["fault_detection"]["typo_key"] = 1.0
    with pytest.raises(CalibrationError, match="typo_key"):
        calibration_from_dict(d, "cal.toml")


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_model_speed_is_capped_where_the_driver_voltage_limit_is_unknown(sign):
    """A full-current push for 60 ms would take the free screw model far beyond the approach
    speed; the firmware does not know the driver's voltage limit, so the model stops at 1.2 x
    the approach speed, and an encoder running at that cap shows no residual."""
    cal, obs, ctrl, pl = _parts("brdct")
    ctrl.mode = int(ActuatorMode.TORQUE)
    ctrl.current_cmd_A = sign * cal.actuator.current_limit_A
    cap = pl.v_cap
    step = sign * cap * TICK / pl.travel_per_count
    # 120 ticks at the cap are ~6500 counts: backward from 7500 so as to stay off the retracted
    # stop at count 0 (there the stop holds the model screw)
    x = 4000.0 if sign > 0.0 else 7500.0
    for _ in range(120):
        x += step
        obs.update(int(round(x)), 0.0)
        pl.update(0, obs, ctrl, True, True)
    assert abs(pl.v_model[0]) <= cap * (1.0 + 1e-9)
    assert abs(pl.v_residual[0]) < pl.v_residual_max


# --- independence of the controller's choices (campaign rows after the robust controller) ---
@pytest.mark.parametrize("variant", VARIANTS)
def test_seize_check_judges_the_raw_force_reading_not_the_corrected_one(variant):
    """The seize check balances the motor force against the force sensor's raw reading, whatever
    force the observer was fed (the part-friction DOB's correction runs only when the controller
    asks for it): an unbalance only in the raw reading is a seizure, one only in the observer's
    force is not."""
    cal, obs, ctrl, pl = _parts(variant)
    q = _engaged_q(obs)
    enc = _count_of(obs, q)
    f = obs.maps.actuator_force_model(q, 0.0) / obs.maps.force_lever
    ctrl.mode = int(ActuatorMode.TORQUE)
    ctrl.current_cmd_A = f / pl.kF                  # balances the reading f
    seized_raw = seized_obs = False
    for _ in range(80):
        obs.update(enc, f)                          # observer: balanced
        pl.update(0, obs, ctrl, True, True, f - 400.0)   # raw reading 400 N lower: unbalanced
        seized_raw = seized_raw or pl.seized[0]
    _, obs, ctrl, pl = _parts(variant)
    ctrl.mode = int(ActuatorMode.TORQUE)
    ctrl.current_cmd_A = f / pl.kF
    for _ in range(80):
        obs.update(enc, f - 400.0)                  # observer: unbalanced
        pl.update(0, obs, ctrl, True, True, f)      # raw reading: balanced
        seized_obs = seized_obs or pl.seized[0]
    assert seized_raw and not seized_obs


# --- seize check against a simulated healthy screw (braking travel, chatter, stale frames) ----
def _screw_run(variant, net_of_tick, ticks, v0, seize_tick=None, fc_true=None, substeps=20,
               stale=(), part_friction=0.0):
    """A screw of the calibration's m_eq with Coulomb friction ``fc_true`` (default the
    calibration's F_c) and viscous c_v, driven through the driver's first-order current loop by
    the command that leaves ``net_of_tick(t)`` [N] of unbalance against a constant pack force,
    integrated in ``substeps`` per tick; the encoder is the floored count of its travel. It moves
    at ``v0`` [m/s] (steady, friction balanced) for 40 ticks before t = 0; from ``seize_tick`` on
    it is frozen. Ticks in ``stale`` repeat the last sensor frame (same sensor tick and values).
    The force sensor reads the pack force times 1 + part_friction tanh(v / 0.1 mm/s) (the bench's
    part-friction error). Returns (first seized tick >= 0 or -1, travel [counts] over t >= 0, pl)."""
    cal, obs, ctrl, pl = _parts(variant)
    a = cal.actuator
    fc = a.coulomb_friction_N if fc_true is None else fc_true
    c_v = a.viscous_friction_Ns_per_m
    q = _engaged_q(obs)
    f = obs.maps.actuator_force_model(q, 0.0) / obs.maps.force_lever
    tpc = pl.travel_per_count
    x = _count_of(obs, q) * tpc + 0.37 * tpc
    v = v0
    h = TICK / substeps
    ctrl.mode = int(ActuatorMode.TORQUE)
    cruise = (f + (fc + c_v * v0 if v0 > 0 else -fc + c_v * v0 if v0 < 0 else 0.0)) / pl.kF
    i = cruise
    first = -1
    x_start = None
    sensor_tick = 0
    enc = math.floor(x / tpc)
    for t in range(-40, ticks):
        cmd = cruise if t < 0 else (f + net_of_tick(t)) / pl.kF
        for _ in range(substeps):
            i += (cmd - i) * (h / a.current_loop_tau_s)
            if seize_tick is not None and t >= seize_tick:
                v = 0.0
                continue
            net = pl.kF * i - f
            if v == 0.0 and -fc <= net <= fc:
                continue
            if v > 0.0 or (v == 0.0 and net > 0.0):
                net -= fc + c_v * v
            else:
                net += fc - c_v * v
            v_new = v + h * net * pl.inv_m
            v = 0.0 if v * v_new < 0.0 else v_new
            x += h * v
        if t == 0:
            x_start = x
        ctrl.current_cmd_A = cmd
        if t not in stale:
            sensor_tick += 1
            enc = math.floor(x / tpc)
            f_meas = f * (1.0 + part_friction * math.tanh(v / 1.0e-4))
        pl.sensor_tick = sensor_tick
        obs.update(enc, f_meas)
        pl.update(0, obs, ctrl, True, True)
        if t >= 0 and pl.seized[0] and first < 0:
            first = t
    return first, (x - x_start) / tpc, pl


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("sign", (1.0, -1.0))
@pytest.mark.parametrize("fc_scale", (0.0, 1.0, 5.0))
def test_a_healthy_reversal_never_trips(variant, sign, fc_scale):
    """A healthy screw moving at 20 mm/s when the loop commands a 400 N unbalance against the
    motion brakes (~50 counts), stands still for a few ticks at its turn and moves back. The
    check's model screw starts at the slowest speed the encoder proves and brakes harder (its
    friction is F_c + margin): it never predicts more travel than the screw makes, for any true
    friction up to F_c + margin (5 F_c = 40 N < 40 N + 8 % |F| + F_c). Never seized."""
    first, travel, _ = _screw_run(variant, lambda t: -sign * 400.0, 200, sign * 0.02,
                                  fc_true=fc_scale * load_calibration(default_calibration_path(variant)).actuator.coulomb_friction_N)
    assert first < 0
    assert sign * travel < -20.0       # it did turn and move back (the reversal happened)


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("sign", (1.0, -1.0))
def test_a_screw_seized_at_speed_is_found_while_a_free_one_would_still_brake(variant, sign):
    """The same reversal with the screw frozen at t = 0 (moving at 20 mm/s, 6 counts per tick):
    a free screw would brake through ~50 counts, so the seizure is evidence during the braking
    already -- found when the model's braking travel from the proven speed (5 counts per tick,
    decelerating at (400 N + F_c + margin) / m_eq) passes 20 counts, well before the travel from
    rest that the unbalance alone drives would (the old check waited for that)."""
    from_rest, _ = _hold(variant, -sign * 400.0, 120)
    first, travel, pl = _screw_run(variant, lambda t: -sign * 400.0, 120, sign * 0.02, seize_tick=0)
    assert travel == 0.0
    _, obs, _, _ = _parts(variant)
    f = obs.maps.actuator_force_model(_engaged_q(obs), 0.0) / obs.maps.force_lever
    # the model screw covers 20 counts by t with v_lb t - dec t^2 / 2 = 20 counts
    v_lb = 5 * pl.travel_per_count / TICK
    dec = (400.0 + pl.net_N + pl.net_rel * f) * pl.inv_m
    s20 = pl.seize_travel_m
    t20 = (v_lb - math.sqrt(v_lb * v_lb - 2.0 * dec * s20)) / dec
    assert 0 < first <= t20 / TICK + 2, (first, t20 / TICK)
    assert first < from_rest


@pytest.mark.parametrize("variant", VARIANTS)
def test_a_current_chattering_around_the_balance_creeps_the_screw_without_a_trip(variant):
    """The sweep's tie-up false positive (docs/faults.md): the force loop's current chatters at
    1 kHz, leaving +-190 N of unbalance on alternate ticks around the balance. A healthy screw only
    creeps forward (~0.2 mm/s, one encoder count every ~20 ticks). One count in one tick proves
    no speed at all (the travel may be just past an edge), so each window starts from rest, and
    the model's friction opposes its own motion: it creeps too. Never seized over 1 s."""
    # the sweep run's force sensor has 3.3 % part friction: its reading follows the creep
    first, travel, _ = _screw_run(variant, lambda t: 205.0 if t % 2 else -190.0, 2000, 0.0,
                                  part_friction=0.033)
    assert travel > 10.0               # it crept (the scenario is the creeping one)
    assert travel < 2000 / 2.0         # ... slowly: below one count per two ticks
    assert first < 0


def test_a_one_count_step_proves_no_speed():
    """An encoder window ends with a 1-count step in one tick while a 150 N unbalance pulls the
    other way (the sweep's tie-up: the screw creeps forward through a chattering current). The
    new window's model speed is 0 -- the screw may have moved anything between 0 and 2 counts in
    that tick -- not the 3.3 mm/s of one count per tick (which the old check then ran through 20
    counts of expected braking travel: code 34 on a healthy screw). A 4-count step proves at least
    3 counts per tick, less half a tick of braking."""
    cal, obs, ctrl, pl = _parts("brdct")
    q = _engaged_q(obs)
    enc = _count_of(obs, q)
    f = obs.maps.actuator_force_model(q, 0.0) / obs.maps.force_lever
    ctrl.mode = int(ActuatorMode.TORQUE)
    ctrl.current_cmd_A = (f - 150.0) / pl.kF
    for c in [enc] * 10 + [enc + 1, enc + 2, enc + 3]:    # the last tick step is 1 count
        obs.update(c, f)
        pl.update(0, obs, ctrl, True, True)
    assert pl.net_force_N[0] < -(pl.net_N + pl.net_rel * f)      # the unbalance opposes the step
    assert pl.enc_ref[0] == enc + 3 and pl.v_exp[0] == 0.0
    obs.update(enc + 7, f)
    pl.update(0, obs, ctrl, True, True)
    v3 = 3 * pl.travel_per_count / TICK
    assert 0.9 * v3 < pl.v_exp[0] <= v3


@pytest.mark.parametrize("variant", VARIANTS)
def test_a_repeated_sensor_frame_is_no_new_evidence(variant):
    """Late or lost frames keep the last sensor frame valid: the encoder count repeats although a
    screw moving at 95 mm/s (28 counts per tick) moved on. A repeated frame (same sensor tick) is
    skipped, and the window after a gap restarts from rest: no trip over 6 repeated ticks. The
    same screw really frozen (new frames, encoder still) is found within 2 ticks."""
    first, _, _ = _screw_run(variant, lambda t: 0.0, 60, 0.095, stale=range(10, 16))
    assert first < 0
    first, _, _ = _screw_run(variant, lambda t: 0.0, 60, 0.095, seize_tick=10)
    assert 10 <= first <= 12




# Clutch 2's actuator in a power-on down-shift of the envelope (conventional pack, MuModelError
# +0.4, bench mu x 1.2, 80 degC, mu adaptation episodes of 50 ms), 5590-5637 ticks (0.5 ms), as
# the check saw it: encoder count (from the first row), raw force reading [N], the current
# command the sensors had seen [A]. Nothing is seized: the loaded screw moves out at ~1 count per
# tick, its loop pulls it back with ~-800 N of unbalance for three ticks (5619-5621) and then
# holds a pull of -160..-30 N; the true screw brakes its forward motion (2.75 mm/s at 5621) and
# creeps back at up to 2 mm/s, 4 counts in 16 ticks.
_REVERSAL = [
    (0, 191.8, 2.2299),
    (0, 191.0, 2.2945),
    (1, 191.0, 2.3374),
    (1, 191.2, 2.0023),
    (1, 191.4, 2.1387),
    (1, 191.6, 2.2294),
    (1, 191.4, 2.2897),
    (2, 191.6, 2.3295),
    (2, 191.4, 1.9924),
    (2, 191.8, 2.1275),
    (2, 191.8, 2.2172),
    (2, 191.8, 2.2767),
    (3, 192.4, 9.9311),
    (4, 192.0, 10.1117),
    (5, 193.2, 10.3891),
    (7, 193.6, 10.7403),
    (9, 194.8, 2.7458),
    (11, 195.4, 0.8911),
    (13, 196.2, 0.6702),
    (15, 197.0, 0.5157),
    (17, 197.6, 0.4056),
    (19, 199.0, 0.3249),
    (21, 199.0, 0.2637),
    (22, 200.4, 0.2156),
    (24, 200.6, 0.5395),
    (25, 201.2, 8.0044),
    (27, 202.0, 8.7788),
    (29, 203.0, 9.0888),
    (32, 203.4, 0.9114),
    (34, 204.4, -7.1562),
    (35, 205.6, -7.6556),
    (36, 206.6, -7.7857),
    (37, 206.8, -0.5984),
    (37, 206.8, 0.0189),
    (37, 206.8, 0.4776),
    (37, 197.0, 0.7792),
    (37, 187.4, 0.976),
    (37, 187.8, 1.103),
    (37, 187.4, 1.1833),
    (37, 187.2, 1.2325),
    (36, 187.2, 1.261),
    (36, 187.0, 1.6391),
    (35, 187.2, 1.5267),
    (35, 186.6, 1.8109),
    (34, 186.0, 1.6359),
    (34, 186.0, 1.8783),
    (33, 185.6, 1.6755),
    (33, 185.8, 1.8993),
]


def _replay(rows, freeze_at=None):
    """Feed ``rows`` to a fresh check (clutch index 0 of the conventional calibration, the same
    actuator); from row ``freeze_at`` on the encoder stays at that row's count (a screw seized
    there). Returns the first row with the seize flag, -1 if none."""
    cal, obs, ctrl, pl = _parts("conventional")
    ctrl.mode = int(ActuatorMode.TORQUE)          # the on-coming clutch's loop in that phase
    first = -1
    for i, (d, f, cmd) in enumerate(rows):
        if freeze_at is not None and i >= freeze_at:
            d = rows[freeze_at][0]
        pl.sensor_tick = i
        ctrl.current_cmd_A = cmd
        obs.update(5000 + d, f)
        pl.update(0, obs, ctrl, True, True, force_N=f)
        if pl.seized[0] and first < 0:
            first = i
    return first


def test_a_loaded_screw_reversing_from_a_slow_step_is_not_seized():
    """The recorded reversal above ended in FAULT_ACT_SEIZED2 at its last row: the model screw
    had started the window at rest (a one-count step proves no speed), so the pull reversed it at
    once and it ran 20 counts back (-4.5 mm/s) while the true screw was still braking its forward
    motion. The window's far model starts at the fastest speed the step allows (2 counts per
    tick) and stays in the encoder band; the backward travel counts only as far as that model
    runs back: no seize on this run. A screw seized at row 26, under the same commands, is still
    found within 20 ms (15 rows here)."""
    assert _replay(_REVERSAL) == -1
    first = _replay(_REVERSAL, freeze_at=26)
    assert first > 26 and (first - 26) * TICK < 0.020, first

