"""The TCU's model of one clutch pack: one interface, a ball-ramp and a conventional implementation.

The calibration file's ``variant`` names the class (``make_pack_model``, like plant_sim's
``make_pack``; this module does not import the plant); the tick never asks which variant it runs.
Every paper equation the firmware evaluates per tick lives in exactly one method here, with its
number in the docstring; observer, actuator loops, touch-point adaptation and fault monitor call
these methods.

Common to both packs (``PackModel``), all functions of the pack coordinate q (theta_BR [rad] for
the ball-ramp pack, pressure-plate travel x_p [m] for the conventional pack):

- kinematics x_r = q * release_travel_per_q, count -> x_r by the screw lead;
- return spring F_s(q) = F_s0 + k_s q;
- cushion N(Delta) = k1 Delta + k3 Delta^3 for Delta > 0, Delta = c (q - q_touch)  (sec 3.3.1);
- eq 34, the position-and-mu torque model T_c = mu R_c N and its inverse.

Ball-ramp only (``BallRampPackModel``): L(q) (eq 7), beta(q), x_p (eq 5), K(q) = R_b tan a + L R_a
and S(q) = R_s sin b + R_b tan a cos b, the gains of eqs 9 and 12, the pack balance eq 8/12
solved for F_a, eq 15 and its inverse, eq 14. Conventional (``ConventionalPackModel``): eq 10
(G = G_s = 1, F_a = N + F_s); it has no eq 15, so its mu-free torque is reported as 0.

Why closed-form arithmetic and not a lookup table: every map is linear or a cubic, a handful of
float multiplications; a table needs an index search per map (slower in CPython) and adds an
interpolation error to the cushion map, the map eq 15 is most sensitive to (R_b tan a N is the
largest term of eq 15, ~250 Nm at 150 Nm clutch torque).

Per-tick methods take and return plain floats; nothing here allocates containers.
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod

from typing import TYPE_CHECKING, cast

from .calibration import BallRampPackCalibration, FirmwareCalibration, check_clutch_index

if TYPE_CHECKING:    # annotations only: typed, the compiled build reads their fields natively
    from .actuator_control import ClutchActuatorController


class PackModel(ABC):
    """Maps of one clutch pack (clutch 1 or 2) built once from the calibration."""

    variant = ""
    #: eq 15 exists: the pack's torque follows from actuator position and force alone
    has_mu_free = False
    #: inverse actuator model of ``ClutchActuatorController`` when none is named
    default_inverse_model = ""
    #: constraint 1 (sec 2.1): positive torque needs mu below this (no self-locking)
    self_lock_mu = math.inf

    def __init__(self, cal: FirmwareCalibration, clutch_index: int):
        check_clutch_index(clutch_index)
        p = cal.pack
        self.clutch_index = clutch_index
        self.R_c = p.R_c
        self.Fs0 = p.spring_preload_N
        self.k_s = p.spring_rate
        self.k1 = p.cushion_k1
        self.k3 = p.cushion_k3
        self.q_touch = cal.touch_point_q(clutch_index)
        self.q_max = p.q_max
        self.compression_per_q = p.compression_per_q
        self.release_travel_per_q = p.release_travel_per_q
        self.q_per_release_travel = 1.0 / p.release_travel_per_q
        self.force_lever = p.force_lever
        self.counts_per_rev = cal.encoder.counts_per_rev
        self.travel_per_count = cal.actuator.screw_lead_m / cal.encoder.counts_per_rev   # m/count
        self.x_r_touch = self.q_touch * p.release_travel_per_q
        # the clamp of an engaged clutch is sized at the lowest design mu (largest force)
        self.mu_hold = cal.friction_model.mu_design_min

    # --- kinematics ---------------------------------------------------------------------
    def q_from_travel(self, x_r: float) -> float:
        """Pack coordinate from release travel x_r [m]."""
        return x_r * self.q_per_release_travel

    def travel_from_q(self, q: float) -> float:
        """Release travel x_r [m] of pack coordinate q."""
        return q * self.release_travel_per_q

    # --- maps ---------------------------------------------------------------------------
    def spring_force(self, q: float) -> float:
        """Return spring force F_s(q) [N]."""
        return self.Fs0 + self.k_s * q

    def compression(self, q: float) -> float:
        """Disk cushion compression Delta [m] beyond the touch point (negative = gap)."""
        return self.compression_per_q * (q - self.q_touch)

    def normal_force(self, q: float) -> float:
        """N(q) [N]: cushion k1 Delta + k3 Delta^3 for Delta > 0 (sec 3.3.1), else 0."""
        d = self.compression_per_q * (q - self.q_touch)
        if d <= 0.0:
            return 0.0
        return d * (self.k1 + self.k3 * d * d)

    def compression_from_normal_force(self, normal_force_N: float) -> float:
        """Inverse cushion map Delta = N^-1(N) [m] (Newton on the cubic, 0 for N <= 0).

        The root lies below the linear guess N/k1 (k3 >= 0) and the cubic is convex for Delta > 0,
        so Newton started at N/k1 decreases monotonically onto the root without overshoot; 12
        fixed iterations reach machine precision for N up to 50 kN (checked in a test).
        """
        if normal_force_N <= 0.0:
            return 0.0
        d = normal_force_N / self.k1
        k1 = self.k1
        k3 = self.k3
        for _ in range(12):
            f = d * (k1 + k3 * d * d) - normal_force_N
            d -= f / (k1 + 3.0 * k3 * d * d)
        return d

    def q_from_normal_force(self, normal_force_N: float) -> float:
        """Pack coordinate that produces normal force N (touch point for N <= 0)."""
        return self.q_touch + self.compression_from_normal_force(normal_force_N) / self.compression_per_q

    # --- eq 34: the position-and-mu model (both packs) ----------------------------------
    def torque_eq34(self, mu: float, normal_force_N: float) -> float:
        """Eq 34: T_c = mu R_c N(theta_m) [Nm] (also eq 4, T_c = mu R_c N, with any model mu)."""
        return mu * self.R_c * normal_force_N

    def normal_force_eq34(self, torque_Nm: float, mu: float) -> float:
        """Inverse of eq 34: the normal force N = T_c / (mu R_c) [N] that carries torque_Nm."""
        return torque_Nm / (mu * self.R_c)

    # --- variant-specific interface ------------------------------------------------------
    @abstractmethod
    def plate_travel(self, q: float) -> float:
        """Pressure-plate travel x_p [m] (eq 5 for the ball ramp)."""

    @abstractmethod
    def actuator_force_model(self, q: float, mu_signed: float) -> float:
        """Pack-side actuator force F_a [N] that balances the pack at q when slipping with
        T_c = mu_signed R_c N (mu_signed < 0 for negative torque)."""

    @abstractmethod
    def hold_force(self, torque_Nm: float) -> float:
        """Force-sensor target [N] of an engaged clamp with slip capacity torque_Nm at mu_design_min."""

    @abstractmethod
    def gain_G(self, mu: float, q: float, lever_L: float | None = None) -> float:
        """Self-energizing gain G (eq 9; 1 for the conventional pack, eq 10)."""

    @abstractmethod
    def gain_G_inv(self, mu: float, q: float, lever_L: float | None = None) -> float:
        """Self-energizing inverse gain G_inv (eq 12; 1 for the conventional pack)."""

    @abstractmethod
    def gain_G_s(self, mu: float, q: float) -> float:
        """Return spring gain G_s (eq 9; 1 for the conventional pack)."""

    @abstractmethod
    def gain_G_s_inv(self, mu: float, q: float) -> float:
        """Return spring inverse gain G_s,inv (eq 12; 1 for the conventional pack)."""

    @abstractmethod
    def measured_torque(self, q: float, normal_force_N: float, actuator_force_N: float,
                        spring_force_N: float) -> float:
        """Clutch torque from actuator position and force alone [Nm] (eq 15), 0 without one."""

    @abstractmethod
    def mu_eq14(self, torque_eq15_Nm: float, normal_force_N: float) -> float:
        """Friction coefficient measured from actuator position and force (eq 14), 0 without one."""

    @abstractmethod
    def model_torque(self, torque_mu_free_Nm: float, torque_eq34_Nm: float) -> float:
        """The variant's own actuator-model torque: eq 15 (ball ramp) or eq 34 (conventional)."""

    @abstractmethod
    def control_torque(self, torque_mu_free_Nm: float, torque_eq34_Nm: float, slip_rad_s: float) -> float:
        """Signed clutch torque estimate the shift logic acts on [Nm] (> 0 drives the output)."""

    @abstractmethod
    def release_torque(self, torque_estimate_Nm: float, torque_balance_Nm: float) -> float:
        """Off-going torque the paper's tie-up release decision sees (sec 3.4) [Nm]."""

    @abstractmethod
    def command_hold(self, ctrl: ClutchActuatorController, torque_Nm: float) -> None:
        """Engaged clamp on ``ctrl`` (a ClutchActuatorController) for slip capacity torque_Nm."""

    @abstractmethod
    def command_locked_ramp(self, ctrl: ClutchActuatorController, torque_Nm: float, margin: float) -> None:
        """Capacity ramp of a synchronised (locked) on-coming clutch to torque_Nm (down-shift)."""

    @abstractmethod
    def position_feedforward(self, measured_force_N: float, position_ref_m: float) -> float:
        """Load feed-forward of the mu-based position loops, in sensor units [N]."""

    @abstractmethod
    def zero_torque_residual(self, q: float, actuator_force_N: float, spring_force_N: float) -> float:
        """Torque the pack model reports below the touch point, where the pack carries none [Nm]
        (fault monitor: a spring/force-sensor model error)."""

    @abstractmethod
    def mu_deviation(self, mu_measured: float, mu_table: float) -> float:
        """Distance of the measured friction coefficient (eq 14) from the eq 34 table."""


