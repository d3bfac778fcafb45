"""Stall logs and fault-reset attribution (``brdct benchmark realtime`` / ``endurance``): a
tick late enough for the peer's 1.5 ms timeout to expire is logged with its start on the
host's monotonic clock, and each fault reset is mapped to the stall that preceded it (which
process, when, how long); a run without stalls reports none, and a reset with no stall
before it stays unattributed. Synthetic lateness logs only: nothing here is timed."""
from __future__ import annotations

import pytest

from brdct_common.realtime import StallLog, attribute_fault_resets
from tests._alloc import TickAllocationChecker
from tools.benchmarks.endurance import attribution, format_attribution

PERIOD = 0.0005


def _log(lateness_by_tick: dict, ticks: int, t0: float = 100.0) -> StallLog:
    """A StallLog fed one synthetic tick every period, with the given lateness at some ticks."""
    log = StallLog(threshold_s=0.0015 - PERIOD)
    for k in range(ticks):
        late = lateness_by_tick.get(k, 20e-6)
        log.note(t0 + k * PERIOD + late, late)
    return log


def test_stall_log_records_only_ticks_that_silence_the_peer_past_its_timeout():
    log = _log({100: 0.0009, 200: 0.0012, 300: 0.004}, 1000)      # 0.9 ms: 1.4 ms silence, no
    assert log.count == 2 and log.over_count == 1                  # 4 ms is also > 1.5 ms late
    (s1, l1), (s2, l2) = log.stalls()
    assert s1 == pytest.approx(100.0 + 200 * PERIOD) and l1 == pytest.approx(0.0012)
    assert s2 == pytest.approx(100.0 + 300 * PERIOD) and l2 == pytest.approx(0.004)


def test_fault_reset_is_mapped_to_the_stall_that_caused_it():
    """Plant stalls 8 ms at tick 4000 (t0 + 2 s), the firmware 3 ms at tick 10000 (t0 + 5 s);
    resets 120 ms after each, and one at t0 + 8 s with no stall before it. A longer firmware
    stall 0.4 s before the first (survived: no reset followed it) is not the cause."""
    fw = _log({3200: 0.030, 10000: 0.003}, 20000)
    pl = _log({4000: 0.008}, 20000)
    resets = [100.0 + 2.12, 100.0 + 5.12, 100.0 + 8.0]
    att = attribute_fault_resets(resets, {"firmware": fw.stalls(), "plant": pl.stalls()}, window_s=1.0)
    assert [a["stall"]["process"] if a["stall"] else None for a in att] == ["plant", "firmware", None]
    assert att[0]["stall"]["length_s"] == pytest.approx(0.008)     # the latest in the window
    assert att[0]["stall"]["lead_s"] == pytest.approx(0.12)
    assert att[1]["stall"]["start_s"] == pytest.approx(105.0)


def test_endurance_summary_attributes_each_reset_and_reports_none_without_stalls():
    fw = _log({10000: 0.003}, 20000)
    pl = _log({4000: 0.008}, 20000)
    res = {"firmware": {"clock_t0_perf_s": 100.0, "stalls": fw.summary()},
           "plant": {"plant_stalls": pl.summary(), "fault_reset_perf_s": [102.05, 105.3],
                     "fault_reset_codes": [1, 28]}}
    att = attribution(res)
    assert att["unattributed"] == 0
    assert [(r["fault_code"], r["stall"]["process"], round(r["stall"]["t_s"], 4), round(r["stall"]["length_s"], 4))
            for r in att["resets"]] == [(1, "plant", 2.0, 0.008), (28, "firmware", 5.0, 0.003)]
    assert att["long_stalls"] == {"firmware": 1, "plant": 1}
    text = "\n".join(format_attribution(att))
    assert "plant stall at 2.0000 s, 8.00 ms long" in text and "unattributed 0" in text
    # a clean run: no stall logged, no reset, nothing attributed
    clean = {"firmware": {"clock_t0_perf_s": 100.0, "stalls": _log({}, 20000).summary()},
             "plant": {"plant_stalls": _log({}, 20000).summary(), "fault_reset_perf_s": [], "fault_reset_codes": []}}
    att = attribution(clean)
    assert att["resets"] == [] and att["long_stalls"] == {"firmware": 0, "plant": 0}
    # a reset without a stall before it is reported as such, not pinned on a later stall
    res["plant"]["fault_reset_perf_s"] = [101.0]
    res["plant"]["fault_reset_codes"] = [14]
    att = attribution(res)
    assert att["unattributed"] == 1 and att["resets"][0]["stall"] is None


