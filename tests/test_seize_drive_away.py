"""A seized actuator in the drive-away launch (issue 11 sec 4: detected within 20 ms in any
phase).

The campaign's "launch" rows are the standstill lock-up of the shift scenarios; this is the
drive-away LAUNCH (engine-like source, pedal step at 0.5 s, clutch 1 slipping under torque
control for ~1.5 s). There the clutch-1 screw holds almost still: in the conventional launch a
healthy screw moves 19 um in the 20 ms after 0.5 s of LAUNCH and needs 90 ms to leave the
seize check's +-20 counts (33 um). A screw seized there cannot be told from a healthy one by
its position until the controller asks it to move that far, so the latency is measured from
the later of the injection and the moment the healthy screw of the same run without the fault
first leaves that band (when "position not following the command" first becomes observable),
and it must stay within 20 ms. Seize checks in docs/faults.md ("Seize detection in the
drive-away launch").
"""
from __future__ import annotations

import pytest

from firmware_py.fault_monitor import FAULT_ACT_SEIZED1
from plant_sim.fault_injection import FaultSchedule, parse_fault_spec
from tools.run.inprocess import InProcessBench

LIMIT_S = 0.020
#: the observability band [encoder counts]: the seize check's shipped 20 counts, fixed here so
#: that a check loosened in the calibration makes this test fail instead of moving its reference
BAND_COUNTS = 20
DELAYS_S = (0.1, 0.5, 1.2)          # after LAUNCH starts: the slip start, mid-slip, near lock-up
MAX_TICKS = 12000


def _healthy_screw(variant: str) -> tuple[list, float]:
    b = InProcessBench("launch", variant=variant)
    try:
        path = []
        while b.tick < MAX_TICKS and b.step():
            path.append((b.plant.bench.t, b.plant.bench.act1.x))
        return path, BAND_COUNTS * b.app.supervision.plaus.travel_per_count
    finally:
        b.close()


def _seized(variant: str, delay_s: float) -> tuple[float, float]:
    """(injection time, detection time) [s] of clutch 1's screw seized ``delay_s`` into LAUNCH."""
    b = InProcessBench("launch", variant=variant)
    try:
        sched = FaultSchedule([parse_fault_spec(f"actuator_stall,trigger=launch,delay={delay_s},clutch=1")])
        b.plant.scenario.fault_schedule = sched
        b.plant.fault_schedule = sched
        ev = sched.events[0]
        faults = b.app.supervision.faults
        while b.tick < MAX_TICKS and b.step():
            if faults.status_code == FAULT_ACT_SEIZED1:
                return ev.t_fired, b.plant.bench.t
        return ev.t_fired, float("nan")
    finally:
        b.close()


@pytest.mark.parametrize("variant", ["brdct", "conventional"])
def test_a_screw_seized_in_the_drive_away_launch_is_found_within_20_ms_of_being_observable(variant):
    path, band = _healthy_screw(variant)
    for delay in DELAYS_S:
        t_inj, t_det = _seized(variant, delay)
        assert t_inj == t_inj, f"{variant}: the seize at LAUNCH + {delay} s was never injected"
        assert t_det == t_det, f"{variant}: a screw seized at LAUNCH + {delay} s was never found (code 33)"
        x0 = next(x for t, x in path if t >= t_inj)
        t_obs = next((t for t, x in path if t > t_inj and abs(x - x0) >= band), float("inf"))
        late = t_det - min(max(t_inj, t_obs), t_det)
        assert late <= LIMIT_S, (
            f"{variant}, seized at LAUNCH + {delay} s: found {1e3 * (t_det - t_inj):.1f} ms after the "
            f"injection, {1e3 * late:.1f} ms after a healthy screw left +-{band * 1e6:.0f} um "
            f"({1e3 * (t_obs - t_inj):.1f} ms after the injection)")
