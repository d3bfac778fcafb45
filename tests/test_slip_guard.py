"""Slip guard (firmware_py/slip_guard.py): flare and tie-up in the torque/inertia phases are
detected from speeds and signed clutch torques within guard_confirm_ticks (3 ticks, 1.5 ms),
corrected on the clutch commands, never in the tie-up experiment, and never in a nominal shift
where the off-going clutch is still locked."""
from __future__ import annotations


import pytest

from firmware_py.calibration import default_calibration_path, load_calibration
from firmware_py.phases import Phase
from firmware_py.slip_guard import FLAG_FLARE, FLAG_TIEUP, SlipGuard
from firmware_py.tick_state import TickState
from test_downshift import UpThenDown
from tools.run.inprocess import InProcessBench

DT = 0.0005


def _state(phase=Phase.TORQUE_PHASE, direction=+1):
    st = TickState()
    st.sensors_valid = True
    st.pout.phase = int(phase)
    st.pout.shift_direction = direction
    st.pout.oncoming = 2 if direction > 0 else 1
    st.pout.offgoing = 1 if direction > 0 else 2
    st.pin.w_c1 = 100.0
    st.pin.w_c2 = 70.0
    st.pin.w_ps = 100.0
    return st


@pytest.mark.parametrize("variant", ["brdct", "conventional"])
def test_flare_detected_after_confirm_ticks_and_corrected(variant):
    """PS 6 rad/s above the (up-shift) off-going shaft: no flag for 2 ticks, the flag on the
    3rd, and the on-coming correction is gain * 6 rad/s (capped)."""
    cal = load_calibration(default_calibration_path(variant))
    c = cal.closed_loop
    g = SlipGuard(cal, 0.15, DT)
    st = _state()
    st.pin.w_ps = 100.0 + 2.0 * c.guard_flare_slip_rad_s
    for k in range(c.guard_confirm_ticks - 1):
        st.t = k * DT
        g.update(st, 0.0, True)
        assert g.flags == 0 and g.on_add_Nm == 0.0
    g.update(st, 0.0, True)
    assert g.flags == FLAG_FLARE
    assert g.on_add_Nm == pytest.approx(min(c.guard_max_correction_Nm,
                                            c.guard_flare_gain_Nm_per_rad_s * 2.0 * c.guard_flare_slip_rad_s))
    assert g.flare_detections == 1
    # the flare clears: the correction fades at the decay rate, the flag drops at once
    st.pin.w_ps = 100.0
    before = g.on_add_Nm
    g.update(st, 0.0, True)
    assert g.flags == 0
    assert g.on_add_Nm == pytest.approx(max(0.0, before - c.guard_decay_Nm_per_s * DT))


@pytest.mark.parametrize("variant", ["brdct", "conventional"])
def test_tieup_detected_from_the_locked_offgoing_clutchs_negative_torque(variant):
    """Off-going clutch locked, on-coming loaded, the off-going carrying -12 Nm (eq 15 on the
    BR-DCT, the PS torque balance on the conventional pack): a tie-up after 3 ticks, and the
    off-going target is lowered by those 12 Nm. With the off-going torque positive, none."""
    cal = load_calibration(default_calibration_path(variant))
    c = cal.closed_loop
    g = SlipGuard(cal, 0.15, DT)
    st = _state()
    st.T2_est = 20.0
    if variant == "brdct":
        st.T1_est = -12.0
    else:
        st.T1_est = 30.0            # eq 34 magnitude: not what the guard reads on this pack
        st.T_off_tb = -12.0
    for _ in range(c.guard_confirm_ticks):
        g.update(st, 0.0, True)
    assert g.flags == FLAG_TIEUP
    assert g.off_sub_Nm == pytest.approx(12.0)
    g2 = SlipGuard(cal, 0.15, DT)
    st.T1_est = st.T_off_tb = 8.0
    for _ in range(10):
        g2.update(st, 0.0, True)
    assert g2.flags == 0 and g2.tieup_detections == 0
    # the second signature: the PS decelerates beyond the threshold with the off-going clutch locked
    g3 = SlipGuard(cal, 0.15, DT)
    a = -1.5 * c.guard_tieup_decel_rad_s2
    for _ in range(c.guard_confirm_ticks):
        g3.update(st, a, True)
    assert g3.flags == FLAG_TIEUP
    assert g3.off_sub_Nm == pytest.approx(min(c.guard_max_correction_Nm, -0.15 * a))


def test_guard_is_off_in_the_tieup_experiment_and_outside_the_shift_phases():
    cal = load_calibration(default_calibration_path("brdct"))
    g = SlipGuard(cal, 0.15, DT)
    st = _state()
    st.pin.w_ps = 130.0
    for _ in range(10):
        g.update(st, 0.0, False)                 # active False: the tie-up experiment
    assert g.flags == 0 and g.on_add_Nm == 0.0
    st.pout.phase = int(Phase.ENGAGED)
    for _ in range(10):
        g.update(st, 0.0, True)
    assert g.flags == 0 and g.on_add_Nm == 0.0


def test_downshift_inertia_phase_raise_is_not_a_flare():
    """The power-on down-shift raises w_ps above the off-going shaft on purpose (inertia phase)."""
    cal = load_calibration(default_calibration_path("brdct"))
    g = SlipGuard(cal, 0.15, DT)
    st = _state(Phase.INERTIA_PHASE, -1)
    st.pin.w_ps = 90.0                      # between w_c2 = 70 (off-going) and w_c1 = 100
    for _ in range(10):
        g.update(st, 0.0, True)
    assert g.flags == 0


@pytest.mark.parametrize("variant", ["brdct", "conventional"])
def test_no_tieup_detection_in_a_nominal_up_and_down_shift(variant):
    """On the bench (in process), nominal calibration and disk: up-shift and power-on down-shift
    complete, the guard sees no tie-up, and it was in effect (closed_loop) all along."""
    bench = InProcessBench("upshift-validation", variant=variant)
    sc = UpThenDown("up-down", 3, 12.0, settle_after_s=0.3)
    bench.plant.scenario = sc
    sc.start(bench.plant.bench)
    st = bench.app.state
    seen_closed = False
    try:
        while bench.step():
            seen_closed = seen_closed or st.closed_loop
        summary = bench.plant.finish(bench.tick, None, 0.0)
    finally:
        bench.close()
    assert summary["success"], summary["reason"]
    assert seen_closed
    assert bench.app.control.guard.tieup_detections == 0


@pytest.mark.parametrize("variant", ["brdct", "conventional"])
def test_tieup_experiment_runs_without_the_robust_controller(variant):
    """Paper protocol (sec 3.4): in the tie-up experiment the robust controller is off for the
    whole run: no guard flag or correction, no mu adaptation (factor 1 in every log row), no
    part-friction DOB."""
    bench = InProcessBench("tieup", variant=variant)
    st = bench.app.state
    flags = 0
    corr = 0.0
    factors = set()
    closed = False
    try:
        while bench.step():
            flags |= st.guard_flags
            corr = max(corr, st.guard_on_Nm, st.guard_off_Nm)
            factors.add((st.mu_factor1, st.mu_factor2))
            closed = closed or st.closed_loop or st.closed_loop_dob
    finally:
        bench.close()
    assert not closed
    assert flags == 0 and corr == 0.0
    assert factors == {(1.0, 1.0)}
    assert bench.app.control.act1.mu_factor == 1.0 and bench.app.control.act2.mu_factor == 1.0
