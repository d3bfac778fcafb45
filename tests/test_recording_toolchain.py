"""Recordings that other tools open the same way: the plant's RecordingBus and CanRecorder give
one channel name, the right direction (own frames Tx), absolute timestamps (wall-clock start +
simulated time), the lockstep frames, and ASAM MDF4 (can.mf4) that asammdf reads and decodes
with the DBC; `brdct convert` turns a run directory into ASC/BLF/MF4/CSV. Checked with readers
that are not the writers: python-can's readers, asammdf, cantools, can-utils' log2asc."""
from __future__ import annotations

import datetime
import re
import shutil
import subprocess
import time

import can
import numpy as np
import pytest

from brdct_common.can_node import CanNode
from brdct_common.dbc import load_database
from brdct_common.recording import CanRecorder, RecordingBus, mf4_available, read_can_log
from brdct_common.transport import open_bus

needs_mf4 = pytest.mark.skipif(not mf4_available(), reason="asammdf (the mdf extra) is not installed")

TICKS = 40
DT = 0.0005


def _bench_traffic(tmp_path, formats=("blf", "asc", "log", "mf4")):
    """TICKS lockstep ticks between a BENCH node whose bus records (RecordingBus) and a TCU
    node, through the real CanNode send/receive paths on python-can's virtual bus. Returns
    (recorder, what BENCH sent [(id, t)], what BENCH received [(id, t)])."""
    channel = f"rec-{time.monotonic_ns()}"
    rec = CanRecorder(tmp_path, formats=formats, channel="vcan0", time_offset_s=None)
    sim = {"t": 0.0}
    plant = CanNode(RecordingBus(open_bus("virtual", channel), rec, clock=lambda: sim["t"]), "BENCH")
    fw = CanNode(open_bus("virtual", channel), "TCU")
    sent, got = [], []
    for k in range(TICKS):
        t = sim["t"] = k * DT
        plant.send(plant.codec("BENCH_SENSORS"), t)
        plant.send_plant_tick(k, t)
        sent += [(0x110, t), (0x10, t)]
        fw.drain(t)
        fw.send(fw.codec("TCU_ACTUATOR_CMD"), t)
        fw.send_tcu_done(k, t)
        got += [(0x100, t), (0x11, t)]
        plant.wait_tcu_done(k, t, 10.0)
    rec.close()
    plant.close()
    fw.close()
    return rec, sent, got


@pytest.mark.parametrize("fmt", ["blf", "asc", "log", pytest.param("mf4", marks=needs_mf4)])
def test_direction_channel_lockstep_and_absolute_time(tmp_path, fmt):
    """Read back by python-can's reader of each format: every frame in the order BENCH saw it,
    BENCH's own frames (BENCH_SENSORS, LOCKSTEP_PLANT_TICK) marked Tx, the TCU's Rx, lockstep
    frames included, one channel, and timestamp - time_offset_s = simulated time (to the
    format's resolution; the offset is a wall-clock Unix time of this run)."""
    before = time.time()
    rec, sent, got = _bench_traffic(tmp_path, formats=(fmt,))
    assert before <= rec.time_offset_s <= time.time()
    frames = list(read_can_log(rec.paths[fmt]))
    expect = []
    for k in range(TICKS):
        expect += [(0x110, False, sent[2 * k][1]), (0x10, False, sent[2 * k][1]),
                   (0x100, True, got[2 * k][1]), (0x11, True, got[2 * k][1])]
    assert [(m.arbitration_id, m.is_rx) for m in frames] == [(i, rx) for i, rx, _ in expect]
    resolution = {"blf": 1e-8, "asc": 1e-6, "log": 1e-6, "mf4": 1e-6}[fmt]
    for m, (_, _, t) in zip(frames, expect):
        assert m.timestamp - rec.time_offset_s == pytest.approx(t, abs=2 * resolution + 1e-9 * rec.time_offset_s)
    channels = {m.channel for m in frames}
    assert len(channels) == 1, channels
    assert all(m.is_fd and m.bitrate_switch for m in frames)


