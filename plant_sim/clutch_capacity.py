"""Maximum transmissible clutch torque in both directions, from the bench's truth (Fig 6).

Recorded by the plant beside the clutch torques so that the tie-up analysis can show why one
pack slips earlier than the other. With the actuator force F_a held (the off-going clutch's
clamp in the tie-up experiment) the ball-ramp pack's balance

    R_b tan(a) N = F_a A(theta) + T_c - F_s(theta) B(theta)         (derivation of eq 15)

gives, at the onset of slip T_c = +mu R_c N (eq 8) and T_c = -mu R_c N (eq 12):

    T_max,pos = mu R_c (G F_a - G_s F_s),   T_max,neg = mu R_c (G_inv F_a - G_s,inv F_s)

(G, G_s of eq 9; G_inv, G_s,inv of eq 12, at the present theta_BR). G_inv < G, so the negative
capacity is the smaller one (sec 2.2.2). The conventional pack (eq 10) has no self-energizing:
N is set by the actuator travel alone and both directions have mu R_c N. ``clamp`` is the
capacity at the present normal force, mu R_c N, on both packs.

mu is the stick (breakaway) coefficient the bench uses for its stick test (a slipping clutch
transmits with its kinetic mu, which rises with slip, so its torque may lie above). Values are
magnitudes [Nm], >= 0; a self-locking ball-ramp pack (mu R_c >= R_b tan a) has no finite
positive capacity (inf).
"""
from __future__ import annotations

import math


def capacities(pack, x_r: float, F_a: float, N: float, mu: float) -> tuple[float, float, float]:
    """(T_max,pos, T_max,neg, mu R_c N) [Nm] of one pack at release travel x_r [m], true actuator
    force F_a [N] (at the pressure-plate lever), normal force N [N] and stick mu [-]."""
    clamp = mu * pack.R_c * N
    if pack.variant != "brdct":
        return clamp, clamp, clamp
    theta = pack.theta_br(x_r)
    drive = F_a * pack.force_arm(theta) - pack.spring_force(theta) * pack.spring_arm(theta)
    if drive <= 0.0:
        return 0.0, 0.0, clamp
    mrc = mu * pack.R_c
    den_pos = pack.rb_tan - mrc
    pos = mrc * drive / den_pos if den_pos > 0.0 else math.inf
    neg = mrc * drive / (pack.rb_tan + mrc)
    return pos, neg, clamp


def capacities_into(out, k: int, pack, x_r: float, F_a: float, N: float, mu: float) -> None:
    """:func:`capacities` written to ``out[k]``, ``out[k + 1]``, ``out[k + 2]`` (the truth
    recording's row, per plant tick: no tuple per call). Same arithmetic, same values."""
    clamp = mu * pack.R_c * N
    out[k + 2] = clamp
    if pack.variant != "brdct":
        out[k] = clamp
        out[k + 1] = clamp
        return
    theta = pack.theta_br(x_r)
    drive = F_a * pack.force_arm(theta) - pack.spring_force(theta) * pack.spring_arm(theta)
    if drive <= 0.0:
        out[k] = 0.0
        out[k + 1] = 0.0
        return
    mrc = mu * pack.R_c
    den_pos = pack.rb_tan - mrc
    out[k] = mrc * drive / den_pos if den_pos > 0.0 else math.inf
    out[k + 1] = mrc * drive / (pack.rb_tan + mrc)


__all__ = ["capacities", "capacities_into"]
