"""Actuator plausibility (issue 11 sec 4): the encoder against the force sensor and the pack
kinematics, and the actuator's motion against its motor current. Two checks per clutch, run by
the supervision stage every tick after the fault monitor's own checks; their conditions are
debounced and latched by the fault monitor (codes 31/32 and 33/34, docs/faults.md).

* **Encoder against force (lost pulses, codes 31/32).** Above the touch point the pack's force
  at the actuator is a function of the position alone, up to the clutch torque, which the facing
  bounds: eq 8 / eq 12 solved for F_a (``PackModel.actuator_force_model``),

      F_a(theta, mu) = (N(theta) (R_b tan a - mu R_c) + F_s(theta) S(theta)) / K(theta),

  with |mu| <= ``encoder_force_mu_bound`` (above the design maximum; a locked clutch uses less).
  The largest force the position allows is F_a(theta, -mu_bound) (negative torque: the ball ramp
  pushes back). On the conventional pack eq 10 (F_a = N + F_s) has no torque term: the lever
  model gives one force per position. A measured F_a above that bound by more than
  ``encoder_force_tol_rel`` |F| + ``encoder_force_tol_N`` means the encoder under-reads the
  travel (lost pulses) or the force sensor over-reads; the check is one-sided on purpose: wear
  and an aged return spring make the pack carry *less* force at a position than the model, and
  they are warnings (45/47), not faults. The cushion is stiff (k1 ~ 3 MN/m), so a few hundred
  lost counts already move the bound by hundreds of N: the check needs no long debounce.
* **Encoder speed against current and force (codes 31/32).** The screw speed that the motor
  current and the measured force give (m_eq dv/dt = k_F i - F - friction, pulled to the encoder
  with ``encoder_observer_tau_s``) against the encoder speed: per tick beyond
  ``encoder_speed_residual_m_per_s`` (lost pulses), or as the mean over
  ``encoder_speed_mean_ticks`` consecutive fresh sensor frames beyond ``encoder_speed_mean_m_per_s``
  (a screw persistently slower than its current says, e.g. at 10 % of its speed, whose per-tick
  residual stays below the lost-pulse limit; the mean telescopes the count quantisation).
* **Seized actuator (codes 33/34).** While the actuator is under closed-loop current control,
  the motor force k_F i (i: the commanded current through the driver's first-order current
  loop, ``current_loop_tau_s``) minus the measured output force is the unbalance F_net on the
  screw (m_eq). A model screw is driven by it from the last encoder step: m_eq dv/dt = F_net -
  (F_c + margin + c_v |v|) sgn v (margin ``seize_net_force_rel`` |F| + ``seize_net_force_N``, for
  k_F and current-loop model errors), friction against its motion, unable to reverse it within
  a tick, holding it at rest while |F_net| <= F_c + margin. It starts at the slowest speed the
  last one-tick count step d proves, (|d| - 1) counts per tick less half a tick of braking (one
  count in one tick proves no speed). More friction than any healthy screw has and a lower start
  speed make its path a lower bound of a free screw's, braking travel included: if the range of
  its path exceeds ``seize_travel_counts`` while the encoder moved at most
  ``seize_frozen_counts``, the screw is seized. The slowest start bounds the travel along the
  step only: against it (a loop reversing a screw) a faster screw must brake first. So a window
  that starts on a step of one count or more also runs a far model from the fastest speed the
  step allows, (|d| + 1) counts per tick, held in the encoder band (frozen + 1 counts), and
  travel against the step counts only as far as the far model runs back (docs/faults.md, "a
  reversal from a slow step"). A moving encoder restarts the window; a repeated
  sensor frame (``sensor_tick`` unchanged) is no new look and is skipped, and after lost frames
  the window restarts from rest. This needs neither the loop's position error nor a saturated
  current, so it works in every phase and in the force/torque loops of an engaged clutch, where
  a stiff pack legitimately holds the encoder still -- but then with balanced forces.

Per-tick code is allocation-free: floats, ints and two-element lists made at start-up.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, cast

from .calibration import FirmwareCalibration

if TYPE_CHECKING:    # annotations only: typed, the compiled build reads their fields natively
    from .actuator_control import ClutchActuatorController
    from .pack_model import BallRampPackModel
    from .torque_observer import ClutchTorqueObserver

_OPEN = 0                      # ActuatorMode.OPEN: the driver retracts open-loop (current unknown)
_ENDSTOP_COUNTS = 30           # near the retracted end stop the screw rests on the stop


class ActuatorPlausibility:
    """Both clutches' encoder/force and seize checks. ``update`` returns nothing; the results are
    :attr:`encoder_bad` and :attr:`seized` (per clutch index 0/1) for the fault monitor."""

    def __init__(self, cal: FirmwareCalibration, tick_s: float):
        fd = cal.fault_detection
        a = cal.actuator
        self.mu_bound = fd.encoder_force_mu_bound
        self.tol_rel = fd.encoder_force_tol_rel
        self.tol_N = fd.encoder_force_tol_N
        self.encoder_ticks = fd.encoder_force_ticks
        # the pack as built (end-of-line identification): wear only moves the touch point later
        self.q_touch_new = (cal.touch_point_q(1), cal.touch_point_q(2))
        self.net_rel = fd.seize_net_force_rel
        self.net_N = fd.seize_net_force_N + a.coulomb_friction_N
        self.frozen_counts = fd.seize_frozen_counts
        self.kF = a.force_per_amp_N_per_A
        self.i_max = a.current_limit_A
        self.dt = tick_s
        self.inv_m = 1.0 / a.equivalent_mass_kg
        self.travel_per_count = a.screw_lead_m / cal.encoder.counts_per_rev
        self.seize_travel_m = fd.seize_travel_counts * self.travel_per_count
        self.v_quantum = self.travel_per_count / tick_s     # one count per tick [m/s]
        self.i_alpha = 1.0 - math.exp(-tick_s / a.current_loop_tau_s)
        self.v_residual_max = fd.encoder_speed_residual_m_per_s
        self.v_gain = tick_s / fd.encoder_observer_tau_s
        self.stop_counts = fd.encoder_stop_counts
        self.v_mean_max = fd.encoder_speed_mean_m_per_s
        self.mean_n = fd.encoder_speed_mean_ticks
        self.fc = a.coulomb_friction_N
        self.c_v = a.viscous_friction_Ns_per_m
        # the loops never ask for more than the approach speed; above it (x1.2) the driver's
        # voltage limit, which the firmware does not know, may cap the speed: the model stops there
        self.v_cap = 1.2 * cal.control.approach_speed_m_per_s
        # state per clutch
        self.i_est = [0.0, 0.0]            # driver current estimate [A]
        self.enc_ref = [0, 0]              # encoder count at the start of the standstill
        self.v_exp = [0.0, 0.0]            # speed the unbalance should have produced [m/s]
        self.s_exp = [0.0, 0.0]            # travel it should have produced [m]
        self.s_min = [0.0, 0.0]            # lowest / highest s_exp in this standstill window [m]
        self.s_max = [0.0, 0.0]
        # the far model screw (see _seize): started at the highest speed the window's first
        # encoder step allows, in that step's direction far_dir (+1/-1; 0: the same as the first)
        self.far_dir = [0, 0]
        self.v_far = [0.0, 0.0]
        self.s_far = [0.0, 0.0]
        self.s_far_ext = [0.0, 0.0]        # its lowest (far_dir +1) / highest (-1) position [m]
        # the encoder band a window allows: it ends once the encoder leaves +-frozen counts, so the
        # screw never was more than frozen + 1 counts from the window's start [m]
        self.band_m = (fd.seize_frozen_counts + 1) * self.travel_per_count
        # tick counter of this tick's sensor frame, set by the caller before ``update`` (-1: every
        # update is a new sample, as in unit tests); a repeated frame (late or lost frames keep the
        # last one valid) is no new look at the encoder: the seize check skips it
        self.sensor_tick = -1
        self.sample_tick = [-1, -1]        # sensor tick of the seize check's last sample
        self.excess_N = [0.0, 0.0]         # last force residual of the encoder check [N] (> 0: implausible)
        self.enc_prev = [0, 0]             # encoder count of the last tick
        self.v_model = [0.0, 0.0]          # screw speed from motor current and force [m/s]
        self.v_residual = [0.0, 0.0]       # encoder speed - v_model [m/s]
        # the residual's mean over the last mean_n consecutive fresh frames (ring buffers)
        self._r_buf = ([0.0] * self.mean_n, [0.0] * self.mean_n)
        self._r_idx = [0, 0]
        self._r_count = [0, 0]
        self._r_sum = [0.0, 0.0]
        self._r_tick = [-1, -1]            # sensor tick of the window's last sample
        self.v_residual_mean = [0.0, 0.0]  # last window mean [m/s] (0 while the window fills)
        self.judged = [False, False]       # the current was known this tick (closed-loop command)
        self.have_prev = [False, False]    # enc_prev is from the last tick (valid sensors)
        self.net_force_N = [0.0, 0.0]      # last unbalanced force k_F i - F [N]
        self.encoder_bad = [False, False]
        self.seized = [False, False]

    def update(self, k: int, obs: ClutchTorqueObserver, ctrl: ClutchActuatorController,
               sensors_valid: bool, commanding: bool,
               force_N: float | None = None) -> None:
        """Clutch k (0/1): ``force_N`` this tick's raw force-sensor reading [N] (not the observer's
        part-friction corrected force: whether that correction runs is the controller's choice, and
        the thresholds' margins cover the ~5 % part friction); ``obs`` its torque observer (updated
        this tick: encoder count, position, pack maps), ``ctrl`` the actuator
        controller in effect (``current_cmd_A``, ``mode``, ``velocity``: last tick's command,
        which the sensors of this tick have seen); ``commanding``: that command was sent (not
        FAULT_SAFE)."""
        if not sensors_valid:
            self.encoder_bad[k] = False
            self.seized[k] = False
            self.judged[k] = False
            self.have_prev[k] = False          # no encoder speed across a gap
            self._clear_window(k)
            return
        if force_N is None:            # callers without the raw reading (unit tests): the observer's
            force_N = obs.F_measured
        enc = obs.encoder_count
        v_enc = (enc - self.enc_prev[k]) * self.travel_per_count / self.dt if self.have_prev[k] else 0.0
        # the screw rested on the retracted stop at the last tick (count 0 is the stop)
        on_stop = self.have_prev[k] and self.enc_prev[k] <= self.stop_counts
        self.enc_prev[k] = enc
        judged = commanding and ctrl.mode != _OPEN and self.have_prev[k]
        self.have_prev[k] = True
        self.judged[k] = judged
        if judged:
            i = ctrl.current_cmd_A
            lim = self.i_max
            if i > lim:
                i = lim
            elif i < -lim:
                i = -lim
            self.i_est[k] += (i - self.i_est[k]) * self.i_alpha
            self.net_force_N[k] = self.kF * self.i_est[k] - force_N
        else:
            # open-loop retract (or nothing sent): the current is not known
            self.i_est[k] = 0.0
            self.net_force_N[k] = 0.0
        bad = self._encoder_force(k, obs, force_N)
        bad = self._encoder_speed(k, v_enc, judged, on_stop) or bad
        self.encoder_bad[k] = bad
        self._seize(k, obs, v_enc, judged, force_N)

    def _encoder_force(self, k: int, obs: ClutchTorqueObserver, force_N: float) -> bool:
        """Force band at the encoder position (eq 8/12, eq 10 conventional). The band is an upper
        bound, so it takes the earliest touch point the pack can have: the calibrated one of the
        new pack (wear only moves the touch point later), or the adapted one if that is earlier.
        The adaptation's kiss estimate is not trusted for this bound: near the self-locking mu
        (R_b tan a / R_c = 0.567) the ball ramp carries a slipping clutch's normal force with
        little actuator force, (R_b tan a - mu R_c) N / K, so at a physical mu of 0.45-0.5 the kiss
        excess shows late and the estimate (backed out with the model mu) lands ~1 mrad behind the
        real touch point; a band from there tripped on the healthy pack at its next engagement."""
        m = obs.maps
        q = obs.theta_br
        q_t = m.q_touch
        q_new = self.q_touch_new[k]
        if q_new < q_t:
            q_t = q_new
        if q <= q_t and m.has_mu_free:
            # below the touch point the fault monitor's zero-torque residual checks eq 15 (the
            # conventional pack has none: there the lever model F_a = F_s is this check's)
            self.excess_N[k] = 0.0
            return False
        f_hi = m.actuator_force_model(q, -self.mu_bound)       # eq 8/12 (eq 10 conventional)
        if q_t < m.q_touch:
            # the cushion force from the earlier touch point: N depends on q - q_touch only, and
            # F_a is linear in N with dF_a/dN = (R_b tan a + mu_b R_c) / K (eq 12; 1 by eq 10)
            dn = m.normal_force(q + (m.q_touch - q_t)) - m.normal_force(q)
            if m.has_mu_free:
                b = cast("BallRampPackModel", m)
                dn *= (b.rb_tan + self.mu_bound * b.R_c) / b.force_arm(q)
            f_hi += dn
        f = m.force_lever * force_N                             # F_a at the pack from the raw reading
        e = f - f_hi - (self.tol_rel * (f if f >= 0.0 else -f) + self.tol_N)
        self.excess_N[k] = e
        return e > 0.0

    def _encoder_speed(self, k: int, v_enc: float, judged: bool, on_stop: bool) -> bool:
        """Encoder speed against the screw's equation of motion m_eq dv/dt = k_F i - F - friction,
        integrated from the motor current and the measured force and pulled toward the encoder
        speed with ``encoder_observer_tau_s``. Lost pulses at a rate r [counts/s] shift the encoder
        speed by r x travel per count at once (20 000 counts/s: 33 mm/s), which no force explains;
        the residual decays with the time constant, so a 4-tick debounce sees it.

        The retracted end stop (``on_stop``: the encoder was at or below ``encoder_stop_counts`` at
        the last tick; count 0 is the stop) holds the screw with a reaction the firmware does not
        know, but only one way: a screw on the stop cannot move further back, so the model speed is
        at least 0 (a screw arriving at the stop was above it at the last tick: not clamped). That is
        also all that is known while the current is not (``judged`` False: open-loop retract, no
        command): the model then takes the encoder's speed, except a backward one on the stop.
        Without this, pulses lost while the screw rests on the stop (the on-coming clutch before
        its engagement) entered the model speed with the restart, and from there on the model
        carried the offset: the loss was never seen."""
        if judged:
            v = self.v_model[k]
            net = self.net_force_N[k]
            fc = self.fc
            if v > 0.0:
                net -= fc + self.c_v * v
            elif v < 0.0:
                net += fc - self.c_v * v
            elif -fc <= net <= fc:
                net = 0.0                          # static friction holds
            else:
                net -= fc if net > 0.0 else -fc
            v_new = v + net * self.inv_m * self.dt
            if (v > 0.0 and v_new < 0.0) or (v < 0.0 and v_new > 0.0):
                v_new = 0.0                        # friction cannot reverse the motion
            cap = self.v_cap
            if v_new > cap:
                v_new = cap
            elif v_new < -cap:
                v_new = -cap
        else:
            v_new = v_enc                          # current unknown: restart from the encoder
        if on_stop and v_new < 0.0:
            v_new = 0.0                            # the stop holds the screw
        r = v_enc - v_new
        self.v_residual[k] = r
        self.v_model[k] = v_new + r * self.v_gain if judged else v_new
        # an encoder standing still against the model is the seize check's (a stuck screw and a
        # stuck encoder look alike there; the force tells them apart on a loaded pack)
        if v_enc == 0.0:
            self._window(k, r, judged)
            return False
        return (r > self.v_residual_max or r < -self.v_residual_max) or self._window(k, r, judged)

    def _window(self, k: int, r: float, judged: bool) -> bool:
        """Mean of the speed residual over the last ``encoder_speed_mean_ticks`` consecutive fresh
        sensor frames, against ``encoder_speed_mean_m_per_s``: a screw that moves persistently
        slower (or faster) than its current and force say, by less than the per-tick limit. The
        per-tick residual carries the count quantisation (1 count per tick = 3.3 mm/s) and the
        model is pulled to the encoder (tau), so a slowed screw that the loop keeps moving at
        10-20 mm/s stays at 10-18 mm/s per tick; over n ticks the encoder steps telescope to one
        count of quantisation in n ticks (0.33 mm/s for 10). Only consecutive fresh frames count
        (the sensor tick advanced by one): a late or repeated frame moves the encoder's time base
        by a tick, which at 100 mm/s is a 10 mm/s error in a 10-tick mean, so it restarts the window
        (as does the current being unknown)."""
        st = self.sensor_tick
        fresh = st < 0 or st - self._r_tick[k] == 1
        self._r_tick[k] = st
        if not (judged and fresh):
            self._clear_window(k)
            return False
        n = self.mean_n
        i = self._r_idx[k]
        buf = self._r_buf[k]
        c = self._r_count[k]
        acc = self._r_sum[k] + r
        if c == n:
            acc -= buf[i]
        else:
            c += 1
            self._r_count[k] = c
        buf[i] = r
        self._r_sum[k] = acc
        i += 1
        self._r_idx[k] = 0 if i == n else i
        if c < n:
            self.v_residual_mean[k] = 0.0
            return False
        m = acc / n
        self.v_residual_mean[k] = m
        return m > self.v_mean_max or m < -self.v_mean_max

    def _clear_window(self, k: int) -> None:
        """Empty clutch k's residual window (sum, count and write index together: a sum kept
        across a restart would be divided by n with fewer than n samples behind it)."""
        self._r_count[k] = 0
        self._r_sum[k] = 0.0
        self._r_idx[k] = 0
        self.v_residual_mean[k] = 0.0

    def _seize(self, k: int, obs: ClutchTorqueObserver, v_enc: float, judged: bool, force_N: float) -> None:
        """Expected travel of a free screw while the encoder stands still (codes 33/34).

        The model screw obeys m_eq dv/dt = F_net - (F_c + margin + c_v |v|) sgn v, friction
        against the motion and unable to reverse it within a tick, held by friction while
        |F_net| <= F_c + margin; it starts at the slowest speed the encoder's last step proves.
        Its friction exceeds the screw's by the margin, so it brakes harder and drives slower
        than a healthy screw under the same forces: the range of its path (braking travel
        included) is a lower bound of the travel the encoder should have seen. Range above
        ``seize_travel_counts`` with the encoder within ``seize_frozen_counts``: seized.

        Against the window's first step the bound is the far model's (``far_dir``: started at
        the fastest speed the step allows, so it brakes that speed before it runs back): the
        range is then the near model's furthest point along the step minus the far model's
        furthest point against it. The far model is clamped to the encoder band, its speed
        stopped at the edge (the screw stayed inside the band, so it cannot have kept moving
        there)."""
        enc = obs.encoder_count
        st = self.sensor_tick
        gap = False
        if st >= 0:
            age = st - self.sample_tick[k]
            if age == 0 and judged:
                return                     # the same frame again: no new evidence, window kept
            self.sample_tick[k] = st
            # after lost frames the encoder step spans several ticks and the force between is not
            # known: the window restarts from rest (under-predicts, never over-predicts)
            gap = age != 1
        if not judged or gap:
            self._restart(k, enc, 0.0)
            return
        f = force_N
        net = self.net_force_N[k]
        thr = self.net_N + self.net_rel * (f if f >= 0.0 else -f)
        d = enc - self.enc_ref[k]
        if d > self.frozen_counts or d < -self.frozen_counts or (enc <= _ENDSTOP_COUNTS and net <= 0.0):
            # (on the retracted end stop only a force pushing off the stop must move the screw)
            # The encoder moved: a new window starts at the slowest speed its step over this tick
            # proves. A step of d counts in one tick is a travel between |d| - 1 and |d| + 1 counts
            # (the first edge may lie just behind the screw), so (|d| - 1) counts per tick is the
            # surely reached mean speed, and half a tick of the model's own braking brings it to
            # the end of the tick. A screw creeping at 0.2 mm/s shows 1-count steps, i.e. 3.3 mm/s
            # as a raw one-tick speed: taken at face value that "speed" seized a creeping screw
            # (sweep tie-up with a 1 kHz current chatter, docs/faults.md).
            #
            # The same step allows up to (|d| + 1) counts per tick: the far model starts there
            # (a decelerating screw's speed at the end of the tick is below its mean; see _seize).
            q = self.v_quantum
            if v_enc > q:
                v0 = v_enc - q - (thr + self.c_v * v_enc - net) * self.inv_m * self.dt * 0.5
                if v0 < 0.0:
                    v0 = 0.0
            elif v_enc < -q:
                v0 = v_enc + q + (thr - self.c_v * v_enc + net) * self.inv_m * self.dt * 0.5
                if v0 > 0.0 or enc <= _ENDSTOP_COUNTS:
                    v0 = 0.0               # (the retracted end stop may be what stopped it)
            else:
                v0 = 0.0
            self._restart(k, enc, v0)
            if v_enc >= q:
                self.far_dir[k] = 1
                self.v_far[k] = v_enc + q
            elif v_enc <= -q and enc > _ENDSTOP_COUNTS:
                self.far_dir[k] = -1
                self.v_far[k] = v_enc - q
            return
        a = self.inv_m * self.dt
        dt = self.dt
        v = _screw_speed(self.v_exp[k], net, thr, self.c_v, a)
        self.v_exp[k] = v
        s_k = self.s_exp[k] + v * dt
        self.s_exp[k] = s_k
        if s_k > self.s_max[k]:
            self.s_max[k] = s_k
        elif s_k < self.s_min[k]:
            self.s_min[k] = s_k
        # the encoder stayed within +-frozen counts of enc_ref while a free screw would have
        # covered this range of positions (braking travel is evidence too: it is a lower bound)
        far = self.far_dir[k]
        if far == 0:
            self.seized[k] = self.s_max[k] - self.s_min[k] > self.seize_travel_m
            return
        v = _screw_speed(self.v_far[k], net, thr, self.c_v, a)
        s_f = self.s_far[k] + v * dt
        band = self.band_m
        if far > 0:
            if s_f > band:                 # held inside the encoder band (see above)
                s_f = band
                if v > 0.0:
                    v = 0.0
            if s_f < self.s_far_ext[k]:
                self.s_far_ext[k] = s_f
            rng = self.s_max[k] - self.s_far_ext[k]
        else:
            if s_f < -band:
                s_f = -band
                if v < 0.0:
                    v = 0.0
            if s_f > self.s_far_ext[k]:
                self.s_far_ext[k] = s_f
            rng = self.s_far_ext[k] - self.s_min[k]
        self.v_far[k] = v
        self.s_far[k] = s_f
        self.seized[k] = rng > self.seize_travel_m

    def _restart(self, k: int, enc: int, v: float) -> None:
        """The encoder moved: a new standstill window starts at count ``enc`` with the model
        speed ``v`` [m/s] (the slowest the encoder's last step proves)."""
        self.enc_ref[k] = enc
        self.v_exp[k] = v
        self.s_exp[k] = 0.0
        self.s_min[k] = 0.0
        self.s_max[k] = 0.0
        self.far_dir[k] = 0
        self.v_far[k] = 0.0
        self.s_far[k] = 0.0
        self.s_far_ext[k] = 0.0
        self.seized[k] = False


def _screw_speed(v_old: float, net: float, thr: float, c_v: float, a: float) -> float:
    """The model screw's speed after one tick [m/s]: m_eq dv/dt = F_net - (thr + c_v |v|) sgn v
    (``a`` = dt / m_eq). Coulomb friction opposes the motion, not the force: it adds to an
    opposing force, and cannot reverse the screw (a force alternating around the balance -- a
    current chattering at 1 kHz -- then only creeps the model screw, as it does a real one); at
    rest, static friction holds it while |F_net| <= thr."""
    if v_old > 0.0:
        v = v_old + (net - thr - c_v * v_old) * a
        return v if v > 0.0 else 0.0
    if v_old < 0.0:
        v = v_old + (net + thr - c_v * v_old) * a
        return v if v < 0.0 else 0.0
    if net > thr:
        return (net - thr) * a
    if net < -thr:
        return (net + thr) * a
    return 0.0


__all__ = ["ActuatorPlausibility"]
