"""The AUTOSAR E2E state machine E2E_SM (brdct_common.e2e_state_machine) and its use in the
receive supervision: transitions, tolerance of sporadic errors per the DBC configuration,
persistent loss still timing out, a sender restart resynchronising, and frames failing E2E
never reaching the codec's values."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import can
import pytest
from hypothesis import given, settings, strategies as st

from brdct_common.codec import Codebook
from brdct_common.dbc import e2e_config, load_database
from brdct_common.e2e_state_machine import (E2EStateMachine, P_ERROR, P_NONEWDATA, P_NOTAVAILABLE,
                                            P_OK, P_REPEATED, P_WRONGSEQUENCE, SM_INIT, SM_INVALID,
                                            SM_NODATA, SM_VALID)
from brdct_common.rx_monitor import RxMonitor

DB = load_database()
STATUSES = (P_OK, P_REPEATED, P_WRONGSEQUENCE, P_ERROR, P_NOTAVAILABLE, P_NONEWDATA)


@dataclass(frozen=True)
class Cfg:
    window_size: int
    min_ok_state_init: int
    max_error_state_init: int
    min_ok_state_valid: int
    max_error_state_valid: int
    min_ok_state_invalid: int
    max_error_state_invalid: int


def _reference(cfg, statuses):
    """E2E_SMCheck restated literally: NODATA leaves on a status that is neither ERROR nor
    NONEWDATA without recording it; otherwise record in a window of the last window_size
    statuses and compare OK/ERROR counts with the state's limits."""
    window = deque([P_NOTAVAILABLE] * cfg.window_size, maxlen=cfg.window_size)
    state = SM_NODATA
    out = []
    for s in statuses:
        if state == SM_NODATA:
            if s not in (P_ERROR, P_NONEWDATA):
                state = SM_INIT
        else:
            window.append(s)
            ok, err = window.count(P_OK), window.count(P_ERROR)
            if state == SM_INIT:
                if err <= cfg.max_error_state_init and ok >= cfg.min_ok_state_init:
                    state = SM_VALID
                elif err > cfg.max_error_state_init:
                    state = SM_INVALID
            elif state == SM_VALID:
                if not (err <= cfg.max_error_state_valid and ok >= cfg.min_ok_state_valid):
                    state = SM_INVALID
            elif err <= cfg.max_error_state_invalid and ok >= cfg.min_ok_state_invalid:
                state = SM_VALID
        out.append(state)
    return out


@st.composite
def configs(draw):
    w = draw(st.integers(1, 12))
    valid = draw(st.integers(1, w))
    init = draw(st.integers(valid, w))
    invalid = draw(st.integers(init, w))
    return Cfg(w, init, draw(st.integers(0, w)), valid, draw(st.integers(0, w)), invalid,
               draw(st.integers(0, w)))


@settings(max_examples=300, deadline=None)
@given(configs(), st.lists(st.sampled_from(STATUSES), max_size=80))
def test_state_machine_matches_the_literal_transition_table(cfg, statuses):
    """For random configurations and status sequences every state equals the literal
    restatement; OkCount/ErrorCount equal the counts over the window."""
    sm = E2EStateMachine(cfg)
    expected = _reference(cfg, statuses)
    for s, want in zip(statuses, expected):
        assert sm.check(s) == want
        assert sm.ok_count == sm.window.count(P_OK) and sm.error_count == sm.window.count(P_ERROR)
    sm.reset()
    assert sm.state == SM_NODATA and sm.window == [P_NOTAVAILABLE] * cfg.window_size


