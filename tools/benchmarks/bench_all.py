"""``brdct benchmark all``: every speed figure of issue 10 item 2 in one table, beside its target.

Each figure is measured in this run next to the baseline it is compared to (the machine is
shared and noisy: read ratios and medians, never a single number):

- full firmware tick (drain, application, encode, send) in-process lockstep on ``brdct_unix``
  (two sockets in this process), median and p99; baseline: the same tick on python-can's stock
  ``virtual`` bus (deepcopy per frame);
- the application alone (``TcuApplication.tick`` inside that run, timed through a wrapper,
  which adds ~0.1 us), median; baseline: the full tick;
- codec encode+decode per frame vs cantools, same run, worst of the three 0.5 ms frames;
- in-process lockstep bench, sim time / wall time; baseline: the same run on the stock
  ``virtual`` bus;
- two-process lockstep over ``brdct_unix`` (``brdct bench``), the plant's speed_vs_realtime;
  baseline: real time (1x);
- bytecodes per in-process tick (``tick_instructions --opcodes``; firmware_py's share apart),
  the one figure here that the host's load does not move (``--no-opcodes`` skips it).

The header says which build of the tick ran (``firmware_py.MODE``). Run under
``BRDCT_COMPILED=1`` (the mypyc build of ``brdct compile``), the table adds the pure-Python
full tick and application measured in the same run, in a child process with BRDCT_COMPILED=0,
as the baseline of the compiled ones; its bytecode count then covers only what is not compiled.

Numbers only; no assertion on any time.
"""
from __future__ import annotations

import argparse
import gc
import json
import os
import shutil
import subprocess
import sys
import statistics
import tempfile
import time
from pathlib import Path

import can

import brdct_common.transport as transport
from brdct_common import build_mode

SCENARIO = "upshift-validation"
TICK_S = 0.0005
APP_TARGET_S = 20e-6      # the application's own target (issue 10 item 2)


def _pct(values, q):
    s = sorted(values)
    return s[min(len(s) - 1, int(q * len(s)))]


def _stock_virtual(channel, **kw):
    """python-can's own virtual bus (the old in-process path, deepcopy per frame)."""
    kw.setdefault("receive_own_messages", False)
    kw.setdefault("protocol", can.CanProtocol.CAN_FD)
    return can.Bus(interface="virtual", channel=channel, **kw)


def firmware_tick(bus: str, socket_dir: str | None = None, stock_virtual: bool = False) -> dict:
    """Per-tick times (s) of the full firmware tick and of the application alone, plus the
    wall time and simulated time of the whole in-process run."""
    from tools.run.inprocess import InProcessBench
    saved = transport.FastVirtualBus
    if stock_virtual:
        transport.FastVirtualBus = _stock_virtual   # open_bus("virtual") -> python-can's bus
    try:
        bench = InProcessBench(SCENARIO, bus=bus, socket_dir=socket_dir)
    finally:
        transport.FastVirtualBus = saved
    node = bench.fw_node
    app = bench.fw.app
    full, app_only = [], []
    perf = time.perf_counter
    inner = app.tick

    def timed_tick(t):
        t0 = perf()
        inner(t)
        app_only.append(perf() - t0)

    app.tick = timed_tick       # instance attribute shadows the method for this run only

    def hook(tcu, t, k):
        t0 = perf()
        node.drain(t)
        tcu._one_tick(t, k, 0.0)
        if node._corked:
            # brdct_unix lockstep batching holds the tick's frames for the TCU_DONE datagram:
            # send them inside the timed window, so the figure still contains the send
            node._uncork()
        full.append(perf() - t0)

    gc.collect()
    gc.freeze()
    w0 = perf()
    try:
        summary = bench.run(fw_hook=hook)
    finally:
        wall = perf() - w0
        gc.unfreeze()
        bench.close()
    if not summary["success"]:
        raise RuntimeError(f"{SCENARIO} on {bus}: {summary['reason']}")
    sim = bench.tick * bench.plant.bench.tick_s
    return {"full": full, "app": app_only, "wall_s": wall, "sim_s": sim}


