"""The diagnostic ISO-TP link (ISO 15765-2, CAN FD) of the TCU, on can-isotp's non-blocking
transport logic, with a fixed budget of frames.

Frame path: the CanNode hands each frame of the request id to :meth:`IsoTpLink.on_frame`
(``CanNode.rx_taps``; a bounded queue, the oldest frame is dropped on a flood and counted). The
ISO-TP state machine (can-isotp's ``TransportLayerLogic``, never its thread) runs in idle work
(:meth:`service`), at most ``rx_budget`` received frames per call. Frames it sends are queued;
the tick sends at most one of them every ``tx_every_ticks`` ticks (:meth:`send_budgeted`, no
allocation), which is the diagnostic share of the bus budget (docs/can_contract.md). Our flow
control asks the tester for ``stmin_ms`` between consecutive frames and ``blocksize`` frames per
block, so the tester's frames stay within the same share.
"""
from __future__ import annotations

from collections import deque

import can
import isotp

ISOTP_PADDING = 0xCC       # ISO 15765-2 recommended fill byte (to the next CAN FD length, 8..64 bytes)
FRAME_BYTES = 64


def isotp_params(stmin_ms: int = 10, blocksize: int = 8, tx_stmin_s: float | None = 0.010) -> dict:
    """can-isotp parameters of both ends (server and tester): CAN FD, 64-byte frames."""
    p = {"stmin": stmin_ms, "blocksize": blocksize, "tx_data_length": FRAME_BYTES,
         "tx_padding": ISOTP_PADDING, "can_fd": True,
         "bitrate_switch": True, "max_frame_size": 4095, "rx_flowcontrol_timeout": 1000,
         "rx_consecutive_frame_timeout": 1000, "wftmax": 0}
    if tx_stmin_s is not None:
        p["override_receiver_stmin"] = tx_stmin_s
    return p


class IsoTpLink:
    """One physical ISO-TP link: ``rx_id`` requests in, ``tx_id`` responses out, over ``node``."""

    def __init__(self, node, rx_id: int, tx_id: int, *, rx_budget: int = 4, tx_every_ticks: int = 20,
                 queue_frames: int = 64, stmin_ms: int = 10, blocksize: int = 8):
        self.node = node
        self.rx_id = rx_id
        self.tx_id = tx_id
        self.rx_budget = rx_budget
        self.tx_every_ticks = tx_every_ticks
        self._rxq: deque = deque(maxlen=queue_frames)
        self._txq: deque = deque(maxlen=queue_frames)
        self._rx_left = 0
        self._ticks_since_tx = tx_every_ticks
        self.rx_frames = 0
        self.rx_dropped = 0            # flood: frames dropped from the full queue
        self.tx_frames = 0
        self.tx_dropped = 0
        self.errors = 0                # ISO-TP protocol errors (wrong sequence, timeouts, ...)
        self.last_error = ""
        address = isotp.Address(isotp.AddressingMode.Normal_11bits, txid=tx_id, rxid=rx_id)
        self.tp = isotp.TransportLayerLogic(rxfn=self._rxfn, txfn=self._txfn, address=address,
                                            error_handler=self._on_error,
                                            params=isotp_params(stmin_ms, blocksize))

    # ------------------------------------------------------------------ frame hooks
    def on_frame(self, msg: can.Message) -> None:
        """CanNode.rx_taps entry for ``rx_id`` (during drain; queue only)."""
        if len(self._rxq) == self._rxq.maxlen:
            self.rx_dropped += 1
        self._rxq.append(msg)
        self.rx_frames += 1

    def send_budgeted(self) -> None:
        """Per tick: send at most one queued frame every ``tx_every_ticks`` ticks (no allocation)."""
        self._ticks_since_tx += 1
        if self._txq and self._ticks_since_tx >= self.tx_every_ticks:
            self._ticks_since_tx = 0
            self.node.send_message(self._txq.popleft())
            self.tx_frames += 1

    @property
    def pending(self) -> bool:
        """Work for service(): frames received, a message in transfer or frames to send."""
        return bool(self._rxq) or self.tp.transmitting() or bool(self._txq) or self.tp.rx_state != \
            isotp.TransportLayerLogic.RxState.IDLE

    # ------------------------------------------------------------------ idle work
    def service(self) -> bytes | None:
        """Run the ISO-TP state machine on at most ``rx_budget`` frames; returns a complete
        request if one arrived."""
        self._rx_left = self.rx_budget
        self.tp.process()
        if self.tp.available():
            data = self.tp.recv()
            return bytes(data) if data is not None else None
        return None

    def send(self, payload: bytes) -> None:
        """Queue a response for segmentation (sent by send_budgeted)."""
        self.tp.send(payload)
        self.tp.process(do_rx=False)

    def idle(self) -> bool:
        """Nothing in transfer and nothing queued (a reset may proceed)."""
        return not self._txq and not self.tp.transmitting()

    # ------------------------------------------------------------------ can-isotp callbacks
    def _rxfn(self, timeout: float):
        if self._rx_left <= 0 or not self._rxq:
            return None
        self._rx_left -= 1
        m = self._rxq.popleft()
        return isotp.CanMessage(arbitration_id=m.arbitration_id, data=bytes(m.data), dlc=m.dlc,
                                extended_id=m.is_extended_id, is_fd=m.is_fd,
                                bitrate_switch=m.bitrate_switch)

    def _txfn(self, m) -> None:
        if len(self._txq) == self._txq.maxlen:
            self.tx_dropped += 1
        self._txq.append(can.Message(arbitration_id=m.arbitration_id, data=m.data,
                                     is_extended_id=m.is_extended_id, is_fd=m.is_fd,
                                     bitrate_switch=m.bitrate_switch))

    def _on_error(self, exc: Exception) -> None:
        self.errors += 1
        self.last_error = f"{type(exc).__name__}: {exc}"


__all__ = ["IsoTpLink", "isotp_params", "ISOTP_PADDING", "FRAME_BYTES"]