def test_transitions_with_the_dbc_defaults():
    """DBC default E2E_SM (window 8, MinOkStateInit 1, MaxErrorStateInit 4, MinOkStateValid 1,
    MaxErrorStateValid 4, MinOkStateInvalid 4, MaxErrorStateInvalid 1): NODATA ignores ERROR and
    NONEWDATA; INIT -> VALID on the first OK; VALID survives 4 errors in 8 and falls to INVALID
    at the 5th; INVALID needs 4 OK and at most 1 error in the window to return."""
    cfg = e2e_config(DB.get_message_by_name("BENCH_SENSORS"))
    assert (cfg.window_size, cfg.min_ok_state_init, cfg.max_error_state_init, cfg.min_ok_state_valid,
            cfg.max_error_state_valid, cfg.min_ok_state_invalid, cfg.max_error_state_invalid) == \
        (8, 1, 4, 1, 4, 4, 1)
    sm = E2EStateMachine(cfg)
    assert [sm.check(s) for s in (P_ERROR, P_NONEWDATA)] == [SM_NODATA, SM_NODATA]
    assert sm.check(P_WRONGSEQUENCE) == SM_INIT          # any non-error status leaves NODATA
    assert sm.check(P_REPEATED) == SM_INIT               # no OK yet
    assert sm.check(P_OK) == SM_VALID
    assert [sm.check(s) for s in (P_ERROR, P_OK) * 3 + (P_ERROR,)] == [SM_VALID] * 7   # 4 errors
    assert sm.check(P_ERROR) == SM_INVALID                # 5th error in the window
    states = [sm.check(P_OK) for _ in range(8)]
    # errors leave the window as OKs enter it: VALID once >= 4 OK and <= 1 error remain
    assert states.index(SM_VALID) == 6 and set(states[:6]) == {SM_INVALID}   # 7th OK: 1 error left


def _feed(monitor, codec_tx, k, now, corrupt=False):
    data = bytearray(codec_tx.encode().data)
    if corrupt:
        data[-1] ^= 0x01
    msg = can.Message(arbitration_id=codec_tx.frame_id, data=data, is_fd=True, is_extended_id=False,
                      dlc=len(data))
    return monitor.process(msg, now)


@pytest.mark.parametrize("name", ["BENCH_SENSORS", "BENCH_DRIVER_REQUEST"])
def test_sender_restart_resynchronises(name):
    """A sender restarting its counter (… 3, 4, then 0, 1, 2 …): the restart frame is
    WRONGSEQUENCE for the profile check (not counted as an error by the E2E_SM) and, as its
    counter is the senders' initial 0, accepted as the start of the new sequence; no valid
    frame is lost, the message never goes stale and its E2E_SM stays VALID.  The previous
    supervision dropped 0..3 as 'behind' and went stale."""
    tx = Codebook(DB, "BENCH")[name]
    monitor = RxMonitor(Codebook(DB, "TCU"), "TCU")
    state = monitor.state(name)
    period = tx.cycle_s
    now = 0.0
    for k in range(5):                                   # counters 0..4
        assert _feed(monitor, tx, k, now) is not None
        now += period
    tx.tx_counter = -1                                   # sender restart: next counter 0
    results = []
    for k in range(30):
        results.append(_feed(monitor, tx, k, now) is not None)
        monitor.check_timeouts(now)
        assert state.valid, k
        assert state.sm.state == SM_VALID
        now += period
    assert results == [True] * 30
    assert (state.out_of_order, state.stale, state.lost, state.repeated) == (0, 0, 0, 0)
    assert state.accepted == 35


