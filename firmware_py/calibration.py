"""Firmware calibration: the TCU's own description of its clutch packs and actuators.

One TOML file per variant (``params/firmware_brdct.toml``, ``params/firmware_conventional.toml``),
loaded once at start-up into frozen dataclasses. Validation errors name the file, section, key and
value (via :mod:`brdct_common.paramfile`). Cross-field checks:

- constraint 1 of sec 2.1 (no self-locking): tan(alpha) > mu_design_max * R_c / R_b;
- the eq-15 torque loop gain must exceed 1 / (R_b tan(alpha) + L R_a) (otherwise the loop is
  positive feedback, see docs/actuator_model.md, "why not a plain force loop");
- the eq-34 mu table: strictly increasing breakpoints, mu in (0, 1).

Units: SI. Angles are converted from degrees, lengths from mm, at load time.

The generalized pack coordinate ``q`` is theta_BR [rad] for the BR-DCT and the pressure-plate
travel x_p [m] for the conventional pack; every map of :mod:`firmware_py.pack_model` is a function
of ``q``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from brdct_common.paramfile import ParamError, Section, load_toml

VARIANTS = ("brdct", "conventional")


class CalibrationError(ParamError):
    """The firmware calibration file is missing, malformed or physically impossible."""


@dataclass(frozen=True)
class PackCalibration:
    """What every clutch pack has (sec 2, Table 2). Lengths in m, forces in N. ``q`` is the pack
    coordinate of the variant's class (below)."""

    variant: str
    R_c: float                 # clutch disk effective radius [m]
    spring_preload_N: float    # F_s(q=0)
    spring_rate: float         # dF_s/dq [N/rad] (BR-DCT) or [N/m] (conventional)
    cushion_k1: float          # N(Delta) = k1 Delta + k3 Delta^3 [N/m]
    cushion_k3: float          # [N/m^3]
    touch_point_q: tuple[float, float]   # per clutch (index 1, 2) [rad] or [m]
    release_travel_per_q: float          # dx_r/dq [m/rad] or [m/m] (= lever ratio)
    compression_per_q: float             # dDelta/dq: R_b tan(alpha) [m/rad] or 1 [m/m]
    force_lever: float                   # F_a = force_lever * F_measured [-]
    q_max: float                         # end stop of the pack coordinate

    @property
    def self_lock_mu(self) -> float:
        """Constraint 1 (sec 2.1): the pack self-locks for mu at or above this."""
        return math.inf

    @property
    def min_torque_force_gain_N_per_Nm(self) -> float:
        """Smallest stable gain of an eq-15 torque loop (0: the pack has no eq 15)."""
        return 0.0


@dataclass(frozen=True)
class BallRampPackCalibration(PackCalibration):
    """Ball-ramp pack: q = theta_BR [rad]. Angles in rad."""

    R_a: float                 # lever actuation radius [m]
    R_s: float                 # return spring actuation radius [m]
    R_b: float                 # ball actuation radius [m]
    alpha: float               # ramp angle [rad]
    beta_min: float            # return spring angle at full engagement [rad]
    beta_max: float            # return spring angle at the open end [rad]
    lever_L0: float            # L(q=0) [-], eq 7
    lever_L_slope: float       # dL/dq [1/rad]

    @property
    def self_lock_mu(self) -> float:
        """Constraint 1: tan(alpha) > mu R_c / R_b, i.e. mu < R_b tan(alpha) / R_c."""
        return self.R_b * math.tan(self.alpha) / self.R_c

    @property
    def min_torque_force_gain_N_per_Nm(self) -> float:
        """1 / min K(theta) over the stroke, K = R_b tan(alpha) + L R_a: below it the eq-15 torque
        loop has positive feedback (docs/actuator_model.md 5.1)."""
        k_min = self.R_b * math.tan(self.alpha) + self.R_a * min(
            self.lever_L0, self.lever_L0 + self.lever_L_slope * self.q_max)
        return 1.0 / k_min


@dataclass(frozen=True)
class ConventionalPackCalibration(PackCalibration):
    """Conventional pack with a release lever: q = x_p [m] (eq 10)."""

    lever_ratio: float         # i_lev = x_r / x_p [-]


