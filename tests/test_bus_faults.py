"""Bus fault injector (brdct_common.bus_faults): each mode produces exactly the wire symptom the
receive supervision classifies it as, held frames keep the payload of their own tick, and the
per-frame/per-tick path is allocation-free."""
from __future__ import annotations

import gc
import itertools
import sys

import pytest

from brdct_common.bus_faults import MODES, BusFaultInjector
from brdct_common.can_node import CanNode
from brdct_common.transport import open_bus

DT = 0.0005
_ch = itertools.count()


class Pair:
    """Plant (BENCH) node sending BENCH_SENSORS each tick through an injector on its tx side;
    firmware (TCU) node receiving."""

    def __init__(self, **kw):
        ch = f"test-bus-faults-{next(_ch)}"
        self.tx = CanNode(open_bus("virtual", ch), "BENCH")
        self.rx = CanNode(open_bus("virtual", ch), "TCU")
        self.rx.virtual_time = True
        self.inj = BusFaultInjector("tx", tick_s=DT, **kw).attach(self.tx)
        self.sens = self.tx.codebook["BENCH_SENSORS"]
        self.i_tick = self.sens.index("Tick")
        self.rx_sens = self.rx.codebook["BENCH_SENSORS"]
        self.st = self.rx.rx.state("BENCH_SENSORS")
        self.k = 0
        self.seen_ticks = []

    def step(self) -> None:
        t = self.k * DT
        self.sens.values[self.i_tick] = float(self.k)
        self.tx.send(self.sens, t)
        self.tx.drain(t)                      # the node loop services the injector
        before = self.st.accepted
        self.rx.drain(t)
        self.rx.rx.check_timeouts(t)
        if self.st.accepted != before:
            self.seen_ticks.append(int(self.rx_sens.values[self.i_tick]))
        self.k += 1

    def run(self, n: int) -> None:
        for _ in range(n):
            self.step()

    def close(self):
        self.tx.close()
        self.rx.close()


@pytest.fixture
def pair():
    made = []

    def make(**kw):
        p = Pair(**kw)
        made.append(p)
        return p
    yield make
    for p in made:
        p.close()


def test_no_fault_passes_everything(pair):
    """Without a scheduled mode the injector is transparent: every frame accepted, no counter."""
    p = pair()
    p.run(50)
    st = p.st
    assert st.accepted == 50 and st.lost == st.repeated == st.out_of_order == st.crc_error == 0
    assert p.seen_ticks == list(range(50))


def test_cut_drops_all_and_receiver_times_out(pair):
    """Cable cut: no frame reaches the receiver; after the 1.5 ms DBC timeout the message is
    invalid, and it is valid again after the cut ends."""
    p = pair()
    p.inj.schedule("cut", 10 * DT, 30 * DT)
    p.run(20)
    assert not p.st.valid and p.st.stale == 1
    assert p.inj.dropped == 10
    p.run(20)
    assert p.st.valid and p.seen_ticks[-1] == 39


def test_burst_within_timeout_counts_lost_frames(pair):
    """A 2-frame burst is shorter than the timeout: the next frame's counter jumps by 3, the
    supervision counts 2 lost frames and the message never goes invalid."""
    p = pair()
    p.inj.schedule("burst", 10 * DT - 1e-9, 12 * DT - 1e-9)
    was_invalid = False
    for _ in range(30):
        p.step()
        was_invalid |= p.k > 1 and not p.st.valid
    assert p.st.lost == 2 and p.st.stale == 0 and not was_invalid


def test_duplicate_is_repeated_and_reorder_is_out_of_order(pair):
    """Duplicates arrive with the same alive counter (repeated); reordering delivers every
    second frame after its successor (out_of_order); the accepted data never goes back in time."""
    p = pair()
    p.inj.schedule("duplicate", 0.0, 10 * DT)
    p.run(12)
    assert p.st.repeated >= 9
    q = pair()
    q.inj.schedule("reorder", 0.0, 20 * DT)
    q.run(24)
    assert q.st.out_of_order >= 8
    assert q.seen_ticks == sorted(q.seen_ticks)


