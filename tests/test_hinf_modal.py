"""The modal (real Jordan, 1x1 and 2x2 blocks) realisation of the H-inf controller that the
firmware runs is the synthesised controller: same frequency response (K_inf_neg alone, and the
whole cascade against the file's single state space K) over a frequency grid up to Nyquist,
same time response as the dense form to rounding (including saturation and anti-windup),
and its eigenvector basis is well conditioned (the classic trap of modal forms)."""

from __future__ import annotations

import json

import control as ct
import numpy as np
import pytest

from firmware_py.shift_controller import DEFAULT_COEFFICIENTS, HinfShiftController, load_hinf_coefficients
from tools.design import hinf

TS = 0.0005


@pytest.fixture(scope="module")
def coeffs():
    return load_hinf_coefficients(DEFAULT_COEFFICIENTS)


def _ss(block, dt=TS):
    return ct.ss(np.array(block.A), np.array(block.B), np.array(block.C), np.array(block.D), dt)


def _modal_ss(m, dt=TS):
    """The modal block as a state space: M = blockdiag(l | [[a, b], [-b, a]])."""
    n = m.n
    M = np.zeros((n, n))
    k = 0
    for blk in m.blocks:
        if len(blk) == 1:
            M[k, k] = blk[0]
            k += 1
        else:
            a, b = blk
            M[k:k + 2, k:k + 2] = [[a, b], [-b, a]]
            k += 2
    return ct.ss(M, np.array(m.B), np.array(m.C), np.array(m.D), dt)


def _freq_grid():
    return np.logspace(-2, np.log10(0.999 * np.pi / TS), 400)      # 0.01 rad/s .. Nyquist


def _response(sys_, w):
    return np.asarray(ct.frequency_response(sys_, w).complex)     # (out, in, freq)


def test_modal_blocks_are_the_eigenvalues_and_basis_is_well_conditioned(coeffs):
    m = coeffs.K_inf_neg_modal
    ev = np.linalg.eigvals(np.array(coeffs.K_inf_neg.A))
    modal_ev = []
    for blk in m.blocks:
        modal_ev += [blk[0]] if len(blk) == 1 else [blk[0] + 1j * blk[1], blk[0] - 1j * blk[1]]
    assert np.allclose(np.sort_complex(np.array(modal_ev)), np.sort_complex(ev), rtol=0, atol=1e-12)
    T = np.array(m.T)
    cond = np.linalg.cond(T)
    assert cond == pytest.approx(m.eigenvector_condition, rel=1e-6)
    # the synthesised K_inf has a near-repeated complex pair (2.3e-5 apart); the basis stays
    # usable: rounding grows by cond(T) ~ 7e2, i.e. ~1e-13 relative
    assert cond < 1e4
    # T really diagonalises A into those blocks
    M = np.asarray(_modal_ss(m).A)
    assert np.max(np.abs(np.linalg.solve(T, np.array(coeffs.K_inf_neg.A) @ T) - M)) < 1e-12


def test_modal_frequency_response_equals_the_synthesised_block(coeffs):
    w = _freq_grid()
    dense = _response(_ss(coeffs.K_inf_neg), w)
    modal = _response(_modal_ss(coeffs.K_inf_neg_modal), w)
    scale = np.max(np.abs(dense), axis=2, keepdims=True)     # per channel
    # 1e-9: evaluating the dense form's response itself differs by ~2e-10 between
    # python-control and a plain numpy solve; modal vs dense measured 1.2e-10
    assert np.max(np.abs(modal - dense) / scale) < 1e-9


def test_modal_cascade_frequency_response_equals_K(coeffs):
    """W_dec diag(W_slip, W_Td) K_inf_neg(modal) is the file's whole controller K (eq 29)."""
    w = _freq_grid()
    weights = ct.append(_ss(coeffs.W_slip), _ss(coeffs.W_Td))
    dec = ct.ss([], [], [], [[1.0, coeffs.d12], [0.0, 1.0]], TS)
    cascade = ct.series(_modal_ss(coeffs.K_inf_neg_modal), weights, dec)
    K = _response(_ss(coeffs.K), w)
    C = _response(cascade, w)
    # relative to the largest entry of K(jw) at each frequency (K has two integrators, so
    # its low-frequency entries span 1e-3..1e3); measured 3.4e-10 (the dense cascade: 9.5e-10)
    assert np.max(np.abs(C - K) / np.max(np.abs(K), axis=(0, 1), keepdims=True)) < 2e-9


def test_modal_and_dense_runtimes_agree_to_rounding(coeffs):
    """Same random errors and feed-forward (hitting both limits), entry from a non-zero
    command: every output of the modal runtime equals the dense one to rounding."""
    runs = {}
    for real in ("modal", "dense"):
        k = HinfShiftController(coeffs, realisation=real)
        k.set_limits(0.0, 40.0, 10.0, 60.0)          # narrow: both clamps and anti-windup act
        k.enter(30.0, 100.0, 20.0, 35.0, 18.0, 33.0)
        out = np.empty((4000, 2))
        r = np.random.default_rng(3)
        for i in range(4000):
            e0, e1 = r.standard_normal() * 3.0, r.standard_normal() * 40.0
            k.step(30.0 + e0, 30.0, 100.0 + e1, 100.0, 18.0, 33.0)
            out[i] = (k.T_ps_cmd, k.T_c2_cmd)
        runs[real] = (out, k.state_norm())
    out_m, norm_m = runs["modal"]
    out_d, norm_d = runs["dense"]
    assert np.any(out_d[:, 0] == 40.0) and np.any(out_d[:, 1] == 60.0)   # the limits were active
    assert np.any((out_d[:, 0] > 0.0) & (out_d[:, 0] < 40.0))            # ... and released
    assert np.max(np.abs(out_m - out_d)) / np.max(np.abs(out_d)) < 1e-11
    assert norm_m == pytest.approx(norm_d, rel=1e-9)                      # x = T z diagnostics


def test_generator_writes_the_modal_block(tmp_path):
    """The synthesis tool exports the modal block; it matches the dense block it was made from."""
    d = json.loads(DEFAULT_COEFFICIENTS.read_text())
    k = d["structure"]["K_inf_neg"]
    sys_d = ct.ss(np.array(k["A"]), np.array(k["B"]), np.array(k["C"]), np.array(k["D"]), TS)
    m = hinf.modal_realisation(sys_d)
    assert m == d["structure"]["K_inf_neg_modal"]


def test_ill_conditioned_basis_is_refused():
    """A nearly defective A (Jordan block perturbed by 1e-14) has a useless eigenvector basis:
    the generator raises instead of exporting it."""
    A = np.array([[0.9, 1.0], [1e-14, 0.9]])
    with pytest.raises(ValueError, match="condition"):
        hinf.modal_realisation(ct.ss(A, np.eye(2), np.eye(2), np.zeros((2, 2)), TS))


def test_unknown_realisation_is_named(coeffs):
    with pytest.raises(ValueError, match="realisation"):
        HinfShiftController(coeffs, realisation="sparse")
