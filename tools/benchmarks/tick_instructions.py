"""Run the in-process lockstep bench for a fixed number of ticks, for instruction counting.

Instructions per in-process tick are load independent, unlike wall time on a shared host:

    valgrind --tool=callgrind --callgrind-out-file=a.out python -m tools.benchmarks.tick_instructions --ticks 1000
    valgrind --tool=callgrind --callgrind-out-file=b.out python -m tools.benchmarks.tick_instructions --ticks 3000
    Ir per tick = (Ir(b) - Ir(a)) / 2000     (start-up cancels)

``--profile`` prints a cProfile of the ticks instead (start-up excluded).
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
    a = ap.parse_args(argv)
    import tempfile
    from pathlib import Path
    from tools.run.inprocess import InProcessBench
    tmp = tempfile.TemporaryDirectory(prefix="brdct_ir_") if a.record else None
    bench = InProcessBench(a.scenario, a.variant, bus=a.bus,
                           out_dir=Path(tmp.name) if tmp else None, record=a.record)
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


if __name__ == "__main__":
    raise SystemExit(main())
