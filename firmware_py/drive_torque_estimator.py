"""Drive-shaft torque estimate T_d for the inertia-phase controller (output y2 of eq 27).

The verification torque sensor on the drive shaft must not be used for control, so T_d is
estimated from what a vehicle has: the speed sensors and the mu-free clutch torque estimates.

Complementary filter on the shaft twist phi = theta_d - theta_v (eq 22):
- high frequencies: integrate the twist rate x2 = w_c2 / i2 - w_v (the second state of eq 27);
- low frequencies: the quasi-static twist from the output-shaft balance
  J_out dw_d/dt = i1 T_c1 + i2 T_c2 - T_d (free body of Fig 11, eq 26 inertia), i.e.
  phi_qs = (i1 T_c1 + i2 T_c2 - J_out dw_d/dt - c_d x2) / k_d;
  d phi_hat/dt = x2 + w_cf (phi_qs - phi_hat), T_d_hat = k_d phi_hat + c_d x2.
"""
from __future__ import annotations

import math

from .strategy import ShiftStrategy


class DriveTorqueEstimator:
    def __init__(self, s: ShiftStrategy, crossover_hz: float = 1.0, accel_filter_hz: float = 20.0):
        self.i1 = s.i1
        self.i2 = s.i2
        self.k_d = s.k_d
        self.c_d = s.c_d
        self.J_out = s.J_out
        self.w_cf = 2.0 * math.pi * crossover_hz
        self.w_acc = 2.0 * math.pi * accel_filter_hz
        self.reset()

    def reset(self) -> None:
        self.phi = 0.0
        self.w_d_prev = 0.0
        self.a_d = 0.0
        self.T_d = 0.0
        self.x2 = 0.0
        self._primed = False

    def update(self, w_c2: float, w_wheel: float, T_c1: float, T_c2: float, dt: float) -> float:
        """Update with clutch-2 shaft speed, wheel speed [rad/s] and clutch torques [Nm]."""
        w_d = w_c2 / self.i2
        if not self._primed:
            self.w_d_prev = w_d
            self._primed = True
        a_raw = (w_d - self.w_d_prev) / dt
        self.w_d_prev = w_d
        self.a_d += (a_raw - self.a_d) * min(1.0, self.w_acc * dt)
        x2 = w_d - w_wheel
        self.x2 = x2
        phi_qs = (self.i1 * T_c1 + self.i2 * T_c2 - self.J_out * self.a_d - self.c_d * x2) / self.k_d
        self.phi += dt * (x2 + self.w_cf * (phi_qs - self.phi))
        self.T_d = self.k_d * self.phi + self.c_d * x2
        return self.T_d
