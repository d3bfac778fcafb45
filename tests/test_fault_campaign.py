"""Fault campaign (tools.analysis.fault_campaign, ``brdct faults``): every row detects its fault with the
documented code within the documented time, takes the documented reaction, reaches the safe
state where one is documented (both clutches carry < 1 Nm, PS torque request 0), and never
crashes. The default run covers every fault class in the torque phase (the tie-up critical
phase); the launch and inertia rows are ``slow``."""
from __future__ import annotations

import math
from pathlib import Path

import pytest

from tools.analysis import fault_campaign as fc

FAST = [(c, "torque") for c in fc.CASES]
SLOW = [(c, p) for c in fc.CASES for p in ("launch", "inertia")]
#: the conventional pack: every row, slow (66 lockstep runs)
CONV = [(c, p) for c in fc.CASES for p in fc.PHASES]
_cache: dict = {}


def _row(case: str, phase: str, variant: str = "brdct") -> fc.CampaignRow:
    key = (case, phase, variant)
    if key not in _cache:
        if phase == "torque" and variant == "brdct" and not any(k[2] == "brdct" and k[1] == "torque" for k in _cache):
            # the default rows in one go on two worker processes (independent, deterministic runs)
            for row in fc.run_campaign(fc.CASES, ("torque",), jobs=2):
                _cache[(row.fault, row.phase, "brdct")] = row
        else:
            _cache[key] = fc.run_case(case, phase, variant)
    return _cache[key]


def _check(row: fc.CampaignRow) -> None:
    assert not row.crash, row.error
    if row.expected_code == 0:
        assert row.reaction == fc.NONE
        return
    assert row.detected, f"{row.fault}/{row.phase}: not detected"
    assert row.code == row.expected_code, (row.code, row.code_name)
    assert row.detection_ms <= row.expected_max_ms, row.detection_ms
    assert row.reaction.startswith(row.expected_reaction), row.reaction
    if row.expected_reaction == fc.SAFE:
        assert row.safe_state
    assert row.as_expected


@pytest.mark.parametrize("case,phase", FAST, ids=[f"{c}-{p}" for c, p in FAST])
def test_row_torque_phase(case, phase):
    """One campaign row in the torque phase: detection code/time, reaction, safe state, no crash."""
    _check(_row(case, phase))


@pytest.mark.slow
@pytest.mark.parametrize("case,phase", SLOW, ids=[f"{c}-{p}" for c, p in SLOW])
def test_row_launch_and_inertia(case, phase):
    """The launch and inertia phase rows (slow: 44 lockstep runs)."""
    _check(_row(case, phase))


@pytest.mark.slow
@pytest.mark.parametrize("case,phase", CONV, ids=[f"conventional-{c}-{p}" for c, p in CONV])
def test_row_conventional(case, phase):
    """Every row on the conventional pack (its own documented rows where it lacks eq 14/15)."""
    _check(_row(case, phase, "conventional"))


def test_fast_faults_detected_within_the_issue_limits_without_tie_up():
    """Issue 11 sec 4 in the torque phase (tie-up critical): lost encoder pulses within 10 ms
    with at most 10 Nm of negative clutch torque, a seized actuator within 20 ms."""
    enc = _row("encoder_loss", "torque")
    assert enc.detection_ms <= 10.0 and enc.peak_negative_torque_Nm >= -10.0, enc
    assert _row("actuator_stall", "torque").detection_ms <= 20.0


def test_bus_off_recovers_through_reset_fault_only():
    """Bus-off of the plant side for 200 ms: FAULT_SAFE on the input timeout; the firmware leaves
    FAULT_SAFE only after the frames are back and the driver sent RESET_FAULT, into NEUTRAL."""
    row = _row("bus_off", "torque")
    assert row.recovered and row.reaction == fc.SAFE + " -> RESET_FAULT -> NEUTRAL"


def test_sensor_faults_reach_safe_state_without_tie_up():
    """Force-sensor faults in the torque phase end with both clutches open before any tie-up:
    the peak negative clutch torque after the injection stays within a few Nm."""
    for case in ("force_stuck", "force_noise", "force_saturate", "actuator_stall"):
        row = _row(case, "torque")
        assert row.safe_state and row.peak_negative_torque_Nm > -5.0, (case, row.peak_negative_torque_Nm)


def test_docs_table_lists_every_case():
    """docs/faults.md documents every campaign fault case (the table the tests assert)."""
    text = (Path(__file__).resolve().parents[1] / "docs" / "faults.md").read_text()
    for case in fc.CASES:
        assert f"`{case}`" in text, case


def test_unknown_case_and_phase_are_refused():
    """Errors name the unknown case/phase."""
    with pytest.raises(ValueError, match="'jam'"):
        fc.run_case("jam", "torque")
    with pytest.raises(ValueError, match="'cruise'"):
        fc.run_case("force_stuck", "cruise")


def test_table_format_has_the_issue_columns():
    """The printed table has the columns the issue asks for, one line per row."""
    row = _row("bus_cut", "torque")
    text = fc.format_table([row])
    head = text.splitlines()[0]
    for col in ("fault", "phase", "detected", "det. ms", "reaction", "peak neg T", "max jerk",
                "safe state", "crash"):
        assert col in head
    assert len(text.splitlines()) == 3 and math.isfinite(row.detection_ms)
