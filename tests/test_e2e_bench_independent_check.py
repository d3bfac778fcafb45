"""A short bench run (plant and firmware in one process, lockstep, python-can virtual bus): a
third node on the same bus records every frame, and EVERY recorded E2E frame is checked with
the independent ``autosar-e2e`` package (Profile 11 / Profile 5 with the DBC's data IDs);
the counters of each message advance by exactly one (mod the profile's counter range), both
receivers report no E2E errors, and TCU_DIAG carries the E2E_SM state."""

from __future__ import annotations

import can
import e2e.p05
import e2e.p11

from brdct_common.dbc import e2e_config, load_database, message_timing
from brdct_common.e2e_state_machine import SM_INIT, SM_NODATA, SM_VALID
from tools.run.inprocess import InProcessBench

TICKS = 1500        # 0.75 s simulated: start-up, 10 ms and 100 ms frames several times


def test_every_bench_frame_passes_autosar_e2e(tmp_path):
    db = load_database()
    by_id = {m.frame_id: m for m in db.messages}
    cfg = {m.frame_id: e2e_config(m) for m in db.messages}
    bench = InProcessBench("e2e")
    logger = can.Bus(interface="virtual", channel=bench.plant_bus.channel_id)
    frames = []
    try:
        while bench.tick < TICKS and bench.step():
            while (msg := logger.recv(0.0)) is not None:
                frames.append((msg.arbitration_id, bytearray(msg.data)))
        fw_rx, plant_rx = bench.fw_node.rx, bench.plant_node.rx
        # both receivers: every E2E message they received is VALID, none failed E2E
        for monitor in (fw_rx, plant_rx):
            assert monitor.crc_error == 0 and monitor.bad_length == 0
            assert monitor.repeated == 0 and monitor.out_of_order == 0 and monitor.lost == 0
            for state in monitor.states:
                if state.sm is not None and state.accepted > 1:
                    assert state.sm.state == SM_VALID, state
    finally:
        logger.shutdown()
        bench.close()
    checked = {}
    last_counter = {}
    for frame_id, data in frames:
        message = by_id[frame_id]
        c = cfg[frame_id]
        if c is None:
            assert message_timing(message).lockstep_only, message.name
            continue
        if c.profile == "Profile11":
            ok = e2e.p11.e2e_p11_check(data, c.data_id)
            counter, modulus = data[1] & 0x0F, 15
        else:
            ok = e2e.p05.e2e_p05_check(data, c.data_id)
            counter, modulus = data[2], 256
        assert ok, f"{message.name}: autosar-e2e rejects {bytes(data).hex()}"
        if frame_id in last_counter:
            assert counter == (last_counter[frame_id] + 1) % modulus, message.name
        last_counter[frame_id] = counter
        checked[message.name] = checked.get(message.name, 0) + 1
    # TCU_DIAG.RxE2EState: the worst E2E_SM state of the TCU's inputs, NODATA/INIT while the
    # 100 ms BENCH_SCENARIO_CTRL has been seen once only, VALID at the end of the run
    diag = by_id[db.get_message_by_name("TCU_DIAG").frame_id]
    states = [diag.decode(bytes(d), decode_choices=False)["RxE2EState"] for i, d in frames
              if i == diag.frame_id]
    assert states[0] in (SM_NODATA, SM_INIT) and states[-1] == SM_VALID, states
    # every E2E message of the DBC was on the bus (the 100 ms one at least 7 times)
    assert set(checked) == {m.name for m in db.messages if cfg[m.frame_id] is not None}
    assert checked["BENCH_SENSORS"] >= TICKS - 1 and checked["TCU_ACTUATOR_CMD"] >= TICKS - 2
    assert min(checked.values()) >= 7, checked
