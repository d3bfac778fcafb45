"""Shift strategy calibration: drivetrain nominal model, launch, torque-phase and inertia-phase
settings, experiment limits. Read from the ``[drivetrain]``, ``[shift]`` and ``[experiment]``
sections of the firmware calibration file (params/firmware_<variant>.toml), validated with
errors naming the field. The plant's parameter file is never read by the firmware.
"""
from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path

from brdct_common.paramfile import Section, load_toml


@dataclass(frozen=True)
class PlausibilityLimits:
    """Thresholds of the fault monitor's plausibility checks (docs/faults.md), from the
    [plausibility] section of params/firmware_strategy.toml; the values there were measured on
    the nominal bench runs."""
    stuck_ticks: int   # 20 ms bit-identical force reading
    noise_dF_N: float   # EWMA of |dF| per tick [N] (nominal max ~29 N)
    noise_ewma_alpha: float
    zero_torque_Nm: float   # |eq 15 torque| below the touch point (nominal < 0.8 Nm)
    zero_torque_ticks: int   # persistent 10 ms (drift and pulse loss are slow faults)
    spring_warning_Nm: float   # |residual| above this (below zero_torque_Nm): warning
    zero_torque_q_fraction: float   # "below the touch point": q < q_touch ...
    zero_torque_q_min_fraction: float   # ... (the sensor sees the spring on the end stop too)
    mu_impossible: float   # |eq 14 mu| no dry facing reaches
    stall_ticks: int   # 20 ms encoder frozen while motion is demanded
    stall_position_error_m: float
    slow_position_error_m: float
    dropout_speed_rad_s: float
    dropout_standstill_ticks: int   # 30 ms at exactly 0 rad/s with PS torque requested
    late_ticks: int   # sensor data older than the usual by more than 1 tick
    mu_deviation: float
    warning_hold_s: float



@dataclass(frozen=True)
class SafeStateStrategy:
    """FAULT_SAFE with a clutch that cannot open (firmware_py/safe_state.py), from [safe_state] of
    params/firmware_strategy.toml: firmware design choices, not measured. SI units."""
    sync_tau_s: float               # slip decay time constant of the sync stage
    sync_decel_min_rad_s2: float    # slip rate floor near lock (the clutch torque step at lock: J_ps x this)
    sync_integral_s: float          # time constant of the slip-rate integral (estimate error)
    sync_rate_filter_s: float       # first-order filter of the measured slip rate
    lock_slip_rad_s: float          # |slip| below this for lock_ticks: locked
    lock_ticks: int
    sync_max_s: float               # longest sync before the hand-down starts anyway
    ramp_s: float                   # hand-down duration (raised cosine)
    torque_min_Nm: float            # seized clutch carrying less: request zero at once
    estimate_margin: float          # the request stays within (1 + margin) x the clutch's torque estimate


@dataclass(frozen=True)
class LaunchStrategy:
    """Drive-away launch on the launch clutch (firmware_py/launch_control.py). SI units."""
    creep_torque_Nm: float          # launch clutch torque with the pedal at zero
    sync_start_fraction: float      # plan slip -> 0 once w_c >= fraction * w_ps
    lockup_duration_s: float        # planned slip-to-zero time (quintic, SlipReferencePlanner)
    slip_bandwidth_rad_s: float     # slip loop bandwidth (P gain = J_eff * bandwidth)
    slip_integral_rad_s: float      # PI corner (I gain = P gain * corner)
    torque_max_Nm: float            # launch clutch torque target limit
    torque_rate_max_Nm_per_s: float     # stage 1: slope limit of the launch torque rise
    torque_rate_blend_s: float          # stage 1: time the slope takes to build up / die out
    rollback_rate_max_Nm_per_s: float   # stage 1: slope limit while the vehicle rolls back
    shuffle_damping_Nms_per_rad: float  # both stages: clutch torque per drive-shaft twist rate
    slip_rate_filter_hz: float      # first-order filter of the measured slip rate


@dataclass(frozen=True)
class ShiftStrategy:
    # drivetrain nominal (eqs 17-27)
    J_ps: float                 # kg m^2
    J_c1: float
    J_c2: float
    J_d: float
    i1: float                   # r1 * rf1
    i2: float                   # r2 * rf2
    k_d: float                  # Nm/rad
    c_d: float                  # Nm s/rad
    J_v: float                  # kg m^2 at the wheel
    # launch
    launch_torque_margin: float     # clutch torque target = margin * driver torque
    # torque phase
    torque_phase_ramp_s: float
    # inertia phase
    inertia_phase_duration_s: float
    open_loop_ip_margin: float      # without H-inf: on-coming torque = (1 + margin) * driver torque
    lockup_torque_margin: float
    hold_torque_margin: float       # engaged clutch capacity = margin * max(driver torque, min)
    hold_torque_min_Nm: float
    # experiments (launch forward / backward, sec 3.3.1/3.3.2)
    experiment_force_max_forward_N: float
    experiment_force_max_backward_N: float
    # fault detection
    force_plausible_max_N: float
    encoder_plausible_min_count: int
    encoder_plausible_max_count: int
    speed_plausible_max_rad_s: float
    fault_debounce_s: float
    plausibility: PlausibilityLimits
    launch: LaunchStrategy
    safe_state: SafeStateStrategy

    @property
    def J_out(self) -> float:
        """Eq 26 at drive-shaft speed: i2^2 J_c2 + i1^2 J_c1 + J_d."""
        return self.i2 ** 2 * self.J_c2 + self.i1 ** 2 * self.J_c1 + self.J_d


