"""Per-clutch actuator control on the reference pack + actuator (tests/_reference_pack.py):
torque steps for both variants, the mu-free vs mu-based inverse model under mu error, OPEN,
HOLD_CLOSED, FORCE ramps, the part-friction disturbance observer, and allocation freedom."""
from __future__ import annotations

import dataclasses
import gc
import statistics

import pytest
from _alloc import assert_allocation_free

from _reference_pack import RC, ReferenceBench, reference_calibration
from firmware_py.actuator_control import ActuatorMode, ClutchActuatorController, DriverMode

from firmware_py.disturbance_observer import ForceSensorDisturbanceObserver

CAL = reference_calibration("brdct")          # the reference hardware, not the identified file
CAL_CONV = reference_calibration("conventional")
DT = 0.0005


def _cal(variant):
    return CAL if variant == "brdct" else CAL_CONV


def run_torque(variant, target, *, mu=0.35, inverse_model=None, mu_model_error=0.0, t_end=0.6,
               e_pf=0.0, noise=0.0, quantise=False, dob=None, slip_sign=1.0, cal=None):
    cal = cal or _cal(variant)
    bench = ReferenceBench(variant, mu=mu, slip_sign=slip_sign, e_pf=e_pf, noise_N=noise, quantise=quantise)
    ctl = ClutchActuatorController(cal, 1, inverse_model=inverse_model, disturbance_observer=dob)
    ctl.set_mu_model_error(mu_model_error)
    rows = []
    for _ in range(int(round(t_end / DT))):
        ctl.set_torque(target)
        i = ctl.step(bench.encoder_count(), bench.force_measured(), DT)
        bench.step(i, DT)
        rows.append((bench.t, bench.torque(), ctl.observer.T_mufree, ctl.observer.T_conv, i))
    return rows, ctl, bench


def settle_time(rows, final, tol):
    """First time after which |T - final| stays <= tol."""
    for k in range(len(rows)):
        if all(abs(r[1] - final) <= tol for r in rows[k:]):
            return rows[k][0]
    return None


@pytest.mark.parametrize("mu", [0.3, 0.5])
@pytest.mark.parametrize("target", [40.0, 150.0])
def test_brdct_mu_free_torque_step(mu, target):
    """BR-DCT, inverse eq 15 + force loop: from fully open, a torque step reaches +-5 % within
    0.30 s (approach ~75 ms, then ~65 ms on the disk at 150 Nm, ~160 ms at 40 Nm where the soft
    cushion start lowers the loop stiffness) for any disk mu in 0.3..0.5, overshoots < 8 %,
    and the steady error of the true torque is < 0.5 Nm - without knowing mu."""
    rows, ctl, _ = run_torque("brdct", target, mu=mu)
    final = statistics.mean(r[1] for r in rows[-200:])
    assert abs(final - target) < 0.5
    t5 = settle_time(rows, target, 0.05 * target)
    assert t5 is not None and t5 < 0.30, t5
    assert max(r[1] for r in rows) < 1.08 * target
    assert ctl.engaged and max(abs(r[4]) for r in rows) <= CAL.actuator.current_limit_A


@pytest.mark.parametrize("target", [40.0, 150.0])
def test_conventional_eq34_torque_step(target):
    """Conventional pack, inverse eq 34 -> N* -> position, PID + force feed-forward: the model torque
    (eq 34) settles within +-5 % in 0.20 s (overshoot < 15 %) and to < 0.5 Nm; the true torque then equals
    target * mu_disk / mu_table, because eq 34 cannot know the disk's mu (sec 3.3.3)."""
    mu = 0.35
    rows, ctl, bench = run_torque("conventional", target, mu=mu)
    model = statistics.mean(r[3] for r in rows[-200:])
    assert abs(model - target) < 0.5
    true_final = statistics.mean(r[1] for r in rows[-200:])
    mu_tab = ctl.observer.mu_table_value
    assert true_final == pytest.approx(target * mu / mu_tab, rel=0.01)
    t5 = settle_time(rows, true_final, 0.05 * true_final)
    assert t5 is not None and t5 < 0.20, t5
    assert max(r[1] for r in rows) < 1.15 * true_final


