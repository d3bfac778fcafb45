"""CRC-8 SAE J1850 and the profile-1 style E2E frame layout (brdct_common.e2e + codec)."""

from __future__ import annotations

from crccheck.crc import Crc8SaeJ1850
from hypothesis import given, strategies as st

from brdct_common.codec import Codebook, DECODE_CRC_ERROR, DECODE_OK
from brdct_common.dbc import load_database
from brdct_common.e2e import crc8_j1850, e2e_crc, next_counter

# AUTOSAR SWS CRC Library, CRC8 (SAE J1850) check values.
AUTOSAR_VECTORS = [
    ("00000000", 0x59), ("F20183", 0x37), ("0FAA0055", 0x79), ("00FF5511", 0xB8),
    ("3322 55AABBCCDDEEFF", 0xCB), ("926B55", 0x8C), ("FFFFFFFF", 0x74),
]


def test_check_value_and_autosar_vectors():
    """CRC-8 SAE J1850 of "123456789" is 0x4B, and the AUTOSAR CRC library vectors match."""
    assert crc8_j1850(b"123456789") == 0x4B
    for hex_text, expected in AUTOSAR_VECTORS:
        assert crc8_j1850(bytes.fromhex(hex_text)) == expected, hex_text


@given(st.binary(min_size=0, max_size=64), st.data())
def test_matches_crccheck_on_subranges(payload, data):
    """The table-driven CRC over buf[start:end] equals crccheck's J1850 on the slice,
    and chaining with init = previous ^ 0xFF equals the CRC of the concatenation."""
    start = data.draw(st.integers(0, len(payload)))
    end = data.draw(st.integers(start, len(payload)))
    assert crc8_j1850(payload, start, end) == Crc8SaeJ1850.calc(payload[start:end])
    first = crc8_j1850(payload, 0, start)
    assert crc8_j1850(payload, start, len(payload), first ^ 0xFF) == Crc8SaeJ1850.calc(payload)


@given(st.integers(0, 0x7FF), st.binary(min_size=1, max_size=64))
def test_e2e_crc_is_crc_over_id_bytes_and_payload(data_id, frame):
    """e2e_crc = J1850 over (id low, id high, bytes 1..n-1); byte 0 does not enter."""
    expected = Crc8SaeJ1850.calc(bytes([data_id & 0xFF, data_id >> 8]) + frame[1:])
    assert e2e_crc(data_id, frame, len(frame)) == expected
    assert e2e_crc(data_id, frame + b"\x01\x02", len(frame)) == expected  # prefix of a longer buffer
    assert e2e_crc(data_id, bytes([frame[0] ^ 0x5A]) + frame[1:], len(frame)) == expected


def test_known_e2e_frames():
    """Frames whose CRC input is an AUTOSAR vector: id 0x01F2 + [0x83] -> 0x37,
    id 0x2233 + 55 AA BB CC DD EE FF -> 0xCB."""
    assert e2e_crc(0x01F2, bytes([0x00, 0x83]), 2) == 0x37
    assert e2e_crc(0x2233, bytes.fromhex("0055AABBCCDDEEFF"), 8) == 0xCB


def test_known_tcu_gear_cmd_frame():
    """TCU_GEAR_CMD (id 0x220) with Shaft1_Preselect=3, Shaft2_Preselect=4, first counter 0:
    bytes 1..7 = 00 43 00 00 00 00 00, CRC = J1850(20 02 00 43 00 00 00 00 00) = 0x64."""
    codec = Codebook(load_database(), "TCU")["TCU_GEAR_CMD"]
    codec.values[codec.index("Shaft1_Preselect")] = 3.0
    codec.values[codec.index("Shaft2_Preselect")] = 4.0
    msg = codec.encode()
    assert bytes(msg.data) == bytes.fromhex("6400430000000000")
    assert Crc8SaeJ1850.calc(bytes.fromhex("200200430000000000")) == 0x64


def test_alive_counter_sequence_and_crc_on_the_wire():
    """Encoded E2E frames count 0..14 then wrap to 0 (15 is never sent) in the low nibble of
    byte 1, each with a CRC the receiver accepts; a flipped payload bit fails the CRC."""
    db = load_database()
    tx = Codebook(db, "TCU")["TCU_ACTUATOR_CMD"]
    rx = Codebook(db, "BENCH")["TCU_ACTUATOR_CMD"]
    seen = []
    for _ in range(32):
        msg = tx.encode()
        seen.append(msg.data[1] & 0x0F)
        assert rx.decode(msg.data, msg.dlc) == DECODE_OK
        assert rx.counter == seen[-1]
    assert seen == [k % 15 for k in range(32)]
    assert [next_counter(c) for c in range(15)] == list(range(1, 15)) + [0]
    corrupted = bytearray(tx.encode().data)
    corrupted[5] ^= 0x10
    assert rx.decode(corrupted, len(corrupted)) == DECODE_CRC_ERROR
