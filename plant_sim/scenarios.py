"""Bench scenarios: what the bench host (driver requests, load module, experiment control) does
over time. The plant process runs one scenario; the firmware only sees its CAN frames.

Each scenario sets the fields of its ``requests`` (sent as BENCH_DRIVER_REQUEST and
BENCH_SCENARIO_CTRL), reacts to the bench state and to the firmware's TCU_STATUS, and decides
when the run is finished and whether it succeeded.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from brdct_common.generated.dbc_values import DriverRequest, ExperimentId, Phase, ScenarioCommand, TieupProtocol

RPM = 2.0 * math.pi / 60.0

# DBC value tables (BENCH_DRIVER_REQUEST.Request, BENCH_SCENARIO_CTRL.ExperimentId/Command/
# TieupProtocol, TCU_STATUS.Phase), as plain ints from the one generated module the firmware
# and the EOL tester also use (brdct_common/generated/dbc_values.py, checked against the DBC).
REQ_NONE, REQ_LAUNCH, REQ_DRIVE, REQ_UPSHIFT, REQ_DOWNSHIFT, REQ_NEUTRAL, REQ_RESET_FAULT = (
    int(DriverRequest.NONE), int(DriverRequest.LAUNCH), int(DriverRequest.DRIVE), int(DriverRequest.UPSHIFT),
    int(DriverRequest.DOWNSHIFT), int(DriverRequest.NEUTRAL), int(DriverRequest.RESET_FAULT))
EXP_NONE, EXP_LAUNCH_FORWARD, EXP_LAUNCH_BACKWARD, EXP_UPSHIFT_VALIDATION, EXP_TIEUP, EXP_DEMO, \
    EXP_FAULT_CAMPAIGN = (int(ExperimentId.NONE), int(ExperimentId.LAUNCH_FORWARD),
                          int(ExperimentId.LAUNCH_BACKWARD), int(ExperimentId.UPSHIFT_VALIDATION),
                          int(ExperimentId.TIEUP), int(ExperimentId.DEMO), int(ExperimentId.FAULT_CAMPAIGN))
CMD_IDLE, CMD_START, CMD_STOP = int(ScenarioCommand.IDLE), int(ScenarioCommand.START), int(ScenarioCommand.STOP)
# BENCH_SCENARIO_CTRL.TieupProtocol: index = DBC value. "paper" (sec 3.4) is the default;
# "legacy" (mu error also in the conventional off-going eq 34, ramp-down) only on request.
TIEUP_PROTOCOLS = tuple(TieupProtocol(v).name.lower() for v in range(len(TieupProtocol)))
PH_NEUTRAL, PH_LAUNCH, PH_ENGAGED, PH_PRESELECT, PH_TORQUE, PH_INERTIA, PH_LOCKUP, PH_FAULT, \
    PH_EXPERIMENT, PH_INIT = (int(Phase.NEUTRAL), int(Phase.LAUNCH), int(Phase.ENGAGED), int(Phase.PRESELECT),
                              int(Phase.TORQUE_PHASE), int(Phase.INERTIA_PHASE), int(Phase.LOCKUP),
                              int(Phase.FAULT_SAFE), int(Phase.EXPERIMENT), int(Phase.INIT))
#: phase name by DBC value (Phase(v) raises at import if the table ever stops being 0..n-1)
PHASE_NAMES = tuple(Phase(v).name for v in range(len(Phase)))


@dataclass
class Requests:
    """What the bench host sends to the firmware (physical values of the DBC signals)."""
    request: int = REQ_NONE
    target_gear: int = 0
    driver_torque_nm: float = 0.0
    command: int = CMD_IDLE
    experiment_id: int = EXP_NONE
    inertia_phase_control: int = 1
    disturbance_observer: int = 0
    mu_model_error: float = 0.0
    ramp_rate_n_per_s: float = 0.0
    ps_speed_setpoint: float = 0.0
    ps_torque_setpoint: float = 0.0
    tieup_protocol: int = int(TieupProtocol.PAPER)   # BENCH_SCENARIO_CTRL.TieupProtocol


@dataclass
class FirmwareView:
    """The plant's decoded view of TCU_STATUS (updated by the plant process)."""
    valid: bool = False
    phase: int = PH_INIT
    gear: int = 0
    target_gear: int = 0
    fault_code: int = 0


