"""Physics of the bench plant (plant_sim), each test naming the equation it checks."""
from __future__ import annotations

import dataclasses
import gc
import math
import sys

import pytest

from plant_sim.bench import ACT_CURRENT, PS_OFF, PS_TORQUE, Bench
from plant_sim.clutch_pack import BallRampPackModel
from plant_sim.launch_experiment import run_launch
from plant_sim.params import load_variant
from plant_sim.sensors import BenchSensors
from plant_sim.tieup_scenario import _position_for_normal_force, run_tieup_plant


@pytest.fixture(scope="module")
def brdct():
    return load_variant("brdct")


@pytest.fixture(scope="module")
def conventional():
    return load_variant("conventional")


@pytest.fixture(scope="module")
def launch_fwd(brdct):
    return run_launch(brdct, "forward")


def _closed_bench(params, n_target=20000.0):
    """Bench with clutch 1 clamped far above any drivetrain torque (locked for good)."""
    b = Bench(params)
    b.act1.x = _position_for_normal_force(b, n_target)
    b.act1.stalled = True            # the actuator holds its position whatever the load
    return b


def test_eq8_normal_force_matches_simulated_pack_while_slipping(brdct):
    """Eq 8/9: N = G F_a - G_s F_s with the true mu holds for the slipping pack at equilibrium."""
    b = Bench(brdct)
    pack = b.pack
    for mu in (0.3, 0.4, 0.5):
        for x in (0.0065, 0.0070, 0.0075):
            theta = pack.theta_br(x)
            n = pack.normal_force(x)
            f_a = pack.actuator_force(x, mu * pack.R_c * n)   # slipping: T_c = mu R_c N
            n_eq8 = pack.gain(mu, theta) * f_a - pack.spring_gain(mu, theta) * pack.spring_force(theta)
            assert n_eq8 == pytest.approx(n, rel=1e-9)
            # eq 12 for negative torque
            f_a_neg = pack.actuator_force(x, -mu * pack.R_c * n)
            n_eq12 = (pack.gain_inv(mu, theta) * f_a_neg
                      - pack.spring_gain_inv(mu, theta) * pack.spring_force(theta))
            assert n_eq12 == pytest.approx(n, rel=1e-9)


def test_eq15_torque_from_sensors_within_sensor_error(brdct, launch_fwd):
    """Eq 15 from encoder + force sensor gives the verification torque to within the modelled
    force-sensor error (part friction 5 % of F_a, noise, 0.2 N quantisation) during the launch."""
    b = Bench(brdct)
    pack = b.pack
    sensors = BenchSensors(brdct.sensors, brdct.actuator.screw_lead)
    # rerun a short launch and compare sample by sample
    from plant_sim.local_servo import LocalPositionServo
    from plant_sim.bench import PS_SPEED
    servo = LocalPositionServo(b)
    b.brake_cmd = brdct.road_load.brake_torque_max
    b.set_power_source(PS_SPEED, 0.0, 38.7)
    worst_ratio = 0.0
    checked = 0
    for k in range(4000):
        t = b.t
        target = 0.0 if t < 0.5 else min(0.0069, 0.0055 + (t - 0.5) * 0.002)
        sensors.sample(b)
        b.set_actuator(1, ACT_CURRENT, servo.current(target, sensors.encoder[0], sensors.force[0], b.tick_s))
        b.step()
        x = sensors.encoder[0] * servo.m_per_count
        if pack.normal_force(x) < 300.0:
            continue
        est = pack.torque_from_force(x, sensors.force[0] * pack.p.force_sensor_lever)
        truth = b.T_c1
        f_true = b.act1.load
        theta = pack.theta_br(x)
        bound = pack.force_arm(theta) * (0.05 * abs(f_true) + 4 * 0.3 + 0.2) \
            + pack.rb_tan * (pack.normal_force(x + servo.m_per_count) - pack.normal_force(x)) + 0.5
        worst_ratio = max(worst_ratio, abs(est - truth) / bound)
        checked += 1
    assert checked > 1000
    assert worst_ratio <= 1.0, f"eq 15 error exceeded the sensor error bound by {worst_ratio:.2f}x"


def test_G_inv_below_G_for_all_mu(brdct):
    """Eq 9 vs eq 12: G_inv < G for every mu in 0.3..0.5 over the whole stroke (sec 2.1)."""
    pack = BallRampPackModel(brdct.pack)
    for i in range(21):
        mu = 0.3 + 0.01 * i
        for j in range(11):
            theta = pack.p.theta_max * j / 10
            assert pack.gain_inv(mu, theta) < pack.gain(mu, theta)
            assert pack.gain_inv(mu, theta) > 1.0        # constraint 2
    # section 3.3.1's expected ranges at the working point (L = 1.0)
    assert pack.gain(0.3, 0.0) == pytest.approx(5.87, abs=0.01)
    assert pack.gain(0.5, 0.0) == pytest.approx(23.47, abs=0.01)
    assert pack.gain_inv(0.3, 0.0) == pytest.approx(1.81, abs=0.01)
    assert pack.gain_inv(0.5, 0.0) == pytest.approx(1.47, abs=0.01)


