"""The local runner shared by the sweep and the envelope (tools.analysis.local_pool): every task
gets a row, in this process (jobs=1) and on spawned workers, and a worker process that dies
turns into failed rows instead of ending the whole run."""
from __future__ import annotations

import os

from tools.analysis.local_pool import run_local


def square_or_die(task: dict) -> dict:
    if task.get("die"):
        os._exit(3)        # a worker killed mid-task (OOM killer, segfault in an extension)
    return {"x": task["x"], "y": task["x"] ** 2, "ok": True}


def _failed(task: dict, exc: BaseException) -> dict:
    return {"x": task["x"], "y": None, "ok": False, "reason": type(exc).__name__}


def _run(tasks, jobs):
    rows = [None] * len(tasks)

    def done(i, row):
        assert rows[i] is None, f"task {i} reported twice"
        rows[i] = row
    run_local(square_or_die, tasks, jobs, done, _failed)
    return rows


def test_rows_in_task_order_in_process_and_on_workers():
    tasks = [{"x": k} for k in range(5)]
    expected = [{"x": k, "y": k * k, "ok": True} for k in range(5)]
    assert _run(tasks, 1) == expected
    assert _run(tasks, 2) == expected


def test_a_dead_worker_becomes_a_failed_row():
    rows = _run([{"x": 1}, {"x": 2, "die": True}], 2)
    assert all(r is not None for r in rows)
    assert rows[1] == {"x": 2, "y": None, "ok": False, "reason": "BrokenProcessPool"}
    # the other task either finished before the pool broke or is reported failed the same way
    assert rows[0] in ({"x": 1, "y": 1, "ok": True}, {"x": 1, "y": None, "ok": False, "reason": "BrokenProcessPool"})
