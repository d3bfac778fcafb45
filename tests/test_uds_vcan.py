"""UDS diagnostics (firmware_py/diagnostics) over real SocketCAN vcan0: the firmware process and a
udsoncan tester (can-isotp, CAN FD frames of 64 bytes) on the kernel's vcan0, through the
kernel's CAN_RAW sockets with CAN FD enabled and the tester's kernel receive filter. The same
server as tests/test_uds_diagnostics.py over brdct_unix: DIDs, NRCs, SecurityAccess with the
development key, DTC read and clear. Marked ``vcan``: scripts/test.sh runs it natively where
vcan0 exists, else inside ../shared/vcan-vm/run (a 1-vCPU TCG VM in which Python runs 20-30x
slower, so the firmware's start-up is waited for as an event, its first cyclic frame)."""
from __future__ import annotations

import pytest
from udsoncan.services import DiagnosticSessionControl

from brdct_common.transport import vcan_available
from tools.cli.diag import DIDS, decode_did

from _diag_harness import firmware_with_tester, raw_request

EXTENDED = DiagnosticSessionControl.Session.extendedDiagnosticSession


@pytest.mark.vcan
@pytest.mark.skipif(not vcan_available("vcan0"),
                    reason="needs SocketCAN vcan0: not on this host; run inside ../shared/vcan-vm/run "
                           "(pytest -m vcan)")
def test_uds_over_vcan(tmp_path):
    with firmware_with_tester(tmp_path / "fw", bus_kind="socketcan", channel="vcan0", attempts=6,
                              request_timeout_s=20.0, start_timeout_s=900.0) as (client, _):
        did = DIDS["version"][0]
        version = decode_did("version", client.read_data_by_identifier(did).service_data.values[did])
        assert version.startswith("brdct ")
        assert raw_request(client, b"\x22\x12\x34", timeout_s=20.0) == b"\x7f\x22\x31"     # unknown DID
        assert raw_request(client, b"\x14\xff\xff\xff", timeout_s=20.0) == b"\x7f\x14\x33"  # locked
        client.change_session(EXTENDED)
        client.unlock_security_access(1)
        client.clear_dtc(0xFFFFFF)
        assert raw_request(client, b"\x19\x01\x08", timeout_s=20.0)[:4] == b"\x59\x01\xff\x01"
