"""Supervision stage of the TCU tick: touch-point adaptation between shifts, the fault monitor,
then the phase state machine (docs/faults.md, docs/phase_machine.md).

The phase machine acts on the latched safety code; TCU_STATUS.FaultCode and the event log then
show the status code (the safety code, else the held warning).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from brdct_common.rx_monitor import RxMonitor

from .actuator_plausibility import ActuatorPlausibility
from .fault_monitor import REQ_RESET_FAULT, FaultMonitor
from .phases import Phase, PhaseLimits, PhaseMachine
from .strategy import ShiftStrategy
from .tick_state import TickState
from .touch_point_adaptation import TouchPointAdaptation

if TYPE_CHECKING:    # annotations only: typed, the compiled build reads their fields natively
    from .control import Control
    from .estimation import Estimation

_PH_FAULT = int(Phase.FAULT_SAFE)
_PH_NEUTRAL = int(Phase.NEUTRAL)
_PH_ENGAGED = int(Phase.ENGAGED)
_PH_LAUNCH = int(Phase.LAUNCH)


class Supervision:
    """Fault monitor and phase machine over the estimation's observers and the control's
    actuator controllers (last tick's loop state); ``update`` is the tick's supervise stage."""

    def __init__(self, strategy: ShiftStrategy, tick_s: float, limits: PhaseLimits | None,
                 rx: RxMonitor, estimation: Estimation, control: Control,
                 friction_mu_model: float):
        self.rx = rx
        self.est = estimation
        self.control = control
        self.faults = FaultMonitor(strategy, tick_s)
        # encoder/force and seize checks (issue 11 sec 4) on the controllers' calibration
        self.plaus = ActuatorPlausibility(control.act1.cal, tick_s)
        self._plaus_update = self.plaus.update
        # touch-point adaptation between shifts (sec 4), on the maps shared by observer and loops
        self.tpa = TouchPointAdaptation(estimation.obs1, estimation.obs2, (control.act1,),
                                        (control.act2, control.act2_mu), friction_mu_model)
        self.pm = PhaseMachine(limits or PhaseLimits(max_gear=2))
        # bound once at start-up: the tick calls them without building bound methods
        self._tpa_update = self.tpa.update
        self._tpa_launch = self.tpa.update_launch
        self._J_ps = strategy.J_ps
        self._dt = tick_s
        self._pm_step = self.pm.step
        self._obs1 = estimation.obs1
        self._obs2 = estimation.obs2
        self._mu_adapt = control.mu_adapt   # its below-the-design-range flags (FAULT_MU_LOW)

    def update(self, st: TickState) -> None:
        ctl = self.control
        a1 = ctl.a1
        a2 = ctl.a2
        ok = st.sensors_valid
        if ok:
            ph = st.prev_phase
            self._tpa_update(st.ticks, ph == _PH_NEUTRAL or ph == _PH_ENGAGED, a1.is_open, a2.is_open)
            # LAUNCH: eq 15 against the PS-shaft torque balance (issue 11 sec 3)
            self._tpa_launch(ph == _PH_LAUNCH, ph == _PH_NEUTRAL, st.pin.w_ps, st.T_ps_cmd,
                             self._J_ps, self._dt, st.ticks)
        pin = st.pin
        f = self.faults
        f.reset_requested = pin.driver_request == REQ_RESET_FAULT
        # fault monitor: range, plausibility, bus and mu checks of this tick (docs/faults.md)
        f.update(ok, st.enc1, st.enc2, st.f1_meas, st.f2_meas, pin.w_ps, pin.inputs_valid)
        f.check_clutch(0, self._obs1, a1, ok, st.commanding)
        f.check_clutch(1, self._obs2, a2, ok, st.commanding)
        pl = self.plaus
        pl.sensor_tick = st.sensor_tick    # the seize check judges new sensor frames only
        # raw force readings: the detection must not depend on whether the part-friction DOB runs
        self._plaus_update(0, self._obs1, a1, ok, st.commanding, st.f1_meas)
        self._plaus_update(1, self._obs2, a2, ok, st.commanding, st.f2_meas)
        f.check_actuator_plausibility(0, pl.encoder_bad[0], pl.seized[0], pl.encoder_ticks)
        f.check_actuator_plausibility(1, pl.encoder_bad[1], pl.seized[1], pl.encoder_ticks)
        ad = self._mu_adapt
        if f.reset_requested:
            ad.rearm_low()
        f.check_mu_low(0, ad.mu_low1)
        f.check_mu_low(1, ad.mu_low2)
        T_ps = st.T_ps_cmd
        f.check_speeds(ok, pin.w_ps, pin.w_c1, pin.w_c2, T_ps > 5.0 or T_ps < -5.0)
        if self.tpa.adapted:
            f.note_touch_point_adapted()
        f.check_rx(self.rx, ok, st.ticks - st.sensor_tick)
        if ok:
            s1 = pin.w_ps - pin.w_c1
            s2 = pin.w_ps - pin.w_c2
            f.check_mu(self._obs1, s1 > 5.0 or s1 < -5.0)
            f.check_mu(self._obs2, s2 > 5.0 or s2 < -5.0)
        pin.fault_code = f.finish_tick()
        pout = st.pout
        self._pm_step(pin, pout)
        if pout.phase == _PH_FAULT and f.latched == 0:
            f.note_phase_abort()        # FAULT_SAFE by a phase time limit: code 2
        pin.fault_code = f.status_code


__all__ = ["Supervision"]
