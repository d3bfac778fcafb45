"""The TCU's XCP-on-CAN slave (ASAM MCD-1 XCP 1.x, CAN transport layer) on the second channel.

Our own slave: pyxcp is a master library; the tests use pyxcp as the independent master.

Where the work runs (docs/xcp.md):
- idle work (``CanNode.idle_work`` of the control node: after the tick in real time, while
  waiting for the plant in lockstep): receive the command frames from the XCP bus, decode,
  answer (CTO). This allocates (bytes, messages); it is never inside the tick.
- per tick, :meth:`XcpSlave.tick` (allocation-free): (1) the calibration page swap: values
  written and checked in idle work wait on the working page and become the values the tick
  reads only here, at the tick boundary, each as one reference or float store; (2) DAQ: for each
  running DAQ list whose event channel fires this tick (event 0 every tick, event 1 every 20
  ticks = 10 ms), each ODT is one preallocated frame filled in place and sent. At most
  :data:`MAX_ODTS` frames per tick (the ODT count is limited at ALLOC_ODT).

Protocol choices: classic CAN frames of 8 bytes (MAX_CTO = MAX_DTO = 8), Intel byte order,
address granularity BYTE, dynamic DAQ configuration, absolute ODT numbers as identification
field, a 4-byte DAQ timestamp (unit 1 us, value = tick x 500 us) in the first ODT of a list
when its mode asks for one. The CAL/PAG resource is protected by GET_SEED/UNLOCK with the key
algorithm of firmware_py/diagnostics/security.py (SecurityGate, the same configuration file).
"""
from __future__ import annotations

import dataclasses
import struct
import sys
import time

import can

from ..diagnostics.security import (KEY_DELAY, KEY_LOCKED_OUT, KEY_OK, KEY_SEQUENCE, SecurityConfig,
                                    SecurityGate)
from .registry import CHARACTERISTIC_BASE, CHARACTERISTICS, MEASUREMENTS, PAGE_SIZE, measurement_getter, \
    read_calibration_value

CAN_ID_MASTER = 0x550          # master -> slave (CMD), on the XCP channel
CAN_ID_SLAVE = 0x551           # slave -> master (RES, ERR, EV, DAQ)
MAX_CTO = 8
MAX_DTO = 8
MAX_DAQ = 8                    # dynamic DAQ lists
MAX_ODTS = 16                  # ODTs over all lists = DAQ frames per tick at most
MAX_ODT_ENTRIES = 7            # per ODT (one byte each at least)
TIMESTAMP_BYTES = 4
TIMESTAMP_UNIT_US = 1
TICK_US = 500
EVENT_TICK, EVENT_10MS = 0, 1
EVENTS = ((EVENT_TICK, "tick_0p5ms", 1, 5, 5),      # (number, name, period [ticks], cycle, XCP time unit)
          (EVENT_10MS, "task_10ms", 20, 10, 6))     # units: 5 = 100 us, 6 = 1 ms (XCP 1.x)

RES_CAL_PAG, RES_DAQ, RES_STIM, RES_PGM = 0x01, 0x04, 0x08, 0x10
PROTECTED = RES_CAL_PAG

