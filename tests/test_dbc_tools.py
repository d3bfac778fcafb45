"""The DBC read by two independent implementations (cantools, the project's reader, and
canmatrix, what ARXML/KCD/SYM/XLSX conversions use) gives the same bus: message count, ids, FD
flags, lengths, senders, signal layout, scaling, units and cycle attributes; `brdct dbc export`
writes files other tools read, and the list of what each format cannot carry is measured."""
from __future__ import annotations

import math
import os

import cantools
import pytest

canmatrix_formats = pytest.importorskip("canmatrix.formats")

from brdct_common.dbc import DEFAULT_DBC_PATH, load_database, message_timing  # noqa: E402
from tools.design import dbc_export  # noqa: E402


def _cm():
    return canmatrix_formats.loadp_flat(str(DEFAULT_DBC_PATH))


def test_cantools_and_canmatrix_read_the_same_bus():
    """Every message: same id, name, FD flag (canmatrix from the per-message VFrameFormat),
    length, sender, GenMsgCycleTime and BrdctCycleTimeUs; every signal: same start bit, length,
    byte order, sign, factor, offset, min, max, unit and receivers."""
    ct = load_database()
    cm = _cm()
    assert len(cm.frames) == len(ct.messages) >= 10
    frames = {f.arbitration_id.id: f for f in cm.frames}
    assert set(frames) == {m.frame_id for m in ct.messages}
    for m in ct.messages:
        f = frames[m.frame_id]
        assert f.name == m.name
        assert f.is_fd is True and m.is_fd is True, m.name
        assert f.size == m.length, m.name
        assert f.transmitters == m.senders, m.name
        assert f.cycle_time == m.cycle_time, m.name                      # GenMsgCycleTime [ms]
        us = int(f.attribute("BrdctCycleTimeUs", db=cm))
        assert us == m.dbc.attributes["BrdctCycleTimeUs"].value == round(message_timing(m).cycle_s * 1e6)
        assert m.cycle_time == math.ceil(us / 1000)                        # what GenMsgCycleTime shows
        sigs = {s.name: s for s in f.signals}
        assert set(sigs) == {s.name for s in m.signals}, m.name
        for s in m.signals:
            c = sigs[s.name]
            where = f"{m.name}.{s.name}"
            assert c.size == s.length, where
            assert c.is_little_endian == (s.byte_order == "little_endian"), where
            assert c.is_signed == s.is_signed, where
            # canmatrix's start_bit is the DBC's for Intel signals (all signals here are)
            assert c.start_bit == s.start, where
            assert float(c.factor) == pytest.approx(s.scale, rel=1e-12), where
            assert float(c.offset) == pytest.approx(s.offset, abs=1e-12), where
            assert float(c.min) == pytest.approx(s.minimum, rel=1e-12, abs=1e-12), where
            assert float(c.max) == pytest.approx(s.maximum, rel=1e-12, abs=1e-12), where
            assert (c.unit or None) == (s.unit or None), where
            assert sorted(c.receivers) == sorted(s.receivers), where


def test_half_millisecond_frames_show_one_millisecond_in_gen_msg_cycle_time():
    """GenMsgCycleTime is an integer in ms: the 0.5 ms frames show 1 ms there (what tools that
    read only it display); their true period is BrdctCycleTimeUs = 500 (docs/can_contract.md)."""
    for m in load_database().messages:
        us = m.dbc.attributes["BrdctCycleTimeUs"].value
        if us == 500:
            assert m.cycle_time == 1, m.name
        else:
            assert m.cycle_time * 1000 == us, m.name


