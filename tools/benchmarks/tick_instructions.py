"""Run the in-process lockstep bench for a fixed number of ticks, for instruction counting.

Instructions per in-process tick are load independent, unlike wall time on a shared host:

    valgrind --tool=callgrind --callgrind-out-file=a.out python -m tools.benchmarks.tick_instructions --ticks 1000
    valgrind --tool=callgrind --callgrind-out-file=b.out python -m tools.benchmarks.tick_instructions --ticks 3000
    Ir per tick = (Ir(b) - Ir(a)) / 2000     (start-up cancels)

``--profile`` prints a cProfile of the ticks instead (start-up excluded).

``--opcodes`` counts the bytecodes the interpreter executes per tick, by file and by function
(sys.settrace with per-opcode events, after ``--warmup`` ticks). Like the instruction count it
does not depend on the host's load, it needs no valgrind, and it names the Python code that
costs: on CPython 3.11 most of a tick's machine instructions are the evaluation loop's
(callgrind: ~58 % in _PyEval_EvalFrameDefault itself), so bytecodes per tick track its time.
Tracing makes the run ~50x slower; the counts, not the time, are the result.
"""
from __future__ import annotations

import argparse


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.benchmarks.tick_instructions")
    ap.add_argument("--ticks", type=int, default=1000)
    ap.add_argument("--scenario", default="upshift-validation")
    ap.add_argument("--variant", default="brdct")
    ap.add_argument("--bus", default="virtual")
    ap.add_argument("--record", action="store_true", help="record truth and signals (to a temp dir)")
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--opcodes", action="store_true", help="bytecodes per tick by file and function")
    ap.add_argument("--warmup", type=int, default=200, help="--opcodes: ticks run untraced first")
    ap.add_argument("--top", type=int, default=40, help="--opcodes: functions listed")
    a = ap.parse_args(argv)
    import tempfile
    from pathlib import Path
    from tools.run.inprocess import InProcessBench
    tmp = tempfile.TemporaryDirectory(prefix="brdct_ir_") if a.record else None
    bench = InProcessBench(a.scenario, a.variant, bus=a.bus,
                           out_dir=Path(tmp.name) if tmp else None, record=a.record)
    if a.opcodes:
        while bench.tick < a.warmup and bench.step():
            pass
        counts = count_opcodes(bench, a.ticks)
        bench.close()
        if tmp is not None:
            tmp.cleanup()
        print_opcodes(counts, a.ticks, a.top)
        return 0
    prof = None
    if a.profile:
        import cProfile
        prof = cProfile.Profile()
        prof.enable()
    while bench.tick < a.ticks and bench.step():
        pass
    if prof is not None:
        prof.disable()
        import pstats
        pstats.Stats(prof).sort_stats("tottime").print_stats(45)
    print(f"{bench.tick} ticks")
    if tmp is not None:
        # the recordings are thrown away: do not format the unwritten rows at close (that
        # would count a one-off write of every row into the run's instructions)
        bench.fw.signals = None
    bench.close()
    if tmp is not None:
        tmp.cleanup()
    return 0


def count_opcodes(bench, ticks: int) -> dict:
    """Bytecodes executed in ``ticks`` further lockstep ticks of ``bench``, per (file, function)."""
    import sys
    counts: dict = {}

    def trace(frame, event, arg):
        if event == "call":
            frame.f_trace_opcodes = True
            frame.f_trace_lines = False
            return trace
        if event == "opcode":
            key = frame.f_code
            counts[key] = counts.get(key, 0) + 1
        return trace

    end = bench.tick + ticks
    sys.settrace(trace)
    try:
        while bench.tick < end and bench.step():
            pass
    finally:
        sys.settrace(None)
    return counts


def print_opcodes(counts: dict, ticks: int, top: int) -> None:
    import os
    root = os.getcwd() + os.sep
    by_func: dict = {}
    for code, n in counts.items():
        key = (code.co_filename.replace(root, ""), code.co_name)
        by_func[key] = by_func.get(key, 0) + n
    total = sum(by_func.values())
    by_file: dict = {}
    for (f, _), n in by_func.items():
        by_file[f] = by_file.get(f, 0) + n
    print(f"bytecodes per tick: {total / ticks:.0f} ({ticks} ticks)")
    print("by file:")
    for f, n in sorted(by_file.items(), key=lambda kv: -kv[1])[:top]:
        print(f"{n / ticks:8.0f} {100 * n / total:5.1f} %  {f}")
    print("by function:")
    for (f, name), n in sorted(by_func.items(), key=lambda kv: -kv[1])[:top]:
        print(f"{n / ticks:8.0f} {100 * n / total:5.1f} %  {f}:{name}")


if __name__ == "__main__":
    raise SystemExit(main())
