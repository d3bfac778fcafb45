"""``brdct calibrate --variant brdct|conventional --out FILE``: end-of-line calibration on the
bench over CAN; writes the firmware calibration file with its provenance.

The tester (tools/calibration/eol_session.py) takes the TCU's place on the bus, runs the procedure of
tools/calibration/eol_procedure.py on both clutches, and tools/calibration/eol_identify.py turns the records into the
model values of firmware_py/calibration.py. Design values (Table 2 geometry, encoder, screw
lead, motor k_t, lever ratio of the drawing) and the control-gain sections come from the
template (default: the shipped params/firmware_<variant>.toml); everything else is identified.
Docs: docs/eol_calibration.md. Exit codes: 0 written, 1 identification failed (residual above
its limit, no file written), 2 bad input / refusing to overwrite, 3 bench not responding.
"""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import re
import sys
import time
from pathlib import Path

import numpy as np

from .eol_identify import (IdentificationError, average_sweep, fit_force_arm, fit_pack_force,
                           fit_ps_inertia, fit_pulse, fit_screw)
from .eol_procedure import (COUNTS_PER_REV, PROCEDURE_VERSION, SCREW_LEAD_M, TRAVEL_PER_COUNT,
                            ClutchRecord, Procedure, ProcedureSettings)

REPO = Path(__file__).resolve().parents[2]

# Residual limits (an identification above any of them writes no file). Chosen from the sensor
# specification (sec 3.1: force resolution 0.2 N, noise ~0.3 N, encoder 1.67 um) with margin.
RESIDUAL_LIMITS = {
    "sweep_fit_rms_N": 3.0,           # spring + cubic cushion fit of the T_c = 0 sweep
    "screw_fit_rms_N": 6.0,           # k_F i = F over both sweeps
    "force_arm_spread_rel": 0.03,     # std/mean of A over the +-slip pairs (BR-DCT; the slip-speed loop oscillates, docs)
    "pulse_fit_rms_m": 20e-6,         # mass / current-lag fit of the current pulse
    "slip_speed_error_rad_s": 1.0,    # a slip point is kept when its mean slip speed is within this
    "ps_inertia_fit_rms_rad_s": 0.1,  # linear speed ramps of the PS inertia step (speed LSB 0.02 rad/s)
}
# Stated tolerances of the identified values against an independent reference (the tests check
# them against the bench truth; docs/eol_calibration.md explains each).
TOLERANCES = {
    "touch_point_release_travel_m": 10e-6,
    "normal_force_rel": 0.03,         # N(x) over the swept working range
    "spring_force_at_actuator_N": 3.0,
    "force_arm_rel": 0.02,            # A(theta) = R_b tan(a) + L R_a
    "force_per_amp_rel": 0.02,
    "coulomb_friction_N": 2.0,
    "equivalent_mass_rel": 0.10,
    "mu_abs": 0.025,                  # at the calibration temperature and slip speed (low-force points are worst)
}

DESIGN_KEYS = {
    "brdct": {"pack": ("R_a_mm", "R_s_mm", "R_c_mm", "R_b_mm", "alpha_deg", "beta_min_deg",
                       "force_sensor_lever"),
              "actuator": ("screw_lead_m", "torque_constant_Nm_per_A", "travel_max_m", "current_loop_tau_s"),
              "encoder": ("pulses_per_rev", "quadrature")},
    "conventional": {"pack": ("R_c_mm", "lever_ratio", "force_sensor_lever"),
                     "actuator": ("screw_lead_m", "torque_constant_Nm_per_A", "travel_max_m", "current_loop_tau_s"),
                     "encoder": ("pulses_per_rev", "quadrature")},
}
FIRMWARE_CHOICE_SECTIONS = ("observer", "control", "disturbance_observer", "closed_loop", "fault_detection")
FIRMWARE_CHOICE_KEYS = {"actuator": ("current_limit_A",),
                        "friction_model": ("mu_design_min", "mu_design_max")}


class CalibrationFailed(RuntimeError):
    pass


# ---------------------------------------------------------------------------------------------
def _design(template: dict) -> dict:
    p = template["pack"]
    return p


