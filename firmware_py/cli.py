"""``brdct firmware`` / ``python -m firmware_py``: run the TCU firmware on a CAN bus."""
from __future__ import annotations

import argparse
import json
import shutil
import signal
import sys
from pathlib import Path

from brdct_common.paramfile import ParamError
from brdct_common.transport import BUS_KINDS, BusOpenError, open_bus

REPO = Path(__file__).resolve().parents[1]
DEFAULT_STRATEGY = REPO / "params" / "firmware_strategy.toml"


def _terminate(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="brdct firmware", description=__doc__)
    ap.add_argument("--bus", default="auto", choices=BUS_KINDS)
    ap.add_argument("--channel", default=None)
    ap.add_argument("--clock", default="lockstep", choices=("lockstep", "realtime"))
    ap.add_argument("--variant", default="brdct", choices=("brdct", "conventional"))
    ap.add_argument("--calibration", default=None, help="firmware calibration file (default per variant)")
    ap.add_argument("--strategy", default=str(DEFAULT_STRATEGY), help="shift strategy file")
    ap.add_argument("--coefficients", default=None, help="generated H-inf coefficients (JSON)")
    ap.add_argument("--out", default=None, help="directory for signals, events and summary")
    ap.add_argument("--adaptation-file", default=None,
                    help="persisted mu adaptation (JSON): loaded at start-up (validated; a corrupt "
                         "file falls back to the calibration), written at the end of the run")
    ap.add_argument("--peer-timeout", type=float, default=10.0,
                    help="lockstep: seconds without the plant's tick before giving up (flushes logs)")
    ap.add_argument("--realtime-setup", action="store_true",
                    help="try SCHED_FIFO, CPU affinity, mlockall, frozen GC (reports what it could set)")
    ap.add_argument("--cpu", type=int, action="append", default=None, help="CPU for affinity (repeatable)")
    ap.add_argument("--priority", type=int, default=50)
    ap.add_argument("--dtc-file", default=None,
                    help="UDS DTC memory kept across restarts (default: in RAM only); docs/diagnostics.md")
    ap.add_argument("--security", default=None,
                    help="SecurityAccess configuration (TOML, outside the repo; default $BRDCT_SECURITY_CONFIG, "
                         "else the documented development key)")
    ap.add_argument("--xcp", action="store_true",
                    help="run the XCP-on-CAN slave on a second channel (docs/xcp.md)")
    ap.add_argument("--xcp-bus", default=None, choices=BUS_KINDS,
                    help="bus kind of the XCP channel (default: the kind of --bus)")
    ap.add_argument("--xcp-channel", default=None,
                    help="XCP channel (default: vcan0 -> vcan1, can0 -> can1, brdct_unix NAME -> NAME-xcp)")
    return ap


def _open_xcp_bus(args, control_bus):
    """The second channel for XCP (docs/can_contract.md: XCP is not on the control bus)."""
    from brdct_common.transport import second_channel
    kind = args.xcp_bus or ("socketcan" if type(control_bus).__name__ == "SocketcanBus" else
                            "brdct_unix" if type(control_bus).__name__ == "UnixSocketBus" else args.bus)
    channel = args.xcp_channel or second_channel(kind, getattr(control_bus, "channel", None) or args.channel)
    kw = {}
    if kind == "brdct_unix":
        # real time: a master that does not read loses DAQ frames (counted), the tick never
        # waits for it; lockstep: it slows the simulation instead of losing samples
        kw["send_timeout"] = 0.0 if args.clock == "realtime" else 1.0
    return open_bus(kind, channel, fd=False, **kw), kind, channel