@dataclass
class Scenario:
    name: str
    experiment_id: int
    time_limit_s: float
    requests: Requests = field(default_factory=Requests)
    finished: bool = False
    success: bool = False
    reason: str = ""
    events: list = field(default_factory=list)
    phases_seen: list = field(default_factory=list)
    t_shift_start: float = math.nan
    t_shift_end: float = math.nan
    mu_physical_scale: float = 1.0      # "physical mu deviates" injection on the plant side
    clutch2_mu_rel: float = 1.0         # clutch 2's facing mu over clutch 1's (1: alike)
    mu_model_error: float = 0.0         # sent as BENCH_SCENARIO_CTRL.MuModelError (firmware side)
    settle_after_s: float = 0.5         # how long to keep recording after the shift completed
    disk_temp_c: float | None = None    # warm start of both clutches' plates [degC]; None: ambient

    def start(self, bench) -> None:
        self.requests.command = CMD_START
        self.requests.experiment_id = self.experiment_id
        self.requests.mu_model_error = self.mu_model_error
        bench.friction1.scale = self.mu_physical_scale
        bench.friction2.scale = self.mu_physical_scale * self.clutch2_mu_rel
        if self.disk_temp_c is not None:
            bench.set_disk_temperature(1, self.disk_temp_c)
            bench.set_disk_temperature(2, self.disk_temp_c)

    def _track(self, t: float, fw: FirmwareView) -> None:
        if fw.valid and (not self.phases_seen or self.phases_seen[-1] != fw.phase):
            self.phases_seen.append(fw.phase)
            self.events.append((round(t, 4), "phase", PHASE_NAMES[fw.phase] if fw.phase < len(PHASE_NAMES) else fw.phase))

    def finish(self, t: float, success: bool, reason: str) -> None:
        if not self.finished:
            self.finished = True
            self.success = success
            self.reason = reason
            self.events.append((round(t, 4), "finish", reason))
            self.requests.command = CMD_STOP

    def update(self, t: float, bench, fw: FirmwareView) -> None:
        self._track(t, fw)
        if fw.valid and fw.phase == PH_FAULT and not self.finished:
            self.finish(t, False, f"firmware entered FAULT_SAFE (fault code {fw.fault_code})")
        if t > self.time_limit_s and not self.finished:
            self.finish(t, False, f"time limit {self.time_limit_s} s reached")

    def summary(self) -> dict:
        return {"scenario": self.name, "success": self.success, "reason": self.reason,
                "phases": [PHASE_NAMES[p] for p in self.phases_seen if p < len(PHASE_NAMES)],
                "shift_start_s": self.t_shift_start, "shift_end_s": self.t_shift_end,
                "events": self.events}


@dataclass
class IdleScenario(Scenario):
    """Nothing requested; runs for its time limit (bus and timeout checks)."""

    def update(self, t, bench, fw):
        self._track(t, fw)
        if t >= self.time_limit_s:
            self.finish(t, True, "idle run complete")


@dataclass
class LaunchExperiment(Scenario):
    """Sec 3.3.1 / 3.3.2: PS held at a speed, clutch-1 actuator force ramped by the firmware,
    vehicle held by the load module's brake."""
    ps_speed_rpm: float = 370.0
    ramp_rate: float = 250.0        # N/s of actuator force
    spin_up_s: float = 1.0
    ramp_s: float = 2.4

    def start(self, bench):
        super().start(bench)
        bench.brake_cmd = bench.params.road_load.brake_torque_max
        r = self.requests
        r.ps_speed_setpoint = self.ps_speed_rpm * RPM
        r.ramp_rate_n_per_s = self.ramp_rate

    def update(self, t, bench, fw):
        super().update(t, bench, fw)
        if not self.finished and t >= self.spin_up_s + self.ramp_s + 0.3:
            self.finish(t, fw.phase == PH_EXPERIMENT, "ramp complete" if fw.phase == PH_EXPERIMENT
                        else f"firmware not in EXPERIMENT phase (phase {fw.phase})")


