"""A running firmware process on a fresh brdct_unix bus with a udsoncan tester attached
(tests of firmware_py/diagnostics). The tester's bus is opened before the firmware starts, so
the tester hears every frame; readiness is the first answered TesterPresent (an event), not a
sleep."""
from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import udsoncan.exceptions as ux

from brdct_common.transport import open_bus
from tools.cli.diag import uds_client
from tools.run.launcher import resolve_bus

TCU_STATUS_ID = 0x120        # dbc/brdct_bench.dbc: BO_ 288 TCU_STATUS, cyclic from the TCU


@contextlib.contextmanager
def firmware_with_tester(out: Path, *, dtc_file=None, security_file=None, env_path=None, extra=(),
                         bus_kind="brdct_unix", channel=None, attempts=30, request_timeout_s=10.0,
                         start_timeout_s=None):
    """Yield (client, proc) for a real-time firmware process alone on the bus.

    ``start_timeout_s``: first wait (bounded) for the firmware's first cyclic frame (TCU_STATUS)
    before the first TesterPresent: its start-up (imports, DBC) takes minutes in the TCG VM,
    much longer than ``attempts`` requests would wait."""
    iface, channel = resolve_bus(bus_kind, channel)
    out.mkdir(parents=True, exist_ok=True)
    # the tester hears only the TCU's responses (a kernel filter on SocketCAN)
    bus = open_bus(iface, channel, can_filters=[{"can_id": 0x7E8, "can_mask": 0x7FF, "extended": False}])
    watch = None
    if start_timeout_s is not None:
        watch = open_bus(iface, channel, can_filters=[{"can_id": TCU_STATUS_ID, "can_mask": 0x7FF,
                                                        "extended": False}])
    cmd = [sys.executable, "-m", "firmware_py", "--bus", iface, "--channel", channel, "--clock", "realtime",
           "--out", str(out), *extra]
    if dtc_file is not None:
        cmd += ["--dtc-file", str(dtc_file)]
    if security_file is not None:
        cmd += ["--security", str(security_file)]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    if env_path is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(env_path), env.get("PYTHONPATH", "")])
    client = uds_client(bus, security_file=security_file, request_timeout_s=request_timeout_s)
    proc = None
    try:
        with client:
            proc = subprocess.Popen(cmd, env=env, stderr=open(out / "firmware.stderr", "w"))
            if watch is not None:
                deadline = time.monotonic() + start_timeout_s
                while watch.recv(1.0) is None:      # the first TCU_STATUS: the firmware's loop runs
                    if proc.poll() is not None:
                        raise RuntimeError(f"firmware exited {proc.returncode}: "
                                           + (out / "firmware.stderr").read_text()[-2000:])
                    if time.monotonic() > deadline:
                        raise RuntimeError(f"no TCU_STATUS frame within {start_timeout_s:.0f} s of the "
                                           "firmware's start")
                watch.shutdown()
                watch = None
            for _ in range(attempts):               # bounded: attempts x request_timeout_s
                if proc.poll() is not None:
                    raise RuntimeError(f"firmware exited {proc.returncode}: "
                                       + (out / "firmware.stderr").read_text()[-2000:])
                try:
                    client.tester_present()
                    break
                except ux.TimeoutException:
                    continue
            else:
                raise RuntimeError("firmware never answered TesterPresent")
            yield client, proc
    finally:
        if proc is not None and proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        bus.shutdown()
        if watch is not None:
            watch.shutdown()


def raw_request(client, payload: bytes, timeout_s: float = 10.0) -> bytes | None:
    """Send ``payload`` as it is and return the raw response (None: nothing within timeout_s)."""
    conn = client.conn
    conn.empty_rxqueue()
    conn.send(payload)
    return conn.wait_frame(timeout=timeout_s)
