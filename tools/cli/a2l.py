"""``brdct a2l``: write the ASAP2 (A2L) description of the TCU's XCP slave (docs/xcp.md).

The file is rendered from firmware_py/xcp/registry.py, the table the firmware's slave serves,
so addresses, types, limits and CAN ids cannot drift from the firmware."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="brdct a2l", description=__doc__)
    ap.add_argument("--out", "-o", default="-", help="A2L file to write ('-': standard output)")
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from firmware_py.diagnostics.uds_server import software_version
    from firmware_py.xcp.a2l import render_a2l
    text = render_a2l(software_version())
    if args.out == "-":
        sys.stdout.write(text)
        return 0
    out = Path(args.out)
    try:
        out.write_text(text)
    except OSError as exc:
        print(f"brdct a2l: cannot write {out}: {exc.strerror}", file=sys.stderr)
        return 2
    print(f"brdct a2l: wrote {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
