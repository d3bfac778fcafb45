"""AUTOSAR E2E profile behaviour (brdct_common/e2e.py) the mutation run (scripts/mutation.sh,
docs/faults.md "Mutation results") found unpinned by tests/test_e2e.py: the ``end`` / ``length``
arguments of the reference CRCs on buffers longer than the frame, Profile 11's NIBBLE data ID
mode in the profile objects (CRC, ``nibble``, make_profile), the 16-bit / length / mode
validation and its messages, the automaton / parity boundary, the parity masks' shape, the
build-time self-check, the CRC slot's entry state, the profiles' next_counter, and the CRC-8
table and automaton (built once at import; called directly here, so that mutmut can test
them).  CRCs are compared with the independent
``autosar-e2e`` (``e2e.p05`` / ``e2e.p11``, whose ``length`` argument covers the first
``length`` bytes of a longer buffer) and crccheck."""
from __future__ import annotations

import e2e.p05
import e2e.p11
import pytest
from crccheck.crc import Crc8, Crc8SaeJ1850, Crc16CcittFalse

import brdct_common.e2e as brdct_e2e
from brdct_common.e2e import (DATA_ID_MODE_BOTH, DATA_ID_MODE_NIBBLE, P05_MAX_LENGTH,
                              P11_MAX_LENGTH, PROFILE_05, PROFILE_11, Profile05, Profile11,
                              _AUTOMATON_MAX_LENGTH, _make_automaton, _make_table, _parity_masks,
                              crc16_ccitt, make_profile, p05_crc, p11_crc)

# A buffer longer than the frames below, no byte zero (so any byte past the frame changes a CRC).
LONG = bytearray((0x5A + 37 * i) & 0xFF or 1 for i in range(40))


def test_crc16_ccitt_honours_start_and_end():
    """crc16_ccitt(buf, start, end) is CRC-16 CCITT-FALSE (crccheck) of buf[start:end] only, for
    ranges that end before the buffer does; end None means the end of the buffer."""
    buf = bytes(LONG[:12])
    for start, end in ((0, 9), (2, 8), (3, 11), (0, 12), (5, 5)):
        assert crc16_ccitt(buf, start, end) == Crc16CcittFalse.calc(buf[start:end]), (start, end)
    assert crc16_ccitt(buf, 3) == Crc16CcittFalse.calc(buf[3:])
    assert crc16_ccitt(b"123456789xyz", 0, 9) == 0x29B1


def test_p05_crc_and_profile05_cover_only_the_first_length_bytes():
    """p05_crc(frame, id, length), Profile05.reference_crc and Profile05.crc of a buffer longer
    than the frame are the Profile 5 CRC of its first ``length`` bytes (autosar-e2e with
    length=8), not of the whole buffer; the data ID enters the reference CRC; repr names the
    frame length."""
    data_id = 0x1234
    prof = Profile05(data_id, 8)
    theirs = bytearray(LONG[:12])
    e2e.p05.e2e_p05_protect(theirs, data_id, length=8, increment_counter=False)
    expected = theirs[0] | theirs[1] << 8
    assert p05_crc(theirs, data_id, 8) == expected
    assert prof.reference_crc(theirs) == expected
    assert prof.crc(theirs) == expected
    assert p05_crc(theirs, data_id) != expected          # the whole 12 bytes: another CRC
    ours = bytearray(LONG[:12])
    Profile05.store_crc(ours, prof.reference_crc(ours))
    assert e2e.p05.e2e_p05_check(ours, data_id, length=8)
    assert repr(prof) == "Profile05(data_id=0x1234, length=8)"


def test_profile11_reference_crc_covers_only_the_first_length_bytes():
    """Profile11.reference_crc of a buffer longer than the frame is the Profile 11 CRC of its
    first ``length`` bytes (autosar-e2e with length=8); repr names the frame length."""
    data_id = 0x0345
    prof = Profile11(data_id, 8)
    theirs = bytearray(LONG[:12])
    theirs[1] &= 0xF0                                     # counter 0 (15 is never valid)
    e2e.p11.e2e_p11_protect(theirs, data_id, length=8, increment_counter=False)
    assert prof.reference_crc(theirs) == theirs[0]
    assert p11_crc(theirs, data_id) != theirs[0]          # the whole 12 bytes: another CRC
    assert repr(prof) == "Profile11(data_id=0x0345, length=8)"


