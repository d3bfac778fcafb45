"""``brdct bench SCENARIO``: start plant and firmware as two OS processes on one CAN bus, show
progress, stop both cleanly (success, failure, Ctrl-C), leave recordings and result.json; then
analyse the run (tools.analysis.experiments) and write its report (tools.analysis.report).

The runner is tools.run.launcher (``run_bench``, ``resolve_bus``); this module is the command
on top of it, so the runner never imports the analysis.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from brdct_common.outdir import prepare_output_dir
from brdct_common.transport import BUS_KINDS
from tools.run.launcher import SCENARIOS as _RUNNER_SCENARIOS
from tools.run.launcher import resolve_bus, run_bench

# the runner's list plus the issue-11 scenarios (run_bench passes any plant scenario name on)
SCENARIOS = _RUNNER_SCENARIOS + tuple(n for n in ("downshift", "launch", "creep", "hill-start")
                                      if n not in _RUNNER_SCENARIOS)
DRIVE_AWAY = ("launch", "creep", "hill-start")


def drive_away_analysis(out: Path, result: dict, variant: str) -> dict:
    """The drive-away figures (tools.analysis.drive_away) of a run directory; {"error": ...}
    naming the file if the recording cannot be read."""
    try:
        from plant_sim.params import load_bench_params, load_variant
        from tools.analysis.drive_away import analyse_drive_away
        from tools.analysis.experiments import load_run
        src = result.get("plant", {}).get("params_source")
        params = load_bench_params(src) if src else load_variant(variant)
        run = load_run(out)
        t_pedal = result.get("plant", {}).get("shift_start_s")
        return analyse_drive_away(run.truth, params.drivetrain.wheel_radius,
                                  float("nan") if t_pedal is None else float(t_pedal))
    except (OSError, ValueError, KeyError) as exc:
        return {"error": f"{type(exc).__name__}: {exc}"}


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="brdct bench", description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario", help=f"one of: {', '.join(SCENARIOS)}")
    ap.add_argument("--bus", default="auto", choices=BUS_KINDS)
    ap.add_argument("--channel", default=None)
    ap.add_argument("--clock", default="lockstep", choices=("lockstep", "realtime"))
    ap.add_argument("--variant", default="brdct", choices=("brdct", "conventional"))
    ap.add_argument("--out", default=None, help="output directory (default out/<scenario>-<variant>)")
    ap.add_argument("--params", default=None, help="bench parameter file (default: the variant's)")
    ap.add_argument("--calibration", default=None, help="firmware calibration file (default: the variant's)")
    ap.add_argument("--fault", action="append", default=[], metavar="SPEC",
                    help="fault injected by the plant: KIND[,trigger=..][,delay=S][,duration=S][,clutch=N][,value=X]")
    ap.add_argument("--mu-model-error", type=float, default=None, metavar="E",
                    help="relative error of the firmware's mu-based models (BENCH_SCENARIO_CTRL.MuModelError, "
                         "DBC range -0.9..0.9), every scenario; in the tie-up the on-coming clutch's "
                         "model only (default -0.4, sec 3.4), elsewhere default 0")
    ap.add_argument("--mu-scale", type=float, default=None, metavar="X",
                    help="factor on the bench's physical facing mu of both clutches (0.1..3.0), every "
                         "scenario (default 1)")
    ap.add_argument("--tieup-protocol", default="paper", choices=("paper", "legacy"),
                    help="tie-up only: 'paper' (sec 3.4, default) or 'legacy' (error also in the "
                         "conventional off-going eq 34, torque-following ramp-down; comparison only)")
    ap.add_argument("--disk-temp-c", type=float, default=None, metavar="T",
                    help="facing temperature of both clutches at the start [degC] (default: 80 for "
                         "upshift-validation and tieup, the bench ambient otherwise)")
    ap.add_argument("--adaptation-file", default=None, metavar="PATH",
                    help="the firmware's persisted mu adaptation (JSON): loaded at start-up if it "
                         "exists (a corrupt file: the calibration's factors, the file kept as "
                         "PATH.rejected), written at the end; carries what one run learned into the next")
    ap.add_argument("--no-report", action="store_true", help="skip the report after the run")
    ap.add_argument("--quiet", action="store_true")
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.scenario not in SCENARIOS:
        print(f"brdct bench: unknown scenario {args.scenario!r}; known: {', '.join(SCENARIOS)}", file=sys.stderr)
        return 2
    if args.scenario != "tieup" and args.tieup_protocol != "paper":
        print(f"brdct bench: --tieup-protocol values other than 'paper' apply to scenario 'tieup' only, "
              f"not {args.scenario!r}",
              file=sys.stderr)
        return 2
    # the plant's own scenario rules (MuModelError's DBC range, the physical mu scale, the start
    # temperature range, ...), checked before two processes start
    from plant_sim.scenarios import make_scenario
    try:
        make_scenario(args.scenario, disk_temp_c=args.disk_temp_c, mu_model_error=args.mu_model_error,
                      mu_physical_scale=1.0 if args.mu_scale is None else args.mu_scale,
                      tieup_protocol=args.tieup_protocol)
    except ValueError as exc:
        print(f"brdct bench: {exc}", file=sys.stderr)
        return 2
    adaptation = None
    if args.adaptation_file:
        adaptation = Path(args.adaptation_file).resolve()
        if not adaptation.parent.is_dir():
            print(f"brdct bench: --adaptation-file {args.adaptation_file}: directory "
                  f"{adaptation.parent} does not exist (the firmware writes the file at the end)",
                  file=sys.stderr)
            return 2
        if adaptation.is_dir():
            print(f"brdct bench: --adaptation-file {args.adaptation_file}: is a directory, not a file",
                  file=sys.stderr)
            return 2
    out = Path(args.out or f"out/{args.scenario}-{args.variant}")
    problem = prepare_output_dir(out)
    if problem:
        print(f"brdct bench: {problem}", file=sys.stderr)
        return 2
    # check what can be checked before starting two processes: parameter files and the bus
    from brdct_common.paramfile import ParamError
    try:
        if args.params:
            from plant_sim.params import load_bench_params
            bp = load_bench_params(args.params)
            if bp.variant != args.variant:
                raise ParamError(f"{args.params}: a {bp.variant!r} bench, but --variant is {args.variant!r}")
        if args.calibration:
            from firmware_py.calibration import load_calibration
            load_calibration(args.calibration)
    except ParamError as exc:
        print(f"brdct bench: {exc}", file=sys.stderr)
        return 2
    iface, ch = resolve_bus(args.bus, args.channel)
    from brdct_common.transport import BusOpenError, open_bus
    try:
        open_bus(iface, ch).shutdown()
    except BusOpenError as exc:
        print(f"brdct bench: {exc}", file=sys.stderr)
        return 3
    from plant_sim.fault_injection import parse_fault_spec
    try:
        for spec in args.fault:
            parse_fault_spec(spec)
    except ValueError as exc:
        print(f"brdct bench: {exc}", file=sys.stderr)
        return 2
    extra_p = (["--params", args.params] if args.params else []) + [a for f in args.fault for a in ("--fault", f)]
    if args.scenario == "tieup":
        extra_p += ["--tieup-protocol", args.tieup_protocol]
    if args.mu_model_error is not None:
        extra_p += ["--mu-model-error", repr(args.mu_model_error)]
    if args.mu_scale is not None:
        extra_p += ["--mu-physical-scale", repr(args.mu_scale)]
    if args.disk_temp_c is not None:
        extra_p += ["--disk-temp-c", repr(args.disk_temp_c)]
    extra_f = ["--calibration", args.calibration] if args.calibration else []
    if adaptation is not None:
        extra_f += ["--adaptation-file", str(adaptation)]
    result = run_bench(args.scenario, out, bus=iface, channel=ch, clock=args.clock,
                       variant=args.variant, quiet=args.quiet, extra_plant=extra_p, extra_firmware=extra_f)
    try:
        from tools.analysis.experiments import analyse_run
        analysis = analyse_run(out, result)
        if args.scenario in DRIVE_AWAY:
            analysis.update(drive_away_analysis(out, result, args.variant))
        result["analysis"] = analysis
        (out / "result.json").write_text(json.dumps(result, indent=2, default=str))
    except ImportError:
        pass
    if not args.no_report:
        try:
            from tools.analysis.report import write_report
            path = write_report(out)
            print(f"report: {path}", file=sys.stderr)
        except ImportError:
            pass
    status = "ok" if result["success"] else "FAILED"
    plant = result.get("plant", {})
    print(f"{args.scenario} [{args.variant}, {result['bus']}:{result['channel']}, {args.clock}]: {status}"
          f" - {plant.get('reason', 'no plant summary')}; output in {out}", file=sys.stderr)
    if not result["success"]:
        for line in result["plant_stderr_tail"][-5:] + result["firmware_stderr_tail"][-5:]:
            print(f"  | {line}", file=sys.stderr)
    return 0 if result["success"] else 1


if __name__ == "__main__":
    sys.exit(main())
