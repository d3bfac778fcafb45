"""``brdct a2l`` against the firmware: the A2L it writes is parsed by an independent parser
(pya2l, a Go A2L grammar behind gRPC; not our writer's code) and every MEASUREMENT and
CHARACTERISTIC it describes has the address, data type, limits and unit of the firmware's
registry (firmware_py/xcp/registry.py, what the slave serves), the record layouts and
conversions it names exist, and IF_DATA XCP carries the slave's CAN ids, CTO/DTO sizes, DAQ
list count and event channels."""
from __future__ import annotations

import subprocess
import sys

import pytest

from firmware_py.xcp import slave
from firmware_py.xcp.registry import CHARACTERISTICS, MEASUREMENTS

pya2l_parser = pytest.importorskip("pya2l.parser")


@pytest.fixture(scope="module")
def a2l_tree(tmp_path_factory):
    out = tmp_path_factory.mktemp("a2l") / "brdct_tcu.a2l"
    subprocess.run([sys.executable, "-m", "tools.cli", "a2l", "--out", str(out)], check=True)
    with pya2l_parser.A2lParser() as p:
        tree = p.tree_from_a2l(out.read_bytes())
        warnings = list(p.warnings)
    return tree, warnings


def _num(v) -> float:
    return float(v.Source) if v.Source else float(v.Value)


def test_measurements_and_characteristics_match_the_registry(a2l_tree):
    tree, _ = a2l_tree
    mod = tree.PROJECT.MODULE[0]
    cms = {c.Name.Value: c for c in mod.COMPU_METHOD}
    layouts = {r.Name.Value: r for r in mod.RECORD_LAYOUT}
    meas = {m.Name.Value: m for m in mod.MEASUREMENT}
    assert set(meas) == {m.name for m in MEASUREMENTS}
    for m in MEASUREMENTS:
        a = meas[m.name]
        assert int(a.ECU_ADDRESS.Address.Value) == m.address, m.name
        assert a.DataType.Value == m.datatype, m.name
        assert (_num(a.LowerLimit), _num(a.UpperLimit)) == (m.lower, m.upper), m.name
        assert a.PHYS_UNIT.Unit.Value == m.unit, m.name
        assert a.Conversion.Value in cms
    chars = {c.Name.Value: c for c in mod.CHARACTERISTIC}
    assert set(chars) == {c.name for c in CHARACTERISTICS}
    for c in CHARACTERISTICS:
        a = chars[c.name]
        assert a.Type == "VALUE"
        assert int(a.Address.Value) == c.address, c.name
        assert (_num(a.LowerLimit), _num(a.UpperLimit)) == (c.lower, c.upper), c.name
        assert a.PHYS_UNIT.Unit.Value == c.unit
        assert a.Conversion.Value in cms
        layout = layouts[a.Deposit.Value]
        assert layout.FNC_VALUES.DataType.Value == c.datatype
    # no two objects share a byte of the virtual address space
    spans = sorted((x.address, x.address + x.size) for x in MEASUREMENTS + CHARACTERISTICS)
    assert all(a_end <= b for (_, a_end), (b, _) in zip(spans, spans[1:]))


def _generic(blob_list, name):
    return [b.Generic for b in blob_list if b.HasField("Generic") and b.Generic.Name.Value == name]


def _elements(generic):
    out = []
    for e in generic.Element:
        if e.HasField("Long"):
            out.append(int(e.Long.Value or 0))
        elif e.HasField("Identifier"):
            out.append(e.Identifier.Value)
        elif e.HasField("String"):
            out.append(e.String.Value)
        else:
            out.append(None)        # a nested block (TIMESTAMP_SUPPORTED, EVENT)
    return out


def test_if_data_xcp_on_can_matches_the_slave(a2l_tree):
    tree, _ = a2l_tree
    mod = tree.PROJECT.MODULE[0]
    xcp = [d for d in mod.IF_DATA if d.Name.Value == "XCP"]
    assert len(xcp) == 1
    blob = xcp[0].Blob
    on_can = _elements(_generic(blob, "XCP_ON_CAN")[0])
    assert on_can[on_can.index("CAN_ID_MASTER") + 1] == slave.CAN_ID_MASTER
    assert on_can[on_can.index("CAN_ID_SLAVE") + 1] == slave.CAN_ID_SLAVE
    proto = _elements(_generic(blob, "PROTOCOL_LAYER")[0])
    assert proto[8:10] == [slave.MAX_CTO, slave.MAX_DTO]
    assert "BYTE_ORDER_MSB_LAST" in proto
    daq = _generic(blob, "DAQ")[0]
    head = _elements(daq)
    assert head[:3] == ["DYNAMIC", slave.MAX_DAQ, len(slave.EVENTS)]
    events = [_elements(g) for g in _generic(daq.Element, "EVENT")]
    # EVENT: name, short name, channel number, DAQ, max DAQ lists, cycle, time unit, priority
    assert [(e[0], e[2], e[5], e[6]) for e in events] == \
        [(name, number, cycle, unit) for number, name, _, cycle, unit in slave.EVENTS]