@pytest.mark.parametrize("length", [8, P11_MAX_LENGTH])   # automaton form, parity form
def test_profile11_nibble_mode_objects_match_autosar_e2e(length):
    """A NIBBLE-mode Profile11 (and make_profile's) gives autosar-e2e's NIBBLE CRC from its
    fast crc and its reference_crc, and its ``nibble`` is the data ID's bits 8..11, which
    autosar-e2e writes into byte 1's high nibble; in BOTH mode ``nibble`` is -1."""
    data_id = 0x0ABC
    theirs = bytearray(LONG[:length])
    theirs[1] = 0x03
    e2e.p11.e2e_p11_protect(theirs, data_id, data_id_mode=e2e.p11.E2E_P11_DATAID_NIBBLE,
                            increment_counter=False)
    assert theirs[1] >> 4 == 0xA
    for prof in (Profile11(data_id, length, DATA_ID_MODE_NIBBLE),
                 make_profile(PROFILE_11, data_id, length, DATA_ID_MODE_NIBBLE)):
        assert prof.data_id_mode == DATA_ID_MODE_NIBBLE
        assert prof.crc(theirs) == theirs[0]
        assert prof.reference_crc(theirs) == theirs[0]
        assert prof.nibble == theirs[1] >> 4 == 0xA
    assert Profile11(data_id, length).nibble == -1
    assert Profile11(data_id, length, DATA_ID_MODE_BOTH).crc(theirs) != theirs[0]


def test_profile_validation_bounds_and_messages():
    """Profile 11: data IDs 0..0xFFFF (0x10000 and -1 refused, "not 16-bit"), an unknown data ID
    mode is refused by name, NIBBLE takes data IDs up to 0x0FFF inclusive, lengths 2..30.
    Profile 5: lengths 3..4096 inclusive, data IDs 0..0xFFFF.  make_profile names an unknown
    profile and the known ones."""
    assert Profile11(0xFFFF, 8).data_id == 0xFFFF
    for bad in (0x10000, -1):
        with pytest.raises(ValueError, match=f"Profile11: data id {bad} is not 16-bit"):
            Profile11(bad, 8)
    with pytest.raises(ValueError, match="Profile11: unknown data id mode 'Low'"):
        Profile11(0x123, 8, "Low")
    assert Profile11(0x0FFF, 8, DATA_ID_MODE_NIBBLE).nibble == 0xF
    with pytest.raises(ValueError, match="NIBBLE mode needs a data id <= 0x0FFF, got 0x1000"):
        Profile11(0x1000, 8, DATA_ID_MODE_NIBBLE)
    assert Profile11(0x123, 2).length == 2 and Profile11(0x123, P11_MAX_LENGTH).length == 30
    with pytest.raises(ValueError, match="2..30"):
        Profile11(0x123, 1)
    assert Profile05(0x123, 3).length == 3
    assert Profile05(0x123, P05_MAX_LENGTH).length == P05_MAX_LENGTH
    with pytest.raises(ValueError, match="3..4096"):
        Profile05(0x123, P05_MAX_LENGTH + 1)
    assert Profile05(0xFFFF, 8).data_id == 0xFFFF
    for bad in (0x10000, -1):
        with pytest.raises(ValueError, match=f"Profile05: data id {bad} is not 16-bit"):
            Profile05(bad, 8)
    assert isinstance(make_profile(PROFILE_05, 0x123, 8), Profile05)
    with pytest.raises(ValueError, match="unknown E2E profile 'Profile99'; known: Profile11, Profile05"):
        make_profile("Profile99", 0x123, 8)


def test_automaton_up_to_its_maximum_length_parity_form_above():
    """Frames of up to _AUTOMATON_MAX_LENGTH (24) bytes get the reduce automaton (one line,
    no int conversion), longer ones the parity form (int.from_bytes, then the masks); both
    give autosar-e2e's CRC at the boundary."""
    data_id = 0x0456
    short, long_ = Profile11(data_id, _AUTOMATON_MAX_LENGTH), Profile11(data_id, _AUTOMATON_MAX_LENGTH + 1)
    lines = short.crc_lines("f", "c")
    assert len(lines) == 1 and "reduce" in lines[0] and "fb" not in lines[0]
    lines = long_.crc_lines("f", "c")
    assert len(lines) == 2 and "fb(f, 'little')" in lines[0] and "bit_count" in lines[1]
    for prof in (short, long_):
        theirs = bytearray(LONG[:prof.length])
        theirs[1] = 0x07
        e2e.p11.e2e_p11_protect(theirs, data_id, increment_counter=False)
        assert prof.crc(theirs) == theirs[0]


