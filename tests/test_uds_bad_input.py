"""Random and malformed UDS / ISO-TP frames at the firmware's diagnostic server (hypothesis):
wrong lengths, every PCI type with random payloads, truncated multi-frame sequences, unknown
services, floods. In-process lockstep bench, so the comparison is exact: the firmware never
raises, sends at most one diagnostic frame per 20 ticks whatever arrives, and its control
outputs (TCU_ACTUATOR_CMD, TCU_STATUS, every tick) are identical to a run without any
diagnostic traffic (no random frame can unlock SecurityAccess, so none may reset or write).
"""
from __future__ import annotations

import can
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as hs

from firmware_py.diagnostics.uds_server import attach_diagnostics
from tools.run.inprocess import InProcessBench

TICKS = 1500


def _run(frames_at=None):
    """Control outputs per tick; ``frames_at``: tick -> list of payloads for the request id."""
    bench = InProcessBench("upshift-validation")
    server = attach_diagnostics(bench.fw) if frames_at is not None else None
    node = bench.fw_node
    cmd = node.codebook["TCU_ACTUATOR_CMD"].values
    status = node.codebook["TCU_STATUS"].values
    outputs = []
    sent = []

    def hook(fw, t, k):
        if server is not None:
            for data in frames_at.get(k, ()):
                server.link.on_frame(can.Message(arbitration_id=server.link.rx_id, data=data,
                                                 is_fd=len(data) > 8, is_extended_id=False))
            before = server.link.tx_frames
        node.drain(t)
        fw._one_tick(t, k, 0.0)
        outputs.append(tuple(cmd) + tuple(status))
        if server is not None:
            sent.append(server.link.tx_frames - before)
        node.run_idle_work()

    try:
        while bench.tick < TICKS and bench.step(hook):
            pass
    finally:
        bench.close()
    return outputs, sent, server


_REFERENCE = {}


def _reference():
    if "out" not in _REFERENCE:
        _REFERENCE["out"] = _run()[0]
    return _REFERENCE["out"]


_pci = hs.sampled_from([0x00, 0x01, 0x02, 0x07, 0x0F, 0x10, 0x1F, 0x21, 0x2F, 0x30, 0x31, 0x32, 0x3F, 0xFF])
_service = hs.sampled_from([0x10, 0x11, 0x14, 0x19, 0x22, 0x27, 0x3E, 0x31, 0x2E, 0x85, 0x00, 0xFF])
_frame = hs.one_of(
    hs.binary(min_size=0, max_size=64),                                   # anything
    hs.tuples(_pci, _service, hs.binary(max_size=62)).map(lambda p: bytes((p[0], p[1])) + p[2]),
    hs.tuples(hs.integers(1, 7), _service, hs.binary(max_size=6))        # well-formed single frames
      .map(lambda p: (bytes((p[0], p[1])) + p[2]).ljust(8, b"\xcc")),
    hs.tuples(hs.integers(8, 4095), hs.binary(min_size=62, max_size=62))   # first frame, never continued
      .map(lambda p: bytes((0x10 | (p[0] >> 8), p[0] & 0xFF)) + p[1]),
)
_traffic = hs.dictionaries(hs.integers(0, TICKS - 1), hs.lists(_frame, min_size=1, max_size=12),
                           min_size=1, max_size=60)


@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)
@given(_traffic)
def test_malformed_diagnostic_traffic_changes_no_control_output(frames_at):
    outputs, sent, server = _run(frames_at)
    assert outputs == _reference()
    assert max(sent) <= 1 and sum(sent) <= TICKS // 20 + 1
    assert server.resets == 0 and server.security.unlocked is False
