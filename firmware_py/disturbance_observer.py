"""Disturbance observer for the force-sensor part-friction error (sec 3.3.3, sec 4 "future work").

Error model (the paper's dominant remaining model error): the sensor at the actuator output sees

    F_meas = F_r (1 + e_pf tanh(v / v0))

friction between the parts between the sensor and the pressure plate, proportional to force,
with the sign of the actuator motion v. Eq 15 multiplies F_a by K = R_b tan(a) + L R_a
(~0.145 m), so 5 % of 800 N is ~6 Nm of torque error.

Observer. The actuator's own dynamics give an independent, slower estimate of F_r:

    m_eq x'' = F_m - F_fric(v) - F_r,   F_m = k_t i (2 pi / p) eta   (current-loop lag modelled)

Acceleration from a 1200 count/rev encoder is too noisy to differentiate, so the standard DOB
trick is used: everything passes through the same low-pass Q(s) = 1/(tau s + 1)^2, and
Q[m s v] = m (v1 - v2) / tau with v1 = Q1 v, v2 = Q1 v1 (two first-order stages):

    F_r_hat = Q[F_m - F_fric(v)] - m (v1 - v2) / tau,   r = Q[F_meas] - F_r_hat ~= e_pf phi,
    phi = Q[F_meas tanh(v_fast / v_sign)].

e_pf is a scalar least-squares estimate with exponential forgetting (time constant
forgetting_tau_s), adapted only while the actuator moves (|v2| > min_speed) and pushes
(F_r_hat > min_force). The corrected force fed to eq 15 is F_meas / (1 + e_hat tanh(v_fast / v_sign)).

Limits, honestly:
- The estimate is only as good as the current -> force model: the ball-screw friction (the very
  reason the paper prefers a force sensor, sec 2.2.1), k_t and the screw efficiency are nominal.
  A screw-friction model error dF appears as an additive force error, i.e. as a spurious e_pf of
  dF / F; the ~8 N Coulomb friction is 1 % of an 800 N clamp force.
- Direction of the part friction follows the *true* velocity with v0 ~ 0.1 mm/s; the encoder
  (1.67 um per count, 3.3 mm/s per count per tick) cannot resolve that, so the sign of the
  correction uses a 5 ms filtered velocity and a wider tanh (v_sign). Around reversals and in
  slow creep the correction is late or partial.
- It adapts only during motion; at standstill the correction fades with tanh(v/v_sign) -> 0,
  which matches the tanh error model but not a sensor that keeps a hysteresis offset at rest.
- One scalar for both directions: asymmetric friction is not modelled.
When disabled (``enabled`` False) an update still estimates but returns the measured force
unchanged. The firmware tick (``estimation.Estimation``) does not update a disabled observer at
all and resets it when enabled: it then starts from e_hat = 0, i.e. from the measured force. Allocation-free per update.
"""
from __future__ import annotations

import math

from .calibration import FirmwareCalibration, check_clutch_index

_tanh = math.tanh


