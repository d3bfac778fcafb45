"""Allocation-free CAN message codecs built from the DBC at start-up.

cantools' ``Message.encode/decode`` create dicts and bit-level intermediates per call; the
0.5 ms firmware/plant ticks need per-frame code that only touches plain floats/ints and
preallocated objects.  :class:`MessageCodec` is compiled once from a cantools ``Message``:
each signal becomes an entry in preallocated parallel lists (kind, byte offset, struct or
mask/shift, scale, offset, raw limits).  The class methods ``encode``/``validate`` loop over
them (the readable reference); at build, a specialised version of both with every constant
inlined is generated (``codec.source``) and bound on the instance, shadowing the class
methods.  Generating code at start-up is the technique of ``collections.namedtuple`` and
``dataclasses``; tests check the generated and generic versions agree bit for bit.

Layout rule (checked at build by :func:`brdct_common.dbc.signal_layout_error`): little-endian
integer signals, each either byte-aligned with 8, 16 or 32 bits (precompiled
``struct.Struct`` ``pack_into``/``unpack_from``) or inside a single byte (mask and shift).

Per-frame API:

- fill ``codec.values[i]`` (physical units, index from :meth:`MessageCodec.index` at start-up),
  call :meth:`MessageCodec.encode`, send the returned (reused) ``can.Message``;
- :meth:`MessageCodec.decode` (or :meth:`validate` + :meth:`commit`, used by the receive
  monitor to check the alive counter before committing) to read a received frame.
"""

from __future__ import annotations

import math
import struct
import types

import can

from brdct_common.dbc import message_timing, signal_layout_error, MessageTiming
from brdct_common.e2e import e2e_crc, next_counter

DECODE_OK = 0
DECODE_BAD_LENGTH = 1
DECODE_CRC_ERROR = 2
DECODE_OUT_OF_RANGE = 3

DECODE_RESULT_NAMES = ("OK", "BAD_LENGTH", "CRC_ERROR", "OUT_OF_RANGE")

_KIND_STRUCT = 0
_KIND_BITS = 1

_STRUCT_FORMATS = {(8, False): "<B", (8, True): "<b", (16, False): "<H", (16, True): "<h",
                   (32, False): "<I", (32, True): "<i"}


class CodecLayoutError(ValueError):
    """A DBC message or signal the codec cannot represent (names message and signal)."""


def _raw_bounds(signal) -> tuple[int, int]:
    """Raw integer range accepted on receive / produced on send for ``signal``.

    Intersection of the DBC physical range (converted to raw with a 1e-9 tolerance so that
    e.g. 65535 * 1e-6 is not rejected as > 0.065535 by float rounding) and the bit range.
    """
    if signal.is_signed:
        lo, hi = -(1 << (signal.length - 1)), (1 << (signal.length - 1)) - 1
    else:
        lo, hi = 0, (1 << signal.length) - 1
    if signal.minimum is not None and signal.maximum is not None:
        a = (signal.minimum - signal.offset) / signal.scale
        b = (signal.maximum - signal.offset) / signal.scale
        if a > b:
            a, b = b, a
        lo = max(lo, math.ceil(a - 1e-9))
        hi = min(hi, math.floor(b + 1e-9))
    return lo, hi


