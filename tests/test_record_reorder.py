"""Recording moved off the tick / the lockstep round trip records the same values.

* the plant's truth row recorded late (``end_tick(defer_record=True)``, then
  ``record_deferred()`` after the next tick's frames are out, the two-process lockstep order)
  gives the byte-identical ``plant_truth.csv`` of recording at the end of the tick;
* ``capacities_into`` (the truth row's Fig 6 capacities, written in place) returns exactly the
  floats of ``capacities`` on both packs, including the self-locking (inf) and unloaded cases;
* ``SignalRecorder.append`` of its own C-double row (one memcpy) writes the bytes of appending
  the same values as a list (value by value).
"""
from __future__ import annotations

import math

import pytest

from brdct_common.recording import SignalRecorder
from plant_sim.clutch_capacity import capacities, capacities_into
from plant_sim.clutch_pack import make_pack
from plant_sim.params import load_variant
from tools.run.inprocess import InProcessBench


def _step_deferred(b: InProcessBench) -> bool:
    """InProcessBench.step in PlantProcess.run's lockstep order: the previous tick's truth row
    after this tick's frames went out, before the firmware's answer is drained."""
    k = b.tick
    t = b.plant.bench.t
    stop = b.plant.begin_tick(k)
    b.plant.record_deferred()
    if stop:
        return False
    b.fw_node.drain(t)
    b.fw._one_tick(t, k, 0.0)
    b.fw_node.send_tcu_done(k, t)
    b.plant_node.drain(t)
    b.plant.end_tick(k, defer_record=True)
    b.tick += 1
    return True


@pytest.mark.parametrize("variant", ["brdct", "conventional"])
def test_deferred_truth_row_is_the_same_row(tmp_path, variant):
    ticks = 1500          # launch, lock-up, engaged (phase changes and the firmware status included)
    (tmp_path / "ref").mkdir()
    (tmp_path / "late").mkdir()
    ref = InProcessBench("upshift-validation", variant, out_dir=tmp_path / "ref", record=True)
    late = InProcessBench("upshift-validation", variant, out_dir=tmp_path / "late", record=True)
    try:
        while ref.tick < ticks and ref.step():
            pass
        while late.tick < ticks and _step_deferred(late):
            pass
        assert late.plant._deferred_t is not None      # the last row is still pending here
        late.plant.record_deferred()
        ref.plant.finish(ref.tick, None, 0.0)
        late.plant.finish(late.tick, None, 0.0)
    finally:
        ref.close()
        late.close()
    a = (tmp_path / "ref" / "plant_truth.csv").read_bytes()
    b = (tmp_path / "late" / "plant_truth.csv").read_bytes()
    assert a.count(b"\n") == ticks + 1
    assert a == b


@pytest.mark.parametrize("variant", ["brdct", "conventional"])
def test_capacities_into_equals_capacities(variant):
    pack = make_pack(load_variant(variant))
    out = [0.0] * 5
    cases = 0
    for x in (0.0, 2e-3, 5e-3, 6.5e-3, 8e-3, 9.3e-3):
        n = pack.normal_force(x)
        for fa in (-50.0, 0.0, 123.0, 2000.0):
            for mu in (0.0, 0.1, 0.4, 2.0):        # mu 2.0: self-locking ball ramp (pos = inf)
                capacities_into(out, 1, pack, x, fa, n, mu)
                want = capacities(pack, x, fa, n, mu)
                assert tuple(out[1:4]) == want          # exact: same operations, same floats
                cases += math.isinf(want[0])
    if variant == "brdct":
        assert cases > 0                               # the self-locking branch was exercised


def test_own_row_append_writes_the_bytes_of_a_list_row(tmp_path):
    cols = ("a", "b", "c")
    fast = SignalRecorder(tmp_path / "fast.csv", cols, chunk_rows=7, drain_rows=1)
    slow = SignalRecorder(tmp_path / "slow.csv", cols, chunk_rows=7, drain_rows=1)
    row = fast.row
    for i in range(40):
        values = [i * 0.0005, 1.0 / (i + 1), -i * 1e300, float(i % 3 == 0)]
        for j, v in enumerate(values):
            row[j] = v
        fast.append(row)
        slow.append(list(values))
    fast.close()
    slow.close()
    assert (tmp_path / "fast.csv").read_bytes() == (tmp_path / "slow.csv").read_bytes()
