"""Lint of the CAN contract (dbc/brdct_bench.dbc) and the attribute readers of brdct_common.dbc."""

from __future__ import annotations

import math

import pytest

from brdct_common.dbc import (DEFAULT_DBC_PATH, DbcError, bus_bitrates, is_physical,
                              lint_database, load_database, message_timing)

REAL_TEXT = DEFAULT_DBC_PATH.read_text()


def _load_text(tmp_path, text):
    path = tmp_path / "broken.dbc"
    path.write_text(text)
    return load_database(path, strict=False)


def test_real_dbc_is_lint_clean():
    """The shipped contract satisfies every lint rule (units, ranges, layout, E2E, periods)."""
    assert lint_database(load_database()) == []


def test_missing_unit_is_reported(tmp_path):
    """A physical signal (scaled torque) whose unit was removed is named in the lint output."""
    text = REAL_TEXT.replace('SG_ PS_TorqueCmd : 64|16@1- (0.01,0) [-200|200] "Nm"',
                             'SG_ PS_TorqueCmd : 64|16@1- (0.01,0) [-200|200] ""')
    assert text != REAL_TEXT
    problems = lint_database(_load_text(tmp_path, text))
    assert problems == ["message TCU_ACTUATOR_CMD signal PS_TorqueCmd: physical signal without unit"]


def test_overlap_is_reported(tmp_path):
    """Moving PS_Mode onto the bits of C2_MotorCurrentCmd is reported as an overlap."""
    text = REAL_TEXT.replace("SG_ PS_Mode : 48|8@1+", "SG_ PS_Mode : 40|8@1+")
    assert text != REAL_TEXT
    problems = lint_database(_load_text(tmp_path, text))
    assert len(problems) == 1
    assert "TCU_ACTUATOR_CMD signal PS_Mode: bit 40 overlaps signal C2_MotorCurrentCmd" in problems[0]


def test_missing_period_is_reported(tmp_path):
    """A message whose BrdctCycleTimeUs and GenMsgCycleTime lines are deleted has no period."""
    text = (REAL_TEXT.replace('BA_ "GenMsgCycleTime" BO_ 544 10;\n', "")
            .replace('BA_ "BrdctCycleTimeUs" BO_ 544 10000;\n', ""))
    assert text != REAL_TEXT
    problems = lint_database(_load_text(tmp_path, text))
    assert "message TCU_GEAR_CMD: no period (BrdctCycleTimeUs/GenMsgCycleTime)" in problems


def test_inconsistent_gen_msg_cycle_time_is_reported(tmp_path):
    """GenMsgCycleTime must equal ceil(BrdctCycleTimeUs / 1000): 500 us -> 1 ms, not 2 ms."""
    text = REAL_TEXT.replace('BA_ "GenMsgCycleTime" BO_ 256 1;', 'BA_ "GenMsgCycleTime" BO_ 256 2;')
    problems = lint_database(_load_text(tmp_path, text))
    assert problems == ["message TCU_ACTUATOR_CMD: GenMsgCycleTime 2 ms != ceil(BrdctCycleTimeUs "
                        "500 us / 1000) = 1"]


def test_e2e_layout_layout_rule_and_receivers_are_reported(tmp_path):
    """Counter moved off bits 8..11, a byte-straddling signal, and a signal without receivers."""
    text = (REAL_TEXT
            .replace("SG_ Counter : 8|4@1+ (1,0) [0|14] \"\" BENCH,LOGGER\n SG_ Shaft1_Preselect",
                     "SG_ Counter : 24|4@1+ (1,0) [0|14] \"\" BENCH,LOGGER\n SG_ Shaft1_Preselect")
            .replace("SG_ FaultCode : 24|8@1+", "SG_ FaultCode : 28|8@1+")
            .replace('SG_ RxLost : 128|16@1+ (1,0) [0|65535] "frame" BENCH,LOGGER',
                     'SG_ RxLost : 128|16@1+ (1,0) [0|65535] "frame" Vector__XXX'))
    problems = lint_database(_load_text(tmp_path, text))
    joined = "\n".join(problems)
    assert "message TCU_GEAR_CMD: Profile11 needs unsigned Counter at bits 8..11" in joined
    assert ("message TCU_STATUS signal FaultCode: start bit 28 length 8 is neither byte-aligned"
            in joined)
    assert "message TCU_DIAG signal RxLost: no receivers" in joined


