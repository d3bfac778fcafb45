"""The robust controller's per-tick code (slip guard, mu adaptation, part-friction DOB hook) is
allocation-free on the conventional pack too: tests/test_tick_allocation_trace.py and
tests/test_firmware_allocation.py trace the BR-DCT bench (eq-14 observations, DOB on); this
traces an up-shift and a power-on down-shift on the conventional bench, where the adaptation
observes through the PS torque balance and the guard reads the balance estimate."""
from __future__ import annotations

import pytest
from _alloc import register_codec_sources

from test_downshift import UpThenDown
from test_tick_allocation_trace import TracedRun, _checker
from tools.run.inprocess import InProcessBench


@pytest.mark.slow
def test_traced_conventional_up_and_down_shift():
    chk = _checker()
    run = TracedRun(chk)
    bench = InProcessBench("upshift-validation", variant="conventional")
    register_codec_sources(bench.fw_node.codebook)
    sc = UpThenDown("up-down", 3, 12.0, settle_after_s=0.3, mu_model_error=0.3)
    bench.plant.scenario = sc
    sc.start(bench.plant.bench)
    try:
        run.run_bench(bench)
        assert sc.success, sc.reason
        ad = bench.app.control.mu_adapt
        assert ad.observed_s2 > 0.0                  # the balance-observation path ran (traced)
    finally:
        bench.close()
    print(chk.report())
    assert {"TORQUE_PHASE", "INERTIA_PHASE"} <= set(run.by_phase), run.by_phase
    chk.assert_clean()
