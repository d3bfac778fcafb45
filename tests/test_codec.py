"""MessageCodec / Codebook: equivalence with cantools, clamping, rejection, layout rule, allocation."""

from __future__ import annotations

import gc
import math
import sys

import cantools
import pytest
from hypothesis import given, settings, strategies as st

from brdct_common.codec import (e2e_seal, Codebook, CodecLayoutError, DECODE_BAD_LENGTH, DECODE_CRC_ERROR,
                                DECODE_OK, DECODE_OUT_OF_RANGE, MessageCodec)
from brdct_common.dbc import load_database, message_timing

DB = load_database()
TX = {n: Codebook(DB, n) for n in ("TCU", "BENCH", "TESTER")}   # TESTER: the UDS request
LOGGER = Codebook(DB, "LOGGER")
MESSAGES = [m.name for m in DB.messages]
PROTOCOL = ("Crc", "Counter")


def _sender_codec(name):
    message = DB.get_message_by_name(name)
    return TX[message.senders[0]][name]


def _in_range_values(message):
    """Strategy: dict of physical values inside [min, max] for every non-protocol signal."""
    return st.fixed_dictionaries({
        s.name: st.floats(s.minimum, s.maximum, allow_nan=False)
        for s in message.signals if s.name not in PROTOCOL})


@settings(max_examples=60, deadline=None)
@given(st.sampled_from(MESSAGES), st.data())
def test_encode_matches_cantools_decode_within_half_lsb(name, data):
    """Our encoder writes frames that cantools decodes to the input within half an LSB,
    with the alive counter and a valid CRC set by the codec."""
    message = DB.get_message_by_name(name)
    values = data.draw(_in_range_values(message))
    codec = _sender_codec(name)
    for sig, v in values.items():
        codec.values[codec.index(sig)] = v
    # the codebook is shared by this module's tests (test_clamping_and_nonfinite_values leaves
    # its counts at 2 / 3): judge this encode by what it adds, so the test holds in any order
    clamps, nonfinite = codec.clamp_count, codec.nonfinite_count
    msg = codec.encode()
    assert msg is codec.message and msg.data is codec.buffer
    assert msg.arbitration_id == message.frame_id and msg.dlc == message.length
    assert msg.is_fd and msg.bitrate_switch and not msg.is_extended_id
    decoded = message.decode(bytes(msg.data), decode_choices=False)
    for s in message.signals:
        if s.name in PROTOCOL:
            continue
        assert abs(decoded[s.name] - values[s.name]) <= s.scale / 2 * (1 + 1e-9) + 1e-12, s.name
    if codec.e2e:
        assert decoded["Crc"] == codec.e2e_profile.reference_crc(msg.data)
        assert decoded["Counter"] == codec.tx_counter
    assert codec.clamp_count == clamps and codec.nonfinite_count == nonfinite


@settings(max_examples=60, deadline=None)
@given(st.sampled_from(MESSAGES), st.data())
def test_decode_matches_cantools_encode(name, data):
    """Frames encoded by cantools (CRC patched in) decode to cantools' own decoded values."""
    message = DB.get_message_by_name(name)
    values = data.draw(_in_range_values(message))
    timing = message_timing(message)
    if timing.e2e:
        values["Crc"] = 0
        values["Counter"] = data.draw(st.integers(0, 14))
    frame = bytearray(message.encode(values, strict=True, padding=False))
    if timing.e2e:
        e2e_seal(message, frame)
    expected = message.decode(bytes(frame), decode_choices=False)
    codec = LOGGER[name]
    assert codec.decode(frame, len(frame)) == DECODE_OK
    for i, s in enumerate(message.signals):
        assert codec.values[i] == pytest.approx(expected[s.name], rel=1e-12, abs=1e-12), s.name
    if timing.e2e:
        assert codec.counter == values["Counter"]


@settings(max_examples=80, deadline=None)
@given(st.sampled_from(MESSAGES), st.data())
def test_generated_code_matches_generic_reference(name, data):
    """The per-message generated encode/validate (codec.source) behave exactly like the
    generic loop methods of the class on arbitrary values (incl. out-of-range, NaN, inf)
    and on arbitrary payloads with a valid CRC."""
    message = DB.get_message_by_name(name)
    fast, ref = MessageCodec(message), MessageCodec(message)
    values = data.draw(st.lists(st.floats(allow_nan=True, allow_infinity=True, width=32),
                                min_size=len(fast.values), max_size=len(fast.values)))
    fast.values[:] = values
    ref.values[:] = values
    fast.encode()
    MessageCodec.encode(ref)
    assert fast.buffer == ref.buffer and fast.values == ref.values
    assert (fast.clamp_count, fast.nonfinite_count, fast.last_bad_signal, fast.tx_counter) == \
        (ref.clamp_count, ref.nonfinite_count, ref.last_bad_signal, ref.tx_counter)
    frame = bytearray(data.draw(st.binary(min_size=message.length, max_size=message.length)))
    if fast.e2e:
        e2e_seal(message, frame)
    assert fast.validate(frame, len(frame)) == MessageCodec.validate(ref, frame, len(frame))
    assert fast._scratch == ref._scratch and fast.last_bad_signal == ref.last_bad_signal
    assert fast.counter == ref.counter


