"""Bus factory: open the python-can bus named by configuration.

Kinds (see ``docs/transport.md``):

- ``"socketcan"``: Linux SocketCAN (``vcan0`` in CI-in-VM and on the desk, ``can0`` on the
  bench), opened with ``fd=True`` for CAN FD.
- ``"virtual"``: python-can's in-process bus, for unit tests inside one process
  (:class:`FastVirtualBus`: the same bus with a cheap per-receiver copy instead of deepcopy).
- ``"brdct_unix"``: :class:`brdct_common.unix_bus.UnixSocketBus`, the local cross-process
  stand-in for hosts without SocketCAN.
- ``"auto"``: ``socketcan`` on ``channel`` (default ``vcan0``) if ``/sys/class/net/<channel>``
  exists, else ``brdct_unix`` (channel default ``brdct0``).

python-can's ``udp_multicast`` is deliberately not offered: it sends to an IP multicast group,
i.e. off the loopback, and no traffic may leave the machine.
"""

from __future__ import annotations

import collections
import os
import queue
import threading
import time
from typing import Any, Optional

import can
from can.interfaces.virtual import VirtualBus

__all__ = ["BusOpenError", "BUS_KINDS", "open_bus", "vcan_available", "describe_bus", "second_channel"]

BUS_KINDS = ("auto", "socketcan", "virtual", "brdct_unix")
DEFAULT_SOCKETCAN_CHANNEL = "vcan0"
DEFAULT_UNIX_CHANNEL = "brdct0"
DEFAULT_VIRTUAL_CHANNEL = "brdct_virtual"


class BusOpenError(RuntimeError):
    """A bus could not be opened; the message names interface, channel and the OS error."""

    def __init__(self, interface: str, channel: Optional[str], reason: str) -> None:
        self.interface = interface
        self.channel = channel
        self.reason = reason
        super().__init__(f"cannot open CAN bus interface={interface} channel={channel}: {reason}")


_Message = can.Message
_new_message = can.Message.__new__
_lock_acquire = type(threading.Lock()).acquire
_lock_release = type(threading.Lock()).release
_deque_append = collections.deque.append


class _DequeQueue:
    """A receive queue for :class:`FastVirtualBus`: a ``collections.deque`` with the part of
    ``queue.Queue``'s interface python-can's VirtualBus uses (``put``, ``maxsize``), so stock
    ``can.Bus(interface="virtual")`` instances on the same channel (loggers in tests) still
    deliver into it.

    Why no lock on the common path: ``deque.append`` and ``deque.popleft`` are atomic in
    CPython (documented thread-safe for appends and pops from either end), and the in-process
    lockstep harness runs both nodes in one thread and only polls (``recv(0.0)``). The
    condition below is touched only when a receiver actually blocks (``recv(timeout > 0)`` on
    an empty queue, e.g. a plant thread waiting in a test): the receiver sets ``waiting``
    under the lock and re-checks the deque before it sleeps, so a sender that appended after
    that re-check sees ``waiting`` and notifies; none is lost.
    """

    __slots__ = ("queue", "maxsize", "waiting", "cond")

    def __init__(self) -> None:
        self.queue: collections.deque = collections.deque()
        self.maxsize = 0
        self.waiting = False
        self.cond = threading.Condition(threading.Lock())

    def put(self, item, block: bool = True, timeout: Optional[float] = None) -> None:
        self.queue.append(item)
        if self.waiting:
            self.put_notify()

    def put_notify(self) -> None:
        with self.cond:
            self.cond.notify()

    def get_wait(self, timeout: Optional[float]):
        """Blocking receive (rare path): the oldest frame, or None after ``timeout`` s."""
        q = self.queue
        deadline = None if timeout is None else time.monotonic() + timeout
        with self.cond:
            self.waiting = True
            try:
                while not q:
                    remaining = None if deadline is None else deadline - time.monotonic()
                    if remaining is not None and remaining <= 0.0:
                        return None
                    self.cond.wait(remaining)
                return q.popleft()
            finally:
                self.waiting = False


