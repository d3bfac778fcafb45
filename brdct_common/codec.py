"""Allocation-free CAN message codecs built from the DBC at start-up.

cantools' ``Message.encode/decode`` create dicts and bit-level intermediates per call; the
0.5 ms firmware/plant ticks need per-frame code that only touches plain floats/ints and
preallocated objects.  :class:`MessageCodec` is compiled once from a cantools ``Message``:
each signal becomes an entry in preallocated parallel lists (kind, byte offset, struct or
mask/shift, scale, offset, raw limits).  The class methods ``encode``/``validate`` loop over
them (the readable reference); at build, a specialised version of both (and of ``decode``)
with every constant inlined, the whole frame packed by one ``struct.Struct``, received fields
read through memoryviews of a preallocated receive buffer and the message's E2E profile
(:class:`brdct_common.e2e.Profile11` or :class:`~brdct_common.e2e.Profile05`, from the DBC) inlined is generated (``codec.source``) and bound on
the instance, shadowing the class methods.  Generating code at start-up is the technique of ``collections.namedtuple`` and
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
import sys
import types

import can

from brdct_common.dbc import e2e_config, message_timing, signal_layout_error, MessageTiming
from brdct_common.e2e import DATA_ID_MODE_BOTH, make_profile

DECODE_OK = 0
DECODE_BAD_LENGTH = 1
DECODE_CRC_ERROR = 2
DECODE_OUT_OF_RANGE = 3

DECODE_RESULT_NAMES = ("OK", "BAD_LENGTH", "CRC_ERROR", "OUT_OF_RANGE")

_KIND_STRUCT = 0
_KIND_BITS = 1

#: Read received fields through native-format memoryview casts (see :func:`_rx_views`); they
#: are little-endian only on a little-endian host.  Tests set it False to exercise the
#: big-endian fallback (one struct.unpack_from per frame) on any host.
NATIVE_RX_VIEWS = sys.byteorder == "little"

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
        # received frames are copied here by the generated validate/decode before they are
        # read (never resized: the field views made at build pin its size)
        self._rx = bytearray(self.length)
        self._rx_range = range(self.length)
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

        kinds, offsets, structs, masks, shifts, keeps, signed, lengths = [], [], [], [], [], [], [], []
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
            lengths.append(int(s.length))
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
        self._lengths = lengths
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
        # The E2E step is a per-message object (counter, CRC, their place in the frame) of the
        # profile the DBC names (BrdctE2E, BrdctE2EDataId): the codec does not know profiles.
        self.e2e_config = e2e_config(message) if self.e2e else None
        self.e2e_profile = None
        if self.e2e_config is not None:
            cfg = self.e2e_config
            if cfg.data_id_mode != DATA_ID_MODE_BOTH:
                raise CodecLayoutError(f"message {self.name}: E2E data id mode {cfg.data_id_mode} "
                                       f"is not supported by the codec (use Both)")
            try:
                self.e2e_profile = make_profile(cfg.profile, cfg.data_id, self.length, cfg.data_id_mode)
            except ValueError as exc:
                raise CodecLayoutError(f"message {self.name}: {exc}") from None
            prof = self.e2e_profile
            for sig_i, offset, size in ((self._crc_index, prof.crc_offset, prof.crc_size),
                                        (self._counter_index, prof.counter_offset, None)):
                s = signals[sig_i]
                if size is not None and (s.start != 8 * offset or s.length != 8 * size):
                    raise CodecLayoutError(f"message {self.name}: {prof.name} needs signal {s.name} "
                                           f"at bits {8 * offset}..{8 * (offset + size) - 1}")
                if size is None and s.start // 8 != offset:
                    raise CodecLayoutError(f"message {self.name}: {prof.name} needs signal {s.name} "
                                           f"in byte {offset}")
        # Specialised per-frame functions (constants inlined, loop unrolled); they shadow the
        # generic class methods encode/validate, which remain the readable reference.
        self.source = _generate_source(self)
        # values, buffer and the scratch list are bound into the generated code: they are
        # created here once and never rebound (callers assign items, values[:] = ...).
        namespace = {"_msg": self.message, "_values": self.values, "_buf": self.buffer,
                     "_scratch": self._scratch, "pack_frame": self._frame_struct.pack_into,
                     "unpack_frame": self._frame_struct.unpack_from,
                     "_rx": self._rx, "_rx_range": self._rx_range}
        namespace.update(self._rx_views)
        if self.e2e_profile is not None:
            namespace.update(self.e2e_profile.namespace)
            namespace.update(self.e2e_profile.bind({"buf": self.buffer, "rx": self._rx}))
        exec(compile(self.source, f"<codec {self.name}>", "exec"), namespace)
        self.encode = types.MethodType(namespace["encode"], self)
        self.validate = types.MethodType(namespace["validate"], self)
        self.decode = types.MethodType(namespace["decode"], self)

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

    def _fix(self, i: int, v: float) -> float:
        """Cold path of the generated encode: ``v`` failed ``min <= v <= max`` (or is NaN)."""
        if v - v != 0.0:  # NaN or +-inf
            return self._nonfinite(i)
        if v < self.minimum[i]:
            return self._clamp(i, self.minimum[i])
        return self._clamp(i, self.maximum[i])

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
            c = self.e2e_profile.next_counter(self.tx_counter)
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
            crc = self.e2e_profile.crc(buf)
            self.e2e_profile.store_crc(buf, crc)
            values[crc_i] = crc + 0.0
        return self.message

    def validate(self, data, length: int) -> int:
        """Check and decode ``data`` into the internal scratch list without touching values.

        Returns DECODE_OK / DECODE_BAD_LENGTH / DECODE_CRC_ERROR / DECODE_OUT_OF_RANGE.  On OK
        :attr:`counter` holds the received alive counter (E2E messages) and :meth:`commit`
        publishes the decoded values.  On OUT_OF_RANGE :attr:`last_bad_signal` names the signal.
        The scratch list is written only when every signal passed (all or nothing).
        """
        if length != self.length or len(data) < length:
            return DECODE_BAD_LENGTH
        prof = self.e2e_profile
        if prof is not None and prof.crc(data[:length] if len(data) != length else data) != prof.received_crc(data):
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
        for i in self._range:  # second pass: all signals are in range, publish to scratch
            if kinds[i] == _KIND_STRUCT:
                raw = structs[i].unpack_from(data, offsets[i])[0]
            else:
                raw = (data[offsets[i]] >> self._shifts[i]) & self._masks[i]
                if self._signed[i] and raw >= self._halfs[i]:
                    raw -= self._halfs[i] << 1
            out[i] = raw * scales[i] + offs[i]
        if prof is not None:
            self.counter = prof.counter_of(data)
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


def _raw_expr(codec: MessageCodec, i: int) -> str:
    """Expression of the raw value of signal ``i`` (physical value in local ``v``).

    ``x.__round__()`` is what ``round(x)`` calls (same function, same round-half-even result
    for every float and int), minus the builtin's cost: ``round`` parses its arguments and
    looks ``__round__`` up as a special method, which builds a bound method per call (~70 ns
    on CPython 3.11), while ``x.__round__()`` compiles to LOAD_METHOD + CALL, which calls the
    method descriptor without binding it (~5 ns; measured with timeit).  The nine round() calls
    were almost half of TCU_ACTUATOR_CMD's encode.
    """
    off, scale = codec._offs[i], codec._scales[i]
    if off == 0.0 and scale == 1.0:
        return "v.__round__()"
    if off == 0.0:
        return f"(v / {scale!r}).__round__()"
    return f"((v - {off!r}) / {scale!r}).__round__()"


def _raw_of(codec: MessageCodec, i: int, v: float) -> int:
    """Python value of :func:`_raw_expr` for ``v`` (same float operations; round(x) is
    x.__round__())."""
    off, scale = codec._offs[i], codec._scales[i]
    if off == 0.0 and scale == 1.0:
        return round(v)
    if off == 0.0:
        return round(v / scale)
    return round((v - off) / scale)


def _needs_raw_clamp(codec: MessageCodec, i: int) -> bool:
    """False when no value in [min, max] can round outside [raw_lo, raw_hi].

    round((v - off) / scale) is monotonic in v in IEEE arithmetic (subtracting a constant and
    dividing by one are monotonic, and so is round), so the two ends of [min, max] bound it.
    """
    a = _raw_of(codec, i, codec.minimum[i])
    b = _raw_of(codec, i, codec.maximum[i])
    return min(a, b) < codec._raw_lo[i] or max(a, b) > codec._raw_hi[i]


def _bit_range(codec: MessageCodec, i: int) -> tuple[int, int]:
    length = codec._lengths[i]
    if codec._signed[i]:
        return -(1 << (length - 1)), (1 << (length - 1)) - 1
    return 0, (1 << length) - 1


#: memoryview.cast format of a byte-aligned struct signal read through a view (unsigned 8-bit
#: signals are read as bytearray items, which needs no view).
_VIEW_FORMATS = {(8, True): "b", (16, False): "H", (16, True): "h", (32, False): "I", (32, True): "i"}


def _rx_views(codec: MessageCodec) -> dict | None:
    """``{"_rxv<i>": view}`` for the byte-aligned struct signals of ``codec``: a memoryview of
    ``codec._rx`` over the signal's bytes, cast once to its native format, so that ``view[0]``
    is the raw value of the frame last copied into ``_rx``.  None (use the unpack_from
    fallback) when :data:`NATIVE_RX_VIEWS` is off or a native size differs from the DBC's.
    """
    if not NATIVE_RX_VIEWS:
        return None
    whole = memoryview(codec._rx)
    views = {}
    for i in range(codec._n):
        if codec._kinds[i] != _KIND_STRUCT or (i == codec._crc_index and codec.e2e_profile is not None):
            continue   # bit fields and the E2E CRC byte are read from the bytearray itself
        fmt = _VIEW_FORMATS.get((codec._lengths[i], codec._signed[i]))
        if fmt is None:
            continue
        size = codec._lengths[i] // 8
        if struct.calcsize(fmt) != size:   # native int sizes of an exotic platform
            return None
        views[f"_rxv{i}"] = whole[codec._offsets[i]:codec._offsets[i] + size].cast(fmt)
    return views


def _generate_source(codec: MessageCodec) -> str:
    """Python source of ``encode(self)`` and ``validate(self, data, length)`` for ``codec``.

    Same semantics as the generic :meth:`MessageCodec.encode` / :meth:`MessageCodec.validate`
    (cross-checked by tests/test_codec.py). Where the time went in the generic loop and what
    the generated code does instead:

    - every per-signal constant is inlined (no list indexing, no kind dispatch);
    - encode computes all raw values into locals and writes the whole frame with **one**
      precompiled ``struct.Struct.pack_into`` (bit fields sharing a byte are combined into one
      ``B`` field, unused bytes are ``x`` pad bytes, which struct writes as 0 - the value they
      always hold); one C call instead of one per signal plus read-modify-write of bit bytes;
    - the happy-path range check is one chained comparison (NaN fails it too) with the
      NaN/clamp distinction on a cold path; the raw clamp is emitted only where the DBC range
      can round outside the raw range (see :func:`_needs_raw_clamp`);
    - raw values come from ``x.__round__()`` rather than ``round(x)`` (same function, no bound
      method per call; see :func:`_raw_expr`);
    - validate copies the payload into a preallocated receive buffer and reads each field as
      one item of a memoryview cast to its format at build (no result tuple, unlike
      ``struct.unpack_from``; big-endian hosts fall back to one ``unpack_from``, see the
      comment at the validate generator) and emits a raw range check only where the DBC range
      is narrower than the bit range;
    - the E2E step (counter, CRC) is the source of the message's E2E profile object
      (:class:`brdct_common.e2e.Profile11`: CRC-8 without a Python loop per byte;
      :class:`brdct_common.e2e.Profile05`: binascii.crc_hqx on build-time memoryviews).
    """
    n = codec._n
    prof = codec.e2e_profile
    crc_i = codec._crc_index if prof is not None else -1
    cnt_i = codec._counter_index if prof is not None else -1
    L = codec.length

    # ---- encode
    enc = ["def encode(self):", "    values = _values"]
    raw_name = {}
    if prof is not None:
        enc += ["    " + ln for ln in prof.next_counter_lines("self.tx_counter", "c")]
        enc += ["    self.tx_counter = c", f"    values[{cnt_i}] = c + 0.0"]
        mod = prof.counter_modulus
        simple = (codec._offs[cnt_i] == 0.0 and codec._scales[cnt_i] == 1.0
                  and codec.minimum[cnt_i] <= 0.0 and codec.maximum[cnt_i] >= mod - 1
                  and codec._raw_lo[cnt_i] <= 0 and codec._raw_hi[cnt_i] >= mod - 1)
    for i in range(n):
        if i == crc_i:
            continue
        name = f"r{i}"
        raw_name[i] = name
        if i == cnt_i and simple:
            enc.append(f"    {name} = c")  # 0 <= c < modulus lies inside [min, max]: no clamp
            continue
        mn, mx = codec.minimum[i], codec.maximum[i]
        enc += [f"    v = values[{i}]",
                f"    if not {mn!r} <= v <= {mx!r}:",
                f"        v = self._fix({i}, v)",
                f"    {name} = {_raw_expr(codec, i)}"]
        if _needs_raw_clamp(codec, i):
            lo, hi = codec._raw_lo[i], codec._raw_hi[i]
            enc += [f"    if {name} < {lo}:", f"        {name} = {lo}",
                    f"    elif {name} > {hi}:", f"        {name} = {hi}"]
    fmt = ["<"]
    args = []
    b = 0
    while b < L:
        st = next((i for i in range(n) if codec._kinds[i] == _KIND_STRUCT and codec._offsets[i] == b), None)
        if st is not None:
            size = codec._lengths[st] // 8
            if st == crc_i:
                fmt.append("x" * size)
            else:
                fmt.append(_STRUCT_FORMATS[(codec._lengths[st], codec._signed[st])][1])
                args.append(raw_name[st])
            b += size
            continue
        parts = []
        for i in range(n):
            if codec._kinds[i] == _KIND_BITS and codec._offsets[i] == b and i != crc_i:
                lo, hi = codec._raw_lo[i], codec._raw_hi[i]
                term = raw_name[i]
                if lo < 0 or hi > codec._masks[i]:
                    term = f"({term} & {codec._masks[i]})"
                if codec._shifts[i]:
                    term = f"{term} << {codec._shifts[i]}"
                parts.append(f"({term})" if " " in term else term)
        if parts:
            fmt.append("B")
            args.append(" | ".join(parts))
        else:
            fmt.append("x")
        b += 1
    codec._frame_struct = struct.Struct("".join(fmt))
    if codec._frame_struct.size != L:
        raise CodecLayoutError(f"message {codec.name}: frame layout {''.join(fmt)!r} is not {L} bytes")
    enc.append("    buf = _buf")
    enc.append(f"    pack_frame(buf, 0, {', '.join(args)})" if args else "    pack_frame(buf, 0)")
    if prof is not None:
        enc += ["    " + ln for ln in prof.crc_lines("buf", "crc")]
        enc += ["    " + ln for ln in prof.store_crc_lines("buf", "crc")]
        enc.append(f"    values[{crc_i}] = crc + 0.0")
    enc.append("    return _msg")

    # ---- validate / decode
    # The received payload is first copied into the codec's preallocated bytearray _rx
    # (slice assignment of an equal-length buffer is a memcpy: nothing allocated, and the CRC
    # then always runs over exactly `length` bytes).  Each byte-aligned 16/32-bit (and signed
    # 8-bit) signal is read through a memoryview of _rx made at build and cast to that field's
    # native format at its offset (see _rx_views): indexing it yields the int and creates no
    # object besides it, where struct.unpack_from would return a new tuple per frame.  Cast
    # views are native-order only, so this needs a little-endian host; on a big-endian one
    # the frame is read with one unpack_from of the little-endian frame struct instead (one
    # short-lived tuple per frame, what the codec did before).
    views = _rx_views(codec)
    names = [] if views is None else None   # names: fields of the unpack_from fallback
    split = []          # bit fields: r_i from the byte local they live in
    reads = []          # (little-endian host) lines reading r_i / b_b from _rx and its views
    b = 0
    byte_local = {}
    while b < L:
        st = next((i for i in range(n) if codec._kinds[i] == _KIND_STRUCT and codec._offsets[i] == b), None)
        if st is not None:
            if st != crc_i:          # the CRC is checked (and published) from the computed crc
                if names is not None:
                    names.append(f"r{st}")
                elif f"_rxv{st}" in views:
                    reads.append(f"r{st} = _rxv{st}[0]")
                else:                # unsigned 8-bit: the bytearray item is the raw value
                    reads.append(f"r{st} = rx[{b}]")
            b += codec._lengths[st] // 8
            continue
        if any(codec._kinds[i] == _KIND_BITS and codec._offsets[i] == b for i in range(n)):
            byte_local[b] = f"b{b}"
            if names is not None:
                names.append(f"b{b}")
            else:
                reads.append(f"b{b} = rx[{b}]")
        b += 1
    codec._rx_views = views or {}
    for i in range(n):
        if codec._kinds[i] != _KIND_BITS:
            continue
        expr = byte_local[codec._offsets[i]]
        if codec._shifts[i]:
            expr = f"{expr} >> {codec._shifts[i]}"
        if codec._shifts[i] + codec._lengths[i] < 8:
            expr = f"({expr}) & {codec._masks[i]}" if codec._shifts[i] else f"{expr} & {codec._masks[i]}"
        if codec._signed[i]:
            half = codec._halfs[i]
            expr = f"(({expr}) ^ {half}) - {half}"   # two's complement: raw -= 2*half if raw >= half
        split.append((i, f"r{i} = {expr}"))
    split_by_i = dict(split)

    def body(target: str) -> list[str]:
        lines = ["    n = len(data)",
                 f"    if length != {L} or n < {L}:",
                 f"        return {DECODE_BAD_LENGTH}",
                 "    rx = _rx",
                 f"    if n == {L}:",
                 "        rx[:] = data",
                 "    else:  # a longer buffer (rare): its first bytes, one by one (a slice would allocate)",
                 "        for k in _rx_range:",
                 "            rx[k] = data[k]"]
        if prof is not None:
            lines += ["    " + ln for ln in prof.crc_lines("rx", "crc")]
            lines += [f"    if crc != {prof.received_crc_expr('rx')}:",
                      f"        return {DECODE_CRC_ERROR}"]
        if names is None:
            lines += ["    " + ln for ln in reads]
        elif len(names) == 1:
            lines.append(f"    {names[0]}, = unpack_frame(rx, 0)")
        elif names:
            lines.append(f"    {', '.join(names)} = unpack_frame(rx, 0)")
        for i in range(n):
            if i == crc_i:
                continue
            if i in split_by_i:
                lines.append("    " + split_by_i[i])
            lo, hi = codec._raw_lo[i], codec._raw_hi[i]
            blo, bhi = _bit_range(codec, i)
            cond = [c for c, need in ((f"r{i} < {lo}", lo > blo), (f"r{i} > {hi}", hi < bhi)) if need]
            if cond:
                lines += [f"    if {' or '.join(cond)}:", f"        self.last_bad_signal = {i}",
                          f"        return {DECODE_OUT_OF_RANGE}"]
        lines.append(f"    out = {target}")   # written only after every check passed
        for i in range(n):
            off, scale = codec._offs[i], codec._scales[i]
            r = "crc" if i == crc_i else f"r{i}"
            if off == 0.0:
                lines.append(f"    out[{i}] = {r} * {scale!r}")
            else:
                lines.append(f"    out[{i}] = {r} * {scale!r} + {off!r}")
        if prof is not None:
            lines.append(f"    self.counter = {prof.counter_expr('rx')}")
        lines.append(f"    return {DECODE_OK}")
        return lines

    val = ["def validate(self, data, length):"] + body("_scratch")
    # decode = validate + commit in one function: publishes straight into values (same
    # all-or-nothing rule, one call and one list copy less).
    dec = ["def decode(self, data, length):"] + body("_values")
    val = val + ["", "", ""] + dec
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


def e2e_seal(message, frame) -> None:
    """Write the E2E CRC of ``message``'s profile (DBC) into ``frame`` in place, computed by the
    profile's reference CRC (tests and tools; not per tick).  No-op for non-E2E messages."""
    cfg = e2e_config(message)
    if cfg is None:
        return
    prof = make_profile(cfg.profile, cfg.data_id, int(message.length), cfg.data_id_mode)
    prof.store_crc(frame, prof.reference_crc(frame))
