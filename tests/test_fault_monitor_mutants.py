"""Fault monitor (firmware_py/fault_monitor.py): the exact detection times, boundaries, clutch-2
paths and recoveries that the mutation run (scripts/mutation.sh, docs/faults.md "Mutation
results") found unchecked by tests/test_fault_monitor.py. Each test names the behaviour it pins;
expected tick counts are derived from the shipped limits (params/firmware_strategy.toml), never
written as bare numbers."""
from __future__ import annotations

import pytest

from firmware_py import fault_monitor as fm
from firmware_py.actuator_control import ActuatorMode

# the rig of tests/test_fault_monitor.py: tick, limits, a live sensor, one monitor tick, rx
# counters, a clutch's observer and controller
from test_fault_monitor import LIM, S, TICK, _count, _noise, _rx, _tick
from test_fault_monitor import _clutch as _fm_clutch

DEB = fm.FaultMonitor(S, TICK).debounce_ticks      # fault_debounce_s / tick (4)


def _mon(tick_s=TICK):
    return fm.FaultMonitor(S, tick_s)


# --- construction: debounce and hold at a coarse tick, the fresh state --------------------
def test_a_tick_longer_than_the_debounce_time_debounces_over_one_tick():
    """fault_debounce_s shorter than the tick rounds to 0 ticks: the debounce is one tick (a
    range fault latches on the first implausible tick), not two."""
    tick_s = 4.0 * S.fault_debounce_s
    assert round(S.fault_debounce_s / tick_s) == 0
    f = _mon(tick_s)
    assert f.debounce_ticks == 1
    assert _tick(f, 0, e1=S.encoder_plausible_max_count + 1) == fm.FAULT_ENCODER1


def test_a_tick_longer_than_the_warning_hold_holds_a_warning_one_tick():
    """warning_hold_s shorter than the tick: a bus warning is shown on the tick it happened and
    gone on the next (hold of one tick, not two)."""
    tick_s = 4.0 * LIM.warning_hold_s
    f = _mon(tick_s)
    assert f.warning_hold_ticks == 1
    _tick(f, 0)
    f.check_rx(_rx(), True, 1)
    f.finish_tick()
    f.update(True, 1000, 1000, 100.0, 101.0, 50.0, True)
    f.check_rx(_rx(lost=1), True, 1)
    f.finish_tick()
    assert f.status_code == fm.WARN_RX_LOST
    _tick(f, 2)
    f.check_rx(_rx(lost=1), True, 1)
    f.finish_tick()
    assert f.status_code == fm.FAULT_NONE


def test_fresh_monitor_reports_nothing_and_no_latch_tick():
    """Before the first tick FaultCode (status_code), the held warning and the latched code are 0
    and latched_at_tick is -1 (no latch); ticks counts update() calls from 0."""
    f = _mon()
    assert f.status_code == 0 and type(f.status_code) is int
    assert f.warning == 0 and type(f.warning) is int
    assert f.latched == 0 and f.latched_at_tick == -1 and f.ticks == 0


def test_latched_at_tick_is_the_update_count_of_the_latch_and_minus_one_after_reset():
    """latched_at_tick is the number of the tick (update() calls, counted from 1) on which the
    code latched; RESET_FAULT with the condition gone sets it back to -1. A phase abort (code 2)
    records its tick too."""
    f = _mon()
    n_good = 5
    for i in range(n_good):
        _tick(f, i)
    for i in range(DEB):
        _tick(f, i, e2=S.encoder_plausible_min_count - 1)
    assert f.latched == fm.FAULT_ENCODER2 and f.latched_at_tick == n_good + DEB
    _tick(f, 0, reset=True)
    assert f.latched == 0 and f.latched_at_tick == -1
    _tick(f, 1)
    f.note_phase_abort()
    assert f.latched == fm.FAULT_PHASE_TIMEOUT and f.latched_at_tick == n_good + DEB + 2


def test_no_driver_request_is_not_a_reset():
    """A fresh monitor whose caller never sets reset_requested keeps a latched fault after the
    condition has gone (only RESET_FAULT recovers)."""
    f = _mon()
    for i in range(DEB):
        f.update(True, S.encoder_plausible_max_count + 1, 1000, _noise(i), _noise(i + 3), 50.0, True)
        f.finish_tick()
    assert f.latched == fm.FAULT_ENCODER1
    for i in range(5):
        f.update(True, 1000, 1000, _noise(i), _noise(i + 3), 50.0, True)
        assert f.finish_tick() == fm.FAULT_ENCODER1
    assert f.flags == 0


def test_control_inputs_never_valid_yet_with_valid_sensors_is_no_timeout():
    """At start-up the sensor frame can be valid before the driver-request frame: no input
    timeout until the control inputs have been valid once."""
    f = _mon()
    for i in range(3 * DEB):
        assert _tick(f, i, inputs=False) == 0
    assert _tick(f, 0, inputs=True) == 0
    assert _tick(f, 1, inputs=False) == fm.FAULT_INPUT_TIMEOUT


