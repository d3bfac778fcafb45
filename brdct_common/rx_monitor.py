"""Receive supervision of one node's incoming CAN frames (AUTOSAR E2E check + E2E_SM, timeouts).

Every received frame goes through :meth:`RxMonitor.process`, which classifies it into exactly
one of the outcomes below.  For E2E messages the outcome is also the AUTOSAR profile check
status that is fed into the message's E2E state machine (:mod:`brdct_common.e2e_state_machine`,
configured per message by the DBC ``BrdctE2E*`` attributes):

========================  ============================================  =============  ========
counter                   condition                                      E2E status     frame
========================  ============================================  =============  ========
``unknown_id``            id not received by this node, or extended id   -              dropped
``bad_length``            payload length differs from the DBC length     ERROR          dropped
``crc_error``             E2E CRC mismatch (profile 11 / 5)               ERROR          dropped
``out_of_range``          a raw signal outside its DBC [min, max]         -              dropped
                          (e.g. a Profile 11 counter 15)
``repeated``              counter delta 0 (same counter as the last)      REPEATED       dropped
``out_of_order``          counter delta > BrdctE2EMaxDeltaCounter         WRONGSEQUENCE  dropped
                          (behind, or a jump too large to trust), or
                          not newer than the last committed frame      (any)          dropped
``lost``                  2..MaxDeltaCounter ahead of the last committed  OK             accepted
                          frame: adds the distance - 1
(accepted)                delta 1                                         OK             accepted
========================  ============================================  =============  ========

delta = (counter - last counter) mod the profile's counter modulus (15 for Profile 11, 256 for
Profile 5).  As the AUTOSAR profiles' check does, the last counter is updated by *every* frame
with a correct CRC, dropped ones included; the status goes into the E2E_SM.  Data freshness
is a second, separate condition: a frame is committed only if its counter is 1..MaxDeltaCounter
ahead of the last *committed* frame (lost += that distance - 1), so a delayed frame never
overwrites newer data even when it is in sequence with another delayed one (counted
``out_of_order``; ``repeated`` when it equals the committed counter).  A WRONGSEQUENCE frame
with counter 0 is a sender restart (the protect side starts at 0): committed, the new
sequence continues from it, no frame is lost.  The first frame after start or after a
timeout has nothing it could be out of order with: it is committed as the synchronisation
frame whatever its counter (not counted as lost); a timeout resets only that data-freshness
reference, the profile check state and the E2E_SM keep their history (AUTOSAR resets
neither on a reception timeout).

A message is **valid** (usable by the application) while its E2E_SM is VALID or INIT (see
:func:`_usable`; INIT lasts one frame with MinOkStateInit = 1, so a message is usable from
its first frame) and its last accepted frame is not older than ``timeout_s`` (DBC ``BrdctTimeoutUs``); ``stale`` counts the
timeout events.  A frame failing E2E is never decoded into the codec's values (validate
checks length and CRC before anything is published; commit happens only on acceptance).
Non-E2E (lockstep) frames skip counter/CRC/state machine; their timeout of 0 means "not
supervised" (never stale).

Receive gaps: an accepted frame that arrives more than its message's timeout after the previous
accepted one (a supervised message, timeout > 0, not its first frame) is logged in
``RxMonitor.gaps`` (:class:`brdct_common.realtime.GapLog`: message, length, host time), for
the attribution of input-timeout faults to the silence that caused them; :meth:`RxMonitor.gap_summary`
reports them with the message's name and sender.

Counters exist per message (on each :class:`RxState`) and in total (on the monitor).
Per-frame processing is allocation-free: plain int/float attributes on preallocated objects.
"""

from __future__ import annotations

from typing import Iterable

import can

from brdct_common.codec import (Codebook, MessageCodec, DECODE_OK, DECODE_BAD_LENGTH,
                                DECODE_CRC_ERROR)
from brdct_common.realtime import GapLog
from brdct_common.e2e_state_machine import (E2EStateMachine, P_ERROR, P_OK, P_REPEATED,
                                             P_WRONGSEQUENCE, SM_INIT, SM_NODATA, SM_SEVERITY, SM_VALID)

def _usable(sm_state: int) -> bool:
    """Data of a message whose E2E_SM is in ``sm_state`` may be used: VALID, or INIT (the
    AUTOSAR E2E transformer's E_SAFETY_INIT_OK: data present, the window not yet confirmed;
    with MinOkStateInit = 1 that is the first frame only)."""
    return sm_state == SM_VALID or sm_state == SM_INIT


COUNTER_NAMES = ("lost", "repeated", "out_of_order", "crc_error", "bad_length", "out_of_range",
                 "stale")


class _Counters:
    """The counters of COUNTER_NAMES, which RxState (per message) and RxMonitor (totals) set by
    setattr in a loop: declared once here for type checkers (no slots, no values of its own)."""

    __slots__ = ()
    lost: int
    repeated: int
    out_of_order: int
    crc_error: int
    bad_length: int
    out_of_range: int
    stale: int


