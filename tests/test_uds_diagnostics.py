"""UDS diagnostics of the running firmware (firmware_py/diagnostics), driven by udsoncan over
can-isotp as the independent client on the brdct_unix bus:

- a fault-campaign fault (clutch-1 force sensor saturated during a launch, docs/faults.md code
  10) latched in one run is the confirmed DTC P170A-00 in the next power cycle, survives a
  restart, and is gone after ClearDiagnosticInformation (also after the next restart);
- bad requests get the ISO 14229-1 negative response codes;
- SecurityAccess: a pluggable key algorithm from a file outside the repo unlocks; wrong keys are
  counted, the third locks out, and a locked server refuses clearing and resetting;
- ECUReset softReset re-initialises the firmware (tick counter restarts, phase back to INIT) and
  is refused outside NEUTRAL / FAULT_SAFE.
"""
from __future__ import annotations

import json
import textwrap

import pytest
from udsoncan.services import DiagnosticSessionControl

from firmware_py.diagnostics.dtc_store import CONFIRMED, TEST_FAILED, dtc_of
from firmware_py.fault_monitor import FAULT_FORCE1
from firmware_py.mu_adaptation import SCHEMA as MU_SCHEMA
from firmware_py.phases import Phase
from tools.cli.diag import DIDS, decode_did
from tools.run.launcher import run_bench

from _diag_harness import firmware_with_tester, raw_request

EXTENDED = DiagnosticSessionControl.Session.extendedDiagnosticSession
DTC_FORCE1 = dtc_of(FAULT_FORCE1)


def _read(client, name):
    did = DIDS[name][0]
    return decode_did(name, client.read_data_by_identifier(did).service_data.values[did])


def _dtcs(client, mask=0xFF):
    return {d.id: d.status.get_byte_as_int() for d in client.get_dtc_by_status_mask(mask).service_data.dtcs}


@pytest.mark.slow
def test_latched_fault_is_confirmed_dtc_across_restarts_until_cleared(tmp_path):
    dtc_file = tmp_path / "tcu_dtc.json"
    res = run_bench("launch-forward", tmp_path / "campaign", bus="brdct_unix", quiet=True, timeout_s=900,
                    extra_plant=["--fault", "force_saturate,trigger=time,delay=1.0,clutch=1"],
                    extra_firmware=["--dtc-file", str(dtc_file)])
    assert res["firmware"]["fault_latched"] == FAULT_FORCE1, res["firmware_stderr_tail"]
    image = json.loads(dtc_file.read_text())
    assert image["dtcs"][f"0x{DTC_FORCE1:06X}"]["status"] & CONFIRMED

    # next power cycle: confirmed, but not failing now (the sensor is healthy, no plant runs)
    with firmware_with_tester(tmp_path / "cycle2", dtc_file=dtc_file) as (client, _):
        confirmed = _dtcs(client, CONFIRMED)
        assert DTC_FORCE1 in confirmed
        assert not confirmed[DTC_FORCE1] & TEST_FAILED
        client.change_session(EXTENDED)
        client.unlock_security_access(1)
        client.clear_dtc(0xFFFFFF)
        assert DTC_FORCE1 not in _dtcs(client)
    # the clear is in the file: the next restart does not bring the DTC back
    with firmware_with_tester(tmp_path / "cycle3", dtc_file=dtc_file) as (client, _):
        assert DTC_FORCE1 not in _dtcs(client)
    assert f"0x{DTC_FORCE1:06X}" not in json.loads(dtc_file.read_text())["dtcs"]


