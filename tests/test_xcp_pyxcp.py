"""XCP on CAN of the running firmware (firmware_py/xcp), driven by pyxcp as the independent master
over brdct_unix on the second channel (tests/_xcp_master.py says how pyxcp is configured):

- the protocol and the calibration write rules on a firmware alone on the bus (real time):
  CONNECT / GET_STATUS / GET_COMM_MODE_INFO / SYNCH, uploads of measurements and of the
  calibration page, writes refused while CAL/PAG is locked (ERR_ACCESS_LOCKED), to a
  measurement (ERR_WRITE_PROTECTED), outside the limits or over part of a value
  (ERR_OUT_OF_RANGE) without changing the value the tick uses; a valid write reaches the tick;
  wrong keys disconnect, the third locks the seed out;
- on a lockstep bench run (launch-forward, plant and firmware processes): DAQ lists on the
  per-tick and the 10 ms event run for 2 s of simulated time; every tick / every 20th tick is
  sampled, the timestamps are 500 us / 10 ms apart and follow the firmware's tick counter, and
  every sampled value equals the firmware's own log row of that tick; a calibration write
  (force-loop gain) during the run takes effect at one tick boundary, seen in the DAQ and in the
  firmware's signals, which equal those of a run without XCP up to that boundary and differ
  after it; an out-of-limit write during the run is refused and changes nothing.

No wait here can block: the bench runs in a daemon thread joined with a timeout, the DAQ waits
end when the run ends, the master's bus is closed before the bench is joined (a firmware in
lockstep waits up to 1 s per DAQ frame for a reader that stopped reading), and pyxcp requests
time out (tests/_xcp_master.py).
"""
from __future__ import annotations

import csv
import json
import math
import os
import signal
import struct
import subprocess
import sys
import threading

import pytest
from pyxcp.types import XcpResponseError, XcpTimeoutError

from brdct_common.transport import open_bus, second_channel
from firmware_py.calibration import default_calibration_path, load_calibration
from firmware_py.diagnostics.security import development_key
from firmware_py.xcp.registry import by_name
from firmware_py.xcp.slave import XcpSlave
from tools.run.launcher import resolve_bus, run_bench

from _xcp_master import DaqCollector, connect, error_code, xcp_master


def _key(resource, seed):
    return development_key(bytes(seed), resource)


def _f32(raw) -> float:
    return struct.unpack("<f", bytes(raw))[0]


def _upload(m, name):
    item = by_name(name)
    raw = m.shortUpload(item.size, item.address)
    return struct.unpack(item.fmt, bytes(raw))[0]


def _refused(fn, *args) -> str:
    with pytest.raises(XcpResponseError) as exc:
        fn(*args)
    return error_code(exc.value)


def _write(m, name, value):
    c = by_name(name)
    m.setMta(c.address)
    m.download(struct.pack(c.fmt, value))


def _firmware_alone(tmp_path, extra=()):
    iface, ch = resolve_bus("brdct_unix", None)
    xbus = open_bus(iface, second_channel(iface, ch), fd=False)
    cmd = [sys.executable, "-m", "firmware_py", "--bus", iface, "--channel", ch, "--clock", "realtime",
           "--xcp", "--out", str(tmp_path / "fw"), *extra]
    proc = subprocess.Popen(cmd, env=dict(os.environ, PYTHONUNBUFFERED="1"),
                            stderr=open(tmp_path / "firmware.stderr", "w"))
    return xbus, proc


