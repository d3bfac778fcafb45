"""Clutch pack mechanics: the ball-ramp self-energizing pack (paper sec 2) and a conventional
dry DCT pack (eq 10), as the bench's physical truth.

Both packs map the actuator's release-bearing travel x_r [m] to a pressure-plate travel x_p,
the disk cushion to the normal force N, and the clutch torque back to the force the actuator
must hold (the load the actuator motor sees). The self-energizing effect of the ball-ramp pack
is exactly that load: friction torque on the pressure plate rolls the balls up the ramp, so the
actuator needs less force for positive torque and more for negative torque. Whether the pack
then opens under negative torque (G_inv < G, sec 2.2.2) is decided by the actuator dynamics,
not scripted here.

Sign convention: clutch torque T_c > 0 drives the output (slip = w_in - w_out > 0).
"""
from __future__ import annotations

import math

from .params import BallRampPack, ConventionalPack


def cushion_normal_force(compression_m: float, k1: float, k3: float) -> float:
    """Disk cushion N(Delta) = k1*Delta + k3*Delta^3 for Delta > 0, else 0 (N = K Delta, sec 3.3.1)."""
    if compression_m <= 0.0:
        return 0.0
    return compression_m * (k1 + k3 * compression_m * compression_m)


class BallRampPackModel:
    """Ball-ramp pack of Fig 3 with the Table 2 geometry.

    Quasi-static balance of the pressure plate (eqs 1-3 with the plate inertia neglected, as the
    paper does for eq 8) gives, with A = R_b tan(alpha) + L(theta) R_a and
    B = R_s sin(beta) + R_b tan(alpha) cos(beta):

        R_b tan(alpha) N = F_a A + T_c - F_s B                          (from eqs 1, 2, 3, 5)

    which is eq 15 solved for T_c, eq 8/9 when T_c = +mu R_c N and eq 12 when T_c = -mu R_c N.
    """

    variant = "brdct"

    def __init__(self, p: BallRampPack):
        self.p = p
        self.R_c = p.R_c
        self.rb_tan = p.R_b * math.tan(p.alpha)            # m, R_b tan(alpha)
        self._k1 = p.cushion_k1
        self._k3 = p.cushion_k3
        self._theta_per_x = 1.0 / p.release_travel_per_rad  # rad/m
        self._beta_slope = (p.beta_min - p.beta_max) / p.theta_max
        self.self_lock_mu = self.rb_tan / p.R_c             # constraint 1: mu < R_b tan(alpha)/R_c
        self.touch_offset = 0.0         # fault injection (wear): touch point moved by this [rad]
        self.spring_preload_scale = 1.0  # fault injection (return-spring ageing)
        self._wear_max = p.theta_max - p.theta_touch
        # the frozen parameters load_force reads, as plain attributes
        self._beta_max = p.beta_max
        self._preload = p.spring_preload
        self._spring_rate = p.spring_rate
        self._R_s = p.R_s
        self._L0 = p.lever_L0
        self._L_slope = p.lever_L_slope
        self._R_a = p.R_a
        self._force_sensor_lever = p.force_sensor_lever

    # --- injected wear and ageing (plant_sim/fault_injection.py) ----------------------------
    #: unit of :meth:`set_wear`: the pack's own actuation coordinate
    wear_unit = "rad of theta_BR"
    #: default wear: 0.004 rad, 0.21 mm of extra plate travel to the kiss point (eq 5), 10 % of the
    #: 2.1 mm to the touch point
    default_wear = 0.004

    def set_wear(self, shift: float) -> None:
        """Facing wear: the kiss point moves out by ``shift`` [rad of theta_BR] (extra plate travel
        R_b tan(alpha) shift, eq 5); 0 = the new pack. Rejects (ValueError naming the value) a
        shift that is not finite, negative (wear only moves the touch point later) or that puts
        the touch point beyond the end of the ramp (theta_max)."""
        self.touch_offset = _checked_wear(shift, self._wear_max, self.wear_unit)

    def set_spring_ageing(self, scale: float) -> None:
        """Return-spring ageing: the preload F_s0 scaled by ``scale`` in [0, 1] (1 = new)."""
        self.spring_preload_scale = _checked_ageing(scale)

    # --- kinematics and maps (functions of theta_BR) -------------------------------------
    def theta_br(self, x_r: float) -> float:
        """Ball-ramp actuation angle theta_BR [rad] from release travel x_r [m]."""
        return x_r * self._theta_per_x

    def plate_travel(self, x_r: float) -> float:
        """Eq 5: x_p = R_b theta_BR tan(alpha) [m]."""
        return self.rb_tan * x_r * self._theta_per_x

    def lever_ratio(self, theta: float) -> float:
        """L(theta_BR) of eq 7 (moment arms vary with theta_BR; here linearised)."""
        return self.p.lever_L0 + self.p.lever_L_slope * theta

    def beta(self, theta: float) -> float:
        """Return spring angle beta(theta_BR) [rad], beta_max open -> beta_min closed."""
        return self.p.beta_max + self._beta_slope * theta

    def spring_force(self, theta: float) -> float:
        """Return spring force F_s(theta_BR) [N]."""
        return self.p.spring_preload * self.spring_preload_scale + self.p.spring_rate * theta

    def normal_force(self, x_r: float) -> float:
        """N(theta_BR) [N] from the cushion compression beyond the touch point."""
        theta = x_r * self._theta_per_x
        return cushion_normal_force(self.rb_tan * (theta - self.p.theta_touch - self.touch_offset),
                                    self._k1, self._k3)

    def force_arm(self, theta: float) -> float:
        """A(theta) = R_b tan(alpha) + L(theta_BR) R_a [m], the coefficient of F_a in eq 15."""
        return self.rb_tan + (self.p.lever_L0 + self.p.lever_L_slope * theta) * self.p.R_a

    def spring_arm(self, theta: float) -> float:
        """B(theta) = R_s sin(beta) + R_b tan(alpha) cos(beta) [m], the coefficient of F_s in eq 15."""
        b = self.p.beta_max + self._beta_slope * theta
        return self.p.R_s * math.sin(b) + self.rb_tan * math.cos(b)

    # --- forces -----------------------------------------------------------------------------
    def actuator_force(self, x_r: float, torque: float) -> float:
        """F_a [N] the actuator must apply to hold x_r while the pack carries clutch torque T_c.

        From R_b tan(alpha) N = F_a A + T_c - F_s B (derivation of eq 15).
        """
        theta = x_r * self._theta_per_x
        n = cushion_normal_force(self.rb_tan * (theta - self.p.theta_touch - self.touch_offset),
                                 self._k1, self._k3)
        return (self.rb_tan * n - torque + self.spring_force(theta) * self.spring_arm(theta)) \
            / self.force_arm(theta)

    def release_force(self, x_r: float, torque: float) -> float:
        """Force at the actuator output / force sensor F_r = F_a / lever [N] (Fig 5)."""
        return self.actuator_force(x_r, torque) / self.p.force_sensor_lever

    def load_force(self, x_r: float, normal_force: float, torque: float) -> float:
        """:meth:`release_force` at x_r given ``normal_force`` = N(x_r), which the bench's substep
        has already computed [N].

        The physics step calls this four times per tick, so spring_force, spring_arm and
        force_arm are written out here with their exact expressions (same operations in the same
        order, hence the same float as ``release_force``; tests/test_plant_physics.py checks it).
        """
        theta = x_r * self._theta_per_x
        b = self._beta_max + self._beta_slope * theta
        rb_tan = self.rb_tan
        f_s = self._preload * self.spring_preload_scale + self._spring_rate * theta
        return ((rb_tan * normal_force - torque + f_s * (self._R_s * math.sin(b) + rb_tan * math.cos(b)))
                / (rb_tan + (self._L0 + self._L_slope * theta) * self._R_a)) / self._force_sensor_lever

    def torque_from_force(self, x_r: float, f_a: float) -> float:
        """Eq 15: T_c = -F_a (L R_a + R_b tan alpha) + F_s (R_s sin beta + R_b tan alpha cos beta)
        + R_b tan(alpha) N, the mu-free clutch torque from position and actuator force."""
        theta = x_r * self._theta_per_x
        return (self.rb_tan * self.normal_force(x_r) - f_a * self.force_arm(theta)
                + self.spring_force(theta) * self.spring_arm(theta))

    # --- gains (eqs 9 and 12) -----------------------------------------------------------------
    def gain(self, mu: float, theta: float) -> float:
        """Self-energizing gain G (eq 9); +inf at and beyond self-locking."""
        den = self.rb_tan - mu * self.p.R_c
        return self.force_arm(theta) / den if den > 0.0 else math.inf

    def gain_inv(self, mu: float, theta: float) -> float:
        """Self-energizing inverse gain G_inv (eq 12)."""
        return self.force_arm(theta) / (self.rb_tan + mu * self.p.R_c)

    def spring_gain(self, mu: float, theta: float) -> float:
        """Return spring gain G_s (eq 9)."""
        den = self.rb_tan - mu * self.p.R_c
        return self.spring_arm(theta) / den if den > 0.0 else math.inf

    def spring_gain_inv(self, mu: float, theta: float) -> float:
        """Return spring inverse gain G_s,inv (eq 12)."""
        return self.spring_arm(theta) / (self.rb_tan + mu * self.p.R_c)

    def self_locks(self, mu: float) -> bool:
        """True when the pack self-locks for positive torque: mu R_c >= R_b tan(alpha) (constraint 1)."""
        return mu * self.p.R_c >= self.rb_tan