def test_e2e_profile_length_data_id_and_state_machine_are_checked(tmp_path):
    """Profile 11 on a 48-byte frame, a data ID used twice and an E2E_SM
    whose MinOkStateValid exceeds MinOkStateInit are each reported by name."""
    text = (REAL_TEXT
            .replace('BA_ "BrdctE2E" BO_ 272 2;', 'BA_ "BrdctE2E" BO_ 272 1;')
            .replace('BA_ "BrdctE2EDataId" BO_ 288 288;', 'BA_ "BrdctE2EDataId" BO_ 288 256;')
            .replace('BA_ "BrdctE2EDataId" BO_ 544 544;',
                     'BA_ "BrdctE2EDataId" BO_ 544 544;\nBA_ "BrdctE2EMinOkStateValid" BO_ 544 3;'))
    joined = "\n".join(lint_database(_load_text(tmp_path, text)))
    assert "message BENCH_SENSORS: Profile11 carries at most 30 bytes, frame has 48" in joined
    assert "message TCU_STATUS: BrdctE2EDataId 0x0100 already used by TCU_ACTUATOR_CMD" in joined
    assert "message TCU_GEAR_CMD: E2E_SM needs 1 <= BrdctE2EMinOkStateValid 3 <= BrdctE2EMinOkStateInit 1" in joined


def test_missing_and_malformed_files_name_the_file(tmp_path):
    """Loading errors name the offending path."""
    missing = tmp_path / "nope.dbc"
    with pytest.raises(DbcError, match="not found.*nope.dbc"):
        load_database(missing)
    bad = tmp_path / "bad.dbc"
    bad.write_text('VERSION ""\nBO_ 256 M: 8 TCU\n SG_ A : 0|8@1+ (1,0) [0|1 "" TCU\n')
    with pytest.raises(DbcError, match="bad.dbc.*Invalid syntax"):
        load_database(bad)
    empty = tmp_path / "empty.dbc"
    empty.write_text('VERSION ""\n')
    with pytest.raises(DbcError, match="empty.dbc defines no message"):
        load_database(empty)


def test_timing_and_bitrates_from_attributes():
    """The 0.5 ms frames time out after 1.5 ms, lockstep frames are unsupervised and non-E2E,
    and the bus is CAN FD at 1 Mbit/s nominal / 8 Mbit/s data."""
    db = load_database()
    act = message_timing(db.get_message_by_name("TCU_ACTUATOR_CMD"))
    assert act.cycle_s == pytest.approx(500e-6) and act.timeout_s == pytest.approx(1.5e-3)
    assert act.e2e and not act.lockstep_only
    tick = message_timing(db.get_message_by_name("LOCKSTEP_PLANT_TICK"))
    assert tick.lockstep_only and not tick.e2e and math.isinf(tick.timeout_s)
    assert message_timing(db.get_message_by_name("BENCH_SCENARIO_CTRL")).cycle_s == pytest.approx(0.1)
    assert bus_bitrates(db) == (1_000_000, 8_000_000, True)


def test_physical_rule():
    """Codes/flags/enumerations are exempt from the unit rule, scaled quantities are not."""
    db = load_database()
    sig = {(m.name, s.name): s for m in db.messages for s in m.signals}
    assert not is_physical(sig["TCU_DIAG", "FaultFlags"])        # 16-bit bitfield
    assert not is_physical(sig["TCU_STATUS", "Gear"])            # integer code
    assert not is_physical(sig["TCU_STATUS", "Phase"])           # value table
    assert not is_physical(sig["BENCH_SCENARIO_CTRL", "InertiaPhaseControl"])  # boolean
    assert is_physical(sig["TCU_STATUS", "C1_MuEst"])            # dimensionless, unit "1"
    assert is_physical(sig["BENCH_SENSORS", "C1_EncoderCount"])
