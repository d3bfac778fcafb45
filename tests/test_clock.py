"""Behaviour of the clocks and the deadline monitor (brdct_common.clock)."""

from __future__ import annotations

import gc
import statistics
import sys
import time

import pytest

from brdct_common.clock import DeadlineMonitor, LockstepClock, RealTimeClock, log_spaced_bins_us


class _GcWatch:
    """Counts garbage collections while active (gc.callbacks)."""

    def __init__(self) -> None:
        self.collections = 0

    def __call__(self, phase, info) -> None:
        if phase == "start":
            self.collections += 1

    def __enter__(self):
        gc.callbacks.append(self)
        return self

    def __exit__(self, *exc):
        gc.callbacks.remove(self)


def _assert_allocation_free(step, calls: int = 20000) -> None:
    for _ in range(1000):  # warm-up: caches, specialisation
        step()
    with _GcWatch() as watch:
        before = sys.getallocatedblocks()
        for _ in range(calls):
            step()
        after = sys.getallocatedblocks()
    assert after - before <= 5, f"allocated blocks grew by {after - before} over {calls} calls"
    assert watch.collections == 0, "a garbage collection ran during the per-tick calls"


def test_percentiles_overruns_and_maxima_from_known_sequence():
    """With 10 µs bins, compute times 1..100 µs (one each) give p50 = 50 µs, p90 = 90 µs and
    p100 = max; lateness of 600 µs on 3 ticks and compute of 700 µs on 2 others (period
    500 µs) give 5 overruns; exactly one period is not an overrun."""
    mon = DeadlineMonitor(period_s=500e-6, hist_bins_us=[10.0 * k for k in range(1, 101)])
    for us in range(1, 101):
        mon.record(us * 1e-6, 0.0)
    assert mon.percentile("compute", 50) == pytest.approx(50e-6)
    assert mon.percentile("compute", 90) == pytest.approx(90e-6)
    assert mon.percentile("compute", 100) == pytest.approx(100e-6)
    assert mon.percentile("lateness", 99) == pytest.approx(10e-6)  # all zero -> first bin edge
    assert mon.overruns == 0
    for _ in range(3):
        mon.record(10e-6, 600e-6)
    for _ in range(2):
        mon.record(700e-6, 0.0)
    mon.record(500e-6, 500e-6)
    assert mon.overruns == 5
    assert mon.ticks == 106
    assert mon.compute_max_s == pytest.approx(700e-6)
    assert mon.lateness_max_s == pytest.approx(600e-6)
    summary = mon.summary()
    assert summary["overruns"] == 5 and summary["ticks"] == 106
    assert summary["lateness_p99_s"] == pytest.approx(600e-6)
    with pytest.raises(ValueError, match="which"):
        mon.percentile("jitter", 50)


def test_values_beyond_last_bin_report_the_maximum():
    """A value above the last edge goes to the overflow bin; its percentile is the true maximum."""
    mon = DeadlineMonitor(period_s=500e-6, hist_bins_us=(1.0, 10.0, 100.0))
    mon.record(5e-6, 0.0)
    mon.record(0.02, 0.0)
    assert mon.compute_hist == [0, 1, 0, 1]
    assert mon.percentile("compute", 100) == pytest.approx(0.02)
    assert mon.percentile("compute", 50) == pytest.approx(10e-6)


def test_default_bins_are_log_spaced_1us_to_10ms():
    """Default edges run from 1 µs to 10 ms with a constant ratio (20 per decade)."""
    edges = log_spaced_bins_us()
    assert edges[0] == pytest.approx(1.0) and edges[-1] == pytest.approx(10_000.0)
    ratios = [b / a for a, b in zip(edges, edges[1:])]
    assert max(ratios) == pytest.approx(min(ratios), rel=1e-9)
    assert len(edges) == 81
    with pytest.raises(ValueError, match="strictly increasing"):
        DeadlineMonitor(hist_bins_us=(1.0, 1.0))


def test_deadline_monitor_per_tick_calls_are_allocation_free():
    """record() and start_tick()/end_tick() create no lasting objects and trigger no GC."""
    mon = DeadlineMonitor()

    def step():
        mon.record(12.5e-6, 3.0e-6)
        mon.start_tick(0.001, 2.0e-6)
        mon.end_tick(0.00102)

    _assert_allocation_free(step)
    assert mon.ticks > 40000


def test_real_time_clock_wait_is_allocation_free():
    """RealTimeClock.wait() (busy-wait path, 20 µs period) creates no lasting objects and
    triggers no GC."""
    clock = RealTimeClock(period_s=20e-6)
    _assert_allocation_free(clock.wait, calls=3000)


def test_real_time_clock_median_lateness_and_grid():
    """Over 200 ticks of 0.5 ms, wait() never returns before its deadline, the schedule stays
    on t0 + k*period (200 ticks take at least 100 ms) and the median lateness stays below one
    period (the clock does not lag systematically; the typical value with the busy-wait is a few
    µs, but this runs on a shared CI machine, so the bound is a period, not a latency figure)."""
    clock = RealTimeClock(period_s=0.0005)
    lateness = []
    for _ in range(200):
        late = clock.wait()
        assert clock.now() >= clock.deadline()
        lateness.append(late)
    assert clock.tick + clock.skipped >= 200
    assert clock.now() >= 0.1
    assert min(lateness) >= 0.0
    assert statistics.median(lateness) < 0.5e-3