def _stop(proc):
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def test_protocol_security_and_write_limits(tmp_path):
    sec = tmp_path / "security.toml"        # the development key, with a long lockout
    sec.write_text("max_attempts = 3\nlockout_s = 3600.0\n")
    xbus, proc = _firmware_alone(tmp_path, ["--security", str(sec)])
    cal = load_calibration(default_calibration_path("brdct"))
    m = xcp_master(xbus, key_function=_key)
    try:
        with m:
            res = connect(m, alive=lambda: proc.poll() is None)
            assert res.maxCto == 8 and res.maxDto == 8
            assert res.resource.calpag and res.resource.daq
            assert m.getStatus().resourceProtectionStatus.calpag          # locked after CONNECT
            assert m.getCommModeInfo().xcpDriverVersionNumber == 0x10
            assert bytes(m.synch()) == b"\x00"                               # ERR_CMD_SYNCH
            # uploads: the calibration page holds the loaded calibration; the tick counter runs
            assert _upload(m, "force_kp") == pytest.approx(cal.control.force_kp)
            assert _upload(m, "guard_flare_gain") == pytest.approx(cal.closed_loop.guard_flare_gain_Nm_per_rad_s)
            t0 = _upload(m, "ticks")
            m.setMta(by_name("ticks").address)
            assert struct.unpack("<I", bytes(m.upload(4)))[0] > t0
            # locked: refused, nothing changes
            assert _refused(_write, m, "force_kp", 2.0) == "ERR_ACCESS_LOCKED"
            m.cond_unlock("CALPAG")
            assert not m.getStatus().resourceProtectionStatus.calpag
            # out of the limits (0..4), NaN, half a value, a measurement, an unmapped address
            for bad in (4.5, -0.1, math.nan):
                assert _refused(_write, m, "force_kp", bad) == "ERR_OUT_OF_RANGE"
            c = by_name("force_kp")
            m.setMta(c.address)
            assert _refused(m.download, b"\x00\x00") == "ERR_OUT_OF_RANGE"
            m.setMta(by_name("i1_cmd").address)
            assert _refused(m.download, struct.pack("<f", 1.0)) == "ERR_WRITE_PROTECTED"
            m.setMta(0x00300000)
            assert _refused(m.download, struct.pack("<f", 1.0)) == "ERR_OUT_OF_RANGE"
            assert _refused(m.shortUpload, 4, 0x00300000) == "ERR_OUT_OF_RANGE"
            assert _upload(m, "force_kp") == pytest.approx(cal.control.force_kp)
            assert _upload(m, "force_kp_in_effect") == pytest.approx(cal.control.force_kp)
            # a valid write: on the page at once, in the tick after the next tick boundary
            _write(m, "force_kp", 2.0)
            assert _upload(m, "force_kp") == 2.0
            assert _upload(m, "force_kp_in_effect") == 2.0
            # wrong keys: ERR_ACCESS_LOCKED and disconnected; the third locks the seed out
            m.disconnect()
            for attempt in range(3):
                connect(m, alive=lambda: proc.poll() is None)
                seed = m.getSeed(0, 0x01)
                assert seed.length == 4
                wrong = [b ^ 0xFF for b in _key(1, bytes(seed.seed))]
                assert _refused(m.unlock, 4, wrong) == "ERR_ACCESS_LOCKED"
                with pytest.raises(XcpTimeoutError):                   # disconnected: no answer
                    m.getStatus()
            connect(m, alive=lambda: proc.poll() is None)
            assert _refused(m.getSeed, 0, 0x01) == "ERR_RESOURCE_TEMPORARY_NOT_ACCESSIBLE"
            assert _refused(_write, m, "force_kp", 1.0) == "ERR_ACCESS_LOCKED"
            assert _upload(m, "force_kp_in_effect") == 2.0
            m.disconnect()
    finally:
        _stop(proc)
        xbus.shutdown()
    summary = json.loads((tmp_path / "fw" / "xcp_summary.json").read_text())
    assert summary["wrong_keys"] == 3 and summary["lockouts"] == 1
    assert summary["refused_writes"] == 3 and summary["cal_swaps"] == 1


def test_connect_after_timeouts_pairs_each_answer_with_its_request():
    """CONNECTs that time out while the slave does not serve (a lockstep firmware before the
    plant's first tick, a firmware still starting) are answered late, in one burst; pyxcp takes
    answers in arrival order, so without re-pairing every later command would read its
    predecessor's answer. In-process slave of a real firmware process on a virtual bus; it
    serves only after the third CONNECT timed out (an event: the master's timeout callback)."""
    from tools.run.inprocess import InProcessBench
    bench = InProcessBench("upshift-validation")
    channel = f"xcp-resync-{id(bench)}"
    slave = XcpSlave(bench.fw, open_bus("virtual", channel, fd=False))
    mbus = open_bus("virtual", channel, fd=False)
    serving, stop = threading.Event(), threading.Event()
    timeouts = []

    def alive():                     # called by connect() after each CONNECT timeout
        timeouts.append(1)
        if len(timeouts) == 3:
            serving.set()
        return True

    # the slave's idle work takes one command per call; this thread calls it as the firmware's loop would
    def loop():
        if not serving.wait(60.0):
            return
        while not stop.is_set():
            slave.service()
            stop.wait(0.001)
    server = threading.Thread(target=loop, daemon=True)
    server.start()
    m = xcp_master(mbus, timeout_s=2.0, key_function=_key)
    cal = load_calibration(default_calibration_path("brdct"))
    try:
        with m:
            connect(m, attempt_timeout_s=0.2, alive=alive)
            assert len(timeouts) >= 3                  # so 3 CONNECT answers come late
            status = m.getStatus()
            assert status.resourceProtectionStatus.calpag and not status.sessionStatus.daqRunning
            assert _upload(m, "force_kp") == pytest.approx(cal.control.force_kp)
            assert m.getSeed(0, 0x01).length == 4
            m.disconnect()
    finally:
        stop.set()
        server.join(10.0)
        mbus.shutdown()
        slave.close()
        bench.close()
    assert not server.is_alive()


