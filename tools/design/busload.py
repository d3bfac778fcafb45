"""Worst-case CAN bus load of the DBC message set, with bit stuffing.

Classic CAN, 11-bit identifier, n data bytes (Davis, Burns, Bril, Lukkien, "Controller Area
Network (CAN) schedulability analysis: Refuted, revisited and revised", Real-Time Systems
35(3):239-272, 2007, eq. 3 with g = 34)::

    bits = 8n + 47 + floor((34 + 8n - 1) / 4)

(34 stuffable header/CRC bits + 8n data bits, 13 unstuffed bits: CRC delimiter, ACK slot and
delimiter, EOF 7, IFS 3; worst-case one stuff bit after the first 5 and then every 4 bits.)

CAN FD, 11-bit identifier, FD base frame format, bit-rate switching (ISO 11898-1:2015; the
worst-case dynamic-stuffing argument is the same as above):

Arbitration phase, nominal bit rate ``bits_nominal``:

- SOF 1 + identifier 11 + RRS 1 + IDE 1 + FDF 1 + res 1 + BRS 1 = 17 bits,
- dynamic stuff bits over those 17 bits, worst case floor((17 - 1) / 4) = 4 (the stuff bit that
  may follow BRS is counted at the slower nominal rate: conservative),
- CRC delimiter 1 + ACK slot 1 + ACK delimiter 1 + EOF 7 + IFS 3 = 13 bits
  (the switch back happens in the CRC delimiter; counted at the nominal rate: conservative),

  so bits_nominal = 34 for every frame.

Data phase, data bit rate ``bits_data``:

- ESI 1 + DLC 4 + data 8n,
- dynamic stuff bits: the stuffing run continues from SOF to the end of the data field
  (17 + 5 + 8n bits), worst case floor((17 + 5 + 8n - 1) / 4) minus the 4 already counted in
  the arbitration phase,
- stuff count 4 bits (3-bit Gray-coded count + parity) and CRC-17 (n <= 16) or CRC-21 (n > 16),
- fixed stuff bits: one before the stuff count and one after every 4 bits of stuff count +
  CRC: 1 + floor((4 + L_crc - 1) / 4) = 6 for CRC-17, 7 for CRC-21.

Frame time = bits_nominal / nominal_bps + bits_data / data_bps; load = frame time / period.
Real-time load excludes ``BrdctLockstepOnly`` frames (never sent in real-time mode); they are
reported separately.  The classic-CAN comparison sends the same payloads as ceil(n/8) classic
frames of 8 bytes at the nominal rate (1 Mbit/s for this DBC).
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass

from brdct_common.dbc import bus_bitrates, database_attribute, load_database, message_timing

CLASSIC_MAX_PAYLOAD = 8


def classic_frame_bits(n_bytes: int) -> int:
    """Worst-case bits of a classic CAN frame with 11-bit id and n_bytes (0..8) data bytes."""
    if not 0 <= n_bytes <= CLASSIC_MAX_PAYLOAD:
        raise ValueError(f"classic CAN payload must be 0..8 bytes, got {n_bytes}")
    return 8 * n_bytes + 47 + (34 + 8 * n_bytes - 1) // 4


def fd_frame_bits(n_bytes: int) -> tuple[int, int]:
    """Worst-case (bits at nominal rate, bits at data rate) of a CAN FD frame, 11-bit id, BRS."""
    if n_bytes < 0 or n_bytes > 64:
        raise ValueError(f"CAN FD payload must be 0..64 bytes, got {n_bytes}")
    header = 1 + 11 + 1 + 1 + 1 + 1 + 1  # SOF, ID, RRS, IDE, FDF, res, BRS
    header_stuff = (header - 1) // 4
    tail = 1 + 1 + 1 + 7 + 3  # CRC delim, ACK slot, ACK delim, EOF, IFS
    bits_nominal = header + header_stuff + tail
    control_data = 1 + 4 + 8 * n_bytes  # ESI, DLC, data
    dynamic_stuff = (header + control_data - 1) // 4 - header_stuff
    crc_len = 17 if n_bytes <= 16 else 21
    stuff_count = 4
    fixed_stuff = 1 + (stuff_count + crc_len - 1) // 4
    bits_data = control_data + dynamic_stuff + stuff_count + crc_len + fixed_stuff
    return bits_nominal, bits_data


@dataclass(frozen=True)
class BusLoadRow:
    """One message: bytes = payload length; period_s; worst-case bits per phase; frame_time_s;
    load_fraction = frame_time_s / period_s; classic_frames / classic_time_s = the same payload
    over classic CAN at the nominal rate in 8-byte frames."""

    name: str
    id: int
    bytes: int
    period_s: float
    lockstep_only: bool
    bits_nominal: int
    bits_data: int
    frame_time_s: float
    load_fraction: float
    classic_frames: int
    classic_time_s: float
    classic_load_fraction: float


@dataclass(frozen=True)
class BusLoadResult:
    """Per-message rows and totals (fractions of bus time, 1.0 = 100 %)."""

    nominal_bps: int
    data_bps: int
    is_fd: bool
    limit_fraction: float
    rows: tuple[BusLoadRow, ...]
    realtime_load: float
    lockstep_load: float
    classic_realtime_load: float

    @property
    def total_load(self) -> float:
        """Load in lockstep mode (real-time frames plus lockstep clock frames)."""
        return self.realtime_load + self.lockstep_load


def busload(db) -> BusLoadResult:
    """Worst-case bus load of every periodic message of ``db`` at the DBC bit rates."""
    nominal_bps, data_bps, is_fd = bus_bitrates(db)
    limit_pct = database_attribute(db, "BrdctBusLoadLimitPct") or 100
    rows = []
    for message in db.messages:
        timing = message_timing(message)
        if timing.cycle_s <= 0:
            raise ValueError(f"message {message.name} has no period; bus load undefined")
        n = message.length
        if is_fd and message.is_fd:
            bits_nominal, bits_data = fd_frame_bits(n)
        else:
            bits_nominal, bits_data = classic_frame_bits(n), 0
        frame_time = bits_nominal / nominal_bps + (bits_data / data_bps if bits_data else 0.0)
        classic_frames = max(1, math.ceil(n / CLASSIC_MAX_PAYLOAD))
        classic_time = classic_frames * classic_frame_bits(CLASSIC_MAX_PAYLOAD) / nominal_bps
        rows.append(BusLoadRow(
            name=message.name, id=message.frame_id, bytes=n, period_s=timing.cycle_s,
            lockstep_only=timing.lockstep_only, bits_nominal=bits_nominal, bits_data=bits_data,
            frame_time_s=frame_time, load_fraction=frame_time / timing.cycle_s,
            classic_frames=classic_frames, classic_time_s=classic_time,
            classic_load_fraction=classic_time / timing.cycle_s))
    realtime = sum(r.load_fraction for r in rows if not r.lockstep_only)
    lockstep = sum(r.load_fraction for r in rows if r.lockstep_only)
    classic = sum(r.classic_load_fraction for r in rows if not r.lockstep_only)
    return BusLoadResult(nominal_bps=nominal_bps, data_bps=data_bps, is_fd=is_fd,
                         limit_fraction=limit_pct / 100.0, rows=tuple(rows),
                         realtime_load=realtime, lockstep_load=lockstep,
                         classic_realtime_load=classic)


# XCP (docs/xcp.md) is on the second channel, never on the DBC's bus (docs/can_contract.md, "the
# XCP decision"): its frames are not in the DBC and not in the totals above. Its own channel:
# classic 8-byte frames (firmware_py/xcp/slave.py MAX_CTO = MAX_DTO = 8), one DAQ frame per ODT
# and event, and at most one command answered per tick (one CMD/RES pair per 0.5 ms).
XCP_FRAME_BYTES = 8
XCP_TICK_S = 0.0005
XCP_DEFAULT_BPS = 1_000_000


@dataclass(frozen=True)
class XcpChannelLoad:
    """Worst-case load of the XCP channel: ``tick_odts`` DAQ frames every tick, ``task_odts``
    every 10 ms, plus (``with_commands``) one CMD/RES pair per tick; fractions of bus time."""

    bitrate_bps: int
    tick_odts: int
    task_odts: int
    frame_time_s: float
    daq_load: float
    command_load: float
    max_tick_odts: int            # per-tick ODTs that fit in the channel (100 %) without commands

    @property
    def total_load(self) -> float:
        return self.daq_load + self.command_load


def xcp_channel_load(tick_odts: int, task_odts: int = 0, bitrate_bps: int = XCP_DEFAULT_BPS) -> XcpChannelLoad:
    """Worst-case load of a DAQ configuration on the XCP channel (classic CAN, 11-bit ids)."""
    if tick_odts < 0 or task_odts < 0 or bitrate_bps <= 0:
        raise ValueError("ODT counts must be >= 0 and the bit rate > 0")
    frame = classic_frame_bits(XCP_FRAME_BYTES) / bitrate_bps
    return XcpChannelLoad(bitrate_bps=bitrate_bps, tick_odts=tick_odts, task_odts=task_odts,
                          frame_time_s=frame,
                          daq_load=tick_odts * frame / XCP_TICK_S + task_odts * frame / 0.010,
                          command_load=2 * frame / XCP_TICK_S,
                          max_tick_odts=int(XCP_TICK_S // frame))


def format_xcp(x: XcpChannelLoad) -> str:
    return (f"XCP is on the second channel (docs/xcp.md), not on this bus and not in the totals above. "
            f"There, classic CAN {x.bitrate_bps / 1e6:g} Mbit/s, 8-byte frames of {x.frame_time_s * 1e6:.0f} us "
            f"worst case: {x.tick_odts} ODT frame(s) per tick + {x.task_odts} per 10 ms = "
            f"{100 * x.daq_load:.1f} % DAQ, + {100 * x.command_load:.1f} % if a command is answered every tick; "
            f"at most {x.max_tick_odts} per-tick ODT frames fit in the channel.")


def format_table(result: BusLoadResult) -> str:
    """The bus-load table as Markdown-compatible text."""
    bus = (f"CAN FD {result.nominal_bps / 1e6:g} Mbit/s nominal / {result.data_bps / 1e6:g} Mbit/s data"
           if result.is_fd else f"classic CAN {result.nominal_bps / 1e6:g} Mbit/s")
    lines = [f"Worst-case bus load (bit stuffing included), {bus}", "",
             "| message | id | bytes | period ms | bits nom | bits data | frame us | load % | classic 8-B frames | classic load % |",
             "|---|---|---|---|---|---|---|---|---|---|"]

    def row_line(r: BusLoadRow) -> str:
        return (f"| {r.name} | 0x{r.id:03X} | {r.bytes} | {r.period_s * 1e3:g} | {r.bits_nominal} | "
                f"{r.bits_data} | {r.frame_time_s * 1e6:.3f} | {100 * r.load_fraction:.2f} | "
                f"{r.classic_frames} | {100 * r.classic_load_fraction:.1f} |")

    for r in result.rows:
        if not r.lockstep_only:
            lines.append(row_line(r))
    lines.append(f"| **real-time total** | | | | | | | **{100 * result.realtime_load:.2f}** | | "
                 f"**{100 * result.classic_realtime_load:.1f}** |")
    lines.append("")
    lines.append("Lockstep-only frames (simulation clock, never sent in real-time mode):")
    lines.append("")
    lines.append(lines[2])
    lines.append(lines[3])
    for r in result.rows:
        if r.lockstep_only:
            lines.append(row_line(r))
    lines.append(f"| **lockstep-only total** | | | | | | | **{100 * result.lockstep_load:.2f}** | | |")
    lines.append("")
    verdict = "OK" if result.realtime_load < result.limit_fraction else "OVER LIMIT"
    lines.append(f"Real-time load {100 * result.realtime_load:.2f} % (limit "
                 f"{100 * result.limit_fraction:.0f} %): {verdict}; lockstep mode total "
                 f"{100 * result.total_load:.2f} %.")
    lines.append(f"Classic CAN at {result.nominal_bps / 1e6:g} Mbit/s would need "
                 f"{100 * result.classic_realtime_load:.1f} % for the same real-time payloads "
                 f"(8-byte frames, {classic_frame_bits(8)} bits worst case each).")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Print the bus-load table of the DBC; exit status 1 if the real-time load is over the limit."""
    parser = argparse.ArgumentParser(prog="brdct busload", description=__doc__.split("\n")[0])
    parser.add_argument("--dbc", default=None, help="DBC file (default: dbc/brdct_bench.dbc)")
    parser.add_argument("--xcp-odts", default="1,0", metavar="TICK,TASK",
                        help="XCP DAQ frames per 0.5 ms tick and per 10 ms on the second channel (default 1,0)")
    parser.add_argument("--xcp-bitrate", type=int, default=XCP_DEFAULT_BPS, help="XCP channel bit rate [bit/s]")
    args = parser.parse_args(argv)
    try:
        tick_odts, task_odts = (int(v) for v in args.xcp_odts.split(","))
        xcp = xcp_channel_load(tick_odts, task_odts, args.xcp_bitrate)
    except ValueError:
        print(f"brdct busload: --xcp-odts {args.xcp_odts!r} / --xcp-bitrate {args.xcp_bitrate}: expected two "
              "counts >= 0 like 5,2 and a bit rate > 0", file=sys.stderr)
        return 2
    result = busload(load_database(args.dbc))
    print(format_table(result))
    print(format_xcp(xcp))
    return 0 if result.realtime_load < result.limit_fraction else 1


if __name__ == "__main__":
    raise SystemExit(main())
