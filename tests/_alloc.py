"""Shared check that a per-tick function is allocation-free (test helper)."""
from __future__ import annotations

import gc
import sys


def assert_allocation_free(fn, n_warm: int = 1000, n: int = 10_000, max_growth: int = 2) -> None:
    """Call ``fn(k)`` n_warm times, then n times while watching: the allocated blocks may grow by
    at most ``max_growth`` and no garbage collection may run."""
    collections = []

    def cb(phase, info):
        collections.append(phase)

    for k in range(n_warm):
        fn(k)
    gc.callbacks.append(cb)
    try:
        before = sys.getallocatedblocks()
        for k in range(n):
            fn(k)
        after = sys.getallocatedblocks()
    finally:
        gc.callbacks.remove(cb)
    assert after - before <= max_growth, f"allocated blocks grew by {after - before}"
    assert not collections, "a gc collection ran during the loop"
