"""Bench parameter file: loading and validation (one TOML file per bench variant).

The files live in ``params/bench_brdct.toml`` and ``params/bench_conventional.toml``; their
comments carry the source or the justification of every value. Everything is converted to SI
here (mm -> m, deg -> rad) so the physics modules never see other units.
"""
from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from pathlib import Path

from brdct_common.paramfile import ParamError, Section, load_toml

REPO_ROOT = Path(__file__).resolve().parents[1]
PARAMS_DIR = REPO_ROOT / "params"
VARIANT_FILES = {"brdct": PARAMS_DIR / "bench_brdct.toml",
                 "conventional": PARAMS_DIR / "bench_conventional.toml"}


@dataclass(frozen=True)
class BallRampPack:
    """Ball-ramp self-energizing pack (paper Fig 3, Table 2). Lengths in m, angles in rad."""
    R_a: float
    R_s: float
    R_c: float
    R_b: float
    alpha: float
    beta_min: float
    beta_max: float
    lever_L0: float
    lever_L_slope: float          # 1/rad
    spring_preload: float         # N
    spring_rate: float            # N/rad
    cushion_k1: float             # N/m
    cushion_k3: float             # N/m^3
    theta_touch: float            # rad
    release_travel_per_rad: float  # m/rad
    force_sensor_lever: float
    theta_max: float              # rad


@dataclass(frozen=True)
class ConventionalPack:
    """Conventional dry DCT pack with a release lever (eq 10: G = G_s = 1)."""
    R_c: float
    lever_ratio: float
    spring_preload: float         # N
    spring_rate: float            # N/m
    cushion_k1: float
    cushion_k3: float
    xp_touch: float               # m
    xp_max: float                 # m
    force_sensor_lever: float


@dataclass(frozen=True)
class ActuatorParams:
    motor_inertia: float          # kg m^2
    torque_constant: float        # Nm/A
    current_limit: float          # A
    current_loop_tau: float       # s
    screw_lead: float             # m/rev
    screw_efficiency: float
    coulomb_friction: float       # N
    viscous_friction: float       # N s/m
    travel_min: float             # m
    travel_max: float             # m
    speed_limit: float            # m/s


@dataclass(frozen=True)
class FrictionParams:
    """Facing friction mu(surface temperature, sliding speed, contact pressure), see friction.py."""
    mu_ref: float                 # kinetic mu at temp_ref, zero sliding speed, zero pressure
    temp_ref: float               # degC
    mu_temp_coeff: float          # 1/K, relative slope below temp_fade
    temp_fade: float              # degC, onset of resin fade
    mu_fade_coeff: float          # 1/K, additional relative slope above temp_fade
    mu_speed_drop: float          # relative fall of mu at high sliding speed (asymptote)
    speed_ref: float              # m/s, sliding speed of half that fall
    mu_pressure_drop: float       # relative fall of mu at high contact pressure (asymptote)
    pressure_ref: float           # Pa, contact pressure of half that fall
    static_over_kinetic: float
    mu_min: float
    mu_max: float
    stick_speed: float            # rad/s, Karnopp window
    facing_outer_radius: float    # m
    facing_inner_radius: float    # m
    part_sigma: float             # relative 1-sigma part-to-part spread of the mu level
    run_sigma: float              # relative 1-sigma run-to-run spread (surface conditioning)

    @property
    def facing_area(self) -> float:
        """Area of one facing side [m^2]: pi (r_o^2 - r_i^2). N acts on both sides in series,
        so the contact pressure is N / facing_area."""
        return math.pi * (self.facing_outer_radius ** 2 - self.facing_inner_radius ** 2)


@dataclass(frozen=True)
class ThermalParams:
    """Two-node thermal model per clutch (thermal.py): facing surface layer and plate body."""
    plate_density: float          # kg/m^3
    plate_heat_capacity: float    # J/(kg K)
    plate_conductivity: float     # W/(m K)
    surface_layer: float          # m, thickness of the surface node
    body_mass: float              # kg, metal the disk rubs on (pressure plate + counter plate)
    convection: float             # W/(m^2 K), body -> air in the ventilated bell housing
    convection_area: float        # m^2, body area washed by the air
    ambient: float                # degC