# DAQ layout: (list, event, ODTs of measurement names); ODT 0 of each list carries the timestamp
DAQ_LISTS = ((0, 0, (("fault_code", "target_gear"), ("ticks", "phase", "gear"), ("i1_cmd",), ("T1_est",),
                     ("force_kp_in_effect",))),
             (1, 1, (("phase", "gear"), ("w_ps",))))
LOG_COLUMN = {"phase": "phase", "gear": "gear", "target_gear": "target_gear", "fault_code": "fault",
              "i1_cmd": "i1_cmd", "T1_est": "T1_est", "w_ps": "w_ps"}
TICK_US = 500
DAQ_TICKS = 4000                      # 2 s of simulated time


def _configure_daq(m):
    m.freeDaq()
    m.allocDaq(len(DAQ_LISTS))
    for n, _, odts in DAQ_LISTS:
        m.allocOdt(n, len(odts))
    for n, _, odts in DAQ_LISTS:
        for k, names in enumerate(odts):
            m.allocOdtEntry(n, k, len(names))
    for n, event, odts in DAQ_LISTS:
        for k, names in enumerate(odts):
            m.setDaqPtr(n, k, 0)
            for name in names:
                item = by_name(name)
                m.writeDaq(0xFF, item.size, 0, item.address)
        m.setDaqListMode(0x10, n, event, 1, 0)                 # timestamped, prescaler 1
    pids = {}
    for n, _, _ in DAQ_LISTS:
        pids[n] = m.startStopDaqList(2, n).firstPid            # select
    m.startStopSynch(1)                                         # start the selected lists
    return pids


def _decode(frames, pids):
    """DAQ frames -> per list: [(timestamp us, {name: value})], from the layout configured."""
    by_pid = {}
    for n, _, odts in DAQ_LISTS:
        for k, names in enumerate(odts):
            by_pid[pids[n] + k] = (n, k, names)
    samples = {n: [] for n, _, _ in DAQ_LISTS}
    current = {}
    for f in frames:
        n, k, names = by_pid[f[0]]
        off = 1
        if k == 0:
            ts = struct.unpack_from("<I", f, 1)[0]
            off = 5
            current[n] = (ts, {})
            samples[n].append(current[n])
        values = current[n][1]
        for name in names:
            item = by_name(name)
            values[name] = struct.unpack_from(item.fmt, f, off)[0]
            off += item.size
    return samples


def _list0_count(frames):
    return sum(1 for f in frames if f[0] == 0)


