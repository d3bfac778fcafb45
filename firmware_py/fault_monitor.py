"""Fault detection of the firmware inputs: plausibility of the bench sensors and actuators.

Receive supervision (timeouts, counters, CRC) is done by the CAN layer; its result reaches the
phase machine as ``inputs_valid``. This module adds plausibility checks of decoded values that
passed the CAN checks, debounces them (``fault_debounce_s``) and latches the first fault code
until the documented recovery (driver request RESET_FAULT with the condition gone). The codes
go out on TCU_STATUS.FaultCode; all active conditions on TCU_DIAG.FaultFlags.

Two severities (docs/faults.md has the table fault -> detection -> reaction -> time):

* **safety faults** (codes 1..39): latched in :attr:`FaultMonitor.latched`, which the phase
  machine reads as ``fault_code``: any phase -> FAULT_SAFE (both clutches open, PS torque zero).
* **warnings** (codes 40..59): bus anomalies the receive supervision already absorbed (lost,
  corrupted, repeated, reordered, late frames, a babbling node), mu deviating from the model,
  a touch-point adaptation step. Not latched and never fed to the phase machine; shown on
  FaultCode (while no safety fault is latched) for ``warning_hold_s`` after the last occurrence;
  of simultaneous warnings the higher code is shown (the more specific bus symptom).
  :attr:`FaultMonitor.status_code` is what TCU_STATUS.FaultCode shows.

Plausibility checks (beyond the range checks):

* force sensor **stuck**: the reading bit-identical for ``stuck_ticks`` ticks (the sensor's
  noise, 0.3 N sigma at 0.2 N resolution, never repeats that long; nominal max streak 5);
* force sensor **noisy**: the EWMA of |d2F| (second difference per tick) above ``noise_dF_N``;
* **position/force inconsistency** (force drift or lost encoder pulses): below the touch point
  the cushion carries nothing, so eq 15 with N = 0 (F_s S - F_a K) from encoder and force must
  be ~0; |T| above ``zero_torque_Nm`` there (off the end stop) means encoder and force sensor
  disagree (nominal < 1 Nm);
* **actuator stall**: encoder frozen ``stall_ticks`` while the actuator loop demands motion
  (saturated current, or the approach loop's position error);
* **actuator slow**: position error of the approach loop above ``slow_position_error_m``;
* **speed dropout**: all three transmission speeds exactly zero right after a speed above
  ``dropout_speed_rad_s`` (a dead sensor supply; physically impossible deceleration).

Per-tick code is allocation-free (ints, floats, preallocated lists).
"""
from __future__ import annotations


from typing import TYPE_CHECKING

from brdct_common.generated.dbc_values import DriverRequest
from .strategy import PlausibilityLimits, ShiftStrategy

if TYPE_CHECKING:    # annotations only: typed, the compiled build reads their fields natively
    from .actuator_control import ClutchActuatorController
    from .torque_observer import ClutchTorqueObserver

FAULT_NONE = 0
FAULT_INPUT_TIMEOUT = 1          # control-relevant frames invalid after having been valid
FAULT_PHASE_TIMEOUT = 2          # the phase machine aborted to FAULT_SAFE on a phase time limit
FAULT_FORCE1 = 10                # force sensor clutch 1 saturated / implausible
FAULT_FORCE2 = 11
FAULT_ENCODER1 = 12              # encoder outside the mechanical travel
FAULT_ENCODER2 = 13
FAULT_SPEED = 14                 # power-source speed implausible
FAULT_FORCE_STUCK1 = 20
FAULT_FORCE_STUCK2 = 21
FAULT_FORCE_NOISY1 = 22
FAULT_FORCE_NOISY2 = 23
FAULT_POS_FORCE1 = 24            # encoder and force sensor inconsistent (drift / lost pulses)
FAULT_POS_FORCE2 = 25
FAULT_ACT_STALL1 = 26
FAULT_ACT_STALL2 = 27
FAULT_ACT_SLOW1 = 28
FAULT_ACT_SLOW2 = 29
FAULT_SPEED_DROPOUT = 30
# actuator plausibility (firmware_py/actuator_plausibility.py)
FAULT_ENC_FORCE1 = 31            # actuator motion implausible: encoder vs motor current and force (lost pulses, slow screw)
FAULT_ENC_FORCE2 = 32
FAULT_ACT_SEIZED1 = 33           # unbalanced motor force, encoder standing still
FAULT_ACT_SEIZED2 = 34
FAULT_MU_LOW1 = 35               # facing mu below the design range (mu adaptation's slip episodes)
FAULT_MU_LOW2 = 36
# warnings (never latched, never drive the phase machine)
WARN_RX_LOST = 40
WARN_RX_CRC = 41
WARN_RX_SEQUENCE = 42            # repeated or out-of-order frames
WARN_RX_LATE = 43                # sensor data older than late_ticks
WARN_RX_FLOOD = 44               # frames with ids this node does not receive (babbling node)
WARN_MU_DEVIATION = 45           # eq 14 mu differs from the eq 34 table by more than mu_deviation
WARN_TOUCH_POINT = 46            # touch-point adaptation moved an estimate
WARN_SPRING_MODEL = 47           # zero-torque residual below the touch point: spring model off

