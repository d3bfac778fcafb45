"""``brdct envelope``: the robustness envelope of the shift control, measured on the bench.

A full grid (not a Monte-Carlo, that is ``brdct sweep``) of

- ``mu_model_error`` [-]: relative error of the firmware's mu-based models, sent as
  BENCH_SCENARIO_CTRL.MuModelError (the firmware applies it to both clutches' own mu-based
  models: eq 34 inverse and table, the position loops' load feed-forward, the modelled torque of
  the torque-balance release estimate; the BR-DCT's eq 15 is mu-free and ignores it);
- ``mu_scale`` [-]: factor on the bench's physical facing mu of both clutches (plant side,
  FacingFriction.scale);
- ``disk_temp_c`` [degC]: facing temperature of both clutches at the start (mu fades with it);

per bench variant and per shift scenario (``upshift-validation``: up-shift 1->2, ``downshift``:
power-on down-shift 2->1), every cell one lockstep run of plant and firmware in one process
(tools.run.inprocess.InProcessBench), on whatever firmware is checked out. Per cell: whether the
shift completed; if not, whether the firmware ended in FAULT_SAFE and why (fault code name and
the phase machine's abort reason); the max vehicle jerk and the peak negative clutch torque
over the shift window (shift request to the end of the run); the shift time; the physical
facing mu the bench had at the shift start.

``--learned-shifts N`` measures the shift a TCU makes once it has learned the hardware: each
cell first runs the same scenario N times, each run starting from the mu adaptation the last one
ended with (the adaptation document, as the persisted adaptation file carries it across a
restart, firmware_py/mu_adaptation.py), and the row is the (N+1)-th run, with the factors it
started from (``mu_factor_start``). N = 0 (the default) is a TCU fresh from its calibration.

Outputs in ``--out``: ``envelope.csv`` (one row per cell), ``envelope.json`` (configuration and
rows), ``envelope_<temp>C.png`` (heat maps of completion, max jerk, peak negative torque, one
row of panels per scenario x variant, one file per disk temperature), and the table on stdout.

The cells run through the sweep's local runner (tools.analysis.local_pool.run_local: spawned
processes, a dead worker becomes a failed cell) with the envelope's own cell function: the
sweep's ``run_task`` records and analyses a tie-up per sample, the envelope needs other figures
and no recording.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from brdct_common.outdir import prepare_output_dir
from tools.analysis.sweep import _choices   # the same comma-list parser as brdct sweep

ENVELOPE_SCENARIOS = ("upshift-validation", "downshift")
ENVELOPE_VARIANTS = ("brdct", "conventional")
DEFAULT_OUT = Path("out") / "envelope"
MAX_TICKS = 40000                 # 20 s of simulated time, far above any shift
COMFORT_JERK_M_PER_S3 = 18.0      # Gillespie (paper [36]); the same as experiments.COMFORT_JERK_M_PER_S3


@dataclass(frozen=True)
class Grid:
    mu_model_error: tuple[float, ...]
    mu_scale: tuple[float, ...]
    disk_temp_c: tuple[float, ...]

    def cells(self):
        return [(e, s, t) for t in self.disk_temp_c for s in self.mu_scale for e in self.mu_model_error]


# Coarse: the corners (-0.4 / +0.4, disk 40 / 160 degC) and the mu scales that reach the
# paper's design range mu = 0.3-0.5 from the bench's ~0.35 (0.85, 1.45) plus one below it (0.7).
COARSE = Grid((-0.4, 0.0, 0.4), (0.7, 0.85, 1.0, 1.45), (40.0, 160.0))
FINE = Grid(tuple(round(-0.4 + 0.1 * k, 2) for k in range(9)),
            (0.6, 0.7, 0.85, 1.0, 1.2, 1.45, 1.6), (40.0, 80.0, 120.0, 160.0))


def _fault_names() -> dict:
    from firmware_py import fault_monitor
    return {v: k for k, v in vars(fault_monitor).items()
            if (k.startswith("FAULT_") or k.startswith("WARN_")) and isinstance(v, int) and k != "FAULT_NONE"}


def run_cell(task: dict) -> dict:
    """One grid cell in lockstep, in this process; returns its row. Never raises for a failed
    run (``completed`` False, ``reason`` says why). Module level: spawn workers pickle it."""
    return run_cell_from(task, None)[0]


def run_cell_from(task: dict, start_doc) -> tuple[dict, dict | None]:
    """:func:`run_cell` from the mu adaptation document ``start_doc`` (None: the calibration's
    factors), as a TCU restarted with that persisted adaptation file would start; returns the row
    and the adaptation document the run ended with (None if the run broke before it)."""
    from firmware_py.phases import AbortReason
    from tools.analysis.experiments import peak_jerk, vehicle_jerk

    row = dict(task)
    learned = int(task.get("learned_shifts", 0))
    row.update(learned_shifts=learned, mu_factor_start=None, completed=False, fault_safe=False,
               fault_code=0, fault_name="", abort_reason="",
               reason="", max_jerk_m_per_s3=None, max_jerk_t_s=None, peak_negative_torque_Nm=None,
               shift_time_s=None,
               mu_phys_shift_start=None, sim_time_s=None)
    t0 = time.perf_counter()
    end_doc = None
    try:
        doc = start_doc
        for _ in range(learned):
            doc = _learning_run(task, doc)
        b = _cell_bench(task, doc)
        try:
            ad = b.app.control.mu_adapt
            row["mu_factor_start"] = [ad.k1, ad.k2]
            n = MAX_TICKS
            t = np.empty(n)
            w_v = np.empty(n)
            tc1 = np.empty(n)
            tc2 = np.empty(n)
            plant = b.plant.bench
            sc = b.plant.scenario
            k = 0
            mu_start = None
            while k < n and b.step():
                t[k] = plant.t
                w_v[k] = plant.w_v
                tc1[k] = plant.T_c1
                tc2[k] = plant.T_c2
                k += 1
                if mu_start is None and not math.isnan(sc.t_shift_start):
                    # the facing mu the on-coming clutch meets at the shift start (slip 10 rad/s,
                    # its present surface temperature and normal force)
                    on = 2 if task["scenario"] != "downshift" else 1
                    fr = plant.friction2 if on == 2 else plant.friction1
                    mu_start = fr.kinetic(10.0, plant.temp2 if on == 2 else plant.temp1,
                                          plant.N2 if on == 2 else plant.N1)
            summary = b.plant.finish(b.tick, None, 0.0)
            pout = b.app.state.pout
            code = int(b.plant.fw.fault_code) if b.plant.fw.valid else 0
            abort = int(pout.last_abort_reason)
            end_doc = ad.document()
        finally:
            b.close()
        row["completed"] = bool(summary["success"])
        row["reason"] = summary["reason"]
        row["sim_time_s"] = float(summary["sim_time_s"])
        row["fault_safe"] = "FAULT_SAFE" in summary["reason"]
        if row["fault_safe"]:
            row["fault_code"] = code
            row["fault_name"] = _fault_names().get(code, f"code {code}")
            row["abort_reason"] = AbortReason(abort).name if abort in AbortReason._value2member_map_ else str(abort)
        row["mu_phys_shift_start"] = mu_start
        ts, te = sc.t_shift_start, sc.t_shift_end
        if not math.isnan(ts):
            i0 = int(np.searchsorted(t[:k], ts))
            if k - i0 > 10:
                _, jerk = vehicle_jerk(t[:k], w_v[:k], plant.params.drivetrain.wheel_radius)
                peak, i_peak = peak_jerk(t[:k], jerk, i0)
                row["max_jerk_m_per_s3"] = peak
                row["max_jerk_t_s"] = float(t[i_peak])
                neg = min(float(tc1[i0:k].min()), float(tc2[i0:k].min()), 0.0)
                row["peak_negative_torque_Nm"] = 0.0 - neg if neg < 0.0 else 0.0
            if not math.isnan(te):
                row["shift_time_s"] = te - ts
    except Exception as exc:  # a broken cell is a result of the envelope, not its end
        row["reason"] = f"{type(exc).__name__}: {exc}"
    row["wall_s"] = time.perf_counter() - t0
    return row, end_doc


def _cell_bench(task: dict, doc):
    """The cell's in-process bench, starting from adaptation document ``doc`` (None: the
    calibration's factors)."""
    from tools.run.inprocess import InProcessBench
    b = InProcessBench(task["scenario"], variant=task["variant"], mu_model_error=task["mu_model_error"],
                       mu_physical_scale=task["mu_scale"], disk_temp_c=task["disk_temp_c"],
                       clutch2_mu_rel=task.get("clutch2_mu_rel", 1.0))
    if doc is not None:
        try:
            b.app.control.mu_adapt.load_document(doc, "envelope learning run")
        except BaseException:
            b.close()
            raise
    return b


