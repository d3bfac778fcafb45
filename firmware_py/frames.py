"""The TCU's frames: decoded, supervised inputs into the tick state, the tick state into the
outputs (first and last stage of the tick).

The CanNode has already run receive supervision (E2E counter/CRC, timeouts) and committed the
frames that passed into their codecs' ``values``; a message that is not valid is not used.
Signal indices are looked up once here, at start-up, from the DBC's names.
"""
from __future__ import annotations

from brdct_common.codec import Codebook
from brdct_common.rx_monitor import RxMonitor

from brdct_common.generated.dbc_values import PsMode, ScenarioCommand
from .tick_state import TickState

PS_MODE_SPEED = int(PsMode.SPEED)
CMD_START = int(ScenarioCommand.START)


class FrameIO:
    """Receive (BENCH_SENSORS, BENCH_DRIVER_REQUEST, BENCH_SCENARIO_CTRL) and send
    (TCU_ACTUATOR_CMD, TCU_STATUS every tick; TCU_GEAR_CMD, TCU_DIAG every 10 ms)."""

    def __init__(self, codebook: Codebook, rx: RxMonitor):
        self.rx = rx
        c_sens = codebook["BENCH_SENSORS"]
        c_req = codebook["BENCH_DRIVER_REQUEST"]
        c_ctrl = codebook["BENCH_SCENARIO_CTRL"]
        self.c_cmd = codebook["TCU_ACTUATOR_CMD"]
        self.c_status = codebook["TCU_STATUS"]
        self.c_gear = codebook["TCU_GEAR_CMD"]
        self.c_diag = codebook["TCU_DIAG"]
        self.c_sens = c_sens
        self.st_sens = rx.state("BENCH_SENSORS")
        self.st_req = rx.state("BENCH_DRIVER_REQUEST")
        self.st_ctrl = rx.state("BENCH_SCENARIO_CTRL")
        # the codecs' value lists live as long as the codecs (commit copies into them in place)
        self._v_sens = c_sens.values
        self._v_req = c_req.values
        self._v_ctrl = c_ctrl.values
        self._v_cmd = self.c_cmd.values
        self._v_status = self.c_status.values
        self._v_gear = self.c_gear.values
        si = c_sens.index
        (self.i_g1, self.i_g2, self.i_tick, self.i_enc1, self.i_enc2, self.i_f1, self.i_f2, self.i_wps,
         self.i_wc1, self.i_wc2, self.i_wv) = (si(n) for n in (
             "Shaft1_EngagedGear", "Shaft2_EngagedGear", "Tick", "C1_EncoderCount", "C2_EncoderCount",
             "C1_ActuatorForce", "C2_ActuatorForce", "PS_Speed", "Clutch1Shaft_Speed",
             "Clutch2Shaft_Speed", "Wheel_Speed"))
        ri = c_req.index
        self.i_request, self.i_tgear, self.i_demand = ri("Request"), ri("TargetGear"), ri("DriverTorqueDemand")
        ci = c_ctrl.index
        (self.i_cmdx, self.i_exp, self.i_ipc, self.i_dob, self.i_muerr, self.i_ramp, self.i_psw,
         self.i_tieprot) = (ci(n) for n in ("Command", "ExperimentId", "InertiaPhaseControl",
                                           "DisturbanceObserver", "MuModelError", "ActuatorRampRate",
                                           "PS_SpeedSetpoint", "TieupProtocol"))
        oi = self.c_cmd.index
        (self.o_m1, self.o_m2, self.o_i1, self.o_i2, self.o_psm, self.o_pst, self.o_psw,
         self.o_echo) = (oi(n) for n in ("C1_Mode", "C2_Mode", "C1_MotorCurrentCmd", "C2_MotorCurrentCmd",
                                         "PS_Mode", "PS_TorqueCmd", "PS_SpeedCmd", "TickEcho"))
        ti = self.c_status.index
        (self.o_phase, self.o_gear, self.o_tgt, self.o_fault, self.o_t1m, self.o_t2m, self.o_t1c,
         self.o_t2c, self.o_mu1, self.o_mu2) = (ti(n) for n in (
             "Phase", "Gear", "TargetGear", "FaultCode", "C1_TorqueEstMuFree", "C2_TorqueEstMuFree",
             "C1_TorqueEstConv", "C2_TorqueEstConv", "C1_MuEst", "C2_MuEst"))
        gi = self.c_gear.index
        self.o_pre1, self.o_pre2 = gi("Shaft1_Preselect"), gi("Shaft2_Preselect")
        di = self.c_diag.index
        self.diag_index = {n: di(n) for n in self.c_diag.signal_names}

    # ------------------------------------------------------------------ per tick
    def receive(self, st: TickState) -> None:
        """Stage 1: this tick's valid inputs into ``st`` and its phase inputs ``st.pin``."""
        pin = st.pin
        pin.t_s = st.t
        sens_ok = self.st_sens.valid
        req_ok = self.st_req.valid
        st.sensors_valid = sens_ok
        pin.inputs_valid = sens_ok and req_ok
        if sens_ok:
            v = self._v_sens
            pin.shaft1_engaged_gear = int(v[self.i_g1])
            pin.shaft2_engaged_gear = int(v[self.i_g2])
            pin.w_ps = v[self.i_wps]
            pin.w_c1 = v[self.i_wc1]
            pin.w_c2 = v[self.i_wc2]
            st.sensor_tick = int(v[self.i_tick])
            st.enc1 = int(v[self.i_enc1])
            st.enc2 = int(v[self.i_enc2])
            st.f1_meas = v[self.i_f1]
            st.f2_meas = v[self.i_f2]
            st.w_v = v[self.i_wv]
        if req_ok:
            r = self._v_req
            pin.driver_request = int(r[self.i_request])
            pin.target_gear = int(r[self.i_tgear])
            pin.driver_torque_Nm = r[self.i_demand]
        c = self._v_ctrl
        if self.st_ctrl.valid:
            running = int(c[self.i_cmdx]) == CMD_START
            pin.experiment_id = int(c[self.i_exp]) if running else 0
            pin.experiment_running = running
            st.experiment_id = pin.experiment_id
            st.inertia_control = c[self.i_ipc] > 0.5
            st.use_dob = c[self.i_dob] > 0.5
            st.mu_model_error = c[self.i_muerr]
            st.tieup_protocol_req = int(c[self.i_tieprot])
        else:
            pin.experiment_running = False
        # read where used before the split, whatever the frame's validity: the last values received
        st.ramp_rate = c[self.i_ramp]
        st.ps_speed_setpoint = c[self.i_psw]

    def send(self, st: TickState) -> None:
        """Last stage: ``st`` into TCU_ACTUATOR_CMD, TCU_STATUS and TCU_GEAR_CMD (the process
        encodes and sends them)."""
        o = self._v_cmd
        o[self.o_m1] = float(st.m1)
        o[self.o_m2] = float(st.m2)
        o[self.o_i1] = st.i1_cmd
        o[self.o_i2] = st.i2_cmd
        ps_mode = st.ps_mode
        o[self.o_psm] = float(ps_mode)
        o[self.o_pst] = st.T_ps_cmd
        o[self.o_psw] = st.ps_speed_cmd if ps_mode == PS_MODE_SPEED else 0.0
        o[self.o_echo] = float(st.sensor_tick)
        s = self._v_status
        pout = st.pout
        s[self.o_phase] = float(pout.phase)
        s[self.o_gear] = float(pout.gear)
        s[self.o_tgt] = float(pout.target_gear)
        s[self.o_fault] = float(st.pin.fault_code)
        s[self.o_t1m] = st.T1_mufree
        s[self.o_t2m] = st.T2_mufree
        s[self.o_t1c] = st.T1_conv
        s[self.o_t2c] = st.T2_conv
        mu1 = st.mu1
        mu2 = st.mu2
        s[self.o_mu1] = mu1 if mu1 >= 0.0 else -mu1
        s[self.o_mu2] = mu2 if mu2 >= 0.0 else -mu2
        g = self._v_gear
        g[self.o_pre1] = float(pout.preselect_shaft1)
        g[self.o_pre2] = float(pout.preselect_shaft2)

    def write_diag(self, st: TickState, fault_flags: int) -> None:
        """Fill TCU_DIAG (every 10 ms, outside the tick)."""
        d = self.c_diag.values
        ix = self.diag_index
        rx = self.rx
        d[ix["RtFlags"]] = float(st.rt_flags & 0x0F)
        d[ix["RxE2EState"]] = float(rx.worst_e2e_state())
        d[ix["TickCount"]] = float(st.ticks % 4294967296)
        d[ix["OverrunCount"]] = float(st.overruns)
        d[ix["LatenessMax"]] = min(st.lateness_max_s, 0.065535)
        d[ix["ComputeMax"]] = min(st.compute_max_s, 0.065535)
        d[ix["RxLost"]] = float(min(rx.lost, 65535))
        d[ix["RxRepeated"]] = float(min(rx.repeated, 65535))
        d[ix["RxOutOfOrder"]] = float(min(rx.out_of_order, 65535))
        d[ix["RxStale"]] = float(min(rx.stale, 65535))
        d[ix["RxCrcError"]] = float(min(rx.crc_error, 65535))
        d[ix["RxUnknownId"]] = float(min(rx.unknown_id, 65535))
        d[ix["RxBadLength"]] = float(min(rx.bad_length, 65535))
        d[ix["FaultFlags"]] = float(fault_flags & 0xFFFF)


__all__ = ["FrameIO"]