class BallRampPackModel(PackModel):
    """Ball-ramp self-energizing pack (sec 2.1): the TCU measures its torque by eq 15."""

    variant = "brdct"
    has_mu_free = True
    default_inverse_model = "mu_free"

    def __init__(self, cal: FirmwareCalibration, clutch_index: int):
        super().__init__(cal, clutch_index)
        p = cast(BallRampPackCalibration, cal.pack)
        self.R_a = p.R_a
        self.R_s = p.R_s
        self.rb_tan = p.R_b * math.tan(p.alpha)      # R_b tan(alpha) [m]
        self.L0 = p.lever_L0
        self.L_slope = p.lever_L_slope
        self.beta_max = p.beta_max
        self.beta_slope = (p.beta_min - p.beta_max) / p.q_max
        self.self_lock_mu = self.rb_tan / self.R_c
        self._hold_torque = math.nan       # hold_force cache (NaN never matches)
        self._hold_q_touch = math.nan
        self._hold_mu = math.nan
        self._hold_force = 0.0

    # --- maps ---------------------------------------------------------------------------
    def plate_travel(self, q: float) -> float:
        """Eq 5: x_p = R_b tan(alpha) theta_BR [m]."""
        return q * self.rb_tan

    def lever(self, q: float) -> float:
        """L(theta_BR), eq 7 (linearised over the stroke)."""
        return self.L0 + self.L_slope * q

    def beta(self, q: float) -> float:
        """Return spring angle beta(theta_BR) [rad] (linear from beta_max open to beta_min closed)."""
        return self.beta_max + self.beta_slope * q

    def force_arm(self, q: float) -> float:
        """K(theta) = R_b tan(alpha) + L(theta) R_a [m]: coefficient of F_a in eq 15 (numerator of G, eq 9)."""
        return self.rb_tan + (self.L0 + self.L_slope * q) * self.R_a

    def spring_arm(self, q: float) -> float:
        """S(theta) = R_s sin(beta) + R_b tan(alpha) cos(beta) [m]: coefficient of F_s in eq 15 (numerator of G_s)."""
        b = self.beta_max + self.beta_slope * q
        return self.R_s * math.sin(b) + self.rb_tan * math.cos(b)

    # --- gains (eq 9, eq 12) -------------------------------------------------------------
    def gain_G(self, mu: float, q: float, lever_L: float | None = None) -> float:
        """Eq 9: G = (R_b tan a + L R_a) / (R_b tan a - mu R_c). ``lever_L`` overrides L(theta_BR)
        (shows which L Table 2's G(0.3) = 8.87 needs)."""
        L = self.lever(q) if lever_L is None else lever_L
        return (self.rb_tan + L * self.R_a) / (self.rb_tan - mu * self.R_c)

    def gain_G_inv(self, mu: float, q: float, lever_L: float | None = None) -> float:
        """Eq 12: G_inv = (R_b tan a + L R_a) / (R_b tan a + mu R_c)."""
        L = self.lever(q) if lever_L is None else lever_L
        return (self.rb_tan + L * self.R_a) / (self.rb_tan + mu * self.R_c)

    def gain_G_s(self, mu: float, q: float) -> float:
        """Eq 9: G_s = (R_s sin b + R_b tan a cos b) / (R_b tan a - mu R_c)."""
        return self.spring_arm(q) / (self.rb_tan - mu * self.R_c)

    def gain_G_s_inv(self, mu: float, q: float) -> float:
        """Eq 12: G_s,inv = (R_s sin b + R_b tan a cos b) / (R_b tan a + mu R_c)."""
        return self.spring_arm(q) / (self.rb_tan + mu * self.R_c)

    def actuator_force_model(self, q: float, mu_signed: float) -> float:
        """Eq 8 / eq 12 solved for F_a: N = G F_a - G_s F_s (G_inv, G_s,inv for mu_signed < 0), i.e.
        F_a = (N (R_b tan a - mu R_c) + F_s S) / K [N], from R_b tan a N = F_a K + T_c - F_s S."""
        n = self.normal_force(q)
        return (n * (self.rb_tan - mu_signed * self.R_c) + self.spring_force(q) * self.spring_arm(q)) / self.force_arm(q)

    # --- eq 15, its inverse, eq 14 --------------------------------------------------------
    def torque_eq15(self, q: float, normal_force_N: float, actuator_force_N: float,
                    spring_force_N: float) -> float:
        """Eq 15: T_c = R_b tan(a) N(theta) - F_a (L(theta) R_a + R_b tan a)
        + F_s(theta) (R_s sin b + R_b tan a cos b) [Nm]; no mu."""
        # K(theta) and S(theta) written out (force_arm, spring_arm: the same expressions, so the
        # same floats); the tick evaluates eq 15 for both clutches every 0.5 ms
        rb_tan = self.rb_tan
        b = self.beta_max + self.beta_slope * q
        return (rb_tan * normal_force_N - actuator_force_N * (rb_tan + (self.L0 + self.L_slope * q) * self.R_a)
                + spring_force_N * (self.R_s * math.sin(b) + rb_tan * math.cos(b)))

    def actuator_force_eq15(self, q: float, normal_force_N: float, spring_force_N: float,
                            torque_Nm: float) -> float:
        """Inverse eq 15 at theta_BR = q: F_a = (R_b tan a N + F_s S - T_c) / K [N], the pack-side
        force that holds torque_Nm at this position (the mu-free inverse actuator model)."""
        return (self.rb_tan * normal_force_N + spring_force_N * self.spring_arm(q) - torque_Nm) / self.force_arm(q)

    def mu_eq14(self, torque_eq15_Nm: float, normal_force_N: float) -> float:
        """Eq 14 with the consistent sign, i.e. eq 15 divided by R_c N:

            mu = R_b tan a / R_c + (R_s sin b + R_b cos b tan a) F_s / (R_c N) - (R_b tan a + L R_a) F_a / (R_c N).

        The paper prints ``-`` in front of the F_s term, which contradicts eq 15 (derived from
        eqs 1-6, docs/actuator_model.md). Takes the eq 15 torque the tick already has."""
        return torque_eq15_Nm / (self.R_c * normal_force_N)

    def hold_force(self, torque_Nm: float) -> float:
        """Force-sensor target [N] that gives slip capacity torque_Nm at mu_design_min (eqs 8/9):
        N = T / (mu R_c) (eq 34 inverse), F_a = (N + G_s F_s) / G at the q where the cushion gives N.

        The clamp is commanded every tick of ENGAGED with the same torque: the last result is
        kept (keyed by the torque, the touch point and mu_hold, which the adaptations may move), so the
        12 Newton steps of N^-1 run only when the target changes. Same value, bit for bit."""
        mu = self.mu_hold          # the mu adaptation may lower it (mu_adaptation.py)
        if torque_Nm == self._hold_torque and self.q_touch == self._hold_q_touch and mu == self._hold_mu:
            return self._hold_force
        q = self.q_from_normal_force(self.normal_force_eq34(torque_Nm, mu))
        f = self.actuator_force_model(q, mu) / self.force_lever
        self._hold_torque = torque_Nm
        self._hold_q_touch = self.q_touch
        self._hold_mu = mu
        self._hold_force = f
        return f

    # --- the variant's decisions ----------------------------------------------------------
    def measured_torque(self, q: float, normal_force_N: float, actuator_force_N: float,
                        spring_force_N: float) -> float:
        """Eq 15 while the disk is compressed. Without compression (N = 0) the pack transmits
        nothing, while eq 15 would report F_s S - F_a K, which is not a torque when the actuator
        rests on its end stop (the stop, not the sensor, then takes the spring force)."""
        if normal_force_N > 0.0:
            return self.torque_eq15(q, normal_force_N, actuator_force_N, spring_force_N)
        return 0.0

    def model_torque(self, torque_mu_free_Nm: float, torque_eq34_Nm: float) -> float:
        """Eq 15 (measured)."""
        return torque_mu_free_Nm

    def control_torque(self, torque_mu_free_Nm: float, torque_eq34_Nm: float, slip_rad_s: float) -> float:
        """Eq 15 carries its own sign."""
        return torque_mu_free_Nm

    def release_torque(self, torque_estimate_Nm: float, torque_balance_Nm: float) -> float:
        """Sec 3.2: the BR-DCT releases on its eq-15 estimate."""
        return torque_estimate_Nm

    def command_hold(self, ctrl: ClutchActuatorController, torque_Nm: float) -> None:
        """The force-sensor target of ``hold_force`` (force loop at the calibration rate limit),
        never above the full clamp ``hold_closed_force_N`` (the lock-up's extra clamp, control.py)."""
        ctrl.set_force_rate_limit(0.0)
        f = self.hold_force(torque_Nm)
        cap = ctrl.g.hold_closed_force_N
        ctrl.set_force(f if f < cap else cap)

    def command_locked_ramp(self, ctrl: ClutchActuatorController, torque_Nm: float, margin: float) -> None:
        """A locked clutch's eq 15 sees the transmitted torque, not the capacity: ramp the capacity
        by force (margin * T at mu_design_min, as in HOLD)."""
        ctrl.set_force_rate_limit(0.0)
        ctrl.set_force(self.hold_force(margin * torque_Nm) if torque_Nm > 0.5 else 0.0)

    def position_feedforward(self, measured_force_N: float, position_ref_m: float) -> float:
        """The measured force: a mu-based force model would carry the mu error amplified by the
        self-energizing gain (dF_a/dmu = -R_c N / K)."""
        return measured_force_N

    def zero_torque_residual(self, q: float, actuator_force_N: float, spring_force_N: float) -> float:
        """Eq 15 with N = 0: F_s S - F_a K (S and K written out as in torque_eq15)."""
        rb_tan = self.rb_tan
        b = self.beta_max + self.beta_slope * q
        return (spring_force_N * (self.R_s * math.sin(b) + rb_tan * math.cos(b))
                - actuator_force_N * (rb_tan + (self.L0 + self.L_slope * q) * self.R_a))

    def mu_deviation(self, mu_measured: float, mu_table: float) -> float:
        """|mu (eq 14)| - mu_table (eq 34)."""
        return (mu_measured if mu_measured >= 0.0 else -mu_measured) - mu_table


