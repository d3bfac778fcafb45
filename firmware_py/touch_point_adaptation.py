"""Touch-point adaptation (paper sec 4: clutch wear and return-spring ageing move the kiss point
and cause tie-up; a slow-varying parameter identification between shifts).

Principle. Below the touch point the cushion carries nothing (N = 0) and the pack transmits no
torque, so eq 15 balances the actuator force against the return spring alone:

    F_a,spring(theta) = F_s(theta) S(theta) / K(theta)        (eq 15 with T_c = 0, N = 0)

During an engagement from open (encoder count rising) the measured pack-side force
F_a = force_lever * F_measured follows that curve until the disk is touched; from there the
cushion force adds. The kiss point is the first travel at which F_a - F_a,spring exceeds
``kiss_excess_N`` for ``confirm_ticks`` consecutive ticks, moved back by the travel the cushion
needs to produce that excess (cushion map inverted with the model mu, so the estimator is
unbiased on the nominal pack).

Use. One estimate per engagement; the clutch's touch point q_touch is moved by
``gain * (estimate - q_touch)``, at most ``max_step_q`` per engagement and at most
``max_offset_q`` from the calibrated value (bounded: a broken sensor cannot walk the maps
away), and only if the change exceeds ``deadband_q``. The new value is written into the clutch's
PackModel (shared by its observer and actuator controllers) only *between shifts*: when the
clutch is confirmed open and the phase is NEUTRAL or ENGAGED, so an engagement never sees its
map change. Every applied step is logged (``log``: tick, clutch, estimate, new q_touch) and
counted; ``adapted`` tells the fault monitor to raise the TOUCH_POINT warning.

In LAUNCH (issue 11 sec 3: slow, torque-controlled engagements). The approach estimate above
needs the clutch to pass the real kiss point; with the real touch point *later* than the map,
the eq-15 torque loop stops short of it (eq 15 reads the map's N(theta) and reports the target
torque) and the launch never ends. ``update_launch`` therefore checks eq 15 against the torque
balance of the power-source shaft, the drive line's own torque measurement:

    T_bal = T_ps - J_ps dw_ps/dt,       T_ps: the firmware's own torque request to the source

valid only while the request has been steady for ``balance_settle_s`` (the engine's torque lag)
and the source runs above the idle speed learned in NEUTRAL (an idle governor adds torque the TCU
does not know below it). Eq 15 rearranged with T_bal for T_c gives the normal force the pack
really carries, N_bal = N_map(theta) + (T_bal - T_eq15) / (R_b tan a); its travel through the
inverted cushion map, theta - N^-1(N_bal) / c, is the touch point (for N_bal <= 0 the touch point
lies beyond theta: ``late_push_q`` past it). The clutch-1 map moves towards that estimate at most
``launch_rate_q_per_s`` (a continuous, slow change: the torque loop sees no step), bounded to
``max_offset_q`` from the calibration, and each launch's net change is logged at its end. The
conventional pack has no eq 15, but its force sensor reads N + F_s (eq 10): N = F_a - F_s gives
the same estimate without the balance. A kiss point met on the approach (the estimate above) is
applied at once in LAUNCH (gain 1, launch deadband). The limits are given in the BR-DCT's
theta_BR and converted to the other pack's coordinate by plate travel (``for_pack``).

Conventional pack, every phase but LAUNCH, both clutches (``_track_eq10``). Eq 10 makes the force
sensor a normal-force sensor, N = F_a - F_s, whatever the torque and mu: on every tick a clutch's
map claims contact, the inverted cushion map turns it into a touch point. Past the launch
deadband the map follows it (filtered, rate-limited, bounded to ``max_offset_q``); a clutch moving
in without contact where the map claims some has its map moved past it at once (a kiss-point
search). This is what re-identifies a kiss point that wear moves while the clutch is loaded or
travelling to the disk (the standstill lock-up, when LAUNCH ends at its first tick; a shift's
clutches), where the approach estimate and the LAUNCH balance never run. Warning 46 at the start
of each change, one log tuple at its end.

Per-tick ``update`` and ``update_launch`` are allocation-free; the log grows by one tuple per
applied step.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Iterable, cast

if TYPE_CHECKING:    # annotations only: typed, the compiled build reads their fields natively
    from .actuator_control import ClutchActuatorController
    from .pack_model import BallRampPackModel, PackModel
    from .torque_observer import ClutchTorqueObserver

#: the defaults' pack coordinate: theta_BR of the BR-DCT, plate travel x_p = R_b tan(a) theta_BR
#: (Table 2: R_b 91 mm, a 30 deg); ``for_pack`` converts them to another pack's coordinate
_DEFAULT_PLATE_M_PER_Q = 0.091 * math.tan(math.radians(30.0))


@dataclass(frozen=True)
class TouchPointAdaptationLimits:
    kiss_excess_N: float = 40.0         # pack-side force above the spring curve [N]
    confirm_ticks: int = 3
    min_approach_q: float = 0.004       # start the approach at least this far before q_touch [rad]
    gain: float = 0.7
    max_step_q: float = 0.003           # per engagement [rad]
    max_offset_q: float = 0.012         # from the calibrated touch point [rad] (~0.63 mm of plate travel)
    deadband_q: float = 0.0004          # smaller changes are not applied [rad]
    # LAUNCH torque-balance check (update_launch)
    balance_settle_s: float = 0.3       # request steady this long: the engine's torque lag has settled
    balance_filter_hz: float = 5.0      # PS acceleration / balance filter
    idle_margin_rad_s: float = 2.0      # PS at least this above the learned idle speed
    balance_min_model_Nm: float = 3.0   # eq 15 must claim at least this torque
    late_push_q: float = 0.0005         # no torque felt: touch point beyond the travel by this [rad]
    launch_rate_q_per_s: float = 0.01   # map change rate in LAUNCH [rad/s] (~80 Nm/s of eq-15 torque)
    launch_deadband_q: float = 0.001    # eq 15 vs the balance agree to ~3-5 Nm (force-sensor part
                                        # friction): ~0.0005 rad; smaller offsets are left alone
    launch_filter_hz: float = 1.0       # estimate filter: below the shuffle, the map moves slowly
    # eq-10 tracking (packs without eq 15, ``_track_eq10``): every phase but LAUNCH, both clutches
    eq10_rate_q_per_s: float = 0.04     # map change rate [rad/s] (~2.1 mm/s of plate travel): a
                                        # 0.21 mm wear step is followed in ~0.1 s, inside LOCKUP's 0.3 s
    eq10_filter_hz: float = 10.0        # estimate filter: the force sensor's part friction and noise
    eq10_stop_q: float = 0.0001         # tracking stops this close to the estimate [rad]
    eq10_approach_q_per_s: float = 0.1  # "moving towards the disk": faster than this [rad/s]
                                        # (~5.3 mm/s of plate travel, 21 mm/s of conventional
                                        # release travel; an engagement approaches at 60 mm/s of
                                        # release travel, an engaged clutch the wear let go creeps
                                        # in at ~7 mm/s: campaign, conventional torque phase)

    def for_pack(self, compression_per_q: float) -> "TouchPointAdaptationLimits":
        """These limits for a pack whose coordinate q gives plate travel compression_per_q * q
        (the same plate travels: the conventional pack's q is x_p itself)."""
        f = _DEFAULT_PLATE_M_PER_Q / compression_per_q
        if abs(f - 1.0) < 1e-9:
            return self
        return dataclasses.replace(
            self, min_approach_q=self.min_approach_q * f, max_step_q=self.max_step_q * f,
            max_offset_q=self.max_offset_q * f, deadband_q=self.deadband_q * f,
            late_push_q=self.late_push_q * f, launch_rate_q_per_s=self.launch_rate_q_per_s * f,
            launch_deadband_q=self.launch_deadband_q * f, eq10_rate_q_per_s=self.eq10_rate_q_per_s * f,
            eq10_stop_q=self.eq10_stop_q * f, eq10_approach_q_per_s=self.eq10_approach_q_per_s * f)


class ClutchTouchPointEstimator:
    """Kiss-point estimate of one clutch from its torque observer (encoder + force)."""

    def __init__(self, maps: PackModel, mu_model: float, limits: TouchPointAdaptationLimits):
        self.maps = maps
        self.lim = limits
        self.q_touch_cal = maps.q_touch
        self.mu_model = mu_model
        self._armed = False         # an approach from well below the touch point is under way
        self._count = 0
        self._q_first = 0.0
        self._q_prev = 0.0
        self.estimate = maps.q_touch
        self.pending = maps.q_touch
        self.has_pending = False
        self.estimates = 0
        self.launch_mode = False    # in LAUNCH: gain 1, no per-step limit (bounded by max_offset)
        # public: the LAUNCH balance picks eq 15 or eq 10 by it. Ball ramp: spring curve F_s S / K;
        # conventional (eq 10): F_s
        self.ball_ramp = maps.has_mu_free

    def _spring_curve(self, q: float) -> float:
        """Pack-side actuator force of the open pack (N = 0) at q [N]: eq 15 with T_c = 0, N = 0
        (ball ramp) or eq 10 with N = 0 (conventional)."""
        m = self.maps
        if self.ball_ramp:
            b = cast("BallRampPackModel", m)
            return b.spring_force(q) * b.spring_arm(q) / b.force_arm(q)
        return m.spring_force(q)

    def update(self, q: float, f_a: float) -> None:
        """One tick with the pack coordinate q [rad] and the pack-side force F_a [N]."""
        m = self.maps
        lim = self.lim
        if q < m.q_touch - lim.min_approach_q:
            self._armed = True
        # the search window starts where the kiss point can be at all (calibration - max_offset):
        # a kiss point further than min_approach_q before the map's is seen too (touch point
        # earlier than the map: the launch's fast approach runs into it)
        if q < self.q_touch_cal - lim.max_offset_q - lim.min_approach_q:
            self._count = 0
        elif self._armed:
            if q > self._q_prev:
                excess = f_a - self._spring_curve(q)
                if excess > lim.kiss_excess_N:
                    if self._count == 0:
                        self._q_first = q
                    self._count += 1
                    if self._count >= lim.confirm_ticks:
                        self._estimate(self._q_first, q)
                        self._armed = False
                else:
                    self._count = 0
        self._q_prev = q

    def within_range(self, q: float) -> float:
        """``q`` [rad] limited to the adaptation's range, the calibrated touch point +- max_offset_q
        (one bound for the shift-end steps and the LAUNCH tracking)."""
        hi = self.q_touch_cal + self.lim.max_offset_q
        if q > hi:
            return hi
        lo = self.q_touch_cal - self.lim.max_offset_q
        return lo if q < lo else q

    def _estimate(self, q_detect: float, q: float) -> None:
        m = self.maps
        lim = self.lim
        # travel the cushion needs for the threshold excess: N (R_b tan a - mu R_c) / K = excess
        # (ball ramp, eq 8 slipping); N = excess on the conventional pack (eq 10, no mu)
        if self.ball_ramp:
            b = cast("BallRampPackModel", m)
            n_thr = lim.kiss_excess_N * b.force_arm(q) / (b.rb_tan - self.mu_model * b.R_c)
        else:
            n_thr = lim.kiss_excess_N
        est = q_detect - m.compression_from_normal_force(n_thr) / m.compression_per_q
        self.estimate = est
        self.estimates += 1
        if self.launch_mode:
            step = est - m.q_touch
        else:
            step = lim.gain * (est - m.q_touch)
            if step > lim.max_step_q:
                step = lim.max_step_q
            elif step < -lim.max_step_q:
                step = -lim.max_step_q
        new = self.within_range(m.q_touch + step)
        d = new - m.q_touch
        db = lim.launch_deadband_q if self.launch_mode else lim.deadband_q
        if d > db or d < -db:
            self.pending = new
            self.has_pending = True


class TouchPointAdaptation:
    """Both clutches' kiss-point estimators and the between-shifts application to the maps.

    ``controllers1``/``controllers2``: the actuator controllers of each clutch (their cached
    touch travel ``x_touch`` is refreshed with the maps)."""

    def __init__(self, obs1: ClutchTorqueObserver, obs2: ClutchTorqueObserver,
                 controllers1: Iterable[ClutchActuatorController],
                 controllers2: Iterable[ClutchActuatorController], mu_model: float,
                 limits: TouchPointAdaptationLimits | None = None, enabled: bool = True):
        lim = limits or TouchPointAdaptationLimits().for_pack(obs1.maps.compression_per_q)
        # between shifts: the ball-ramp pack only (the conventional pack's step application was
        # never validated on the shift scenarios); in LAUNCH: both packs (update_launch)
        self.enabled = enabled and obs1.has_mu_free
        self.launch_enabled = enabled
        self.obs: tuple[ClutchTorqueObserver, ClutchTorqueObserver] = (obs1, obs2)
        self.ctrls: tuple[tuple[ClutchActuatorController, ...], tuple[ClutchActuatorController, ...]] = (
            tuple(controllers1), tuple(controllers2))
        self.est = (ClutchTouchPointEstimator(obs1.maps, mu_model, lim),
                    ClutchTouchPointEstimator(obs2.maps, mu_model, lim))
        self.log: list = []
        self.applied = 0
        self.adapted = False        # a step was applied this tick (fault monitor warning)
        self.lim = lim
        # LAUNCH torque-balance state (clutch 1, the launch clutch)
        self.w_idle = 0.0           # PS speed learned in NEUTRAL with zero request [rad/s]
        self._idle_primed = False
        self._w_prev = 0.0
        self._a_ps = 0.0
        self._T_req_prev = 0.0
        self._steady_s = 0.0
        self.T_bal = 0.0            # PS-shaft torque balance [Nm] (filtered)
        self.q_bal = 0.0            # touch point from the balance [rad] (filtered)
        self.balance_valid = False
        self._launching = False
        self._q_launch0 = 0.0
        self.launch_changes = 0     # launches that moved the clutch-1 map
        self._q_bal_fresh = True
        self._moving = False        # tracking the balance estimate (this launch)
        # eq-10 tracking of both clutches (conventional pack, ``_track_eq10``): per clutch the
        # filtered estimate [q], a fresh filter, tracking under way, the map at its start
        self.q_eq10 = [obs1.maps.q_touch, obs2.maps.q_touch]
        self._eq10_fresh = [True, True]
        self._eq10_moving = [False, False]
        self._eq10_q0 = [0.0, 0.0]
        self._eq10_none = [0, 0]    # consecutive ticks without contact where the map claims some
        self._eq10_q_prev = [0.0, 0.0]   # last tick's q (moving towards the disk or not)
        self._eq10_search = [False, False]   # a kiss-point search (map jump) under way
        self.eq10_changes = 0       # tracking episodes that moved a map

    def update_launch(self, launching: bool, idle: bool, w_ps: float, T_req: float,
                      J_ps: float, dt: float, tick: int) -> None:
        """One tick of the LAUNCH torque-balance check (module doc), after ``update``.
        ``launching``: phase LAUNCH; ``idle``: phase NEUTRAL (the idle speed is learned there
        while the request is zero); w_ps [rad/s]; T_req: this tick's PS torque request [Nm]."""
        if not self.launch_enabled:
            return
        lim = self.lim
        a = 2.0 * math.pi * lim.balance_filter_hz * dt
        if a > 1.0:
            a = 1.0
        if self._idle_primed:
            self._a_ps += ((w_ps - self._w_prev) / dt - self._a_ps) * a
        self._idle_primed = True
        self._w_prev = w_ps
        dT = T_req - self._T_req_prev
        self._T_req_prev = T_req
        self._steady_s = 0.0 if (dT > 0.05 or dT < -0.05) else self._steady_s + dt
        if idle and -0.05 < T_req < 0.05:
            self.w_idle += (w_ps - self.w_idle) * a if self.w_idle > 0.0 else w_ps
        e = self.est[0]
        if not e.ball_ramp:
            # clutch 1 in LAUNCH is the balance branch's below; everything else is tracked here
            if not launching:
                self._track_eq10(0, dt, tick)
            self._track_eq10(1, dt, tick)
        m = e.maps
        e.launch_mode = launching
        if not launching:
            if self._launching:
                self._launching = False
                if m.q_touch != self._q_launch0:
                    self.launch_changes += 1
                    self.log.append((tick, 1, self.q_bal, m.q_touch))
            self.balance_valid = False
            return
        if not self._launching:
            self._launching = True
            self._q_launch0 = m.q_touch
            self._q_bal_fresh = True
            self._moving = False
            self.T_bal = T_req - J_ps * self._a_ps
        self.T_bal += (T_req - J_ps * self._a_ps - self.T_bal) * a
        if e.has_pending:
            # the approach crossed the real kiss point before the map's (touch point earlier):
            # in LAUNCH the engagement cannot wait for the end of the shift
            self._apply(0, tick)
        o = self.obs[0]
        q = o.theta_br
        if e.ball_ramp:
            t_model = o.T_mufree
            valid = (self._steady_s > lim.balance_settle_s and self.w_idle > 0.0
                     and w_ps > self.w_idle + lim.idle_margin_rad_s and t_model > lim.balance_min_model_Nm)
            # eq 15 with T_bal for T_c, solved for N
            n_bal = o.N + (self.T_bal - t_model) / cast("BallRampPackModel", m).rb_tan
        else:
            # eq 10: the force sensor measures N + F_s; valid once the map claims contact
            valid = o.N > o.N_min
            n_bal = o.F_a - o.F_s
        self.balance_valid = valid
        if not valid:
            return
        if n_bal > 0.0:
            q_est = q - m.compression_from_normal_force(n_bal) / m.compression_per_q
        else:
            q_est = q + lim.late_push_q
        b = 2.0 * math.pi * lim.launch_filter_hz * dt
        self.q_bal = q_est if self._q_bal_fresh else self.q_bal + (q_est - self.q_bal) * (b if b < 1.0 else 1.0)
        self._q_bal_fresh = False
        d = self.q_bal - m.q_touch
        # a nominal pack's launch leaves the map alone (eq 15 and the balance within the deadband)
        db = lim.launch_deadband_q
        if not self._moving:
            if -db < d < db:
                return
            # once the balance has shown a real offset, it is tracked for the rest of this launch
            # (a stop inside the deadband would leave ~8 Nm of eq-15 error: a long, hot slip)
            self._moving = True
        self._step_toward(0, d, lim.launch_rate_q_per_s * dt)

    def _track_eq10(self, k: int, dt: float, tick: int) -> None:
        """Kiss-point tracking of clutch k on a pack without eq 15 (conventional, eq 10), in any
        phase while its map claims contact (N_map > N_min): the force sensor reads N + F_s whatever
        the torque and mu (eq 10: nothing self-energises), so N_meas = F_a - F_s(q) and the inverted
        cushion map give the touch point q - N^-1(N_meas) / c at once; no contact felt while the map
        claims some puts it beyond q (``late_push_q``). Why on a loaded clutch and not only on the
        approach: facing wear (sec 4) can arrive while the clutch is closed (the campaign's step in
        a shift or in the lock-up), and an eq-34 clamp on the old map then carries a fraction of the
        torque it is sized for: the lock-up slip does not close (code 2) and an on-coming clutch
        flares into a tie-up. A nominal pack stays inside ``launch_deadband_q`` (the force sensor
        agrees with the map to ~35 N, part friction while the screw moves: ~0.01 mm of plate
        travel), so its maps are never touched; past it the map follows the filtered estimate at
        ``eq10_rate_q_per_s`` (no step for the eq-34 position loop) until within ``eq10_stop_q``,
        bounded to ``max_offset_q`` from the calibration. The start of each episode raises the
        TOUCH_POINT warning (``adapted``); its net change is logged when it ends."""
        o = self.obs[k]
        e = self.est[k]
        m = e.maps
        lim = self.lim
        if not o.N > o.N_min:
            self._eq10_fresh[k] = True
            self._eq10_none[k] = 0
            self._eq10_q_prev[k] = o.theta_br
            # a kiss-point search under way stays open while the clutch is at the disk (the jump
            # put the map past it, where it claims no contact): the contact that the loop finds
            # next refines the jump's estimate; a clutch moving back off the disk ends it
            if not (self._eq10_search[k] and o.theta_br > m.q_touch - lim.min_approach_q):
                self._end_eq10(k, tick)
            return
        n_meas = o.F_a - o.F_s
        q = o.theta_br
        q_prev = self._eq10_q_prev[k]
        self._eq10_q_prev[k] = q
        if n_meas > lim.kiss_excess_N:
            self._eq10_none[k] = 0
            q_est = q - m.compression_from_normal_force(n_meas) / m.compression_per_q
        else:
            # the map claims more than N_min and the sensor feels no contact (no more than the
            # approach's kiss_excess_N above the spring: part friction and offset): the disk lies
            # beyond q. A clutch moving towards it faster than ``eq10_approach_q_per_s`` (an
            # engagement: the launch clutch, the on-coming clutch) carries nothing a step could
            # disturb: after confirm_ticks the map jumps to just beyond q (a kiss-point search:
            # the loop's target moves on with it until contact shows) instead of crawling there
            # at the rate limit while the clutch slips open. A clutch not moving in (an engaged
            # clutch that the wear let go, or one being released) is only followed at the rate
            # limit: a step would put its estimated torque at 0 at once, and the phase machine
            # would release an off-going clutch that the next ticks bring back into contact
            if q - q_prev > lim.eq10_approach_q_per_s * dt:
                c = self._eq10_none[k] + 1
                self._eq10_none[k] = c
                if c >= lim.confirm_ticks:
                    new = e.within_range(q + lim.late_push_q)
                    if new > m.q_touch:
                        if not self._eq10_moving[k]:
                            self._eq10_moving[k] = True
                            self._eq10_q0[k] = m.q_touch
                            self.adapted = True
                        self._set_q_touch(k, new)
                        self.q_eq10[k] = new
                        self._eq10_fresh[k] = True
                        self._eq10_search[k] = True
                    return
            else:
                self._eq10_none[k] = 0
            q_est = q + lim.late_push_q
        if self._eq10_fresh[k]:
            self._eq10_fresh[k] = False
            qf = q_est
        else:
            b = 2.0 * math.pi * lim.eq10_filter_hz * dt
            qf = self.q_eq10[k]
            qf += (q_est - qf) * (b if b < 1.0 else 1.0)
        self.q_eq10[k] = qf
        d = qf - m.q_touch
        if not self._eq10_moving[k]:
            db = lim.launch_deadband_q
            if -db < d < db:
                return
            self._eq10_moving[k] = True
            self._eq10_q0[k] = m.q_touch
            self.adapted = True
        elif -lim.eq10_stop_q < d < lim.eq10_stop_q:
            self._end_eq10(k, tick)
            return
        self._step_toward(k, d, lim.eq10_rate_q_per_s * dt)

    def _step_toward(self, k: int, d: float, step: float) -> None:
        """Move clutch k's touch point by ``d`` [rad or m, the map's q], at most ``step`` this
        tick, within the adaptation's range (the LAUNCH and the eq-10 tracking's rate limit)."""
        if d > step:
            d = step
        elif d < -step:
            d = -step
        q = self.est[k].maps.q_touch
        new = self.est[k].within_range(q + d)
        if new != q:
            self._set_q_touch(k, new)

    def _end_eq10(self, k: int, tick: int) -> None:
        """End of an eq-10 tracking episode of clutch k: log its net change."""
        self._eq10_search[k] = False
        if self._eq10_moving[k]:
            self._eq10_moving[k] = False
            q = self.est[k].maps.q_touch
            if q != self._eq10_q0[k]:
                self.eq10_changes += 1
                self.log.append((tick, k + 1, self.q_eq10[k], q))

    def update(self, tick: int, between_shifts: bool, open1: bool, open2: bool) -> None:
        """One tick after the observers' update."""
        self.adapted = False
        if not self.enabled:
            if self.launch_enabled and self.est[0].launch_mode:
                self.est[0].update(self.obs[0].theta_br, self.obs[0].F_a)
            return
        o1 = self.obs[0]
        o2 = self.obs[1]
        e1 = self.est[0]
        e2 = self.est[1]
        e1.update(o1.theta_br, o1.F_a)
        e2.update(o2.theta_br, o2.F_a)
        if between_shifts:
            if e1.has_pending and open1:
                self._apply(0, tick)
            if e2.has_pending and open2:
                self._apply(1, tick)

    def _set_q_touch(self, k: int, q: float) -> None:
        """Move clutch k's map (shared by observer and loops) and the loops' cached touch travel."""
        m = self.est[k].maps
        m.q_touch = q
        m.x_r_touch = q * m.release_travel_per_q
        for c in self.ctrls[k]:
            c.x_touch = m.x_r_touch

    def _apply(self, k: int, tick: int) -> None:
        e = self.est[k]
        self._set_q_touch(k, e.pending)
        e.has_pending = False
        self.applied += 1
        self.adapted = True
        self.log.append((tick, k + 1, e.estimate, e.pending))

    def q_touch(self, clutch_index: int) -> float:
        """Present touch point of clutch 1 or 2 [rad]."""
        return self.est[clutch_index - 1].maps.q_touch


__all__ = ["TouchPointAdaptationLimits", "ClutchTouchPointEstimator", "TouchPointAdaptation"]
