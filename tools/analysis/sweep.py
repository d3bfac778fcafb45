"""``brdct sweep``: Monte-Carlo of the tie-up and up-shift scenarios over the bench's uncertainties.

Each sample draws, from one seed, four uncertain quantities:

- ``mu_model_error`` [-]: relative error of the firmware's mu in its actuator models (sec 3.4's
  injection; the BR-DCT off-going clutch stays mu-free, eq 15);
- ``mu_physical_scale`` [-]: factor on the physical facing mu of both clutches (plant side);
- ``disk_temp_c`` [degC]: initial disk temperature of both clutches (mu fades with it,
  FrictionParams.mu_temp_coeff);
- ``force_part_friction`` [-]: the force sensor's part-friction error as a fraction of the force
  (SensorParams.force_part_friction; the dominant error of the eq 15 input, sec 3.3.3);
- ``spread_seed``: seed of the bench spread (plant_sim.variation: facing mu per clutch, run
  conditioning, spring rates +-5 %, touch point +-0.2 mm, lever map +-2 %), against the one
  fixed firmware calibration;

and runs every requested scenario on every requested bench variant with the *same* draw
(paired samples: the variants differ only by their hardware), each run plant + firmware in
lockstep in one process (tools.run.inprocess.InProcessBench), one run per task, spread over local
processes (spawn) or a Dask cluster (``--address``). Figures per run come from the bench's own
analysis (tools.analysis.experiments.analyse_tieup / analyse_upshift): peak negative off-going torque,
max jerk, torque-estimation error of eq 15 and eq 34 against the verification sensor.

Outputs in ``--out``: ``samples.csv`` (one row per run), ``sweep.json`` (configuration, seeds,
summary, all rows), ``sweep_<scenario>.png`` (box plots with the samples per variant) and
``sweep_sensitivity.png`` (figures against the mu model error). See docs/sweep.md.
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import os
import re
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from brdct_common.outdir import prepare_output_dir
from tools.analysis.experiments import COMFORT_JERK_M_PER_S3   # 18 m/s^3 (Gillespie, paper [36])

SWEEP_SCENARIOS = ("tieup", "upshift-validation")
SWEEP_VARIANTS = ("brdct", "conventional")
DEFAULT_OUT = Path("out") / "sweep"
MAX_TICKS = 40000                # 20 s of simulated time per run, far above any shift

# figures per run: (key in the row, label with unit) - summarised and plotted
METRICS = (("peak_negative_torque_Nm", "Peak negative clutch-1 torque [Nm]"),
           ("max_jerk_m_per_s3", "Max jerk [m/s^3]"),
           ("eq15_rms_error_Nm", "Eq 15 (mu-free) torque RMS error [Nm]"),
           ("eq34_rms_error_Nm", "Eq 34 (mu R_c N) torque RMS error [Nm]"))


class SweepError(Exception):
    """A sweep cannot run as configured (message names the option or the missing package);
    ``exit_code`` 2 for a configuration error, 3 for a scheduler that does not answer."""

    def __init__(self, message: str, exit_code: int = 2):
        super().__init__(message)
        self.exit_code = exit_code


# ------------------------------------------------------------------------------------------
# sampling
@dataclass(frozen=True)
class SamplingSpace:
    """Uniform ranges (low, high) of the uncertain quantities; the nominal bench is inside each."""
    mu_model_error: tuple[float, float] = (-0.4, 0.4)       # relative; sec 3.4 injects -0.4
    mu_physical_scale: tuple[float, float] = (0.85, 1.15)   # relative
    disk_temp_c: tuple[float, float] = (40.0, 160.0)        # degC; ambient 40 degC
    force_part_friction: tuple[float, float] = (0.0, 0.10)  # fraction of force; nominal 0.05

    def __post_init__(self):
        for f in dataclasses.fields(self):
            lo, hi = getattr(self, f.name)
            a, b = SPACE_LIMITS[f.name]
            if not (math.isfinite(lo) and math.isfinite(hi) and a <= lo <= hi <= b):
                raise ValueError(f"SamplingSpace.{f.name}: need {a:g} <= low <= high <= {b:g}, got ({lo:g}, {hi:g})")


# what the models accept: the firmware takes mu model errors within +-0.9 (application.py), the
# bench parameter loader force_part_friction within 0..0.5; mu scale and temperature physical
SPACE_LIMITS = {"mu_model_error": (-0.9, 0.9), "mu_physical_scale": (0.1, 3.0),
                "disk_temp_c": (-40.0, 400.0), "force_part_friction": (0.0, 0.5)}


@dataclass(frozen=True)
class SampleDraw:
    """One draw of the uncertain quantities; ``seed`` alone reproduces it (see draw_sample)."""
    index: int
    seed: int                    # per-sample seed (from the sweep seed by numpy SeedSequence)
    mu_model_error: float
    mu_physical_scale: float
    disk_temp_c: float
    force_part_friction: float
    sensor_seed: int             # seed of the plant's sensor noise generator
    spread_seed: int = 0         # seed of the bench spread (plant_sim.variation)


def sample_seeds(seed: int, n: int) -> list[int]:
    """Per-sample seeds: numpy SeedSequence(seed).spawn(n), one 32-bit word each (independent
    streams; sample k's seed does not depend on n)."""
    return [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(n)]


def draw_sample(index: int, sample_seed: int, space: SamplingSpace = SamplingSpace()) -> SampleDraw:
    """The draw of one sample from its own seed (uniform in each range of ``space``)."""
    rng = np.random.default_rng(sample_seed)
    u = rng.random(4)
    lerp = lambda r, x: float(r[0] + (r[1] - r[0]) * x)  # noqa: E731
    return SampleDraw(index=index, seed=sample_seed,
                      mu_model_error=lerp(space.mu_model_error, u[0]),
                      mu_physical_scale=lerp(space.mu_physical_scale, u[1]),
                      disk_temp_c=lerp(space.disk_temp_c, u[2]),
                      force_part_friction=lerp(space.force_part_friction, u[3]),
                      sensor_seed=int(rng.integers(1, 2 ** 31 - 1)),
                      spread_seed=int(rng.integers(0, 2 ** 31 - 1)))   # drawn last: earlier draws unchanged


def draw_samples(seed: int, n: int, space: SamplingSpace = SamplingSpace()) -> list[SampleDraw]:
    """``n`` draws of the sweep with seed ``seed``."""
    return [draw_sample(k, s, space) for k, s in enumerate(sample_seeds(seed, n))]


def make_tasks(draws: list[SampleDraw], scenarios, variants) -> list[dict]:
    """One task (plain dict, picklable) per draw x scenario x variant."""
    return [{"scenario": sc, "variant": v, **dataclasses.asdict(d)}
            for d in draws for sc in scenarios for v in variants]


# ------------------------------------------------------------------------------------------
# one run
def perturbed_params(variant: str, force_part_friction: float, sensor_seed: int,
                     spread_seed: int | None = None):
    """The variant's shipped BenchParams with the sampled force-sensor error, noise seed and
    bench spread (None: nominal bench)."""
    from plant_sim.params import load_variant
    from plant_sim.variation import with_spread
    p = with_spread(load_variant(variant), spread_seed)
    sensors = dataclasses.replace(p.sensors, force_part_friction=force_part_friction, seed=sensor_seed)
    return dataclasses.replace(p, sensors=sensors)


def run_task(task: dict) -> dict:
    """Run one sample (scenario x variant x draw) in lockstep and return its row of figures.

    Never raises for a failed run: ``success`` is False and ``reason`` says why; figures that
    could not be measured are None. Module-level so that spawn workers and Dask can pickle it.
    """
    from tools.analysis.experiments import analyse_tieup, analyse_upshift, load_run
    from tools.run.inprocess import InProcessBench

    row = dict(task)
    # the firmware applies MuModelError in every scenario (docs/experiments.md): in the tie-up
    # experiment to the on-coming clutch's model only (sec 3.4, paper protocol), elsewhere to
    # every mu-based model of both clutches (with the robust controller, docs/control.md)
    row["mu_model_error_applied"] = True
    t0 = time.perf_counter()
    row.update(success=False, reason="", sim_time_s=None)
    row.update({k: None for k, _ in METRICS})
    row.update(max_jerk_shift_m_per_s3=None, eq15_max_error_Nm=None, eq34_max_error_Nm=None,
               torque_phase_s=None, settling_25_s=None, plant_temp1_start_c=None)
    try:
        params = perturbed_params(task["variant"], task["force_part_friction"], task["sensor_seed"],
                                  task.get("spread_seed"))
        with tempfile.TemporaryDirectory(prefix="brdct-sweep-") as tmp:
            bench = InProcessBench(task["scenario"], variant=task["variant"], out_dir=Path(tmp),
                                   record=True, params=params,
                                   mu_model_error=task["mu_model_error"],
                                   mu_physical_scale=task["mu_physical_scale"])
            bench.plant.bench.set_disk_temperature(1, task["disk_temp_c"])   # surface and body
            bench.plant.bench.set_disk_temperature(2, task["disk_temp_c"])
            try:
                summary = bench.run(max_ticks=int(task.get("max_ticks") or MAX_TICKS))
            finally:
                bench.close()
            row.update(success=bool(summary["success"]), reason=summary["reason"],
                       sim_time_s=float(summary["sim_time_s"]))
            run = load_run(Path(tmp))
            row["plant_temp1_start_c"] = float(run.truth["temp1"][0])   # the draw reached the plant
            tie, _ = analyse_tieup(run, task["variant"], None)
            up, _ = analyse_upshift(run, task["variant"], None)
        m = tie.get(task["variant"], {})
        row.update(peak_negative_torque_Nm=m.get("peak_negative_torque_Nm"),
                   max_jerk_m_per_s3=m.get("max_jerk_m_per_s3"), torque_phase_s=m.get("torque_phase_s"),
                   settling_25_s=m.get("settling_25_s"), max_jerk_shift_m_per_s3=up.get("max_jerk_shift_m_per_s3"))
        if "brdct" in up:
            row.update(eq15_rms_error_Nm=up["brdct"]["rms_error_Nm"], eq15_max_error_Nm=up["brdct"]["max_error_Nm"],
                       eq34_rms_error_Nm=up["conventional"]["rms_error_Nm"],
                       eq34_max_error_Nm=up["conventional"]["max_error_Nm"])
        if "note" in tie and not row["reason"]:
            row["reason"] = tie["note"]
    except Exception as exc:  # a broken sample is a result of the sweep, not its end
        row["reason"] = f"{type(exc).__name__}: {exc}"
    row["wall_s"] = time.perf_counter() - t0
    return row


# ------------------------------------------------------------------------------------------
# executors
def _import_distributed(where: str):
    try:
        import distributed
    except ImportError as exc:
        raise SweepError(f"{where}: needs the Python package 'distributed' "
                         f"(dask[distributed], the 'sweep' extra of brdct), which is not importable "
                         f"here ({exc}); without {where.split()[0]} the sweep runs on local processes") from None
    return distributed


def _dask_client(address: str, timeout_s: float = 10.0):
    """(Client of the Dask scheduler at ``address``, dask.distributed.as_completed);
    SweepError naming the package if dask.distributed is not importable, or the address if
    no scheduler answers there within ``timeout_s``."""
    distributed = _import_distributed(f"--address {address}")
    try:
        return distributed.Client(address, timeout=f"{timeout_s}s"), distributed.as_completed
    except (OSError, TimeoutError) as exc:
        raise SweepError(f"--address {address}: cannot connect to the Dask scheduler: "
                         f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}", 3) from None


def start_local_cluster(workers: int, dashboard: bool = True):
    """A dask.distributed.LocalCluster of ``workers`` worker processes (one thread each: a run
    is single-threaded Python), scheduler and workers on 127.0.0.1 only, the dashboard on
    127.0.0.1 at a free port (None when disabled or bokeh is missing)."""
    distributed = _import_distributed("--cluster local")
    cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                       host="127.0.0.1",
                                       dashboard_address="127.0.0.1:0" if dashboard else None,
                                       silence_logs=40)    # logging.ERROR: the progress line stays readable
    return cluster


