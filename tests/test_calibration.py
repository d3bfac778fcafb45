"""Firmware calibration files: loading, agreement with the bench nominals, precise errors."""
from __future__ import annotations

import copy
import dataclasses
import math
import tomllib
from pathlib import Path

import pytest

from firmware_py.calibration import (CalibrationError, calibration_from_dict, check_clutch_index,
                                     default_calibration_path, load_calibration)

ROOT = Path(__file__).resolve().parent.parent


def _raw(variant: str) -> dict:
    with default_calibration_path(variant).open("rb") as fh:
        return tomllib.load(fh)


def _bench(name: str) -> dict:
    with (ROOT / "params" / name).open("rb") as fh:
        return tomllib.load(fh)


def test_brdct_calibration_matches_bench_nominals():
    """The firmware's nominal BR-DCT pack/actuator/encoder values equal the bench file's (same
    hardware): a drift between the two would show up as a model error nobody intended."""
    cal = load_calibration(default_calibration_path("brdct"))
    bench = _bench("bench_brdct.toml")
    raw = _raw("brdct")
    for key in ("R_a_mm", "R_s_mm", "R_c_mm", "R_b_mm", "alpha_deg", "beta_min_deg", "beta_max_deg",
                "lever_L0", "lever_L_slope", "spring_preload_N", "spring_rate_N_per_rad",
                "cushion_k1_N_per_m", "cushion_k3_N_per_m3", "release_travel_per_rad",
                "force_sensor_lever", "theta_max_rad"):
        assert raw["pack"][key] == bench["pack"][key], key
    assert raw["pack"]["touch_point_theta_rad"] == [bench["pack"]["touch_point_theta_rad"]] * 2
    for key in ("screw_lead_m", "screw_efficiency", "torque_constant_Nm_per_A", "motor_inertia_kgm2",
                "coulomb_friction_N", "viscous_friction_Ns_per_m", "current_loop_tau_s",
                "current_limit_A", "travel_max_m"):
        assert raw["actuator"][key] == bench["actuator"][key], key
    assert cal.encoder.counts_per_rev == 4 * bench["sensors"]["encoder_pulses_per_rev"] == 1200
    # derived: R_b tan(30 deg) + L0 R_a = 0.1452 m/rad, screw force 84.8 N/A, m_eq 197 kg
    assert cal.pack.compression_per_q + cal.pack.lever_L0 * cal.pack.R_a == pytest.approx(0.1452, rel=1e-3)
    assert cal.actuator.force_per_amp_N_per_A == pytest.approx(0.03 * 2 * math.pi / 0.002 * 0.9)
    assert cal.actuator.equivalent_mass_kg == pytest.approx(2e-5 * (2 * math.pi / 0.002) ** 2)


def test_conventional_calibration_matches_bench_nominals():
    """Conventional firmware calibration: lever 4, F_a = 4 F_r, touch x_p 2.1 mm, as the bench pack."""
    cal = load_calibration(default_calibration_path("conventional"))
    bench = _bench("bench_conventional.toml")["pack"]
    assert cal.variant == "conventional"
    assert cal.pack.release_travel_per_q == bench["lever_ratio"] == 4.0
    assert cal.pack.force_lever == bench["lever_ratio"] * bench["force_sensor_lever"]
    assert cal.pack.touch_point_q == (bench["touch_point_xp_m"],) * 2
    assert cal.pack.spring_rate == bench["spring_rate_N_per_m"]
    assert cal.pack.q_max == bench["xp_max_m"]


def test_calibration_is_frozen():
    """Calibration objects are immutable after start-up (no global mutable state)."""
    cal = load_calibration(default_calibration_path("brdct"))
    with pytest.raises(dataclasses.FrozenInstanceError):
        cal.pack.R_c = 1.0  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        cal.control = None  # type: ignore[misc]


