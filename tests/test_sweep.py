"""brdct sweep: reproducible sampling, a tiny real sweep over two local processes, the same
tasks on a real dask.distributed LocalCluster (identical rows, a killed worker's task re-run and
counted), the Dask path without dask, and the command line's bad-argument handling."""
from __future__ import annotations

import csv
import dataclasses
import json
import sys

import numpy as np
import pytest

from tools.analysis import sweep
from tools.analysis.sweep import SamplingSpace, draw_sample, draw_samples, make_tasks, sample_seeds


def test_sampling_reproducible_from_seed():
    """The same sweep seed gives the same draws; each draw is reproduced from its recorded
    per-sample seed alone; a longer sweep extends a shorter one (sample k does not depend on n);
    another seed gives other draws; every value lies inside its range."""
    a = draw_samples(7, 6)
    assert a == draw_samples(7, 6)
    assert draw_samples(7, 3) == a[:3]
    for d in a:
        assert draw_sample(d.index, d.seed) == d
    b = draw_samples(8, 6)
    assert all(x.mu_model_error != y.mu_model_error for x, y in zip(a, b))
    space = SamplingSpace()
    many = draw_samples(1, 200)
    for f in ("mu_model_error", "mu_physical_scale", "disk_temp_c", "force_part_friction"):
        lo, hi = getattr(space, f)
        x = np.array([getattr(d, f) for d in many])
        assert np.all((x >= lo) & (x <= hi)), f
        # uniform: 200 draws cover most of the range, not a constant
        assert x.max() - x.min() > 0.9 * (hi - lo), f
    assert len(set(sample_seeds(1, 200))) == 200
    narrow = draw_samples(1, 20, SamplingSpace(mu_model_error=(-0.4, -0.2)))
    assert all(-0.4 <= d.mu_model_error <= -0.2 for d in narrow)


def test_tasks_pair_the_variants_on_the_same_draw():
    """Both variants and both scenarios of a sample get exactly the same uncertain quantities
    (paired comparison: the variants differ by their hardware only)."""
    tasks = make_tasks(draw_samples(3, 2), ("tieup", "upshift-validation"), ("brdct", "conventional"))
    assert len(tasks) == 8
    keys = ("seed", "mu_model_error", "mu_physical_scale", "disk_temp_c", "force_part_friction", "sensor_seed")
    for k in range(2):
        group = [t for t in tasks if t["index"] == k]
        assert len(group) == 4
        assert len({tuple(t[x] for x in keys) for t in group}) == 1


def test_sampling_space_rejects_inverted_range():
    """A range with low > high is refused naming the field."""
    with pytest.raises(ValueError, match="disk_temp_c"):
        SamplingSpace(disk_temp_c=(100.0, 50.0))


def test_perturbed_params_change_only_the_sensor_error():
    """The force-sensor error and noise seed are replaced; everything else is the shipped bench;
    InProcessBench refuses params of the other variant, naming both."""
    from plant_sim.params import load_variant
    from tools.run.inprocess import InProcessBench
    p0 = load_variant("brdct")
    p = sweep.perturbed_params("brdct", 0.08, 1234)
    assert p.sensors.force_part_friction == 0.08 and p.sensors.seed == 1234
    assert dataclasses.replace(p, sensors=p0.sensors) == p0
    with pytest.raises(ValueError, match="'conventional'.*'brdct'"):
        InProcessBench("tieup", variant="brdct", params=load_variant("conventional"))


def test_force_sensor_error_degrades_eq15_and_temperature_reaches_plant():
    """Physics of one sample: the part friction between force sensor and pack is the dominant
    error of the mu-free observer (sec 3.3.3), so eq 15's torque error over the up-shift grows
    when the part friction rises from 0 to 10 % of the force; the sampled disk temperature is
    the plant's initial disk temperature."""
    base = make_tasks([draw_sample(0, 11)], ("upshift-validation",), ("brdct",))[0]
    # nominal bench (no spread): the force-sensor error is the quantity under test
    base.update(mu_model_error=0.0, mu_physical_scale=1.0, disk_temp_c=95.0, spread_seed=None)
    rows = [sweep.run_task({**base, "force_part_friction": f}) for f in (0.0, 0.10)]
    for r in rows:
        assert r["success"], r["reason"]
        assert r["plant_temp1_start_c"] == pytest.approx(95.0, abs=0.05)
    assert rows[1]["eq15_rms_error_Nm"] > 1.5 * rows[0]["eq15_rms_error_Nm"]


