"""Run picklable tasks through one module-level function on local worker processes.

One runner for the sweep and the envelope: each task is an independent simulation, so the
workers are spawned (no state inherited from the parent, the same start-up as a Dask worker)
and results come back as they complete. A worker that dies (BrokenProcessPool, a killed
process) does not end the run: its task comes back through ``on_error`` as a failed row.
"""
from __future__ import annotations

from typing import Callable


def run_local(fn: Callable[[dict], dict], tasks: list[dict], jobs: int,
              done: Callable[[int, dict], None],
              on_error: Callable[[dict, BaseException], dict]) -> None:
    """Call ``done(index, fn(task))`` for every task, in completion order.

    ``jobs == 1`` runs in this process (a debugger and the profiler see the run); otherwise
    ``jobs`` spawned processes. ``fn`` must be importable by module path (spawn pickles it by
    name). ``on_error(task, exc)`` turns a task whose worker failed into a row."""
    if jobs == 1:
        for i, task in enumerate(tasks):
            done(i, fn(task))
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed
    with ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = {pool.submit(fn, t): i for i, t in enumerate(tasks)}
        for fut in as_completed(futures):
            i = futures[fut]
            try:
                row = fut.result()
            except Exception as exc:  # BrokenProcessPool: a worker process died
                row = on_error(tasks[i], exc)
            done(i, row)
