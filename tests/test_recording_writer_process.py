"""The CAN recorder's writer process (``CanRecorder(writer="process")``): the python-can writers
(BLF container compression, MF4) run in a child process fed over a pipe, so the real-time
loop only copies frames. Checked here: the files hold the same frames as the inline writers
(BLF, candump log and ASC byte for byte), and they are complete on the exit paths that do not
run the recorder's close() in time or at all: the recording process killed with SIGKILL, and
Ctrl-C delivered to the whole process group (the writer ignores it and finishes when the pipe
ends). Waits on pipes reaching their end (events), never on sleeps."""
from __future__ import annotations

import filecmp
import os
import signal
import subprocess
import sys

import can
import pytest

from _signals import sigint_default
from brdct_common.recording import CanRecorder, mf4_available, read_can_log

T0 = 1765550000.125


def _frames(n: int = 3000) -> list:
    out = []
    for i in range(n):
        if i % 3 == 0:
            m = can.Message(arbitration_id=0x110, is_fd=True, bitrate_switch=True, data=bytes([i & 0xFF]) * 48)
        elif i % 3 == 1:
            m = can.Message(arbitration_id=0x100, data=bytes([(i * 7) & 0xFF]) * 8)
        else:
            m = can.Message(arbitration_id=0x1ABCDEF, is_extended_id=True, is_fd=True, error_state_indicator=True,
                            data=bytes(range(64)))
        out.append(m)
    return out


def _record(rec: CanRecorder, frames: list) -> None:
    for i, m in enumerate(frames):
        rec.record(m, i % 4 == 0, i * 0.0005)
        if i % 5 == 4:
            rec.write_pending()          # as the loop's idle work does, every few frames


def test_writer_process_writes_the_same_files_as_the_inline_writers(tmp_path):
    """3000 frames (FD with BRS, classic, extended FD with ESI; both directions) through both
    modes: BLF (3000 frames > two 128 KiB containers), log and ASC are byte-identical; MF4
    (whose file carries its own creation ids) reads back the same frames."""
    formats = ("blf", "log", "asc") + (("mf4",) if mf4_available() else ())
    frames = _frames()
    recs = {w: CanRecorder(tmp_path / w, formats=formats, channel="vcan0", time_offset_s=T0, writer=w)
            for w in ("inline", "process")}
    for rec in recs.values():
        _record(rec, frames)
        rec.close()
    assert recs["process"].stats()["writer"] == "process"
    for fmt in formats:
        a = list(read_can_log(recs["inline"].paths[fmt]))
        b = list(read_can_log(recs["process"].paths[fmt]))
        assert len(a) == len(b) == len(frames), fmt
        for x, y in zip(a, b):
            assert x.equals(y, timestamp_delta=1e-6) and x.is_rx == y.is_rx, fmt
        if fmt != "mf4":
            assert filecmp.cmp(recs["inline"].paths[fmt], recs["process"].paths[fmt], shallow=False), fmt


def test_writer_process_needs_the_channel_and_reports_open_errors(tmp_path):
    with pytest.raises(ValueError, match="channel"):
        CanRecorder(tmp_path, formats=("log",), writer="process")
    with pytest.raises(ValueError, match="writer"):
        CanRecorder(tmp_path, formats=("log",), writer="thread")
    blocker = tmp_path / "file"
    blocker.write_text("x")
    # the child cannot create its files under a regular file: its one-line error comes back
    with pytest.raises((ValueError, OSError)):
        CanRecorder(blocker / "sub", formats=("log",), channel="vcan0", writer="process")


RECORDING_PROCESS = r"""
import can, sys, time
from brdct_common.recording import CanRecorder
rec = CanRecorder(sys.argv[1], formats=("blf", "log"), channel="vcan0", time_offset_s=None, writer="process")
try:
    for i in range(2500):
        rec.record(can.Message(arbitration_id=0x110, is_fd=True, data=bytes([i & 0xFF]) * 48), False, i * 5e-4)
        if i % 10 == 9:
            rec.write_pending()
    rec.write_pending()
    rec.flush()                    # everything is in the pipe now
    print("recorded", flush=True)
    while True:
        time.sleep(1.0)            # a loop that never ends by itself: only the signal ends it
except KeyboardInterrupt:
    print("interrupted", flush=True)
finally:
    rec.close()
"""


def _check_complete(out) -> None:
    for fmt in ("blf", "log"):
        got = list(read_can_log(out / f"can.{fmt}"))          # strict: a truncated file raises
        assert [m.data[0] for m in got] == [i & 0xFF for i in range(2500)], fmt
        assert all(m.is_fd and len(m.data) == 48 for m in got), fmt


@pytest.mark.parametrize("how", ["sigkill", "ctrl-c to the process group"])
def test_files_complete_when_the_recording_process_is_killed_or_interrupted(tmp_path, how):
    """SIGKILL: the recorder never closes, yet the writer process sees the pipe end and
    finishes BLF (header and last container) and log. Ctrl-C to the process group: the writer
    ignores SIGINT, the recording process's finally closes the pipe. The test waits for the
    writer to exit by reading its inherited stderr pipe to the end."""
    proc = subprocess.Popen([sys.executable, "-c", RECORDING_PROCESS, str(tmp_path)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=sigint_default)
    try:
        assert proc.stdout.readline().strip() == "recorded"
        if how == "sigkill":
            proc.kill()
        else:
            os.killpg(proc.pid, signal.SIGINT)
        err = proc.stderr.read()            # EOF: the script and its writer process have both exited
        rc = proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert rc == (-signal.SIGKILL if how == "sigkill" else 0), err
    if how != "sigkill":
        assert proc.stdout.read().strip() == "interrupted"
    _check_complete(tmp_path)

