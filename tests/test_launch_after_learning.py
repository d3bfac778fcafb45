"""A conventional TCU whose eq-34 μ is 40 % high launches like a nominal one once it has learned.

The drive-away launch does not learn μ itself (no μ adaptation in LAUNCH: the PS torque there is
the engine's, not this firmware's command, firmware_py/control.py). Fresh from its calibration,
the conventional pack with MuModelError +0.4 gets ~1/1.4 of its launch torque target and creeps
(~5 s of slip, ~4.5x the clutch energy, docs/experiments.md). The factor it learns in the
up-shifts' slip phases is carried by the adaptation document (the persisted file across a
restart) into the next start-up, where the launch's eq-34 inverse uses it: checked here in
process, lockstep, on the bench's nominal facings.
"""
from __future__ import annotations

import json

import pytest

from firmware_py.phases import Phase
from tools.analysis.envelope import run_cell_from
from tools.run.inprocess import InProcessBench

E = 0.4
_LAUNCH, _ENGAGED = int(Phase.LAUNCH), int(Phase.ENGAGED)


def _launch(err: float, doc) -> tuple[float, float, str]:
    """(LAUNCH -> ENGAGED time [s], clutch-1 slip energy [J], the plant's verdict)."""
    b = InProcessBench("launch", variant="conventional", mu_model_error=err)
    if doc is not None:
        b.app.control.mu_adapt.load_document(json.loads(json.dumps(doc)), "adaptation file")
    t_launch = t_engaged = None
    energy = 0.0
    try:
        be = b.plant.bench
        while b.tick < 40000 and b.step():
            ph = b.app.state.pout.phase
            if ph == _LAUNCH and t_launch is None:
                t_launch = be.t
            if ph == _ENGAGED and t_launch is not None and t_engaged is None:
                t_engaged = be.t
            energy += abs(be.T_c1 * (be.w_ps - be.w_c1)) * be.tick_s
        summary = b.plant.finish(b.tick, None, 0.0)
    finally:
        b.close()
    assert t_launch is not None and t_engaged is not None, summary["reason"]
    return t_engaged - t_launch, energy, summary["reason"]


def test_learned_factor_makes_the_launch_nominal():
    doc = None
    for _ in range(2):
        row, doc = run_cell_from({"scenario": "upshift-validation", "variant": "conventional",
                                  "mu_model_error": E, "mu_scale": 1.0, "disk_temp_c": 40.0}, doc)
        assert row["completed"], row["reason"]
    k1 = doc["mu_factor"][0]
    assert k1 == pytest.approx(1.0 / (1.0 + E), rel=0.05), doc   # it learned the model's error
    t_nom, e_nom, _ = _launch(0.0, None)
    t_fresh, e_fresh, _ = _launch(E, None)
    t_learned, e_learned, verdict = _launch(E, doc)
    assert "locked up" in verdict
    # fresh: the creep the docs describe (so the comparison below measures the learning)
    assert t_fresh > 2.0 * t_nom and e_fresh > 3.0 * e_nom, (t_fresh, t_nom, e_fresh, e_nom)
    # learned: as the nominal calibration launches
    assert t_learned < 1.2 * t_nom and e_learned < 1.15 * e_nom, (t_learned, t_nom, e_learned, e_nom)