@dataclass(frozen=True)
class DrivetrainParams:
    J_ps: float
    J_c1: float
    J_c2: float
    J_d: float
    r1: float
    r2: float
    rf1: float
    rf2: float
    k_d: float                    # Nm/rad
    c_d: float                    # Nm s/rad
    vehicle_mass: float           # kg
    wheel_radius: float           # m
    J_wheels: float
    shaft1_gear: int
    shaft2_gear: int

    @property
    def i1(self) -> float:
        """Overall ratio clutch shaft 1 -> drive shaft (r1 * rf1)."""
        return self.r1 * self.rf1

    @property
    def i2(self) -> float:
        return self.r2 * self.rf2

    @property
    def J_v(self) -> float:
        """Vehicle inertia at the wheel, kg m^2 (m r_w^2 + wheels)."""
        return self.vehicle_mass * self.wheel_radius ** 2 + self.J_wheels

    @property
    def J_out(self) -> float:
        """Eq 26 read at drive-shaft speed: J_c2,eq = i2^2 J_c2 + i1^2 J_c1 + J_d."""
        return self.i2 ** 2 * self.J_c2 + self.i1 ** 2 * self.J_c1 + self.J_d

    J_c2eq = J_out     # the paper's name (eq 26)


@dataclass(frozen=True)
class RoadLoadParams:
    rolling_coeff: float
    brake_torque_max: float       # Nm


@dataclass(frozen=True)
class PowerSourceParams:
    torque_limit: float           # Nm
    torque_tau: float             # s
    speed_kp: float               # Nm s/rad
    speed_ki: float               # Nm/rad
    speed_limit: float            # rad/s


@dataclass(frozen=True)
class EngineLikeParams:
    """The power source's engine emulation for the drive-away scenarios (plant_sim.power_source)."""
    idle_speed: float             # rad/s
    idle_kp: float                # Nm s/rad
    idle_ki: float                # Nm/rad
    idle_torque_max: float        # Nm
    request_tau: float            # s
    stall_speed: float            # rad/s
    start_speed: float            # rad/s, speed at the scenario start (engine running)


@dataclass(frozen=True)
class SensorParams:
    encoder_pulses_per_rev: int
    force_range: float            # N
    force_resolution: float       # fraction of range
    force_part_friction: float    # fraction of force
    force_friction_speed: float   # m/s
    force_noise: float            # N, 1 sigma
    torque_range: float           # Nm
    torque_resolution: float
    speed_noise: float            # rad/s
    seed: int

    @property
    def counts_per_rev(self) -> int:
        """x4 quadrature decoding of the A/B channels."""
        return 4 * self.encoder_pulses_per_rev


@dataclass(frozen=True)
class IntegrationParams:
    substeps: int
    tick_s: float


@dataclass(frozen=True)
class CommandParams:
    timeout_s: float
    retract_current: float        # A (negative: opens)


@dataclass(frozen=True)
class BenchParams:
    source: str
    sha256: str
    variant: str
    pack: BallRampPack | ConventionalPack
    actuator: ActuatorParams
    friction: FrictionParams
    thermal: ThermalParams
    drivetrain: DrivetrainParams
    road_load: RoadLoadParams
    power_source: PowerSourceParams
    sensors: SensorParams
    integration: IntegrationParams
    command: CommandParams
    engine_like: EngineLikeParams | None = None   # [engine_like_source]; None if the file has none
    variation: object = None      # plant_sim.variation.BenchVariation applied to this bench, or None


def _ball_ramp_pack(s: Section) -> BallRampPack:
    mm = 1e-3
    pack = BallRampPack(
        R_a=s.positive("R_a_mm") * mm, R_s=s.positive("R_s_mm") * mm,
        R_c=s.positive("R_c_mm") * mm, R_b=s.positive("R_b_mm") * mm,
        alpha=math.radians(s.number("alpha_deg", minimum=1.0, maximum=80.0)),
        beta_min=math.radians(s.number("beta_min_deg", minimum=0.0, maximum=45.0)),
        beta_max=math.radians(s.number("beta_max_deg", minimum=0.0, maximum=45.0)),
        lever_L0=s.positive("lever_L0"), lever_L_slope=s.number("lever_L_slope"),
        spring_preload=s.nonnegative("spring_preload_N"),
        spring_rate=s.nonnegative("spring_rate_N_per_rad"),
        cushion_k1=s.positive("cushion_k1_N_per_m"),
        cushion_k3=s.nonnegative("cushion_k3_N_per_m3"),
        theta_touch=s.positive("touch_point_theta_rad"),
        release_travel_per_rad=s.positive("release_travel_per_rad"),
        force_sensor_lever=s.positive("force_sensor_lever"),
        theta_max=s.positive("theta_max_rad"),
    )
    if pack.beta_max < pack.beta_min:
        raise s.error("beta_max_deg", "must be >= beta_min_deg")
    if pack.theta_touch >= pack.theta_max:
        raise s.error("touch_point_theta_rad", "must be below theta_max_rad")
    if pack.lever_L0 + pack.lever_L_slope * pack.theta_max <= 0.0:
        raise s.error("lever_L_slope", "makes L(theta_BR) <= 0 within the stroke")
    # The ideal-lever kinematics (virtual work) fix dx_r/dtheta_BR = R_b tan(alpha) + L R_a;
    # a value far from it means the file mixes two geometries.
    ideal = pack.R_b * math.tan(pack.alpha) + pack.lever_L0 * pack.R_a
    if abs(pack.release_travel_per_rad - ideal) > 0.05 * ideal:
        raise s.error("release_travel_per_rad",
                      f"{pack.release_travel_per_rad} m/rad disagrees with R_b tan(alpha) + L R_a "
                      f"= {ideal:.4f} m/rad by more than 5 %")
    s.finish()
    return pack


