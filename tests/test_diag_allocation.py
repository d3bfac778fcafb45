"""The per-tick part of the diagnostic server allocates nothing while a UDS session is running.

An in-process bench (launch + up-shift) with the UDS server attached; every 40 ticks a request
frame (ReadDataByIdentifier deadline statistics, a ReadDTCInformation and TesterPresent in turn)
arrives on the server's rx tap and the node's idle work runs between the ticks, outside the
traced window, as the real loops do. The traced firmware tick (drain + TcuProcess._one_tick,
now including UdsServer.tick: DTC status update and the budgeted send of the responses' ISO-TP
frames) must pass the bytecode allocation checker of tests/_alloc.py with the same KNOWN list
as tests/test_tick_allocation_trace.py.
"""
from __future__ import annotations

import can
import pytest

from _alloc import TickAllocationChecker, register_codec_sources
from firmware_py.diagnostics.uds_server import attach_diagnostics
from test_tick_allocation_trace import KNOWN, _firmware_tick
from tools.run.inprocess import InProcessBench

REQUESTS = (b"\x03\x22\xf1\xd0", b"\x03\x19\x02\xff", b"\x02\x3e\x00")


@pytest.mark.slow
def test_diagnostic_tick_allocation_free_with_session(tmp_path):
    bench = InProcessBench("upshift-validation")
    register_codec_sources(bench.fw_node.codebook)
    server = attach_diagnostics(bench.fw, dtc_file=tmp_path / "dtc.json")
    chk = TickAllocationChecker(allow=KNOWN)
    node = bench.fw_node
    n = 0

    def hook(fw, t, k):
        nonlocal n
        if n % 40 == 0:                     # a tester's request (outside the traced tick)
            server.link.on_frame(can.Message(arbitration_id=server.link.rx_id,
                                             data=REQUESTS[(n // 40) % 3].ljust(8, b"\xcc"), is_fd=True,
                                             is_extended_id=False))
        chk.check(_firmware_tick, node, fw, t, k, full=n % 200 == 0, label="diag")
        node.run_idle_work()                # request handling: idle work, not traced
        n += 1

    try:
        while bench.tick < 12000 and bench.step(hook):
            pass
    finally:
        bench.close()
    assert n >= 3000
    assert server.requests >= n // 40 - 2            # the requests were answered ...
    assert server.link.tx_frames >= server.requests * 2 // 3 - 2   # ... their frames sent in the tick
    print(chk.report())
    chk.assert_clean()