@dataclass
class UpshiftScenario(Scenario):
    """Sec 3.3.3 / 3.4: launch in gear 1 with constant PS torque, up-shift 1->2 when the
    clutch-1 shaft reaches the shift speed; finished when gear 2 is engaged."""
    ps_torque_nm: float = 21.0
    shift_speed_rpm: float = 300.0
    inertia_phase_control: int = 1
    disturbance_observer: int = 0
    tieup_protocol: str = "paper"       # TIEUP_PROTOCOLS; sent only by the tie-up experiment
    _engaged2_since: float = math.nan

    def start(self, bench):
        super().start(bench)
        r = self.requests
        r.driver_torque_nm = self.ps_torque_nm
        r.ps_torque_setpoint = self.ps_torque_nm
        r.inertia_phase_control = self.inertia_phase_control
        r.disturbance_observer = self.disturbance_observer
        r.tieup_protocol = TIEUP_PROTOCOLS.index(self.tieup_protocol)
        r.request = REQ_LAUNCH
        r.target_gear = 1

    def update(self, t, bench, fw):
        super().update(t, bench, fw)
        if self.finished:
            return
        r = self.requests
        if r.request == REQ_LAUNCH and fw.valid and fw.phase == PH_ENGAGED and fw.gear == 1:
            r.request = REQ_DRIVE
            self.events.append((round(t, 4), "engaged gear 1", ""))
        if r.request == REQ_DRIVE and fw.gear == 1 and bench.i1 * bench.w_d >= self.shift_speed_rpm * RPM:
            r.request = REQ_UPSHIFT
            r.target_gear = 2
            self.t_shift_start = t
            self.events.append((round(t, 4), "upshift request", f"w_c1 = {bench.i1 * bench.w_d / RPM:.0f} rpm"))
        if r.request == REQ_UPSHIFT and fw.phase == PH_ENGAGED and fw.gear == 2:
            if math.isnan(self._engaged2_since):
                self._engaged2_since = t
                self.t_shift_end = t
            if t - self._engaged2_since >= self.settle_after_s:
                self.finish(t, True, "up-shift 1->2 completed")

    def summary(self) -> dict:
        """Base summary plus the settings this scenario sent to the firmware (what was run)."""
        out = super().summary()
        out["settings"] = {"ps_torque_Nm": self.ps_torque_nm, "shift_speed_rpm": self.shift_speed_rpm,
                           "mu_model_error": self.mu_model_error,
                           "inertia_phase_control": self.inertia_phase_control,
                           "disturbance_observer": self.disturbance_observer,
                           "mu_physical_scale": self.mu_physical_scale,
                           "disk_temp_start_C": self.disk_temp_c}
        if self.experiment_id == EXP_TIEUP:
            out["settings"]["tieup_protocol"] = self.tieup_protocol
        if self.clutch2_mu_rel != 1.0:
            out["settings"]["clutch2_mu_rel"] = self.clutch2_mu_rel
        return out


@dataclass
class DownshiftScenario(UpshiftScenario):
    """Power-on down-shift 2->1: the up-shift 1->2 of :class:`UpshiftScenario` (same launch and
    shift speed), ``pause_s`` in gear 2 under the same driver torque, then the driver asks for
    gear 1 with the torque still applied (a kick-down); finished ``settle_after_s`` after gear 1
    is engaged again. ``t_shift_start``/``t_shift_end`` are the down-shift's."""
    pause_s: float = 0.3
    _phase: str = "up"
    _up_done: float = math.nan
    _engaged1_since: float = math.nan

    def update(self, t, bench, fw):
        if self._phase == "up":
            super().update(t, bench, fw)
            if self.finished or math.isnan(self._engaged2_since) or t - self._engaged2_since < self.pause_s:
                return
            self._phase = "down"
            self._up_done = t
            r = self.requests
            r.request = REQ_DOWNSHIFT
            r.target_gear = 1
            self.t_shift_start = t
            self.t_shift_end = math.nan
            self.events.append((round(t, 4), "downshift request", f"w_c1 = {bench.i1 * bench.w_d / RPM:.0f} rpm"))
            return
        Scenario.update(self, t, bench, fw)
        if self.finished:
            return
        if fw.valid and fw.phase == PH_ENGAGED and fw.gear == 1:
            if math.isnan(self._engaged1_since):
                self._engaged1_since = t
                self.t_shift_end = t
            if t - self._engaged1_since >= self.settle_after_s:
                self.finish(t, True, "down-shift 2->1 completed")

    def summary(self) -> dict:
        out = super().summary()
        out["upshift_end_s"] = self._up_done
        return out


