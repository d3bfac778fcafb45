"""``brdct``: the project's command line (bench, plant, firmware, design and analysis tools)."""
from __future__ import annotations

import importlib
import sys

from brdct_common.build_mode import CompiledBuildError

# name -> ("module" or "module:function", help); the function (default ``main``) takes the argv rest
COMMANDS = {
    "bench": ("tools.cli.bench", "run a scenario: plant and firmware as two processes over CAN"),
    "calibrate": ("tools.calibration.calibrate", "end-of-line calibration on the bench: writes a firmware calibration"),
    "plant": ("plant_sim.cli", "run the bench plant process"),
    "firmware": ("firmware_py.cli", "run the TCU firmware process"),
    "busload": ("tools.design.busload", "worst-case CAN bus load from the DBC"),
    "hinf": ("tools.design.hinf", "synthesise the H-inf loop-shaping shift controller"),
    "design": ("tools.design.design_map", "design-constraint map of Fig 7"),
    "report": ("tools.analysis.report", "write the report of a bench output directory"),
    "demo": ("tools.cli.demo", "the demo: up-shift and tie-up comparison on both benches"),
    "experiments": ("tools.cli.demo:experiments_main", "run the paper's experiments and print the side-by-side tables"),
    "sweep": ("tools.analysis.sweep", "Monte-Carlo sweep of tie-up / up-shift scenarios"),
    "convert": ("tools.analysis.convert", "a run's CAN recording as ASC, BLF, MF4 or decoded CSV"),
    "dbc": ("tools.design.dbc_export", "the DBC as ARXML, KCD, SYM or XLSX (canmatrix), with what each loses"),
    "envelope": ("tools.analysis.envelope", "robustness envelope: mu model error x mu scale x disk temperature grid"),
    "faults": ("tools.analysis.fault_campaign", "fault campaign table"),
    "benchmark": ("tools.benchmarks.benchmark", "benchmarks: firmware, plant, codec, unix-bus, endurance"),
    "diag": ("tools.cli.diag", "UDS tester for the TCU: dtc, clear, read DID, reset (udsoncan)"),
    "a2l": ("tools.cli.a2l", "the ASAP2 (A2L) file of the TCU's XCP slave, from the firmware's registry"),
    "compile": ("tools.build.compiled", "compile the firmware's tick with mypyc (run with BRDCT_COMPILED=1)"),
}


def usage() -> str:
    lines = ["usage: brdct COMMAND [options]", "", "commands:"]
    lines += [f"  {name:<12} {help_}" for name, (_, help_) in COMMANDS.items()]
    return "\n".join(lines)


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(usage())
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"brdct: unknown command {name!r}\n\n{usage()}", file=sys.stderr)
        return 2
    module_name, _, func = COMMANDS[name][0].partition(":")
    try:
        if name != "compile":
            # check the build here, in the parent: a bench's firmware child that failed this
            # check would leave the plant waiting out its start-up timeout
            importlib.import_module("firmware_py")
        module = importlib.import_module(module_name)
        rc = getattr(module, func or "main")(rest)
    except CompiledBuildError as exc:
        # BRDCT_COMPILED=1 with a missing or stale build: one line, not a traceback
        print(f"brdct {name}: {exc}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as exc:
        print(f"brdct {name}: not available in this build ({exc})", file=sys.stderr)
        return 2
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())