class MessageCodec:
    """Encoder/decoder of one DBC message with preallocated storage.

    Attributes (all set at build): frame_id, name, length (bytes), is_fd, e2e, cycle_s,
    timeout_s, lockstep_only, signal_names (tuple, DBC order), values (list of float, physical
    units, one per signal in DBC order), buffer (bytearray(length) holding the last encoded
    frame), message (the one can.Message reused for every send, data bound to buffer),
    clamp_count (values clamped to [min, max] on encode), nonfinite_count (NaN/inf on encode),
    last_bad_signal (index of the most recent clamped/non-finite/out-of-range signal, -1 if
    none yet), counter (alive counter of the last validated received frame, -1 before),
    tx_counter (alive counter of the last encoded frame, -1 before).
    """

    def __init__(self, message, timing: MessageTiming | None = None):
        if timing is None:
            timing = message_timing(message)
        self.frame_id = int(message.frame_id)
        if message.is_extended_frame:
            raise CodecLayoutError(f"message {message.name}: extended ids are not supported")
        self.name = message.name
        self.length = int(message.length)
        self.is_fd = bool(message.is_fd)
        self.e2e = bool(timing.e2e)
        self.cycle_s = timing.cycle_s
        self.timeout_s = timing.timeout_s
        self.lockstep_only = timing.lockstep_only
        self.timing = timing
        signals = list(message.signals)
        n = len(signals)
        self.signal_names = tuple(s.name for s in signals)
        self._index = {s.name: i for i, s in enumerate(signals)}
        self.values = [0.0] * n
        self._scratch = [0.0] * n
        self.buffer = bytearray(self.length)
        self.message = can.Message(arbitration_id=self.frame_id, is_extended_id=False,
                                   is_fd=self.is_fd, bitrate_switch=self.is_fd,
                                   dlc=self.length, data=self.buffer)
        if self.message.data is not self.buffer:  # python-can copies non-bytearray data
            raise RuntimeError("python-can did not bind the preallocated buffer")
        self.clamp_count = 0
        self.nonfinite_count = 0
        self.last_bad_signal = -1
        self.counter = -1
        self.tx_counter = -1

        kinds, offsets, structs, masks, shifts, keeps, signed = [], [], [], [], [], [], []
        scales, offs, mins, maxs, raw_lo, raw_hi, halfs, zero_phys = [], [], [], [], [], [], [], []
        for s in signals:
            err = signal_layout_error(message, s)
            if err:
                raise CodecLayoutError(err)
            lo, hi = _raw_bounds(s)
            if lo > hi:
                raise CodecLayoutError(f"message {message.name} signal {s.name}: empty raw range")
            mn = s.minimum if s.minimum is not None else lo * s.scale + s.offset
            mx = s.maximum if s.maximum is not None else hi * s.scale + s.offset
            mn, mx = float(min(mn, mx)), float(max(mn, mx))
            byte = s.start // 8
            if s.start % 8 == 0 and s.length in (8, 16, 32):
                kinds.append(_KIND_STRUCT)
                structs.append(struct.Struct(_STRUCT_FORMATS[(s.length, bool(s.is_signed))]))
                masks.append(0)
                shifts.append(0)
                keeps.append(0)
            else:
                kinds.append(_KIND_BITS)
                structs.append(None)
                mask = (1 << s.length) - 1
                shift = s.start % 8
                masks.append(mask)
                shifts.append(shift)
                keeps.append(0xFF ^ (mask << shift))
            offsets.append(byte)
            signed.append(bool(s.is_signed))
            halfs.append(1 << (s.length - 1))
            scales.append(float(s.scale))
            offs.append(float(s.offset))
            mins.append(mn)
            maxs.append(mx)
            raw_lo.append(lo)
            raw_hi.append(hi)
            zero_phys.append(min(max(0.0, mn), mx))
        self._n = n
        self._kinds = kinds
        self._offsets = offsets
        self._structs = structs
        self._masks = masks
        self._shifts = shifts
        self._keeps = keeps
        self._signed = signed
        self._halfs = halfs
        self._scales = scales
        self._offs = offs
        self.minimum = mins
        self.maximum = maxs
        self._raw_lo = raw_lo
        self._raw_hi = raw_hi
        self._zero_phys = zero_phys
        self._range = range(n)  # preallocated: iterating a range object allocates only its iterator

        self._crc_index = self._index.get("Crc", -1)
        self._counter_index = self._index.get("Counter", -1)
        if self.e2e and (self._crc_index < 0 or self._counter_index < 0):
            raise CodecLayoutError(f"message {self.name}: E2E message without Crc/Counter signal")
        # Specialised per-frame functions (constants inlined, loop unrolled); they shadow the
        # generic class methods encode/validate, which remain the readable reference.
        self.source = _generate_source(self)
        namespace = {"e2e_crc": e2e_crc, "next_counter": next_counter,
                     "_msg": self.message}
        for i, st in enumerate(structs):
            if st is not None:
                namespace[f"pack{i}"] = st.pack_into
                namespace[f"unpack{i}"] = st.unpack_from
        exec(compile(self.source, f"<codec {self.name}>", "exec"), namespace)
        self.encode = types.MethodType(namespace["encode"], self)
        self.validate = types.MethodType(namespace["validate"], self)

    def index(self, signal_name: str) -> int:
        """Position of ``signal_name`` in :attr:`values` (start-up only)."""
        try:
            return self._index[signal_name]
        except KeyError:
            raise KeyError(f"message {self.name} has no signal {signal_name!r}; known signals: "
                           f"{', '.join(self.signal_names)}") from None

    def __repr__(self) -> str:
        return f"MessageCodec({self.name}, id=0x{self.frame_id:03X}, {self.length} B, e2e={self.e2e})"

    # ------------------------------------------------------------------ per-frame, allocation-free
    def _nonfinite(self, i: int) -> float:
        """Cold path of encode: signal ``i`` is NaN/inf; count it and return the clamp of 0."""
        self.nonfinite_count += 1
        self.last_bad_signal = i
        v = self._zero_phys[i]
        self.values[i] = v
        return v

    def _clamp(self, i: int, limit: float) -> float:
        """Cold path of encode: signal ``i`` is outside [min, max]; count it, return ``limit``."""
        self.clamp_count += 1
        self.last_bad_signal = i
        self.values[i] = limit
        return limit

    def encode(self) -> can.Message:
        """Write :attr:`values` into :attr:`buffer` and return the reused :attr:`message`.

        Values are clamped to the DBC [min, max] (counted in clamp_count); NaN/inf become the
        clamp of 0.0 (counted in nonfinite_count).  For E2E messages the alive counter and CRC
        are produced here; whatever the caller put in values[Counter]/values[Crc] is replaced.
        """
        values = self.values
        buf = self.buffer
        kinds = self._kinds
        offsets = self._offsets
        structs = self._structs
        mins = self.minimum
        maxs = self.maximum
        scales = self._scales
        offs = self._offs
        raw_lo = self._raw_lo
        raw_hi = self._raw_hi
        e2e = self.e2e
        crc_i = self._crc_index
        cnt_i = self._counter_index
        if e2e:
            c = next_counter(self.tx_counter)
            self.tx_counter = c
            values[cnt_i] = c + 0.0
        for i in self._range:
            if e2e and i == crc_i:
                continue
            v = values[i]
            if v - v != 0.0:  # NaN or +-inf
                self.nonfinite_count += 1
                self.last_bad_signal = i
                v = self._zero_phys[i]
                values[i] = v
            elif v < mins[i]:
                self.clamp_count += 1
                self.last_bad_signal = i
                v = mins[i]
                values[i] = v
            elif v > maxs[i]:
                self.clamp_count += 1
                self.last_bad_signal = i
                v = maxs[i]
                values[i] = v
            raw = round((v - offs[i]) / scales[i])
            if raw < raw_lo[i]:
                raw = raw_lo[i]
            elif raw > raw_hi[i]:
                raw = raw_hi[i]
            if kinds[i] == _KIND_STRUCT:
                structs[i].pack_into(buf, offsets[i], raw)
            else:
                b = offsets[i]
                buf[b] = (buf[b] & self._keeps[i]) | ((raw & self._masks[i]) << self._shifts[i])
        if e2e:
            crc = e2e_crc(self.frame_id, buf, self.length)
            buf[0] = crc
            values[crc_i] = crc + 0.0
        return self.message

    def validate(self, data, length: int) -> int:
        """Check and decode ``data`` into the internal scratch list without touching values.

        Returns DECODE_OK / DECODE_BAD_LENGTH / DECODE_CRC_ERROR / DECODE_OUT_OF_RANGE.  On OK
        :attr:`counter` holds the received alive counter (E2E messages) and :meth:`commit`
        publishes the decoded values.  On OUT_OF_RANGE :attr:`last_bad_signal` names the signal.
        """
        if length != self.length or len(data) < length:
            return DECODE_BAD_LENGTH
        if self.e2e and e2e_crc(self.frame_id, data, length) != data[0]:
            return DECODE_CRC_ERROR
        out = self._scratch
        kinds = self._kinds
        offsets = self._offsets
        structs = self._structs
        scales = self._scales
        offs = self._offs
        raw_lo = self._raw_lo
        raw_hi = self._raw_hi
        for i in self._range:
            if kinds[i] == _KIND_STRUCT:
                raw = structs[i].unpack_from(data, offsets[i])[0]
            else:
                raw = (data[offsets[i]] >> self._shifts[i]) & self._masks[i]
                if self._signed[i] and raw >= self._halfs[i]:
                    raw -= self._halfs[i] << 1
            if raw < raw_lo[i] or raw > raw_hi[i]:
                self.last_bad_signal = i
                return DECODE_OUT_OF_RANGE
            out[i] = raw * scales[i] + offs[i]
        if self.e2e:
            self.counter = data[1] & 0x0F
        return DECODE_OK

    def commit(self) -> None:
        """Publish the values of the last frame that :meth:`validate` accepted."""
        self.values[:] = self._scratch

    def decode(self, data, length: int) -> int:
        """Validate ``data`` (``length`` bytes) and, if OK, store the physical values.

        Rejected frames leave :attr:`values` with the previous frame's contents.
        """
        rc = self.validate(data, length)
        if rc == DECODE_OK:
            self.values[:] = self._scratch
        return rc


