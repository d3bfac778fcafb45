"""The per-tick part of the XCP slave allocates nothing while DAQ lists run and calibrations are
written.

An in-process bench (launch + up-shift) with the XCP slave attached on its own virtual bus; the
slave is configured through its command handler (the bytes a master sends): two DAQ lists,
one on the per-tick event (five ODTs, i.e. five frames every tick) and one on the 10 ms event,
both timestamped, and every 400 ticks a calibration write (the force-loop gain, alternating
between two values inside its limits) that the next tick swaps in. The traced firmware tick
(drain + TcuProcess._one_tick, now including XcpSlave.tick: the DAQ frames filled in place and
sent, the page swap) must pass the bytecode allocation checker of tests/_alloc.py with the same
KNOWN list as tests/test_tick_allocation_trace.py. Command handling runs as idle work between
the ticks, outside the traced window, as in the real loops.
"""
from __future__ import annotations

import struct

import can
import pytest

from _alloc import TickAllocationChecker, register_codec_sources
from brdct_common.transport import open_bus
from firmware_py.diagnostics.security import development_key
from firmware_py.xcp.registry import by_name
from firmware_py.xcp.slave import MAX_ODTS, XcpSlave
from test_tick_allocation_trace import KNOWN, _firmware_tick
from tools.run.inprocess import InProcessBench

LISTS = ((0, 0, (("fault_code", "target_gear"), ("ticks", "phase", "gear"), ("i1_cmd",), ("T1_est",),
                 ("force_kp_in_effect",))),
         (1, 1, (("phase", "gear"), ("w_ps",))))


def _ok(slave, req: bytes) -> bytes:
    res = slave.handle(req)
    assert res is not None and res[0] == 0xFF, (req.hex(), res)
    return res


def _configure(slave):
    _ok(slave, b"\xff\x00")                                        # CONNECT
    seed = _ok(slave, b"\xf8\x00\x01")[2:]                         # GET_SEED CAL/PAG
    key = development_key(seed, 1)
    _ok(slave, bytes((0xF7, len(key))) + key)                      # UNLOCK
    _ok(slave, b"\xd6")                                            # FREE_DAQ
    _ok(slave, struct.pack("<BBH", 0xD5, 0, len(LISTS)))           # ALLOC_DAQ
    for n, _, odts in LISTS:
        _ok(slave, struct.pack("<BBHB", 0xD4, 0, n, len(odts)))    # ALLOC_ODT
    for n, _, odts in LISTS:
        for k, names in enumerate(odts):
            _ok(slave, struct.pack("<BBHBB", 0xD3, 0, n, k, len(names)))   # ALLOC_ODT_ENTRY
    for n, event, odts in LISTS:
        for k, names in enumerate(odts):
            _ok(slave, struct.pack("<BBHBB", 0xE2, 0, n, k, 0))    # SET_DAQ_PTR
            for name in names:
                m = by_name(name)
                _ok(slave, struct.pack("<BBBBI", 0xE1, 0xFF, m.size, 0, m.address))   # WRITE_DAQ
        _ok(slave, struct.pack("<BBHHBB", 0xE0, 0x10, n, event, 1, 0))             # SET_DAQ_LIST_MODE
        _ok(slave, struct.pack("<BBH", 0xDE, 2, n))                # START_STOP_DAQ_LIST select
    _ok(slave, b"\xdd\x01")                                        # START_STOP_SYNCH start selected


@pytest.mark.slow
def test_xcp_tick_allocation_free_with_daq_and_calibration(tmp_path):
    bench = InProcessBench("upshift-validation")
    register_codec_sources(bench.fw_node.codebook)
    channel = f"xcp-alloc-{id(tmp_path)}"
    slave_bus = open_bus("virtual", channel, fd=False)
    master_bus = open_bus("virtual", channel, fd=False)
    slave = XcpSlave(bench.fw, slave_bus)
    bench.fw.xcp = slave
    _configure(slave)
    kp = by_name("force_kp")
    chk = TickAllocationChecker(allow=KNOWN)
    node = bench.fw_node
    n = 0
    frames = 0

    def hook(fw, t, k):
        nonlocal n, frames
        if n % 400 == 200:                  # a master's calibration write, between the ticks
            value = 0.8 if (n // 400) % 2 else 1.2
            _ok(slave, struct.pack("<BBBBI", 0xF6, 0, 0, 0, kp.address))          # SET_MTA
            _ok(slave, bytes((0xF0, 4)) + struct.pack("<f", value))               # DOWNLOAD
        chk.check(_firmware_tick, node, fw, t, k, full=n % 200 == 0, label="xcp")
        node.run_idle_work()
        while master_bus.recv(0.0) is not None:      # the master drains the DAQ frames
            frames += 1
        n += 1

    try:
        while bench.tick < 12000 and bench.step(hook):
            pass
    finally:
        bench.close()
        slave_bus.shutdown()
        master_bus.shutdown()
    assert n >= 3000
    assert slave.cal_swaps == len([i for i in range(n) if i % 400 == 200])   # every write swapped in
    # 5 frames every tick, 2 more every 20th tick: bounded by MAX_ODTS per tick
    assert slave.daq_frames == frames >= 5 * n
    assert slave.daq_frames <= MAX_ODTS * n
    assert slave.tx_errors == 0
    print(chk.report())
    chk.assert_clean()