def test_clamping_and_nonfinite_values():
    """Out-of-range commands are clamped to the DBC limits and counted; NaN/inf are sent as
    the clamp of 0 and counted separately; last_bad_signal names the offending signal."""
    codec = TX["TCU"]["TCU_ACTUATOR_CMD"]
    codec.clamp_count = codec.nonfinite_count = 0
    i_c1 = codec.index("C1_MotorCurrentCmd")
    i_ps = codec.index("PS_SpeedCmd")
    i_tq = codec.index("PS_TorqueCmd")
    codec.values[i_c1] = 40.0        # > 25 A
    codec.values[i_ps] = -1e9        # < -600 rad/s
    codec.values[i_tq] = float("nan")
    msg = codec.encode()
    decoded = DB.decode_message("TCU_ACTUATOR_CMD", bytes(msg.data))
    assert decoded["C1_MotorCurrentCmd"] == pytest.approx(25.0)
    assert decoded["PS_SpeedCmd"] == pytest.approx(-600.0)
    assert decoded["PS_TorqueCmd"] == 0.0
    assert codec.clamp_count == 2 and codec.nonfinite_count == 1
    assert codec.last_bad_signal == i_ps  # highest index of the three offending signals
    codec.values[i_tq] = float("nan")
    codec.encode()
    assert codec.last_bad_signal == i_tq and codec.clamp_count == 2
    codec.values[i_c1] = float("-inf")
    codec.encode()
    assert codec.nonfinite_count == 3 and codec.values[i_c1] == 0.0


def test_nonfinite_maps_to_clamp_of_zero_when_zero_is_out_of_range():
    """A NaN on a signal with range [5, 10] is sent as 5 (0 clamped into the range)."""
    db = cantools.database.load_string(
        'VERSION ""\nBU_: A B\nBO_ 100 M: 8 A\n SG_ X : 0|16@1+ (0.5,0) [5|10] "m" B\n',
        database_format="dbc")
    codec = MessageCodec(db.messages[0])
    codec.values[0] = float("nan")
    codec.encode()
    assert db.decode_message("M", bytes(codec.buffer))["X"] == 5.0
    assert codec.nonfinite_count == 1


def test_rejected_frames_keep_previous_values():
    """Bad length, CRC error and out-of-range frames are rejected and the values list still
    holds the previous good frame; the out-of-range signal is named by last_bad_signal."""
    tx = TX["BENCH"]["BENCH_SENSORS"]
    rx = TX["TCU"]["BENCH_SENSORS"]
    i_speed = tx.index("PS_Speed")
    tx.values[i_speed] = 123.4
    good = bytes(tx.encode().data)
    assert rx.decode(good, len(good)) == DECODE_OK
    before = list(rx.values)
    assert rx.values[i_speed] == pytest.approx(123.4, abs=0.01)
    assert rx.decode(good[:32], 32) == DECODE_BAD_LENGTH
    assert rx.decode(good, 32) == DECODE_BAD_LENGTH
    bad_crc = bytearray(good)
    bad_crc[0] ^= 0xFF
    assert rx.decode(bad_crc, len(bad_crc)) == DECODE_CRC_ERROR
    out = bytearray(good)
    out[20:22] = (32600).to_bytes(2, "little", signed=True)  # 652 rad/s > 650
    e2e_seal(DB.get_message_by_name("BENCH_SENSORS"), out)
    assert rx.decode(out, len(out)) == DECODE_OUT_OF_RANGE
    assert rx.last_bad_signal == i_speed
    assert rx.values == before
    # Profile 11 counter 15 (never sent) is out of range although its CRC is right
    cmd_tx, cmd_rx = TX["TCU"]["TCU_ACTUATOR_CMD"], TX["BENCH"]["TCU_ACTUATOR_CMD"]
    counter15 = bytearray(cmd_tx.encode().data)
    assert cmd_rx.decode(counter15, len(counter15)) == DECODE_OK
    before = list(cmd_rx.values)
    counter15[1] |= 0x0F
    e2e_seal(DB.get_message_by_name("TCU_ACTUATOR_CMD"), counter15)
    assert cmd_rx.decode(counter15, len(counter15)) == DECODE_OUT_OF_RANGE
    assert cmd_rx.last_bad_signal == cmd_rx.index("Counter")
    assert cmd_rx.values == before


