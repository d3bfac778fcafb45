"""Cost of the UDS diagnostic server on the firmware tick (``python -m tools.benchmarks.bench_diag``).

Two in-process benches (launch + up-shift, lockstep over the virtual bus) ticked alternately
in one process, so host load hits both alike: A without the server, B with it attached and a
tester's request every 40 ticks (ReadDataByIdentifier 0xF1D0, ReadDTCInformation 0x19 0x02,
TesterPresent in turn). Printed per bench: the firmware tick (TcuProcess._one_tick, which is
what the deadline monitor measures; in B it includes UdsServer.tick) as median / p99 in µs and
the ratio B/A; for B also the idle-work time per call that handled a request (outside the tick,
in the slack).
"""
from __future__ import annotations

import sys
import time

import can
import numpy as np

from firmware_py.diagnostics.uds_server import attach_diagnostics
from tools.run.inprocess import InProcessBench

REQUESTS = (b"\x03\x22\xf1\xd0", b"\x03\x19\x02\xff", b"\x02\x3e\x00")


def run(max_ticks: int = 6000) -> dict:
    a = InProcessBench("upshift-validation")
    b = InProcessBench("upshift-validation")
    server = attach_diagnostics(b.fw)
    ta: list[float] = []
    tb: list[float] = []
    idle: list[float] = []
    clock = time.perf_counter

    def hook_a(fw, t, k):
        a.fw_node.drain(t)
        t0 = clock()
        fw._one_tick(t, k, 0.0)
        ta.append(clock() - t0)

    def hook_b(fw, t, k):
        n = len(tb)
        if n % 40 == 0:
            server.link.on_frame(can.Message(arbitration_id=server.link.rx_id, is_extended_id=False, is_fd=True,
                                             data=REQUESTS[(n // 40) % 3].ljust(8, b"\xcc")))
        b.fw_node.drain(t)
        t0 = clock()
        fw._one_tick(t, k, 0.0)
        t1 = clock()
        tb.append(t1 - t0)
        pending = server.link.pending
        b.fw_node.run_idle_work()
        if pending:
            idle.append(clock() - t1)

    try:
        while a.tick < max_ticks and b.tick < max_ticks:
            if not (a.step(hook_a) and b.step(hook_b)):
                break
    finally:
        a.close()
        b.close()
    ra, rb, ri = (np.array(x) * 1e6 for x in (ta, tb, idle))
    return {"ticks": len(ta), "requests": server.requests, "tx_frames": server.link.tx_frames,
            "a_p50": float(np.median(ra)), "a_p99": float(np.percentile(ra, 99)),
            "b_p50": float(np.median(rb)), "b_p99": float(np.percentile(rb, 99)),
            "idle_p50": float(np.median(ri)), "idle_p99": float(np.percentile(ri, 99)), "idle_n": len(ri)}


def main(argv=None) -> int:
    r = run()
    print(f"firmware tick, {r['ticks']} ticks each, {r['requests']} UDS requests answered "
          f"({r['tx_frames']} ISO-TP frames sent in the tick)")
    print(f"  without server:           median {r['a_p50']:.1f} us  p99 {r['a_p99']:.1f} us")
    print(f"  with server and session:  median {r['b_p50']:.1f} us  p99 {r['b_p99']:.1f} us  "
          f"ratio median {r['b_p50'] / r['a_p50']:.3f}  p99 {r['b_p99'] / r['a_p99']:.3f}")
    print(f"  request handling in idle work ({r['idle_n']} calls): median {r['idle_p50']:.1f} us  "
          f"p99 {r['idle_p99']:.1f} us (outside the tick)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
