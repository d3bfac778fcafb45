"""The two receive paths of the generated validate/decode agree with the generic reference.

On a little-endian host the generated code copies the payload into the codec's receive
buffer and reads each byte-aligned field through a memoryview cast at build
(brdct_common.codec._rx_views); on a big-endian host it falls back to one struct.unpack_from
of the little-endian frame struct.  Both are checked here on this host (the fallback is
forced with NATIVE_RX_VIEWS = False), on every DBC message and on a synthetic message with
every field format ('B', 'b', 'H', 'h', 'I', 'i', bit fields, an offset), including payloads
longer than the DLC.
"""

from __future__ import annotations

import cantools
import pytest
from hypothesis import given, settings, strategies as st

import brdct_common.codec as codec_mod
from brdct_common.codec import DECODE_OK, MessageCodec, e2e_seal
from brdct_common.dbc import load_database

DB = load_database()

ALL_FORMATS = cantools.database.load_string(
    'VERSION ""\nBU_: A B\nBO_ 100 ALLFMT: 16 A\n'
    ' SG_ U8 : 0|8@1+ (1,0) [0|200] "" B\n'
    ' SG_ S8 : 8|8@1- (0.5,-3) [-60|60] "" B\n'
    ' SG_ U16 : 16|16@1+ (0.01,0) [0|600] "" B\n'
    ' SG_ S16 : 32|16@1- (1,0) [-32768|32767] "" B\n'
    ' SG_ Lo : 48|3@1+ (1,0) [0|5] "" B\n'
    ' SG_ Hi : 51|5@1- (1,0) [-16|15] "" B\n'
    ' SG_ U32 : 64|32@1+ (1,0) [0|4000000000] "" B\n'
    ' SG_ S32 : 96|32@1- (0.001,10) [-2000000|2000000] "" B\n',
    database_format="dbc").messages[0]

MESSAGES = [m for m in DB.messages] + [ALL_FORMATS]


def _build(message, native: bool, monkeypatch) -> MessageCodec:
    monkeypatch.setattr(codec_mod, "NATIVE_RX_VIEWS", native)
    return MessageCodec(message)


def test_paths_are_the_ones_claimed(monkeypatch):
    """View path: no unpack_frame call and one view per multi-byte/signed-byte field; the
    fallback: one unpack_frame call and no views."""
    for message in MESSAGES:
        views = _build(message, True, monkeypatch)
        fallback = _build(message, False, monkeypatch)
        if codec_mod.sys.byteorder == "little":
            assert "unpack_frame(" not in views.source, message.name
        assert "unpack_frame(" in fallback.source and not fallback._rx_views, message.name
    c = _build(ALL_FORMATS, True, monkeypatch)
    assert sorted(v.format for v in c._rx_views.values()) == sorted("bHhIi")


@settings(max_examples=150, deadline=None)
@given(st.sampled_from(range(len(MESSAGES))), st.data())
def test_view_and_fallback_paths_match_the_generic_reference(k, data):
    """Arbitrary payloads (valid CRC for E2E messages, some out of range), exact and longer
    buffers: both generated paths return what the generic validate returns, with the same
    scratch values, last_bad_signal and counter; decode publishes the same values."""
    message = MESSAGES[k]
    mp = pytest.MonkeyPatch()
    try:
        views, fallback = _build(message, True, mp), _build(message, False, mp)
    finally:
        mp.undo()
    ref = MessageCodec(message)
    L = message.length
    frame = bytearray(data.draw(st.binary(min_size=L, max_size=L)))
    if ref.e2e:
        e2e_seal(message, frame)
    extra = data.draw(st.binary(max_size=8))
    for payload in (frame, bytes(frame), frame + extra):
        for c in (views, fallback):
            c.last_bad_signal = ref.last_bad_signal = -1
            expected = MessageCodec.validate(ref, payload, L)
            assert c.validate(payload, L) == expected, (message.name, c.source)
            assert c._scratch == ref._scratch and c.last_bad_signal == ref.last_bad_signal
            assert c.counter == ref.counter
            before = list(c.values)
            rc = c.decode(payload, L)
            assert rc == expected
            assert c.values == (ref._scratch if rc == DECODE_OK else before)
