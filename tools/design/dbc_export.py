"""``brdct dbc export --format arxml|kcd|sym|xlsx --out FILE``: the DBC in another tool's format.

The conversion is canmatrix's (``canmatrix.formats``: ARXML = AUTOSAR 4 system description,
KCD = Kayak, SYM = PCAN Symbol Editor, XLSX = Vector-style spread sheet). No format carries
everything a DBC does; :func:`round_trip_losses` finds what one drops by writing the file,
reading it back with canmatrix and comparing field by field with the DBC as canmatrix read it.
``brdct dbc export`` prints that list after each export, ``brdct dbc losses`` prints it for every
format, and docs/can_contract.md ("Other formats") holds the measured list (a test keeps it in
step with :data:`DOCUMENTED_LOSSES`).

Bad input (one line on stderr, exit 2): unknown format or subcommand, output that cannot be
written (directory missing or read-only), a DBC that does not load.
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path

FORMATS = ("arxml", "kcd", "sym", "xlsx")
UNREADABLE = "not readable back by canmatrix"

#: What each format loses in a canmatrix round trip of dbc/brdct_bench.dbc (measured by
#: round_trip_losses, the kinds of loss only; tests/test_dbc_tools.py checks this table against
#: a fresh measurement). docs/can_contract.md explains each.
_ATTRIBUTES_LOST = frozenset({"attribute BrdctCycleTimeUs", "attribute BrdctE2E", "attribute BrdctLockstepOnly",
                              "attribute BrdctTimeoutUs", "attribute CANFD_BRS", "attribute GenMsgSendType",
                              "attribute BrdctE2EDataId", "attribute BrdctE2EDataIdMode", "attribute BrdctE2EMaxDeltaCounter", "attribute BrdctE2EWindowSize", "attribute BrdctE2EMinOkStateInit", "attribute BrdctE2EMaxErrorStateInit", "attribute BrdctE2EMinOkStateValid", "attribute BrdctE2EMaxErrorStateValid", "attribute BrdctE2EMinOkStateInvalid", "attribute BrdctE2EMaxErrorStateInvalid"})
DOCUMENTED_LOSSES = {
    "arxml": _ATTRIBUTES_LOST | {"frame cycle_time", "frame name", "signal factor", "signal max",
                                 "signal min", "signal receivers", "signal size"},
    "kcd": _ATTRIBUTES_LOST | {"frame is_fd", "signal factor", "signal max"},
    "sym": _ATTRIBUTES_LOST | {"frame is_fd", "frame transmitters", "signal receivers"},
    "xlsx": frozenset({UNREADABLE}),
}

# what is compared per frame and per signal (canmatrix attribute names)
FRAME_FIELDS = ("is_fd", "size", "cycle_time", "transmitters", "comment")
SIGNAL_FIELDS = ("start_bit", "size", "is_little_endian", "is_signed", "factor", "offset", "min", "max",
                 "unit", "receivers", "values", "comment")
CUSTOM_ATTRIBUTES = ("BrdctCycleTimeUs", "BrdctTimeoutUs", "BrdctE2E", "BrdctE2EDataId", "BrdctE2EDataIdMode",
                     "BrdctE2EMaxDeltaCounter", "BrdctE2EWindowSize", "BrdctE2EMinOkStateInit",
                     "BrdctE2EMaxErrorStateInit", "BrdctE2EMinOkStateValid", "BrdctE2EMaxErrorStateValid",
                     "BrdctE2EMinOkStateInvalid", "BrdctE2EMaxErrorStateInvalid", "BrdctLockstepOnly",
                     "CANFD_BRS", "GenMsgSendType")


class ExportError(Exception):
    """Export cannot run as asked (message names the file or format)."""


def load_matrix(dbc_path: Path | None = None):
    """The DBC as canmatrix reads it (one CanMatrix)."""
    import canmatrix.formats
    from brdct_common.dbc import DEFAULT_DBC_PATH
    path = Path(dbc_path) if dbc_path is not None else DEFAULT_DBC_PATH
    try:
        return canmatrix.formats.loadp_flat(str(path))
    except OSError as exc:
        raise ExportError(f"{path}: {exc.strerror or exc}") from None


def export(matrix, fmt: str, out: Path) -> None:
    """Write ``matrix`` as ``fmt`` to ``out`` (canmatrix.formats.dumpp)."""
    import canmatrix.formats
    if fmt not in FORMATS:
        raise ExportError(f"unknown format {fmt!r}; expected one of {', '.join(FORMATS)}")
    canmatrix.formats.dumpp({"": matrix}, str(out), export_type=fmt)


def _norm(v):
    if isinstance(v, float):
        return None if math.isnan(v) else round(v, 12)
    if hasattr(v, "__float__") and not isinstance(v, (bool, int, str)):
        return round(float(v), 12)         # canmatrix uses decimal.Decimal for factor/min/max
    if isinstance(v, (list, tuple, set)):
        return tuple(sorted(str(x) for x in v))
    if isinstance(v, dict):
        return tuple(sorted((str(k), str(x)) for k, x in v.items()))
    if v == "":
        return None
    return v


def _frame_attr(frame, name: str, matrix):
    """The frame's attribute with the database default (what a DBC reader sees)."""
    v = frame.attribute(name, db=matrix)
    return None if v is None else str(v)


