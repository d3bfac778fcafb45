"""Per-clutch actuator control: inverse actuator models and the position/force/torque loops that
turn a clutch target into a motor current command [A] (DBC TCU_ACTUATOR_CMD.Cn_MotorCurrentCmd).

Modes (``ActuatorMode``):

- OPEN: retract with a small negative current (smaller still near the end stop), speed limited by
  damping; ``is_open`` once the encoder shows the release travel ``open_margin`` before the touch
  point continuously for ``open_confirm_s``.
- HOLD_CLOSED: full clamp, i.e. the FORCE path with ``hold_closed_force_N``.
- TORQUE: clutch torque target [Nm], rate limited.
  * BR-DCT, inverse model "mu_free" (default): inverse eq 15 at the measured theta_BR gives the
    force F_a* = (R_b tan a N(theta) + F_s S(theta) - T*) / K(theta) that holds T* at this
    position; it is the feed-forward of the force reference, and an outer loop on the eq-15
    torque error e_T = T* - T_hat adds k_T e_T + ki_T int(e_T). k_T > 1/K is required: at fixed
    mu the force that holds a torque grows with theta more slowly than F_a*(theta) does, so a
    force loop on F_a*(theta) alone has positive position feedback (docs/actuator_model.md).
    The inner force loop is P + feed-forward + velocity damping. No mu anywhere.
  * conventional (default "eq34"): inverse eq 34, N* = |T*| / (mu_table R_c), then
    N^-1 and the kinematics give the target release travel; PID position loop + force
    feed-forward (eq 10: F_a = N + F_s).
  * "position_mu" (both variants): N* = |T*| / (mu_model (1 + MuModelError) R_c) -> target
    position, as above. Both mu-based models multiply their mu by ``mu_factor``, the online
    adaptation's estimate of mu_true / mu_model (1.0 = the calibration; mu_adaptation.py). This is how the tie-up experiment injects mu uncertainty into the actuator
    model (sec 3.4). MuModelError also scales the table mu of "eq34"; it has no effect on "mu_free".
  * |T*| < torque_zero: standby just before the kiss point.
- POSITION: release-travel target [m] (experiments, kiss point), PID + force feed-forward.
- FORCE: target force at the actuator output (force sensor) [N], PI force loop, rate limited
  (DBC BENCH_SCENARIO_CTRL.ActuatorRampRate via ``set_force_rate_limit``).

Kiss point: while the release travel is more than ``kiss_band`` before the touch point, FORCE,
HOLD_CLOSED and mu-free TORQUE approach it on a position profile (``approach_speed`` and a
sqrt(2 a d) + creep braking curve), then hand over to the force/torque loop. When the touch-point
adaptation moves the kiss point in by more than ``kiss_band`` behind an actuator or reference
still running in (the disk met before the map's kiss point), the reference stops where the
actuator is, so the loop brakes with the full current instead of the profile's ``approach_decel``
(``step``; issue 11 sec 3, tests/test_actuator_kiss_jump.py).

All currents are clamped to the calibration current limit; integrators use conditional
integration (no update while the output saturates in the error's direction) and clamps.
``step`` is allocation-free (plain floats and ints; mode constants are module ints).
"""
from __future__ import annotations

import math
from enum import IntEnum
from typing import cast

from .calibration import FirmwareCalibration, check_clutch_index
from brdct_common.generated.dbc_values import ActuatorDriverMode
from .disturbance_observer import ForceSensorDisturbanceObserver
from .pack_model import BallRampPackModel, PackModel
from .torque_observer import ClutchTorqueObserver, MuTable


class ActuatorMode(IntEnum):
    OPEN = 0
    HOLD_CLOSED = 1
    TORQUE = 2
    POSITION = 3
    FORCE = 4


DriverMode = ActuatorDriverMode      # DBC TCU_ACTUATOR_CMD.Cn_Mode value table


INVERSE_MODELS = ("mu_free", "eq34", "position_mu")

