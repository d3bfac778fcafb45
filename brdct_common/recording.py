"""Recording of CAN traffic and decoded signals, and reading recordings back.

- :class:`CanRecorder`: every frame to python-can's writers, by file suffix through
  ``can.Logger``: ``.blf`` (Vector binary logging format, ``BLFWriter``), ``.asc`` (Vector
  ASCII, ``ASCWriter``), ``.log`` (candump / can-utils, ``CanutilsLogWriter``) and ``.mf4``
  (ASAM MDF 4.1 bus logging, ``MF4Writer``; needs asammdf, the ``mdf`` extra). FD, BRS, ESI
  and the direction (``is_rx``) are kept in all four.
- :class:`RecordingBus`: a python-can bus wrapper that records every frame this node puts on
  the bus (``is_rx`` False) and takes off it (``is_rx`` True), lockstep frames included, the
  way a bus logger at the node's interface sees them.

What a recording holds (docs/recordings.md): one channel name for the whole bus
(``channel=``), absolute timestamps (``time_offset_s`` = the wall-clock Unix time of simulated
time 0 is added to every frame's simulated time, so BLF/ASC/MF4 headers carry the run's real
date and ``timestamp - time_offset_s`` is the simulated time), and the direction flag.
- :class:`SignalRecorder`: decoded signals to a columnar CSV file with a fixed header
  (``time_s`` first).
- :func:`read_can_log`, :func:`decode_log`, :func:`read_signals`: read recordings for
  experiments and end-to-end tests.

Batching: :class:`CanRecorder` copies each frame into a preallocated pool and hands the pool
to the writers in batches (:meth:`CanRecorder.write_pending`, batch full, ``flush``/``close``);
:class:`SignalRecorder` formats rows in batches (:meth:`SignalRecorder.write_pending`). The
loops call ``write_pending`` in their slack (``CanNode.idle_work``), off the tick path.

Buffering and exit paths: ``BLFWriter`` collects objects in a 128 KiB container and compresses
it when full or on ``stop()``; the file header (object count, file size) is only written by
``stop()``. ``CanRecorder.close()`` (idempotent) must therefore run on every exit path: use
the context manager, a ``finally`` block, or call it from the SIGINT/SIGTERM handler. A
process killed with SIGKILL loses the BLF container in memory; the ``.log`` file loses at
most the lines not yet flushed (``flush()`` flushes all writers, including the current BLF
container) and :func:`read_can_log` tolerates its truncated last line.
"""

from __future__ import annotations

import array
import io
import math
import os
import struct
import time
from dataclasses import dataclass, field
from typing import Any, Iterable, Iterator, Optional, Sequence

import can
import numpy as np

__all__ = [
    "CanRecorder",
    "RecordingBus",
    "SignalRecorder",
    "DecodedLog",
    "read_can_log",
    "decode_log",
    "read_signals",
    "CAN_FORMATS",
    "mf4_available",
]

CAN_FORMATS = ("blf", "asc", "log", "mf4")
#: where the python-can writers run: "inline" (in write_pending, in the caller's process) or
#: "process" (a writer process fed over a pipe: brdct_common.recording_process)
WRITER_MODES = ("inline", "process")


def mf4_available() -> bool:
    """True when python-can's MF4Writer can run here (asammdf importable: the ``mdf`` extra)."""
    try:
        import asammdf  # noqa: F401
    except ImportError:
        return False
    return True