def test_headers_carry_the_real_date(tmp_path):
    """BLF start/stop (SYSTEMTIME) and the ASC 'date' line are the run's wall-clock date, not
    1970; MF4's header start is not after the first frame."""
    rec, _, _ = _bench_traffic(tmp_path, formats=("blf", "asc") + (("mf4",) if mf4_available() else ()))
    start = datetime.datetime.fromtimestamp(rec.time_offset_s)
    r = can.BLFReader(rec.paths["blf"])
    assert abs(r.start_timestamp - rec.time_offset_s) < 0.002      # SYSTEMTIME has ms resolution
    assert r.stop_timestamp >= r.start_timestamp + (TICKS - 1) * DT - 0.002
    r.stop()
    head = open(rec.paths["asc"]).readline()
    assert head.startswith("date ") and str(start.year) in head and start.strftime("%b") in head, head
    if mf4_available():
        from asammdf import MDF
        mdf = MDF(rec.paths["mf4"])
        t0 = mdf.header.start_time.timestamp()
        mdf.close()
        first = next(iter(read_can_log(rec.paths["mf4"])))
        assert t0 <= first.timestamp < t0 + 5.0


@needs_mf4
@pytest.mark.parametrize("ms", [0, 5, 45, 99, 100, 738, 999])
def test_asc_start_with_any_millisecond_reads_back_exact(tmp_path, ms):
    """ASC's header date has ms resolution: a run starting 45 ms into its second must read
    back at .045, not .45 (python-can 4.6 writes the field unpadded; ours pads it), both through
    the recorder and through brdct convert from BLF."""
    from tools.analysis import convert
    base = float(int(time.time()) - 100) + ms / 1000.0 + 0.0003
    rec = CanRecorder(tmp_path, formats=("blf", "asc"), channel="vcan0", time_offset_s=base)
    for k in range(5):
        rec.record(can.Message(arbitration_id=0x110, data=bytes(8)), False, k * DT)
    rec.close()
    head = open(rec.paths["asc"]).readline()
    assert f".{ms:03d} " in head, head
    want = [base + k * DT for k in range(5)]
    # 1.5 us: ASC keeps 1 us; a misread millisecond field would be off by >= 5 ms.
    np.testing.assert_allclose([m.timestamp for m in read_can_log(rec.paths["asc"])], want,
                               rtol=0, atol=1.5e-6)
    (tmp_path / "can.asc").unlink()
    assert convert.main([str(tmp_path), "--to", "asc"]) == 0
    np.testing.assert_allclose([m.timestamp for m in read_can_log(tmp_path / "can.asc")], want,
                               rtol=0, atol=1.5e-6)


def test_mf4_is_asam_bus_logging_decoded_by_asammdf_with_the_dbc(tmp_path):
    """asammdf (not python-can) opens can.mf4, finds the ASAM CAN_DataFrame bus-logging group
    and, given the DBC, decodes BENCH_SENSORS and TCU_ACTUATOR_CMD to the same physical values
    cantools decodes from the same frames (read back from the BLF)."""
    from asammdf import MDF
    from brdct_common.dbc import DEFAULT_DBC_PATH
    rec, _, _ = _bench_traffic(tmp_path, formats=("blf", "mf4"))
    db = load_database()
    ref: dict = {}
    for m in read_can_log(rec.paths["blf"]):
        msg = db.get_message_by_frame_id(m.arbitration_id)
        for k, v in msg.decode(bytes(m.data), decode_choices=False).items():
            ref.setdefault((msg.name, k), []).append(float(v))
    mdf = MDF(rec.paths["mf4"])
    decoded = mdf.extract_bus_logging({"CAN": [(str(DEFAULT_DBC_PATH), 0)]})
    checked = 0
    groups = {}
    for gi, g in enumerate(decoded.groups):     # one group per message: "CAN0 - message NAME 0x.."
        m = re.search(r"message (\w+) 0x", g.channel_group.comment or "")
        if m:
            groups[m.group(1)] = gi
    assert {"BENCH_SENSORS", "TCU_ACTUATOR_CMD", "LOCKSTEP_PLANT_TICK", "LOCKSTEP_TCU_DONE"} <= set(groups)
    for (message, sig), values in ref.items():
        if message not in ("BENCH_SENSORS", "TCU_ACTUATOR_CMD"):
            continue
        s = decoded.get(sig, group=groups[message])
        if s.samples.dtype.kind in "SUO":      # a value-table signal shown as text: its raw value
            s = decoded.get(sig, group=groups[message], raw=True)
        np.testing.assert_allclose(np.asarray(s.samples, float), values, rtol=1e-9, atol=1e-9,
                                   err_msg=f"{message}.{sig}")
        checked += 1
    decoded.close()
    mdf.close()
    assert checked >= 10


