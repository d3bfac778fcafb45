"""Endurance scenario's fault-reset cycle: after FAULT_SAFE the bench host requests RESET_FAULT
and relaunches only once the rig is at rest, the vehicle braked to a stop and the PMSM spun
down by the drive's own speed loop (with 0 Nm from the firmware and no drag it would coast at
its speed, and a launch from that slip never locks up)."""
from __future__ import annotations

from plant_sim.bench import PS_TORQUE, Bench
from plant_sim.endurance_scenario import make_endurance_scenario
from plant_sim.params import load_variant
from plant_sim.scenarios import PH_ENGAGED, PH_FAULT, PH_NEUTRAL, REQ_LAUNCH, REQ_RESET_FAULT, FirmwareView


def test_relaunch_waits_until_vehicle_and_pmsm_are_at_rest():
    bench = Bench(load_variant("brdct"))
    sc = make_endurance_scenario()
    sc.start(bench)
    fw = FirmwareView(valid=True, phase=PH_ENGAGED, gear=1)
    bench.w_ps = 170.0                     # PMSM coasting after the fault, vehicle still rolling
    bench.w_d = 20.0 / bench.i1
    fw.phase, fw.fault_code = PH_FAULT, 1
    sc.update(bench.t, bench, fw)
    assert sc.requests.request == REQ_RESET_FAULT and sc.fault_resets == 1 and sc.fault_reset_codes == [1]
    fw.phase, fw.fault_code = PH_NEUTRAL, 0
    relaunch_w = None
    for _ in range(20000):                 # 10 s
        bench.set_power_source(PS_TORQUE, 0.0, 0.0)       # what the firmware commands in NEUTRAL
        sc.update(bench.t, bench, fw)
        if sc.requests.request == REQ_LAUNCH:
            relaunch_w = (bench.w_ps, bench.i1 * bench.w_d)
            break
        bench.step()
    assert relaunch_w is not None, "never relaunched"
    assert abs(relaunch_w[0]) <= sc.rest_rad_s and relaunch_w[1] <= sc.rest_rad_s
    assert bench.brake_cmd == 0.0


def test_without_the_spin_down_the_pmsm_keeps_its_speed():
    """The premise: with 0 Nm commanded the bench's PMSM does not slow down by itself."""
    bench = Bench(load_variant("brdct"))
    bench.w_ps = 170.0
    for _ in range(2000):
        bench.set_power_source(PS_TORQUE, 0.0, 0.0)
        bench.step()
    assert bench.w_ps > 160.0