def _batched_mf4_writer(path: str, batch_frames: int):
    """python-can's MF4Writer, fed data frames in batches.

    MF4Writer appends every frame with its own ``MDF4.extend`` call, ~1 ms per frame here (a
    0.5 ms tick carries ~3 frames): this subclass collects data frames into a preallocated
    array of MF4Writer's own record type (``can.io.mf4.STD_DTYPE``, the ASAM bus-logging
    ``CAN_DataFrame`` channel group) and extends the same group once per batch. The file's
    layout, header and field values are MF4Writer's; error and remote frames go to its own
    per-frame path (after the waiting batch, so each group stays in time order). The header's
    start time is the first frame's (MF4Writer takes the moment it was created).
    """
    from datetime import datetime

    from can.io import mf4
    from can.util import channel2int, len2dlc

    class BatchedMF4Writer(mf4.MF4Writer):
        def __init__(self, file, batch: int) -> None:
            super().__init__(file)
            self._batch = np.zeros(batch, dtype=mf4.STD_DTYPE)
            self._times = np.zeros(batch, dtype="<f8")
            self._n = 0
            self._started = False
            b = self._batch
            self._cols = tuple(b[f"CAN_DataFrame.{k}"] for k in
                               ("BusChannel", "ID", "IDE", "DLC", "DataLength", "DataBytes", "Dir", "EDL", "BRS", "ESI"))

        def on_message_received(self, msg: can.Message) -> None:
            if msg.is_remote_frame or msg.is_error_frame:
                self.write_batch()
                super().on_message_received(msg)
                return
            timestamp = msg.timestamp
            if timestamp is None:
                timestamp = self.last_timestamp
            else:
                if not self._started:
                    # MF4Writer dates the file when it is created; the first frame is the
                    # start of the measurement (same as ASC/BLF, and right for brdct convert)
                    self._started = True
                    self._start_time = self.last_timestamp = timestamp
                    self._mdf.header.start_time = datetime.fromtimestamp(timestamp).astimezone()
                self.last_timestamp = max(self.last_timestamp, timestamp)
            i = self._n
            ch, fid, ide, dlc, length, data, direction, edl, brs, esi = self._cols
            channel = channel2int(msg.channel)
            ch[i] = channel if channel is not None and 0 <= channel <= 255 else 0   # a uint8 field
            fid[i] = msg.arbitration_id
            ide[i] = msg.is_extended_id
            size = len(msg.data)
            length[i] = size
            data[i, :size] = np.frombuffer(msg.data, np.uint8)
            data[i, size:] = 0
            direction[i] = 0 if msg.is_rx else 1
            if msg.is_fd:
                dlc[i] = len2dlc(msg.dlc)
                esi[i], brs[i], edl[i] = msg.error_state_indicator, msg.bitrate_switch, 1
            else:
                dlc[i] = msg.dlc
                esi[i] = brs[i] = edl[i] = 0
            self._times[i] = timestamp - self._start_time
            self._n = i + 1
            if self._n == len(self._times):
                self.write_batch()

        def write_batch(self) -> None:
            n = self._n
            if n:
                self._mdf.extend(0, [(self._times[:n].copy(), None), (self._batch[:n].copy(), None)])
                self._n = 0

        def stop(self) -> None:
            self.write_batch()
            super().stop()

    return BatchedMF4Writer(path, batch_frames)


def _dated_asc_writer(path: str):
    """python-can's ASCWriter with the ``date`` header line of the first frame.

    ASCWriter writes ``date`` = the moment it was created and ``Begin Triggerblock`` = the
    first frame, with the frame times relative to the latter; python-can's own ASCReader (and
    CANalyzer) take ``date`` as the start, so a file written after its frames (brdct convert)
    or opened before the first frame is read back shifted. Rewriting the three header lines at
    the first frame (nothing else is in the file yet) makes both the same.

    python-can 4.6 also writes the header's milliseconds without zero padding (22:16:58.45
    for 045 ms), which its reader (``%f``) and CANoe read as 450 ms: one file in ten was
    read back up to 0.99 s late. The millisecond field is written with three digits here."""
    from datetime import datetime

    class DatedASCWriter(can.ASCWriter):
        @staticmethod
        def _format_header_datetime(dt: datetime) -> str:
            return dt.strftime(can.ASCWriter.FORMAT_DATE.format(f"{dt.microsecond // 1000:03d}"))

        def log_event(self, message: str, timestamp: Optional[float] = None) -> None:
            if not self.header_written and timestamp is not None:
                # the header has ms resolution: start the relative times on that ms grid, so
                # date + relative time is the frame's time to the file's 1 us resolution
                t0 = math.floor(timestamp * 1000.0) / 1000.0
                date = self._format_header_datetime(datetime.fromtimestamp(t0))
                self.file.seek(0)
                self.file.truncate()
                self.file.write(f"date {date}\nbase hex  timestamps absolute\ninternal events logged\n"
                                f"Begin Triggerblock {date}\n")
                self.header_written = True
                self.started = self.last_timestamp = t0
                super().log_event("Start of measurement", t0)
            super().log_event(message, timestamp)

    return DatedASCWriter(path)


#: one frame on the pipe to the writer process: timestamp [s, offset added], arbitration id,
#: flags (FLAG_*), dlc, data length, then 64 data bytes (fixed size: no framing needed)
WIRE = struct.Struct("<dIBBB64s")
FLAG_EXTENDED, FLAG_REMOTE, FLAG_ERROR, FLAG_FD, FLAG_RX, FLAG_BRS, FLAG_ESI = (1 << k for k in range(7))


def pack_wire_frame(buf: bytearray, at: int, m: can.Message, timestamp: float) -> None:
    """Write frame ``m`` at ``timestamp`` [s, offset added] as one WIRE record at byte ``at``
    (the parent's half of the pipe format; :func:`unpack_wire_frame` is the child's)."""
    flags = (m.is_extended_id and FLAG_EXTENDED) | (m.is_remote_frame and FLAG_REMOTE) \
        | (m.is_error_frame and FLAG_ERROR) | (m.is_fd and FLAG_FD) | (m.is_rx and FLAG_RX) \
        | (m.bitrate_switch and FLAG_BRS) | (m.error_state_indicator and FLAG_ESI)
    data = m.data
    WIRE.pack_into(buf, at, timestamp, m.arbitration_id, flags, m.dlc, len(data), bytes(data))