FAULT_NAMES = {FAULT_NONE: "none", FAULT_INPUT_TIMEOUT: "input frames timed out",
               FAULT_PHASE_TIMEOUT: "phase time limit (shift supervision)",
               FAULT_FORCE1: "clutch-1 force sensor implausible", FAULT_FORCE2: "clutch-2 force sensor implausible",
               FAULT_ENCODER1: "clutch-1 encoder implausible", FAULT_ENCODER2: "clutch-2 encoder implausible",
               FAULT_SPEED: "power-source speed implausible",
               FAULT_FORCE_STUCK1: "clutch-1 force sensor stuck", FAULT_FORCE_STUCK2: "clutch-2 force sensor stuck",
               FAULT_FORCE_NOISY1: "clutch-1 force sensor noisy", FAULT_FORCE_NOISY2: "clutch-2 force sensor noisy",
               FAULT_POS_FORCE1: "clutch-1 encoder/force inconsistent",
               FAULT_POS_FORCE2: "clutch-2 encoder/force inconsistent",
               FAULT_ACT_STALL1: "clutch-1 actuator stalled", FAULT_ACT_STALL2: "clutch-2 actuator stalled",
               FAULT_ACT_SLOW1: "clutch-1 actuator slow", FAULT_ACT_SLOW2: "clutch-2 actuator slow",
               FAULT_SPEED_DROPOUT: "speed sensors dropped out",
               FAULT_ENC_FORCE1: "clutch-1 encoder implausible (current/force)",
               FAULT_ENC_FORCE2: "clutch-2 encoder implausible (current/force)",
               FAULT_ACT_SEIZED1: "clutch-1 actuator seized", FAULT_ACT_SEIZED2: "clutch-2 actuator seized",
               FAULT_MU_LOW1: "clutch-1 facing mu below the design range",
               FAULT_MU_LOW2: "clutch-2 facing mu below the design range",
               WARN_RX_LOST: "frames lost", WARN_RX_CRC: "frames with CRC error",
               WARN_RX_SEQUENCE: "frames repeated/out of order", WARN_RX_LATE: "sensor frames late",
               WARN_RX_FLOOD: "unknown frames (babbling node)", WARN_MU_DEVIATION: "mu deviates from model",
               WARN_TOUCH_POINT: "touch point adapted", WARN_SPRING_MODEL: "return-spring model off"}

# bit of each condition in TCU_DIAG.FaultFlags (16 bits); codes sharing a bit are OR-ed
_BIT = {FAULT_INPUT_TIMEOUT: 1, FAULT_PHASE_TIMEOUT: 1, FAULT_FORCE1: 2, FAULT_FORCE2: 4, FAULT_ENCODER1: 8,
        FAULT_ENCODER2: 16, FAULT_SPEED: 32,
        FAULT_FORCE_STUCK1: 64, FAULT_FORCE_NOISY1: 64, FAULT_FORCE_STUCK2: 128, FAULT_FORCE_NOISY2: 128,
        FAULT_POS_FORCE1: 256, FAULT_POS_FORCE2: 512,
        FAULT_ACT_STALL1: 1024, FAULT_ACT_SLOW1: 1024, FAULT_ACT_STALL2: 2048, FAULT_ACT_SLOW2: 2048,
        FAULT_SPEED_DROPOUT: 4096, FAULT_ENC_FORCE1: 256, FAULT_ENC_FORCE2: 512,
        FAULT_ACT_SEIZED1: 1024, FAULT_ACT_SEIZED2: 2048,
        FAULT_MU_LOW1: 1, FAULT_MU_LOW2: 1,     # with the phase time-out: the shift cannot be made
        WARN_RX_LOST: 8192, WARN_RX_CRC: 8192, WARN_RX_SEQUENCE: 8192, WARN_RX_LATE: 8192,
        WARN_RX_FLOOD: 8192, WARN_MU_DEVIATION: 16384, WARN_SPRING_MODEL: 16384,
        WARN_TOUCH_POINT: 32768}