def _learning_run(task: dict, doc) -> dict:
    """One run of the cell's scenario from adaptation document ``doc`` (None: the calibration);
    returns the adaptation document it ends with (``--learned-shifts``)."""
    b = _cell_bench(task, doc)
    try:
        k = 0
        while k < MAX_TICKS and b.step():
            k += 1
        return b.app.control.mu_adapt.document()
    finally:
        b.close()


def make_tasks(grid: Grid, scenarios, variants, learned_shifts: int = 0,
               clutch2_mu_rel: float = 1.0) -> list[dict]:
    return [{"scenario": sc, "variant": v, "mu_model_error": e, "mu_scale": s, "disk_temp_c": tc,
             "learned_shifts": learned_shifts, "clutch2_mu_rel": clutch2_mu_rel}
            for sc in scenarios for v in variants for (e, s, tc) in grid.cells()]


def _failed_cell(task: dict, exc: BaseException) -> dict:
    """The row of a cell whose worker process died (its run never returned)."""
    row = dict(task)
    row.update({c: None for c in CSV_COLUMNS if c not in task})
    row.update(completed=False, fault_safe=False,
               reason=f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}")
    return row


def run_tasks(tasks: list[dict], jobs: int, progress=None) -> list[dict]:
    """Rows in task order; ``jobs`` spawned local processes (1: in this process)."""
    from tools.analysis.local_pool import run_local
    rows: list = [None] * len(tasks)

    def done(i, row):
        rows[i] = row
        if progress is not None:
            progress(sum(r is not None for r in rows), len(tasks), sum(1 for r in rows if r and not r["completed"]))

    run_local(run_cell, tasks, jobs, done, _failed_cell)
    return rows