def _worker_losses(dask_scheduler, keys) -> dict:
    """On the scheduler: how often each task was on a worker that died while running it
    (TaskState.suspicious; the scheduler re-runs such a task, up to
    distributed.scheduler.allowed-failures times, then fails it with KilledWorker)."""
    return {k: dask_scheduler.tasks[k].suspicious for k in keys if k in dask_scheduler.tasks}


def _failed_row(task: dict, exc: BaseException) -> dict:
    row = dict(task)
    row.update(success=False, reason=f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}",
               sim_time_s=None, wall_s=None)
    row.update({k: None for k, _ in METRICS})
    return row


def run_on_client(client, tasks: list[dict], done, as_completed=None) -> None:
    """Map the tasks on a dask.distributed Client (impure: each run is a new simulation) and
    call ``done(index, row)`` as they complete. A task whose worker died is re-run by the
    scheduler; its row gets ``worker_retries`` (how many times) and a task that exhausted the
    scheduler's allowed failures comes back as a failed row (KilledWorker), not an exception."""
    if as_completed is None:
        from distributed import as_completed
    futures = client.map(run_task, tasks, pure=False)
    index = {f.key: i for i, f in enumerate(futures)}
    rows: dict = {}
    for fut in as_completed(futures):
        i = index[fut.key]
        try:
            rows[i] = fut.result()
        except Exception as exc:  # KilledWorker, or the run's process could not start
            rows[i] = _failed_row(tasks[i], exc)
        rows[i]["worker_retries"] = 0
        done(i, rows[i], final=False)
    # the futures are still held, so the scheduler still knows the tasks
    losses = client.run_on_scheduler(_worker_losses, keys=list(index))
    for key, i in index.items():
        rows[i]["worker_retries"] = int(losses.get(key, 0))
        done(i, rows[i], final=True)


