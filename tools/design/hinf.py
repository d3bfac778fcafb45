"""Offline synthesis of the inertia-phase H-infinity loop-shaping shift controller (sec 3.2.2).

Procedure (McFarlane & Glover 1990; Skogestad & Postlethwaite 2005, sec 9.4):

1. Plant G(s): eq 27 (tools.design.reduced_model), u = [T_ps, T_c2] (Nm), y = [slip (rad/s), T_d (Nm)],
   synthesised behind the command dynamics identified on the bench (:class:`ActuatorSpec`,
   :func:`actuated_plant`: clutch actuator 40 rad/s zeta 0.2, PMSM lag 2 ms, 0.75 ms Pade delay);
   a controller designed on eq 27 alone is unstable behind them (docs/hinf_design.md sec 1b).
2. Pre-compensator W(s) = W_dec * W_1(s) (eq 28, G_s = G W; the paper writes W G, for a MIMO
   input-side pre-compensator the product is G W):
   * W_dec: static decoupler [[1, d12], [0, 1]] with d12 = -G_12(0)/G_11(0): T_ps follows
     T_c2 so that clutch torque does not move the slip at low frequency (G is upper triangular:
     T_ps does not reach T_d while the clutch slips).
   * W_1 = diag(w_slip, w_Td): w_slip = k1 (s + w_I)/s, a PI (the plant already integrates
     the slip; the PI integrator rejects a constant clutch-torque error); w_Td = k2/s * N(s),
     an integrator (T_d responds statically to T_c2 below the shuffle mode) times the
     shaping filter N(s) = (s^2 + 2 zeta_n w_n s + w_n^2)/w_n^2 / ((s/z_d + 1)(s/(3 w_n) + 1))
     with zeta_n = max(zeta_plant, 0.5) and z_d = k_d/c_d the drive-shaft zero of G_22: it
     inverts G_22's dynamics so that G_s22 ~ w_Td/s up to 3 w_n (w_Td: drive_torque_crossover_hz,
     7 Hz asymptote; the actuator rolls it off so the T_d loop crosses at ~2.9 Hz), times
     N_a(s), zeros at the actuator mode with zeta 0.5 and poles at twice its frequency. If the shuffle mode is well
     damped (bench file: c_d = 300 Nms/rad, zeta 0.70 while slipping) the zeros cancel it;
     if it is lightly damped (c_d = 40: zeta 0.09) they are not placed on the plant poles but
     at zeta 0.5, and the high loop gain near w_n pulls the closed-loop poles onto them
     (active damping instead of a cancellation). N(0) = 1.
   * k1 puts |G_s11(j w_c)| = 1, k2 matches the low-frequency asymptote w_c/s of G_s22, so
     G_s approximates the desired loop G_d(s) = w_c/s (Fig 13) around w_c = 2 pi 5 Hz;
     w_I = w_c/5.
3. Glover-McFarlane normalised-coprime-factor robust stabilisation of G_s (eq 31) with
   scipy Riccati solvers (python-control 0.10 has hinfsyn/h2syn/mixsyn/augw only and slycot
   0.7 wraps SB10AD/DD/FD/HD/JD/YD but not the loop-shaping routines SB10ID/KD, so the
   closed-form central controller is implemented here), gamma = 1.1 gamma_min.
4. K = W K_inf (eq 29), sign-flipped to act on the error e = r - y (negative feedback):
   Delta u = K e. Discretised with Tustin prewarped at w_c, Ts = 0.5 ms (see
   :func:`discretise_controller`).
5. Checks: discrete closed loop with the ZOH plant, with and without one tick of transport
   delay (CAN round trip); crossover; loop-at-a-time margins; sensitivity peak.

Writes firmware_py/generated/hinf_coefficients.json (schema "brdct-hinf/1").
"""

from __future__ import annotations

import argparse
import datetime as _dt
import hashlib
import json
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import control as ct
import numpy as np
import scipy.linalg as sla

from tools.design.reduced_model import DrivetrainParams, load_drivetrain_params, reduced_state_space

SCHEMA = "brdct-hinf/1"
TS_S = 0.0005
DEFAULT_PARAMS = "params/bench_brdct.toml"
DEFAULT_OUT = "firmware_py/generated/hinf_coefficients.json"
DEFAULT_PLOTS = "out/hinf"
#: Command limits of the runtime (Nm): PMSM torque limit; the clutch only transmits >= 0.
OUTPUT_LIMITS_NM = {"T_ps": (-150.0, 150.0), "T_c2": (0.0, 150.0)}
GAMMA_MAX = 4.0


@dataclass(frozen=True)
class ActuatorSpec:
    """Command-to-torque dynamics between the controller's outputs and eq 27's inputs.

    Identified on the closed-loop in-process bench (tools/run/inprocess.py, docs/hinf_design.md
    sec 1b): the on-coming clutch torque follows the T_c2 command of the firmware's mu-free
    torque loop (ClutchActuatorController, DC motor + ball screw + ball ramp) like a
    second-order system clutch_wn_rad_s = 40 rad/s (6.4 Hz), clutch_zeta = 0.2 (49 % overshoot,
    fitted 36-43 rad/s, 0.18-0.24 over three records), plus a sustained +-2 Nm limit cycle at
    the same frequency that no linear model holds. The PMSM follows its torque command with the
    inverter lag ps_tau_s [s] ([power_source].torque_tau_s). delay_s [s]: one 0.5 ms tick of CAN
    transport plus half a tick of zero-order hold, as a Pade approximation of pade_order on both
    inputs. ``None`` in :func:`design` = the bare eq 27 plant.
    """

    clutch_wn_rad_s: float = 40.0
    clutch_zeta: float = 0.2
    ps_tau_s: float = 0.002
    delay_s: float = 1.5 * TS_S
    pade_order: int = 2