# ------------------------------------------------------------------------------------------
# outputs
CSV_COLUMNS = ("scenario", "variant", "mu_model_error", "mu_scale", "clutch2_mu_rel", "disk_temp_c", "learned_shifts",
               "mu_factor_start", "mu_phys_shift_start",
               "completed", "fault_safe", "fault_code", "fault_name", "abort_reason", "reason",
               "max_jerk_m_per_s3", "max_jerk_t_s", "peak_negative_torque_Nm", "shift_time_s", "sim_time_s",
               "wall_s")


def _cell_text(r: dict) -> str:
    if r["completed"]:
        j, p = r["max_jerk_m_per_s3"], r["peak_negative_torque_Nm"]
        return f"ok {j:.1f}/{p:.1f}" if j is not None and p is not None else "ok"
    if r["fault_safe"]:
        return f"FS {r['fault_code']}"
    return "FAIL"


def format_table(rows: list[dict]) -> str:
    """Per scenario x variant x disk temperature: rows mu scale, columns mu model error; a cell
    is 'ok J/T' (completed; max jerk m/s^3 / peak negative clutch torque Nm), 'FS c' (FAULT_SAFE
    with fault code c) or 'FAIL' (time limit without a fault); then the reasons of every cell
    that did not complete."""
    out = []
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["scenario"], r["variant"], r["disk_temp_c"]), []).append(r)
    for (sc, v, tc), rs in groups.items():
        errs = sorted({r["mu_model_error"] for r in rs})
        scales = sorted({r["mu_scale"] for r in rs})
        by = {(r["mu_model_error"], r["mu_scale"]): r for r in rs}
        out.append(f"\n{sc} [{v}], disk {tc:g} degC  (cells: ok max-jerk/peak-neg-torque, FS = FAULT_SAFE code)")
        head = ["mu scale (mu at shift)"] + [f"err {e:+.2f}" for e in errs]
        body = []
        for s in scales:
            mus = [by[(e, s)]["mu_phys_shift_start"] for e in errs if (e, s) in by and by[(e, s)]["mu_phys_shift_start"]]
            label = f"{s:g}" + (f" ({np.median(mus):.3f})" if mus else "")
            body.append([label] + [_cell_text(by[(e, s)]) if (e, s) in by else "-" for e in errs])
        widths = [max(len(h), *(len(b[i]) for b in body)) for i, h in enumerate(head)]
        out.append("  ".join(h.ljust(w) for h, w in zip(head, widths)))
        out.extend("  ".join(c.ljust(w) for c, w in zip(b, widths)) for b in body)
    bad = [r for r in rows if not r["completed"]]
    if bad:
        out.append(f"\n{len(bad)} of {len(rows)} cells did not complete:")
        for r in bad:
            why = (f"FAULT_SAFE {r['fault_name']} (code {r['fault_code']}), abort {r['abort_reason']}"
                   if r["fault_safe"] else r["reason"])
            out.append(f"  {r['scenario']} [{r['variant']}] err {r['mu_model_error']:+.2f} scale "
                       f"{r['mu_scale']:g} disk {r['disk_temp_c']:g} degC: {why}")
    else:
        out.append(f"\nall {len(rows)} cells completed")
    return "\n".join(out)