def unpack_wire_frame(data, at: int, msg: can.Message) -> tuple:
    """Fill ``msg`` from the WIRE record at byte ``at``; returns (timestamp [s], is_rx)."""
    ts, fid, flags, dlc, length, payload = WIRE.unpack_from(data, at)
    msg.arbitration_id = fid
    msg.is_extended_id = bool(flags & FLAG_EXTENDED)
    msg.is_remote_frame = bool(flags & FLAG_REMOTE)
    msg.is_error_frame = bool(flags & FLAG_ERROR)
    msg.is_fd = bool(flags & FLAG_FD)
    msg.bitrate_switch = bool(flags & FLAG_BRS)
    msg.error_state_indicator = bool(flags & FLAG_ESI)
    msg.dlc = dlc
    msg.data[:] = payload[:length]
    return ts, bool(flags & FLAG_RX)


class _WriterProcess:
    """The parent's end of the writer process (``python -m brdct_common.recording_process``).

    Why a process and not a thread: the writers are mostly Python code holding the GIL (BLF
    packs every object in Python, MF4 is numpy plus asammdf), and a thread holding the GIL delays
    the real-time loop's wake-up by up to the interpreter's switch interval (5 ms). A process has
    its own interpreter, is reset to SCHED_OTHER on all CPUs, so it only uses time the
    real-time loops leave, and it finishes the files even when this process is SIGKILLed (it
    reads until the end of the pipe). The pipe is non-blocking: what it cannot take now waits
    in ``backlog`` (never lost); past ``max_backlog`` bytes the write blocks (``blocked``
    counts it: the writer cannot keep up with the frame rate).
    """

    def __init__(self, paths: dict, writer_kwargs: dict, batch_frames: int, channel: str,
                 start_timeout_s: float = 120.0, max_backlog: int = 64 << 20) -> None:
        import json
        import select
        import subprocess
        import sys
        config = {"paths": paths, "writer_kwargs": writer_kwargs, "batch_frames": batch_frames,
                  "channel": channel}
        self.time_offset_s = 0.0
        self.proc = subprocess.Popen([sys.executable, "-m", "brdct_common.recording_process", json.dumps(config)],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, bufsize=0)
        self.fd = self.proc.stdin.fileno()
        self.max_backlog = max_backlog
        self.backlog = bytearray()
        self.blocked = 0
        self.bytes_sent = 0
        # the writers are opened in the child: wait for its "ready" (or its one-line error)
        out = self.proc.stdout.fileno()
        line = b""
        deadline = time.monotonic() + start_timeout_s
        while not line.endswith(b"\n"):
            remaining = deadline - time.monotonic()
            ready = select.select([out], [], [], max(0.0, remaining))[0] if remaining > 0 else []
            if not ready:
                self._abort()
                raise RuntimeError(f"CanRecorder: the writer process did not open its files within {start_timeout_s:.0f} s")
            chunk = os.read(out, 4096)
            if not chunk:
                break
            line += chunk
        text = line.decode(errors="replace").strip()
        if text != "ready":
            self._abort()
            raise ValueError(text or f"CanRecorder: the writer process exited {self.proc.returncode}")
        self.proc.stdout.close()
        os.set_blocking(self.fd, False)
        try:
            import fcntl
            fcntl.fcntl(self.fd, 1031, 1 << 20)     # F_SETPIPE_SZ: 1 MiB, ~13,000 frames in the pipe
        except OSError:
            pass
        self._buf = bytearray(WIRE.size * batch_frames)

    def _abort(self) -> None:
        try:
            self.proc.stdin.close()
        except OSError:
            pass
        try:
            self.proc.wait(timeout=30)
        except Exception:  # noqa: BLE001 - start-up failed already; do not leave it running
            self.proc.kill()
            self.proc.wait()

    def send(self, pool: list, n: int) -> None:
        """Pack ``pool[:n]`` and write it to the pipe (idle work: ~1 us per frame here)."""
        buf = self._buf
        size = WIRE.size
        offset = self.time_offset_s
        for i in range(n):
            m = pool[i]
            pack_wire_frame(buf, i * size, m, m.timestamp + offset)
        view = memoryview(buf)[:n * size]
        if self.backlog:
            self.backlog += view
            self._write_backlog()
            return
        try:
            k = os.write(self.fd, view)
        except BlockingIOError:
            k = 0
        self.bytes_sent += k
        if k < len(view):
            self.backlog += view[k:]
            if len(self.backlog) > self.max_backlog:
                self.blocked += 1
                self.drain()

    def _write_backlog(self) -> None:
        try:
            k = os.write(self.fd, self.backlog)
        except BlockingIOError:
            return
        self.bytes_sent += k
        del self.backlog[:k]
        if len(self.backlog) > self.max_backlog:
            self.blocked += 1
            self.drain()

    def drain(self) -> None:
        """Block until the backlog is in the pipe."""
        import select
        while self.backlog:
            select.select([], [self.fd], [], 1.0)
            try:
                k = os.write(self.fd, self.backlog)
            except BlockingIOError:
                continue
            self.bytes_sent += k
            del self.backlog[:k]

    def close(self, timeout_s: float = 300.0) -> None:
        """Send the rest, end the pipe and wait for the writer process to finish the files."""
        import subprocess
        try:
            self.drain()
        finally:
            try:
                self.proc.stdin.close()
            except OSError:
                pass
            try:
                rc = self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
                raise RuntimeError(f"CanRecorder: the writer process did not finish within {timeout_s:.0f} s") from None
        if rc != 0:
            raise RuntimeError(f"CanRecorder: the writer process exited {rc} (its error is on stderr)")