def test_table2_G_and_Gs_inconsistencies_documented(brdct):
    """Table 2 G(0.3) = 8.87 would need L = 1.8, then G_inv(0.3) leaves 1.47..1.81; eq 9 gives
    G_s(0.3) ~ 2.6 at beta = 6 deg, not 0.10 (DESIGN.md sec 2)."""
    p = brdct.pack
    rb_tan = p.R_b * math.tan(p.alpha)
    L_needed = (8.87 * (rb_tan - 0.3 * p.R_c) - rb_tan) / p.R_a
    assert L_needed == pytest.approx(1.80, abs=0.02)
    g_inv_then = (rb_tan + L_needed * p.R_a) / (rb_tan + 0.3 * p.R_c)
    assert g_inv_then > 1.81 + 0.5
    g_s = (p.R_s * math.sin(p.beta_min) + rb_tan * math.cos(p.beta_min)) / (rb_tan - 0.3 * p.R_c)
    assert g_s == pytest.approx(2.62, abs=0.02)


def test_no_self_lock_with_table2_but_self_lock_when_constraint1_violated(brdct):
    """Constraint 1 (tan alpha > mu R_c / R_b): the Table 2 pack never self-locks in the launch;
    with alpha = 20 deg (limit mu = 0.357 < facing mu ~0.42) the plant detects and flags it."""
    b = Bench(brdct)
    assert b.pack.self_lock_mu == pytest.approx(0.567, abs=0.001)
    ok = run_launch(brdct, "forward", ramp_s=1.0)
    assert ok.summary()["mu_max"] < b.pack.self_lock_mu
    # plant flag: run the same launch on a bench with a 20 degree ramp
    alpha = math.radians(20.0)
    pack20 = dataclasses.replace(brdct.pack, alpha=alpha,
                                 release_travel_per_rad=brdct.pack.R_b * math.tan(alpha) + brdct.pack.R_a)
    p20 = dataclasses.replace(brdct, pack=pack20)
    bad = Bench(p20)
    assert bad.pack.self_locks(0.42)
    from plant_sim.local_servo import LocalPositionServo
    from plant_sim.bench import FLAG_SELF_LOCK_C1, PS_SPEED
    servo = LocalPositionServo(bad)
    sensors = BenchSensors(p20.sensors, p20.actuator.screw_lead)
    bad.brake_cmd = 3000.0
    bad.set_power_source(PS_SPEED, 0.0, 38.7)
    good = Bench(brdct)
    for b_, s_ in ((bad, sensors), (good, BenchSensors(brdct.sensors, brdct.actuator.screw_lead))):
        sv = servo if b_ is bad else LocalPositionServo(good)
        if b_ is good:
            good.brake_cmd = 3000.0
            good.set_power_source(PS_SPEED, 0.0, 38.7)
        x_touch = b_.pack.p.theta_touch * b_.pack.p.release_travel_per_rad
        for _ in range(3000):
            s_.sample(b_)
            target = 0.0 if b_.t < 0.5 else x_touch + 0.001
            b_.set_actuator(1, ACT_CURRENT, sv.current(target, s_.encoder[0], s_.force[0], b_.tick_s))
            b_.step()
    assert bad.flags & FLAG_SELF_LOCK_C1
    assert bad.self_lock_events >= 1
    assert not good.flags & FLAG_SELF_LOCK_C1


def test_both_clutches_open_no_torque_reaches_wheels(brdct):
    """Eqs 17-22 with T_c1 = T_c2 = 0: the PMSM spins up alone, the wheels and drive shaft stay still."""
    b = Bench(brdct)
    b.set_power_source(PS_TORQUE, 50.0, 0.0)
    for _ in range(2000):
        b.step()
    assert b.w_ps > 100.0
    assert b.T_c1 == 0.0 and b.T_c2 == 0.0
    assert b.w_v == 0.0 and b.w_d == 0.0 and b.T_d == 0.0


