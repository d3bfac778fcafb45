"""A slow actuator (issue 11 sec 4, docs/faults.md row ``actuator_slow``): a screw that moves,
but persistently slower than its motor current and the measured force say, by less than the
per-tick encoder speed limit. The actuator plausibility's window mean of the speed residual over
consecutive fresh sensor frames finds it; the per-tick check (25 mm/s) alone did not: on the
conventional pack in the inertia phase the loop keeps the slowed screw moving at 10-20 mm/s and the
per-tick residual stayed at 10-18 mm/s (undetected on a3e90b7)."""
from __future__ import annotations

import math

import pytest

from firmware_py.actuator_control import ActuatorMode
from firmware_py.calibration import default_calibration_path, load_calibration

# tests/test_actuator_plausibility.py's rig: calibration, observer, controller, plausibility
from test_actuator_plausibility import TICK, VARIANTS, _parts


def _run(variant, net_N, ticks, v_cap=math.inf, v0=0.0, sensor_ticks=None):
    """A screw on an engaged pack pushed by ``net_N`` of unbalance beyond the measured force,
    following m_eq dv/dt = net - F_c - c_v v (the firmware's own screw model) but never faster
    than ``v_cap`` [m/s] (a slow actuator); ``sensor_ticks``: the BENCH_SENSORS.Tick of each
    update (None: every update a new frame). Returns the first tick at which encoder_bad has held
    for the fault monitor's debounce (``encoder_force_ticks``; -1: never), the largest |per-tick
    residual| and the plausibility object."""
    cal, obs, ctrl, pl = _parts(variant)
    m = obs.maps
    q = m.q_from_normal_force(3000.0)
    f = m.actuator_force_model(q, 0.0) / m.force_lever
    ctrl.mode = int(ActuatorMode.TORQUE)
    ctrl.current_cmd_A = (f + net_N) / pl.kF
    a_ = cal.actuator
    x = m.travel_from_q(q)
    v = v0
    # the screw has been at v0 with this current for a while: the last tick's count, the model
    # speed tracking it and the driver's current settled (the test screw has no current lag)
    pl.enc_prev[0] = int(math.floor((x - v0 * TICK) / m.travel_per_count))
    pl.have_prev[0] = True
    pl.v_model[0] = v0
    pl.i_est[0] = ctrl.current_cmd_A
    first = -1
    r_max = 0.0
    run = 0
    for t in range(ticks):
        v += (net_N - a_.coulomb_friction_N - a_.viscous_friction_Ns_per_m * v) / a_.equivalent_mass_kg * TICK
        if v > v_cap:
            v = v_cap
        x += v * TICK
        if sensor_ticks is not None:
            pl.sensor_tick = sensor_ticks[t]
        obs.update(int(math.floor(x / m.travel_per_count)), f)
        pl.update(0, obs, ctrl, True, True)
        if t > 40:          # after the current-loop lag and the model's start (the fault monitor's
            r_max = max(r_max, abs(pl.v_residual[0]))      # debounce covers that start)
            run = run + 1 if pl.encoder_bad[0] else 0
            if run >= pl.encoder_ticks and first < 0:
                first = t
    return first, r_max, pl


@pytest.mark.parametrize("variant", VARIANTS)
def test_a_screw_slower_than_its_current_says_is_found_by_the_window_mean(variant):
    """150 N of unbalance accelerates a free screw at a = (150 N - F_c - c_v v) / m_eq
    (~0.7 m/s^2); the slow screw is held at 10 mm/s. The model is pulled to the encoder with
    gain g = dt / tau per tick, so the residual settles at -a tau (~14 mm/s) as
    a tau (1 - (1 - g)^k): below the 25 mm/s per-tick limit, but its window mean crosses
    7.5 mm/s after k = ln(1 - thr / (a tau)) / ln(1 - g) ticks. Implausible then, plus the
    window's lag ((n - 1) / 2 ticks), the fault monitor's debounce and 2 ticks of count
    quantisation; and not before the screw reaches its cap (the free acceleration up to there
    is what the current says)."""
    first, r_max, pl = _run(variant, 150.0, 200, v_cap=0.010)
    assert r_max < pl.v_residual_max, r_max          # the per-tick check alone misses it
    a_ = load_calibration(default_calibration_path(variant)).actuator
    a_free = (150.0 - a_.coulomb_friction_N) / a_.equivalent_mass_kg
    t_cap = 0.010 / a_free / TICK                     # ticks until the screw hits 10 mm/s
    a_cap = (150.0 - a_.coulomb_friction_N - a_.viscous_friction_Ns_per_m * 0.010) / a_.equivalent_mass_kg
    r_inf = a_cap * TICK / pl.v_gain                  # a tau
    k = math.log(1.0 - pl.v_mean_max / r_inf) / math.log(1.0 - pl.v_gain)
    bound = t_cap + k + (pl.mean_n - 1) / 2 + pl.encoder_ticks + 2
    assert t_cap < first <= bound, (first, t_cap, bound)
    assert pl.v_residual_mean[0] < -pl.v_mean_max     # slower than the current says: negative