def _generate_source(codec: MessageCodec) -> str:
    """Python source of ``encode(self)`` and ``validate(self, data, length)`` for ``codec``.

    Same semantics as the generic :meth:`MessageCodec.encode` / :meth:`MessageCodec.validate`
    (cross-checked by tests/test_codec.py) with every per-signal constant inlined, which
    removes the list indexing and kind dispatch of the generic loop (about 2x faster).
    Kept in ``codec.source`` for inspection.
    """
    n = codec._n
    crc_i = codec._crc_index if codec.e2e else -1
    cnt_i = codec._counter_index if codec.e2e else -1
    enc = ["def encode(self):", "    values = self.values", "    buf = self.buffer"]
    if codec.e2e:
        enc += ["    c = next_counter(self.tx_counter)", "    self.tx_counter = c",
                f"    values[{cnt_i}] = c + 0.0"]
    for i in range(n):
        if i == crc_i:
            continue
        mn, mx = codec.minimum[i], codec.maximum[i]
        off, scale = codec._offs[i], codec._scales[i]
        enc += [f"    v = values[{i}]",
                "    if v - v != 0.0:",
                f"        v = self._nonfinite({i})",
                f"    elif v < {mn!r}:",
                f"        v = self._clamp({i}, {mn!r})",
                f"    elif v > {mx!r}:",
                f"        v = self._clamp({i}, {mx!r})"]
        if off == 0.0 and scale == 1.0:
            enc.append("    raw = round(v)")
        elif off == 0.0:
            enc.append(f"    raw = round(v / {scale!r})")
        else:
            enc.append(f"    raw = round((v - {off!r}) / {scale!r})")
        lo, hi = codec._raw_lo[i], codec._raw_hi[i]
        enc += [f"    if raw < {lo}:", f"        raw = {lo}",
                f"    elif raw > {hi}:", f"        raw = {hi}"]
        b = codec._offsets[i]
        if codec._kinds[i] == _KIND_STRUCT:
            enc.append(f"    pack{i}(buf, {b}, raw)")
        else:
            enc.append(f"    buf[{b}] = (buf[{b}] & {codec._keeps[i]}) | "
                       f"((raw & {codec._masks[i]}) << {codec._shifts[i]})")
    if codec.e2e:
        enc += [f"    crc = e2e_crc({codec.frame_id}, buf, {codec.length})", "    buf[0] = crc",
                f"    values[{crc_i}] = crc + 0.0"]
    enc.append("    return _msg")

    val = ["def validate(self, data, length):",
           f"    if length != {codec.length} or len(data) < {codec.length}:",
           f"        return {DECODE_BAD_LENGTH}"]
    if codec.e2e:
        val += [f"    if e2e_crc({codec.frame_id}, data, {codec.length}) != data[0]:",
                f"        return {DECODE_CRC_ERROR}"]
    val.append("    out = self._scratch")
    for i in range(n):
        b = codec._offsets[i]
        if codec._kinds[i] == _KIND_STRUCT:
            val.append(f"    raw = unpack{i}(data, {b})[0]")
        else:
            val.append(f"    raw = (data[{b}] >> {codec._shifts[i]}) & {codec._masks[i]}")
            if codec._signed[i]:
                half = codec._halfs[i]
                val += [f"    if raw >= {half}:", f"        raw -= {2 * half}"]
        lo, hi = codec._raw_lo[i], codec._raw_hi[i]
        val += [f"    if raw < {lo} or raw > {hi}:", f"        self.last_bad_signal = {i}",
                f"        return {DECODE_OUT_OF_RANGE}"]
        off, scale = codec._offs[i], codec._scales[i]
        if off == 0.0:
            val.append(f"    out[{i}] = raw * {scale!r}")
        else:
            val.append(f"    out[{i}] = raw * {scale!r} + {off!r}")
    if codec.e2e:
        val.append("    self.counter = data[1] & 15")
    val.append(f"    return {DECODE_OK}")
    return "\n".join(enc) + "\n\n\n" + "\n".join(val) + "\n"


