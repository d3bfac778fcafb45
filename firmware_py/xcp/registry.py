"""The XCP registry: every measurement and characteristic the XCP slave serves, with its virtual
address, type, unit and limits. The slave (firmware_py/xcp/slave.py) and ``brdct a2l``
(firmware_py/xcp/a2l.py) both read this table and nothing else, so the A2L cannot drift from
the firmware.

Addresses are virtual (no memory of a real ECU behind them): measurements from
:data:`MEASUREMENT_BASE`, characteristics (the calibration RAM page) from
:data:`CHARACTERISTIC_BASE`, each aligned to its size, byte order Intel (little endian).

Measurement getters are ``attrgetter`` paths on the running ``TcuApplication`` (``state.*`` is
the TickState of firmware_py/tick_state.py). Characteristics are calibration values that are
safe to tune live; each names where the tick reads it (``apply``), applied only at a tick
boundary (slave.py).
"""
from __future__ import annotations

import dataclasses
import struct
from dataclasses import dataclass
from operator import attrgetter

MEASUREMENT_BASE = 0x0010_0000
CHARACTERISTIC_BASE = 0x0020_0000

# A2L datatype -> (struct format, size in bytes, lowest, highest representable)
DATATYPES = {
    "UBYTE": ("<B", 1, 0, 255),
    "ULONG": ("<I", 4, 0, 4294967295),
    "FLOAT32_IEEE": ("<f", 4, -3.4e38, 3.4e38),
}


class _Typed:
    """``size`` [bytes] and struct ``fmt`` of an object's A2L ``datatype`` (both kinds of entry)."""
    __slots__ = ()

    @property
    def size(self) -> int:
        return DATATYPES[self.datatype][1]

    @property
    def fmt(self) -> str:
        return DATATYPES[self.datatype][0]


@dataclass(frozen=True)
class Measurement(_Typed):
    name: str
    path: str            # attrgetter path on the TcuApplication
    datatype: str        # key of DATATYPES
    unit: str
    lower: float
    upper: float
    comment: str
    address: int = 0


@dataclass(frozen=True)
class Characteristic(_Typed):
    """A FLOAT32 calibration value on the RAM page. ``lower``/``upper`` are the limits a write is
    checked against (ERR_OUT_OF_RANGE outside); ``field`` is the calibration field it tunes."""
    name: str
    section: str         # calibration section (firmware_py/calibration.py dataclass attribute)
    field: str
    unit: str
    lower: float
    upper: float
    comment: str
    address: int = 0
    datatype: str = "FLOAT32_IEEE"


def _m(name, path, datatype, unit, lower, upper, comment):
    return Measurement(name, path, datatype, unit, lower, upper, comment)


