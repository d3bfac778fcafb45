"""Worst-case bus load from the DBC (tools/design/busload.py): frame-length formulas and the 50 % budget."""

from __future__ import annotations

import pytest

from brdct_common.dbc import load_database
from firmware_py.xcp.slave import CAN_ID_MASTER, CAN_ID_SLAVE
from tools.design.busload import busload, classic_frame_bits, fd_frame_bits, main, xcp_channel_load


def test_classic_frame_formula_hand_computed():
    """Classic CAN, 11-bit id: 8 data bytes -> 64 + 47 + floor(97/4) = 135 bits (the figure
    in Davis et al. 2007); 0 bytes -> 47 + floor(33/4) = 55 bits."""
    assert classic_frame_bits(8) == 135
    assert classic_frame_bits(0) == 55
    with pytest.raises(ValueError, match="0..8 bytes, got 9"):
        classic_frame_bits(9)


def test_fd_frame_formula_hand_computed():
    """CAN FD, 16 data bytes (CRC-17):
    nominal = 17 header + floor(16/4)=4 stuff + 13 tail = 34 bits;
    data = ESI 1 + DLC 4 + 128 + (floor((17+5+128-1)/4)=37 - 4 = 33 stuff) + SC 4 + CRC 17
         + fixed stuff 1 + floor(20/4) = 6  -> 193 bits;
    at 1 / 8 Mbit/s: 34 us + 24.125 us = 58.125 us.
    48 bytes (CRC-21): data = 1 + 4 + 384 + (floor(405/4)=101 - 4) + 4 + 21 + 7 = 518 bits."""
    assert fd_frame_bits(16) == (34, 193)
    assert fd_frame_bits(48) == (34, 518)
    assert fd_frame_bits(8) == (34, 1 + 4 + 64 + (85 // 4 - 4) + 4 + 17 + 6)
    db = load_database()
    row = {r.name: r for r in busload(db).rows}["TCU_ACTUATOR_CMD"]
    assert row.frame_time_s == pytest.approx(58.125e-6)
    assert row.load_fraction == pytest.approx(58.125e-6 / 500e-6)


def test_dbc_realtime_load_under_limit_and_classic_would_not_fit():
    """At CAN FD 1M/8M the real-time message set needs < 50 % of the bus (worst case); the
    lockstep clock frames are counted separately; classic CAN 1 Mbit/s would need > 100 %."""
    result = busload(load_database())
    assert result.is_fd and (result.nominal_bps, result.data_bps) == (1_000_000, 8_000_000)
    assert result.limit_fraction == 0.5
    assert 0.40 < result.realtime_load < 0.50
    lockstep = {r.name for r in result.rows if r.lockstep_only}
    assert lockstep == {"LOCKSTEP_PLANT_TICK", "LOCKSTEP_TCU_DONE"}
    assert result.realtime_load == pytest.approx(
        sum(r.load_fraction for r in result.rows if not r.lockstep_only))
    assert result.lockstep_load == pytest.approx(2 * 48.125e-6 / 500e-6)
    assert result.classic_realtime_load > 1.0


def test_main_prints_table(capsys):
    """The CLI prints every message, the real-time total and the classic comparison, exit 0."""
    assert main([]) == 0
    out = capsys.readouterr().out
    for name in ("BENCH_SENSORS", "TCU_DIAG", "LOCKSTEP_TCU_DONE"):
        assert name in out
    assert "Real-time load 47.76 % (limit 50 %): OK" in out   # incl. the UDS frames at their 10 ms budget
    assert "Classic CAN at 1 Mbit/s would need" in out


def test_diagnostic_frames_count_on_the_bus_and_xcp_is_not_on_it():
    """What shares the control bus is counted: the UDS request and response (0x7E0, 0x7E8) at
    their worst-case 10 ms are in the real-time total. XCP's ids (0x550 / 0x551) are not in the
    DBC: the slave runs on the second channel (docs/can_contract.md), counted separately."""
    result = busload(load_database())
    rows = {r.id: r for r in result.rows}
    for fid in (0x7E0, 0x7E8):
        assert not rows[fid].lockstep_only and rows[fid].period_s == pytest.approx(0.010)
    without_uds = sum(r.load_fraction for r in result.rows if not r.lockstep_only and r.id not in (0x7E0, 0x7E8))
    assert result.realtime_load == pytest.approx(without_uds + rows[0x7E0].load_fraction + rows[0x7E8].load_fraction)
    assert CAN_ID_MASTER not in rows and CAN_ID_SLAVE not in rows


def test_xcp_channel_load_hand_computed():
    """Classic 8-byte frames, 135 bits worst case: at 1 Mbit/s 135 us, one per 0.5 ms tick =
    27 %, a command/response pair every tick = 54 %, 3 per-tick frames fit (405 us); the test's
    DAQ layout (5 per tick + 2 per 10 ms) = 135 % + 2.7 % would not fit on a real 1 Mbit/s can1
    (brdct_unix has no bit rate). At 500 kbit/s one frame is 270 us: 1 per tick fits."""
    x = xcp_channel_load(1, 0, 1_000_000)
    assert x.frame_time_s == pytest.approx(135e-6)
    assert x.daq_load == pytest.approx(0.27) and x.command_load == pytest.approx(0.54)
    assert x.max_tick_odts == 3
    assert xcp_channel_load(5, 2).daq_load == pytest.approx(5 * 0.27 + 2 * 135e-6 / 0.010)
    assert xcp_channel_load(1, 0, 500_000).max_tick_odts == 1
    with pytest.raises(ValueError):
        xcp_channel_load(-1)


def test_main_xcp_option_and_bad_input(capsys):
    """--xcp-odts prints the second channel's figure; bad input: one line, exit 2."""
    assert main(["--xcp-odts", "5,2"]) == 0
    out = capsys.readouterr().out
    assert "XCP is on the second channel" in out and "137.7 % DAQ" in out and "at most 3 per-tick" in out
    assert main(["--xcp-odts", "5"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--xcp-odts '5'" in err
