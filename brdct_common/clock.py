"""Clocks for the 0.5 ms loops and the deadline monitor.

- :class:`RealTimeClock`: rate keeper on ``time.perf_counter`` over the absolute grid
  ``t0 + k * period`` (never re-based on "now"); missed deadlines are skipped and counted in
  ``skipped``, never burst through (openpilot's ``common/realtime.py`` measures lag the same way).
- :class:`LockstepClock`: virtual time ``tick * period``, never sleeps (the plant's lockstep
  loop). The lockstep handshake is not here: the plant paces it, the firmware takes its tick
  from LOCKSTEP_PLANT_TICK (``CanNode.wait_plant_tick``).
- :class:`DeadlineMonitor`: per-tick compute time and lateness histograms, overrun counter.

Both clocks offer ``now()`` (seconds), ``tick`` (int), ``period_s`` and ``wait()`` (returns
lateness in seconds) so one loop body runs in both modes. All per-tick methods use plain
floats/ints and preallocated lists: no allocation per call.
"""

from __future__ import annotations

import time
from bisect import bisect_left as _bisect_left
from typing import Callable, Optional, Sequence

__all__ = ["DeadlineMonitor", "RealTimeClock", "LockstepClock", "log_spaced_bins_us", "DEFAULT_PERIOD_S"]

DEFAULT_PERIOD_S = 0.0005


def log_spaced_bins_us(low_us: float = 1.0, high_us: float = 10_000.0, per_decade: int = 20) -> tuple:
    """Upper bin edges in microseconds, log-spaced from ``low_us`` to ``high_us``."""
    if low_us <= 0 or high_us <= low_us or per_decade < 1:
        raise ValueError(f"log_spaced_bins_us: need 0 < low_us < high_us and per_decade >= 1, got {low_us}, {high_us}, {per_decade}")
    edges = []
    k = 0
    while True:
        edge = low_us * 10.0 ** (k / per_decade)
        if edge >= high_us * (1 - 1e-12):
            edges.append(float(high_us))
            break
        edges.append(edge)
        k += 1
    return tuple(edges)