def test_layout_rule_errors_name_message_and_signal():
    """Signals straddling a byte boundary or big-endian ones are refused at build time."""
    straddle = cantools.database.load_string(
        'VERSION ""\nBU_: A B\nBO_ 100 BAD: 8 A\n SG_ Speed : 4|8@1+ (1,0) [0|255] "m" B\n',
        database_format="dbc")
    with pytest.raises(CodecLayoutError, match="message BAD signal Speed: start bit 4 length 8"):
        MessageCodec(straddle.messages[0])
    big = cantools.database.load_string(
        'VERSION ""\nBU_: A B\nBO_ 100 BIG: 8 A\n SG_ Force : 7|16@0+ (1,0) [0|100] "N" B\n',
        database_format="dbc")
    with pytest.raises(CodecLayoutError, match="message BIG signal Force: byte order big_endian"):
        MessageCodec(big.messages[0])


def test_codebook_roles_and_index_errors():
    """TCU sends the commands/status and receives the bench frames; unknown names list the
    known ones."""
    tcu = TX["TCU"]
    assert {c.name for c in tcu.tx} == {"LOCKSTEP_TCU_DONE", "TCU_ACTUATOR_CMD", "TCU_STATUS",
                                        "TCU_GEAR_CMD", "TCU_DIAG", "UDS_RESP_TCU"}
    assert {c.name for c in tcu.rx} == {"LOCKSTEP_PLANT_TICK", "BENCH_SENSORS",
                                        "BENCH_DRIVER_REQUEST", "BENCH_SCENARIO_CTRL",
                                        "BENCH_STATUS", "UDS_REQ_TCU"}
    assert tcu.by_id[0x110] is tcu.by_name["BENCH_SENSORS"]
    with pytest.raises(KeyError, match="known signals: Crc, Counter"):
        tcu["TCU_GEAR_CMD"].index("Nope")
    with pytest.raises(ValueError, match="known nodes: TCU, BENCH, LOGGER"):
        Codebook(DB, "ECU")


def _assert_allocation_free(fn, n):
    """Run fn() n times after warm-up; no net memory blocks and no gc collection.

    gc.collect() runs before the warm-up because a full collection empties CPython's
    float/tuple free lists, which the warm-up then refills.
    """
    collections = []

    def on_gc(phase, info):
        collections.append(phase)

    gc.collect()
    for _ in range(200):
        fn()
    gc.callbacks.append(on_gc)
    try:
        loop = range(n)
        before = sys.getallocatedblocks()
        for _ in loop:
            fn()
        after = sys.getallocatedblocks()
    finally:
        gc.callbacks.remove(on_gc)
    assert after - before <= 2, f"{after - before} blocks leaked over {n} calls"
    assert collections == [], "gc collection during the hot loop"


def test_encode_decode_allocation_free():
    """10,000 encode+decode cycles of the three 0.5 ms frames with changing values allocate
    nothing that survives and trigger no garbage collection."""
    pairs = [(TX["TCU"]["TCU_ACTUATOR_CMD"], TX["BENCH"]["TCU_ACTUATOR_CMD"]),
             (TX["BENCH"]["BENCH_SENSORS"], TX["TCU"]["BENCH_SENSORS"]),
             (TX["TCU"]["TCU_STATUS"], TX["BENCH"]["TCU_STATUS"])]
    i_cur = pairs[0][0].index("C1_MotorCurrentCmd")
    i_force = pairs[1][0].index("C1_ActuatorForce")
    i_mu = pairs[2][0].index("C1_MuEst")
    state = [0.0]
    results = [0, 0, 0]

    def cycle():
        x = state[0] + 0.001
        if x > 1.0:
            x = -1.0
        state[0] = x
        pairs[0][0].values[i_cur] = 20.0 * x
        pairs[1][0].values[i_force] = 1500.0 * x
        pairs[2][0].values[i_mu] = 0.5 + 0.4 * x
        for k in range(3):
            tx, rx = pairs[k]
            msg = tx.encode()
            results[k] = rx.decode(msg.data, msg.dlc)

    _assert_allocation_free(cycle, 10_000)
    assert results == [DECODE_OK, DECODE_OK, DECODE_OK]
    assert pairs[1][1].values[i_force] == pytest.approx(pairs[1][0].values[i_force], abs=0.1)
    assert math.isfinite(pairs[2][1].values[i_mu])
