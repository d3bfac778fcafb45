"""Fault monitor (firmware_py/fault_monitor.py) on its own, with the shipped strategy limits and
calibrations and the firmware's real torque observers/actuator controllers: every plausibility
check trips on the physical symptom it is for and not on the nominal neighbour, the debounce
counts ticks, safety codes latch until RESET_FAULT with the condition gone, warnings are held
for warning_hold_s and the higher one wins, FaultFlags has one bit per group."""
from __future__ import annotations

from types import SimpleNamespace

import pytest

from firmware_py import fault_monitor as fm
from firmware_py.actuator_control import ActuatorMode, ClutchActuatorController
from firmware_py.calibration import default_calibration_path, load_calibration
from firmware_py.cli import DEFAULT_STRATEGY
from firmware_py.strategy import load_strategy
from firmware_py.torque_observer import ClutchTorqueObserver

TICK = 0.0005
S = load_strategy(DEFAULT_STRATEGY)
LIM = S.plausibility


def _mon():
    return fm.FaultMonitor(S, TICK)


def _noise(i):
    # a live force sensor: never bit-identical twice in a row, |dF| a few N
    return 100.0 + (i % 7) * 0.6


def _tick(f, i, e1=1000, e2=1000, f1=None, f2=None, w=50.0, ok=True, inputs=True, reset=False):
    f.reset_requested = reset
    f.update(ok, e1, e2, _noise(i) if f1 is None else f1, _noise(i + 3) if f2 is None else f2, w, inputs)
    return f.finish_tick()


def test_nominal_inputs_raise_nothing():
    f = _mon()
    for i in range(400):
        assert _tick(f, i) == 0
    assert f.flags == 0 and f.status_code == 0


@pytest.mark.parametrize("kw,code", [
    ({"f1": 1995.0, "w_f1": 1985.0}, fm.FAULT_FORCE1), ({"f2": -1995.0, "w_f2": -1985.0}, fm.FAULT_FORCE2),
    ({"e1": -500}, fm.FAULT_ENCODER1), ({"e2": 20000}, fm.FAULT_ENCODER2),
    ({"w": 700.0}, fm.FAULT_SPEED), ({"w": -700.0}, fm.FAULT_SPEED),
])
def test_range_checks_latch_after_the_debounce(kw, code):
    """A reading outside its plausible range for fault_debounce_s (4 ticks) latches its code; 3
    ticks and a good tick in between do not."""
    f = _mon()
    # a force at the range end is reached smoothly (a jump would be the noise check's)
    warm = {k[2:]: v for k, v in kw.items() if k.startswith("w_")}
    kw = {k: v for k, v in kw.items() if not k.startswith("w_")}
    for i in range(400):          # 10 N per tick up to the warm value, then live noise
        _tick(f, i, **{k: (min(abs(v), 10.0 * i) * (1 if v > 0 else -1)) + 0.4 * (i % 3) for k, v in warm.items()})
    for i in range(3):
        assert _tick(f, i, **{k: (v + 0.2 * i if isinstance(v, float) else v) for k, v in kw.items()}) == 0
    _tick(f, 5, **{k: v + 0.2 for k, v in warm.items()})
    for i in range(3):
        assert _tick(f, i, **{k: (v + 0.2 * i if isinstance(v, float) else v) for k, v in kw.items()}) == 0
    assert _tick(f, 9, **kw) == code
    assert f.latched_at_tick == f.ticks
    # latched: stays after the condition has gone, cleared by RESET_FAULT once it has
    back = {k: v + 0.2 for k, v in warm.items()}
    assert _tick(f, 10, reset=False, **back) == code
    assert _tick(f, 11, reset=True, **back) == 0


def test_reset_is_refused_while_the_condition_is_active():
    f = _mon()
    for i in range(5):
        _tick(f, i, f1=1999.0)
    assert _tick(f, 6, f1=1999.0, reset=True) == fm.FAULT_FORCE1


def test_input_timeout_after_valid_inputs_latches_at_once():
    """Sensor frames gone after having been valid: code 1 on the same tick; control inputs
    invalid with valid sensors: also code 1 (1 tick)."""
    f = _mon()
    f.update(False, 0, 0, 0.0, 0.0, 0.0, False)
    assert f.finish_tick() == 0           # never valid yet: INIT waits, no fault
    _tick(f, 1)
    f.update(False, 0, 0, 0.0, 0.0, 0.0, False)
    assert f.finish_tick() == fm.FAULT_INPUT_TIMEOUT
    f = _mon()
    _tick(f, 1)
    assert _tick(f, 2, inputs=False) == fm.FAULT_INPUT_TIMEOUT


