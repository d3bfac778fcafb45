"""AUTOSAR E2E protection of the bench's frames: Profile 11 (CRC-8) and Profile 5 (CRC-16).

Which profile a message uses, its data ID and its receive state machine are DBC attributes
(``BrdctE2E``, ``BrdctE2EDataId``, ... read by :func:`brdct_common.dbc.e2e_config`); the
frame layouts are the profiles' default ones (AUTOSAR PRS E2E Protocol, Profile 11 and
Profile 5, header at offset 0):

Profile 11 (frames of up to 30 bytes; CRC-8 SAE J1850)
    byte 0 = CRC; byte 1 bits 0..3 = counter 0..14 (0x0E then 0; 15 is never sent);
    byte 1 bits 4..7 = application data (data ID mode BOTH) or the low nibble of the data
    ID's high byte (mode NIBBLE).  CRC over: data ID low byte, then data ID high byte (BOTH)
    or 0x00 (NIBBLE), then bytes 1..len-1.  The E2E CRC chains the AUTOSAR library's
    Crc_CalculateCRC8 (start 0xFF, final XOR 0xFF) with start values 0xFF/previous result and
    XORs 0xFF at the end, so the register starts at 0x00 and nothing is XORed out
    ("start value and final XOR 0x00"; the library CRC's own check value stays 0x4B).
Profile 5 (frames up to 4096 bytes; CRC-16 CCITT-FALSE)
    bytes 0..1 = CRC, low byte first; byte 2 = counter 0..255 (wrapping); CRC = the library's
    Crc_CalculateCRC16 (poly 0x1021, start 0xFFFF, no reflection, no final XOR) over bytes
    2..len-1, then data ID low byte, then data ID high byte.

The receive side of both is the "new profile" check (Profile 4/5/6/7/11 style): with a
correct CRC the status follows from delta = (received - last received counter) mod
modulus: 0 -> REPEATED, 1..MaxDeltaCounter -> OK (OKSOMELOST when > 1), else WRONGSEQUENCE;
the last received counter is stored for every frame with a correct CRC (so a sender restart
resynchronises on the next frame); the check state starts at counter modulus - 1 (0x0E /
0xFF, the profiles' CheckInit), so a first counter 0 is delta 1.  That part lives in
:mod:`brdct_common.rx_monitor` (per frame) and :mod:`brdct_common.e2e_state_machine`.

Why hand-written although ``autosar-e2e`` (a dev dependency: the independent checker of the
tests) and ``crccheck`` implement the CRCs: the codecs run every 0.5 ms per frame and must be
allocation-free.  Profile 11 walks a preallocated 256-state automaton with
``functools.reduce`` (C loop, no per-byte Python) or, for long frames, an affine parity form;
Profile 5 calls ``binascii.crc_hqx`` (C, the same CRC-16) on memoryviews of the codec's
preallocated buffers made once at start-up.  autosar-e2e's functions work in place on a
buffer too, but would need the CRC slot rewritten and give no profile-independent counter
handling; the tests cross-check both ways with it.
"""

from __future__ import annotations

import binascii
from functools import reduce as _reduce
from operator import getitem as _getitem

CRC8_POLY = 0x1D
CRC8_INIT = 0xFF
CRC8_XOR_OUT = 0xFF
#: Profile 11 alive counter modulus: counter values 0..14.
COUNTER_MODULUS = 15
#: Profile 11 carries at most 240 bits of data (AUTOSAR: Profile 1/11 DataLength <= 240).
P11_MAX_LENGTH = 30
#: Profile 5 carries at most 4096 bytes.
P05_MAX_LENGTH = 4096
CRC16_INIT = 0xFFFF

PROFILE_NONE = "None"
PROFILE_11 = "Profile11"
PROFILE_05 = "Profile05"
DATA_ID_MODE_BOTH = "Both"
DATA_ID_MODE_NIBBLE = "Nibble"


def _make_table(poly: int) -> bytes:
    """256-entry MSB-first CRC-8 table for ``poly`` (computed once at import, immutable)."""
    table = bytearray(256)
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ poly) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table[byte] = crc
    return bytes(table)


_TABLE = _make_table(CRC8_POLY)