# commands
CONNECT, DISCONNECT, GET_STATUS, SYNCH, GET_COMM_MODE_INFO, GET_ID = 0xFF, 0xFE, 0xFD, 0xFC, 0xFB, 0xFA
GET_SEED, UNLOCK, SET_MTA, UPLOAD, SHORT_UPLOAD = 0xF8, 0xF7, 0xF6, 0xF5, 0xF4
DOWNLOAD, SHORT_DOWNLOAD = 0xF0, 0xED
SET_DAQ_PTR, WRITE_DAQ, SET_DAQ_LIST_MODE, GET_DAQ_LIST_MODE = 0xE2, 0xE1, 0xE0, 0xDF
START_STOP_DAQ_LIST, START_STOP_SYNCH, GET_DAQ_CLOCK = 0xDE, 0xDD, 0xDC
GET_DAQ_PROCESSOR_INFO, GET_DAQ_RESOLUTION_INFO, GET_DAQ_LIST_INFO, GET_DAQ_EVENT_INFO = 0xDA, 0xD9, 0xD8, 0xD7
FREE_DAQ, ALLOC_DAQ, ALLOC_ODT, ALLOC_ODT_ENTRY = 0xD6, 0xD5, 0xD4, 0xD3
# error codes
ERR_CMD_SYNCH, ERR_CMD_UNKNOWN, ERR_CMD_SYNTAX, ERR_OUT_OF_RANGE = 0x00, 0x20, 0x21, 0x22
ERR_WRITE_PROTECTED, ERR_ACCESS_DENIED, ERR_ACCESS_LOCKED = 0x23, 0x24, 0x25
ERR_MODE_NOT_VALID, ERR_SEQUENCE, ERR_DAQ_CONFIG, ERR_MEMORY_OVERFLOW = 0x27, 0x29, 0x2A, 0x30
ERR_RESOURCE_TEMPORARY_NOT_ACCESSIBLE = 0x33
DAQ_MODE_TIMESTAMP, DAQ_MODE_DIRECTION_STIM, DAQ_MODE_PID_OFF = 0x10, 0x02, 0x20
DAQ_RUNNING_BIT = 0x40
SEED_MODE_FIRST = 0
XCP_PROTOCOL_VERSION, XCP_TRANSPORT_VERSION = 1, 1


class XcpError(Exception):
    def __init__(self, code: int):
        self.code = code


class _Odt:
    __slots__ = ("entries", "msg", "data", "n_bytes")

    def __init__(self, n_entries: int):
        self.entries = [None] * n_entries     # (measurement index) per entry, set by WRITE_DAQ
        self.msg = None
        self.data = None
        self.n_bytes = 0


class _DaqList:
    __slots__ = ("odts", "event", "prescaler", "mode", "running", "selected", "first_pid", "fill",
                 "period")

    def __init__(self):
        self.odts: list[_Odt] = []
        self.event = 0
        self.prescaler = 1
        self.mode = 0
        self.running = False
        self.selected = False
        self.first_pid = 0
        self.fill = ()        # per tick: tuple of (pack_into, data, offset, getter) and (msg) per ODT
        self.period = 1


