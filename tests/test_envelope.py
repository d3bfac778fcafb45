"""`brdct envelope`: each grid cell is a real lockstep run whose row says whether the shift
completed and, if the firmware ended in FAULT_SAFE, the fault code's name and the phase
machine's abort reason; the table, CSV, JSON and heat maps are written from those rows; bad
grid values give one line and exit 2."""
from __future__ import annotations

import csv
import json

import pytest

from tools.analysis.envelope import format_table, main, run_cell, write_outputs
from tools.cli.brdct import main as brdct_main


def _cell(scenario, variant, err, scale, temp):
    return run_cell({"scenario": scenario, "variant": variant, "mu_model_error": err,
                     "mu_scale": scale, "disk_temp_c": temp})


@pytest.mark.slow
def test_cells_inside_and_outside_the_envelope(tmp_path):
    ok = _cell("downshift", "conventional", 0.0, 1.0, 160.0)
    assert ok["completed"] and not ok["fault_safe"], ok["reason"]
    assert ok["shift_time_s"] > 0.0 and ok["max_jerk_m_per_s3"] > 0.0
    assert ok["peak_negative_torque_Nm"] >= 0.0
    # the hot disk reached the plant: the on-coming facing's mu at the shift start is below
    # the cold one's (mu fades with temperature)
    assert 0.2 < ok["mu_phys_shift_start"] < 0.4
    # far below the design range (bench mu scaled by 0.2, mu ~0.07): the standstill launch of the
    # BR-DCT cannot lock up even with the lock-up's extra clamp, and the phase machine aborts to
    # FAULT_SAFE with a code. (The cell used before, conventional +0.4 over a 0.7-scaled facing,
    # completes since the robust controller adapts mu and adds lock-up clamp.)
    bad = _cell("upshift-validation", "brdct", 0.0, 0.2, 40.0)
    assert not bad["completed"] and bad["fault_safe"]
    assert bad["fault_name"] == "FAULT_PHASE_TIMEOUT" and bad["fault_code"] == 2
    assert bad["abort_reason"] == "LOCKUP_TIMEOUT"
    rows = [ok, bad]
    text = format_table(rows)
    assert "FS 2" in text and "FAULT_PHASE_TIMEOUT" in text and "LOCKUP_TIMEOUT" in text
    paths = write_outputs(tmp_path, {"grid": "test"}, rows)
    with open(paths["csv"]) as f:
        got = list(csv.DictReader(f))
    assert [r["completed"] for r in got] == ["True", "False"] and got[1]["fault_name"] == "FAULT_PHASE_TIMEOUT"
    assert len(json.loads(paths["json"].read_text())["rows"]) == 2
    for key in ("png_160", "png_40"):
        assert paths[key].stat().st_size > 10_000


@pytest.mark.parametrize("argv, word", [(["--mu-scale", "5"], "--mu-scale"),
                                        (["--mu-model-error", "0.2,1.1"], "--mu-model-error"),
                                        (["--disk-temp-c", "x"], "--disk-temp-c"),
                                        (["--scenarios", "tieup"], "--scenarios"),
                                        (["--jobs", "0"], "--jobs")])
def test_bad_grid_values_give_one_line_and_exit_2(argv, word, capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        main(argv + ["--out", str(tmp_path / "o")])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and word in err[0], err


def test_envelope_is_reached_through_brdct(capsys, tmp_path):
    """`brdct envelope ...` dispatches to this tool (its own option check answers)."""
    with pytest.raises(SystemExit) as exc:
        brdct_main(["envelope", "--jobs", "0", "--out", str(tmp_path / "o")])
    assert exc.value.code == 2
    assert "brdct envelope: " in capsys.readouterr().err