def test_conventional_torque_ramp_is_tracked_without_an_acceleration_bias():
    """Conventional pack, a torque ramp like the torque phase's (5 -> 25 Nm in 0.25 s after a
    settled 5 Nm): the position target then moves ~2.5 mm/s, less than a creep step per tick.
    The profiled reference must follow it at its pace: when each arrival zeroed the reference's
    speed, it restarted from rest every few ticks and the m_eq a_ref of each restart was fed
    forward (the stops never were): the 197 kg equivalent mass's +0.6 kN kicks pushed the
    actuator 0.41 mm past its reference. Checked: during the ramp the encoder stays within
    0.1 mm of the reference and the eq-34 model torque within 2 Nm of the ramp."""
    cal = CAL_CONV
    bench = ReferenceBench("conventional", mu=0.35)
    ctl = ClutchActuatorController(cal, 1)
    worst_x = worst_t = 0.0
    n_hold, n_ramp = int(0.4 / DT), int(0.25 / DT)
    for k in range(n_hold + n_ramp):
        target = 5.0 if k < n_hold else 5.0 + 20.0 * (k - n_hold) / n_ramp
        ctl.set_torque(target)
        i = ctl.step(bench.encoder_count(), bench.force_measured(), DT)
        bench.step(i, DT)
        if k >= n_hold + 100:          # after the ramp's first 50 ms (the torque rate limit)
            worst_x = max(worst_x, abs(ctl.x_r - ctl.position_ref))
            worst_t = max(worst_t, abs(ctl.observer.T_conv - target))
    assert worst_x < 1e-4, worst_x
    assert worst_t < 2.0, worst_t


def test_position_mu_inverse_model_transfers_mu_error_mu_free_does_not():
    """Sec 3.4 tie-up mechanism: with the disk's mu 20 % above the actuator model's
    (mu_disk = 1.2 mu_model), the position_mu inverse model delivers ~1.2x the requested torque
    (+20 %) on both variants, while the mu-free eq-15 force path delivers the target (< 1 %)."""
    target = 80.0
    mu_disk = 1.2 * CAL.friction_model.mu_model
    for variant in ("brdct", "conventional"):
        rows, _, _ = run_torque(variant, target, mu=mu_disk, inverse_model="position_mu")
        ratio = statistics.mean(r[1] for r in rows[-200:]) / target
        assert ratio == pytest.approx(1.2, abs=0.02), variant
    rows, _, _ = run_torque("brdct", target, mu=mu_disk)
    assert statistics.mean(r[1] for r in rows[-200:]) / target == pytest.approx(1.0, abs=0.01)


def test_injected_mu_model_error_acts_on_mu_models_only():
    """MuModelError (DBC) = 1/1.2 - 1 makes the position_mu model under-estimate mu by 1/1.2:
    with the disk at mu_model the torque is +20 %; the mu-free path ignores the injection."""
    target = 80.0
    err = 1.0 / 1.2 - 1.0
    mu_disk = CAL.friction_model.mu_model
    rows, _, _ = run_torque("brdct", target, mu=mu_disk, inverse_model="position_mu", mu_model_error=err)
    assert statistics.mean(r[1] for r in rows[-200:]) / target == pytest.approx(1.2, abs=0.02)
    rows, _, _ = run_torque("brdct", target, mu=mu_disk, mu_model_error=err)
    assert statistics.mean(r[1] for r in rows[-200:]) / target == pytest.approx(1.0, abs=0.01)


def test_negative_torque_mu_free():
    """Negative clutch torque (power-source braking, eq 12): the mu-free loop holds -60 Nm on a
    pack slipping backwards (G_inv branch) without a mu model."""
    rows, _, _ = run_torque("brdct", -60.0, mu=0.4, slip_sign=-1.0)
    assert statistics.mean(r[1] for r in rows[-200:]) == pytest.approx(-60.0, abs=0.5)


def test_naive_force_loop_on_inverse_eq15_is_unstable():
    """Why the outer torque loop: with k_T below 1/K (here 0.5/K, validation bypassed) the force
    loop on F_a*(theta) = inverse eq 15 at the measured theta is positive position feedback: the
    torque runs away from the target instead of settling (self-energising slope mu R_c dN/dx / K)."""
    k = CAL.pack.compression_per_q + CAL.pack.lever_L0 * CAL.pack.R_a
    bad = dataclasses.replace(CAL, control=dataclasses.replace(
        CAL.control, torque_force_gain_N_per_Nm=0.5 / k, torque_ki_N_per_Nm_s=0.0))
    rows, _, _ = run_torque("brdct", 60.0, cal=bad, t_end=0.5)
    tail = [r[1] for r in rows[-200:]]
    assert max(abs(t - 60.0) for t in tail) > 30.0
    rows, _, _ = run_torque("brdct", 60.0, t_end=0.5)
    assert max(abs(r[1] - 60.0) for r in rows[-200:]) < 1.0