@dataclass(frozen=True)
class ShapingSpec:
    """Loop-shaping choices (frequencies in Hz, ratios dimensionless)."""

    crossover_hz: float = 5.0          # desired crossover of G_d (sec 3.2.2), slip loop
    drive_torque_crossover_hz: float = 7.0  # low-frequency asymptote w_Td/s of G_s22 [Hz]; the
                                       # actuator rolls G_s22 off above ~6 Hz, the achieved
                                       # T_d loop crosses at ~2.9 Hz (docs/hinf_design.md)
    integral_ratio: float = 5.0        # w_I = w_c / integral_ratio
    notch_zeta_num: float = 0.28       # least damping of the zeros of N(s) at w_n: where the
                                       # loop pulls the shuffle poles (active damping); the
                                       # plant's own damping is used when it is larger. 0.28
                                       # (was 0.5) for c_d = 25 (zeta 0.058): a narrower lead
                                       # around the shuffle mode, docs/hinf_design.md sec 2
    notch_target_ratio: float = 3.5    # roll-off pole of N(s) at this multiple of w_n
    drive_torque_integral_ratio: float | None = None  # extra PI zero of w_Td at
                                       # w_Td_c / ratio (None: single integrator)
    actuator_zeta_num: float | None = 0.47  # zeros of N_a(s) at the clutch-actuator mode with
                                       # this damping (None: no actuator filter); 0.47, not the
                                       # identified 0.2: no cancellation of a nonlinear mode
    actuator_pole_ratio: float = 2.6   # poles of N_a(s) at this multiple of the actuator w_n ...
    actuator_pole_zeta: float = 0.8    # ... with this damping
    gamma_factor: float = 1.1          # gamma = gamma_factor * gamma_min
    anti_windup_tracking_ratio: float = 3.0  # back-calculation tracking rate / w_c


@dataclass
class HinfDesign:
    """Result of :func:`design`; continuous systems are control.StateSpace objects."""

    params: DrivetrainParams
    spec: ShapingSpec
    G: ct.StateSpace
    W: ct.StateSpace
    Gs: ct.StateSpace
    Kinf: ct.StateSpace
    K: ct.StateSpace            # negative-feedback controller, Delta u = K (r - y)
    Kd: ct.StateSpace           # K discretised (Tustin, prewarp at w_c)
    gamma_min: float
    gamma: float
    w_I: float
    k_gain: tuple
    d12: float
    Kinf_neg_d: ct.StateSpace = None   # -K_inf discretised: q = (-K_inf) e
    w_slip_d: ct.StateSpace = None     # slip-channel weight, discretised
    w_td_d: ct.StateSpace = None       # drive-torque-channel weight, discretised
    checks: dict = field(default_factory=dict)
    G_design: ct.StateSpace = None     # synthesis plant (eq 27 behind the actuators)
    act: "ActuatorSpec | None" = None


def shuffle_mode(A: np.ndarray) -> tuple[float, float]:
    """Natural frequency [rad/s] and damping of the drive-shaft (shuffle) mode of eq 27's A."""
    ev = np.linalg.eigvals(A)
    lam = ev[np.argmax(ev.imag)]
    wn = float(abs(lam))
    return wn, float(-lam.real / wn)


def actuated_plant(G: ct.StateSpace, act: ActuatorSpec | None, pade: bool = True) -> ct.StateSpace:
    """Design plant G_a = G * diag(P_ps(s), P_c2(s)): eq 27 behind the identified command
    dynamics of :class:`ActuatorSpec` (PMSM lag 1/(tau s + 1), clutch actuator
    w_a^2/(s^2 + 2 zeta_a w_a s + w_a^2), each with the Pade delay when ``pade``). Same
    inputs (commanded T_ps, T_c2 [Nm]) and outputs (slip [rad/s], T_d [Nm]) as G."""
    if act is None:
        return G
    s = ct.tf("s")
    p_ps = 1 / (act.ps_tau_s * s + 1)
    p_c2 = act.clutch_wn_rad_s**2 / (s**2 + 2 * act.clutch_zeta * act.clutch_wn_rad_s * s + act.clutch_wn_rad_s**2)
    if pade and act.delay_s > 0.0:
        num, den = ct.pade(act.delay_s, act.pade_order)
        d = ct.tf(num, den)
        p_ps = p_ps * d
        p_c2 = p_c2 * d
    return ct.ss(G) * ct.append(ct.ss(p_ps), ct.ss(p_c2))


