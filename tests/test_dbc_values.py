"""The firmware's value-table enums are the DBC's: the checked-in generated module equals what
the generator makes from dbc/brdct_bench.dbc, and the firmware uses no other numbers for them."""
from __future__ import annotations

from pathlib import Path

import pytest

from brdct_common.dbc import load_database
from brdct_common.dbc_values import VALUE_TABLES, render, value_table
from brdct_common.generated import dbc_values

GENERATED = Path(dbc_values.__file__)


def test_generated_module_matches_the_dbc():
    """Regenerate from the DBC: byte-identical to the checked-in file (else: run
    `python -m brdct_common.dbc_values > brdct_common/generated/dbc_values.py`)."""
    assert GENERATED.read_text() == render()


def test_every_enum_member_is_the_dbc_value():
    db = load_database()
    for name, (msg, sig) in VALUE_TABLES.items():
        enum = getattr(dbc_values, name)
        assert {int(m): m.name for m in enum} == value_table(db, msg, sig)


def test_firmware_constants_come_from_the_value_tables():
    """The tick's int constants are the DBC's numbers (a renumbered VAL_ table moves them)."""
    from firmware_py import control as app
    from firmware_py import frames
    from firmware_py.fault_monitor import REQ_RESET_FAULT
    from firmware_py.phases import DriverRequest, ExperimentId, Phase
    db = load_database()
    ps = {v: k for k, v in value_table(db, "TCU_ACTUATOR_CMD", "PS_Mode").items()}
    assert (app.PS_MODE_OFF, app.PS_MODE_TORQUE, app.PS_MODE_SPEED) == (ps["OFF"], ps["TORQUE"], ps["SPEED"])
    exp = {v: k for k, v in value_table(db, "BENCH_SCENARIO_CTRL", "ExperimentId").items()}
    assert (app.EXP_LAUNCH_FORWARD, app.EXP_LAUNCH_BACKWARD, app.EXP_TIEUP) == \
        (exp["LAUNCH_FORWARD"], exp["LAUNCH_BACKWARD"], exp["TIEUP"])
    assert frames.CMD_START == {v: k for k, v in value_table(db, "BENCH_SCENARIO_CTRL", "Command").items()}["START"]
    tp = {v: k for k, v in value_table(db, "BENCH_SCENARIO_CTRL", "TieupProtocol").items()}
    assert (app.TIEUP_PROTOCOL_PAPER, app.TIEUP_PROTOCOL_LEGACY) == (tp["PAPER"], tp["LEGACY"])
    assert REQ_RESET_FAULT == DriverRequest.RESET_FAULT
    assert Phase is dbc_values.Phase and ExperimentId is dbc_values.ExperimentId


def test_missing_value_table_is_named():
    db = load_database()
    with pytest.raises(ValueError, match="TCU_STATUS.Gear has no value table"):
        value_table(db, "TCU_STATUS", "Gear")


def test_plant_and_analysis_constants_come_from_the_value_tables():
    """The plant (which must not import firmware_py) and the analysis use the same generated
    enums: every value-table constant they name is the DBC's number for that label."""
    from plant_sim import bench, scenarios
    from tools.analysis import experiments
    db = load_database()

    def table(msg, sig):
        return {v: k for k, v in value_table(db, msg, sig).items()}

    req = table("BENCH_DRIVER_REQUEST", "Request")
    for label in req:
        assert getattr(scenarios, "REQ_" + label) == req[label]
    exp = table("BENCH_SCENARIO_CTRL", "ExperimentId")
    for label in exp:
        assert getattr(scenarios, "EXP_" + label) == exp[label]
    cmd = table("BENCH_SCENARIO_CTRL", "Command")
    for label in cmd:
        assert getattr(scenarios, "CMD_" + label) == cmd[label]
    tp = table("BENCH_SCENARIO_CTRL", "TieupProtocol")
    assert {name: i for i, name in enumerate(scenarios.TIEUP_PROTOCOLS)} == {k.lower(): v for k, v in tp.items()}
    ph = value_table(db, "TCU_STATUS", "Phase")
    assert dict(enumerate(scenarios.PHASE_NAMES)) == ph
    short = {"TORQUE_PHASE": "TORQUE", "INERTIA_PHASE": "INERTIA", "FAULT_SAFE": "FAULT"}
    for raw, label in ph.items():
        name = "PH_" + short.get(label, label)
        assert getattr(scenarios, name) == raw and getattr(experiments, name) == raw
    act = table("TCU_ACTUATOR_CMD", "C1_Mode")
    assert (bench.ACT_RETRACT, bench.ACT_CURRENT, bench.ACT_HOLD) == (act["RETRACT"], act["CURRENT"], act["HOLD"])
    ps = table("TCU_ACTUATOR_CMD", "PS_Mode")
    assert (bench.PS_OFF, bench.PS_TORQUE, bench.PS_SPEED) == (ps["OFF"], ps["TORQUE"], ps["SPEED"])
    # plain ints in the tick, not enum members (cheap compares, same CSV text)
    assert type(bench.ACT_CURRENT) is int and type(scenarios.PH_ENGAGED) is int


def test_plant_sources_type_no_value_table_ints():
    """No `NAME = range(n)` or `ACT_/PS_/PH_/REQ_/EXP_/CMD_ = <int>` left in plant_sim."""
    import re
    root = Path(__file__).resolve().parents[1] / "plant_sim"
    bad = re.compile(r"^\s*((ACT|PS|PH|REQ|EXP|CMD)_[A-Z_]+(,\s*\\?\s*\w+)*\s*=\s*(range\(|\d))", re.M)
    for f in sorted(root.glob("*.py")):
        assert not bad.search(f.read_text()), f"{f.name}: hand-typed value-table int"
