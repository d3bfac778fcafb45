"""The plant process on the bus: bad input is reported precisely and counted, commands are
clamped and counted, missing commands lead to hold-then-retract, signals end it cleanly."""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time

import can
import pytest

from brdct_common.can_node import CanNode
from brdct_common.paramfile import ParamError
from brdct_common.transport import open_bus
from plant_sim.bench import FLAG_RETRACTED, PS_OFF, Bench
from plant_sim.params import VARIANT_FILES, load_bench_params, load_variant
from plant_sim.process import PlantConfig, PlantProcess
from plant_sim.scenarios import make_scenario


# ---------------------------------------------------------------- parameter file validation
def _write_variant(tmp_path, edit):
    text = VARIANT_FILES["brdct"].read_text()
    p = tmp_path / "bench.toml"
    p.write_text(edit(text))
    return p


@pytest.mark.parametrize("edit, expected", [
    (lambda t: t.replace("R_c_mm = 92.7", ""), "[pack].R_c_mm: missing"),
    (lambda t: t.replace("vehicle_mass_kg = 1500.0", "vehicle_mass_kg = -1500.0"),
     "[drivetrain].vehicle_mass_kg: must be > 0.0, got -1500.0"),
    (lambda t: t.replace("alpha_deg = 30.0", 'alpha_deg = "thirty"'), "[pack].alpha_deg: expected a number"),
    (lambda t: t.replace("substeps = 2", "substeps = 2\nsubstepz = 3"), "[integration].substepz: unknown parameter"),
    (lambda t: t.replace("[thermal]", "[thermal"), "not valid TOML"),
    (lambda t: t.replace("tick_s = 0.0005", "tick_s = 0.001"), "[integration].tick_s"),
    (lambda t: t.replace("release_travel_per_rad = 0.1452", "release_travel_per_rad = 0.3"),
     "[pack].release_travel_per_rad"),
])
def test_bad_parameter_file_names_the_field(tmp_path, edit, expected):
    """A missing, mistyped, impossible or unknown parameter gives one message naming file, section and key."""
    p = _write_variant(tmp_path, edit)
    with pytest.raises(ParamError) as exc:
        load_bench_params(p)
    assert expected in str(exc.value)
    assert str(p) in str(exc.value)


def test_variant_files_identical_outside_the_pack():
    """Only the clutch pack and its actuator differ between the benches (sec 3.1, Fig 10)."""
    b, c = load_variant("brdct"), load_variant("conventional")
    for field in ("actuator", "friction", "thermal", "drivetrain", "road_load", "power_source",
                  "sensors", "integration", "command"):
        assert getattr(b, field) == getattr(c, field), field


# ---------------------------------------------------------------- bus input
class Rig:
    """Plant process on a virtual bus with a scripted stand-in for the firmware."""

    def __init__(self, name):
        self.plant_node = CanNode(open_bus("virtual", name), "BENCH")
        self.fw_node = CanNode(open_bus("virtual", name), "TCU")
        self.plant = PlantProcess(Bench(load_variant("brdct")), make_scenario("idle"), self.plant_node,
                                  PlantConfig())
        self.plant.start()
        self.tick = 0
        self.cmd = self.fw_node.codebook["TCU_ACTUATOR_CMD"]
        self.status = self.plant_node.codebook["BENCH_STATUS"]
        self.fw_status_view = self.fw_node.codebook["BENCH_STATUS"]

    def step(self, frames=()):
        t = self.plant.bench.t
        self.plant.begin_tick(self.tick)
        for f in frames:
            if isinstance(f, can.Message):
                self.fw_node.bus.send(f)
            else:
                self.fw_node.send(f, t)
        self.plant_node.drain(t)
        self.plant.end_tick(self.tick)
        self.fw_node.drain(t)
        self.tick += 1

    def close(self):
        self.plant_node.close()
        self.fw_node.close()


def _cmd(rig, i1=5.0, i2=0.0, mode1=1, mode2=0):
    v = rig.cmd.values
    ix = rig.cmd.index
    v[ix("C1_Mode")] = mode1
    v[ix("C2_Mode")] = mode2
    v[ix("C1_MotorCurrentCmd")] = i1
    v[ix("C2_MotorCurrentCmd")] = i2
    v[ix("PS_Mode")] = 1
    v[ix("PS_TorqueCmd")] = 0.0
    return rig.cmd


