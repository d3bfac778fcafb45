"""Receive supervision of one node's incoming CAN frames (alive counter, CRC, timeouts).

In the spirit of AUTOSAR E2E profile 1 state machines / opendbc's CANParser: every received
frame goes through :meth:`RxMonitor.process`, which classifies it into exactly one of

========================  =========================================================  ========
counter                   condition                                                  frame
========================  =========================================================  ========
``unknown_id``            id not received by this node, or an extended-id frame      dropped
``bad_length``            payload length differs from the DBC length                  dropped
``crc_error``             E2E CRC-8 mismatch                                          dropped
``out_of_range``          a raw signal outside its DBC [min, max] (e.g. counter 15)   dropped
``repeated``              same alive counter as the last accepted frame               dropped
``out_of_order``          counter 1..7 steps behind the last accepted (mod 15)        dropped
``lost``                  counter 2..7 steps ahead: adds the number of missing frames accepted
(accepted)                counter 1 step ahead, first frame, or first after a timeout  accepted
========================  =========================================================  ========

``stale`` counts timeout events: a message goes from valid to invalid when
``now_s - last_rx_s > timeout_s`` (DBC ``BrdctTimeoutUs``).  A message is never valid before
its first accepted frame.  The first frame after a timeout re-synchronises the counter
(no ``lost`` is added: the gap is already reported as ``stale``).  Non-E2E (lockstep) frames
skip the counter/CRC checks; their DBC timeout of 0 means "not supervised" (never stale).

Counters exist per message (on each :class:`RxState`) and in total (on the monitor).
Per-frame processing is allocation-free: plain int/float attributes on preallocated objects.
"""

from __future__ import annotations

import can

from brdct_common.codec import (Codebook, MessageCodec, DECODE_OK, DECODE_BAD_LENGTH,
                                DECODE_CRC_ERROR)
from brdct_common.e2e import COUNTER_MODULUS

#: Largest accepted forward jump of the alive counter (1 = no loss); larger jumps (8..14 mod
#: 15) are read as 7..1 steps behind.
MAX_COUNTER_DELTA = 7

COUNTER_NAMES = ("lost", "repeated", "out_of_order", "crc_error", "bad_length", "out_of_range",
                 "stale")


class RxState:
    """Supervision state of one received message.

    codec: its MessageCodec; index: position in RxMonitor.states; valid: fresh data usable;
    last_rx_s: time of the last accepted frame in s (-inf before); last_counter: alive counter
    of the last accepted frame (-1 before / after a timeout); accepted and the counters of
    :data:`COUNTER_NAMES` as plain ints.
    """

    __slots__ = ("codec", "index", "name", "timeout_s", "e2e", "valid", "last_rx_s",
                 "last_counter", "accepted") + COUNTER_NAMES

    def __init__(self, codec: MessageCodec, index: int):
        self.codec = codec
        self.index = index
        self.name = codec.name
        self.timeout_s = codec.timeout_s
        self.e2e = codec.e2e
        self.valid = False
        self.last_rx_s = float("-inf")
        self.last_counter = -1
        self.accepted = 0
        for name in COUNTER_NAMES:
            setattr(self, name, 0)

    def __repr__(self) -> str:
        counts = ", ".join(f"{n}={getattr(self, n)}" for n in COUNTER_NAMES)
        return f"RxState({self.name}, valid={self.valid}, accepted={self.accepted}, {counts})"


class RxMonitor:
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
        if state.valid and now_s - state.last_rx_s > state.timeout_s:
            self._timeout(state)
        data = msg.data
        if data is None:
            rc = DECODE_BAD_LENGTH
        else:
            rc = codec.validate(data, msg.dlc)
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
        if state.e2e:
            counter = codec.counter
            last = state.last_counter
            if last >= 0:
                delta = (counter - last) % COUNTER_MODULUS
                if delta == 0:
                    state.repeated += 1
                    self.repeated += 1
                    return None
                if delta > MAX_COUNTER_DELTA:
                    state.out_of_order += 1
                    self.out_of_order += 1
                    return None
                if delta > 1:
                    state.lost += delta - 1
                    self.lost += delta - 1
            state.last_counter = counter
        codec.commit()
        state.last_rx_s = now_s
        state.valid = True
        state.accepted += 1
        self.accepted += 1
        return codec

    def _timeout(self, state: RxState) -> None:
        state.valid = False
        state.last_counter = -1
        state.stale += 1
        self.stale += 1

    def check_timeouts(self, now_s: float) -> int:
        """Mark messages whose last accepted frame is older than their timeout as invalid.

        Returns the number of received messages currently invalid (incl. never received).
        """
        invalid = 0
        for state in self.states:
            if state.valid:
                if now_s - state.last_rx_s > state.timeout_s:
                    self._timeout(state)
                    invalid += 1
            else:
                invalid += 1
        return invalid

    def all_valid(self, indices) -> bool:
        """True if every message at the (preallocated) ``indices`` of :attr:`states` is valid."""
        states = self.states
        for i in indices:
            if not states[i].valid:
                return False
        return True
