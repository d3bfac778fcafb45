"""The power source's torque request in FAULT_SAFE when a clutch cannot open (issue 11 sec 4).

FAULT_SAFE opens both clutches and requests zero PS torque. A seized actuator (fault codes 26/27:
encoder frozen while motion is demanded; 33/34: unbalanced motor force, encoder still) leaves its
clutch clamped at whatever force it had, and no firmware can open it. Stepping the PS torque to
zero then lets that clutch's slip torque pull the PS onto its speed within ~50 ms, and the drive
line, wound up by the slip torque, rings through the now closed clutch: a seize of the on-coming
clutch in the inertia phase gave a clutch torque swinging from +49 to -30.9 Nm (conventional,
docs/faults.md). A production TCU hands the engine torque down along the clutch it cannot open.

:class:`SeizedClutchHandDown`, per tick while FAULT_SAFE holds a seize code:

1. **sync** (slipping): PS torque = the seized clutch's torque estimate + J_ps a_ref + a slip-rate
   integral, with a_ref pulling the slip to zero at max(|slip| / tau, a_min). The clutch torque
   then meets the locked-state torque without a step (the slip rate at lock is only a_min). The
   integral takes out the estimate's error (eq 34's mu on the conventional pack).
2. **hand-down** (locked, or after ``sync_max_s``): the request falls from where it is to zero
   along a raised cosine over ``ramp_s`` (longer than a shuffle period, so the drive line unwinds
   quasi-statically).
3. zero.

The request stays within (1 + ``estimate_margin``) x the seized clutch's torque estimate and never
takes the other sign, and it is zero at once when the inputs are invalid, when the seized clutch carries less
than ``torque_min_Nm`` (seized open: nothing to hand down) or when the slip and the clutch torque
disagree in sign. Any other fault code: zero, as before. Allocation-free: scalar state only.
SI units: Nm, rad/s, s.
"""
from __future__ import annotations

import math
from .fault_monitor import FAULT_ACT_SEIZED1, FAULT_ACT_SEIZED2, FAULT_ACT_STALL1, FAULT_ACT_STALL2
from .phases import PhaseInputs
from .strategy import SafeStateStrategy

_IDLE, _SYNC, _RAMP, _DONE = 0, 1, 2, 3


def seized_clutch(code: int) -> int:
    """Clutch (1, 2) whose actuator cannot move according to fault ``code``, else 0."""
    if code == FAULT_ACT_STALL1 or code == FAULT_ACT_SEIZED1:
        return 1
    if code == FAULT_ACT_STALL2 or code == FAULT_ACT_SEIZED2:
        return 2
    return 0


