"""The H-inf shift controller's straight-line kernels (firmware_py/shift_controller.py module
docstring) compute the same floats as the loop forms they replace: the generated modal step
and the weights' generated output/update are compared bit for bit (float.hex) with the loop
methods of the same class, over random error sequences that also drive both commands into
their limits (back-calculation active) and through bumpless re-entries and limit changes."""
from __future__ import annotations

import copy
import os
import pickle
import random
from pathlib import Path

import pytest

from firmware_py import shift_controller
from firmware_py.shift_controller import (DEFAULT_COEFFICIENTS, HinfShiftController, _Siso,
                                          load_hinf_coefficients)


@pytest.fixture(scope="module")
def coeffs():
    return load_hinf_coefficients(DEFAULT_COEFFICIENTS)


def _loop_twin(coeffs, anti_windup: bool, realisation: str = "modal") -> HinfShiftController:
    """A controller running the loop forms: the instance kernels removed, so the class's
    step / _Siso.output / _Siso.update are what runs."""
    c = HinfShiftController(coeffs, anti_windup=anti_windup, realisation=realisation)
    if "step" in vars(c):
        del c.step
    for w in (c._ws, c._wt):
        del w.output
        del w.update
    return c


def _state(c: HinfShiftController) -> list:
    vals = [c.T_ps_cmd, c.T_c2_cmd, *c._rz, *c._czr, *c._czi, *c._xk, *c._ws.x, *c._wt.x]
    return [float(v).hex() for v in vals] + [c.saturated]


def test_kernels_are_the_per_tick_path(coeffs):
    """The straight-line code is what the tick calls (the instance attributes shadow the
    loops), and it is generated from this file's coefficients: each appears as a literal."""
    c = HinfShiftController(coeffs)
    # named under firmware_py/: inside the allocation tracer's scope (tests/_alloc.py)
    fw_dir = str(Path(shift_controller.__file__).resolve().parent) + os.sep
    for fn, what in ((vars(c)["step"], "K_inf_neg modal step"), (c._wt.update, "weight update"),
                     (c._ws.output, "weight output")):
        assert fn.__code__.co_filename == f"{fw_dir}<hinf {what}>"
    modal = (*c._mD, *c._rl, *c._rb0, *c._rb1, *c._rc0, *c._rc1, *c._ca, *c._cb, *c._cb0r, *c._cb1r,
             *c._cb0i, *c._cb1i, *c._cc0r, *c._cc1r, *c._cc0i, *c._cc1i)
    missing = [v for v in modal if f"({float(v)!r})" not in c.kernel_source]
    assert not missing
    # the dense comparison realisation keeps its loop step (only the weights are generated)
    assert "step" not in vars(HinfShiftController(coeffs, realisation="dense"))


@pytest.mark.parametrize("anti_windup", [True, False])
@pytest.mark.parametrize("realisation", ["modal", "dense"])
def test_kernels_equal_the_loops_bit_for_bit(coeffs, anti_windup, realisation):
    fast = HinfShiftController(coeffs, anti_windup=anti_windup, realisation=realisation)
    ref = _loop_twin(coeffs, anti_windup, realisation)
    rng = random.Random(20261224)
    ps_lo, ps_hi = coeffs.T_ps_limits_Nm
    c2_lo, c2_hi = coeffs.T_c2_limits_Nm
    saturated = 0
    for episode in range(12):
        entry = (rng.uniform(-30, 30), rng.uniform(-300, 300), rng.uniform(ps_lo, ps_hi),
                 rng.uniform(c2_lo, c2_hi), rng.uniform(ps_lo, ps_hi), rng.uniform(c2_lo, c2_hi))
        for c in (fast, ref):
            c.enter(*entry)
        if episode % 3 == 2:
            lim = (ps_lo * 0.5, ps_hi * 0.5, c2_lo * 0.5 if c2_lo < 0 else c2_lo, c2_hi * 0.5)
            for c in (fast, ref):
                c.set_limits(*lim)
        scale = 10.0 ** rng.uniform(-2, 1.5)        # small errors to errors that saturate
        for k in range(400):
            args = (rng.gauss(0, 5 * scale), rng.gauss(0, 5 * scale), rng.gauss(0, 50 * scale),
                    rng.gauss(0, 50 * scale), rng.uniform(ps_lo, ps_hi), rng.uniform(c2_lo, c2_hi))
            fast.step(*args)
            ref.step(*args)
            assert _state(fast) == _state(ref), (episode, k)
            saturated += fast.saturated
    assert saturated > 100          # the limits and the back-calculation were exercised


def test_weight_kernels_equal_the_loops_for_every_weight(coeffs):
    """Both weights (W_slip: 1 state, W_Td: 5 states), output and update, alone."""
    rng = random.Random(7)
    for block, l_aw in ((coeffs.W_slip, coeffs.l_slip), (coeffs.W_Td, coeffs.l_Td)):
        fast = _Siso(block, l_aw, True)
        ref = _Siso(block, l_aw, True)
        del ref.output
        del ref.update
        fast.set_output(3.0)
        ref.set_output(3.0)
        for _ in range(2000):
            q = rng.gauss(0, 20)
            dw = rng.choice((0.0, rng.gauss(0, 30)))
            assert fast.output(q).hex() == ref.output(q).hex()
            fast.update(q, dw)
            ref.update(q, dw)
            assert [v.hex() for v in fast.x] == [v.hex() for v in ref.x]


@pytest.mark.parametrize("duplicate", [copy.deepcopy, lambda c: pickle.loads(pickle.dumps(c))])
def test_a_copied_controller_runs_its_own_state(coeffs, duplicate):
    """The kernels refer to their controller's state lists: a deep copy (or a pickled one)
    must step its own state, leaving the original where it was, and compute what the
    original computes from the same state."""
    a = HinfShiftController(coeffs)
    a.enter(2.0, 40.0, 60.0, 30.0, 55.0, 25.0)
    a.step(3.0, 2.0, 45.0, 40.0, 55.0, 25.0)
    before = _state(a)
    b = duplicate(a)
    for _ in range(50):
        b.step(3.0, 1.0, 50.0, 40.0, 55.0, 25.0)
    assert _state(a) == before
    assert b._rz is not a._rz and b._wt.x is not a._wt.x
    for _ in range(50):
        a.step(3.0, 1.0, 50.0, 40.0, 55.0, 25.0)
    assert _state(a) == _state(b)
