"""Receive supervision (RxMonitor): frame classification and E2E_SM validity against a
reference model (CRC by the independent autosar-e2e package), timeouts/validity, and
allocation-free processing."""

from __future__ import annotations

import gc
import math
import sys
from collections import Counter, deque

import can
import pytest
import e2e.p05
import e2e.p11
from hypothesis import given, settings, strategies as st

from brdct_common.codec import Codebook
from brdct_common.dbc import e2e_config, load_database, message_timing
from brdct_common.e2e_state_machine import SM_INIT, SM_STATE_NAMES, SM_VALID
from brdct_common.rx_monitor import COUNTER_NAMES, RxMonitor

DB = load_database()
RX_NAMES = ["LOCKSTEP_PLANT_TICK", "BENCH_SENSORS", "BENCH_DRIVER_REQUEST",
            "BENCH_SCENARIO_CTRL", "BENCH_STATUS", "UDS_REQ_TCU"]
DISCARDS = ("unknown_id", "bad_length", "crc_error", "out_of_range", "repeated", "out_of_order")


def _frame(frame_id, data, extended=False):
    return can.Message(arbitration_id=frame_id, data=bytes(data), is_fd=True,
                       is_extended_id=extended, dlc=len(data))


def _their_seal(message, data):
    """CRC of ``data`` written by autosar-e2e's protect (counter left as it is)."""
    cfg = e2e_config(message)
    if cfg is None or len(data) != message.length:
        return
    if cfg.profile == "Profile11":
        e2e.p11.e2e_p11_protect(data, cfg.data_id, increment_counter=False)
    else:
        e2e.p05.e2e_p05_protect(data, cfg.data_id, increment_counter=False)


def _their_crc_ok(message, data):
    """autosar-e2e recomputes the CRC on a copy; True if it equals the received one."""
    copy = bytearray(data)
    _their_seal(message, copy)
    return copy == bytearray(data)


