"""Engine-like behaviour of the bench's power source (issue 11, the drive-away launch).

The bench's PMSM normally follows the TCU's torque or speed command exactly (``bench.py``). For
the drive-away scenarios (``launch``, ``creep``, ``hill-start``) it emulates a combustion
engine seen from the transmission, the way an engine ECU behaves:

- the TCU's torque request (TCU_ACTUATOR_CMD.PS_TorqueCmd: the driver's pedal torque, passed on
  by the TCU) reaches the crank through a first-order lag (intake manifold filling):
  ``T_req,f += (T_req - T_req,f) h / tau_req``; negative requests are clipped at zero (no
  motoring beyond the engine's own drag, which is not modelled);
- an idle-speed governor (PI on ``w_idle - w_ps``, output clamped to 0..``idle_torque_max``,
  conditional integration) adds torque whenever the speed falls below idle, so the source holds
  idle in NEUTRAL with a zero request and fights a clutch that pulls it down;
- below ``stall_speed`` the engine stalls: from then on it gives no torque (latched until
  ``reset``) - the scenario reports it.

Parameters: ``[engine_like_source]`` in params/bench_*.toml (plant_sim.params.EngineLikeParams).
``torque_demand`` is called once per plant substep and is allocation-free (plain floats).
"""
from __future__ import annotations


class EngineLikeSource:
    """Torque demand of an engine-like power source [Nm] from the TCU request and the speed."""

    __slots__ = ("p", "T_req_f", "integral", "stalled", "governor_torque")

    def __init__(self, params) -> None:
        self.p = params
        self.reset()

    def reset(self) -> None:
        self.T_req_f = 0.0
        self.integral = 0.0
        self.stalled = False
        self.governor_torque = 0.0

    def torque_demand(self, request_nm: float, w_ps: float, h: float) -> float:
        """One substep of ``h`` [s]: the torque the source asks its inverter for [Nm], from the
        TCU's torque request [Nm] and the shaft speed w_ps [rad/s]."""
        p = self.p
        if self.stalled:
            return 0.0
        if w_ps < p.stall_speed:
            self.stalled = True
            self.governor_torque = 0.0
            return 0.0
        req = request_nm if request_nm > 0.0 else 0.0
        self.T_req_f += (req - self.T_req_f) * (h / p.request_tau)
        err = p.idle_speed - w_ps
        gov = p.idle_kp * err + self.integral
        if gov > p.idle_torque_max:
            gov = p.idle_torque_max
        elif gov < 0.0:
            gov = 0.0
        else:                                   # conditional integration (anti-windup)
            self.integral += p.idle_ki * err * h
        if self.integral < 0.0:
            self.integral = 0.0
        self.governor_torque = gov
        return self.T_req_f + gov
