"""The eq-15 torque loop's limit cycle (issue 11): the force sensor's 5 % part friction acts as
negative friction in the mu-free loop (more measured force -> lower eq-15 torque -> more force),
so at a constant 24 Nm target on a slipping clutch the true torque hunts at ~6.5 Hz with a ~2 Nm
amplitude. The robust controller's part-friction disturbance observer in the loop
([closed_loop].part_friction_dob) must bring the amplitude below 1.2 Nm, a bound the old loop
fails; both run here on the plant's own bench and sensor models (tools/benchmarks/torque_limit_cycle.py)."""
from __future__ import annotations

from firmware_py.calibration import default_calibration_path, load_calibration
from tools.benchmarks.torque_limit_cycle import run

BOUND_NM = 1.2


def test_part_friction_compensation_removes_the_limit_cycle():
    before = run(False)
    after = run(True)
    assert before["amplitude_Nm"] > BOUND_NM, before["amplitude_Nm"]      # the cycle exists
    assert 4.0 < before["frequency_Hz"] < 10.0, before["frequency_Hz"]
    assert after["amplitude_Nm"] < BOUND_NM, after["amplitude_Nm"]
    assert after["amplitude_Nm"] < 0.5 * before["amplitude_Nm"]
    assert abs(after["mean_Nm"] - 24.0) < 0.5                            # and still holds the target


def test_shipped_calibration_enables_the_fix_on_the_ball_ramp_only():
    """The BR-DCT calibration switches the compensation on; the conventional pack has no eq-15
    loop (its torque loops are on position), so it has nothing to compensate."""
    assert load_calibration(default_calibration_path("brdct")).closed_loop.part_friction_dob
    assert not load_calibration(default_calibration_path("conventional")).closed_loop.part_friction_dob