def build_application(variant: str, node, calibration=None, strategy=None, coefficients=None):
    """Load calibration, strategy and H-inf coefficients and build the application (start-up)."""
    from .application import TcuApplication
    from .calibration import default_calibration_path, load_calibration
    from .shift_controller import load_hinf_coefficients
    from .strategy import load_strategy
    cal = load_calibration(calibration or default_calibration_path(variant))
    if cal.variant != variant:
        raise ParamError(f"{cal.source}: calibration is for variant {cal.variant!r}, not {variant!r}")
    strat = load_strategy(strategy or DEFAULT_STRATEGY)
    coeffs = load_hinf_coefficients(coefficients) if coefficients else load_hinf_coefficients()
    return TcuApplication(cal, strat, coeffs, node.codebook, node.rx)


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from brdct_common.can_node import CanNode
    from .process import FirmwareConfig, TcuProcess

    out = Path(args.out) if args.out else None
    if out is not None:
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            print(f"brdct firmware: cannot write output directory {out}: {exc.strerror}", file=sys.stderr)
            return 2
    try:
        bus = open_bus(args.bus, args.channel)
    except BusOpenError as exc:
        print(f"brdct firmware: {exc}", file=sys.stderr)
        return 3
    node = CanNode(bus, "TCU")
    node.virtual_time = True   # one time base (the loop clock) for every recorded frame
    try:
        app = build_application(args.variant, node, args.calibration, args.strategy, args.coefficients)
    except (ParamError, ValueError, OSError) as exc:
        print(f"brdct firmware: {exc}", file=sys.stderr)
        node.close()
        return 2
    signal.signal(signal.SIGTERM, _terminate)
    from brdct_common.provenance import file_record
    from .calibration import default_calibration_path
    from .shift_controller import DEFAULT_COEFFICIENTS
    # what this run loaded, hashed at start-up (a report quotes these, not today's files)
    config_files = {"calibration": file_record(args.calibration or default_calibration_path(args.variant)),
                    "strategy": file_record(args.strategy or DEFAULT_STRATEGY),
                    "hinf_coefficients": file_record(args.coefficients or DEFAULT_COEFFICIENTS)}
    proc = TcuProcess(app, node, FirmwareConfig(clock=args.clock, out_dir=out,
                                                lockstep_timeout_s=args.peer_timeout,
                                                config_files=config_files))
    adaptation = Path(args.adaptation_file) if args.adaptation_file else None
    if adaptation is not None:
        ev = app.load_adaptation(adaptation)
        if ev["status"] == "rejected":
            # the shut-down saves a valid file over it: keep the rejected bytes for whoever
            # looks into why (nothing is lost)
            kept = adaptation.with_name(adaptation.name + ".rejected")
            try:
                shutil.copyfile(adaptation, kept)
                ev["kept_as"] = str(kept)
            except OSError as exc:
                ev["kept_as"] = f"not kept: {exc.strerror}"
            print(f"brdct firmware: mu adaptation file rejected, starting from the calibration "
                  f"(kept as {ev['kept_as']}): {ev['error']}", file=sys.stderr)
        proc.events.append({"t": 0.0, "tick": 0, **ev})
    from .diagnostics.uds_server import attach_diagnostics
    try:
        diag = attach_diagnostics(proc, dtc_file=args.dtc_file, security_file=args.security)
    except ParamError as exc:
        print(f"brdct firmware: {exc}", file=sys.stderr)
        node.close()
        return 2
    xcp = None
    if args.xcp:
        from .xcp.slave import attach_xcp
        try:
            xcp_bus, xcp_kind, xcp_channel = _open_xcp_bus(args, bus)
        except BusOpenError as exc:
            print(f"brdct firmware: xcp: {exc}", file=sys.stderr)
            diag.close()
            node.close()
            return 3
        try:
            xcp = attach_xcp(proc, xcp_bus, security_file=args.security)
        except ParamError as exc:
            print(f"brdct firmware: {exc}", file=sys.stderr)
            xcp_bus.shutdown()
            diag.close()
            node.close()
            return 2
        print(f"brdct firmware: xcp: slave on {xcp_kind} {xcp_channel} (CMD 0x{xcp.id_master:03X}, "
              f"RES/DAQ 0x{xcp.id_slave:03X})", file=sys.stderr)
    if args.realtime_setup:
        from brdct_common.realtime import configure_realtime
        rep = configure_realtime(priority=args.priority, cpus=args.cpu)
        proc.realtime_report = rep
        app.rt_flags = rep.flags
        for line in rep.lines():
            print(f"brdct firmware: realtime: {line}", file=sys.stderr)
    try:
        summary = proc.run()
    finally:
        diag.close()
        if xcp is not None:
            xcp.close()
        node.close()
    if adaptation is not None:
        try:
            app.save_adaptation(adaptation)
        except OSError as exc:
            print(f"brdct firmware: cannot write {adaptation}: {exc.strerror}", file=sys.stderr)
    if out is not None:    # the diagnostic server's counters beside the firmware summary
        (out / "diagnostics_summary.json").write_text(json.dumps(diag.summary(), indent=2))
        if xcp is not None:
            (out / "xcp_summary.json").write_text(json.dumps(xcp.summary(), indent=2))
    print("brdct firmware: " + json.dumps({k: summary.get(k) for k in (
        "ticks", "final_phase", "final_gear", "shift_count", "error", "end_reason")}), file=sys.stderr)
    d = summary["deadline"]
    print(f"brdct firmware: deadline: {d}", file=sys.stderr)
    return 0 if summary["error"] is None else 1


if __name__ == "__main__":
    sys.exit(main())