@dataclass(frozen=True)
class EncoderCalibration:
    pulses_per_rev: int
    quadrature: int

    @property
    def counts_per_rev(self) -> int:
        return self.pulses_per_rev * self.quadrature


@dataclass(frozen=True)
class ActuatorCalibration:
    """DC motor + ball screw, nominal (sec 2.2.1). Screw force F_m = k_t i (2 pi / p) eta."""

    screw_lead_m: float
    screw_efficiency: float
    torque_constant_Nm_per_A: float
    motor_inertia_kgm2: float
    coulomb_friction_N: float
    viscous_friction_Ns_per_m: float
    current_loop_tau_s: float
    current_limit_A: float
    travel_max_m: float

    @property
    def force_per_amp_N_per_A(self) -> float:
        """Screw output force per motor current: k_t (2 pi / p) eta [N/A]."""
        return self.torque_constant_Nm_per_A * 2.0 * math.pi / self.screw_lead_m * self.screw_efficiency

    @property
    def equivalent_mass_kg(self) -> float:
        """Motor inertia seen at the screw output: m_eq = J_m (2 pi / p)^2 [kg]."""
        w = 2.0 * math.pi / self.screw_lead_m
        return self.motor_inertia_kgm2 * w * w


@dataclass(frozen=True)
class FrictionModelCalibration:
    """mu-based torque models: eq 34's mu table over release travel and the position_mu model."""

    mu_design_min: float
    mu_design_max: float
    mu_model: float
    mu_table_x_r_m: tuple[float, ...]
    mu_table_mu: tuple[float, ...]


@dataclass(frozen=True)
class ObserverCalibration:
    N_min_N: float
    velocity_filter_tau_s: float


@dataclass(frozen=True)
class ControlCalibration:
    """Actuator loop gains and limits; see docs/actuator_model.md for the derivation."""

    force_kp: float
    force_ki_per_s: float
    force_integral_limit_N: float
    damping_Ns_per_m: float
    torque_force_gain_N_per_Nm: float
    torque_ki_N_per_Nm_s: float
    torque_integral_limit_N: float
    torque_integral_band_Nm: float
    position_kp_N_per_m: float
    position_kd_Ns_per_m: float
    position_ki_N_per_m_s: float
    position_integral_limit_N: float
    friction_feedforward: bool
    friction_ff_speed_m_per_s: float
    torque_rate_Nm_per_s: float
    force_rate_N_per_s: float
    approach_speed_m_per_s: float
    approach_decel_m_per_s2: float
    creep_speed_m_per_s: float
    kiss_band_m: float
    standby_gap_m: float
    torque_zero_Nm: float
    open_current_A: float
    open_hold_current_A: float
    open_soft_zone_m: float
    open_damping_Ns_per_m: float
    open_margin_m: float
    open_confirm_s: float
    hold_closed_force_N: float


@dataclass(frozen=True)
class DisturbanceObserverCalibration:
    enabled: bool
    filter_tau_s: float
    forgetting_tau_s: float
    sign_speed_m_per_s: float
    min_speed_m_per_s: float
    min_force_N: float
    e_max: float