def test_update_without_inputs_valid_means_valid_inputs():
    """update()'s inputs_valid defaults to valid: a caller that passes the sensor values only
    never gets an input timeout from it."""
    f = _mon()
    f.update(True, 1000, 1000, 100.0, 101.0, 50.0, True)
    f.finish_tick()
    for i in range(3 * DEB):
        f.update(True, 1000, 1000, _noise(i), _noise(i + 3), 50.0)
        assert f.finish_tick() == 0


# --- range checks: the limits themselves are plausible ------------------------------------
@pytest.mark.parametrize("which", ["e1", "e2"])
def test_encoder_range_is_inclusive(which):
    """An encoder count of exactly encoder_plausible_min/max_count is plausible; one count
    beyond either is not."""
    for e, code in ((S.encoder_plausible_min_count, 0), (S.encoder_plausible_max_count, 0),
                    (S.encoder_plausible_min_count - 1, 1), (S.encoder_plausible_max_count + 1, 1)):
        f = _mon()
        for i in range(DEB + 2):
            got = _tick(f, i, **{which: e})
        want = (fm.FAULT_ENCODER1 if which == "e1" else fm.FAULT_ENCODER2) if code else 0
        assert got == want, (which, e)


@pytest.mark.parametrize("k", [0, 1])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_force_at_exactly_the_plausible_limit_is_plausible(k, sign):
    """A force reading of exactly +-force_plausible_max_N is plausible (the limit is 'beyond')."""
    f = _mon()
    top = sign * S.force_plausible_max_N
    # reached smoothly (a jump is the noise check's), then alternating limit / just inside
    for i in range(400):
        v = sign * min(S.force_plausible_max_N - 1.0, 10.0 * i) + 0.3 * (i % 3)
        _tick(f, i, **{("f1" if k == 0 else "f2"): v})
    assert f.latched == 0
    for i in range(3 * DEB):       # fewer than stuck_ticks identical readings
        assert _tick(f, i, **{("f1" if k == 0 else "f2"): top}) == 0


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_speed_at_exactly_the_plausible_limit_is_plausible(sign):
    """A PS speed of exactly +-speed_plausible_max_rad_s is plausible."""
    f = _mon()
    for i in range(3 * DEB):
        assert _tick(f, i, w=sign * S.speed_plausible_max_rad_s) == 0


def test_two_active_conditions_show_both_fault_flags_bits():
    """FaultFlags ORs the bits of all active conditions: PS speed out of range (bit 32) and
    clutch-2 encoder out of range (bit 16) together give 48."""
    f = _mon()
    for i in range(DEB):
        _tick(f, i, w=S.speed_plausible_max_rad_s + 10.0, e2=S.encoder_plausible_max_count + 5)
    assert f.flags == fm._BIT[fm.FAULT_SPEED] | fm._BIT[fm.FAULT_ENCODER2]


# --- force sensor: EWMA and stuck counter --------------------------------------------------
def test_constant_zero_reading_has_zero_noise_measure_on_both_sensors():
    """A perfectly constant reading of 0 N (both sensors) has no second difference: the noise
    EWMA and its recorded maximum stay exactly 0."""
    f = _mon()
    for i in range(50):
        f.update(True, 1000, 1000, 0.0, 0.0, 50.0, True)
        f.finish_tick()
    assert f.dF_ewma_max == [0.0, 0.0] and f._dF_ewma == [0.0, 0.0]


@pytest.mark.parametrize("k", [0, 1])
def test_noise_measure_is_the_mean_magnitude_of_the_second_difference(k):
    """Alternating sensor noise of amplitude a (F = F0 +- a) has |d2F| = 4a every tick: the EWMA
    of |d2F| converges to 4a (a magnitude: positive and negative d2F count alike), also for
    |d2F| below 1 N."""
    a = 0.2
    f = _mon()
    for i in range(400):
        v = 100.0 + (a if i % 2 else -a)
        f.update(True, 1000, 1000, v if k == 0 else 100.0 + i, v if k == 1 else 100.0 + i, 50.0, True)
        f.finish_tick()
    assert f._dF_ewma[k] == pytest.approx(4.0 * a, rel=0.05)


@pytest.mark.parametrize("k", [0, 1])
def test_dead_force_sensor_at_zero_from_power_on_is_stuck_after_stuck_ticks(k):
    """A sensor reading exactly 0 N from power-on (dead supply) is stuck: the condition is on
    after stuck_ticks identical readings (the reset value 0 N counts as the previous reading),
    the code latches debounce_ticks - 1 ticks later, not earlier."""
    key = "f1" if k == 0 else "f2"
    f = _mon()
    t_latch = LIM.stuck_ticks + DEB - 1
    for i in range(t_latch - 1):
        assert _tick(f, i, **{key: 0.0}) == 0, i
    assert _tick(f, 0, **{key: 0.0}) == fm.FAULT_FORCE_STUCK1 + k