def _conventional_pack(s: Section) -> ConventionalPack:
    pack = ConventionalPack(
        R_c=s.positive("R_c_mm") * 1e-3, lever_ratio=s.positive("lever_ratio"),
        spring_preload=s.nonnegative("spring_preload_N"),
        spring_rate=s.nonnegative("spring_rate_N_per_m"),
        cushion_k1=s.positive("cushion_k1_N_per_m"),
        cushion_k3=s.nonnegative("cushion_k3_N_per_m3"),
        xp_touch=s.positive("touch_point_xp_m"), xp_max=s.positive("xp_max_m"),
        force_sensor_lever=s.positive("force_sensor_lever"),
    )
    if pack.xp_touch >= pack.xp_max:
        raise s.error("touch_point_xp_m", "must be below xp_max_m")
    s.finish()
    return pack


def friction_params(data: dict, src: str, R_c: float) -> FrictionParams:
    """Validate [friction]; ranges are those of published dry organic facings (friction.py)."""
    f = Section(data, src, "friction")
    mm = 1e-3
    friction = FrictionParams(
        mu_ref=f.number("mu_ref", minimum=0.1, maximum=0.8),
        temp_ref=f.number("temp_ref_C", minimum=-40.0, maximum=300.0),
        mu_temp_coeff=f.number("mu_temp_coeff_per_K", minimum=-0.005, maximum=0.002),
        temp_fade=f.number("temp_fade_C", minimum=100.0, maximum=500.0),
        mu_fade_coeff=f.number("mu_fade_coeff_per_K", minimum=0.0, maximum=0.02),
        mu_speed_drop=f.number("mu_speed_drop", minimum=-0.5, maximum=0.5),
        speed_ref=f.number("speed_ref_m_per_s", minimum=0.01, maximum=50.0),
        mu_pressure_drop=f.number("mu_pressure_drop", minimum=-0.5, maximum=0.5),
        pressure_ref=f.number("pressure_ref_Pa", minimum=1.0e3, maximum=1.0e7),
        static_over_kinetic=f.number("static_over_kinetic", minimum=1.0, maximum=2.0),
        mu_min=f.number("mu_min", minimum=0.05, maximum=0.8),
        mu_max=f.number("mu_max", minimum=0.1, maximum=1.2),
        stick_speed=f.number("stick_speed_rad_s", minimum=1e-4, maximum=1.0),
        facing_outer_radius=f.number("facing_outer_radius_mm", minimum=30.0, maximum=250.0) * mm,
        facing_inner_radius=f.number("facing_inner_radius_mm", minimum=10.0, maximum=240.0) * mm,
        part_sigma=f.number("mu_part_sigma", minimum=0.0, maximum=0.3),
        run_sigma=f.number("mu_run_sigma", minimum=0.0, maximum=0.3))
    if friction.mu_max <= friction.mu_min:
        raise f.error("mu_max", f"{friction.mu_max} must exceed mu_min = {friction.mu_min}")
    if not friction.mu_min <= friction.mu_ref <= friction.mu_max:
        raise f.error("mu_ref", f"{friction.mu_ref} lies outside mu_min..mu_max")
    if friction.temp_fade <= friction.temp_ref:
        raise f.error("temp_fade_C", f"{friction.temp_fade} must exceed temp_ref_C = {friction.temp_ref}")
    if friction.facing_inner_radius >= friction.facing_outer_radius:
        raise f.error("facing_inner_radius_mm", f"{friction.facing_inner_radius / mm} must be below "
                      f"facing_outer_radius_mm = {friction.facing_outer_radius / mm}")
    # uniform wear: R_c = (r_o + r_i)/2; another mean radius would mean two disk geometries
    r_mean = 0.5 * (friction.facing_outer_radius + friction.facing_inner_radius)
    if abs(r_mean - R_c) > 0.01 * R_c:
        raise f.error("facing_outer_radius_mm", f"(r_o + r_i)/2 = {r_mean / mm:.2f} mm disagrees with "
                      f"[pack].R_c_mm = {R_c / mm:.2f} mm by more than 1 %")
    f.finish()
    return friction