@pytest.mark.parametrize("mutate, fragment", [
    (lambda d: d["pack"].pop("R_b_mm"), "[pack].R_b_mm: missing"),
    (lambda d: d["pack"].__setitem__("R_c_mm", "92.7"), "[pack].R_c_mm: expected a number"),
    (lambda d: d["pack"].__setitem__("R_a_mm", -1.0), "[pack].R_a_mm: must be > 0"),
    (lambda d: d["actuator"].__setitem__("screw_lead_m", 0.0), "[actuator].screw_lead_m: must be > 0"),
    (lambda d: d["encoder"].__setitem__("pulses_per_rev", 300.5), "[encoder].pulses_per_rev: expected an integer"),
    (lambda d: d["control"].__setitem__("friction_feedforward", 1), "[control].friction_feedforward: expected true or false"),
    (lambda d: d["pack"].__setitem__("touch_point_theta_rad", [0.04]), "[pack].touch_point_theta_rad: expected 2 elements"),
    (lambda d: d["pack"].__setitem__("touch_point_theta_rad", [0.04, 0.2]), "must lie below theta_max_rad"),
    (lambda d: d["friction_model"].__setitem__("mu_table_x_r_m", [0.0, 0.01, 0.005, 0.012, 0.0145]),
     "[friction_model].mu_table_x_r_m: breakpoints must increase strictly"),
    (lambda d: d["friction_model"].__setitem__("mu_table_mu", [0.4, 0.4]), "[friction_model].mu_table_mu: has 2 elements"),
    (lambda d: d["pack"].__setitem__("R_c_mmm", 1.0), "[pack].R_c_mmm: unknown parameter"),
    (lambda d: d.__setitem__("variant", "wet"), "variant: expected one of brdct, conventional"),
    (lambda d: d.pop("observer"), "missing section [observer]"),
    (lambda d: d["pack"].__setitem__("release_travel_per_rad", 0.2), "[pack].release_travel_per_rad"),
])
def test_bad_field_is_named(mutate, fragment):
    """Each malformed field produces a CalibrationError whose message names that field."""
    data = copy.deepcopy(_raw("brdct"))
    mutate(data)
    with pytest.raises(CalibrationError) as exc:
        calibration_from_dict(data, "firmware_brdct.toml")
    assert fragment in str(exc.value)
    assert "firmware_brdct.toml" in str(exc.value)


def test_self_locking_constraint_rejects_small_ramp_angle():
    """Constraint 1 (sec 2.1): alpha = 30 deg passes for mu_design_max = 0.5 (limit mu 0.567);
    alpha = 25 deg self-locks already at mu = R_b tan 25 / R_c = 0.458 < 0.5 -> rejected, naming alpha;
    and raising mu_design_max to 0.6 rejects 30 deg too."""
    data = copy.deepcopy(_raw("brdct"))
    calibration_from_dict(data, "ok")
    data["pack"]["alpha_deg"] = 25.0
    data["pack"]["release_travel_per_rad"] = 0.091 * math.tan(math.radians(25.0)) + 0.0927
    with pytest.raises(CalibrationError, match=r"alpha_deg: 25.000 deg violates the self-locking constraint"):
        calibration_from_dict(data, "x")
    data = copy.deepcopy(_raw("brdct"))
    data["friction_model"]["mu_design_max"] = 0.6
    with pytest.raises(CalibrationError, match=r"self-locks for mu >= 0\.5668"):
        calibration_from_dict(data, "x")


def test_torque_loop_gain_must_exceed_destabilising_slope():
    """The eq-15 torque loop needs k_T > 1/(R_b tan a + L R_a) ~ 6.93 N/Nm (positive feedback otherwise)."""
    data = copy.deepcopy(_raw("brdct"))
    data["control"]["torque_force_gain_N_per_Nm"] = 6.5
    with pytest.raises(CalibrationError, match=r"torque_force_gain_N_per_Nm: 6.5 N/Nm must exceed .* = 6\.9"):
        calibration_from_dict(data, "x")


def test_missing_file_and_clutch_index_errors():
    """A missing file and a clutch index other than 1/2 are reported with the offending value."""
    with pytest.raises(CalibrationError, match="not found"):
        load_calibration(ROOT / "params" / "no_such_firmware.toml")
    with pytest.raises(ValueError, match="clutch_index must be 1 or 2.*got 0"):
        check_clutch_index(0)
    with pytest.raises(ValueError, match="got True"):
        check_clutch_index(True)
    assert load_calibration(default_calibration_path("brdct")).touch_point_q(2) == 0.040
