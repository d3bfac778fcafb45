"""``brdct benchmark WHAT``: the project's benchmarks (they print numbers; none asserts a time)."""
from __future__ import annotations

import importlib
import sys

BENCHMARKS = {
    "firmware": "tools.benchmarks.bench_firmware",   # firmware tick cost over launch + up-shift
    "plant": "tools.benchmarks.bench_plant",         # plant cost per tick, x real time
    "codec": "tools.benchmarks.bench_codec",         # our codec vs cantools encode/decode
    "all": "tools.benchmarks.bench_all",             # every issue-10 speed figure beside its target
    "recording": "tools.benchmarks.bench_recording",  # CAN log writers per frame (BLF, log, ASC, MF4)
    "unix-bus": "tools.benchmarks.bench_unix_bus",   # brdct_unix latency vs python-can virtual
    "dob": "tools.analysis.dob_comparison",        # part-friction disturbance observer vs plain eq 15
    "endurance": "tools.benchmarks.endurance",       # real-time endurance run (firmware + plant over CAN)
    "realtime": "tools.benchmarks.realtime",         # bare 0.5 ms loop, then the bench in real time, side by side
    "hinf": "tools.benchmarks.bench_hinf",           # H-inf update: modal vs dense realisation
}


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in BENCHMARKS:
        print("usage: brdct benchmark {" + ",".join(BENCHMARKS) + "} [options]", file=sys.stderr)
        return 2
    mod = importlib.import_module(BENCHMARKS[argv[0]])
    return int(mod.main(argv[1:]) or 0)
