"""Issue 11 sec 5 as a hypothesis state machine: one TCU's life on one pack, over restarts.

A RuleBasedStateMachine draws a TCU (variant, and its calibration's MuModelError E in [-0.4, +0.4],
fixed for its life: the calibration does not change between drives) and then a sequence of
drives, each one in-process lockstep run (tools/analysis/envelope.run_cell_from) that starts from
the mu adaptation the previous drive ended with, carried through a JSON round trip as the
persisted adaptation file carries it across a restart (firmware_py/mu_adaptation.py):

- ``shift_inside``: an up-shift 1->2 or power-on down-shift 2->1 at a physical facing mu drawn
  inside the paper's design range 0.3-0.5 and a disk temperature 40-160 degC -> the shift
  completes without FAULT_SAFE (judged by the mu the run reported at the shift start, as in
  tests/test_envelope_property.py: an interpolation miss moves a draw, never the verdict);
- ``drive_far_below``: a drive with the facings far below the range (mu scale 0.1-0.25, the
  bench's floor) -> FAULT_SAFE with a fault code;

and after every drive the invariant that the adaptation document is valid for this firmware (the
factors inside their calibrated bounds). What the single-run property tests cannot see: a drive's
learning (or an out-of-range drive's) must not spoil the next in-range shift.
"""
from __future__ import annotations

import json
import os

import pytest
from hypothesis import HealthCheck, Phase, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, rule

from firmware_py.calibration import default_calibration_path, load_calibration
from tools.analysis.envelope import run_cell_from

from test_envelope_property import E_MAX, MU_DRAW_HI, MU_HI, MU_LO, scale_for

_BOUNDS = {}


def _factor_bounds(variant: str) -> tuple[float, float]:
    if variant not in _BOUNDS:
        c = load_calibration(default_calibration_path(variant)).closed_loop
        _BOUNDS[variant] = (c.mu_adapt_factor_min, c.mu_adapt_factor_max)
    return _BOUNDS[variant]


class TcuLife(RuleBasedStateMachine):
    """One TCU (variant, MuModelError) over drives; its adaptation carried from drive to drive."""

    @initialize(variant=st.sampled_from(("brdct", "conventional")),
                err=st.floats(-E_MAX, E_MAX, allow_nan=False).map(lambda x: round(x, 2)))
    def new_tcu(self, variant, err):
        self.variant = variant
        self.err = err
        self.adaptation = None          # the persisted file's text (None: no file yet)
        self.log = []

    def _drive(self, scenario: str, scale: float, temp_c: float) -> dict:
        start = json.loads(self.adaptation) if self.adaptation is not None else None
        task = {"scenario": scenario, "variant": self.variant, "mu_model_error": self.err,
                "mu_scale": scale, "disk_temp_c": temp_c}
        row, end = run_cell_from(task, start)
        assert end is not None, f"the run broke: {row['reason']}"
        self.adaptation = json.dumps(end)          # saved at shutdown, loaded at the next start-up
        self.log.append((scenario, round(scale, 3), temp_c, row["mu_phys_shift_start"],
                         row["completed"], row["fault_name"], row["mu_factor_start"], end["mu_factor"]))
        return row

    @rule(scenario=st.sampled_from(("upshift-validation", "downshift")),
          mu=st.floats(MU_LO + 0.01, MU_DRAW_HI, allow_nan=False).map(lambda x: round(x, 3)),
          temp_c=st.floats(40.0, 160.0, allow_nan=False).map(lambda x: round(x, 0)))
    def shift_inside(self, scenario, mu, temp_c):
        row = self._drive(scenario, scale_for(mu, temp_c), temp_c)
        mu_start = row["mu_phys_shift_start"]
        assert mu_start is not None, row["reason"]
        if MU_LO <= mu_start <= MU_HI:
            assert row["completed"] and not row["fault_safe"], (
                f"{scenario} [{self.variant}] E {self.err} mu {mu_start:.3f} {temp_c} degC after "
                f"{self.log[:-1]}: {row['reason']} {row['fault_name']} {row['abort_reason']}")

    @rule(scenario=st.sampled_from(("upshift-validation", "downshift")),
          scale=st.floats(0.1, 0.25, allow_nan=False).map(lambda x: round(x, 2)),
          temp_c=st.floats(40.0, 160.0, allow_nan=False).map(lambda x: round(x, 0)))
    def drive_far_below(self, scenario, scale, temp_c):
        row = self._drive(scenario, scale, temp_c)
        assert not row["completed"] and row["fault_safe"], (row["reason"], self.log)
        assert row["fault_code"] != 0 and row["fault_name"], row

    @invariant()
    def adaptation_file_is_valid_for_this_firmware(self):
        if getattr(self, "adaptation", None) is None:
            return
        doc = json.loads(self.adaptation)
        assert doc["variant"] == self.variant
        lo, hi = _factor_bounds(self.variant)
        assert all(lo <= k <= hi for k in doc["mu_factor"]), (doc, self.log)


# no shrinking: every step is a full bench run; a failure prints the drawn TCU and its drives
_SETTINGS = dict(deadline=None, derandomize=True, database=None, suppress_health_check=list(HealthCheck),
                 phases=(Phase.explicit, Phase.generate))

TestTcuLife = TcuLife.TestCase
TestTcuLife.settings = settings(max_examples=3, stateful_step_count=4, **_SETTINGS)


class TcuLifeBig(TcuLife):
    pass


TestTcuLifeBig = pytest.mark.slow(pytest.mark.skipif(
    os.environ.get("BRDCT_BIG_PROPERTIES") != "1",
    reason="big property profile: set BRDCT_BIG_PROPERTIES=1")(TcuLifeBig.TestCase))
TestTcuLifeBig.settings = settings(max_examples=12, stateful_step_count=6, **_SETTINGS)