@pytest.mark.parametrize("variant", ["brdct", "conventional"])
def test_open_mode_confirms_open(variant):
    """OPEN after an engaged torque: the actuator retracts, torque reaches 0 and is_open is set
    from the encoder within 0.15 s at a retract speed below the actuator's 0.2 m/s (open damping
    brakes it); is_open is False while engaged and the driver mode is RETRACT."""
    cal = _cal(variant)
    bench = ReferenceBench(variant, mu=0.4)
    ctl = ClutchActuatorController(cal, 1)
    for _ in range(600):
        ctl.set_torque(100.0)
        bench.step(ctl.step(bench.encoder_count(), bench.force_measured(), DT), DT)
    assert bench.torque() > 90.0 and not ctl.is_open
    assert ctl.driver_mode == DriverMode.CURRENT
    t_open = None
    for k in range(600):
        ctl.set_open()
        i = ctl.step(bench.encoder_count(), bench.force_measured(), DT)
        bench.step(i, DT)
        assert abs(bench.v) < 0.2
        if ctl.is_open and t_open is None:
            t_open = (k + 1) * DT
            assert bench.torque() == 0.0
    assert t_open is not None and t_open < 0.15, t_open
    assert ctl.mode == ActuatorMode.OPEN and ctl.driver_mode == DriverMode.RETRACT
    assert bench.x < ctl.x_touch - cal.control.open_margin_m


def test_hold_closed_reaches_clamp_force():
    """HOLD_CLOSED: full clamp = force loop to hold_closed_force_N (+-1 %), approach through the kiss point."""
    bench = ReferenceBench("brdct", mu=0.4)
    ctl = ClutchActuatorController(CAL, 2)
    for _ in range(1200):
        ctl.set_hold_closed()
        bench.step(ctl.step(bench.encoder_count(), bench.force_measured(), DT), DT)
    assert bench.force_true() == pytest.approx(CAL.control.hold_closed_force_N, rel=0.01)


def test_force_mode_follows_rate_limited_ramp():
    """FORCE with a 2000 N/s rate limit (DBC ActuatorRampRate): once past the soft start of the
    cushion (t > 0.35 s; before that the velocity damping makes it lag by up to ~80 N) the force
    follows the ramp reference within 10 N, and settles on the 900 N target within 2 N."""
    bench = ReferenceBench("brdct", mu=0.35)
    ctl = ClutchActuatorController(CAL, 1)
    ctl.set_force_rate_limit(2000.0)
    worst = 0.0
    for k in range(1400):
        ctl.set_force(900.0)
        bench.step(ctl.step(bench.encoder_count(), bench.force_measured(), DT), DT)
        if k * DT > 0.35 and ctl.force_ref < 890.0:
            worst = max(worst, abs(bench.force_true() - ctl.force_ref))
    assert 0.0 < worst < 10.0
    assert bench.force_true() == pytest.approx(900.0, abs=2.0)


def test_current_saturates_and_integrators_stay_bounded():
    """An unreachable torque (600 Nm) saturates the current at the limit; the integrator is held
    (anti-windup), so dropping the target to 50 Nm recovers within 0.15 s without a large dip."""
    bench = ReferenceBench("brdct", mu=0.3)
    ctl = ClutchActuatorController(CAL, 1)
    currents = []
    for _ in range(1000):
        ctl.set_torque(600.0)
        i = ctl.step(bench.encoder_count(), bench.force_measured(), DT)
        currents.append(i)
        bench.step(i, DT)
    assert max(abs(i) for i in currents) == CAL.actuator.current_limit_A
    assert abs(ctl.torque_int) <= CAL.control.torque_integral_limit_N
    rows = []
    for _ in range(600):
        ctl.set_torque(50.0)
        bench.step(ctl.step(bench.encoder_count(), bench.force_measured(), DT), DT)
        rows.append((bench.t, bench.torque()))
    t_rec = settle_time([(t, T) for t, T in rows], 50.0, 2.5)
    assert t_rec is not None and t_rec - rows[0][0] < 0.15
    assert min(T for _, T in rows) > 25.0


