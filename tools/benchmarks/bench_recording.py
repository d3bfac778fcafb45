"""``brdct benchmark recording``: cost per frame of the CAN recorder's writers (BLF, candump
log, ASC, MF4 batched) against python-can's MF4Writer frame by frame, measured in one run.

Per frame: the tick-path copy (``CanRecorder.record``) and the batch write (``write_pending``,
idle work) with the writers inline, and the same with the writer process (``writer="process"``:
what the loop still pays is packing the frames into the pipe); medians and p99 over batches of
200 48-byte CAN FD frames. ``--lockstep``: the two-process lockstep bench (upshift-validation)
with each recording choice, its speed over real time. Prints numbers, asserts nothing
(docs/recordings.md quotes them)."""
from __future__ import annotations

import json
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


def measure(formats, frames, batch: int = 200, writer: str = "inline") -> dict:
    from brdct_common.recording import CanRecorder
    with tempfile.TemporaryDirectory(prefix="brdct-bench-rec-") as d:
        rec = CanRecorder(d, formats=formats, batch_frames=256, channel="vcan0", time_offset_s=None, writer=writer)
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


def lockstep(cases, repeats: int = 3) -> list:
    """Two-process lockstep bench (upshift-validation over brdct_unix) per recording choice;
    returns [(label, [speed_vs_realtime per repeat], [wall s])], repeats interleaved."""
    from pathlib import Path

    from tools.run.launcher import run_bench
    got = {c: ([], []) for c in cases}
    with tempfile.TemporaryDirectory(prefix="brdct-bench-rec-ls-") as d:
        for k in range(repeats):
            for record, writer in cases:
                out = Path(d) / f"{record.replace(',', '-')}-{writer}-{k}"
                res = run_bench("upshift-validation", out, bus="brdct_unix", quiet=True,
                                extra_plant=["--record", record, "--record-writer", writer])
                pl = json.loads((out / "plant_summary.json").read_text())
                got[(record, writer)][0].append(pl["speed_vs_realtime"])
                got[(record, writer)][1].append(pl["wall_time_s"])
                if res.get("plant_exit", 0) not in (0, None):
                    print(f"lockstep {record} {writer}: plant exit {res.get('plant_exit')}", file=sys.stderr)
    return [(f"{r} ({w} writer)", *got[(r, w)]) for r, w in cases]


def main(argv=None) -> int:
    from brdct_common.recording import mf4_available
    if argv is None:
        argv = sys.argv[1:]
    if "--lockstep" in argv:
        cases = [("blf,log", "inline"), ("blf,log", "process")]
        if mf4_available():
            cases += [("blf,log,mf4", "inline"), ("blf,log,mf4", "process")]
        print(f"{'lockstep bench, recording':<40} {'x real time median':>19} {'min':>6} {'max':>6} {'wall s median':>14}")
        rows = lockstep(cases)
        base = statistics.median(rows[1][1])
        for name, speeds, walls in rows:
            print(f"{name:<40} {statistics.median(speeds):19.2f} {min(speeds):6.2f} {max(speeds):6.2f} "
                  f"{statistics.median(walls):14.1f}")
        for name, speeds, _ in rows:
            print(f"{name}: {statistics.median(speeds) / base:.2f}x the speed of blf,log (process writer)")
        return 0
    frames = _frames(4000)
    cases = [("blf",), ("log",), ("asc",)]
    if mf4_available():
        cases += [("mf4",), ("blf", "log", "mf4")]
    rows = [(",".join(c), measure(c, frames)) for c in cases]
    rows += [(",".join(c) + " (writer process: loop side)", measure(c, frames, writer="process"))
             for c in [("blf", "log")] + ([("blf", "log", "mf4")] if mf4_available() else [])]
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