@dataclass(frozen=True)
class ClosedLoopCalibration:
    """The robust shift controller ([closed_loop], docs/control.md): part-friction compensation of
    the eq-15 loop, the slip guard of the torque and inertia phases, online mu adaptation. All
    of it is off in the tie-up experiment (paper protocol, ``control.Control._select_models``)."""

    enabled: bool                       # master switch (outside the tie-up experiment)
    part_friction_dob: bool             # force-sensor DOB in the torque loops (limit-cycle fix)
    guard_enabled: bool
    guard_flare_slip_rad_s: float       # w_ps above the off-going (up) / on-coming (down) shaft
    guard_loaded_torque_Nm: float       # "loaded": |T_est| above this
    guard_tieup_decel_rad_s2: float     # tie-up: PS deceleration with the off-going clutch locked
    guard_lock_slip_rad_s: float        # tie-up only while the holding clutch slips less than this
    guard_confirm_ticks: int            # consecutive ticks before a detection
    guard_flare_gain_Nm_per_rad_s: float
    guard_max_correction_Nm: float
    guard_decay_Nm_per_s: float         # corrections fade at this rate once the condition clears
    mu_adapt_enabled: bool
    mu_adapt_shared_prior: bool         # a clutch not yet observed takes the other's learned factor
    mu_adapt_episode_gain: float        # share of a slip episode's factor error taken at its end
    mu_adapt_episode_step_max: float    # |factor change| per episode at most
    mu_adapt_episode_min_s: float       # shorter episodes are dropped [s of observation]
    mu_adapt_episode_max_s: float       # a longer slip is cut into episodes of this [s]
    mu_low_fault_fraction: float        # both facings' mu below this x mu_design_min: FAULT_MU_LOW
    mu_adapt_factor_min: float          # bounds of mu_true / mu_model
    mu_adapt_factor_max: float
    mu_adapt_min_slip_rad_s: float      # observe only while slipping at least this fast ...
    mu_adapt_min_torque_Nm: float       # ... and carrying at least this torque
    # lock-up at low mu (issue 11 sec 4): LOCKUP's HOLD clamp grows while the slip stays open
    lockup_boost_delay_s: float = 0.08  # slip time since the kiss point before more clamp is tried
    lockup_boost_rate_per_s: float = 12.0   # growth of the clamp factor per second of open slip
    lockup_boost_max: float = 3.0       # factor bound (the force limit bounds it too)
    # power-on down-shift slip-in (control.Control._cmd_slip_hold): the off-going clutch's clamp
    # is ramped down until it breaks away, only then the PS raises its speed
    downshift_breakaway_slip_rad_s: float = 0.5     # |w_ps - w_off| above this: the clutch slips
    downshift_slipin_rate_Nm_per_s: float = 150.0   # clamp ramp, as capacity at the HOLD clamp's mu
    downshift_slipin_floor: float = 0.3  # ramp floor: this x driver torque of capacity at mu_design_max
    downshift_torque_rise_s: float = 0.1  # break-away torque -> driver torque in this time
    downshift_ps_filter_s: float = 0.08   # low-pass of the inertia phase's PS torque: the torque phase's start


@dataclass(frozen=True)
class FaultDetectionCalibration:
    """Thresholds of the actuator plausibility checks (firmware_py/actuator_plausibility.py,
    docs/faults.md): firmware design choices, sized on the nominal campaign runs, not bench values."""

    encoder_force_mu_bound: float      # |mu| bound of the force band admissible at the encoder position
    encoder_force_tol_rel: float       # band tolerance relative to the force (sensor part friction, model)
    encoder_force_tol_N: float         # ... plus this [N]
    encoder_force_ticks: int           # debounce [ticks]
    encoder_speed_residual_m_per_s: float   # |encoder speed - current/force model speed| limit
    encoder_observer_tau_s: float      # correction time constant of that model speed
    encoder_stop_counts: int           # encoder count at or below which the screw rests on the retracted stop
    seize_net_force_rel: float         # motor force - measured force above friction + this fraction of |F| ...
    seize_net_force_N: float           # ... + this [N] must move the actuator
    seize_travel_counts: float         # expected travel [encoder counts] with the encoder standing still
    seize_frozen_counts: int           # encoder change [counts] still counted as standing still
    encoder_speed_mean_m_per_s: float  # |mean encoder speed residual| limit over a window of ...
    encoder_speed_mean_ticks: int      # ... this many consecutive fresh sensor frames (slow screw)


@dataclass(frozen=True)
class FirmwareCalibration:
    """The whole firmware calibration of one variant (both clutches)."""

    source: str
    variant: str
    pack: PackCalibration
    encoder: EncoderCalibration
    actuator: ActuatorCalibration
    friction_model: FrictionModelCalibration
    observer: ObserverCalibration
    control: ControlCalibration
    disturbance_observer: DisturbanceObserverCalibration
    closed_loop: ClosedLoopCalibration
    fault_detection: FaultDetectionCalibration

    def touch_point_q(self, clutch_index: int) -> float:
        """Touch (kiss) point of clutch 1 or 2 in the pack coordinate q."""
        return self.pack.touch_point_q[check_clutch_index(clutch_index) - 1]


