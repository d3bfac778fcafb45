"""The end-of-line tester's CAN session: it takes the TCU's place on the bench bus.

The tester is one lockstep peer, exactly like the firmware node (firmware_py/process.py): the
bench announces a tick (LOCKSTEP_PLANT_TICK), the tester reads BENCH_SENSORS, sends its
TCU_ACTUATOR_CMD and TCU_STATUS (E2E-protected by brdct_common's codecs) and answers
LOCKSTEP_TCU_DONE. It uses only what the DBC gives the TCU (encoder counts, actuator force
sensors, speeds) plus the two BENCH_STATUS signals the DBC addresses to the bench's LOGGER
(disk temperature, PS torque actual): an EOL rig is the bench's logger too. They are recorded
for the provenance only; no identified value is computed from them.

Launch: like tools/run/launcher.py, ``python -m plant_sim --scenario eol`` in lockstep on a
fresh brdct_unix channel (or vcan). ``attach=True`` skips the launch (a bench already on the bus).
A bench that never answers, or a plant process that exits, raises :class:`BenchNotResponding`.
"""
from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from brdct_common.can_node import CanNode, LockstepTimeout
from brdct_common.provenance import file_record
from brdct_common.transport import open_bus
from brdct_common.generated.dbc_values import ActuatorDriverMode, Phase, PsMode

# DBC value tables (TCU_ACTUATOR_CMD.Cx_Mode / PS_Mode, TCU_STATUS.Phase), generated from the DBC
ACT_RETRACT, ACT_CURRENT, ACT_HOLD = (int(ActuatorDriverMode.RETRACT), int(ActuatorDriverMode.CURRENT),
                                      int(ActuatorDriverMode.HOLD))
PS_OFF, PS_TORQUE, PS_SPEED = int(PsMode.OFF), int(PsMode.TORQUE), int(PsMode.SPEED)
PHASE_NEUTRAL, PHASE_EXPERIMENT = int(Phase.NEUTRAL), int(Phase.EXPERIMENT)


class BenchNotResponding(RuntimeError):
    """The bench did not answer in time, or its process exited."""


@dataclass
class Measurement:
    """The tester's view of one tick (SI units)."""
    tick: int = -1
    t: float = 0.0
    count1: int = 0
    count2: int = 0
    force1_N: float = 0.0
    force2_N: float = 0.0
    w_ps: float = 0.0
    w_c1: float = 0.0
    w_c2: float = 0.0
    disk_temp1_C: float = float("nan")   # BENCH_STATUS (LOGGER signal, provenance only)
    disk_temp2_C: float = float("nan")
    ps_torque_actual_Nm: float = float("nan")


@dataclass
class Command:
    """What the tester sends this tick (TCU_ACTUATOR_CMD)."""
    mode1: int = ACT_RETRACT
    mode2: int = ACT_RETRACT
    current1_A: float = 0.0
    current2_A: float = 0.0
    ps_mode: int = PS_OFF
    ps_torque_Nm: float = 0.0
    ps_speed_rad_s: float = 0.0


