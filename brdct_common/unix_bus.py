"""Cross-process python-can bus over local Unix datagram sockets (``interface="brdct_unix"``).

A **stand-in for hosts without SocketCAN** (no ``vcan`` kernel module, containers, macOS-like
sandboxes). It lets the firmware process and the plant process talk "CAN" on one machine with
the same python-can API they use on ``socketcan`` (vcan0 / can0). It is **not the production
path**: production and CI-in-VM use SocketCAN (see ``docs/transport.md``).

Local only. Every bus instance binds one ``AF_UNIX``/``SOCK_DGRAM`` socket file in a
per-channel directory; nothing is ever sent over IP (no loopback, no multicast).

Medium model (a shared CAN bus on one host):

- channel directory: ``<socket_dir>/<channel>/``; ``socket_dir`` defaults to the kwarg
  ``socket_dir``, else ``$BRDCT_CAN_SOCKET_DIR``, else ``$XDG_RUNTIME_DIR/brdct-can``, else
  ``/tmp/brdct-can-<uid>``. Directories are created with mode 0700.
- ``send()`` delivers the frame to every other socket in the directory (broadcast); the
  sender sees its own frame only with ``receive_own_messages=True``.
- per-sender order is preserved (datagrams from one socket to another are FIFO); there is no
  global order between senders (no arbitration).
- peers that died (``ECONNREFUSED``: file left behind by a killed process; ``ENOENT``) are
  removed from the directory on the next send.
- a receiver's kernel queue holds only ``net.unix.max_dgram_qlen`` datagrams (default 10). If a
  peer does not read, the sender first delivers to all other peers, then waits for the full
  peer up to ``send_timeout`` seconds (kernel wait, no spinning) and raises
  ``can.CanOperationError`` naming that peer. A real bus would also report an error (a TX
  timeout); it would not block on a slow reader, so keep readers draining.
- classic CAN (0..8 bytes) and CAN FD (up to 64 bytes, BRS, ESI flags) frames; with
  ``fd=False`` sending an FD frame raises and received FD frames are dropped and counted (like
  a SocketCAN raw socket without ``CAN_RAW_FD_FRAMES``). FD payloads whose length is not a
  valid FD length are zero-padded to the next one, as the Linux kernel does.
- received ``Message.timestamp`` is the sender's ``time.time()`` at send (the "on-wire" time),
  so every listener records the same timestamp for the same frame; with
  ``preserve_timestamps=True`` it is the ``msg.timestamp`` given to ``send`` (lockstep
  virtual time).

Differences from real CAN: no arbitration or bus-off, no bit timing or frame duration (a frame
arrives in microseconds regardless of its length and bit rate), no ACK, no error frames or
error counters, no bus load limit. Use the bus-load arithmetic from the DBC for those.

Wire format (little-endian; a frame record is a fixed 20-byte header then the payload):
``magic u8 (0xBC) | flags u8 | length u8 | reserved u8 | arbitration id u32 | sender token u32 |
sender timestamp f64 | data[length]``; flags: bit0 extended id, bit1 remote, bit2 FD, bit3 BRS,
bit4 ESI. ``length`` is the payload length in bytes (for remote frames the requested DLC, no
payload bytes follow). A datagram holds one record, or several back to back when the sender
batched them (:meth:`UnixSocketBus.cork` / :meth:`UnixSocketBus.uncork`, at most
``MAX_BATCH`` bytes): the receiver hands them out one per ``recv`` in order, exactly as if each
had come in its own datagram. Batching is what lockstep uses (brdct_common.can_node): all
frames of one node's tick travel in one datagram, so the peer is woken once per tick instead
of once per frame.
"""

from __future__ import annotations

import errno
import os
import select
import socket
import struct
import time
from typing import Any, Optional

import can

__all__ = ["UnixSocketBus", "default_socket_dir", "channel_directory", "HEADER", "MAGIC"]