class ForceSensorDisturbanceObserver:
    """Per-clutch part-friction observer; ``update`` returns the corrected actuator-output force [N]."""

    VELOCITY_FAST_TAU_S = 0.005

    def __init__(self, cal: FirmwareCalibration, clutch_index: int, enabled: bool | None = None):
        check_clutch_index(clutch_index)
        d = cal.disturbance_observer
        a = cal.actuator
        self.clutch_index = clutch_index
        self.enabled = d.enabled if enabled is None else bool(enabled)
        self.tau = d.filter_tau_s
        self.forgetting_tau = d.forgetting_tau_s
        self.v_sign = d.sign_speed_m_per_s
        self.min_speed = d.min_speed_m_per_s
        self.min_force = d.min_force_N
        self.e_max = d.e_max
        self.force_per_amp = a.force_per_amp_N_per_A
        self.mass = a.equivalent_mass_kg
        self.coulomb = a.coulomb_friction_N
        self.viscous = a.viscous_friction_Ns_per_m
        self.fric_speed = cal.control.friction_ff_speed_m_per_s
        self.current_tau = a.current_loop_tau_s
        self.current_limit = a.current_limit_A
        self.travel_per_count = a.screw_lead_m / cal.encoder.counts_per_rev
        self.reset()

    def reset(self) -> None:
        self._initialised = False
        self._x_prev = 0.0
        self.i_model = 0.0
        self.v_fast = 0.0
        self.v1 = 0.0
        self.v2 = 0.0
        self.u1 = 0.0
        self.u2 = 0.0
        self.fm1 = 0.0
        self.fm2 = 0.0
        self.p1 = 0.0
        self.p2 = 0.0
        self._num = 0.0
        self._den = 0.0
        self.e_hat = 0.0
        self.force_model_N = 0.0
        self.residual_N = 0.0
        self.corrected_force_N = 0.0

    def update(self, encoder_count: int, force_N: float, current_cmd_A: float, dt_s: float) -> float:
        """One tick. ``current_cmd_A`` is the motor current command in effect over the last
        interval (the controller's previous output). Returns the corrected force [N] if enabled,
        else ``force_N``."""
        # state and constants in locals, written back once (the same float operations in the
        # same order as the filter equations: results bit for bit as before)
        x = encoder_count * self.travel_per_count
        if not self._initialised:
            self._initialised = True
            self._x_prev = x
            self.fm1 = self.fm2 = force_N
            self.u1 = self.u2 = force_N
        v_raw = (x - self._x_prev) / dt_s
        self._x_prev = x
        # driver current loop (first order) on the clamped command
        i_cmd = current_cmd_A
        lim = self.current_limit
        if i_cmd > lim:
            i_cmd = lim
        elif i_cmd < -lim:
            i_cmd = -lim
        i_model = self.i_model
        i_model += (i_cmd - i_model) * dt_s / (self.current_tau + dt_s)
        self.i_model = i_model
        v_fast = self.v_fast
        v_fast += (v_raw - v_fast) * dt_s / (self.VELOCITY_FAST_TAU_S + dt_s)
        self.v_fast = v_fast
        tau = self.tau
        a = dt_s / (tau + dt_s)
        v1 = self.v1 + (v_raw - self.v1) * a
        v2 = self.v2 + (v1 - self.v2) * a
        self.v1 = v1
        self.v2 = v2
        u = (self.force_per_amp * i_model
             - self.coulomb * _tanh(v1 / self.fric_speed) - self.viscous * v1)
        u1 = self.u1
        u1 += (u - u1) * a
        u2 = self.u2
        u2 += (u1 - u2) * a
        self.u1 = u1
        self.u2 = u2
        fm1 = self.fm1
        fm1 += (force_N - fm1) * a
        fm2 = self.fm2
        fm2 += (fm1 - fm2) * a
        self.fm1 = fm1
        self.fm2 = fm2
        sgn = _tanh(v_fast / self.v_sign)
        p1 = self.p1
        p1 += (force_N * sgn - p1) * a
        p2 = self.p2
        p2 += (p1 - p2) * a
        self.p1 = p1
        self.p2 = p2
        f_hat = u2 - self.mass * (v1 - v2) / tau
        r = fm2 - f_hat
        self.force_model_N = f_hat
        self.residual_N = r
        min_speed = self.min_speed
        if (v2 > min_speed or v2 < -min_speed) and f_hat > self.min_force:
            lam = 1.0 - dt_s / self.forgetting_tau
            phi = p2
            num = lam * self._num + phi * r
            den = lam * self._den + phi * phi
            self._num = num
            self._den = den
            if den > 1.0:
                e = num / den
                e_max = self.e_max
                if e > e_max:
                    e = e_max
                elif e < -e_max:
                    e = -e_max
                self.e_hat = e
        corrected = force_N / (1.0 + self.e_hat * sgn)
        self.corrected_force_N = corrected
        return corrected if self.enabled else force_N