def test_locked_clutch_transmits_what_the_dynamics_need(brdct):
    """Stick phase: with clutch 1 locked, w_ps = i1 w_d and T_c1 = T_ps - J_ps dw_ps/dt (eq 17
    with the clutch-1 term), i.e. exactly the drivetrain's demand, well below the capacity."""
    b = _closed_bench(brdct)
    b.set_power_source(PS_TORQUE, 60.0, 0.0)
    prev_w = b.w_ps
    for k in range(3000):
        b.step()
        a_ps = (b.w_ps - prev_w) / b.tick_s
        prev_w = b.w_ps
        if k > 100:
            assert b.stuck1
            assert b.w_ps == pytest.approx(b.i1 * b.w_d, rel=1e-12, abs=1e-12)
            assert b.T_c1 == pytest.approx(b.T_ps - b.J_ps * a_ps, abs=0.05 * abs(b.T_ps) + 0.5)
    cap = b.friction1.static(b.temp1) * b.R_c * b.N1
    assert abs(b.T_c1) < cap
    assert b.w_v > 0.5            # the vehicle is driven


def test_energy_conserved_without_friction_and_damping(brdct):
    """Frictionless, undamped drivetrain (c_d = 0, no rolling/brake, clutch 1 locked): kinetic +
    drive-shaft strain energy is constant to integration accuracy (symplectic Euler)."""
    dtp = dataclasses.replace(brdct.drivetrain, c_d=0.0)
    road = dataclasses.replace(brdct.road_load, rolling_coeff=0.0, brake_torque_max=0.0)
    p = dataclasses.replace(brdct, drivetrain=dtp, road_load=road)
    b = _closed_bench(p)
    b.set_power_source(PS_OFF, 0.0, 0.0)
    b.w_v = 5.0
    b.w_d = 5.0
    b.w_ps = b.i1 * 5.0
    b.twist = 0.02                     # pre-twisted drive shaft: shuffle oscillation
    b.step()
    e0 = b.kinetic_energy()
    e_min = e_max = e0
    for _ in range(4000):
        b.step()
        e = b.kinetic_energy()
        e_min = min(e_min, e)
        e_max = max(e_max, e)
    assert b.stuck1
    assert (e_max - e_min) / e0 < 2e-3, f"energy varied by {(e_max - e_min) / e0:.2e}"


def test_tieup_conventional_gives_larger_negative_offgoing_torque(brdct, conventional):
    """Sec 2.2.2 / Fig 6: the same over-closing on-coming clutch drives the off-going clutch
    negative on both benches; the ball-ramp pack slips earlier (G_inv < G) so its peak negative
    torque is clearly smaller than the conventional pack's."""
    br = run_tieup_plant(brdct)
    conv = run_tieup_plant(conventional)
    assert br.peak_oncoming_torque_Nm > 40.0 and conv.peak_oncoming_torque_Nm > 40.0
    assert br.peak_negative_torque_Nm > 1.0          # tie-up happened on both
    assert conv.peak_negative_torque_Nm > 1.5 * br.peak_negative_torque_Nm
    assert br.offgoing_slip_time_s < conv.offgoing_slip_time_s or math.isnan(conv.offgoing_slip_time_s)


def test_launch_experiments_measure_G_and_G_inv(brdct, launch_fwd):
    """Eq 33 both ways (position+mu and force+position) agree within the force-sensor error,
    mu lies in 0.3..0.5, G is in the paper's 5.87..23.47 and G_inv in 1.47..1.81, G_inv < G."""
    fwd = launch_fwd.summary()
    bwd = run_launch(brdct, "backward").summary()
    assert 0.3 <= fwd["mu_min"] <= fwd["mu_max"] <= 0.5
    assert 0.3 <= bwd["mu_min"] <= bwd["mu_max"] <= 0.5
    assert 5.87 <= fwd["G_min"] <= fwd["G_max"] <= 23.47
    assert 1.47 <= bwd["G_inv_min"] <= bwd["G_inv_max"] <= 1.81
    assert bwd["G_inv_max"] < fwd["G_min"]
    assert fwd["G_method_rel_error_max"] < 0.10
    assert fwd["G_method_rel_error_mean"] > 0.005   # the part-friction error is visible


def test_bench_step_allocation_free(brdct):
    """Bench.step + sensor sampling create no lasting objects and trigger no gc collection."""
    b = _closed_bench(brdct)
    s = BenchSensors(brdct.sensors, brdct.actuator.screw_lead)
    b.set_power_source(PS_TORQUE, 30.0, 0.0)
    collections = []
    cb = lambda phase, info: collections.append(phase)  # noqa: E731
    for _ in range(500):
        b.step()
        s.sample(b)
    gc.callbacks.append(cb)
    try:
        before = sys.getallocatedblocks()
        for _ in range(10000):
            b.step()
            s.sample(b)
        after = sys.getallocatedblocks()
    finally:
        gc.callbacks.remove(cb)
    assert after - before < 50, f"allocated blocks grew by {after - before}"
    assert not collections