def crc8_j1850(buf, start: int = 0, end: int | None = None, init: int = CRC8_INIT) -> int:
    """AUTOSAR Crc_CalculateCRC8 (SAE J1850) of ``buf[start:end]`` without slicing.

    ``init`` is the initial shift-register value (0xFF for a fresh CRC).  To continue a CRC
    over several buffers pass ``init = previous_result ^ 0xFF``.
    """
    if end is None:
        end = len(buf)
    table = _TABLE
    crc = init
    i = start
    while i < end:
        crc = table[crc ^ buf[i]]
        i += 1
    return crc ^ CRC8_XOR_OUT


def crc16_ccitt(buf, start: int = 0, end: int | None = None, init: int = CRC16_INIT) -> int:
    """AUTOSAR Crc_CalculateCRC16 (CCITT-FALSE: poly 0x1021, no reflection, no final XOR) of
    ``buf[start:end]``; ``init`` = 0xFFFF for a fresh CRC, the previous result to continue.
    Reference path (one memoryview slice); the codecs call binascii.crc_hqx on fixed views."""
    if end is None:
        end = len(buf)
    return binascii.crc_hqx(memoryview(buf)[start:end], init)


# ---------------------------------------------------------------------------------------------
# Reference (readable) protect/check of one frame, used by tests and as the fast paths' oracle.

def p11_crc(frame, data_id: int, length: int | None = None, mode: str = DATA_ID_MODE_BOTH) -> int:
    """Profile 11 CRC of the first ``length`` bytes of ``frame`` (byte 0, the CRC, ignored)."""
    if length is None:
        length = len(frame)
    table = _TABLE
    crc = table[0x00 ^ (data_id & 0xFF)]
    crc = table[crc ^ ((data_id >> 8) & 0xFF if mode == DATA_ID_MODE_BOTH else 0x00)]
    for i in range(1, length):
        crc = table[crc ^ frame[i]]
    return crc


def p05_crc(frame, data_id: int, length: int | None = None) -> int:
    """Profile 5 CRC of the first ``length`` bytes of ``frame`` (bytes 0..1, the CRC, ignored)."""
    if length is None:
        length = len(frame)
    crc = crc16_ccitt(frame, 2, length)
    return binascii.crc_hqx(bytes((data_id & 0xFF, (data_id >> 8) & 0xFF)), crc)


def next_counter(counter: int, modulus: int = COUNTER_MODULUS) -> int:
    """Alive counter after ``counter``: 0, 1, ..., modulus - 1, 0, ... (-1 -> 0: first frame)."""
    counter += 1
    return 0 if counter >= modulus else counter


# ---------------------------------------------------------------------------------------------
# Per-message profile objects used by the codecs (brdct_common.codec).  A profile owns the
# counter arithmetic, the CRC and where both sit in the frame, both as plain callables (the
# codec's generic reference methods) and as source lines that the codec inlines into its
# generated encode/validate.

def _parity_masks(crc_fn, length: int) -> tuple[int, list[int]]:
    """Affine form of a CRC-8 ``crc_fn(frame)`` over ``length``-byte frames: CRC = K ^ sum_j
    2^j * parity(int.from_bytes(frame, "little") & M_j).  A CRC with fixed data ID and length
    is affine over GF(2) in the frame bits, so K (all-zero frame) and one mask per CRC bit
    (columns from unit frames) describe it exactly; verified against crc_fn at build."""
    zero = bytearray(length)
    k = crc_fn(zero)
    masks = [0] * 8
    for i in range(1, length):
        for bit in range(8):
            zero[i] = 1 << bit
            col = crc_fn(zero) ^ k
            zero[i] = 0
            for j in range(8):
                if col >> j & 1:
                    masks[j] |= 1 << (8 * i + bit)
    return k, masks


def _make_automaton(table: bytes) -> list:
    """The CRC-8 register as a 256-state automaton for ``functools.reduce(operator.getitem,
    ...)``: state s is a list whose entry b is the state after byte b and whose entry 256 is
    s itself (the register value: Profile 11 XORs nothing out).  reduce then walks the frame
    in C (one getitem per byte) instead of a Python loop.  Built once at import, never
    modified (a constant like _TABLE)."""
    states = [[0] * 257 for _ in range(256)]
    for s in range(256):
        row = states[s]
        for b in range(256):
            row[b] = states[table[s ^ b]]
        row[256] = s
    return states


_AUTOMATON = _make_automaton(_TABLE)

#: Frames up to this length use the automaton, longer ones the parity form (measured on this
#: host with CPython 3.11: automaton ~19 ns/byte + 0.1 us, parity ~0.55-0.8 us independent of
#: length; equal near 24 bytes).
_AUTOMATON_MAX_LENGTH = 24