@pytest.mark.parametrize("k", [0, 1])
def test_sensor_sticking_after_live_noise_latches_exactly_on_time(k):
    """After live readings the sensor sticks at a value: the first stuck reading still differs
    from the last live one, stuck_ticks identical repeats follow, then debounce_ticks: one tick
    before that nothing is latched."""
    key = "f1" if k == 0 else "f2"
    f = _mon()
    for i in range(20):
        _tick(f, i)
    t_latch = 1 + LIM.stuck_ticks + DEB - 1
    for i in range(t_latch - 1):
        assert _tick(f, i, **{key: 321.0}) == 0, i
    assert _tick(f, 0, **{key: 321.0}) == fm.FAULT_FORCE_STUCK1 + k


def test_clutch2_stuck_sensor_recovers_and_an_interrupted_stick_restarts_the_debounce():
    """Clutch 2: a stuck sensor that lives again clears its condition (FaultFlags bit 128 off)
    and RESET_FAULT recovers; a stuck condition interrupted before the debounce has run out
    restarts its count."""
    f = _mon()
    for i in range(LIM.stuck_ticks + 1):
        _tick(f, i, f2=321.0)
    # stuck condition counting (1 tick): a live reading resets it
    assert f._cnt[fm.FAULT_FORCE_STUCK2] >= 1
    _tick(f, 0)
    assert f._cnt[fm.FAULT_FORCE_STUCK2] == 0
    for i in range(LIM.stuck_ticks + DEB):
        _tick(f, i, f2=321.0)
    assert f.latched == fm.FAULT_FORCE_STUCK2 and f.flags & 128
    _tick(f, 1)
    assert f.flags & 128 == 0
    assert _tick(f, 2, reset=True) == 0


def test_clutch2_noisy_sensor_condition_clears_when_the_noise_stops():
    """Clutch 2: the noisy condition ends once the EWMA falls below noise_dF_N again: FaultFlags
    bit 128 off and RESET_FAULT recovers."""
    f = _mon()
    i = 0
    while f.latched == 0:
        _tick(f, i, f2=500.0 + (200.0 if i % 2 else 0.0))
        i += 1
        assert i < 400
    assert f.latched == fm.FAULT_FORCE_NOISY2
    for j in range(400):
        _tick(f, j)
        if f.flags & 128 == 0:
            break
    assert f.flags & 128 == 0 and f._dF_ewma[1] <= LIM.noise_dF_N
    assert _tick(f, 1, reset=True) == 0


def test_sensors_first_valid_with_a_clamped_clutch_is_not_noise():
    """Sensors becoming valid for the first time with clutch 1 clamped (1.5 kN, a steady live
    reading): no noisy-sensor fault -- the step from 'no reading' is not sensor noise."""
    f = _mon()
    for i in range(100):
        _tick(f, i, f1=1500.0 + 0.2 * (i % 3))
    assert f.latched == 0


@pytest.mark.parametrize("k", [0, 1])
def test_noise_measure_primes_on_exactly_the_first_two_readings(k):
    """The first reading has no predecessor and the second no first difference: neither enters
    the noise EWMA, whatever their values (exactly 0 after two readings 1500 N, 1510 N). The
    third is the first counted, with the true second difference of the three readings:
    |(F3 - F2) - (F2 - F1)| = |20 - 10| N, so the EWMA is noise_ewma_alpha x 10 N."""
    f = _mon()
    other = 100.0
    for v in (1500.0, 1510.0):
        f.update(True, 1000, 1000, v if k == 0 else other, v if k == 1 else other, 50.0, True)
        f.finish_tick()
        assert f._dF_ewma[k] == 0.0 and f.dF_ewma_max[k] == 0.0
    f.update(True, 1000, 1000, 1530.0 if k == 0 else other, 1530.0 if k == 1 else other, 50.0, True)
    f.finish_tick()
    assert f._dF_ewma[k] == pytest.approx(LIM.noise_ewma_alpha * 10.0, rel=1e-12)
    assert f.dF_ewma_max[k] == f._dF_ewma[k]


# --- bus warnings ----------------------------------------------------------------------------
def test_first_tick_with_zero_bus_counters_raises_no_bus_warning():
    """All receive counters 0 on the very first tick: nothing was lost, no warning."""
    f = _mon()
    _tick(f, 0)
    f.check_rx(_rx(), True, 1)
    f.finish_tick()
    assert f.status_code == 0 and f.flags == 0