def run_tasks(tasks: list[dict], jobs: int, address: str | None = None, progress=None,
              cluster: str | None = None, on_cluster=None, connect_timeout_s: float = 10.0) -> list[dict]:
    """Run the tasks and return their rows in task order.

    ``address`` given: dask.distributed Client.map on that scheduler. ``cluster == "local"``: a
    LocalCluster of ``jobs`` worker processes on 127.0.0.1 started here (``on_cluster(cluster,
    client)`` is called once it is up, e.g. to print the dashboard address). Otherwise ``jobs``
    local worker processes (ProcessPoolExecutor, spawn context: no state inherited from this
    process); ``jobs == 1`` runs in this process. ``progress(done, total, failed)`` after each
    task. Each row has ``worker_retries``: how many times its run was restarted because the
    worker running it died (Dask only; the local pool does not re-run).
    """
    rows: list = [None] * len(tasks)
    failed = 0

    def _done(i: int, row: dict, final: bool = False) -> None:
        nonlocal failed
        if final:
            rows[i] = row
            return
        rows[i] = row
        failed += not row["success"]
        if progress is not None:
            progress(sum(r is not None for r in rows), len(tasks), failed)

    if address is not None or cluster is not None:
        lc = None
        if cluster is not None:
            try:
                lc = start_local_cluster(jobs)
            except (OSError, TimeoutError, RuntimeError) as exc:
                raise SweepError(f"--cluster local: the LocalCluster did not start: {exc}", 3) from None
            distributed = _import_distributed("--cluster local")
            client, dask_completed = distributed.Client(lc), distributed.as_completed
        else:
            client, dask_completed = _dask_client(address, connect_timeout_s)
        try:
            if on_cluster is not None:
                on_cluster(lc, client)
            run_on_client(client, tasks, _done, dask_completed)
        finally:
            client.close()
            if lc is not None:
                lc.close()
    else:
        from tools.analysis.local_pool import run_local
        run_local(run_task, tasks, jobs, lambda i, row: _done(i, {**row, "worker_retries": 0}), _failed_row)
    return rows