def test_delay_keeps_each_frames_own_payload(pair):
    """Held frames are copies: a frame delayed by d ticks still carries the Tick of the tick it
    was sent in (the codec reuses its message object, so a reference would carry the newest)."""
    p = pair(max_delay_ticks=1)
    p.inj.schedule("delay", 0.0, 40 * DT)
    p.run(40)
    # every frame arrives one tick late, in order: the receiver at tick k sees Tick k-1
    assert p.seen_ticks[:5] == [0, 1, 2, 3, 4]
    assert p.inj.delayed == 40 and p.inj.released >= 39 and p.st.out_of_order == 0


def test_corrupt_gives_crc_errors_without_timeout(pair):
    """Every second frame corrupted: CRC errors at the receiver, the good frames in between keep
    the message valid (1 ms gaps < 1.5 ms timeout), one lost frame counted per bad one."""
    p = pair(corrupt_every=2)
    p.inj.schedule("corrupt", 0.0, 40 * DT)
    p.run(40)
    assert p.st.crc_error == 20 and p.st.stale == 0 and p.st.valid


def test_babble_floods_unknown_ids(pair):
    """A babbling node: babble_per_tick frames of an id the receiver does not know, per tick."""
    p = pair(babble_per_tick=5, babble_id=0x7F0)
    p.inj.schedule("babble", 0.0, 10 * DT)
    p.run(12)
    assert p.rx.rx.unknown_id == 50 and p.st.accepted == 12


def test_bus_off_then_recovery(pair):
    """Bus-off: the side's frames are dropped, the receiver times out, and after the recovery
    traffic resumes; the recovery is counted once."""
    p = pair()
    p.inj.schedule("bus_off", 5 * DT, 25 * DT)
    p.run(40)
    assert p.inj.bus_off_events == 1 and p.st.stale == 1 and p.st.valid


def test_bad_configuration_names_the_field():
    """Errors name the offending field/value."""
    with pytest.raises(ValueError, match="direction"):
        BusFaultInjector("sideways")
    with pytest.raises(ValueError, match="max_delay_ticks"):
        BusFaultInjector(max_delay_ticks=0)
    inj = BusFaultInjector()
    with pytest.raises(ValueError, match="'jam'"):
        inj.schedule("jam", 0.0, 1.0)
    with pytest.raises(ValueError, match="stop_s"):
        inj.schedule("cut", 1.0, 0.5)
    assert set(MODES) >= {"cut", "burst", "delay", "duplicate", "reorder", "corrupt", "babble", "bus_off"}


def test_hot_path_allocation_free(pair):
    """on_tx + service with frames held and released every tick: no net allocated blocks and no
    gc collection over thousands of ticks after warm-up."""
    p = pair(max_delay_ticks=3)
    p.inj.schedule("delay", 0.0, 1e9)
    p.inj.schedule("corrupt", 0.0, 1e9)
    msg = p.sens.encode()
    inj = p.inj

    class _NullBus:
        def send(self, m):
            pass

    class _Node:
        bus = _NullBus()
        recorder = None
    node = _Node()
    collections = []

    def cb(phase, info):
        if phase == "start":
            collections.append(info)

    def run(n, t0):
        for k in range(n):
            t = t0 + k * DT
            msg.timestamp = t
            inj.on_tx(msg)
            inj.service(t, node)
    run(2000, 0.0)
    gc.callbacks.append(cb)
    try:
        before = sys.getallocatedblocks()
        run(5000, 1.0)
        after = sys.getallocatedblocks()
    finally:
        gc.callbacks.remove(cb)
    assert after - before < 20, after - before
    assert not collections
    assert inj.ring_overflow == 0 and inj.released > 6000