def compare(a, b) -> dict[str, list[str]]:
    """What ``b`` (a re-imported matrix) does not carry of ``a``: {what: [frame or
    frame.signal names]}, e.g. ``{"frame is_fd": ["BENCH_SENSORS", ...]}``."""
    seen: dict[str, set] = {}

    def note(what: str, name: str) -> None:
        seen.setdefault(what, set()).add(name)

    fa = {f.arbitration_id.id: f for f in a.frames}
    fb = {f.arbitration_id.id: f for f in b.frames}
    for fid, f in fa.items():
        g = fb.get(fid)
        if g is None:
            note("frame", f.name)
            continue
        if f.name != g.name:
            note("frame name", f.name)
        for k in FRAME_FIELDS:
            if _norm(getattr(f, k)) != _norm(getattr(g, k)):
                note(f"frame {k}", f.name)
        for k in CUSTOM_ATTRIBUTES:
            if _frame_attr(f, k, a) is not None and _frame_attr(f, k, a) != _frame_attr(g, k, b):
                note(f"attribute {k}", f.name)
        sb = {s.name: s for s in g.signals}
        for s in f.signals:
            t = sb.get(s.name)
            if t is None:
                note("signal", f"{f.name}.{s.name}")
                continue
            for k in SIGNAL_FIELDS:
                if _norm(getattr(s, k)) != _norm(getattr(t, k)):
                    note(f"signal {k}", f"{f.name}.{s.name}")
    return {what: sorted(names) for what, names in sorted(seen.items())}


def format_losses(lost: dict[str, list[str]]) -> str:
    if not lost:
        return "nothing lost"
    return "; ".join(f"{what} ({len(n)}: {', '.join(n[:3])}{', ...' if len(n) > 3 else ''})" if n else what
                     for what, n in lost.items())


def round_trip_losses(fmt: str, dbc_path: Path | None = None) -> dict[str, list[str]]:
    """Export the DBC as ``fmt``, read it back with canmatrix, return what was lost
    (:func:`compare`; ``{"not readable back by canmatrix: ...": []}`` if the read fails)."""
    import canmatrix.formats
    src = load_matrix(dbc_path)
    with tempfile.TemporaryDirectory(prefix="brdct-dbc-") as tmp:
        out = Path(tmp) / f"brdct_bench.{fmt}"
        export(src, fmt, out)
        try:
            back = canmatrix.formats.loadp_flat(str(out))
        except Exception as exc:  # canmatrix's reader of that format fails on its own output
            return {f"{UNREADABLE} ({type(exc).__name__}: {str(exc).splitlines()[0]})": []}
    return compare(src, back)


class _Parser(argparse.ArgumentParser):
    def error(self, message):              # one line, exit 2
        print(f"brdct dbc: {message}", file=sys.stderr)
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="brdct dbc", description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True, parser_class=_Parser)
    ex = sub.add_parser("export", help="write the DBC as ARXML, KCD, SYM or XLSX (canmatrix)")
    ex.add_argument("--format", required=True, choices=FORMATS)
    ex.add_argument("--out", type=Path, default=None, help="output file (default ./brdct_bench.<format>)")
    ex.add_argument("--dbc", type=Path, default=None, help="source DBC (default dbc/brdct_bench.dbc)")
    lo = sub.add_parser("losses", help="round-trip every format and print what each cannot carry")
    lo.add_argument("--dbc", type=Path, default=None)
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        import canmatrix.formats  # noqa: F401
    except ImportError as exc:
        print(f"brdct dbc: needs the Python package canmatrix (pip install 'brdct[dbc]'; "
              f"scripts/setup.sh installs it): {exc}", file=sys.stderr)
        return 2
    try:
        if args.cmd == "losses":
            for fmt in FORMATS:
                lost = round_trip_losses(fmt, args.dbc)
                print(f"{fmt}: {format_losses(lost)}")
            return 0
        from brdct_common.dbc import DEFAULT_DBC_PATH
        out = args.out if args.out is not None else Path(DEFAULT_DBC_PATH.stem + f".{args.format}")
        if out.suffix.lower() != f".{args.format}":
            raise ExportError(f"--out {out}: must end in .{args.format} (canmatrix picks the writer by suffix)")
        if not out.parent.is_dir() and str(out.parent) not in ("", "."):
            raise ExportError(f"--out {out}: directory {out.parent} does not exist")
        try:
            with open(out, "ab"):
                pass
        except OSError as exc:
            raise ExportError(f"--out {out}: cannot write: {exc.strerror or exc}") from None
        export(load_matrix(args.dbc), args.format, out)
        lost = round_trip_losses(args.format, args.dbc)
    except ExportError as exc:
        print(f"brdct dbc: {exc}", file=sys.stderr)
        return 2
    print(f"brdct dbc: wrote {out}")
    print(f"{args.format} cannot carry (canmatrix round trip): {format_losses(lost)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
