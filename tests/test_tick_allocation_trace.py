"""The firmware tick creates no transient containers, strings or bound methods.

tests/test_firmware_allocation.py proves "no net growth": a tick that builds and drops a list
every call passes it, because CPython's free lists recycle the object. These tests trace the
tick's bytecode with :class:`_alloc.TickAllocationChecker` (method, scope and limits in its
module docstring): any list, dict, tuple, set, str or bound method created in a firmware or
brdct_common frame (application tick, codecs, receive monitor, node I/O) or a generated
``<codec NAME>`` function fails the test and names file:line.

* ``test_traced_tick_through_every_phase``: > 10,000 traced lockstep ticks through all ten
  phases (launch, up-shift, power-on down-shift, a fault by lost bus, launch experiment, the
  drive-away launch with its slip-to-zero stage).
* ``test_mutation_*``: the tick (or a codec method) with one extra allocating line fails the
  checker, which names exactly that line - the checker can fail.
* ``test_codec_validate_creates_no_tuple``: decoding a received frame creates no tuple (the
  generated validate reads fields through memoryviews of a preallocated receive buffer, not
  with struct.unpack_from).

The trace sees Python frames only: run on the mypyc build (``BRDCT_COMPILED=1``) it checks the
modules left pure (application.py, the codecs, node I/O, the plant's scenarios) and passes
over the compiled ones (the firmware's tick modules, the plant's physics and process loop, rx
supervision and E2E_SM) unseen; CI runs it on the pure build, where it sees every module.
"""
from __future__ import annotations

import ast
import collections
import dataclasses
import math
import inspect
import textwrap
import types

import pytest

import brdct_common.codec as codec_mod
from build_aware import COMPILED
import firmware_py.application as app_mod
from _alloc import TickAllocationChecker, assert_allocation_free, register_codec_sources
from firmware_py.phases import Phase
from plant_sim.params import load_variant
from test_downshift import UpThenDown
from tools.run.inprocess import InProcessBench

#: Known allocations the traced tick makes today; everything else fails.
KNOWN = (
    # TcuProcess._log: one event record (dict) per phase / fault / touch-point change, kept in
    # the event log for the summary; a cold path (a few dozen per run), not per tick.
    ("firmware_py/process.py", None, None, "self.events.append("),
    # FastVirtualBus (the in-process test bus) hands each receiver its own copy of the frame,
    # payload included, as the kernel does for SocketCAN; it stands in for the wire, it is
    # not the firmware's tick (on socketcan / brdct_unix the copy happens in the kernel).
    ("brdct_common/transport.py", None, "new bytearray", "bytearray(data)"),
    # TouchPointAdaptation log: one tuple per applied step / per launch that moved a map (the
    # adaptation's record, like the event log: a cold path, once per engagement at most).
    ("firmware_py/touch_point_adaptation.py", None, None, "self.log.append("),
)

def _firmware_tick(node, fw, t, k):
    """What the firmware loop runs per lockstep tick: drain (receive supervision, codec
    validate/commit), then TcuProcess._one_tick (timeouts, application tick, encode and send,
    diag every 20th tick, event/signal log)."""
    node.drain(t)
    fw._one_tick(t, k, 0.0)


class TracedRun:
    """Drives in-process benches with every firmware tick traced by the checker, counting the
    ticks per phase (the phase a tick starts in). The first tick of every phase visit and every
    200th tick are traced with every opcode checked (``full``); the others opcode-check each
    line on its first executions (TickAllocationChecker.opcode_samples) and follow the rest at
    line level, so every line any tick runs has been opcode-checked."""

    def __init__(self, checker):
        self.chk = checker
        self.ticks = 0
        self.by_phase = collections.Counter()
        self._last_phase = -1

    def tick(self, bench, t, k):
        ph = bench.app.state.pout.phase
        full = ph != self._last_phase or self.ticks % 200 == 0
        self._last_phase = ph
        self.chk.check(_firmware_tick, bench.fw_node, bench.fw, t, k, full=full,
                       label=Phase(ph).name)
        self.ticks += 1
        self.by_phase[Phase(ph).name] += 1

    def run_bench(self, bench, max_ticks=60000):
        hook = lambda fw, t, k: self.tick(bench, t, k)  # noqa: E731
        while bench.tick < max_ticks and bench.step(hook):
            pass


def _bench(scenario="upshift-validation"):
    """An in-process bench whose generated codec sources are quoted by the checker's report
    (and matched by KNOWN)."""
    bench = InProcessBench(scenario)
    register_codec_sources(bench.fw_node.codebook)
    return bench


def _checker():
    return TickAllocationChecker(allow=KNOWN)