def check_clutch_index(clutch_index: Any) -> int:
    """Clutch numbering follows the DBC (C1_*, C2_*): 1 or 2."""
    if isinstance(clutch_index, bool) or clutch_index not in (1, 2):
        raise ValueError(f"clutch_index must be 1 or 2 (DBC C1_/C2_), got {clutch_index!r}")
    return int(clutch_index)


# ---------------------------------------------------------------------------------------------
# loading

def _boolean(sec: Section, key: str) -> bool:
    if not sec.has(key):
        raise sec.error(key, "missing")
    value = sec._table[key]  # noqa: SLF001 - paramfile.Section has no boolean accessor
    if not isinstance(value, bool):
        raise sec.error(key, f"expected true or false, got {value!r}")
    return value


def _number_list(sec: Section, key: str, *, length: int | None = None,
                 positive: bool = False) -> tuple[float, ...]:
    if not sec.has(key):
        raise sec.error(key, "missing")
    value = sec._table[key]  # noqa: SLF001 - paramfile.Section has no array accessor
    if not isinstance(value, list) or not value:
        raise sec.error(key, f"expected a non-empty array of numbers, got {value!r}")
    out = []
    for i, v in enumerate(value):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
            raise sec.error(key, f"element {i} must be a finite number, got {v!r}")
        if positive and v <= 0:
            raise sec.error(key, f"element {i} must be > 0, got {v!r}")
        out.append(float(v))
    if length is not None and len(out) != length:
        raise sec.error(key, f"expected {length} elements, got {len(out)}")
    return tuple(out)


def _pack_brdct(sec: Section) -> BallRampPackCalibration:
    mm, deg = 1e-3, math.pi / 180.0
    R_a = sec.positive("R_a_mm") * mm
    R_s = sec.positive("R_s_mm") * mm
    R_c = sec.positive("R_c_mm") * mm
    R_b = sec.positive("R_b_mm") * mm
    alpha = sec.number("alpha_deg", minimum=0.0, exclusive_min=True, maximum=89.0) * deg
    beta_min = sec.nonnegative("beta_min_deg", maximum=89.0) * deg
    beta_max = sec.nonnegative("beta_max_deg", maximum=89.0) * deg
    L0 = sec.positive("lever_L0")
    L_slope = sec.number("lever_L_slope")
    Fs0 = sec.nonnegative("spring_preload_N")
    k_s = sec.nonnegative("spring_rate_N_per_rad")
    k1 = sec.positive("cushion_k1_N_per_m")
    k3 = sec.nonnegative("cushion_k3_N_per_m3")
    touch = _number_list(sec, "touch_point_theta_rad", length=2, positive=True)
    travel_per_rad = sec.positive("release_travel_per_rad")
    lever = sec.positive("force_sensor_lever")
    theta_max = sec.positive("theta_max_rad")
    sec.finish(ignore=("touch_point_theta_rad",))
    for t in touch:
        if t >= theta_max:
            raise sec.error("touch_point_theta_rad", f"touch point {t} must lie below theta_max_rad = {theta_max}")
    if L0 + L_slope * theta_max <= 0.0:
        raise sec.error("lever_L_slope", f"L(theta_max) = {L0 + L_slope * theta_max} must stay > 0")
    rbt = R_b * math.tan(alpha)
    if abs(travel_per_rad - (rbt + L0 * R_a)) > 0.02 * travel_per_rad:
        raise sec.error("release_travel_per_rad",
                        f"{travel_per_rad} m/rad disagrees with R_b tan(alpha) + L0 R_a = "
                        f"{rbt + L0 * R_a:.5f} m/rad by more than 2 %")
    return BallRampPackCalibration(
        variant="brdct", R_c=R_c, spring_preload_N=Fs0, spring_rate=k_s, cushion_k1=k1, cushion_k3=k3,
        touch_point_q=(touch[0], touch[1]), release_travel_per_q=travel_per_rad, compression_per_q=rbt,
        force_lever=lever, q_max=theta_max, R_a=R_a, R_s=R_s, R_b=R_b, alpha=alpha, beta_min=beta_min,
        beta_max=beta_max, lever_L0=L0, lever_L_slope=L_slope)