def test_sporadic_corruption_is_tolerated_persistent_is_not():
    """Every 2nd BENCH_SENSORS frame corrupted (the bus_corrupt fault row): 4 errors in the
    window of 8, the message stays valid and no corrupted frame is decoded.  2 of 3 corrupted
    take the E2E_SM to INVALID (message invalid) although good frames still arrive within the
    timeout; clean frames bring it back (MinOkStateInvalid 4, MaxErrorStateInvalid 1).  A
    corruption of every frame is a timeout (1.5 ms) before 5 errors fill the window."""
    tx = Codebook(DB, "BENCH")["BENCH_SENSORS"]
    rx_codebook = Codebook(DB, "TCU")
    monitor = RxMonitor(rx_codebook, "TCU")
    state = monitor.state("BENCH_SENSORS")
    i_speed = tx.index("PS_Speed")
    now = 0.0
    for k in range(200):
        tx.values[i_speed] = float(k % 100)
        got = _feed(monitor, tx, k, now, corrupt=k % 2 == 1 and k > 2)
        monitor.check_timeouts(now)
        if k > 2:
            assert state.valid, k
            # never the corrupted frame's value: the last good (even) k
            assert rx_codebook["BENCH_SENSORS"].values[i_speed] == pytest.approx(float((k - k % 2) % 100))
            assert (got is None) == (k % 2 == 1)
        now += 5e-4
    assert state.crc_error == 99 and state.lost == 98   # odd k 3..199; the last has no successor yet
    # 2 of every 3 frames corrupted, good ones every 0.75 ms (well inside the timeout): 5-6
    # errors in the window exceed MaxErrorStateValid 4 -> INVALID although data keeps coming
    states = []
    for k in range(30):
        _feed(monitor, tx, k, now, corrupt=k % 3 != 0)
        monitor.check_timeouts(now)
        states.append(state.sm.state)
        now += 2.5e-4
    assert state.stale == 0 and state.sm.state == SM_INVALID and not state.valid
    assert states.index(SM_INVALID) < 8
    # clean frames again: VALID once >= 4 OK and <= 1 error are in the window
    for k in range(8):
        _feed(monitor, tx, k, now)
        now += 2.5e-4
    assert state.valid and state.sm.state == SM_VALID


def test_persistent_loss_times_out_within_the_dbc_timeout():
    """No BENCH_SENSORS frame after the last one: the message is valid up to 1.5 ms after it
    and invalid (one stale event) right after: the timeout the fault table (bus_cut row)
    relies on is unchanged by the E2E_SM (which sees no frame and keeps its state)."""
    tx = Codebook(DB, "BENCH")["BENCH_SENSORS"]
    monitor = RxMonitor(Codebook(DB, "TCU"), "TCU")
    state = monitor.state("BENCH_SENSORS")
    for k in range(10):
        _feed(monitor, tx, k, k * 5e-4)
    last = 9 * 5e-4
    monitor.check_timeouts(last + 1.5e-3)
    assert state.valid
    monitor.check_timeouts(last + 1.5e-3 + 1e-6)
    assert not state.valid and state.stale == 1 and state.sm.state == SM_VALID


def test_diag_reports_the_worst_state():
    """RxMonitor.worst_e2e_state (TCU_DIAG.RxE2EState): NODATA before any frame; INVALID as
    soon as one message's E2E_SM is INVALID."""
    tx = Codebook(DB, "BENCH")
    monitor = RxMonitor(Codebook(DB, "TCU"), "TCU")
    assert monitor.worst_e2e_state() == SM_NODATA
    now = 0.0
    for name in ("BENCH_SENSORS", "BENCH_DRIVER_REQUEST", "BENCH_SCENARIO_CTRL", "BENCH_STATUS"):
        for k in range(3):
            _feed(monitor, tx[name], k, now)
            now += 1e-4
    assert monitor.worst_e2e_state() == SM_VALID
    for k in range(5):
        _feed(monitor, tx["BENCH_STATUS"], k, now, corrupt=True)
    assert monitor.worst_e2e_state() == SM_INVALID


@settings(max_examples=100, deadline=None)
@given(configs(), st.lists(st.sampled_from(STATUSES), max_size=60))
def test_transition_counter_counts_every_state_change(cfg, statuses):
    """E2EStateMachine.transitions (the diagnostic count of state changes) starts at 0 and is
    the number of times the literal E2E_SMCheck changes state (a flapping link shows as a
    count growing faster than its errors)."""
    sm = E2EStateMachine(cfg)
    assert sm.transitions == 0
    expected = _reference(cfg, statuses)
    changes = sum(1 for a, b in zip([SM_NODATA] + expected, expected) if a != b)
    for s in statuses:
        sm.check(s)
    assert sm.transitions == changes


def test_a_window_size_below_one_is_refused_with_the_value():
    """A DBC E2E configuration with window size 0 cannot hold a status: refused at construction
    with a message naming the E2E_SM window and the bad value (not a bare ValueError)."""
    cfg = Cfg(0, 1, 0, 1, 0, 1, 0)
    with pytest.raises(ValueError, match=r"E2E_SM window size 0 must be >= 1"):
        E2EStateMachine(cfg)