class ReferenceModel:
    """Straightforward restatement of the supervision rules (docs/can_contract.md and the
    AUTOSAR E2E_SM table of brdct_common.e2e_state_machine), using autosar-e2e for the CRC,
    cantools for raw decoding and a deque window recounted every step: independent of the
    codec/RxMonitor/E2EStateMachine code."""

    def __init__(self, db, node):
        self.msgs = {m.frame_id: m for m in db.messages
                     if any(node in s.receivers for s in m.signals)}
        self.timing = {i: message_timing(m) for i, m in self.msgs.items()}
        self.cfg = {i: e2e_config(m) for i, m in self.msgs.items()}
        self.mod = {i: (15 if c.profile == "Profile11" else 256) if c else 1 for i, c in self.cfg.items()}
        self.fresh = {i: False for i in self.msgs}
        self.valid = {i: False for i in self.msgs}
        self.last_rx = {i: -math.inf for i in self.msgs}
        self.counter = {}
        self.accepted_counter = {}
        self.sm = {}
        self.window = {}
        for i in self.msgs:
            self._init_check(i)
        self.per = {i: Counter() for i in self.msgs}
        self.total = Counter()

    def _init_check(self, i):
        self.counter[i] = self.mod[i] - 1
        self.accepted_counter.pop(i, None)
        self.sm[i] = "NODATA"
        if self.cfg[i]:
            self.window[i] = deque(["NOTAVAILABLE"] * self.cfg[i].window_size, maxlen=self.cfg[i].window_size)

    def _sm(self, i, status):
        c = self.cfg[i]
        if self.sm[i] == "NODATA":
            if status not in ("ERROR", "NONEWDATA"):
                self.sm[i] = "INIT"
        else:
            self.window[i].append(status)
            ok = list(self.window[i]).count("OK")
            err = list(self.window[i]).count("ERROR")
            if self.sm[i] == "INIT":
                if err <= c.max_error_state_init and ok >= c.min_ok_state_init:
                    self.sm[i] = "VALID"
                elif err > c.max_error_state_init:
                    self.sm[i] = "INVALID"
            elif self.sm[i] == "VALID":
                if not (err <= c.max_error_state_valid and ok >= c.min_ok_state_valid):
                    self.sm[i] = "INVALID"
            elif err <= c.max_error_state_invalid and ok >= c.min_ok_state_invalid:
                self.sm[i] = "VALID"
        self.valid[i] = self.fresh[i] and self.sm[i] in ("VALID", "INIT")

    def _count(self, frame_id, what, n=1):
        self.total[what] += n
        if frame_id is not None:
            self.per[frame_id][what] += n

    def _expire(self, i, now):
        if self.fresh[i] and now - self.last_rx[i] > self.timing[i].timeout_s:
            self.fresh[i] = self.valid[i] = False
            self.accepted_counter.pop(i, None)      # next frame: synchronisation frame
            self._count(i, "stale")

    def process(self, frame_id, data, extended, now):
        """Return 'accepted' or the name of the discard counter, updating the model."""
        if extended or frame_id not in self.msgs:
            self._count(None, "unknown_id")
            return "unknown_id"
        self._expire(frame_id, now)
        m, t = self.msgs[frame_id], self.timing[frame_id]
        verdict = None
        if len(data) != m.length:
            verdict = "bad_length"
        elif t.e2e and not _their_crc_ok(m, data):
            verdict = "crc_error"
        if verdict is not None:
            if t.e2e:
                self._sm(frame_id, "ERROR")
            self._count(frame_id, verdict)
            return verdict
        raw = m.decode(bytes(data), decode_choices=False, scaling=False)
        for s in m.signals:
            phys = raw[s.name] * s.scale + s.offset
            if phys < s.minimum - 1e-6 * s.scale or phys > s.maximum + 1e-6 * s.scale:
                self._count(frame_id, "out_of_range")
                return "out_of_range"
        if t.e2e:
            c = raw["Counter"]
            mod = self.mod[frame_id]
            delta = (c - self.counter[frame_id]) % mod
            self.counter[frame_id] = c
            if self.sm[frame_id] == "NODATA":
                status = "OK"
            elif delta == 0:
                status = "REPEATED"
            elif delta <= self.cfg[frame_id].max_delta_counter:
                status = "OK"
            else:
                status = "WRONGSEQUENCE"
            acc = self.accepted_counter.get(frame_id)
            if acc is None:
                newer = True
                ahead = 1
            else:
                ahead = (c - acc) % mod
                newer = 1 <= ahead <= self.cfg[frame_id].max_delta_counter
                if not newer and status == "WRONGSEQUENCE" and c == 0:   # sender restart
                    newer, ahead = True, 1
            if status != "REPEATED" and newer:
                self.fresh[frame_id] = True
                self.last_rx[frame_id] = now
            self._sm(frame_id, status)
            if status == "REPEATED" or not newer:
                verdict = "repeated" if status == "REPEATED" or c == acc else "out_of_order"
                self._count(frame_id, verdict)
                return verdict
            if ahead > 1:
                self._count(frame_id, "lost", ahead - 1)
            self.accepted_counter[frame_id] = c
        else:
            self.fresh[frame_id] = self.valid[frame_id] = True
            self.last_rx[frame_id] = now
        self._count(frame_id, "accepted")
        return "accepted"

    def check_timeouts(self, now):
        for i in self.msgs:
            self._expire(i, now)
        return sum(1 for v in self.valid.values() if not v)


KNOWN_IDS = [m.frame_id for m in DB.messages]
OTHER_IDS = [0x000, 0x001, 0x111, 0x7FF]

event = st.one_of(
    st.tuples(st.just("good"), st.sampled_from(RX_NAMES), st.floats(0, 1e-3)),
    st.tuples(st.just("dup"), st.sampled_from(RX_NAMES)),
    st.tuples(st.just("old"), st.sampled_from(RX_NAMES), st.integers(1, 20)),
    st.tuples(st.just("skip"), st.sampled_from(RX_NAMES), st.integers(1, 16)),
    st.tuples(st.just("badcrc"), st.sampled_from(RX_NAMES), st.integers(1, 255)),
    st.tuples(st.just("random"), st.sampled_from(KNOWN_IDS + OTHER_IDS),
              st.one_of(st.sampled_from(sorted({m.length for m in DB.messages})),
                        st.integers(0, 64)).flatmap(lambda n: st.binary(min_size=n, max_size=n)),
              st.booleans(), st.booleans()),
    st.tuples(st.just("poke"), st.sampled_from(RX_NAMES), st.integers(1, 47), st.integers(0, 255)),
    st.tuples(st.just("poke"), st.sampled_from(RX_NAMES), st.just(1), st.just(0x0F)),  # P11 counter 15
    st.tuples(st.just("poke"), st.sampled_from(RX_NAMES), st.just(2), st.integers(0, 255)),  # P05 counter
    st.tuples(st.just("poke"), st.sampled_from(RX_NAMES), st.sampled_from([5, 21, 37]),
              st.just(0x7F)),  # high byte of a 16-bit signal -> beyond its DBC range
    st.tuples(st.just("burst"), st.sampled_from(RX_NAMES), st.integers(2, 6)),
    st.tuples(st.just("gap"), st.floats(0, 0.05)),
    st.tuples(st.just("check"), st.floats(0, 2e-3)),
)