# ------------------------------------------------------------------------------------------
# statistics
def _values(rows: list[dict], key: str) -> np.ndarray:
    """The figure ``key`` of the runs that completed the shift (a run that ended in FAULT_SAFE
    or at the time limit measured something else than the shift)."""
    v = [r[key] for r in rows if r["success"] and r.get(key) is not None]
    return np.asarray(v, float)


def summarise(rows: list[dict], comfort_m_per_s3: float = COMFORT_JERK_M_PER_S3) -> list[dict]:
    """Per scenario x variant x metric: n, failed runs, runs retried after their worker died, median, p5, p95, min, max (numpy
    percentiles, linear interpolation) over the runs that completed the shift; for the jerk also
    the fraction of those runs above the comfort limit."""
    out = []
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["scenario"], r["variant"]), []).append(r)
    for (sc, v), rs in groups.items():
        failed = sum(not r["success"] for r in rs)
        retried = sum(bool(r.get("worker_retries")) for r in rs)
        for key, label in METRICS:
            x = _values(rs, key)
            s = {"scenario": sc, "variant": v, "metric": key, "label": label, "n": int(x.size),
                 "runs": len(rs), "failed_runs": failed, "retried_runs": retried,
                 "median": None, "p5": None, "p95": None, "min": None, "max": None,
                 "frac_above_comfort": None}
            if x.size:
                p5, med, p95 = np.percentile(x, [5, 50, 95])
                s.update(median=float(med), p5=float(p5), p95=float(p95), min=float(x.min()),
                         max=float(x.max()))
                if key == "max_jerk_m_per_s3":
                    s["frac_above_comfort"] = float(np.mean(x > comfort_m_per_s3))
            out.append(s)
    return out


