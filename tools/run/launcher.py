"""The two-process bench runner behind ``brdct bench SCENARIO`` (tools.cli.bench): start plant
and firmware as two OS processes on one CAN bus, show progress, stop both cleanly (success,
failure, Ctrl-C), leave recordings and result.json. No analysis here: the command does that.

The two processes share nothing but the bus: ``python -m plant_sim`` and ``python -m
firmware_py`` with the same --bus/--channel/--clock. ``--bus auto`` uses SocketCAN vcan0 when it
exists and otherwise the local brdct_unix stand-in (a fresh channel per run, so parallel runs
never hear each other).
"""
from __future__ import annotations

import itertools
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from brdct_common.transport import vcan_available

SCENARIOS = ("launch-forward", "launch-backward", "upshift-validation", "tieup", "demo", "e2e", "idle",
             "endurance")


_run_seq = itertools.count()


def resolve_bus(kind: str, channel: str | None) -> tuple[str, str]:
    """Concrete (interface, channel) for ``--bus``/``--channel``.

    A fresh brdct_unix channel is unique per call (pid, sequence, time), so parallel runs never
    hear each other; it ends in letters because python-can's BLF writer takes a trailing number
    of the channel name as the channel index (16 bit).
    """
    if kind == "auto":
        if vcan_available(channel or "vcan0"):
            return "socketcan", channel or "vcan0"
        kind = "brdct_unix"
        if channel is not None and channel.startswith("vcan"):
            channel = None                    # the vcan name means nothing to the stand-in
    if kind == "brdct_unix":
        return kind, channel or f"bench-{os.getpid()}-{next(_run_seq)}-{time.time_ns() % 10**9}-bus"
    if kind == "socketcan":
        return kind, channel or "vcan0"
    if kind == "virtual":
        raise SystemExit("brdct bench: the 'virtual' bus lives inside one process; two processes need "
                         "socketcan or brdct_unix")
    return kind, channel or "brdct0"


class Supervision:
    """What :func:`supervise` saw: the plant's stderr lines (PROGRESS lines left out), the
    firmware's, and whether the run was cut short (Ctrl-C or the deadline)."""

    def __init__(self) -> None:
        self.plant_log: list[str] = []
        self.firmware_log: list[str] = []
        self.interrupted = False


def _pump(stream, source: str, q: "queue.Queue") -> None:
    # one thread per pipe: a child that fills an unread pipe (64 KiB) would block forever
    for line in stream:
        q.put((source, line.rstrip("\n")))
    q.put((source, None))


def supervise(pl: subprocess.Popen, fw: subprocess.Popen, deadline: float, progress=None,
              what: str = "the run") -> Supervision:
    """Read both children's stderr until the plant's ends, then wait for the firmware; stop both
    (SIGTERM, then SIGKILL after 10 s) on Ctrl-C or at ``deadline`` (``time.monotonic()``), also
    when neither says anything (a silent hang). ``progress(text)`` gets each PROGRESS line."""
    import queue
    import threading
    st = Supervision()
    q: queue.Queue = queue.Queue()
    pumps = [threading.Thread(target=_pump, args=(p.stderr, name, q), daemon=True, name=f"stderr-{name}")
             for p, name in ((pl, "plant"), (fw, "firmware"))]
    for t in pumps:
        t.start()
    try:
        plant_open = True
        while plant_open:
            try:
                source, line = q.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                raise TimeoutError(f"{what} exceeded its wall-time limit") from None
            if line is None:
                if source == "plant":
                    plant_open = False
            elif source == "firmware":
                st.firmware_log.append(line)
            elif line.startswith("PROGRESS"):
                if progress is not None:
                    progress(line[len("PROGRESS "):])
            else:
                st.plant_log.append(line)
            if time.monotonic() > deadline:
                raise TimeoutError(f"{what} exceeded its wall-time limit")
        pl.wait(timeout=max(1.0, deadline - time.monotonic()))
        try:
            fw.wait(timeout=15.0)
        except subprocess.TimeoutExpired:
            fw.send_signal(signal.SIGTERM)
            fw.wait(timeout=10.0)
    except (KeyboardInterrupt, TimeoutError, subprocess.TimeoutExpired) as exc:
        st.interrupted = True
        for p in (pl, fw):
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in (pl, fw):
            try:
                p.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        st.plant_log.append(f"interrupted: {exc!r}")
    # both have exited: their pipes end, the pumps finish
    for t in pumps:
        t.join(timeout=10.0)
    while True:
        try:
            source, line = q.get_nowait()
        except queue.Empty:
            break
        if line is not None and source == "firmware":
            st.firmware_log.append(line)
        elif line is not None and not line.startswith("PROGRESS"):
            st.plant_log.append(line)
    return st