@settings(max_examples=120, deadline=None)
@given(st.lists(event, min_size=5, max_size=100))
def test_random_traffic_matches_reference_model(events):
    """Random ids (incl. unknown and extended), lengths 0..64, random payloads, bursts,
    duplicates, replays, skipped counters, wrong CRCs and time gaps: every frame lands in
    exactly the counter the reference model predicts, 'lost' and 'stale' agree, validity
    (fresh and E2E_SM VALID) and the E2E_SM state agree after every step, and accepted frames
    publish cantools' decoded values."""
    sender = Codebook(DB, "BENCH")
    monitor = RxMonitor(Codebook(DB, "TCU"), "TCU")
    model = ReferenceModel(DB, "TCU")
    history = {name: [] for name in RX_NAMES}
    now = 0.0
    frames = 0

    def fresh(name):
        data = bytes(sender[name].encode().data)
        history[name].append(data)
        return data

    def feed(frame_id, data, extended=False):
        nonlocal frames
        frames += 1
        msg = _frame(frame_id, data, extended)
        got = monitor.process(msg, now)
        verdict = model.process(frame_id, bytes(data), extended, now)
        assert (got is not None) == (verdict == "accepted"), verdict
        if got is not None:
            expected = DB.get_message_by_frame_id(frame_id).decode(bytes(data), decode_choices=False)
            assert got.values == pytest.approx([expected[s] for s in got.signal_names], abs=1e-9)

    for ev in events:
        kind = ev[0]
        if kind == "good":
            now += ev[2]
            feed(sender[ev[1]].frame_id, fresh(ev[1]))
        elif kind == "dup" and history[ev[1]]:
            feed(sender[ev[1]].frame_id, history[ev[1]][-1])
        elif kind == "old" and len(history[ev[1]]) > ev[2]:
            feed(sender[ev[1]].frame_id, history[ev[1]][-1 - ev[2]])
        elif kind == "skip":
            for _ in range(ev[2]):
                fresh(ev[1])
        elif kind == "badcrc":
            data = bytearray(fresh(ev[1]))
            data[0] ^= ev[2]
            feed(sender[ev[1]].frame_id, data)
        elif kind == "random":
            _, frame_id, payload, fix_crc, extended = ev
            data = bytearray(payload)
            if fix_crc and frame_id in KNOWN_IDS:
                _their_seal(DB.get_message_by_frame_id(frame_id), data)
            feed(frame_id, data, extended and frame_id in KNOWN_IDS)
        elif kind == "poke":
            # a fresh frame with one byte overwritten and a valid CRC: out-of-range signals,
            # counter 15 or counter jumps
            data = bytearray(fresh(ev[1]))
            if ev[2] < len(data):
                data[ev[2]] = ev[3]
            _their_seal(DB.get_message_by_name(ev[1]), data)
            feed(sender[ev[1]].frame_id, data)
        elif kind == "burst":
            for _ in range(ev[2]):
                feed(sender[ev[1]].frame_id, fresh(ev[1]))
        elif kind == "gap":
            now += ev[1]
        elif kind == "check":
            now += ev[1]
            assert monitor.check_timeouts(now) == model.check_timeouts(now)
        for state in monitor.states:
            assert state.valid == model.valid[state.codec.frame_id], state.name
            if state.sm is not None:
                assert SM_STATE_NAMES[state.sm.state] == model.sm[state.codec.frame_id], state.name

    for state in monitor.states:
        per = model.per[state.codec.frame_id]
        for name in COUNTER_NAMES + ("accepted",):
            assert getattr(state, name) == per[name], (state.name, name)
    for name in COUNTER_NAMES + ("accepted", "unknown_id"):
        assert getattr(monitor, name) == model.total[name], name
    assert monitor.accepted + sum(getattr(monitor, n) for n in DISCARDS) == frames


def _sensor_sequence():
    sender = Codebook(DB, "BENCH")["BENCH_SENSORS"]
    return sender, [bytes(sender.encode().data) for _ in range(30)]