class CanRecorder:
    """Write every frame to one file per format in ``out_dir`` (``<basename>.<fmt>``).

    :param out_dir: directory (created if missing).
    :param basename: file stem, default ``"can"``.
    :param formats: subset of :data:`CAN_FORMATS`.
    :param writer_kwargs: optional ``{fmt: {kwarg: value}}`` passed to the python-can writer.
    :param channel: the one channel name of the bus, written on every frame (None: each
        frame's own ``channel``). A frame sent by this node carries the codec's channel, a
        received one the bus's; without one name can-utils' ``log2asc`` makes two channels.
    :param time_offset_s: added to every frame's timestamp when it is written [s]; None: the
        wall-clock Unix time when the files have been opened (what the processes use: their
        simulated time 0, so timestamps are absolute and MF4's header start, taken when its
        writer opens, is never after a frame).

    ``on_message(msg)`` is also available as ``on_message_received`` so the recorder can be
    used as a ``can.Listener`` with ``can.Notifier``; it keeps the frame's ``is_rx``.
    :meth:`record` sets the direction explicitly (:class:`RecordingBus`).
    """

    def __init__(
        self,
        out_dir: str | os.PathLike,
        basename: str = "can",
        formats: Sequence[str] = ("blf", "asc", "log"),
        writer_kwargs: Optional[dict] = None,
        batch_frames: int = 256,
        channel: Optional[str] = None,
        time_offset_s: Optional[float] = 0.0,
        writer: str = "inline",
    ) -> None:
        formats = tuple(formats)
        if writer not in WRITER_MODES:
            raise ValueError(f"CanRecorder: writer must be one of {', '.join(WRITER_MODES)}, got {writer!r}")
        if writer == "process" and channel is None:
            raise ValueError("CanRecorder: writer='process' needs the bus's channel name (channel=)")
        if not formats:
            raise ValueError("CanRecorder: formats must name at least one of " + ", ".join(CAN_FORMATS))
        for fmt in formats:
            if fmt not in CAN_FORMATS:
                raise ValueError(f"CanRecorder: unknown format {fmt!r}; expected one of {', '.join(CAN_FORMATS)}")
        if "mf4" in formats and not mf4_available():
            raise ValueError("CanRecorder: format 'mf4' needs the Python package asammdf "
                             "(pip install 'brdct[mdf]'; scripts/setup.sh installs it)")
        if time_offset_s is not None and not math.isfinite(time_offset_s):
            raise ValueError(f"CanRecorder: time_offset_s must be finite, got {time_offset_s!r}")
        self.channel = channel
        self.time_offset_s = 0.0 if time_offset_s is None else float(time_offset_s)
        os.makedirs(out_dir, exist_ok=True)
        self.paths = {fmt: os.path.join(os.fspath(out_dir), f"{basename}.{fmt}") for fmt in formats}
        self.frames = 0
        self._closed = False
        kwargs = writer_kwargs or {}
        self._writers: list = []
        # Frames waiting for the writers: a pool of preallocated Messages filled slot by slot
        # (the sender's Message is reused by its codec, so it is copied, never referenced).
        self.batch_frames = int(batch_frames)
        if self.batch_frames < 1:
            raise ValueError(f"CanRecorder: batch_frames must be >= 1, got {batch_frames!r}")
        self._pool = [can.Message(data=bytearray(64)) for _ in range(self.batch_frames)]
        self._pending = 0
        self.writer = writer
        self._process: Optional[_WriterProcess] = None
        if writer == "process":
            # the python-can writers run in a child process (brdct_common.recording_process);
            # this side only copies frames (record) and packs them into the pipe (write_pending)
            self._process = _WriterProcess(self.paths, kwargs, self.batch_frames, channel)
            if time_offset_s is None:      # the files are open now (the child said so)
                self.time_offset_s = time.time()
            self._process.time_offset_s = self.time_offset_s
            self._writer_channels = []
            return
        try:
            for fmt in formats:
                if fmt == "mf4":
                    self._writers.append(_batched_mf4_writer(self.paths[fmt], self.batch_frames))
                elif fmt == "asc" and not kwargs.get(fmt):
                    self._writers.append(_dated_asc_writer(self.paths[fmt]))
                else:
                    self._writers.append(can.Logger(self.paths[fmt], **kwargs.get(fmt, {})))
        except Exception:
            self.close()
            raise
        if time_offset_s is None:
            self.time_offset_s = time.time()
        # The text log keeps the name; BLF, ASC and MF4 store a channel number, which python-can
        # takes from the name's trailing digits (vcan0 -> 0): a name whose digits do not fit
        # their fields (a pid in a stand-in's channel name) is channel 0 there.
        number = None
        if channel is not None:
            from can.util import channel2int
            number = channel2int(channel)
            number = number if number is not None and 0 <= number <= 254 else 0
        self._writer_channels = [channel if fmt == "log" else number for fmt in formats]

    @property
    def closed(self) -> bool:
        return self._closed

    def stats(self) -> dict:
        """Where the writers ran and, for the writer process, how often the loop had to wait for
        it (``blocked``: backlog past its limit) and the bytes still waiting for the pipe."""
        p = self._process
        return {"writer": self.writer, "frames": self.frames,
                "blocked": p.blocked if p is not None else 0,
                "backlog_bytes": len(p.backlog) if p is not None else 0}

    def on_message(self, msg: can.Message) -> None:
        """Record one frame in every format, with the frame's own ``is_rx``.

        The frame is copied into a preallocated slot (no allocation, ~1 us); the writers see it
        at the next :meth:`write_pending` (the loops call it while they wait for the peer, off
        the tick path), when ``batch_frames`` frames are waiting, or on ``flush``/``close``.
        Files and their bytes are the same as writing each frame at once."""
        self.record(msg, msg.is_rx, msg.timestamp)

    def record(self, msg: can.Message, is_rx: bool, timestamp: float) -> None:
        """Record one frame with direction ``is_rx`` (False: this node sent it) at
        ``timestamp`` [s, before ``time_offset_s``]; see :meth:`on_message`."""
        if self._closed:
            raise ValueError(f"CanRecorder: on_message after close ({', '.join(self.paths.values())})")
        m = self._pool[self._pending]
        m.timestamp = timestamp
        m.arbitration_id = msg.arbitration_id
        m.is_extended_id = msg.is_extended_id
        m.is_remote_frame = msg.is_remote_frame
        m.is_error_frame = msg.is_error_frame
        m.channel = msg.channel
        m.dlc = msg.dlc
        data = msg.data
        if data is None:
            del m.data[:]
        else:
            m.data[:] = data
        m.is_fd = msg.is_fd
        m.is_rx = is_rx
        m.bitrate_switch = msg.bitrate_switch
        m.error_state_indicator = msg.error_state_indicator
        self._pending += 1
        self.frames += 1
        if self._pending == self.batch_frames:
            self.write_pending()

    on_message_received = on_message

    @property
    def pending(self) -> int:
        """Frames recorded but not yet handed to the writers."""
        return self._pending

    def write_pending(self) -> int:
        """Hand every waiting frame to the writers, in order; returns how many."""
        n = self._pending
        if n == 0 or self._closed:
            return 0
        if self._process is not None:
            self._process.send(self._pool, n)
            self._pending = 0
            return n
        pool = self._pool
        writers = self._writers
        offset = self.time_offset_s
        channels = self._writer_channels
        for i in range(n):
            m = pool[i]
            # here, not in record(): the sum is a new float, and record() runs on the tick path
            m.timestamp += offset
            for writer, channel in zip(writers, channels):
                if channel is not None:
                    m.channel = channel
                writer.on_message_received(m)
        for writer in writers:
            write_batch = getattr(writer, "write_batch", None)
            if write_batch is not None:
                write_batch()
        self._pending = 0
        return n

    def flush(self) -> None:
        """Push buffered data to the files (also writes the current BLF container)."""
        if self._closed:
            return
        self.write_pending()
        if self._process is not None:
            self._process.drain()       # into the pipe; the writer process writes the files
            return
        for writer in self._writers:
            if isinstance(writer, can.BLFWriter):
                # BLFWriter has no public "write the pending container" call; _flush() is what
                # it uses itself when a container is full.
                writer._flush()
            writer.file.flush()

    def close(self) -> None:
        """Finish and close every file (idempotent; safe from a signal handler or finally)."""
        if self._closed:
            return
        first_error: Optional[BaseException] = None
        try:
            self.write_pending()
        except Exception as exc:  # still finish the files
            first_error = exc
        self._closed = True
        if self._process is not None:
            try:
                self._process.close()   # end of the pipe: the writer process finishes the files
            except Exception as exc:
                first_error = first_error or exc
        for writer in self._writers:
            try:
                writer.stop()
            except Exception as exc:  # close the remaining files before reporting
                first_error = first_error or exc
        if first_error is not None:
            raise first_error

    stop = close

    def __enter__(self) -> "CanRecorder":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class RecordingBus:
    """A python-can bus that records, in ``recorder``, every frame sent through it (``is_rx``
    False) and every frame received from it (``is_rx`` True): the node's whole traffic in the
    order the node saw it, lockstep frames included (``BrdctLockstepOnly`` in the DBC; filter
    them by id, ``brdct convert --drop-lockstep``). A frame whose ``send`` raised is not
    recorded: it never reached the bus.

    ``clock``: optional callable returning the node's loop time [s] (lockstep: simulated time);
    received frames are recorded at ``clock()`` instead of the bus's receive stamp, so sent and
    received frames share one time base on every bus kind (SocketCAN stamps with the kernel's
    wall clock). Sent frames are recorded at their ``timestamp`` (the loop sets it).

    Everything else (``shutdown``, ``cork``/``uncork``, ``channel_info``, ...) is the wrapped
    bus's: ``hasattr(recording_bus, "cork")`` is True exactly when the wrapped bus batches.
    Per frame this adds one call and one slot copy (:meth:`CanRecorder.record`), no allocation.
    """

    def __init__(self, bus: can.BusABC, recorder: "CanRecorder", clock=None) -> None:
        self.bus = bus
        self.recorder = recorder
        self.clock = clock

    def send(self, msg: can.Message, timeout: Optional[float] = None) -> None:
        self.bus.send(msg, timeout)
        self.recorder.record(msg, False, msg.timestamp)

    def recv(self, timeout: Optional[float] = None) -> Optional[can.Message]:
        msg = self.bus.recv(timeout)
        if msg is not None:
            clock = self.clock
            self.recorder.record(msg, True, msg.timestamp if clock is None else clock())
        return msg

    def __getattr__(self, name: str):
        # only reached for names this class does not define: the wrapped bus answers
        return getattr(self.__dict__["bus"], name)