class E2EProfile:
    """Members the codec uses: ``name``, ``crc_offset``, ``crc_size``, ``counter_offset``,
    ``counter_modulus``, ``data_id``, ``length``, ``crc(frame)`` (CRC of a ``length``-byte
    frame), ``received_crc(frame)``, ``store_crc(frame, crc)``, ``counter_of(frame)``,
    ``next_counter(c)``; and for the generated code ``namespace``, :meth:`bind` and the
    ``*_lines``/``*_expr`` methods, which return source text."""

    name = ""
    crc_offset = 0
    crc_size = 1
    counter_offset = 1
    counter_modulus = COUNTER_MODULUS

    def next_counter(self, counter: int) -> int:
        return next_counter(counter, self.counter_modulus)

    def next_counter_lines(self, prev: str, dst: str) -> list[str]:
        return [f"{dst} = {prev} + 1", f"if {dst} >= {self.counter_modulus}:", f"    {dst} = 0"]

    def bind(self, buffers: dict) -> dict:
        """Namespace entries the generated code needs for the named preallocated buffers."""
        return {}

    def __repr__(self) -> str:
        return f"{self.name}(data_id=0x{self.data_id:04X}, length={self.length})"


class Profile11(E2EProfile):
    """AUTOSAR E2E Profile 11 of one message (layout in the module docstring)."""

    name = PROFILE_11
    crc_offset = 0
    crc_size = 1
    counter_offset = 1
    counter_modulus = COUNTER_MODULUS

    def __init__(self, data_id: int, length: int, data_id_mode: str = DATA_ID_MODE_BOTH):
        if not 2 <= length <= P11_MAX_LENGTH:
            raise ValueError(f"E2E {self.name}: data id 0x{data_id:X}: frame of {length} bytes "
                             f"(Profile 11 carries 2..{P11_MAX_LENGTH} bytes)")
        if not 0 <= data_id <= 0xFFFF:
            raise ValueError(f"E2E {self.name}: data id {data_id} is not 16-bit")
        if data_id_mode not in (DATA_ID_MODE_BOTH, DATA_ID_MODE_NIBBLE):
            raise ValueError(f"E2E {self.name}: unknown data id mode {data_id_mode!r}")
        if data_id_mode == DATA_ID_MODE_NIBBLE and data_id > 0x0FFF:
            raise ValueError(f"E2E {self.name}: NIBBLE mode needs a data id <= 0x0FFF, got 0x{data_id:X}")
        self.data_id = data_id
        self.length = length
        self.data_id_mode = data_id_mode
        #: NIBBLE mode: the value of byte 1's high nibble (bits 12..15), else -1
        self.nibble = (data_id >> 8) & 0x0F if data_id_mode == DATA_ID_MODE_NIBBLE else -1
        p = f"_e2e{data_id:x}_"   # name prefix: keeps this profile's names apart in the codec namespace
        self._p = p
        ref = self.reference_crc
        if length <= _AUTOMATON_MAX_LENGTH:
            hi = (data_id >> 8) & 0xFF if data_id_mode == DATA_ID_MODE_BOTH else 0x00
            start = _AUTOMATON[_TABLE[_TABLE[0x00 ^ (data_id & 0xFF)] ^ hi]]
            # Entry state for byte 0 (the CRC slot): every value leads to the same state.
            self._skip = [start] * 256 + [None]
            self.namespace = {p + "reduce": _reduce, p + "getitem": _getitem, p + "skip": self._skip}
            self._crc_expr = f"{p}reduce({p}getitem, {{src}}, {p}skip)[256]"
            self._needs_int = False
        else:
            k, masks = _parity_masks(ref, length)
            self.namespace = {p + "fb": int.from_bytes}
            terms = [f"((m & {masks[0]}).bit_count() & 1)"]
            terms += [f"((m & {masks[j]}).bit_count() << {j} & {1 << j})" for j in range(1, 8)]
            self._crc_expr = f"{k} ^ " + " ^ ".join(terms)
            self._needs_int = True
        src = "def crc(frame):\n" + "".join("    " + line + "\n" for line in self.crc_lines("frame", "c")) + "    return c\n"
        ns = dict(self.namespace)
        exec(compile(src, f"<{self.name} crc 0x{data_id:X}>", "exec"), ns)
        self.crc = ns["crc"]
        check = bytearray(length)
        for seed in range(1, 4):                      # the fast form must equal the reference
            for i in range(length):
                check[i] = (seed * 37 + i * 11) & 0xFF
            if self.crc(check) != ref(check):
                raise AssertionError(f"E2E {self.name}: fast CRC of 0x{data_id:X} differs from p11_crc")

    def reference_crc(self, frame) -> int:
        return p11_crc(frame, self.data_id, self.length, self.data_id_mode)

    # -- plain callables (generic reference path)
    @staticmethod
    def counter_of(frame) -> int:
        return frame[1] & 0x0F

    @staticmethod
    def received_crc(frame) -> int:
        return frame[0]

    @staticmethod
    def store_crc(frame, crc: int) -> None:
        frame[0] = crc

    # -- source for the codec's generated functions
    def crc_lines(self, src: str, dst: str) -> list[str]:
        """Lines assigning the CRC of the ``length``-byte buffer named ``src`` to ``dst``."""
        if self._needs_int:
            return [f"m = {self._p}fb({src}, 'little')", f"{dst} = {self._crc_expr}"]
        return [f"{dst} = {self._crc_expr.format(src=src)}"]

    def store_crc_lines(self, buf: str, crc: str) -> list[str]:
        return [f"{buf}[0] = {crc}"]

    def received_crc_expr(self, frame: str) -> str:
        return f"{frame}[0]"

    def counter_expr(self, frame: str) -> str:
        return f"{frame}[1] & 15"


