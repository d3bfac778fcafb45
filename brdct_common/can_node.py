"""One CAN node's I/O: codebook, receive supervision, lockstep handshake frames, recording.

Both processes (plant = BENCH, firmware = TCU) use this so that the frame handling is the same
code in real time and lockstep and on every bus kind. Lockstep frames are simulation
infrastructure: they are routed to the loop's clock, not to receive supervision, and fault
injection never touches them.
"""
from __future__ import annotations

import time

import can

from .codec import Codebook, MessageCodec
from .dbc import load_database
from .lockstep_spin import SpinPolicy, window_from_env
from .rx_monitor import RxMonitor

LOCKSTEP_PLANT_TICK = "LOCKSTEP_PLANT_TICK"
LOCKSTEP_TCU_DONE = "LOCKSTEP_TCU_DONE"


class LockstepTimeout(RuntimeError):
    """The peer did not send its lockstep frame in time (it died, or the bus is down)."""


class CanNode:
    """Frames in and out for one node. ``bus`` is any python-can bus.

    tx_filter: optional object with ``on_tx(msg) -> bool`` (fault injection on the way out;
    False drops the frame). rx_filter likewise with ``on_rx(msg) -> bool``. A filter that holds
    frames (brdct_common.bus_faults) also has ``service(now_s, node)``; set
    ``tx_filter_service``/``rx_filter_service`` and drain() calls it once per tick.
    """

    def __init__(self, bus: can.BusABC, node: str, db=None, recorder=None):
        self.bus = bus
        self.node = node
        self.db = db if db is not None else load_database()
        self.codebook = Codebook(self.db, node)
        self.rx = RxMonitor(self.codebook, node, include_lockstep=False)
        self.recorder = recorder
        self.tx_filter = None
        self.rx_filter = None
        self.tx_filter_service = False  # True: drain() calls tx_filter.service(now_s, node) per tick
        self.rx_filter_service = False
        self.plant_tick_id = self.codebook[LOCKSTEP_PLANT_TICK].frame_id
        self.tcu_done_id = self.codebook[LOCKSTEP_TCU_DONE].frame_id
        self._plant_tick = self.codebook[LOCKSTEP_PLANT_TICK]
        self._tcu_done = self.codebook[LOCKSTEP_TCU_DONE]
        self.last_plant_tick = -1      # latest LOCKSTEP_PLANT_TICK seen (firmware side)
        self.last_tcu_done = -1        # latest LOCKSTEP_TCU_DONE seen (plant side)
        self.stop_requested = False    # LOCKSTEP_PLANT_TICK.StopRequest seen
        self.tx_frames = 0
        self.tx_errors = 0
        self.rx_frames = 0
        self.last_tx_error = ""
        self.virtual_time = False      # stamp received frames with the loop clock (lockstep: virtual time)
        # Work that may wait for the node's slack: called once per lockstep wait before it
        # blocks (the peer is computing then) and by run_idle_work() (real-time loops, after
        # the tick). Recording writes go here, off the tick path.
        self.idle_work: list = []
        # frame id -> callable(msg): frames of these ids go to the callable instead of receive
        # supervision (the diagnostic ISO-TP link, firmware_py/diagnostics); recorded as usual
        self.rx_taps: dict = {}
        # Lockstep waits poll the bus for a short window before they sleep in the kernel, with
        # a back-off on a contended host (brdct_common.lockstep_spin says why and how);
        # $BRDCT_LOCKSTEP_SPIN_S sets the window, 0 turns it off. Real-time loops never wait here.
        self.spin = SpinPolicy(window_from_env())
        # Lockstep batching: once this node has sent a lockstep frame it is a lockstep node, and
        # on a bus that can batch (brdct_unix: cork/uncork) the data frames of a tick travel
        # with the tick's lockstep frame in one datagram. The order of frames is unchanged and
        # the peer acts only on the lockstep frame, so only the number of wake-ups changes.
        self._can_batch = hasattr(bus, "cork") and hasattr(bus, "uncork")
        # decided once: a getattr miss per drain would raise (allocate) an AttributeError
        self._deque_bus = hasattr(type(bus), "rx_deque")
        self.lockstep_batch = False
        self._corked = False
        if recorder is not None and hasattr(recorder, "write_pending"):
            self.idle_work.append(recorder.write_pending)

    def codec(self, name: str) -> MessageCodec:
        return self.codebook[name]

    # ------------------------------------------------------------------------------------
    def send(self, codec: MessageCodec, timestamp: float) -> None:
        """Encode ``codec.values`` and send; bus errors are counted, never raised mid-loop."""
        msg = codec.encode()
        msg.timestamp = timestamp
        self._send_msg(msg)

    def send_message(self, msg: can.Message) -> None:
        """Send a ready frame (no codec: the diagnostic ISO-TP link's frames)."""
        self._send_msg(msg)

    def _send_msg(self, msg: can.Message) -> None:
        if self.tx_filter is not None and not codec_is_lockstep(self, msg) and not self.tx_filter.on_tx(msg):
            return
        if self.lockstep_batch and not self._corked:
            self.bus.cork()
            self._corked = True
        try:
            self.bus.send(msg)
            self.tx_frames += 1
        except can.CanError as exc:
            self.tx_errors += 1
            self.last_tx_error = str(exc)
        if self.recorder is not None:
            self.recorder.on_message(msg)

    def send_plant_tick(self, tick: int, timestamp: float, stop: bool = False) -> None:
        v = self._plant_tick.values
        v[0] = float(tick)
        v[1] = 1.0 if stop else 0.0
        msg = self._plant_tick.encode()
        msg.timestamp = timestamp
        self._send_raw(msg)

    def send_tcu_done(self, tick: int, timestamp: float) -> None:
        self._tcu_done.values[0] = float(tick)
        msg = self._tcu_done.encode()
        msg.timestamp = timestamp
        self._send_raw(msg)

    def _send_raw(self, msg: can.Message) -> None:
        """A lockstep frame: sent last of its tick, with the tick's batched frames."""
        try:
            self.bus.send(msg)
        except can.CanError as exc:
            self.tx_errors += 1
            self.last_tx_error = str(exc)
        if self._corked:
            self._uncork()
        elif self._can_batch:
            self.lockstep_batch = True

    def _uncork(self) -> None:
        self._corked = False
        try:
            self.bus.uncork()
        except can.CanError as exc:
            self.tx_errors += 1
            self.last_tx_error = str(exc)

    # ------------------------------------------------------------------------------------
    def _handle(self, msg: can.Message, now_s: float) -> None:
        self.rx_frames += 1
        if self.virtual_time:
            msg.timestamp = now_s
        fid = msg.arbitration_id
        if fid == self.plant_tick_id:
            if self._plant_tick.decode(msg.data, msg.dlc) == 0:
                self.last_plant_tick = int(self._plant_tick.values[0])
                if self._plant_tick.values[1] > 0.5:
                    self.stop_requested = True
            return
        if fid == self.tcu_done_id:
            if self._tcu_done.decode(msg.data, msg.dlc) == 0:
                self.last_tcu_done = int(self._tcu_done.values[0])
            return
        if self.recorder is not None:
            self.recorder.on_message(msg)
        tap = self.rx_taps.get(fid)
        if tap is not None:
            tap(msg)
            return
        if self.rx_filter is not None and not self.rx_filter.on_rx(msg):
            return
        self.rx.process(msg, now_s)

    def drain(self, now_s: float) -> int:
        """Process every frame already received (non-blocking). Returns the count."""
        n = 0
        bus = self.bus
        if self.tx_filter is not None and self.tx_filter_service:
            self.tx_filter.service(now_s, self)      # fault injection: release held frames
        if self.rx_filter is not None and self.rx_filter_service:
            self.rx_filter.service(now_s, self)
        rxq = bus.rx_deque if self._deque_bus else None   # FastVirtualBus: pop its queue directly
        if rxq is not None:
            while rxq:
                self._handle(rxq.popleft(), now_s)   # method calls: no bound method made
                n += 1
            return n
        while True:
            msg = bus.recv(0.0)
            if msg is None:
                return n
            self._handle(msg, now_s)
            n += 1

    def wait_plant_tick(self, tick: int, now_s: float, timeout_wall_s: float) -> None:
        """Firmware side of lockstep: process frames until LOCKSTEP_PLANT_TICK >= tick."""
        self._wait(lambda: self.last_plant_tick >= tick or self.stop_requested, now_s,
                   timeout_wall_s, f"plant tick {tick}")

    def wait_tcu_done(self, tick: int, now_s: float, timeout_wall_s: float) -> None:
        """Plant side of lockstep: process frames until LOCKSTEP_TCU_DONE >= tick."""
        self._wait(lambda: self.last_tcu_done >= tick, now_s, timeout_wall_s, f"firmware done for tick {tick}")

    def run_idle_work(self) -> None:
        """Run the deferred work (recording writes) now; the loop has slack."""
        for work in self.idle_work:
            work()

    def _wait(self, cond, now_s: float, timeout_wall_s: float, what: str) -> None:
        # The lambda per wait is one small allocation per tick in lockstep mode only; the
        # real-time loop never waits here.
        if cond():
            return
        for work in self.idle_work:     # the peer computes meanwhile: write recordings now
            work()
        bus = self.bus
        spin = self.spin
        if spin.should_poll():
            clock = time.perf_counter
            last = clock()
            spin_end = last + spin.window_s
            gap = spin.gap_s
            while True:
                msg = bus.recv(0.0)
                if msg is not None:
                    self._handle(msg, now_s)
                    if cond():
                        spin.on_answered()
                        return
                now = clock()
                if now - last > gap:        # descheduled while polling: the CPU is contended
                    spin.on_preempted()
                    break
                if now > spin_end:          # no answer within the window: sleep instead
                    spin.on_timeout()
                    break
                last = now
        deadline = time.monotonic() + timeout_wall_s
        while not cond():
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                raise LockstepTimeout(f"{self.node}: no {what} within {timeout_wall_s:.1f} s "
                                      f"(peer stopped or bus down)")
            msg = bus.recv(min(remaining, 0.05))
            if msg is not None:
                self._handle(msg, now_s)

    def close(self) -> None:
        if self._corked:
            self._uncork()      # frames of an unfinished tick still go out
        try:
            self.bus.shutdown()
        except Exception:  # noqa: BLE001 - shutting down on an exit path must not raise
            pass


def codec_is_lockstep(node: CanNode, msg: can.Message) -> bool:
    fid = msg.arbitration_id
    return fid == node.plant_tick_id or fid == node.tcu_done_id