@pytest.mark.parametrize("k", [0, 1])
def test_stuck_force_sensor(k):
    """A bit-identical reading for stuck_ticks ticks is a stuck sensor; one tick less is not."""
    f = _mon()
    key = "f1" if k == 0 else "f2"
    for i in range(LIM.stuck_ticks):
        assert _tick(f, i, **{key: 321.0}) == 0
    for i in range(fm.FaultMonitor(S, TICK).debounce_ticks):
        code = _tick(f, i, **{key: 321.0})
    assert code == fm.FAULT_FORCE_STUCK1 + k


@pytest.mark.parametrize("k", [0, 1])
def test_noisy_force_sensor(k):
    """|dF| of 200 N every tick drives the EWMA above noise_dF_N: noisy sensor."""
    f = _mon()
    key = "f1" if k == 0 else "f2"
    code = 0
    for i in range(200):
        code = _tick(f, i, **{key: 500.0 + (200.0 if i % 2 else 0.0)})
        if code:
            break
    assert code == fm.FAULT_FORCE_NOISY1 + k


def test_speed_dropout_after_motion_and_at_standstill_while_driving():
    f = _mon()
    _tick(f, 0)
    f.check_speeds(True, 50.0, 40.0, 30.0)
    f.finish_tick()
    code = 0
    for i in range(6):
        _tick(f, i)
        f.check_speeds(True, 0.0, 0.0, 0.0)
        code = f.finish_tick()
    assert code == fm.FAULT_SPEED_DROPOUT
    # at standstill without PS torque: no dropout however long
    f = _mon()
    for i in range(200):
        _tick(f, i)
        f.check_speeds(True, 0.0, 0.0, 0.0, driving=False)
        assert f.finish_tick() == 0
    # ... with PS torque requested for dropout_standstill_ticks: dropout
    code = 0
    for i in range(LIM.dropout_standstill_ticks + 8):
        _tick(f, i)
        f.check_speeds(True, 0.0, 0.0, 0.0, driving=True)
        code = f.finish_tick()
    assert code == fm.FAULT_SPEED_DROPOUT
    # invalid sensors: no check
    f = _mon()
    f.check_speeds(False, 0.0, 0.0, 0.0, driving=True)
    assert f._zero_ticks == 0


def test_speed_dropout_counter_clears_on_motion():
    f = _mon()
    _tick(f, 0)
    f.check_speeds(True, 50.0, -60.0, 30.0)
    assert f._w_ref == 60.0
    for i in range(2):
        f.check_speeds(True, 0.0, 0.0, 0.0)
    f.check_speeds(True, 1.0, 0.0, -80.0)
    assert f._cnt[fm.FAULT_SPEED_DROPOUT] == 0 and f._w_ref == 80.0


def _rx(**kw):
    d = dict(lost=0, crc_error=0, bad_length=0, repeated=0, out_of_order=0, unknown_id=0)
    d.update(kw)
    return SimpleNamespace(**d)


@pytest.mark.parametrize("kw,code", [
    ({"lost": 1}, fm.WARN_RX_LOST), ({"crc_error": 1}, fm.WARN_RX_CRC), ({"bad_length": 1}, fm.WARN_RX_CRC),
    ({"repeated": 1}, fm.WARN_RX_SEQUENCE), ({"out_of_order": 2}, fm.WARN_RX_SEQUENCE),
    ({"unknown_id": 4}, fm.WARN_RX_FLOOD),
])
def test_bus_warnings_show_and_are_held(kw, code):
    """A receive-supervision counter that increased shows its warning on FaultCode, for
    warning_hold_s after the last occurrence; never latched; FaultFlags bit 8192 while active."""
    f = _mon()
    _tick(f, 0)
    f.check_rx(_rx(), True, 1)
    f.finish_tick()
    f.update(True, 1000, 1000, 100.0, 101.0, 50.0, True)
    f.check_rx(_rx(**kw), True, 1)
    assert f.finish_tick() == 0 and f.status_code == code and f.flags & 8192
    hold = f.warning_hold_ticks
    for i in range(hold - 1):
        _tick(f, i + 2)
        f.check_rx(_rx(**kw), True, 1)
    assert f.status_code == code
    assert f.flags & 8192 == 0          # not seen again: the condition bit is gone
    for i in range(3):
        _tick(f, i)
    assert f.status_code == 0 and f.latched == 0


