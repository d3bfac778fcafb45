"""The CAN contract: loading ``dbc/brdct_bench.dbc``, reading its timing/E2E attributes, and lint.

The DBC is the single contract between the firmware process (node ``TCU``) and the bench
process (node ``BENCH``); ``LOGGER`` only listens.  Everything here runs at start-up or in
tools/tests, never per tick.

Custom attributes used (all per message unless stated):

- ``BrdctCycleTimeUs`` – transmission period in microseconds (the 0.5 ms cycle does not fit the
  millisecond ``GenMsgCycleTime``, which is kept for other tools as ``ceil(BrdctCycleTimeUs/1000)``).
- ``BrdctTimeoutUs`` – receive timeout in microseconds; 0 means "not supervised" (lockstep frames).
- ``BrdctE2E`` – ``None`` or ``Profile1Crc8`` (see :mod:`brdct_common.e2e`).
- ``BrdctLockstepOnly`` – ``Yes`` for simulation-infrastructure frames never sent in real time.
- database: ``BusType`` (``"CAN FD"``/``"CAN"``), ``Baudrate`` and ``BaudrateCANFD`` in bit/s.

Standard attributes: ``VFrameFormat`` is set **per message** (``StandardCAN_FD`` = 14) for every
FD frame, not only as the default (canmatrix and the tools built on it read only the
per-message value; the lint checks it); ``GenMsgCycleTime`` shows 1 ms for the 0.5 ms frames
(docs/can_contract.md, "Where the 0.5 ms period is").

Lint rule for "physical" signals (which must carry a unit and a min/max range): a signal is
*non-physical* (exempt) when any of these holds

1. its name is one of the protocol fields ``Crc``, ``Counter``, ``Tick``, ``TickEcho``;
2. it has a value table (``VAL_`` choices) – it is an enumeration;
3. it is a 1-bit signal with scale 1 and offset 0 (a boolean);
4. it is an unsigned integer code/bitfield: scale 1, offset 0, length <= 16 bits, and its name
   ends with one of :data:`NON_PHYSICAL_SUFFIXES` (``...Flags``, ``...Mode``, ``...Gear``,
   ``...Preselect``, ``...Code``, ``...Id``).  16 bits rather than 8 so that ``FaultFlags``
   (a 16-bit bitfield) is covered.

Every other signal is physical.  Dimensionless physical quantities (friction coefficient,
relative error) use the SI/UCUM unit ``"1"``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cantools

DEFAULT_DBC_PATH = Path(__file__).resolve().parents[1] / "dbc" / "brdct_bench.dbc"

#: Names of protocol signals that carry no physical quantity.
PROTOCOL_SIGNAL_NAMES = frozenset({"Crc", "Counter", "Tick", "TickEcho"})
#: Name endings of unsigned integer codes/bitfields exempt from the unit rule (lint rule 4).
NON_PHYSICAL_SUFFIXES = ("Flags", "Mode", "Gear", "Preselect", "Code", "Id")
#: Bit lengths of byte-aligned signals the codec packs with :class:`struct.Struct`.
ALIGNED_LENGTHS = (8, 16, 32)
#: Valid CAN FD payload lengths in bytes (ISO 11898-1:2015 DLC table).
FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)

E2E_NONE = "None"
E2E_PROFILE1 = "Profile1Crc8"


class DbcError(ValueError):
    """The DBC file is missing, malformed, or violates the contract."""


@dataclass(frozen=True)
class MessageTiming:
    """Timing/protection of one message from the DBC.

    cycle_s: transmission period in s (0.0 if the DBC has none).
    timeout_s: receive timeout in s; ``math.inf`` when the DBC says 0 (not supervised).
    e2e: True for CRC-8 + alive counter protected messages (``BrdctE2E = Profile1Crc8``).
    lockstep_only: True for simulation clock frames never sent in real-time mode.
    """

    cycle_s: float
    timeout_s: float
    e2e: bool
    lockstep_only: bool


def load_database(path: str | Path | None = None, strict: bool = True) -> cantools.database.can.Database:
    """Load the DBC at ``path`` (default :data:`DEFAULT_DBC_PATH`).

    ``strict`` enables cantools' own checks (overlapping signals, signals beyond the payload);
    :func:`lint_database` tests load with ``strict=False`` so that lint can report them.
    Raises :class:`DbcError` naming the file when it is missing, cannot be parsed, or defines
    no message.
    """
    dbc_path = Path(path) if path is not None else DEFAULT_DBC_PATH
    if not dbc_path.is_file():
        raise DbcError(f"DBC file not found: {dbc_path}")
    try:
        db = cantools.database.load_file(str(dbc_path), database_format="dbc", strict=strict)
    except Exception as exc:  # cantools raises several types (ParseError, Error, ValueError)
        raise DbcError(f"cannot load DBC file {dbc_path}: {exc}") from exc
    if not db.messages:
        raise DbcError(f"DBC file {dbc_path} defines no message")
    return db


def _attribute(specifics, name: str):
    """Value of attribute ``name`` from cantools DbcSpecifics, falling back to its default.

    Enum attributes are returned as their choice string (cantools gives set values as the
    choice index and defaults as the string).
    """
    if specifics is None:
        return None
    definition = specifics.attribute_definitions.get(name)
    attr = specifics.attributes.get(name)
    if attr is not None:
        value = attr.value
    elif definition is not None:
        value = definition.default_value
    else:
        return None
    if definition is not None and definition.type_name == "ENUM" and isinstance(value, int):
        value = definition.choices[value]
    if definition is not None and definition.type_name in ("INT", "HEX") and isinstance(value, str):
        value = int(value)
    return value


def database_attribute(db, name: str):
    """Database-level DBC attribute ``name`` (default applied), or None."""
    return _attribute(db.dbc, name)


def message_attribute(message, name: str):
    """DBC attribute ``name`` of a cantools Message (default applied), or None."""
    return _attribute(message.dbc, name)


def message_timing(message) -> MessageTiming:
    """Read BrdctCycleTimeUs, BrdctTimeoutUs, BrdctE2E, BrdctLockstepOnly of ``message``.

    Falls back to ``GenMsgCycleTime`` (ms) when ``BrdctCycleTimeUs`` is 0/absent.
    """
    cycle_us = message_attribute(message, "BrdctCycleTimeUs") or 0
    if not cycle_us:
        cycle_us = 1000 * (message_attribute(message, "GenMsgCycleTime") or message.cycle_time or 0)
    timeout_us = message_attribute(message, "BrdctTimeoutUs") or 0
    e2e = message_attribute(message, "BrdctE2E")
    lockstep = message_attribute(message, "BrdctLockstepOnly")
    if e2e not in (None, E2E_NONE, E2E_PROFILE1):
        raise DbcError(f"message {message.name}: unknown BrdctE2E value {e2e!r}")
    return MessageTiming(
        cycle_s=cycle_us / 1e6,
        timeout_s=timeout_us / 1e6 if timeout_us > 0 else math.inf,
        e2e=e2e == E2E_PROFILE1,
        lockstep_only=lockstep == "Yes",
    )


def bus_bitrates(db) -> tuple[int, int, bool]:
    """(nominal bit rate in bit/s, data-phase bit rate in bit/s, is CAN FD) from the database."""
    nominal = _attribute(db.dbc, "Baudrate")
    data = _attribute(db.dbc, "BaudrateCANFD")
    bus_type = _attribute(db.dbc, "BusType") or "CAN"
    if not nominal:
        raise DbcError("database attribute Baudrate missing")
    is_fd = str(bus_type).replace(" ", "").upper() == "CANFD"
    if is_fd and not data:
        raise DbcError("database attribute BaudrateCANFD missing for a CAN FD bus")
    return int(nominal), int(data) if is_fd else int(nominal), is_fd


def is_physical(signal) -> bool:
    """True if ``signal`` is a physical quantity by the rule in the module docstring."""
    if signal.name in PROTOCOL_SIGNAL_NAMES:
        return False
    if signal.choices:
        return False
    integer_code = signal.scale == 1 and signal.offset == 0
    if integer_code and signal.length == 1:
        return False
    if (integer_code and not signal.is_signed and signal.length <= 16
            and signal.name.endswith(NON_PHYSICAL_SUFFIXES)):
        return False
    return True


def signal_layout_error(message, signal) -> str | None:
    """Codec layout rule; returns a message naming message and signal, or None if it complies.

    Little-endian integer signals only; either byte-aligned with length 8, 16 or 32 bits,
    or entirely inside one byte.
    """
    where = f"message {message.name} signal {signal.name}"
    if signal.byte_order != "little_endian":
        return f"{where}: byte order {signal.byte_order}, the codec requires little_endian"
    if signal.is_float:
        return f"{where}: IEEE float signals are not supported by the codec"
    if signal.start + signal.length > 8 * message.length:
        return f"{where}: bits {signal.start}..{signal.start + signal.length - 1} exceed the {message.length}-byte payload"
    if signal.start % 8 == 0 and signal.length in ALIGNED_LENGTHS:
        return None
    if signal.start % 8 + signal.length <= 8:
        return None
    return (f"{where}: start bit {signal.start} length {signal.length} is neither byte-aligned "
            f"8/16/32 bits nor inside one byte")


def _raw_limits(signal) -> tuple[int, int]:
    if signal.is_signed:
        return -(1 << (signal.length - 1)), (1 << (signal.length - 1)) - 1
    return 0, (1 << signal.length) - 1


def lint_database(db) -> list[str]:
    """Contract violations of ``db`` as human-readable strings (empty list = clean)."""
    problems: list[str] = []
    nodes = {n.name for n in db.nodes}
    for message in db.messages:
        name = message.name
        timing = message_timing(message)
        if message.is_fd and message.length not in FD_LENGTHS:
            problems.append(f"message {name}: length {message.length} is not a CAN FD payload length")
        if not message.is_fd and message.length > 8:
            problems.append(f"message {name}: classic CAN frame longer than 8 bytes")
        if not message.senders:
            problems.append(f"message {name}: no sender")
        for sender in message.senders:
            if sender not in nodes:
                problems.append(f"message {name}: sender {sender} is not a node")
        if message.is_fd and (message.dbc is None or "VFrameFormat" not in message.dbc.attributes):
            # cantools takes FD from the attribute default; canmatrix (ARXML/KCD export) and
            # other tools read only the per-message value and would see a classic frame
            problems.append(f"message {name}: CAN FD only through the VFrameFormat default; add "
                            f"BA_ \"VFrameFormat\" BO_ {message.frame_id} 14;")
        cycle_us = message_attribute(message, "BrdctCycleTimeUs") or 0
        gen_ms = message_attribute(message, "GenMsgCycleTime") or 0
        if not cycle_us and not gen_ms:
            problems.append(f"message {name}: no period (BrdctCycleTimeUs/GenMsgCycleTime)")
        elif cycle_us and gen_ms != math.ceil(cycle_us / 1000):
            problems.append(f"message {name}: GenMsgCycleTime {gen_ms} ms != ceil(BrdctCycleTimeUs "
                            f"{cycle_us} us / 1000) = {math.ceil(cycle_us / 1000)}")
        if not timing.lockstep_only and not math.isfinite(timing.timeout_s):
            problems.append(f"message {name}: real-time message without BrdctTimeoutUs")
        if math.isfinite(timing.timeout_s) and timing.timeout_s <= timing.cycle_s:
            problems.append(f"message {name}: timeout {timing.timeout_s} s not longer than the "
                            f"period {timing.cycle_s} s")
        by_name = {s.name: s for s in message.signals}
        if timing.e2e:
            crc = by_name.get("Crc")
            counter = by_name.get("Counter")
            if crc is None or crc.start != 0 or crc.length != 8 or crc.is_signed:
                problems.append(f"message {name}: E2E message needs unsigned Crc at byte 0 (bits 0..7)")
            if (counter is None or counter.start != 8 or counter.length != 4 or counter.is_signed
                    or counter.maximum != 14):
                problems.append(f"message {name}: E2E message needs unsigned Counter at bits 8..11 "
                                f"with range 0..14")
        occupied: dict[int, str] = {}
        for signal in message.signals:
            where = f"message {name} signal {signal.name}"
            layout = signal_layout_error(message, signal)
            if layout:
                problems.append(layout)
            for bit in range(signal.start, signal.start + signal.length):
                other = occupied.get(bit)
                if other is not None:
                    problems.append(f"{where}: bit {bit} overlaps signal {other}")
                    break
                occupied[bit] = signal.name
            if not signal.receivers:
                problems.append(f"{where}: no receivers")
            for receiver in signal.receivers:
                if receiver not in nodes:
                    problems.append(f"{where}: receiver {receiver} is not a node")
            if signal.minimum is None or signal.maximum is None:
                if is_physical(signal):
                    problems.append(f"{where}: physical signal without min/max")
            else:
                if signal.minimum >= signal.maximum:
                    problems.append(f"{where}: min {signal.minimum} >= max {signal.maximum}")
                lo, hi = _raw_limits(signal)
                for bound in (signal.minimum, signal.maximum):
                    raw = (bound - signal.offset) / signal.scale
                    if raw < lo - 0.5 or raw > hi + 0.5:
                        problems.append(f"{where}: range bound {bound} not representable in "
                                        f"{signal.length} bits (raw {raw:.1f})")
            if is_physical(signal) and not signal.unit:
                problems.append(f"{where}: physical signal without unit")
    return problems