def test_validity_timeout_and_recovery():
    """BENCH_SENSORS (Profile 5) is invalid before its first frame; the first frame takes its
    E2E_SM from NODATA to INIT (usable: INIT + OK), the second to VALID; it stays valid while
    frames arrive every 0.5 ms, is invalid (one stale event) once more than 1.5 ms pass, and
    the next frame (any counter) is the synchronisation frame: valid again at once, no lost
    frames counted; the E2E_SM kept its history through the timeout."""
    sender, frames = _sensor_sequence()
    monitor = RxMonitor(Codebook(DB, "TCU"), "TCU")
    i = monitor.index("BENCH_SENSORS")
    sensors_only = [i]
    state = monitor.states[i]
    assert not state.valid and not monitor.all_valid(sensors_only)
    assert monitor.check_timeouts(0.0) == len(monitor.states)
    assert monitor.process(_frame(sender.frame_id, frames[0]), 0.0) is not None
    assert state.sm.state == SM_INIT and state.valid
    for k in range(1, 5):
        assert monitor.process(_frame(sender.frame_id, frames[k]), k * 5e-4) is not None
    assert state.sm.state == SM_VALID and monitor.all_valid(sensors_only)
    assert monitor.check_timeouts(4 * 5e-4 + 1.5e-3) == len(monitor.states) - 1  # exactly 1.5 ms
    assert state.valid and state.stale == 0
    assert monitor.check_timeouts(4 * 5e-4 + 1.6e-3) == len(monitor.states)
    assert not state.valid and state.stale == 1 and monitor.stale == 1
    monitor.check_timeouts(0.1)
    assert state.stale == 1  # one event per timeout, not per check
    assert monitor.process(_frame(sender.frame_id, frames[20]), 0.1) is not None
    assert state.valid and state.lost == 0 and monitor.all_valid(sensors_only)
    assert state.sm.state == SM_VALID and state.out_of_order == 0


def test_counter_gap_repeat_and_out_of_order():
    """Counter 0,1,4 adds 2 lost (frame accepted); repeating 4 is discarded as REPEATED;
    counter 2 (2 behind: WRONGSEQUENCE) is discarded as out_of_order; 3 after it is in
    sequence for the profile check (OK) but older than the committed 4: discarded as
    out_of_order, never overwriting newer data; 5 is accepted without lost frames."""
    sender, frames = _sensor_sequence()
    monitor = RxMonitor(Codebook(DB, "TCU"), "TCU")
    state = monitor.state("BENCH_SENSORS")
    accepted = [monitor.process(_frame(sender.frame_id, frames[k]), 1e-4 * n) is not None
                for n, k in enumerate([0, 1, 4, 4, 2, 3, 5])]
    assert accepted == [True, True, True, False, False, False, True]
    assert (state.lost, state.repeated, state.out_of_order, state.accepted) == (2, 1, 2, 4)
    assert state.valid
    assert monitor.process(_frame(0x100, bytes(16)), 1e-3) is None  # TCU's own frame id
    assert monitor.unknown_id == 1 and state.accepted == 4
    no_lockstep = RxMonitor(Codebook(DB, "TCU"), "TCU", include_lockstep=False)
    assert [s.name for s in no_lockstep.states] == RX_NAMES[1:]
    # never received yet: the four bench frames and the UDS request (whose frames the CanNode
    # hands to the diagnostic link, so it never becomes valid here)
    assert no_lockstep.check_timeouts(0.0) == 5


def test_counter_window_boundaries():
    """Profile 11 (BENCH_DRIVER_REQUEST, MaxDeltaCounter 7): a jump of 7 counter steps is OK
    with 6 lost frames; a jump of 8 (mod 15) is WRONGSEQUENCE and discarded; wrap-around
    14 -> 0 is a normal step."""
    sender = Codebook(DB, "BENCH")["BENCH_DRIVER_REQUEST"]
    frames = [bytes(sender.encode().data) for _ in range(30)]   # counters 0..14, 0..14
    monitor = RxMonitor(Codebook(DB, "TCU"), "TCU")
    state = monitor.state("BENCH_DRIVER_REQUEST")
    ok = [monitor.process(_frame(sender.frame_id, frames[k]), 1e-3 * n) is not None
          for n, k in enumerate([1, 8, 16, 13, 14, 15, 16])]
    # 1 sync; 1 -> 8: +7 OK (6 lost); 8 -> 1: +8 WRONGSEQUENCE (discarded, the check's new
    # reference); 13: WRONGSEQUENCE for the check (1 -> 13 is +12) but 5 ahead of the
    # committed 8: newer data, accepted with 4 lost; 14: +1; 14 -> 0: wrap, +1; 0 -> 1: +1
    assert ok == [True, True, False, True, True, True, True]
    assert (state.lost, state.out_of_order, state.accepted) == (10, 1, 6)
    assert state.valid