_OPEN = 0
_HOLD_CLOSED = 1
_TORQUE = 2
_POSITION = 3
_FORCE = 4
_INV_MU_FREE = 0
_INV_EQ34 = 1
_INV_POSITION_MU = 2


class ClutchActuatorController:
    """Actuator controller of clutch 1 or 2.

    ``observer``: a ClutchTorqueObserver the firmware already updates earlier in the tick (its
    state is used as is); if None the controller owns one and updates it in ``step`` (with the
    optional ``disturbance_observer`` correcting the force first)."""

    def __init__(self, cal: FirmwareCalibration, clutch_index: int, *, inverse_model: str | None = None,
                 observer: ClutchTorqueObserver | None = None,
                 disturbance_observer: ForceSensorDisturbanceObserver | None = None):
        check_clutch_index(clutch_index)
        self.cal = cal
        self.clutch_index = clutch_index
        if observer is None:
            self.observer = ClutchTorqueObserver(cal, clutch_index)
            self._owns_observer = True
        else:
            if observer.clutch_index != clutch_index:
                raise ValueError(f"observer is for clutch {observer.clutch_index}, controller for clutch {clutch_index}")
            self.observer = observer
            self._owns_observer = False
        self.dob = disturbance_observer
        self.maps: PackModel = self.observer.maps
        if inverse_model is None:
            inverse_model = self.maps.default_inverse_model
        if inverse_model not in INVERSE_MODELS:
            raise ValueError(f"inverse_model must be one of {INVERSE_MODELS}, got {inverse_model!r}")
        if inverse_model == "mu_free" and not self.maps.has_mu_free:
            raise ValueError("inverse_model 'mu_free' needs eq 15, which exists only for variant 'brdct' "
                             f"(calibration {cal.source} is {cal.variant!r})")
        self.inverse_model = inverse_model
        self._inv = INVERSE_MODELS.index(inverse_model)
        self.mu_table = MuTable(cal.friction_model.mu_table_x_r_m, cal.friction_model.mu_table_mu)
        c = cal.control
        a = cal.actuator
        self.kF = a.force_per_amp_N_per_A
        self.mass = a.equivalent_mass_kg
        self.current_limit = a.current_limit_A
        self.travel_max = a.travel_max_m
        self.coulomb = a.coulomb_friction_N if c.friction_feedforward else 0.0
        self.viscous = a.viscous_friction_Ns_per_m if c.friction_feedforward else 0.0
        self.fric_speed = c.friction_ff_speed_m_per_s
        self.v_tau = cal.observer.velocity_filter_tau_s
        self.g = c
        self.mu_model = cal.friction_model.mu_model
        self.x_touch = self.maps.x_r_touch
        self.force_rate = c.force_rate_N_per_s
        # state
        self.mode = _OPEN
        self.mu_model_error = 0.0
        self.mu_factor = 1.0          # online mu adaptation (mu_adaptation.py): mu_true / mu_model
        self.torque_target = 0.0
        self.torque_ref = 0.0
        self.force_target = 0.0
        self.force_ref = 0.0
        self.position_target = 0.0
        self.position_ref = 0.0
        self.position_v_ref = 0.0
        self.position_int = 0.0
        self.force_int = 0.0
        self.torque_int = 0.0
        self.engaged = False          # force/torque loop active (past the kiss point)
        self.is_open = False
        self._open_time = 0.0
        self._entering = True
        self._initialised = False
        self._x_prev = 0.0
        self._x_touch_prev = self.x_touch   # kiss point at the last tick (a jump in: step)
        self.x_r = 0.0
        self.velocity = 0.0
        self.force_used_N = 0.0
        self.force_reference_N = 0.0   # force reference of the inner loop (sensor units) [N]
        self.current_cmd_A = 0.0
        self.saturated = False
        self._mu_tab_target = cal.friction_model.mu_table_mu[0]

    # --- commands (allocation-free; call every tick or on change) -----------------------
    def _set_mode(self, mode: int) -> None:
        if mode != self.mode:
            self.mode = mode
            self._entering = True

    def set_open(self) -> None:
        self._set_mode(_OPEN)

    def set_hold_closed(self) -> None:
        self._set_mode(_HOLD_CLOSED)
        self.force_target = self.g.hold_closed_force_N

    def set_torque(self, target_Nm: float) -> None:
        """Clutch torque target [Nm] (> 0 drives the output)."""
        self._set_mode(_TORQUE)
        self.torque_target = target_Nm

    def set_position(self, release_travel_m: float) -> None:
        """Release travel target x_r [m], clamped to [0, travel_max]."""
        self._set_mode(_POSITION)
        self.position_target = min(max(release_travel_m, 0.0), self.travel_max)

    def set_force(self, force_N: float) -> None:
        """Target of the force sensor reading (actuator output force) [N]."""
        self._set_mode(_FORCE)
        self.force_target = force_N

    def set_force_rate_limit(self, rate_N_per_s: float) -> None:
        """Rate limit of force targets [N/s]; <= 0 restores the calibration default."""
        self.force_rate = rate_N_per_s if rate_N_per_s > 0.0 else self.g.force_rate_N_per_s

    def set_mu_model_error(self, relative_error: float) -> None:
        """MuModelError (DBC BENCH_SCENARIO_CTRL): mu_model -> mu_model (1 + error) in the mu-based inverse models."""
        if not -0.9 <= relative_error <= 0.9:
            raise ValueError(f"MuModelError must lie in [-0.9, 0.9], got {relative_error!r}")
        self.mu_model_error = relative_error

    def model_mu(self) -> float:
        """The mu this controller's mu-based model assumes at the measured position, before the
        online adaptation: the eq 34 table (eq34) or mu_model (position_mu, and the mu-based
        models of the BR-DCT), times (1 + MuModelError). The adaptation observes mu_true / this."""
        mu = self.observer.mu_table_value if self._inv == _INV_EQ34 else self.mu_model
        return mu * (1.0 + self.mu_model_error)

    def modelled_torque(self) -> float:
        """Clutch torque magnitude [Nm] this controller's mu-based model believes at the measured
        position: mu (1 + MuModelError) R_c N(theta) with the model's mu (position_mu: mu_model;
        eq34: the table at the measured travel). The mu-free model returns eq 15 (measured).
        Used by the torque-balance estimate of the off-going clutch (offgoing_torque_estimator)."""
        obs = self.observer
        if self._inv == _INV_MU_FREE:
            return obs.T_mufree
        mu = self.mu_model if self._inv == _INV_POSITION_MU else obs.mu_table_value
        return self.maps.torque_eq34(mu * (1.0 + self.mu_model_error) * self.mu_factor, obs.N)

    @property
    def driver_mode(self) -> int:
        """DBC Cn_Mode for this command: RETRACT while OPEN, CURRENT otherwise."""
        return DriverMode.RETRACT if self.mode == _OPEN else DriverMode.CURRENT

    # --- helpers ------------------------------------------------------------------------
    def _friction_ff(self, v: float) -> float:
        return self.coulomb * math.tanh(v / self.fric_speed) + self.viscous * v

    def _clamp_current(self, i: float) -> float:
        lim = self.current_limit
        if i > lim:
            self.saturated = True
            return lim
        if i < -lim:
            self.saturated = True
            return -lim
        self.saturated = False
        return i

    def _position_loop(self, x_target: float, ff_force: float, x: float, v: float, dt: float) -> float:
        """Profiled PID position loop with force and acceleration feed-forward; returns the motor force [N].

        The reference moves toward ``x_target`` with speed <= creep + sqrt(2 a d) (d = distance
        left, so it brakes onto the target) and <= approach_speed, and with |acceleration| <= a;
        m_eq a_ref is fed forward, so stopping a move does not kick the 197 kg equivalent mass
        into an overshoot."""
        g = self.g
        a_max = g.approach_decel_m_per_s2
        d = x_target - self.position_ref
        dist = d if d > 0.0 else -d
        vmax = g.creep_speed_m_per_s + math.sqrt(2.0 * a_max * dist)
        if vmax > g.approach_speed_m_per_s:
            vmax = g.approach_speed_m_per_s
        v_des = vmax if d > 0.0 else -vmax
        v_old = self.position_v_ref
        dv = v_des - v_old
        dv_max = a_max * dt
        if dv > dv_max:
            dv = dv_max
        elif dv < -dv_max:
            dv = -dv_max
        v_new = v_old + dv
        step = v_new * dt
        if (d >= 0.0 and step >= d) or (d <= 0.0 and step <= d):
            self.position_ref = x_target            # arrived this tick
            # the reference moves at the target's pace: zeroing its speed on an arrival closer
            # than a creep step made a slowly moving target's reference restart from rest every
            # few ticks, and each restart's m_eq a_ref was fed forward while the stop never was
            # (+394 N on average: the conventional on-coming clutch 0.38 mm past its reference,
            # 22 against 13 Nm in the torque phase; test_actuator_control). A target at rest
            # gives d = 0, so v = 0, on the next tick.
            v_new = d / dt if dist <= vmax * dt else v_new
            a_ref = 0.0
        else:
            self.position_ref += step
            a_ref = dv / dt
        self.position_v_ref = v_new
        e = self.position_ref - x
        # integrate once the profiled reference has arrived (no wind-up during moves)
        di = g.position_ki_N_per_m_s * e * dt if self.position_ref == x_target else 0.0
        self.position_int += di
        lim = g.position_integral_limit_N
        if self.position_int > lim:
            self.position_int = lim
        elif self.position_int < -lim:
            self.position_int = -lim
        f = (ff_force + self.mass * a_ref + g.position_kp_N_per_m * e
             + g.position_kd_Ns_per_m * (v_new - v) + self.position_int + self._friction_ff(v_new))
        i_unsat = f / self.kF
        if (i_unsat > self.current_limit and e > 0.0) or (i_unsat < -self.current_limit and e < 0.0):
            self.position_int -= di          # conditional integration (anti-windup)
        return f

    def _force_loop(self, f_ref: float, f_meas: float, v: float, dt: float, integrate: bool) -> float:
        """Force loop at the actuator output (sensor units); returns the motor force [N]."""
        g = self.g
        e = f_ref - f_meas
        di = 0.0
        if integrate:
            di = g.force_ki_per_s * e * dt
            self.force_int += di
            lim = g.force_integral_limit_N
            if self.force_int > lim:
                self.force_int = lim
            elif self.force_int < -lim:
                self.force_int = -lim
        f = f_ref + g.force_kp * e + self.force_int - g.damping_Ns_per_m * v + self._friction_ff(v)
        i_unsat = f / self.kF
        if (i_unsat > self.current_limit and e > 0.0) or (i_unsat < -self.current_limit and e < 0.0):
            self.force_int -= di
        return f

    def _approach_or_engage(self, x: float) -> bool:
        """Kiss-point handling: True when the force/torque loop is active."""
        g = self.g
        if self.engaged:
            if x < self.x_touch - g.kiss_band_m - g.open_margin_m:
                self.engaged = False            # fell well back from the disk: approach again
                self.position_ref = x
                self.position_int = 0.0
        elif x >= self.x_touch - g.kiss_band_m:
            self.engaged = True
            self.force_int = 0.0
            self.torque_int = 0.0
        return self.engaged

    def _no_contact_force(self) -> float:
        """Pack reaction at the touch point with no torque, in sensor units [N] (approach feed-forward)."""
        return self.maps.actuator_force_model(self.maps.q_touch, 0.0) / self.maps.force_lever

    # --- per tick -----------------------------------------------------------------------
    def step(self, encoder_count: int, force_N: float, dt_s: float) -> float:
        """One control tick; returns the motor current command [A] (clamped to the current limit).

        ``encoder_count``: actuator motor encoder (DBC Cn_EncoderCount); ``force_N``: force sensor
        (DBC Cn_ActuatorForce). With an external observer (constructor ``observer=``) the force
        the observer was last updated with is used and ``force_N`` is ignored; with an owned
        observer it is updated here (after the optional disturbance observer)."""
        m = self.maps
        g = self.g
        x = encoder_count * m.travel_per_count
        if not self._initialised:
            self._initialised = True
            self._x_prev = x
        v_raw = (x - self._x_prev) / dt_s
        self._x_prev = x
        v = self.velocity + (v_raw - self.velocity) * dt_s / (self.v_tau + dt_s)
        self.velocity = v
        self.x_r = x
        # The touch-point adaptation moves the map at once when the approach meets the disk
        # before the map's kiss point (touch point earlier than the map, TouchPointAdaptation,
        # written between ticks): the kiss point then lies *behind* the actuator (or a position
        # reference, which the ~0.1 mm following error may keep short of it) still running in at
        # up to approach_speed. Braking the profile at approach_decel would need
        # v^2 / (2 a) (~1.7 mm of release travel from 0.1 m/s) and push the actuator that far
        # into the cushion: a torque step that stalls the engine (BR-DCT) or locks up with a
        # shock (conventional). So the reference stops where the actuator is and the position
        # loop's damping brakes it with the full current; the approach, the standby target and
        # the eq-34 path all continue from rest. Only on the tick of such a jump, by more than
        # the kiss band: a normal approach, whose map does not move, keeps the profile's own
        # braking, and so does a loaded clutch whose map the LAUNCH balance or the eq-10
        # tracking moves continuously (rate-limited, far less than the band per tick).
        x_touch = self.x_touch
        if (x_touch < self._x_touch_prev - g.kiss_band_m and self.position_v_ref > 0.0
                and (x_touch < self.position_ref or x_touch < x)
                and self.mode != _OPEN and self.mode != _POSITION):
            self.position_ref = x
            self.position_v_ref = 0.0
            self.position_int = 0.0
        self._x_touch_prev = x_touch
        obs = self.observer
        if self._owns_observer:
            f_used = force_N
            if self.dob is not None:
                f_used = self.dob.update(encoder_count, force_N, self.current_cmd_A, dt_s)
            obs.update(encoder_count, f_used)
        f_meas = obs.F_measured
        self.force_used_N = f_meas

        mode = self.mode
        if self._entering:
            self._entering = False
            self.position_ref = x
            self.position_int = 0.0
            self.force_int = 0.0
            self.torque_int = 0.0
            self.force_ref = f_meas
            self.engaged = False
            self.torque_ref = obs.T_model
            if mode != _OPEN:
                self._open_time = 0.0

        # open confirmation from the encoder, in every mode
        if x < self.x_touch - g.open_margin_m:
            self._open_time += dt_s
        else:
            self._open_time = 0.0
        self.is_open = self._open_time >= g.open_confirm_s

        if mode == _OPEN:
            i_open = g.open_hold_current_A if x < g.open_soft_zone_m else g.open_current_A
            f = -i_open * self.kF - g.open_damping_Ns_per_m * v
            self.force_reference_N = 0.0
        elif mode == _POSITION:
            f = self._position_loop(self.position_target, self._position_ff(x), x, v, dt_s)
            self.force_reference_N = 0.0
        elif mode == _FORCE or mode == _HOLD_CLOSED:
            f = self._force_mode(x, f_meas, v, dt_s)
        else:
            f = self._torque_mode(x, f_meas, v, dt_s)
        i = self._clamp_current(f / self.kF)
        self.current_cmd_A = i
        return i

    def _position_ff(self, x: float) -> float:
        """Feed-forward force at the position reference for the POSITION mode (no torque assumed)."""
        m = self.maps
        return m.actuator_force_model(m.q_from_travel(self.position_ref), 0.0) / m.force_lever

    def _force_mode(self, x: float, f_meas: float, v: float, dt: float) -> float:
        target = self.force_target
        d = target - self.force_ref
        step = self.force_rate * dt
        if d > step:
            d = step
        elif d < -step:
            d = -step
        self.force_ref += d
        self.force_reference_N = self.force_ref
        if not self._approach_or_engage(x):
            self.force_ref = f_meas if f_meas < target else target
            return self._position_loop(self.x_touch, self._no_contact_force(), x, v, dt)
        return self._force_loop(self.force_ref, f_meas, v, dt, True)

    def _torque_mode(self, x: float, f_meas: float, v: float, dt: float) -> float:
        g = self.g
        m = self.maps
        d = self.torque_target - self.torque_ref
        step = g.torque_rate_Nm_per_s * dt
        if d > step:
            d = step
        elif d < -step:
            d = -step
        t_ref = self.torque_ref + d
        self.torque_ref = t_ref
        mag = t_ref if t_ref >= 0.0 else -t_ref
        target_mag = self.torque_target if self.torque_target >= 0.0 else -self.torque_target
        if target_mag >= g.torque_zero_Nm and not self._approach_or_engage(x):
            # fast approach to the kiss point; the torque ramp starts at contact
            self.torque_ref = 0.0
            self.force_reference_N = 0.0
            return self._position_loop(self.x_touch, self._no_contact_force(), x, v, dt)
        if mag < g.torque_zero_Nm:
            # standby just before the kiss point
            self.engaged = False
            self.torque_int = 0.0
            self.force_reference_N = 0.0
            self.position_target = self.x_touch - g.standby_gap_m
            return self._position_loop(self.position_target, self._no_contact_force(), x, v, dt)
        if self._inv == _INV_MU_FREE:
            obs = self.observer
            q = obs.theta_br
            t_hat = obs.T_mufree
            band = g.torque_integral_band_Nm
            if self.saturated:
                # reference anti-windup: while the current limit holds the actuator, the torque
                # reference may not run further away from what the pack delivers
                if t_ref > t_hat + band and t_ref > 0.0:
                    t_ref = t_hat + band
                elif t_ref < t_hat - band and t_ref < 0.0:
                    t_ref = t_hat - band
                self.torque_ref = t_ref
            # loop error on the torque magnitude: more actuator force gives more |T_c| in both
            # slip directions (eq 8 / eq 12), so the sign of the feedback follows the torque sign
            e_t = t_ref - t_hat if t_ref >= 0.0 else t_hat - t_ref
            # inverse eq 15 at the measured theta_BR: F_a that holds t_ref here (feed-forward)
            # (the mu-free inverse is only accepted on a pack with eq 15: __init__)
            f_star = cast(BallRampPackModel, m).actuator_force_eq15(q, obs.N, obs.F_s, t_ref)
            # integrate only near the reference: the large entry error is the P path's job
            # (integrating it winds the integrator up into an overshoot)
            di = g.torque_ki_N_per_Nm_s * e_t * dt if -band < e_t < band else 0.0
            self.torque_int += di
            lim = g.torque_integral_limit_N
            if self.torque_int > lim:
                self.torque_int = lim
            elif self.torque_int < -lim:
                self.torque_int = -lim
            f_ref = (f_star + g.torque_force_gain_N_per_Nm * e_t + self.torque_int) / m.force_lever
            self.force_reference_N = f_ref
            f = self._force_loop(f_ref, f_meas, v, dt, False)
            i_unsat = f / self.kF
            if (i_unsat > self.current_limit and e_t > 0.0) or (i_unsat < -self.current_limit and e_t < 0.0):
                self.torque_int -= di
            return f
        # mu-based inverse models: torque -> normal force -> position
        if self._inv == _INV_EQ34:
            mu = self._mu_tab_target * (1.0 + self.mu_model_error) * self.mu_factor
        else:
            mu = self.mu_model * (1.0 + self.mu_model_error) * self.mu_factor
        n_star = m.normal_force_eq34(mag, mu)
        q_star = m.q_from_normal_force(n_star)
        x_star = m.travel_from_q(q_star)
        if x_star > self.travel_max:
            x_star = self.travel_max
        self._mu_tab_target = self.mu_table(x_star)     # eq 34 table at the target (fixed point over ticks)
        self.position_target = x_star
        # load compensation: the measured force on the ball ramp, the eq-10 model otherwise
        ff = m.position_feedforward(f_meas, self.position_ref)
        self.force_reference_N = ff
        return self._position_loop(x_star, ff, x, v, dt)