def test_slip_heat_reaches_the_clutch_thermal_model(brdct):
    """First law across modules: with the vehicle braked and clutch 1 clamped and slipping under
    the PMSM speed loop, the friction heat the clutch-1 thermal model receives equals the slip
    work |T_c1 slip_1| integrated tick by tick, and the bench's dissipation ledger less the
    drive-shaft damping (actuator stalled, wheels held); the surface ends hotter than the plate
    body, clutch 2 (open) stays at ambient."""
    from plant_sim.bench import PS_SPEED
    b = Bench(brdct)
    b.brake_cmd = brdct.road_load.brake_torque_max
    b.act1.x = _position_for_normal_force(b, 2500.0)
    b.act1.stalled = True
    b.set_power_source(PS_SPEED, 0.0, 38.7)
    slip_work = damping = 0.0
    for _ in range(4000):                    # 2 s
        b.step()
        slip_work += b.tick_s * abs(b.T_c1 * (b.w_ps - b.i1 * b.w_d))
        damping += b.tick_s * b.c_d * (b.w_d - b.w_v) ** 2
    assert b.T_c1 > 50.0 and not b.stuck1
    assert b.thermal1.heat_in == pytest.approx(slip_work, rel=0.005)
    assert b.thermal1.heat_in == pytest.approx(b.energy_dissipated - damping, rel=0.005)
    assert b.thermal1.T_s > b.thermal1.T_b + 5.0 > brdct.thermal.ambient + 5.0
    assert b.thermal2.heat_in == 0.0 and b.temp2 == brdct.thermal.ambient
    assert b.temp1 == b.thermal1.T_s


def test_launch_ramp_spans_a_mu_range_from_pressure_speed_and_heating(brdct, launch_fwd):
    """Facing physics in the plant-alone launch (sec 3.3.1): mu falls as the clamp pressure
    rises through the ramp and the surface heats, so mu spans > 0.012 (the old mu(slip, bulk T)
    gave 0.414..0.420, a 0.006 span); still inside the facing's 0.3..0.5."""
    s = launch_fwd.summary()
    assert s["mu_max"] - s["mu_min"] > 0.012
    assert launch_fwd.mu[-1] < launch_fwd.mu[0] - 0.01
    assert 0.3 < s["mu_min"] and s["mu_max"] < 0.5


def test_drive_line_damping_identified_from_table4(brdct):
    """Eq 22 damping from Table 4 (docs/paper_consistency.md #7): one decay rate sigma fits both
    25 % settling times (1.24 / 0.47 s) with the jerk ratio 21.98 / 11.24 as amplitude ratio;
    sigma = c_d/2 (1/J_in + 1/J_v) with 2nd gear locked gives the bench's c_d; the linear model
    then has zeta ~0.025 in 1st gear locked at ~2.5 Hz (the file's comment)."""
    import numpy as np
    t_conv, t_br, ratio = 1.24, 0.47, 21.98 / 11.24
    ln_a = t_br * math.log(ratio) / (t_conv - t_br)
    sigma = ln_a / t_br
    assert math.log(ratio) + ln_a == pytest.approx(sigma * t_conv)
    d = brdct.drivetrain
    j_in2 = d.J_out + d.i2 ** 2 * d.J_ps
    c_d = 2.0 * sigma / (1.0 / j_in2 + 1.0 / d.J_v)
    assert d.c_d == pytest.approx(c_d, rel=0.02)
    j_in1 = d.J_out + d.i1 ** 2 * d.J_ps
    A = np.array([[0.0, 1.0, -1.0], [-d.k_d / j_in1, -d.c_d / j_in1, d.c_d / j_in1],
                  [d.k_d / d.J_v, d.c_d / d.J_v, -d.c_d / d.J_v]])
    ev = [e for e in np.linalg.eigvals(A) if e.imag > 1e-9][0]
    assert abs(ev) / (2 * math.pi) == pytest.approx(2.55, abs=0.05)
    assert -ev.real / abs(ev) == pytest.approx(0.025, abs=0.002)


@pytest.mark.parametrize("variant", ["brdct", "conventional"])
def test_load_force_is_release_force_bit_for_bit(variant, brdct, conventional):
    """The substep's load (eq 15 balance, or eq 10 for the conventional pack) with N passed in
    equals release_force(x_r, T_c) exactly - same float, over the stroke, both torque signs,
    with the injected spring ageing and touch-point wear."""
    from plant_sim.clutch_pack import make_pack
    pack = make_pack(brdct if variant == "brdct" else conventional)
    for preload_scale, touch in ((1.0, 0.0), (0.8, 0.01)):
        if variant == "brdct":
            pack.spring_preload_scale = preload_scale
            pack.touch_offset = touch
        for k in range(200):
            x = 0.02 * k / 199
            for torque in (-60.0, 0.0, 13.7, 150.0):
                n = pack.normal_force(x)
                assert pack.load_force(x, n, torque) == pack.release_force(x, torque), (x, torque)
