"""The CAN recorder's writer process: ``python -m brdct_common.recording_process CONFIG_JSON``.

Started by ``CanRecorder(writer="process")`` (brdct_common.recording). It opens the files with
an inline :class:`~brdct_common.recording.CanRecorder` (the same python-can writers, so the
files are byte for byte those of an inline recorder fed the same frames), says ``ready`` on
stdout (or one error line and exit status 2), then reads fixed-size frame records
(``recording.WIRE``) from stdin until the pipe ends, and finishes the files.

It ignores SIGINT and SIGTERM: a Ctrl-C or a signal to the whole process group reaches the
parent, whose exit path closes the pipe; and when the parent dies without closing it
(SIGKILL), the end of the pipe still lets this process complete BLF and MF4. It first drops
the real-time scheduling and CPU pinning it inherited from the parent (SCHED_OTHER, all CPUs),
so it never preempts a real-time loop.

It reads the pipe at most every ``PACE_S`` (unless a read filled its buffer: then it catches up
at once). Reading as soon as data arrived woke it on every loop tick (5,100 reads in a 3.3 s
lockstep up-shift; 2,000 a second in real time), each wake-up taking a CPU from the plant or
the firmware for a few frames. Frames wait in the pipe meanwhile (1 MiB, ~13,000 frames: about
a second of bus traffic), so pacing loses nothing, on the SIGKILL path included.
"""
from __future__ import annotations

import os
import signal
import sys
import time

#: least time between two reads of the pipe [s] (module docstring)
PACE_S = 0.01
#: a read of this many bytes is a full buffer: read again at once
READ_BYTES = 1 << 20


def _leave_realtime() -> None:
    # SCHED_OTHER, not SCHED_IDLE: under SCHED_IDLE the writer starved behind a busy CPU (a CI
    # run beside a CPU hog: its start-up imports did not finish within the 120 s the plant waits)
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (AttributeError, OSError):
        pass
    try:
        os.sched_setaffinity(0, range(os.cpu_count() or 1))
    except (AttributeError, OSError, ValueError):
        pass


def main(argv: list) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    _leave_realtime()
    import json

    import can

    from brdct_common.recording import WIRE, CanRecorder, unpack_wire_frame
    config = json.loads(argv[0])
    paths = config["paths"]
    fmts = tuple(paths)
    out_dir = os.path.dirname(next(iter(paths.values())))
    basename = os.path.basename(next(iter(paths.values()))).rsplit(".", 1)[0]
    try:
        rec = CanRecorder(out_dir, basename=basename, formats=fmts, writer_kwargs=config["writer_kwargs"],
                          batch_frames=config["batch_frames"], channel=config["channel"], time_offset_s=0.0)
    except (ValueError, OSError) as exc:
        sys.stdout.write(f"{exc}\n")
        sys.stdout.flush()
        return 2
    sys.stdout.write("ready\n")
    sys.stdout.flush()
    size = WIRE.size
    msg = can.Message(data=bytearray(64))
    stdin = sys.stdin.buffer.raw if hasattr(sys.stdin.buffer, "raw") else sys.stdin.buffer
    fd = stdin.fileno()
    rest = b""
    try:
        while True:
            chunk = os.read(fd, READ_BYTES)
            if not chunk:
                break
            data = rest + chunk if rest else chunk
            whole = len(data) - len(data) % size
            for off in range(0, whole, size):
                ts, is_rx = unpack_wire_frame(data, off, msg)
                rec.record(msg, is_rx, ts)
            rec.write_pending()
            rest = data[whole:]
            if len(chunk) < READ_BYTES:
                time.sleep(PACE_S)          # let frames gather in the pipe (module docstring)
    finally:
        rec.close()
    if rest:
        print(f"brdct recording writer: {len(rest)} bytes of a truncated frame at the end of the pipe ignored",
              file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
