"""Real-time process setup (one call at start-up, like openpilot's ``config_realtime_process``).

:func:`configure_realtime` tries, in order, SCHED_FIFO priority, CPU affinity, ``mlockall``
and a frozen/disabled garbage collector. Each step records success or the exact error; the
function never raises. :attr:`RealtimeReport.flags` is the bit field sent in the DBC signal
``TCU_DIAG.RtFlags`` (bit0 SCHED_FIFO, bit1 CPU affinity, bit2 mlockall, bit3 GC
frozen/disabled).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os
import time
from dataclasses import dataclass, field
from typing import Iterable, Optional

__all__ = [
    "StallLog",
    "attribute_fault_resets",
    "RealtimeReport",
    "configure_realtime",
    "restore_gc",
    "RT_FLAG_SCHED_FIFO",
    "RT_FLAG_AFFINITY",
    "RT_FLAG_MLOCKALL",
    "RT_FLAG_GC",
]

RT_FLAG_SCHED_FIFO = 1 << 0
RT_FLAG_AFFINITY = 1 << 1
RT_FLAG_MLOCKALL = 1 << 2
RT_FLAG_GC = 1 << 3

# <sys/mman.h> on Linux
_MCL_CURRENT = 1
_MCL_FUTURE = 2


@dataclass
class RealtimeStep:
    """Outcome of one configuration step."""

    name: str
    flag: int
    ok: bool
    detail: str


@dataclass
class RealtimeReport:
    """What :func:`configure_realtime` achieved; ``flags`` matches ``TCU_DIAG.RtFlags``."""

    steps: list = field(default_factory=list)

    @property
    def flags(self) -> int:
        value = 0
        for step in self.steps:
            if step.ok:
                value |= step.flag
        return value

    def lines(self) -> list:
        """Human-readable report, one line per step."""
        return [f"[{'ok' if s.ok else 'not applied'}] {s.detail}" for s in self.steps]

    def __str__(self) -> str:
        return "\n".join(self.lines())


def _err(name: str, exc: BaseException) -> str:
    return f"{name}: {type(exc).__name__} {exc}"


def _set_fifo(priority: int) -> RealtimeStep:
    name = "SCHED_FIFO"
    if not hasattr(os, "sched_setscheduler") or not hasattr(os, "SCHED_FIFO"):
        return RealtimeStep(name, RT_FLAG_SCHED_FIFO, False, f"{name}: not supported on this platform")
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, ValueError) as exc:
        return RealtimeStep(name, RT_FLAG_SCHED_FIFO, False, _err(name, exc))
    return RealtimeStep(name, RT_FLAG_SCHED_FIFO, True, f"{name}: priority {priority}")


def _set_affinity(cpus: Optional[Iterable[int]]) -> Optional[RealtimeStep]:
    name = "CPU affinity"
    if cpus is None:
        return None
    wanted = sorted(set(int(c) for c in cpus))
    if not hasattr(os, "sched_setaffinity"):
        return RealtimeStep(name, RT_FLAG_AFFINITY, False, f"{name}: not supported on this platform")
    try:
        os.sched_setaffinity(0, wanted)
    except (OSError, ValueError) as exc:
        return RealtimeStep(name, RT_FLAG_AFFINITY, False, _err(name, exc) + f" (cpus {wanted})")
    return RealtimeStep(name, RT_FLAG_AFFINITY, True, f"{name}: cpus {sorted(os.sched_getaffinity(0))}")


def _mlockall() -> RealtimeStep:
    name = "mlockall"
    libname = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(libname, use_errno=True)
        fn = libc.mlockall
    except (OSError, AttributeError, TypeError) as exc:
        return RealtimeStep(name, RT_FLAG_MLOCKALL, False, _err(name, exc))
    fn.argtypes = [ctypes.c_int]
    fn.restype = ctypes.c_int
    if fn(_MCL_CURRENT | _MCL_FUTURE) != 0:
        errno_value = ctypes.get_errno()
        return RealtimeStep(name, RT_FLAG_MLOCKALL, False, f"{name}: OSError [Errno {errno_value}] {os.strerror(errno_value)}")
    return RealtimeStep(name, RT_FLAG_MLOCKALL, True, f"{name}: MCL_CURRENT|MCL_FUTURE")


def _freeze_gc() -> RealtimeStep:
    name = "GC"
    gc.collect()
    if hasattr(gc, "freeze"):
        gc.freeze()
    gc.disable()
    frozen = gc.get_freeze_count() if hasattr(gc, "get_freeze_count") else 0
    return RealtimeStep(name, RT_FLAG_GC, True, f"{name}: collected, {frozen} objects frozen, automatic collection disabled")


def configure_realtime(
    priority: int = 50,
    cpus: Optional[Iterable[int]] = None,
    lock_memory: bool = True,
    freeze_gc: bool = True,
) -> RealtimeReport:
    """Configure the calling process for its 0.5 ms loop; never raises.

    :param priority: SCHED_FIFO priority 1..99 (``None`` or 0 skips the step).
    :param cpus: CPU ids to pin to (``None`` skips the step).
    :param lock_memory: call ``mlockall(MCL_CURRENT | MCL_FUTURE)``.
    :param freeze_gc: ``gc.collect(); gc.freeze(); gc.disable()`` (undo with :func:`restore_gc`).
    """
    report = RealtimeReport()
    steps = report.steps
    for attempt in (
        (lambda: _set_fifo(int(priority))) if priority else None,
        (lambda: _set_affinity(cpus)) if cpus is not None else None,
        _mlockall if lock_memory else None,
        _freeze_gc if freeze_gc else None,
    ):
        if attempt is None:
            continue
        try:
            step = attempt()
        except Exception as exc:  # never fail hard: report whatever went wrong
            step = RealtimeStep(getattr(attempt, "__name__", "step"), 0, False, _err("unexpected", exc))
        if step is not None:
            steps.append(step)
    return report


def restore_gc() -> None:
    """Undo the GC part of :func:`configure_realtime` (enable and unfreeze)."""
    if hasattr(gc, "unfreeze"):
        gc.unfreeze()
    gc.enable()


class StallLog:
    """Measured stalls of one real-time loop: ticks whose lateness exceeds ``threshold_s``.

    Why: a peer declares a frame timed out when nothing new arrived for the DBC timeout
    (1.5 ms = 3 cycles); a loop that starts its tick ``threshold_s`` = timeout - period late
    has been silent that long, so each recorded stall is one that can cause a timeout and
    thereby a fault reset (:func:`attribute_fault_resets`). ``note`` is called once per tick
    with the tick's lateness and the monotonic time it started (``time.perf_counter``, the
    same CLOCK_MONOTONIC in every process on the host, so stalls of two processes can be put
    on one time axis). Preallocated arrays, no allocation per call; past ``capacity`` stalls
    only ``count`` grows.

    ``over_s`` is a second threshold that is only counted (``over_count``: the table's
    "count over 1.5 ms").
    """

    def __init__(self, threshold_s: float = 0.001, over_s: float = 0.0015, capacity: int = 4096) -> None:
        if not threshold_s > 0 or not over_s > 0 or capacity < 1:
            raise ValueError(f"StallLog: need threshold_s > 0, over_s > 0, capacity >= 1, got "
                             f"{threshold_s!r}, {over_s!r}, {capacity!r}")
        self.threshold_s = float(threshold_s)
        self.over_s = float(over_s)
        self.capacity = int(capacity)
        self.start_s = [0.0] * self.capacity      # monotonic time the late tick should have started
        self.length_s = [0.0] * self.capacity     # its lateness
        self.count = 0
        self.over_count = 0

    def note(self, now_s: float, lateness_s: float) -> None:
        """Account one tick started at ``now_s`` (monotonic s), ``lateness_s`` late."""
        if lateness_s > self.threshold_s:
            n = self.count
            if n < self.capacity:
                self.start_s[n] = now_s - lateness_s
                self.length_s[n] = lateness_s
            self.count = n + 1
            if lateness_s > self.over_s:
                self.over_count += 1

    def stalls(self) -> list:
        """[(start monotonic s, length s)] of the recorded stalls (exit only: allocates)."""
        n = min(self.count, self.capacity)
        return [(self.start_s[i], self.length_s[i]) for i in range(n)]

    def summary(self) -> dict:
        """Exit report (JSON-ready)."""
        return {"threshold_s": self.threshold_s, "over_s": self.over_s, "count": self.count,
                "over_count": self.over_count, "recorded": min(self.count, self.capacity),
                "stalls": [[a, b] for a, b in self.stalls()]}


class GapLog:
    """Receive gaps of one node: an accepted frame of a message arriving more than the message's
    timeout after the previous accepted one (brdct_common.rx_monitor calls :meth:`note`).

    Why: an input timeout is a silence on the receiving side; it can come from the sender's
    stall, the receiver's, or both together (each below the stall threshold, e.g. 0.8 + 0.8 ms
    late against a 1.5 ms timeout), so the gap itself, measured where the timeout is decided,
    is what a timeout fault is attributed to (:func:`attribute_fault_resets`). Per gap: the
    message (its index in ``RxMonitor.states``), the gap's length in the receiver's loop time
    and the host monotonic time its closing frame was processed (``clock``, default
    ``time.perf_counter``, the same CLOCK_MONOTONIC as :class:`StallLog`), so
    ``end - length`` is the host time of the last frame before it. Preallocated arrays, no
    allocation per call; past ``capacity`` gaps only ``count`` grows.
    """

    def __init__(self, capacity: int = 4096, clock=time.perf_counter) -> None:
        if capacity < 1:
            raise ValueError(f"GapLog: capacity must be >= 1, got {capacity!r}")
        self.capacity = int(capacity)
        self.clock = clock
        self.message = [0] * self.capacity        # RxMonitor.states index
        self.end_s = [0.0] * self.capacity        # host monotonic time the gap ended
        self.length_s = [0.0] * self.capacity     # gap length [s], receiver's loop time
        self.count = 0

    def note(self, message: int, length_s: float) -> None:
        """One gap of ``length_s`` of message ``message`` ended now (rare: calls the clock)."""
        n = self.count
        if n < self.capacity:
            self.message[n] = message
            self.end_s[n] = self.clock()
            self.length_s[n] = length_s
        self.count = n + 1

    def gaps(self, names, senders) -> list:
        """[(start s, length s, message name, sender)] of the recorded gaps (exit only)."""
        n = min(self.count, self.capacity)
        return [(self.end_s[i] - self.length_s[i], self.length_s[i], names[self.message[i]],
                 senders[self.message[i]]) for i in range(n)]


def attribute_fault_resets(resets_s, stalls_by_process: dict, window_s: float = 0.5, codes=None,
                           gaps=None, timeout_codes=(1,)) -> list:
    """Map each fault reset to the measured stall that caused it (exit/analysis only).

    ``resets_s``: monotonic times [s] at which the firmware entered FAULT_SAFE (the fault the
    bench host then resets). ``stalls_by_process``: {process: [(start s, length s)]} from
    :class:`StallLog` (same clock). A reset is attributed to the latest stall of any process
    that started in ``[t - window_s, t]``: the supervision reacts within its timeout and
    debounce chain (an input timeout within milliseconds, an actuator or phase check within
    a few hundred ms), and the latest stall is the one that chain began with (an earlier,
    longer one was survived, or the reset would have come sooner). None when no stall
    precedes it: that reset has a cause other than a real-time stall.

    Input timeouts: with ``codes`` (each reset's fault code) and ``gaps`` (the firmware's
    receive gaps, ``[(start s, length s, message, sender)]`` from :class:`GapLog`), a reset
    whose code is in ``timeout_codes`` (FAULT_INPUT_TIMEOUT = 1) is attributed to the latest gap
    that began in ``[t - window_s, t)``: the silence that timed out, and the sender whose
    frames were missing. ``gap`` then also lists the stalls of any process overlapping it
    (``overlapping``, [(process, start, length)]: both loops' jitter together when neither
    alone is a stall), and ``stall`` is the longest of those (None if there is none).

    Returns one dict per reset: ``{"t_s", "cause": "gap" | "stall" | None, "gap": None |
    {"message", "sender", "start_s", "length_s", "lead_s", "overlapping"}, "stall": None |
    {"process", "start_s", "length_s", "lead_s"}}`` with ``lead_s`` the time from the gap's or
    stall's start to the reset.
    """
    out = []
    codes = list(codes) if codes is not None else [None] * len(resets_s)
    for t, code in zip(resets_s, codes):
        gap = None
        if gaps and code in timeout_codes:
            for start, length, message, sender in gaps:
                # the gap began before the reset; it may close after the plant saw the fault
                # (the firmware's fault status can reach the plant before the plant's next
                # frame reaches the firmware), so its end is not required to precede t
                if t - window_s <= start < t and (gap is None or start > gap["start_s"]):
                    gap = {"message": message, "sender": sender, "start_s": start, "length_s": length,
                           "lead_s": t - start}
        best = None
        if gap is not None:
            g0, g1 = gap["start_s"], gap["start_s"] + gap["length_s"]
            gap["overlapping"] = [(proc, start, length) for proc, stalls in stalls_by_process.items()
                                  for start, length in stalls if start < g1 and start + length > g0]
            for proc, start, length in gap["overlapping"]:
                if best is None or length > best["length_s"]:
                    best = {"process": proc, "start_s": start, "length_s": length, "lead_s": t - start}
        else:
            for proc, stalls in stalls_by_process.items():
                for start, length in stalls:
                    if t - window_s <= start <= t and (best is None or start > best["start_s"]):
                        best = {"process": proc, "start_s": start, "length_s": length, "lead_s": t - start}
        cause = "gap" if gap is not None else ("stall" if best is not None else None)
        out.append({"t_s": t, "cause": cause, "gap": gap, "stall": best})
    return out