def test_garbage_frames_are_counted_and_never_crash_the_plant():
    """Unknown ids, wrong lengths, corrupt CRCs and out-of-range raw values are rejected, each
    counted in its own counter, and reported on BENCH_STATUS.RejectedFrames."""
    rig = Rig("plant-garbage")
    try:
        good = _cmd(rig)
        rig.step([good])
        garbage = [
            can.Message(arbitration_id=0x7FF, data=bytes(8), is_extended_id=False, is_fd=True),  # unknown id
            can.Message(arbitration_id=good.frame_id, data=bytes(8), is_extended_id=False, is_fd=True),  # wrong length
            can.Message(arbitration_id=good.frame_id, data=bytes(range(16)), is_extended_id=False, is_fd=True),  # bad CRC
            can.Message(arbitration_id=0x123, data=b"", is_extended_id=False),  # empty, unknown
        ]
        for g in garbage:
            rig.step([_cmd(rig), g])
        rx = rig.plant_node.rx
        assert rx.unknown_id == 2
        assert rx.bad_length == 1
        assert rx.crc_error == 1
        for _ in range(25):                     # until the next 10 ms status frame
            rig.step([_cmd(rig)])
        st = rig.fw_status_view
        assert st.values[st.index("RejectedFrames")] == 4
        assert rig.plant.s_cmd.valid           # good frames kept being accepted
    finally:
        rig.close()


def test_out_of_limit_commands_are_clamped_and_counted():
    """A current command inside the DBC range but beyond the actuator driver's 20 A limit, and a
    PS torque beyond the PMSM limit, are clamped to the limit and counted (BENCH_STATUS.ClampedValues)."""
    rig = Rig("plant-clamp")
    try:
        c = _cmd(rig, i1=24.0)
        c.values[c.index("PS_TorqueCmd")] = 190.0
        for _ in range(21):
            rig.step([c])
        b = rig.plant.bench
        assert b.act1.current_cmd == pytest.approx(20.0)
        assert b.ps_torque_cmd == pytest.approx(150.0)
        assert rig.plant.clamped >= 2 * 20
        st = rig.fw_status_view
        assert st.values[st.index("ClampedValues")] == rig.plant.clamped - 2  # status sent mid-tick
    finally:
        rig.close()


def test_missing_commands_hold_then_retract():
    """Commands stop: the plant holds the last command for the DBC timeout (1.5 ms = 3 cycles),
    then retracts both actuators (clutches open), counts one timeout and flags it."""
    rig = Rig("plant-timeout")
    try:
        for _ in range(400):
            rig.step([_cmd(rig, i1=8.0)])
        b = rig.plant.bench
        x_closed = b.act1.x
        assert x_closed > 0.003
        rig.step([])
        rig.step([])
        assert b.act1.current_cmd == pytest.approx(8.0)       # still holding after 1 ms
        for _ in range(4):
            rig.step([])
        assert b.act1.current_cmd < 0.0 and b.flags & FLAG_RETRACTED
        assert rig.plant.cmd_timeouts == 1
        for _ in range(600):
            rig.step([])
        assert b.act1.x < 0.001                              # clutch open
        assert b.ps_mode == PS_OFF and abs(b.T_ps) < 0.01
        # commands come back: the plant follows them again
        for _ in range(5):
            rig.step([_cmd(rig, i1=8.0)])
        assert b.act1.current_cmd == pytest.approx(8.0) and not b.flags & FLAG_RETRACTED
    finally:
        rig.close()


def test_sigterm_ends_plant_cleanly_with_recordings(tmp_path):
    """SIGTERM mid-run: exit code 130, the CAN log is readable and the summary is written.

    The signal is sent once a listener on the same bus has received 200 of the plant's frames
    (an event, not a sleep: on a loaded machine the plant may take seconds to start)."""
    out = tmp_path / "plant"
    channel = f"sigterm-{os.getpid()}"
    listener = open_bus("brdct_unix", channel)
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.Popen([sys.executable, "-m", "plant_sim", "--bus", "brdct_unix", "--channel",
                          channel, "--clock", "realtime", "--scenario", "idle",
                          "--out", str(out), "--quiet"], env=env, stderr=subprocess.PIPE, text=True)
    try:
        received, deadline = 0, time.monotonic() + 120
        while received < 200 and time.monotonic() < deadline and p.poll() is None:
            if listener.recv(timeout=1.0) is not None:
                received += 1
    finally:
        listener.shutdown()
    assert received >= 200, f"only {received} plant frames seen before the deadline (plant rc {p.poll()})"
    p.send_signal(signal.SIGTERM)
    rc = p.wait(timeout=20)
    assert rc == 130, p.stderr.read()
    summary = json.loads((out / "plant_summary.json").read_text())
    assert "interrupted" in summary["reason"]
    from brdct_common.recording import read_can_log
    frames = list(read_can_log(out / "can.log"))
    assert len(frames) > 100
    assert math.isfinite(frames[-1].timestamp)