def run_procedure(session, settings: ProcedureSettings, variant: str, design: dict) -> list[ClutchRecord]:
    """Both clutches: home, fast pass, slow sweep, current pulse, slip points."""
    proc = Procedure(session, settings)
    records = []
    for clutch in (1, 2):
        proc.clutch = clutch
        rec = ClutchRecord(clutch)
        proc.home()
        if clutch == 1:
            proc.ps_inertia(rec)
        proc.wait_at_rest(rec)
        proc.fast_pass(rec)
        proc.slow_sweep(rec)
        avg = average_sweep(rec.sweep, settings.sweep_speed_m_per_s)
        fit = fit_pack_force(avg, rec.x_contact_rough)
        proc.current_pulse(rec, 0.5 * fit.x_touch)
        proc.slip_points(rec, slip_positions(fit, avg, settings, variant),
                         max(0.0003, fit.x_touch - settings.open_before_touch_m))
        proc.retract()
        records.append(rec)
    return records


def slip_positions(fit, avg, settings: ProcedureSettings, variant: str) -> list[tuple[float, bool]]:
    """Positions where the cushion part of the T_c = 0 force reaches the chosen fractions of the
    swept range (on the encoder grid); -s only where the actuator can hold the extra |T|/A."""
    top = float(fit.cushion(avg.x.max()))
    xs = np.linspace(fit.x_touch, avg.x.max(), 2000)
    c = fit.cushion(xs)
    out = []
    for k, frac in enumerate(settings.slip_fractions):
        x = float(np.interp(frac * top, c, xs))
        x = round(x / TRAVEL_PER_COUNT) * TRAVEL_PER_COUNT
        f = float(fit.total(x))
        reverse = f <= settings.reverse_slip_force_max_N if variant == "brdct" else k in (1, 3)
        out.append((x, reverse))
    return out


