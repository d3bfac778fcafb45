"""Bit-identity check for speed work: run in-process benches with recording and digest their
outputs, so that a change meant only to make the tick faster can be shown to leave every
recorded value unchanged.

    python -m tools.benchmarks.output_identity record REF.json   # before the change
    python -m tools.benchmarks.output_identity check REF.json    # after it: exit 1 on a difference

Digested per run (SHA-256): ``plant_truth.csv`` whole; ``firmware_signals.csv`` without its
``compute_us`` column (a wall-clock figure); ``plant_summary.json`` without its wall-clock keys
(``TIMING_KEYS``) and the parameter file's path; two-process runs also ``firmware_events.jsonl``. Runs: ``RUNS`` (every shift experiment and the
drive-away launch, both variants), each to its end. A digest is a fingerprint of this checkout's
behaviour, not a checked-in expectation: other behaviour changes legitimately change it, so
record the reference on the base commit in the same session.
"""
from __future__ import annotations

import argparse
import csv
import hashlib
import io
import json
import sys
import tempfile
from pathlib import Path

RUNS = tuple((sc, var) for sc in ("upshift-validation", "tieup", "downshift", "launch")
             for var in ("brdct", "conventional"))
TIMING_COLUMNS = ("compute_us",)
TIMING_KEYS = ("wall_time_s", "speed_vs_realtime", "lockstep_wait_s", "lockstep_spin",
               "plant_tick_compute", "plant_stalls", "params_source",
               "can_log_time_origin_unix_s",   # two-process runs: the Unix time of sim time 0
               "build")                        # which build ran: what the comparison varies


def _csv_digest(path: Path, drop: tuple[str, ...]) -> str:
    h = hashlib.sha256()
    with path.open(newline="") as f:
        rows = csv.reader(f)
        header = next(rows)
        keep = [i for i, name in enumerate(header) if name not in drop]
        for row in [header, *rows]:
            h.update((",".join(row[i] for i in keep) + "\n").encode())
    return h.hexdigest()


def _summary_digest(path: Path) -> str:
    d = json.loads(path.read_text())
    for k in TIMING_KEYS:
        d.pop(k, None)
    buf = io.StringIO()
    json.dump(d, buf, sort_keys=True)
    return hashlib.sha256(buf.getvalue().encode()).hexdigest()


def digest_run(scenario: str, variant: str, max_ticks: int = 40000) -> dict:
    from tools.run.inprocess import InProcessBench
    with tempfile.TemporaryDirectory(prefix="brdct_identity_") as tmp:
        out = Path(tmp)
        bench = InProcessBench(scenario, variant, out_dir=out, record=True)
        try:
            bench.run(max_ticks=max_ticks)
        finally:
            signals = bench.fw.signals
            if signals is not None:
                signals.close()      # every row on disk (older InProcessBench.close did not)
            bench.close()
        return {"ticks": bench.tick,
                "plant_truth": _csv_digest(out / "plant_truth.csv", ()),
                "firmware_signals": _csv_digest(out / "firmware_signals.csv", TIMING_COLUMNS),
                "summary": _summary_digest(out / "plant_summary.json")}


def digest_two_process(scenario: str, variant: str) -> dict:
    """The same digests of a two-process lockstep run over brdct_unix (``brdct bench``'s path:
    plant_sim and firmware_py as separate processes)."""
    from tools.run.launcher import run_bench
    with tempfile.TemporaryDirectory(prefix="brdct_identity2_") as tmp:
        out = Path(tmp)
        res = run_bench(scenario, out, bus="brdct_unix", channel=f"identity-{out.name}",
                        variant=variant, quiet=True)
        return {"ticks": res.get("plant", {}).get("ticks") if isinstance(res.get("plant"), dict) else None,
                "plant_truth": _csv_digest(out / "plant_truth.csv", ()),
                "firmware_signals": _csv_digest(out / "firmware_signals.csv", TIMING_COLUMNS),
                "summary": _summary_digest(out / "plant_summary.json"),
                "firmware_events": hashlib.sha256((out / "firmware_events.jsonl").read_bytes()).hexdigest()}


def digest_all(runs=RUNS, max_ticks: int = 40000, two_process=()) -> dict:
    import brdct_common
    import firmware_py
    import plant_sim
    # pure vs compiled (BRDCT_COMPILED=1) is the comparison this tool is most often run for
    print(f"build of the tick: {firmware_py.MODE} (plant physics: {plant_sim.MODE}), "
          f"receive supervision: {brdct_common.MODE}", file=sys.stderr, flush=True)
    out = {}
    for sc, var in runs:
        out[f"{sc}/{var}"] = d = digest_run(sc, var, max_ticks)
        print(f"{sc}/{var}: {d['ticks']} ticks", file=sys.stderr, flush=True)
    for sc, var in two_process:
        out[f"2p:{sc}/{var}"] = digest_two_process(sc, var)
        print(f"two-process {sc}/{var} done", file=sys.stderr, flush=True)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.benchmarks.output_identity")
    ap.add_argument("mode", choices=("record", "check"))
    ap.add_argument("reference", type=Path)
    ap.add_argument("--max-ticks", type=int, default=40000)
    ap.add_argument("--runs", default=None,
                    help="check only these runs, comma-separated SCENARIO/VARIANT (default: all of RUNS)")
    ap.add_argument("--two-process", default="",
                    help="also these runs as two processes over brdct_unix, SCENARIO/VARIANT,...")
    a = ap.parse_args(argv)
    runs = RUNS if a.runs is None else tuple(tuple(r.split("/")) for r in a.runs.split(",") if r)
    two = tuple(tuple(r.split("/")) for r in a.two_process.split(",") if r)
    got = digest_all(runs, max_ticks=a.max_ticks, two_process=two)
    if a.mode == "record":
        a.reference.write_text(json.dumps(got, indent=1, sort_keys=True))
        print(f"recorded {len(got)} runs to {a.reference}")
        return 0
    ref = json.loads(a.reference.read_text())
    ref = {run: v for run, v in ref.items() if run in got}
    bad = [(run, key) for run in ref for key in ref[run] if got[run].get(key) != ref[run][key]]
    for run, key in bad:
        print(f"DIFFERENT {run} {key}")
    print(f"{len(ref)} runs, {'identical' if not bad else f'{len(bad)} differences'}")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