def test_process_allocation_free():
    """10,000+ frames (good sensor/tick/driver frames, duplicates, CRC errors, unknown ids,
    bad lengths) through process(), check_timeouts() and all_valid() leave no allocated
    blocks behind and trigger no garbage collection; the counters match the mix."""
    bench = Codebook(DB, "BENCH")
    monitor = RxMonitor(Codebook(DB, "TCU"), "TCU")
    cycle = []
    for k in range(3840):  # lcm(15, 256): both counters' periods, the sequence repeats seamlessly
        sensors = bench["BENCH_SENSORS"].encode()
        cycle.append(_frame(sensors.arbitration_id, sensors.data))
        driver = bench["BENCH_DRIVER_REQUEST"].encode()
        cycle.append(_frame(driver.arbitration_id, driver.data))
        tick = bench["LOCKSTEP_PLANT_TICK"]
        tick.values[0] = float(k)
        cycle.append(_frame(0x10, tick.encode().data))
        if k % 15 == 3:
            cycle.append(_frame(sensors.arbitration_id, sensors.data))  # duplicate
        if k % 15 == 7:
            bad = bytearray(sensors.data)
            bad[0] ^= 1
            cycle.append(_frame(sensors.arbitration_id, bad))
            cycle.append(_frame(0x7FF, bytes(8)))
            cycle.append(_frame(driver.arbitration_id, bytes(12)))
    indices = [monitor.index("BENCH_SENSORS"), monitor.index("LOCKSTEP_PLANT_TICK")]
    n_cycle = len(cycle)
    step = [0, 0.0]
    process = monitor.process

    def one_frame():
        k = step[0]
        msg = cycle[k]
        k += 1
        if k == n_cycle:
            k = 0
        step[0] = k
        now = step[1] + 1e-4
        step[1] = now
        process(msg, now)
        monitor.check_timeouts(now)
        monitor.all_valid(indices)

    collections = []

    def on_gc(phase, info):
        collections.append(phase)

    gc.collect()
    # Warm-up of two cycles: every counter passes 256 first, so that the measurement does not
    # see the one-off allocation of an int leaving CPython's small-int cache (one block per
    # counter, bounded, not a per-frame allocation).
    for _ in range(2 * n_cycle):
        one_frame()
    gc.callbacks.append(on_gc)
    try:
        loop = range(n_cycle)
        before = sys.getallocatedblocks()
        for _ in loop:
            one_frame()
        after = sys.getallocatedblocks()
    finally:
        gc.callbacks.remove(on_gc)
    assert n_cycle >= 10_000
    assert after - before <= 2, f"{after - before} blocks leaked"
    assert collections == []
    events = 3 * 256    # per event kind: 256 per cycle, 3 cycles
    assert monitor.repeated == events and monitor.crc_error == events
    assert monitor.unknown_id == events and monitor.bad_length == events
    assert monitor.lost == 0 and monitor.out_of_order == 0 and monitor.stale == 0
    assert monitor.accepted == 3 * 3 * 3840
    assert monitor.all_valid(indices)


def _uds_request_frame():
    """A UDS request as the tester sends it (ISO-TP single frame, TesterPresent), padded to the
    DBC length of UDS_REQ_TCU: a message without E2E, supervised by its 1 s timeout only."""
    msg = DB.get_message_by_name("UDS_REQ_TCU")
    data = bytes([0x02, 0x3E, 0x00]) + bytes(msg.length - 3)
    return _frame(msg.frame_id, data)


