"""Slip guard of the torque and inertia phases (issue 11, sec 1): flare and tie-up detected from
the speeds within a few ticks, and corrected on the clutch commands. Both variants; it needs no
torque measurement, so it also catches what a mu-model error does to the conventional pack.

Detection (``guard_confirm_ticks`` consecutive ticks, 1.5 ms with the shipped calibration):

- flare: the power source runs away above the clutch that should hold it,
  w_ps - w_ref > ``guard_flare_slip_rad_s``, with w_ref the off-going clutch's shaft in an
  up-shift (torque and inertia phase: the on-coming clutch carries too little while the
  off-going one lets go) and the on-coming shaft in the torque phase of a power-on down-shift
  (synchronised there; the inertia phase of a down-shift raises w_ps on purpose: not guarded);
- tie-up (torque phase of an up-shift, where both clutches are loaded; in a power-on
  down-shift the off-going clutch slips forward through the torque phase and cannot drag): the on-coming clutch carries more than
  ``guard_loaded_torque_Nm`` and the clutch that holds the PS carries less than
  -``guard_loaded_torque_Nm``: the PS decelerates more than T_ps - T_on explains, i.e. the two
  clutches fight (eq 17 with both clutches: J_ps dw_ps/dt = T_ps - T_on - T_off). The signed
  torque of the holding clutch is eq 15 on the BR-DCT and the torque balance of the PS shaft
  (offgoing_torque_estimator: T_ps,cmd - J_ps (dw_ps/dt)_f - T_on,model) on the conventional
  pack. The PS acceleration alone is no tie-up signature: with the off-going clutch locked the
  PS follows the drive line's shuffle (-90 rad/s^2 in a nominal torque phase on the bench), and
  only while the holding clutch is locked, |w_ps - w_ref| < ``guard_lock_slip_rad_s``, is its
  torque a drag (a slipping clutch's sign follows its slip). A PS deceleration beyond
  ``guard_tieup_decel_rad_s2`` with the holding clutch locked and the on-coming one loaded is
  the second signature: the conventional pack's balance estimate carries the on-coming model's
  mu error (a model mu too low hides exactly the tie-up it causes), the deceleration does not.
  The threshold lies above the shuffle of a nominal torque phase (per variant calibration).

Correction (bounded by ``guard_max_correction_Nm``, fading at ``guard_decay_Nm_per_s`` once the
condition clears):

- flare: the on-coming torque target is raised by gain * (w_ps - w_ref) (``on_add_Nm``);
- tie-up: the holding clutch's torque target is lowered by the larger of its negative torque and
  J_ps |dw_ps/dt| (``off_sub_Nm``).

In the inertia phase of an up-shift under the H-inf controller the flare is detected and logged
but not corrected: the H-inf slip loop is the correction there (a second one would fight it).

Detection counts and the first detection time of each kind are kept for the logs and tests.
``update`` is allocation-free.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from .calibration import FirmwareCalibration
from .phases import Phase

if TYPE_CHECKING:    # annotations only: typed, the compiled build reads their fields natively
    from .tick_state import TickState

_PH_TP = int(Phase.TORQUE_PHASE)
_PH_IP = int(Phase.INERTIA_PHASE)

FLAG_FLARE = 1
FLAG_TIEUP = 2


class SlipGuard:
    """Flare/tie-up guard; outputs ``on_add_Nm``, ``off_sub_Nm``, ``flags``."""

    def __init__(self, cal: FirmwareCalibration, J_ps_kgm2: float, tick_s: float):
        c = cal.closed_loop
        self.enabled = c.enabled and c.guard_enabled
        self.flare_slip = c.guard_flare_slip_rad_s
        self.loaded = c.guard_loaded_torque_Nm
        self.tieup_decel = c.guard_tieup_decel_rad_s2
        self.lock_slip = c.guard_lock_slip_rad_s
        self.confirm = c.guard_confirm_ticks
        self.gain = c.guard_flare_gain_Nm_per_rad_s
        self.max_corr = c.guard_max_correction_Nm
        self.decay_dt = c.guard_decay_Nm_per_s * tick_s
        self.J_ps = J_ps_kgm2
        self.mu_free = cal.pack.self_lock_mu != float("inf")    # the pack has eq 15 (ball ramp)
        self.t_hold = 0.0
        self.on_add_Nm = 0.0
        self.off_sub_Nm = 0.0
        self.flags = 0
        self._n_flare = 0
        self._n_tieup = 0
        self.flare_detections = 0           # rising edges since start-up
        self.tieup_detections = 0
        self.first_flare_t = -1.0           # time of the first detection [s] (-1: none)
        self.first_tieup_t = -1.0

    def update(self, st: TickState, a_ps: float, active: bool) -> None:
        """One tick after the estimate stage; ``a_ps``: filtered PS acceleration [rad/s^2];
        ``active`` False (tie-up experiment) clears all."""
        pout = st.pout
        phase = pout.phase
        if not (active and self.enabled and st.sensors_valid and (phase == _PH_TP or phase == _PH_IP)):
            self.on_add_Nm = 0.0
            self.off_sub_Nm = 0.0
            self.flags = 0
            self._n_flare = 0
            self._n_tieup = 0
            return
        pin = st.pin
        up = pout.shift_direction > 0
        # the reference shaft: the clutch that holds the PS in this phase (the off-going one in an
        # up-shift, the synchronised on-coming one in the torque phase of a down-shift)
        if up:
            w_ref = pin.w_c1 if pout.offgoing == 1 else pin.w_c2
        else:
            w_ref = pin.w_c1 if pout.oncoming == 1 else pin.w_c2
        guarded = up or phase == _PH_TP
        flare_slip = pin.w_ps - w_ref if guarded else 0.0
        if guarded and flare_slip > self.flare_slip:
            self._n_flare += 1
        else:
            self._n_flare = 0
        t_on = st.T1_est if pout.oncoming == 1 else st.T2_est
        t_hold = (st.T1_est if pout.offgoing == 1 else st.T2_est) if self.mu_free else st.T_off_tb
        self.t_hold = t_hold
        loaded = self.loaded
        if (up and phase == _PH_TP and -self.lock_slip < flare_slip < self.lock_slip and t_on > loaded
                and (t_hold < -loaded or a_ps < -self.tieup_decel)):
            self._n_tieup += 1
        else:
            self._n_tieup = 0
        flags = 0
        lim = self.max_corr
        dec = self.decay_dt
        if self._n_flare >= self.confirm:
            flags |= FLAG_FLARE
            want = self.gain * flare_slip
            on = want if want < lim else lim
            if on < self.on_add_Nm:               # hold the largest correction, fade slowly
                on = self.on_add_Nm - dec if self.on_add_Nm - dec > on else on
            self.on_add_Nm = on
        else:
            on = self.on_add_Nm - dec
            self.on_add_Nm = on if on > 0.0 else 0.0
        if self._n_tieup >= self.confirm:
            flags |= FLAG_TIEUP
            want = -t_hold
            drag = -self.J_ps * a_ps
            if drag > want:
                want = drag
            off = want if want < lim else lim
            if off < self.off_sub_Nm:
                off = self.off_sub_Nm - dec if self.off_sub_Nm - dec > off else off
            self.off_sub_Nm = off
        else:
            off = self.off_sub_Nm - dec
            self.off_sub_Nm = off if off > 0.0 else 0.0
        prev = self.flags
        if flags & FLAG_FLARE and not prev & FLAG_FLARE:
            self.flare_detections += 1
            if self.first_flare_t < 0.0:
                self.first_flare_t = st.t
        if flags & FLAG_TIEUP and not prev & FLAG_TIEUP:
            self.tieup_detections += 1
            if self.first_tieup_t < 0.0:
                self.first_tieup_t = st.t
        self.flags = flags


__all__ = ["SlipGuard", "FLAG_FLARE", "FLAG_TIEUP"]
