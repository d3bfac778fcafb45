"""The issue-12 bad inputs through the real `brdct` entry point (a fresh interpreter, stderr as
a user sees it, logging included): `brdct convert` on a directory without recordings, `brdct dbc
export` to a path that cannot be written, `brdct sweep --address` to a port where no scheduler
listens. Each: exactly one stderr line naming the problem, exit status 2 or 3, no traceback."""
from __future__ import annotations

import subprocess
import sys

import pytest


def _brdct(*argv, cwd):
    return subprocess.run([sys.executable, "-m", "tools.cli", *argv], capture_output=True, text=True,
                          timeout=300, cwd=cwd)


def test_bad_inputs_one_line_no_traceback(tmp_path):
    repo = __import__("pathlib").Path(__file__).resolve().parents[1]
    empty = tmp_path / "empty"
    empty.mkdir()
    blocker = tmp_path / "file"
    blocker.write_text("x")
    cases = [(("convert", str(empty), "--to", "asc"), (2,), "no CAN recording"),
             (("dbc", "export", "--format", "arxml", "--out", str(blocker / "x.arxml")), (2,), str(blocker))]
    try:
        import distributed  # noqa: F401
        cases.append((("sweep", "--samples", "1", "--address", "tcp://127.0.0.1:1", "--connect-timeout", "1",
                       "--out", str(tmp_path / "sw")), (3,), "tcp://127.0.0.1:1"))
    except ImportError:
        pytest.fail("the sweep extra (dask.distributed) is not installed: run scripts/setup.sh")
    for argv, codes, what in cases:
        p = _brdct(*argv, cwd=repo)
        lines = p.stderr.strip().splitlines()
        assert p.returncode in codes, (argv, p.returncode, p.stderr)
        assert len(lines) == 1 and what in lines[0], (argv, p.stderr)
        assert "Traceback" not in p.stderr