def test_stall_log_note_is_allocation_free():
    """StallLog.note runs once per real-time tick in both processes (and the bare loop)."""
    log = StallLog(threshold_s=0.001, capacity=8)
    chk = TickAllocationChecker()
    for k in range(20):                                # quiet ticks, stalls, and past capacity
        chk.check(log.note, 1.0 + k * PERIOD, 0.002 if k % 2 else 1e-5)
    chk.assert_clean()
    assert log.count == 10 and len(log.stalls()) == 8


# ---------------------------------------------------------------------------------------------
# receive gaps (brdct_common.rx_monitor + GapLog): the silence an input timeout is decided on

def _sensor_stream(arrivals_s, host_t0=100.0):
    """The firmware's RxMonitor fed BENCH_SENSORS frames (encoded by the plant's codec, E2E
    counter and CRC included) processed at the given receive times [s, firmware loop time];
    the gap log's host clock is host_t0 + the time of the frame being processed."""
    from brdct_common.codec import Codebook
    from brdct_common.dbc import load_database
    from brdct_common.rx_monitor import RxMonitor
    db = load_database()
    tx = Codebook(db, "BENCH")["BENCH_SENSORS"]
    rx = RxMonitor(Codebook(db, "TCU"), "TCU", include_lockstep=False)
    now = [0.0]
    rx.gaps.clock = lambda: host_t0 + now[0]
    for t in arrivals_s:
        now[0] = t
        rx.process(tx.encode(), t)
    return rx


def test_receive_gap_longer_than_the_timeout_is_logged_with_message_and_sender():
    """BENCH_SENSORS every 0.5 ms, with one 1.6 ms and one 1.4 ms silence (timeout 1.5 ms): only
    the 1.6 ms one is a gap; it is logged with its start (the last frame before it, on the host
    clock), its length, the message and the node that sends it."""
    times = [k * PERIOD for k in range(100)]
    times += [times[-1] + 0.0016 + k * PERIOD for k in range(100)]        # 1.6 ms gap
    times += [times[-1] + 0.0014 + k * PERIOD for k in range(100)]        # 1.4 ms: no gap
    rx = _sensor_stream(times)
    s = rx.gap_summary()
    assert s["count"] == 1
    (start, length, message, sender), = s["gaps"]
    assert message == "BENCH_SENSORS" and sender == "BENCH"
    assert length == pytest.approx(0.0016) and start == pytest.approx(100.0 + 99 * PERIOD)
    assert rx.state("BENCH_SENSORS").stale == 1     # the same frame also counts the timeout