def format_summary(summary: list[dict]) -> str:
    """The summary as a plain-text table."""
    from tools.analysis.experiments import _fmt
    head = ("Scenario", "Variant", "Metric", "n", "fail", "retried", "median", "p5", "p95",
            f">{COMFORT_JERK_M_PER_S3:g} m/s^3")
    body = [(s["scenario"], s["variant"], s["metric"], str(s["n"]), str(s["failed_runs"]),
             str(s.get("retried_runs", 0)), _fmt(s["median"]),
             _fmt(s["p5"]), _fmt(s["p95"]),
             "" if s["frac_above_comfort"] is None else f"{100 * s['frac_above_comfort']:.0f} %")
            for s in summary]
    widths = [max(len(h), *(len(b[i]) for b in body)) if body else len(h) for i, h in enumerate(head)]
    line = lambda cells: "  ".join(c.ljust(w) for c, w in zip(cells, widths))  # noqa: E731
    return "\n".join([line(head), line(tuple("-" * w for w in widths))] + [line(b) for b in body])


# ------------------------------------------------------------------------------------------
# outputs
CSV_COLUMNS = ("scenario", "variant", "index", "seed", "sensor_seed", "spread_seed", "mu_model_error", "mu_model_error_applied",
               "mu_physical_scale", "disk_temp_c", "force_part_friction", "success", "reason", "sim_time_s",
               "peak_negative_torque_Nm", "max_jerk_m_per_s3", "max_jerk_shift_m_per_s3", "eq15_rms_error_Nm",
               "eq15_max_error_Nm", "eq34_rms_error_Nm", "eq34_max_error_Nm", "torque_phase_s",
               "settling_25_s", "plant_temp1_start_c", "wall_s", "worker_retries")


def write_csv(rows: list[dict], path: Path) -> None:
    with open(path, "w", newline="", encoding="ascii") as f:
        w = csv.DictWriter(f, CSV_COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r[k]) for k in CSV_COLUMNS})