@pytest.mark.parametrize("kw,code", [
    ({"crc_error": 1, "bad_length": 1}, fm.WARN_RX_CRC),
    ({"repeated": 1, "out_of_order": 1}, fm.WARN_RX_SEQUENCE),
])
def test_two_counters_of_one_warning_rising_together_raise_it(kw, code):
    """A CRC error and a bad-length frame (or a repeated and an out-of-order frame) in the same
    tick: the combined count rose, the warning shows."""
    f = _mon()
    _tick(f, 0)
    f.check_rx(_rx(), True, 1)
    f.finish_tick()
    _tick(f, 1)
    f.check_rx(_rx(**kw), True, 1)
    f.finish_tick()
    assert f.status_code == code


def test_data_one_tick_older_than_usual_is_not_late():
    """late_ticks = 1: sensor data late_ticks older than its minimum age is normal jitter; one
    tick more is the late warning."""
    f = _mon()
    _tick(f, 0)
    f.check_rx(_rx(), True, 2)
    f.finish_tick()
    _tick(f, 1)
    f.check_rx(_rx(), True, 2 + LIM.late_ticks)
    f.finish_tick()
    assert f.status_code == 0
    _tick(f, 2)
    f.check_rx(_rx(), True, 2 + LIM.late_ticks + 1)
    f.finish_tick()
    assert f.status_code == fm.WARN_RX_LATE


def _warn_at(f, i, **kw):
    f.update(True, 1000, 1000, _noise(i), _noise(i + 3), 50.0, True)
    f.check_rx(_rx(**kw), True, 1)
    f.finish_tick()


def test_warning_is_shown_for_exactly_the_hold_time():
    """A bus warning shows on FaultCode on the tick it happened and the warning_hold_ticks - 1
    ticks after it; on the tick warning_hold_ticks later it is gone."""
    f = _mon()
    _warn_at(f, 0)
    _warn_at(f, 1, lost=1)
    hold = f.warning_hold_ticks
    for i in range(hold - 1):
        _warn_at(f, i + 2, lost=1)
        assert f.status_code == fm.WARN_RX_LOST, i
    _warn_at(f, 0, lost=1)
    assert f.status_code == 0


def _rx_tick(f, i, age, **kw):
    f.update(True, 1000, 1000, _noise(i), _noise(i + 3), 50.0, True)
    f.check_rx(_rx(**kw), True, age)
    return f.finish_tick()


def test_lower_warning_on_the_tick_the_higher_one_expires_replaces_it():
    """Warning 43 (late) held; warning 40 (lost) occurs on the tick 43's hold runs out: 40 shows
    (43 is no longer held), for a full hold."""
    f = _mon()
    _rx_tick(f, 0, 2)
    _rx_tick(f, 1, 2 + LIM.late_ticks + 1)
    assert f.status_code == fm.WARN_RX_LATE
    for i in range(f.warning_hold_ticks - 1):
        _rx_tick(f, i, 2)
        assert f.status_code == fm.WARN_RX_LATE
    _rx_tick(f, 0, 2, lost=1)
    assert f.status_code == fm.WARN_RX_LOST
    for i in range(f.warning_hold_ticks - 1):
        _rx_tick(f, i, 2, lost=1)
        assert f.status_code == fm.WARN_RX_LOST


def test_touch_point_warning_flag_is_set_on_its_tick_only():
    """The touch-point adaptation warning's FaultFlags bit (32768) is set on the tick of the
    adaptation and off on the next tick (the event is over; FaultCode still holds 46)."""
    f = _mon()
    _tick(f, 0)
    f.update(True, 1000, 1000, 100.0, 101.0, 50.0, True)
    f.note_touch_point_adapted()
    f.finish_tick()
    assert f.flags == fm._BIT[fm.WARN_TOUCH_POINT]
    _tick(f, 1)
    assert f.flags == 0 and f.status_code == fm.WARN_TOUCH_POINT


# --- speed dropout ---------------------------------------------------------------------------
def _speeds(f, i, w, driving=None):
    _tick(f, i)
    if driving is None:
        f.check_speeds(True, *w)
    else:
        f.check_speeds(True, *w, driving=driving)
    return f.finish_tick()


@pytest.mark.parametrize("w", [(50.0, 0.0, 0.0), (-50.0, 0.0, 0.0), (0.0, 50.0, 0.0),
                               (0.0, -50.0, 0.0), (0.0, 0.0, 50.0), (0.0, 0.0, -50.0)])
def test_dropout_after_any_one_speed_above_the_limit(w):
    """Whichever of the three speeds was above dropout_speed_rad_s (either sign) on the tick
    before, all three exactly 0 is a dropout after the debounce."""
    f = _mon()
    _speeds(f, 0, w)
    for i in range(DEB):
        code = _speeds(f, i, (0.0, 0.0, 0.0))
    assert code == fm.FAULT_SPEED_DROPOUT