@dataclass
class DriveAwayScenario(Scenario):
    """Drive-away from rest with the engine-like power source (plant_sim.power_source): the
    source runs at idle in NEUTRAL with the brake released, then at ``pedal_at_s`` the driver
    selects drive (Request LAUNCH, gear 1) with ``pedal_torque_nm`` (0: creep). ``grade`` (rise
    over run) adds a road-grade torque m g sin(atan(grade)) r_w at the wheel (hill start).

    Finished with success ``settle_after_s`` after the firmware reports ENGAGED in gear 1 (the
    launch clutch locked up), or at ``time_limit_s`` for a creep that is still slipping with the
    vehicle moving forward; failed if the source stalls, the vehicle rolls back by more than
    ``rollback_limit_m`` (hill start: brake held until the pedal step) or does not move, or the firmware ends in FAULT_SAFE / aborts LAUNCH."""
    pedal_torque_nm: float = 30.0
    pedal_at_s: float = 0.5
    grade: float = 0.0
    rollback_limit_m: float = 0.05
    creep: bool = False
    _engaged_since: float = math.nan
    _x_m: float = 0.0
    _x_min_m: float = 0.0
    _launched: bool = False

    def start(self, bench):
        super().start(bench)
        p = bench.params
        if p.engine_like is None:
            raise ValueError(f"scenario {self.name!r} needs [engine_like_source] in {p.source}")
        from .power_source import EngineLikeSource
        bench.engine = EngineLikeSource(p.engine_like)
        bench.w_ps = p.engine_like.start_speed
        bench.T_ps = 0.0
        # on the flat the brake is off from the start; on a hill the driver holds it until the
        # pedal step (brake off and pedal together, no hill-hold assist)
        bench.brake_cmd = p.road_load.brake_torque_max if self.grade > 0.0 else 0.0
        dt = p.drivetrain
        theta = math.atan(self.grade)
        bench.T_grade = dt.vehicle_mass * 9.81 * math.sin(theta) * dt.wheel_radius
        r = self.requests
        r.request = REQ_NONE
        r.target_gear = 0
        r.driver_torque_nm = 0.0

    def update(self, t, bench, fw):
        super().update(t, bench, fw)
        self._x_m += bench.w_v * bench.params.drivetrain.wheel_radius * bench.tick_s
        if self._x_m < self._x_min_m:
            self._x_min_m = self._x_m
        if self.finished:
            return
        r = self.requests
        if not self._launched and t >= self.pedal_at_s and fw.valid and fw.phase == PH_NEUTRAL:
            self._launched = True
            r.request = REQ_LAUNCH
            r.target_gear = 1
            r.driver_torque_nm = self.pedal_torque_nm
            bench.brake_cmd = 0.0
            self.t_shift_start = t
            self.events.append((round(t, 4), "pedal", f"{self.pedal_torque_nm:g} Nm, brake off"))
        if bench.engine is not None and bench.engine.stalled:
            self.finish(t, False, f"power source stalled (below {bench.params.engine_like.stall_speed:g} rad/s)")
            return
        if -self._x_min_m > self.rollback_limit_m:
            self.finish(t, False, f"vehicle rolled back {-self._x_min_m:.3f} m (limit {self.rollback_limit_m:g} m)")
            return
        if self._launched and fw.valid and fw.phase == PH_NEUTRAL and t > self.t_shift_start + 0.1:
            self.finish(t, False, "firmware aborted LAUNCH (back in NEUTRAL)")
            return
        if self._launched and fw.valid and fw.phase == PH_ENGAGED and fw.gear == 1:
            if math.isnan(self._engaged_since):
                self._engaged_since = t
                self.t_shift_end = t
            if t - self._engaged_since >= self.settle_after_s:
                self.finish(t, True, "launch: clutch 1 locked up, gear 1 engaged")
        if self.creep and t >= self.time_limit_s - 0.01 and not self.finished:
            moving = bench.w_v > 0.0 and self._x_m > 0.0
            self.finish(t, moving, "creep: vehicle moving forward on the slipping clutch" if moving
                        else "creep: vehicle not moving")

    def summary(self) -> dict:
        out = super().summary()
        out["settings"] = {"pedal_torque_Nm": self.pedal_torque_nm, "grade": self.grade,
                           "mu_model_error": self.mu_model_error, "mu_physical_scale": self.mu_physical_scale,
                           "disk_temp_start_C": self.disk_temp_c}
        out["travel_m"] = self._x_m
        out["rollback_m"] = -self._x_min_m
        return out


@dataclass
class EndOfLineScenario(Scenario):
    """End-of-line calibration (tools/calibration/calibrate.py): the load module's brake locks the output,
    the tester on the TCU's place commands actuators and power source (torque or speed mode)
    over TCU_ACTUATOR_CMD. The tester reports TCU_STATUS.Phase = EXPERIMENT while its procedure
    runs and NEUTRAL when it is done; that ends the run."""
    _started: bool = False

    def start(self, bench):
        super().start(bench)
        bench.brake_cmd = bench.params.road_load.brake_torque_max

    def update(self, t, bench, fw):
        super().update(t, bench, fw)
        if self.finished or not fw.valid:
            return
        if fw.phase == PH_EXPERIMENT:
            self._started = True
        elif self._started and fw.phase == PH_NEUTRAL:
            self.finish(t, True, "end-of-line procedure complete")