def identify(records: list[ClutchRecord], settings: ProcedureSettings, variant: str, design: dict,
             dt: float, residual_scale: float = 1.0) -> dict:
    """Model values per clutch and combined; raises IdentificationError naming the residual."""
    limits = {k: v * residual_scale for k, v in RESIDUAL_LIMITS.items()}
    deg = math.pi / 180.0
    per = []
    ps_steps = [r.ps_step for r in records if r.ps_step]
    if not ps_steps:
        raise IdentificationError("no PS inertia step in the records: T_c = T_ps - J_ps dw/dt needs J_ps")
    ps = fit_ps_inertia(ps_steps[0], settings.ps_step_torque_Nm)
    _check(limits, "ps_inertia_fit_rms_rad_s", ps.rms_rad_s, "power source")
    for rec in records:
        slow = average_sweep(rec.sweep, settings.sweep_speed_m_per_s)
        fast = average_sweep(rec.fast, settings.fast_speed_m_per_s, bin_m=40e-6)
        pf = fit_pack_force(slow, rec.x_contact_rough)
        screw = fit_screw(slow, settings.sweep_speed_m_per_s, fast, settings.fast_speed_m_per_s)
        _check(limits, "sweep_fit_rms_N", pf.rms_N, f"clutch {rec.clutch}")
        _check(limits, "screw_fit_rms_N", screw.rms_N, f"clutch {rec.clutch}")
        lever = float(design["force_sensor_lever"])
        # a slip point whose speed loop did not hold the slip speed is dropped (and counted),
        # like a retried EOL step; too few points left is an identification failure
        # T_c = T_ps - J_ps dw_ps/dt over the window (the PS follows the drive-shaft mode at
        # constant slip); a point that did not break away below the PS limit is dropped
        good = [{**s, "T_ps": s["T"], "T": s["T"] - ps.inertia_kgm2 * s["dw_ps_dt"]} for s in rec.slips
                if s["speed_error"] <= limits["slip_speed_error_rad_s"]]
        dropped = len(rec.slips) - len(good)
        rec = ClutchRecord(rec.clutch, rec.fast, rec.sweep, rec.pulse, good, rec.x_contact_rough)
        n_plus = sum(1 for s in good if s["direction"] > 0)
        if n_plus < 3:
            raise IdentificationError(f"clutch {rec.clutch}: only {n_plus} slip points held the slip speed "
                                      f"within {limits['slip_speed_error_rad_s']} rad/s (need 3)")
        arm = fit_force_arm(rec.slips, lever)
        pulse = fit_pulse(rec.pulse, dt, screw.force_per_amp_N_per_A, pf.spring, screw.coulomb_N,
                          screw.viscous_Ns_per_m, TRAVEL_PER_COUNT)
        _check(limits, "pulse_fit_rms_m", pulse.rms_m, f"clutch {rec.clutch}")
        per.append({"rec": rec, "pack": pf, "screw": screw, "arm": arm, "pulse": pulse, "dropped": dropped})
    out = {"per_clutch": per, "ps": ps}
    if variant == "brdct":
        rbt = design["R_b_mm"] * 1e-3 * math.tan(design["alpha_deg"] * deg)
        R_a = design["R_a_mm"] * 1e-3
        for d in per:
            _check(limits, "force_arm_spread_rel", d["arm"].spread_rel, f"clutch {d['rec'].clutch}")
        A = float(np.mean([d["arm"].A_m for d in per]))
        L = (A - rbt) / R_a
        c = rbt + L * R_a                     # dx_r/dtheta (virtual work of the ideal lever)
        rho = rbt / c                         # dDelta/dx_r
        a1 = float(np.mean([d["pack"].a1 for d in per]))
        a3 = float(np.mean([d["pack"].a3 for d in per]))
        s0 = float(np.mean([d["pack"].s0 for d in per]))
        s1 = float(np.mean([d["pack"].s1 for d in per]))
        b6 = design["R_s_mm"] * 1e-3 * math.sin(design["beta_min_deg"] * deg) + rbt * math.cos(design["beta_min_deg"] * deg)
        out.update(A=A, L=L, release_travel_per_rad=c,
                   k1=A * a1 / (rbt * rho), k3=A * a3 / (rbt * rho ** 3),
                   spring_moment_0=A * s0, spring_moment_slope=A * s1 * c,
                   spring_preload_N=A * s0 / b6, spring_rate=A * s1 * c / b6,
                   touch_q=[d["pack"].x_touch / c for d in per], q_per_x=1.0 / c)

        def normal_force(x, xt):
            u = np.maximum(np.asarray(x) - xt, 0.0)
            return (A / rbt) * u * (a1 + a3 * u * u)
    else:
        i_lev = float(design["lever_ratio"])
        a1 = float(np.mean([d["pack"].a1 for d in per]))
        a3 = float(np.mean([d["pack"].a3 for d in per]))
        s0 = float(np.mean([d["pack"].s0 for d in per]))
        s1 = float(np.mean([d["pack"].s1 for d in per]))
        out.update(k1=i_lev ** 2 * a1, k3=i_lev ** 4 * a3, spring_preload_N=i_lev * s0,
                   spring_rate=i_lev ** 2 * s1, touch_q=[d["pack"].x_touch / i_lev for d in per],
                   q_per_x=1.0 / i_lev, dF_dT=[v for d in per for v in d["arm"].dF_dT_N_per_Nm])

        def normal_force(x, xt):
            u = np.maximum(np.asarray(x) - xt, 0.0)
            return i_lev * u * (a1 + a3 * u * u)
    # eq 34 table: mu at the calibration temperature from the +s points, averaged over clutches
    R_c = design["R_c_mm"] * 1e-3
    rows = []
    for d in per:
        xt = d["pack"].x_touch
        rows.append([(s["x"], s["T"] / (R_c * float(normal_force(s["x"], xt))), s["temp_C"], s["slip"])
                     for s in d["rec"].slips if s["direction"] > 0])
    # points are matched by position rank across the clutches (same cushion fractions)
    n = min(len(r) for r in rows)
    table_x = [float(np.mean([r[k][0] for r in rows])) for k in range(n)]
    table_mu = [float(np.mean([r[k][1] for r in rows])) for k in range(n)]
    rev = [s["T"] / (R_c * float(normal_force(s["x"], d["pack"].x_touch)))
           for d in per for s in d["rec"].slips if s["direction"] < 0]
    temps = [r[k][2] for r in rows for k in range(n) if math.isfinite(r[k][2])]
    out.update(mu_table_x=table_x, mu_table_mu=table_mu, mu_reverse=rev,
               mu_clutch_spread=float(max(abs(rows[0][k][1] - rows[1][k][1]) for k in range(n))),
               disk_temp_C=float(np.mean(temps)) if temps else math.nan,
               disk_temp_range_C=[float(min(temps)), float(max(temps))] if temps else [],
               slip_speed=float(np.mean([r[k][3] for r in rows for k in range(n)])))
    scr = [d["screw"] for d in per]
    k_F = float(np.mean([s.force_per_amp_N_per_A for s in scr]))
    m_eq = float(np.mean([d["pulse"].mass_kg for d in per]))
    out.update(force_per_amp=k_F, coulomb=float(np.mean([s.coulomb_N for s in scr])),
               viscous=float(np.mean([s.viscous_Ns_per_m for s in scr])),
               hysteresis=float(np.mean([s.hysteresis for s in scr])),
               hysteresis_std=float(np.mean([s.hysteresis_std for s in scr])),
               m_eq=m_eq, current_tau=float(np.mean([d["pulse"].current_tau_s for d in per])),
               residuals={"sweep_fit_rms_N": max(d["pack"].rms_N for d in per),
                          "screw_fit_rms_N": max(d["screw"].rms_N for d in per),
                          "pulse_fit_rms_m": max(d["pulse"].rms_m for d in per),
                          "slip_speed_error_rad_s": max(s["speed_error"] for d in per for s in d["rec"].slips),
                          "ps_inertia_fit_rms_rad_s": ps.rms_rad_s,
                          **({"force_arm_spread_rel": max(d["arm"].spread_rel for d in per)}
                             if variant == "brdct" else {})},
               limits=limits)
    return out


