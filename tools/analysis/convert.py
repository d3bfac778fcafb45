"""``brdct convert RUN_DIR --to asc|blf|mf4|csv``: a run's CAN recording in another format.

The source is the run's most complete recording: ``can.blf``, else ``can.mf4``, ``can.log``,
``can.asc`` (``--from FILE`` names another). Frames are read with python-can's readers and
written with its writers (``can.Logger``; MF4 through brdct_common.recording's batched
MF4Writer), so timestamps (absolute: wall-clock start + simulated time), channel, direction
(Tx/Rx) and the FD/BRS/ESI flags carry over. ``csv`` is decoded with the DBC: one file per
message, ``<out>/<MESSAGE>.csv``, ``timestamp_s`` first, physical values in DBC units.

``--drop-lockstep`` leaves out the simulation's lockstep clock frames (the messages with
``BrdctLockstepOnly`` = Yes in the DBC: LOCKSTEP_PLANT_TICK 0x10, LOCKSTEP_TCU_DONE 0x11).

Bad input (one line on stderr, exit 2): no recording in RUN_DIR, an unknown format, an output
that exists (without ``--force``) or cannot be written, the source format as target.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import can

SOURCES = ("can.blf", "can.mf4", "can.log", "can.asc")
TARGETS = ("asc", "blf", "mf4", "csv", "log")


class ConvertError(Exception):
    """The conversion cannot run as asked (message names the file or option)."""


def find_source(run_dir: Path) -> Path:
    """The run's most complete recording (BLF, then MF4, candump log, ASC)."""
    if not run_dir.is_dir():
        raise ConvertError(f"{run_dir}: not a directory")
    for name in SOURCES:
        if (run_dir / name).is_file():
            return run_dir / name
    raise ConvertError(f"{run_dir}: no CAN recording ({', '.join(SOURCES)}) in this directory")


def lockstep_ids(db) -> frozenset:
    """Frame ids of the lockstep-only messages (DBC attribute BrdctLockstepOnly = Yes)."""
    from brdct_common.dbc import message_timing
    return frozenset(m.frame_id for m in db.messages if message_timing(m).lockstep_only)


def _frames(source: Path, drop: frozenset):
    from brdct_common.recording import read_can_log
    for msg in read_can_log(source, strict=False):
        if msg.arbitration_id not in drop:
            yield msg


def convert(source: Path, target_fmt: str, out: Path, db, drop_lockstep: bool = False) -> dict:
    """Write the frames of ``source`` to ``out`` in ``target_fmt``; returns counts and paths."""
    from brdct_common.recording import CanRecorder
    drop = lockstep_ids(db) if drop_lockstep else frozenset()
    if target_fmt == "csv":
        return _to_csv(source, out, db, drop)
    out.parent.mkdir(parents=True, exist_ok=True)
    # CanRecorder writes <dir>/<stem>.<fmt>; the frames keep their own timestamps and channel
    rec = CanRecorder(out.parent, basename=out.name[: -len(f".{target_fmt}")], formats=(target_fmt,))
    try:
        n = 0
        for msg in _frames(source, drop):
            rec.on_message(msg)
            n += 1
    finally:
        rec.close()
    return {"frames": n, "written": [str(out)]}


def _to_csv(source: Path, out_dir: Path, db, drop: frozenset) -> dict:
    import numpy as np
    columns: dict = {}
    n = failed = 0
    for msg in _frames(source, drop):
        try:
            m = db.get_message_by_frame_id(msg.arbitration_id)
            values = m.decode(bytes(msg.data), decode_choices=False)
        except Exception:  # unknown id or undecodable frame: counted, not fatal
            failed += 1
            continue
        cols = columns.setdefault(m.name, {"timestamp_s": [], "is_rx": [], **{s.name: [] for s in m.signals}})
        cols["timestamp_s"].append(msg.timestamp)
        cols["is_rx"].append(1.0 if msg.is_rx else 0.0)
        for k, v in values.items():
            cols[k].append(float(v))
        n += 1
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for name, cols in columns.items():
        path = out_dir / f"{name}.csv"
        data = np.column_stack([np.asarray(v, dtype=float) for v in cols.values()])
        fmts = ["%.6f", "%d"] + ["%.9g"] * (len(cols) - 2)
        np.savetxt(path, data, delimiter=",", header=",".join(cols), comments="", fmt=fmts)
        written.append(str(path))
    return {"frames": n, "undecoded": failed, "written": written}


class _Parser(argparse.ArgumentParser):
    def error(self, message):              # one line, exit 2
        print(f"brdct convert: {message}", file=sys.stderr)
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="brdct convert", description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir", type=Path, help="a bench output directory (holds can.blf / can.log / ...)")
    ap.add_argument("--to", required=True, choices=TARGETS, help="target format")
    ap.add_argument("--from", dest="source", type=Path, default=None,
                    help="source recording (default: the run's can.blf, can.mf4, can.log or can.asc)")
    ap.add_argument("--out", type=Path, default=None,
                    help="output file (csv: directory); default RUN_DIR/can.<fmt> (csv: RUN_DIR/can_csv)")
    ap.add_argument("--drop-lockstep", action="store_true", help="leave out the lockstep clock frames")
    ap.add_argument("--force", action="store_true", help="overwrite an existing output")
    ap.add_argument("--dbc", type=Path, default=None, help="DBC file (default dbc/brdct_bench.dbc)")
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from brdct_common.dbc import DbcError, load_database
    from brdct_common.recording import mf4_available
    try:
        source = args.source if args.source is not None else find_source(args.run_dir)
        if not source.is_file():
            raise ConvertError(f"--from {source}: no such file")
        if source.suffix == f".{args.to}":
            raise ConvertError(f"{source} is already {args.to}; choose another --to")
        if args.to == "mf4" and not mf4_available():
            raise ConvertError("--to mf4 needs the Python package asammdf (pip install 'brdct[mdf]')")
        if source.suffix == ".mf4" and not mf4_available():
            raise ConvertError(f"{source}: reading MF4 needs the Python package asammdf (pip install 'brdct[mdf]')")
        out = args.out or (args.run_dir / ("can_csv" if args.to == "csv" else f"can.{args.to}"))
        if args.to != "csv" and out.suffix != f".{args.to}":
            raise ConvertError(f"--out {out}: must end in .{args.to}")
        if out.exists() and not args.force and not (args.to == "csv" and out.is_dir() and not any(out.iterdir())):
            raise ConvertError(f"{out} exists; use --force to overwrite or --out for another path")
        db = load_database(args.dbc)
        result = convert(source, args.to, out, db, args.drop_lockstep)
    except (ConvertError, DbcError) as exc:
        print(f"brdct convert: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"brdct convert: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    extra = f", {result['undecoded']} not decoded" if "undecoded" in result else ""
    print(f"brdct convert: {result['frames']} frames from {source}{extra} -> "
          + (str(out) if args.to != "csv" else f"{len(result['written'])} CSV files in {out}"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