@pytest.mark.slow
def test_traced_tick_through_every_phase():
    """>= 10,000 traced firmware ticks over launch, up-shift 1->2, power-on down-shift 2->1,
    lost plant frames (-> FAULT_SAFE) and the forward launch experiment: no allocation in
    scope except the documented KNOWN ones, every phase ticked through the checker."""
    chk = _checker()
    run = TracedRun(chk)

    bench = _bench()
    sc = UpThenDown("up-down", 3, 12.0, settle_after_s=0.3)
    bench.plant.scenario = sc
    sc.start(bench.plant.bench)
    try:
        run.run_bench(bench)
        assert sc.success, sc.reason
        # the plant falls silent: the firmware's inputs time out -> FAULT_SAFE; keep ticking
        t = bench.plant.bench.t
        k = bench.tick
        for _ in range(2500):
            t += bench.app.dt
            run.tick(bench, t, k)
            k += 1
        assert bench.app.state.pout.phase == Phase.FAULT_SAFE
    finally:
        bench.close()

    bench = _bench("launch-forward")
    try:
        run.run_bench(bench)
        assert bench.plant.scenario.success, bench.plant.scenario.reason
    finally:
        bench.close()
    # drive-away launch (launch_control.py: launch torque, then the planned slip to zero)
    bench = _bench("launch")
    try:
        run.run_bench(bench)
        assert bench.plant.scenario.success, bench.plant.scenario.reason
        assert bench.app.control.launch.stage == 2          # the slip-to-zero stage was ticked
    finally:
        bench.close()
    # the same launch with the bench's touch point 0.5 mm later than the firmware's map: the
    # LAUNCH touch-point adaptation (torque balance, map moved per tick) is ticked too
    P = load_variant("brdct")
    pk = P.pack
    P = dataclasses.replace(P, pack=dataclasses.replace(
        pk, theta_touch=pk.theta_touch + 0.5e-3 / (pk.R_b * math.tan(pk.alpha))))
    bench = InProcessBench("launch", params=P)
    register_codec_sources(bench.fw_node.codebook)
    try:
        run.run_bench(bench)
        assert bench.plant.scenario.success, bench.plant.scenario.reason
        tpa = bench.app.supervision.tpa
        assert tpa.launch_changes == 1 and tpa.est[0].maps.q_touch > tpa.est[0].q_touch_cal + 0.008
    finally:
        bench.close()

    report = chk.report()
    print(report)
    print("traced ticks per phase:", dict(run.by_phase), "total", run.ticks)
    assert set(run.by_phase) == {p.name for p in Phase}, run.by_phase
    assert run.ticks >= 10_000, run.ticks
    chk.assert_clean()
    assert chk.allowed, "KNOWN allocations no longer seen: remove them from KNOWN"


# ------------------------------------------------------------------------------- mutations
def _mutant(module, cls_name: str, meth: str, stmt: str):
    """``module``'s source with ``stmt`` inserted as the first statement of ``cls.meth`` (after
    its docstring), compiled under the module's own file name; returns (mutant class, line of
    the inserted statement)."""
    src = inspect.getsource(module)
    tree = ast.parse(src)
    cls = next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == cls_name)
    fn = next(n for n in cls.body if isinstance(n, ast.FunctionDef) and n.name == meth)
    body = fn.body
    first = body[1] if (len(body) > 1 and isinstance(body[0], ast.Expr)
                        and isinstance(body[0].value, ast.Constant)) else body[0]
    lines = src.splitlines(True)
    indent = lines[first.lineno - 1][:first.col_offset]
    lines.insert(first.lineno - 1, indent + stmt + "\n")
    ns = {"__name__": module.__name__ + "_mutant", "__package__": module.__package__,
          "__file__": module.__file__}
    exec(compile("".join(lines), module.__file__, "exec"), ns)
    return ns[cls_name], first.lineno


def _run_mutant_app(stmt: str, ticks: int = 40):
    cls, line = _mutant(app_mod, "TcuApplication", "tick", stmt)
    bench = _bench()
    chk = _checker()
    run = TracedRun(chk)
    try:
        bench.app.__class__ = cls
        run.run_bench(bench, max_ticks=ticks)
    finally:
        bench.close()
    return chk, line


@pytest.mark.parametrize("stmt, kinds", [
    ("_m = [now_s, self.dt]", {"BUILD_LIST", "new list"}),
    ("_m = {'t': now_s}", {"BUILD_MAP", "new dict"}),
    ("_m = (now_s, self.dt)", {"BUILD_TUPLE", "new tuple"}),
    ("_m = {now_s}", {"BUILD_SET", "new set"}),
    ("_m = f'{now_s:.3f}'", {"FORMAT_VALUE", "new str"}),
    ("_m = self.variant + '!'", {"new str"}),
    ("_m = list(self.frames.c_cmd.values)", {"new list"}),
    # (frames.py compiled: its methods are builtin methods, bound all the same)
    ("_m = self.frames.receive", {"new bound builtin method" if COMPILED else "new bound method"}),
], ids=["list", "dict", "tuple", "set", "f-string", "str-concat", "list-call", "bound-method"])
def test_mutation_in_the_tick_fails_and_names_the_line(stmt, kinds):
    """One allocating statement added to TcuApplication.tick: the checker reports it at
    firmware_py/application.py:<that line>, and nothing else is reported."""
    chk, line = _run_mutant_app(stmt)
    found = {(v.lineno, v.kind) for v in chk.violations.values()
             if v.filename == app_mod.__file__}
    assert found == {(line, k) for k in kinds}, chk.report()
    assert {v.filename for v in chk.violations.values()} == {app_mod.__file__}, chk.report()
    with pytest.raises(AssertionError, match=rf"application\.py:{line}:"):
        chk.assert_clean()