class ConventionalPackModel:
    """Conventional dry DCT pack: N = F_a - F_s (eq 10, G = G_s = 1), release lever i_lev.

    Injected faults (plant_sim/fault_injection.py), in the pack's own terms: facing wear moves the
    kiss point out by ``touch_offset`` [m of release-bearing travel x_r, the actuator's travel],
    i.e. the pressure plate travels ``touch_offset / i_lev`` further before it touches the disk;
    an aged return (diaphragm) spring has its preload scaled by ``spring_preload_scale``."""

    variant = "conventional"
    #: unit of :meth:`set_wear`: actuator (release-bearing) travel
    wear_unit = "m of release travel x_r"
    #: default wear: 0.84 mm of actuator travel = 0.21 mm of plate travel at i_lev 4, the plate
    #: travel the BR-DCT's default 0.004 rad gives (R_b tan(alpha) 0.004 rad, eq 5): 10 % of the
    #: 2.1 mm to the touch point on both packs
    default_wear = 0.00084

    def __init__(self, p: ConventionalPack):
        self.p = p
        self.R_c = p.R_c
        self._k1 = p.cushion_k1
        self._k3 = p.cushion_k3
        self._inv_lever = 1.0 / p.lever_ratio
        self.self_lock_mu = math.inf
        self._wear_max = (p.xp_max - p.xp_touch) * p.lever_ratio
        self._touch_offset = 0.0         # fault injection (wear) [m of x_r]
        self._preload_scale = 1.0        # fault injection (return-spring ageing)
        # plate travel to the kiss point [m]: xp_touch of the new pack plus the wear
        self._xp_kiss = p.xp_touch
        self._preload = p.spring_preload

    # the injected values as attributes (as on the BR-DCT pack); setting one goes through the
    # validating setter, which also updates the cached kiss travel / preload the maps read
    @property
    def touch_offset(self) -> float:
        return self._touch_offset

    @touch_offset.setter
    def touch_offset(self, shift: float) -> None:
        self.set_wear(shift)

    @property
    def spring_preload_scale(self) -> float:
        return self._preload_scale

    @spring_preload_scale.setter
    def spring_preload_scale(self, scale: float) -> None:
        self.set_spring_ageing(scale)

    def set_wear(self, shift: float) -> None:
        """Facing wear: the kiss point moves out by ``shift`` [m of release travel x_r] (plate
        travel shift / i_lev); 0 = the new pack. Rejects (ValueError naming the value) a shift
        that is not finite, negative or beyond the plate's end stop (xp_max)."""
        self._touch_offset = _checked_wear(shift, self._wear_max, self.wear_unit)
        self._xp_kiss = self.p.xp_touch + self._touch_offset * self._inv_lever

    def set_spring_ageing(self, scale: float) -> None:
        """Return (diaphragm) spring ageing: the preload scaled by ``scale`` in [0, 1] (1 = new)."""
        self._preload_scale = _checked_ageing(scale)
        self._preload = self.p.spring_preload * self._preload_scale

    def plate_travel(self, x_r: float) -> float:
        return x_r * self._inv_lever

    def spring_force_at(self, x_p: float) -> float:
        return self._preload + self.p.spring_rate * x_p

    def normal_force(self, x_r: float) -> float:
        return cushion_normal_force(x_r * self._inv_lever - self._xp_kiss, self._k1, self._k3)

    def actuator_force(self, x_r: float, torque: float) -> float:
        """Eq 10 balance: F_a = N + F_s, independent of the clutch torque (no self-energizing)."""
        x_p = x_r * self._inv_lever
        return cushion_normal_force(x_p - self._xp_kiss, self._k1, self._k3) + self.spring_force_at(x_p)

    def release_force(self, x_r: float, torque: float) -> float:
        """F_r = F_a / i_lev at the actuator output [N]."""
        return self.actuator_force(x_r, torque) * self._inv_lever / self.p.force_sensor_lever

    def load_force(self, x_r: float, normal_force: float, torque: float) -> float:
        """:meth:`release_force` at x_r given ``normal_force`` = N(x_r) [N] (the same float)."""
        x_p = x_r * self._inv_lever
        return (normal_force + self.spring_force_at(x_p)) * self._inv_lever / self.p.force_sensor_lever

    def gain(self, mu: float, theta: float = 0.0) -> float:
        return 1.0

    def gain_inv(self, mu: float, theta: float = 0.0) -> float:
        return 1.0

    def self_locks(self, mu: float) -> bool:
        return False


def _checked_wear(shift: float, shift_max: float, unit: str) -> float:
    if not (math.isfinite(shift) and 0.0 <= shift < shift_max):
        raise ValueError(f"clutch_wear value {shift!r} [{unit}]: must be finite, >= 0 (wear only "
                         f"moves the touch point later) and < {shift_max:.6g} (the travel left "
                         f"beyond the touch point)")
    return float(shift)


def _checked_ageing(scale: float) -> float:
    if not (math.isfinite(scale) and 0.0 <= scale <= 1.0):
        raise ValueError(f"spring_ageing value {scale!r} [preload scale]: must be within 0..1 "
                         f"(1 = new spring, 0 = no preload left)")
    return float(scale)


def make_pack(params) -> BallRampPackModel | ConventionalPackModel:
    """Pack model for a BenchParams' variant."""
    if params.variant == "brdct":
        return BallRampPackModel(params.pack)
    return ConventionalPackModel(params.pack)