class FastVirtualBus(VirtualBus):
    """python-can's ``virtual`` bus with a cheap copy per receiver and a lock-free receive queue.

    Same delivery semantics as :meth:`can.interfaces.virtual.VirtualBus.send` (one independent
    copy per other queue, timestamp / channel / is_rx set the same way, ``queue.Full`` becomes
    ``CanOperationError``); the copy is done slot by slot instead of deepcopy, and
    an unbounded receive queue is a :class:`_DequeQueue` instead of ``queue.Queue`` (whose
    ``get`` takes a lock and a condition per poll: ~20 % of an in-process lockstep run).
    ``recv`` keeps BusABC's contract; without software filters it pops the deque directly.
    """

    def __init__(self, channel: Any = None, receive_own_messages: bool = False,
                 rx_queue_size: int = 0, **kwargs: Any) -> None:
        super().__init__(channel=channel, receive_own_messages=receive_own_messages,
                         rx_queue_size=rx_queue_size, **kwargs)
        self._rxq = None
        if rx_queue_size <= 0:
            from can.interfaces import virtual as _virtual
            dq = _DequeQueue()
            with _virtual.channels_lock:
                chan = self.channel
                chan[chan.index(self.queue)] = dq
                self.queue = dq
            self._rxq = dq.queue

    @property
    def rx_deque(self) -> Optional[collections.deque]:
        """The receive deque, for a reader that empties it in one loop (CanNode.drain: no
        ``recv`` call per frame and no final empty poll); None when ``recv`` must be used
        (software filters set, bounded queue). Raises like ``recv`` on a closed bus."""
        self._check_if_open()
        return self._rxq if self._filters is None else None

    def recv(self, timeout: Optional[float] = None) -> Optional[can.Message]:
        rxq = self._rxq
        if rxq is None or self._filters is not None:
            return super().recv(timeout)
        if not self._open:
            self._check_if_open()
        if rxq:
            return rxq.popleft()
        if timeout is not None and timeout <= 0.0:
            return None
        return self.queue.get_wait(timeout)

    def _recv_internal(self, timeout: Optional[float]):
        if self._rxq is None:
            return super()._recv_internal(timeout)
        self._check_if_open()
        return self.queue.get_wait(timeout if timeout is None or timeout > 0.0 else 0.0), False

    def send(self, msg: can.Message, timeout: Optional[float] = None) -> None:
        if not self._open:
            self._check_if_open()
        timestamp = msg.timestamp if self.preserve_timestamps else time.time()
        all_sent = True
        own = self.queue
        channel_id = self.channel_id
        for bus_queue in self.channel:
            if bus_queue is own and not self.receive_own_messages:
                continue
            # An independent copy (own data bytearray), slot by slot. Why not copy.deepcopy as
            # python-can's virtual bus does: deepcopy walks the object generically (memo dict,
            # __reduce_ex__) and costs ~9 us per frame here, a quarter of an in-process
            # lockstep tick; a Message is 12 flat slots and one bytearray (~0.5 us). Inline, with
            # this delivery's timestamp, channel and is_rx written once: no call per frame.
            msg_copy = _new_message(_Message)
            msg_copy.timestamp = timestamp
            msg_copy.arbitration_id = msg.arbitration_id
            msg_copy.is_extended_id = msg.is_extended_id
            msg_copy.is_remote_frame = msg.is_remote_frame
            msg_copy.is_error_frame = msg.is_error_frame
            msg_copy.channel = channel_id
            msg_copy.dlc = msg.dlc
            data = msg.data
            msg_copy.data = bytearray(data) if data is not None else None
            msg_copy.is_fd = msg.is_fd
            msg_copy.is_rx = bus_queue is not own
            msg_copy.bitrate_switch = msg.bitrate_switch
            msg_copy.error_state_indicator = msg.error_state_indicator
            if type(bus_queue) is _DequeQueue:
                _deque_append(bus_queue.queue, msg_copy)
                if bus_queue.waiting:
                    bus_queue.put_notify()
                continue
            if bus_queue.maxsize <= 0:
                # unbounded queue.Queue (a stock virtual bus on the channel): what Queue.put
                # does, without its generic bookkeeping (the lock and deque methods called
                # through their types: no bound method per frame)
                mutex = bus_queue.mutex
                _lock_acquire(mutex)
                try:
                    _deque_append(bus_queue.queue, msg_copy)
                    bus_queue.unfinished_tasks += 1
                    if bus_queue.not_empty._waiters:
                        bus_queue.not_empty.notify()
                finally:
                    _lock_release(mutex)
                continue
            try:
                bus_queue.put(msg_copy, block=True, timeout=timeout)
            except queue.Full:
                all_sent = False
        if not all_sent:
            raise can.CanOperationError("Could not send message to one or more recipients")


