"""``brdct benchmark hinf``: cost of one H-inf shift-controller update (``HinfShiftController.step``)
in the modal realisation the firmware runs against the dense synthesis-basis form, in the
same run, interleaved in rounds so that host load hits both alike. Prints median and p99 per
update and the dense/modal ratio of the medians; asserts nothing.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time

from firmware_py.shift_controller import HinfShiftController, load_hinf_coefficients


def _round(k: HinfShiftController, errs: list, out: list) -> None:
    perf = time.perf_counter_ns
    step = k.step
    for i in range(len(errs)):
        e = errs[i]
        t0 = perf()
        step(30.0 + e, 30.0, 100.0 - 10.0 * e, 100.0, 18.0, 33.0)
        out[i] = perf() - t0


def measure(rounds: int = 20, per_round: int = 1000) -> dict:
    coeffs = load_hinf_coefficients()
    errs = [((i * 7919) % 200 - 100) * 0.01 for i in range(per_round)]
    ctrl = {r: HinfShiftController(coeffs, realisation=r) for r in ("dense", "modal")}
    samples = {r: [] for r in ctrl}
    buf = [0] * per_round
    for _ in range(rounds):
        for r, k in ctrl.items():
            k.enter(30.0, 100.0, 20.0, 35.0, 18.0, 33.0)
            _round(k, errs, buf)
            samples[r].extend(buf)
    res = {}
    for r, s in samples.items():
        s.sort()
        res[r] = {"median_us": statistics.median(s) / 1e3, "p99_us": s[int(0.99 * len(s))] / 1e3, "n": len(s)}
    res["ratio_median"] = res["dense"]["median_us"] / res["modal"]["median_us"]
    res["n_states"] = coeffs.n_states
    res["condition"] = coeffs.K_inf_neg_modal.eigenvector_condition
    return res


def format_report(res: dict) -> str:
    lines = [f"H-inf update (HinfShiftController.step, {res['n_states']} states; modal basis cond(T) "
             f"{res['condition']:.0f})",
             f"{'realisation':<12}{'median us':>11}{'p99 us':>9}{'updates':>9}"]
    for r in ("dense", "modal"):
        d = res[r]
        lines.append(f"{r:<12}{d['median_us']:>11.2f}{d['p99_us']:>9.2f}{d['n']:>9}")
    lines.append(f"dense / modal (medians): {res['ratio_median']:.2f}x")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="brdct benchmark hinf", description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=20)
    args = ap.parse_args(argv)
    if args.rounds < 1:
        print(f"brdct benchmark hinf: --rounds must be >= 1, got {args.rounds}", file=sys.stderr)
        return 2
    print(format_report(measure(args.rounds)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
