"""AUTOSAR E2E Profile 11 / Profile 5 of the bench's frames (brdct_common.e2e + codec), checked
against the AUTOSAR CRC library check values and, both ways, against the independent
``autosar-e2e`` package (``e2e.p11`` / ``e2e.p05``, a C implementation of the profiles)."""

from __future__ import annotations

import binascii

import e2e.p01
import e2e.p05
import e2e.p11
import pytest
from crccheck.crc import Crc8SaeJ1850
from hypothesis import given, settings, strategies as st

from brdct_common.codec import Codebook, DECODE_CRC_ERROR, DECODE_OK, MessageCodec
from brdct_common.dbc import e2e_config, load_database
from brdct_common.e2e import (DATA_ID_MODE_BOTH, DATA_ID_MODE_NIBBLE, Profile05, Profile11,
                              crc8_j1850, crc16_ccitt, next_counter, p05_crc, p11_crc)

DB = load_database()
E2E_MESSAGES = [m.name for m in DB.messages if e2e_config(m) is not None]

# AUTOSAR SWS CRC Library, CRC8 (SAE J1850) check values.
CRC8_VECTORS = [
    ("00000000", 0x59), ("F20183", 0x37), ("0FAA0055", 0x79), ("00FF5511", 0xB8),
    ("3322 55AABBCCDDEEFF", 0xCB), ("926B55", 0x8C), ("FFFFFFFF", 0x74),
]
# AUTOSAR SWS CRC Library, CRC16 (CCITT-FALSE) check values.
CRC16_VECTORS = [
    ("00000000", 0x84C0), ("F20183", 0xD374), ("0FAA0055", 0x2023), ("00FF5511", 0xB8F9),
    ("3322 55AABBCCDDEEFF", 0xF53F), ("926B55", 0x0745), ("FFFFFFFF", 0x1D0F),
]


def test_crc_library_check_values():
    """CRC-8 SAE J1850: "123456789" -> 0x4B and the AUTOSAR vectors; CRC-16 CCITT-FALSE:
    "123456789" -> 0x29B1 and the AUTOSAR vectors (the CRCs under Profile 11 / Profile 5)."""
    assert crc8_j1850(b"123456789") == 0x4B
    for hex_text, expected in CRC8_VECTORS:
        assert crc8_j1850(bytes.fromhex(hex_text)) == expected, hex_text
    assert crc16_ccitt(b"123456789") == 0x29B1
    for hex_text, expected in CRC16_VECTORS:
        assert crc16_ccitt(bytes.fromhex(hex_text)) == expected, hex_text


@given(st.binary(min_size=0, max_size=64), st.data())
def test_crc8_matches_crccheck_on_subranges(payload, data):
    """The table CRC over buf[start:end] equals crccheck's J1850 on the slice, and chaining
    with init = previous ^ 0xFF equals the CRC of the concatenation."""
    start = data.draw(st.integers(0, len(payload)))
    end = data.draw(st.integers(start, len(payload)))
    assert crc8_j1850(payload, start, end) == Crc8SaeJ1850.calc(payload[start:end])
    first = crc8_j1850(payload, 0, start)
    assert crc8_j1850(payload, start, len(payload), first ^ 0xFF) == Crc8SaeJ1850.calc(payload)