def _pack_conventional(sec: Section) -> ConventionalPackCalibration:
    R_c = sec.positive("R_c_mm") * 1e-3
    lever_ratio = sec.positive("lever_ratio")
    Fs0 = sec.nonnegative("spring_preload_N")
    k_s = sec.nonnegative("spring_rate_N_per_m")
    k1 = sec.positive("cushion_k1_N_per_m")
    k3 = sec.nonnegative("cushion_k3_N_per_m3")
    touch = _number_list(sec, "touch_point_xp_m", length=2, positive=True)
    xp_max = sec.positive("xp_max_m")
    sensor_lever = sec.positive("force_sensor_lever")
    sec.finish(ignore=("touch_point_xp_m",))
    for t in touch:
        if t >= xp_max:
            raise sec.error("touch_point_xp_m", f"touch point {t} must lie below xp_max_m = {xp_max}")
    return ConventionalPackCalibration(
        variant="conventional", R_c=R_c, spring_preload_N=Fs0, spring_rate=k_s, cushion_k1=k1,
        cushion_k3=k3, touch_point_q=(touch[0], touch[1]), release_travel_per_q=lever_ratio,
        compression_per_q=1.0, force_lever=lever_ratio * sensor_lever, q_max=xp_max,
        lever_ratio=lever_ratio)


_PACK_LOADERS = {"brdct": _pack_brdct, "conventional": _pack_conventional}


def calibration_from_dict(data: dict[str, Any], source: str = "<calibration>") -> FirmwareCalibration:
    """Validate a parsed calibration table; raises CalibrationError naming the field."""
    try:
        return _calibration_from_dict(data, source)
    except CalibrationError:
        raise
    except ParamError as exc:
        raise CalibrationError(str(exc)) from None