def test_engine_turning_with_the_vehicle_at_rest_is_no_dropout():
    """PS at idle with both clutch shafts standing (vehicle at rest, clutches open), or only one
    clutch shaft at 0: not all three speeds are 0, no dropout."""
    f = _mon()
    _speeds(f, 0, (80.0, 60.0, 70.0))
    for i in range(3 * DEB):
        assert _speeds(f, i, (80.0, 0.0, 0.0)) == 0
        assert _speeds(f, i, (80.0, 60.0, 0.0)) == 0
        assert _speeds(f, i, (80.0, 0.0, 70.0)) == 0
        assert _speeds(f, i, (0.0, 60.0, 70.0)) == 0


def test_speed_exactly_at_the_dropout_speed_then_zero_is_no_dropout():
    """The dropout needs a speed above dropout_speed_rad_s; exactly at it, then 0, is not."""
    f = _mon()
    _speeds(f, 0, (LIM.dropout_speed_rad_s, 0.0, 0.0))
    for i in range(3 * DEB):
        assert _speeds(f, i, (0.0, 0.0, 0.0)) == 0


def test_standstill_without_driving_argument_is_no_dropout():
    """check_speeds' driving defaults to 'no PS torque requested': at standstill no dropout."""
    f = _mon()
    for i in range(LIM.dropout_standstill_ticks + 3 * DEB):
        assert _speeds(f, i, (0.0, 0.0, 0.0)) == 0


@pytest.mark.parametrize("before", ["standstill", "crawl"])
def test_standstill_while_driving_latches_exactly_on_time(before):
    """All speeds exactly 0 with PS torque requested: the condition is on after
    dropout_standstill_ticks such ticks and latches debounce_ticks - 1 ticks later, counted from
    the first driving tick whether the PS stood without torque before or crawled below
    dropout_speed_rad_s."""
    f = _mon()
    for i in range(10):
        if before == "standstill":
            _speeds(f, i, (0.0, 0.0, 0.0), driving=False)
        else:
            _speeds(f, i, (0.5 * LIM.dropout_speed_rad_s, 0.0, 0.0), driving=True)
    t_latch = LIM.dropout_standstill_ticks + DEB - 1
    for i in range(t_latch - 1):
        assert _speeds(f, i, (0.0, 0.0, 0.0), driving=True) == 0, i
    assert _speeds(f, 0, (0.0, 0.0, 0.0), driving=True) == fm.FAULT_SPEED_DROPOUT


# --- check_actuator_plausibility -----------------------------------------------------------
@pytest.mark.parametrize("k", [0, 1])
def test_encoder_force_condition_latches_after_its_own_debounce(k):
    """The encoder/force implausibility of clutch k latches 31/32 after encoder_ticks consecutive
    ticks (its own debounce, not fault_debounce_s); an interruption restarts the count."""
    n = 3 * DEB + 1
    f = _mon()
    for i in range(n - 1):
        _tick(f, i)
        f.check_actuator_plausibility(k, True, False, n)
        assert f.finish_tick() == 0
    _tick(f, 0)
    f.check_actuator_plausibility(k, False, False, n)      # condition gone: count restarts
    assert f.finish_tick() == 0 and f.flags == 0
    for i in range(n - 1):
        _tick(f, i)
        f.check_actuator_plausibility(k, True, False, n)
        assert f.finish_tick() == 0
    _tick(f, 0)
    f.check_actuator_plausibility(k, True, False, n)
    assert f.finish_tick() == fm.FAULT_ENC_FORCE1 + k
    assert f.flags == fm._BIT[fm.FAULT_ENC_FORCE1 + k]
    _tick(f, 1)
    f.check_actuator_plausibility(k, False, False, n)
    f.finish_tick()
    assert f.flags == 0
    _tick(f, 2, reset=True)
    f.check_actuator_plausibility(k, False, False, n)
    assert f.finish_tick() == 0


@pytest.mark.parametrize("k", [0, 1])
def test_seized_actuator_latches_on_its_first_tick(k):
    """The seize condition carries its own debounce (an expected travel): 33/34 latch on the
    first tick it is reported, clear with it, and RESET_FAULT then recovers."""
    f = _mon()
    _tick(f, 0)
    f.check_actuator_plausibility(k, False, True, 10)
    assert f.finish_tick() == fm.FAULT_ACT_SEIZED1 + k
    assert f.flags == fm._BIT[fm.FAULT_ACT_SEIZED1 + k]
    _tick(f, 1)
    f.check_actuator_plausibility(k, False, False, 10)
    f.finish_tick()
    assert f.flags == 0
    _tick(f, 2, reset=True)
    f.check_actuator_plausibility(k, False, False, 10)
    assert f.finish_tick() == 0


# --- check_mu_low ----------------------------------------------------------------------------
def _mu_tick(f, i, low1=False, low2=False, reset=False):
    """One monitor tick with live sensors and the mu adaptation's low flags (supervision's order:
    update, check_mu_low for both clutches, finish_tick)."""
    f.reset_requested = reset
    f.update(True, 1000, 1000, _noise(i), _noise(i + 3), 50.0, True)
    f.check_mu_low(0, low1)
    f.check_mu_low(1, low2)
    return f.finish_tick()