MAGIC = 0xBC
HEADER = struct.Struct("<BBBBIId")
FLAG_EXTENDED = 0x01
FLAG_REMOTE = 0x02
FLAG_FD = 0x04
FLAG_BRS = 0x08
FLAG_ESI = 0x10
MAX_DATAGRAM = HEADER.size + 64
_new_message = can.Message.__new__
#: largest datagram a batch (cork/uncork) sends; the receive buffer holds one
MAX_BATCH = 4096
# Linux sockaddr_un.sun_path is 108 bytes including the terminating NUL.
_SUN_PATH_MAX = 107
# Valid CAN FD payload lengths above 8 bytes (ISO 11898-1:2015 DLC 9..15).
_FD_LENGTHS = (12, 16, 20, 24, 32, 48, 64)
_SOCKET_SUFFIX = ".sock"


def default_socket_dir() -> str:
    """Base directory holding one sub-directory per channel (see module docstring)."""
    env = os.environ.get("BRDCT_CAN_SOCKET_DIR")
    if env:
        return env
    runtime = os.environ.get("XDG_RUNTIME_DIR")
    if runtime:
        return os.path.join(runtime, "brdct-can")
    return f"/tmp/brdct-can-{os.getuid()}"


def channel_directory(channel: str, socket_dir: Optional[str] = None) -> str:
    """Directory whose socket files form the bus ``channel``."""
    if not channel or "/" in channel or channel in (".", ".."):
        raise ValueError(f"brdct_unix: invalid channel name {channel!r} (a plain name like 'brdct0')")
    return os.path.join(socket_dir or default_socket_dir(), channel)


def _fd_padded_length(n: int) -> int:
    if n <= 8:
        return n
    for length in _FD_LENGTHS:
        if n <= length:
            return length
    raise ValueError(f"brdct_unix: CAN FD payload of {n} bytes exceeds 64 bytes")