class SeizedClutchHandDown:
    """PS torque request of FAULT_SAFE: zero, or handed down along a clutch that cannot open."""

    def __init__(self, cfg: SafeStateStrategy, J_ps_kgm2: float, tick_s: float):
        self.cfg = cfg
        self.J_ps = J_ps_kgm2
        self.dt = tick_s
        self._tau = cfg.sync_tau_s
        self._a_min = cfg.sync_decel_min_rad_s2
        self._k_i = tick_s / cfg.sync_integral_s
        self._alpha = tick_s / (cfg.sync_rate_filter_s + tick_s)
        self._lock_slip = cfg.lock_slip_rad_s
        self._lock_ticks = cfg.lock_ticks
        self._sync_max = cfg.sync_max_s
        self._ramp_s = cfg.ramp_s
        self._T_min = cfg.torque_min_Nm
        self._bound = 1.0 + cfg.estimate_margin
        self.stage = _IDLE
        self.clutch = 0
        self.t_stage = 0.0          # time in the current stage [s]
        self.T_integral = 0.0       # slip-rate integral [Nm]
        self.slip_prev = 0.0
        self.slip_rate = 0.0        # filtered measured d slip / dt [rad/s^2]
        self.locked_ticks = 0
        self.T_start = 0.0          # request at the start of the hand-down [Nm]
        self.T_cmd = 0.0

    def reset(self) -> None:
        self.stage = _IDLE
        self.clutch = 0
        self.T_cmd = 0.0

    def _zero(self) -> float:
        self.stage = _DONE
        self.T_cmd = 0.0
        return 0.0

    def step(self, pin: PhaseInputs, T_ps_prev: float) -> float:
        """One FAULT_SAFE tick; ``T_ps_prev``: the request sent the tick before. Returns the
        PS torque request [Nm] (also :attr:`T_cmd`)."""
        stage = self.stage
        if stage == _DONE:
            return 0.0
        k = seized_clutch(pin.fault_code)
        if k == 0 or not pin.inputs_valid or (stage != _IDLE and k != self.clutch):
            return self._zero()
        if k == 1:
            T_c = pin.T_c1_est
            slip = pin.w_ps - pin.w_c1
        else:
            T_c = pin.T_c2_est
            slip = pin.w_ps - pin.w_c2
        if stage == _IDLE:
            # entry: is there a torque to hand down, in the direction the slip drives it?
            if abs(T_c) < self._T_min or (abs(slip) >= self._lock_slip and slip * T_c < 0.0):
                return self._zero()
            self.clutch = k
            self.T_integral = 0.0
            self.slip_prev = slip
            self.slip_rate = 0.0
            self.locked_ticks = 0
            self.t_stage = 0.0
            self._bounded(T_ps_prev, T_c)     # T_cmd: the request the PS has now, within the bounds
            if abs(slip) < self._lock_slip:
                # locked already (seized while holding): hand down from the present request; the
                # estimate may be the clamp's capacity (eq 34), far above what the clutch carries
                return self._start_ramp()
            stage = _SYNC
            self.stage = _SYNC
        dt = self.dt
        self.t_stage += dt
        if stage == _SYNC:
            self.slip_rate += self._alpha * ((slip - self.slip_prev) / dt - self.slip_rate)
            self.slip_prev = slip
            if abs(slip) < self._lock_slip:
                self.locked_ticks += 1
            else:
                self.locked_ticks = 0
            if self.locked_ticks >= self._lock_ticks or self.t_stage > self._sync_max:
                return self._start_ramp()     # locked (or sync too long)
            a = abs(slip) / self._tau
            if a < self._a_min:
                a = self._a_min
            a_ref = -a if slip > 0.0 else a      # d slip / dt wanted: towards zero
            dI = self._k_i * self.J_ps * (a_ref - self.slip_rate)
            T = T_c + self.J_ps * a_ref + self.T_integral + dI
            T_b = self._bounded(T, T_c)
            if T_b == T:
                self.T_integral += dI     # anti-windup: no integration while at a bound
            return T_b
        return self._ramp()

    def _start_ramp(self) -> float:
        """Hand down from the request sent last (already within the bounds)."""
        self.stage = _RAMP
        self.t_stage = 0.0
        self.T_start = self.T_cmd
        return self._ramp()

    def _ramp(self) -> float:
        """Raised cosine from T_start to zero over ramp_s. Not bounded by the estimate: locked,
        eq 15 reads the torque the clutch transmits, which follows the request itself."""
        t = self.t_stage
        if t >= self._ramp_s:
            return self._zero()
        T = self.T_start * 0.5 * (1.0 + math.cos(math.pi * t / self._ramp_s))
        self.T_cmd = T
        return T

    def _bounded(self, T: float, T_c: float) -> float:
        """Within (1 + estimate_margin) x what the clutch is believed to carry, never the other
        sign (a backstop: the slip-rate integral sets the request)."""
        lim = self._bound * T_c
        if T_c >= 0.0:
            T = 0.0 if T < 0.0 else (lim if T > lim else T)
        else:
            T = 0.0 if T > 0.0 else (lim if T < lim else T)
        self.T_cmd = T
        return T


__all__ = ["SeizedClutchHandDown", "seized_clutch"]
