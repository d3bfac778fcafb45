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