def _json_safe(x):
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def plot_distributions(rows: list[dict], scenario: str, variants, path: Path) -> None:
    """Box plots (whiskers at p5/p95) with every sample overlaid, one panel per metric,
    one box per variant; the comfort limit on the jerk panel."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(METRICS), figsize=(4.0 * len(METRICS), 4.2))
    rng = np.random.default_rng(0)            # jitter of the overlaid points only
    for ax, (key, label) in zip(axes, METRICS):
        data = [_values([r for r in rows if r["scenario"] == scenario and r["variant"] == v], key)
                for v in variants]
        shown = [d if d.size else np.array([np.nan]) for d in data]
        ax.boxplot(shown, whis=(5, 95), showfliers=False, widths=0.5)
        ax.set_xticks(range(1, len(variants) + 1), [f"{v}\n(n={d.size})" for v, d in zip(variants, data)])
        for k, d in enumerate(data, start=1):
            ax.plot(k + rng.uniform(-0.12, 0.12, d.size), d, "o", ms=3, alpha=0.6,
                    color="tab:blue" if variants[k - 1] == "brdct" else "tab:red")
        if key == "max_jerk_m_per_s3":
            ax.axhline(COMFORT_JERK_M_PER_S3, color="k", ls="--", lw=1)
            ax.text(0.5, COMFORT_JERK_M_PER_S3, " comfort limit", va="bottom", fontsize=8)
        ax.set_title(label, fontsize=9)
        ax.grid(True, axis="y", alpha=0.3)
    fig.suptitle(f"brdct sweep: {scenario} (boxes p25-p75, whiskers p5-p95)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_sensitivity(rows: list[dict], scenarios, variants, path: Path) -> None:
    """Peak negative torque and max jerk against the firmware's mu model error, per scenario,
    coloured by variant (the quantity the BR-DCT's mu-free off-going control removes); runs
    that did not complete the shift as crosses on the zero line."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    keys = METRICS[:2]
    fig, axes = plt.subplots(len(scenarios), len(keys), figsize=(10, 3.6 * len(scenarios)), squeeze=False)
    for i, sc in enumerate(scenarios):
        for j, (key, label) in enumerate(keys):
            ax = axes[i][j]
            for v in variants:
                rs = [r for r in rows if r["scenario"] == sc and r["variant"] == v and r.get(key) is not None]
                colour = "tab:blue" if v == "brdct" else "tab:red"
                ok = [r for r in rs if r["success"]]
                ax.plot([r["mu_model_error"] for r in ok], [r[key] for r in ok], "o", ms=4, alpha=0.7,
                        label=v, color=colour)
                bad = [r for r in rows if r["scenario"] == sc and r["variant"] == v and not r["success"]]
                if bad:                      # shift not completed: marked on the axis
                    ax.plot([r["mu_model_error"] for r in bad], [0.0] * len(bad), "x", ms=6, color=colour,
                            label=f"{v}: shift not completed")
            if key == "max_jerk_m_per_s3":
                ax.axhline(COMFORT_JERK_M_PER_S3, color="k", ls="--", lw=1)
            ax.set_xlabel("firmware mu model error [-]")
            ax.set_ylabel(label, fontsize=8)
            ax.set_title(sc if sc == "tieup" else f"{sc} (robust controller; error in every mu-based model)",
                         fontsize=9)
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_outputs(out: Path, config: dict, rows: list[dict], summary: list[dict]) -> dict:
    """samples.csv, sweep.json and the PNGs in ``out``; returns {name: path}."""
    paths = {"csv": out / "samples.csv", "json": out / "sweep.json"}
    write_csv(rows, paths["csv"])
    paths["json"].write_text(json.dumps(_json_safe({"config": config, "summary": summary, "samples": rows}),
                                        indent=1))
    for sc in config["scenarios"]:
        paths[f"png_{sc}"] = out / f"sweep_{sc}.png"
        plot_distributions(rows, sc, config["variants"], paths[f"png_{sc}"])
    paths["png_sensitivity"] = out / "sweep_sensitivity.png"
    plot_sensitivity(rows, config["scenarios"], config["variants"], paths["png_sensitivity"])
    return paths


# ------------------------------------------------------------------------------------------
# command line
class _Parser(argparse.ArgumentParser):
    def error(self, message):              # one line, exit 2 (argparse prints the usage too)
        print(f"brdct sweep: {message}", file=sys.stderr)
        raise SystemExit(2)


def _positive_int(name: str):
    def parse(text: str) -> int:
        try:
            n = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a positive integer, got {text!r}") from None
        if n < 1:
            raise argparse.ArgumentTypeError(f"{name} must be a positive integer, got {n}")
        return n
    return parse


def _choices(name: str, known):
    def parse(text: str) -> tuple[str, ...]:
        items = tuple(dict.fromkeys(x.strip() for x in text.split(",") if x.strip()))
        bad = [x for x in items if x not in known]
        if not items or bad:
            raise argparse.ArgumentTypeError(f"{name}: unknown {', '.join(map(repr, bad)) or 'empty list'}; "
                                             f"known: {','.join(known)}")
        return items
    return parse


def _range(text: str) -> tuple[str, tuple[float, float]]:
    names = [f.name for f in dataclasses.fields(SamplingSpace)]
    m = re.fullmatch(r"\s*(\w+)\s*=\s*([^,]+),([^,]+)", text)
    if not m or m.group(1) not in names:
        raise argparse.ArgumentTypeError(f"--range: expected NAME=LOW,HIGH with NAME one of {', '.join(names)}, "
                                         f"got {text!r}")
    try:
        lo, hi = float(m.group(2)), float(m.group(3))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--range {m.group(1)}: LOW and HIGH must be numbers, got {text!r}") from None
    try:
        SamplingSpace(**{m.group(1): (lo, hi)})
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"--range {m.group(1)}: {exc}") from None
    return m.group(1), (lo, hi)