def _check(limits: dict, key: str, value: float, where: str) -> None:
    if not math.isfinite(value) or value > limits[key]:
        raise IdentificationError(f"{where}: residual {key} = {value:.4g} is above its limit {limits[key]:.4g}")


# ---------------------------------------------------------------------------------------------
# writing

def _sections_text(template_text: str) -> dict[str, str]:
    """Top-level sections of the template text, verbatim (header line to the next header)."""
    out: dict[str, str] = {}
    name = None
    buf: list[str] = []
    for line in template_text.splitlines():
        m = re.match(r"^\[([A-Za-z_][\w.]*)\]", line)
        if m:
            if name is not None:
                out[name] = "\n".join(buf).rstrip() + "\n"
            name, buf = m.group(1), [line]
        elif name is not None:
            buf.append(line)
    if name is not None:
        out[name] = "\n".join(buf).rstrip() + "\n"
    return {k: v for k, v in out.items() if "." not in k}


def _f(v: float, digits: int = 6) -> str:
    return repr(float(f"{v:.{digits}g}"))


def _list(vs, digits: int = 6) -> str:
    return "[" + ", ".join(_f(v, digits) for v in vs) + "]"


def render(variant: str, ident: dict, template: dict, template_text: str, prov: dict) -> str:
    deg = math.pi / 180.0
    p = template["pack"]
    secs = _sections_text(template_text)
    L = []
    L.append(f"# Firmware calibration ({variant}): GENERATED by `brdct calibrate --variant {variant}` "
             f"(tools/calibration/calibrate.py, procedure {PROCEDURE_VERSION}) on the bench over CAN.")
    L.append("# Do not edit identified values by hand: re-run the end-of-line calibration "
             "(docs/eol_calibration.md).")
    L.append("# Every value is one of: identified (from the sweeps and slip points), design (drawing /")
    L.append("# datasheet: paper Table 2 geometry, encoder sec 3.1, screw lead, motor k_t, actuator")
    L.append("# stroke) or a firmware design choice ([observer], [control], [disturbance_observer],")
    L.append(f"# copied verbatim from the template {prov['template']}). SI units unless the key says otherwise.")
    L.append("")
    L.append(f'variant = "{variant}"')
    L.append("")
    L.append("[provenance]")
    for k in ("generated_by", "procedure_version", "date_utc", "bench_params_file", "bench_params_sha256",
              "bus", "template"):
        L.append(f'{k} = "{prov[k]}"')
    L.append(f"sim_time_s = {_f(prov['sim_time_s'])}")
    L.append(f"wall_time_s = {_f(prov['wall_time_s'], 4)}")
    L.append(f"calibration_disk_temperature_C = {_f(ident['disk_temp_C'], 4)}   # BENCH_STATUS C1/C2_DiskTemp during the mu points")
    L.append(f"calibration_slip_speed_rad_s = {_f(ident['slip_speed'], 4)}")
    L.append(f"sensor_hysteresis = {_f(ident['hysteresis'], 4)}   # force sensor part friction (F_up - F_dn)/(F_up + F_dn), averaged out")
    L.append(f"sensor_hysteresis_std = {_f(ident['hysteresis_std'], 3)}")
    L.append(f"mu_reverse_slip = {_list(ident['mu_reverse'], 4)}   # mu at -s (not used by eq 34; symmetry check)")
    L.append(f"mu_clutch_spread = {_f(ident['mu_clutch_spread'], 3)}   # max |mu_1 - mu_2| at the same point")
    if variant == "brdct":
        L.append(f"force_arm_A_m = {_f(ident['A'])}   # A = R_b tan(alpha) + L R_a from the +-slip pairs (eq 15)")
        for d in ident["per_clutch"]:
            a = d["arm"]
            L.append(f"force_arm_clutch{d['rec'].clutch}_m = {_list(a.A_each)}")
        a = ident["per_clutch"][0]["arm"]
        L.append(f"force_arm_slope_m_per_m = {_f(a.slope_m_per_m, 3)}   # dA/dx_r over the slip points, clutch 1")
        L.append(f"force_arm_slope_stderr = {_f(a.slope_stderr, 3)}")
        L.append(f"spring_moment_Nm = [{_f(ident['spring_moment_0'])}, {_f(ident['spring_moment_slope'])}]   # F_s B = M0 + M1 theta (identifiable product)")
    else:
        L.append(f"self_energizing_dF_dT_N_per_Nm = {_list(ident['dF_dT'], 3)}   # eq 10: 0 (BR-DCT: -1/A)")
    L.append(f"slip_points_dropped = {json.dumps([d['dropped'] for d in ident['per_clutch']])}   # per clutch: slip speed not held, or static capacity above the PS torque limit")
    L.append(f"ps_inertia_kgm2 = {_f(ident['ps'].inertia_kgm2, 5)}   # PS rotor, open-clutch torque step: T_c = T_ps - J_ps dw_ps/dt at the slip points")
    L.append("touch_point_release_travel_m = " + _list([d["pack"].x_touch for d in ident["per_clutch"]]))
    L.append(f"design_values = {json.dumps([f'{s}.{k}' for s, ks in DESIGN_KEYS[variant].items() for k in ks])}")
    L.append(f"firmware_choices = {json.dumps([f'{s}.*' for s in FIRMWARE_CHOICE_SECTIONS] + [f'{s}.{k}' for s, ks in FIRMWARE_CHOICE_KEYS.items() for k in ks])}")
    L.append("")
    L.append("[provenance.residuals]")
    for k, v in ident["residuals"].items():
        L.append(f"{k} = {_f(v, 4)}")
    L.append("")
    L.append("[provenance.limits]")
    for k, v in ident["limits"].items():
        if k in ident["residuals"]:
            L.append(f"{k} = {_f(v, 4)}")
    L.append("")
    L.append("[provenance.tolerances]")
    for k, v in TOLERANCES.items():
        L.append(f"{k} = {_f(v, 4)}")
    L.append("")
    L.append("[pack]")
    if variant == "brdct":
        for k in ("R_a_mm", "R_s_mm", "R_c_mm", "R_b_mm", "alpha_deg", "beta_min_deg"):
            L.append(f"{k} = {_f(p[k])}   # design (Table 2)")
        L.append(f"beta_max_deg = {_f(p['beta_min_deg'])}   # beta(theta) and F_s are not separable from F_s B: held at the design beta_min")
        L.append(f"lever_L0 = {_f(ident['L'])}   # identified: (A - R_b tan(alpha)) / R_a at the working point")
        L.append("lever_L_slope = 0.0   # not identifiable: A changes < 0.1 % over the slip points (see provenance)")
        L.append(f"spring_preload_N = {_f(ident['spring_preload_N'])}   # identified F_s B / B(beta_min) at theta = 0")
        L.append(f"spring_rate_N_per_rad = {_f(ident['spring_rate'])}   # identified d(F_s B)/dtheta / B(beta_min)")
        L.append(f"cushion_k1_N_per_m = {_f(ident['k1'])}   # identified (T_c = 0 sweep, N = (F_a A - F_s B)/(R_b tan a))")
        L.append(f"cushion_k3_N_per_m3 = {_f(ident['k3'])}")
        L.append(f"touch_point_theta_rad = {_list(ident['touch_q'])}   # identified per clutch (1, 2)")
        L.append(f"release_travel_per_rad = {_f(ident['release_travel_per_rad'])}   # R_b tan(alpha) + L0 R_a (virtual work)")
        L.append(f"force_sensor_lever = {_f(p['force_sensor_lever'])}   # design: sensor at the actuator output (Fig 5)")
        theta_max = float(template["actuator"]["travel_max_m"]) / ident["release_travel_per_rad"]
        L.append(f"theta_max_rad = {_f(theta_max)}   # actuator stroke / release_travel_per_rad")
    else:
        i_lev = float(p["lever_ratio"])
        L.append(f"R_c_mm = {_f(p['R_c_mm'])}   # design (Table 2 disk)")
        L.append(f"lever_ratio = {_f(i_lev)}   # design (drawing): not identifiable, only N/i and mu i are measurable")
        L.append(f"spring_preload_N = {_f(ident['spring_preload_N'])}   # identified (eq 10 before the touch point)")
        L.append(f"spring_rate_N_per_m = {_f(ident['spring_rate'])}")
        L.append(f"cushion_k1_N_per_m = {_f(ident['k1'])}   # identified (T_c = 0 sweep, N = i F_r - F_s)")
        L.append(f"cushion_k3_N_per_m3 = {_f(ident['k3'])}")
        L.append(f"touch_point_xp_m = {_list(ident['touch_q'])}   # identified per clutch (1, 2)")
        L.append(f"xp_max_m = {_f(float(template['actuator']['travel_max_m']) / i_lev)}   # actuator stroke / lever ratio")
        L.append(f"force_sensor_lever = {_f(p['force_sensor_lever'])}   # design: sensor at the actuator output")
    L.append("")
    L.append(secs["encoder"].rstrip())
    L.append("")
    a = template["actuator"]
    k_t = float(a["torque_constant_Nm_per_A"])
    lead = float(a["screw_lead_m"])
    eta = ident["force_per_amp"] / (k_t * 2.0 * math.pi / lead)
    J = ident["m_eq"] * (lead / (2.0 * math.pi)) ** 2
    L.append("[actuator]                 # DC motor + ball screw")
    L.append(f"screw_lead_m = {_f(lead)}   # design (screw drawing); defines x_r from the encoder")
    L.append(f"screw_efficiency = {_f(eta, 5)}   # identified: k_F = {ident['force_per_amp']:.2f} N/A over k_t 2 pi / p")
    L.append(f"torque_constant_Nm_per_A = {_f(k_t)}   # motor datasheet (only k_t eta is identifiable)")
    L.append(f"motor_inertia_kgm2 = {_f(J, 4)}   # identified: m_eq = {ident['m_eq']:.1f} kg from the current pulse")
    L.append(f"coulomb_friction_N = {_f(ident['coulomb'], 4)}   # identified (up/down motor force at two speeds)")
    L.append(f"viscous_friction_Ns_per_m = {_f(ident['viscous'], 4)}   # identified (same)")
    L.append(f"current_loop_tau_s = {_f(float(a['current_loop_tau_s']))}   # driver datasheet: NOT identifiable at 0.5 ms frames (pulse fit {ident['current_tau'] * 1e3:.2f} ms stays at its start value)")
    L.append(f"current_limit_A = {_f(float(a['current_limit_A']))}   # firmware choice (driver rating)")
    L.append(f"travel_max_m = {_f(float(a['travel_max_m']))}   # design (actuator stroke); the pack stops the actuator long before")
    L.append("")
    fm = template["friction_model"]
    L.append("[friction_model]           # mu-based models (eq 34 and the position_mu inverse model)")
    L.append(f"mu_design_min = {_f(fm['mu_design_min'])}   # design range sec 2.3")
    L.append(f"mu_design_max = {_f(fm['mu_design_max'])}   # constraint 1 must hold at this mu")
    L.append(f"mu_model = {_f(float(np.mean(ident['mu_table_mu'])), 3)}   # identified: mean of the eq-34 table")
    L.append(f"# eq 34 table: mu at the calibration temperature ({ident['disk_temp_C']:.1f} degC) and slip speed "
             f"({ident['slip_speed']:.1f} rad/s) over release travel x_r [m]; held constant outside.")
    L.append(f"mu_table_x_r_m = {_list(ident['mu_table_x'])}")
    L.append(f"mu_table_mu = {_list(ident['mu_table_mu'], 4)}")
    L.append("")
    for s in FIRMWARE_CHOICE_SECTIONS:
        L.append(secs[s].rstrip())
        L.append("")
    return "\n".join(L)


