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
from dataclasses import dataclass, field
from typing import Iterable, Optional

__all__ = [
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