def test_mutation_in_a_codec_method_fails_and_names_the_line():
    """MessageCodec.commit (receive monitor path) with a tuple copy of the scratch values: the
    checker reports brdct_common/codec.py:<that line>."""
    cls, line = _mutant(codec_mod, "MessageCodec", "commit", "_m = tuple(self._scratch)")
    bench = _bench()
    chk = _checker()
    run = TracedRun(chk)
    try:
        for c in bench.fw_node.codebook.rx:
            c.commit = types.MethodType(cls.commit, c)
        run.run_bench(bench, max_ticks=40)
    finally:
        bench.close()
    found = {(v.lineno, v.kind) for v in chk.violations.values()}
    assert found == {(line, "new tuple")}, chk.report()
    assert all(v.filename == codec_mod.__file__ for v in chk.violations.values())


def test_unmutated_tick_is_clean_over_the_same_ticks():
    """Control for the mutation tests: the same 40 ticks of today's tick report nothing."""
    bench = _bench()
    chk = _checker()
    try:
        TracedRun(chk).run_bench(bench, max_ticks=40)
    finally:
        bench.close()
    chk.assert_clean()


def test_codec_validate_creates_no_tuple():
    """Decoding a received BENCH_SENSORS frame creates no tuple."""
    bench = InProcessBench("upshift-validation")
    try:
        cb = bench.fw_node.codebook
        register_codec_sources(cb)
        c = cb["BENCH_SENSORS"]
        data = bytearray(c.encode().data)
        chk = TickAllocationChecker()
        for _ in range(5):
            chk.check(c.decode, data, c.length)
    finally:
        bench.close()
    chk.assert_clean()


def test_checker_reports_a_temporary_that_net_growth_misses():
    """The gap this checker closes, shown on a plain function: a temporary list built and
    dropped per call leaves sys.getallocatedblocks() flat, but the tracer names its line."""
    src = textwrap.dedent("""
        def step(x):
            tmp = [x, x]
            return tmp[0] * 2.0
    """)
    ns = {}
    exec(compile(src, app_mod.__file__, "exec"), ns)    # a code object "in" the firmware
    assert_allocation_free(ns["step"])                   # the old check passes it
    chk = TickAllocationChecker()
    for k in range(5):
        chk.check(ns["step"], float(k))
    assert {(v.lineno, v.kind) for v in chk.violations.values()} == {(3, "BUILD_LIST"), (3, "new list")}


def test_e2e_failure_paths_create_nothing():
    """The receive supervision's E2E paths (CRC error, bad length, REPEATED, WRONGSEQUENCE,
    sender restart, E2E_SM INVALID and back, timeouts) and the TCU_DIAG
    aggregate, traced opcode by opcode: no list/dict/tuple/str/bound method in scope."""
    import can
    from brdct_common.codec import Codebook
    from brdct_common.dbc import load_database
    from brdct_common.rx_monitor import RxMonitor

    db = load_database()
    tx = Codebook(db, "BENCH")
    rx_cb = Codebook(db, "TCU")
    register_codec_sources(rx_cb)
    monitor = RxMonitor(rx_cb, "TCU")
    msgs = []
    for name in ("BENCH_SENSORS", "BENCH_DRIVER_REQUEST"):
        c = tx[name]
        good = [bytes(c.encode().data) for _ in range(12)]
        bad = bytearray(good[5])
        bad[-1] ^= 1
        c.tx_counter = -1                                       # sender restart
        restart = [bytes(c.encode().data) for _ in range(3)]
        seq = good[:4] + [good[3], good[1], bytes(bad), good[4][:-1]] + good[4:] + restart
        seq += [bytes(bad)] * 6 + good[6:]                     # E2E_SM INVALID, then frames again
        msgs += [can.Message(arbitration_id=c.frame_id, data=d, is_fd=True, is_extended_id=False,
                             dlc=len(d)) for d in seq]
    chk = TickAllocationChecker()
    now = 0.0
    for msg in msgs:
        now += 1e-4
        chk.check(monitor.process, msg, now, full=True)
        chk.check(monitor.check_timeouts, now, full=True)
    chk.check(monitor.check_timeouts, now + 1.0, full=True)     # timeouts
    chk.check(monitor.worst_e2e_state, full=True)
    assert monitor.crc_error >= 12 and monitor.repeated >= 2 and monitor.out_of_order >= 2
    assert monitor.bad_length >= 2 and monitor.stale >= 2
    chk.assert_clean()