@needs_mf4
def test_batched_mf4_writer_equals_python_can_mf4writer(tmp_path):
    """The batched writer (one MDF4.extend per batch) writes the same frames as python-can's
    MF4Writer frame by frame: same ids, data, flags, direction, channel and time offsets."""
    frames = []
    for i in range(700):          # more than two batches, FD and classic, both directions
        frames.append(can.Message(timestamp=1.8e9 + i * DT, arbitration_id=0x110 + i % 3, is_fd=i % 4 != 0,
                                  bitrate_switch=i % 4 == 1, error_state_indicator=i % 7 == 0,
                                  is_rx=i % 2 == 0, channel="vcan0",
                                  data=bytes((i + j) & 0xFF for j in range(48 if i % 4 else 8))))
    rec = CanRecorder(tmp_path, formats=("mf4",), batch_frames=256)
    for m in frames:
        rec.on_message(m)
    rec.close()
    ref_path = tmp_path / "ref.mf4"
    w = can.MF4Writer(ref_path)
    for m in frames:
        w.on_message_received(m)
    w.stop()
    a = list(can.MF4Reader(rec.paths["mf4"]))
    b = list(can.MF4Reader(ref_path))
    assert len(a) == len(b) == len(frames)
    for x, y, m in zip(a, b, frames):
        assert (x.arbitration_id, bytes(x.data), x.is_fd, x.bitrate_switch, x.error_state_indicator, x.is_rx,
                x.channel) == (y.arbitration_id, bytes(y.data), y.is_fd, y.bitrate_switch,
                               y.error_state_indicator, y.is_rx, y.channel)
        assert x.timestamp == pytest.approx(m.timestamp, abs=1e-6)


@pytest.mark.skipif(shutil.which("log2asc") is None, reason="can-utils (log2asc) not installed")
def test_can_utils_log2asc_sees_one_channel_and_the_directions(tmp_path):
    """can-utils' log2asc (an independent candump-log reader) turns can.log into ASC with one
    channel, BENCH's frames Tx and the TCU's Rx, and the run's date in the header."""
    rec, _, _ = _bench_traffic(tmp_path, formats=("log",))
    out = tmp_path / "l2a.asc"
    subprocess.run(["log2asc", "-I", rec.paths["log"], "-O", str(out), "vcan0"], check=True)
    text = out.read_text()
    rows = [ln.split() for ln in text.splitlines() if re.match(r"\s+\d+\.\d+ ", ln)]
    assert len(rows) == 4 * TICKS
    assert {r[2] for r in rows} == {"1"}                       # one channel
    direction = {(int(r[4], 16), r[3]) for r in rows}
    assert direction == {(0x110, "Tx"), (0x10, "Tx"), (0x100, "Rx"), (0x11, "Rx")}
    assert str(datetime.datetime.fromtimestamp(rec.time_offset_s).year) in text.splitlines()[0]


@pytest.mark.parametrize("writer", ["inline", "process"])
def test_recording_bus_per_frame_path_allocates_nothing(tmp_path, writer):
    """RecordingBus.send/recv and CanRecorder.record (on the tick path) create no list, dict,
    tuple, set, str or bound method (the batch is written later, in idle work: inline, or
    packed into the writer process's pipe)."""
    import sys
    sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
    from _alloc import TickAllocationChecker
    channel = f"alloc-{time.monotonic_ns()}"
    rec = CanRecorder(tmp_path, formats=("log",), batch_frames=4096, channel="vcan0", writer=writer)
    sim = [0.0]
    clock = sim.__getitem__
    a = RecordingBus(open_bus("virtual", channel), rec, clock=lambda: clock(0))
    b = open_bus("virtual", channel)
    msg = can.Message(arbitration_id=0x110, is_fd=True, data=bytearray(48))
    # the in-process test bus copies each frame for its receiver, as the kernel does (the same
    # documented exception as tests/test_tick_allocation_trace.py)
    chk = TickAllocationChecker(allow=(("brdct_common/transport.py", None, "new bytearray", "bytearray(data)"),))

    def one_frame():
        a.send(msg)
        b.send(msg)
        a.recv(0.0)

    for _ in range(200):
        chk.check(one_frame)
    chk.assert_clean()
    assert rec.pending == 400
    rec.close()
    a.shutdown()
    b.shutdown()