def test_profile11_crc_is_j1850_chained_as_the_spec_says():
    """Profile 11 = library CRC-8 chained over (id low, id high, bytes 1..n-1) with start 0xFF
    and a final XOR 0xFF, i.e. register start 0x00 and no XOR out; id 0x01F2 + [0x83] is the
    AUTOSAR vector F2 01 83 of the library run from register 0x00."""
    frame = bytes([0x00, 0x83])
    # Crc_CalculateCRC8(id low, 1, 0xFF, FALSE): register 0xFF ^ 0xFF = 0x00, result XORed 0xFF;
    # each chained call undoes the previous XOR; Profile 11 XORs the last result with 0xFF.
    assert p11_crc(frame, 0x01F2) == crc8_j1850(bytes([0xF2, 0x01, 0x83]), init=0x00) ^ 0xFF
    assert e2e.p11.e2e_p11_check(bytearray([p11_crc(frame, 0x01F2), 0x83]), 0x01F2)


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 0xFFFF), st.binary(min_size=2, max_size=30), st.booleans())
def test_profile11_both_ways_with_autosar_e2e(data_id, payload, nibble):
    """Our protect -> their check, their protect -> our check, data ID mode BOTH and NIBBLE,
    every length 2..30, counters 0..14; a flipped bit fails their checker."""
    if nibble:
        data_id &= 0x0FFF
    mode = DATA_ID_MODE_NIBBLE if nibble else DATA_ID_MODE_BOTH
    their_mode = e2e.p11.E2E_P11_DATAID_NIBBLE if nibble else e2e.p11.E2E_P11_DATAID_BOTH
    payload = bytearray(payload)
    if payload[1] & 0x0F == 0x0F:      # counter 15 is never valid (autosar-e2e rejects it too)
        payload[1] &= 0xFE
    ours = bytearray(payload)
    if nibble:
        ours[1] = (ours[1] & 0x0F) | ((data_id >> 8) & 0x0F) << 4
    ours[0] = p11_crc(ours, data_id, mode=mode)
    assert e2e.p11.e2e_p11_check(ours, data_id, data_id_mode=their_mode)
    theirs = bytearray(payload)
    e2e.p11.e2e_p11_protect(theirs, data_id, data_id_mode=their_mode, increment_counter=False)
    assert p11_crc(theirs, data_id, mode=mode) == theirs[0]
    if not nibble:
        assert Profile11(data_id, len(payload)).crc(theirs) == theirs[0]  # the fast form
        assert e2e.p01.e2e_p01_check(ours, data_id)   # Profile 1, default layout: same CRC
    ours[-1] ^= 0x01
    assert not e2e.p11.e2e_p11_check(ours, data_id, data_id_mode=their_mode)


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 0xFFFF), st.binary(min_size=3, max_size=64))
def test_profile05_both_ways_with_autosar_e2e(data_id, payload):
    """Profile 5: our protect -> their check, their protect -> our check (CRC-16 in bytes
    0..1 low byte first, over bytes 2..n-1 then the data ID low, high)."""
    ours = bytearray(payload)
    crc = p05_crc(ours, data_id)
    Profile05.store_crc(ours, crc)
    assert e2e.p05.e2e_p05_check(ours, data_id)
    assert Profile05(data_id, len(ours)).crc(ours) == crc
    assert crc == binascii.crc_hqx(bytes(ours[2:]) + data_id.to_bytes(2, "little"), 0xFFFF)
    theirs = bytearray(payload)
    e2e.p05.e2e_p05_protect(theirs, data_id, increment_counter=False)
    assert Profile05.received_crc(theirs) == p05_crc(theirs, data_id)
    ours[len(ours) // 2] ^= 0x40
    assert not e2e.p05.e2e_p05_check(ours, data_id) or len(ours) // 2 < 2


def test_profile_counters_match_autosar_e2e_increment():
    """Their protect with increment_counter steps the counter as our next_counter does:
    Profile 11 0..14 then 0 (15 never), Profile 5 0..255 then 0."""
    a = bytearray(8)
    a[1] = 14
    seen = []
    for _ in range(20):
        e2e.p11.e2e_p11_protect(a, 0x123)
        seen.append(a[1] & 0x0F)
    assert seen == [next_counter(c) for c in [14] + seen[:-1]]
    assert 15 not in seen
    b = bytearray(8)
    b[2] = 254
    seen = []
    for _ in range(4):
        e2e.p05.e2e_p05_protect(b, 0x123)
        seen.append(b[2])
    assert seen == [255, 0, 1, 2] == [next_counter(c, 256) for c in [254, 255, 0, 1]]


@pytest.mark.parametrize("name", E2E_MESSAGES)
def test_every_e2e_message_is_checked_by_autosar_e2e(name):
    """Each DBC message's profile fits its length (Profile 11 <= 30 bytes, else Profile 5);
    300 encoded frames with varying values pass autosar-e2e's check of the profile and data ID
    the DBC names, and our receiver decodes them with the counters the sender produced."""
    message = DB.get_message_by_name(name)
    cfg = e2e_config(message)
    assert cfg.profile == ("Profile11" if message.length <= 30 else "Profile05")
    sender = next(n.name for n in DB.nodes if n.name in message.senders)
    receiver = "LOGGER"
    tx, rx = Codebook(DB, sender)[name], Codebook(DB, receiver)[name]
    check = e2e.p11.e2e_p11_check if cfg.profile == "Profile11" else e2e.p05.e2e_p05_check
    modulus = tx.e2e_profile.counter_modulus
    for k in range(300):
        for i in range(len(tx.values)):
            tx.values[i] = tx.minimum[i] + (tx.maximum[i] - tx.minimum[i]) * ((k * 7 + i * 3) % 17) / 16
        msg = tx.encode()
        assert check(bytearray(msg.data), cfg.data_id), (name, k, bytes(msg.data).hex())
        assert rx.decode(msg.data, msg.dlc) == DECODE_OK
        assert rx.counter == tx.tx_counter == k % modulus


def test_their_protected_frames_decode_in_our_codec():
    """Frames protected by autosar-e2e (counter incremented by it) pass our generated validate;
    the same frame under another data ID fails (masquerade)."""
    for name, protect in (("TCU_ACTUATOR_CMD", e2e.p11.e2e_p11_protect),
                          ("BENCH_SENSORS", e2e.p05.e2e_p05_protect)):
        message = DB.get_message_by_name(name)
        cfg = e2e_config(message)
        rx = MessageCodec(message)
        frame = bytearray(message.length)
        for k in range(40):
            protect(frame, cfg.data_id)
            assert rx.validate(frame, len(frame)) == DECODE_OK, (name, k)
            assert rx.counter == rx.e2e_profile.counter_of(frame)
        other = bytearray(frame)
        protect(other, cfg.data_id ^ 0x0001, increment_counter=False)
        assert rx.validate(other, len(other)) == DECODE_CRC_ERROR


def test_known_tcu_gear_cmd_frame():
    """TCU_GEAR_CMD (data ID 0x0220) with Shaft1_Preselect=3, Shaft2_Preselect=4, first counter
    0: bytes 1..7 = 00 43 00 00 00 00 00; Profile 11 CRC = CRC-8 register 0x00 over
    20 02 00 43 00 00 00 00 00 (the library CRC with start 0x00 XORed back: 0xFF ^ J1850')."""
    codec = Codebook(DB, "TCU")["TCU_GEAR_CMD"]
    codec.values[codec.index("Shaft1_Preselect")] = 3.0
    codec.values[codec.index("Shaft2_Preselect")] = 4.0
    msg = codec.encode()
    body = bytes.fromhex("200200430000000000")
    expected = crc8_j1850(body, init=0x00) ^ 0xFF
    assert bytes(msg.data) == bytes([expected]) + bytes.fromhex("00430000000000")
    assert e2e.p11.e2e_p11_check(bytearray(msg.data), 0x0220)


def test_alive_counter_sequence_and_crc_on_the_wire():
    """Profile 11 frames count 0..14 then wrap (15 never sent) in the low nibble of byte 1;
    Profile 5 frames count 0..255 in byte 2; a flipped payload bit fails the CRC."""
    tx = Codebook(DB, "TCU")["TCU_ACTUATOR_CMD"]
    rx = Codebook(DB, "BENCH")["TCU_ACTUATOR_CMD"]
    seen = []
    for _ in range(32):
        msg = tx.encode()
        seen.append(msg.data[1] & 0x0F)
        assert rx.decode(msg.data, msg.dlc) == DECODE_OK
        assert rx.counter == seen[-1]
    assert seen == [k % 15 for k in range(32)]
    corrupted = bytearray(tx.encode().data)
    corrupted[5] ^= 0x10
    assert rx.decode(corrupted, len(corrupted)) == DECODE_CRC_ERROR
    stx = Codebook(DB, "BENCH")["BENCH_SENSORS"]
    srx = Codebook(DB, "TCU")["BENCH_SENSORS"]
    seen = [stx.encode().data[2] for _ in range(300)]
    assert seen == [k % 256 for k in range(300)]
    corrupted = bytearray(stx.encode().data)
    corrupted[40] ^= 0x01
    assert srx.decode(corrupted, len(corrupted)) == DECODE_CRC_ERROR


def test_profile_lengths_are_enforced():
    """Profile 11 refuses frames over 30 bytes (AUTOSAR: 240 bits of data) and NIBBLE data IDs
    over 0x0FFF; Profile 5 needs room for its 3-byte header."""
    with pytest.raises(ValueError, match="2..30"):
        Profile11(0x110, 48)
    with pytest.raises(ValueError, match="NIBBLE"):
        Profile11(0x1234, 8, DATA_ID_MODE_NIBBLE)
    with pytest.raises(ValueError, match="3..4096"):
        Profile05(0x110, 2)
