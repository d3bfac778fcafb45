"""The ASAP2 (A2L, ASAM MCD-2 MC 1.71) description of the XCP slave, written from the registry
(firmware_py/xcp/registry.py) and the slave's protocol constants, so that the file cannot drift
from the firmware: MOD_COMMON (Intel byte order), COMPU_METHODs (one identical conversion per
unit), RECORD_LAYOUTs, MEASUREMENTs (virtual ECU addresses), CHARACTERISTICs (the calibration
RAM page, with limits) and IF_DATA XCP (protocol layer, dynamic DAQ with the two event
channels and the timestamp, XCP_ON_CAN with the ids)."""
from __future__ import annotations

import re

from . import slave as s
from .registry import CHARACTERISTICS, MEASUREMENTS, PAGE_SIZE, CHARACTERISTIC_BASE

PROJECT = "BRDCT"
MODULE = "TCU"


def compu_method_name(unit: str) -> str:
    if unit in ("-", ""):
        return "CM_IDENTICAL"
    return "CM_" + re.sub(r"[^A-Za-z0-9]", "_", unit)


def _q(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _num(x: float) -> str:
    return repr(float(x)) if isinstance(x, float) else str(x)


def if_data_xcp(baudrate: int = 1000000) -> str:
    ev = "\n".join(
        f'      /begin EVENT {_q(name)} {_q(name)} {number} DAQ 255 {cycle} {unit} 0 /end EVENT'
        for number, name, _, cycle, unit in s.EVENTS)
    return f"""    /begin IF_DATA XCP
      /begin PROTOCOL_LAYER 0x0100 2000 2000 0 0 0 0 0 {s.MAX_CTO} {s.MAX_DTO}
        BYTE_ORDER_MSB_LAST ADDRESS_GRANULARITY_BYTE
        OPTIONAL_CMD GET_COMM_MODE_INFO OPTIONAL_CMD GET_ID OPTIONAL_CMD SET_MTA OPTIONAL_CMD UPLOAD
        OPTIONAL_CMD SHORT_UPLOAD OPTIONAL_CMD DOWNLOAD OPTIONAL_CMD GET_SEED OPTIONAL_CMD UNLOCK
        OPTIONAL_CMD SET_DAQ_PTR OPTIONAL_CMD WRITE_DAQ OPTIONAL_CMD SET_DAQ_LIST_MODE
        OPTIONAL_CMD GET_DAQ_LIST_MODE OPTIONAL_CMD START_STOP_DAQ_LIST OPTIONAL_CMD START_STOP_SYNCH
        OPTIONAL_CMD GET_DAQ_CLOCK OPTIONAL_CMD GET_DAQ_PROCESSOR_INFO OPTIONAL_CMD GET_DAQ_RESOLUTION_INFO
        OPTIONAL_CMD GET_DAQ_LIST_INFO OPTIONAL_CMD GET_DAQ_EVENT_INFO OPTIONAL_CMD FREE_DAQ
        OPTIONAL_CMD ALLOC_DAQ OPTIONAL_CMD ALLOC_ODT OPTIONAL_CMD ALLOC_ODT_ENTRY
      /end PROTOCOL_LAYER
      /begin DAQ DYNAMIC {s.MAX_DAQ} {len(s.EVENTS)} 0 OPTIMISATION_TYPE_DEFAULT ADDRESS_EXTENSION_FREE
        IDENTIFICATION_FIELD_TYPE_ABSOLUTE GRANULARITY_ODT_ENTRY_SIZE_DAQ_BYTE {s.MAX_DTO - 1} NO_OVERLOAD_INDICATION
        /begin TIMESTAMP_SUPPORTED {s.TIMESTAMP_UNIT_US} SIZE_DWORD UNIT_1US TIMESTAMP_FIXED /end TIMESTAMP_SUPPORTED
{ev}
      /end DAQ
      /begin XCP_ON_CAN 0x0100
        CAN_ID_MASTER 0x{s.CAN_ID_MASTER:X}
        CAN_ID_SLAVE 0x{s.CAN_ID_SLAVE:X}
        BAUDRATE {baudrate}
      /end XCP_ON_CAN
    /end IF_DATA"""


def render_a2l(version: str = "") -> str:
    units = sorted({m.unit for m in MEASUREMENTS} | {c.unit for c in CHARACTERISTICS})
    cms = "\n".join(
        f'    /begin COMPU_METHOD {compu_method_name(u)} {_q("identity, unit " + u)} IDENTICAL "%12.6" {_q(u)} /end COMPU_METHOD'
        for u in units if compu_method_name(u) != "CM_IDENTICAL")
    meas = "\n".join(
        f"""    /begin MEASUREMENT {m.name} {_q(m.comment)}
      {m.datatype} {compu_method_name(m.unit)} 0 0 {_num(m.lower)} {_num(m.upper)}
      ECU_ADDRESS 0x{m.address:08X}
      PHYS_UNIT {_q(m.unit)}
    /end MEASUREMENT""" for m in MEASUREMENTS)
    chars = "\n".join(
        f"""    /begin CHARACTERISTIC {c.name} {_q(c.comment)}
      VALUE 0x{c.address:08X} RL_{c.datatype} 0 {compu_method_name(c.unit)} {_num(c.lower)} {_num(c.upper)}
      PHYS_UNIT {_q(c.unit)}
    /end CHARACTERISTIC""" for c in CHARACTERISTICS)
    layouts = "\n".join(
        f"    /begin RECORD_LAYOUT RL_{t} FNC_VALUES 1 {t} ROW_DIR DIRECT /end RECORD_LAYOUT"
        for t in sorted({c.datatype for c in CHARACTERISTICS}))
    return f"""ASAP2_VERSION 1 71
/begin PROJECT {PROJECT} "BR-DCT bench TCU (firmware_py), XCP on CAN on the second channel"
  /begin HEADER "written by brdct a2l from firmware_py/xcp/registry.py"
    VERSION {_q(version or "unversioned")}
  /end HEADER
  /begin MODULE {MODULE} "TCU firmware measurements and calibration page"
    /begin MOD_COMMON ""
      BYTE_ORDER MSB_LAST
      ALIGNMENT_BYTE 1
      ALIGNMENT_WORD 2
      ALIGNMENT_LONG 4
      ALIGNMENT_FLOAT32_IEEE 4
    /end MOD_COMMON
    /begin MOD_PAR "virtual address map: measurements 0x00100000.., calibration RAM page 0x{CHARACTERISTIC_BASE:08X}"
      /begin MEMORY_SEGMENT CALRAM "calibration RAM page" DATA RAM INTERN 0x{CHARACTERISTIC_BASE:08X} 0x{PAGE_SIZE:X} -1 -1 -1 -1 -1
      /end MEMORY_SEGMENT
    /end MOD_PAR
{if_data_xcp()}
    /begin COMPU_METHOD CM_IDENTICAL "identity, no unit" IDENTICAL "%12.6" "-" /end COMPU_METHOD
{cms}
{layouts}
{meas}
{chars}
  /end MODULE
/end PROJECT
"""


__all__ = ["render_a2l", "compu_method_name", "if_data_xcp"]