class Codebook:
    """All message codecs of a database, seen from one node.

    by_id: dict frame_id -> MessageCodec; by_name: dict name -> MessageCodec; codecs: list in
    DBC order; tx: codecs the node sends (node in the message's senders); rx: codecs the node
    receives (node in any signal's receivers).
    """

    def __init__(self, db, node: str):
        known = [n.name for n in db.nodes]
        if node not in known:
            raise ValueError(f"node {node!r} is not in the DBC; known nodes: {', '.join(known)}")
        self.node = node
        self.db = db
        self.codecs = [MessageCodec(m, message_timing(m)) for m in db.messages]
        self.by_id = {c.frame_id: c for c in self.codecs}
        self.by_name = {c.name: c for c in self.codecs}
        self.tx = [c for c, m in zip(self.codecs, db.messages) if node in m.senders]
        self.rx = self.rx_for(node)

    def rx_for(self, node: str) -> list[MessageCodec]:
        """Codecs of messages with at least one signal received by ``node`` (DBC order)."""
        return [c for c, m in zip(self.codecs, self.db.messages)
                if any(node in s.receivers for s in m.signals)]

    def __getitem__(self, name: str) -> MessageCodec:
        try:
            return self.by_name[name]
        except KeyError:
            raise KeyError(f"no message {name!r} in the DBC; known: {', '.join(self.by_name)}") from None
