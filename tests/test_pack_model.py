"""The pack variant is a type: the calibration's ``variant`` picks the firmware pack model, and each
paper equation the tick uses (eqs 8-15, 34) matches the closed form on the test-only reference
hardware (tests/_reference_pack.py), written from the equations independently of firmware_py."""
from __future__ import annotations

import math

import pytest

from _reference_pack import RBT, RC, ReferencePack, reference_calibration
from firmware_py.pack_model import BallRampPackModel, ConventionalPackModel, make_pack_model

CAL = {v: reference_calibration(v) for v in ("brdct", "conventional")}
BR = make_pack_model(CAL["brdct"], 1)
CONV = make_pack_model(CAL["conventional"], 2)


def _x_in_cushion(variant, n=25):
    """Release travel from just past the touch point to ~1 mm of cushion compression [m]."""
    if variant == "brdct":
        x0, x1 = 0.040 * 0.1452, (0.040 + 0.001 / RBT) * 0.1452
    else:
        x0, x1 = 0.0021 * 4, (0.0021 + 0.001) * 4
    return [x0 + (x1 - x0) * (k + 1) / n for k in range(n)]


def test_calibration_variant_names_the_pack_class():
    assert type(BR) is BallRampPackModel and BR.has_mu_free
    assert type(CONV) is ConventionalPackModel and not CONV.has_mu_free
    assert BR.default_inverse_model == "mu_free" and CONV.default_inverse_model == "eq34"
    assert not hasattr(CAL["conventional"].pack, "alpha")          # no NaN-filled ball-ramp fields
    assert math.isinf(CONV.self_lock_mu) and BR.self_lock_mu == pytest.approx(RBT / RC)


@pytest.mark.parametrize("slip_sign", [1.0, -1.0])
@pytest.mark.parametrize("mu", [0.30, 0.40, 0.50])
def test_eq15_eq14_eq34_against_reference_closed_forms(mu, slip_sign):
    """Eq 15 (position + force, no mu) gives T_c = mu R_c N sign(slip); eq 14 gives mu sign(slip);
    eq 34 with the true mu gives |T_c|; inverse eq 15 returns the force that produced T_c."""
    ref = ReferencePack("brdct", mu=mu, slip_sign=slip_sign)
    for x in _x_in_cushion("brdct"):
        q = BR.q_from_travel(x)
        n = BR.normal_force(q)
        f_a = ref.actuator_force(x)
        f_s = BR.spring_force(q)
        assert n == pytest.approx(ref.normal_force(x), rel=1e-12)
        t = BR.torque_eq15(q, n, f_a, f_s)
        assert t == pytest.approx(ref.torque(x), rel=1e-9, abs=1e-9)
        assert BR.mu_eq14(t, n) == pytest.approx(mu * slip_sign, rel=1e-9)
        assert BR.torque_eq34(mu, n) == pytest.approx(abs(ref.torque(x)), rel=1e-12)
        assert BR.normal_force_eq34(abs(ref.torque(x)), mu) == pytest.approx(n, rel=1e-12)
        assert BR.actuator_force_eq15(q, n, f_s, t) == pytest.approx(f_a, rel=1e-9)
        # eq 8 / eq 12 solved for F_a: the same force from N and the signed mu
        assert BR.actuator_force_model(q, mu * slip_sign) == pytest.approx(f_a, rel=1e-9)


@pytest.mark.parametrize("mu", [0.30, 0.40, 0.50])
def test_gains_eq9_eq12_closed_form(mu):
    """G, G_s (eq 9) and G_inv, G_s,inv (eq 12): N = G F_a - G_s F_s for positive torque and
    N = G_inv F_a - G_s,inv F_s for negative torque on the reference pack; eq 10 gives 1."""
    for sign, g, gs in ((1.0, BR.gain_G, BR.gain_G_s), (-1.0, BR.gain_G_inv, BR.gain_G_s_inv)):
        ref = ReferencePack("brdct", mu=mu, slip_sign=sign)
        for x in _x_in_cushion("brdct")[::6]:
            q = BR.q_from_travel(x)
            n = g(mu, q) * ref.actuator_force(x) - gs(mu, q) * BR.spring_force(q)
            assert n == pytest.approx(ref.normal_force(x), rel=1e-9)
    assert CONV.gain_G(mu, 0.0) == CONV.gain_G_inv(mu, 0.0) == CONV.gain_G_s(mu, 0.0) == 1.0


