"""Behaviour of CAN and signal recording (brdct_common.recording)."""

from __future__ import annotations

import gc
import os
import pathlib
import subprocess
import sys

import can
import cantools
import numpy as np
import pytest

from brdct_common.recording import CanRecorder, SignalRecorder, decode_log, read_can_log, read_signals

DBC = pathlib.Path(__file__).resolve().parents[1] / "dbc" / "brdct_bench.dbc"
T0 = 1765550000.125  # a plausible Unix time: BLF stores absolute start times as SYSTEMTIME


def _frames() -> list:
    """FD 48-byte frames with BRS, classic 8-byte, extended FD 64-byte with ESI, empty classic."""
    frames = []
    for i in range(20):
        frames.append(can.Message(timestamp=T0 + i * 0.0005, arbitration_id=0x110, is_extended_id=False, is_fd=True,
                                  bitrate_switch=True, data=bytes((i * 7 + j) & 0xFF for j in range(48))))
        frames.append(can.Message(timestamp=T0 + i * 0.0005 + 0.0001, arbitration_id=0x200, is_extended_id=False,
                                  data=bytes((i + j) & 0xFF for j in range(8))))
    frames.append(can.Message(timestamp=T0 + 0.02, arbitration_id=0x1ABCDEF, is_extended_id=True, is_fd=True,
                              error_state_indicator=True, data=bytes(range(64))))
    frames.append(can.Message(timestamp=T0 + 0.03, arbitration_id=0x10, is_extended_id=False, data=b""))
    return frames


def _assert_same_frames(expected: list, got: list, fmt: str) -> None:
    assert len(got) == len(expected), f"{fmt}: {len(got)} frames read back, {len(expected)} written"
    for k, (a, b) in enumerate(zip(expected, got)):
        where = f"{fmt} frame {k}"
        assert b.arbitration_id == a.arbitration_id, where
        assert b.is_extended_id == a.is_extended_id, where
        assert b.is_fd == a.is_fd and b.bitrate_switch == a.bitrate_switch, where
        assert b.error_state_indicator == a.error_state_indicator, where
        assert bytes(b.data) == bytes(a.data), where
        assert b.timestamp == pytest.approx(a.timestamp, abs=1e-5), where


@pytest.mark.parametrize("fmt", ["blf", "asc", "log"])
def test_can_recorder_round_trip_keeps_ids_data_fd_flags(tmp_path, fmt):
    """Every format reads back (python-can readers) the same ids, payloads (FD 48/64 bytes),
    FD/BRS/ESI flags, extended-id flag and timestamps (10 µs) that were recorded."""
    frames = _frames()
    with CanRecorder(tmp_path, formats=(fmt,)) as rec:
        for msg in frames:
            rec.on_message(msg)
    assert rec.frames == len(frames) and rec.closed
    _assert_same_frames(frames, list(read_can_log(rec.paths[fmt])), fmt)


def test_files_complete_after_exception_inside_context_manager(tmp_path):
    """An exception inside the with-block still closes every writer: all three files hold all
    frames recorded before the exception (BLF included, whose container is buffered)."""
    frames = _frames()
    with pytest.raises(RuntimeError, match="controller fault"):
        with CanRecorder(tmp_path, basename="crash") as rec:
            for msg in frames:
                rec.on_message(msg)
            raise RuntimeError("controller fault")
    for fmt, path in rec.paths.items():
        _assert_same_frames(frames, list(read_can_log(path)), fmt)


KILLED_WRITER = r"""
import can, sys, time
from brdct_common.recording import CanRecorder
rec = CanRecorder(sys.argv[1], basename="killed")
for i in range(100):
    rec.on_message(can.Message(timestamp=1765550000.0 + i * 1e-3, arbitration_id=0x110, is_extended_id=False,
                               is_fd=True, data=bytes([i]) * 48))
rec.flush()
print("flushed", flush=True)
time.sleep(60)
"""


