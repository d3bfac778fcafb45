"""The two-process runner's supervision (tools.run.launcher.supervise): a run that hangs without
a word is still stopped at its deadline, and a child that writes a lot to stderr is neither
blocked on a full pipe nor loses its lines."""
from __future__ import annotations

import subprocess
import sys
import time

from tools.run.launcher import supervise


def _child(code: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", code], stderr=subprocess.PIPE, text=True)


def test_silent_hang_is_stopped_at_the_deadline():
    """Neither process prints anything and neither ends: the deadline alone must stop both
    (the old loop only looked at the clock when a line arrived, so it waited forever)."""
    pl = _child("import time; time.sleep(600)")
    fw = _child("import time; time.sleep(600)")
    st = supervise(pl, fw, time.monotonic() + 1.0, what="silent run")
    assert st.interrupted
    assert pl.poll() is not None and fw.poll() is not None
    assert "exceeded its wall-time limit" in st.plant_log[-1]


def test_chatty_children_are_read_to_the_end():
    """The firmware writes 1 MB to stderr (far more than a pipe holds) before it exits; the
    plant reports progress and a last line. Nothing blocks, nothing is lost, PROGRESS lines go
    to the callback and not into the log."""
    fw = _child("import sys\nfor k in range(20000): print(f'fw line {k} ' + 'x' * 40, file=sys.stderr)")
    pl = _child("import sys\nfor k in range(3): print(f'PROGRESS t={k}', file=sys.stderr)\n"
                "print('plant done', file=sys.stderr)")
    seen = []
    st = supervise(pl, fw, time.monotonic() + 600.0, progress=seen.append)
    assert not st.interrupted and pl.returncode == 0 and fw.returncode == 0
    assert seen == ["t=0", "t=1", "t=2"]
    assert st.plant_log == ["plant done"]
    assert len(st.firmware_log) == 20000 and st.firmware_log[-1].startswith("fw line 19999 ")
