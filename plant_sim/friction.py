"""Dry clutch facing friction: mu(facing surface temperature, sliding speed, contact pressure).

Shape, from published measurements on organic dry-clutch facings against steel/cast iron
(sources and the value of every parameter: params/bench_*.toml [friction], docs/facing_friction.md):

    mu_k = mu_ref * k_part * k_run * f_T(T_s) * f_v(v) * f_p(p) * scale + offset,  clamped

    f_T = 1 + c_T (T_s - T_ref) - c_F max(0, T_s - T_fade)    surface temperature T_s [degC]
    f_v = 1 - d_v v / (v + v_ref)                              sliding speed v = |slip| R_c [m/s]
    f_p = 1 - d_p p / (p + p_ref)                              contact pressure p = N / A_face [Pa]

- kinetic mu falls with contact temperature and with sliding speed (Loughborough pin-on-disc,
  Humphrey et al. 2016; Appl. Sci. 2019, 9, 4287); above ~250-300 degC the phenolic binder
  decomposes and mu falls sharply (the fade term);
- T_s is the friction surface temperature of plant_sim.thermal (not the bulk plate);
- v and p are what a tribometer controls, so the model takes the clutch's slip [rad/s] times
  R_c and N over the facing area;
- k_part, k_run: the seeded part-to-part and run-to-run spread (plant_sim.variation), 1 if off.

Static friction: the breakaway coefficient is the zero-speed kinetic value times
``static_over_kinetic`` (the stick window of the bench's Karnopp solve uses it). A scenario can
still scale and offset the physical mu (``scale``, ``offset``: the "physical mu deviates" and
mu_step fault cases); the firmware's model error is injected on the firmware side (sec 3.4).
Per-substep code: plain float arithmetic, no containers, no exp.
"""
from __future__ import annotations

from .params import FrictionParams


class FacingFriction:
    """Kinetic and static friction coefficient of one clutch's facing."""

    __slots__ = ("p", "offset", "scale", "level", "R_c", "_inv_area", "_mu0", "_c_T", "_T_ref",
                 "_c_F", "_T_fade", "_d_v", "_v_ref", "_d_p", "_p_ref", "_mu_min", "_mu_max",
                 "_static", "last_static")

    def __init__(self, p: FrictionParams, R_c: float | None = None, level: float = 1.0):
        """R_c [m]: effective radius for the sliding speed; default (r_o + r_i)/2 of the facing
        ring, which the loader keeps within 1 % of the pack's R_c."""
        if R_c is None:
            R_c = 0.5 * (p.facing_outer_radius + p.facing_inner_radius)
        self.p = p
        self.offset = 0.0     # scenario/fault injection, absolute
        self.scale = 1.0      # scenario injection, relative
        self.level = level    # part-to-part x run-to-run spread (plant_sim.variation), relative
        self.R_c = R_c
        self._inv_area = 1.0 / p.facing_area
        self._mu0 = p.mu_ref
        self._c_T = p.mu_temp_coeff
        self._T_ref = p.temp_ref
        self._c_F = p.mu_fade_coeff
        self._T_fade = p.temp_fade
        self._d_v = p.mu_speed_drop
        self._v_ref = p.speed_ref
        self._d_p = p.mu_pressure_drop
        self._p_ref = p.pressure_ref
        self._mu_min = p.mu_min
        self._mu_max = p.mu_max
        self._static = p.static_over_kinetic
        self.last_static = 0.0   # kinetic_static's static coefficient

    def contact_pressure(self, normal_force: float) -> float:
        """p = N / A_face [Pa] (uniform pressure over one facing side)."""
        return normal_force * self._inv_area if normal_force > 0.0 else 0.0

    def kinetic(self, slip_abs: float, temp_c: float, normal_force: float = 0.0) -> float:
        """mu_k(|slip| [rad/s], surface temperature [degC], N [N]); the module docstring's shape."""
        f_t = 1.0 + self._c_T * (temp_c - self._T_ref)
        if temp_c > self._T_fade:
            f_t -= self._c_F * (temp_c - self._T_fade)
        v = slip_abs * self.R_c
        f_v = 1.0 - self._d_v * v / (v + self._v_ref)
        pr = normal_force * self._inv_area if normal_force > 0.0 else 0.0
        f_p = 1.0 - self._d_p * pr / (pr + self._p_ref)
        mu = self._mu0 * self.level * f_t * f_v * f_p * self.scale + self.offset
        if mu < self._mu_min:
            return self._mu_min
        if mu > self._mu_max:
            return self._mu_max
        return mu

    def kinetic_static(self, slip_abs: float, temp_c: float, normal_force: float) -> float:
        """:meth:`kinetic`, and :meth:`static` at the same temperature and N into
        ``last_static`` (the bench's substep needs both: one evaluation of the temperature and
        pressure factors). At zero sliding speed the speed factor is exactly 1.0 (finite
        mu_speed_drop, speed_ref > 0), so both are the floats kinetic/static return."""
        f_t = 1.0 + self._c_T * (temp_c - self._T_ref)
        if temp_c > self._T_fade:
            f_t -= self._c_F * (temp_c - self._T_fade)
        v = slip_abs * self.R_c
        f_v = 1.0 - self._d_v * v / (v + self._v_ref)
        pr = normal_force * self._inv_area if normal_force > 0.0 else 0.0
        f_p = 1.0 - self._d_p * pr / (pr + self._p_ref)
        a = self._mu0 * self.level * f_t
        lo = self._mu_min
        hi = self._mu_max
        mu = a * f_p * self.scale + self.offset            # f_v = 1 at zero speed
        self.last_static = (lo if mu < lo else hi if mu > hi else mu) * self._static
        mu = a * f_v * f_p * self.scale + self.offset
        if mu < lo:
            return lo
        if mu > hi:
            return hi
        return mu

    def static(self, temp_c: float, normal_force: float = 0.0) -> float:
        """Stick (breakaway) coefficient: kinetic mu at zero sliding speed times static_over_kinetic."""
        return self.kinetic(0.0, temp_c, normal_force) * self._static