def inprocess_split() -> dict:
    """In-process lockstep ticks split into the firmware half (drain, tick, send, TCU_DONE) and
    the whole tick (plant half = tick - firmware half), per tick [s]."""
    from tools.run.inprocess import InProcessBench
    bench = InProcessBench(SCENARIO)
    perf = time.perf_counter
    fw_half, whole = [], []
    node = bench.fw_node
    t_fw = [0.0]

    def hook(tcu, t, k):
        t0 = perf()
        node.drain(t)
        tcu._one_tick(t, k, 0.0)
        t_fw[0] = perf() - t0

    gc.collect()
    gc.freeze()
    try:
        while True:
            t0 = perf()
            if not bench.step(fw_hook=hook):
                break
            whole.append(perf() - t0)
            fw_half.append(t_fw[0])
    finally:
        gc.unfreeze()
        bench.close()
    return {"fw_half": fw_half, "tick": whole}


def inprocess_speed(stock_virtual: bool) -> float:
    """x real time of the in-process lockstep bench without any timing hook."""
    from tools.run.inprocess import InProcessBench
    saved = transport.FastVirtualBus
    if stock_virtual:
        transport.FastVirtualBus = _stock_virtual
    try:
        bench = InProcessBench(SCENARIO)
    finally:
        transport.FastVirtualBus = saved
    gc.collect()
    gc.freeze()
    w0 = time.perf_counter()
    try:
        summary = bench.run()
    finally:
        wall = time.perf_counter() - w0
        gc.unfreeze()
        bench.close()
    if not summary["success"]:
        raise RuntimeError(f"{SCENARIO} in-process: {summary['reason']}")
    return bench.tick * bench.plant.bench.tick_s / wall


def two_process_speed(out: Path, spin_window_s: float | None = None, record: bool = True) -> dict:
    """The plant's summary of one two-process lockstep run (speed_vs_realtime, wall_time_s,
    lockstep_wait_s, lockstep_spin, ticks). ``spin_window_s`` sets both processes' lockstep
    poll window ($BRDCT_LOCKSTEP_SPIN_S; 0 = always sleep); None keeps the default.
    ``record`` False: the plant records no CAN log (no writer process: a third process on the
    host's CPUs, docs/speed_notes.md)."""
    from brdct_common.lockstep_spin import ENV_WINDOW
    from tools.run.launcher import run_bench
    env = None if spin_window_s is None else {ENV_WINDOW: repr(float(spin_window_s))}
    r = run_bench(SCENARIO, out, bus="brdct_unix", quiet=True, extra_env=env,
                  extra_plant=None if record else ["--record", ""])
    plant = r.get("plant") or {}
    if not plant.get("success"):
        raise RuntimeError(f"two-process {SCENARIO}: {plant.get('reason') or r}")
    return plant


def codec_ratio(n: int) -> tuple[float, str, list]:
    from brdct_common.dbc import load_database
    from tools.benchmarks.bench_codec import MESSAGES, bench_message
    db = load_database()
    rows = [bench_message(db, name, n) for name in MESSAGES]
    ratios = [(r["cantools_median_us"] / r["ours_median_us"], r["name"]) for r in rows]
    worst = min(ratios)
    return worst[0], worst[1], rows


OPCODE_WARMUP = 200
OPCODE_TICKS = 1000
# firmware_py's functions apart; brdct_common's codecs, bus and receive supervision serve both
# nodes and are counted with the plant
_FIRMWARE_DIR = "firmware_py"


def opcodes_per_tick() -> tuple[float, float]:
    """Bytecodes per in-process lockstep tick (all, and those in firmware_py's functions),
    counted over OPCODE_TICKS ticks after OPCODE_WARMUP untraced ones."""
    from tools.benchmarks.tick_instructions import count_opcodes
    from tools.run.inprocess import InProcessBench
    bench = InProcessBench(SCENARIO)
    try:
        while bench.tick < OPCODE_WARMUP and bench.step():
            pass
        counts = count_opcodes(bench, OPCODE_TICKS)
    finally:
        bench.close()
    total = sum(counts.values())
    fw = sum(n for code, n in counts.items() if f"{_FIRMWARE_DIR}/" in code.co_filename.replace("\\", "/"))
    return total / OPCODE_TICKS, fw / OPCODE_TICKS