def shaping_weight(G: ct.StateSpace, spec: ShapingSpec, G_design: ct.StateSpace | None = None,
                   act: ActuatorSpec | None = None):
    """Pre-compensator W = W_dec * diag(w_slip, w_Td) of eq 28 (see module docstring).

    G: eq 27 (shuffle mode, drive-shaft zero, decoupler); G_design: the plant the gains are
    fitted on (eq 27 behind the actuators, :func:`actuated_plant`; default G). With
    ``spec.actuator_zeta_num`` set, w_Td also carries N_a(s), zeros at the actuator mode of
    ``act`` with that damping and poles at actuator_pole_ratio times its frequency.
    Returns (W, d12, (k1, k2), w_I, (w_slip, w_Td)) - the channel weights separately for the
    structured runtime.
    """
    if G_design is None:
        G_design = G
    s = ct.tf("s")
    wc = 2.0 * np.pi * spec.crossover_hz
    w_td_c = 2.0 * np.pi * spec.drive_torque_crossover_hz
    w_I = wc / spec.integral_ratio
    g0 = G(1e-6j)
    d12 = float(np.real(-g0[0, 1] / g0[0, 0]))
    wn, zeta_p = shuffle_mode(G.A)
    wr = spec.notch_target_ratio * wn
    zeta_n = max(zeta_p, spec.notch_zeta_num)
    # N(s): zeros on the shuffle mode, poles on the real drive-shaft zero(s) of G_22
    # (-k_d/c_d) and one roll-off pole at 3 w_n; N(0) = 1
    notch = (s**2 + 2 * zeta_n * wn * s + wn**2) / wn**2 / (s / wr + 1)
    for z in np.roots(np.asarray(ct.tf(ct.ss(G[1, 1])).num[0][0], dtype=float)):
        if abs(z.imag) < 1e-9 and z.real < 0:
            notch = notch / (s / abs(z.real) + 1)
    if spec.actuator_zeta_num is not None and act is not None:
        wa = act.clutch_wn_rad_s
        wp = spec.actuator_pole_ratio * wa
        notch = notch * (s**2 + 2 * spec.actuator_zeta_num * wa * s + wa**2) / wa**2 \
            / ((s**2 + 2 * spec.actuator_pole_zeta * wp * s + wp**2) / wp**2)
    if spec.drive_torque_integral_ratio is not None:
        notch = notch * (s + w_td_c / spec.drive_torque_integral_ratio) / s
    w1 = (s + w_I) / s
    w2 = 1 / s * notch
    g11 = ct.tf(ct.ss(G_design[0, 0]))
    # DC gain of G_22 from the frequency response (the SISO slice keeps the slip integrator as
    # an uncontrollable state, so its transfer function is 0/0 at s = 0)
    g22_dc = abs(complex(np.asarray(G_design(1e-6j))[1, 1]))
    # slip: |G_s11(j w_c)| = |G_d(j w_c)| = 1. T_d: match G_d's low-frequency asymptote
    # w_c/s (N(0) = 1), so that a resonance left by N (lightly damped shaft) does not set it
    k1 = 1.0 / abs(complex((g11 * w1)(1j * wc)))
    k2 = w_td_c / g22_dc
    w_slip = ct.ss(k1 * w1)
    w_td = ct.minreal(ct.ss(k2 * w2), verbose=False)
    W1 = ct.append(w_slip, w_td)
    Wdec = ct.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), np.array([[1.0, d12], [0.0, 1.0]]))
    W = ct.minreal(Wdec * W1, verbose=False)
    return W, d12, (float(k1), float(k2)), float(w_I), (w_slip, w_td)


def desired_loop(spec: ShapingSpec) -> ct.TransferFunction:
    """Desired loop G_d(s) = w_c / s (Fig 13: 5 Hz crossover, integral action), SISO."""
    s = ct.tf("s")
    return 2.0 * np.pi * spec.crossover_hz / s


def ncf_robust_controller(Gs: ct.StateSpace, gamma_factor: float = 1.1):
    """Glover-McFarlane robust stabilisation of the normalised coprime factors of G_s (eq 31).

    Shaped plant (A, B, C, D). With S = I + D'D, R = I + DD' and A_r = A - B S^-1 D' C
    (Skogestad & Postlethwaite 2005, eqs 9.64-9.68; McFarlane & Glover 1990):
      GCARE  A_r' X + X A_r - X B S^-1 B' X + C' R^-1 C = 0
      GFARE  A_r Z + Z A_r' - Z C' R^-1 C Z + B S^-1 B' = 0
      gamma_min = sqrt(1 + rho(X Z)),  gamma = gamma_factor * gamma_min
      F = -S^-1 (D' C + B' X),  L = (1 - gamma^2) I + X Z
      A_K = A + B F + gamma^2 (L')^-1 Z C' (C + D F),  B_K = gamma^2 (L')^-1 Z C',
      C_K = B' X,  D_K = -D'                                                  (eq 9.67)
    The controller is for POSITIVE feedback, u = K_inf y.
    Returns (K_inf, gamma_min, gamma).
    """
    A, B, C, D = (np.asarray(m, dtype=float) for m in (Gs.A, Gs.B, Gs.C, Gs.D))
    n = A.shape[0]
    S = np.eye(B.shape[1]) + D.T @ D
    R = np.eye(C.shape[0]) + D @ D.T
    Si = np.linalg.inv(S)
    Ri = np.linalg.inv(R)
    Ar = A - B @ Si @ D.T @ C
    X = sla.solve_continuous_are(Ar, B, C.T @ Ri @ C, S)
    Z = sla.solve_continuous_are(Ar.T, C.T, B @ Si @ B.T, R)
    gamma_min = float(np.sqrt(1.0 + np.max(np.abs(np.linalg.eigvals(X @ Z)))))
    gamma = gamma_factor * gamma_min
    F = -Si @ (D.T @ C + B.T @ X)
    L = (1.0 - gamma**2) * np.eye(n) + X @ Z
    LiT = np.linalg.inv(L.T)
    Ak = A + B @ F + gamma**2 * LiT @ Z @ C.T @ (C + D @ F)
    Bk = gamma**2 * LiT @ Z @ C.T
    Ck = B.T @ X
    Dk = -D.T
    return ct.ss(Ak, Bk, Ck, Dk), gamma_min, float(gamma)


