"""Limit cycle of the mu-free (eq 15) torque loop, before and after the part-friction fix.

Set-up (what is injected where): the plant's own bench model (plant_sim.bench.Bench with the
shipped params/bench_brdct.toml, its sensor models plant_sim.sensors.BenchSensors: the force
sensor's 5 % part friction, noise and quantisation, the 1200 count/rev encoder) and the
firmware's clutch-2 actuator controller (firmware_py.actuator_control, shipped calibration
params/firmware_brdct.toml) in a loop at 0.5 ms, no CAN. The output is braked (vehicle at rest)
and the PS held at 20 rad/s in speed mode, so clutch 2 slips at a constant ~20 rad/s, as in an
inertia phase; the controller holds a constant torque target (default 24 Nm, the inertia-phase
level of docs/hinf_design.md 1b).

- before: the eq-15 loop on the measured force (the controller of main before issue 11);
- after:  the robust controller's loop: the force-sensor part-friction disturbance observer
  (firmware_py.disturbance_observer, calibration [disturbance_observer]) corrects the force fed
  to eq 15 and to the force loop ([closed_loop].part_friction_dob; in the firmware this is the
  estimate stage's observer, here the controller's own, which is the same code path).

Printed: the spectrum peak of the true clutch torque (amplitude of the sinusoid [Nm] from a
Hann-windowed FFT over 1..3 s, and its frequency [Hz]), peak-to-peak and mean. ``--png`` writes
both spectra. Not a timed benchmark: the figures are deterministic (seeded sensor noise).
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

from firmware_py.actuator_control import ClutchActuatorController
from firmware_py.calibration import default_calibration_path, load_calibration
from firmware_py.disturbance_observer import ForceSensorDisturbanceObserver
from plant_sim.bench import ACT_CURRENT, PS_SPEED, Bench
from plant_sim.params import load_variant
from plant_sim.sensors import BenchSensors

DT = 0.0005


def run(fixed: bool, target_Nm: float = 24.0, t_end_s: float = 3.0, t_skip_s: float = 1.0) -> dict:
    """One constant-torque hold; returns the spectrum and its peak (see module docstring)."""
    p = load_variant("brdct")
    bench = Bench(p)
    sensors = BenchSensors(p.sensors, p.actuator.screw_lead)
    cal = load_calibration(default_calibration_path("brdct"))
    dob = ForceSensorDisturbanceObserver(cal, 2, enabled=True) if fixed else None
    ctl = ClutchActuatorController(cal, 2, disturbance_observer=dob)
    bench.brake_cmd = p.road_load.brake_torque_max
    bench.set_power_source(PS_SPEED, 0.0, 20.0)
    n = int(round(t_end_s / DT))
    torque = np.empty(n)
    for k in range(n):
        sensors.sample(bench)
        ctl.set_torque(target_Nm)
        bench.set_actuator(2, ACT_CURRENT, ctl.step(sensors.encoder[1], sensors.force[1], DT))
        bench.step()
        torque[k] = bench.T_c2
    tail = torque[int(round(t_skip_s / DT)):]
    x = tail - tail.mean()
    w = np.hanning(len(x))
    spec = np.abs(np.fft.rfft(x * w)) * 2.0 / w.sum()        # sinusoid amplitude [Nm]
    freq = np.fft.rfftfreq(len(x), DT)
    k = int(np.argmax(spec[1:])) + 1
    return {"fixed": fixed, "target_Nm": target_Nm, "amplitude_Nm": float(spec[k]),
            "frequency_Hz": float(freq[k]), "peak_to_peak_Nm": float(tail.max() - tail.min()),
            "mean_Nm": float(tail.mean()), "freq": freq, "spectrum": spec}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--target", type=float, default=24.0, help="torque target [Nm] (default 24)")
    ap.add_argument("--png", default=None, help="write both spectra to this PNG")
    args = ap.parse_args(argv)
    if not 2.0 <= args.target <= 200.0:
        print(f"--target {args.target} Nm outside 2..200 Nm", file=sys.stderr)
        return 2
    rows = [run(False, args.target), run(True, args.target)]
    print(f"{'loop':8s} {'amplitude_Nm':>12s} {'freq_Hz':>8s} {'p-p_Nm':>7s} {'mean_Nm':>8s}")
    for r in rows:
        print(f"{'after' if r['fixed'] else 'before':8s} {r['amplitude_Nm']:12.2f} {r['frequency_Hz']:8.2f} "
              f"{r['peak_to_peak_Nm']:7.2f} {r['mean_Nm']:8.2f}")
    print(f"ratio after/before amplitude: {rows[1]['amplitude_Nm'] / rows[0]['amplitude_Nm']:.2f}")
    if args.png:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(7, 4))
        for r in rows:
            ax.plot(r["freq"], r["spectrum"], label=f"{'after (part-friction DOB)' if r['fixed'] else 'before'}: "
                    f"{r['amplitude_Nm']:.2f} Nm at {r['frequency_Hz']:.1f} Hz")
        ax.set_xlim(0.0, 40.0)
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel("clutch torque amplitude [Nm]")
        ax.set_title(f"eq-15 torque loop at a constant {args.target:g} Nm target (clutch 2, slipping)")
        ax.grid(True, alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(args.png, dpi=110)
        print(f"wrote {args.png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