def test_late_sensor_data_and_warning_priority():
    """Data older than its running minimum by more than late_ticks: warning 43; a later, higher
    warning replaces a held lower one, a lower one does not replace a higher one."""
    f = _mon()
    _tick(f, 0)
    f.check_rx(_rx(), True, 2)
    f.check_rx(_rx(), True, 2 + LIM.late_ticks + 1)
    f.finish_tick()
    assert f.status_code == fm.WARN_RX_LATE
    f.update(True, 1000, 1000, 100.0, 101.0, 50.0, True)
    f.check_rx(_rx(lost=1), True, 2)
    f.finish_tick()
    assert f.status_code == fm.WARN_RX_LATE      # 40 < 43 while 43 is held
    f.update(True, 1000, 1000, 100.0, 101.0, 50.0, True)
    f.note_touch_point_adapted()
    f.finish_tick()
    assert f.status_code == fm.WARN_TOUCH_POINT
    f.check_rx(_rx(lost=1), False, 99)          # invalid sensors: no age check
    assert f._age_min == 2


def test_safety_fault_hides_warnings_and_phase_abort_latches_code_2():
    f = _mon()
    _tick(f, 0)
    f.note_phase_abort()
    assert f.latched == fm.FAULT_PHASE_TIMEOUT and f.status_code == fm.FAULT_PHASE_TIMEOUT
    f.note_phase_abort()              # already latched: unchanged
    assert f.latched == fm.FAULT_PHASE_TIMEOUT
    f.update(True, 1000, 1000, 100.0, 101.0, 50.0, True)
    f.check_rx(_rx(lost=3), True, 1)
    f.finish_tick()
    assert f.status_code == fm.FAULT_PHASE_TIMEOUT and f.warning == fm.WARN_RX_LOST


# --- check_clutch / check_mu with the firmware's observers -------------------------------
def _clutch(variant="brdct"):
    cal = load_calibration(default_calibration_path(variant))
    obs = ClutchTorqueObserver(cal, 1)
    ctrl = ClutchActuatorController(cal, 1, observer=obs)
    return cal, obs, ctrl


def _count(obs, q):
    return int(round(obs.maps.travel_from_q(q) / obs.maps.travel_per_count))


def _warm(f, n=12):
    for i in range(n):
        _tick(f, i)


def test_zero_torque_residual_below_the_touch_point():
    """Below the touch point eq 15 with N = 0 must be ~0: a force that leaves 2x zero_torque_Nm of
    residual for zero_torque_ticks is an encoder/force inconsistency (24); one leaving a residual
    between spring_warning_Nm and zero_torque_Nm is the spring-model warning (47)."""
    cal, obs, ctrl = _clutch()
    m = obs.maps
    q = 0.6 * m.q_touch
    enc = _count(obs, q)
    q_e = enc * m.travel_per_count * m.q_per_release_travel
    f_zero = m.actuator_force_model(q_e, 0.0) / m.force_lever
    K = m.force_arm(q_e)
    for extra_Nm, code in ((2.0 * LIM.zero_torque_Nm, fm.FAULT_POS_FORCE1),
                           (0.5 * (LIM.spring_warning_Nm + LIM.zero_torque_Nm), fm.WARN_SPRING_MODEL)):
        f = _mon()
        _warm(f)
        for i in range(LIM.zero_torque_ticks + 2):
            f.update(True, enc, 1000, f_zero + extra_Nm / K + 0.2 * (i % 2), 100.0 + (i % 3), 50.0, True)
            obs.update(enc, f_zero + extra_Nm / K)
            f.check_clutch(0, obs, ctrl, True, False)
            f.finish_tick()
        assert abs(f.zero_torque_residual[0]) > 1.0
        if code < 40:
            assert f.latched == code
        else:
            assert f.latched == 0 and f.status_code == code and f._active[code]
    # consistent force: nothing
    f = _mon()
    _warm(f)
    for i in range(40):
        _tick(f, i)
        obs.update(enc, f_zero)
        f.check_clutch(0, obs, ctrl, True, False)
        f.finish_tick()
    assert f.latched == 0 and not f._active[fm.WARN_SPRING_MODEL]