def _calibration_from_dict(data: dict[str, Any], source: str) -> FirmwareCalibration:
    top = Section(data, source, "")
    variant = top.choice("variant", VARIANTS)
    top.finish()

    pack_sec = Section(data, source, "pack")
    pack = _PACK_LOADERS[variant](pack_sec)

    s = Section(data, source, "encoder")
    encoder = EncoderCalibration(s.integer("pulses_per_rev", minimum=1), s.integer("quadrature", minimum=1, maximum=4))
    s.finish()

    s = Section(data, source, "actuator")
    actuator = ActuatorCalibration(
        s.positive("screw_lead_m"), s.positive("screw_efficiency", maximum=1.0),
        s.positive("torque_constant_Nm_per_A"), s.positive("motor_inertia_kgm2"),
        s.nonnegative("coulomb_friction_N"), s.nonnegative("viscous_friction_Ns_per_m"),
        s.positive("current_loop_tau_s"), s.positive("current_limit_A", maximum=25.0),
        s.positive("travel_max_m"))
    s.finish()

    s = Section(data, source, "friction_model")
    mu_lo = s.positive("mu_design_min", maximum=1.0)
    mu_hi = s.positive("mu_design_max", maximum=1.0)
    mu_model = s.positive("mu_model", maximum=1.0)
    xs = _number_list(s, "mu_table_x_r_m")
    mus = _number_list(s, "mu_table_mu", positive=True)
    s.finish(ignore=("mu_table_x_r_m", "mu_table_mu"))
    if mu_hi < mu_lo:
        raise s.error("mu_design_max", f"must be >= mu_design_min = {mu_lo}, got {mu_hi}")
    if len(xs) != len(mus):
        raise s.error("mu_table_mu", f"has {len(mus)} elements but mu_table_x_r_m has {len(xs)}")
    for i in range(1, len(xs)):
        if xs[i] <= xs[i - 1]:
            raise s.error("mu_table_x_r_m", f"breakpoints must increase strictly, element {i} = {xs[i]} <= {xs[i - 1]}")
    for i, m in enumerate(mus):
        if m >= 1.0:
            raise s.error("mu_table_mu", f"element {i} = {m} is not a dry-clutch friction coefficient (< 1)")
    # constraint 1 (sec 2.1): tan(alpha) > mu R_c / R_b for every mu up to the design maximum
    # (a pack without a ball ramp cannot self-lock: its limit is infinite)
    limit = pack.self_lock_mu
    if mu_hi >= limit:
        raise CalibrationError(
            f"{source}: [pack].alpha_deg: {math.degrees(pack.alpha):.3f} deg violates the "
            f"self-locking constraint 1 tan(alpha) > mu_design_max R_c/R_b "
            f"(self-locks for mu >= {limit:.4f}, mu_design_max = {mu_hi})")
    friction = FrictionModelCalibration(mu_lo, mu_hi, mu_model, xs, mus)

    s = Section(data, source, "observer")
    observer = ObserverCalibration(s.positive("N_min_N"), s.positive("velocity_filter_tau_s"))
    s.finish()

    s = Section(data, source, "control")
    control = ControlCalibration(
        s.nonnegative("force_kp"), s.nonnegative("force_ki_per_s"), s.nonnegative("force_integral_limit_N"),
        s.nonnegative("damping_Ns_per_m"), s.positive("torque_force_gain_N_per_Nm"),
        s.nonnegative("torque_ki_N_per_Nm_s"), s.nonnegative("torque_integral_limit_N"),
        s.positive("torque_integral_band_Nm"),
        s.positive("position_kp_N_per_m"), s.nonnegative("position_kd_Ns_per_m"),
        s.nonnegative("position_ki_N_per_m_s"), s.nonnegative("position_integral_limit_N"),
        _boolean(s, "friction_feedforward"), s.positive("friction_ff_speed_m_per_s"),
        s.positive("torque_rate_Nm_per_s"), s.positive("force_rate_N_per_s"),
        s.positive("approach_speed_m_per_s"), s.positive("approach_decel_m_per_s2"),
        s.positive("creep_speed_m_per_s"), s.nonnegative("kiss_band_m"), s.nonnegative("standby_gap_m"),
        s.nonnegative("torque_zero_Nm"), s.positive("open_current_A"), s.nonnegative("open_hold_current_A"),
        s.nonnegative("open_soft_zone_m"), s.nonnegative("open_damping_Ns_per_m"),
        s.nonnegative("open_margin_m"), s.nonnegative("open_confirm_s"), s.positive("hold_closed_force_N"))
    s.finish(ignore=("friction_feedforward",))
    if control.open_current_A > actuator.current_limit_A:
        raise s.error("open_current_A", f"{control.open_current_A} A exceeds [actuator].current_limit_A")
    g_min = pack.min_torque_force_gain_N_per_Nm
    if control.torque_force_gain_N_per_Nm <= g_min:
        raise s.error("torque_force_gain_N_per_Nm",
                      f"{control.torque_force_gain_N_per_Nm} N/Nm must exceed 1/(R_b tan(alpha) + L R_a) "
                      f"= {g_min:.3f} N/Nm, else the eq-15 torque loop has positive feedback")

    s = Section(data, source, "disturbance_observer")
    dob = DisturbanceObserverCalibration(
        _boolean(s, "enabled"), s.positive("filter_tau_s"), s.positive("forgetting_tau_s"),
        s.positive("sign_speed_m_per_s"), s.nonnegative("min_speed_m_per_s"),
        s.nonnegative("min_force_N"), s.positive("e_max", maximum=0.9))
    s.finish(ignore=("enabled",))

    s = Section(data, source, "closed_loop")
    closed = ClosedLoopCalibration(
        _boolean(s, "enabled"), _boolean(s, "part_friction_dob"), _boolean(s, "guard_enabled"),
        s.positive("guard_flare_slip_rad_s"), s.positive("guard_loaded_torque_Nm"),
        s.positive("guard_tieup_decel_rad_s2"), s.positive("guard_lock_slip_rad_s"),
        s.integer("guard_confirm_ticks", minimum=1, maximum=40),
        s.nonnegative("guard_flare_gain_Nm_per_rad_s"), s.nonnegative("guard_max_correction_Nm"),
        s.positive("guard_decay_Nm_per_s"), _boolean(s, "mu_adapt_enabled"),
        _boolean(s, "mu_adapt_shared_prior"),
        s.nonnegative("mu_adapt_episode_gain", maximum=1.0), s.nonnegative("mu_adapt_episode_step_max"),
        s.positive("mu_adapt_episode_min_s", maximum=1.0), s.positive("mu_adapt_episode_max_s", maximum=10.0),
        s.positive("mu_low_fault_fraction", maximum=1.0),
        s.positive("mu_adapt_factor_min", maximum=1.0), s.positive("mu_adapt_factor_max", maximum=5.0),
        s.positive("mu_adapt_min_slip_rad_s"), s.positive("mu_adapt_min_torque_Nm"),
        s.nonnegative("lockup_boost_delay_s"), s.nonnegative("lockup_boost_rate_per_s"),
        s.number("lockup_boost_max", minimum=1.0, maximum=10.0),
        s.positive("downshift_breakaway_slip_rad_s"), s.positive("downshift_slipin_rate_Nm_per_s"),
        s.positive("downshift_slipin_floor", maximum=1.0), s.positive("downshift_torque_rise_s"),
        s.positive("downshift_ps_filter_s"))
    s.finish(ignore=("enabled", "part_friction_dob", "guard_enabled", "mu_adapt_enabled",
                     "mu_adapt_shared_prior"))
    if closed.mu_adapt_factor_max < 1.0:
        raise s.error("mu_adapt_factor_max", f"must be >= 1 (the calibration itself), got {closed.mu_adapt_factor_max}")

    s = Section(data, source, "fault_detection")
    fd = FaultDetectionCalibration(
        s.positive("encoder_force_mu_bound", maximum=1.0), s.nonnegative("encoder_force_tol_rel", maximum=1.0),
        s.nonnegative("encoder_force_tol_N"), s.integer("encoder_force_ticks", minimum=1, maximum=200),
        s.positive("encoder_speed_residual_m_per_s"), s.positive("encoder_observer_tau_s"),
        s.integer("encoder_stop_counts", minimum=0, maximum=200),
        s.nonnegative("seize_net_force_rel", maximum=1.0), s.nonnegative("seize_net_force_N"),
        s.positive("seize_travel_counts"), s.integer("seize_frozen_counts", minimum=0, maximum=100),
        s.positive("encoder_speed_mean_m_per_s"), s.integer("encoder_speed_mean_ticks", minimum=2, maximum=200))
    s.finish()
    if fd.encoder_force_mu_bound < friction.mu_design_max:
        raise s.error("encoder_force_mu_bound", f"{fd.encoder_force_mu_bound} is below [friction_model].mu_design_max "
                      f"= {friction.mu_design_max}: a healthy clutch would trip the check")

    if "provenance" in data:
        _check_provenance(data["provenance"], source)

    for name in data:
        if name not in ("variant", "pack", "encoder", "actuator", "friction_model", "observer",
                        "control", "disturbance_observer", "closed_loop", "fault_detection", "provenance"):
            raise CalibrationError(f"{source}: [{name}]: unknown section")

    return FirmwareCalibration(source, variant, pack, encoder, actuator, friction, observer,
                               control, dob, closed, fd)


