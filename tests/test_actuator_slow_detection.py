"""A slow actuator (issue 11 sec 4, docs/faults.md row ``actuator_slow``): a screw that moves,
but persistently slower than its motor current and the measured force say, by less than the
per-tick encoder speed limit. The actuator plausibility's window mean of the speed residual over
consecutive fresh sensor frames finds it; the per-tick check (25 mm/s) alone did not: on the
conventional pack in the inertia phase the loop keeps the slowed screw moving at 10-20 mm/s and the
per-tick residual stayed at 10-18 mm/s (undetected on 5173fe4)."""
from __future__ import annotations

import math

import pytest

from firmware_py.actuator_control import ActuatorMode, ClutchActuatorController
from firmware_py.actuator_plausibility import ActuatorPlausibility
from firmware_py.calibration import default_calibration_path, load_calibration
from firmware_py.torque_observer import ClutchTorqueObserver

TICK = 0.0005
VARIANTS = ("brdct", "conventional")


def _parts(variant):
    cal = load_calibration(default_calibration_path(variant))
    obs = ClutchTorqueObserver(cal, 1)
    ctrl = ClutchActuatorController(cal, 1, observer=obs)
    return cal, obs, ctrl, ActuatorPlausibility(cal, TICK)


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
    """150 N of unbalance accelerates a free screw at ~0.7 m/s^2; the slow screw is held at
    10 mm/s. The per-tick residual stays below its 25 mm/s limit (the model is pulled to the
    encoder with tau = 20 ms: ~a tau = 14 mm/s), the 10-tick mean exceeds 7.5 mm/s: implausible,
    debounced, within 20 ms of the screw reaching its cap."""
    first, r_max, pl = _run(variant, 150.0, 200, v_cap=0.010)
    assert r_max < pl.v_residual_max, r_max          # the per-tick check alone misses it
    t_cap = 0.010 / ((150.0 - 8.0) / 200.0) / TICK     # ticks until the screw hits 10 mm/s (~28)
    assert first >= 0 and first - t_cap < 0.020 / TICK, (first, t_cap)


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
    """Sensor frames arriving late or twice (the BENCH_SENSORS.Tick not advancing by one) shift the
    encoder's time base by a tick: the window restarts there and judges only consecutive fresh
    frames, so a healthy screw at speed with a jittering bus is not flagged (the bus_delay row's
    warning 43 stays the only code)."""
    cal = load_calibration(default_calibration_path(variant))
    a = cal.actuator
    v = 0.1
    net = a.coulomb_friction_N + a.viscous_friction_Ns_per_m * v
    ticks = []
    st = 1000
    for t in range(1500):
        # every 7th tick the frame is late (the same frame again), then two arrive at once
        st += 0 if t % 7 == 3 else (2 if t % 7 == 4 else 1)
        ticks.append(st)
    first, r_max, pl = _run(variant, net, 1500, v0=v, sensor_ticks=ticks)
    assert first == -1
    # the restart itself: a repeated frame empties the window
    pl.sensor_tick = st
    pl._window(0, 0.05, True)
    assert pl._r_count[0] == 0 and pl.v_residual_mean[0] == 0.0


def test_conventional_slow_actuator_in_the_inertia_phase_is_detected_within_20_ms():
    """The campaign row (lockstep bench, launch + up-shift, clutch 2 at 10 % speed 50 ms into the
    inertia phase): code 32 within 20 ms, FAULT_SAFE and the safe state; undetected on 5173fe4."""
    from firmware_py import fault_monitor as fm
    from tools.analysis.fault_campaign import run_case
    row = run_case("actuator_slow", "inertia", "conventional")
    assert not row.crash, row.error
    assert row.code == fm.FAULT_ENC_FORCE2 and row.detection_ms <= 20.0, (row.code, row.detection_ms)
    assert row.reaction.startswith("FAULT_SAFE") and row.safe_state