class EolSession:
    """One lockstep session with the bench. Use as a context manager; call :meth:`step` once
    per 0.5 ms tick after setting :attr:`cmd`; read :attr:`meas`."""

    def __init__(self, variant: str, *, bus: str = "auto", channel: str | None = None,
                 params: str | Path | None = None, attach: bool = False,
                 peer_timeout_s: float = 10.0, startup_timeout_s: float = 60.0):
        from tools.run.launcher import resolve_bus
        self.variant = variant
        self.iface, self.channel = resolve_bus(bus, channel)
        self.params = Path(params) if params else None
        self.attach = attach
        self.peer_timeout_s = peer_timeout_s
        self.startup_timeout_s = startup_timeout_s
        self.cmd = Command()
        self.meas = Measurement()
        self.phase = PHASE_EXPERIMENT
        self.proc: subprocess.Popen | None = None
        self.node: CanNode | None = None
        self.dt = 0.0005
        self.rx_rejected = 0
        self.bench_params_sha256 = ""
        self.bench_params_file = ""

    # ------------------------------------------------------------------------------------
    def __enter__(self) -> "EolSession":
        self.node = CanNode(open_bus(self.iface, self.channel), "TCU")
        self.node.virtual_time = True
        cb = self.node.codebook
        self.c_cmd = cb["TCU_ACTUATOR_CMD"]
        self.c_status = cb["TCU_STATUS"]
        self.s_sens = self.node.rx.state("BENCH_SENSORS")
        self.s_bstat = self.node.rx.state("BENCH_STATUS")
        ix = self.s_sens.codec.index
        self._ix_sens = [ix(n) for n in ("Tick", "C1_EncoderCount", "C2_EncoderCount", "C1_ActuatorForce",
                                         "C2_ActuatorForce", "PS_Speed", "Clutch1Shaft_Speed",
                                         "Clutch2Shaft_Speed")]
        ib = self.s_bstat.codec.index
        self._ix_bstat = [ib(n) for n in ("C1_DiskTemp", "C2_DiskTemp", "PS_TorqueActual")]
        ic = self.c_cmd.index
        self._ix_cmd = [ic(n) for n in ("C1_Mode", "C2_Mode", "C1_MotorCurrentCmd", "C2_MotorCurrentCmd",
                                        "PS_Mode", "PS_TorqueCmd", "PS_SpeedCmd", "TickEcho")]
        self._ix_phase = self.c_status.index("Phase")
        if not self.attach:
            self._launch()
        try:
            self._wait_tick(0, self.startup_timeout_s)
        except BaseException:
            self.close()
            raise
        return self

    def _launch(self) -> None:
        from plant_sim.params import VARIANT_FILES   # the file name only: the tester never parses it
        pfile = self.params or VARIANT_FILES[self.variant]
        self.bench_params_file = str(pfile)
        self.bench_params_sha256 = file_record(pfile)["sha256"] if Path(pfile).exists() else ""
        cmd = [sys.executable, "-m", "plant_sim", "--bus", self.iface, "--channel", self.channel,
               "--clock", "lockstep", "--variant", self.variant, "--scenario", "eol", "--quiet",
               "--peer-timeout", str(self.peer_timeout_s), "--params", str(pfile)]
        self.proc = subprocess.Popen(cmd, env=dict(os.environ, PYTHONUNBUFFERED="1"),
                                     stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)

    def _wait_tick(self, tick: int, timeout_s: float) -> None:
        """Wait for LOCKSTEP_PLANT_TICK >= tick, checking every 0.2 s that the plant still lives."""
        node = self.node
        waited = 0.0
        while True:
            try:
                node.wait_plant_tick(tick, tick * self.dt, 0.2)
                break
            except LockstepTimeout:
                waited += 0.2
                if self.proc is not None and self.proc.poll() is not None:
                    err = (self.proc.stderr.read() if self.proc.stderr else "").strip().splitlines()
                    raise BenchNotResponding(
                        f"bench process exited with code {self.proc.returncode} "
                        f"(before tick {tick}): {err[-1] if err else 'no output'}") from None
                if waited >= timeout_s:
                    raise BenchNotResponding(
                        f"no bench on {self.iface}:{self.channel}: no LOCKSTEP_PLANT_TICK {tick} "
                        f"within {timeout_s:.1f} s") from None
        if node.stop_requested and tick > 0:
            raise BenchNotResponding(f"bench stopped the run at tick {node.last_plant_tick} "
                                     f"before the procedure ended")
        self._read(node.last_plant_tick)

    def _read(self, tick: int) -> None:
        m = self.meas
        m.tick = tick
        m.t = tick * self.dt
        if self.s_sens.valid:
            v = self.s_sens.codec.values
            ix = self._ix_sens
            m.count1 = int(v[ix[1]])
            m.count2 = int(v[ix[2]])
            m.force1_N = v[ix[3]]
            m.force2_N = v[ix[4]]
            m.w_ps = v[ix[5]]
            m.w_c1 = v[ix[6]]
            m.w_c2 = v[ix[7]]
        if self.s_bstat.valid:
            v = self.s_bstat.codec.values
            m.disk_temp1_C = v[self._ix_bstat[0]]
            m.disk_temp2_C = v[self._ix_bstat[1]]
            m.ps_torque_actual_Nm = v[self._ix_bstat[2]]

    def step(self) -> None:
        """Send this tick's command, answer the handshake, wait for the next tick."""
        node = self.node
        c = self.cmd
        t = self.meas.t
        v = self.c_cmd.values
        ix = self._ix_cmd
        v[ix[0]] = float(c.mode1)
        v[ix[1]] = float(c.mode2)
        v[ix[2]] = c.current1_A
        v[ix[3]] = c.current2_A
        v[ix[4]] = float(c.ps_mode)
        v[ix[5]] = c.ps_torque_Nm
        v[ix[6]] = c.ps_speed_rad_s
        v[ix[7]] = float(self.meas.tick)
        node.send(self.c_cmd, t)
        self.c_status.values[self._ix_phase] = float(self.phase)
        node.send(self.c_status, t)
        tick = self.meas.tick
        node.send_tcu_done(tick, t)
        self._wait_tick(tick + 1, self.peer_timeout_s)

    def bench_ok(self) -> bool:
        """Sensors fresh and E2E-valid this tick."""
        return self.s_sens.valid

    # ------------------------------------------------------------------------------------
    def finish(self) -> None:
        """Tell the bench the procedure is done (TCU_STATUS.Phase NEUTRAL) and let it stop."""
        self.cmd = Command()
        self.phase = PHASE_NEUTRAL
        node = self.node
        for _ in range(200):
            if node.stop_requested:
                break
            try:
                self.step()
            except BenchNotResponding:
                break

    def close(self) -> None:
        if self.node is not None:
            self.node.close()
            self.node = None
        if self.proc is not None:
            try:
                self.proc.wait(timeout=15.0)
            except subprocess.TimeoutExpired:
                self.proc.terminate()
                self.proc.wait(timeout=10.0)
            if self.proc.stderr:
                self.proc.stderr.close()

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.finish()
        elif self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
        self.close()