def test_negative_responses_for_bad_requests(tmp_path):
    with firmware_with_tester(tmp_path / "fw") as (client, _):
        cases = [
            (b"\x85\x02", b"\x7f\x85\x11"),              # service not supported
            (b"\x22\xf1", b"\x7f\x22\x13"),              # RDBI: odd length
            (b"\x22\x12\x34", b"\x7f\x22\x31"),          # RDBI: unknown DID
            (b"\x10\x05", b"\x7f\x10\x12"),              # session not supported
            (b"\x10\x03\x00", b"\x7f\x10\x13"),          # DSC: wrong length
            (b"\x27\x01", b"\x7f\x27\x7f"),              # SecurityAccess in the default session
            (b"\x19\x0a\xff", b"\x7f\x19\x12"),          # RDTCI: sub-function not supported
            (b"\x19\x02", b"\x7f\x19\x13"),              # RDTCI: mask missing
            (b"\x14\xff\xff\xff", b"\x7f\x14\x33"),      # clear while locked
            (b"\x14\x01\x02\x03", b"\x7f\x14\x31"),      # clear: group not supported
            (b"\x11\x01", b"\x7f\x11\x12"),              # hard reset not supported
            (b"\x11\x03", b"\x7f\x11\x33"),              # soft reset while locked
            (b"\x3e\x00", b"\x7e\x00"),
        ]
        for request, expected in cases:
            assert raw_request(client, request) == expected, request.hex()
        # suppressPosRspMsgIndicationBit: no answer; the next request is answered normally
        assert raw_request(client, b"\x3e\x80", timeout_s=1.0) is None
        assert raw_request(client, b"\x22\xf1\xc0")[:3] == b"\x62\xf1\xc0"


def _write_security(tmp_path, lockout_s=3600.0):
    """A key algorithm and its configuration outside the repository (tmp_path)."""
    (tmp_path / "bench_keys.py").write_text(textwrap.dedent("""
        def key(seed, level):
            # reversed seed XOR 0x77 + level
            return bytes(((b ^ 0x77) + level) & 0xFF for b in reversed(seed))
    """))
    cfg = tmp_path / "security.toml"
    cfg.write_text(f'algorithm = "bench_keys:key"\nmax_attempts = 3\nlockout_s = {lockout_s}\n')
    return cfg


def test_security_pluggable_key_wrong_keys_and_lockout(tmp_path, monkeypatch):
    cfg = _write_security(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))       # the tester loads the same algorithm
    with firmware_with_tester(tmp_path / "fw", security_file=cfg, env_path=tmp_path) as (client, _):
        client.change_session(EXTENDED)
        client.unlock_security_access(1)             # the pluggable algorithm's key is accepted
        client.clear_dtc(0xFFFFFF)
        client.change_session(DiagnosticSessionControl.Session.defaultSession)   # locks again
        assert raw_request(client, b"\x14\xff\xff\xff") == b"\x7f\x14\x33"
        client.change_session(EXTENDED)
        assert raw_request(client, b"\x27\x02\x00\x00\x00\x00") == b"\x7f\x27\x24"   # key without seed
        answers = []
        for _ in range(3):
            seed = raw_request(client, b"\x27\x01")
            assert seed[:2] == b"\x67\x01" and len(seed) == 6
            from bench_keys import key
            wrong = bytes(b ^ 0xFF for b in key(seed[2:], 1))
            answers.append(raw_request(client, b"\x27\x02" + wrong))
        assert answers == [b"\x7f\x27\x35", b"\x7f\x27\x35", b"\x7f\x27\x36"]
        # locked out: no seed, no key, no clear, no reset
        assert raw_request(client, b"\x27\x01") == b"\x7f\x27\x37"
        assert raw_request(client, b"\x27\x02\x01\x02\x03\x04") == b"\x7f\x27\x37"
        assert raw_request(client, b"\x14\xff\xff\xff") == b"\x7f\x14\x33"
        assert raw_request(client, b"\x11\x03") == b"\x7f\x11\x33"


def _wait_phase(client, phase, tries=400):
    for _ in range(tries):                            # bounded wait, one request per step
        if _read(client, "phase")["phase"] == phase:
            return
    pytest.fail(f"the firmware never reached {Phase(phase).name}")


def test_soft_reset_keeps_the_learned_mu_factors(tmp_path):
    """The mu factors learned so far survive ECUReset softReset (DID 0xF1B2 reads the same
    before and after; before the fix the rebuild from the start-up calibration put them back to
    1). They were learned by an earlier run and saved by its shut-down: the firmware loads them
    at start-up from --adaptation-file, the path a learned value takes into a run. The tick
    counter shows that the reset took place."""
    k = (1.125, 0.875)                                 # inside the calibration bounds 0.5..2, exact in float32
    adaptation = tmp_path / "mu_adaptation.json"
    adaptation.write_text(json.dumps({"schema": MU_SCHEMA, "variant": "brdct", "mu_factor": list(k),
                                      "observed_slip_s": [3.0, 2.0]}))
    with firmware_with_tester(tmp_path / "fw", extra=["--adaptation-file", str(adaptation)]) as (client, _):
        assert tuple(_read(client, "mu-factor").values()) == k
        _wait_phase(client, Phase.FAULT_SAFE)
        client.change_session(EXTENDED)
        client.unlock_security_access(1)
        ticks_before = _read(client, "deadline")["ticks"]
        assert raw_request(client, b"\x11\x03") == b"\x51\x03"
        assert _read(client, "deadline")["ticks"] < ticks_before
        assert tuple(_read(client, "mu-factor").values()) == k