def _log(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


BENCH_TIMEOUT_S = 900.0               # one lockstep bench run, wall time (a loaded host: minutes)


def _bench_thread(out, collector=None, **kw):
    """run_bench in a daemon thread (a run that never returns cannot keep the test process
    alive); ``collector.end_of_source()`` when it returns, so DAQ waits end with the run."""
    result = {}

    def run():
        try:
            result.update(run_bench("launch-forward", out, quiet=True, timeout_s=BENCH_TIMEOUT_S, **kw))
        except BaseException as exc:  # noqa: BLE001 - reported by the test
            result["exception"] = repr(exc)
        finally:
            if collector is not None:
                collector.end_of_source()

    thread = threading.Thread(target=run, name=f"bench-{out.name}", daemon=True)
    thread.start()
    return thread, result


def _join(thread, result):
    thread.join(BENCH_TIMEOUT_S + 120.0)
    assert not thread.is_alive(), f"the bench run {thread.name} did not return within {BENCH_TIMEOUT_S + 120:.0f} s"
    assert "exception" not in result, f"the bench run {thread.name} raised {result['exception']}"
    return result


def _wait_samples(collector, n, what):
    got = collector.wait_count(0, n, BENCH_TIMEOUT_S)
    assert got >= n, (f"{what}: {got} of {n} samples of DAQ list 0 when "
                      + ("the bench run ended" if collector.source_ended else f"{BENCH_TIMEOUT_S:.0f} s had passed"))


@pytest.mark.slow
def test_daq_two_seconds_and_live_calibration_against_firmware_log(tmp_path):
    # The lockstep run does not wait for the master: whatever it simulates while the master
    # connects and configures DAQ is lost to the DAQ. 3.5 s (7000 ticks) left 3000 ticks for
    # that; measured, the DAQ's first tick was 1300-2534 in 4 quiet runs (polling lockstep waits
    # or not) and 3744 in one fresh-clone CI run (3256 of 4001 samples). 8 s leaves ~12 000.
    plant = ["--max-seconds", "8.0"]
    _join(*_bench_thread(tmp_path / "ref", bus="brdct_unix", extra_plant=plant))
    iface, ch = resolve_bus("brdct_unix", None)
    xbus = open_bus(iface, second_channel(iface, ch), fd=False)
    collector = DaqCollector()
    m = xcp_master(xbus, policy=collector, key_function=_key, timeout_s=5.0)
    bench, result = _bench_thread(tmp_path / "xcp", collector, bus=iface, channel=ch, extra_plant=plant,
                                  extra_firmware=["--xcp"])
    try:
        with m:
            connect(m, alive=bench.is_alive)
            pids = _configure_daq(m)
            _wait_samples(collector, DAQ_TICKS // 2, "before the calibration writes")
            # mid-run: a locked write and an out-of-limit write are refused, then the gain is set
            assert _refused(_write, m, "force_kp", 0.3) == "ERR_ACCESS_LOCKED"
            m.cond_unlock("CALPAG")
            assert _refused(_write, m, "force_kp", 10.0) == "ERR_OUT_OF_RANGE"
            _write(m, "force_kp", 0.3)
            _wait_samples(collector, DAQ_TICKS + 1, "after the calibration write")
            # a polite end, not a check: the firmware may have exited since (its run is over)
            try:
                m.startStopSynch(0)
                m.disconnect()
            except XcpTimeoutError:
                pass
    finally:
        # before the join: a bus nobody reads would hold the firmware's DAQ sends (lockstep)
        xbus.shutdown()
        _join(bench, result)
    assert result, "the bench run did not finish"
    with collector.cond:
        frames = list(collector.frames)
    samples = _decode(frames, pids)
    ref_log = _log(tmp_path / "ref" / "firmware_signals.csv")
    log = _log(tmp_path / "xcp" / "firmware_signals.csv")
    dt = 0.0005

    # timing: every tick on event 0, every 20th tick on event 1, 2 s at least, no gap
    tick_samples = samples[0]
    ts0 = [ts for ts, _ in tick_samples]
    assert len(ts0) >= DAQ_TICKS + 1
    assert all(b - a == TICK_US for a, b in zip(ts0, ts0[1:]))
    assert ts0[-1] - ts0[0] >= 2_000_000
    ts1 = [ts for ts, _ in samples[1]]
    assert len(ts1) >= DAQ_TICKS // 20
    assert all(b - a == 20 * TICK_US for a, b in zip(ts1, ts1[1:]))
    assert all(ts % (20 * TICK_US) == 0 for ts in ts1)
    # the timestamp follows the firmware's tick counter one for one
    assert len({v["ticks"] - ts // TICK_US for ts, v in tick_samples}) == 1

    # values: each sample equals the firmware's log row of its tick (float32 of the logged value)
    for lst in (samples[0], samples[1]):
        for ts, values in lst:
            row = log[ts // TICK_US]
            assert float(row["time_s"]) == pytest.approx(ts // TICK_US * dt)
            for name, value in values.items():
                if name in LOG_COLUMN:
                    logged = float(row[LOG_COLUMN[name]])
                    assert value == struct.unpack("<f", struct.pack("<f", logged))[0] \
                        if by_name(name).datatype == "FLOAT32_IEEE" else value == int(logged), (name, ts)
    assert {v["phase"] for _, v in tick_samples} - {0}, "the firmware never left INIT"

    # the calibration: one swap, applied at a tick boundary; the out-of-limit write changed nothing
    summary = json.loads((tmp_path / "xcp" / "xcp_summary.json").read_text())
    assert [s["value"] for s in summary["swaps"]] == [pytest.approx(0.3)]
    boundary = summary["swaps"][0]["applied_after_tick"]
    cal_kp = load_calibration(default_calibration_path("brdct")).control.force_kp
    kp = [(ts // TICK_US, v["force_kp_in_effect"]) for ts, v in tick_samples]
    assert {k for tick, k in kp if tick <= boundary} == {cal_kp}
    assert {k for tick, k in kp if tick > boundary} == {_f32(struct.pack("<f", 0.3))}
    # the firmware's signals: those of the run without XCP up to the boundary, different after
    cols = [c for c in log[0] if c != "compute_us"]
    first_diff = next((i for i, (a, b) in enumerate(zip(log, ref_log))
                       if any(a[c] != b[c] for c in cols)), None)
    assert first_diff is not None, "the gain write had no effect on the firmware's signals"
    assert first_diff > boundary
    assert any(log[i]["i1_cmd"] != ref_log[i]["i1_cmd"] for i in range(boundary + 1, min(len(log), boundary + 400)))