def test_impossible_mu_above_the_touch_point():
    """Above the touch point |eq 14 mu| > mu_impossible for zero_torque_ticks: code 25 on clutch 2."""
    cal, obs, ctrl = _clutch()
    m = obs.maps
    q = m.q_from_normal_force(1000.0)
    enc = _count(obs, q)
    f = _mon()
    _warm(f)
    for i in range(LIM.zero_torque_ticks + 1):
        _tick(f, i)
        obs.update(enc, 1900.0 / m.force_lever)    # 1.9 kN at 1 kN of clamp: eq 15 torque << -R_c N
        f.check_clutch(1, obs, ctrl, True, False)
        f.finish_tick()
    assert abs(obs.mu_est) > LIM.mu_impossible
    assert f.latched == fm.FAULT_POS_FORCE2


def test_check_clutch_ignores_invalid_sensors():
    cal, obs, ctrl = _clutch()
    f = _mon()
    _warm(f)
    obs.update(_count(obs, obs.maps.q_from_normal_force(2000.0)), 0.0)
    for i in range(60):
        f.check_clutch(0, obs, ctrl, False, True)
    assert f._cnt[fm.FAULT_POS_FORCE1] == 0 and f._enc_frozen[0] == 0


def _stall_run(ctrl_setup, moving=False, ticks=None):
    cal, obs, ctrl = _clutch()
    ctrl_setup(ctrl)
    f = _mon()
    _warm(f)
    ticks = ticks or LIM.stall_ticks + 8
    for i in range(ticks):
        _tick(f, i)
        enc = 2000 + (i * 5 if moving else 0)
        q_e = enc * obs.maps.travel_per_count * obs.maps.q_per_release_travel
        obs.update(enc, obs.maps.actuator_force_model(q_e, 0.0) / obs.maps.force_lever)
        f.check_clutch(0, obs, ctrl, True, True)
        f.finish_tick()
    return f


def _approach(err):
    def setup(ctrl):
        ctrl.mode = int(ActuatorMode.POSITION)
        ctrl.engaged = False
        ctrl.x_r = 0.01
        ctrl.position_ref = 0.01 + err
        ctrl.saturated = False
    return setup


def test_stall_and_slow_actuator_on_the_approach():
    """Encoder frozen for stall_ticks with a position error above stall_position_error_m: stall
    (26). Moving but with a position error above slow_position_error_m: slow (28)."""
    f = _stall_run(_approach(0.5 * (LIM.stall_position_error_m + LIM.slow_position_error_m)))
    assert f.latched == fm.FAULT_ACT_STALL1
    f = _stall_run(_approach(2.0 * LIM.slow_position_error_m), moving=True)
    assert f.latched == fm.FAULT_ACT_SLOW1
    f = _stall_run(_approach(0.5 * LIM.stall_position_error_m))
    assert f.latched == 0


def test_engaged_force_loop_stall_needs_a_saturated_current():
    def engaged(sat):
        def setup(ctrl):
            ctrl.mode = int(ActuatorMode.FORCE)
            ctrl.engaged = True
            ctrl.x_r = ctrl.position_ref = 0.01
            ctrl.saturated = sat
        return setup
    assert _stall_run(engaged(False)).latched == 0
    assert _stall_run(engaged(True)).latched == fm.FAULT_ACT_STALL1


def test_no_stall_check_in_open_loop_retract_or_safe_state():
    def open_(ctrl):
        ctrl.mode = int(ActuatorMode.OPEN)
        ctrl.saturated = True
    assert _stall_run(open_).latched == 0


def test_mu_deviation_warning_only_while_slipping_and_loaded():
    """eq 14 mu departing from the eq 34 table by more than mu_deviation while slipping: warning
    45 (never latched); locked or unloaded: nothing."""
    cal, obs, ctrl = _clutch()
    m = obs.maps
    q = m.q_from_normal_force(2000.0)
    enc = _count(obs, q)
    q_e = enc * m.travel_per_count * m.q_per_release_travel
    f = _mon()
    _warm(f)
    _tick(f, 0)
    obs.update(enc, m.actuator_force_model(q_e, 0.0) / m.force_lever)    # mu 0 vs table ~0.37
    f.check_mu(obs, False)
    f.finish_tick()
    assert f.status_code == 0
    _tick(f, 1)
    f.check_mu(obs, True)
    f.finish_tick()
    assert f.status_code == fm.WARN_MU_DEVIATION and f.latched == 0
    _tick(f, 2)
    obs.update(enc, m.actuator_force_model(q_e, obs.mu_table_value) / m.force_lever)
    f.check_mu(obs, True)
    f.finish_tick()
    assert not f._active[fm.WARN_MU_DEVIATION]