def test_soft_reset_reinitialises_only_in_neutral_or_fault_safe(tmp_path):
    """Alone on the bus the firmware starts in INIT and, without sensor frames, aborts to
    FAULT_SAFE on the 2 s INIT time limit. In FAULT_SAFE the reset is accepted and the firmware
    starts over (tick counter from 0, INIT, default session, locked); in INIT it is refused
    (conditionsNotCorrect)."""
    with firmware_with_tester(tmp_path / "fw") as (client, _):
        refused = False
        for _ in range(5):
            _wait_phase(client, Phase.FAULT_SAFE)
            client.change_session(EXTENDED)
            client.unlock_security_access(1)
            ticks_before = _read(client, "deadline")["ticks"]
            assert raw_request(client, b"\x11\x03") == b"\x51\x03"
            assert _read(client, "deadline")["ticks"] < ticks_before
            # the reset ended the extended session: locked again
            assert raw_request(client, b"\x14\xff\xff\xff") == b"\x7f\x14\x33"
            client.change_session(EXTENDED)
            client.unlock_security_access(1)
            before = _read(client, "phase")["phase"]
            answer = raw_request(client, b"\x11\x03")
            after = _read(client, "phase")["phase"] if answer != b"\x51\x03" else None
            if before == after == Phase.INIT:
                assert answer == b"\x7f\x11\x22"
                refused = True
                break
        assert refused, "never caught the firmware in INIT after a reset"



def test_soft_reset_returns_the_xcp_page_to_the_loaded_calibration():
    """After a soft reset the application runs on the calibration loaded at start-up, so the
    XCP RAM page must show those values again, not a gain written before the reset (else an
    upload would report a value the tick no longer uses). In-process firmware process with its
    XCP slave on a virtual bus; the write goes through the slave's command handler (seed and
    key, SET_MTA, DOWNLOAD) and its tick swap; the reset is the server's reset step (the UDS
    request path and its NEUTRAL / FAULT_SAFE condition are tested over udsoncan above)."""
    import struct

    from brdct_common.transport import open_bus
    from firmware_py.diagnostics.dtc_store import DtcStore
    from firmware_py.diagnostics.security import development_key
    from firmware_py.diagnostics.uds_server import UdsServer
    from firmware_py.xcp.registry import by_name
    from firmware_py.xcp.slave import XcpSlave
    from tools.run.inprocess import InProcessBench

    bench = InProcessBench("upshift-validation")
    xbus = open_bus("virtual", f"xcp-reset-{id(bench)}", fd=False)
    try:
        fw = bench.fw
        slave = XcpSlave(fw, xbus)
        fw.xcp = slave
        server = UdsServer(fw, DtcStore(None))
        kp = by_name("force_kp")
        cal_kp = struct.unpack("<f", struct.pack("<f", fw.app.cal.control.force_kp))[0]
        assert slave.handle(b"\xff\x00")[0] == 0xFF                       # CONNECT
        seed = slave.handle(b"\xf8\x00\x01")[2:]                          # GET_SEED CAL/PAG
        key = development_key(seed, 1)
        assert slave.handle(bytes((0xF7, len(key))) + key)[0] == 0xFF      # UNLOCK
        assert slave.handle(b"\xf6\x00\x00\x00" + struct.pack("<I", kp.address)) == b"\xff"
        assert slave.handle(b"\xf0\x04" + struct.pack("<f", 2.0)) == b"\xff"
        slave.tick(1)                                                      # the swap at the boundary
        assert fw.app.control.act1.g.force_kp == 2.0
        assert struct.unpack("<f", slave.read_memory(kp.address, 4))[0] == 2.0
        server._soft_reset()
        assert fw.app.control.act1.g.force_kp == fw.app.cal.control.force_kp
        assert struct.unpack("<f", slave.read_memory(kp.address, 4))[0] == cal_kp
    finally:
        xbus.shutdown()
        bench.close()
