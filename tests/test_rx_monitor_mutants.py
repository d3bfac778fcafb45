"""Receive supervision (brdct_common/rx_monitor.py) behaviour the mutation run (scripts/mutation.sh,
docs/faults.md "Mutation results") found unpinned by tests/test_rx_monitor.py: the documented
start values of an RxState and its repr, the node an RxMonitor supervises when none or another
node is given, the full "does not receive" message, and stale counting over several timeouts."""
from __future__ import annotations

import pytest

from brdct_common.codec import Codebook
from brdct_common.dbc import load_database
from brdct_common.rx_monitor import COUNTER_NAMES, RxMonitor

# the helpers of tests/test_rx_monitor.py
from test_rx_monitor import RX_NAMES, _frame, _sensor_sequence

DB = load_database()


def test_fresh_state_start_values_and_repr():
    """Before any frame an RxState has last_status -1 ("-1 before any"), accepted_counter -1,
    its codec's e2e flag, and a repr naming the message, valid, accepted and every counter
    (comma-separated), plus ", sm=..." only for an E2E message."""
    monitor = RxMonitor(Codebook(DB, "TCU"), "TCU")
    sensors = monitor.state("BENCH_SENSORS")
    tick = monitor.state("LOCKSTEP_PLANT_TICK")
    for s in monitor.states:
        assert s.last_status == -1 and s.accepted_counter == -1
        assert s.e2e is s.codec.e2e
    assert sensors.e2e is True and tick.e2e is False
    counts = ", ".join(f"{n}=0" for n in COUNTER_NAMES)
    assert repr(tick) == f"RxState(LOCKSTEP_PLANT_TICK, valid=False, accepted=0, {counts})"
    assert repr(sensors) == (f"RxState(BENCH_SENSORS, valid=False, accepted=0, {counts}, "
                             f"sm={sensors.sm!r})")


def test_node_defaults_to_the_codebooks_and_another_node_gets_its_own_rx():
    """RxMonitor(codebook) supervises the codebook's node (TCU: its six rx messages); given
    another node (BENCH) it supervises what that node receives (Codebook.rx_for), and names
    that node in the "does not receive" error, followed by the full comma-separated list."""
    codebook = Codebook(DB, "TCU")
    default = RxMonitor(codebook)
    assert default.node == "TCU"
    assert [s.name for s in default.states] == RX_NAMES
    bench = RxMonitor(codebook, "BENCH")
    assert bench.node == "BENCH"
    assert [s.name for s in bench.states] == [c.name for c in codebook.rx_for("BENCH")]
    assert "TCU_STATUS" in [s.name for s in bench.states]
    with pytest.raises(KeyError) as info:
        default.index("TCU_STATUS")
    assert info.value.args[0] == ("node TCU does not receive 'TCU_STATUS'; it receives: "
                                  + ", ".join(RX_NAMES))


def test_stale_counts_every_timeout_event():
    """Two timeouts of BENCH_SENSORS (each after a re-synchronising frame) count stale 2 on the
    state and 2 in the monitor's total."""
    sender, frames = _sensor_sequence()
    monitor = RxMonitor(Codebook(DB, "TCU"), "TCU")
    state = monitor.state("BENCH_SENSORS")
    t = 0.0
    for k in range(3):
        assert monitor.process(_frame(sender.frame_id, frames[k]), t) is not None
        t += 0.01                               # 10 ms > the 1.5 ms timeout
        monitor.check_timeouts(t)
        assert state.stale == k + 1 and monitor.stale == k + 1 and not state.valid


def test_a_frame_exactly_one_timeout_after_the_last_is_still_in_time():
    """The timeout is "older than timeout_s": a BENCH_SENSORS frame arriving exactly timeout_s
    (a float represented exactly: last frame at 0.0) after the previous one is no timeout
    event (stale 0, accepted as a continuation, no gap logged), and check_timeouts at exactly
    that time keeps the message valid; one tick later it is stale."""
    sender, frames = _sensor_sequence()
    monitor = RxMonitor(Codebook(DB, "TCU"), "TCU")
    state = monitor.state("BENCH_SENSORS")
    timeout = state.timeout_s
    assert timeout > 0.0
    assert monitor.process(_frame(sender.frame_id, frames[0]), 0.0) is not None
    assert monitor.process(_frame(sender.frame_id, frames[1]), 0.0 + timeout) is not None
    assert state.stale == 0 and monitor.stale == 0 and monitor.gaps.count == 0
    assert state.accepted == 2 and state.valid
    monitor.check_timeouts(2 * timeout)         # 2 * t - t == t exactly
    assert state.stale == 0 and state.valid
    monitor.check_timeouts(2 * timeout + 1e-9)
    assert state.stale == 1 and not state.valid