@pytest.mark.parametrize("k", [0, 1])
def test_mu_low_latches_on_its_first_tick_and_clears_with_the_condition(k):
    """The mu adaptation's low flag is already debounced over slip episodes: FAULT_MU_LOW1/2
    (35/36) latch on the first tick it is reported (no fault_debounce_s), only the flagged
    clutch's code and FaultFlags bit; the condition ends with the flag (bit off) and RESET_FAULT
    then recovers. Before, on nominal ticks, nothing."""
    kw = {"low1": k == 0, "low2": k == 1}
    f = _mon()
    for i in range(3 * DEB):
        assert _mu_tick(f, i) == 0
    assert _mu_tick(f, 0, **kw) == fm.FAULT_MU_LOW1 + k
    assert f.latched == fm.FAULT_MU_LOW1 + k and f.latched_at_tick == 3 * DEB + 1
    assert f.flags == fm._BIT[fm.FAULT_MU_LOW1 + k]
    assert f._active[fm.FAULT_MU_LOW1 + k] and not f._active[fm.FAULT_MU_LOW2 - k]
    _mu_tick(f, 1)
    assert f.flags == 0 and not f._active[fm.FAULT_MU_LOW1 + k]
    assert _mu_tick(f, 2, reset=True) == 0 and f.latched == 0


@pytest.mark.parametrize("k", [0, 1])
def test_mu_low_still_reported_refuses_reset_fault(k):
    """While the low flag stays set the condition stays active: RESET_FAULT is refused (the code
    stays latched) until the flag goes away."""
    kw = {"low1": k == 0, "low2": k == 1}
    f = _mon()
    _mu_tick(f, 0, **kw)
    for i in range(3):
        assert _mu_tick(f, i, reset=True, **kw) == fm.FAULT_MU_LOW1 + k
    assert f.flags == fm._BIT[fm.FAULT_MU_LOW1 + k]
    _mu_tick(f, 0)
    assert _mu_tick(f, 1, reset=True) == 0


# --- check_clutch ----------------------------------------------------------------------------
def _clutch():
    _, obs, ctrl = _fm_clutch("brdct")
    return obs, ctrl


def _spring_force(obs, enc, extra_Nm=0.0):
    m = obs.maps
    q_e = enc * m.travel_per_count * m.q_per_release_travel
    return m.actuator_force_model(q_e, 0.0) / m.force_lever + extra_Nm / m.force_arm(q_e)


def test_zero_torque_check_waits_ten_valid_ticks():
    """Below the touch point the eq 15 residual is judged from the 11th valid sensor tick on
    (the observer's filters settle first): zero_torque_residual stays 0 on both clutches for
    10 ticks and is the residual on the 11th."""
    obs, ctrl = _clutch()
    enc = _count(obs, 0.6 * obs.maps.q_touch)
    force = _spring_force(obs, enc, 2.0)
    obs.update(enc, force)
    f = _mon()
    for i in range(10):
        _tick(f, i)
        f.check_clutch(0, obs, ctrl, True, False)
        f.check_clutch(1, obs, ctrl, True, False)
        f.finish_tick()
        assert f.zero_torque_residual == [0.0, 0.0], i
    _tick(f, 10)
    f.check_clutch(0, obs, ctrl, True, False)
    f.finish_tick()
    assert f.zero_torque_residual[0] == pytest.approx(
        obs.maps.zero_torque_residual(obs.theta_br, obs.F_a, obs.F_s)) and abs(f.zero_torque_residual[0]) > 1.0


@pytest.mark.parametrize("k", [0, 1])
@pytest.mark.parametrize("extra_Nm,code", [(2.0 * LIM.zero_torque_Nm, fm.FAULT_POS_FORCE1),
                                           (0.5 * (LIM.spring_warning_Nm + LIM.zero_torque_Nm), fm.WARN_SPRING_MODEL)])
def test_zero_torque_residual_needs_zero_torque_ticks(k, extra_Nm, code):
    """A residual above zero_torque_Nm (inconsistency 24/25) or between spring_warning_Nm and it
    (warning 47) counts over zero_torque_ticks, not the shorter fault debounce; a good tick in
    between restarts the count; clutch 2 has its own code."""
    obs, ctrl = _clutch()
    enc = _count(obs, 0.6 * obs.maps.q_touch)
    f = _mon()
    for i in range(12):
        _tick(f, i)
    want = code + k if code < 40 else code

    def run(n, extra):
        obs.update(enc, _spring_force(obs, enc, extra))
        for i in range(n):
            _tick(f, i)
            f.check_clutch(k, obs, ctrl, True, False)
            f.finish_tick()
    run(LIM.zero_torque_ticks - 1, extra_Nm)
    run(1, 0.0)                                   # consistent again: the count restarts
    assert not f._active[want] and f.latched == 0
    run(LIM.zero_torque_ticks - 1, extra_Nm)
    assert not f._active[want] and f.latched == 0
    run(1, extra_Nm)
    assert f._active[want]
    assert (f.latched == want) if code < 40 else (f.status_code == want and f.latched == 0)
    run(1, 0.0)
    assert not f._active[want]


