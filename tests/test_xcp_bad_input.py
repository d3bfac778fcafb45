"""Random and malformed XCP command frames at the firmware's XCP slave (hypothesis): every
command code with random parameters and lengths, unknown codes, empty frames, floods, DAQ
configurations half built or started out of order. In-process lockstep bench, so the comparison
is exact: the slave never raises, answers each command with at most one 8-byte packet, sends
at most MAX_ODTS DAQ frames per tick whatever was configured, and the control outputs
(TCU_ACTUATOR_CMD, TCU_STATUS, every tick) are identical to a run without XCP (no random frame
can guess the seed's key, so no calibration write may pass)."""
from __future__ import annotations

import can
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as hs

from brdct_common.transport import open_bus
from firmware_py.xcp.slave import CAN_ID_MASTER, CAN_ID_SLAVE, MAX_ODTS, XcpSlave
from tools.run.inprocess import InProcessBench

TICKS = 1200


def _run(frames_at=None, seq=[0]):
    bench = InProcessBench("upshift-validation")
    slave = master = None
    if frames_at is not None:
        seq[0] += 1
        channel = f"xcp-bad-{id(bench)}-{seq[0]}"
        slave = XcpSlave(bench.fw, open_bus("virtual", channel, fd=False))
        bench.fw.xcp = slave
        master = open_bus("virtual", channel, fd=False)
    node = bench.fw_node
    cmd = node.codebook["TCU_ACTUATOR_CMD"].values
    status = node.codebook["TCU_STATUS"].values
    outputs, daq_per_tick, answers = [], [], []

    def hook(fw, t, k):
        if master is not None:
            for data in frames_at.get(k, ()):
                master.send(can.Message(arbitration_id=CAN_ID_MASTER, data=data, is_extended_id=False))
            before = slave.daq_frames
        node.drain(t)
        fw._one_tick(t, k, 0.0)
        outputs.append(tuple(cmd) + tuple(status))
        if master is not None:
            daq_per_tick.append(slave.daq_frames - before)
        node.run_idle_work()
        if master is not None:
            while (msg := master.recv(0.0)) is not None:
                assert msg.arbitration_id == CAN_ID_SLAVE and len(msg.data) <= 8
                if msg.data and msg.data[0] >= 0xFE:
                    answers.append(bytes(msg.data))

    try:
        while bench.tick < TICKS and bench.step(hook):
            pass
    finally:
        bench.close()
        if master is not None:
            master.shutdown()
            slave.close()
    return outputs, daq_per_tick, answers, slave


_REFERENCE = {}


def _reference():
    if "out" not in _REFERENCE:
        _REFERENCE["out"] = _run()[0]
    return _REFERENCE["out"]


_code = hs.sampled_from([0xFF, 0xFE, 0xFD, 0xFC, 0xFB, 0xFA, 0xF8, 0xF7, 0xF6, 0xF5, 0xF4, 0xF0, 0xED,
                         0xE2, 0xE1, 0xE0, 0xDF, 0xDE, 0xDD, 0xDC, 0xDA, 0xD9, 0xD8, 0xD7, 0xD6, 0xD5,
                         0xD4, 0xD3, 0x00, 0x42, 0xC0])
_frame = hs.one_of(
    hs.binary(min_size=0, max_size=8),
    hs.tuples(_code, hs.binary(max_size=7)).map(lambda p: bytes((p[0],)) + p[1]),
    hs.just(b"\xff\x00"),                                              # CONNECT, so the rest is served
    hs.tuples(hs.integers(0, 2), hs.integers(0, 3)).map(lambda p: bytes((0xDE, p[0], p[1], 0))),
    hs.just(b"\xdd\x01"),
)
_traffic = hs.dictionaries(hs.integers(0, TICKS - 1), hs.lists(_frame, min_size=1, max_size=10),
                           min_size=1, max_size=80)


@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)
@given(_traffic)
@example({10: [b"\xff\x00", b"\xd5\x00\x08\x00", b"\xd4\x00\x00\x00\x10", b"\xd3\x00\x00\x00\x00\x07",
               b"\xe1\xff\x04\x00\x00\x00\x10\x00", b"\xde\x01\x00\x00", b"\xf6\x00\x00\x00\x00\x00\x20\x00",
               b"\xf0\x04\x00\x00\x80\x40", b"\xf7\x04\x01\x02\x03\x04", b"\xf8\x00\x01"]})
def test_malformed_xcp_traffic_changes_no_control_output(frames_at):
    outputs, daq_per_tick, answers, slave = _run(frames_at)
    if any(f[:1] == b"\xff" and len(f) >= 2 for frames in frames_at.values() for f in frames):
        assert answers, "a CONNECT was sent but nothing was answered"
    assert outputs == _reference()
    assert max(daq_per_tick) <= MAX_ODTS
    assert slave.cal_swaps == 0 and not slave.security.unlocked
    assert all(a[0] in (0xFE, 0xFF) for a in answers)