def test_last_status_is_the_profile_check_status_of_each_frame():
    """RxState.last_status is the E2E profile check status of the last frame (Profile 11,
    BENCH_DRIVER_REQUEST, MaxDeltaCounter 7): OK for the synchronisation frame, REPEATED for the
    same counter again, OK for a jump of exactly MaxDeltaCounter (6 lost, accepted), WRONGSEQUENCE
    for a jump of 9, ERROR for a CRC error and for a bad length."""
    from brdct_common.e2e_state_machine import P_ERROR, P_OK, P_REPEATED, P_WRONGSEQUENCE
    sender = Codebook(DB, "BENCH")["BENCH_DRIVER_REQUEST"]
    frames = [bytes(sender.encode().data) for _ in range(30)]   # counters 0..14, 0..14
    monitor = RxMonitor(Codebook(DB, "TCU"), "TCU")
    state = monitor.state("BENCH_DRIVER_REQUEST")
    assert state.max_delta_counter == 7
    t = [0.0]

    def send(data):
        t[0] += 1e-3
        return monitor.process(_frame(sender.frame_id, data), t[0]) is not None

    assert send(frames[0]) and state.last_status == P_OK
    assert not send(frames[0]) and state.last_status == P_REPEATED and state.repeated == 1
    assert send(frames[7]) and state.last_status == P_OK and state.lost == 6
    assert not send(frames[16]) and state.last_status == P_WRONGSEQUENCE
    assert state.out_of_order == 1
    bad = bytearray(frames[8])
    bad[0] ^= 1
    assert not send(bad) and state.last_status == P_ERROR and state.crc_error == 1
    assert send(frames[8]) and state.last_status == P_OK      # 7 -> 8 ahead of the committed 7
    assert not send(frames[9][:5]) and state.last_status == P_ERROR and state.bad_length == 1


def test_repeated_versus_out_of_order_for_dropped_frames():
    """A dropped frame is "repeated" when the profile check says REPEATED or its counter equals
    the committed one, else "out_of_order" (Profile 11, BENCH_DRIVER_REQUEST, MaxDeltaCounter 7):
    counters 0, 1, 4 (committed), 2 (behind: out_of_order), 4 again (OK for the check, 2 -> 4,
    but the committed counter: repeated), 2, 2 (the second REPEATED for the check although not
    the committed counter: repeated). Then a committed counter 0: 10 (dropped, out_of_order),
    0 again (OK for the check, 10 -> 0, equal to the committed 0: repeated). The monitor's
    totals count every one."""
    sender = Codebook(DB, "BENCH")["BENCH_DRIVER_REQUEST"]
    frames = [bytes(sender.encode().data) for _ in range(15)]   # counters 0..14
    monitor = RxMonitor(Codebook(DB, "TCU"), "TCU")
    state = monitor.state("BENCH_DRIVER_REQUEST")
    got = []
    for n, k in enumerate([0, 1, 4, 2, 4, 2, 2]):
        monitor.process(_frame(sender.frame_id, frames[k]), 1e-3 * n)
        got.append((state.accepted, state.repeated, state.out_of_order))
    assert got == [(1, 0, 0), (2, 0, 0), (3, 0, 0), (3, 0, 1), (3, 1, 1), (3, 1, 2), (3, 2, 2)]
    assert (monitor.repeated, monitor.out_of_order) == (2, 2)
    other = RxMonitor(Codebook(DB, "TCU"), "TCU")
    state = other.state("BENCH_DRIVER_REQUEST")
    got = []
    for n, k in enumerate([0, 10, 0]):
        other.process(_frame(sender.frame_id, frames[k]), 1e-3 * n)
        got.append((state.accepted, state.repeated, state.out_of_order))
    assert got == [(1, 0, 0), (1, 0, 1), (1, 1, 1)]
    assert state.accepted_counter == 0


def test_a_dropped_frame_of_a_fresh_message_with_an_invalid_e2e_sm_is_not_valid():
    """BENCH_SENSORS frames that keep repeating the same counter (REPEATED, dropped, within the
    timeout: the message stays fresh) take its E2E_SM out of VALID; from then on the message
    is not valid although it is fresh."""
    from brdct_common.e2e_state_machine import SM_INVALID, SM_VALID
    sender, frames = _sensor_sequence()
    monitor = RxMonitor(Codebook(DB, "TCU"), "TCU")
    state = monitor.state("BENCH_SENSORS")
    for k in range(3):
        assert monitor.process(_frame(sender.frame_id, frames[k]), 5e-4 * k) is not None
    assert state.valid and state.sm.state == SM_VALID
    t = 1e-3
    for _ in range(20):
        t += 1e-4
        assert monitor.process(_frame(sender.frame_id, frames[2]), t) is None
        if state.sm.state == SM_INVALID:
            break
    assert state.sm.state == SM_INVALID and state.fresh and not state.valid


def test_a_codebook_without_a_database_gives_empty_senders():
    """A codebook stand-in without ``db`` (only node, rx, rx_for: what RxMonitor needs to
    supervise) works; the receive-gap report then names no sender ("")."""
    real = Codebook(DB, "TCU")

    class Bare:
        node = "TCU"
        rx = real.rx

        def rx_for(self, node):
            return real.rx_for(node)

    sender, frames = _sensor_sequence()
    monitor = RxMonitor(Bare())
    assert [s.name for s in monitor.states] == RX_NAMES
    assert monitor.process(_frame(sender.frame_id, frames[0]), 0.0) is not None
    assert monitor.process(_frame(sender.frame_id, frames[1]), 0.01) is not None
    gaps = monitor.gap_summary()["gaps"]
    assert len(gaps) == 1 and gaps[0][2] == "BENCH_SENSORS" and gaps[0][3] == ""


def test_lost_frames_add_up_in_the_monitor_total():
    """Two counter jumps of BENCH_DRIVER_REQUEST (0 -> 3: 2 lost, 3 -> 7: 3 lost) add 5 lost
    frames to the state and to the monitor's total."""
    sender = Codebook(DB, "BENCH")["BENCH_DRIVER_REQUEST"]
    frames = [bytes(sender.encode().data) for _ in range(15)]
    monitor = RxMonitor(Codebook(DB, "TCU"), "TCU")
    state = monitor.state("BENCH_DRIVER_REQUEST")
    for n, k in enumerate([0, 3, 7]):
        assert monitor.process(_frame(sender.frame_id, frames[k]), 1e-3 * n) is not None
    assert state.lost == 5 and monitor.lost == 5