def discretise_controller(K: ct.StateSpace, Ts: float, prewarp_hz: float) -> ct.StateSpace:
    """Tustin (bilinear) discretisation prewarped at the crossover.

    Why Tustin on the controller: it maps the stable continuous controller to a stable
    discrete one, keeps the integrators at z = 1 and matches the frequency response exactly at
    the prewarp frequency (the crossover, where the robustness margin is decided). ZOH would
    be exact only for a piecewise-constant controller input, which the sampled error is not.
    At Ts = 0.5 ms and 5 Hz the two differ by w Ts = 0.016 rad, so the choice is not critical.
    """
    return ct.c2d(K, Ts, method="tustin", prewarp_frequency=2.0 * np.pi * prewarp_hz)


def discrete_closed_loop(Gd_sys: ct.StateSpace, Kd: ct.StateSpace, delay_ticks: int) -> np.ndarray:
    """State matrix of the sampled loop: ZOH plant, controller Delta u = K (r - y), and
    `delay_ticks` (0 or 1) samples of transport delay on the command (CAN round trip)."""
    Ap, Bp, Cp = (np.asarray(m) for m in (Gd_sys.A, Gd_sys.B, Gd_sys.C))
    Ak, Bk, Ck, Dk = (np.asarray(m) for m in (Kd.A, Kd.B, Kd.C, Kd.D))
    n_p, n_k, m = Ap.shape[0], Ak.shape[0], Bp.shape[1]
    if delay_ticks == 0:
        # u = Ck xk - Dk Cp xp ; xp+ = Ap xp + Bp u ; xk+ = Ak xk - Bk Cp xp
        top = np.hstack([Ap - Bp @ Dk @ Cp, Bp @ Ck])
        bot = np.hstack([-Bk @ Cp, Ak])
        return np.vstack([top, bot])
    if delay_ticks == 1:
        # state [xp, xk, ud], ud = u of the previous tick
        r1 = np.hstack([Ap, np.zeros((n_p, n_k)), Bp])
        r2 = np.hstack([-Bk @ Cp, Ak, np.zeros((n_k, m))])
        r3 = np.hstack([-Dk @ Cp, Ck, np.zeros((m, m))])
        return np.vstack([r1, r2, r3])
    raise ValueError(f"delay_ticks must be 0 or 1, got {delay_ticks!r}")


def spectral_radius(M: np.ndarray) -> float:
    """Largest eigenvalue modulus."""
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def _crossings_hz(w: np.ndarray, mag: np.ndarray) -> list[float]:
    idx = np.where(np.diff(np.sign(mag - 1.0)))[0]
    # log-linear interpolation of the crossing
    out = []
    for i in idx:
        a, b = np.log(mag[i]), np.log(mag[i + 1])
        t = a / (a - b)
        out.append(float(np.exp(np.log(w[i]) + t * (np.log(w[i + 1]) - np.log(w[i]))) / (2 * np.pi)))
    return out


def freq_grid() -> np.ndarray:
    """Evaluation grid 0.01 Hz .. 1 kHz [rad/s]."""
    return np.logspace(np.log10(2 * np.pi * 0.01), np.log10(2 * np.pi * 1000.0), 3000)


def singular_values(sys, w: np.ndarray) -> np.ndarray:
    """Singular values of a continuous system over w, shape (len(w), min(ny, nu))."""
    r = sys(1j * w)
    r = np.asarray(r).reshape(sys.noutputs, sys.ninputs, len(w))
    return np.array([np.linalg.svd(r[:, :, i], compute_uv=False) for i in range(len(w))])