def vcan_available(channel: str = DEFAULT_SOCKETCAN_CHANNEL) -> bool:
    """True if a SocketCAN network interface ``channel`` exists on this host."""
    return bool(channel) and "/" not in channel and os.path.exists(f"/sys/class/net/{channel}")


def _error_text(exc: BaseException) -> str:
    cause = exc.__cause__ or exc.__context__
    text = f"{type(exc).__name__}: {exc}"
    if isinstance(cause, OSError) and str(cause) not in str(exc):
        text += f" ({type(cause).__name__}: {cause})"
    return " ".join(text.split())  # one line


def open_bus(kind: str = "auto", channel: Optional[str] = None, fd: bool = True, **kw: Any) -> can.BusABC:
    """Open a CAN bus of ``kind`` on ``channel``.

    :param kind: one of :data:`BUS_KINDS`.
    :param channel: interface/channel name; default per kind (vcan0, brdct0, brdct_virtual).
    :param fd: CAN FD enabled (default True; the DBC uses FD frames).
    :param kw: passed to ``can.Bus`` (e.g. ``receive_own_messages``, ``can_filters``,
        ``socket_dir`` for brdct_unix).
    :raises BusOpenError: one-line message naming interface, channel and the OS error.
    :raises ValueError: unknown ``kind``.
    """
    if kind not in BUS_KINDS:
        raise ValueError(f"open_bus: unknown bus kind {kind!r}; expected one of {', '.join(BUS_KINDS)}")
    if kind == "auto":
        candidate = channel or DEFAULT_SOCKETCAN_CHANNEL
        if vcan_available(candidate):
            kind, channel = "socketcan", candidate
        else:
            # brdct_unix channel names are independent of SocketCAN names; an explicit channel
            # is kept so two processes given the same name meet on the same bus.
            kind, channel = "brdct_unix", channel or DEFAULT_UNIX_CHANNEL
    if kind == "socketcan":
        channel = channel or DEFAULT_SOCKETCAN_CHANNEL
        kwargs = dict(kw, fd=fd)
    elif kind == "virtual":
        channel = channel or DEFAULT_VIRTUAL_CHANNEL
        kwargs = dict(kw)
        kwargs.setdefault("receive_own_messages", False)
        protocol = can.CanProtocol.CAN_FD if fd else can.CanProtocol.CAN_20
        kwargs.setdefault("protocol", protocol)
    else:
        channel = channel or DEFAULT_UNIX_CHANNEL
        kwargs = dict(kw, fd=fd)
    try:
        if kind == "virtual":
            return FastVirtualBus(channel=channel, **kwargs)
        return can.Bus(interface=kind, channel=channel, **kwargs)
    except (OSError, can.CanError, ValueError, ImportError) as exc:
        reason = _error_text(exc)
        if kind == "socketcan" and not vcan_available(channel):
            reason += f"; no such network interface (/sys/class/net/{channel} does not exist)"
        raise BusOpenError(kind, channel, reason) from exc


def second_channel(kind: str, channel: Optional[str]) -> str:
    """The default second channel beside ``channel`` (XCP, docs/xcp.md): ``vcan0`` -> ``vcan1``,
    ``can0`` -> ``can1``; a brdct_unix channel ``NAME`` -> ``NAME-xcp`` (a separate directory,
    so the control bus never carries the XCP frames)."""
    if kind == "socketcan" or (channel or "").startswith(("vcan", "can")):
        base = channel or DEFAULT_SOCKETCAN_CHANNEL
        stem = base.rstrip("0123456789")
        digits = base[len(stem):]
        return f"{stem}{int(digits) + 1 if digits else 1}"
    return f"{channel or DEFAULT_UNIX_CHANNEL}-xcp"


def describe_bus(bus: can.BusABC) -> str:
    """One-line human description: interface class, channel, protocol (classic/FD)."""
    protocol = getattr(bus, "protocol", None)
    proto_name = getattr(protocol, "name", str(protocol))
    info = getattr(bus, "channel_info", "") or ""
    return f"{type(bus).__name__} [{info}] protocol={proto_name}"
