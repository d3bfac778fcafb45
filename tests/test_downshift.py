"""Power-on down-shift 2->1 on the simulated bench (in-process lockstep): after the up-shift the
driver asks for gear 1 under torque; the firmware runs PRESELECT -> INERTIA_PHASE (PS speed raised
to the gear-1 shaft while the off-going clutch slips at the driver torque) -> TORQUE_PHASE ->
LOCKUP -> ENGAGED(1), on both benches, without a fault."""
from __future__ import annotations

import pytest

from plant_sim.scenarios import CMD_START, PH_ENGAGED, PH_FAULT, REQ_DOWNSHIFT, UpshiftScenario
from tools.run.inprocess import InProcessBench


class UpThenDown(UpshiftScenario):
    def update(self, t, bench, fw):
        r = self.requests
        if r.request == REQ_DOWNSHIFT:
            self._track(t, fw)
            if fw.valid and fw.phase == PH_FAULT:
                self.finish(t, False, f"FAULT_SAFE (code {fw.fault_code})")
            elif fw.valid and fw.phase == PH_ENGAGED and fw.gear == 1:
                self.finish(t, True, "down-shift 2->1 completed")
            elif t > self.time_limit_s:
                self.finish(t, False, "time limit")
            return
        super().update(t, bench, fw)
        if self.finished and self.success:           # up-shift done: now ask for the down-shift
            self.finished = False
            self.t_up_done = t
            r.request = REQ_DOWNSHIFT
            r.target_gear = 1
            r.command = CMD_START


@pytest.mark.parametrize("variant", ["brdct", "conventional"])
def test_power_on_downshift_completes(variant):
    bench = InProcessBench("upshift-validation", variant=variant)
    sc = UpThenDown("up-down", 3, 12.0, settle_after_s=0.3)
    bench.plant.scenario = sc
    sc.start(bench.plant.bench)
    try:
        summary = bench.run()
    finally:
        bench.close()
    assert summary["success"], summary["reason"]
    phases = summary["phases"]
    i = len(phases) - 1 - phases[::-1].index("PRESELECT")
    assert phases[i:] == ["PRESELECT", "INERTIA_PHASE", "TORQUE_PHASE", "LOCKUP", "ENGAGED"]
    assert summary["sim_time_s"] - sc.t_up_done < 1.5        # within the shift's time budget
    b = bench.plant.bench
    assert b.stuck1 and abs(b.w_ps - b.i1 * b.w_d) < 1e-6     # engaged in gear 1 again


# --- comfort over the mu envelope (issue 11 sec 2) --------------------------------------------
# Cells of the down-shift envelope (tools/analysis/envelope.py, docs/experiments.md) whose max jerk
# was above the comfort bound before the slip-in (base a3e90b7: 24.8, 29.2, 33.7, 23.9
# m/s^3). The jerk came from the PS speed raise loading the still-locked off-going clutch (it let
# go late, at twice the driver torque) and, on the conventional pack, from the torque phase's PS
# step that the synchronised on-coming clutch could not hold (docs/experiments.md).
WORST_CELLS = [
    ("brdct", 0.0, 1.0, 40.0),
    ("brdct", 0.0, 1.4, 160.0),
    ("conventional", -0.4, 1.31, 40.0),
    ("conventional", 0.0, 1.31, 40.0),
]


@pytest.mark.parametrize("variant,err,scale,temp", WORST_CELLS)
def test_downshift_jerk_within_comfort_bound(variant, err, scale, temp):
    """The power-on down-shift completes and its max vehicle jerk (shift request to the end of
    the run, the envelope's figure and jerk filter) stays within the comfort bound at the
    envelope cells that exceeded it."""
    from tools.analysis.envelope import COMFORT_JERK_M_PER_S3, run_cell
    row = run_cell({"scenario": "downshift", "variant": variant, "mu_model_error": err,
                    "mu_scale": scale, "disk_temp_c": temp})
    assert row["completed"], row["reason"]
    assert row["max_jerk_m_per_s3"] <= COMFORT_JERK_M_PER_S3, row


def test_brdct_downshift_slips_in_before_the_speed_raise():
    """BR-DCT at mu 0.49 (scale 1.31, 40 degC; FAULT_SAFE code 24 before the slip-in): in the
    inertia phase the off-going clutch 2 stays locked while its clamp force is ramped down, the
    PS keeps the driver torque (no speed raise through a locked clutch) until the firmware sees
    the break-away, and only then raises the PS speed; the shift completes."""
    from plant_sim.scenarios import PH_INERTIA
    b = InProcessBench("downshift", variant="brdct", mu_model_error=0.0, mu_physical_scale=1.31,
                       disk_temp_c=40.0)
    ctl = b.app.control
    st = b.app.state
    P = b.plant.bench
    before = []       # (T_ps_cmd, driver torque, off-going force target, plant slip) before the break-away
    after_cmd = []    # T_ps_cmd after it
    try:
        while b.tick < 40000 and b.step():
            po = st.pout
            if po.phase != PH_INERTIA or po.shift_direction >= 0:
                continue
            if ctl.ds_break_t < 0.0:
                before.append((st.T_ps_cmd, st.pin.driver_torque_Nm, ctl.a2.force_target,
                               P.w_ps - P.i2 * P.w_d))
            else:
                after_cmd.append(st.T_ps_cmd - st.pin.driver_torque_Nm)
        summary = b.plant.finish(b.tick, None, 0.0)
    finally:
        b.close()
    assert summary["success"], summary["reason"]
    assert before and after_cmd, "no break-away seen in the inertia phase"
    assert all(t_ps == drv for t_ps, drv, _, _ in before)            # PS at the driver torque
    forces = [f for _, _, f, _ in before]
    assert all(f1 <= f0 for f0, f1 in zip(forces, forces[1:]))        # clamp only ramps down
    assert forces[-1] < 0.5 * forces[0]
    # locked (the plant's slip below the detection threshold) until the firmware sees the break-
    # away, which it does within the speed sensing's delay: the last few ticks may exceed it
    assert max(abs(s) for *_, s in before[:-4]) < ctl._ds_break_slip
    assert max(after_cmd) > 1.0                                         # then the speed raise