class SignalRecorder:
    """Columnar CSV of decoded signals: header ``time_s,<columns...>``, one row per sample.

    Per row the caller fills a preallocated row (``recorder.row``, a C-double ``array``, or any
    sequence of floats of the same length) with ``row[0] = time_s`` and the columns in order, then calls
    :meth:`append`. Rows are copied into a fixed-size in-memory chunk of C doubles (no
    allocation per row) and formatted (``%.17g``, bit-exact) in small batches, never all at
    once in one tick:

    - :meth:`write_pending` formats the rows appended so far; a loop calls it where it would
      otherwise wait (lockstep: while the peer computes; real time: in the slack before the
      next deadline), i.e. off the tick path;
    - without such calls, a full chunk is handed over to a second chunk and each later
      :meth:`append` formats ``drain_rows`` of its rows, so no single tick pays for a whole
      chunk (a 2000-row chunk of 46 columns costs ~50 ms to format);
    - :meth:`flush` and :meth:`close` write everything.

    The file's bytes are those of ``numpy.savetxt(fmt="%.17g", delimiter=",")`` row by row.

    :param path: CSV file path (overwritten).
    :param columns: column names after ``time_s`` (unique, no commas); a leading ``"time_s"``
        in ``columns`` is accepted and not duplicated.
    :param chunk_rows: rows per chunk (default 2000 = 1 s at 0.5 ms).
    :param drain_rows: rows of a handed-over chunk formatted per append (default 2).
    """

    def __init__(self, path: str | os.PathLike, columns: Sequence[str], chunk_rows: int = 2000,
                 drain_rows: int = 2) -> None:
        columns = tuple(str(c) for c in columns)
        if not columns:
            raise ValueError("SignalRecorder: columns must not be empty")
        # Accept the column list with or without the leading "time_s".
        names = columns if columns[0] == "time_s" else ("time_s",) + columns
        if len(set(names)) != len(names):
            raise ValueError(f"SignalRecorder: duplicate column names in {names!r}")
        for name in names:
            if "," in name or "\n" in name or not name:
                raise ValueError(f"SignalRecorder: invalid column name {name!r}")
        if chunk_rows < 1:
            raise ValueError(f"SignalRecorder: chunk_rows must be >= 1, got {chunk_rows!r}")
        if drain_rows < 1:
            raise ValueError(f"SignalRecorder: drain_rows must be >= 1, got {drain_rows!r}")
        self.path = os.fspath(path)
        self.columns = names
        self.width = len(names)
        self.chunk_rows = int(chunk_rows)
        self.drain_rows = int(drain_rows)
        # C doubles: append copies this row into the chunk with one memcpy (slice assignment of
        # an array of the same type) instead of a Python loop over every value
        self.row = array.array("d", bytes(8 * self.width))
        self._row_fmt = ",".join(["%.17g"] * self.width) + "\n"
        # C doubles, so a stored row keeps no Python float objects alive (allocation-free).
        # Two chunks: the one being filled, and a full one whose rows are still being written.
        self._chunk = array.array("d", bytes(8 * self.width * self.chunk_rows))
        self._other = array.array("d", bytes(8 * self.width * self.chunk_rows))
        self._fill = 0       # rows in the chunk being filled
        self._done = 0       # ... of which already written
        self._old_fill = 0   # rows in the handed-over chunk
        self._old_done = 0   # ... of which already written
        self.rows_written = 0
        self._file = open(self.path, "w", encoding="ascii", newline="\n")
        self._file.write(",".join(names) + "\n")
        self._file.flush()
        self._closed = False

    def append(self, row: Sequence[float]) -> None:
        """Copy one row (``time_s`` first, then the columns; exactly ``width`` floats) into the chunk."""
        w = self.width
        k = self._fill * w
        if row is self.row:
            self._chunk[k:k + w] = row     # own array: same width and type, one memcpy
        else:
            if len(row) != w:
                raise ValueError(f"SignalRecorder.append: row has {len(row)} values, expected {w} ({', '.join(self.columns)})")
            chunk = self._chunk
            for value in row:
                chunk[k] = value
                k += 1
        self._fill += 1
        if self._fill == self.chunk_rows:
            self._hand_over()
        elif self._old_done < self._old_fill:
            self._write_old(self.drain_rows)

    def _rows(self, chunk, start: int, stop: int) -> None:
        w = self.width
        self._file.write((self._row_fmt * (stop - start)) % tuple(chunk[start * w:stop * w]))
        self.rows_written += stop - start

    def _write_old(self, max_rows: int) -> int:
        start = self._old_done
        stop = min(self._old_fill, start + max_rows)
        if stop > start:
            self._rows(self._other, start, stop)
            self._old_done = stop
        return stop - start

    def _hand_over(self) -> None:
        """The chunk is full: finish the previous one (if rows are still waiting), then swap."""
        self._write_old(self._old_fill)
        self._chunk, self._other = self._other, self._chunk
        self._old_fill, self._old_done = self._fill, self._done
        self._fill = self._done = 0

    @property
    def pending(self) -> int:
        """Rows appended but not yet written to the file."""
        return self._old_fill - self._old_done + self._fill - self._done

    def write_pending(self, max_rows: int | None = None) -> int:
        """Format and write up to ``max_rows`` (default all) appended rows, oldest first (the
        file is not flushed); returns how many."""
        if self._closed:
            return 0
        budget = self.pending if max_rows is None else int(max_rows)
        n = self._write_old(budget)
        start = self._done
        stop = min(self._fill, start + budget - n)
        if stop > start:
            self._rows(self._chunk, start, stop)
            self._done = stop
            n += stop - start
        return n

    def flush(self) -> None:
        """Write every appended row and flush the file."""
        if self._closed:
            return
        self.write_pending()
        self._file.flush()

    def close(self) -> None:
        """Write remaining rows and close (idempotent)."""
        if self._closed:
            return
        try:
            self.write_pending()
        finally:
            self._closed = True
            self._file.close()

    def __enter__(self) -> "SignalRecorder":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def read_signals(path: str | os.PathLike) -> dict:
    """Read a :class:`SignalRecorder` CSV into ``{column: numpy array}``.

    A last line without its newline (process killed mid-write) is ignored; any other line
    with the wrong number of fields is an error naming the line.
    """
    with open(path, encoding="ascii") as f:
        header = f.readline()
        text = f.read()
    if not header.endswith("\n"):
        raise ValueError(f"read_signals: {path}: no complete header line")
    names = header.rstrip("\n").split(",")
    if not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]  # drop the truncated last line
    rows = []
    for number, line in enumerate(text.split("\n")[:-1], start=2):
        fields = line.split(",")
        if len(fields) != len(names):
            raise ValueError(f"read_signals: {path}: line {number} has {len(fields)} fields, header has {len(names)}")
        try:
            rows.append([float(x) for x in fields])
        except ValueError as exc:
            raise ValueError(f"read_signals: {path}: line {number}: {exc}") from None
    data = np.array(rows, dtype=float).reshape(-1, len(names))
    return {name: data[:, i].copy() for i, name in enumerate(names)}