SAFETY_CODES = tuple(c for c in _BIT if c < 40)
WARNING_CODES = tuple(c for c in _BIT if c >= 40)
REQ_RESET_FAULT = int(DriverRequest.RESET_FAULT)
_ENDSTOP_COUNTS = 30             # encoder counts near the retracted end stop: no stall/slow check


class FaultMonitor:
    def __init__(self, s: ShiftStrategy, tick_s: float, limits: PlausibilityLimits | None = None):
        self.lim = limits or s.plausibility
        self.f_max = s.force_plausible_max_N
        self.enc_min = s.encoder_plausible_min_count
        self.enc_max = s.encoder_plausible_max_count
        self.w_max = s.speed_plausible_max_rad_s
        self.debounce_ticks = max(1, int(round(s.fault_debounce_s / tick_s)))
        self.warning_hold_ticks = max(1, int(round(self.lim.warning_hold_s / tick_s)))
        self._cnt = [0] * 64
        self._active = [False] * 64
        self._codes = list(_BIT)
        self._bits = [_BIT[c] for c in self._codes]
        self._n_codes = len(self._codes)
        self._dirty = False       # an _active entry changed since FaultFlags was last computed
        self.flags = 0
        self.latched = FAULT_NONE
        self.latched_at_tick = -1
        self.warning = FAULT_NONE
        self.warning_until_tick = -1
        self.status_code = FAULT_NONE
        self.ticks = 0
        self.ever_valid = False
        self.reset_requested = False
        self._valid_ticks = 0
        self.inputs_ever_valid = False
        # per-clutch plausibility state
        self._f_prev = [0.0, 0.0]
        self._f_same = [0, 0]
        self._dF_ewma = [0.0, 0.0]
        self._d_prev = [0.0, 0.0]        # last tick's dF [N]
        self._f_readings = [0, 0]        # readings since the start, saturating at 2 (priming)
        self.dF_ewma_max = [0.0, 0.0]    # largest EWMA seen (nominal margin, docs/faults.md)
        self._enc_prev = [0, 0]
        self._enc_frozen = [0, 0]
        self._w_ref = 0.0
        self._zero_ticks = 0
        self.zero_torque_residual = [0.0, 0.0]   # Nm, last eq 15 residual below the touch point
        # rx counters at the last tick
        self._rx_lost = 0
        self._rx_crc = 0
        self._rx_seq = 0
        self._rx_unknown = 0
        self._age_min = 1 << 60

    def _cond(self, code: int, active: bool, debounce: int = 0) -> None:
        """Debounce condition ``code``. Callers skip the call when the condition is inactive and
        its counter is 0 (then it is a no-op: an active condition always has a count >= 1)."""
        c = self._cnt
        n = debounce if debounce > 0 else self.debounce_ticks
        if active:
            if c[code] < n:
                c[code] += 1
            if c[code] >= n:
                if not self._active[code]:
                    self._active[code] = True
                    self._dirty = True
                if code < 40:
                    if self.latched == FAULT_NONE:
                        self.latched = code
                        self.latched_at_tick = self.ticks
                else:
                    self._warn(code)
        else:
            c[code] = 0
            if self._active[code]:
                self._active[code] = False
                self._dirty = True

    def _clear(self, code: int) -> None:
        """An immediate warning not seen this tick."""
        if self._active[code]:
            self._active[code] = False
            self._dirty = True

    def _warn(self, code: int) -> None:
        """Warnings are immediate (no debounce): the event happened."""
        if not self._active[code]:
            self._active[code] = True
            self._dirty = True
        if (self.warning == FAULT_NONE or self.ticks >= self.warning_until_tick or code >= self.warning):
            self.warning = code
        self.warning_until_tick = self.ticks + self.warning_hold_ticks

    def update(self, sensors_valid: bool, e1: int, e2: int, f1: float, f2: float, w: float,
               inputs_valid: bool = True) -> int:
        """Check this tick's decoded BENCH_SENSORS values (encoder counts ``e1``/``e2``, forces
        ``f1``/``f2`` [N], PS speed ``w`` [rad/s]; used only when ``sensors_valid``); returns
        the latched fault code (0 = none). ``inputs_valid``: all control-relevant frames valid
        (sensors and driver request). Call first each tick; the check_* methods after."""
        self.ticks += 1
        self._clear(WARN_MU_DEVIATION)
        self._clear(WARN_TOUCH_POINT)
        if sensors_valid:
            self.ever_valid = True
            self._valid_ticks += 1
            cnt = self._cnt
            # range checks: the call only when the condition is on or still counted
            f_max = self.f_max
            b = f1 > f_max or f1 < -f_max
            if b or cnt[FAULT_FORCE1]:
                self._cond(FAULT_FORCE1, b)
            b = f2 > f_max or f2 < -f_max
            if b or cnt[FAULT_FORCE2]:
                self._cond(FAULT_FORCE2, b)
            b = e1 < self.enc_min or e1 > self.enc_max
            if b or cnt[FAULT_ENCODER1]:
                self._cond(FAULT_ENCODER1, b)
            b = e2 < self.enc_min or e2 > self.enc_max
            if b or cnt[FAULT_ENCODER2]:
                self._cond(FAULT_ENCODER2, b)
            b = w > self.w_max or w < -self.w_max
            if b or cnt[FAULT_SPEED]:
                self._cond(FAULT_SPEED, b)
            if inputs_valid:
                self.inputs_ever_valid = True
            b = self.inputs_ever_valid and not inputs_valid
            if b or cnt[FAULT_INPUT_TIMEOUT]:
                self._cond(FAULT_INPUT_TIMEOUT, b, 1)
            self._force_sensor(0, f1)
            self._force_sensor(1, f2)
        elif self.ever_valid:
            # immediate (the phase machine leaves for FAULT_SAFE on the same tick)
            self._cond(FAULT_INPUT_TIMEOUT, True, 1)
        return self.latched

    def _force_sensor(self, k: int, f: float) -> None:
        lim = self.lim
        d = f - self._f_prev[k]
        self._f_prev[k] = f
        if d == 0.0:
            if self._f_same[k] < lim.stuck_ticks:
                self._f_same[k] += 1
        else:
            self._f_same[k] = 0
        # the second difference: white sensor noise of sigma gives E|d2F| = 1.95 sigma (|dF|: 1.13
        # sigma), while the pack's real force -- whose speed is the controller's choice (force
        # loop gains, the robust controller's command) -- is smooth and nearly cancels in it
        n = self._f_readings[k]
        if n < 2:
            # The first reading has no predecessor and the second no first difference: their d2F
            # against the reset values (0 N) read a clutch already clamped when the sensors first
            # became valid (a firmware restart while driving) as a kN step, drove the EWMA over
            # noise_dF_N and latched FAULT_FORCE_NOISY. Prime the noise channel instead.
            self._d_prev[k] = d if n else 0.0
            self._f_readings[k] = n + 1
            d2 = 0.0
        else:
            d2 = d - self._d_prev[k]
            self._d_prev[k] = d
        e = self._dF_ewma[k] + ((d2 if d2 >= 0.0 else -d2) - self._dF_ewma[k]) * lim.noise_ewma_alpha
        self._dF_ewma[k] = e
        if e > self.dF_ewma_max[k]:
            self.dF_ewma_max[k] = e
        cnt = self._cnt
        b = self._f_same[k] >= lim.stuck_ticks
        if b or cnt[FAULT_FORCE_STUCK1 + k]:
            self._cond(FAULT_FORCE_STUCK1 + k, b)
        b = self._dF_ewma[k] > lim.noise_dF_N
        if b or cnt[FAULT_FORCE_NOISY1 + k]:
            self._cond(FAULT_FORCE_NOISY1 + k, b)

    def check_clutch(self, k: int, obs: ClutchTorqueObserver, ctrl: ClutchActuatorController, sensors_valid: bool, commanding: bool) -> None:
        """Plausibility of clutch k (0/1) from its torque observer ``obs`` (updated this tick)
        and its actuator controller ``ctrl`` (last tick's loop state); ``commanding``: the
        actuator was under closed-loop control last tick (not in the safe state)."""
        if not sensors_valid:
            return
        lim = self.lim
        q = obs.theta_br
        m = obs.maps
        below = lim.zero_torque_q_min_fraction * m.q_touch < q < lim.zero_torque_q_fraction * m.q_touch
        bad = False
        if below and self._valid_ticks > 10:
            # eq 15 with N = 0 (0 for a pack without eq 15: nothing to check)
            t = m.zero_torque_residual(q, obs.F_a, obs.F_s)
            self.zero_torque_residual[k] = t
            bad = t > lim.zero_torque_Nm or t < -lim.zero_torque_Nm
            w = not bad and (t > lim.spring_warning_Nm or t < -lim.spring_warning_Nm)
            if w or self._cnt[WARN_SPRING_MODEL]:
                self._cond(WARN_SPRING_MODEL, w, lim.zero_torque_ticks)
        elif obs.N >= obs.N_min:
            # above the touch point: eq 14 mu of a loaded pack is within physical friction
            # (locked: the utilisation, below mu); |mu| > mu_impossible means N(encoder) and the
            # force disagree (e.g. lost pulses: the encoder under-reads the travel)
            mu = obs.mu_est
            bad = mu > lim.mu_impossible or mu < -lim.mu_impossible
        cnt = self._cnt
        if bad or cnt[FAULT_POS_FORCE1 + k]:
            self._cond(FAULT_POS_FORCE1 + k, bad, lim.zero_torque_ticks)
        enc = obs.encoder_count
        if enc == self._enc_prev[k]:
            if self._enc_frozen[k] < lim.stall_ticks:
                self._enc_frozen[k] += 1
        else:
            self._enc_frozen[k] = 0
        self._enc_prev[k] = enc
        stall = False
        slow = False
        if commanding and ctrl.mode != 0 and enc > _ENDSTOP_COUNTS:
            e_pos = ctrl.position_ref - ctrl.x_r
            if e_pos < 0.0:
                e_pos = -e_pos
            if ctrl.engaged:
                # force loop: a stiff pack legitimately holds the encoder still with a force
                # error (loop at its integrator limit); only a saturated current counts
                demand = False
            else:
                demand = e_pos > lim.stall_position_error_m
                slow = e_pos > lim.slow_position_error_m and self._enc_frozen[k] < 10   # moving, too slowly
            stall = self._enc_frozen[k] >= lim.stall_ticks and (demand or ctrl.saturated)
            if stall:
                slow = False
        if stall or cnt[FAULT_ACT_STALL1 + k]:
            self._cond(FAULT_ACT_STALL1 + k, stall)
        if slow or cnt[FAULT_ACT_SLOW1 + k]:
            self._cond(FAULT_ACT_SLOW1 + k, slow)

    def check_actuator_plausibility(self, k: int, encoder_bad: bool, seized: bool, encoder_ticks: int) -> None:
        """Debounce the two actuator plausibility conditions of clutch k (0/1) from
        :class:`~firmware_py.actuator_plausibility.ActuatorPlausibility`: encoder against force
        for ``encoder_ticks``; the seize condition is its own debounce (an expected travel)."""
        cnt = self._cnt
        if encoder_bad or cnt[FAULT_ENC_FORCE1 + k]:
            self._cond(FAULT_ENC_FORCE1 + k, encoder_bad, encoder_ticks)
        if seized or cnt[FAULT_ACT_SEIZED1 + k]:
            self._cond(FAULT_ACT_SEIZED1 + k, seized, 1)

    def check_mu_low(self, k: int, low: bool) -> None:
        """Clutch k's facing mu below the design range (MuAdaptation.mu_low1/2: already over
        consecutive slip episodes, so no further debounce)."""
        if low or self._cnt[FAULT_MU_LOW1 + k]:
            self._cond(FAULT_MU_LOW1 + k, low, 1)

    def check_speeds(self, sensors_valid: bool, w_ps: float, w_c1: float, w_c2: float,
                     driving: bool = False) -> None:
        """Speed sensor dropout: all speeds exactly 0 right after a speed above dropout_speed, or
        for ``dropout_standstill_ticks`` while ``driving`` (PS torque requested: the PS cannot stay
        at exactly 0 rad/s)."""
        if not sensors_valid:
            return
        if w_ps == 0.0 and w_c1 == 0.0 and w_c2 == 0.0:
            if driving:
                if self._zero_ticks < self.lim.dropout_standstill_ticks:
                    self._zero_ticks += 1
            else:
                self._zero_ticks = 0
            self._cond(FAULT_SPEED_DROPOUT, self._w_ref > self.lim.dropout_speed_rad_s
                       or self._zero_ticks >= self.lim.dropout_standstill_ticks)
            return
        self._zero_ticks = 0
        a = w_ps if w_ps >= 0.0 else -w_ps
        b = w_c1 if w_c1 >= 0.0 else -w_c1
        if b > a:
            a = b
        b = w_c2 if w_c2 >= 0.0 else -w_c2
        self._w_ref = a if a > b else b
        if self._cnt[FAULT_SPEED_DROPOUT]:
            self._cond(FAULT_SPEED_DROPOUT, False)

    def check_rx(self, rx, sensors_valid: bool, data_age_ticks: int) -> None:
        """Bus warnings from the receive-supervision counters (increase since the last tick) and
        the age of the sensor data (firmware tick minus BENCH_SENSORS.Tick, minus its minimum)."""
        # rx (brdct_common.rx_monitor.RxMonitor) stays unannotated: tests drive this check with
        # stand-ins carrying its counters, which a compiled RxMonitor parameter would refuse;
        # five generic reads a tick
        n = rx.lost
        act = self._active
        if act[WARN_RX_LOST] or act[WARN_RX_CRC] or act[WARN_RX_SEQUENCE] or act[WARN_RX_FLOOD] \
                or act[WARN_RX_LATE]:
            act[WARN_RX_LOST] = act[WARN_RX_CRC] = act[WARN_RX_SEQUENCE] = False
            act[WARN_RX_FLOOD] = act[WARN_RX_LATE] = False
            self._dirty = True
        if n != self._rx_lost:
            self._rx_lost = n
            self._warn(WARN_RX_LOST)
        n = rx.crc_error + rx.bad_length
        if n != self._rx_crc:
            self._rx_crc = n
            self._warn(WARN_RX_CRC)
        n = rx.repeated + rx.out_of_order
        if n != self._rx_seq:
            self._rx_seq = n
            self._warn(WARN_RX_SEQUENCE)
        n = rx.unknown_id
        if n != self._rx_unknown:
            self._rx_unknown = n
            self._warn(WARN_RX_FLOOD)
        if sensors_valid:
            if data_age_ticks < self._age_min:
                self._age_min = data_age_ticks
            if data_age_ticks - self._age_min > self.lim.late_ticks:
                self._warn(WARN_RX_LATE)

    def check_mu(self, obs: ClutchTorqueObserver, slipping: bool) -> None:
        """Warning when the eq 14 mu of a slipping, loaded clutch departs from the eq 34 table."""
        if slipping and obs.N >= obs.N_min:
            # a pack without eq 14 has no deviation
            d = obs.maps.mu_deviation(obs.mu_est, obs.mu_table_value)
            if d > self.lim.mu_deviation or d < -self.lim.mu_deviation:
                self._warn(WARN_MU_DEVIATION)

    def note_phase_abort(self) -> None:
        """The phase machine entered FAULT_SAFE on its own (a phase time limit) while no fault
        was latched: latch FAULT_PHASE_TIMEOUT so that FAULT_SAFE always shows a code."""
        if self.latched == FAULT_NONE:
            self.latched = FAULT_PHASE_TIMEOUT
            self.latched_at_tick = self.ticks
        self.status_code = self.latched

    def note_touch_point_adapted(self) -> None:
        self._warn(WARN_TOUCH_POINT)

    def finish_tick(self) -> int:
        """After all checks: FaultFlags, recovery on RESET_FAULT, the status code. Returns the
        latched (safety) code."""
        if self._dirty:
            # FaultFlags only changes when a condition did (most ticks: none)
            self._dirty = False
            flags = 0
            act = self._active
            codes = self._codes
            bits = self._bits
            for i in range(self._n_codes):
                if act[codes[i]]:
                    flags |= bits[i]
            self.flags = flags
        flags = self.flags
        if self.reset_requested and (flags & 0x1FFF) == 0:
            self.latched = FAULT_NONE
            self.latched_at_tick = -1
        if self.ticks >= self.warning_until_tick:
            self.warning = FAULT_NONE
        self.status_code = self.latched if self.latched != FAULT_NONE else self.warning
        return self.latched