def test_conventional_pack_eq10_and_no_eq15():
    """Eq 10: F_a = N + F_s, no mu; the conventional pack has no eq 15/14 and reports 0."""
    ref = ReferencePack("conventional", mu=0.4)
    for x in _x_in_cushion("conventional"):
        q = CONV.q_from_travel(x)
        n = CONV.normal_force(q)
        assert n == pytest.approx(ref.normal_force(x), rel=1e-12)
        assert CONV.actuator_force_model(q, 0.4) == pytest.approx(ref.actuator_force(x), rel=1e-12)
        assert CONV.measured_torque(q, n, ref.actuator_force(x), CONV.spring_force(q)) == 0.0
        assert CONV.mu_eq14(0.0, n) == 0.0
        assert CONV.torque_eq34(0.4, n) == pytest.approx(abs(ref.torque(x)), rel=1e-12)


@pytest.mark.parametrize("pack", [BR, CONV], ids=["brdct", "conventional"])
def test_hold_force_gives_the_capacity_at_the_design_mu(pack):
    """The clamp for torque T: at mu_design_min, its normal force carries exactly T (eq 34 inverse,
    then eq 8/9 or eq 10 for the force); repeated calls (cached) return the same float."""
    variant = pack.variant
    for torque in (20.0, 80.0, 150.0):
        f = pack.hold_force(torque)
        assert pack.hold_force(torque) == f
        # find q whose model force equals f, then its capacity
        lo, hi = pack.q_touch, pack.q_max
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if pack.actuator_force_model(mid, pack.mu_hold) / pack.force_lever < f:
                lo = mid
            else:
                hi = mid
        assert pack.torque_eq34(pack.mu_hold, pack.normal_force(lo)) == pytest.approx(torque, rel=1e-6), variant


def test_hold_force_cache_follows_the_touch_point():
    pack = make_pack_model(CAL["brdct"], 1)
    f0 = pack.hold_force(80.0)
    pack.q_touch += 0.002
    assert pack.hold_force(80.0) != f0
    pack.q_touch -= 0.002
    assert pack.hold_force(80.0) == pytest.approx(f0, rel=1e-12)


def test_variant_decisions_are_the_packs():
    """What used to be is_brdct branches in the tick: each pack answers for itself."""
    assert BR.control_torque(12.0, 30.0, -5.0) == 12.0           # eq 15 carries its sign
    assert CONV.control_torque(0.0, 30.0, -5.0) == -30.0          # eq 34 signed by the slip
    assert CONV.control_torque(0.0, 30.0, -0.5) == 30.0           # locked: drive direction
    assert BR.release_torque(3.0, -7.0) == 3.0                    # sec 3.2: eq 15
    assert CONV.release_torque(3.0, -7.0) == -7.0                 # sec 3.4: torque balance
    assert BR.model_torque(1.0, 2.0) == 1.0 and CONV.model_torque(1.0, 2.0) == 2.0
    assert CONV.zero_torque_residual(0.01, 500.0, 200.0) == 0.0
    assert CONV.mu_deviation(0.1, 0.4) == 0.0 and BR.mu_deviation(-0.5, 0.4) == pytest.approx(0.1)


def test_eq15_written_out_equals_its_arms_bit_for_bit():
    """torque_eq15 and zero_torque_residual write K(theta) and S(theta) out; they must be the
    same floats as R_b tan(a) N - F_a force_arm + F_s spring_arm over the stroke."""
    for k in range(101):
        q = BR.q_max * k / 100
        n = BR.normal_force(q)
        f_s = BR.spring_force(q)
        for f_a in (0.0, 850.0, 3100.5):
            assert BR.torque_eq15(q, n, f_a, f_s) == (BR.rb_tan * n - f_a * BR.force_arm(q)
                                                      + f_s * BR.spring_arm(q))
            assert BR.zero_torque_residual(q, f_a, f_s) == f_s * BR.spring_arm(q) - f_a * BR.force_arm(q)