def _iter_log(path: str | os.PathLike, problems: Optional[list]) -> Iterator[can.Message]:
    """Messages of a recording; a truncated tail is reported in ``problems`` (or raised)."""
    path = os.fspath(path)
    if path.endswith(".log"):
        with open(path, encoding="ascii", errors="replace") as f:
            text = f.read()
        if text and not text.endswith("\n"):
            cut = text.rfind("\n") + 1
            if problems is None:
                raise ValueError(f"read_can_log: {path}: truncated last line {text[cut:]!r}")
            problems.append(f"{path}: truncated last line {text[cut:]!r} ignored")
            text = text[:cut]
        reader: Iterable[can.Message] = can.CanutilsLogReader(io.StringIO(text))
    elif path.endswith(".asc"):
        reader = can.LogReader(path, relative_timestamp=False)
    else:
        reader = can.LogReader(path)
    try:
        for msg in reader:
            yield msg
    except Exception as exc:  # corrupt or truncated tail (e.g. BLF of a killed process)
        if problems is None:
            raise
        problems.append(f"{path}: reading stopped: {type(exc).__name__}: {exc}")
    finally:
        stop = getattr(reader, "stop", None)
        if stop is not None:
            stop()


def read_can_log(path: str | os.PathLike, strict: bool = True) -> Iterator[can.Message]:
    """Iterate the frames of a ``.log``/``.blf``/``.asc`` (any format ``can.LogReader`` opens).

    With ``strict=False`` a truncated last line / unreadable tail ends the iteration silently
    instead of raising.
    """
    return _iter_log(path, None if strict else [])