def test_disturbance_observer_reduces_eq15_error_on_force_ramp():
    """Force ramp 200 -> 900 N with a 5 % part-friction sensor error: the DOB estimates e_pf
    (within 30 %) and cuts the RMS eq 15 torque error by more than half (measured: 4.6 -> 1.9 Nm)."""
    results = {}
    for enabled in (False, True):
        bench = ReferenceBench("brdct", mu=0.35, e_pf=0.05, noise_N=0.3, quantise=True)
        dob = ForceSensorDisturbanceObserver(CAL, 1, enabled=enabled)
        ctl = ClutchActuatorController(CAL, 1, disturbance_observer=dob)
        errs = []
        for k in range(4000):
            t = k * DT
            ctl.set_force(200.0 + 700.0 * min(1.0, max(0.0, (t - 0.2) / 1.5)))
            bench.step(ctl.step(bench.encoder_count(), bench.force_measured(), DT), DT)
            if t > 0.5:
                errs.append(ctl.observer.T_mufree - bench.torque())
        results[enabled] = (statistics.fmean(e * e for e in errs) ** 0.5, dob.e_hat)
    rms_off, e_off = results[False]
    rms_on, e_on = results[True]
    assert rms_off > 3.0                      # the uncorrected error is the sensor's ~5 %
    assert rms_on < 0.5 * rms_off
    assert e_on == pytest.approx(0.05, rel=0.3)
    assert e_off == pytest.approx(0.05, rel=0.3)   # disabled: estimates, but does not correct


def test_part_friction_limit_cycle_and_dob():
    """Closed-loop torque hold with 5 % part friction: the sensor error acts as negative friction in
    the eq-15 loop and drives a limit cycle of the true torque (> 8 Nm peak-to-peak at 80 Nm);
    with the DOB correcting F_a the cycle shrinks below 4 Nm peak-to-peak, mean within 1 Nm."""
    spans = {}
    for enabled in (False, True):
        dob = ForceSensorDisturbanceObserver(CAL, 1, enabled=enabled)
        rows, _, _ = run_torque("brdct", 80.0, e_pf=0.05, noise=0.3, quantise=True, dob=dob, t_end=2.0)
        tail = [r[1] for r in rows[2000:]]
        spans[enabled] = (max(tail) - min(tail), statistics.mean(tail))
    assert spans[False][0] > 8.0
    assert spans[True][0] < 4.0
    assert spans[True][1] == pytest.approx(80.0, abs=1.0)


def test_constructor_rejects_impossible_configuration():
    """mu_free needs eq 15 (BR-DCT only); unknown inverse models and MuModelError outside the DBC range are refused."""
    with pytest.raises(ValueError, match="mu_free.*brdct"):
        ClutchActuatorController(CAL_CONV, 1, inverse_model="mu_free")
    with pytest.raises(ValueError, match="inverse_model must be one of"):
        ClutchActuatorController(CAL, 1, inverse_model="magic")
    ctl = ClutchActuatorController(CAL, 1)
    with pytest.raises(ValueError, match="MuModelError"):
        ctl.set_mu_model_error(1.5)
    with pytest.raises(ValueError, match="clutch_index"):
        ClutchActuatorController(CAL, 3)


@pytest.mark.parametrize("variant, inverse_model", [("brdct", "mu_free"), ("brdct", "position_mu"),
                                                    ("conventional", "eq34")])
def test_step_is_allocation_free(variant, inverse_model):
    """step() (with the owned observer and an enabled DOB) over 10,000 ticks cycling through all
    modes creates no lasting blocks and triggers no gc. Inputs are a recorded closed-loop trace."""
    cal = _cal(variant)
    bench = ReferenceBench(variant, mu=0.4, e_pf=0.05)
    rec = ClutchActuatorController(cal, 1, inverse_model=inverse_model)
    counts, forces = [], []
    for k in range(512):
        rec.set_torque(60.0 if k < 400 else 0.0)
        bench.step(rec.step(bench.encoder_count(), bench.force_measured(), DT), DT)
        counts.append(bench.encoder_count())
        forces.append(bench.force_measured())
    ctl = ClutchActuatorController(cal, 1, inverse_model=inverse_model,
                                   disturbance_observer=ForceSensorDisturbanceObserver(cal, 1, enabled=True))
    out = [0.0]

    def tick(k):
        j = k & 511
        phase = (k >> 9) % 5
        if phase == 0:
            ctl.set_torque(60.0)
        elif phase == 1:
            ctl.set_force(500.0)
        elif phase == 2:
            ctl.set_position(0.007)
        elif phase == 3:
            ctl.set_hold_closed()
        else:
            ctl.set_open()
        out[0] = ctl.step(counts[j], forces[j], DT)
    assert_allocation_free(tick)
    assert abs(out[0]) <= cal.actuator.current_limit_A


def test_mu_table_eq34_inverse_uses_RcN():
    """Consistency of the conventional inverse: at steady state N(theta_m) = T*/(mu_table R_c)."""
    rows, ctl, bench = run_torque("conventional", 100.0, mu=0.4)
    assert ctl.observer.N == pytest.approx(100.0 / (ctl.observer.mu_table_value * RC), rel=0.01)