@pytest.mark.parametrize("variant", VARIANTS)
def test_a_free_screw_with_the_same_current_is_plausible(variant):
    """The same current on a healthy screw (its speed rising to ~1.5 m/s^2 x t, then the model's
    cap): the window mean stays near zero (the count steps telescope to 1 count per window)."""
    first, r_max, pl = _run(variant, 150.0, 200)
    assert first == -1 and max(abs(pl.v_residual_mean[0]), 0.0) < 0.5 * pl.v_mean_max


@pytest.mark.parametrize("variant", VARIANTS)
def test_steady_healthy_motion_with_count_quantisation_is_plausible(variant):
    """A screw creeping at a few mm/s (0-2 counts per tick: the per-tick speed is quantised to
    3.3 mm/s) with its current balancing friction: the window mean stays within 1 count per window."""
    cal = load_calibration(default_calibration_path(variant))
    a = cal.actuator
    for v in (0.002, 0.005, 0.011):
        net = a.coulomb_friction_N + a.viscous_friction_Ns_per_m * v
        first, r_max, pl = _run(variant, net, 2000, v0=v)
        assert first == -1, (v, first)
        assert abs(pl.v_residual_mean[0]) < 0.5 * pl.v_mean_max


@pytest.mark.parametrize("variant", VARIANTS)
def test_late_or_repeated_frames_restart_the_window(variant):
    """Sensor frames that start arriving one tick late (the same BENCH_SENSORS.Tick again) and
    later on time again (the Tick advancing by two) shift the encoder's time base by a tick: at
    100 mm/s one step is a -100 / +100 mm/s residual that nothing cancels inside a 10-tick window
    (a 10 mm/s mean, above the 7.5 mm/s limit). The window restarts there and judges only
    consecutive fresh frames, so a healthy screw at speed with a jittering bus is not flagged
    (the bus_delay row's warning 43 stays the only code)."""
    cal = load_calibration(default_calibration_path(variant))
    a = cal.actuator
    v = 0.1
    net = a.coulomb_friction_N + a.viscous_friction_Ns_per_m * v
    ticks = []
    st = 1000
    for t in range(1500):
        # late for 20 ticks (entered by a repeated frame), on time for 20 (left by a 2-tick step)
        st += 0 if t % 40 == 20 else (2 if t % 40 == 0 and t > 0 else 1)
        ticks.append(st)
    first, r_max, pl = _run(variant, net, 1500, v0=v, sensor_ticks=ticks)
    assert first == -1
    # the restart itself: a repeated frame empties the window
    pl.sensor_tick = st
    pl._window(0, 0.05, True)
    assert pl._r_count[0] == 0 and pl.v_residual_mean[0] == 0.0


@pytest.mark.parametrize("variant", VARIANTS)
def test_a_sensor_gap_empties_the_window(variant):
    """After invalid sensors the window starts empty: the residual of before the gap is not
    carried (a 50 mm/s mean before, then ten frames of zero residual: mean 0, not 50 mm/s)."""
    cal, obs, ctrl, pl = _parts(variant)
    for _ in range(pl.mean_n):
        pl._window(0, 0.05, True)
    assert pl.v_residual_mean[0] == pytest.approx(0.05)
    pl.update(0, obs, ctrl, False, True)
    for _ in range(pl.mean_n):
        pl._window(0, 0.0, True)
    assert pl.v_residual_mean[0] == 0.0


def test_conventional_slow_actuator_in_the_inertia_phase_is_detected_within_20_ms():
    """The campaign row (lockstep bench, launch + up-shift, clutch 2 at 10 % speed 50 ms into the
    inertia phase): code 32 within 20 ms, FAULT_SAFE and the safe state; undetected on a3e90b7."""
    from firmware_py import fault_monitor as fm
    from tools.analysis.fault_campaign import run_case
    row = run_case("actuator_slow", "inertia", "conventional")
    assert not row.crash, row.error
    assert row.code == fm.FAULT_ENC_FORCE2 and row.detection_ms <= 20.0, (row.code, row.detection_ms)
    assert row.reaction.startswith("FAULT_SAFE") and row.safe_state


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("scenario", ("upshift-validation", "downshift"))
def test_healthy_shifts_keep_the_window_mean_at_half_its_limit(variant, scenario):
    """Fault-free lockstep shifts (the firmware's own residual, no bench value): the window mean
    of the speed residual stays below half of ``encoder_speed_mean_m_per_s`` on both clutches
    (measured max 3.1 mm/s, conventional down-shift, against 7.5: docs/faults.md), the encoder
    condition never holds and no FaultCode shows."""
    from tools.run.inprocess import InProcessBench
    b = InProcessBench(scenario, variant=variant)
    pl = b.app.supervision.plaus
    f = b.app.supervision.faults
    worst = 0.0
    full = 0
    codes = set()
    bad = 0
    try:
        while b.tick < 60000 and b.step():
            for k in (0, 1):
                if pl._r_count[k] == pl.mean_n:
                    full += 1
                    worst = max(worst, abs(pl.v_residual_mean[k]))
                bad += pl.encoder_bad[k]
            if f.status_code:
                codes.add(f.status_code)
    finally:
        b.close()
    assert full > 1000                     # the window was judged (both clutches move in a shift)
    assert worst < 0.5 * pl.v_mean_max, worst
    assert bad == 0 and not codes, (bad, codes)