SCENARIO_NAMES = ("idle", "launch-forward", "launch-backward", "upshift-validation", "downshift",
                  "tieup", "demo", "e2e", "endurance", "eol", "launch", "creep", "hill-start")
DRIVE_AWAY_SCENARIOS = ("launch", "creep", "hill-start")


# Facing temperature at the start of the paper's shift experiments (sec 3.3.3, 3.4). The paper
# states none; a dry DCT's clutches run at about 80-150 degC in normal driving (the clutch bell
# sits next to a ~80 degC transmission), and a shift starts from a clutch that has been working,
# not from the 40 degC bench ambient at which the end-of-line calibration measured the eq-34 mu
# table. We take the cool end of that band. `--disk-temp-c` overrides it.
SHIFT_DISK_TEMP_C = 80.0
DISK_TEMP_RANGE_C = (-40.0, 400.0)      # what the thermal model and BENCH_STATUS.C*_DiskTemp cover


# BENCH_SCENARIO_CTRL.MuModelError's DBC range (relative error of the firmware's model mu)
MU_MODEL_ERROR_RANGE = (-0.9, 0.9)
# factor on the bench's physical facing mu (nominal ~0.35, docs/facing_friction.md): 0.1 gives
# ~0.035 (an oil-contaminated facing), 3.0 ~1.05 (above any dry organic facing); outside that the
# friction model is used beyond anything it was built from
MU_SCALE_RANGE = (0.1, 3.0)
CLUTCH2_MU_REL_RANGE = (0.5, 2.0)       # facings that differ: clutch 2 over clutch 1
SHIFT_SCENARIOS = ("upshift-validation", "downshift", "tieup")


def make_scenario(name: str, *, mu_model_error: float | None = None,
                  mu_physical_scale: float = 1.0, disturbance_observer: bool = False,
                  tieup_protocol: str = "paper", disk_temp_c: float | None = None,
                  clutch2_mu_rel: float = 1.0) -> Scenario:
    """Scenario by name; unknown names raise ValueError listing the known ones.

    ``mu_model_error`` (relative, BENCH_SCENARIO_CTRL.MuModelError, every scenario): sent to the
    firmware, which applies it to its mu-based models; default 0, in the tie-up -0.4 (sec 3.4).
    ``mu_physical_scale``: factor on the bench's physical facing mu of both clutches (every
    scenario). Values outside MU_MODEL_ERROR_RANGE / MU_SCALE_RANGE raise ValueError naming them.
    ``tieup_protocol`` (tie-up only): "paper" (sec 3.4, default) or "legacy"; another value, or
    "legacy" for another scenario, raises ValueError naming it. ``disk_temp_c``: facing
    temperature of both clutches at the start [degC]; default SHIFT_DISK_TEMP_C for the shift
    experiments (SHIFT_SCENARIOS), bench ambient for the others. ``clutch2_mu_rel``: clutch 2's
    physical mu over clutch 1's (facings that differ; default 1: alike), within
    CLUTCH2_MU_REL_RANGE; clutch 2's mu scale times it must stay within MU_SCALE_RANGE."""
    if mu_model_error is not None:
        lo, hi = MU_MODEL_ERROR_RANGE
        if not (math.isfinite(mu_model_error) and lo <= mu_model_error <= hi):
            raise ValueError(f"mu_model_error {mu_model_error!r} outside the DBC range "
                             f"BENCH_SCENARIO_CTRL.MuModelError {lo:g}..{hi:g}")
    lo, hi = MU_SCALE_RANGE
    if not (math.isfinite(mu_physical_scale) and lo <= mu_physical_scale <= hi):
        raise ValueError(f"mu_physical_scale {mu_physical_scale!r} outside the physical range {lo:g}..{hi:g}")
    lo, hi = CLUTCH2_MU_REL_RANGE
    if not (math.isfinite(clutch2_mu_rel) and lo <= clutch2_mu_rel <= hi):
        raise ValueError(f"clutch2_mu_rel {clutch2_mu_rel!r} outside {lo:g}..{hi:g}")
    lo, hi = MU_SCALE_RANGE
    if not lo <= mu_physical_scale * clutch2_mu_rel <= hi:
        raise ValueError(f"clutch 2's mu scale {mu_physical_scale * clutch2_mu_rel:g} (mu_physical_scale "
                         f"{mu_physical_scale:g} x clutch2_mu_rel {clutch2_mu_rel:g}) outside the physical "
                         f"range {lo:g}..{hi:g}")
    sc = _make_scenario(name, mu_model_error, mu_physical_scale, disturbance_observer, tieup_protocol)
    sc.clutch2_mu_rel = float(clutch2_mu_rel)
    if mu_model_error is not None:
        sc.mu_model_error = float(mu_model_error)
    sc.mu_physical_scale = float(mu_physical_scale)
    if disk_temp_c is not None:
        lo, hi = DISK_TEMP_RANGE_C
        if not lo <= disk_temp_c <= hi:
            raise ValueError(f"disk_temp_c {disk_temp_c!r} degC outside {lo:g}..{hi:g} degC")
        sc.disk_temp_c = float(disk_temp_c)
    elif name in SHIFT_SCENARIOS:
        sc.disk_temp_c = SHIFT_DISK_TEMP_C
    return sc


