"""`brdct bench --mu-model-error / --mu-scale` for every scenario: out-of-range values are refused
with one line and exit 2 before any process starts; in range, the scenario carries them to the
plant (physical mu) and to BENCH_SCENARIO_CTRL.MuModelError (firmware), and the firmware applies
the error to its own mu-based models outside the tie-up."""
from __future__ import annotations

import pytest

from plant_sim.bench import Bench
from plant_sim.params import load_variant
from plant_sim.scenarios import SCENARIO_NAMES, make_scenario
from tools.cli.bench import main as bench_main
from tools.cli.brdct import main as brdct_main


def _one_line(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


@pytest.mark.parametrize("argv, words", [
    (["upshift-validation", "--mu-model-error", "0.95"], ("MuModelError", "0.95")),
    (["downshift", "--mu-model-error", "-1.2"], ("MuModelError", "-1.2")),
    (["tieup", "--mu-model-error", "nan"], ("MuModelError", "nan")),
    (["launch-forward", "--mu-scale", "0.05"], ("mu_physical_scale", "0.05")),
    (["upshift-validation", "--mu-scale", "4"], ("mu_physical_scale", "4")),
    (["demo", "--mu-scale", "inf"], ("mu_physical_scale", "inf")),
])
def test_out_of_range_values_give_one_line_and_exit_2(argv, words, capsys, tmp_path):
    assert bench_main(argv + ["--out", str(tmp_path / "o")]) == 2
    line = _one_line(capsys)
    assert all(w in line for w in words), line
    assert not (tmp_path / "o").exists()          # refused before the output directory is made


def test_plant_cli_refuses_the_same_ranges(capsys, tmp_path):
    assert brdct_main(["plant", "--scenario", "upshift-validation", "--mu-scale", "0", "--out",
                       str(tmp_path / "o")]) == 2
    assert "mu_physical_scale" in _one_line(capsys)


@pytest.mark.parametrize("name", [n for n in SCENARIO_NAMES if n not in ("eol",)])
def test_every_scenario_carries_both_injections(name):
    sc = make_scenario(name, mu_model_error=0.3, mu_physical_scale=0.8)
    assert sc.mu_model_error == pytest.approx(0.3) and sc.mu_physical_scale == pytest.approx(0.8)

    b = Bench(load_variant("brdct"))
    sc.start(b)
    assert sc.requests.mu_model_error == pytest.approx(0.3)       # -> BENCH_SCENARIO_CTRL.MuModelError
    assert b.friction1.scale == pytest.approx(0.8) and b.friction2.scale == pytest.approx(0.8)


def test_tieup_keeps_its_paper_default():
    assert make_scenario("tieup").mu_model_error == pytest.approx(-0.4)
    assert make_scenario("upshift-validation").mu_model_error == 0.0


def test_firmware_applies_the_error_to_its_own_models_outside_the_tieup():
    """In an up-shift run the firmware's clutch controllers (eq-34 / position models) carry the
    MuModelError it received; the tie-up's mu-based on-coming model stays out of the loop."""
    from tools.run.inprocess import InProcessBench
    bench = InProcessBench("upshift-validation", variant="conventional", mu_model_error=0.25)
    try:
        for _ in range(200):                      # 0.1 s: frames received, models selected in NEUTRAL
            bench.step()
        ctl = bench.app.control
        assert ctl.act1.mu_model_error == pytest.approx(0.25, abs=1e-3)
        assert ctl.act2.mu_model_error == pytest.approx(0.25, abs=1e-3)
        assert ctl.a2 is ctl.act2                   # not the tie-up's injection
    finally:
        bench.close()