def thermal_params(data: dict, src: str) -> ThermalParams:
    """Validate [thermal]; ranges are physical for steel/cast-iron plates in air."""
    t = Section(data, src, "thermal")
    thermal = ThermalParams(
        plate_density=t.number("plate_density_kg_per_m3", minimum=2000.0, maximum=9000.0),
        plate_heat_capacity=t.number("plate_heat_capacity_J_per_kgK", minimum=300.0, maximum=1000.0),
        plate_conductivity=t.number("plate_conductivity_W_per_mK", minimum=10.0, maximum=250.0),
        surface_layer=t.number("surface_layer_mm", minimum=0.05, maximum=5.0) * 1e-3,
        body_mass=t.number("body_mass_kg", minimum=0.2, maximum=30.0),
        convection=t.number("convection_W_per_m2K", minimum=1.0, maximum=500.0),
        convection_area=t.number("convection_area_m2", minimum=0.001, maximum=2.0),
        ambient=t.number("ambient_C", minimum=-40.0, maximum=150.0))
    t.finish()
    return thermal


def drivetrain_params(data: dict, src: str) -> DrivetrainParams:
    """Validate the [drivetrain] table of a parsed bench file (also used by the H-inf design tool)."""
    d = Section(data, src, "drivetrain")
    drivetrain = DrivetrainParams(
        J_ps=d.positive("J_ps_kgm2"), J_c1=d.positive("J_c1_kgm2"), J_c2=d.positive("J_c2_kgm2"),
        J_d=d.positive("J_d_kgm2"), r1=d.positive("r1"), r2=d.positive("r2"),
        rf1=d.positive("rf1"), rf2=d.positive("rf2"), k_d=d.positive("k_d_Nm_per_rad"),
        c_d=d.nonnegative("c_d_Nms_per_rad"), vehicle_mass=d.positive("vehicle_mass_kg"),
        wheel_radius=d.positive("wheel_radius_m"), J_wheels=d.nonnegative("J_wheels_kgm2"),
        shaft1_gear=d.integer("shaft1_gear", minimum=1, maximum=5),
        shaft2_gear=d.integer("shaft2_gear", minimum=2, maximum=6))
    if drivetrain.shaft1_gear % 2 != 1:
        raise d.error("shaft1_gear", "the odd shaft carries odd gears")
    if drivetrain.shaft2_gear % 2 != 0:
        raise d.error("shaft2_gear", "the even shaft carries even gears")
    if drivetrain.i1 <= drivetrain.i2:
        raise d.error("r1", "gear 1 must have a larger overall ratio than gear 2 (r1*rf1 > r2*rf2)")
    d.finish()
    return drivetrain