def test_real_time_clock_counts_skipped_deadlines_when_caller_stalls():
    """A >= 5 ms stall in a 0.5 ms loop is reported, not hidden: the next wait() returns at once
    with the full lag against the deadline that was due, every deadline that passed during the
    stall except the last is counted in ``skipped`` (about 9), and the schedule stays on the
    original t0 + k*period grid."""
    period = 0.0005
    clock = RealTimeClock(period_s=period)
    for _ in range(20):
        clock.wait()
    tick_before, skipped_before = clock.tick, clock.skipped
    time.sleep(0.005)
    t_stall_end = clock.now()
    late = clock.wait()
    t_returned = clock.now()
    skipped = clock.skipped - skipped_before
    due = (tick_before + 1) * period
    assert t_stall_end - due <= late <= t_returned - due
    assert late >= 0.004
    assert int(t_stall_end / period) - tick_before - 1 <= skipped <= int(t_returned / period) - tick_before - 1
    assert skipped >= 8
    assert clock.tick == tick_before + 1 + skipped
    clock.wait()
    assert clock.now() >= clock.deadline()
    assert clock.deadline() == pytest.approx(clock.tick * period)


def test_real_time_clock_skip_arithmetic_with_fake_time():
    """Fake time, period 1 s: on time -> lateness 0; caller stalls to t=4.3 s while tick 2 is
    due -> lateness 2.3 s, deadlines 2 and 3 skipped, tick 4; next wait sleeps to t=5 s."""
    now = [0.0]
    sleeps = []

    def time_fn():
        now[0] += 1e-9
        return now[0]

    def sleep_fn(dt):
        sleeps.append(dt)
        now[0] += dt

    clock = RealTimeClock(period_s=1.0, spin_s=0.0, time_fn=time_fn, sleep_fn=sleep_fn)
    assert clock.wait() == pytest.approx(0.0, abs=1e-6) and clock.tick == 1
    now[0] = clock.t0 + 4.3
    assert clock.wait() == pytest.approx(2.3, abs=1e-6)
    assert clock.skipped == 2 and clock.tick == 4
    n_sleeps = len(sleeps)
    assert clock.wait() == pytest.approx(0.0, abs=1e-6) and clock.tick == 5
    assert sleeps[n_sleeps] == pytest.approx(0.7, abs=1e-6)


def test_lockstep_clock_is_virtual_time_and_allocation_free():
    """LockstepClock: now() = tick * period exactly, wait() never sleeps and returns lateness 0,
    advancing backwards is refused, and the per-tick calls allocate nothing."""
    clock = LockstepClock(period_s=0.0005)
    t_start = time.perf_counter()
    for _ in range(10000):
        assert clock.wait() == 0.0
    assert time.perf_counter() - t_start < 1.0  # 10000 virtual ticks = 5 s of simulated time
    assert clock.tick == 10000 and clock.now() == pytest.approx(5.0)
    clock.advance_to(10005)
    assert clock.now() == pytest.approx(10005 * 0.0005)
    with pytest.raises(ValueError, match="before current tick"):
        clock.advance_to(3)

    def step():
        clock.wait()
        clock.now()

    _assert_allocation_free(step)


def test_configure_realtime_reports_each_step_and_flags_match_rtflags():
    """configure_realtime never raises; each step is reported with its outcome; an invalid
    SCHED_FIFO priority (100) and a CPU set with no existing CPU fail with the exact OS error;
    GC freezing always succeeds; flags = OR of the DBC TCU_DIAG.RtFlags bits of the successful
    steps (bit0 FIFO, bit1 affinity, bit2 mlockall, bit3 GC)."""
    import os

    from brdct_common.realtime import (RT_FLAG_AFFINITY, RT_FLAG_GC, RT_FLAG_MLOCKALL, RT_FLAG_SCHED_FIFO,
                                       configure_realtime, restore_gc)

    assert (RT_FLAG_SCHED_FIFO, RT_FLAG_AFFINITY, RT_FLAG_MLOCKALL, RT_FLAG_GC) == (1, 2, 4, 8)
    policy, affinity = os.sched_getscheduler(0), os.sched_getaffinity(0)
    try:
        report = configure_realtime(priority=100, cpus=[4095], lock_memory=False, freeze_gc=True)
        assert not gc.isenabled()
    finally:
        restore_gc()
        os.sched_setaffinity(0, affinity)
    assert gc.isenabled()
    names = [s.name for s in report.steps]
    assert names == ["SCHED_FIFO", "CPU affinity", "GC"]
    fifo, cpu, gc_step = report.steps
    assert not fifo.ok and fifo.detail.startswith("SCHED_FIFO: ") and ("Errno" in fifo.detail or "Error" in fifo.detail)
    assert not cpu.ok and "Errno 22" in cpu.detail
    assert gc_step.ok
    assert report.flags == RT_FLAG_GC
    lines = report.lines()
    assert len(lines) == 3 and lines[0].startswith("[not applied] SCHED_FIFO: ")
    assert os.sched_getscheduler(0) == policy


def test_configure_realtime_affinity_success_sets_bit1():
    """Pinning to a CPU we already may use succeeds and sets bit1; skipped steps add no bits."""
    import os

    from brdct_common.realtime import RT_FLAG_AFFINITY, configure_realtime

    affinity = os.sched_getaffinity(0)
    cpu = min(affinity)
    try:
        report = configure_realtime(priority=0, cpus=[cpu], lock_memory=False, freeze_gc=False)
        assert os.sched_getaffinity(0) == {cpu}
    finally:
        os.sched_setaffinity(0, affinity)
    assert report.flags == RT_FLAG_AFFINITY
    assert [s.name for s in report.steps] == ["CPU affinity"]