@pytest.mark.parametrize("k", [0, 1])
def test_loaded_pack_with_a_consistent_force_raises_nothing(k):
    """Above the touch point with a plausible mu (the eq 34 table value, slipping), the pack is
    judged by mu, not by the zero-torque residual: no fault, no warning, for many ticks."""
    obs, ctrl = _clutch()
    m = obs.maps
    enc = _count(obs, m.q_from_normal_force(2000.0))
    q_e = enc * m.travel_per_count * m.q_per_release_travel
    obs.update(enc, m.actuator_force_model(q_e, 0.0) / m.force_lever)
    f_mu = m.actuator_force_model(q_e, obs.mu_table_value) / m.force_lever
    f = _mon()
    for i in range(3 * LIM.zero_torque_ticks):
        _tick(f, i)
        obs.update(enc, f_mu)
        f.check_clutch(k, obs, ctrl, True, False)
        f.finish_tick()
    assert 0.0 < obs.mu_est < LIM.mu_impossible and obs.N > obs.N_min
    assert f.latched == 0 and f.status_code == 0 and f.flags == 0


def test_just_past_the_touch_point_below_n_min_nothing_is_judged():
    """Past the touch point with N below N_min (mu undefined) and a force that would be a
    gross zero-torque residual: neither the residual nor mu is judged, no fault."""
    obs, ctrl = _clutch()
    m = obs.maps
    enc = _count(obs, m.q_from_normal_force(0.5 * obs.N_min))
    f = _mon()
    for i in range(3 * LIM.zero_torque_ticks):
        _tick(f, i)
        obs.update(enc, _spring_force(obs, enc, 10.0 * LIM.zero_torque_Nm))
        f.check_clutch(0, obs, ctrl, True, False)
        f.finish_tick()
    assert obs.theta_br > m.q_touch and 0.0 < obs.N < obs.N_min
    assert f.latched == 0 and f.flags == 0


def _approach(err, mode=ActuatorMode.POSITION):
    def setup(ctrl):
        ctrl.mode = int(mode)
        ctrl.engaged = False
        ctrl.x_r = 0.01
        ctrl.position_ref = 0.01 + err
        ctrl.saturated = False
    return setup


def _stall_run(k, setup, encs, f=None, obs_ctrl=None):
    """Run check_clutch(k) over the encoder counts ``encs``; returns (monitor, latched codes per
    tick)."""
    obs, ctrl = obs_ctrl or _clutch()
    setup(ctrl)
    if f is None:
        f = _mon()
        for i in range(12):
            _tick(f, i)
    out = []
    for i, enc in enumerate(encs):
        _tick(f, i)
        obs.update(enc, _spring_force(obs, enc))
        f.check_clutch(k, obs, ctrl, True, True)
        out.append(f.finish_tick())
    return f, out


@pytest.mark.parametrize("k", [0, 1])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_stall_latches_exactly_stall_ticks_plus_debounce_after_the_encoder_stops(k, sign):
    """Approach loop with a position error between stall_ and slow_position_error_m (either
    sign: closing or retracting): the encoder moves, then stands; the first standing tick counts
    1, the stall condition is on at stall_ticks and clutch k's code (26/27) latches
    debounce_ticks - 1 ticks later, not a tick earlier."""
    err = sign * 0.5 * (LIM.stall_position_error_m + LIM.slow_position_error_m)
    moving = [2000 + 5 * i for i in range(5)]
    t_latch = LIM.stall_ticks + DEB - 1
    f, out = _stall_run(k, _approach(err), moving + [moving[-1]] * (t_latch + 1))
    assert out[len(moving) + t_latch - 2] == 0
    assert out[len(moving) + t_latch - 1] == fm.FAULT_ACT_STALL1 + k
    assert f.flags == fm._BIT[fm.FAULT_ACT_STALL1 + k]


@pytest.mark.parametrize("k", [0, 1])
def test_slow_actuator_on_clutch_k_latches_its_own_code_and_recovers(k):
    """Moving with a position error above slow_position_error_m: slow (28/29) on clutch k; once
    the error is back within the limit the condition clears and RESET_FAULT recovers."""
    obs_ctrl = _clutch()
    f, out = _stall_run(k, _approach(2.0 * LIM.slow_position_error_m),
                        [2000 + 5 * i for i in range(2 * DEB)], obs_ctrl=obs_ctrl)
    assert out[-1] == fm.FAULT_ACT_SLOW1 + k and f.flags == fm._BIT[fm.FAULT_ACT_SLOW1 + k]
    f, out = _stall_run(k, _approach(0.1 * LIM.stall_position_error_m),
                        [3000 + 5 * i for i in range(2)], f=f, obs_ctrl=obs_ctrl)
    assert f.flags == 0
    f.reset_requested = True
    assert f.finish_tick() == 0


