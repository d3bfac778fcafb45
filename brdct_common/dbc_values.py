"""Value tables of the DBC as Python IntEnums: the generator of ``brdct_common/generated/dbc_values.py``.

The DBC's VAL_ tables (phase, driver request, scenario command, experiment id, tie-up protocol,
PS mode, actuator driver mode, plant mode) are the one source of those numbers. The firmware,
the plant and the tools (EOL tester) import the one checked-in generated module (readable,
greppable, no DBC parse in the import path; in ``brdct_common`` because ``plant_sim`` must not
import ``firmware_py``);
``tests/test_dbc_values.py`` regenerates it from the DBC and fails if the two differ.

Regenerate after changing a VAL_ table::

    .venv/bin/python -m brdct_common.dbc_values > brdct_common/generated/dbc_values.py
"""
from __future__ import annotations

import sys

from .dbc import load_database

#: enum name -> (message, signal) whose VAL_ table it mirrors; signals sharing one table
#: (C1_Mode / C2_Mode) are listed once, the others are checked to carry the same table
VALUE_TABLES = {
    "Phase": ("TCU_STATUS", "Phase"),
    "DriverRequest": ("BENCH_DRIVER_REQUEST", "Request"),
    "ScenarioCommand": ("BENCH_SCENARIO_CTRL", "Command"),
    "ExperimentId": ("BENCH_SCENARIO_CTRL", "ExperimentId"),
    "TieupProtocol": ("BENCH_SCENARIO_CTRL", "TieupProtocol"),
    "PsMode": ("TCU_ACTUATOR_CMD", "PS_Mode"),
    "ActuatorDriverMode": ("TCU_ACTUATOR_CMD", "C1_Mode"),
    "PlantMode": ("BENCH_STATUS", "PlantMode"),
}
SAME_TABLE = {("TCU_ACTUATOR_CMD", "C2_Mode"): ("TCU_ACTUATOR_CMD", "C1_Mode")}


def value_table(db, message: str, signal: str) -> dict[int, str]:
    """{raw value: name} of one signal's VAL_ table; errors name the message and signal."""
    sig = db.get_message_by_name(message).get_signal_by_name(signal)
    if not sig.choices:
        raise ValueError(f"DBC: {message}.{signal} has no value table (VAL_)")
    return {int(k): str(v) for k, v in sig.choices.items()}


def render(db=None) -> str:
    """Source text of the generated module."""
    db = db if db is not None else load_database()
    for (m, s), (m0, s0) in SAME_TABLE.items():
        if value_table(db, m, s) != value_table(db, m0, s0):
            raise ValueError(f"DBC: {m}.{s} and {m0}.{s0} must carry the same value table")
    out = ['"""DBC value tables as IntEnums. GENERATED from dbc/brdct_bench.dbc by',
           '`python -m brdct_common.dbc_values`; do not edit (tests/test_dbc_values.py checks it)."""',
           "from __future__ import annotations", "", "from enum import IntEnum", ""]
    for name, (m, s) in VALUE_TABLES.items():
        out += ["", f"class {name}(IntEnum):", f'    """{m}.{s}."""', ""]
        for raw, label in sorted(value_table(db, m, s).items()):
            out.append(f"    {label} = {raw}")
        out.append("")
    out += ["", f"__all__ = {list(VALUE_TABLES)!r}", ""]
    return "\n".join(out)


if __name__ == "__main__":
    sys.stdout.write(render())
