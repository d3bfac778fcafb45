"""End-to-end protection: CRC-8 SAE J1850 and the AUTOSAR E2E profile-1 style frame layout.

Frame layout of every message with ``BrdctE2E = Profile1Crc8`` (see docs/can_contract.md):

- byte 0: CRC-8 SAE J1850 over (data id low byte, data id high byte, payload bytes 1..len-1),
  data id = the 11-bit CAN identifier;
- byte 1, bits 0..3 (DBC bits 8..11): 4-bit alive counter, 0..14 and wrapping to 0; 15 is never
  sent (AUTOSAR profile 1 convention), so a receiver treats 15 as out of range.

CRC-8 SAE J1850: polynomial 0x1D, initial value 0xFF, no reflection, final XOR 0xFF;
check value of ASCII "123456789" is 0x4B.

Why hand-written although ``crccheck`` (a cantools dependency) implements the same CRC:
the receive/transmit path runs every 0.5 ms per frame and must be allocation-free.  It has to
CRC a 2-byte data id followed by a *region* of a preallocated bytearray; a library call would
need a slice (new bytes object) plus a concatenated prefix per frame and goes through
generic per-call machinery.  The loop below indexes the buffer in place with a 256-entry
lookup table.  ``crccheck.crc.Crc8SaeJ1850`` is used in the tests as the independent reference.
"""

from __future__ import annotations

CRC8_POLY = 0x1D
CRC8_INIT = 0xFF
CRC8_XOR_OUT = 0xFF
#: Alive counter modulus: counter values 0..14.
COUNTER_MODULUS = 15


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
    """CRC-8 SAE J1850 of ``buf[start:end]`` without slicing; returns the final (XORed) value.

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


def e2e_crc(data_id: int, buf, length: int) -> int:
    """Profile-1 style CRC of an E2E frame: over data id low, data id high, ``buf[1:length]``.

    Allocation-free (only small ints); ``buf`` is bytes or bytearray, byte 0 (the CRC slot) is
    ignored.
    """
    table = _TABLE
    crc = table[CRC8_INIT ^ (data_id & 0xFF)]
    crc = table[crc ^ ((data_id >> 8) & 0xFF)]
    if length == len(buf) and length > 0:
        # Whole buffer (the normal case): a for loop over the buffer's iterator is ~30 %
        # faster than indexing; the iterator is the only (transient) object created.
        it = iter(buf)
        next(it)
        for b in it:
            crc = table[crc ^ b]
    else:
        i = 1
        while i < length:
            crc = table[crc ^ buf[i]]
            i += 1
    return crc ^ CRC8_XOR_OUT


def next_counter(counter: int) -> int:
    """Alive counter after ``counter``: 0, 1, ..., 14, 0, ... (15 is never produced)."""
    counter += 1
    return 0 if counter >= COUNTER_MODULUS else counter
