"""Dry clutch facing friction: mu(slip speed, disk temperature) with injectable uncertainty.

mu rises with slip speed (a positive mu-slip gradient keeps the slipping clutch stable) and fades
with temperature; it stays within 0.3..0.5 in normal use (paper sec 2.3). A scenario can add an
offset and a scale to the physical mu (the "physical mu deviates" case) independently of the
firmware's model error, which is injected on the firmware side (sec 3.4).
"""
from __future__ import annotations

from .params import FrictionParams


class FacingFriction:
    """Kinetic and static friction coefficient of one clutch's facing."""

    def __init__(self, p: FrictionParams):
        self.p = p
        self.offset = 0.0     # scenario injection, absolute
        self.scale = 1.0      # scenario injection, relative

    def kinetic(self, slip_abs: float, temp_c: float) -> float:
        """mu(|slip| [rad/s], T [degC]) = mu_0 (1 + g |s|/(|s|+s_ref)) (1 + c_T (T - T_ref)), clamped.

        The rational slip term replaces 1 - exp(-|s|/s_ref): same shape, no exp in the sub-step.
        """
        p = self.p
        mu = p.mu_0 * (1.0 + p.mu_slip_gain * slip_abs / (slip_abs + p.slip_ref)) \
            * (1.0 + p.mu_temp_coeff * (temp_c - p.temp_ref))
        mu = mu * self.scale + self.offset
        if mu < p.mu_min:
            return p.mu_min
        if mu > p.mu_max:
            return p.mu_max
        return mu

    def static(self, temp_c: float) -> float:
        """Stick (breakaway) coefficient: kinetic mu at zero slip times static_over_kinetic."""
        return self.kinetic(0.0, temp_c) * self.p.static_over_kinetic
