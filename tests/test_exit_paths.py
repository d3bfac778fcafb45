"""Nothing is lost on the abnormal exit paths: SIGKILL of one process leaves the other to notice
(lockstep peer timeout), flush its recordings and summary and exit non-zero; Ctrl-C (SIGINT) of
the firmware flushes too."""
from __future__ import annotations

import json
import os
import re
import select
import signal
import subprocess
import sys
import time

import pytest

from _signals import sigint_default
from brdct_common.recording import read_can_log, read_signals


def _wait_driving_in_gear_1(pl, timeout_s: float = 120.0) -> str:
    """Block until the plant reports (PROGRESS line on its stderr) the firmware driving in gear
    1, at least 0.5 s of simulated time into the run. That is an event, not a time: from there
    the up-shift scenario still needs the shift request, the whole up-shift and 1.5 s of settle
    (> 2 s simulated, > 4000 lockstep round trips) before the plant may request the stop that
    ends the firmware normally, so both processes are mid-run when the test's signal comes,
    however loaded the machine. Waits on the pipe (select), never sleeps; returns the line."""
    fd = pl.stderr.fileno()
    buf = b""
    seen = []
    deadline = time.monotonic() + timeout_s
    while True:
        remaining = deadline - time.monotonic()
        assert remaining > 0, f"no PROGRESS line in gear 1 within {timeout_s} s: {seen[-5:]}"
        ready, _, _ = select.select([fd], [], [], remaining)
        if not ready:
            continue
        chunk = os.read(fd, 65536)
        assert chunk, f"the plant ended before driving in gear 1 (rc {pl.wait()}): {seen[-5:]}"
        buf += chunk
        *lines, buf = buf.split(b"\n")
        for raw in lines:
            line = raw.decode(errors="replace")
            seen.append(line)
            m = _PROGRESS.match(line)
            if m and float(m["t"]) >= 0.5 and m["phase"] == "ENGAGED" and m["gear"] == "1":
                return line


_PROGRESS = re.compile(r"PROGRESS t=(?P<t>[0-9.]+)s phase=(?P<phase>\S+) gear=(?P<gear>-?\d+)")


def _start(tmp_path, name):
    """Firmware and plant over brdct_unix in lockstep (up-shift scenario), returned once the
    run is well under way (see _wait_driving_in_gear_1). The plant repeats its first tick
    announcement until the firmware answers, so the start order needs no delay."""
    ch = f"exit-{name}-{os.getpid()}-bus"
    out = tmp_path / name
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    fw = subprocess.Popen([sys.executable, "-m", "firmware_py", "--bus", "brdct_unix", "--channel", ch,
                           "--out", str(out), "--peer-timeout", "2"], env=env,
                          stderr=subprocess.PIPE, text=True, preexec_fn=sigint_default)
    pl = subprocess.Popen([sys.executable, "-m", "plant_sim", "--bus", "brdct_unix", "--channel", ch,
                           "--scenario", "upshift-validation", "--out", str(out),
                           "--peer-timeout", "2"], env=env, stderr=subprocess.PIPE,
                          preexec_fn=sigint_default)
    try:
        _wait_driving_in_gear_1(pl)
    except BaseException:
        fw.kill()
        pl.kill()
        raise
    assert fw.poll() is None and pl.poll() is None, "a process ended before the signal"
    return fw, pl, out


@pytest.mark.slow
def test_sigkill_plant_firmware_flushes_and_exits(tmp_path):
    fw, pl, out = _start(tmp_path, "killplant")
    pl.send_signal(signal.SIGKILL)
    pl.wait(timeout=10)
    rc = fw.wait(timeout=30)
    assert rc == 1
    summary = json.loads((out / "firmware_summary.json").read_text())
    assert "no plant tick" in summary["error"]
    assert summary["ticks"] > 500
    sig = read_signals(out / "firmware_signals.csv")
    assert len(sig["time_s"]) == summary["ticks"]                  # every tick recorded and flushed
    assert (out / "firmware_events.jsonl").read_text().count('"event": "phase"') >= 2


@pytest.mark.slow
def test_sigkill_firmware_plant_flushes_recordings(tmp_path):
    fw, pl, out = _start(tmp_path, "killfw")
    fw.send_signal(signal.SIGKILL)
    fw.wait(timeout=10)
    rc = pl.wait(timeout=30)
    assert rc == 1
    summary = json.loads((out / "plant_summary.json").read_text())
    assert "LockstepTimeout" in summary["error"]
    frames = list(read_can_log(out / "can.log"))
    assert len(frames) > 1000
    truth = read_signals(out / "plant_truth.csv")
    assert len(truth["time_s"]) == summary["ticks"]


@pytest.mark.slow
def test_ctrl_c_firmware_flushes(tmp_path):
    fw, pl, out = _start(tmp_path, "sigint")
    fw.send_signal(signal.SIGINT)
    rc = fw.wait(timeout=30)
    assert rc == 1
    summary = json.loads((out / "firmware_summary.json").read_text())
    assert summary["error"].startswith("interrupted")
    rows = len(read_signals(out / "firmware_signals.csv")["time_s"])
    # every counted tick is recorded and flushed; SIGINT lands anywhere in a tick, so the
    # interrupted tick may have recorded its row before the loop counted it (firmware_py/
    # process.py counts a tick after send_tcu_done)
    assert summary["ticks"] <= rows <= summary["ticks"] + 1, (rows, summary["ticks"])
    pl.wait(timeout=30)                                             # the plant notices and ends too
    assert (out / "plant_summary.json").exists()