class UnixSocketBus(can.BusABC):
    """python-can bus over Unix datagram sockets in one directory per channel.

    :param channel: bus name, e.g. ``"brdct0"`` (a directory name, no slashes).
    :param fd: allow CAN FD frames (default True).
    :param receive_own_messages: also deliver sent frames to this instance (``is_rx=False``).
    :param socket_dir: base directory (default: see :func:`default_socket_dir`).
    :param send_timeout: seconds to wait for a peer whose receive queue is full before
        raising ``can.CanOperationError`` (default 0.02 s); ``send(msg, timeout)`` overrides it.
    :param preserve_timestamps: send ``msg.timestamp`` (e.g. lockstep virtual time) instead of
        the sender's ``time.time()`` (like python-can's virtual bus option of the same name).
    """

    def __init__(
        self,
        channel: Any = "brdct0",
        can_filters: Optional[can.typechecking.CanFilters] = None,
        receive_own_messages: bool = False,
        fd: bool = True,
        socket_dir: Optional[str] = None,
        send_timeout: float = 0.02,
        preserve_timestamps: bool = False,
        **kwargs: Any,
    ) -> None:
        channel = str(channel) if channel is not None else "brdct0"
        self.channel = channel
        self.directory = channel_directory(channel, socket_dir)
        self.fd = bool(fd)
        self.receive_own_messages = bool(receive_own_messages)
        self.send_timeout = float(send_timeout)
        self.preserve_timestamps = bool(preserve_timestamps)
        #: received datagrams that were not valid frames (bad magic/length)
        self.rejected_datagrams = 0
        #: FD frames dropped because this bus was opened with fd=False
        self.dropped_fd_frames = 0
        #: peer socket files removed because their owner was gone
        self.removed_dead_peers = 0
        self._can_protocol = can.CanProtocol.CAN_FD if self.fd else can.CanProtocol.CAN_20
        self._sock: Optional[socket.socket] = None
        self._path = ""
        try:
            os.makedirs(self.directory, mode=0o700, exist_ok=True)
        except OSError as exc:
            raise can.CanInitializationError(
                f"brdct_unix channel {channel!r}: cannot create directory {self.directory}: {exc}"
            ) from exc
        self._token = int.from_bytes(os.urandom(4), "little")
        path = os.path.join(self.directory, f"{os.getpid()}-{self._token:08x}{_SOCKET_SUFFIX}")
        if len(os.fsencode(path)) > _SUN_PATH_MAX:
            raise can.CanInitializationError(
                f"brdct_unix channel {channel!r}: socket path {path!r} is longer than "
                f"{_SUN_PATH_MAX} bytes (AF_UNIX limit); use a shorter socket_dir"
            )
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        try:
            sock.bind(path)
        except OSError as exc:
            sock.close()
            raise can.CanInitializationError(
                f"brdct_unix channel {channel!r}: cannot bind {path}: {exc}"
            ) from exc
        self._sock = sock
        self._path = path
        self._sndtimeo_s = -1.0
        self._set_sndtimeo(self.send_timeout)
        self._rx_buf = bytearray(MAX_BATCH)
        self._rx_off = 0     # next record of the last datagram (several when the sender batched)
        self._rx_end = 0
        self._tx_buf = bytearray(MAX_BATCH)
        self._tx_view = memoryview(self._tx_buf)
        # One view per datagram size, made once: send() slices nothing per frame.
        self._tx_views = [self._tx_view[:k] for k in range(MAX_BATCH + 1)]
        self._corked = False
        self._tx_fill = 0    # bytes of batched records waiting for uncork()
        self._dead_peers: list[str] = []
        self._rx_list = [sock]
        self._empty: list = []
        # Peer cache: list of socket paths, refreshed when the directory changes.
        self._peers: list[str] = []
        self._dir_mtime_ns = -1
        self._full_peers: list[str] = []
        self.channel_info = f"brdct_unix channel {channel!r} ({self.directory}, {'CAN FD' if self.fd else 'classic CAN'})"
        super().__init__(channel=channel, can_filters=can_filters, **kwargs)

    # ------------------------------------------------------------------ helpers
    @property
    def socket_path(self) -> str:
        """Path of this instance's socket file."""
        return self._path

    def fileno(self) -> int:
        return self._sock.fileno() if self._sock is not None else -1

    def _set_sndtimeo(self, seconds: float) -> None:
        if seconds == self._sndtimeo_s:
            return
        sec = int(seconds)
        usec = int(round((seconds - sec) * 1e6))
        if usec >= 1_000_000:   # 1.9999996 s rounds to 1 s + 1e6 us, which the kernel rejects (EDOM)
            sec += 1
            usec -= 1_000_000
        if sec == 0 and usec == 0:
            usec = 1  # 0 would mean "block forever"
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDTIMEO, struct.pack("@ll", sec, usec))
        self._sndtimeo_s = seconds

    def _refresh_peers(self) -> None:
        """Re-list the channel directory when it changed.

        Directory mtimes come from a coarse kernel clock (several ms), so two joins within one
        clock step may leave the mtime unchanged; the listing is therefore also repeated while
        the last change is younger than 0.1 s.
        """
        try:
            mtime_ns = os.stat(self.directory).st_mtime_ns
        except FileNotFoundError:
            self._peers = []
            return
        if mtime_ns == self._dir_mtime_ns and time.time_ns() - mtime_ns > 100_000_000:
            return
        self._dir_mtime_ns = mtime_ns
        own = self._path
        include_own = self.receive_own_messages
        peers = []
        for name in sorted(os.listdir(self.directory)):
            if not name.endswith(_SOCKET_SUFFIX):
                continue
            path = os.path.join(self.directory, name)
            if path == own and not include_own:
                continue
            peers.append(path)
        self._peers = peers

    def _remove_dead_peer(self, path: str) -> None:
        try:
            os.unlink(path)
            self.removed_dead_peers += 1
        except FileNotFoundError:
            pass
        except OSError:
            pass
        try:
            self._peers.remove(path)
        except ValueError:
            pass

    # ------------------------------------------------------------------ send
    def send(self, msg: can.Message, timeout: Optional[float] = None) -> None:
        """Broadcast ``msg`` to every other bus instance on the channel.

        :raises can.CanOperationError: bus closed, FD frame on a classic bus, payload too long,
            or a peer's receive queue stayed full for ``timeout`` (default ``send_timeout``) s.
        """
        sock = self._sock
        if sock is None:
            raise can.CanOperationError(f"{self.channel_info}: send() on a bus that was shut down")
        data = msg.data
        n = len(data) if data is not None else 0
        flags = 0
        if msg.is_extended_id:
            flags |= FLAG_EXTENDED
        if msg.is_fd:
            if not self.fd:
                raise can.CanOperationError(
                    f"{self.channel_info}: CAN FD frame id 0x{msg.arbitration_id:X} on a bus opened with fd=False"
                )
            flags |= FLAG_FD
            if msg.bitrate_switch:
                flags |= FLAG_BRS
            if msg.error_state_indicator:
                flags |= FLAG_ESI
            if n > 8:
                if n > 64:
                    raise can.CanOperationError(
                        f"{self.channel_info}: frame id 0x{msg.arbitration_id:X} has {n} data bytes (> 64)"
                    )
                padded = _fd_padded_length(n)
            else:
                padded = n
        else:
            if n > 8:
                raise can.CanOperationError(
                    f"{self.channel_info}: classic frame id 0x{msg.arbitration_id:X} has {n} data bytes (> 8); set is_fd=True"
                )
            padded = n
        buf = self._tx_buf
        stamp = msg.timestamp if self.preserve_timestamps else time.time()
        at = 0
        if self._corked:
            at = self._tx_fill
            if at + MAX_DATAGRAM > MAX_BATCH:     # batch full: send it, start the next one
                self._tx_fill = 0
                self._deliver(at, timeout, msg.arbitration_id)
                at = 0
        if msg.is_remote_frame:
            flags |= FLAG_REMOTE
            HEADER.pack_into(buf, at, MAGIC, flags, msg.dlc, 0, msg.arbitration_id, self._token, stamp)
            size = at + HEADER.size
        else:
            HEADER.pack_into(buf, at, MAGIC, flags, padded, 0, msg.arbitration_id, self._token, stamp)
            start = at + HEADER.size
            if n:
                buf[start:start + n] = data
            if padded > n:
                buf[start + n:start + padded] = bytes(padded - n)
            size = start + padded
        if self._corked:
            self._tx_fill = size
            return
        self._deliver(size, timeout, msg.arbitration_id)

    def cork(self) -> None:
        """Collect the following frames (in order) into one datagram until :meth:`uncork`."""
        if self._sock is None:
            raise can.CanOperationError(f"{self.channel_info}: cork() on a bus that was shut down")
        self._corked = True

    def uncork(self, timeout: Optional[float] = None) -> None:
        """Send the frames collected since :meth:`cork` as one datagram (errors as ``send``)."""
        self._corked = False
        size = self._tx_fill
        if size:
            self._tx_fill = 0
            self._deliver(size, timeout, -1)

    @property
    def corked(self) -> bool:
        return self._corked

    def _deliver(self, size: int, timeout: Optional[float], frame_id: int) -> None:
        """Send the first ``size`` bytes of the transmit buffer to every peer."""
        sock = self._sock
        if sock is None:
            raise can.CanOperationError(f"{self.channel_info}: send() on a bus that was shut down")
        view = self._tx_views[size]
        self._refresh_peers()
        full = self._full_peers
        full.clear()
        dead = self._dead_peers
        # Pass 1: never block, so one slow reader does not delay the others. Dead peers are
        # removed after the loop (no copy of the peer list per frame).
        for path in self._peers:
            try:
                sock.sendto(view, socket.MSG_DONTWAIT, path)
            except BlockingIOError:
                full.append(path)
            except (ConnectionRefusedError, FileNotFoundError):
                dead.append(path)
            except OSError as exc:
                raise can.CanOperationError(f"{self.channel_info}: send to {path} failed: {exc}") from exc
        if dead:
            for path in dead:
                self._remove_dead_peer(path)
            dead.clear()
        if not full:
            return
        # Pass 2: wait in the kernel (SO_SNDTIMEO) for peers whose queue was full.
        budget = self.send_timeout if timeout is None else max(float(timeout), 1e-6)
        deadline = time.monotonic() + budget
        for path in full:
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                remaining = 1e-6
            self._set_sndtimeo(remaining)
            try:
                sock.sendto(view, 0, path)
            except BlockingIOError:
                what = f"frame id 0x{frame_id:X}" if frame_id >= 0 else "batched frames"
                raise can.CanOperationError(
                    f"{self.channel_info}: receive queue of peer {os.path.basename(path)} stayed full for "
                    f"{budget * 1e3:.1f} ms ({what} not delivered to it); "
                    "is that process still reading?"
                ) from None
            except (ConnectionRefusedError, FileNotFoundError):
                self._remove_dead_peer(path)
            except OSError as exc:
                raise can.CanOperationError(f"{self.channel_info}: send to {path} failed: {exc}") from exc

    # ------------------------------------------------------------------ receive
    def recv(self, timeout: Optional[float] = None) -> Optional[can.Message]:
        """BusABC.recv, with a direct path where its loop has nothing to do: no software
        filters, and a poll (``timeout <= 0``) or a record left of the last datagram (lockstep
        batches: every tick's frames after the first). BusABC.recv reads the clock, logs
        each frame at level 9 and calls the filter match, ~1 us per frame here."""
        if self._filters is None and ((timeout is not None and timeout <= 0.0) or self._rx_off < self._rx_end):
            msg = self._recv_internal(0.0)[0]
            if msg is not None or (timeout is not None and timeout <= 0.0):
                return msg
        return super().recv(timeout)

    def _recv_internal(self, timeout: Optional[float]) -> tuple[Optional[can.Message], bool]:
        sock = self._sock
        if sock is None:
            raise can.CanOperationError(f"{self.channel_info}: recv() on a bus that was shut down")
        while self._rx_off < self._rx_end:       # records left of a batched datagram
            msg = self._decode_next()
            if msg is not None:
                return msg, False
        buf = self._rx_buf
        try:
            n = sock.recv_into(buf, MAX_BATCH, socket.MSG_DONTWAIT)
        except BlockingIOError:
            if timeout is not None and timeout <= 0.0:
                return None, False
            try:
                ready = select.select(self._rx_list, self._empty, self._empty, timeout)[0]
            except (OSError, ValueError) as exc:
                raise can.CanOperationError(f"{self.channel_info}: select failed: {exc}") from exc
            if not ready:
                return None, False
            try:
                n = sock.recv_into(buf, MAX_BATCH, socket.MSG_DONTWAIT)
            except BlockingIOError:
                return None, False
        except OSError as exc:
            raise can.CanOperationError(f"{self.channel_info}: receive failed: {exc}") from exc
        self._rx_off = 0
        self._rx_end = n
        while self._rx_off < self._rx_end:
            msg = self._decode_next()
            if msg is not None:
                return msg, False
        return None, False

    def _decode_next(self) -> Optional[can.Message]:
        """The record at the read offset of the last datagram; a malformed record rejects the
        rest of its datagram (counted once)."""
        buf = self._rx_buf
        off = self._rx_off
        end = self._rx_end
        if end - off < HEADER.size:
            self.rejected_datagrams += 1
            self._rx_off = end
            return None
        magic, flags, length, _reserved, arbitration_id, token, timestamp = HEADER.unpack_from(buf, off)
        remote = bool(flags & FLAG_REMOTE)
        payload = 0 if remote else length
        start = off + HEADER.size
        if magic != MAGIC or start + payload > end or length > 64:
            self.rejected_datagrams += 1
            self._rx_off = end
            return None
        self._rx_off = start + payload
        is_fd = bool(flags & FLAG_FD)
        if is_fd and not self.fd:
            self.dropped_fd_frames += 1
            return None
        # What can.Message(timestamp=..., ..., dlc=length, data=<bytearray slice>) stores, slot
        # by slot: its keyword handling and isinstance checks were a third of the receive cost
        # of a frame, and every lockstep tick receives several.
        msg = _new_message(can.Message)
        msg.timestamp = timestamp
        msg.arbitration_id = arbitration_id
        msg.is_extended_id = bool(flags & FLAG_EXTENDED)
        msg.is_remote_frame = remote
        msg.is_error_frame = False
        msg.channel = self.channel
        msg.is_fd = is_fd
        msg.is_rx = token != self._token
        msg.bitrate_switch = bool(flags & FLAG_BRS)
        msg.error_state_indicator = bool(flags & FLAG_ESI)
        msg.data = bytearray() if remote else buf[start:start + payload]
        msg.dlc = length
        return msg

    # ------------------------------------------------------------------ lifecycle
    def shutdown(self) -> None:
        """Close the socket and unlink its file (idempotent)."""
        sock, self._sock = self._sock, None
        if sock is not None:
            sock.close()
            try:
                os.unlink(self._path)
            except FileNotFoundError:
                pass
        super().shutdown()

    @staticmethod
    def _detect_available_configs() -> list[can.typechecking.AutoDetectedConfig]:
        base = default_socket_dir()
        try:
            names = sorted(os.listdir(base))
        except OSError:
            return []
        return [{"interface": "brdct_unix", "channel": name} for name in names if os.path.isdir(os.path.join(base, name))]