def _make_scenario(name, mu_model_error, mu_physical_scale, disturbance_observer, tieup_protocol):
    if tieup_protocol not in TIEUP_PROTOCOLS:
        raise ValueError(f"tieup_protocol {tieup_protocol!r} unknown; known: {', '.join(TIEUP_PROTOCOLS)}")
    if tieup_protocol != "paper" and name != "tieup":
        raise ValueError(f"tieup_protocol {tieup_protocol!r} applies to scenario 'tieup' only, not {name!r}")
    if name == "idle":
        return IdleScenario("idle", EXP_NONE, 2.0)
    if name == "launch-forward":
        return LaunchExperiment("launch-forward", EXP_LAUNCH_FORWARD, 6.0, ps_speed_rpm=370.0)
    if name == "launch-backward":
        return LaunchExperiment("launch-backward", EXP_LAUNCH_BACKWARD, 6.0, ps_speed_rpm=-400.0)
    if name in ("upshift-validation", "demo", "e2e"):
        exp = {"upshift-validation": EXP_UPSHIFT_VALIDATION, "demo": EXP_DEMO, "e2e": EXP_DEMO}[name]
        return UpshiftScenario(name, exp, 12.0, settle_after_s=0.5 if name == "e2e" else 1.5,
                               disturbance_observer=int(disturbance_observer))
    if name == "downshift":
        # the firmware treats it as a normal drive (no experiment id of its own in the DBC)
        return DownshiftScenario("downshift", EXP_UPSHIFT_VALIDATION, 14.0, settle_after_s=1.0,
                                 disturbance_observer=int(disturbance_observer))
    if name == "tieup":
        # 3 s after gear 2: with the identified drive-line damping (c_d = 25, zeta 0.04) the
        # shuffle needs ~1.5-2 s to fall to 25 % of its peak; 1.5 s censored the settling time
        return UpshiftScenario("tieup", EXP_TIEUP, 12.0, inertia_phase_control=0, settle_after_s=3.0,
                               mu_model_error=-0.4 if mu_model_error is None else mu_model_error,
                               tieup_protocol=tieup_protocol)
    if name == "launch":                     # drive-away: pedal step from idle, flat road
        return DriveAwayScenario("launch", EXP_NONE, 8.0, pedal_torque_nm=30.0, settle_after_s=1.0)
    if name == "creep":                      # pedal 0, brake off: the clutch's creep torque alone
        return DriveAwayScenario("creep", EXP_NONE, 4.0, pedal_torque_nm=0.0, creep=True, settle_after_s=1.0)
    if name == "hill-start":                 # 8 % grade (4.6 deg): brake off and pedal together
        return DriveAwayScenario("hill-start", EXP_NONE, 8.0, pedal_torque_nm=40.0, grade=0.08,
                                 settle_after_s=1.0)
    if name == "eol":                        # end-of-line calibration tester (tools/calibration/calibrate.py)
        return EndOfLineScenario("eol", EXP_NONE, 600.0)
    if name == "endurance":                  # repeated up/down shifts (plant_sim/endurance_scenario.py)
        from .endurance_scenario import make_endurance_scenario
        return make_endurance_scenario()
    raise ValueError(f"unknown scenario {name!r}; known: {', '.join(SCENARIO_NAMES)}")