def loop_checks(G: ct.StateSpace, K: ct.StateSpace, Gs: ct.StateSpace) -> dict:
    """Crossovers and margins of the continuous design.

    Loop-at-a-time margins are taken at the plant input with the other loop closed:
    l_i = M_ii - M_ij M_ji / (1 + M_jj), M = K G (negative feedback).
    """
    w = freq_grid()
    Lo = np.asarray((G * K)(1j * w)).reshape(2, 2, len(w))
    Gsr = np.asarray(Gs(1j * w)).reshape(2, 2, len(w))
    Mi = np.asarray((K * G)(1j * w)).reshape(2, 2, len(w))
    out = {"shaped_crossover_hz": {}, "loop_crossover_hz": {}, "margins": {}}
    names = ("slip", "drive_torque")
    for i, name in enumerate(names):
        out["shaped_crossover_hz"][name] = _crossings_hz(w, np.abs(Gsr[i, i]))
        out["loop_crossover_hz"][name] = _crossings_hz(w, np.abs(Lo[i, i]))
    for i, name in enumerate(("T_ps", "T_c2")):
        j = 1 - i
        li = Mi[i, i] - Mi[i, j] * Mi[j, i] / (1.0 + Mi[j, j])
        gm, pm, _sm, wpc, wgc, _wms = ct.stability_margins(ct.frd(li, w))
        out["margins"][name] = {
            "gain_margin_db": float(20 * np.log10(gm)) if np.isfinite(gm) and gm > 0 else float("inf"),
            "phase_margin_deg": float(pm),
            "gain_crossover_hz": float(wgc / (2 * np.pi)) if np.isfinite(wgc) else float("nan"),
        }
    I2 = np.eye(2)
    Smax = max(np.linalg.svd(np.linalg.inv(I2 + Lo[:, :, k]), compute_uv=False)[0] for k in range(len(w)))
    Tmax = max(
        np.linalg.svd(Lo[:, :, k] @ np.linalg.inv(I2 + Lo[:, :, k]), compute_uv=False)[0] for k in range(len(w))
    )
    out["sensitivity_peak"] = float(Smax)
    out["complementary_sensitivity_peak"] = float(Tmax)
    cl = ct.feedback(G * K, np.eye(2))
    poles = cl.poles()
    out["continuous_closed_loop_max_real"] = float(np.max(poles.real))
    out["closed_loop_min_damping"] = float(np.min(-poles.real / np.abs(poles)))
    return out


def design(p: DrivetrainParams, spec: ShapingSpec = ShapingSpec(), Ts: float = TS_S,
           act: ActuatorSpec | None = ActuatorSpec()) -> HinfDesign:
    """Full synthesis: weights, GM controller, K = W K_inf (eq 29), discretisation, checks.

    ``act``: actuator dynamics the synthesis plant includes (:func:`actuated_plant`); the
    continuous checks use that plant with its Pade delay, the sampled checks the ZOH of eq 27
    behind the actuator lags (no Pade) with 0 / 1 tick of discrete delay. None = eq 27 alone.
    """
    A, B, C, D, _E = reduced_state_space(p)
    G = ct.ss(A, B, C, D)
    Gdes = actuated_plant(G, act)
    W, d12, kg, w_I, (w_slip, w_td) = shaping_weight(G, spec, Gdes, act)
    Gs = ct.minreal(Gdes * W, verbose=False)
    Kinf, gmin, gamma = ncf_robust_controller(Gs, spec.gamma_factor)
    # u = W K_inf y (positive feedback) == Delta u = (-W K_inf) e with e = r - y
    K = ct.minreal(-1.0 * (W * Kinf), verbose=False)
    Kd = discretise_controller(K, Ts, spec.crossover_hz)
    checks = loop_checks(Gdes, K, Gs)
    checks["nominal_eq27"] = loop_checks(G, K, Gs)
    Gzoh = ct.c2d(actuated_plant(G, act, pade=False), Ts, method="zoh")
    checks["spectral_radius_no_delay"] = spectral_radius(discrete_closed_loop(Gzoh, Kd, 0))
    checks["spectral_radius_one_tick_delay"] = spectral_radius(discrete_closed_loop(Gzoh, Kd, 1))
    checks["controller_spectral_radius"] = spectral_radius(np.asarray(Kd.A))
    parts = [discretise_controller(sys_, Ts, spec.crossover_hz) for sys_ in (-1.0 * Kinf, w_slip, w_td)]
    checks["structured_equals_K"] = structured_matches(Kd, parts[0], parts[1], parts[2], d12)
    return HinfDesign(p, spec, G, W, Gs, Kinf, K, Kd, gmin, gamma, w_I, kg, d12, *parts, checks=checks,
                      G_design=Gdes, act=act)


def structured_matches(Kd, Kneg_d, ws_d, wt_d, d12, n_steps: int = 400, seed: int = 7) -> float:
    """Max |difference| between K (one state space) and the runtime cascade
    W_dec * diag(w_slip, w_Td) * (-K_inf) on a deterministic random error sequence [Nm]."""
    rng = np.random.default_rng(seed)
    e = rng.standard_normal((2, n_steps)) * np.array([[5.0], [50.0]])
    t = np.arange(n_steps) * Kd.dt
    y_full = np.asarray(ct.forced_response(Kd, T=t, U=e).outputs)
    q = np.asarray(ct.forced_response(Kneg_d, T=t, U=e).outputs)
    w0 = np.asarray(ct.forced_response(ws_d, T=t, U=q[0]).outputs).ravel()
    w1 = np.asarray(ct.forced_response(wt_d, T=t, U=q[1]).outputs).ravel()
    y_struct = np.vstack([w0 + d12 * w1, w1])
    return float(np.max(np.abs(y_full - y_struct)) / max(1.0, float(np.max(np.abs(y_full)))))


