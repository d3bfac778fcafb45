"""The firmware process loop: the TCU node on the bus, ticking every 0.5 ms.

Real time: ``RealTimeClock`` deadlines, drain the bus, tick, send; lateness and compute time go
into the deadline monitor (histograms, overruns; TCU_DIAG and the exit summary).
Lockstep: the tick is the plant's LOCKSTEP_PLANT_TICK; after sending this tick's frames the
firmware answers LOCKSTEP_TCU_DONE. Same application code in both.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

from brdct_common.can_node import CanNode, LockstepTimeout
from brdct_common.clock import DeadlineMonitor, RealTimeClock
from brdct_common.realtime import StallLog
from brdct_common.recording import SignalRecorder

from . import MODE as BUILD_MODE
from .application import TcuApplication
from .phases import ClutchRole, Phase
from .tick_state import LOG_COLUMN_NAMES, LOG_COLUMNS

SIGNAL_COLUMNS = LOG_COLUMN_NAMES     # firmware_signals.csv, one getter per column (tick_state.py)


@dataclass
class FirmwareConfig:
    clock: str = "lockstep"
    out_dir: Path | None = None
    lockstep_timeout_s: float = 10.0   # lockstep: the plant is gone when it is silent this long
    startup_timeout_s: float = 120.0   # ... except before its first tick (slow start-up in the VM)
    idle_exit_s: float = 5.0          # real time: exit when the bus has been silent this long
    record_signals: bool = True
    config_files: dict = field(default_factory=dict)   # role -> {"path", "sha256"} as loaded


class TcuProcess:
    def __init__(self, app: TcuApplication, node: CanNode, cfg: FirmwareConfig):
        self.app = app
        self.node = node
        self.cfg = cfg
        self.monitor = DeadlineMonitor(app.dt)
        # real time: ticks late enough for the plant to see a command timeout (1.5 ms DBC
        # timeout minus one period), with their monotonic start (brdct benchmark realtime)
        self.stalls = StallLog(threshold_s=0.0015 - app.dt)
        self.clock_t0_s = None
        self.events: list = []
        self.signals = None
        if cfg.out_dir is not None and cfg.record_signals:
            self.signals = SignalRecorder(Path(cfg.out_dir) / "firmware_signals.csv", SIGNAL_COLUMNS)
            # rows are formatted while the loop waits (lockstep: for the plant; real time: in the
            # slack after the tick), not inside the tick (brdct_common.recording)
            node.idle_work.append(self.signals.write_pending)
        cb = node.codebook
        self.c_cmd = cb["TCU_ACTUATOR_CMD"]
        self.c_status = cb["TCU_STATUS"]
        self.c_gear = cb["TCU_GEAR_CMD"]
        self.c_diag = cb["TCU_DIAG"]
        self._last_phase = -1
        self._last_fault = 0
        self._tpa_seen = 0
        self._released = False
        self.realtime_report = None
        self.diagnostics = None          # firmware_py.diagnostics.UdsServer (attach_diagnostics)
        self.xcp = None                  # firmware_py.xcp.XcpSlave (attach_xcp), second channel
        self._getters = tuple(g for _, g in LOG_COLUMNS)
        self._n_columns = len(self._getters)

    def _send(self, t: float, tick: int) -> None:
        node = self.node
        node.send(self.c_cmd, t)
        node.send(self.c_status, t)
        if tick % 20 == 0:
            node.send(self.c_gear, t)
            self.app.write_diag()
            node.send(self.c_diag, t)

    def _log(self, t: float, compute_s: float) -> None:
        a = self.app
        st = a.state
        p = st.pout
        if p.phase != self._last_phase:
            self.events.append({"t": round(t, 5), "tick": st.ticks, "event": "phase",
                                "phase": Phase(p.phase).name, "gear": p.gear,
                                "abort_reason": p.last_abort_reason})
            self._last_phase = p.phase
            if p.phase == Phase.TORQUE_PHASE:
                self._released = False
                tie = a.tieup_description()
                if tie is not None:        # what the firmware actually runs (analysis reads it)
                    self.events.append({"t": round(t, 5), "tick": st.ticks, "event": "tieup_protocol", **tie})
        if p.phase == Phase.TORQUE_PHASE and not self._released and p.offgoing != 0:
            role = p.clutch1_role if p.offgoing == 1 else p.clutch2_role
            if role == ClutchRole.RELEASE_OPEN_LOOP:
                self._released = True
                self.events.append({"t": round(t, 5), "tick": st.ticks, "event": "offgoing_release",
                                    "clutch": p.offgoing,
                                    "T_off_est_Nm": st.pin.T_c1_est if p.offgoing == 1 else st.pin.T_c2_est,
                                    "T_off_torque_balance_Nm": st.T_off_tb})
        if st.pin.fault_code != self._last_fault:
            self.events.append({"t": round(t, 5), "tick": st.ticks, "event": "fault",
                                "code": st.pin.fault_code, "flags": a.supervision.faults.flags})
            self._last_fault = st.pin.fault_code
        tpa = a.supervision.tpa.log
        while self._tpa_seen < len(tpa):          # touch-point adaptation steps, with their tick
            self.events.append({"t": round(t, 5), "tick": st.ticks, "event": "touch_point",
                                "entry": tpa[self._tpa_seen]})
            self._tpa_seen += 1
        if self.signals is None:
            return
        st.compute_us = compute_s * 1e6
        row = self.signals.row
        getters = self._getters
        for i in range(self._n_columns):
            row[i] = getters[i](st)
        self.signals.append(row)

    def _one_tick(self, t: float, tick: int, lateness: float) -> None:
        self._log(t, self._compute_tick(t, tick, lateness))

    def _compute_tick(self, t: float, tick: int, lateness: float) -> float:
        """The tick up to its frames (the lockstep loop answers then, and logs while the plant
        steps); returns its compute time [s] for :meth:`_log`."""
        t0 = time.perf_counter()
        self.node.rx.check_timeouts(t)
        self.app.tick(t)
        self._send(t, tick)
        if self.diagnostics is not None:
            self.diagnostics.tick()      # DTC status, at most one diagnostic frame (bounded)
        if self.xcp is not None:
            self.xcp.tick(tick)          # DAQ frames (at most MAX_ODTS), calibration page swap
        compute = time.perf_counter() - t0
        self.monitor.record(compute, lateness)
        st = self.app.state
        st.overruns = self.monitor.overruns
        if compute > st.compute_max_s:
            st.compute_max_s = compute
        if lateness > st.lateness_max_s:
            st.lateness_max_s = lateness
        return compute

    def run(self) -> dict:
        cfg = self.cfg
        node = self.node
        dt = self.app.dt
        error = None
        end_reason = ""
        ticks = 0
        t_wall0 = time.monotonic()
        try:
            if cfg.clock == "lockstep":
                expected = 0
                while True:
                    node.wait_plant_tick(expected, expected * dt, cfg.startup_timeout_s if expected == 0
                                         else cfg.lockstep_timeout_s)
                    if node.stop_requested:
                        end_reason = "plant requested stop"
                        break
                    tick = node.last_plant_tick
                    t = tick * dt
                    compute = self._compute_tick(t, tick, 0.0)
                    node.send_tcu_done(tick, t)
                    # the log reads only this tick's state: written while the plant steps,
                    # off the round trip (same row, same events)
                    self._log(t, compute)
                    expected = tick + 1
                    ticks += 1
            else:
                clock = RealTimeClock(dt)
                self.clock_t0_s = clock.t0        # perf_counter at t = 0: event times -> host time
                stalls = self.stalls
                perf = time.perf_counter
                last_rx = time.monotonic()
                seen = False
                while True:
                    lateness = clock.wait()
                    stalls.note(perf(), lateness)
                    t = clock.now()
                    if node.drain(t) > 0:
                        last_rx = time.monotonic()
                        seen = True
                    if node.stop_requested:
                        end_reason = "plant requested stop"
                        break
                    if time.monotonic() - last_rx > cfg.idle_exit_s and (seen or ticks * dt > 30.0):
                        end_reason = f"bus silent for {cfg.idle_exit_s} s"
                        break
                    self._one_tick(t, clock.tick, lateness)
                    node.run_idle_work()          # recording writes in the slack before the deadline
                    ticks += 1
        except LockstepTimeout as exc:
            error = str(exc)
        except KeyboardInterrupt as exc:
            error = f"interrupted ({exc})"
        finally:
            if self.signals is not None:
                self.signals.close()
            self._write_summary(ticks, error, end_reason, time.monotonic() - t_wall0)
        return self.summary

    def _write_summary(self, ticks: int, error, end_reason: str, wall: float) -> None:
        a = self.app
        rx = self.node.rx
        self.summary = {
            "variant": a.variant, "clock": self.cfg.clock, "ticks": ticks, "wall_time_s": wall,
            # which build of the tick ran: "pure" or "compiled" (BRDCT_COMPILED=1, brdct compile)
            "build": BUILD_MODE,
            "end_reason": end_reason, "error": error,
            "final_phase": Phase(a.state.pout.phase).name, "final_gear": a.state.pout.gear,
            "shift_count": a.state.pout.shift_count, "abort_count": a.state.pout.abort_count,
            "fault_code": a.state.pin.fault_code, "fault_latched": a.supervision.faults.latched,
            "fault_flags": a.supervision.faults.flags,
            "deadline": self.monitor.summary(),
            "clock_t0_perf_s": self.clock_t0_s,
            "stalls": self.stalls.summary(),
            "lockstep_spin": self.node.spin.summary(),
            # receive gaps past the message timeout (host monotonic start; input-timeout attribution)
            "rx_gaps": rx.gap_summary(),
            "rx": {"accepted": rx.accepted, "lost": rx.lost, "repeated": rx.repeated,
                   "out_of_order": rx.out_of_order, "crc_error": rx.crc_error,
                   "bad_length": rx.bad_length, "out_of_range": rx.out_of_range,
                   "unknown_id": rx.unknown_id, "stale": rx.stale},
            "tx": {"frames": self.node.tx_frames, "errors": self.node.tx_errors,
                   "last_error": self.node.last_tx_error},
            "codec_clamps": {c.name: c.clamp_count for c in self.node.codebook.tx if c.clamp_count},
            "realtime": self.realtime_report.lines() if self.realtime_report is not None else [],
            "events": self.events,
            "config_files": self.cfg.config_files,
        }
        if self.cfg.out_dir is not None:
            out = Path(self.cfg.out_dir)
            (out / "firmware_summary.json").write_text(json.dumps(self.summary, indent=2, default=str))
            with (out / "firmware_events.jsonl").open("w") as fh:
                for ev in self.events:
                    fh.write(json.dumps(ev) + "\n")
