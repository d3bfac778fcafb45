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
        # the frozen parameters load_force reads, as plain attributes
        self._beta_max = p.beta_max
        self._preload = p.spring_preload
        self._spring_rate = p.spring_rate
        self._R_s = p.R_s
        self._L0 = p.lever_L0
        self._L_slope = p.lever_L_slope
        self._R_a = p.R_a
        self._force_sensor_lever = p.force_sensor_lever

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
    """Conventional dry DCT pack: N = F_a - F_s (eq 10, G = G_s = 1), release lever ratio i_lev."""

    variant = "conventional"

    def __init__(self, p: ConventionalPack):
        self.p = p
        self.R_c = p.R_c
        self._k1 = p.cushion_k1
        self._k3 = p.cushion_k3
        self._inv_lever = 1.0 / p.lever_ratio
        self.self_lock_mu = math.inf

    def plate_travel(self, x_r: float) -> float:
        return x_r * self._inv_lever

    def spring_force_at(self, x_p: float) -> float:
        return self.p.spring_preload + self.p.spring_rate * x_p

    def normal_force(self, x_r: float) -> float:
        return cushion_normal_force(x_r * self._inv_lever - self.p.xp_touch, self._k1, self._k3)

    def actuator_force(self, x_r: float, torque: float) -> float:
        """Eq 10 balance: F_a = N + F_s, independent of the clutch torque (no self-energizing)."""
        x_p = x_r * self._inv_lever
        return cushion_normal_force(x_p - self.p.xp_touch, self._k1, self._k3) + self.spring_force_at(x_p)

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


def make_pack(params) -> BallRampPackModel | ConventionalPackModel:
    """Pack model for a BenchParams' variant."""
    if params.variant == "brdct":
        return BallRampPackModel(params.pack)
    return ConventionalPackModel(params.pack)