_MEASUREMENTS = (
    _m("ticks", "state.ticks", "ULONG", "-", 0, 4294967295, "firmware tick counter (0.5 ms ticks)"),
    _m("phase", "state.pout.phase", "UBYTE", "-", 0, 255, "shift phase (firmware_py/phases.py Phase)"),
    _m("gear", "state.pout.gear", "UBYTE", "-", 0, 255, "engaged gear"),
    _m("target_gear", "state.pout.target_gear", "UBYTE", "-", 0, 255, "target gear"),
    _m("fault_code", "state.pin.fault_code", "UBYTE", "-", 0, 255, "latched fault code (docs/faults.md)"),
    _m("w_ps", "state.pin.w_ps", "FLOAT32_IEEE", "rad/s", -2000, 2000, "power-source speed"),
    _m("w_c1", "state.pin.w_c1", "FLOAT32_IEEE", "rad/s", -2000, 2000, "clutch-1 shaft speed"),
    _m("w_c2", "state.pin.w_c2", "FLOAT32_IEEE", "rad/s", -2000, 2000, "clutch-2 shaft speed"),
    _m("T1_est", "state.T1_est", "FLOAT32_IEEE", "Nm", -2000, 2000, "clutch-1 torque estimate (eq 15 / 34)"),
    _m("T2_est", "state.T2_est", "FLOAT32_IEEE", "Nm", -2000, 2000, "clutch-2 torque estimate (eq 15 / 34)"),
    _m("Td_est", "state.Td_est", "FLOAT32_IEEE", "Nm", -5000, 5000, "drive-shaft torque estimate"),
    _m("mu1", "state.mu1", "FLOAT32_IEEE", "-", -10, 10, "clutch-1 friction coefficient estimate (eq 14)"),
    _m("mu2", "state.mu2", "FLOAT32_IEEE", "-", -10, 10, "clutch-2 friction coefficient estimate (eq 14)"),
    _m("F1_used", "state.f1_used", "FLOAT32_IEEE", "N", -50000, 50000, "clutch-1 force fed to eq 15"),
    _m("F2_used", "state.f2_used", "FLOAT32_IEEE", "N", -50000, 50000, "clutch-2 force fed to eq 15"),
    _m("ref_slip", "state.ref_slip", "FLOAT32_IEEE", "rad/s", -2000, 2000, "slip reference"),
    _m("T_on_target", "state.T_on_target", "FLOAT32_IEEE", "Nm", -2000, 2000, "on-coming clutch torque target"),
    _m("T_off_target", "state.T_off_target", "FLOAT32_IEEE", "Nm", -2000, 2000, "off-going clutch torque target"),
    _m("T_ps_cmd", "state.T_ps_cmd", "FLOAT32_IEEE", "Nm", -2000, 2000, "power-source torque command"),
    _m("i1_cmd", "state.i1_cmd", "FLOAT32_IEEE", "A", -100, 100, "clutch-1 actuator current command"),
    _m("i2_cmd", "state.i2_cmd", "FLOAT32_IEEE", "A", -100, 100, "clutch-2 actuator current command"),
    _m("guard_on_Nm", "state.guard_on_Nm", "FLOAT32_IEEE", "Nm", -2000, 2000, "slip guard: on-coming torque added"),
    # the characteristics as the tick reads them (after the page swap): proof of the swap
    _m("force_kp_in_effect", "control.act1.g.force_kp", "FLOAT32_IEEE", "-", 0, 100,
       "clutch-1 force-loop gain the tick uses"),
    _m("guard_gain_in_effect", "control.guard.gain", "FLOAT32_IEEE", "Nm/(rad/s)", 0, 1000,
       "slip-guard flare gain the tick uses"),
)

_CHARACTERISTICS = (
    Characteristic("force_kp", "control", "force_kp", "-", 0.0, 4.0,
                   "inner force loop gain of every clutch actuator controller (motor force per N of error)"),
    Characteristic("guard_flare_gain", "closed_loop", "guard_flare_gain_Nm_per_rad_s", "Nm/(rad/s)", 0.0, 20.0,
                   "slip guard: on-coming torque added per rad/s of flare"),
    Characteristic("mu_adapt_gain", "closed_loop", "mu_adapt_episode_gain", "-", 0.0, 1.0,
                   "mu adaptation: share of a slip episode's factor error taken at its end"),
)


def _place(items, base):
    out, addr = [], base
    for it in items:
        size = it.size
        addr = (addr + size - 1) // size * size       # aligned to its size
        out.append(dataclasses.replace(it, address=addr))
        addr += size
    return tuple(out)


MEASUREMENTS: tuple[Measurement, ...] = _place(_MEASUREMENTS, MEASUREMENT_BASE)
CHARACTERISTICS: tuple[Characteristic, ...] = _place(_CHARACTERISTICS, CHARACTERISTIC_BASE)
PAGE_SIZE = CHARACTERISTICS[-1].address + CHARACTERISTICS[-1].size - CHARACTERISTIC_BASE


def measurement_getter(m: Measurement):
    return attrgetter(m.path)


def by_name(name: str):
    for item in MEASUREMENTS + CHARACTERISTICS:
        if item.name == name:
            return item
    raise KeyError(name)


def read_calibration_value(cal, c: Characteristic) -> float:
    return float(getattr(getattr(cal, c.section), c.field))


def check_calibration_in_limits(cal) -> None:
    """Start-up: the loaded calibration must lie inside every characteristic's limits."""
    from brdct_common.paramfile import ParamError
    for c in CHARACTERISTICS:
        v = read_calibration_value(cal, c)
        if not c.lower <= v <= c.upper:
            raise ParamError(f"{cal.source}: [{c.section}] {c.field} = {v} lies outside the XCP limits "
                             f"{c.lower}..{c.upper} {c.unit} of characteristic {c.name} (firmware_py/xcp/registry.py)")


def pack_value(fmt: str, value) -> bytes:
    return struct.pack(fmt, value)


__all__ = ["MEASUREMENTS", "CHARACTERISTICS", "MEASUREMENT_BASE", "CHARACTERISTIC_BASE", "PAGE_SIZE",
           "DATATYPES", "Measurement", "Characteristic", "measurement_getter", "by_name",
           "read_calibration_value", "check_calibration_in_limits"]
