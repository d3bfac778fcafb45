"""``brdct benchmark endurance``: firmware and plant as two OS processes in real-time mode over
CAN for a configurable duration (default 60 s) of repeated up/down shifts (plant scenario
``endurance``), then the figures: tick lateness p50/p99/p99.9/max and overruns per process,
missed frames (receive supervision: lost, stale/timeouts, out of order, repeated, CRC) on
both sides, the shifts done, and the CPU use of each process (user + system time from
``os.wait4``'s rusage of that child, over its wall time).

The launcher is the same two-process arrangement as ``brdct bench`` (tools.run.launcher:
``python -m firmware_py`` and ``python -m plant_sim`` on one bus); it is repeated here only
because per-process CPU needs ``os.wait4`` on each child, which run_bench does not expose.
Benchmarks print numbers and assert nothing; this machine is shared, so the figures are those
of a noisy host (docs/faults.md).
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from brdct_common.realtime import attribute_fault_resets
from tools.run.launcher import resolve_bus

#: a stall this long or longer lets the peer's 1.5 ms command/input timeout (DBC
#: BrdctTimeoutUs of TCU_ACTUATOR_CMD and the sensor frames) expire
COMMAND_TIMEOUT_S = 0.0015


def _wait(proc: subprocess.Popen, timeout_s: float):
    """os.wait4 on one child with a timeout (polling WNOHANG); returns (returncode, rusage)."""
    deadline = time.monotonic() + timeout_s
    while True:
        pid, status, ru = os.wait4(proc.pid, os.WNOHANG)
        if pid == proc.pid:
            proc.returncode = os.waitstatus_to_exitcode(status)
            return proc.returncode, ru
        if time.monotonic() > deadline:
            raise subprocess.TimeoutExpired(proc.args, timeout_s)
        time.sleep(0.05)


def run_endurance(duration_s: float, out: Path, *, bus: str = "auto", channel: str | None = None,
                  realtime_setup: bool = True, cpus: list[int] | None = None,
                  plant_realtime_setup: bool = True, plant_cpus: list[int] | None = None,
                  record: str = "blf,log", record_writer: str = "process") -> dict:
    iface, ch = resolve_bus(bus, channel)
    out.mkdir(parents=True, exist_ok=True)
    py = sys.executable
    common = ["--bus", iface, "--channel", ch, "--clock", "realtime", "--variant", "brdct"]
    fw_cmd = [py, "-m", "firmware_py", *common, "--out", str(out)]
    if realtime_setup:
        fw_cmd.append("--realtime-setup")
        for c in cpus or ():
            fw_cmd += ["--cpu", str(c)]
    # CAN recording: BLF and the canutils log, written by the recorder's writer process. Inline
    # (record_writer="inline"), python-can's BLFWriter zlib-compresses a 128 kB container every
    # ~1000 frames inside the plant's loop (13-20 ms on the loaded host): a periodic plant stall
    # past the 1.5 ms timeout that made every launch end in an input-timeout fault reset.
    pl_cmd = [py, "-m", "plant_sim", *common, "--scenario", "endurance", "--out", str(out),
              "--max-seconds", str(duration_s), "--quiet", "--record", record, "--record-writer", record_writer]
    if realtime_setup and plant_realtime_setup:
        # The plant is a real-time loop too: without SCHED_FIFO it is preempted by the FIFO
        # firmware (which spins before every deadline) and by every other process on the host,
        # and that preemption is what its compute p99 measured (plant_sim/cli.py: priority 45).
        pl_cmd.append("--realtime-setup")
        for c in plant_cpus or ():
            pl_cmd += ["--cpu", str(c)]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    t0 = time.monotonic()
    fw = subprocess.Popen(fw_cmd, env=env, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    time.sleep(0.3)
    pl = subprocess.Popen(pl_cmd, env=env, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    interrupted = False
    try:
        pl_rc, pl_ru = _wait(pl, duration_s * 3 + 60.0)
        t_pl = time.monotonic() - t0
        fw_rc, fw_ru = _wait(fw, 30.0)
    except (KeyboardInterrupt, subprocess.TimeoutExpired):
        interrupted = True
        for p in (pl, fw):
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        pl_rc, pl_ru = _wait(pl, 10.0) if pl.returncode is None else (pl.returncode, None)
        fw_rc, fw_ru = _wait(fw, 10.0) if fw.returncode is None else (fw.returncode, None)
        t_pl = time.monotonic() - t0
    wall = time.monotonic() - t0
    res = {"duration_s": duration_s, "bus": iface, "record": record, "record_writer": record_writer, "channel": ch, "wall_s": wall, "interrupted": interrupted,
           "plant_exit": pl_rc, "firmware_exit": fw_rc,
           "plant_stderr_tail": (pl.stderr.read() if pl.stderr else "").splitlines()[-5:],
           "firmware_stderr_tail": (fw.stderr.read() if fw.stderr else "").splitlines()[-5:]}
    for name, ru, w in (("plant", pl_ru, t_pl), ("firmware", fw_ru, wall - 0.3)):
        if ru is not None:
            cpu = ru.ru_utime + ru.ru_stime
            res[f"{name}_cpu"] = {"user_s": ru.ru_utime, "system_s": ru.ru_stime, "cpu_fraction": cpu / w if w else 0.0,
                                  "involuntary_ctx_switches": ru.ru_nivcsw, "voluntary_ctx_switches": ru.ru_nvcsw}
    for name in ("plant_summary.json", "firmware_summary.json"):
        p = out / name
        if p.exists():
            res[name.split("_")[0]] = json.loads(p.read_text())
    res["attribution"] = attribution(res)
    (out / "endurance.json").write_text(json.dumps(res, indent=2, default=str))
    return res


def attribution(res: dict, window_s: float = 0.5) -> dict:
    """Each fault reset of the run next to the stall that caused it (time since the plant's
    start, length, process) from both processes' stall logs; resets with no stall in the
    ``window_s`` before them are listed as unattributed, and ``long_stalls`` counts the stalls
    longer than the command timeout (a run with none must complete its shifts)."""
    fw = res.get("firmware", {})
    pl = res.get("plant", {})
    stalls = {"firmware": [tuple(x) for x in fw.get("stalls", {}).get("stalls", [])],
              "plant": [tuple(x) for x in pl.get("plant_stalls", {}).get("stalls", [])]}
    resets = pl.get("fault_reset_perf_s", [])
    codes = pl.get("fault_reset_codes", [None] * len(resets))
    # times printed from the firmware's t = 0 (its event times), else from the first record
    t_ref = fw.get("clock_t0_perf_s") or min([*resets, *(a for v in stalls.values() for a, _ in v)], default=0.0)
    # the firmware's receive gaps: an input-timeout reset is the silence the firmware measured
    gaps = [tuple(x) for x in fw.get("rx_gaps", {}).get("gaps", [])]
    rows = []
    for a, code in zip(attribute_fault_resets(resets, stalls, window_s, codes=codes, gaps=gaps), codes):
        st = a["stall"]
        g = a["gap"]
        rows.append({"t_s": a["t_s"] - t_ref, "fault_code": code, "cause": a["cause"],
                     "gap": None if g is None else {
                         "message": g["message"], "sender": g["sender"], "t_s": g["start_s"] - t_ref,
                         "length_s": g["length_s"], "lead_s": g["lead_s"],
                         "overlapping": [[p, t - t_ref, ln] for p, t, ln in g["overlapping"]]},
                     "stall": None if st is None else {"process": st["process"], "t_s": st["start_s"] - t_ref,
                                                       "length_s": st["length_s"], "lead_s": st["lead_s"]}})
    long_stalls = {k: sum(1 for _, ln in v if ln + 0.0005 > COMMAND_TIMEOUT_S) for k, v in stalls.items()}
    return {"window_s": window_s, "resets": rows,
            "unattributed": sum(1 for r in rows if r["stall"] is None and r.get("gap") is None),
            "firmware_rx_gaps": fw.get("rx_gaps", {}).get("count", 0),
            "long_stalls": long_stalls,
            "stalls_truncated": {k: d.get("count", 0) - d.get("recorded", 0)
                                 for k, d in (("firmware", fw.get("stalls", {})), ("plant", pl.get("plant_stalls", {})))}}


def format_attribution(att: dict, limit: int = 20) -> list:
    """Lines of the attribution: one per fault reset (first ``limit``), then the totals."""
    lines = []
    rows = att.get("resets", [])
    for r in rows[:limit]:
        st = r["stall"]
        g = r.get("gap")
        if g is not None:
            inside = ", ".join(f"{p} {ln * 1e3:.2f} ms" for p, _, ln in g["overlapping"]) or "none"
            cause = (f"{g['message']} ({g['sender']}'s frames) missing {g['length_s'] * 1e3:.2f} ms from "
                     f"{g['t_s']:.4f} s, {g['lead_s'] * 1e3:.1f} ms before; stalls in the gap: {inside}")
        elif st is None:
            cause = "no stall in the %.1f s before it" % att["window_s"]
        else:
            cause = f"{st['process']} stall at {st['t_s']:.4f} s, {st['length_s'] * 1e3:.2f} ms long, " \
                    f"{st['lead_s'] * 1e3:.1f} ms before"
        lines.append(f"fault reset at {r['t_s']:.4f} s (code {r['fault_code']}): {cause}")
    if len(rows) > limit:
        lines.append(f"... {len(rows) - limit} more fault resets in endurance.json")
    ls = att.get("long_stalls", {})
    lines.append(f"fault resets {len(rows)}, unattributed {att.get('unattributed', 0)}; firmware receive gaps "
                 f"> timeout {att.get('firmware_rx_gaps', 0)}; stalls >= command timeout "
                 f"(1.5 ms silence): firmware {ls.get('firmware', 0)}, plant {ls.get('plant', 0)}")
    return lines


def _us(x) -> str:
    return f"{x * 1e6:9.1f}" if isinstance(x, (int, float)) else "        -"


def format_report(res: dict) -> str:
    fw = res.get("firmware", {})
    pl = res.get("plant", {})
    lines = [f"endurance: {res['duration_s']:.0f} s real time, bus {res['bus']}, wall {res['wall_s']:.1f} s, "
             f"exits plant {res['plant_exit']} firmware {res['firmware_exit']}; CAN recording "
             f"{res.get('record')} ({res.get('record_writer')} writer; {pl.get('can_recorder')})"]
    lines.append(f"{'process':<10}{'ticks':>9}{'late p50 us':>12}{'p99 us':>10}{'p99.9 us':>10}{'max us':>10}"
                 f"{'overruns':>10}{'compute p99 us':>16}{'CPU %':>8}")
    for name, d in (("firmware", fw.get("deadline", {})), ("plant", pl.get("plant_tick_compute", {}))):
        cpu = res.get(f"{name}_cpu", {}).get("cpu_fraction")
        lines.append(f"{name:<10}{d.get('ticks', 0):>9}{_us(d.get('lateness_p50_s'))}  {_us(d.get('lateness_p99_s'))}"
                     f"{_us(d.get('lateness_p999_s'))}{_us(d.get('lateness_max_s'))}{d.get('overruns', 0):>10}"
                     f"{_us(d.get('compute_p99_s')):>16}{(cpu or 0) * 100:8.1f}")
    frx = fw.get("rx", {})
    prx = pl.get("plant_rx", {})
    lines.append(f"missed frames: firmware rx lost {frx.get('lost')} stale {frx.get('stale')} out-of-order "
                 f"{frx.get('out_of_order')} repeated {frx.get('repeated')} crc {frx.get('crc_error')}; "
                 f"plant rx lost {prx.get('lost')} stale {prx.get('stale')} out-of-order {prx.get('out_of_order')}"
                 f"; plant command timeouts {pl.get('plant_cmd_timeouts')}")
    lines.append(f"shifts: {pl.get('upshifts')} up, {pl.get('downshifts')} down, {pl.get('fault_resets')} fault "
                 f"resets; firmware final phase {fw.get('final_phase')}, fault code {fw.get('fault_code')}; "
                 f"scenario: {pl.get('reason')}")
    for line in fw.get("realtime", []):
        lines.append(f"firmware realtime: {line}")
    if "attribution" in res:
        lines += format_attribution(res["attribution"])
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="brdct benchmark endurance", description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=60.0, help="real-time duration [s] (default 60)")
    ap.add_argument("--bus", default="auto")
    ap.add_argument("--channel", default=None)
    ap.add_argument("--out", default="out/endurance")
    ap.add_argument("--no-realtime-setup", action="store_true",
                    help="do not try SCHED_FIFO / mlockall / affinity in the firmware")
    ap.add_argument("--cpu", type=int, action="append", default=None, help="firmware CPU affinity (repeatable)")
    ap.add_argument("--plant-cpu", type=int, action="append", default=None, help="plant CPU affinity (repeatable)")
    ap.add_argument("--record", default="blf,log", help="plant CAN log formats (default blf,log)")
    ap.add_argument("--record-writer", default="process", choices=("process", "inline"),
                    help="plant CAN log writers in a writer process (default) or inline in its loop")
    ap.add_argument("--no-plant-realtime-setup", action="store_true",
                    help="run the plant without SCHED_FIFO / mlockall / frozen GC (the firmware keeps its own)")
    args = ap.parse_args(argv)
    if not args.duration > 0:
        print(f"brdct benchmark endurance: --duration must be > 0 s, got {args.duration}", file=sys.stderr)
        return 2
    res = run_endurance(args.duration, Path(args.out), bus=args.bus, channel=args.channel,
                        realtime_setup=not args.no_realtime_setup, cpus=args.cpu,
                        plant_realtime_setup=not args.no_plant_realtime_setup, plant_cpus=args.plant_cpu,
                        record=args.record, record_writer=args.record_writer)
    print(format_report(res))
    return 0 if res["plant_exit"] == 0 and res["firmware_exit"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
