"""Issue 11 sec 5: shifts under mu uncertainty drawn from the robustness envelope (hypothesis).

Each example is one in-process lockstep run of ``upshift-validation`` (up-shift 1->2) or
``downshift`` (power-on down-shift 2->1) on either variant, the cell runner of ``brdct envelope``
(tools/analysis/envelope.run_cell): the MuModelError E goes into the firmware's mu-based models,
the mu scale S onto the bench's physical facing mu, and the disk starts at T.

- Inside the envelope (E in [-0.4, +0.4], physical mu at the shift start 0.3-0.5, T 40-160 degC)
  the shift completes: no FAULT_SAFE, within the phase time limits (the scenario's own end).
- Far below it (physical mu ~0.04-0.1: the clutch cannot carry the driver torque at any clamp)
  the firmware reaches FAULT_SAFE and names a fault code.

The scale that puts the bench at a drawn physical mu is interpolated between the bench's mu at
the shift start at scale 1 measured by ``brdct envelope`` (0.381 at 40 degC, 0.358 at 160 degC,
docs/experiments.md); the test then judges by the mu the run actually reported at the shift start,
so an interpolation error moves a draw, never the verdict. The default profile is small (each run
is a full bench run); ``-m slow`` runs the bigger one.
"""
from __future__ import annotations

import os

import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from tools.analysis.envelope import run_cell

MU_LO, MU_HI = 0.3, 0.5           # the paper's design range (sec 2.3)
#: the draws stop this far below the top of the range, so that the interpolated scale lands inside
#: it. (Up to 0.40 before: above, the BR-DCT's power-on down-shift ended in FAULT_SAFE code 31, the
#: force band at an adapted touch point that the kiss estimate put ~1 mrad late at high mu; the band
#: now takes the earliest touch point, docs/faults.md. The two cells that showed it are pinned below.)
MU_DRAW_HI = MU_HI - 0.01
E_MAX = 0.4                       # issue 11: MuModelError in [-0.4, +0.4]
#: bench mu at the shift start at scale 1 (brdct envelope, coarse grid): (degC, mu)
MU_AT_SCALE_1 = ((40.0, 0.381), (160.0, 0.358))


def scale_for(mu_target: float, temp_c: float) -> float:
    (t0, m0), (t1, m1) = MU_AT_SCALE_1
    mu1 = m0 + (m1 - m0) * (temp_c - t0) / (t1 - t0)
    return mu_target / mu1


inside = st.tuples(
    st.sampled_from(("upshift-validation", "downshift")),
    st.sampled_from(("brdct", "conventional")),
    st.floats(-E_MAX, E_MAX, allow_nan=False).map(lambda x: round(x, 2)),
    # a small inset from the range ends, so that the interpolated scale lands inside it
    st.floats(MU_LO + 0.01, MU_DRAW_HI, allow_nan=False).map(lambda x: round(x, 3)),
    st.floats(40.0, 160.0, allow_nan=False).map(lambda x: round(x, 0)),
)
outside = st.tuples(
    st.sampled_from(("upshift-validation", "downshift")),
    st.sampled_from(("brdct", "conventional")),
    st.floats(-E_MAX, E_MAX, allow_nan=False).map(lambda x: round(x, 2)),
    st.floats(0.1, 0.25, allow_nan=False).map(lambda x: round(x, 2)),    # mu scale: mu ~0.04-0.1
    st.floats(40.0, 160.0, allow_nan=False).map(lambda x: round(x, 0)),
)
# no shrinking: every example is a full bench run, and a failing one already names its cell
_FAST = dict(deadline=None, derandomize=True, suppress_health_check=list(HealthCheck), database=None,
             phases=(Phase.explicit, Phase.generate))


def _run(scenario, variant, err, scale, temp_c):
    return run_cell({"scenario": scenario, "variant": variant, "mu_model_error": err,
                     "mu_scale": scale, "disk_temp_c": temp_c})


