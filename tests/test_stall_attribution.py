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