PROVENANCE_REQUIRED = ("generated_by", "procedure_version", "date_utc", "bench_params_sha256")


def _check_provenance(prov: Any, source: str) -> None:
    """[provenance] of a calibration written by ``brdct calibrate`` (tools/calibration/calibrate.py): optional
    (hand-written calibrations have none), but when present its identity keys are strings and its
    residuals do not exceed their limits."""
    if not isinstance(prov, dict):
        raise CalibrationError(f"{source}: [provenance]: expected a table, got {prov!r}")
    for key in PROVENANCE_REQUIRED:
        if not isinstance(prov.get(key), str) or not prov[key]:
            raise CalibrationError(f"{source}: [provenance].{key}: missing or not a string "
                                   f"(got {prov.get(key)!r})")
    res = prov.get("residuals", {})
    lim = prov.get("limits", {})
    for key, value in res.items():
        if key in lim and not (isinstance(value, (int, float)) and value <= lim[key]):
            raise CalibrationError(f"{source}: [provenance.residuals].{key}: {value!r} is above its "
                                   f"limit {lim[key]!r}")


def load_calibration(path: str | Path) -> FirmwareCalibration:
    """Load and validate a firmware calibration TOML file."""
    try:
        data = load_toml(path)
    except ParamError as exc:
        raise CalibrationError(str(exc)) from None
    return calibration_from_dict(data, str(path))


def default_calibration_path(variant: str) -> Path:
    """``params/firmware_<variant>.toml`` of this repository."""
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
    return Path(__file__).resolve().parent.parent / "params" / f"firmware_{variant}.toml"