@dataclass
class DecodedLog:
    """Result of :func:`decode_log`.

    ``messages[name]`` maps signal name -> array of physical values, plus ``"timestamp_s"``
    (frame timestamps in s). Counters tell what was not decoded.
    """

    messages: dict = field(default_factory=dict)
    frames_total: int = 0
    frames_decoded: int = 0
    frames_unknown_id: int = 0
    frames_failed: int = 0
    problems: list = field(default_factory=list)

    def __getitem__(self, name: str) -> dict:
        return self.messages[name]

    def __contains__(self, name: object) -> bool:
        return name in self.messages


def decode_log(path: str | os.PathLike, db: Any, max_problems: int = 20) -> DecodedLog:
    """Decode every frame of a recording with the cantools database ``db``.

    Unknown ids are counted in ``frames_unknown_id``; frames cantools cannot decode (wrong
    length, ...) in ``frames_failed`` with the first ``max_problems`` reasons in ``problems``.
    A truncated last line is tolerated and noted in ``problems``.
    """
    result = DecodedLog()
    columns: dict = {}
    for msg in _iter_log(path, result.problems):
        result.frames_total += 1
        try:
            definition = db.get_message_by_frame_id(msg.arbitration_id)
        except KeyError:
            result.frames_unknown_id += 1
            continue
        try:
            values = definition.decode(bytes(msg.data), decode_choices=False)
        except Exception as exc:
            result.frames_failed += 1
            if len(result.problems) < max_problems:
                result.problems.append(
                    f"frame id 0x{msg.arbitration_id:X} ({definition.name}) at t={msg.timestamp:.6f} s: {type(exc).__name__}: {exc}"
                )
            continue
        cols = columns.get(definition.name)
        if cols is None:
            cols = {"timestamp_s": []}
            for sig in definition.signals:
                cols[sig.name] = []
            columns[definition.name] = cols
        cols["timestamp_s"].append(msg.timestamp)
        for name, value in values.items():
            cols[name].append(float(value))
        result.frames_decoded += 1
    for name, cols in columns.items():
        result.messages[name] = {sig: np.asarray(vals, dtype=float) for sig, vals in cols.items()}
    return result


def export_decoded_csv(log_path: str | os.PathLike, db: Any, out_dir: str | os.PathLike) -> list:
    """Decode a recording and write one columnar CSV per message (``<out_dir>/<MESSAGE>.csv``,
    ``timestamp_s`` first, physical values in DBC units). Returns the paths written."""
    decoded = decode_log(log_path, db)
    os.makedirs(out_dir, exist_ok=True)
    written = []
    for name, cols in decoded.messages.items():
        path = os.path.join(os.fspath(out_dir), f"{name}.csv")
        names = list(cols)
        data = np.column_stack([np.asarray(cols[n], dtype=float) for n in names])
        np.savetxt(path, data, delimiter=",", header=",".join(names), comments="", fmt="%.9g")
        written.append(path)
    return written