# ---------------------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    from brdct_common.transport import BUS_KINDS
    ap = argparse.ArgumentParser(prog="brdct calibrate", description=__doc__.split("\n\n")[0])
    ap.add_argument("--variant", required=True, choices=("brdct", "conventional"))
    ap.add_argument("--out", required=True, help="calibration file to write")
    ap.add_argument("--force", action="store_true", help="overwrite an existing file")
    ap.add_argument("--bus", default="auto", choices=BUS_KINDS)
    ap.add_argument("--channel", default=None)
    ap.add_argument("--params", default=None, help="bench parameter file the launched bench runs (default: the variant's)")
    ap.add_argument("--attach", action="store_true", help="do not launch a bench; one is already on the bus")
    ap.add_argument("--template", default=None,
                    help="design values and control sections (default params/firmware_<variant>.toml)")
    ap.add_argument("--peer-timeout", type=float, default=10.0, help="seconds without a bench tick before giving up")
    ap.add_argument("--records", default=None, help="also write the raw records (JSON) here")
    ap.add_argument("--from-records", default=None, help="identify from recorded raw data instead of the bench")
    ap.add_argument("--residual-scale", type=float, default=1.0, help="scale all residual limits (noisier rigs)")
    return ap


def _records_to_json(records: list[ClutchRecord]) -> dict:
    def conv(o):
        if isinstance(o, np.ndarray):
            return o.tolist()
        if isinstance(o, dict):
            return {k: conv(v) for k, v in o.items()}
        if isinstance(o, list):
            return [conv(v) for v in o]
        return o
    return {"records": [{"clutch": r.clutch, "fast": conv(r.fast), "sweep": conv(r.sweep), "pulse": conv(r.pulse),
                         "slips": conv(r.slips), "x_contact_rough": r.x_contact_rough,
                         "ps_step": conv(r.ps_step), "rest_waits": conv(r.rest_waits)} for r in records]}