def test_receive_gaps_are_logged_with_message_and_sender():
    """A gap longer than the message's timeout is logged once, with the message and its DBC
    sender, for an E2E message (BENCH_SENSORS, 1.5 ms) and for a message without E2E
    (UDS_REQ_TCU from TESTER, 1 s); gaps within the timeout are not. The state's E2E_SM state
    is the SM's own for E2E messages; a message without E2E reads NODATA until its first frame,
    VALID after it."""
    from brdct_common.e2e_state_machine import SM_NODATA
    sender, frames = _sensor_sequence()
    monitor = RxMonitor(Codebook(DB, "TCU"), "TCU")
    uds = monitor.state("UDS_REQ_TCU")
    assert uds.sm is None and uds.sm_state == SM_NODATA
    sensors = monitor.state("BENCH_SENSORS")
    assert sensors.sm_state == sensors.sm.state
    t = 0.0
    for k in range(3):
        assert monitor.process(_frame(sender.frame_id, frames[k]), t) is not None
        t += 5e-4
    t += 0.010                                  # 10.5 ms after the last sensor frame
    assert monitor.process(_frame(sender.frame_id, frames[3]), t) is not None
    assert monitor.process(_uds_request_frame(), 0.0) is not None
    assert uds.sm_state == SM_VALID and uds.valid
    assert monitor.process(_uds_request_frame(), 0.5) is not None     # within its 1 s
    assert monitor.process(_uds_request_frame(), 3.0) is not None     # a 2.5 s gap
    summary = monitor.gap_summary()
    assert summary["count"] == 2 and summary["recorded"] == 2
    by_message = {g[2]: g for g in summary["gaps"]}
    assert set(by_message) == {"BENCH_SENSORS", "UDS_REQ_TCU"}
    assert by_message["BENCH_SENSORS"][3] == "BENCH" and by_message["UDS_REQ_TCU"][3] == "TESTER"
    assert by_message["BENCH_SENSORS"][1] == pytest.approx(0.0105, abs=1e-9)
    assert by_message["UDS_REQ_TCU"][1] == pytest.approx(2.5, abs=1e-9)
    assert "UDS_REQ_TCU" in repr(uds) and "accepted=3" in repr(uds)
    assert "sm=" in repr(sensors) and "sm=" not in repr(uds)


def test_unknown_message_name_and_a_frame_without_data():
    """Asking for a message the node does not receive names the ones it does; a frame whose
    data is missing altogether (None, a driver that delivered no payload) is a bad length, and
    for an E2E message an ERROR for its E2E_SM, never a decoded frame."""
    monitor = RxMonitor(Codebook(DB, "TCU"), "TCU")
    with pytest.raises(KeyError, match="does not receive 'TCU_STATUS'.*BENCH_SENSORS"):
        monitor.index("TCU_STATUS")
    sensors_id = DB.get_message_by_name("BENCH_SENSORS").frame_id
    empty = can.Message(arbitration_id=sensors_id, is_fd=True, is_extended_id=False)
    empty.data = None
    assert monitor.process(empty, 0.0) is None
    state = monitor.state("BENCH_SENSORS")
    assert state.bad_length == 1 and monitor.bad_length == 1 and state.accepted == 0
    assert state.last_status != -1 and not state.valid


def test_worst_e2e_state_over_the_messages():
    """TCU_DIAG.RxE2EState reports the worst E2E_SM state: NODATA before any frame, still
    NODATA while one E2E message has never come, VALID once every E2E message has come in
    sequence, and INVALID as soon as one message's E2E_SM has seen nothing but CRC errors."""
    from brdct_common.e2e_state_machine import SM_INVALID, SM_NODATA
    bench = Codebook(DB, "BENCH")
    monitor = RxMonitor(Codebook(DB, "TCU"), "TCU")
    assert monitor.worst_e2e_state() == SM_NODATA
    e2e_names = [s.name for s in monitor.states if s.sm is not None]
    assert e2e_names == ["BENCH_SENSORS", "BENCH_DRIVER_REQUEST", "BENCH_SCENARIO_CTRL", "BENCH_STATUS"]
    t = 0.0
    for rounds in range(6):
        for name in e2e_names[:-1] if rounds < 3 else e2e_names:
            codec = bench[name]
            assert monitor.process(_frame(codec.frame_id, bytes(codec.encode().data)), t) is not None
        t += 5e-4
        if rounds == 2:
            assert monitor.worst_e2e_state() == SM_NODATA     # BENCH_STATUS not yet received
    assert monitor.worst_e2e_state() == SM_VALID
    codec = bench["BENCH_SENSORS"]
    for _ in range(20):
        bad = bytearray(codec.encode().data)
        bad[-1] ^= 0xFF                                        # a payload byte the CRC covers
        monitor.process(_frame(codec.frame_id, bad), t)
        t += 5e-4
    assert monitor.state("BENCH_SENSORS").crc_error == 20
    assert monitor.worst_e2e_state() == SM_INVALID