class RxState(_Counters):
    """Supervision state of one received message.

    codec: its MessageCodec; index: position in RxMonitor.states; valid: fresh data usable;
    last_rx_s: time of the last accepted frame in s (-inf before); last_counter: alive counter
    of the last accepted frame (-1 before / after a timeout); accepted and the counters of
    :data:`COUNTER_NAMES` as plain ints.
    """

    __slots__ = ("codec", "index", "name", "timeout_s", "e2e", "valid", "fresh", "last_rx_s",
                 "last_counter", "accepted_counter", "counter_modulus", "max_delta_counter", "sm",
                 "last_status",
                 "accepted") + COUNTER_NAMES

    def __init__(self, codec: MessageCodec, index: int):
        self.codec = codec
        self.index = index
        self.name = codec.name
        self.timeout_s = codec.timeout_s
        self.e2e = codec.e2e
        self.valid = False
        #: last accepted frame within the timeout (valid = fresh and E2E_SM VALID)
        self.fresh = False
        self.last_rx_s = float("-inf")
        prof = codec.e2e_profile
        cfg = codec.e2e_config
        self.counter_modulus = prof.counter_modulus if prof is not None else 1
        self.max_delta_counter = cfg.max_delta_counter if cfg is not None else 0
        #: E2E_SM of the message (None for non-E2E messages)
        self.sm = E2EStateMachine(cfg) if cfg is not None else None
        #: profile check state (CheckInit: counter = modulus - 1, so counter 0 is delta 1)
        self.last_counter = self.counter_modulus - 1
        #: counter of the last accepted (committed) frame, -1 before / after a timeout
        self.accepted_counter = -1
        #: E2E profile check status of the last frame (P_* code, -1 before any)
        self.last_status = -1
        self.accepted = 0
        for name in COUNTER_NAMES:
            setattr(self, name, 0)

    @property
    def sm_state(self) -> int:
        """E2E_SM state (SM_* code); SM_VALID for non-E2E messages once received."""
        if self.sm is None:
            return SM_VALID if self.fresh else SM_NODATA
        return self.sm.state

    def __repr__(self) -> str:
        counts = ", ".join(f"{n}={getattr(self, n)}" for n in COUNTER_NAMES)
        sm = "" if self.sm is None else f", sm={self.sm!r}"
        return f"RxState({self.name}, valid={self.valid}, accepted={self.accepted}, {counts}{sm})"