def load_strategy(path: str | Path) -> ShiftStrategy:
    data = load_toml(path)
    src = str(path)
    d = Section(data, src, "drivetrain")
    m = d.positive("vehicle_mass_kg")
    rw = d.positive("wheel_radius_m")
    jw = d.nonnegative("J_wheels_kgm2")
    dt = dict(J_ps=d.positive("J_ps_kgm2"), J_c1=d.positive("J_c1_kgm2"), J_c2=d.positive("J_c2_kgm2"),
              J_d=d.positive("J_d_kgm2"), i1=d.positive("r1") * d.positive("rf1"),
              i2=d.positive("r2") * d.positive("rf2"), k_d=d.positive("k_d_Nm_per_rad"),
              c_d=d.nonnegative("c_d_Nms_per_rad"), J_v=m * rw * rw + jw)
    d.finish()
    if dt["i1"] <= dt["i2"]:
        raise d.error("r1", "gear 1 must have the larger overall ratio (r1*rf1 > r2*rf2)")
    s = Section(data, src, "shift")
    sh = dict(launch_torque_margin=s.number("launch_torque_margin", minimum=1.0, maximum=3.0),
              torque_phase_ramp_s=s.positive("torque_phase_ramp_s", maximum=0.9),
              inertia_phase_duration_s=s.positive("inertia_phase_duration_s", maximum=1.4),
              open_loop_ip_margin=s.number("open_loop_ip_margin", minimum=0.0, maximum=2.0),
              lockup_torque_margin=s.number("lockup_torque_margin", minimum=1.0, maximum=5.0),
              hold_torque_margin=s.number("hold_torque_margin", minimum=1.05, maximum=5.0),
              hold_torque_min_Nm=s.positive("hold_torque_min_Nm"))
    s.finish()
    e = Section(data, src, "experiment")
    ex = dict(experiment_force_max_forward_N=e.positive("force_max_forward_N", maximum=2000.0),
              experiment_force_max_backward_N=e.positive("force_max_backward_N", maximum=2000.0))
    e.finish()
    f = Section(data, src, "fault_detection")
    fd = dict(force_plausible_max_N=f.positive("force_plausible_max_N"),
              encoder_plausible_min_count=f.integer("encoder_plausible_min_count"),
              encoder_plausible_max_count=f.integer("encoder_plausible_max_count", minimum=1),
              speed_plausible_max_rad_s=f.positive("speed_plausible_max_rad_s"),
              fault_debounce_s=f.positive("fault_debounce_s", maximum=1.0))
    f.finish()
    pl = Section(data, src, "plausibility")
    values = {}
    for fld in fields(PlausibilityLimits):
        if fld.type in ("int", int):
            values[fld.name] = pl.integer(fld.name, minimum=1)
        elif fld.name.endswith("_fraction"):
            values[fld.name] = pl.number(fld.name, minimum=-5.0, maximum=5.0)
        else:
            values[fld.name] = pl.positive(fld.name)
    pl.finish()
    la = Section(data, src, "launch")
    launch = LaunchStrategy(
        creep_torque_Nm=la.nonnegative("creep_torque_Nm", maximum=50.0),
        sync_start_fraction=la.number("sync_start_fraction", minimum=0.1, maximum=0.95),
        lockup_duration_s=la.positive("lockup_duration_s", maximum=3.0),
        slip_bandwidth_rad_s=la.positive("slip_bandwidth_rad_s", maximum=200.0),
        slip_integral_rad_s=la.nonnegative("slip_integral_rad_s", maximum=50.0),
        torque_max_Nm=la.positive("torque_max_Nm", maximum=500.0),
        slip_rate_filter_hz=la.positive("slip_rate_filter_hz", maximum=500.0),
        torque_rate_max_Nm_per_s=la.positive("torque_rate_max_Nm_per_s", maximum=5000.0),
        torque_rate_blend_s=la.positive("torque_rate_blend_s", maximum=2.0),
        rollback_rate_max_Nm_per_s=la.positive("rollback_rate_max_Nm_per_s", maximum=5000.0),
        shuffle_damping_Nms_per_rad=la.nonnegative("shuffle_damping_Nms_per_rad", maximum=100.0))
    la.finish()
    ss = Section(data, src, "safe_state")
    safe = SafeStateStrategy(
        sync_tau_s=ss.positive("sync_tau_s", maximum=2.0),
        sync_decel_min_rad_s2=ss.positive("sync_decel_min_rad_s2", maximum=1000.0),
        sync_integral_s=ss.positive("sync_integral_s", maximum=2.0),
        sync_rate_filter_s=ss.positive("sync_rate_filter_s", maximum=0.5),
        lock_slip_rad_s=ss.positive("lock_slip_rad_s", maximum=50.0),
        lock_ticks=ss.integer("lock_ticks", minimum=1, maximum=1000),
        sync_max_s=ss.positive("sync_max_s", maximum=5.0),
        ramp_s=ss.positive("ramp_s", maximum=5.0),
        torque_min_Nm=ss.nonnegative("torque_min_Nm", maximum=100.0),
        estimate_margin=ss.nonnegative("estimate_margin", maximum=2.0))
    ss.finish()
    return ShiftStrategy(**dt, **sh, **ex, **fd, plausibility=PlausibilityLimits(**values), launch=launch,
                         safe_state=safe)
