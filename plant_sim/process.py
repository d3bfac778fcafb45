"""The bench process: the plant model behind the DBC's BENCH node.

Per 0.5 ms tick: sample sensors -> send BENCH_SENSORS (and the 10/100 ms frames) -> in lockstep
announce the tick and wait for the firmware's LOCKSTEP_TCU_DONE -> take the firmware's commands
(receive supervision: hold the last command, retract both actuators after the command timeout)
-> step the physics. The plant records all bus traffic (it is the bench's logger) and its own
ground truth, and never dies on bus input: bad frames are counted and shown on BENCH_STATUS.
"""
from __future__ import annotations

import json
import math
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from brdct_common.can_node import CanNode, LockstepTimeout
from brdct_common.clock import DeadlineMonitor, LockstepClock, RealTimeClock
from brdct_common.realtime import StallLog
from brdct_common.recording import SignalRecorder

from . import MODE as PLANT_BUILD
from .bench import ACT_CURRENT, ACT_HOLD, ACT_RETRACT, Bench, PS_OFF, PS_SPEED, PS_TORQUE
from .clutch_capacity import capacities_into
from .scenarios import FirmwareView, Scenario
from .sensors import BenchSensors

TRUTH_COLUMNS = ("time_s", "w_ps", "w_c1", "w_c2", "w_v", "T_ps", "T_c1", "T_c2", "T_d", "T_v",
                 "N1", "N2", "mu1", "mu2", "x1", "x2", "F1_true", "F2_true", "F1_meas", "F2_meas",
                 "temp1", "temp2", "stuck1", "stuck2", "i1_cmd", "i2_cmd", "fw_phase", "fw_gear",
                 "T1_est_mufree", "T2_est_mufree", "T1_est_conv", "T2_est_conv", "mu1_est", "mu2_est",
                 "fw_fault", "temp1_surface", "temp2_surface", "temp1_bulk", "temp2_bulk",
                 # max transmissible torque per direction at the present actuator force (Fig 6,
                 # plant_sim.clutch_capacity); cap*_clamp = mu_s R_c N
                 "cap1_pos", "cap1_neg", "cap1_clamp", "cap2_pos", "cap2_neg", "cap2_clamp")
# temp1/temp2 (and BENCH_STATUS C1/C2_DiskTemp) are the facing SURFACE temperatures [degC], what
# the facing mu sees; *_surface repeat them under an explicit name, *_bulk are the plate bodies.

PLANT_IDLE, PLANT_RUNNING, PLANT_FINISHED, PLANT_FAULT, PLANT_STOPPING = range(5)


@dataclass
class PlantConfig:
    clock: str = "lockstep"            # "lockstep" | "realtime"
    lockstep_timeout_s: float = 10.0   # wall time to wait for the firmware each tick
    startup_timeout_s: float = 30.0    # wall time for the firmware's first answer
    out_dir: Path | None = None
    record_truth: bool = True
    max_ticks: int | None = None