class DeadlineMonitor:
    """Histogram of compute time and lateness per tick, overrun counter, maxima.

    Bin ``i`` counts values ``v`` (in µs) with ``edges[i-1] < v <= edges[i]``; bin 0 also takes
    everything ``<= edges[0]`` (including 0 and negative lateness) and a final overflow bin
    takes values above the last edge. A tick is an *overrun* when its compute time or its
    lateness exceeds the period.

    Per-tick use: ``start_tick(now_s)`` ... ``end_tick(now_s)`` (lateness = ``start - deadline``
    where the deadline is supplied by :meth:`set_deadline` or by ``start_tick(now, deadline)``),
    or ``record(compute_s, lateness_s)`` directly. Allocation-free per call.
    ``percentile`` and ``summary`` allocate and are for start-up/exit only.
    """

    COMPUTE = "compute"
    LATENESS = "lateness"

    def __init__(self, period_s: float = DEFAULT_PERIOD_S, hist_bins_us: Optional[Sequence[float]] = None) -> None:
        if not period_s > 0:
            raise ValueError(f"DeadlineMonitor: period_s must be > 0 s, got {period_s!r}")
        edges = tuple(float(e) for e in (hist_bins_us if hist_bins_us is not None else log_spaced_bins_us()))
        if not edges or any(b <= a for a, b in zip(edges, edges[1:])):
            raise ValueError(f"DeadlineMonitor: hist_bins_us must be strictly increasing, got {edges!r}")
        self.period_s = float(period_s)
        self.edges_us = edges
        # Edges in seconds as a list for the per-tick bisection (no conversion per call).
        self._edges_s = [e * 1e-6 for e in edges]
        self._nbins = len(edges) + 1
        self.compute_hist = [0] * self._nbins
        self.lateness_hist = [0] * self._nbins
        self.ticks = 0
        self.overruns = 0
        self.compute_max_s = 0.0
        self.lateness_max_s = 0.0
        self.compute_sum_s = 0.0
        self.lateness_sum_s = 0.0
        self._tick_start_s = 0.0
        self._tick_lateness_s = 0.0

    def _bin(self, value_s: float) -> int:
        """Right-closed bins with an overflow bin: the first edge >= value_s (bisect_left, in C:
        the monitor runs twice per tick in each loop)."""
        return _bisect_left(self._edges_s, value_s)

    def record(self, compute_s: float, lateness_s: float) -> None:
        """Account one tick: compute time and lateness in seconds."""
        edges = self._edges_s
        self.compute_hist[_bisect_left(edges, compute_s)] += 1
        self.lateness_hist[_bisect_left(edges, lateness_s)] += 1
        self.ticks += 1
        if compute_s > self.compute_max_s:
            self.compute_max_s = compute_s
        if lateness_s > self.lateness_max_s:
            self.lateness_max_s = lateness_s
        self.compute_sum_s += compute_s
        if lateness_s > 0.0:
            self.lateness_sum_s += lateness_s
        if compute_s > self.period_s or lateness_s > self.period_s:
            self.overruns += 1

    def start_tick(self, now_s: float, lateness_s: float = 0.0) -> None:
        """Mark the start of a tick at ``now_s``; ``lateness_s`` as returned by ``clock.wait()``."""
        self._tick_start_s = now_s
        self._tick_lateness_s = lateness_s

    def end_tick(self, now_s: float) -> None:
        """Mark the end of the tick started by :meth:`start_tick` and record it."""
        self.record(now_s - self._tick_start_s, self._tick_lateness_s)

    def reset(self) -> None:
        for i in range(self._nbins):
            self.compute_hist[i] = 0
            self.lateness_hist[i] = 0
        self.ticks = self.overruns = 0
        self.compute_max_s = self.lateness_max_s = 0.0
        self.compute_sum_s = self.lateness_sum_s = 0.0

    # ---------------------------------------------------------------- start-up / exit only
    def percentile(self, which: str, q: float) -> float:
        """``q``-th percentile (0..100) of ``which`` ("compute" or "lateness") in seconds.

        Computed from the histogram: the upper edge of the bin holding the rank ``q/100 * n``
        (an upper bound with the bin resolution; values in the overflow bin report the maximum
        seen). Returns 0.0 before the first tick.
        """
        if which == self.COMPUTE:
            hist, vmax = self.compute_hist, self.compute_max_s
        elif which == self.LATENESS:
            hist, vmax = self.lateness_hist, self.lateness_max_s
        else:
            raise ValueError(f"DeadlineMonitor.percentile: which must be 'compute' or 'lateness', got {which!r}")
        if not 0.0 <= q <= 100.0:
            raise ValueError(f"DeadlineMonitor.percentile: q must be in [0, 100], got {q!r}")
        total = sum(hist)
        if total == 0:
            return 0.0
        rank = max(1, -(-q * total // 100)) if q > 0 else 1  # ceil(q/100 * n), at least 1
        cumulative = 0
        for i, count in enumerate(hist):
            cumulative += count
            if cumulative >= rank:
                if i >= len(self._edges_s):
                    return vmax
                return min(self._edges_s[i], vmax) if vmax > 0 else self._edges_s[i]
        return vmax

    def summary(self) -> dict:
        """Exit report: counts, maxima, means and p50/p99/p99.9 in seconds."""
        n = self.ticks
        return {
            "period_s": self.period_s,
            "ticks": n,
            "overruns": self.overruns,
            "compute_max_s": self.compute_max_s,
            "lateness_max_s": self.lateness_max_s,
            "compute_mean_s": self.compute_sum_s / n if n else 0.0,
            "lateness_mean_s": self.lateness_sum_s / n if n else 0.0,
            "compute_p50_s": self.percentile(self.COMPUTE, 50),
            "compute_p99_s": self.percentile(self.COMPUTE, 99),
            "compute_p999_s": self.percentile(self.COMPUTE, 99.9),
            "lateness_p50_s": self.percentile(self.LATENESS, 50),
            "lateness_p99_s": self.percentile(self.LATENESS, 99),
            "lateness_p999_s": self.percentile(self.LATENESS, 99.9),
        }


class RealTimeClock:
    """Fixed-rate scheduler on the wall clock: deadlines at ``t0 + k * period_s``.

    ``wait()`` sleeps until the next deadline (coarse ``time.sleep`` until ``spin_s`` before
    it, then busy-waits), advances ``tick`` and returns the lateness in seconds (how far after
    the deadline it returned; >= 0). If the deadline has already passed it returns at once
    with the full lag against that deadline (so a :class:`DeadlineMonitor` counts the
    overrun). When that lag exceeds one period, the missed deadlines are skipped: ``tick``
    jumps to the latest deadline already passed (the schedule stays on the
    ``t0 + k * period_s`` grid, it is never re-based on "now") and the number of skipped
    deadlines is added to ``skipped``. Lag is never hidden.

    :param period_s: tick period in seconds (default 0.5 ms).
    :param spin_s: busy-wait window before each deadline in seconds (default 150 µs).
    :param time_fn: monotonic time source in seconds (default ``time.perf_counter``).
    :param sleep_fn: sleep function (default ``time.sleep``).
    """

    def __init__(
        self,
        period_s: float = DEFAULT_PERIOD_S,
        spin_s: float = 150e-6,
        time_fn: Callable[[], float] = time.perf_counter,
        sleep_fn: Callable[[float], None] = time.sleep,
    ) -> None:
        if not period_s > 0:
            raise ValueError(f"RealTimeClock: period_s must be > 0 s, got {period_s!r}")
        if spin_s < 0:
            raise ValueError(f"RealTimeClock: spin_s must be >= 0 s, got {spin_s!r}")
        self.period_s = float(period_s)
        self.spin_s = float(spin_s)
        self._time = time_fn
        self._sleep = sleep_fn
        self.t0 = time_fn()
        self.tick = 0
        self.skipped = 0
        self.last_lateness_s = 0.0

    def restart(self) -> None:
        """Restart the schedule now (tick 0 at the current time)."""
        self.t0 = self._time()
        self.tick = 0
        self.skipped = 0
        self.last_lateness_s = 0.0

    def now(self) -> float:
        """Seconds since the schedule started."""
        return self._time() - self.t0

    def deadline(self) -> float:
        """Time (s since start) of the current tick's deadline ``tick * period_s``."""
        return self.tick * self.period_s

    def wait(self) -> float:
        """Wait for the next deadline; returns lateness in seconds (see class docstring)."""
        period = self.period_s
        next_tick = self.tick + 1
        due = next_tick * period
        now = self._time() - self.t0
        if now >= due:
            # Already late: return at once and report the lag against the deadline that was due.
            lateness = now - due
            if lateness > period:
                passed = int(now / period)  # latest deadline on the grid that is already past
                if passed > next_tick:
                    self.skipped += passed - next_tick
                    next_tick = passed
            self.tick = next_tick
            self.last_lateness_s = lateness
            return lateness
        remaining = due - now
        if remaining > self.spin_s:
            self._sleep(remaining - self.spin_s)
            now = self._time() - self.t0
        while now < due:
            now = self._time() - self.t0
        self.tick = next_tick
        lateness = now - due
        self.last_lateness_s = lateness
        return lateness


class LockstepClock:
    """Virtual time ``tick * period_s``; ``wait()`` advances one tick without sleeping.

    The loop waits for the peer's LOCKSTEP frame itself; this object only keeps the count so
    the loop body is the same as with :class:`RealTimeClock`. Lateness is always 0.
    """

    def __init__(self, period_s: float = DEFAULT_PERIOD_S) -> None:
        if not period_s > 0:
            raise ValueError(f"LockstepClock: period_s must be > 0 s, got {period_s!r}")
        self.period_s = float(period_s)
        self.tick = 0
        self.skipped = 0
        self.last_lateness_s = 0.0

    def restart(self) -> None:
        self.tick = 0

    def now(self) -> float:
        """Virtual seconds: ``tick * period_s``."""
        return self.tick * self.period_s

    def deadline(self) -> float:
        return self.tick * self.period_s

    def wait(self) -> float:
        """Advance one tick; returns lateness 0.0 s."""
        self.tick += 1
        return 0.0

    def advance_to(self, tick: int) -> None:
        """Set the tick (e.g. from a LOCKSTEP_PLANT_TICK frame); must not go backwards."""
        if tick < self.tick:
            raise ValueError(f"LockstepClock.advance_to: tick {tick} is before current tick {self.tick}")
        self.tick = tick
