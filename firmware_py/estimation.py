"""Estimation stage of the TCU tick: clutch torques (eq 15, eq 14, eq 34), drive torque, the
off-going clutch's torque balance.

Per tick with valid sensors, in this order: the optional force-sensor disturbance observers
(skipped while disabled), the per-clutch torque observers (``torque_observer``: eq 15 mu-free,
eq 14 mu, eq 34 alongside), the variant's signed control torque (``PackModel.control_torque``),
the drive-shaft torque (``drive_torque_estimator``), the torque balance of the PS shaft
(``offgoing_torque_estimator``) and, in the paper's tie-up protocol, the pack's release estimate
of the off-going clutch (sec 3.4). Results go into the :class:`TickState`.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from .calibration import FirmwareCalibration
from .disturbance_observer import ForceSensorDisturbanceObserver
from .drive_torque_estimator import DriveTorqueEstimator
from .offgoing_torque_estimator import OffgoingTorqueEstimator
from .strategy import ShiftStrategy
from .tick_state import TIEUP_PAPER, TickState
from .torque_observer import ClutchTorqueObserver

if TYPE_CHECKING:
    from .control import Control


class Estimation:
    """Observers of both clutches and the drivetrain; ``update`` is the tick's estimate stage."""

    def __init__(self, cal: FirmwareCalibration, strategy: ShiftStrategy, tick_s: float):
        self.dt = tick_s
        self.obs1 = ClutchTorqueObserver(cal, 1)
        self.obs2 = ClutchTorqueObserver(cal, 2)
        self.pack1 = self.obs1.maps     # the calibration's pack model, shared by observer and loops
        self.pack2 = self.obs2.maps
        self.dob1 = ForceSensorDisturbanceObserver(cal, 1)
        self.dob2 = ForceSensorDisturbanceObserver(cal, 2)
        self._dob_on = False            # BENCH_SCENARIO_CTRL.DisturbanceObserver of the last tick
        self.td_est = DriveTorqueEstimator(strategy)
        # off-going torque from the PS torque balance: the conventional pack's only estimate in
        # the tie-up experiment (sec 3.4); updated every tick on both variants (for the logs)
        self.tb_est = OffgoingTorqueEstimator(strategy.J_ps)
        self.control: Control | None = None   # the Control stage (actuator controllers in effect), bound by bind()

    def bind(self, control: Control) -> None:
        """Start-up: the controllers whose last-tick state the estimate reads (open confirmation,
        the on-coming clutch's model torque)."""
        self.control = control

    def update(self, st: TickState) -> None:
        """Estimate stage: nothing to estimate without valid sensor data (the last estimate holds)."""
        if not st.sensors_valid:
            return
        enc1 = st.enc1
        enc2 = st.enc2
        dt = self.dt
        # BENCH_SCENARIO_CTRL.DisturbanceObserver, or the robust controller's part-friction
        # compensation of the eq-15 loops (control.Control._select_models; off in the tie-up)
        if st.use_dob or st.closed_loop_dob:
            if not self._dob_on:
                # enabled now: start from the measured force (e_hat = 0, so the switch is
                # bumpless); while disabled the observers are not run at all (cost, not state)
                self._dob_on = True
                self.dob1.reset()
                self.dob2.reset()
                self.dob1.enabled = True
                self.dob2.enabled = True
            f1c = self.dob1.update(enc1, st.f1_meas, st.i1_cmd, dt)
            f2c = self.dob2.update(enc2, st.f2_meas, st.i2_cmd, dt)
        else:
            if self._dob_on:
                self._dob_on = False
                self.dob1.enabled = False
                self.dob2.enabled = False
            f1c = st.f1_meas
            f2c = st.f2_meas
        st.f1_used = f1c
        st.f2_used = f2c
        o1 = self.obs1
        o2 = self.obs2
        o1.update(enc1, f1c)
        o2.update(enc2, f2c)
        pin = st.pin
        w_ps = pin.w_ps
        # the variant's signed estimate: eq 15 (ball ramp) or eq 34 signed by the slip
        T1_mufree = o1.T_mufree
        T2_mufree = o2.T_mufree
        T1_conv = o1.T_conv
        T2_conv = o2.T_conv
        t1 = self.pack1.control_torque(T1_mufree, T1_conv, w_ps - pin.w_c1)
        t2 = self.pack2.control_torque(T2_mufree, T2_conv, w_ps - pin.w_c2)
        st.T1_mufree = T1_mufree
        st.T2_mufree = T2_mufree
        st.T1_conv = T1_conv
        st.T2_conv = T2_conv
        st.mu1 = o1.mu_est
        st.mu2 = o2.mu_est
        st.T1_est = t1
        st.T2_est = t2
        pin.T_c1_est = t1
        pin.T_c2_est = t2
        st.Td_est = self.td_est.update(pin.w_c2, st.w_v, t1, t2, dt)
        # torque balance of the PS shaft (offgoing_torque_estimator), with the on-coming clutch
        # of the shift in progress (last tick's phase outputs) at its model torque
        ctl = self.control
        assert ctl is not None, "Estimation.bind() not called"
        on = st.pout.oncoming
        t_on = (ctl.a2 if on == 2 else ctl.a1).modelled_torque() if on != 0 else 0.0
        t_tb = self.tb_est.update(w_ps, st.T_ps_cmd, t_on, dt)
        st.T_off_tb = t_tb
        if st.tieup == TIEUP_PAPER:
            # sec 3.4: the release decision (phase machine, T_off_est <= torque_zero) sees the
            # pack's release estimate: eq 15 on the BR-DCT, the torque balance on a conventional
            # pack (no torque measurement of the off-going clutch)
            off = st.pout.offgoing
            if off == 1:
                st.T1_est = pin.T_c1_est = self.pack1.release_torque(t1, t_tb)
            elif off == 2:
                st.T2_est = pin.T_c2_est = self.pack2.release_torque(t2, t_tb)
        pin.clutch1_open = ctl.a1.is_open
        pin.clutch2_open = ctl.a2.is_open


__all__ = ["Estimation"]
