"""`brdct bench --adaptation-file PATH`: the firmware process's persisted mu adaptation through the
bench command, so that what one bench run learned carries into the next, as across a TCU restart
(firmware_py/mu_adaptation.py). Two processes over brdct_unix, lockstep: a conventional pack whose
eq-34 mu is 40 % high (MuModelError +0.4) learns a factor below 1 in the first up-shift run and
writes the file; the second run loads it (event ``mu_adaptation_file`` status ``loaded`` with the
first run's factors) and starts its shifts from them. Bad paths are refused with one line and
exit 2 before any process starts."""
from __future__ import annotations

import json

import pytest

from tools.cli.bench import main as bench_main


def _events(out):
    return [json.loads(ln) for ln in (out / "firmware_events.jsonl").read_text().splitlines()]


def test_a_second_bench_run_starts_from_what_the_first_learned(tmp_path):
    f = tmp_path / "mu_adaptation.json"
    argv = ["upshift-validation", "--variant", "conventional", "--bus", "brdct_unix",
            "--mu-model-error", "0.4", "--adaptation-file", str(f), "--no-report", "--quiet"]
    assert bench_main(argv + ["--out", str(tmp_path / "run1")]) == 0
    first = json.loads(f.read_text())
    ev1 = [e for e in _events(tmp_path / "run1") if e.get("event") == "mu_adaptation_file"]
    assert len(ev1) == 1 and ev1[0]["status"] == "absent" and ev1[0]["mu_factor"] == [1.0, 1.0], ev1
    assert first["variant"] == "conventional" and min(first["mu_factor"]) < 0.9, first   # it learned
    assert bench_main(argv + ["--out", str(tmp_path / "run2")]) == 0
    ev2 = [e for e in _events(tmp_path / "run2") if e.get("event") == "mu_adaptation_file"]
    assert len(ev2) == 1 and ev2[0]["status"] == "loaded", ev2
    assert ev2[0]["mu_factor"] == first["mu_factor"]
    second = json.loads(f.read_text())
    assert second["observed_slip_s"][1] > first["observed_slip_s"][1]    # totals add up across runs


@pytest.mark.parametrize("make, words", [
    (lambda d: d / "no" / "such" / "dir" / "a.json", ("does not exist",)),
    (lambda d: d, ("is a directory",)),
])
def test_a_bad_adaptation_path_is_refused_before_anything_starts(tmp_path, capsys, make, words):
    path = make(tmp_path)
    assert bench_main(["upshift-validation", "--adaptation-file", str(path),
                       "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--adaptation-file" in err[0] and all(w in err[0] for w in words), err
    assert not (tmp_path / "o").exists()
