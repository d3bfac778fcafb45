"""Output directories of the command-line tools: created and proven writable before any work
starts, so that a run never fails at its end for want of a place to write."""
from __future__ import annotations

from pathlib import Path


def prepare_output_dir(path: str | Path) -> str | None:
    """Create ``path`` and write/remove a probe file; returns None, or a one-line reason."""
    out = Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        return f"cannot write output directory {out}: {exc.strerror or exc}"
    return None
