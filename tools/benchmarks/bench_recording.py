"""``brdct benchmark recording``: cost per frame of the CAN recorder's writers (BLF, candump
log, ASC, MF4 batched) against python-can's MF4Writer frame by frame, measured in one run.

Per frame: the tick-path copy (``CanRecorder.record``) and the batch write (``write_pending``,
idle work); medians and p99 over batches of 200 48-byte CAN FD frames. Prints numbers, asserts
nothing (docs/recordings.md quotes them)."""
from __future__ import annotations

import statistics
import sys
import tempfile
import time

import can


def _frames(n: int) -> list:
    return [can.Message(timestamp=1.8e9 + i * 0.0005, arbitration_id=0x110, is_fd=True, bitrate_switch=True,
                        data=bytes(48)) for i in range(n)]


def _p99(x):
    return sorted(x)[min(len(x) - 1, int(0.99 * len(x)))]


def measure(formats, frames, batch: int = 200) -> dict:
    from brdct_common.recording import CanRecorder
    with tempfile.TemporaryDirectory(prefix="brdct-bench-rec-") as d:
        rec = CanRecorder(d, formats=formats, batch_frames=256, channel="vcan0", time_offset_s=None)
        t_rec, t_wr = [], []
        for k in range(0, len(frames), batch):
            t0 = time.perf_counter()
            for m in frames[k:k + batch]:
                rec.record(m, False, m.timestamp)
            t1 = time.perf_counter()
            rec.write_pending()
            t2 = time.perf_counter()
            t_rec.append((t1 - t0) / batch * 1e6)
            t_wr.append((t2 - t1) / batch * 1e6)
        rec.close()
    return {"record_us": statistics.median(t_rec), "write_us": statistics.median(t_wr), "write_p99_us": _p99(t_wr)}


def measure_plain_mf4(frames, batch: int = 200) -> dict:
    """python-can's MF4Writer, one frame per call (the baseline of the batched writer)."""
    with tempfile.TemporaryDirectory(prefix="brdct-bench-rec-") as d:
        w = can.MF4Writer(f"{d}/plain.mf4")
        t_wr = []
        for k in range(0, len(frames), batch):
            t0 = time.perf_counter()
            for m in frames[k:k + batch]:
                w.on_message_received(m)
            t_wr.append((time.perf_counter() - t0) / batch * 1e6)
        w.stop()
    return {"record_us": float("nan"), "write_us": statistics.median(t_wr), "write_p99_us": _p99(t_wr)}


def main(argv=None) -> int:
    from brdct_common.recording import mf4_available
    frames = _frames(4000)
    cases = [("blf",), ("log",), ("asc",)]
    if mf4_available():
        cases += [("mf4",), ("blf", "log", "mf4")]
    rows = [(",".join(c), measure(c, frames)) for c in cases]
    if mf4_available():
        rows.append(("mf4 (python-can MF4Writer per frame)", measure_plain_mf4(frames)))
    print(f"{'writers':<40} {'record us/frame':>16} {'write us/frame median':>22} {'p99':>8}")
    for name, r in rows:
        print(f"{name:<40} {r['record_us']:16.2f} {r['write_us']:22.1f} {r['write_p99_us']:8.1f}")
    if mf4_available():
        batched = dict(rows)["mf4"]["write_us"]
        plain = rows[-1][1]["write_us"]
        print(f"MF4 batched vs python-can MF4Writer: {plain / batched:.0f}x less per frame (same run)")
    else:
        print("MF4: asammdf not installed (the mdf extra); not measured")
    return 0


if __name__ == "__main__":
    sys.exit(main())