def _address(text: str) -> str:
    if not re.fullmatch(r"(tcp|tls|ucx|inproc)://[^\s:/]+(:\d{1,5})?", text):
        raise argparse.ArgumentTypeError(f"--address: expected a Dask scheduler address like "
                                         f"tcp://host:8786, got {text!r}")
    return text


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="brdct sweep", description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=_positive_int("--samples"), default=40, help="draws (default 40)")
    ap.add_argument("--jobs", type=_positive_int("--jobs"), default=os.cpu_count() or 1,
                    help="local worker processes (default: os.cpu_count())")
    ap.add_argument("--seed", type=int, default=0, help="sweep seed (default 0)")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output directory (default out/sweep)")
    ap.add_argument("--scenarios", type=_choices("--scenarios", SWEEP_SCENARIOS), default=SWEEP_SCENARIOS,
                    help="comma-separated, of tieup,upshift-validation (default both)")
    ap.add_argument("--variants", type=_choices("--variants", SWEEP_VARIANTS), default=SWEEP_VARIANTS,
                    help="comma-separated, of brdct,conventional (default both)")
    ap.add_argument("--range", type=_range, action="append", default=[], metavar="NAME=LOW,HIGH",
                    help="sampling range of one quantity (repeatable); defaults: "
                         + ", ".join(f"{f.name}={f.default[0]:g},{f.default[1]:g}"
                                     for f in dataclasses.fields(SamplingSpace)))
    where = ap.add_mutually_exclusive_group()
    where.add_argument("--address", type=_address, default=None,
                       help="Dask scheduler (tcp://host:port): run the tasks there instead of locally")
    where.add_argument("--cluster", choices=("local",), default=None,
                       help="local: start a dask.distributed.LocalCluster of --jobs worker processes on "
                            "127.0.0.1 (dashboard on 127.0.0.1) and run the tasks there")
    ap.add_argument("--connect-timeout", type=float, default=10.0, metavar="S",
                    help="seconds to wait for the --address scheduler (default 10)")
    ap.add_argument("--no-spread", action="store_true",
                    help="nominal bench in every run (no facing-mu spread, no spring/touch-point/lever "
                         "tolerances; plant_sim/variation.py); default: one spread draw per sample")
    return ap