def test_convert_run_dir(tmp_path, capsys):
    """brdct convert RUN_DIR --to asc|mf4|log|csv from the run's can.blf: the same frames
    (ids, direction, timestamps) in each target; csv = one decoded file per message with
    timestamp_s and is_rx; --drop-lockstep removes exactly the BrdctLockstepOnly frames."""
    from tools.analysis import convert
    rec, _, _ = _bench_traffic(tmp_path, formats=("blf",))
    ref = [(m.arbitration_id, m.is_rx, m.timestamp) for m in read_can_log(rec.paths["blf"])]
    targets = ["asc", "log"] + (["mf4"] if mf4_available() else [])
    for fmt in targets:
        assert convert.main([str(tmp_path), "--to", fmt]) == 0
        got = [(m.arbitration_id, m.is_rx, m.timestamp) for m in read_can_log(tmp_path / f"can.{fmt}")]
        assert [g[:2] for g in got] == [r[:2] for r in ref], fmt
        # ASC and candump logs keep 1 us; comparing rounded values instead failed whenever a
        # timestamp sat on a rounding boundary (CI, 2026-12-25: .83077 vs .83076).
        np.testing.assert_allclose([g[2] for g in got], [r[2] for r in ref], rtol=0, atol=1.5e-6,
                                   err_msg=fmt)
    assert convert.main([str(tmp_path), "--to", "asc", "--drop-lockstep", "--out", str(tmp_path / "x.asc")]) == 0
    assert [m.arbitration_id for m in read_can_log(tmp_path / "x.asc")] == \
        [f[0] for f in ref if f[0] not in (0x10, 0x11)]
    assert convert.main([str(tmp_path), "--to", "csv"]) == 0
    sens = np.genfromtxt(tmp_path / "can_csv" / "BENCH_SENSORS.csv", delimiter=",", names=True)
    assert len(sens) == TICKS and np.all(sens["is_rx"] == 0)
    assert np.allclose(sens["timestamp_s"] - rec.time_offset_s, np.arange(TICKS) * DT, atol=2e-6)
    cmd = np.genfromtxt(tmp_path / "can_csv" / "TCU_ACTUATOR_CMD.csv", delimiter=",", names=True)
    assert len(cmd) == TICKS and np.all(cmd["is_rx"] == 1)


@pytest.mark.parametrize("setup, argv, what", [
    ("empty", ["--to", "asc"], "no CAN recording"),
    ("missing", ["--to", "asc"], "not a directory"),
    ("blf", ["--to", "blf"], "already blf"),
    ("blf_and_asc", ["--to", "asc"], "exists"),
    ("blf", ["--to", "pcap"], "--to"),
])
def test_convert_bad_input_one_line_exit_2(tmp_path, capsys, setup, argv, what):
    """No recording in the directory, no directory, the source's own format, an existing
    output, an unknown format: one stderr line naming it, exit 2, no traceback."""
    from tools.analysis import convert
    run = tmp_path / "run"
    if setup != "missing":
        run.mkdir()
    if setup.startswith("blf"):
        _bench_traffic(run, formats=("blf", "asc") if setup == "blf_and_asc" else ("blf",))
    try:
        rc = convert.main([str(run)] + argv)
    except SystemExit as exc:
        rc = exc.code
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and what in err[0], err


@pytest.mark.parametrize("fmt", ["blf", "asc", "log", pytest.param("mf4", marks=needs_mf4)])
def test_channel_name_with_a_large_number(tmp_path, fmt):
    """A stand-in channel named after a pid ("sigterm-4051"): the text log keeps the name, the
    numeric formats (BLF u16, ASC, MF4 u8 channel fields) get channel 0 instead of failing."""
    rec = CanRecorder(tmp_path, formats=(fmt,), channel="sigterm-4051")
    for k in range(3):
        rec.record(can.Message(timestamp=1.8e9 + k * DT, arbitration_id=0x110, is_fd=True, data=bytes(48)),
                   False, 1.8e9 + k * DT)
    rec.close()
    frames = list(read_can_log(rec.paths[fmt]))
    assert len(frames) == 3
    assert {m.channel for m in frames} == ({"sigterm-4051"} if fmt == "log" else {0})