def test_flushed_frames_survive_sigkill(tmp_path):
    """A process killed with SIGKILL after flush() leaves blf/asc/log files that read back all
    100 flushed FD frames (the BLF pending container is written by flush())."""
    proc = subprocess.Popen([sys.executable, "-c", KILLED_WRITER, str(tmp_path)], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "flushed"
    finally:
        proc.kill()
        proc.wait(timeout=10)
    for fmt in ("blf", "asc", "log"):
        got = list(read_can_log(tmp_path / f"killed.{fmt}", strict=False))
        assert [m.data[0] for m in got] == list(range(100)), fmt
        assert all(m.is_fd and len(m.data) == 48 for m in got), fmt


def test_close_is_idempotent_and_recording_after_close_is_refused(tmp_path):
    """close() twice is harmless; on_message after close raises naming the files."""
    rec = CanRecorder(tmp_path, formats=("log",))
    rec.close()
    rec.close()
    with pytest.raises(ValueError, match="after close"):
        rec.on_message(_frames()[0])
    with pytest.raises(ValueError, match="unknown format 'mf5'"):
        CanRecorder(tmp_path, formats=("mf5",))


def test_signal_recorder_round_trip_exact_values(tmp_path):
    """2500 rows through 1000-row chunks come back bit-exact (17 significant digits), header
    time_s first, one array per column; rows are on disk after flush() before close()."""
    path = tmp_path / "signals.csv"
    cols = ("C1_ActuatorForce_N", "PS_Speed_rad_s")
    rng = np.random.default_rng(1)
    expected = rng.normal(size=(2500, 3))
    expected[:, 0] = np.arange(2500) * 0.0005
    rec = SignalRecorder(path, cols, chunk_rows=1000)
    row = rec.row
    for values in expected.tolist():
        row[0], row[1], row[2] = values
        rec.append(row)
    assert rec.rows_written == 2000
    rec.flush()
    assert read_signals(path)["time_s"].shape == (2500,)
    rec.close()
    assert path.read_text().splitlines()[0] == "time_s,C1_ActuatorForce_N,PS_Speed_rad_s"
    back = read_signals(path)
    assert list(back) == ["time_s", *cols]
    np.testing.assert_array_equal(np.column_stack([back[c] for c in back]), expected)


def test_signal_recorder_column_contract(tmp_path):
    """columns with or without a leading time_s give the same header; a wrong row length or a
    duplicate name is an error naming the problem."""
    a = SignalRecorder(tmp_path / "a.csv", ("time_s", "x", "y"))
    b = SignalRecorder(tmp_path / "b.csv", ("x", "y"))
    assert a.columns == b.columns == ("time_s", "x", "y")
    with pytest.raises(ValueError, match="row has 2 values, expected 3"):
        a.append([0.0, 1.0])
    a.close()
    b.close()
    with pytest.raises(ValueError, match="duplicate"):
        SignalRecorder(tmp_path / "c.csv", ("x", "x"))


def test_signal_recorder_append_is_allocation_free(tmp_path):
    """append() copies into the preallocated chunk: no lasting allocations, no GC, over 10000
    rows within one chunk."""
    rec = SignalRecorder(tmp_path / "s.csv", ("a", "b", "c"), chunk_rows=20000)
    row = rec.row
    collections = []

    def watch(phase, info):
        if phase == "start":
            collections.append(1)

    for _ in range(500):
        rec.append(row)
    gc.callbacks.append(watch)
    try:
        before = sys.getallocatedblocks()
        for i in range(10000):
            row[0] = i * 0.0005
            rec.append(row)
        after = sys.getallocatedblocks()
    finally:
        gc.callbacks.remove(watch)
        rec.close()
    assert after - before <= 5
    assert not collections


def test_read_signals_ignores_truncated_last_line(tmp_path):
    """A CSV whose last line was cut mid-write loses only that line."""
    path = tmp_path / "cut.csv"
    path.write_text("time_s,x\n0,1.5\n0.0005,2.5\n0.001,")
    back = read_signals(path)
    np.testing.assert_array_equal(back["x"], [1.5, 2.5])
    path.write_text("time_s,x\n0,1.5\n0.0005\n0.001,3\n")
    with pytest.raises(ValueError, match="line 3 has 1 fields"):
        read_signals(path)


def test_decode_log_physical_values_and_failure_counts(tmp_path):
    """Frames encoded with cantools from the project DBC decode back to the physical values
    (within one scale step); an unknown id, a too-short frame and a truncated last line are
    counted, not fatal."""
    db = cantools.database.load_file(str(DBC))
    req = db.get_message_by_name("BENCH_DRIVER_REQUEST")
    status = db.get_message_by_name("TCU_STATUS")
    path = tmp_path / "run.log"
    torques = [0.0, 12.34, -50.5, 199.99]
    with CanRecorder(tmp_path, basename="run", formats=("log",)) as rec:
        for k, torque in enumerate(torques):
            data = req.encode({"Crc": 0, "Counter": k, "Request": 1, "TargetGear": 2, "DriverTorqueDemand": torque})
            rec.on_message(can.Message(timestamp=T0 + k * 0.01, arbitration_id=req.frame_id, is_extended_id=False,
                                       is_fd=True, data=data))
        data = status.encode({s.name: 0 for s in status.signals} | {"C1_MuEst": 0.42, "Gear": 3})
        rec.on_message(can.Message(timestamp=T0 + 0.05, arbitration_id=status.frame_id, is_extended_id=False,
                                   is_fd=True, data=data))
        rec.on_message(can.Message(timestamp=T0 + 0.06, arbitration_id=0x7FF, is_extended_id=False, data=b"\x00"))
        rec.on_message(can.Message(timestamp=T0 + 0.07, arbitration_id=status.frame_id, is_extended_id=False,
                                   data=b"\x00\x01"))
    with open(path, "a") as f:
        f.write(f"({T0 + 0.08:.6f}) vcan0 {req.frame_id:03X}##1000")  # cut mid-line, no newline
    result = decode_log(path, db)
    assert result.frames_total == 7
    assert result.frames_decoded == 5
    assert result.frames_unknown_id == 1
    assert result.frames_failed == 1
    assert any("truncated last line" in p for p in result.problems)
    assert any("TCU_STATUS" in p for p in result.problems)
    np.testing.assert_allclose(result["BENCH_DRIVER_REQUEST"]["DriverTorqueDemand"], torques, atol=0.01)
    np.testing.assert_allclose(result["BENCH_DRIVER_REQUEST"]["timestamp_s"], T0 + np.arange(4) * 0.01, atol=1e-5)
    np.testing.assert_array_equal(result["BENCH_DRIVER_REQUEST"]["Counter"], [0, 1, 2, 3])
    assert result["TCU_STATUS"]["C1_MuEst"][0] == pytest.approx(0.42, abs=1e-4)
    assert result["TCU_STATUS"]["Gear"][0] == 3
    with pytest.raises(ValueError, match="truncated last line"):
        list(read_can_log(path))
    assert len(list(read_can_log(path, strict=False))) == 7


def test_signal_recorder_bytes_equal_savetxt_whatever_the_write_schedule(tmp_path):
    """Batched formatting (write_pending at random points, chunk hand-over, drain per append)
    writes the bytes numpy.savetxt(fmt="%.17g") writes, rows in order; specials included."""
    import random
    rng = random.Random(7)
    specials = [0.0, -0.0, float("inf"), -float("inf"), float("nan"), 1e300, -5e-324, 1.0, 2.0 ** 53]
    rows = [[i * 0.0005] + [rng.choice(specials) if rng.random() < 0.1 else rng.uniform(-1e4, 1e4)
                            for _ in range(4)] for i in range(1237)]
    ref = tmp_path / "ref.csv"
    with open(ref, "w", encoding="ascii", newline="\n") as fh:
        fh.write("time_s,a,b,c,d\n")
        np.savetxt(fh, np.array(rows), fmt="%.17g", delimiter=",")
    rec = SignalRecorder(tmp_path / "s.csv", ("a", "b", "c", "d"), chunk_rows=97, drain_rows=1)
    for row in rows:
        rec.append(row)
        if rng.random() < 0.05:
            rec.write_pending(rng.randint(0, 150))
    assert rec.pending + rec.rows_written == len(rows)
    rec.close()
    assert (tmp_path / "s.csv").read_bytes() == ref.read_bytes()


def test_can_recorder_batched_files_equal_immediate_writes(tmp_path):
    """Frames wait in the recorder's pool (the sender reuses and mutates its Message, as the
    codecs do) and reach the writers at write_pending / batch full / close: every file has the
    bytes of writing each frame at once (batch_frames=1)."""
    msg = can.Message(arbitration_id=0x123, data=bytearray(8), is_fd=False)
    fd = can.Message(arbitration_id=0x18DAF110, is_extended_id=True, data=bytearray(64), is_fd=True,
                     bitrate_switch=True)
    a = CanRecorder(tmp_path / "a", formats=("blf", "asc", "log"), batch_frames=1)
    b = CanRecorder(tmp_path / "b", formats=("blf", "asc", "log"), batch_frames=10)
    for i in range(1000):
        m = fd if i % 3 == 0 else msg
        m.timestamp = i * 0.0005
        m.data[0] = i & 0xFF
        m.data[-1] = (i * 7) & 0xFF
        a.on_message(m)
        b.on_message(m)
        if i % 17 == 0:
            b.write_pending()
        if i == 500:
            a.flush()
            b.flush()
    assert b.pending < 10 and b.frames == a.frames == 1000
    a.close()
    b.close()
    for fmt in ("blf", "log"):
        assert (tmp_path / "a" / f"can.{fmt}").read_bytes() == (tmp_path / "b" / f"can.{fmt}").read_bytes(), fmt

    def frames(path):   # the ASC header carries the wall-clock time the file was opened
        return [ln for ln in path.read_text().splitlines() if not ln.startswith(("date ", "Begin Trigger"))]
    assert frames(tmp_path / "a" / "can.asc") == frames(tmp_path / "b" / "can.asc")