def channel_anti_windup_gain(sys_d: ct.StateSpace, Ts: float, tracking_rad_s: float) -> np.ndarray:
    """Back-calculation gain l (n x 1) of one SISO weight channel.

    In the runtime x+ = A x + B q + l (w_sat - w): while the channel is clamped its state
    moves with A - l C. The integrator eigenvalue(s) (|z| ~ 1) are moved to
    exp(-tracking_rad_s Ts), the other (stable, well-damped) eigenvalues are kept, so the
    tracking time constant is 1/tracking_rad_s (pole placement, scipy.signal.place_poles).
    """
    import scipy.signal as ssig

    A = np.asarray(sys_d.A)
    C = np.asarray(sys_d.C)
    ev = np.linalg.eigvals(A)
    target = ev.copy()
    k = 0
    for i in np.argsort(-np.abs(ev)):
        if abs(ev[i]) > 0.9999:
            # repeated integrators (w_Td with a PI zero) get distinct rates 1, 1.25, ...
            # times tracking_rad_s: place_poles needs distinct poles for a single output
            target[i] = np.exp(-(1.0 + 0.25 * k) * tracking_rad_s * Ts)
            k += 1
    if A.shape[0] == 1:
        return ((A[0, 0] - target[0].real) / C[0, 0]) * np.ones((1, 1))
    res = ssig.place_poles(A.T, C.T, target)
    return np.asarray(res.gain_matrix).T.real


def _git_rev() -> str | None:
    try:
        res = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return res.stdout.strip() if res.returncode == 0 else None


def _ss_block(sys_d: ct.StateSpace) -> dict:
    return {
        "A": np.asarray(sys_d.A).tolist(),
        "B": np.asarray(sys_d.B).tolist(),
        "C": np.asarray(sys_d.C).tolist(),
        "D": np.asarray(sys_d.D).tolist(),
    }


#: the runtime refuses a modal basis worse than this (rounding grows with cond(T) * eps)
MODAL_CONDITION_MAX = 1e6


def modal_realisation(sys_d) -> dict:
    """Real modal (block-diagonal, real Jordan) realisation of a discrete state space with
    distinct eigenvalues: x = T z, z+ = M z + B_m u, y = C_m z + D u, M = T^-1 A T =
    blockdiag(lambda_i (1x1), [[a, b], [-b, a]] (2x2) for lambda = a +- jb).

    Why this basis: the runtime then costs ~4 multiply-adds per state instead of n (dense A).
    The trap is an ill-conditioned eigenvector matrix (near-repeated eigenvalues of a nearly
    defective A): rounding in z is amplified by cond(T). Each complex eigenvector is rotated
    (v -> e^{j theta} v) so that its real and imaginary parts are orthogonal, every column
    (pair) is normalised, and cond(T) is returned (``eigenvector_condition``); above
    MODAL_CONDITION_MAX this raises instead of exporting a basis that loses digits.
    """
    A = np.asarray(sys_d.A, dtype=float)
    B = np.asarray(sys_d.B, dtype=float)
    C = np.asarray(sys_d.C, dtype=float)
    D = np.asarray(sys_d.D, dtype=float)
    n = A.shape[0]
    ev, V = np.linalg.eig(A)
    tol = 1e-9 * max(1.0, float(np.max(np.abs(ev))))
    # deterministic order: slowest (largest |lambda|) first, then by imaginary part
    order = sorted(range(n), key=lambda i: (-round(abs(ev[i]), 12), -ev[i].imag))
    cols, blocks, used = [], [], set()
    for i in order:
        if i in used:
            continue
        lam = ev[i]
        if abs(lam.imag) <= tol:
            used.add(i)
            v = np.real(V[:, i])
            cols.append(v / np.linalg.norm(v))
            blocks.append([float(lam.real)])
            continue
        j = min((k for k in range(n) if k not in used and k != i), key=lambda k: abs(ev[k] - np.conj(lam)))
        if abs(ev[j] - np.conj(lam)) > 1e3 * tol:
            raise ValueError(f"modal_realisation: eigenvalue {lam} has no conjugate partner")
        used.update((i, j))
        v = V[:, i] if lam.imag > 0 else V[:, j]
        lam = lam if lam.imag > 0 else ev[j]
        p, q = np.real(v), np.imag(v)
        theta = 0.5 * np.arctan2(-2.0 * (p @ q), (p @ p) - (q @ q))   # makes Re, Im orthogonal
        v = v * np.exp(1j * theta)
        vr, vi = np.real(v), np.imag(v)
        scale = np.sqrt(0.5 * ((vr @ vr) + (vi @ vi)))
        cols += [vr / scale, vi / scale]
        blocks.append([float(lam.real), float(lam.imag)])
    T = np.column_stack(cols)
    cond = float(np.linalg.cond(T))
    if not cond < MODAL_CONDITION_MAX:
        raise ValueError(f"modal_realisation: eigenvector basis condition {cond:.3g} >= {MODAL_CONDITION_MAX:g}")
    M = np.linalg.solve(T, A @ T)
    M_blocks = np.zeros_like(M)
    k = 0
    for blk in blocks:
        if len(blk) == 1:
            M_blocks[k, k] = blk[0]
            k += 1
        else:
            a, b = blk
            M_blocks[k:k + 2, k:k + 2] = [[a, b], [-b, a]]
            k += 2
    off = float(np.max(np.abs(M - M_blocks)))
    return {
        "form": "x = T z; z+ = blockdiag(blocks) z + B u, y = C z + D u; block [l]: 1x1 lambda, "
                "block [a, b]: 2x2 [[a, b], [-b, a]] (eigenvalues a +- jb)",
        "eigenvector_condition": cond,
        "off_block_residual": off,
        "blocks": blocks,
        "B": np.linalg.solve(T, B).tolist(),
        "C": (C @ T).tolist(),
        "D": D.tolist(),
        "T": T.tolist(),
    }