class ConventionalPackModel(PackModel):
    """Conventional dry DCT pack with a release lever: eq 10, G = G_s = 1; no eq 15."""

    variant = "conventional"
    has_mu_free = False
    default_inverse_model = "eq34"

    def plate_travel(self, q: float) -> float:
        """The pack coordinate is the plate travel x_p [m]."""
        return q

    def gain_G(self, mu: float, q: float, lever_L: float | None = None) -> float:
        """Eq 10: G = 1."""
        return 1.0

    def gain_G_inv(self, mu: float, q: float, lever_L: float | None = None) -> float:
        """Eq 10: G_inv = 1 (same capacity both ways)."""
        return 1.0

    def gain_G_s(self, mu: float, q: float) -> float:
        """Eq 10: G_s = 1."""
        return 1.0

    def gain_G_s_inv(self, mu: float, q: float) -> float:
        """Eq 10: G_s,inv = 1."""
        return 1.0

    def actuator_force_model(self, q: float, mu_signed: float) -> float:
        """Eq 10: F_a = N + F_s (no mu: nothing self-energises)."""
        return self.normal_force(q) + self.Fs0 + self.k_s * q

    def hold_force(self, torque_Nm: float) -> float:
        """Force-sensor reading of a clamp with slip capacity torque_Nm at mu_design_min (eq 10)."""
        q = self.q_from_normal_force(self.normal_force_eq34(torque_Nm, self.mu_hold))
        return self.actuator_force_model(q, 0.0) / self.force_lever

    def measured_torque(self, q: float, normal_force_N: float, actuator_force_N: float,
                        spring_force_N: float) -> float:
        """No eq 15 (the force does not depend on the torque, eq 10): reported as 0."""
        return 0.0

    def mu_eq14(self, torque_eq15_Nm: float, normal_force_N: float) -> float:
        """No eq 14 (it is eq 15 divided by R_c N): reported as 0."""
        return 0.0

    def model_torque(self, torque_mu_free_Nm: float, torque_eq34_Nm: float) -> float:
        """Eq 34 (position and table mu)."""
        return torque_eq34_Nm

    def control_torque(self, torque_mu_free_Nm: float, torque_eq34_Nm: float, slip_rad_s: float) -> float:
        """Eq 34 gives a magnitude; its sign follows the slip (locked: drive direction)."""
        return -torque_eq34_Nm if slip_rad_s < -1.0 else torque_eq34_Nm

    def release_torque(self, torque_estimate_Nm: float, torque_balance_Nm: float) -> float:
        """Sec 3.4: a conventional TCU has no torque measurement of the off-going clutch; its
        release decision sees the PS-shaft torque balance."""
        return torque_balance_Nm

    def command_hold(self, ctrl: ClutchActuatorController, torque_Nm: float) -> None:
        """The eq-34 inverse for torque_Nm: a release-travel target (position/capacity clamp)."""
        ctrl.set_torque(torque_Nm)

    def command_locked_ramp(self, ctrl: ClutchActuatorController, torque_Nm: float, margin: float) -> None:
        """The position model sets capacity directly: the torque target itself."""
        ctrl.set_torque(torque_Nm)

    def position_feedforward(self, measured_force_N: float, position_ref_m: float) -> float:
        """Eq 10 at the position reference, no torque (the model load of the lever)."""
        return self.actuator_force_model(self.q_from_travel(position_ref_m), 0.0) / self.force_lever

    def zero_torque_residual(self, q: float, actuator_force_N: float, spring_force_N: float) -> float:
        """No torque model from the force: nothing to check."""
        return 0.0

    def mu_deviation(self, mu_measured: float, mu_table: float) -> float:
        """No measured mu (eq 14 needs eq 15): no deviation."""
        return 0.0


PACK_MODELS: dict[str, type[PackModel]] = {"brdct": BallRampPackModel,
                                           "conventional": ConventionalPackModel}


def make_pack_model(cal: FirmwareCalibration, clutch_index: int) -> PackModel:
    """The pack model of clutch 1 or 2 of the calibration's variant."""
    try:
        cls = PACK_MODELS[cal.variant]
    except KeyError:
        raise ValueError(f"calibration {cal.source}: no pack model for variant {cal.variant!r} "
                         f"(known: {sorted(PACK_MODELS)})") from None
    return cls(cal, clutch_index)


__all__ = ["PackModel", "BallRampPackModel", "ConventionalPackModel", "PACK_MODELS", "make_pack_model"]
