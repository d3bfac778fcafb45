"""``brdct plant`` / ``python -m plant_sim``: run the bench process on a CAN bus."""
from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path

from brdct_common.outdir import prepare_output_dir
from brdct_common.paramfile import ParamError
from brdct_common.transport import BUS_KINDS, BusOpenError, open_bus

from .bench import Bench
from .params import VARIANT_FILES, load_bench_params
from .scenarios import SCENARIO_NAMES, PHASE_NAMES, TIEUP_PROTOCOLS, make_scenario


def _terminate(signum, frame):
    # SIGTERM ends the run like Ctrl-C: the loop's finally blocks flush every recording
    raise KeyboardInterrupt(f"signal {signum}")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="brdct plant", description=__doc__)
    ap.add_argument("--bus", default="auto", choices=BUS_KINDS, help="python-can interface (default auto)")
    ap.add_argument("--channel", default=None, help="bus channel (vcan0, can0, or a brdct_unix name)")
    ap.add_argument("--clock", default="lockstep", choices=("lockstep", "realtime"))
    ap.add_argument("--variant", default="brdct", choices=tuple(VARIANT_FILES))
    ap.add_argument("--params", default=None, help="bench parameter file (default: the variant's file)")
    ap.add_argument("--scenario", default="idle", choices=SCENARIO_NAMES)
    ap.add_argument("--mu-model-error", type=float, default=None,
                    help="relative mu error of the firmware's mu-based models (MuModelError), every "
                         "scenario (tie-up: on-coming model only, default -0.4)")
    ap.add_argument("--mu-physical-scale", "--mu-scale", dest="mu_physical_scale", type=float, default=1.0,
                    help="scale of the physical disk mu (the 'physical mu deviates' case)")
    ap.add_argument("--disturbance-observer", action="store_true")
    ap.add_argument("--disk-temp-c", type=float, default=None, metavar="T",
                    help="facing temperature of both clutches at the start [degC] (default: 80 for "
                         "upshift-validation and tieup, bench ambient otherwise)")
    ap.add_argument("--spread-seed", type=int, default=None, metavar="N",
                    help="seeded bench spread (facing mu per clutch, run conditioning, spring/touch-point/"
                         "lever tolerances; plant_sim/variation.py); default off: the nominal bench")
    ap.add_argument("--tieup-protocol", default="paper", choices=TIEUP_PROTOCOLS,
                    help="tie-up only: 'paper' (sec 3.4, default) or 'legacy' (mu error also in the "
                         "conventional off-going eq 34, torque-following ramp-down)")
    ap.add_argument("--fault", action="append", default=[], metavar="SPEC",
                    help="inject a fault: KIND[,trigger=time|launch|torque|inertia][,delay=S][,duration=S]"
                         "[,clutch=1|2][,value=X] (repeatable; kinds in docs/faults.md)")
    ap.add_argument("--out", default=None, help="output directory for recordings and summary")
    ap.add_argument("--record", default=None,
                    help="CAN log formats (blf, asc, log, mf4), comma separated; default blf,log "
                         "(mf4 costs 20-60 us of CPU per frame: brdct convert RUN --to mf4 afterwards)")
    ap.add_argument("--record-writer", default="process", choices=("process", "inline"),
                    help="where the CAN log writers run: 'process' (default: a writer process fed "
                         "over a pipe, off the plant's loop) or 'inline' (in the loop's idle work)")
    ap.add_argument("--max-seconds", type=float, default=None, help="stop after this simulated time")
    ap.add_argument("--peer-timeout", type=float, default=10.0,
                    help="lockstep: seconds without the firmware's answer before giving up (flushes logs)")
    ap.add_argument("--realtime-setup", action="store_true",
                    help="try SCHED_FIFO, CPU affinity, mlockall, frozen GC (reports what it could set)")
    ap.add_argument("--cpu", type=int, action="append", default=None, help="CPU for affinity (repeatable)")
    ap.add_argument("--quiet", action="store_true")
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from brdct_common.can_node import CanNode
    from brdct_common.recording import CanRecorder, RecordingBus
    from .process import PlantConfig, PlantProcess

    try:
        params = load_bench_params(args.params or VARIANT_FILES[args.variant])
    except ParamError as exc:
        print(f"brdct plant: {exc}", file=sys.stderr)
        return 2
    if args.spread_seed is not None:
        from .variation import with_spread
        try:
            params = with_spread(params, args.spread_seed)
        except ValueError as exc:
            print(f"brdct plant: --spread-seed: {exc}", file=sys.stderr)
            return 2
    if args.params and params.variant != args.variant:
        print(f"brdct plant: {args.params} is a {params.variant!r} bench but --variant is {args.variant!r}",
              file=sys.stderr)
        return 2
    try:
        scenario = make_scenario(args.scenario, mu_model_error=args.mu_model_error,
                                 mu_physical_scale=args.mu_physical_scale,
                                 disturbance_observer=args.disturbance_observer,
                                 tieup_protocol=args.tieup_protocol, disk_temp_c=args.disk_temp_c)
    except ValueError as exc:
        print(f"brdct plant: {exc}", file=sys.stderr)
        return 2
    events = []
    try:
        from .fault_injection import parse_fault_spec
        events = [parse_fault_spec(spec) for spec in args.fault]
    except ValueError as exc:
        print(f"brdct plant: {exc}", file=sys.stderr)
        return 2
    bench = Bench(params)
    try:
        for ev in events:
            ev.check(bench.pack)     # per-variant units and ranges (clutch_wear), up front
    except ValueError as exc:
        print(f"brdct plant: --fault: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else None
    if out is not None:
        problem = prepare_output_dir(out)
        if problem:
            print(f"brdct plant: {problem}", file=sys.stderr)
            return 2
    try:
        bus = open_bus(args.bus, args.channel)
    except BusOpenError as exc:
        print(f"brdct plant: {exc}", file=sys.stderr)
        return 3
    signal.signal(signal.SIGTERM, _terminate)
    node = CanNode(bus, "BENCH")
    if events:
        from brdct_common.bus_faults import BusFaultInjector
        from .fault_injection import FaultSchedule
        inj = BusFaultInjector("tx").attach(node) if any(e.kind.startswith("bus_") for e in events) else None
        scenario.fault_schedule = FaultSchedule(events, bus_plant=inj)
    node.virtual_time = True   # one time base (the loop clock) for every recorded frame
    max_ticks = int(args.max_seconds / params.integration.tick_s) if args.max_seconds else None
    proc = PlantProcess(bench, scenario, node,
                        PlantConfig(clock=args.clock, out_dir=out, max_ticks=max_ticks,
                                    lockstep_timeout_s=args.peer_timeout))

    if args.realtime_setup:
        from brdct_common.realtime import configure_realtime
        for line in configure_realtime(priority=45, cpus=args.cpu).lines():
            print(f"brdct plant: realtime: {line}", file=sys.stderr)

    # The CAN log is opened last, just before the loop: its time origin is then the wall-clock
    # time of simulated time 0, and a signal during start-up finds no half-made recording.
    recorder = None
    record = args.record if args.record is not None else "blf,log"
    if out is not None and record:
        formats = tuple(f.strip() for f in record.split(",") if f.strip())
        try:
            # one channel name for the bus; timestamps = wall-clock Unix time of sim time 0 + sim time
            recorder = CanRecorder(out, basename="can", formats=formats, time_offset_s=None,
                                   channel=str(getattr(bus, "channel", None) or args.channel or args.bus),
                                   writer=args.record_writer)
        except (ValueError, OSError, RuntimeError) as exc:
            print(f"brdct plant: --record {record}: {exc}", file=sys.stderr)
            node.close()
            return 2
        # at the node's bus interface: own frames Tx, lockstep frames included, received
        # frames at the loop's (simulated) time
        node.bus = RecordingBus(node.bus, recorder, clock=lambda: proc.bench.t)
        node.idle_work.append(recorder.write_pending)   # writes in the loop's slack, off the tick

    def progress(t, sc):
        if not args.quiet:
            fw = proc.fw
            ph = PHASE_NAMES[fw.phase] if fw.valid and fw.phase < len(PHASE_NAMES) else "-"
            print(f"PROGRESS t={t:.2f}s phase={ph} gear={fw.gear} w_c1={proc.bench.i1 * proc.bench.w_d:.1f}rad/s",
                  file=sys.stderr, flush=True)

    rc = 0
    try:
        summary = proc.run(progress)
        rc = 0 if summary["success"] else 1
    except KeyboardInterrupt as exc:
        summary = {"scenario": args.scenario, "success": False, "reason": f"interrupted ({exc})"}
        rc = 130
    finally:
        if recorder is not None:
            recorder.close()
        node.close()
    if not args.quiet:
        print(json.dumps({k: summary.get(k) for k in ("scenario", "success", "reason", "sim_time_s",
                                                      "speed_vs_realtime")}, default=str), file=sys.stderr)
    if out is not None and rc == 130:
        (out / "plant_summary.json").write_text(json.dumps(summary, indent=2, default=str))
    return rc


if __name__ == "__main__":
    sys.exit(main())
