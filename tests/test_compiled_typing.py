"""The modules ``brdct compile`` compiles keep their parameters annotated.

mypyc compiles an annotated attribute read of a native object into a struct field load, but an
unannotated parameter is ``Any``: every read through it becomes a generic ``getattr`` by name
and every call a boxed Python call. The untyped parameters of the tick's checks (``obs``,
``ctrl``, ``st``, ``estimation``, ``control``: fault monitor, plausibility, adaptations) cost
the compiled application about a third of its time: the sum of its stage medians went from
25.5 to 16.1-17.7 us when they were annotated (docs/speed_notes.md, 2026-12-25), with no
change in pure Python. This test keeps a new unannotated parameter out of the compiled modules; the few that
stay untyped say why below.
"""
from __future__ import annotations

import ast
from pathlib import Path

from brdct_common.build_mode import COMPILED_MODULES

REPO = Path(__file__).resolve().parents[1]

#: (module, function, parameter): why it stays ``Any``
UNTYPED_ON_PURPOSE = {
    # tests pass stand-ins with its counters (a compiled RxMonitor parameter would refuse them)
    ("firmware_py.fault_monitor", "check_rx", "rx"): "tests pass RxMonitor stand-ins",
    # start-up only: binds methods by name over any enum
    ("firmware_py.control", "_bind_table", "obj"): "start-up, getattr by name",
    ("firmware_py.control", "_bind_table", "enum"): "start-up, any IntEnum",
    # the adaptation file's JSON document, validated field by field
    ("firmware_py.mu_adaptation", "load_document", "doc"): "parsed JSON, validated inside",
    ("firmware_py.mu_adaptation", "_validate", "doc"): "parsed JSON, validated inside",
    # the plant: start-up parameters, and the two pack classes (a union either way)
    ("plant_sim.clutch_pack", "make_pack", "params"): "start-up",
    ("plant_sim.power_source", "__init__", "params"): "start-up",
    ("plant_sim.sensors", "sample", "bench"): "plant_sim.bench imports sensors",
    ("plant_sim.clutch_capacity", "capacities", "pack"): "either plant pack class",
    ("plant_sim.clutch_capacity", "capacities_into", "pack"): "either plant pack class",
    ("plant_sim.clutch_capacity", "capacities_into", "out"): "the recorder's row (any sequence)",
}


def _untyped_parameters():
    for module in COMPILED_MODULES:
        tree = ast.parse((REPO / (module.replace(".", "/") + ".py")).read_text())
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                a = node.args
                for arg in [*a.posonlyargs, *a.args, *a.kwonlyargs]:
                    if arg.annotation is None and arg.arg not in ("self", "cls"):
                        yield (module, node.name, arg.arg), node.lineno


def test_compiled_modules_annotate_their_parameters():
    found = {}
    for key, line in _untyped_parameters():
        if key not in UNTYPED_ON_PURPOSE:
            found[key] = line
    assert not found, "unannotated parameters in compiled modules (mypyc reads them as Any): " + ", ".join(
        f"{m.replace('.', '/')}.py:{line} {fn}({p})" for (m, fn, p), line in sorted(found.items()))


def test_the_exceptions_still_exist():
    """An exception whose parameter was annotated or removed is dropped from the list."""
    present = {key for key, _ in _untyped_parameters()}
    stale = sorted(set(UNTYPED_ON_PURPOSE) - present)
    assert not stale, f"UNTYPED_ON_PURPOSE names parameters that are annotated or gone: {stale}"
