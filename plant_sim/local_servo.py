"""Simple actuator servos used when the plant runs without the firmware (plant-alone
experiments and physics tests). They stand in for the firmware's actuator loops and use only
what the bench sensors give (encoder counts, force sensor)."""
from __future__ import annotations

import math

from .bench import Bench


class LocalPositionServo:
    """PD position servo with load feed-forward for the actuator, standing in for the firmware's
    actuator loop when the plant runs alone. Uses only the encoder (velocity by a filtered
    backward difference), like the real controller would."""

    def __init__(self, bench: Bench, bandwidth_hz: float = 20.0, damping: float = 0.9):
        w = 2.0 * math.pi * bandwidth_hz
        self.bench = bench
        self.kp = bench.m_eq * w * w / bench.screw_gain          # A/m
        self.kd = 2.0 * damping * bench.m_eq * w / bench.screw_gain  # A/(m/s)
        self.x_prev = 0.0
        self.v_f = 0.0
        self.m_per_count = bench.params.actuator.screw_lead / bench.params.sensors.counts_per_rev

    def current(self, target_x: float, encoder_count: int, force_meas: float, dt: float) -> float:
        x = encoder_count * self.m_per_count
        v = (x - self.x_prev) / dt
        self.x_prev = x
        self.v_f += (v - self.v_f) * 0.2
        i = self.kp * (target_x - x) - self.kd * self.v_f + force_meas / self.bench.screw_gain
        lim = self.bench.params.actuator.current_limit
        return max(-lim, min(lim, i))


class LocalForceServo:
    """Force control through the position servo: the position target integrates the force error
    (tau ~ 10 ms on the cushion), so the actuator behaves as a force source for the pack, as the
    BR-DCT's force-controlled actuator does (sec 2.2.1)."""

    def __init__(self, bench: Bench, gain_m_per_Ns: float = 1.0e-4):
        self.pos = LocalPositionServo(bench)
        self.gain = gain_m_per_Ns
        self.x_target = 0.0

    def current(self, target_force: float, encoder_count: int, force_meas: float, dt: float) -> float:
        self.x_target += self.gain * (target_force - force_meas) * dt
        tmax = self.pos.bench.params.actuator.travel_max
        self.x_target = max(0.0, min(tmax, self.x_target))
        return self.pos.current(self.x_target, encoder_count, force_meas, dt)