@pytest.mark.parametrize("k", [0, 1])
def test_stalled_actuator_that_moves_again_recovers(k):
    """A stalled actuator whose encoder moves again (error back within stall limit) clears its
    condition; RESET_FAULT recovers; a stall interrupted by motion restarts its count."""
    obs_ctrl = _clutch()
    err = 0.5 * (LIM.stall_position_error_m + LIM.slow_position_error_m)
    f, out = _stall_run(k, _approach(err), [2000] * (LIM.stall_ticks + 1), obs_ctrl=obs_ctrl)
    assert f._cnt[fm.FAULT_ACT_STALL1 + k] >= 1 and f.latched == 0
    f, out = _stall_run(k, _approach(err), [2001, 2002], f=f, obs_ctrl=obs_ctrl)
    assert f._cnt[fm.FAULT_ACT_STALL1 + k] == 0
    f, out = _stall_run(k, _approach(err), [2002] * (LIM.stall_ticks + DEB), f=f, obs_ctrl=obs_ctrl)
    assert f.latched == fm.FAULT_ACT_STALL1 + k
    f, out = _stall_run(k, _approach(0.0), [2010, 2020], f=f, obs_ctrl=obs_ctrl)
    assert f.flags == 0
    f.reset_requested = True
    assert f.finish_tick() == 0


def test_encoder_at_the_end_stop_zone_edge_is_not_stall_checked():
    """At exactly _ENDSTOP_COUNTS encoder counts the actuator is in the end-stop zone (no stall
    check); one count further out it is checked."""
    err = 0.5 * (LIM.stall_position_error_m + LIM.slow_position_error_m)
    n = LIM.stall_ticks + 2 * DEB
    f, out = _stall_run(0, _approach(err), [fm._ENDSTOP_COUNTS + 5, fm._ENDSTOP_COUNTS] + [fm._ENDSTOP_COUNTS] * n)
    assert out[-1] == 0
    f, out = _stall_run(0, _approach(err), [fm._ENDSTOP_COUNTS + 5] + [fm._ENDSTOP_COUNTS + 1] * n)
    assert out[-1] == fm.FAULT_ACT_STALL1


def test_ten_standing_ticks_are_not_moving_slowly():
    """The slow check is for a moving actuator: a run of slow-sized position error over the 7th
    to 10th tick of a standing encoder (debounce_ticks long, ending on the 10th) is not slow."""
    assert DEB == 4          # the run below spans frozen counts 7..10
    obs, ctrl = _clutch()
    f = _mon()
    for i in range(12):
        _tick(f, i)
    small, big = _approach(0.0), _approach(2.0 * LIM.slow_position_error_m)
    plan = [(2000, small)] + [(2000, small)] * 6 + [(2000, big)] * 4 + [(2005, small)] * 3
    for i, (enc, setup) in enumerate(plan):
        setup(ctrl)
        _tick(f, i)
        obs.update(enc, _spring_force(obs, enc))
        f.check_clutch(0, obs, ctrl, True, True)
        f.finish_tick()
        if i == 10:
            assert f._enc_frozen[0] == 10
    assert f.latched == 0


def test_stalled_actuator_moving_again_too_slowly_is_slow_after_its_own_debounce():
    """Every condition is debounced on its own: a stalled actuator (26 latched) whose encoder
    moves again with a slow-sized position error is 'slow' only after debounce_ticks of slow
    motion -- the ticks of the stall do not count for it (while stalled, slow is not judged)."""
    obs, ctrl = _clutch()
    f = _mon()
    for i in range(12):
        _tick(f, i)
    mid = 0.5 * (LIM.stall_position_error_m + LIM.slow_position_error_m)
    encs = [2000 + 5 * i for i in range(3)] + [2010] * (LIM.stall_ticks + DEB)
    f, out = _stall_run(0, _approach(mid), encs, f=f, obs_ctrl=(obs, ctrl))
    assert f.latched == fm.FAULT_ACT_STALL1 and f._active[fm.FAULT_ACT_STALL1]
    assert not f._active[fm.FAULT_ACT_SLOW1]
    f, out = _stall_run(0, _approach(2.0 * LIM.slow_position_error_m),
                        [2015 + 5 * i for i in range(DEB - 1)], f=f, obs_ctrl=(obs, ctrl))
    assert not f._active[fm.FAULT_ACT_SLOW1] and not f._active[fm.FAULT_ACT_STALL1]
    f, out = _stall_run(0, _approach(2.0 * LIM.slow_position_error_m), [2100], f=f, obs_ctrl=(obs, ctrl))
    assert f._active[fm.FAULT_ACT_SLOW1] and f.flags == fm._BIT[fm.FAULT_ACT_SLOW1]
