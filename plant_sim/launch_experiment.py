"""Launch experiments from the plant alone (paper sec 3.3.1 forward, sec 3.3.2 backward).

The power source holds its speed with the PMSM drive's own speed controller (370 rpm forward,
-400 rpm backward) while the clutch-1 actuator position target is ramped. The vehicle is held
by the load module's brake so that the clutch slips through the whole ramp. From the start of
disk compression the analysis measures, as the paper does:

- mu from the verification torque sensor and the cushion model N(theta_BR) from the encoder
  (T_c = mu R_c N), the "position and mu" side of eq 33 -> G (or G_inv) through eq 9 (eq 12);
- G from the "force and position" side of eq 33: (N + G_s F_s) / F_a with F_a from the force
  sensor (for the backward launch G_inv = (N + G_s,inv F_s) / F_a).

The difference between the two is the force-sensor part-friction error the paper discusses.
This runner needs no CAN and no firmware; ``brdct bench launch-forward`` runs the same
experiment with the firmware over CAN.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from .bench import ACT_CURRENT, PS_SPEED, Bench
from .params import BenchParams
from .local_servo import LocalPositionServo
from .sensors import BenchSensors

RPM = 2.0 * math.pi / 60.0


@dataclass
class LaunchResult:
    direction: str
    mu: list[float] = field(default_factory=list)
    G_position_mu: list[float] = field(default_factory=list)     # eq 33 left side
    G_force_position: list[float] = field(default_factory=list)  # eq 33 right side
    t: list[float] = field(default_factory=list)
    N: list[float] = field(default_factory=list)
    T_sensor: list[float] = field(default_factory=list)
    w_ps: list[float] = field(default_factory=list)

    def summary(self) -> dict:
        if not self.mu:
            raise RuntimeError("no samples after compression start: the ramp never compressed the disk")
        err = [abs(a - b) / a for a, b in zip(self.G_position_mu, self.G_force_position)]
        key = "G" if self.direction == "forward" else "G_inv"
        return {"mu_min": min(self.mu), "mu_max": max(self.mu),
                f"{key}_min": min(self.G_position_mu), f"{key}_max": max(self.G_position_mu),
                f"{key}_force_min": min(self.G_force_position),
                f"{key}_force_max": max(self.G_force_position),
                "G_method_rel_error_mean": sum(err) / len(err), "G_method_rel_error_max": max(err),
                "samples": len(self.mu)}


def run_launch(params: BenchParams, direction: str = "forward", ramp_s: float = 2.0,
               compression_m: float = 0.00055, n_min: float = 300.0) -> LaunchResult:
    """Hold the PS speed, ramp the clutch-1 position target, measure mu and G (eqs 14, 33)."""
    if params.variant != "brdct":
        raise ValueError("the launch experiments measure the ball-ramp gains; use the brdct variant")
    if direction not in ("forward", "backward"):
        raise ValueError(f"direction must be 'forward' or 'backward', got {direction!r}")
    bench = Bench(params)
    sensors = BenchSensors(params.sensors, params.actuator.screw_lead)
    pack = bench.pack
    servo = LocalPositionServo(bench)
    bench.brake_cmd = params.road_load.brake_torque_max
    speed = 370.0 * RPM if direction == "forward" else -400.0 * RPM
    bench.set_power_source(PS_SPEED, 0.0, speed)
    x_touch = pack.p.theta_touch * pack.p.release_travel_per_rad
    x_end = x_touch + compression_m / pack.rb_tan * pack.p.release_travel_per_rad
    dt = bench.tick_s
    res = LaunchResult(direction)
    t_spin, t_approach = 1.0, 0.3
    n_ticks = int((t_spin + t_approach + ramp_s + 0.5) / dt)
    for _ in range(n_ticks):
        t = bench.t
        if t < t_spin:
            target = 0.0
        elif t < t_spin + t_approach:
            target = x_touch * 0.97 * (t - t_spin) / t_approach
        else:
            target = x_touch * 0.97 + (x_end - 0.97 * x_touch) * min(1.0, (t - t_spin - t_approach) / ramp_s)
        sensors.sample(bench)
        bench.set_actuator(1, ACT_CURRENT, servo.current(target, sensors.encoder[0], sensors.force[0], dt))
        bench.step()
        if t < t_spin + t_approach:
            continue
        # analysis from the sensors only (encoder, force sensor, verification torque sensor)
        x = sensors.encoder[0] * servo.m_per_count
        theta = pack.theta_br(x)
        n = pack.normal_force(x)
        if n < n_min:
            continue                     # before compression start mu is undefined (sec 3.3.1)
        f_a = sensors.force[0] * pack.p.force_sensor_lever
        torque = sensors.T_c1
        mu = abs(torque) / (pack.R_c * n)
        f_s = pack.spring_force(theta)
        if direction == "forward":
            g_left = pack.gain(mu, theta)
            g_right = (n + pack.spring_gain(mu, theta) * f_s) / f_a
        else:
            g_left = pack.gain_inv(mu, theta)
            g_right = (n + pack.spring_gain_inv(mu, theta) * f_s) / f_a
        res.t.append(t)
        res.mu.append(mu)
        res.G_position_mu.append(g_left)
        res.G_force_position.append(g_right)
        res.N.append(n)
        res.T_sensor.append(torque)
        res.w_ps.append(bench.w_ps)
    return res


PAPER = {"forward": {"G": (5.87, 23.47)}, "backward": {"G_inv": (1.47, 1.81)}, "mu": (0.3, 0.5)}


def main(argv=None) -> int:
    """``python -m plant_sim.launch_experiment``: both launch experiments from the plant alone,
    printed beside the paper's expected ranges (sec 3.3.1 / 3.3.2)."""
    import argparse
    from .params import VARIANT_FILES, load_bench_params
    ap = argparse.ArgumentParser(prog="python -m plant_sim.launch_experiment", description=main.__doc__)
    ap.add_argument("--params", default=str(VARIANT_FILES["brdct"]))
    args = ap.parse_args(argv)
    params = load_bench_params(args.params)
    print(f"{'experiment':<18}{'quantity':<26}{'simulation':>20}{'paper':>18}")
    for direction, key in (("forward", "G"), ("backward", "G_inv")):
        s = run_launch(params, direction).summary()
        lo, hi = PAPER[direction][key]
        print(f"{'launch ' + direction:<18}{'mu (eq 14, torque sensor)':<26}"
              f"{s['mu_min']:>9.3f} .. {s['mu_max']:<7.3f}{PAPER['mu'][0]:>8.2f} .. {PAPER['mu'][1]:<6.2f}")
        print(f"{'':<18}{key + ' (eq 33, position+mu)':<26}{s[key + '_min']:>9.2f} .. {s[key + '_max']:<7.2f}"
              f"{lo:>8.2f} .. {hi:<6.2f}")
        print(f"{'':<18}{key + ' (eq 33, force+position)':<26}{s[key + '_force_min']:>9.2f} .. "
              f"{s[key + '_force_max']:<7.2f}")
        print(f"{'':<18}{'two ways differ by':<26}{100 * s['G_method_rel_error_mean']:>8.1f} % mean, "
              f"{100 * s['G_method_rel_error_max']:.1f} % max")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