class PlantProcess:
    """Runs one scenario on one bench over one CAN node."""

    def __init__(self, bench: Bench, scenario: Scenario, node: CanNode, config: PlantConfig):
        self.bench = bench
        self.sensors = BenchSensors(bench.params.sensors, bench.params.actuator.screw_lead)
        self.scenario = scenario
        self.node = node
        self.cfg = config
        self.mode = PLANT_IDLE
        self.fw = FirmwareView()
        self.clamped = 0
        self.cmd_timeouts = 0
        self._retracted = False
        self.monitor = DeadlineMonitor(bench.tick_s)
        cb = node.codebook
        self.c_sens = cb["BENCH_SENSORS"]
        self.c_status = cb["BENCH_STATUS"]
        self.c_req = cb["BENCH_DRIVER_REQUEST"]
        self.c_ctrl = cb["BENCH_SCENARIO_CTRL"]
        self.c_cmd = cb["TCU_ACTUATOR_CMD"]
        self.c_fw = cb["TCU_STATUS"]
        rx = node.rx
        self.s_cmd = rx.state("TCU_ACTUATOR_CMD")
        self.s_fw = rx.state("TCU_STATUS")
        self.s_gear = rx.state("TCU_GEAR_CMD")
        self.c_gear = cb["TCU_GEAR_CMD"]
        ix = self.c_sens.index
        self.ix_sens = [ix(n) for n in (
            "Shaft1_EngagedGear", "Shaft2_EngagedGear", "Tick", "C1_EncoderCount", "C2_EncoderCount",
            "C1_ActuatorForce", "C2_ActuatorForce", "PS_Speed", "Clutch1Shaft_Speed",
            "Clutch2Shaft_Speed", "Wheel_Speed", "VT_PowerSource", "VT_Clutch1", "VT_Clutch2",
            "VT_DriveShaft")]
        ic = self.c_cmd.index
        self.ix_cmd = [ic(n) for n in ("C1_Mode", "C2_Mode", "C1_MotorCurrentCmd", "C2_MotorCurrentCmd",
                                       "PS_Mode", "PS_TorqueCmd", "PS_SpeedCmd")]
        ifw = self.c_fw.index
        self.ix_fw = [ifw(n) for n in ("Phase", "Gear", "TargetGear", "FaultCode", "C1_TorqueEstMuFree",
                                       "C2_TorqueEstMuFree", "C1_TorqueEstConv", "C2_TorqueEstConv",
                                       "C1_MuEst", "C2_MuEst")]
        self.ix_gear = (self.c_gear.index("Shaft1_Preselect"), self.c_gear.index("Shaft2_Preselect"))
        self._t_c0 = 0.0
        # time of a truth row whose state part is still to record
        self._deferred_t: float | None = None
        self.t_wall0 = 0.0
        self.truth: SignalRecorder | None = None
        if config.out_dir is not None and config.record_truth:
            truth = SignalRecorder(Path(config.out_dir) / "plant_truth.csv", TRUTH_COLUMNS)
            self.truth = truth
            node.idle_work.append(truth.write_pending)   # rows formatted in the slack
        self.gear_rejects = 0
        self.lockstep_wait_s = 0.0     # wall time waiting for the firmware's answer (lockstep run)
        # real time: ticks late enough for the firmware to see its inputs time out (1.5 ms DBC
        # timeout minus one period), with their monotonic start (brdct benchmark realtime)
        self.stalls = StallLog(threshold_s=0.0015 - bench.tick_s)
        # fault injection (issue 6): a scenario may carry a plant_sim.fault_injection.FaultSchedule
        self.fault_schedule = getattr(scenario, "fault_schedule", None)

    # ------------------------------------------------------------------------------------
    def _send_periodic(self, tick: int, t: float) -> None:
        s = self.sensors
        b = self.bench
        v = self.c_sens.values
        ix = self.ix_sens
        dtp = b.params.drivetrain
        v[ix[0]] = float(dtp.shaft1_gear)
        v[ix[1]] = float(dtp.shaft2_gear)
        v[ix[2]] = float(tick)
        v[ix[3]] = float(s.encoder[0])
        v[ix[4]] = float(s.encoder[1])
        v[ix[5]] = s.force[0]
        v[ix[6]] = s.force[1]
        v[ix[7]] = s.w_ps
        v[ix[8]] = s.w_c1
        v[ix[9]] = s.w_c2
        v[ix[10]] = s.w_wheel
        v[ix[11]] = s.T_ps
        v[ix[12]] = s.T_c1
        v[ix[13]] = s.T_c2
        v[ix[14]] = s.T_d
        self.node.send(self.c_sens, t)
        if tick % 20 == 0:                        # 10 ms frames
            r = self.scenario.requests
            q = self.c_req.values
            q[self.c_req.index("Request")] = float(r.request)
            q[self.c_req.index("TargetGear")] = float(r.target_gear)
            q[self.c_req.index("DriverTorqueDemand")] = r.driver_torque_nm
            self.node.send(self.c_req, t)
            st = self.c_status.values
            rx = self.node.rx
            rejected = rx.crc_error + rx.bad_length + rx.out_of_range + rx.unknown_id \
                + rx.repeated + rx.out_of_order + self.gear_rejects
            st[self.c_status.index("PlantMode")] = float(self.mode)
            st[self.c_status.index("PlantFlags")] = float(b.flags | (8 if s.force_saturated else 0)
                                                          | (16 if s.torque_saturated else 0))
            st[self.c_status.index("ScenarioId")] = float(self.scenario.experiment_id)
            st[self.c_status.index("RejectedFrames")] = float(min(rejected, 65535))
            st[self.c_status.index("ClampedValues")] = float(min(self.clamped, 65535))
            st[self.c_status.index("CmdTimeouts")] = float(min(self.cmd_timeouts, 65535))
            st[self.c_status.index("C1_DiskTemp")] = b.temp1
            st[self.c_status.index("C2_DiskTemp")] = b.temp2
            st[self.c_status.index("PS_TorqueActual")] = b.T_ps
            self.node.send(self.c_status, t)
        if tick % 200 == 0:                       # 100 ms frame
            r = self.scenario.requests
            c = self.c_ctrl
            cv = c.values
            cv[c.index("Command")] = float(r.command)
            cv[c.index("ExperimentId")] = float(r.experiment_id)
            cv[c.index("InertiaPhaseControl")] = float(r.inertia_phase_control)
            cv[c.index("DisturbanceObserver")] = float(r.disturbance_observer)
            cv[c.index("MuModelError")] = r.mu_model_error
            cv[c.index("ActuatorRampRate")] = r.ramp_rate_n_per_s
            cv[c.index("PS_SpeedSetpoint")] = r.ps_speed_setpoint
            cv[c.index("PS_TorqueSetpoint")] = r.ps_torque_setpoint
            cv[c.index("TieupProtocol")] = float(r.tieup_protocol)
            self.node.send(c, t)

    def _clamp(self, value: float, lim: float) -> float:
        if value > lim:
            self.clamped += 1
            return lim
        if value < -lim:
            self.clamped += 1
            return -lim
        return value

    def _apply_commands(self) -> None:
        b = self.bench
        if not self.s_cmd.valid:
            if self.s_cmd.accepted > 0 and not self._retracted:
                # hold-last-command window is the DBC timeout (3 cycles); after it: retract
                self.cmd_timeouts += 1
                self._retracted = True
                b.retract_all()
            elif self.s_cmd.accepted == 0:
                b.retract_all()
            return
        self._retracted = False
        b.flags &= ~4
        v = self.c_cmd.values
        ix = self.ix_cmd
        lim = b.params.actuator.current_limit
        mode = int(v[ix[0]])
        b.set_actuator(1, mode if mode == ACT_RETRACT or mode == ACT_CURRENT or mode == ACT_HOLD else ACT_RETRACT,
                       self._clamp(v[ix[2]], lim))
        mode = int(v[ix[1]])
        b.set_actuator(2, mode if mode == ACT_RETRACT or mode == ACT_CURRENT or mode == ACT_HOLD else ACT_RETRACT,
                       self._clamp(v[ix[3]], lim))
        ps = b.params.power_source
        mode = int(v[ix[4]])
        b.set_power_source(mode if mode == PS_OFF or mode == PS_TORQUE or mode == PS_SPEED else PS_OFF,
                           self._clamp(v[ix[5]], ps.torque_limit), self._clamp(v[ix[6]], ps.speed_limit))

    def _check_gear_commands(self) -> None:
        """The bench's gears are fixed (sec 3.1): a pre-select of another gear is rejected."""
        if self.s_gear.valid:
            g = self.c_gear.values
            want1 = int(g[self.ix_gear[0]])
            want2 = int(g[self.ix_gear[1]])
            dtp = self.bench.params.drivetrain
            if (want1 != 0 and want1 != dtp.shaft1_gear) or (want2 != 0 and want2 != dtp.shaft2_gear):
                self.gear_rejects += 1

    def _update_fw_view(self) -> None:
        fw = self.fw
        fw.valid = self.s_fw.valid
        if fw.valid:
            v = self.c_fw.values
            fw.phase = int(v[self.ix_fw[0]])
            fw.gear = int(v[self.ix_fw[1]])
            fw.target_gear = int(v[self.ix_fw[2]])
            fw.fault_code = int(v[self.ix_fw[3]])

    def _record(self, t: float) -> None:
        if self.truth is None:
            return
        self._record_sensors()
        self._record_state(t)

    def _record_sensors(self) -> None:
        """The truth row's sensor columns: this tick's samples (begin_tick), which the next
        begin_tick overwrites."""
        s = self.sensors
        truth = self.truth
        assert truth is not None      # the callers check (only a recording plant records)
        r = truth.row
        f_true = s.force_true
        lev = self.bench.pack.p.force_sensor_lever
        r[16] = f_true[0] * lev
        r[17] = f_true[1] * lev
        r[18] = s.force[0]
        r[19] = s.force[1]

    def _record_state(self, t: float) -> None:
        """The rest of the truth row (bench state after the step, the firmware's last status)
        and the append. Valid until the next step / the next drain of the firmware's frames."""
        truth = self.truth
        assert truth is not None      # the callers check (only a recording plant records)
        b = self.bench
        r = truth.row          # C doubles, TRUTH_COLUMNS order; filled in place (no tuple per tick)
        fv = self.c_fw.values
        ixf = self.ix_fw
        f_true_1 = r[16]
        f_true_2 = r[17]
        act1 = b.act1
        act2 = b.act2
        r[0] = t
        r[1] = b.w_ps
        r[2] = b.i1 * b.w_d
        r[3] = b.i2 * b.w_d
        r[4] = b.w_v
        r[5] = b.T_ps
        r[6] = b.T_c1
        r[7] = b.T_c2
        r[8] = b.T_d
        r[9] = b.T_v
        r[10] = b.N1
        r[11] = b.N2
        r[12] = b.mu1
        r[13] = b.mu2
        r[14] = act1.x
        r[15] = act2.x
        r[20] = b.temp1
        r[21] = b.temp2
        r[22] = 1.0 if b.stuck1 else 0.0
        r[23] = 1.0 if b.stuck2 else 0.0
        r[24] = act1.current_cmd
        r[25] = act2.current_cmd
        r[26] = fv[ixf[0]]
        r[27] = fv[ixf[1]]
        r[28] = fv[ixf[4]]
        r[29] = fv[ixf[5]]
        r[30] = fv[ixf[6]]
        r[31] = fv[ixf[7]]
        r[32] = fv[ixf[8]]
        r[33] = fv[ixf[9]]
        r[34] = fv[ixf[3]]
        r[35] = b.thermal1.T_s
        r[36] = b.thermal2.T_s
        r[37] = b.thermal1.T_b
        r[38] = b.thermal2.T_b
        capacities_into(r, 39, b.pack, act1.x, f_true_1, b.N1, b.friction1.static(b.temp1, b.N1))
        capacities_into(r, 42, b.pack, act2.x, f_true_2, b.N2, b.friction2.static(b.temp2, b.N2))
        truth.append(r)

    # ------------------------------------------------------------------------------------
    def begin_tick(self, tick: int) -> bool:
        """First half of a tick: sample sensors, send this tick's frames. Returns True when the
        scenario has finished (the caller then stops after announcing it)."""
        t = self.bench.t
        if self.cfg.max_ticks is not None and tick >= self.cfg.max_ticks:
            self.scenario.finish(t, False, f"max ticks {self.cfg.max_ticks} reached")
        self._t_c0 = time.perf_counter()
        self.sensors.sample(self.bench)
        self._send_periodic(tick, t)
        return self.scenario.finished

    def end_tick(self, tick: int, lateness_s: float = 0.0, defer_record: bool = False) -> None:
        """Second half: take the firmware's commands and advance the physics by one tick.
        ``defer_record``: leave the truth row's state part to :meth:`record_deferred`, which
        the caller runs after the next tick's frames are out (lockstep: while the firmware
        computes), before it drains the firmware's next answer; the row is the same."""
        b = self.bench
        t = b.t
        self.node.rx.check_timeouts(t)
        self._apply_commands()
        self._check_gear_commands()
        self._update_fw_view()
        if self.fault_schedule is not None:
            self.fault_schedule.update(t, b, self.sensors, self.fw)
        self.scenario.update(t, b, self.fw)
        b.step()
        if defer_record and self.truth is not None:
            self._record_sensors()
            self._deferred_t = t
        else:
            self._record(t)
        self.monitor.record(time.perf_counter() - self._t_c0, lateness_s)

    def record_deferred(self) -> None:
        """The truth row end_tick(defer_record=True) left, if any (see there)."""
        t = self._deferred_t
        if t is not None:
            self._deferred_t = None
            self._record_state(t)

    def run(self, progress: Callable[[float, Scenario], object] | None = None) -> dict:
        """Run the scenario to its end; returns a summary dict. Always flushes recordings."""
        lockstep = self.cfg.clock == "lockstep"
        clock = LockstepClock(self.bench.tick_s) if lockstep else RealTimeClock(self.bench.tick_s)
        node = self.node
        b = self.bench
        self.start()
        t_wall0 = time.monotonic()
        tick = 0
        error = None
        perf = time.perf_counter
        self.lockstep_wait_s = 0.0
        try:
            while True:
                t = b.t
                stop = self.begin_tick(tick)
                w0 = perf()
                if lockstep or stop:          # lockstep frames never load the real-time bus
                    node.send_plant_tick(tick, t, stop)
                # last tick's truth row, while the firmware computes this one (lockstep): off
                # the round trip; before the wait drains the firmware's new status frame
                self.record_deferred()
                if stop:
                    break
                if lockstep:
                    if tick == 0:
                        self._wait_first_answer(t)
                    else:
                        node.wait_tcu_done(tick, t, self.cfg.lockstep_timeout_s)
                        # from the hand-over (the send may already run the firmware when both
                        # processes share a CPU) to its answer
                        self.lockstep_wait_s += perf() - w0
                else:
                    node.drain(t)
                self.end_tick(tick, 0.0 if lockstep else clock.last_lateness_s, defer_record=lockstep)
                tick += 1
                if progress is not None and tick % 200 == 0:
                    progress(t, self.scenario)
                if not lockstep:
                    node.run_idle_work()      # recording writes in the slack before the deadline
                    clock.wait()
                    self.stalls.note(perf(), clock.last_lateness_s)
        except Exception as exc:  # reported in the summary, recordings still flushed below
            error = f"{type(exc).__name__}: {exc}"
            traceback.print_exc()
            self.scenario.finish(b.t, False, error)
            self.mode = PLANT_FAULT
        finally:
            if self.truth is not None:
                self.record_deferred()        # an error between end_tick and the next send
                self.truth.close()
        return self.finish(tick, error, time.monotonic() - t_wall0)

    def _wait_first_answer(self, t: float) -> None:
        """The firmware may attach to the bus after our first tick announcement: repeat the
        announcement (only the lockstep frame, never the data frames) until it answers."""
        deadline = time.monotonic() + self.cfg.startup_timeout_s
        while True:
            try:
                self.node.wait_tcu_done(0, t, 0.25)
                return
            except LockstepTimeout:
                if time.monotonic() > deadline:
                    raise LockstepTimeout(f"BENCH: the firmware did not answer within "
                                          f"{self.cfg.startup_timeout_s:.0f} s of start-up") from None
                self.node.send_plant_tick(0, t, False)

    def start(self) -> None:
        self.scenario.start(self.bench)
        self.mode = PLANT_RUNNING

    def finish(self, tick: int, error: str | None, wall: float) -> dict:
        """Summary of the run (also written to plant_summary.json)."""
        b = self.bench
        node = self.node
        if self.truth is not None:
            self.truth.close()
        self.mode = PLANT_FINISHED if error is None else PLANT_FAULT
        rx = node.rx
        # the bus's recorder and the bench's variation are optional, of any class (a bus
        # without a recorder, a bench without a variation): read untyped
        recorder: Any = getattr(node.bus, "recorder", None)
        variation: Any = b.params.variation
        summary = self.scenario.summary()
        summary.update({
            "variant": b.variant, "clock": self.cfg.clock, "sim_time_s": b.t, "ticks": tick,
            "wall_time_s": wall, "speed_vs_realtime": b.t / wall if wall > 0 else math.inf,
            "build": PLANT_BUILD,       # "pure" or "compiled" physics step (BRDCT_COMPILED=1)
            # lockstep: the wall time spent waiting for the firmware (its tick, both bus hops and
            # the plant's deferred recording writes, which run at the start of the wait)
            "lockstep_wait_s": self.lockstep_wait_s,
            "lockstep_spin": node.spin.summary(),
            "error": error,
            # CAN log timestamps are this Unix time + simulated time (brdct_common.recording)
            "can_log_time_origin_unix_s": getattr(recorder, "time_offset_s", None),
            "can_recorder": recorder.stats() if hasattr(recorder, "stats") else None,
            "plant_rx": {"accepted": rx.accepted, "lost": rx.lost, "repeated": rx.repeated,
                         "out_of_order": rx.out_of_order, "crc_error": rx.crc_error,
                         "bad_length": rx.bad_length, "out_of_range": rx.out_of_range,
                         "unknown_id": rx.unknown_id, "stale": rx.stale},
            "plant_clamped": self.clamped, "plant_cmd_timeouts": self.cmd_timeouts,
            "plant_flags": b.flags, "self_lock_events": b.self_lock_events,
            "plant_tick_compute": self.monitor.summary(),
            "plant_stalls": self.stalls.summary(),
            "plant_rx_gaps": rx.gap_summary(),
            "params_source": b.params.source, "params_sha256": b.params.sha256,
            "bench_variation": variation.as_dict() if variation is not None else None,
        })
        if self.cfg.out_dir is not None:
            (Path(self.cfg.out_dir) / "plant_summary.json").write_text(json.dumps(summary, indent=2, default=str))
        return summary