def test_arxml_round_trip_keeps_fd_and_other_readers_see_the_frames(tmp_path):
    """`brdct dbc export --format arxml`: canmatrix reads every frame back as FD with the same
    ids and lengths; the XML itself (lxml, no canmatrix) has one frame triggering per message, each with
    CAN-FD rx behaviour, the DBC's identifiers and frame lengths. The KCD export is read by
    cantools (an independent KCD reader) with the same ids and lengths."""
    from lxml import etree
    ct = {m.frame_id: m for m in load_database().messages}
    out = tmp_path / "bench.arxml"
    assert dbc_export.main(["export", "--format", "arxml", "--out", str(out)]) == 0
    back = canmatrix_formats.loadp_flat(str(out))
    assert sorted((f.arbitration_id.id, f.size, f.is_fd) for f in back.frames) == \
        sorted((m.frame_id, m.length, True) for m in ct.values())
    root = etree.parse(str(out)).getroot()
    ns = {"a": root.nsmap[None]}
    trig = root.findall(".//a:CAN-FRAME-TRIGGERING", ns)
    assert len(trig) == len(ct)
    assert sorted(int(t.findtext("a:IDENTIFIER", namespaces=ns)) for t in trig) == sorted(ct)
    assert [t.findtext("a:CAN-FRAME-RX-BEHAVIOR", namespaces=ns) for t in trig] == ["CAN-FD"] * len(ct)
    lengths = sorted(int(x.text) for x in root.findall(".//a:CAN-FRAME/a:FRAME-LENGTH", ns))
    assert lengths == sorted(m.length for m in ct.values())
    kcd = tmp_path / "bench.kcd"
    assert dbc_export.main(["export", "--format", "kcd", "--out", str(kcd)]) == 0
    got = {m.frame_id: m.length for m in cantools.database.load_file(str(kcd), strict=False).messages}
    assert got == {fid: m.length for fid, m in ct.items()}


def test_documented_losses_are_the_measured_ones():
    """DOCUMENTED_LOSSES (copied into docs/can_contract.md) is what a fresh canmatrix round trip
    of the DBC loses, format by format: the table cannot go stale."""
    for fmt in dbc_export.FORMATS:
        measured = {k.split(" (")[0] for k in dbc_export.round_trip_losses(fmt)}
        assert measured == set(dbc_export.DOCUMENTED_LOSSES[fmt]), fmt
    doc = (DEFAULT_DBC_PATH.parents[1] / "docs" / "can_contract.md").read_text()
    for fmt, kinds in dbc_export.DOCUMENTED_LOSSES.items():
        for kind in kinds:
            assert f"`{kind}`" in doc, (fmt, kind)


def test_compare_sees_a_dropped_fd_flag_and_scaling():
    """The comparison itself: a matrix with one frame turned classic and one factor changed is
    reported as exactly those two losses."""
    a, b = _cm(), _cm()
    f = next(x for x in b.frames if x.name == "BENCH_SENSORS")
    f.is_fd = False
    f.signals[2].factor = f.signals[2].factor * 2
    lost = dbc_export.compare(a, b)
    assert lost == {"frame is_fd": ["BENCH_SENSORS"], "signal factor": [f"BENCH_SENSORS.{f.signals[2].name}"]}


@pytest.mark.parametrize("argv, what", [
    (["export", "--format", "arxml", "--out", "/nonexistent-dir/x.arxml"], "/nonexistent-dir"),
    (["export", "--format", "dbf"], "--format"),
    (["export", "--format", "kcd", "--out", "x.arxml"], ".kcd"),
    (["frobnicate"], "frobnicate"),
])
def test_export_bad_input_one_line_exit_2(argv, what, capsys):
    """Unwritable/missing output directory, unknown format or subcommand, wrong suffix: one
    stderr line naming it, exit 2, no traceback."""
    try:
        rc = dbc_export.main(argv)
    except SystemExit as exc:
        rc = exc.code
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and what in err[0], err


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only directories")
def test_export_read_only_directory(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        assert dbc_export.main(["export", "--format", "arxml", "--out", str(ro / "x.arxml")]) == 2
    finally:
        ro.chmod(0o700)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot write" in err[0]


def test_export_into_a_file_path_is_refused(tmp_path, capsys):
    """An output whose parent is a file (cannot be written even by root): one line, exit 2."""
    f = tmp_path / "file"
    f.write_text("x")
    assert dbc_export.main(["export", "--format", "arxml", "--out", str(f / "x.arxml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(f) in err[0]


def test_lint_requires_the_per_message_frame_format(tmp_path):
    """A DBC whose FD frame is FD only through the VFrameFormat default is reported by the lint
    (canmatrix reads it as classic), naming the message and the line to add."""
    from brdct_common.dbc import lint_database
    text = DEFAULT_DBC_PATH.read_text().replace('BA_ "VFrameFormat" BO_ 272 14;\n', "")
    path = tmp_path / "no_fd_272.dbc"
    path.write_text(text)
    problems = lint_database(load_database(path, strict=False))
    assert [p for p in problems if "VFrameFormat" in p] == \
        ['message BENCH_SENSORS: CAN FD only through the VFrameFormat default; add BA_ "VFrameFormat" BO_ 272 14;']
    assert not [f for f in canmatrix_formats.loadp_flat(str(path)).frames if f.name == "BENCH_SENSORS"][0].is_fd
