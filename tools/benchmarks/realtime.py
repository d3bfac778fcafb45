"""``brdct benchmark realtime``: the host's real-time floor, then the bench on it.

1. A bare Python 0.5 ms sleep-and-spin loop (``RealTimeClock``, nothing else per tick) in a
   child process with the firmware's real-time setup (``configure_realtime``: SCHED_FIFO
   priority 50 if permitted, the same CPU affinity, mlockall, frozen GC) for ``--bare-seconds``.
   By default the bare loop and the firmware are pinned to CPU 0 and the plant to CPU 1.
2. Right after, on the same host, the two-process bench in real time (``brdct benchmark
   endurance``: firmware and plant over CAN, endurance scenario) for ``--duration``.

Prints the three lateness distributions side by side (p50, p99, p99.9, max, ticks more than
1.5 ms late), the plant's real-time compute p99 (target <= 250 us), the firmware's and the
plant's p99.9 lateness over the bare loop's (target <= 2x), and each fault reset next to the
measured stall that caused it. Asserts nothing (a benchmark); the figures are those of a
shared host, and the table says how loaded it was (load average before and after).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from brdct_common.clock import DeadlineMonitor, RealTimeClock
from brdct_common.realtime import StallLog, configure_realtime
from tools.benchmarks.endurance import format_attribution, run_endurance

PERIOD_S = 0.0005
OVER_S = 0.0015
PLANT_COMPUTE_P99_TARGET_S = 250e-6
LATENESS_RATIO_TARGET = 2.0


def bare_loop(seconds: float, cpus: list[int] | None = None, priority: int = 50) -> dict:
    """The bare loop (run in its own process: it changes this process's scheduling)."""
    rep = configure_realtime(priority=priority, cpus=cpus)
    clock = RealTimeClock(PERIOD_S)
    mon = DeadlineMonitor(PERIOD_S)
    stalls = StallLog(threshold_s=OVER_S - PERIOD_S, over_s=OVER_S)
    perf = time.perf_counter
    n = int(seconds / PERIOD_S)
    clock.restart()
    while clock.tick < n:
        lateness = clock.wait()
        stalls.note(perf(), lateness)
        mon.record(0.0, lateness)
    return {"deadline": mon.summary(), "stalls": stalls.summary(), "realtime": rep.lines(),
            "skipped": clock.skipped}


def _run_bare_child(seconds: float, cpus, out: Path) -> dict:
    path = out / "bare_loop.json"
    cmd = [sys.executable, "-m", "tools.benchmarks.realtime", "--bare-child", str(seconds), "--json", str(path)]
    for c in cpus or ():
        cmd += ["--cpu", str(c)]
    subprocess.run(cmd, check=True, timeout=seconds * 3 + 60)
    return json.loads(path.read_text())


def _row(name: str, d: dict, over: int, ticks: int) -> str:
    us = lambda k: f"{d.get(k, 0.0) * 1e6:10.1f}"          # noqa: E731
    return f"{name:<10}{ticks:>9}{us('lateness_p50_s')}{us('lateness_p99_s')}{us('lateness_p999_s')}" \
           f"{us('lateness_max_s')}{over:>12}"


def lateness_table(bare: dict, res: dict) -> list:
    """The side-by-side table and the target lines."""
    fw = res.get("firmware", {})
    pl = res.get("plant", {})
    rows = [("bare loop", bare["deadline"], bare["stalls"]["over_count"]),
            ("firmware", fw.get("deadline", {}), fw.get("stalls", {}).get("over_count", 0)),
            ("plant", pl.get("plant_tick_compute", {}), pl.get("plant_stalls", {}).get("over_count", 0))]
    lines = [f"{'loop':<10}{'ticks':>9}{'p50 us':>10}{'p99 us':>10}{'p99.9 us':>10}{'max us':>10}{'>1.5 ms':>12}"]
    for name, d, over in rows:
        lines.append(_row(name, d, over, d.get("ticks", 0)))
    base = bare["deadline"].get("lateness_p999_s", 0.0)
    comp = pl.get("plant_tick_compute", {}).get("compute_p99_s")
    if comp is not None:
        lines.append(f"plant real-time compute p99: {comp * 1e6:.1f} us (target <= {PLANT_COMPUTE_P99_TARGET_S * 1e6:.0f} us)")
    for name, d, _ in rows[1:]:
        v = d.get("lateness_p999_s")
        ratio = (v / base) if (v is not None and base > 0) else float("nan")
        lines.append(f"{name} p99.9 lateness / bare loop's: {ratio:.2f}x (target <= {LATENESS_RATIO_TARGET:.0f}x)")
    return lines


def format_report(bare: dict, res: dict, load_before, load_after) -> str:
    lines = [f"real-time benchmark: bare loop {bare['deadline']['ticks'] * PERIOD_S:.0f} s, then the bench "
             f"{res['duration_s']:.0f} s (endurance, bus {res['bus']}); load average before "
             f"{load_before[0]:.2f}, after {load_after[0]:.2f} on {os.cpu_count()} CPUs"]
    lines += [f"bare loop realtime: {x}" for x in bare.get("realtime", [])]
    lines += lateness_table(bare, res)
    fw = res.get("firmware", {})
    pl = res.get("plant", {})
    lines.append(f"bench: {pl.get('upshifts')} up-shifts, {pl.get('downshifts')} down-shifts, "
                 f"{pl.get('fault_resets')} fault resets; plant command timeouts {pl.get('plant_cmd_timeouts')}; "
                 f"firmware final phase {fw.get('final_phase')}, fault code {fw.get('fault_code')}; "
                 f"exits plant {res['plant_exit']} firmware {res['firmware_exit']}")
    if "attribution" in res:
        lines += format_attribution(res["attribution"])
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="brdct benchmark realtime", description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=60.0, help="bench real-time duration [s] (default 60)")
    ap.add_argument("--bare-seconds", type=float, default=20.0, help="bare loop duration [s] (default 20)")
    ap.add_argument("--bus", default="auto")
    ap.add_argument("--channel", default=None)
    ap.add_argument("--out", default="out/realtime")
    ap.add_argument("--cpu", type=int, action="append", default=None,
                    help="CPU affinity of the bare loop and the firmware (repeatable; default 0 on a "
                         "host with 2 or more CPUs)")
    ap.add_argument("--plant-cpu", type=int, action="append", default=None,
                    help="plant CPU affinity (repeatable; default 1 on a host with 2 or more CPUs)")
    ap.add_argument("--no-pinning", action="store_true", help="leave both processes unpinned")
    ap.add_argument("--record", default="blf,log", help="plant CAN log formats (default blf,log)")
    ap.add_argument("--record-writer", default="process", choices=("process", "inline", "both"),
                    help="plant CAN log writers: in a writer process (default), inline in its loop, or "
                         "'both': the bench twice, inline then process, to compare their stalls")
    ap.add_argument("--bare-child", type=float, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--json", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.bare_child is not None:                      # the child: the bare loop only
        Path(args.json).write_text(json.dumps(bare_loop(args.bare_child, args.cpu)))
        return 0
    for name in ("duration", "bare_seconds"):
        if not getattr(args, name) > 0:
            print(f"brdct benchmark realtime: --{name.replace('_', '-')} must be > 0 s, got {getattr(args, name)}",
                  file=sys.stderr)
            return 2
    if not args.no_pinning and (os.cpu_count() or 1) >= 2:
        # one core each: unpinned, the FIFO firmware (priority 50, spinning 150 us before each
        # deadline) preempts the plant (45) whenever the scheduler puts both on one core, and
        # that preemption lands in the plant's compute time (measured: p99 316-355 us
        # unpinned, 282 us pinned, same host)
        args.cpu = args.cpu if args.cpu is not None else [0]
        args.plant_cpu = args.plant_cpu if args.plant_cpu is not None else [1]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    load_before = os.getloadavg()
    bare = _run_bare_child(args.bare_seconds, args.cpu, out)
    writers = ("inline", "process") if args.record_writer == "both" else (args.record_writer,)
    results = {}
    for writer in writers:
        sub = out / ("bench" if len(writers) == 1 else f"bench-{writer}")
        results[writer] = run_endurance(args.duration, sub, bus=args.bus, channel=args.channel, cpus=args.cpu,
                                        plant_cpus=args.plant_cpu, record=args.record, record_writer=writer)
    load_after = os.getloadavg()
    (out / "realtime.json").write_text(json.dumps({"bare_loop": bare, "bench": results}, indent=2, default=str))
    for writer, res in results.items():
        print(f"=== CAN recording {args.record}, {writer} writer")
        print(format_report(bare, res, load_before, load_after))
    if len(results) > 1:
        print("=== stalls by writer (ticks > 1.5 ms late; stalls >= the 1.5 ms command timeout)")
        for writer, res in results.items():
            pl = res.get("plant", {})
            ls = res.get("attribution", {}).get("long_stalls", {})
            print(f"{writer:<8} plant >1.5 ms {pl.get('plant_stalls', {}).get('over_count', 0):>5}  "
                  f"long stalls plant {ls.get('plant', 0):>4} firmware {ls.get('firmware', 0):>4}  "
                  f"fault resets {pl.get('fault_resets')}  up-shifts {pl.get('upshifts')}")
    return 0 if all(r["plant_exit"] == 0 and r["firmware_exit"] == 0 for r in results.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
