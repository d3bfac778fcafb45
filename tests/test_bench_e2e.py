"""End to end: firmware and plant as two OS processes over CAN, in lockstep, completing a launch
and a 1->2 up-shift; the recorded traffic is decoded and checked (alive counters advance, no
CRC errors, no timeouts, shift completed, every recorded E2E frame accepted by autosar-e2e).

- ``test_two_process_upshift_local_bus`` runs on every host over the brdct_unix stand-in.
- ``test_two_process_upshift_vcan`` runs over real SocketCAN vcan0: natively where vcan0 exists,
  and in CI inside ../shared/vcan-vm/run (``pytest -m vcan``). Elsewhere it is skipped and says why.
"""
from __future__ import annotations

import json

import e2e.p05
import e2e.p11
import numpy as np
import pytest

from brdct_common.dbc import e2e_config, load_database
from brdct_common.recording import decode_log, read_can_log
from brdct_common.transport import vcan_available
from tools.run.launcher import run_bench

E2E_MESSAGES = ("TCU_ACTUATOR_CMD", "TCU_STATUS", "BENCH_SENSORS", "BENCH_DRIVER_REQUEST",
                "BENCH_STATUS", "TCU_DIAG", "TCU_GEAR_CMD")


def _check_run(out, result):
    assert result["success"], json.dumps({k: result.get(k) for k in (
        "plant_stderr_tail", "firmware_stderr_tail")}, indent=1)
    plant, fw = result["plant"], result["firmware"]
    assert plant["reason"] == "up-shift 1->2 completed"
    for phase in ("LAUNCH", "ENGAGED", "PRESELECT", "TORQUE_PHASE", "INERTIA_PHASE", "LOCKUP"):
        assert phase in plant["phases"], plant["phases"]
    assert "FAULT_SAFE" not in plant["phases"]
    assert fw["final_gear"] == 2 and fw["shift_count"] == 1
    for side in (plant["plant_rx"], fw["rx"]):
        assert side["crc_error"] == 0 and side["stale"] == 0 and side["lost"] == 0
        assert side["repeated"] == 0 and side["out_of_order"] == 0 and side["bad_length"] == 0
    assert plant["plant_cmd_timeouts"] == 0
    # decoded traffic: every E2E message present, alive counters advance by exactly 1 mod the
    # profile's counter range (15 for Profile 11, 256 for Profile 5)
    db = load_database()
    log = decode_log(out / "can.log", db)
    assert log.frames_failed == 0
    for name in E2E_MESSAGES:
        counters = log[name]["Counter"].astype(int)
        assert len(counters) > 10, name
        modulus = 15 if e2e_config(db.get_message_by_name(name)).profile == "Profile11" else 256
        steps = np.diff(counters) % modulus
        assert np.all(steps == 1), f"{name}: alive counter did not advance by 1"
    # every recorded E2E frame passes the independent autosar-e2e checker
    cfg = {m.frame_id: e2e_config(m) for m in db.messages}
    n_checked = 0
    for msg in read_can_log(out / "can.log"):
        c = cfg.get(msg.arbitration_id)
        if c is None:
            continue
        check = e2e.p11.e2e_p11_check if c.profile == "Profile11" else e2e.p05.e2e_p05_check
        assert check(bytearray(msg.data), c.data_id), (hex(msg.arbitration_id), bytes(msg.data).hex())
        n_checked += 1
    assert n_checked > 1000
    status = log["TCU_STATUS"]
    assert set(np.unique(status["Phase"]).astype(int)) >= {1, 2, 3, 4, 5, 6}
    assert status["Gear"][-1] == 2
    # the firmware commanded on each plant tick: one actuator command per sensor frame
    n_cmd = len(log["TCU_ACTUATOR_CMD"]["Counter"])
    n_sens = len(log["BENCH_SENSORS"]["Counter"])
    assert abs(n_cmd - n_sens) <= 1


@pytest.mark.slow
def test_two_process_upshift_local_bus(tmp_path):
    """Two processes over the local brdct_unix bus (available on every host)."""
    out = tmp_path / "e2e-unix"
    result = run_bench("e2e", out, bus="brdct_unix", quiet=True, timeout_s=600)
    _check_run(out, result)


@pytest.mark.vcan
@pytest.mark.skipif(not vcan_available("vcan0"),
                    reason="needs SocketCAN vcan0: not on this host; CI runs this test inside "
                           "../shared/vcan-vm/run (pytest -m vcan)")
def test_two_process_upshift_vcan(tmp_path):
    """Two processes over real SocketCAN vcan0 (CAN FD frames through the kernel)."""
    out = tmp_path / "e2e-vcan"
    result = run_bench("e2e", out, bus="socketcan", channel="vcan0", quiet=True, timeout_s=1500)
    assert result["bus"] == "socketcan"
    _check_run(out, result)