def _records_from_json(data: dict) -> list[ClutchRecord]:
    out = []
    for r in data["records"]:
        rec = ClutchRecord(r["clutch"], fast=r["fast"], sweep=r["sweep"], pulse=r["pulse"], slips=r["slips"],
                           x_contact_rough=r["x_contact_rough"], ps_step=r.get("ps_step", {}),
                           rest_waits=r.get("rest_waits", []))
        out.append(rec)
    return out


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from brdct_common.paramfile import ParamError, load_toml
    out = Path(args.out)
    if out.exists() and not args.force:
        print(f"brdct calibrate: {out} exists; refusing to overwrite without --force", file=sys.stderr)
        return 2
    if out.parent and not out.parent.exists():
        print(f"brdct calibrate: {out.parent}: output directory does not exist", file=sys.stderr)
        return 2
    tpath = Path(args.template) if args.template else REPO / "params" / f"firmware_{args.variant}.toml"
    try:
        template = load_toml(tpath)
    except ParamError as exc:
        print(f"brdct calibrate: {exc}", file=sys.stderr)
        return 2
    if template.get("variant") != args.variant:
        print(f"brdct calibrate: {tpath}: variant: template is {template.get('variant')!r}, "
              f"--variant is {args.variant!r}", file=sys.stderr)
        return 2
    template_text = tpath.read_text()
    if args.residual_scale <= 0.0:
        print(f"brdct calibrate: --residual-scale: must be > 0, got {args.residual_scale}", file=sys.stderr)
        return 2
    settings = ProcedureSettings()
    t0 = time.monotonic()
    dt = 0.0005
    prov = {"generated_by": "brdct calibrate", "procedure_version": PROCEDURE_VERSION,
            "date_utc": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "template": _rel(tpath)}
    if args.from_records:
        try:
            data = json.loads(Path(args.from_records).read_text())
            records = _records_from_json(data)
            prov.update(data["provenance"])
        except (OSError, ValueError, KeyError) as exc:
            print(f"brdct calibrate: {args.from_records}: not a records file ({exc})", file=sys.stderr)
            return 2
    else:
        from .eol_session import BenchNotResponding, EolSession
        try:
            with EolSession(args.variant, bus=args.bus, channel=args.channel, params=args.params,
                            attach=args.attach, peer_timeout_s=args.peer_timeout,
                            startup_timeout_s=max(args.peer_timeout, 5.0) if args.attach else 60.0) as s:
                records = run_procedure(s, settings, args.variant, template["pack"])
                sim_t = s.meas.t
                prov.update(bench_params_file=_rel(Path(s.bench_params_file)) if s.bench_params_file
                            else "attached bench (not reported)",
                            bench_params_sha256=s.bench_params_sha256 or "not reported",
                            bus=f"{s.iface}:{'(fresh channel)' if s.iface == 'brdct_unix' else s.channel}",
                            sim_time_s=sim_t)
        except BenchNotResponding as exc:
            print(f"brdct calibrate: bench not responding: {exc}; no file written", file=sys.stderr)
            return 3
        except IdentificationError as exc:
            print(f"brdct calibrate: identification failed: {exc}; no file written", file=sys.stderr)
            return 1
        prov["wall_time_s"] = time.monotonic() - t0
        if args.records:
            Path(args.records).write_text(json.dumps({**_records_to_json(records), "provenance": prov}))
    try:
        ident = identify(records, settings, args.variant, template["pack"], dt, args.residual_scale)
    except IdentificationError as exc:
        print(f"brdct calibrate: identification failed: {exc}; no file written", file=sys.stderr)
        return 1
    text = render(args.variant, ident, template, template_text, prov)
    # validate before writing: the firmware loader must accept what we write
    from firmware_py.calibration import CalibrationError, calibration_from_dict
    import tomllib
    try:
        calibration_from_dict(tomllib.loads(text), str(out))
    except (CalibrationError, tomllib.TOMLDecodeError) as exc:
        print(f"brdct calibrate: the identified calibration does not validate: {exc}; no file written",
              file=sys.stderr)
        return 1
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, out)
    print(f"brdct calibrate: wrote {out} ({args.variant}, {prov.get('sim_time_s', 0):.1f} s on the bench, "
          f"{prov.get('wall_time_s', 0):.1f} s wall)", file=sys.stderr)
    return 0


def _rel(p: Path) -> str:
    try:
        return str(Path(p).resolve().relative_to(REPO))
    except ValueError:
        return str(p)


if __name__ == "__main__":
    sys.exit(main())