def anti_windup_gains(dz: HinfDesign) -> tuple[np.ndarray, np.ndarray]:
    """Back-calculation gains of the slip and drive-torque weight channels."""
    rate = dz.spec.anti_windup_tracking_ratio * 2.0 * np.pi * dz.spec.crossover_hz
    return (
        channel_anti_windup_gain(dz.w_slip_d, dz.Kd.dt, rate),
        channel_anti_windup_gain(dz.w_td_d, dz.Kd.dt, rate),
    )


def coefficients_document(dz: HinfDesign, params_path: Path) -> dict:
    """The JSON document of schema brdct-hinf/1 the firmware loads."""
    sha = hashlib.sha256(params_path.read_bytes()).hexdigest()
    c = dz.checks
    l_slip, l_td = anti_windup_gains(dz)
    return {
        "schema": SCHEMA,
        "generated_at": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "generator": {"tool": "tools/design/hinf.py", "git_rev": _git_rev()},
        "source": {"params_file": str(params_path), "sha256": sha},
        "Ts_s": dz.Kd.dt,
        "gamma_min": dz.gamma_min,
        "gamma": dz.gamma,
        "crossover_hz": {
            "desired": dz.spec.crossover_hz,
            "shaped_plant": {k: v[0] for k, v in c["shaped_crossover_hz"].items()},
            "loop": {k: v[0] for k, v in c["loop_crossover_hz"].items()},
        },
        "checks": {
            "spectral_radius_no_delay": c["spectral_radius_no_delay"],
            "spectral_radius_one_tick_delay": c["spectral_radius_one_tick_delay"],
            "sensitivity_peak": c["sensitivity_peak"],
            "margins": c["margins"],
        },
        "design_plant": (
            {"model": "eq 27 behind the actuators (tools/design/hinf.py actuated_plant)",
             **{k: getattr(dz.act, k) for k in ("clutch_wn_rad_s", "clutch_zeta", "ps_tau_s", "delay_s",
                                                "pade_order")}}
            if dz.act is not None else {"model": "eq 27"}
        ),
        "discretisation": "tustin, prewarp at the desired crossover",
        "convention": (
            "input e = [slip_ref - slip, T_d_ref - T_d] (rad/s, Nm); output Delta u = "
            "[Delta T_ps, Delta T_c2] (Nm) added to the feed-forward (T_ps_ff, T_c2_ff). "
            "A, B, C, D: the whole discrete controller K = W K_inf (negative feedback on e). "
            "The runtime executes the identical cascade in 'structure': q = K_inf_neg e, "
            "w_slip = W_slip q[0], w_Td = W_Td q[1], T_c2 = sat(T_c2_ff + w_Td), "
            "T_ps = sat(T_ps_ff + w_slip + d12 (T_c2 - T_c2_ff)); the weights contain the "
            "integrators and carry back-calculation anti-windup x+ = A x + B q + l (w_sat - w)."
        ),
        "inputs": [
            {"name": "slip_error", "unit": "rad/s"},
            {"name": "drive_torque_error", "unit": "Nm"},
        ],
        "outputs": [
            {"name": "delta_T_ps", "unit": "Nm"},
            {"name": "delta_T_c2", "unit": "Nm"},
        ],
        "output_limits_Nm": {
            "T_ps": list(OUTPUT_LIMITS_NM["T_ps"]),
            "T_c2": list(OUTPUT_LIMITS_NM["T_c2"]),
        },
        **_ss_block(dz.Kd),
        "structure": {
            "K_inf_neg": _ss_block(dz.Kinf_neg_d),
            # the same block in real modal form: what the runtime executes (cheaper per tick)
            "K_inf_neg_modal": modal_realisation(dz.Kinf_neg_d),
            "W_slip": {**_ss_block(dz.w_slip_d), "l_aw": l_slip.tolist()},
            "W_Td": {**_ss_block(dz.w_td_d), "l_aw": l_td.tolist()},
            "decoupler_d12": dz.d12,
        },
    }