class XcpSlave:
    """XCP slave of one TcuProcess on its own python-can ``bus`` (the second channel)."""

    def __init__(self, proc, bus: can.BusABC, security: SecurityConfig | None = None, clock=time.monotonic,
                 can_id_master: int = CAN_ID_MASTER, can_id_slave: int = CAN_ID_SLAVE):
        self.proc = proc
        self.app = proc.app
        self.bus = bus
        self.id_master = can_id_master
        self.id_slave = can_id_slave
        self.security = SecurityGate(security or SecurityConfig(), clock=clock)
        self.connected = False
        self.mta = 0
        self._getters = [measurement_getter(m) for m in MEASUREMENTS]
        self._packers = [struct.Struct(m.fmt) for m in MEASUREMENTS]
        self._by_address = {m.address: i for i, m in enumerate(MEASUREMENTS)}
        self._chars = CHARACTERISTICS
        # the calibration RAM page: the working page the master writes (idle work), and what
        # the tick reads, swapped in at the tick boundary (tick()); page bytes = running values
        self.page = bytearray(PAGE_SIZE)
        self.reload_page()
        self.daq: list[_DaqList] = []
        self._daq_ptr = None             # (list, odt, entry)
        self._running: list = []         # the running DAQ lists (rebuilt at START/STOP, idle work)
        self._tick_no = 0
        # counters (summary)
        self.commands = 0
        self.errors = 0
        self.refused_writes = 0
        self.cal_writes = 0
        self.cal_swaps = 0
        self.daq_frames = 0
        self.tx_errors = 0
        self.swap_log: list = []         # (tick applied, name, value): what changed when
        proc.node.idle_work.append(self.service)

    def reload_page(self) -> None:
        """The RAM page from the calibration the application runs on (start-up; UDS soft reset,
        which rebuilds the application from the loaded calibration): writes not yet swapped in
        are dropped."""
        cal = self.app.cal
        for c in CHARACTERISTICS:
            struct.pack_into(c.fmt, self.page, c.address - CHARACTERISTIC_BASE, read_calibration_value(cal, c))
        self._pending = []               # (characteristic, value), applied by the next tick()
        self._swap = None                # preallocated per write: callable applying all pending

    # ------------------------------------------------------------------ per tick (no allocation)
    def tick(self, tick: int) -> None:
        """Tick boundary: sample the DAQ lists of this tick's events, then swap in the written
        calibration values for the next tick."""
        self._tick_no = tick
        ts = (tick * TICK_US) & 0xFFFFFFFF
        for dl in self._running:
            if tick % dl.period:
                continue                 # event 1: ticks 0, 20, 40, ... (the 10 ms task's ticks)
            for odt_fill in dl.fill:
                msg = odt_fill[0]
                data = msg.data
                if odt_fill[1]:
                    _TS.pack_into(data, 1, ts)
                for packer, off, getter in odt_fill[2]:
                    packer.pack_into(data, off, getter(self.app))
                try:
                    self.bus.send(msg)
                    self.daq_frames += 1
                except can.CanError:
                    self.tx_errors += 1
        if self._swap is not None:
            self._swap()
            self._swap = None
            self.cal_swaps += 1

    # ------------------------------------------------------------------ idle work
    def service(self) -> None:
        """At most one command per call, i.e. per tick: the idle work stays bounded, and a
        command that follows a calibration write is answered after the swap's tick boundary."""
        bus = self.bus
        while True:
            try:
                msg = bus.recv(0.0)
            except can.CanError:
                return
            if msg is None:
                return
            if msg.arbitration_id != self.id_master or msg.is_error_frame or msg.is_remote_frame:
                continue
            response = self.handle(bytes(msg.data[:msg.dlc]))
            if response is not None:
                self._send_cto(response)
            return

    def _send_cto(self, payload: bytes) -> None:
        try:
            self.bus.send(can.Message(arbitration_id=self.id_slave, data=payload, is_extended_id=False,
                                      is_fd=False))
        except can.CanError:
            self.tx_errors += 1

    def handle(self, req: bytes) -> bytes | None:
        """One command packet -> the response packet (RES 0xFF / ERR 0xFE) or None."""
        if not req:
            return None
        self.commands += 1
        cmd = req[0]
        if not self.connected and cmd != CONNECT:
            return None                  # a disconnected slave answers CONNECT only (XCP part 2)
        try:
            fn = self._dispatch.get(cmd)
            if fn is None:
                raise XcpError(ERR_CMD_UNKNOWN)
            return fn(self, req)
        except XcpError as exc:
            self.errors += 1
            return bytes((0xFE, exc.code))
        except (IndexError, struct.error):
            self.errors += 1
            return bytes((0xFE, ERR_CMD_SYNTAX))

    # ---- standard commands
    def _connect(self, req):
        if len(req) < 2:
            raise XcpError(ERR_CMD_SYNTAX)
        self.connected = True
        self.security.lock()
        # resource CAL/PAG | DAQ; COMM_MODE_BASIC: Intel, AG byte, no slave block mode, optional info
        return bytes((0xFF, RES_CAL_PAG | RES_DAQ, 0x80, MAX_CTO)) + struct.pack("<H", MAX_DTO) + \
            bytes((XCP_PROTOCOL_VERSION, XCP_TRANSPORT_VERSION))

    def _disconnect(self, req):
        self.connected = False
        self._stop_all()
        self.security.lock()
        return b"\xff"

    def _protection(self) -> int:
        return 0 if self.security.unlocked else PROTECTED

    def _get_status(self, req):
        session = DAQ_RUNNING_BIT if self._running else 0
        return bytes((0xFF, session, self._protection(), 0)) + b"\x00\x00"

    def _synch(self, req):
        return bytes((0xFE, ERR_CMD_SYNCH))

    def _comm_mode_info(self, req):
        return bytes((0xFF, 0, 0, 0, 0, 0, 0, 0x10))

    def _get_id(self, req):
        text = b"BRDCT_TCU"
        self.mta = -1                    # the identification is read with UPLOAD (mode 0)
        self._id_text = text
        return bytes((0xFF, 0, 0, 0)) + struct.pack("<I", len(text))

    # ---- security
    def _get_seed(self, req):
        mode, resource = req[1], req[2]
        if mode != SEED_MODE_FIRST:
            raise XcpError(ERR_OUT_OF_RANGE)
        if resource & PROTECTED != resource or resource == 0:
            raise XcpError(ERR_OUT_OF_RANGE)
        if not self._protection() & resource:
            return b"\xff\x00"           # already unlocked: seed length 0
        seed = self.security.seed(resource)
        if seed is None:
            raise XcpError(ERR_RESOURCE_TEMPORARY_NOT_ACCESSIBLE)    # lockout delay running
        return bytes((0xFF, len(seed))) + seed

    def _unlock(self, req):
        n = req[1]
        key = bytes(req[2:2 + n])
        if len(key) != n:
            raise XcpError(ERR_CMD_SYNTAX)
        # UNLOCK names no resource: the key answers the seed of the last GET_SEED (None: no
        # seed outstanding, check_key answers KEY_SEQUENCE)
        result = self.security.check_key(key, self.security.pending_level)
        if result == KEY_OK:
            return bytes((0xFF, self._protection()))
        if result == KEY_SEQUENCE:
            raise XcpError(ERR_SEQUENCE)
        if result == KEY_DELAY:
            raise XcpError(ERR_RESOURCE_TEMPORARY_NOT_ACCESSIBLE)
        # wrong key: ERR_ACCESS_LOCKED, and the slave goes to DISCONNECTED (XCP part 2, UNLOCK)
        self.connected = False
        self._stop_all()
        if result == KEY_LOCKED_OUT:
            print("brdct firmware: xcp: wrong keys exceeded, seed refused for "
                  f"{self.security.cfg.lockout_s} s", file=sys.stderr)
        raise XcpError(ERR_ACCESS_LOCKED)

    # ---- memory
    def _set_mta(self, req):
        if len(req) < 8:
            raise XcpError(ERR_CMD_SYNTAX)
        self.mta = struct.unpack_from("<I", req, 4)[0]
        return b"\xff"

    def read_memory(self, address: int, n: int) -> bytes:
        out = bytearray(n)
        for i in range(n):
            out[i] = self._read_byte(address + i)
        return bytes(out)

    def _read_byte(self, a: int) -> int:
        off = a - CHARACTERISTIC_BASE
        if 0 <= off < PAGE_SIZE:
            return self.page[off]
        for i, m in enumerate(MEASUREMENTS):
            if m.address <= a < m.address + m.size:
                raw = self._packers[i].pack(self._getters[i](self.app))
                return raw[a - m.address]
        raise XcpError(ERR_OUT_OF_RANGE)

    def _upload(self, req):
        n = req[1]
        if not 1 <= n <= MAX_CTO - 1:
            raise XcpError(ERR_OUT_OF_RANGE)
        if self.mta == -1:               # GET_ID text
            data = self._id_text[:n]
            self._id_text = self._id_text[n:]
            return b"\xff" + data
        data = self.read_memory(self.mta, n)
        self.mta += n
        return b"\xff" + data

    def _short_upload(self, req):
        n = req[1]
        if len(req) < 8:
            raise XcpError(ERR_CMD_SYNTAX)
        if not 1 <= n <= MAX_CTO - 1:
            raise XcpError(ERR_OUT_OF_RANGE)
        a = struct.unpack_from("<I", req, 4)[0]
        data = self.read_memory(a, n)
        self.mta = a + n
        return b"\xff" + data

    def write_memory(self, address: int, data: bytes) -> None:
        """A calibration write: whole characteristics only, each checked against its limits
        (ERR_OUT_OF_RANGE; nothing written), protected by the seed and key (ERR_ACCESS_LOCKED).
        Measurements are read-only (ERR_WRITE_PROTECTED)."""
        off = address - CHARACTERISTIC_BASE
        if not 0 <= off < PAGE_SIZE or off + len(data) > PAGE_SIZE:
            if any(m.address <= address < m.address + m.size for m in MEASUREMENTS):
                raise XcpError(ERR_WRITE_PROTECTED)
            raise XcpError(ERR_OUT_OF_RANGE)
        if self._protection() & RES_CAL_PAG:
            raise XcpError(ERR_ACCESS_LOCKED)
        end = address + len(data)
        writes = []
        for c in self._chars:
            c_end = c.address + c.size
            if c_end <= address or c.address >= end:
                continue
            if c.address < address or c_end > end:
                raise XcpError(ERR_OUT_OF_RANGE)     # part of a value: never half-written
            value = struct.unpack_from(c.fmt, data, c.address - address)[0]
            if not c.lower <= value <= c.upper:      # also rejects NaN
                self.refused_writes += 1
                raise XcpError(ERR_OUT_OF_RANGE)
            writes.append((c, value))
        if not writes:
            raise XcpError(ERR_OUT_OF_RANGE)
        for c, value in writes:
            struct.pack_into(c.fmt, self.page, c.address - CHARACTERISTIC_BASE, value)
            self._pending.append((c, value))
        self.cal_writes += 1
        self._prepare_swap()

    def _download(self, req):
        n = req[1]
        data = bytes(req[2:2 + n])
        if len(data) != n or n == 0:
            raise XcpError(ERR_CMD_SYNTAX)
        self.write_memory(self.mta, data)
        self.mta += n
        return b"\xff"

    def _short_download(self, req):
        n = req[1]
        a = struct.unpack_from("<I", req, 4)[0]
        data = bytes(req[8:8 + n])
        if len(data) != n or n == 0:
            raise XcpError(ERR_CMD_SYNTAX)       # classic CAN: at most 0 bytes fit; FD masters only
        self.write_memory(a, data)
        self.mta = a + n
        return b"\xff"

    # ---- the page swap (built here in idle work, run by tick() at the boundary)
    def _prepare_swap(self) -> None:
        app = self.app
        ctl = app.control
        stores = []
        for c, value in self._pending:
            if c.name == "force_kp":
                new_g = dataclasses.replace(ctl.act1.g, force_kp=value)
                stores.extend((ac, "g", new_g) for ac in (ctl.act1, ctl.act2, ctl.act2_mu))
            elif c.name == "guard_flare_gain":
                stores.append((ctl.guard, "gain", value))
            elif c.name == "mu_adapt_gain":
                stores.append((ctl.mu_adapt, "episode_gain", value))
            self.swap_log.append({"name": c.name, "value": value, "written_tick": self._tick_no})
        self._pending = []
        stores = tuple(stores)
        log = self.swap_log

        def swap():
            for obj, attr, value in stores:
                setattr(obj, attr, value)
            log[-1]["applied_after_tick"] = self._tick_no

        self._swap = swap

    # ---- DAQ
    def _free_daq(self, req):
        self._stop_all()
        self.daq = []
        self._daq_ptr = None
        return b"\xff"

    def _alloc_daq(self, req):
        n = struct.unpack_from("<H", req, 2)[0]
        if self.daq or self._running:
            raise XcpError(ERR_SEQUENCE)
        if n > MAX_DAQ:
            raise XcpError(ERR_MEMORY_OVERFLOW)
        self.daq = [_DaqList() for _ in range(n)]
        return b"\xff"

    def _list(self, number: int) -> _DaqList:
        if not 0 <= number < len(self.daq):
            raise XcpError(ERR_OUT_OF_RANGE)
        return self.daq[number]

    def _alloc_odt(self, req):
        dl = self._list(struct.unpack_from("<H", req, 2)[0])
        n = req[4]
        if sum(len(d.odts) for d in self.daq) + n > MAX_ODTS:
            raise XcpError(ERR_MEMORY_OVERFLOW)
        dl.odts = [_Odt(0) for _ in range(n)]
        return b"\xff"

    def _alloc_odt_entry(self, req):
        dl = self._list(struct.unpack_from("<H", req, 2)[0])
        odt, n = req[4], req[5]
        if not 0 <= odt < len(dl.odts):
            raise XcpError(ERR_OUT_OF_RANGE)
        if n > MAX_ODT_ENTRIES:
            raise XcpError(ERR_MEMORY_OVERFLOW)
        dl.odts[odt] = _Odt(n)
        return b"\xff"

    def _set_daq_ptr(self, req):
        number = struct.unpack_from("<H", req, 2)[0]
        dl = self._list(number)
        odt, entry = req[4], req[5]
        if not 0 <= odt < len(dl.odts) or not 0 <= entry < len(dl.odts[odt].entries):
            raise XcpError(ERR_OUT_OF_RANGE)
        if dl.running:
            raise XcpError(ERR_SEQUENCE)
        self._daq_ptr = [number, odt, entry]
        return b"\xff"

    def _write_daq(self, req):
        if self._daq_ptr is None:
            raise XcpError(ERR_SEQUENCE)
        bit, size, _ext = req[1], req[2], req[3]
        a = struct.unpack_from("<I", req, 4)[0]
        number, odt, entry = self._daq_ptr
        o = self.daq[number].odts[odt]
        if entry >= len(o.entries):
            raise XcpError(ERR_OUT_OF_RANGE)
        i = self._by_address.get(a)
        if bit != 0xFF or i is None or MEASUREMENTS[i].size != size:
            raise XcpError(ERR_OUT_OF_RANGE)       # whole measurements only, no bit entries
        o.entries[entry] = i
        self._daq_ptr[2] += 1                      # auto-increment (XCP part 2)
        return b"\xff"

    def _set_daq_list_mode(self, req):
        mode = req[1]
        number, event = struct.unpack_from("<HH", req, 2)
        prescaler = req[6]
        dl = self._list(number)
        if mode & (DAQ_MODE_DIRECTION_STIM | DAQ_MODE_PID_OFF):
            raise XcpError(ERR_MODE_NOT_VALID)
        if event >= len(EVENTS) or prescaler < 1:
            raise XcpError(ERR_OUT_OF_RANGE)
        if dl.running:
            raise XcpError(ERR_SEQUENCE)
        dl.mode, dl.event, dl.prescaler = mode, event, prescaler
        return b"\xff"

    def _get_daq_list_mode(self, req):
        dl = self._list(struct.unpack_from("<H", req, 2)[0])
        mode = dl.mode | (0x40 if dl.running else 0) | (0x01 if dl.selected else 0)
        return bytes((0xFF, mode, 0, 0)) + struct.pack("<H", dl.event) + bytes((dl.prescaler, 0))

    def _start_stop_daq_list(self, req):
        mode = req[1]
        number = struct.unpack_from("<H", req, 2)[0]
        dl = self._list(number)
        if mode > 2:
            raise XcpError(ERR_MODE_NOT_VALID)
        first_pid = sum(len(d.odts) for d in self.daq[:number])
        if mode in (1, 2):
            self._build(dl, first_pid)
        if mode == 0:
            dl.running = False
        elif mode == 1:
            dl.running = True
        else:
            dl.selected = True
        self._rebuild_running()
        return bytes((0xFF, first_pid))

    def _start_stop_synch(self, req):
        mode = req[1]
        if mode == 0:
            self._stop_all()
        elif mode in (1, 2):
            for dl in self.daq:
                if dl.selected:
                    dl.running = mode == 1
                    dl.selected = False
            self._rebuild_running()
        else:
            raise XcpError(ERR_MODE_NOT_VALID)
        return b"\xff"

    def _build(self, dl: _DaqList, first_pid: int) -> None:
        """Preallocate the frames of one DAQ list (idle work): one can.Message per ODT, filled
        in place by the tick."""
        if not dl.odts:
            raise XcpError(ERR_DAQ_CONFIG)
        fill = []
        for k, o in enumerate(dl.odts):
            if not o.entries or any(e is None for e in o.entries):
                raise XcpError(ERR_DAQ_CONFIG)
            stamp = k == 0 and bool(dl.mode & DAQ_MODE_TIMESTAMP)
            off = 1 + (TIMESTAMP_BYTES if stamp else 0)
            entries = []
            for i in o.entries:
                entries.append((self._packers[i], off, self._getters[i]))
                off += MEASUREMENTS[i].size
            if off > MAX_DTO:
                raise XcpError(ERR_DAQ_CONFIG)
            data = bytearray(off)
            data[0] = first_pid + k
            msg = can.Message(arbitration_id=self.id_slave, data=data, is_extended_id=False, is_fd=False)
            fill.append((msg, stamp, tuple(entries)))
        dl.fill = tuple(fill)
        dl.first_pid = first_pid
        dl.period = EVENTS[dl.event][2] * dl.prescaler

    def _rebuild_running(self) -> None:
        self._running = [dl for dl in self.daq if dl.running]

    def _stop_all(self) -> None:
        for dl in self.daq:
            dl.running = False
            dl.selected = False
        self._running = []

    def _get_daq_clock(self, req):
        return bytes((0xFF, 0, 0, 0)) + _TS.pack((self._tick_no * TICK_US) & 0xFFFFFFFF)

    def _daq_processor_info(self, req):
        # DAQ_PROPERTIES: dynamic config, prescaler, timestamps; KEY_BYTE 0: absolute ODT number
        return bytes((0xFF, 0x13)) + struct.pack("<HH", MAX_DAQ, len(EVENTS)) + bytes((0, 0x00))

    def _daq_resolution_info(self, req):
        ts_mode = 0x04 | 0x08 | (3 << 4)    # DWORD, fixed, unit 1 us
        return bytes((0xFF, 1, MAX_DTO - 1, 1, MAX_DTO - 1, ts_mode)) + struct.pack("<H", TIMESTAMP_UNIT_US)

    def _daq_list_info(self, req):
        dl = self._list(struct.unpack_from("<H", req, 2)[0])
        return bytes((0xFF, 0x04 | 0x08, len(dl.odts), MAX_ODT_ENTRIES)) + struct.pack("<H", dl.event)

    def _daq_event_info(self, req):
        number = struct.unpack_from("<H", req, 2)[0]
        if number >= len(EVENTS):
            raise XcpError(ERR_OUT_OF_RANGE)
        _, name, _, cycle, unit = EVENTS[number]
        self.mta = -1
        self._id_text = name.encode()
        return bytes((0xFF, 0x04, 0xFF, len(name), cycle, unit, 0))

    _dispatch = {
        CONNECT: _connect, DISCONNECT: _disconnect, GET_STATUS: _get_status, SYNCH: _synch,
        GET_COMM_MODE_INFO: _comm_mode_info, GET_ID: _get_id, GET_SEED: _get_seed, UNLOCK: _unlock,
        SET_MTA: _set_mta, UPLOAD: _upload, SHORT_UPLOAD: _short_upload, DOWNLOAD: _download,
        SHORT_DOWNLOAD: _short_download, FREE_DAQ: _free_daq, ALLOC_DAQ: _alloc_daq, ALLOC_ODT: _alloc_odt,
        ALLOC_ODT_ENTRY: _alloc_odt_entry, SET_DAQ_PTR: _set_daq_ptr, WRITE_DAQ: _write_daq,
        SET_DAQ_LIST_MODE: _set_daq_list_mode, GET_DAQ_LIST_MODE: _get_daq_list_mode,
        START_STOP_DAQ_LIST: _start_stop_daq_list, START_STOP_SYNCH: _start_stop_synch,
        GET_DAQ_CLOCK: _get_daq_clock, GET_DAQ_PROCESSOR_INFO: _daq_processor_info,
        GET_DAQ_RESOLUTION_INFO: _daq_resolution_info, GET_DAQ_LIST_INFO: _daq_list_info,
        GET_DAQ_EVENT_INFO: _daq_event_info,
    }

    def close(self) -> None:
        try:
            self.bus.shutdown()
        except Exception:  # noqa: BLE001 - exit path
            pass

    def summary(self) -> dict:
        s = self.security
        return {"commands": self.commands, "errors": self.errors, "cal_writes": self.cal_writes,
                "refused_writes": self.refused_writes, "cal_swaps": self.cal_swaps,
                "daq_frames": self.daq_frames, "tx_errors": self.tx_errors,
                "wrong_keys": s.wrong_keys, "lockouts": s.lockouts, "swaps": self.swap_log}


_TS = struct.Struct("<I")


def attach_xcp(proc, bus, security_file=None) -> XcpSlave:
    """Start-up: check the calibration against the registry limits and attach the slave."""
    from ..diagnostics.security import load_security_config
    from .registry import check_calibration_in_limits
    check_calibration_in_limits(proc.app.cal)
    slave = XcpSlave(proc, bus, load_security_config(security_file))
    proc.xcp = slave
    return slave


__all__ = ["XcpSlave", "attach_xcp", "CAN_ID_MASTER", "CAN_ID_SLAVE", "EVENTS", "MAX_ODTS"]
