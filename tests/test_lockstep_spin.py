"""Lockstep waits that poll before they sleep (brdct_common.lockstep_spin, CanNode._wait):
the back-off doubles on a preempted or unanswered poll and recovers after a run of answered
ones; one usable CPU or a 0 window never polls; a polling wait handles the same frames in
the same order as a sleeping one."""
from __future__ import annotations

import tempfile
import threading

import pytest

from brdct_common.can_node import CanNode
from brdct_common.lockstep_spin import DEFAULT_WINDOW_S, ENV_WINDOW, SpinPolicy, window_from_env
from brdct_common.transport import open_bus


def _polls(policy: SpinPolicy, waits: int) -> int:
    return sum(policy.should_poll() for _ in range(waits))


def test_each_preemption_doubles_the_sleeping_waits_up_to_the_cap():
    p = SpinPolicy(0.001, cpus=2, max_level=3)
    assert p.should_poll()
    skipped = []
    for _ in range(5):
        p.on_preempted()
        n = 0
        while not p.should_poll():
            n += 1
        skipped.append(n)
    assert skipped == [1, 3, 7, 7, 7]          # 2**level - 1, level capped at max_level
    assert p.preempted == 5


def test_an_unanswered_window_backs_off_like_a_preemption():
    p = SpinPolicy(0.001, cpus=2)
    p.should_poll()
    p.on_timeout()
    assert not p.should_poll() and p.should_poll()
    assert p.timeouts == 1 and p.level == 1


def test_answered_polls_in_a_row_undo_one_doubling_each():
    p = SpinPolicy(0.001, cpus=2, recover_after=4)
    for _ in range(3):
        p.on_preempted()
    assert p.level == 3
    for _ in range(3):
        p.on_answered()
    assert p.level == 3                         # a run of 3 < recover_after
    p.on_answered()
    assert p.level == 2
    p.on_preempted()                            # a back-off restarts the run
    for _ in range(3):
        p.on_answered()
    assert p.level == 3
    for _ in range(4 * 3 + 1):
        p.on_answered()
    assert p.level == 0


def test_a_contended_host_ends_up_polling_rarely():
    # every poll preempted: after the back-off has grown, 2000 waits poll only a handful of times
    p = SpinPolicy(0.001, cpus=2, max_level=10)
    polls = 0
    for _ in range(2000):
        if p.should_poll():
            polls += 1
            p.on_preempted()
    assert polls <= 12


def test_one_cpu_or_a_zero_window_never_polls():
    assert _polls(SpinPolicy(0.001, cpus=1), 100) == 0
    assert _polls(SpinPolicy(0.0, cpus=8), 100) == 0
    assert _polls(SpinPolicy(0.001, cpus=2), 100) == 100


@pytest.mark.parametrize("raw, expected", [(None, DEFAULT_WINDOW_S), ("", DEFAULT_WINDOW_S),
                                           ("0", 0.0), ("0.002", 0.002)])
def test_window_from_the_environment(raw, expected):
    env = {} if raw is None else {ENV_WINDOW: raw}
    assert window_from_env(env) == expected


@pytest.mark.parametrize("raw", ["fast", "-0.001", "nan", "inf"])
def test_a_bad_window_names_the_variable(raw):
    with pytest.raises(ValueError, match=ENV_WINDOW):
        window_from_env({ENV_WINDOW: raw})


@pytest.mark.parametrize("window_s", [0.0, 0.5])
def test_polling_and_sleeping_waits_handle_the_same_frames(window_s):
    """The firmware waits for plant ticks sent from another thread, polling (0.5 s window,
    two CPUs assumed) or sleeping: it sees every tick and every sensor frame, in order."""
    with tempfile.TemporaryDirectory(prefix="brdct-spin-") as d:
        plant = CanNode(open_bus("brdct_unix", "spin", socket_dir=d), "BENCH")
        tcu = CanNode(open_bus("brdct_unix", "spin", socket_dir=d), "TCU")
        tcu.spin = SpinPolicy(window_s, cpus=2)
        sens = plant.codec("BENCH_SENSORS")
        go = [threading.Event() for _ in range(20)]

        def plant_side():
            for tick in range(20):
                go[tick].wait(5.0)
                plant.send(sens, tick * 0.0005)
                plant.send_plant_tick(tick, tick * 0.0005)

        th = threading.Thread(target=plant_side)
        th.start()
        try:
            for tick in range(20):
                go[tick].set()
                tcu.wait_plant_tick(tick, tick * 0.0005, 5.0)
                assert tcu.last_plant_tick == tick
            th.join(5.0)
            assert tcu.rx.accepted == 20 and tcu.rx_frames == 40
            if window_s > 0.0:
                assert tcu.spin.polls > 0
            else:
                assert tcu.spin.polls == 0
        finally:
            th.join(5.0)
            plant.close()
            tcu.close()