def test_parity_masks_are_one_per_crc_bit():
    """_parity_masks returns K and exactly 8 masks (one per CRC bit, none touching byte 0, the
    CRC slot), and K ^ sum_j 2^j parity(frame & M_j) is autosar-e2e's CRC of frames."""
    data_id, length = 0x0789, 28
    k, masks = _parity_masks(Profile11(data_id, length).reference_crc, length)
    assert len(masks) == 8
    assert all(m & 0xFF == 0 for m in masks)
    for seed in range(5):
        theirs = bytearray((seed * 91 + i * 29 + 3) & 0xFF for i in range(length))
        theirs[1] &= 0xF0
        e2e.p11.e2e_p11_protect(theirs, data_id, increment_counter=False)
        m = int.from_bytes(theirs, "little")
        crc = k
        for j, mask in enumerate(masks):
            crc ^= ((m & mask).bit_count() & 1) << j
        assert crc == theirs[0], seed


def test_build_time_self_check_refuses_a_wrong_fast_form(monkeypatch):
    """Profile11 compares its fast CRC with p11_crc at construction: with the automaton of
    another polynomial (0x07 instead of 0x1D) swapped in, construction fails with an
    AssertionError naming the profile and the data ID."""
    monkeypatch.setattr(brdct_e2e, "_AUTOMATON", _make_automaton(_make_table(0x07)))
    with pytest.raises(AssertionError, match="Profile11: fast CRC of 0x123 differs from p11_crc"):
        Profile11(0x123, 8)


def test_crc_slot_entry_state_has_no_register_value():
    """The automaton's entry state for byte 0 (the CRC slot) maps every byte value to the state
    after the data ID, but is not a register state itself: entry 256 is None, so a buffer
    without even the CRC byte gives None (never equal to a received CRC), not the data ID's
    state."""
    prof = Profile11(0x123, 8)
    assert prof.crc(b"") is None


def test_profile_next_counter_steps_like_autosar_e2e():
    """The profile objects' next_counter (the codec's generic encode path) steps each counter
    value as autosar-e2e's protect with increment_counter does: Profile 11 0..14 then 0,
    Profile 5 0..255 then 0 (its own modulus 256, not Profile 11's 15); -1 (before the first
    frame) gives 0."""
    for prof, protect, offset, mask, modulus in (
            (Profile11(0x123, 8), e2e.p11.e2e_p11_protect, 1, 0x0F, 15),
            (Profile05(0x123, 8), e2e.p05.e2e_p05_protect, 2, 0xFF, 256)):
        assert prof.next_counter(-1) == 0
        for c in range(modulus):
            frame = bytearray(8)
            frame[offset] = c
            protect(frame, 0x123)
            assert prof.next_counter(c) == frame[offset] & mask == (c + 1) % modulus, (prof, c)


def test_crc8_table_and_automaton_match_crccheck():
    """_make_table(poly) (built once at import as _TABLE) is the 256-entry MSB-first CRC-8 step
    table: entry b = the register (start 0, no XOR) after the one byte b, i.e. crccheck's
    J1850 of [b ^ 0xFF] XOR 0xFF for poly 0x1D and crccheck's CRC-8 (SMBUS) of [b] for 0x07.
    _make_automaton(table) (built once as _AUTOMATON) has 256 states of 257 entries: entry b
    of state s is the state table[s ^ b] itself, entry 256 the register value s."""
    j1850 = bytes(Crc8SaeJ1850.calc([b ^ 0xFF]) ^ 0xFF for b in range(256))
    smbus = bytes(Crc8.calc([b]) for b in range(256))
    assert _make_table(0x1D) == j1850 == brdct_e2e._TABLE
    assert _make_table(0x07) == smbus
    for table in (j1850, smbus):
        states = _make_automaton(table)
        assert len(states) == 256
        for s, row in enumerate(states):
            assert len(row) == 257 and row[256] == s
            assert all(row[b] is states[table[s ^ b]] for b in range(256)), s
