"""Drive-away launch on the launch clutch (phase LAUNCH, clutch role SLIP_LAUNCH).

Two stages, both a clutch torque target for the variant's own torque control
(``ClutchActuatorController.set_torque``):

1. *Launch torque*: the target follows ``T_L = max(creep_torque, launch_torque_margin * T_driver)``
   through a jerk-limited ramp (:meth:`LaunchController._rise`): its slope is limited to
   ``torque_rate_max`` and the slope itself changes at most by ``torque_rate_max / blend`` per
   second, so the rise starts and ends with a ``blend``-long change of slope. The slope's own
   vehicle jerk is slope * i1 / (r_w m) (~3.3 m/s^3 at 100 Nm/s); the rest of the slip-start
   jerk is the lightly damped shuffle mode, excited by the rise: a blend of about one shuffle
   period excites it little (a quintic over a fixed time has 1.875 times the mean slope at its
   middle and its slope changes faster).
   While the vehicle rolls backwards (hill start, brake released at the pedal step, wheel
   speed below ``-ROLLBACK_WHEEL_RAD_S``), the slope limit is ``rollback_rate_max``: holding
   the vehicle on the hill comes before the comfort of the rise.
   The power source gets the driver's torque (PS role DRIVER_DEMAND); the vehicle accelerates
   on the slipping clutch.
2. *Slip to zero*: once the clutch shaft has reached ``sync_start_fraction`` of the PS speed
   (and the ramp is done), the slip is planned from its measured value and measured rate to zero
   in ``lockup_duration_s`` (:class:`reference_planner.SlipReferencePlanner`, a quintic with zero
   rate and curvature at sync) and tracked by

       T_c = T_L - J_eff (dslip_ref/dt - dslip_1/dt) + K_p e + K_i integral(e),   e = slip - slip_ref

   around the stage-1 operating point (torque T_L, slip rate dslip_1/dt at the switch). From the
   two shaft equations J_ps dw_ps/dt = T_ps - T_c and J_vc dw_c/dt = T_c - T_load (J_vc: vehicle,
   output and clutch-shaft inertia at the clutch shaft, i^2-scaled eq 26 of the firmware's
   nominal drivetrain), d(dslip/dt)/dT_c = -(1/J_ps + 1/J_vc) = -1/J_eff; so the feed-forward
   changes the slip rate from its stage-1 value to the plan's, and K_p = J_eff w_b gives the
   loop the bandwidth w_b. At sync the plan's rate is zero: the clutch torque is the torque the
   locked clutch transmits, and the lock-up has no torque step (no lock-up shock).

Both stages add active shuffle damping: ``- g_d (w_c / i1 - w_wheel)``, the drive-shaft twist
rate x2 of eq 27 fed back through the slipping clutch (the clutch torque acts on the clutch
shaft alone while it slips, i1 T_c at the drive shaft: a damper c_a = i1 g_d across the shaft
for a vehicle inertia much larger than the inner one). The shaft's own damping (c_d) leaves the
shuffle at zeta ~ 0.07; the launch's torque rise would ring for seconds and give the slip-start
jerk.

The phase machine ends LAUNCH when |slip| falls below ``PhaseLimits.launch_lockup_slip_rad_s``.
When LAUNCH starts with no slip (the PS at the clutch shaft's speed, e.g. a bench that starts the
PMSM from standstill with the vehicle), stage 2 is not reached and LAUNCH ends at its first tick
as before. ``start`` and ``torque_target`` are allocation-free (plain floats).
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

from .reference_planner import SlipReferencePlanner

if TYPE_CHECKING:    # annotations only: typed, the compiled build reads their fields natively
    from .strategy import ShiftStrategy

ROLLBACK_WHEEL_RAD_S = 0.05     # wheel speed below -this: rolling back (~1.5 cm/s), not sensor noise


class LaunchController:
    """Clutch torque target of the launch clutch in LAUNCH [Nm]."""

    def __init__(self, strategy: ShiftStrategy, tick_s: float):
        la = strategy.launch
        self.dt = tick_s
        self.rate_max = la.torque_rate_max_Nm_per_s
        self.rate_rollback = la.rollback_rate_max_Nm_per_s
        self.blend = la.torque_rate_blend_s
        self._rate_lim = self.rate_max
        self.T_rise = 0.0           # stage-1 ramp state: torque [Nm] and slope [Nm/s]
        self.rate_rise = 0.0
        self.margin = strategy.launch_torque_margin
        self.creep = la.creep_torque_Nm
        self.sync_fraction = la.sync_start_fraction
        self.duration = la.lockup_duration_s
        self.T_max = la.torque_max_Nm
        # the launch gear's clutch shaft: vehicle, wheels and output inertia seen there
        i1 = strategy.i1
        J_vc = (strategy.J_v + strategy.J_out) / (i1 * i1) + strategy.J_c1
        self.J_eff = 1.0 / (1.0 / strategy.J_ps + 1.0 / J_vc)
        self.i1 = i1
        self.g_d = la.shuffle_damping_Nms_per_rad
        self.kp = self.J_eff * la.slip_bandwidth_rad_s
        self.ki = self.kp * la.slip_integral_rad_s
        self.w_f = 2.0 * math.pi * la.slip_rate_filter_hz
        self.plan = SlipReferencePlanner()
        self.stage = 0
        self.slip_prev = 0.0
        self.slip_rate = 0.0
        self.T_L = 0.0
        self.rate_sw = 0.0
        self.t_sw = 0.0
        self.integral = 0.0
        self.slip_ref = 0.0
        self.T_cmd = 0.0
        self._primed = False

    def start(self) -> None:
        """Phase LAUNCH entered: stage 1, filters from the next sample."""
        self.stage = 1
        self.integral = 0.0
        self.slip_rate = 0.0
        self.slip_ref = 0.0
        self._primed = False
        self.T_rise = 0.0
        self.rate_rise = 0.0

    def _rise(self, T_L: float) -> bool:
        """One tick of the jerk-limited ramp of the stage-1 target towards T_L; True once it
        has arrived. The slope is steered to sign(e) min(rate_max, sqrt(2 a |e|)) (a: the slope
        change limit), the time-optimal approach that arrives with zero slope, and moves
        towards it by at most a dt per tick."""
        dt = self.dt
        a = self._rate_lim / self.blend
        e = T_L - self.T_rise
        r = self.rate_rise
        if -a * dt * dt < e < a * dt * dt and -a * dt < r < a * dt:
            self.T_rise = T_L
            self.rate_rise = 0.0
            return True
        v = math.sqrt(2.0 * a * (e if e > 0.0 else -e))
        if v > self._rate_lim:
            v = self._rate_lim
        rd = v if e > 0.0 else -v
        dr = a * dt
        if rd > r + dr:
            r += dr
        elif rd < r - dr:
            r -= dr
        else:
            r = rd
        T = self.T_rise + r * dt
        # never past the target (the discrete approach would otherwise overshoot by a tick)
        if (e > 0.0 and T > T_L) or (e < 0.0 and T < T_L):
            T = T_L
            r = 0.0
        self.T_rise = T
        self.rate_rise = r
        return False

    def torque_target(self, w_ps: float, w_c: float, T_driver: float, pt: float,
                      w_wheel: float = 0.0) -> float:
        """One tick of LAUNCH: PS and launch-clutch shaft speed [rad/s], driver torque [Nm],
        time in LAUNCH [s], wheel speed [rad/s] -> clutch torque target [Nm] (>= 0, <= torque_max)."""
        slip = w_ps - w_c
        dt = self.dt
        if self._primed:
            a = self.w_f * dt
            self.slip_rate += ((slip - self.slip_prev) / dt - self.slip_rate) * (a if a < 1.0 else 1.0)
        self._primed = True
        self.slip_prev = slip
        T_L = self.margin * T_driver
        if T_L < self.creep:
            T_L = self.creep
        if self.stage == 1:
            self._rate_lim = self.rate_rollback if w_wheel < -ROLLBACK_WHEEL_RAD_S else self.rate_max
            done = self._rise(T_L)
            T = self.T_rise
            self.slip_ref = slip
            if done and w_ps > 0.0 and w_c >= self.sync_fraction * w_ps and slip > 0.0:
                self.stage = 2
                self.T_L = T_L
                rate = self.slip_rate
                self.rate_sw = rate
                self.t_sw = pt
                # a quintic from (slip, rate) overshoots below zero for rate < -1.5 slip / T;
                # and a rising slip is planned from rate 0
                lo = -1.5 * slip / self.duration
                self.plan.start(slip, self.duration, lo if rate < lo else (rate if rate < 0.0 else 0.0))
        if self.stage == 2:
            tt = pt - self.t_sw
            ref = self.plan.sample(tt)
            e = slip - ref
            self.slip_ref = ref
            self.integral += self.ki * e * dt
            T = (self.T_L - self.J_eff * (self.plan.sample_rate(tt) - self.rate_sw)
                 + self.kp * e + self.integral)
        T -= self.g_d * (w_c / self.i1 - w_wheel)
        if T < 0.0:
            T = 0.0
        elif T > self.T_max:
            T = self.T_max
        self.T_cmd = T
        return T