def test_tiny_sweep_writes_consistent_outputs(tmp_path, capsys):
    """2 samples x tie-up x both variants on 2 spawned processes. Seed 22 draws mu model errors
    of -0.22 and -0.34 (the paper's tie-up direction; a positive error can leave the torque phase
    unfinished, which the sweep counts as a failed shift) on the nominal bench (--no-spread: a
    touch point 0.1-0.2 mm off the fixed calibration can abort a shift, see docs/sweep.md):
    every run completes the shift,
    samples.csv / sweep.json / PNGs are written, the recorded seeds are the sweep's, the
    summary statistics agree with the sample rows (n, p5 <= median <= p95 within [min, max],
    comfort fraction recomputed from the CSV), and on the ball-ramp bench the mu-free eq 15
    estimate is closer to the true torque than eq 34 in every sample (Table 3's claim)."""
    out = tmp_path / "sw"
    rc = sweep.main(["--samples", "2", "--scenarios", "tieup", "--jobs", "2", "--seed", "22", "--no-spread",
                     "--out", str(out)])
    assert rc == 0
    printed = capsys.readouterr()
    assert "peak_negative_torque_Nm" in printed.out and "4/4 runs" in printed.err
    with open(out / "samples.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 4
    assert {(r["variant"], r["index"]) for r in rows} == {(v, str(k)) for v in ("brdct", "conventional")
                                                         for k in range(2)}
    failed = [(r["variant"], r["reason"]) for r in rows if r["success"] != "True"]
    assert not failed, failed
    doc = json.loads((out / "sweep.json").read_text())
    assert doc["config"]["sample_seeds"] == sample_seeds(22, 2)
    assert doc["config"]["bench_spread"] is False
    assert [s["seed"] for s in doc["samples"]] == [r["seed"] for r in doc["samples"]]
    for name in ("sweep_tieup.png", "sweep_sensitivity.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for s in doc["summary"]:
        x = np.array([float(r[s["metric"]]) for r in rows if r["variant"] == s["variant"] and r[s["metric"]]])
        assert s["n"] == x.size == 2
        assert s["min"] == pytest.approx(x.min()) and s["max"] == pytest.approx(x.max())
        assert s["min"] <= s["p5"] <= s["median"] <= s["p95"] <= s["max"]
        assert s["median"] == pytest.approx(np.median(x))
        if s["metric"] == "max_jerk_m_per_s3":
            assert s["frac_above_comfort"] == pytest.approx(np.mean(x > sweep.COMFORT_JERK_M_PER_S3))
    for r in rows:
        assert float(r["peak_negative_torque_Nm"]) >= 0.0
        if r["variant"] == "brdct":
            assert float(r["eq15_rms_error_Nm"]) < float(r["eq34_rms_error_Nm"])


def _hide_dask(monkeypatch):
    for name in ("dask", "dask.distributed", "distributed"):
        monkeypatch.setitem(sys.modules, name, None)      # import of these now raises ImportError


def test_dask_path_without_dask_is_a_clear_error(tmp_path, monkeypatch, capsys):
    """--address without an importable dask.distributed: exit 2 before any run, one line naming
    the missing package; run_tasks raises SweepError saying the same."""
    _hide_dask(monkeypatch)
    rc = sweep.main(["--samples", "1", "--address", "tcp://127.0.0.1:8786", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 2
    assert len(err.strip().splitlines()) == 1 and "'distributed'" in err and "tcp://127.0.0.1:8786" in err
    assert not (tmp_path / "samples.csv").exists()
    with pytest.raises(sweep.SweepError, match="distributed"):
        sweep.run_tasks([{}], 1, "tcp://127.0.0.1:8786")


@pytest.mark.parametrize("argv, what", [
    (["--samples", "0"], "--samples"),
    (["--samples", "many"], "--samples"),
    (["--jobs", "-1"], "--jobs"),
    (["--scenarios", "tieup,launch-forward"], "launch-forward"),
    (["--variants", ""], "--variants"),
    (["--address", "localhost"], "--address"),
    (["--range", "disk_temp_c=90,60"], "disk_temp_c"),
    (["--range", "mu=0,1"], "--range"),
    (["--range", "mu_model_error=-1.5,0"], "mu_model_error"),
])
def test_bad_arguments_exit_2_with_one_line(argv, what, capsys):
    """Each bad option gives exit status 2 and a single stderr line naming the option/value."""
    with pytest.raises(SystemExit) as exc:
        sweep.main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and what in err[0], err


def test_unwritable_output_directory_exit_2(tmp_path, capsys):
    """An output path that is a file: exit 2, one line naming it."""
    f = tmp_path / "file"
    f.write_text("x")
    assert sweep.main(["--samples", "1", "--out", str(f / "sub")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(f / "sub") in err[0]


def _short_tasks(n_samples: int = 1, max_ticks: int = 400):
    """Real sweep tasks cut to ``max_ticks`` plant ticks (0.2 s simulated): the executors are
    under test here, not the shift."""
    tasks = make_tasks(draw_samples(22, n_samples), ("tieup",), ("brdct", "conventional"))
    for t in tasks:
        t.update(spread_seed=None, max_ticks=max_ticks)
    return tasks


def _figures(rows):
    return [{k: v for k, v in r.items() if k not in ("wall_s", "worker_retries")} for r in rows]


@pytest.fixture(scope="module")
def pool_rows():
    """The reference: the same tasks on the local process pool (2 spawned processes)."""
    pytest.importorskip("distributed")
    return sweep.run_tasks(_short_tasks(), 2)


def test_local_cluster_gives_the_process_pool_results(pool_rows):
    """--cluster local: a real dask.distributed.LocalCluster (2 worker processes, 127.0.0.1)
    returns, in task order, exactly the rows of the local process pool for the same seed
    (every figure, bit for bit: a lockstep run is deterministic), and no run was retried."""
    seen = {}

    def on_cluster(cluster, client):
        seen["scheduler"] = client.scheduler.address
        seen["workers"] = [w["host"] for w in client.scheduler_info()["workers"].values()]

    rows = sweep.run_tasks(_short_tasks(), 2, cluster="local", on_cluster=on_cluster)
    assert seen["scheduler"].startswith("tcp://127.0.0.1:")
    assert seen["workers"] == ["127.0.0.1", "127.0.0.1"]
    assert _figures(rows) == _figures(pool_rows)
    assert [r["worker_retries"] for r in rows] == [0, 0]
    assert all(r["sim_time_s"] is not None for r in rows)


def test_worker_killed_mid_run_is_retried_and_counted(pool_rows):
    """A worker process is SIGKILLed while it runs a task (the moment the scheduler hands the
    first task to it, seen by a scheduler plugin: no sleeps). The scheduler re-runs that task on
    a live worker; the sweep returns every row with the pool's figures, the killed task's row
    says worker_retries == 1, the others 0, and the summary table counts one retried run."""
    import os
    import signal as sig
    import threading

    from distributed.diagnostics.plugin import SchedulerPlugin

    handed = threading.Event()
    killed = {}

    class FirstHandOut(SchedulerPlugin):
        def __init__(self, scheduler):
            self.scheduler = scheduler

        def transition(self, key, start, finish, *args, **kwargs):
            if finish == "processing" and not handed.is_set():
                killed["key"] = key
                killed["worker"] = self.scheduler.tasks[key].processing_on.address
                handed.set()

    def on_cluster(cluster, client):
        pids = client.run(os.getpid)
        cluster.scheduler.add_plugin(FirstHandOut(cluster.scheduler))

        def kill():
            if handed.wait(timeout=300):
                os.kill(pids[killed["worker"]], sig.SIGKILL)
                killed["done"] = True
        threading.Thread(target=kill, daemon=True).start()

    rows = sweep.run_tasks(_short_tasks(), 2, cluster="local", on_cluster=on_cluster)
    assert killed.get("done")
    assert _figures(rows) == _figures(pool_rows)
    assert sorted(r["worker_retries"] for r in rows) == [0, 1]
    assert all(r["success"] is not None and "KilledWorker" not in r["reason"] for r in rows)
    table = sweep.format_summary(sweep.summarise(rows))
    retried_col = table.splitlines()[0].split().index("retried")
    assert {line.split()[retried_col] for line in table.splitlines()[2:]} == {"1", "0"}


def test_unreachable_scheduler_one_line_exit_3(tmp_path, capsys):
    """--address of a port where no scheduler listens: exit 3 after the connect timeout, one
    stderr line naming the address, no traceback, no outputs."""
    pytest.importorskip("distributed")
    rc = sweep.main(["--samples", "1", "--address", "tcp://127.0.0.1:1", "--connect-timeout", "1",
                     "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 3
    assert len(err) == 1 and "tcp://127.0.0.1:1" in err[0] and "Traceback" not in err[0], err
    assert not (tmp_path / "samples.csv").exists()
