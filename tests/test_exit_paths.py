"""Nothing is lost on the abnormal exit paths: SIGKILL of one process leaves the other to notice
(lockstep peer timeout), flush its recordings and summary and exit non-zero; Ctrl-C (SIGINT) of
the firmware flushes too."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from brdct_common.recording import read_can_log, read_signals


def _start(tmp_path, name):
    ch = f"exit-{name}-{os.getpid()}-bus"
    out = tmp_path / name
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    fw = subprocess.Popen([sys.executable, "-m", "firmware_py", "--bus", "brdct_unix", "--channel", ch,
                           "--out", str(out), "--peer-timeout", "2"], env=env,
                          stderr=subprocess.PIPE, text=True)
    time.sleep(0.5)
    pl = subprocess.Popen([sys.executable, "-m", "plant_sim", "--bus", "brdct_unix", "--channel", ch,
                           "--scenario", "upshift-validation", "--out", str(out), "--quiet",
                           "--peer-timeout", "2"], env=env, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        p = out / "plant_truth.csv"
        if p.exists() and p.stat().st_size > 200_000:      # well into the run
            break
        time.sleep(0.1)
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
    assert len(read_signals(out / "firmware_signals.csv")["time_s"]) == summary["ticks"]
    pl.wait(timeout=30)                                             # the plant notices and ends too
    assert (out / "plant_summary.json").exists()
