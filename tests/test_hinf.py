"""H-infinity loop-shaping synthesis (sec 3.2.2): gamma, crossover, stability, robustness,
the generated coefficient file."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import control as ct
import numpy as np
import pytest

from tools.design import hinf
from tools.design.reduced_model import load_drivetrain_params, reduced_state_space

ROOT = Path(__file__).resolve().parents[1]
PARAMS = ROOT / "params" / "bench_brdct.toml"
GENERATED = ROOT / "firmware_py" / "generated" / "hinf_coefficients.json"


@pytest.fixture(scope="module")
def p():
    return load_drivetrain_params(PARAMS)


@pytest.fixture(scope="module")
def dz(p):
    return hinf.design(p)


def test_gm_scalar_integrator_closed_form():
    """For G_s = w/s the normalised coprime factor margin is known in closed form:
    X = w, Z = 1/w, gamma_min = sqrt(1 + XZ) = sqrt(2) (McFarlane & Glover)."""
    w = 7.0
    _K, gmin, gamma = hinf.ncf_robust_controller(ct.ss([[0.0]], [[1.0]], [[w]], [[0.0]]), 1.1)
    assert gmin == pytest.approx(np.sqrt(2.0), rel=1e-9)
    assert gamma == pytest.approx(1.1 * np.sqrt(2.0), rel=1e-9)


def test_gamma_bound_and_achieved_norm(dz):
    """gamma <= 4 and the central controller achieves the eq 31 cost
    ||[I; K_inf] (I - G_s K_inf)^-1 [G_s, I]||_inf <= gamma (positive feedback)."""
    print(f"gamma_min = {dz.gamma_min:.4f}, gamma = {dz.gamma:.4f}")
    assert 1.0 < dz.gamma_min <= dz.gamma <= hinf.GAMMA_MAX
    assert dz.gamma == pytest.approx(1.1 * dz.gamma_min)
    w = hinf.freq_grid()
    Gs = np.asarray(dz.Gs(1j * w)).reshape(2, 2, len(w))
    Ki = np.asarray(dz.Kinf(1j * w)).reshape(2, 2, len(w))
    peak = 0.0
    I2 = np.eye(2)
    for k in range(len(w)):
        g, kk = Gs[:, :, k], Ki[:, :, k]
        M = np.vstack([I2, kk]) @ np.linalg.inv(I2 - g @ kk) @ np.hstack([g, I2])
        peak = max(peak, np.linalg.svd(M, compute_uv=False)[0])
    print(f"achieved eq 31 norm = {peak:.4f}")
    assert peak <= dz.gamma * (1 + 1e-6)
    assert peak >= dz.gamma_min * (1 - 1e-3)


def test_shaped_and_achieved_crossover(dz):
    """Slip loop: the shaped plant crosses at the desired 5 Hz of G_d (Fig 13) and the achieved
    loop between 3 and 8 Hz. Drive-torque loop: the achieved crossover lies between 2 and 5 Hz,
    below the 6.4 Hz clutch-actuator mode the synthesis plant contains (a 5 Hz T_d crossover
    against it leaves no phase margin, see test_eq27_only_design_unstable_behind_actuator)."""
    c = dz.checks
    print("shaped:", c["shaped_crossover_hz"], "loop:", c["loop_crossover_hz"])
    for key in ("shaped_crossover_hz", "loop_crossover_hz"):
        for name, xs in c[key].items():
            assert xs, f"{key} {name}: no crossover"
    assert c["shaped_crossover_hz"]["slip"][0] == pytest.approx(5.0, rel=0.02)
    assert 3.0 <= c["loop_crossover_hz"]["slip"][0] <= 8.0
    assert 2.0 <= c["loop_crossover_hz"]["drive_torque"][0] <= 5.0
    assert c["loop_crossover_hz"]["drive_torque"][0] < hinf.ActuatorSpec().clutch_wn_rad_s / (2 * np.pi)


def test_eq27_only_design_unstable_behind_actuator(p, dz):
    """The hypothesis behind the actuator-aware design: a controller synthesised on eq 27 alone
    (T_c2 instantaneous, 5 Hz on both channels) is unstable once the identified clutch actuator
    (40 rad/s, zeta 0.2), the 2 ms PMSM lag and the delay sit between it and the plant; the
    committed design (synthesised on that plant) is stable on it with damping > 0.15."""
    old = hinf.design(p, hinf.ShapingSpec(drive_torque_crossover_hz=5.0, actuator_zeta_num=None), act=None)
    Gact = hinf.actuated_plant(old.G, hinf.ActuatorSpec())
    poles_old = ct.feedback(Gact * old.K, np.eye(2)).poles()
    poles_new = ct.feedback(Gact * dz.K, np.eye(2)).poles()
    print(f"eq-27-only design: max Re {poles_old.real.max():.3f} 1/s; actuator-aware: {poles_new.real.max():.3f} 1/s, "
          f"min damping {np.min(-poles_new.real / np.abs(poles_new)):.3f}")
    assert poles_old.real.max() > 0.0
    assert poles_new.real.max() < 0.0
    assert np.min(-poles_new.real / np.abs(poles_new)) > 0.15


def test_integral_action(dz):
    """The loop has integral action in both channels: |G K| grows without bound at low
    frequency (constant clutch-torque and road-load errors are rejected)."""
    L_lo = np.asarray((dz.G * dz.K)(1j * 1e-3)).reshape(2, 2)
    assert np.linalg.svd(L_lo, compute_uv=False)[-1] > 1e3


def test_discrete_closed_loop_stable(dz):
    """Sampled loop (ZOH plant, Tustin controller, Ts = 0.5 ms) is stable without and with
    one tick of transport delay (CAN round trip)."""
    r0 = dz.checks["spectral_radius_no_delay"]
    r1 = dz.checks["spectral_radius_one_tick_delay"]
    print(f"spectral radius: no delay {r0:.6f}, one tick {r1:.6f}")
    assert r0 < 1.0 and r1 < 1.0


def test_margins(dz):
    """Loop-at-a-time margins at the plant inputs and the sensitivity peak are those of a
    robust design (PM > 45 deg, GM > 6 dB, |S| < 2)."""
    c = dz.checks
    for name, m in c["margins"].items():
        print(name, m)
        assert m["phase_margin_deg"] > 45.0
        assert m["gain_margin_db"] > 6.0
    assert c["sensitivity_peak"] < 2.0


@pytest.mark.parametrize(
    "change",
    [
        {"k_d": 0.6}, {"k_d": 1.5}, {"c_d": 0.5}, {"c_d": 2.0}, {"vehicle_mass": 0.6}, {"vehicle_mass": 1.5},
        {"J_ps": 0.7}, {"J_ps": 1.4},
    ],
)
def test_robust_to_plant_changes(p, dz, change):
    """The fixed controller stabilises the sampled loop (with the one-tick delay) when the
    drive-shaft stiffness/damping, vehicle mass or power-source inertia are off. (Not robust
    to c_d below ~20 % of the design value: the shaping filter inverts the G_22 zero k_d/c_d;
    see docs/hinf_design.md.)"""
    q = replace(p, **{k: getattr(p, k) * v for k, v in change.items()})
    A, B, C, D, _E = reduced_state_space(q)
    Gz = ct.c2d(hinf.actuated_plant(ct.ss(A, B, C, D), dz.act, pade=False), hinf.TS_S, "zoh")
    rho = hinf.spectral_radius(hinf.discrete_closed_loop(Gz, dz.Kd, 1))
    print(change, f"rho = {rho:.6f}")
    assert rho < 1.0


@pytest.mark.parametrize(
    "change",
    [{"clutch_wn_rad_s": 30.0}, {"clutch_wn_rad_s": 50.0}, {"clutch_zeta": 0.1}, {"clutch_zeta": 0.4},
     {"ps_tau_s": 0.005}],
)
def test_robust_to_actuator_changes(p, dz, change):
    """The fixed controller stabilises the sampled loop (one-tick delay) when the clutch
    actuator is slower/faster (30 / 50 rad/s against the identified 40), less/more damped
    (zeta 0.1 / 0.4 against 0.2) or the PMSM lag is 5 ms: the spread of the bench
    identification (36-43 rad/s, 0.18-0.24) with margin."""
    A, B, C, D, _E = reduced_state_space(p)
    act = replace(dz.act, **change)
    Gz = ct.c2d(hinf.actuated_plant(ct.ss(A, B, C, D), act, pade=False), hinf.TS_S, "zoh")
    rho = hinf.spectral_radius(hinf.discrete_closed_loop(Gz, dz.Kd, 1))
    print(change, f"rho = {rho:.6f}")
    assert rho < 1.0


def test_structured_runtime_equals_K(dz):
    """The cascade the firmware runs (K_inf, weights, decoupler) is the same linear map as K."""
    assert dz.checks["structured_equals_K"] < 1e-9


def test_anti_windup_gains_move_integrators(dz):
    """Back-calculation gains make each weight channel's clamped dynamics A - l C Schur with
    the integrator moved to exp(-3 w_c Ts)."""
    for sys_d, l in zip((dz.w_slip_d, dz.w_td_d), hinf.anti_windup_gains(dz)):
        ev = np.abs(np.linalg.eigvals(np.asarray(sys_d.A) - l @ np.asarray(sys_d.C)))
        assert np.max(ev) < 1.0
        target = np.exp(-3 * 2 * np.pi * 5 * hinf.TS_S)
        assert np.min(np.abs(ev - target)) < 1e-6


def test_main_writes_reproducible_file(tmp_path, capsys):
    """Running the tool twice gives identical matrices; the document names its source file
    with the right sha256, Ts, limits and the I/O convention."""
    out1, out2 = tmp_path / "a.json", tmp_path / "b.json"
    assert hinf.main(["--params", str(PARAMS), "--out", str(out1), "--plots", ""]) == 0
    assert hinf.main(["--params", str(PARAMS), "--out", str(out2), "--plots", str(tmp_path / "plots")]) == 0
    printed = capsys.readouterr().out
    assert "gamma_min" in printed and "spectral radius" in printed
    d1, d2 = json.loads(out1.read_text()), json.loads(out2.read_text())
    for key in ("A", "B", "C", "D", "structure", "gamma", "gamma_min", "Ts_s"):
        assert d1[key] == d2[key], key
    import hashlib

    assert d1["schema"] == "brdct-hinf/1"
    assert d1["source"]["sha256"] == hashlib.sha256(PARAMS.read_bytes()).hexdigest()
    assert d1["Ts_s"] == 0.0005
    assert d1["output_limits_Nm"] == {"T_ps": [-150.0, 150.0], "T_c2": [0.0, 150.0]}
    assert [i["unit"] for i in d1["inputs"]] == ["rad/s", "Nm"]
    assert (tmp_path / "plots" / "hinf_singular_values.png").stat().st_size > 1000


def test_committed_file_is_current():
    """The committed coefficient file matches a fresh synthesis from the committed
    parameter file (regenerate with `brdct hinf` after changing [drivetrain])."""
    doc = json.loads(GENERATED.read_text())
    # (the file's source.sha256 names the whole parameter file it was generated from; sections
    # the synthesis does not read, e.g. [engine_like_source], may change it without changing K,
    # so currency is checked on the controller below, not on the hash)
    dz = hinf.design(load_drivetrain_params(PARAMS))
    # A state-space realisation is unique only up to a change of basis, and the Riccati/Schur
    # solvers of another scipy/LAPACK build may return one with flipped or rotated states
    # (seen with scipy 1.17: 366 of 484 entries of A differed, some by sign). What must not
    # change is the controller itself: its poles, its gamma and its frequency response.
    A, B, C, D = (np.array(doc[k]) for k in ("A", "B", "C", "D"))
    Kd = dz.Kd
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(A)),
                               np.sort_complex(np.linalg.eigvals(np.asarray(Kd.A))), rtol=1e-7, atol=1e-9)
    assert doc["gamma"] == pytest.approx(dz.gamma, rel=1e-6)
    Ts = doc["Ts_s"]
    n = A.shape[0]
    ws = np.logspace(-2, np.log10(np.pi / Ts), 200)
    resp = lambda a, b, c, d: np.array([c @ np.linalg.solve(np.exp(1j * w * Ts) * np.eye(n) - a, b) + d for w in ws])
    g_file = resp(A, B, C, D)
    g_new = resp(*(np.asarray(m) for m in (Kd.A, Kd.B, Kd.C, Kd.D)))
    # relative to the largest gain of each channel: near Nyquist the gains fall to ~1e-17
    scale = np.abs(g_new).max(axis=0)
    assert np.max(np.abs(g_file - g_new) / scale) < 1e-6


def test_bad_params_cli(tmp_path, capsys):
    """A parameter file with a bad value gives exit code 2 and names the key."""
    bad = tmp_path / "bad.toml"
    bad.write_text(PARAMS.read_text().replace("k_d_Nm_per_rad = ", "k_d_Nm_per_rad = -"))
    assert hinf.main(["--params", str(bad), "--out", str(tmp_path / "x.json"), "--plots", ""]) == 2
    assert "k_d_Nm_per_rad" in capsys.readouterr().err
