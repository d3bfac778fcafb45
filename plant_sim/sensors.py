"""Bench sensors (paper sec 3.1), sampled once per 0.5 ms tick.

- Actuator motor encoder: 300 pulses/rev, A/B quadrature decoded x4 -> 1200 counts/rev.
- Actuator force sensor at the actuator output (Fig 5): 2000 N range, 1/10000 resolution. It
  sees the force before the lever and bearings, so part friction between sensor and pack
  distorts it in proportion to the force, with the sign of the actuator motion (sec 3.3.3:
  "the error increases as the actuator force increases ... friction between the parts").
- Speed sensors (power source, clutch shafts, wheel), quantised by the DBC scaling.
- Verification torque sensors (power source, clutch 1, clutch 2, drive shaft): 1000 Nm range,
  1/30000 resolution. The firmware may log them but must never control on them.

Faults (issue 6) are injected here: stuck/drifting/noisy/saturated force sensor, lost encoder
pulses, speed sensor dropout.
"""
from __future__ import annotations

import math
import random

from .params import SensorParams


def quantise(value: float, step: float) -> float:
    """Round to the sensor's resolution step."""
    return round(value / step) * step


class SensorFaults:
    """Per-sensor fault injection state (all off by default)."""

    __slots__ = ("force_stuck", "force_stuck_value", "force_drift_N_per_s", "force_noise_N",
                 "force_saturate", "encoder_lost_counts_per_s", "speed_dropout")

    def __init__(self):
        self.force_stuck = [False, False]
        self.force_stuck_value = [0.0, 0.0]
        self.force_drift_N_per_s = [0.0, 0.0]
        self.force_noise_N = [0.0, 0.0]
        self.force_saturate = [False, False]
        self.encoder_lost_counts_per_s = [0.0, 0.0]
        self.speed_dropout = False


class BenchSensors:
    """Sensor models; ``sample(bench)`` updates the measured values in place."""

    def __init__(self, p: SensorParams, screw_lead_m: float, seed: int | None = None):
        self.p = p
        self.counts_per_m = p.counts_per_rev / screw_lead_m
        self.force_step = p.force_range * p.force_resolution
        self.torque_step = p.torque_range * p.torque_resolution
        self.rng = random.Random(p.seed if seed is None else seed)
        self.faults = SensorFaults()
        self._drift = [0.0, 0.0]
        self._lost = [0.0, 0.0]
        self.encoder = [0, 0]           # counts
        self.force = [0.0, 0.0]         # N, measured F_r
        self.force_true = [0.0, 0.0]    # N, for analysis only
        self.w_ps = 0.0
        self.w_c1 = 0.0
        self.w_c2 = 0.0
        self.w_wheel = 0.0
        self.T_ps = 0.0
        self.T_c1 = 0.0
        self.T_c2 = 0.0
        self.T_d = 0.0
        self.force_saturated = False
        self.torque_saturated = False

    def sample(self, bench) -> None:
        """Sample every sensor of ``bench`` (once per tick, in place). Encoder: travel to
        counts minus lost pulses. Force sensor: part friction, noise, drift, faults, range,
        then :func:`quantise`'s rounding. Torque sensors: range, then the same rounding.
        The two actuator channels are written out in one loop (no call per sensor on the
        plant's path); the four torque channels share :meth:`_torque`."""
        dt = bench.tick_s
        p = self.p
        f = self.faults
        force_true = self.force_true
        drift = self._drift
        lost = self._lost
        encoder = self.encoder
        force = self.force
        counts_per_m = self.counts_per_m
        part = p.force_part_friction
        v_fric = p.force_friction_speed
        flim = p.force_range
        fstep = self.force_step
        saturated = False
        for k in (0, 1):                     # a constant tuple: no container built per tick
            act = bench.act1 if k == 0 else bench.act2
            lost[k] += f.encoder_lost_counts_per_s[k] * dt
            encoder[k] = int(math.floor(act.x * counts_per_m - lost[k]))
            true = act.load
            force_true[k] = true
            # part friction between sensor and pack: proportional to force, sign of the motion
            meas = true * (1.0 + part * math.tanh(act.v / v_fric))
            noise = p.force_noise + f.force_noise_N[k]
            if noise > 0.0:
                meas += self.rng.gauss(0.0, noise)
            drift[k] += f.force_drift_N_per_s[k] * dt
            meas += drift[k]
            if f.force_stuck[k]:
                meas = f.force_stuck_value[k]
            if f.force_saturate[k]:
                meas = flim
            if meas > flim or meas < -flim:
                saturated = True
                meas = flim if meas > 0.0 else -flim
            force[k] = quantise(meas, fstep)
        self.force_saturated = saturated
        if f.speed_dropout:
            self.w_ps = self.w_c1 = self.w_c2 = self.w_wheel = 0.0
        else:
            self.w_ps = bench.w_ps
            self.w_c1 = bench.i1 * bench.w_d
            self.w_c2 = bench.i2 * bench.w_d
            self.w_wheel = bench.w_v
        self.torque_saturated = False
        self.T_ps = self._torque(bench.T_ps)
        self.T_c1 = self._torque(bench.T_c1)
        self.T_c2 = self._torque(bench.T_c2)
        self.T_d = self._torque(bench.T_d)

    def _torque(self, value: float) -> float:
        """One torque sensor channel [Nm]: range (sets ``torque_saturated``), then
        :func:`quantise`."""
        lim = self.p.torque_range
        if value > lim or value < -lim:
            self.torque_saturated = True
            value = lim if value > 0.0 else -lim
        return quantise(value, self.torque_step)