def _check_inside(case):
    scenario, variant, err, mu, temp_c = case
    row = _run(scenario, variant, err, scale_for(mu, temp_c), temp_c)
    mu_start = row["mu_phys_shift_start"]
    assert mu_start is not None, row["reason"]
    if not (MU_LO <= mu_start <= MU_HI):
        return                    # the draw missed the range: no claim for this mu
    assert row["completed"], (f"{scenario} [{variant}] E {err} mu {mu_start:.3f} {temp_c} degC: "
                              f"{row['reason']} {row['fault_name']} {row['abort_reason']}")
    assert not row["fault_safe"]


def _check_outside(case):
    scenario, variant, err, scale, temp_c = case
    row = _run(scenario, variant, err, scale, temp_c)
    assert not row["completed"], row["reason"]
    assert row["fault_safe"], row["reason"]          # the safe state, not a hang or a crash
    assert row["fault_code"] != 0 and row["fault_name"], row


@settings(max_examples=2, **_FAST)
@given(case=inside)
def test_shift_inside_the_envelope_completes(case):
    """Inside the envelope every up-/down-shift completes without FAULT_SAFE (2 bench runs)."""
    _check_inside(case)


@settings(max_examples=1, **_FAST)
@given(case=outside)
def test_shift_far_below_the_envelope_reaches_the_safe_state(case):
    """At a physical mu far below the design range the firmware reaches FAULT_SAFE with a code."""
    _check_outside(case)


@pytest.mark.parametrize("case", [("downshift", "brdct", 0.0, 0.49, 40.0),
                                  ("downshift", "brdct", -0.28, 0.456, 137.0)],
                         ids=["mu0.49-40C", "mu0.45-137C-found-by-hypothesis"])
def test_brdct_downshift_at_the_top_of_the_design_range_completes(case):
    """The BR-DCT down-shift near the top of the design range completes. Both cells ended in code 31
    (FAULT_ENC_FORCE1) before: the launch's kiss estimate at mu 0.45-0.48 moved clutch 1's touch
    point ~1 mrad late, and the force band from there tripped when clutch 1 engaged again."""
    _check_inside(case)


def test_conventional_downshift_at_the_bench_mu_floor_reaches_the_safe_state_naming_mu():
    """Found by the big profile as a "far below the envelope" draw (mu scale 0.11, 156 degC,
    MuModelError -0.19) that completed instead of reaching FAULT_SAFE: the bench clamps the
    facing mu at its physical floor (params/bench_conventional.toml mu_min = 0.15, a charred
    facing), so the scale puts both facings at 0.15, half the design minimum. This test said
    then that completing was right, like the hot-disk launch the robust controller carries. Since
    the mu adaptation observes the facings (2026-12-25) the firmware tells the two apart: one
    faded disk is carried with more clamp (the campaign's hot_disk rows), both facings below
    0.8 x mu_design_min in their latest slip phases is a pack outside its design, and the
    firmware enters FAULT_SAFE naming it (FAULT_MU_LOW1/2), as issue 11 asks outside the range."""
    from plant_sim.params import load_variant
    mu_floor = load_variant("conventional").friction.mu_min
    row = _run("downshift", "conventional", -0.19, 0.11, 156.0)
    assert row["mu_phys_shift_start"] == pytest.approx(mu_floor)     # the floor, not 0.11 x 0.36
    assert not row["completed"] and row["fault_safe"], row["reason"]
    assert row["fault_name"] in ("FAULT_MU_LOW1", "FAULT_MU_LOW2"), (row["fault_name"], row["reason"])


#: the big profiles are 22 full bench runs: opt-in (BRDCT_BIG_PROPERTIES=1), not in the default suite
_BIG = pytest.mark.skipif(os.environ.get("BRDCT_BIG_PROPERTIES") != "1",
                          reason="big property profile: set BRDCT_BIG_PROPERTIES=1")


@_BIG
@pytest.mark.slow
@settings(max_examples=16, **_FAST)
@given(case=inside)
def test_shift_inside_the_envelope_completes_big(case):
    _check_inside(case)


@_BIG
@pytest.mark.slow
@settings(max_examples=6, **_FAST)
@given(case=outside)
def test_shift_far_below_the_envelope_reaches_the_safe_state_big(case):
    _check_outside(case)