def test_input_timeout_reset_is_attributed_to_the_gap_both_processes_made():
    """The plant starts a tick 0.8 ms late and the firmware's next drain is 0.8 ms late too:
    neither is a stall (threshold 1.0 ms) but the firmware sees BENCH_SENSORS silent for
    1.6 ms, times out and resets (code 1) 5 ms later. The stall-only rule pins that reset on an
    unrelated earlier plant stall; with the gap it is the measured 1.6 ms silence of the
    plant's frames. A reset with another code (28) keeps the stall rule."""
    fw = _log({}, 20000)
    pl = _log({2000: 0.004}, 20000)                  # a survived plant stall at t0 + 1.0 s
    gap_start = 100.0 + 1.3
    gaps = [(gap_start, 0.0016, "BENCH_SENSORS", "BENCH")]
    resets = [gap_start + 0.005, 100.0 + 1.02]
    stalls = {"firmware": fw.stalls(), "plant": pl.stalls()}
    old = attribute_fault_resets(resets, stalls, window_s=0.5)
    assert old[0]["stall"]["process"] == "plant" and old[0]["stall"]["length_s"] == pytest.approx(0.004)
    new = attribute_fault_resets(resets, stalls, window_s=0.5, codes=[1, 28], gaps=gaps)
    assert new[0]["cause"] == "gap" and new[0]["stall"] is None
    g = new[0]["gap"]
    assert (g["message"], g["sender"]) == ("BENCH_SENSORS", "BENCH")
    assert g["length_s"] == pytest.approx(0.0016) and g["lead_s"] == pytest.approx(0.005)
    assert g["overlapping"] == []
    assert new[1]["cause"] == "stall" and new[1]["gap"] is None and new[1]["stall"]["process"] == "plant"
    # a gap that began after the reset cannot have caused it
    late = attribute_fault_resets([gap_start - 0.001], stalls, window_s=0.5, codes=[1], gaps=gaps)
    assert late[0]["gap"] is None


def test_gap_lists_the_stalls_inside_it_and_the_endurance_report_prints_it():
    """A 4.5 ms gap of BENCH_SENSORS that holds a 3.7 ms plant stall: the reset is the gap's,
    the plant stall is named inside it, and the endurance report prints both."""
    pl = _log({4000: 0.0037}, 20000)                 # stall starts at t0 + 2.0 s
    gap = [100.0 + 2.0 - 0.0004, 0.0045, "BENCH_SENSORS", "BENCH"]
    res = {"firmware": {"clock_t0_perf_s": 100.0, "stalls": _log({}, 20000).summary(),
                        "rx_gaps": {"count": 1, "recorded": 1, "gaps": [gap]}},
           "plant": {"plant_stalls": pl.summary(), "fault_reset_perf_s": [102.006], "fault_reset_codes": [1]}}
    att = attribution(res)
    r, = att["resets"]
    assert r["cause"] == "gap" and r["stall"]["process"] == "plant"
    assert [(p, round(ln, 4)) for p, _, ln in r["gap"]["overlapping"]] == [("plant", 0.0037)]
    assert att["unattributed"] == 0 and att["firmware_rx_gaps"] == 1
    text = "\n".join(format_attribution(att))
    assert "BENCH_SENSORS (BENCH's frames) missing 4.50 ms" in text and "plant 3.70 ms" in text


def test_rx_monitor_gap_logging_is_allocation_free():
    """RxMonitor.process runs per received frame: a frame closing a gap (logged) and frames
    without one allocate no container (only float temporaries, as before)."""
    from brdct_common.codec import Codebook
    from brdct_common.dbc import load_database
    from brdct_common.rx_monitor import RxMonitor
    db = load_database()
    tx = Codebook(db, "BENCH")["BENCH_SENSORS"]
    rx = RxMonitor(Codebook(db, "TCU"), "TCU", include_lockstep=False)
    rx.gaps.capacity = 4                              # past capacity too
    rx.gaps.clock = (1.0).__float__            # a constant host clock (a bound method, made once)
    msgs = []
    for _ in range(40):                               # encoded up front: the encoder is not under test
        m = tx.encode()
        msgs.append(can_copy(m))
    chk = TickAllocationChecker()
    t = 0.0
    for k, m in enumerate(msgs):
        t += 0.002 if k % 4 == 3 else PERIOD
        chk.check(rx.process, m, t)
    chk.assert_clean()
    assert rx.gaps.count == 10 and len(rx.gap_summary()["gaps"]) == 4


def can_copy(msg):
    import can
    return can.Message(arbitration_id=msg.arbitration_id, is_extended_id=False, is_fd=msg.is_fd, bitrate_switch=msg.bitrate_switch,
                       data=bytearray(msg.data), dlc=msg.dlc)
