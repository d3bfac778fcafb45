"""Endurance scenario (issue 6, ``brdct benchmark endurance``): repeated up- and down-shifts for
as long as the run lasts (``--max-seconds``).

Cycle: launch in gear 1 with ``ps_torque_nm`` -> up-shift 1->2 at ``upshift_rpm`` of the
clutch-1 shaft -> in gear 2 the driver lifts to ``coast_torque_nm`` and the load module brakes
with ``brake_nm`` until the clutch-1 shaft is below ``downshift_rpm`` -> power-on down-shift
2->1 (small positive torque) -> gear 1, brake off, full demand -> up-shift again. If the
firmware ends in FAULT_SAFE the driver requests RESET_FAULT and launches again (counted). The
run is successful when it reaches its time limit or ``--max-seconds`` with shifts completed.

Before that relaunch the bench host brings the rig to rest, as an operator would: the load
brake stops the vehicle and the PMSM drive is held in its own speed loop at 0 rad/s. Why the
PMSM too: FAULT_SAFE and NEUTRAL command 0 Nm and the drive has no drag, so it kept coasting at
~170 rad/s; a launch from that slip with the launch's clutch torque never locked up within the
firmware's 6 s launch limit (NEUTRAL, abort reason 6), and the real-time endurance run then
completed no shifts after its first fault reset.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

from .bench import PS_SPEED
from .scenarios import (EXP_DEMO, PH_ENGAGED, PH_FAULT, PH_NEUTRAL, REQ_DOWNSHIFT, REQ_DRIVE, REQ_LAUNCH,
                        REQ_RESET_FAULT, REQ_UPSHIFT, RPM, Scenario)


@dataclass
class EnduranceScenario(Scenario):
    ps_torque_nm: float = 21.0
    coast_torque_nm: float = 3.0
    brake_nm: float = 400.0
    upshift_rpm: float = 300.0
    downshift_rpm: float = 200.0
    rest_rad_s: float = 1.0             # vehicle and PMSM slower than this: at rest, relaunch
    upshifts: int = 0
    downshifts: int = 0
    fault_resets: int = 0
    #: host monotonic time (time.perf_counter) of each fault reset, so that the endurance
    #: summary can put it next to the stalls both processes measured (brdct_common.realtime)
    fault_reset_perf_s: list = field(default_factory=list)
    fault_reset_codes: list = field(default_factory=list)
    _state: str = "launch"
    _since: float = 0.0

    def start(self, bench):
        super().start(bench)
        r = self.requests
        r.driver_torque_nm = self.ps_torque_nm
        r.ps_torque_setpoint = self.ps_torque_nm
        r.request = REQ_LAUNCH
        r.target_gear = 1

    def finish(self, t, success, reason):
        if reason.startswith("firmware entered FAULT_SAFE"):
            return                                   # handled below: reset and launch again
        if reason.startswith("max ticks") or reason.startswith("time limit"):
            success = self.upshifts > 0
            reason = f"endurance run complete: {self.upshifts} up-shifts, {self.downshifts} down-shifts, " \
                     f"{self.fault_resets} fault resets"
        super().finish(t, success, reason)

    def update(self, t, bench, fw):
        super().update(t, bench, fw)
        if self.finished or not fw.valid:
            return
        r = self.requests
        w_c1 = bench.i1 * bench.w_d
        st = self._state
        if fw.phase == PH_FAULT and st != "reset":
            self._state = "reset"
            self.fault_resets += 1
            self.fault_reset_perf_s.append(time.perf_counter())    # rare event, not per tick
            self.fault_reset_codes.append(fw.fault_code)
            bench.brake_cmd = 0.0
            r.request = REQ_RESET_FAULT
            self.events.append((round(t, 4), "fault reset", f"code {fw.fault_code}"))
            return
        if st == "reset":
            if fw.phase == PH_NEUTRAL:
                moving = False
                if w_c1 > self.rest_rad_s:
                    bench.brake_cmd = self.brake_nm        # stop before launching again
                    moving = True
                if not -self.rest_rad_s <= bench.w_ps <= self.rest_rad_s:
                    # the bench host's own drive speed loop, over the firmware's 0 Nm this tick
                    bench.set_power_source(PS_SPEED, 0.0, 0.0)
                    moving = True
                if not moving:
                    bench.brake_cmd = 0.0
                    self._state = "launch"
                    r.driver_torque_nm = self.ps_torque_nm
                    r.request = REQ_LAUNCH
                    r.target_gear = 1
        elif st == "launch":
            if fw.phase == PH_ENGAGED and fw.gear == 1:
                r.request = REQ_DRIVE
                self._state = "drive1"
        elif st == "drive1":
            if w_c1 >= self.upshift_rpm * RPM:
                r.request = REQ_UPSHIFT
                r.target_gear = 2
                self._state = "up"
        elif st == "up":
            if fw.phase == PH_ENGAGED and fw.gear == 2:
                self.upshifts += 1
                r.request = REQ_DRIVE
                r.driver_torque_nm = self.coast_torque_nm
                bench.brake_cmd = self.brake_nm
                self._state = "coast2"
        elif st == "coast2":
            if w_c1 < self.downshift_rpm * RPM:
                bench.brake_cmd = 0.0
                r.request = REQ_DOWNSHIFT
                r.target_gear = 1
                self._state = "down"
        elif st == "down":
            if fw.phase == PH_ENGAGED and fw.gear == 1:
                self.downshifts += 1
                r.request = REQ_DRIVE
                r.driver_torque_nm = self.ps_torque_nm
                self._state = "drive1"

    def summary(self) -> dict:
        s = super().summary()
        s.update({"upshifts": self.upshifts, "downshifts": self.downshifts, "fault_resets": self.fault_resets,
                  "fault_reset_perf_s": list(self.fault_reset_perf_s),
                  "fault_reset_codes": list(self.fault_reset_codes)})
        return s


def make_endurance_scenario(time_limit_s: float = math.inf) -> EnduranceScenario:
    """The endurance scenario; the run normally ends by the plant's ``--max-seconds``."""
    return EnduranceScenario("endurance", EXP_DEMO, time_limit_s)
