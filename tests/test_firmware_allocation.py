"""The firmware tick is allocation-free: over > 10,000 ticks through launch, engaged, pre-select,
torque phase, inertia phase, lock-up and the fault/safe state, the application tick plus the
CAN encode/decode and receive supervision leave the number of allocated blocks unchanged and
trigger no garbage collection.

The plant runs in the same process (in-process lockstep harness) but outside the measured
window; python-can's own Message copies made by the virtual bus are outside it too (the bus
library allocates them; the firmware only reads them).

This is a net-growth check: a transient list or dict recycled by CPython's free lists passes
it. tests/test_tick_allocation_trace.py traces the tick's bytecode and fails on those.
"""
from __future__ import annotations

import gc
import sys

from firmware_py.phases import Phase
from tools.run.inprocess import InProcessBench


def test_firmware_tick_allocation_free_through_all_phases():
    """> 10,000 ticks through every phase: inside the firmware tick no GC-tracked object is
    created (gen-0 count unchanged per tick, so no collection can be triggered from it) and no
    collection runs; over the whole closed loop (plant and bus included) the allocated blocks,
    measured with the free lists cleared by gc.collect() at both ends, do not grow."""
    bench = InProcessBench("upshift-validation")
    app = bench.app
    node = bench.fw_node
    cmd = node.codebook["TCU_ACTUATOR_CMD"]
    status = node.codebook["TCU_STATUS"]
    seen = set()
    st = {"tracked": 0, "measured": 0, "collections": 0, "inside": False}

    def on_gc(phase, info):
        if st["inside"] and phase == "start":
            st["collections"] += 1

    def measured_tick(t):
        # gc.get_count() builds a 3-tuple after reading the counts, so the tuple that yields c0
        # is counted in c1 whenever it is freshly allocated rather than taken from CPython's
        # 3-tuple free list (it then goes back to the free list: no decrement). The plant's
        # scenario keeps 3-tuples (its event log) and can empty that free list: the
        # instrument itself then read as "1 object created inside the tick". One call just
        # before puts a 3-tuple on the free list, so c0's tuple never counts; every object
        # the tick creates still does.
        gc.get_count()
        c0 = gc.get_count()[0]
        st["inside"] = True
        node.rx.check_timeouts(t)
        app.tick(t)
        cmd.encode()
        status.encode()
        st["inside"] = False
        c1 = gc.get_count()[0]
        if c1 >= c0:                       # a collection in between resets the count
            st["tracked"] += c1 - c0
        st["measured"] += 1
        seen.add(app.state.pout.phase)

    def hook(fw, t, k):
        node.drain(t)                      # python-can hands over its received Message objects
        measured_tick(t)
        node.send(cmd, t)                  # python-can's copy in the bus is outside the window
        node.send(status, t)

    gc.callbacks.append(on_gc)
    try:
        for _ in range(300):               # start-up warm-up
            bench.step(hook)
        gc.collect()
        blocks0 = sys.getallocatedblocks()
        while bench.step(hook):
            pass
        # the plant stops talking: the firmware's inputs time out -> FAULT_SAFE, keep ticking
        t = bench.plant.bench.t
        for _ in range(6000):
            t += app.dt
            node.drain(t)
            measured_tick(t)
        gc.collect()
        blocks1 = sys.getallocatedblocks()
    finally:
        gc.callbacks.remove(on_gc)
        bench.close()
    for ph in (Phase.LAUNCH, Phase.ENGAGED, Phase.PRESELECT, Phase.TORQUE_PHASE, Phase.INERTIA_PHASE,
               Phase.LOCKUP, Phase.FAULT_SAFE):
        assert int(ph) in seen, f"phase {ph.name} never reached"
    assert st["measured"] >= 10000
    assert st["collections"] == 0, f"{st['collections']} gc collections inside the tick"
    assert st["tracked"] == 0, f"{st['tracked']} GC-tracked objects created inside the tick"
    assert abs(blocks1 - blocks0) < 200, f"allocated blocks grew by {blocks1 - blocks0}"