class RxMonitor(_Counters):
    """Receive supervision for the messages ``node`` receives in ``codebook``.

    Totals: accepted, unknown_id and the counters of :data:`COUNTER_NAMES`.  states: list of
    RxState in DBC order; by_id: frame_id -> RxState.
    """

    def __init__(self, codebook: Codebook, node: str | None = None, include_lockstep: bool = True):
        """Supervise ``node``'s rx messages; ``include_lockstep=False`` leaves the lockstep
        clock frames out (a caller that routes them elsewhere then gets unknown_id for them
        only if it passes them in, and check_timeouts() does not count them as invalid)."""
        node = codebook.node if node is None else node
        self.node = node
        rx = codebook.rx if node == codebook.node else codebook.rx_for(node)
        if not include_lockstep:
            rx = [c for c in rx if not c.lockstep_only]
        self.states = [RxState(c, i) for i, c in enumerate(rx)]
        self.by_id = {s.codec.frame_id: s for s in self.states}
        self._by_name = {s.name: s for s in self.states}
        self.accepted = 0
        self.unknown_id = 0
        for name in COUNTER_NAMES:
            setattr(self, name, 0)
        #: receive gaps longer than the message's timeout (module docstring)
        self.gaps = GapLog()
        senders = {m.frame_id: m.senders for m in codebook.db.messages} if hasattr(codebook, "db") else {}
        self._senders = [",".join(senders.get(s.codec.frame_id, ())) for s in self.states]

    def gap_summary(self) -> dict:
        """Exit report of the receive gaps (JSON-ready): ``gaps`` = [[start host monotonic s,
        length s, message, sender]]."""
        g = self.gaps
        return {"count": g.count, "recorded": min(g.count, g.capacity),
                "gaps": [list(x) for x in g.gaps([s.name for s in self.states], self._senders)]}

    def index(self, name: str) -> int:
        """Position of message ``name`` in :attr:`states` (start-up only)."""
        state = self._by_name.get(name)
        if state is None:
            raise KeyError(f"node {self.node} does not receive {name!r}; it receives: "
                           f"{', '.join(self._by_name)}")
        return state.index

    def state(self, name: str) -> RxState:
        """RxState of message ``name`` (start-up only)."""
        return self.states[self.index(name)]

    # ------------------------------------------------------------------ per-frame, allocation-free
    def process(self, msg: can.Message, now_s: float) -> MessageCodec | None:
        """Supervise one received frame; returns its codec (values updated) if accepted, else None."""
        state = self.by_id.get(msg.arbitration_id)
        if state is None or msg.is_extended_id:
            self.unknown_id += 1
            return None
        codec = state.codec
        timeout_s = state.timeout_s
        last_rx_s = state.last_rx_s
        if state.fresh and now_s - last_rx_s > timeout_s:
            self._timeout(state)
        # read untyped: raw bus input may carry no payload (None). In the compiled build (brdct
        # compile) a plain ``msg.data`` is checked against python-can's declared bytearray as it
        # is read, and a None raised mypyc's TypeError instead of counting a bad length
        # (tests/test_rx_monitor.py, test_unknown_message_name_and_a_frame_without_data)
        data: object = getattr(msg, "data")
        if data is None:
            rc = DECODE_BAD_LENGTH
        else:
            rc = codec.validate(data, msg.dlc)
        sm = state.sm
        if rc != DECODE_OK:
            if rc == DECODE_BAD_LENGTH:
                state.bad_length += 1
                self.bad_length += 1
            elif rc == DECODE_CRC_ERROR:
                state.crc_error += 1
                self.crc_error += 1
            else:
                state.out_of_range += 1
                self.out_of_range += 1
                return None
            if sm is not None:
                state.last_status = P_ERROR
                state.valid = _usable(sm.check(P_ERROR)) and state.fresh
            return None
        # the accepted path runs per frame: _usable is inlined there
        if sm is not None:
            counter = codec.counter
            mod = state.counter_modulus
            max_delta = state.max_delta_counter
            delta = (counter - state.last_counter) % mod
            state.last_counter = counter      # every CRC-correct frame (profile check)
            if sm.state == SM_NODATA:
                status = P_OK                 # synchronisation frame (see module docstring)
            elif delta == 0:
                status = P_REPEATED
            elif delta <= max_delta:
                status = P_OK
            else:
                status = P_WRONGSEQUENCE
            state.last_status = status
            sm_state = sm.check(status)
            # Data freshness (not part of the profile status): commit only a frame newer than
            # the last committed one, so a delayed frame never overwrites newer data.
            acc = state.accepted_counter
            if acc < 0:
                ahead = 1                     # nothing committed since start / the timeout
            else:
                ahead = (counter - acc) % mod
                if ahead > max_delta:
                    ahead = 0
            if ahead == 0 and status == P_WRONGSEQUENCE and counter == 0:
                ahead = 1                     # sender restart: counters start over at 0
            if ahead == 0 or status == P_REPEATED:
                if status == P_REPEATED or (acc >= 0 and counter == acc):
                    state.repeated += 1
                    self.repeated += 1
                else:
                    state.out_of_order += 1
                    self.out_of_order += 1
                state.valid = (sm_state == SM_VALID or sm_state == SM_INIT) and state.fresh
                return None
            if ahead > 1:
                state.lost += ahead - 1
                self.lost += ahead - 1
            state.accepted_counter = counter
            state.valid = sm_state == SM_VALID or sm_state == SM_INIT
        else:
            state.valid = True
        codec.commit()
        # (a timeout above left last_rx_s as it was: the gap is measured from it either way)
        gap = now_s - last_rx_s
        if gap > timeout_s and state.accepted and timeout_s > 0.0:
            self.gaps.note(state.index, gap)
        state.last_rx_s = now_s
        state.fresh = True
        state.accepted += 1
        self.accepted += 1
        return codec

    def _timeout(self, state: RxState) -> None:
        state.valid = False
        state.fresh = False
        state.stale += 1
        self.stale += 1
        # the next frame is a synchronisation frame; the profile check state and the E2E_SM
        # keep their history (AUTOSAR resets neither on a reception timeout)
        state.accepted_counter = -1

    def check_timeouts(self, now_s: float) -> int:
        """Mark messages whose last accepted frame is older than their timeout as invalid.

        Returns the number of received messages currently invalid (incl. never received).
        """
        invalid = 0
        for state in self.states:
            if state.fresh and now_s - state.last_rx_s > state.timeout_s:
                self._timeout(state)
            if not state.valid:
                invalid += 1
        return invalid

    def worst_e2e_state(self) -> int:
        """Worst E2E_SM state (SM_* code) over the supervised E2E messages (INVALID > DEINIT >
        NODATA > INIT > VALID; see TCU_DIAG.RxE2EState); SM_VALID when there are none."""
        worst = SM_VALID
        sev = SM_SEVERITY
        for state in self.states:
            sm = state.sm
            if sm is not None and sev[sm.state] > sev[worst]:
                worst = sm.state
        return worst

    def all_valid(self, indices: Iterable[int]) -> bool:
        """True if every message at the (preallocated) ``indices`` of :attr:`states` is valid."""
        states = self.states
        for i in indices:
            if not states[i].valid:
                return False
        return True