def _show_cluster(cluster, client) -> None:
    """Where the Dask scheduler and its dashboard are (stderr)."""
    link = getattr(client, "dashboard_link", None) if client is not None else None
    sched = client.scheduler.address if client is not None and client.scheduler is not None else "?"
    n = len(client.scheduler_info().get("workers", {})) if client is not None else 0
    print(f"brdct sweep: Dask scheduler {sched}, {n} worker(s), dashboard "
          f"{link or 'disabled (needs bokeh>=3.1)'}", file=sys.stderr, flush=True)


def _progress_line(t0: float):
    def show(done: int, total: int, failed: int) -> None:
        el = time.monotonic() - t0
        eta = el / done * (total - done) if done else math.nan
        print(f"\rbrdct sweep: {done}/{total} runs, {failed} failed, {el:.0f} s elapsed, ETA {eta:.0f} s ",
              end="" if done < total else "\n", file=sys.stderr, flush=True)
    return show


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    out: Path = args.out
    problem = prepare_output_dir(out)
    if problem:
        print(f"brdct sweep: {problem}", file=sys.stderr)
        return 2
    if args.address is not None or args.cluster is not None:
        opt = f"--address {args.address}" if args.address else f"--cluster {args.cluster}"
        try:
            import dask.distributed  # noqa: F401  (checked before any run starts)
        except ImportError as exc:
            print(f"brdct sweep: {opt} needs the Python package 'distributed' "
                  f"(dask[distributed], the 'sweep' extra), not importable here ({exc})", file=sys.stderr)
            return 2
    space = SamplingSpace(**dict(args.range))
    draws = draw_samples(args.seed, args.samples, space)
    tasks = make_tasks(draws, args.scenarios, args.variants)
    if args.no_spread:
        for t in tasks:
            t["spread_seed"] = None
    where = (f"Dask scheduler {args.address}" if args.address else
             f"a Dask LocalCluster of {args.jobs} worker process(es)" if args.cluster else
             f"{args.jobs} local process(es)")
    plan = (f"brdct sweep: {len(tasks)} runs ({args.samples} samples x {len(args.scenarios)} scenario(s) x "
            f"{len(args.variants)} variant(s)) on {where}, seed {args.seed}")

    def on_cluster(cluster, client) -> None:   # printed once the scheduler answered
        print(plan, file=sys.stderr)
        _show_cluster(cluster, client)

    if args.address is None and args.cluster is None:
        print(plan, file=sys.stderr)
    t0 = time.monotonic()
    try:
        rows = run_tasks(tasks, args.jobs, args.address, _progress_line(t0), cluster=args.cluster,
                         on_cluster=on_cluster, connect_timeout_s=args.connect_timeout)
    except SweepError as exc:
        print(f"brdct sweep: {exc}", file=sys.stderr)
        return exc.exit_code
    wall = time.monotonic() - t0
    summary = summarise(rows)
    config = {"seed": args.seed, "samples": args.samples, "scenarios": list(args.scenarios),
              "variants": list(args.variants), "jobs": args.jobs, "address": args.address,
              "cluster": args.cluster,
              "space": dataclasses.asdict(space), "comfort_jerk_m_per_s3": COMFORT_JERK_M_PER_S3,
              "wall_time_s": wall, "sample_seeds": [d.seed for d in draws],
              "bench_spread": not args.no_spread}
    paths = write_outputs(out, config, rows, summary)
    print(format_summary(summary))
    failed = [r for r in rows if not r["success"]]
    if failed:
        reasons: dict = {}
        for r in failed:
            reasons[r["reason"]] = reasons.get(r["reason"], 0) + 1
        print(f"\n{len(failed)} of {len(rows)} runs did not complete the shift:", file=sys.stderr)
        for reason, n in sorted(reasons.items(), key=lambda kv: -kv[1]):
            print(f"  {n} x {reason}", file=sys.stderr)
    retried = sum(bool(r.get("worker_retries")) for r in rows)
    print(f"\n{len(rows)} runs in {wall:.0f} s: {len(rows) - len(failed)} completed the shift, "
          f"{len(failed)} failed, {retried} retried after their worker died; outputs: "
          + ", ".join(str(p) for p in paths.values()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
