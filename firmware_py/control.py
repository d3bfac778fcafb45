"""Control stages of the TCU tick: references, shift control, actuator control.

* references (:meth:`Control.references`): on a phase entry, the torque-phase start values and
  the inertia-phase planners (slip, drive torque) and the H-inf controller's bumpless entry;
* shift control (:meth:`Control.shift_control`): in the inertia phase the planned references
  and the H-inf controller (sec 3.2.2) for up-shifts, a PS speed raise for power-on down-shifts;
* actuator control (:meth:`Control.actuators`): the tie-up experiment's actuator models
  (sec 3.4), each clutch's role (phase machine output) -> its command, the PS command, then the
  inverse actuator model and the force/position loops -> motor currents.

The robust controller (issue 11, docs/control.md; calibration [closed_loop]) adds, outside the
tie-up experiment only: the slip guard (slip_guard.py) and the online mu adaptation
(mu_adaptation.py), both run at the start of the shift-control stage, and the part-friction
disturbance observer in the eq-15 loops (estimation stage). The switch is in
:meth:`Control._select_models`. The torque loops of the BR-DCT close on eq 15 in every torque
command (actuator_control.py, "mu_free"), with or without it.

The per-role clutch commands are methods bound once at start-up into a list indexed by
``ClutchRole`` (checked complete, like the phase machine's tables); the same for ``PsRole``.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from .actuator_control import ClutchActuatorController
from .calibration import FirmwareCalibration
from brdct_common.generated.dbc_values import ActuatorDriverMode, ExperimentId, PsMode, TieupProtocol
from .launch_control import LaunchController
from .mu_adaptation import MuAdaptation
from .phases import ClutchRole, Phase, PsRole
from .reference_planner import DriveTorqueReferencePlanner, SlipReferencePlanner
from .safe_state import SeizedClutchHandDown
from .shift_controller import HinfCoefficients, HinfShiftController
from .slip_guard import SlipGuard
from .strategy import ShiftStrategy
from .tick_state import TIEUP_LEGACY, TIEUP_OFF, TIEUP_PAPER, TickState

if TYPE_CHECKING:    # annotations only: typed, the compiled build reads their fields natively
    from .estimation import Estimation

_PH_TP = int(Phase.TORQUE_PHASE)
_PH_IP = int(Phase.INERTIA_PHASE)
_PH_FAULT = int(Phase.FAULT_SAFE)
_PH_INIT = int(Phase.INIT)
_PH_NEUTRAL = int(Phase.NEUTRAL)
_PH_LAUNCH = int(Phase.LAUNCH)
_PH_LOCKUP = int(Phase.LOCKUP)
_PH_ENGAGED = int(Phase.ENGAGED)

# DBC value tables (generated module), as plain ints for the tick
PS_MODE_OFF, PS_MODE_TORQUE, PS_MODE_SPEED = int(PsMode.OFF), int(PsMode.TORQUE), int(PsMode.SPEED)
EXP_LAUNCH_FORWARD = int(ExperimentId.LAUNCH_FORWARD)
EXP_LAUNCH_BACKWARD = int(ExperimentId.LAUNCH_BACKWARD)
EXP_TIEUP = int(ExperimentId.TIEUP)
TIEUP_PROTOCOL_PAPER, TIEUP_PROTOCOL_LEGACY = int(TieupProtocol.PAPER), int(TieupProtocol.LEGACY)
# TCU_ACTUATOR_CMD.Cn_Mode: RETRACT while the controller is OPEN, CURRENT otherwise (= driver_mode)
_DRV_RETRACT, _DRV_CURRENT = int(ActuatorDriverMode.RETRACT), int(ActuatorDriverMode.CURRENT)

#: The clutch command of each role: ClutchRole -> Control method (bound at start-up).
CLUTCH_COMMANDS = {
    ClutchRole.OPEN: "_cmd_open",
    ClutchRole.SLIP_LAUNCH: "_cmd_slip_launch",
    ClutchRole.HOLD: "_cmd_hold",
    ClutchRole.TORQUE_RAMP_UP: "_cmd_ramp_up",
    ClutchRole.TORQUE_RAMP_DOWN: "_cmd_ramp_down",
    ClutchRole.RELEASE_OPEN_LOOP: "_cmd_open",
    ClutchRole.INERTIA_CONTROL: "_cmd_inertia",
    ClutchRole.SLIP_HOLD: "_cmd_slip_hold",
    ClutchRole.EXPERIMENT: "_cmd_experiment",
}
#: The power-source command of each PS role.
PS_COMMANDS = {
    PsRole.ZERO: "_ps_zero",
    PsRole.DRIVER_DEMAND: "_ps_driver",
    PsRole.HINF: "_ps_hinf",
    PsRole.SPEED_CONTROL: "_ps_speed",
}


def _bind_table(obj, table: dict, enum, what: str) -> list:
    """Start-up: one bound method per enum member, indexed by its value; every member needs one."""
    missing = [m.name for m in enum if m not in table]
    if missing:
        raise ValueError(f"{what}: no command for {missing}")
    out = [None] * (max(int(m) for m in enum) + 1)
    for member, name in table.items():
        fn = getattr(obj, name, None)
        if fn is None:
            raise ValueError(f"{what}: {member.name} names unknown method {name!r}")
        out[int(member)] = fn
    return out


class Control:
    """Shift and actuator control of both clutches and the power source."""

    def __init__(self, cal: FirmwareCalibration, strategy: ShiftStrategy, coeffs: HinfCoefficients,
                 estimation: Estimation, tick_s: float):
        self.s = strategy
        self.dt = tick_s
        self.est = estimation
        obs1 = estimation.obs1
        obs2 = estimation.obs2
        # the variant's own inverse model, and the mu-based one that the tie-up experiment uses
        # for the on-coming clutch (sec 3.4); both exist from start-up
        self.act1 = ClutchActuatorController(cal, 1, observer=obs1)
        self.act2 = ClutchActuatorController(cal, 2, observer=obs2)
        self.act2_mu = ClutchActuatorController(cal, 2, inverse_model="position_mu", observer=obs2)
        self.a1 = self.act1             # controllers in effect (the tie-up selects act2_mu)
        self.a2 = self.act2
        self.w_b_downshift = 2.0 * 3.141592653589793 * 4.0   # rad/s, PS speed-raise loop bandwidth
        self.hinf = HinfShiftController(coeffs)
        self.slip_plan = SlipReferencePlanner()
        self.td_plan = DriveTorqueReferencePlanner()
        self.launch = LaunchController(strategy, tick_s)      # LAUNCH: launch_control.py
        self.hand_down = SeizedClutchHandDown(strategy.safe_state, strategy.J_ps, tick_s)   # FAULT_SAFE
        # strategy values the per-tick code reads (no attribute chains in the tick)
        self._hold_margin = strategy.hold_torque_margin
        self._hold_min = strategy.hold_torque_min_Nm
        self._tp_ramp_s = strategy.torque_phase_ramp_s
        self._ip_margin = strategy.open_loop_ip_margin
        self._x_force_bwd = strategy.experiment_force_max_backward_N
        self._x_force_fwd = strategy.experiment_force_max_forward_N
        self._J_ps = strategy.J_ps
        self._clutch_cmd = _bind_table(self, CLUTCH_COMMANDS, ClutchRole, "CLUTCH_COMMANDS")
        self._ps_cmd = _bind_table(self, PS_COMMANDS, PsRole, "PS_COMMANDS")
        self._hinf_step = self.hinf.step
        self._slip_sample = self.slip_plan.sample
        self._slip_rate = self.slip_plan.sample_rate
        # robust controller (off in the tie-up experiment: _select_models)
        cl = cal.closed_loop
        self._closed_enabled = cl.enabled
        self._closed_dob = cl.enabled and cl.part_friction_dob
        self.guard = SlipGuard(cal, strategy.J_ps, tick_s)
        # only the variant's own controllers adapt; act2_mu is the tie-up experiment's model
        self.mu_adapt = MuAdaptation(cal, strategy.J_ps, tick_s, (self.act1,), (self.act2,),
                                     estimation.pack1, estimation.pack2, estimation.tb_est.w_f)
        self._tb = estimation.tb_est              # its filtered PS acceleration (guard, adaptation)
        self._guard_update = self.guard.update
        self._adapt_update = self.mu_adapt.update
        # lock-up at low mu (issue 11 sec 4): LOCKUP's clamp factor, latched into ENGAGED
        self._boost_delay = cl.lockup_boost_delay_s
        self._boost_rate = cl.lockup_boost_rate_per_s
        self._boost_max = cl.lockup_boost_max
        self._boost_lock_slip = cl.guard_lock_slip_rad_s
        self.lockup_boost = 1.0
        self.lockup_loaded_since_s = -1.0   # LOCKUP phase time at the kiss point (-1: not yet)
        # power-on down-shift slip-in (robust controller only; _cmd_slip_hold)
        self._ds_break_slip = cl.downshift_breakaway_slip_rad_s
        self._ds_slipin_rate = cl.downshift_slipin_rate_Nm_per_s
        self._ds_slipin_floor = cl.downshift_slipin_floor
        self._ds_rise_s = cl.downshift_torque_rise_s
        self._mu_design_max = cal.friction_model.mu_design_max
        self.ds_slipin = False          # this inertia phase uses the slip-in
        self.ds_break_t = -1.0          # inertia-phase time of the off-going break-away (-1: still locked)
        self.ds_T_break = 0.0           # off-going torque target at the break-away [Nm]
        self.ds_T_end = 0.0             # ... and at the end of its rise [Nm]
        self.ds_ramp_t0 = 0.0           # phase time the present clamp ramp started [s]
        self.ds_ramp_c0 = 0.0           # its start value [Nm]
        self.ds_relocks = 0             # times the off-going clutch locked again after a break-away
        self.ds_cap = 0.0               # slip-in capacity command (at the HOLD clamp's mu) [Nm]
        self.ds_floor_ratio = 1.0       # h(mu_hold) / h(mu_design_max), set at the phase entry
        self.ds_slip_prev = 0.0         # on-coming slip of the last tick [rad/s] (slip-in)
        self.ds_slip_rate = 0.0         # its filtered rate [rad/s^2]: the slip plan's entry slope
        self._ds_rate_k = min(1.0, 2.0 * 3.141592653589793 * 20.0 * tick_s)   # 20 Hz, as the torque balance's a_ps
        self.ds_T_cmd = 0.0             # last slip-hold torque target [Nm]: the torque phase's T_off0
        self.ds_T_ps_lp = 0.0           # low-passed inertia-phase PS command [Nm] ...
        self.ds_T_ps0 = 0.0             # ... latched at the torque-phase entry: the PS ramp's start
        self._ds_ps_lp_k = min(1.0, tick_s / cl.downshift_ps_filter_s)

    # ------------------------------------------------------------------ references
    def references(self, st: TickState) -> None:
        """On a phase entry: the torque-phase start values, the inertia-phase planners and the
        H-inf entry (bumpless from the torques in effect)."""
        pout = st.pout
        phase = pout.phase
        if phase == st.prev_phase:
            return
        st.prev_phase = phase
        if phase == _PH_LAUNCH:
            self.launch.start()
        elif phase == _PH_TP:
            off = st.T1_est if pout.offgoing == 1 else st.T2_est
            demand = st.pin.driver_torque_Nm
            st.T_off0 = off if off > demand else demand
            if pout.shift_direction < 0 and self.ds_slipin:
                # power-on down-shift after a slip-in: the off-going clutch slips, so its ramp-down
                # continues the command in effect (the estimate is in other terms on the
                # conventional pack: its eq-34 belief, which that command would turn into twice
                # the real torque at MuModelError -0.4), and the PS torque starts from what it
                # did in the inertia phase, the off-going clutch's real torque (_ps_driver)
                st.T_off0 = self.ds_T_cmd
                self.ds_T_ps0 = self.ds_T_ps_lp
            # the HOLD value of the last ENGAGED tick (same formula, same demand)
            st.T_hold_off = self._hold_margin * (demand if demand > self._hold_min else self._hold_min)
        elif phase == _PH_IP and pout.shift_direction < 0:
            # power-on down-shift: the off-going clutch keeps slipping at the driver torque and
            # the PS raises its speed to the on-coming shaft's (planned, jerk-limited)
            pin = st.pin
            w_on = pin.w_c2 if pout.oncoming == 2 else pin.w_c1
            self.slip_plan.start(pin.w_ps - w_on, self.s.inertia_phase_duration_s, 0.0)
            self.ds_slipin = st.closed_loop
            self.ds_break_t = -1.0
            self.ds_relocks = 0
            self.ds_ramp_t0 = 0.0
            d = pin.driver_torque_Nm
            self.ds_ramp_c0 = self._hold_margin * (d if d > self._hold_min else self._hold_min)
            ctrl = self.a1 if pout.offgoing == 1 else self.a2
            self.ds_floor_ratio = self._capacity_ratio(ctrl)
            self.ds_slip_prev = pin.w_ps - w_on
            self.ds_slip_rate = 0.0
            self.ds_T_ps_lp = pin.driver_torque_Nm
        elif phase == _PH_IP and st.inertia_control:
            pin = st.pin
            s = self.s
            w_on = pin.w_c2 if pout.oncoming == 2 else pin.w_c1
            slip = pin.w_ps - w_on
            dur = s.inertia_phase_duration_s
            self.slip_plan.start(slip, dur, 0.0)
            i_on = s.i2 if pout.oncoming == 2 else s.i1
            share = s.J_v / (s.J_v + s.J_out + i_on * i_on * s.J_ps)
            td_end = pin.driver_torque_Nm * i_on * share
            self.td_plan.start(st.Td_est, td_end, 0.0, dur)
            # bumpless from the on-coming command in effect, without the slip guard's flare
            # correction (the H-inf takes the slip over; the correction stops here)
            T_on_now = st.T_on_target - st.guard_on_Nm
            self.guard.on_add_Nm = 0.0
            self.hinf.enter(slip, st.Td_est, st.T_ps_cmd, T_on_now, pin.driver_torque_Nm, T_on_now)

    # ------------------------------------------------------------------ shift control
    def shift_control(self, st: TickState) -> None:
        """Inertia phase: planned references and the H-inf controller (sec 3.2.2) for up-shifts;
        for power-on down-shifts a PS speed raise (the H-inf design is for the clutch-2 up-shift
        plant of eq 27): T_ps = T_c,off + J_ps (d slip_ref/dt + w_b (slip_ref - slip))."""
        # robust controller: slip guard and mu adaptation from this tick's estimates
        a_ps = self._tb.a_ps
        closed = st.closed_loop
        self._guard_update(st, a_ps, closed)
        # no mu adaptation in LAUNCH: there the power source's torque is the driver's engine
        # (pedal lag, idle governor), not this firmware's PS command, so the torque balance of
        # eq 17 would teach the conventional pack a wrong mu, and a factor that moves while the
        # launch PI closes the slip puts its integral out of step: lock-up jerk 3.4 -> 21.9 m/s^3
        # measured on the drive-away launch. The shift slip phases, where the PS torque is ours,
        # are where it learns. Nor in FAULT_SAFE: the fault may be in the very signals it would
        # learn from, and a releasing clutch under a zero PS command is no shift's slip phase.
        ph = st.pout.phase
        self._adapt_update(st, a_ps, closed and ph != _PH_LAUNCH and ph != _PH_FAULT)
        g = self.guard
        st.guard_flags = g.flags
        st.guard_on_Nm = g.on_add_Nm
        st.guard_off_Nm = g.off_sub_Nm
        ad = self.mu_adapt
        st.mu_factor1 = ad.k1
        st.mu_factor2 = ad.k2
        st.mu_obs1 = ad.mu_obs1
        st.mu_obs2 = ad.mu_obs2
        pout = st.pout
        if pout.phase != _PH_IP:
            return
        pin = st.pin
        pt = pout.phase_time_s
        if pout.shift_direction < 0:
            w_on = pin.w_c2 if pout.oncoming == 2 else pin.w_c1
            slip = pin.w_ps - w_on
            tp = pt
            if self.ds_slipin:
                # slip-in: while the off-going clutch is still locked a PS speed raise only loads it
                # (its torque follows the PS, not its clamp) and the clutch lets go late and at once
                # with that extra torque: the jerk peak. The PS keeps the driver torque until the
                # clamp ramp (_cmd_slip_hold) has broken it away; the slip plan starts there.
                t0 = self.ds_break_t
                w_off = pin.w_c1 if pout.offgoing == 1 else pin.w_c2
                if t0 < 0.0:
                    self.ds_slip_rate += ((slip - self.ds_slip_prev) / self.dt - self.ds_slip_rate) * self._ds_rate_k
                    self.ds_slip_prev = slip
                    if pin.w_ps - w_off > self._ds_break_slip:
                        t0 = self.ds_break_t = pt
                        t_est = st.T1_est if pout.offgoing == 1 else st.T2_est
                        self.ds_T_break = t_est if t_est > self.ds_cap else self.ds_cap
                        # after a relock on a mu-based model the driver torque (as that model has
                        # it) was more than the PS delivers: hold the capacity command that let go
                        # this time. Not on the ball ramp: its torque loop closes on eq 15 in real
                        # torque, and `ds_cap` is a clamp at mu_hold (a 1 Nm target opened it)
                        ctrl = self.a1 if pout.offgoing == 1 else self.a2
                        relocked = self.ds_relocks > 0 and not ctrl.maps.has_mu_free
                        self.ds_T_end = self.ds_cap if relocked else pin.driver_torque_Nm
                        # from the slip and its rate at the break-away: a plan that starts flat
                        # while the freed PS already accelerates makes the loop pull the PS torque
                        # down, the off-going clutch locks again and the loop then loads it
                        self.slip_plan.start(slip, self.s.inertia_phase_duration_s, self.ds_slip_rate)
                    else:
                        st.ref_slip = slip
                        st.T_ps_downshift = pin.driver_torque_Nm
                        self.ds_T_ps_lp = pin.driver_torque_Nm
                        return
                tp = pt - t0
                if tp > self._ds_rise_s * 0.2 and pin.w_ps - w_off < 0.5 * self._ds_break_slip:
                    # locked again (a mu-based model's driver torque is more than the PS gives
                    # when its mu is off: 35 Nm real at MuModelError -0.4, 80 degC): back to the
                    # slip-in from the command in effect, PS at the driver torque, instead of the
                    # speed raise loading the locked clutch (58 Nm, jerk 24 m/s^3)
                    self.ds_break_t = -1.0
                    self.ds_relocks += 1
                    self.ds_ramp_t0 = pt
                    self.ds_ramp_c0 = self.ds_T_cmd
                    self.ds_slip_prev = slip
                    st.ref_slip = slip
                    st.T_ps_downshift = pin.driver_torque_Nm
                    self.ds_T_ps_lp = pin.driver_torque_Nm
                    return
            st.ref_slip = self._slip_sample(tp)
            rate = self._slip_rate(tp)
            t_ps = pin.driver_torque_Nm + self._J_ps * (rate + self.w_b_downshift * (st.ref_slip - slip))
            st.T_ps_downshift = t_ps
            self.ds_T_ps_lp += (t_ps - self.ds_T_ps_lp) * self._ds_ps_lp_k
            return
        if not st.inertia_control:
            return
        w_on = pin.w_c2 if pout.oncoming == 2 else pin.w_c1
        slip = pin.w_ps - w_on
        ref_slip = self._slip_sample(pt)
        ref_Td = self.td_plan.sample(pt)
        st.ref_slip = ref_slip
        st.ref_Td = ref_Td
        rate = self._slip_rate(pt)
        # feed-forward: the static inverse of eq 27 for both references (docs/hinf_design.md 8.2):
        # vehicle a_d = T_d/J_v; output shaft J_out a_d = i T_c - T_d; PS J_ps (d slip/dt + i a_d) = T_ps - T_c
        s = self.s
        i_on = s.i2 if pout.oncoming == 2 else s.i1
        a_d = ref_Td / s.J_v
        T_c2_ff = (ref_Td + s.J_out * a_d) / i_on
        T_ps_ff = T_c2_ff + s.J_ps * (rate + i_on * a_d)
        hinf = self.hinf
        self._hinf_step(ref_slip, slip, ref_Td, st.Td_est, T_ps_ff, T_c2_ff)
        st.hinf_T_ps = hinf.T_ps_cmd
        st.hinf_T_c2 = hinf.T_c2_cmd

    # ------------------------------------------------------------------ actuator control
    def actuators(self, st: TickState) -> None:
        """Tie-up model selection, role commands, PS command, then the actuator loops."""
        pout = st.pout
        phase = pout.phase
        if phase == _PH_INIT or phase == _PH_NEUTRAL or phase == _PH_FAULT:
            self._select_models(st)
        if phase != _PH_LOCKUP:
            self.lockup_loaded_since_s = -1.0
            if phase != _PH_ENGAGED:
                self.lockup_boost = 1.0
        a1 = self.a1
        a2 = self.a2
        on = pout.oncoming
        pt = pout.phase_time_s
        cmd = self._clutch_cmd
        cmd[pout.clutch1_role](st, a1, on == 1, pt)
        cmd[pout.clutch2_role](st, a2, on == 2, pt)
        self._ps_cmd[pout.ps_role](st)
        if st.sensors_valid and phase != _PH_FAULT:
            dt = self.dt
            st.i1_cmd = a1.step(st.enc1, st.f1_used, dt)
            st.i2_cmd = a2.step(st.enc2, st.f2_used, dt)
            # ClutchActuatorController.driver_mode without the property call (mode OPEN is 0)
            st.m1 = _DRV_RETRACT if a1.mode == 0 else _DRV_CURRENT
            st.m2 = _DRV_RETRACT if a2.mode == 0 else _DRV_CURRENT
            st.commanding = True
        else:
            st.commanding = False
            # no valid sensors or safe state: retract both actuators open-loop (driver retract)
            a1.set_open()
            a2.set_open()
            if st.sensors_valid:
                # open confirmation from the encoders for the documented FAULT_SAFE exit (both
                # clutches confirmed open); the loop's currents are not sent (open-loop retract)
                a1.step(st.enc1, st.f1_used, self.dt)
                a2.step(st.enc2, st.f2_used, self.dt)
            st.i1_cmd = 0.0
            st.i2_cmd = 0.0
            st.m1 = 0
            st.m2 = 0

    def _select_models(self, st: TickState) -> None:
        """Tie-up experiment (sec 3.4): the mu uncertainty is added to the actuator model used
        in torque-phase control, with no inertia-phase control and no compensation.

        PAPER protocol (TieupProtocol 0, default): only the on-coming clutch's model carries the
        error: clutch 2 runs the mu-based inverse model ("position_mu") with MuModelError, on
        both variants. The off-going clutch keeps its variant's model with no error; in the
        torque phase it holds the clamp of ENGAGED (``_cmd_ramp_down``) until its estimated
        torque reaches zero (eq 15 on the BR-DCT, the torque balance on the conventional pack,
        ``Estimation.update``), then the phase machine releases it open loop (sec 3.2).
        LEGACY protocol (TieupProtocol 1, comparison only): as before this change, the error is
        also in the conventional off-going clutch's eq 34 (and in act2's table), the off-going
        clutch follows the torque ramp-down and the conventional release sees signed eq 34;
        MuModelError 0 means no tie-up injection there.
        Called only while both clutches are open (INIT, NEUTRAL, FAULT_SAFE)."""
        err = st.mu_model_error
        ok = st.experiment_id == EXP_TIEUP and -0.9 <= err <= 0.9
        legacy = st.tieup_protocol_req == TIEUP_PROTOCOL_LEGACY
        if ok and legacy and err != 0.0:
            tieup = TIEUP_LEGACY
        elif ok and not legacy:
            tieup = TIEUP_PAPER
        else:
            tieup = TIEUP_OFF
        st.tieup = tieup
        tie = tieup != TIEUP_OFF
        self.a2 = self.act2_mu if tie else self.act2
        e = err if tie else 0.0
        st.tieup_mu_error = e
        self.act2_mu.set_mu_model_error(e)
        if tie:
            e_off = e if tieup == TIEUP_LEGACY else 0.0
        else:
            # outside the tie-up experiment MuModelError (when sent) is in every mu-based model
            # of the variant's own controllers (eq 34; on the BR-DCT the mu-based clamp sizing)
            e_off = err if -0.9 <= err <= 0.9 else 0.0
        self.act1.set_mu_model_error(e_off)
        self.act2.set_mu_model_error(e_off)
        # THE SWITCH of the robust controller (issue 11): never in the tie-up experiment, whatever
        # its protocol, so that experiment keeps the paper's conditions (sec 3.4: no compensation,
        # no inertia-phase control) and its figures stay those of the paper's protocol: no slip
        # guard, no mu adaptation (calibration mu in every model), no part-friction DOB.
        closed = self._closed_enabled and st.experiment_id != EXP_TIEUP
        st.closed_loop = closed
        st.closed_loop_dob = closed and self._closed_dob
        if closed:
            self.mu_adapt.restore_models()
        else:
            self.mu_adapt.reset_models()

    # --- clutch commands by role (CLUTCH_COMMANDS); all take (state, controller, on-coming?, phase time)
    def _cmd_open(self, st: TickState, ctrl: ClutchActuatorController, is_oncoming: bool, pt: float) -> None:
        ctrl.set_open()

    def _cmd_hold(self, st: TickState, ctrl: ClutchActuatorController, is_oncoming: bool, pt: float) -> None:
        """Engaged clamp for a slip capacity above the driver demand at the design mu, the pack's
        way (``PackModel.command_hold``: a force target on the ball ramp, the eq-34 inverse on a
        conventional pack)."""
        demand = st.pin.driver_torque_Nm
        t = self._hold_margin * (demand if demand > self._hold_min else self._hold_min)
        if st.closed_loop:
            t *= self._lockup_clamp_factor(st, ctrl, pt)
        ctrl.maps.command_hold(ctrl, t)

    def _lockup_clamp_factor(self, st: TickState, ctrl: ClutchActuatorController, pt: float) -> float:
        """Lock-up at low mu (issue 11 sec 4): when the facing has less mu than the HOLD clamp
        assumes (mu_hold), the slip left at LOCKUP entry does not close and LOCKUP would time out
        (code 2). After ``lockup_boost_delay_s`` of *loaded* slip the clamp factor grows at
        ``lockup_boost_rate_per_s`` while |slip| stays above the "locked" band, up to
        ``lockup_boost_max``; the pack bounds the force by its full clamp (hold_closed_force_N,
        PackModel.command_hold) or the travel range. The delay counts from the clutch's kiss point
        (``ctrl.engaged``, the actuator at the disk), not from the phase entry: a clutch that
        enters LOCKUP open (the standstill lock-up when LAUNCH ends at its first tick) first
        travels ~80-90 ms to the disk, slip that no clamp can close, and at nominal mu then
        locks within ~45 ms of touching; the clamp is for a facing that still slips after twice
        that. A shift's on-coming clutch is at the disk on entry: the clock starts there.
        The factor that closed the slip stays in ENGAGED (the same facing still has the same mu)
        and is reset in every other phase (``actuators``). Only the robust controller (not in
        the tie-up experiment)."""
        if st.pout.phase == _PH_LOCKUP:
            since = self.lockup_loaded_since_s
            if since < 0.0 and ctrl.engaged:
                since = self.lockup_loaded_since_s = pt
            if since >= 0.0 and pt - since > self._boost_delay:
                pin = st.pin
                slip = pin.w_ps - (pin.w_c1 if ctrl is self.a1 else pin.w_c2)
                b = self.lockup_boost
                if (slip > self._boost_lock_slip or slip < -self._boost_lock_slip) and b < self._boost_max:
                    b += self._boost_rate * self.dt
                    self.lockup_boost = b if b < self._boost_max else self._boost_max
        return self.lockup_boost

    def _cmd_slip_launch(self, st: TickState, ctrl: ClutchActuatorController, is_oncoming: bool,
                         pt: float) -> None:
        pin = st.pin
        w_c = pin.w_c1 if ctrl is self.a1 else pin.w_c2
        ctrl.set_torque(self.launch.torque_target(pin.w_ps, w_c, pin.driver_torque_Nm, pt, st.w_v))

    def _cmd_ramp_up(self, st: TickState, ctrl: ClutchActuatorController, is_oncoming: bool, pt: float) -> None:
        r = pt / self._tp_ramp_s
        # + the slip guard's flare correction (0 unless the robust controller detected a flare)
        t = st.pin.driver_torque_Nm * (r if r < 1.0 else 1.0) + st.guard_on_Nm
        st.T_on_target = t
        if st.pout.shift_direction < 0:
            # down-shift: the on-coming clutch is synchronised (locked); its pack ramps the
            # capacity its own way while the off-going one releases
            ctrl.maps.command_locked_ramp(ctrl, t, self._hold_margin)
        else:
            ctrl.set_torque(t)

    def _cmd_ramp_down(self, st: TickState, ctrl: ClutchActuatorController, is_oncoming: bool,
                       pt: float) -> None:
        if st.tieup == TIEUP_PAPER:
            # sec 3.2 / 3.4: no torque-following ramp-down; the off-going clutch keeps the clamp
            # ENGAGED gave it (same HOLD command and value, latched at torque-phase entry) until
            # the phase machine sees its estimated torque at zero and releases it open loop
            ctrl.maps.command_hold(ctrl, st.T_hold_off)
            return
        r = pt / self._tp_ramp_s
        # - the slip guard's tie-up correction (0 unless the robust controller detected a tie-up)
        # slip guard: a tie-up takes torque off the off-going clutch; a flare holds it back by
        # the on-coming correction scaled with the ramp left, (1 - r): at the end of the ramp the
        # off-going target still reaches zero (a full share kept a worn clutch's off-going torque
        # from reaching zero: torque-phase time-out, test_touch_point_adaptation)
        left = 1.0 - (r if r < 1.0 else 1.0)
        if self.ds_slipin and st.pout.shift_direction < 0:
            # power-on down-shift after a slip-in: the PS speed loop holds the synchronism through
            # the torque phase (_ps_driver) and corrects a flare itself; the flare correction on
            # the slipping off-going clutch as well made the two fight (its real torque swung
            # 15..56 Nm at 12 Hz, MuModelError -0.4, mu 0.35). The on-coming side keeps it.
            t = st.T_off0 * left
        else:
            t = (st.T_off0 + st.guard_on_Nm) * left
        sub = st.guard_off_Nm
        if sub > 0.0:
            t = t - sub if t > sub else 0.0
        st.T_off_target = t
        ctrl.set_torque(t)

    def _cmd_inertia(self, st: TickState, ctrl: ClutchActuatorController, is_oncoming: bool, pt: float) -> None:
        add = st.guard_on_Nm if is_oncoming else 0.0     # slip guard: flare correction
        if st.inertia_control:
            # the H-inf slip loop corrects a flare itself (slip_guard.py): no second correction
            ctrl.set_torque(self.hinf.T_c2_cmd if is_oncoming else 0.0)
        else:
            ctrl.set_torque((1.0 + self._ip_margin) * st.pin.driver_torque_Nm + add)

    def _cmd_slip_hold(self, st: TickState, ctrl: ClutchActuatorController, is_oncoming: bool,
                       pt: float) -> None:
        """Off-going clutch of a power-on down-shift's inertia phase: slipping at the driver torque.
        With the robust controller it first slips in: while locked its torque is what the drive
        line puts through it, not a torque command, so the clamp is ramped down from the HOLD value
        the way a locked clutch's capacity is set (``command_locked_ramp``: by force on the ball
        ramp) until the clutch breaks away (``shift_control``), then the torque target goes from
        its break-away value to the driver torque in ``downshift_torque_rise_s``."""
        demand = st.pin.driver_torque_Nm
        if not self.ds_slipin:
            ctrl.set_torque(demand)
            return
        t0 = self.ds_break_t
        if t0 < 0.0:
            c = self.ds_ramp_c0 - self._ds_slipin_rate * (pt - self.ds_ramp_t0)
            # floor: floor x demand of capacity at mu_design_max, below the demand at every mu of
            # the design range, so that the ramp always breaks the clutch away. A floor at the
            # clamp's own mu (mu_hold) kept a self-energising clutch at mu 0.49 locked (its clamp
            # has h(0.49) / h(0.3) = 5.7 times the capacity): inertia-phase time-out (code 2)
            lo = self._ds_slipin_floor * demand * self.ds_floor_ratio
            c = c if c > lo else lo
            self.ds_cap = c
            ctrl.maps.command_locked_ramp(ctrl, c, 1.0)
            return
        r = (pt - t0) / self._ds_rise_s
        tb = self.ds_T_break
        t = tb + (self.ds_T_end - tb) * (r if r < 1.0 else 1.0)
        self.ds_T_cmd = t
        ctrl.set_torque(t)

    def _capacity_ratio(self, ctrl: ClutchActuatorController) -> float:
        """h(mu_c) / h(mu_design_max), h(mu) = mu G(mu) (eq 9; G = 1 on the conventional pack, eq 10):
        slip capacity per unit clamp force at the mu the clamp command assumes (mu_c: the HOLD
        clamp's mu_hold on the ball ramp, the adapted eq-34 mu on the conventional pack) against
        the design range's highest mu. Outside the tick (phase entry)."""
        pack = ctrl.maps
        mu_c = pack.mu_hold if pack.has_mu_free else ctrl.model_mu() * ctrl.mu_factor
        mu_x = self._mu_design_max
        q = pack.q_touch
        r = mu_c * pack.gain_G(mu_c, q) / (mu_x * pack.gain_G(mu_x, q))
        return r if r < 1.0 else 1.0

    def _cmd_experiment(self, st: TickState, ctrl: ClutchActuatorController, is_oncoming: bool,
                        pt: float) -> None:
        ctrl.set_force_rate_limit(st.ramp_rate)
        if st.experiment_id == EXP_LAUNCH_BACKWARD:
            ctrl.set_force(self._x_force_bwd)
        else:
            ctrl.set_force(self._x_force_fwd)

    # --- power-source commands by role (PS_COMMANDS)
    def _ps_zero(self, st: TickState) -> None:
        st.ps_mode = PS_MODE_TORQUE          # safe state: torque request zero ...
        if st.pout.phase == _PH_FAULT:
            # ... handed down along a clutch whose actuator is seized (safe_state.py)
            st.T_ps_cmd = self.hand_down.step(st.pin, st.T_ps_cmd)
        else:
            self.hand_down.reset()
            st.T_ps_cmd = 0.0

    def _ps_driver(self, st: TickState) -> None:
        st.ps_mode = PS_MODE_TORQUE
        pout = st.pout
        if self.ds_slipin and pout.phase == _PH_TP and pout.shift_direction < 0:
            # torque phase of a power-on down-shift: the PS goes from the torque it ended the
            # inertia phase with (the slipping off-going clutch's, low-passed) to the driver torque
            # along the same ramp as the two clutches, so that the synchronised on-coming clutch
            # carries PS - off-going = r x driver torque, its own capacity ramp. A step to the
            # driver torque left it the difference (-19 Nm at MuModelError -0.4, mu 0.49): it
            # slipped, the PS fell off synchronism and the clutch caught it again with a tie-up
            # The inertia phase's speed loop stays on, with the slip reference at zero: until the
            # on-coming clutch has travelled from open to its kiss point (~0.1 s on the
            # conventional pack) nothing else holds the PS at synchronism against the error of
            # that start value (flare of +6 rad/s at MuModelError -0.4, the slip guard then
            # fought it with the off-going clutch); once the clutch holds, the slip is zero
            pin = st.pin
            r = pout.phase_time_s / self._tp_ramp_s
            t0 = self.ds_T_ps0
            slip = pin.w_ps - (pin.w_c1 if pout.oncoming == 1 else pin.w_c2)
            st.T_ps_cmd = (t0 + (pin.driver_torque_Nm - t0) * (r if r < 1.0 else 1.0)
                           - self._J_ps * self.w_b_downshift * slip)
            return
        st.T_ps_cmd = st.pin.driver_torque_Nm

    def _ps_hinf(self, st: TickState) -> None:
        st.ps_mode = PS_MODE_TORQUE
        if st.pout.shift_direction < 0:
            st.T_ps_cmd = st.T_ps_downshift
        else:
            st.T_ps_cmd = self.hinf.T_ps_cmd if st.inertia_control else st.pin.driver_torque_Nm

    def _ps_speed(self, st: TickState) -> None:
        st.ps_mode = PS_MODE_SPEED
        st.ps_speed_cmd = st.ps_speed_setpoint
        st.T_ps_cmd = 0.0


__all__ = ["Control", "CLUTCH_COMMANDS", "PS_COMMANDS"]