def run_bench(scenario: str, out: Path, *, bus: str = "auto", channel: str | None = None,
              clock: str = "lockstep", variant: str = "brdct", extra_plant: list[str] | None = None,
              extra_firmware: list[str] | None = None, quiet: bool = False,
              timeout_s: float = 1800.0, extra_env: dict[str, str] | None = None) -> dict:
    """Run one scenario with both processes; returns the combined result dict. ``extra_env``:
    variables set for both processes on top of this one's environment."""
    iface, ch = resolve_bus(bus, channel)
    out.mkdir(parents=True, exist_ok=True)
    py = sys.executable
    common = ["--bus", iface, "--channel", ch, "--clock", clock, "--variant", variant]
    fw_cmd = [py, "-m", "firmware_py", *common, "--out", str(out), *(extra_firmware or [])]
    pl_cmd = [py, "-m", "plant_sim", *common, "--scenario", scenario, "--out", str(out),
              *(extra_plant or [])]
    if clock == "realtime":
        fw_cmd.append("--realtime-setup")
        pl_cmd.append("--realtime-setup")
    env = dict(os.environ, PYTHONUNBUFFERED="1", **(extra_env or {}))
    t0 = time.monotonic()
    fw = subprocess.Popen(fw_cmd, env=env, stderr=subprocess.PIPE, text=True)
    time.sleep(0.3 if iface != "socketcan" else 0.1)   # firmware listens before the plant talks
    pl = subprocess.Popen(pl_cmd, env=env, stderr=subprocess.PIPE, text=True)
    status = supervise(pl, fw, t0 + timeout_s, progress=None if quiet or not sys.stderr.isatty() else
                       (lambda last: print(f"\r[{scenario} {variant}] {last:<70}", end="", file=sys.stderr,
                                           flush=True)),
                       what=f"scenario {scenario}")
    if not quiet and sys.stderr.isatty():
        print(file=sys.stderr)
    interrupted = status.interrupted
    plant_log = status.plant_log
    fw_err = "\n".join(status.firmware_log)
    result: dict = {"scenario": scenario, "variant": variant, "bus": iface, "channel": ch,
                    "clock": clock, "out_dir": str(out), "wall_time_s": time.monotonic() - t0,
                    "plant_exit": pl.returncode, "firmware_exit": fw.returncode,
                    "interrupted": interrupted}
    for name in ("plant_summary.json", "firmware_summary.json"):
        p = out / name
        if p.exists():
            result[name.split("_")[0]] = json.loads(p.read_text())
    if (out / "can.log").exists():
        # decoded signals as a columnar file per message, for tools that do not read DBCs
        from brdct_common.dbc import load_database
        from brdct_common.recording import export_decoded_csv
        try:
            result["decoded_signals"] = [os.path.basename(p) for p in
                                         export_decoded_csv(out / "can.log", load_database(), out / "can_signals")]
        except Exception as exc:  # a truncated log after Ctrl-C must not lose the rest
            result["decoded_signals_error"] = f"{type(exc).__name__}: {exc}"
    from brdct_common.provenance import repo_relative, run_provenance
    files = dict(result.get("firmware", {}).get("config_files", {}))
    if result.get("plant", {}).get("params_source"):
        files["bench_params"] = {"path": repo_relative(result["plant"]["params_source"]),
                                 "sha256": result["plant"]["params_sha256"]}
    result["provenance"] = run_provenance(files)
    result["plant_stderr_tail"] = plant_log[-20:]
    result["firmware_stderr_tail"] = fw_err.splitlines()[-20:]
    plant = result.get("plant", {})
    result["success"] = bool(plant.get("success")) and fw.returncode == 0 and not interrupted
    (out / "result.json").write_text(json.dumps(result, indent=2, default=str))
    return result