def write_csv(rows, path: Path) -> None:
    with open(path, "w", newline="", encoding="ascii") as f:
        w = csv.DictWriter(f, CSV_COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else
                            "/".join(f"{x:.4f}" for x in r[k]) if isinstance(r[k], (list, tuple)) else r[k])
                        for k in CSV_COLUMNS})


def plot_heatmaps(rows, disk_temp_c: float, path: Path) -> None:
    """One row of panels per scenario x variant: completion (green/red, FAULT_SAFE code written
    in the cell), max jerk (comfort limit marked in the colour bar), peak negative torque."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rs = [r for r in rows if r["disk_temp_c"] == disk_temp_c]
    groups = list(dict.fromkeys((r["scenario"], r["variant"]) for r in rs))
    errs = sorted({r["mu_model_error"] for r in rs})
    scales = sorted({r["mu_scale"] for r in rs})
    fig, axes = plt.subplots(len(groups), 3, figsize=(13, 2.9 * len(groups) + 0.6), squeeze=False)
    for gi, (sc, v) in enumerate(groups):
        by = {(r["mu_model_error"], r["mu_scale"]): r for r in rs if r["scenario"] == sc and r["variant"] == v}
        for j, (key, title, cmap) in enumerate((("completed", "completed", "RdYlGn"),
                                                ("max_jerk_m_per_s3", "max jerk [m/s^3]", "viridis"),
                                                ("peak_negative_torque_Nm", "peak negative clutch torque [Nm]",
                                                 "magma"))):
            z = np.full((len(scales), len(errs)), np.nan)
            for (e, s), r in by.items():
                val = r[key]
                if key != "completed" and not r["completed"]:
                    val = None                     # a failed shift measured something else
                z[scales.index(s), errs.index(e)] = np.nan if val is None else float(val)
            ax = axes[gi][j]
            im = ax.imshow(z, origin="lower", aspect="auto", cmap=cmap,
                           vmin=0.0 if key == "completed" else None, vmax=1.0 if key == "completed" else None)
            ax.set_xticks(range(len(errs)), [f"{e:+.1f}" for e in errs], fontsize=7)
            ax.set_yticks(range(len(scales)), [f"{s:g}" for s in scales], fontsize=7)
            ax.set_xlabel("firmware mu model error [-]", fontsize=8)
            ax.set_ylabel("bench mu scale [-]", fontsize=8)
            ax.set_title(f"{sc} [{v}]: {title}", fontsize=8)
            for (e, s), r in by.items():
                txt = ("ok" if r["completed"] else (f"FS{r['fault_code']}" if r["fault_safe"] else "fail")) \
                    if key == "completed" else ("" if r[key] is None or not r["completed"] else f"{r[key]:.1f}")
                if txt:
                    ax.text(errs.index(e), scales.index(s), txt, ha="center", va="center", fontsize=6, color="k",
                            bbox={"facecolor": "white", "alpha": 0.6, "lw": 0, "pad": 1})
            if key != "completed":
                cb = fig.colorbar(im, ax=ax, fraction=0.046)
                if key == "max_jerk_m_per_s3":
                    cb.ax.axhline(COMFORT_JERK_M_PER_S3, color="r", lw=1)
    fig.suptitle(f"brdct envelope, disk {disk_temp_c:g} degC at the start (FS = FAULT_SAFE, fault code)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _json_safe(x):
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def write_outputs(out: Path, config: dict, rows: list[dict]) -> dict:
    paths = {"csv": out / "envelope.csv", "json": out / "envelope.json"}
    write_csv(rows, paths["csv"])
    paths["json"].write_text(json.dumps(_json_safe({"config": config, "rows": rows}), indent=1))
    for tc in sorted({r["disk_temp_c"] for r in rows}):
        paths[f"png_{tc:g}"] = out / f"envelope_{tc:g}C.png"
        plot_heatmaps(rows, tc, paths[f"png_{tc:g}"])
    return paths


# ------------------------------------------------------------------------------------------
# command line
class _Parser(argparse.ArgumentParser):
    def error(self, message):              # one line, exit 2
        print(f"brdct envelope: {message}", file=sys.stderr)
        raise SystemExit(2)


def _floats(name: str, lo: float, hi: float):
    def parse(text: str) -> tuple[float, ...]:
        try:
            xs = tuple(float(x) for x in text.split(",") if x.strip())
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}: comma-separated numbers expected, got {text!r}") from None
        bad = [x for x in xs if not (math.isfinite(x) and lo <= x <= hi)]
        if not xs or bad:
            raise argparse.ArgumentTypeError(f"{name}: values must lie in {lo:g}..{hi:g}, got {text!r}")
        return tuple(dict.fromkeys(xs))
    return parse


def _jobs(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"--jobs must be a positive integer, got {text!r}")
    return n


def _learned(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = -1
    if not 0 <= n <= 20:
        raise argparse.ArgumentTypeError(f"--learned-shifts must be an integer 0..20, got {text!r}")
    return n


def _rel(text: str) -> float:
    from plant_sim.scenarios import CLUTCH2_MU_REL_RANGE
    lo, hi = CLUTCH2_MU_REL_RANGE
    try:
        r = float(text)
    except ValueError:
        r = math.nan
    if not (math.isfinite(r) and lo <= r <= hi):
        raise argparse.ArgumentTypeError(f"--clutch2-mu-rel must be a number {lo:g}..{hi:g}, got {text!r}")
    return r


def build_parser() -> argparse.ArgumentParser:
    from plant_sim.scenarios import DISK_TEMP_RANGE_C, MU_MODEL_ERROR_RANGE, MU_SCALE_RANGE
    ap = _Parser(prog="brdct envelope", description=__doc__.split("\n\n")[0])
    ap.add_argument("--fine", action="store_true",
                    help=f"fine grid ({len(FINE.mu_model_error)} x {len(FINE.mu_scale)} x {len(FINE.disk_temp_c)} "
                         f"per scenario and variant) instead of the coarse default "
                         f"({len(COARSE.mu_model_error)} x {len(COARSE.mu_scale)} x {len(COARSE.disk_temp_c)})")
    ap.add_argument("--mu-model-error", type=_floats("--mu-model-error", *MU_MODEL_ERROR_RANGE), default=None,
                    metavar="E,E,..", help="override the grid's mu model errors")
    ap.add_argument("--mu-scale", type=_floats("--mu-scale", *MU_SCALE_RANGE), default=None,
                    metavar="S,S,..", help="override the grid's bench mu scales")
    ap.add_argument("--disk-temp-c", type=_floats("--disk-temp-c", *DISK_TEMP_RANGE_C), default=None,
                    metavar="T,T,..", help="override the grid's disk start temperatures [degC]")
    ap.add_argument("--scenarios", type=_choices("--scenarios", ENVELOPE_SCENARIOS), default=ENVELOPE_SCENARIOS)
    ap.add_argument("--variants", type=_choices("--variants", ENVELOPE_VARIANTS), default=ENVELOPE_VARIANTS)
    ap.add_argument("--jobs", type=_jobs, default=min(2, os.cpu_count() or 1),
                    help="local worker processes (default min(2, cpus))")
    ap.add_argument("--learned-shifts", type=_learned, default=0, metavar="N",
                    help="measure each cell after N runs of it that carry the mu adaptation forward "
                         "(a TCU that has learned the hardware; default 0: fresh from the calibration)")
    ap.add_argument("--clutch2-mu-rel", type=_rel, default=1.0, metavar="R",
                    help="clutch 2's facing mu over clutch 1's in every cell (facings that differ; "
                         "default 1: alike, as the mu scale sets both)")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output directory (default out/envelope)")
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    problem = prepare_output_dir(args.out)
    if problem:
        print(f"brdct envelope: {problem}", file=sys.stderr)
        return 2
    base = FINE if args.fine else COARSE
    grid = Grid(args.mu_model_error or base.mu_model_error, args.mu_scale or base.mu_scale,
                args.disk_temp_c or base.disk_temp_c)
    tasks = make_tasks(grid, args.scenarios, args.variants, args.learned_shifts, args.clutch2_mu_rel)
    learn = f", each after {args.learned_shifts} learning run(s)" if args.learned_shifts else ""
    print(f"brdct envelope: {len(tasks)} runs on {args.jobs} process(es){learn}", file=sys.stderr)
    t0 = time.monotonic()

    def progress(done, total, failed):
        print(f"\rbrdct envelope: {done}/{total} runs, {failed} not completed, {time.monotonic() - t0:.0f} s ",
              end="" if done < total else "\n", file=sys.stderr, flush=True)

    from brdct_common.provenance import run_provenance
    try:
        prov = run_provenance()    # at the start: the code the workers load
    except Exception as exc:       # provenance is a record, not a precondition
        prov = {"error": f"{type(exc).__name__}: {exc}"}
    rows = run_tasks(tasks, args.jobs, progress)
    wall = time.monotonic() - t0
    config = {"grid": {"mu_model_error": grid.mu_model_error, "mu_scale": grid.mu_scale,
                       "disk_temp_c": grid.disk_temp_c}, "scenarios": list(args.scenarios),
              "variants": list(args.variants), "learned_shifts": args.learned_shifts,
              "clutch2_mu_rel": args.clutch2_mu_rel,
              "jobs": args.jobs, "wall_time_s": wall,
              "comfort_jerk_m_per_s3": COMFORT_JERK_M_PER_S3, "provenance": prov}
    paths = write_outputs(args.out, config, rows)
    print(format_table(rows))
    print(f"\n{len(rows)} runs in {wall:.0f} s; outputs: " + ", ".join(str(p) for p in paths.values()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