def load_bench_params(path: str | Path) -> BenchParams:
    """Load and validate a bench parameter file. Raises ParamError naming file/section/key."""
    path = Path(path)
    data = load_toml(path)
    src = str(path)
    top = Section(data, src, "")
    variant = top.choice("variant", ("brdct", "conventional"))
    top.finish()

    pack_s = Section(data, src, "pack")
    pack = _ball_ramp_pack(pack_s) if variant == "brdct" else _conventional_pack(pack_s)

    a = Section(data, src, "actuator")
    actuator = ActuatorParams(
        motor_inertia=a.positive("motor_inertia_kgm2"),
        torque_constant=a.positive("torque_constant_Nm_per_A"),
        current_limit=a.positive("current_limit_A", maximum=25.0),
        current_loop_tau=a.positive("current_loop_tau_s"),
        screw_lead=a.positive("screw_lead_m"),
        screw_efficiency=a.positive("screw_efficiency", maximum=1.0),
        coulomb_friction=a.nonnegative("coulomb_friction_N"),
        viscous_friction=a.nonnegative("viscous_friction_Ns_per_m"),
        travel_min=a.nonnegative("travel_min_m"), travel_max=a.positive("travel_max_m"),
        speed_limit=a.positive("speed_limit_m_per_s"))
    if actuator.travel_max <= actuator.travel_min:
        raise a.error("travel_max_m", "must exceed travel_min_m")
    a.finish()

    friction = friction_params(data, src, pack.R_c)
    thermal = thermal_params(data, src)
    from .thermal import node_constants        # lazy: thermal.py imports this module
    try:
        node_constants(thermal, friction)
    except ValueError as exc:
        raise ParamError(f"{src}: [thermal].surface_layer_mm: {exc}") from None

    drivetrain = drivetrain_params(data, src)

    r = Section(data, src, "road_load")
    road = RoadLoadParams(rolling_coeff=r.nonnegative("rolling_coeff", maximum=0.1),
                          brake_torque_max=r.nonnegative("brake_torque_max_Nm"))
    r.finish()

    ps = Section(data, src, "power_source")
    power = PowerSourceParams(
        torque_limit=ps.positive("torque_limit_Nm"), torque_tau=ps.positive("torque_tau_s"),
        speed_kp=ps.nonnegative("speed_kp_Nms_per_rad"), speed_ki=ps.nonnegative("speed_ki_Nm_per_rad"),
        speed_limit=ps.positive("speed_limit_rad_s"))
    ps.finish()

    engine = None
    if "engine_like_source" in data:
        en = Section(data, src, "engine_like_source")
        engine = EngineLikeParams(
            idle_speed=en.positive("idle_speed_rad_s"), idle_kp=en.positive("idle_kp_Nms_per_rad"),
            idle_ki=en.nonnegative("idle_ki_Nm_per_rad"),
            idle_torque_max=en.positive("idle_torque_max_Nm", maximum=power.torque_limit),
            request_tau=en.positive("request_tau_s", maximum=2.0),
            stall_speed=en.positive("stall_speed_rad_s"), start_speed=en.positive("start_speed_rad_s"))
        en.finish()
        if not engine.stall_speed < engine.idle_speed <= power.speed_limit:
            raise en.error("idle_speed_rad_s", f"need stall_speed_rad_s < idle_speed_rad_s <= "
                                               f"[power_source].speed_limit_rad_s ({power.speed_limit:g})")
        if not engine.stall_speed < engine.start_speed <= power.speed_limit:
            raise en.error("start_speed_rad_s", "need stall_speed_rad_s < start_speed_rad_s <= speed limit")

    se = Section(data, src, "sensors")
    sensors = SensorParams(
        encoder_pulses_per_rev=se.integer("encoder_pulses_per_rev", minimum=1),
        force_range=se.positive("force_range_N"),
        force_resolution=se.positive("force_resolution", maximum=0.1),
        force_part_friction=se.nonnegative("force_part_friction", maximum=0.5),
        force_friction_speed=se.positive("force_friction_speed_m_per_s"),
        force_noise=se.nonnegative("force_noise_N"),
        torque_range=se.positive("torque_range_Nm"),
        torque_resolution=se.positive("torque_resolution", maximum=0.1),
        speed_noise=se.nonnegative("speed_noise_rad_s"),
        seed=se.integer("seed", minimum=0))
    se.finish()

    ig = Section(data, src, "integration")
    integration = IntegrationParams(substeps=ig.integer("substeps", minimum=1, maximum=100),
                                    tick_s=ig.positive("tick_s", maximum=0.01))
    if abs(integration.tick_s - 0.0005) > 1e-12:
        raise ig.error("tick_s", "the bench exchanges data with the firmware every 0.0005 s")
    ig.finish()

    c = Section(data, src, "command")
    command = CommandParams(timeout_s=c.positive("timeout_s"),
                            retract_current=c.number("retract_current_A", maximum=0.0))
    c.finish()

    return BenchParams(source=src, sha256=hashlib.sha256(path.read_bytes()).hexdigest(),
                       variant=variant, pack=pack, actuator=actuator, friction=friction,
                       thermal=thermal, drivetrain=drivetrain, road_load=road, power_source=power,
                       sensors=sensors, integration=integration, command=command,
                       engine_like=engine)


def load_variant(variant: str) -> BenchParams:
    """Load the shipped parameter file of a bench variant ("brdct" or "conventional")."""
    if variant not in VARIANT_FILES:
        raise ParamError(f"unknown bench variant {variant!r} (known: {', '.join(VARIANT_FILES)})")
    return load_bench_params(VARIANT_FILES[variant])


__all__ = ["ParamError", "BenchParams", "load_bench_params", "load_variant", "VARIANT_FILES"]
