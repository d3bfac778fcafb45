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
    # far below the design range (bench mu scaled by 0.2: the facing's mu is ~0.15, half the
    # design minimum): the start-up lock-up's and the up-shift's slip phases observe it, and the
    # firmware enters FAULT_SAFE naming it (FAULT_MU_LOW2). (Before the mu adaptation
    # learned, this cell ended in a lock-up time-out, code 2; with the learning and no check it
    # completed by clamping harder.)
    bad = _cell("upshift-validation", "brdct", 0.0, 0.2, 40.0)
    assert not bad["completed"] and bad["fault_safe"]
    # the second slip phase in a row with the low mu names it: the up-shift's on-coming clutch 2
    assert bad["fault_name"] == "FAULT_MU_LOW2" and bad["fault_code"] == 36
    assert bad["abort_reason"] == "FAULT_CODE"
    rows = [ok, bad]
    text = format_table(rows)
    assert "FS 36" in text and "FAULT_MU_LOW2" in text and "FAULT_CODE" in text
    paths = write_outputs(tmp_path, {"grid": "test"}, rows)
    with open(paths["csv"]) as f:
        got = list(csv.DictReader(f))
    assert [r["completed"] for r in got] == ["True", "False"] and got[1]["fault_name"] == "FAULT_MU_LOW2"
    assert len(json.loads(paths["json"].read_text())["rows"]) == 2
    for key in ("png_160", "png_40"):
        assert paths[key].stat().st_size > 10_000


@pytest.mark.parametrize("argv, word", [(["--mu-scale", "5"], "--mu-scale"),
                                        (["--mu-model-error", "0.2,1.1"], "--mu-model-error"),
                                        (["--disk-temp-c", "x"], "--disk-temp-c"),
                                        (["--scenarios", "tieup"], "--scenarios"),
                                        (["--jobs", "0"], "--jobs"),
                                        (["--learned-shifts", "-1"], "--learned-shifts"),
                                        (["--learned-shifts", "two"], "--learned-shifts"),
                                        (["--clutch2-mu-rel", "3"], "--clutch2-mu-rel"),
                                        (["--clutch2-mu-rel", "x"], "--clutch2-mu-rel")])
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


def test_learned_shifts_measure_the_run_after_the_learning_runs():
    """--learned-shifts 1 on a conventional cell with a 1.31-scaled facing (mu 0.5 against the
    model's ~0.38): the measured run starts from the factors the learning run ended with (both
    moved above 1 toward the bench's higher mu), and the row says so; a fresh cell starts at 1."""
    task = {"scenario": "upshift-validation", "variant": "conventional", "mu_model_error": 0.0,
            "mu_scale": 1.31, "disk_temp_c": 40.0}
    fresh = run_cell(dict(task))
    learned = run_cell(dict(task, learned_shifts=1))
    assert fresh["completed"] and learned["completed"], (fresh["reason"], learned["reason"])
    assert fresh["learned_shifts"] == 0 and fresh["mu_factor_start"] == [1.0, 1.0]
    assert learned["learned_shifts"] == 1
    k1, k2 = learned["mu_factor_start"]
    assert 1.05 < k1 < 1.6 and 1.05 < k2 < 1.6, learned["mu_factor_start"]


def test_facings_that_differ_reach_the_bench():
    """--clutch2-mu-rel R: clutch 2's facing mu is R times clutch 1's on the bench (the mu scale
    sets both alike otherwise); the row records it; out of range or past the physical mu range
    it is refused with the value named."""
    from plant_sim.scenarios import make_scenario
    from tools.analysis.envelope import _cell_bench
    task = {"scenario": "upshift-validation", "variant": "conventional", "mu_model_error": 0.0,
            "mu_scale": 1.2, "disk_temp_c": 40.0, "clutch2_mu_rel": 0.8}
    b = _cell_bench(task, None)
    try:
        p = b.plant.bench
        assert p.friction1.scale == 1.2 and p.friction2.scale == pytest.approx(0.96)
        assert b.plant.scenario.summary()["settings"]["clutch2_mu_rel"] == 0.8
    finally:
        b.close()
    with pytest.raises(ValueError, match="clutch2_mu_rel 2.5"):
        make_scenario("upshift-validation", clutch2_mu_rel=2.5)
    with pytest.raises(ValueError, match=r"clutch 2's mu scale 3\.6"):
        make_scenario("upshift-validation", mu_physical_scale=2.0, clutch2_mu_rel=1.8)
