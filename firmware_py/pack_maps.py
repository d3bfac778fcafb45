"""Start-up-built clutch pack maps for one clutch, evaluated per tick with plain float arithmetic.

All maps are functions of the pack coordinate q (theta_BR [rad] for the BR-DCT, pressure-plate
travel x_p [m] for the conventional pack, see :mod:`firmware_py.calibration`):

- L(q) = L0 + L_slope q                                    (eq 7, linearised over the stroke)
- F_s(q) = F_s0 + k_s q                                    (return spring)
- beta(q) = beta_max + (beta_min - beta_max) q / q_max     (return spring angle, BR-DCT)
- Delta(q) = c (q - q_touch), c = R_b tan(alpha) (eq 5) or 1 (conventional)
- N(Delta) = k1 Delta + k3 Delta^3 for Delta > 0, else 0  (disk cushion, sec 3.3.1 "N = K Delta")
- K(q) = R_b tan(alpha) + L(q) R_a,  S(q) = R_s sin(beta) + R_b tan(alpha) cos(beta)   (eq 9, 15)

Why closed-form arithmetic and not a lookup table: every map is linear or a cubic, a handful of
float multiplications. A table with linear interpolation needs an index search and two list reads
per map, which is slower in CPython and adds an interpolation error to the cushion map — the map
that eq 15 is most sensitive to (R_b tan(alpha) N is the largest term of eq 15, ~250 Nm at
150 Nm clutch torque). sin/cos of beta use math.sin/math.cos (beta spans 6..9 deg).

Nothing here allocates containers; methods return floats.
"""
from __future__ import annotations

import math

from .calibration import FirmwareCalibration, check_clutch_index


class PackMaps:
    """Maps of one clutch pack (clutch 1 or 2) built once from the calibration."""

    def __init__(self, cal: FirmwareCalibration, clutch_index: int):
        check_clutch_index(clutch_index)
        p = cal.pack
        self.variant = cal.variant
        self.is_brdct = cal.variant == "brdct"
        self.clutch_index = clutch_index
        self.R_c = p.R_c
        self.R_a = p.R_a
        self.R_s = p.R_s
        self.rb_tan = p.R_b * math.tan(p.alpha) if self.is_brdct else math.nan   # R_b tan(alpha) [m]
        self.L0 = p.lever_L0
        self.L_slope = p.lever_L_slope
        self.beta_max = p.beta_max
        self.beta_slope = (p.beta_min - p.beta_max) / p.q_max if self.is_brdct else 0.0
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
        # self-locking limit of constraint 1: positive torque needs mu < R_b tan(alpha) / R_c
        self.self_lock_mu = self.rb_tan / self.R_c if self.is_brdct else math.inf

    # --- kinematics ---------------------------------------------------------------------
    def release_travel(self, encoder_count: int) -> float:
        """Release travel x_r [m] = count / counts_per_rev * lead (count 0 = retracted end stop)."""
        return encoder_count * self.travel_per_count

    def q_from_travel(self, x_r: float) -> float:
        """Pack coordinate from release travel: theta_BR = x_r / (R_b tan a + L0 R_a), or x_p = x_r / i_lev."""
        return x_r * self.q_per_release_travel

    def travel_from_q(self, q: float) -> float:
        return q * self.release_travel_per_q

    def plate_travel(self, q: float) -> float:
        """Pressure-plate travel x_p [m]: eq 5 x_p = R_b tan(alpha) theta_BR, or q itself."""
        return q * self.rb_tan if self.is_brdct else q

    # --- maps ---------------------------------------------------------------------------
    def lever(self, q: float) -> float:
        """L(theta_BR), eq 7 (linearised)."""
        return self.L0 + self.L_slope * q

    def spring_force(self, q: float) -> float:
        """Return spring force F_s(q) [N]."""
        return self.Fs0 + self.k_s * q

    def beta(self, q: float) -> float:
        """Return spring angle beta(theta_BR) [rad]."""
        return self.beta_max + self.beta_slope * q

    def force_arm(self, q: float) -> float:
        """K(theta) = R_b tan(alpha) + L(theta) R_a [m]: coefficient of F_a in eq 15 (numerator of G, eq 9)."""
        return self.rb_tan + (self.L0 + self.L_slope * q) * self.R_a

    def spring_arm(self, q: float) -> float:
        """S(theta) = R_s sin(beta) + R_b tan(alpha) cos(beta) [m]: coefficient of F_s in eq 15 (numerator of G_s)."""
        b = self.beta_max + self.beta_slope * q
        return self.R_s * math.sin(b) + self.rb_tan * math.cos(b)

    def compression(self, q: float) -> float:
        """Disk cushion compression Delta [m] beyond the touch point (negative = gap)."""
        return self.compression_per_q * (q - self.q_touch)

    def normal_force(self, q: float) -> float:
        """N(q) [N]: cushion k1 Delta + k3 Delta^3 for Delta > 0 (sec 3.3.1), else 0."""
        d = self.compression_per_q * (q - self.q_touch)
        if d <= 0.0:
            return 0.0
        return d * (self.k1 + self.k3 * d * d)

    def normal_force_slope(self, q: float) -> float:
        """dN/dq [N/rad or N/m]."""
        d = self.compression_per_q * (q - self.q_touch)
        if d <= 0.0:
            return 0.0
        return self.compression_per_q * (self.k1 + 3.0 * self.k3 * d * d)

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

    def actuator_force_model(self, q: float, mu_signed: float) -> float:
        """Pack-side actuator force F_a [N] that balances the pack at q when slipping with
        T_c = mu_signed R_c N (mu_signed < 0 for negative torque).

        BR-DCT: from R_b tan(a) N = F_a K + T_c - F_s S:  F_a = (N (R_b tan a - mu R_c) + F_s S) / K,
        i.e. N = G F_a - G_s F_s (eq 8/9) or G_inv, G_s,inv (eq 12). Conventional: F_a = N + F_s (eq 10).
        """
        n = self.normal_force(q)
        if not self.is_brdct:
            return n + self.Fs0 + self.k_s * q
        return (n * (self.rb_tan - mu_signed * self.R_c) + self.spring_force(q) * self.spring_arm(q)) / self.force_arm(q)
