"""Measurement: up-shift 1->2 and power-on down-shift 2->1 under mu uncertainty, both variants
(in-process lockstep bench, tools/run/inprocess.py).

Injected, per run:
- ``MuModelError`` X (BENCH_SCENARIO_CTRL, relative): mu_model -> mu_model (1 + X) in every
  mu-based model of the firmware (the conventional pack's eq 34 table, the position_mu model; on
  the BR-DCT the mu-based feed-forward). The firmware applies it outside the tie-up experiment
  (control.Control._select_models); for firmware versions that apply it only in the tie-up
  experiment, ``--force-error`` sets it on the actuator controllers after the model selection
  (a local override, for the before/after comparison).
- ``mu_physical_scale`` S: the bench's physical facing mu scaled by S (plant side), so that the
  bench mu at the shift reaches the paper's design range ends 0.3 and 0.5 (mu_ref 0.40 -> S = 0.75, 1.25).
- the disk temperature at the start (80 degC, plant_sim.scenarios.SHIFT_DISK_TEMP_C, unless the
  case says 40 or 160 degC).

Prints one row per (variant, case): up-shift and down-shift completion, the final reason and
fault code, the shift durations. Not a test: it prints what it saw.
"""
from __future__ import annotations

import argparse
import json
import math
import sys

from plant_sim.scenarios import PH_ENGAGED, PH_FAULT, REQ_DOWNSHIFT, SHIFT_DISK_TEMP_C, UpshiftScenario
from tools.run.inprocess import InProcessBench

MU_ERRORS = (-0.4, -0.2, 0.0, 0.2, 0.4)
# bench mu seen in the slip phases at scale 1 (80 degC; measured by this script, column mu@slip):
# the scales that move it to the design range ends 0.3 and 0.5 (sec 2.3)
MU_AT_SLIP = 0.362
S_LO, S_HI = 0.3 / MU_AT_SLIP, 0.5 / MU_AT_SLIP
#: (MuModelError, mu scale, disk temperature degC)
CASES = ([(e, 1.0, SHIFT_DISK_TEMP_C) for e in MU_ERRORS]
         + [(0.0, S_LO, SHIFT_DISK_TEMP_C), (0.0, S_HI, SHIFT_DISK_TEMP_C),
            (0.0, S_LO, 160.0), (0.0, S_HI, 40.0),
            (0.4, S_LO, SHIFT_DISK_TEMP_C), (-0.4, S_HI, SHIFT_DISK_TEMP_C),
            (0.0, 0.7, SHIFT_DISK_TEMP_C)])      # the last: outside the design range


class UpThenDown(UpshiftScenario):
    """Up-shift 1->2, then a power-on down-shift 2->1 at the same driver torque."""

    t_up_done = math.nan
    up_result = ""
    down_fault = 0

    def update(self, t, bench, fw):
        r = self.requests
        if r.request == REQ_DOWNSHIFT:
            self._track(t, fw)
            if fw.valid and fw.phase == PH_FAULT:
                self.down_fault = fw.fault_code
                self.finish(t, False, f"down-shift: FAULT_SAFE (code {fw.fault_code})")
            elif fw.valid and fw.phase == PH_ENGAGED and fw.gear == 1:
                self.finish(t, True, "down-shift 2->1 completed")
            elif t > self.time_limit_s:
                self.finish(t, False, "down-shift: time limit")
            return
        super().update(t, bench, fw)
        if self.finished and not self.success:
            self.up_result = self.reason
        if self.finished and self.success:
            self.up_result = "ok"
            self.finished = False
            self.t_up_done = t
            r.request = REQ_DOWNSHIFT
            r.target_gear = 1
            r.command = 1


def _force_error(app, err: float) -> None:
    """Local override for firmware that applies MuModelError only in the tie-up experiment."""
    ctl = app.control
    orig = ctl._select_models

    def select(st):
        orig(st)
        if st.tieup == 0:
            for a in (ctl.act1, ctl.act2):
                a.set_mu_model_error(err)
    ctl._select_models = select


def run_case(variant: str, err: float, scale: float, temp_c: float, force_error: bool) -> dict:
    bench = InProcessBench("upshift-validation", variant=variant)
    sc = UpThenDown("up-down", 3, 14.0, settle_after_s=0.3, mu_model_error=err, mu_physical_scale=scale)
    sc.disk_temp_c = temp_c
    bench.plant.scenario = sc
    if force_error:
        _force_error(bench.app, err)
    sc.start(bench.plant.bench)
    mu_seen = []
    flare = 0.0          # max w_ps - w_c1 [rad/s] in the up-shift's torque/inertia phase
    td_min = math.inf    # min drive-shaft torque during the up-shift [Nm] (tie-up: negative)
    try:
        while bench.step():
            b = bench.plant.bench
            if bench.tick % 200 == 0 and abs(b.T_c2) > 5.0 and abs(b.w_ps - b.i2 * b.w_d) > 2.0:
                mu_seen.append(b.mu2)
            if sc.requests.request == 3 and math.isnan(sc.t_up_done):
                ph = sc.phases_seen[-1] if sc.phases_seen else -1
                if ph in (4, 5):
                    d = b.w_ps - b.i1 * b.w_d
                    flare = d if d > flare else flare
                    td_min = b.T_d if b.T_d < td_min else td_min
        summary = bench.plant.finish(bench.tick, None, 0.0)
    finally:
        bench.close()
    up_ok = sc.up_result == "ok"
    return {"variant": variant, "mu_model_error": err, "mu_scale": scale, "disk_temp_C": temp_c,
            "up_ok": up_ok, "up_result": sc.up_result or summary["reason"],
            "up_shift_s": sc.t_shift_end - sc.t_shift_start if up_ok else math.nan,
            "down_ok": bool(summary["success"]) and up_ok,
            "down_shift_s": summary["sim_time_s"] - sc.t_up_done if up_ok else math.nan,
            "reason": summary["reason"], "up_flare_rad_s": flare, "up_Td_min_Nm": td_min,
            "mu_bench_slip_mean": sum(mu_seen) / len(mu_seen) if mu_seen else math.nan}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variant", choices=("brdct", "conventional", "both"), default="both")
    ap.add_argument("--force-error", action="store_true",
                    help="set MuModelError on the actuator controllers after the model selection")
    ap.add_argument("--json", help="write the rows to this file")
    args = ap.parse_args(argv)
    variants = ("brdct", "conventional") if args.variant == "both" else (args.variant,)
    rows = []
    print(f"{'variant':13s} {'err':>5s} {'scale':>5s} {'T_C':>4s} {'mu@slip':>7s} {'up':>4s} {'t_up':>6s} "
          f"{'down':>4s} {'t_down':>6s} {'flare':>6s} {'Td_min':>7s}  reason")
    for v in variants:
        for err, scale, temp in CASES:
            r = run_case(v, err, scale, temp, args.force_error)
            rows.append(r)
            print(f"{v:13s} {err:+5.2f} {scale:5.2f} {temp:4.0f} {r['mu_bench_slip_mean']:7.3f} "
                  f"{'ok' if r['up_ok'] else 'FAIL':>4s} {r['up_shift_s']:6.3f} "
                  f"{'ok' if r['down_ok'] else 'FAIL':>4s} {r['down_shift_s']:6.3f} {r['up_flare_rad_s']:6.2f} {r['up_Td_min_Nm']:7.1f}  {r['reason']}", flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
