"""The per-tick state of the TCU: what one stage of the tick hands to the next.

One :class:`TickState` is created at start-up and updated in place every 0.5 ms tick. The
stages of ``TcuApplication.tick`` (docs/ARCHITECTURE.md) communicate only through it:

  receive (frames.FrameIO.receive)        -> t, sensors_valid, raw sensor values, scenario settings,
                                             pin (the phase machine's inputs: speeds, gears, request)
  estimate (estimation.Estimation)        -> forces used, torque estimates (eq 15 / 34 / 14), T_d, T_off_tb
  supervise (supervision.Supervision)     -> pin.fault_code, pout (phase, gear, roles), prev_phase
  references, shift control (control.*)   -> ref_slip, ref_Td, hinf_T_ps, hinf_T_c2
  actuator control (control.Control)      -> tie-up selection, torque targets, i1/i2_cmd, m1/m2, T_ps_cmd
  send (frames.FrameIO.send)              <- reads the above into TCU_ACTUATOR_CMD / TCU_STATUS / GEAR_CMD

``__slots__`` so that a typo raises instead of creating a new attribute, and so that the logger
can name its columns once (:data:`LOG_COLUMNS`). SI units: rad/s, Nm, N, A, s.
"""
from __future__ import annotations

from operator import attrgetter

from brdct_common.generated.dbc_values import PsMode, TieupProtocol
from .phases import PhaseInputs, PhaseOutputs

# the tie-up protocol in effect, latched while both clutches are open (firmware state, not DBC)
TIEUP_OFF, TIEUP_PAPER, TIEUP_LEGACY = 0, 1, 2


class TickState:
    """Everything one tick computes that a later stage, the outputs or the logger reads."""

    __slots__ = (
        # time and counters
        "t", "ticks", "sensor_tick",
        # receive: supervision result and raw values of BENCH_SENSORS (valid only when sensors_valid)
        "sensors_valid", "enc1", "enc2", "f1_meas", "f2_meas", "w_v",
        # receive: BENCH_SCENARIO_CTRL settings in effect
        "experiment_id", "inertia_control", "use_dob", "mu_model_error", "tieup_protocol_req",
        "ramp_rate", "ps_speed_setpoint",
        # phase machine in/out (receive and estimate fill pin, supervise fills pout)
        "pin", "pout", "prev_phase",
        # estimate
        "f1_used", "f2_used", "T1_est", "T2_est", "T1_mufree", "T2_mufree", "T1_conv", "T2_conv",
        "mu1", "mu2", "Td_est", "T_off_tb",
        # references and shift control
        "ref_slip", "ref_Td", "T_off0", "T_hold_off", "T_ps_downshift", "hinf_T_ps", "hinf_T_c2",
        # actuator control (tie-up selection, clutch targets, PS command, currents)
        "tieup", "tieup_mu_error", "T_on_target", "T_off_target", "T_ps_cmd", "ps_mode",
        "ps_speed_cmd", "i1_cmd", "i2_cmd", "m1", "m2", "commanding",
        # robust controller (control.Control: latched with the tie-up selection; slip guard, mu adaptation)
        "closed_loop", "closed_loop_dob", "mu_factor1", "mu_factor2", "mu_obs1", "mu_obs2",
        "guard_flags", "guard_on_Nm", "guard_off_Nm",
        # loop health (written by the process loop, shown on TCU_DIAG)
        "rt_flags", "overruns", "lateness_max_s", "compute_max_s", "compute_us",
    )

    def __init__(self) -> None:
        self.t = 0.0
        self.ticks = 0
        self.sensor_tick = 0
        self.sensors_valid = False
        self.enc1 = 0
        self.enc2 = 0
        self.f1_meas = 0.0
        self.f2_meas = 0.0
        self.w_v = 0.0
        self.experiment_id = 0
        self.inertia_control = True
        self.use_dob = False
        self.mu_model_error = 0.0
        self.tieup_protocol_req = int(TieupProtocol.PAPER)   # as received (BENCH_SCENARIO_CTRL)
        self.ramp_rate = 0.0
        self.ps_speed_setpoint = 0.0
        self.pin = PhaseInputs()
        self.pout = PhaseOutputs()
        self.prev_phase = -1
        self.f1_used = 0.0              # force fed to eq 15 (disturbance-observer corrected if enabled) [N]
        self.f2_used = 0.0
        self.T1_est = 0.0               # the variant's signed control torque (pin.T_c1_est) [Nm]
        self.T2_est = 0.0
        self.T1_mufree = 0.0            # eq 15 [Nm]
        self.T2_mufree = 0.0
        self.T1_conv = 0.0              # eq 34 magnitude [Nm]
        self.T2_conv = 0.0
        self.mu1 = 0.0                  # eq 14
        self.mu2 = 0.0
        self.Td_est = 0.0               # drive-shaft torque estimate [Nm]
        self.T_off_tb = 0.0             # torque-balance estimate of the off-going clutch [Nm]
        self.ref_slip = 0.0
        self.ref_Td = 0.0
        self.T_off0 = 0.0               # off-going torque at torque-phase entry (ramp-down start) [Nm]
        self.T_hold_off = 0.0           # engaged clamp the off-going clutch keeps (paper tie-up) [Nm]
        self.T_ps_downshift = 0.0       # PS torque of the power-on down-shift speed raise [Nm]
        self.hinf_T_ps = 0.0            # H-inf outputs of this tick (held outside the inertia phase)
        self.hinf_T_c2 = 0.0
        self.tieup = TIEUP_OFF          # protocol in effect, latched while both clutches are open
        self.tieup_mu_error = 0.0       # MuModelError in effect for the tie-up
        self.T_on_target = 0.0
        self.T_off_target = 0.0
        self.T_ps_cmd = 0.0
        self.ps_mode = int(PsMode.TORQUE)
        self.ps_speed_cmd = 0.0
        self.i1_cmd = 0.0
        self.i2_cmd = 0.0
        self.m1 = 0
        self.m2 = 0
        self.commanding = False         # actuators under closed-loop control last tick
        self.closed_loop = False        # robust controller in effect (never in the tie-up experiment)
        self.closed_loop_dob = False    # part-friction DOB in the eq-15 loops (robust controller)
        self.mu_factor1 = 1.0           # mu adaptation: mu_true / mu_model per clutch
        self.mu_factor2 = 1.0
        self.mu_obs1 = 0.0              # this tick's mu observation (0: none)
        self.mu_obs2 = 0.0
        self.guard_flags = 0            # slip guard: 1 flare, 2 tie-up
        self.guard_on_Nm = 0.0          # slip guard: on-coming torque added [Nm]
        self.guard_off_Nm = 0.0         # slip guard: off-going torque removed [Nm]
        self.rt_flags = 0
        self.overruns = 0
        self.lateness_max_s = 0.0
        self.compute_max_s = 0.0
        self.compute_us = 0.0


