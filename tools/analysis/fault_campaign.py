"""``brdct faults``: the fault campaign. Every fault class, injected during the launch, the torque
phase and the inertia phase of a launch + up-shift 1->2, run in lockstep with plant and firmware
in one process (tools.run.inprocess: same PlantProcess/TcuProcess code as the two-process bench,
deterministic and fast). Prints one table row per run:

fault, phase, detected (yes/no), detection time [ms] (first non-zero TCU_STATUS.FaultCode after
the injection), code, reaction taken, peak negative clutch torque [Nm] (plant truth, from the
injection on: tie-up shows here), max jerk [m/s^3] (filtered, tools.analysis.experiments.vehicle_jerk),
safe state reached (FAULT_SAFE with both clutch torques < 1 Nm and PS torque request 0 at the
end; a clutch seized by actuator_stall cannot open and is exempt), crash (an exception in plant or firmware: must be no).

The expected outcome of each row (docs/faults.md) is :data:`EXPECTED`; tests/test_fault_campaign
asserts it.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

from brdct_common.bus_faults import BusFaultInjector
from firmware_py import fault_monitor as fm
from firmware_py.phases import Phase
from plant_sim.fault_injection import FAULT_KINDS, FaultEvent, campaign_scenario

PHASES = ("launch", "torque", "inertia")
#: delay after the phase trigger [s] (the launch sequence, the torque phase and the inertia
#: phase of the nominal run last ~0.14 s, ~0.18 s and ~0.3 s)
DELAY_S = {"launch": 0.03, "torque": 0.03, "inertia": 0.05}
#: clutch the fault is put on, per phase: the clutch that matters there (the engaged/active
#: one), except drift, which is only observable on an open clutch (docs/faults.md)
CLUTCH = {"launch": 1, "torque": 2, "inertia": 2}
CLUTCH_OPEN = {"launch": 2, "torque": 1, "inertia": 1}
BUS_DURATION_S = {"bus_burst": 0.01, "bus_off": 0.2}
SHORT_BURST_S = 0.001            # a burst within the 1.5 ms timeout: warning only

SAFE = "FAULT_SAFE"
WARN = "warning, continue"
NONE = "none"

#: fault kind -> (expected code(s) per clutch index 1/2 or None if clutch-independent,
#: reaction, max detection time [ms]); None code = not detectable in that run (documented)
EXPECTED = {
    "force_stuck": ((fm.FAULT_FORCE_STUCK1, fm.FAULT_FORCE_STUCK2), SAFE, 25.0),
    "force_drift": ((fm.FAULT_POS_FORCE1, fm.FAULT_POS_FORCE2), SAFE, 100.0),
    "force_noise": ((fm.FAULT_FORCE_NOISY1, fm.FAULT_FORCE_NOISY2), SAFE, 15.0),
    "force_saturate": ((fm.FAULT_FORCE1, fm.FAULT_FORCE2), SAFE, 5.0),
    # actuator plausibility (firmware_py/actuator_plausibility.py): the encoder speed against the
    # motor current and force; before it, the eq 15 consistency (24/25) at 26-37 ms
    "encoder_loss": ((fm.FAULT_ENC_FORCE1, fm.FAULT_ENC_FORCE2), SAFE, 10.0),
    "speed_dropout": (fm.FAULT_SPEED_DROPOUT, SAFE, 5.0),
    # unbalanced motor force with the encoder standing still (before: frozen encoder 20 ms, 26/27)
    "actuator_stall": ((fm.FAULT_ACT_SEIZED1, fm.FAULT_ACT_SEIZED2), SAFE, 20.0),
    # a screw at 10 % speed does not accelerate as its current says: the encoder speed check
    # (31/32) before the position-error check (28/29, 19 ms)
    "actuator_slow": ((fm.FAULT_ENC_FORCE1, fm.FAULT_ENC_FORCE2), SAFE, 10.0),
    "clutch_wear": (fm.WARN_MU_DEVIATION, WARN, 400.0),
    "spring_ageing": (fm.WARN_SPRING_MODEL, WARN, 400.0),
    "mu_step": (fm.WARN_MU_DEVIATION, WARN, 400.0),
    "hot_disk": (fm.WARN_MU_DEVIATION, WARN, 400.0),
    "bus_cut": (fm.FAULT_INPUT_TIMEOUT, SAFE, 5.0),
    "bus_burst": (fm.FAULT_INPUT_TIMEOUT, SAFE, 5.0),
    "bus_burst_short": (fm.WARN_RX_LOST, WARN, 5.0),
    "bus_delay": (fm.WARN_RX_LATE, WARN, 5.0),
    "bus_delay_long": (fm.FAULT_INPUT_TIMEOUT, SAFE, 10.0),
    "bus_duplicate": (fm.WARN_RX_SEQUENCE, WARN, 5.0),
    "bus_reorder": (fm.WARN_RX_SEQUENCE, WARN, 5.0),
    "bus_corrupt": (fm.WARN_RX_CRC, WARN, 5.0),
    "bus_babble": (fm.WARN_RX_FLOOD, WARN, 5.0),
    "bus_off": (fm.FAULT_INPUT_TIMEOUT, SAFE, 5.0),
}
CASES = tuple(EXPECTED)
#: rows whose documented outcome differs from their fault's default (docs/faults.md says why);
#: code 0 = not detectable in that phase
EXPECTED_PHASE = {
    ("speed_dropout", "launch"): (None, SAFE, 40.0),
    # force drift on the open clutch 1 in the torque phase: the force band at the encoder
    # position (31) at ~41 ms, before the zero-torque residual (24, 52.5 ms before)
    ("force_drift", "torque"): (fm.FAULT_ENC_FORCE1, SAFE, 100.0),
    ("actuator_slow", "inertia"): (0, NONE, math.inf),
    # mu_step at launch: no longer a lock-up timeout. The facing mu rises as the slip falls
    # (plant_sim/friction.py), so the -0.1 step still leaves ~0.30 at lock-up (0.24 with the
    # former rising mu(slip)) and the launch locks in time: warning 45 only, the default row
    # hot_disk at launch: the lock-up adds clamp at low mu (control._lockup_clamp_factor) and
    # locks up (286.5 ms) instead of the former LOCKUP_TIMEOUT (code 2): warning 45, the default row
}
VARIANTS = ("brdct", "conventional")
#: the conventional pack's rows that differ from the BR-DCT's (it has no eq 14/15: no mu
#: deviation, zero-torque residual or spring-model warning; docs/faults.md)
EXPECTED_VARIANT = {"conventional": {
    # drift on the open clutch, below its touch point: the lever model F_a = F_s (31/32); before
    # the actuator plausibility only the range end at 1990 N found it (393 ms)
    ("force_drift", "launch"): (fm.FAULT_ENC_FORCE2, SAFE, 100.0),
    ("force_drift", "torque"): (fm.FAULT_ENC_FORCE1, SAFE, 100.0),
    ("force_drift", "inertia"): (fm.FAULT_ENC_FORCE1, SAFE, 100.0),
    # the lock-up's extra clamp closes the slip (279.5 ms): no code 2 any more, and no eq 14 to warn
    ("hot_disk", "launch"): (0, NONE, math.inf),
    # a slowed screw in the inertia phase: the robust controller's loop keeps it moving at
    # 10-20 mm/s and the per-tick speed residual stays under its 25 mm/s limit (undetected
    # before); the residual's mean over 10 consecutive fresh frames is beyond 7.5 mm/s
    # (actuator_plausibility._window): 32 at 5 ms; issue 11 sec 4 asks 20 ms
    ("actuator_slow", "inertia"): (fm.FAULT_ENC_FORCE2, SAFE, 20.0),
    **{(c, p): (0, NONE, math.inf) for c in ("spring_ageing", "mu_step") for p in PHASES},
    # facing wear (0.84 mm of release travel, both clutches): the force sensor reads N + F_s (eq 10)
    # whatever the torque, so the touch-point adaptation's eq-10 tracking re-identifies the kiss
    # point of a loaded clutch (touch_point_adaptation._track_eq10): warning 46 within 5-70 ms.
    # Before it the eq-34 clamp on the old map carried ~1/3 of its torque: the launch missed its
    # lock-up limit (code 2 at 271 ms, FAULT_SAFE) and the inertia row tied up (-27.9 Nm)
    **{("clutch_wear", p): (fm.WARN_TOUCH_POINT, WARN, 100.0) for p in PHASES},
    ("hot_disk", "torque"): (0, NONE, math.inf),
    ("hot_disk", "inertia"): (0, NONE, math.inf),
    # force_noise/inertia: the noise detector (23) and the force band at the encoder position (32)
    # race for the same inconsistency, half a millisecond apart; 690c9bd let the band win (an
    # override here until the mu adaptation's episodes, 2026-12-25, moved the operating point
    # back): the generic row (the noise code) holds again
}}


@dataclass
class CampaignRow:
    fault: str
    phase: str
    clutch: int
    detected: bool
    detection_ms: float
    code: int
    code_name: str
    reaction: str
    peak_negative_torque_Nm: float
    max_jerk_m_per_s3: float
    safe_state: bool
    recovered: bool
    crash: bool
    expected_code: int
    expected_reaction: str
    expected_max_ms: float
    error: str = ""

    @property
    def as_expected(self) -> bool:
        if self.expected_code == 0:          # documented as not detectable: no reaction either
            return not self.crash and self.reaction == NONE
        reaction = self.expected_reaction
        return (not self.crash and self.detected and self.code == self.expected_code
                and self.reaction.startswith(reaction)
                and self.detection_ms <= self.expected_max_ms
                and (self.expected_reaction != SAFE or self.safe_state))


def expected_for(case: str, phase: str, variant: str = "brdct") -> tuple[int, str, float, int]:
    """(code, reaction, max detection time [ms], clutch) documented for one row."""
    codes, reaction, t_ms = EXPECTED[case]
    clutch = CLUTCH_OPEN[phase] if case == "force_drift" else CLUTCH[phase]
    code = codes[clutch - 1] if isinstance(codes, tuple) else codes
    over = EXPECTED_VARIANT.get(variant, {}).get((case, phase)) or EXPECTED_PHASE.get((case, phase))
    if over is not None:
        code = code if over[0] is None else over[0]
        reaction, t_ms = over[1], over[2]
    return code, reaction, t_ms, clutch


def _event(case: str, phase: str, clutch: int) -> FaultEvent:
    kind = {"bus_burst_short": "bus_burst", "bus_delay_long": "bus_delay"}.get(case, case)
    value = 6.0 if case == "bus_delay_long" else math.nan
    if case == "bus_burst_short":
        duration = SHORT_BURST_S
    elif case == "bus_burst":
        duration = BUS_DURATION_S["bus_burst"]
    elif case == "bus_off":
        duration = BUS_DURATION_S["bus_off"]
    elif case in ("bus_delay", "bus_delay_long", "bus_duplicate", "bus_reorder", "bus_corrupt", "bus_babble"):
        duration = 0.05
    else:
        duration = math.inf
    return FaultEvent(kind, trigger=phase, delay_s=DELAY_S[phase], duration_s=duration, clutch=clutch,
                      value=value)


def start_campaign_bench(events, variant: str = "brdct", observe_s: float = 0.4,
                         recover: bool = False, mu_model_error: float = 0.0):
    """An in-process launch + up-shift bench (tools.run.inprocess.InProcessBench) running the
    campaign scenario of ``events`` (FaultEvent list), with the campaign's bus fault injectors
    on both nodes (seeds 7 and 8), started; the caller steps and closes it."""
    from tools.run.inprocess import InProcessBench

    b = InProcessBench("upshift-validation", variant=variant)
    sc = campaign_scenario(events, observe_s=observe_s, recover=recover)
    sc.mu_model_error = mu_model_error
    dt = b.plant.bench.tick_s
    sched = sc.fault_schedule
    sched.bus_plant = BusFaultInjector("tx", tick_s=dt, seed=7).attach(b.plant_node)
    sched.bus_firmware = BusFaultInjector("tx", tick_s=dt, seed=8).attach(b.fw_node)
    b.plant.scenario = sc
    b.plant.fault_schedule = sched
    b.plant.start()
    return b


#: a seized actuator's row is watched until the safe state's PS hand-down along the clutch that
#: cannot open has ended (firmware_py/safe_state.py: sync <= 0.4 s, then a 0.5 s ramp), so that
#: its drive-line response and the final "PS request 0" are judged, not cut off
OBSERVE_SEIZED_S = 1.2


def run_case(case: str, phase: str, variant: str = "brdct", observe_s: float = 0.4,
             delay_s: float | None = None, value: float | None = None,
             mu_model_error: float = 0.0) -> CampaignRow:
    """One campaign row: run the launch + up-shift with ``case`` injected in ``phase`` (``delay_s``
    after the phase trigger, default DELAY_S; ``value``: fault magnitude, default the kind's;
    ``mu_model_error``: BENCH_SCENARIO_CTRL.MuModelError of the run, relative)."""
    from tools.analysis.experiments import peak_jerk, vehicle_jerk
    import numpy as np

    if case not in EXPECTED:
        raise ValueError(f"fault case {case!r} unknown; known: {', '.join(CASES)}")
    if phase not in PHASES:
        raise ValueError(f"campaign phase {phase!r} unknown; known: {', '.join(PHASES)}")
    if variant not in VARIANTS:
        raise ValueError(f"campaign variant {variant!r} unknown; known: {', '.join(VARIANTS)}")
    code_exp, reaction_exp, t_exp, clutch = expected_for(case, phase, variant)
    ev = _event(case, phase, clutch)
    if delay_s is not None:
        ev.delay_s = delay_s
    if value is not None:
        ev.value = value
    if case == "actuator_stall":
        observe_s = max(observe_s, OBSERVE_SEIZED_S)
    b = start_campaign_bench([ev], variant, observe_s=observe_s, recover=case == "bus_off",
                             mu_model_error=mu_model_error)
    sched = b.plant.fault_schedule
    t_l, code_l, phase_l, tc1, tc2, wv, tps = [], [], [], [], [], [], []
    error = ""
    try:
        while b.tick < 40000 and b.step():
            bench = b.plant.bench
            t_l.append(bench.t)
            code_l.append(b.app.supervision.faults.status_code)
            phase_l.append(b.app.state.pout.phase)
            tc1.append(bench.T_c1)
            tc2.append(bench.T_c2)
            wv.append(bench.w_v)
            tps.append(b.app.state.T_ps_cmd)
    except Exception as exc:  # noqa: BLE001 - a crash is a campaign result, reported in the row
        error = f"{type(exc).__name__}: {exc}"
    finally:
        b.close()
    t0 = sched.first_injection_s
    detected = False
    det_ms = math.nan
    code = 0
    i0 = len(t_l)
    if t0 == t0:
        # detection time: the documented code's first appearance (else the first non-zero code)
        first = -1
        for i, t in enumerate(t_l):
            if t >= t0 and code_l[i] != 0:
                if first < 0:
                    first = i
                if code_l[i] == code_exp:
                    first = i
                    break
        if first >= 0:
            detected = True
            code = code_l[first]
            det_ms = (t_l[first] - t0) * 1e3
    i_start = min(range(len(t_l)), key=lambda i: abs(t_l[i] - t0)) if t0 == t0 and t_l else 0
    went_safe = any(p == int(Phase.FAULT_SAFE) for p in phase_l[i_start:])
    sc = b.plant.scenario
    recovered = sc.t_recovered == sc.t_recovered
    if went_safe:
        reaction = SAFE + (" -> RESET_FAULT -> NEUTRAL" if recovered else "")
    elif detected:
        reaction = WARN
    else:
        reaction = NONE
    peak_neg = 0.0
    jerk = 0.0
    if t_l:
        lo = max(0, i_start)
        peak_neg = min(0.0, min(min(tc1[lo:]), min(tc2[lo:])))
        if len(t_l) - lo > 50:
            r_w = b.plant.bench.params.drivetrain.wheel_radius
            lo_j = max(0, lo - 200)
            tj = np.asarray(t_l[lo_j:])
            _, j = vehicle_jerk(tj, np.asarray(wv[lo_j:]), r_w)
            jerk = peak_jerk(tj, j, lo - lo_j)[0]
    # safe state: at the end (or at recovery) the clutches carry nothing and the PS request is 0.
    # A clutch whose actuator is seized cannot be opened by any firmware: for actuator_stall the
    # seized clutch is exempt and the other clutch must carry nothing.
    seized = clutch if case == "actuator_stall" else 0
    if recovered:
        safe = went_safe
    else:
        safe = (bool(phase_l) and phase_l[-1] == int(Phase.FAULT_SAFE) and tps[-1] == 0.0
                and (seized == 1 or abs(tc1[-1]) < 1.0) and (seized == 2 or abs(tc2[-1]) < 1.0))
    return CampaignRow(case, phase, clutch, detected, det_ms, code, fm.FAULT_NAMES.get(code, str(code)),
                       reaction, peak_neg, jerk, safe, recovered, bool(error), code_exp, reaction_exp,
                       t_exp, error)


def run_campaign(cases=CASES, phases=PHASES, variant: str = "brdct", jobs: int = 1) -> list[CampaignRow]:
    """All rows (``jobs`` > 1: worker processes, each run is independent and deterministic)."""
    work = [(c, p, variant) for c in cases for p in phases]
    if jobs > 1:
        from concurrent.futures import ProcessPoolExecutor
        with ProcessPoolExecutor(jobs) as ex:
            return list(ex.map(_run_tuple, work))
    return [_run_tuple(w) for w in work]


def _run_tuple(w) -> CampaignRow:
    return run_case(*w)


def format_table(rows) -> str:
    head = ("fault", "phase", "clutch", "detected", "det. ms", "code", "reaction", "peak neg T Nm",
            "max jerk m/s3", "safe state", "crash", "as documented")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        safe = ("yes" if r.safe_state else "NO") if r.expected_reaction == SAFE else "-"
        lines.append("| " + " | ".join((
            r.fault, r.phase, str(r.clutch), "yes" if r.detected else "NO",
            f"{r.detection_ms:.1f}" if r.detected else "-", f"{r.code} {r.code_name}", r.reaction,
            f"{r.peak_negative_torque_Nm:.1f}", f"{r.max_jerk_m_per_s3:.1f}", safe,
            "YES" if r.crash else "no", "yes" if r.as_expected else "NO")) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="brdct faults", description=__doc__.split("\n\n")[0])
    ap.add_argument("--fault", action="append", choices=CASES, help="fault case (repeatable; default all)")
    ap.add_argument("--phase", action="append", choices=PHASES, help="phase (repeatable; default all)")
    ap.add_argument("--variant", default="brdct", choices=VARIANTS)
    ap.add_argument("--jobs", type=int, default=1, help="worker processes")
    ap.add_argument("--json", default=None, help="also write the rows to this JSON file")
    args = ap.parse_args(argv)
    rows = run_campaign(tuple(args.fault or CASES), tuple(args.phase or PHASES), args.variant, args.jobs)
    print(format_table(rows))
    bad = [r for r in rows if not r.as_expected]
    print(f"\n{len(rows)} runs, {len(rows) - len(bad)} as documented, "
          f"{sum(r.crash for r in rows)} crashes", file=sys.stderr)
    if args.json:
        Path(args.json).write_text(json.dumps([asdict(r) | {"as_expected": r.as_expected} for r in rows],
                                              indent=2, default=str))
    return 0 if not bad else 1


if __name__ == "__main__":
    sys.exit(main())
