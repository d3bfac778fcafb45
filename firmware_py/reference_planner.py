"""Jerk-limited reference planning for the inertia phase (paper sec 3.2: "torque and slip speed
reference are planned for smooth and rapid acceleration of the on-coming clutch").

* :class:`SlipReferencePlanner` - slip speed from its value at inertia-phase entry to 0 in a
  planned duration T along a quintic: value, first and second derivative are continuous; the
  slope at entry is the measured slip rate (default 0) and both slope and curvature are zero at
  sync. The slip acceleration is proportional to the torque difference T_ps - T_c2 (eq 23),
  so a continuous second derivative means the planned torques have no steps (bounded jerk).
* :class:`DriveTorqueReferencePlanner` - hold the torque-phase end value of T_d for a hold
  time, then blend to the post-shift level with a quintic smooth step (continuous first and
  second derivative: the vehicle jerk r_w dT_d/dt / J_v is continuous and bounded).

Both are preallocated objects: ``start(...)`` stores floats, ``sample(t_s)`` and
``sample_rate(t_s)`` return floats and create no containers. t_s is the time since
``start`` [s].
"""

from __future__ import annotations

import math


class SlipReferencePlanner:
    """Quintic slip-speed reference: slip(0) = slip0, slip'(0) = rate0, slip''(0) = 0,
    slip(T) = slip'(T) = slip''(T) = 0; held at 0 after T. Units rad/s, rad/s^2, s."""

    def __init__(self) -> None:
        self._T = 1.0
        self._c0 = self._c1 = self._c3 = self._c4 = self._c5 = 0.0
        self.active = False

    def start(self, slip0_rad_s: float, duration_s: float, rate0_rad_s2: float = 0.0) -> None:
        """Plan from slip0 [rad/s] with entry slope rate0 [rad/s^2] to 0 in duration_s [s]."""
        if not (duration_s > 0.0 and math.isfinite(duration_s)):
            raise ValueError(f"duration_s must be finite and > 0, got {duration_s!r}")
        if not (math.isfinite(slip0_rad_s) and math.isfinite(rate0_rad_s2)):
            raise ValueError(f"slip0_rad_s/rate0_rad_s2 must be finite, got {slip0_rad_s!r}, {rate0_rad_s2!r}")
        T = duration_s
        s0 = slip0_rad_s
        v0 = rate0_rad_s2
        # p(t) = s0 + v0 t + c3 t^3 + c4 t^4 + c5 t^5 with p(T) = p'(T) = p''(T) = 0
        self._T = T
        self._c0 = s0
        self._c1 = v0
        self._c3 = (-10.0 * s0 - 6.0 * v0 * T) / T**3
        self._c4 = (15.0 * s0 + 8.0 * v0 * T) / T**4
        self._c5 = (-6.0 * s0 - 3.0 * v0 * T) / T**5
        self.active = True

    @property
    def duration_s(self) -> float:
        """Planned duration [s]."""
        return self._T

    def sample(self, t_s: float) -> float:
        """Slip reference [rad/s] at t_s after start."""
        if t_s <= 0.0:
            return self._c0
        if t_s >= self._T:
            return 0.0
        t = t_s
        return self._c0 + t * (self._c1 + t * t * (self._c3 + t * (self._c4 + t * self._c5)))

    def sample_rate(self, t_s: float) -> float:
        """Slip reference derivative [rad/s^2] at t_s (the feed-forward needs it)."""
        if t_s <= 0.0:
            return self._c1
        if t_s >= self._T:
            return 0.0
        t = t_s
        return self._c1 + t * t * (3.0 * self._c3 + t * (4.0 * self._c4 + t * 5.0 * self._c5))


class DriveTorqueReferencePlanner:
    """Drive-torque reference: hold T_hold for hold_s, then quintic smooth step to T_end over
    ramp_s, then hold T_end. Units Nm, s."""

    def __init__(self) -> None:
        self._T0 = 0.0
        self._T1 = 0.0
        self._hold = 0.0
        self._ramp = 1.0
        self.active = False

    def start(self, T_hold_Nm: float, T_end_Nm: float, hold_s: float, ramp_s: float) -> None:
        """Plan: hold the torque-phase end value T_hold_Nm, then ramp to T_end_Nm."""
        if not (hold_s >= 0.0 and math.isfinite(hold_s)):
            raise ValueError(f"hold_s must be finite and >= 0, got {hold_s!r}")
        if not (ramp_s > 0.0 and math.isfinite(ramp_s)):
            raise ValueError(f"ramp_s must be finite and > 0, got {ramp_s!r}")
        if not (math.isfinite(T_hold_Nm) and math.isfinite(T_end_Nm)):
            raise ValueError(f"T_hold_Nm/T_end_Nm must be finite, got {T_hold_Nm!r}, {T_end_Nm!r}")
        self._T0 = T_hold_Nm
        self._T1 = T_end_Nm
        self._hold = hold_s
        self._ramp = ramp_s
        self.active = True

    def sample(self, t_s: float) -> float:
        """Drive-torque reference [Nm] at t_s after start."""
        tau = (t_s - self._hold) / self._ramp
        if tau <= 0.0:
            return self._T0
        if tau >= 1.0:
            return self._T1
        h = tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau))
        return self._T0 + (self._T1 - self._T0) * h

    def sample_rate(self, t_s: float) -> float:
        """Drive-torque reference derivative [Nm/s] at t_s."""
        tau = (t_s - self._hold) / self._ramp
        if tau <= 0.0 or tau >= 1.0:
            return 0.0
        dh = 30.0 * tau * tau * (1.0 - tau) * (1.0 - tau)
        return (self._T1 - self._T0) * dh / self._ramp