#: The firmware signal log (firmware_signals.csv): (column name, getter on the TickState).
#: attrgetter is C code and follows dotted names, so a row costs no Python frame per column.
LOG_COLUMNS: tuple[tuple[str, attrgetter], ...] = tuple((name, attrgetter(path)) for name, path in (
    ("time_s", "t"), ("phase", "pout.phase"), ("gear", "pout.gear"), ("target_gear", "pout.target_gear"),
    ("role1", "pout.clutch1_role"), ("role2", "pout.clutch2_role"), ("ps_role", "pout.ps_role"),
    ("fault", "pin.fault_code"),
    ("T1_est", "T1_est"), ("T2_est", "T2_est"), ("T1_mufree", "T1_mufree"), ("T2_mufree", "T2_mufree"),
    ("T1_conv", "T1_conv"), ("T2_conv", "T2_conv"), ("mu1", "mu1"), ("mu2", "mu2"),
    ("F1_used", "f1_used"), ("F2_used", "f2_used"), ("T_on_target", "T_on_target"),
    ("T_off_target", "T_off_target"), ("ref_slip", "ref_slip"), ("ref_Td", "ref_Td"), ("Td_est", "Td_est"),
    ("T_ps_cmd", "T_ps_cmd"), ("ps_mode", "ps_mode"), ("i1_cmd", "i1_cmd"), ("i2_cmd", "i2_cmd"),
    ("hinf_T_ps", "hinf_T_ps"), ("hinf_T_c2", "hinf_T_c2"), ("w_ps", "pin.w_ps"), ("w_c1", "pin.w_c1"),
    ("w_c2", "pin.w_c2"), ("compute_us", "compute_us"), ("T_off_tb", "T_off_tb"),
    ("closed_loop", "closed_loop"), ("mu_factor1", "mu_factor1"), ("mu_factor2", "mu_factor2"),
    ("mu_obs1", "mu_obs1"), ("mu_obs2", "mu_obs2"), ("guard_flags", "guard_flags"),
    ("guard_on_Nm", "guard_on_Nm"), ("guard_off_Nm", "guard_off_Nm"),
))
LOG_COLUMN_NAMES: tuple[str, ...] = tuple(name for name, _ in LOG_COLUMNS)

__all__ = ["TickState", "LOG_COLUMNS", "LOG_COLUMN_NAMES", "TIEUP_OFF", "TIEUP_PAPER", "TIEUP_LEGACY"]