class Profile05(E2EProfile):
    """AUTOSAR E2E Profile 5 of one message (layout in the module docstring)."""

    name = PROFILE_05
    crc_offset = 0
    crc_size = 2
    counter_offset = 2
    counter_modulus = 256

    def __init__(self, data_id: int, length: int):
        if not 3 <= length <= P05_MAX_LENGTH:
            raise ValueError(f"E2E {self.name}: data id 0x{data_id:X}: frame of {length} bytes "
                             f"(Profile 5 carries 3..{P05_MAX_LENGTH} bytes)")
        if not 0 <= data_id <= 0xFFFF:
            raise ValueError(f"E2E {self.name}: data id {data_id} is not 16-bit")
        self.data_id = data_id
        self.length = length
        p = f"_e2e{data_id:x}_"
        self._p = p
        self._did = bytes((data_id & 0xFF, (data_id >> 8) & 0xFF))
        self.namespace = {p + "hqx": binascii.crc_hqx, p + "did": self._did}

    def reference_crc(self, frame) -> int:
        return p05_crc(frame, self.data_id, self.length)

    def crc(self, frame) -> int:
        """CRC of a ``length``-byte frame (reference path: one memoryview slice per call)."""
        return binascii.crc_hqx(self._did, binascii.crc_hqx(memoryview(frame)[2:self.length], CRC16_INIT))

    @staticmethod
    def counter_of(frame) -> int:
        return frame[2]

    @staticmethod
    def received_crc(frame) -> int:
        return frame[0] | frame[1] << 8

    @staticmethod
    def store_crc(frame, crc: int) -> None:
        frame[0] = crc & 0xFF
        frame[1] = crc >> 8

    def bind(self, buffers: dict) -> dict:
        """A memoryview of bytes 2..length-1 of each named buffer, made once: binascii then
        reads the CRC region in place (a slice per frame would allocate).  The buffers are
        never resized (the exported views would forbid it anyway)."""
        return {f"{self._p}view_{name}": memoryview(buf)[2:self.length] for name, buf in buffers.items()}

    def crc_lines(self, src: str, dst: str) -> list[str]:
        p = self._p
        return [f"{dst} = {p}hqx({p}did, {p}hqx({p}view_{src}, {CRC16_INIT}))"]

    def store_crc_lines(self, buf: str, crc: str) -> list[str]:
        return [f"{buf}[0] = {crc} & 255", f"{buf}[1] = {crc} >> 8"]

    def received_crc_expr(self, frame: str) -> str:
        return f"({frame}[0] | {frame}[1] << 8)"

    def counter_expr(self, frame: str) -> str:
        return f"{frame}[2]"


def make_profile(name: str, data_id: int, length: int, data_id_mode: str = DATA_ID_MODE_BOTH) -> E2EProfile:
    """The profile object ``name`` (:data:`PROFILE_11` / :data:`PROFILE_05`) of one message."""
    if name == PROFILE_11:
        return Profile11(data_id, length, data_id_mode)
    if name == PROFILE_05:
        return Profile05(data_id, length)
    raise ValueError(f"unknown E2E profile {name!r}; known: {PROFILE_11}, {PROFILE_05}")