def write_plots(dz: HinfDesign, out_dir: Path) -> list[Path]:
    """Fig 13 (desired loop) and Fig 14 (G, G_d, G_s, K G and closed loop) singular values."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    w = freq_grid()
    f = w / (2 * np.pi)
    gd = np.abs(np.asarray(desired_loop(dz.spec)(1j * w)).ravel())
    paths = []
    fig, ax = plt.subplots(figsize=(5.5, 3.6), dpi=90)
    ax.loglog(f, gd, "k", label="G_d")
    ax.axhline(1.0, color="0.6", lw=0.8)
    ax.axvline(dz.spec.crossover_hz, color="0.6", lw=0.8, ls="--")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("|G_d|")
    ax.set_title("Desired loop (Fig 13): crossover %.1f Hz" % dz.spec.crossover_hz)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    p1 = out_dir / "hinf_desired_loop.png"
    fig.savefig(p1)
    plt.close(fig)
    paths.append(p1)

    Gp = dz.G_design if dz.G_design is not None else dz.G
    cl = ct.feedback(Gp * dz.K, np.eye(2))
    fig, ax = plt.subplots(figsize=(6.5, 4.2), dpi=90)
    for sys_, style, name in (
        (Gp, "C0", "G (eq 27 + actuators)" if dz.act is not None else "G (plant, eq 27)"),
        (dz.Gs, "C1", "G_s = G W (shaped)"),
        (Gp * dz.K, "C2", "G K (loop)"),
        (cl, "C3", "closed loop"),
    ):
        sv = singular_values(sys_, w)
        ax.loglog(f, sv[:, 0], style, label=name)
        ax.loglog(f, sv[:, -1], style, ls="--")
    ax.loglog(f, gd, "k:", lw=2, label="G_d (desired)")
    ax.axhline(1.0, color="0.6", lw=0.8)
    ax.set_ylim(1e-4, 1e5)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("singular values (solid max, dashed min)")
    ax.set_title("Fig 14: gamma = %.2f (gamma_min %.2f)" % (dz.gamma, dz.gamma_min))
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    p2 = out_dir / "hinf_singular_values.png"
    fig.savefig(p2)
    plt.close(fig)
    paths.append(p2)
    return paths


def _report(dz: HinfDesign) -> str:
    c = dz.checks
    lines = [
        f"J_c2eq = {dz.params.J_c2eq:.4f} kg m^2, J_v = {dz.params.J_v:.1f} kg m^2",
        f"shuffle mode: {shuffle_mode(dz.G.A)[0] / (2 * np.pi):.2f} Hz, zeta {shuffle_mode(dz.G.A)[1]:.3f}",
        f"weights: d12 = {dz.d12:.4f}, k1 = {dz.k_gain[0]:.4f}, k2 = {dz.k_gain[1]:.4f}, w_I = {dz.w_I:.3f} rad/s",
        f"gamma_min = {dz.gamma_min:.4f}, gamma = {dz.gamma:.4f} (limit {GAMMA_MAX})",
        "shaped-plant crossover [Hz]: "
        + ", ".join(f"{k} {v}" for k, v in ((k, [round(x, 2) for x in v]) for k, v in c["shaped_crossover_hz"].items())),
        "loop G K crossover [Hz]:     "
        + ", ".join(f"{k} {v}" for k, v in ((k, [round(x, 2) for x in v]) for k, v in c["loop_crossover_hz"].items())),
    ]
    for name, m in c["margins"].items():
        lines.append(
            f"loop-at-a-time at {name}: GM {m['gain_margin_db']:.1f} dB, PM {m['phase_margin_deg']:.1f} deg "
            f"at {m['gain_crossover_hz']:.2f} Hz"
        )
    if dz.act is not None:
        a = dz.act
        lines.insert(2, f"design plant: eq 27 behind clutch actuator {a.clutch_wn_rad_s:.1f} rad/s zeta {a.clutch_zeta:.2f}, "
                        f"PMSM lag {1e3 * a.ps_tau_s:.1f} ms, delay {1e3 * a.delay_s:.2f} ms (Pade {a.pade_order})")
    lines += [
        f"peak |S| = {c['sensitivity_peak']:.3f}, peak |T| = {c['complementary_sensitivity_peak']:.3f}",
        f"closed-loop min damping = {c['closed_loop_min_damping']:.3f}",
        f"controller order {dz.Kd.nstates}, discrete controller spectral radius {c['controller_spectral_radius']:.6f}",
        f"discrete closed loop spectral radius: no delay {c['spectral_radius_no_delay']:.6f}, "
        f"one tick delay {c['spectral_radius_one_tick_delay']:.6f}",
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    """CLI: synthesise, check, write the coefficient JSON and the plots (``brdct hinf``)."""
    ap = argparse.ArgumentParser(prog="brdct hinf", description=__doc__.splitlines()[0])
    ap.add_argument("--params", default=DEFAULT_PARAMS, help="bench parameter TOML (reads [drivetrain])")
    ap.add_argument("--out", default=DEFAULT_OUT, help="coefficient JSON to write")
    ap.add_argument("--plots", default=DEFAULT_PLOTS, help="directory for the PNG figures ('' = none)")
    args = ap.parse_args(argv)
    params_path = Path(args.params)
    try:
        p = load_drivetrain_params(params_path)
    except (OSError, ValueError) as exc:
        print(f"brdct hinf: {exc}", file=sys.stderr)
        return 2
    dz = design(p)
    print(_report(dz))
    ok = True
    if dz.gamma > GAMMA_MAX:
        print(f"FAIL: gamma {dz.gamma:.3f} > {GAMMA_MAX}", file=sys.stderr)
        ok = False
    for key in ("spectral_radius_no_delay", "spectral_radius_one_tick_delay"):
        if not dz.checks[key] < 1.0:
            print(f"FAIL: {key} = {dz.checks[key]:.6f} >= 1", file=sys.stderr)
            ok = False
    print(f"runtime cascade vs K: max relative difference {dz.checks['structured_equals_K']:.2e}")
    if not dz.checks["structured_equals_K"] < 1e-9:
        print("FAIL: structured runtime cascade does not reproduce K", file=sys.stderr)
        ok = False
    if not ok:
        return 1
    doc = coefficients_document(dz, params_path)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {out}")
    if args.plots:
        for path in write_plots(dz, Path(args.plots)):
            print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