def pure_firmware_tick() -> dict:
    """Medians and p99 [s] of the full tick and the application in a pure-Python child process
    (the baseline of a compiled run; the same ``firmware_tick`` on brdct_unix)."""
    env = dict(os.environ)
    env[build_mode.ENV_SELECT] = "0"
    out = subprocess.run([sys.executable, "-m", "tools.benchmarks.bench_all", "--firmware-tick-json"],
                         env=env, stdout=subprocess.PIPE, text=True, check=True)
    res = json.loads(out.stdout.strip().splitlines()[-1])
    if res["build"] != "pure":
        raise RuntimeError(f"the pure-Python baseline ran the {res['build']} build")
    return res


def _firmware_tick_json() -> int:
    import firmware_py
    tmp = tempfile.mkdtemp(prefix="brdct-bench-pure-")
    try:
        r = firmware_tick("brdct_unix", socket_dir=tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(json.dumps({"build": firmware_py.MODE,
                      "full_median": statistics.median(r["full"]), "full_p99": _pct(r["full"], 0.99),
                      "app_median": statistics.median(r["app"]), "app_p99": _pct(r["app"], 0.99)}))
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="brdct benchmark all", description=__doc__.split("\n\n")[0])
    ap.add_argument("--codec-n", type=int, default=20000, help="codec iterations per message")
    ap.add_argument("--no-two-process", action="store_true", help="skip the two-process run")
    ap.add_argument("--no-opcodes", action="store_true", help="skip the bytecode count (~20 s)")
    ap.add_argument("--firmware-tick-json", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.firmware_tick_json:
        return _firmware_tick_json()
    import firmware_py
    build = firmware_py.MODE
    tmp = tempfile.mkdtemp(prefix="brdct-bench-all-")
    try:
        unix = firmware_tick("brdct_unix", socket_dir=tmp)
        stock = firmware_tick("virtual", stock_virtual=True)
        ratio, worst_name, codec_rows = codec_ratio(args.codec_n)
        ip_new = inprocess_speed(stock_virtual=False)
        ip_old = inprocess_speed(stock_virtual=True)
        split = inprocess_split()
        two = None if args.no_two_process else two_process_speed(Path(tmp) / "two-process")
        two_sleep = None if args.no_two_process else two_process_speed(Path(tmp) / "two-process-sleep", 0.0)
        two_norec = None if args.no_two_process else two_process_speed(Path(tmp) / "two-process-norec",
                                                                        record=False)
        ops = None if args.no_opcodes else opcodes_per_tick()
        pure = pure_firmware_tick() if build == "compiled" else None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    us = 1e6
    # What the firmware's own target would buy: every tick shorter by (application - 20 us).
    # Medians: on the shared host the means carry other engineers' preemptions.
    med = statistics.median
    app_med = med(unix["app"])
    app_excess = max(0.0, app_med - APP_TARGET_S)
    ip_tick = med(split["tick"])
    fw_half = med(split["fw_half"])
    ip_proj = TICK_S / max(ip_tick - app_excess, 1e-9)
    if two is not None:
        two_tick = two["wall_time_s"] / two["ticks"]
        two_wait = two.get("lockstep_wait_s", 0.0) / two["ticks"]
        two_proj = TICK_S / max(two_tick - app_excess, 1e-9)
        sp = two["lockstep_spin"]
    rows = [
        ("full firmware tick on brdct_unix, median", f"{statistics.median(unix['full']) * us:.1f} us",
         "<= 40 us", f"stock virtual bus: {statistics.median(stock['full']) * us:.1f} us"),
        ("full firmware tick on brdct_unix, p99", f"{_pct(unix['full'], 0.99) * us:.1f} us",
         "<= 100 us", f"stock virtual bus: {_pct(stock['full'], 0.99) * us:.1f} us"),
        ("application alone, median", f"{statistics.median(unix['app']) * us:.1f} us", "<= 20 us",
         f"full tick: {statistics.median(unix['full']) * us:.1f} us"),
    ]
    if pure is not None:
        # the compiled build's gain, from a pure-Python child measured in this same run
        full_med = statistics.median(unix["full"])
        rows += [
            ("  pure Python, same run: full tick median / p99",
             f"{pure['full_median'] * us:.1f} / {pure['full_p99'] * us:.1f} us", "",
             f"compiled full tick {pure['full_median'] / full_med:.2f}x faster (median)"),
            ("  pure Python, same run: application median / p99",
             f"{pure['app_median'] * us:.1f} / {pure['app_p99'] * us:.1f} us", "",
             f"compiled application {pure['app_median'] / app_med:.2f}x faster (median)"),
        ]
    rows += [
        ("codec encode+decode vs cantools (worst frame)", f"{ratio:.1f}x ({worst_name})", ">= 5x",
         "cantools, same run: " + ", ".join(f"{r['name']} {r['cantools_median_us']:.1f}/"
                                            f"{r['ours_median_us']:.2f} us" for r in codec_rows)),
        ("in-process lockstep bench", f"{ip_new:.1f}x real time", ">= 10x",
         f"stock virtual bus: {ip_old:.1f}x"),
        ("  split: firmware half / plant half, median", f"{fw_half * us:.1f} / {(ip_tick - fw_half) * us:.1f} us",
         "", f"tick {ip_tick * us:.1f} us = {TICK_S / ip_tick:.1f}x real time; application {app_med * us:.1f} us"),
        ("  projected with the application at 20 us", f"{ip_proj:.1f}x real time", ">= 10x",
         f"median tick - {app_excess * us:.1f} us"),
        ("two-process lockstep over brdct_unix",
         "skipped" if two is None else f"{two['speed_vs_realtime']:.2f}x real time", ">= 4x",
         "skipped" if two_sleep is None else f"waits never poll: {two_sleep['speed_vs_realtime']:.2f}x"),
    ]
    if two is not None:
        rows += [
            ("  plant busy / hand-over to the firmware, mean", f"{(two_tick - two_wait) * us:.1f} / {two_wait * us:.1f} us",
             "", f"tick {two_tick * us:.1f} us (hand-over: firmware tick, both bus hops, wake-ups)"),
            ("  plant's lockstep waits: polled / answered polling", f"{sp['polls']} / {sp['answered']}", "",
             f"of {two['ticks']} (back-off: {sp['preempted']} preempted, {sp['timeouts']} unanswered polls;"
             f" brdct_common.lockstep_spin)"),
            ("  projected with the application at 20 us", f"{two_proj:.2f}x real time", ">= 4x",
             f"mean tick - {app_excess * us:.1f} us"),
            ("  the same without the plant's CAN log", f"{two_norec['speed_vs_realtime']:.2f}x real time", "",
             "no writer process (--record ''): the recording's share of the figure above"),
        ]
    if ops is not None:
        total, fw = ops
        rows.append(("bytecodes per in-process tick (load independent)", f"{total:.0f}", "",
                     f"firmware_py {fw:.0f}, the rest (plant, codecs, bus, rx supervision) {total - fw:.0f}"
                     f" (ticks {OPCODE_WARMUP}-{OPCODE_WARMUP + OPCODE_TICKS}; tick_instructions --opcodes)"))
    w0 = max(len(r[0]) for r in rows)
    w1 = max(len(r[1]) for r in rows)
    print(f"issue 10 item 2 figures ({SCENARIO}, {len(unix['full'])} firmware ticks; shared host, noisy)")
    import brdct_common
    import plant_sim
    print(f"build of the tick: {build}, plant physics and process loop: {plant_sim.MODE}, "
          f"receive supervision: {brdct_common.MODE}"
          + (" (BRDCT_COMPILED=1: mypyc, brdct compile)" if build == "compiled"
             else " (pure Python; brdct compile + BRDCT_COMPILED=1 for mypyc)"))
    print(f"{'figure':<{w0}}  {'measured':<{w1}}  {'target':<9} baseline (same run)")
    for name, value, target, base in rows:
        print(f"{name:<{w0}}  {value:<{w1}}  {target:<9} {base}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
