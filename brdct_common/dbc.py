"""The CAN contract: loading ``dbc/brdct_bench.dbc``, reading its timing/E2E attributes, and lint.

The DBC is the single contract between the firmware process (node ``TCU``) and the bench
process (node ``BENCH``); ``LOGGER`` only listens.  Everything here runs at start-up or in
tools/tests, never per tick.

Custom attributes used (all per message unless stated):

- ``BrdctCycleTimeUs`` – transmission period in microseconds (the 0.5 ms cycle does not fit the
  millisecond ``GenMsgCycleTime``, which is kept for other tools as ``ceil(BrdctCycleTimeUs/1000)``).
- ``BrdctTimeoutUs`` – receive timeout in microseconds; 0 means "not supervised" (lockstep frames).
- ``BrdctE2E`` – ``None``, ``Profile11`` (AUTOSAR E2E Profile 11, CRC-8, frames <= 30 bytes) or
  ``Profile05`` (Profile 5, CRC-16, long frames); see :mod:`brdct_common.e2e`.
- ``BrdctE2EDataId`` – the message's 16-bit E2E data ID; ``BrdctE2EDataIdMode`` – ``Both`` or
  ``Nibble`` (Profile 11 only); ``BrdctE2EMaxDeltaCounter`` – largest counter step still OK;
  ``BrdctE2EWindowSize``, ``BrdctE2EMinOkStateInit``, ``BrdctE2EMaxErrorStateInit``,
  ``BrdctE2EMinOkStateValid``, ``BrdctE2EMaxErrorStateValid``, ``BrdctE2EMinOkStateInvalid``,
  ``BrdctE2EMaxErrorStateInvalid`` – the receive state machine E2E_SM
  (:mod:`brdct_common.e2e_state_machine`); all read by :func:`e2e_config`.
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
E2E_PROFILE11 = "Profile11"
E2E_PROFILE05 = "Profile05"
E2E_PROFILES = (E2E_PROFILE11, E2E_PROFILE05)


class DbcError(ValueError):
    """The DBC file is missing, malformed, or violates the contract."""


@dataclass(frozen=True)
class MessageTiming:
    """Timing/protection of one message from the DBC.

    cycle_s: transmission period in s (0.0 if the DBC has none).
    timeout_s: receive timeout in s; ``math.inf`` when the DBC says 0 (not supervised).
    e2e: True for E2E protected messages (``BrdctE2E`` = ``Profile11`` or ``Profile05``).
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
    if e2e not in (None, E2E_NONE) + E2E_PROFILES:
        raise DbcError(f"message {message.name}: unknown BrdctE2E value {e2e!r}")
    return MessageTiming(
        cycle_s=cycle_us / 1e6,
        timeout_s=timeout_us / 1e6 if timeout_us > 0 else math.inf,
        e2e=e2e in E2E_PROFILES,
        lockstep_only=lockstep == "Yes",
    )


#: E2E_SM attributes (DBC name, E2EConfig field); all INT, defaults in the DBC.
_E2E_SM_ATTRIBUTES = (
    ("BrdctE2EWindowSize", "window_size"),
    ("BrdctE2EMinOkStateInit", "min_ok_state_init"),
    ("BrdctE2EMaxErrorStateInit", "max_error_state_init"),
    ("BrdctE2EMinOkStateValid", "min_ok_state_valid"),
    ("BrdctE2EMaxErrorStateValid", "max_error_state_valid"),
    ("BrdctE2EMinOkStateInvalid", "min_ok_state_invalid"),
    ("BrdctE2EMaxErrorStateInvalid", "max_error_state_invalid"),
)


@dataclass(frozen=True)
class E2EConfig:
    """E2E protection of one message from the DBC (``BrdctE2E*`` attributes).

    profile: ``Profile11`` / ``Profile05``; data_id: 16-bit data ID; data_id_mode: ``Both`` /
    ``Nibble``; max_delta_counter: largest counter step still OK (OKSOMELOST); the rest is the
    E2E_SM configuration (AUTOSAR names in snake case, one window size for all states).
    """

    profile: str
    data_id: int
    data_id_mode: str
    max_delta_counter: int
    window_size: int
    min_ok_state_init: int
    max_error_state_init: int
    min_ok_state_valid: int
    max_error_state_valid: int
    min_ok_state_invalid: int
    max_error_state_invalid: int


def e2e_config(message) -> E2EConfig | None:
    """E2E configuration of ``message`` (None when ``BrdctE2E`` is None/absent).

    Raises :class:`DbcError` naming message, attribute and value when the data ID is missing
    or the state machine configuration is inconsistent (AUTOSAR E2E_SM constraints:
    MinOk/MaxError counts fit the window, MinOkStateInvalid >= MinOkStateInit >= MinOkStateValid >= 1).
    """
    profile = message_attribute(message, "BrdctE2E")
    if profile in (None, E2E_NONE):
        return None
    if profile not in E2E_PROFILES:
        raise DbcError(f"message {message.name}: unknown BrdctE2E value {profile!r}")
    where = f"message {message.name}"
    data_id = message_attribute(message, "BrdctE2EDataId")
    if data_id is None or data_id < 0:
        raise DbcError(f"{where}: E2E message without BrdctE2EDataId")
    mode = message_attribute(message, "BrdctE2EDataIdMode") or "Both"
    max_delta = message_attribute(message, "BrdctE2EMaxDeltaCounter")
    if max_delta is None or max_delta < 1:
        raise DbcError(f"{where}: BrdctE2EMaxDeltaCounter {max_delta!r} must be >= 1")
    sm = {}
    for attr, field in _E2E_SM_ATTRIBUTES:
        value = message_attribute(message, attr)
        if value is None or value < 0:
            raise DbcError(f"{where}: {attr} {value!r} must be an integer >= 0")
        sm[field] = int(value)
    w = sm["window_size"]
    if w < 1:
        raise DbcError(f"{where}: BrdctE2EWindowSize {w} must be >= 1")
    for attr, field in _E2E_SM_ATTRIBUTES[1:]:
        if sm[field] > w:
            raise DbcError(f"{where}: {attr} {sm[field]} exceeds BrdctE2EWindowSize {w}")
    if not 1 <= sm["min_ok_state_valid"] <= sm["min_ok_state_init"] <= sm["min_ok_state_invalid"]:
        raise DbcError(f"{where}: E2E_SM needs 1 <= BrdctE2EMinOkStateValid "
                       f"{sm['min_ok_state_valid']} <= BrdctE2EMinOkStateInit {sm['min_ok_state_init']} "
                       f"<= BrdctE2EMinOkStateInvalid {sm['min_ok_state_invalid']}")
    return E2EConfig(profile=profile, data_id=int(data_id), data_id_mode=mode,
                     max_delta_counter=int(max_delta), **sm)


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


def _e2e_lint(message, by_name) -> list[str]:
    """Layout of the E2E header signals the message's profile requires (offset 0)."""
    name = message.name
    try:
        cfg = e2e_config(message)
    except DbcError as exc:
        return [str(exc)]
    problems = []
    crc = by_name.get("Crc")
    counter = by_name.get("Counter")
    if cfg.profile == E2E_PROFILE11:
        if message.length > 30:
            problems.append(f"message {name}: Profile11 carries at most 30 bytes, frame has {message.length}")
        if crc is None or crc.start != 0 or crc.length != 8 or crc.is_signed:
            problems.append(f"message {name}: Profile11 needs unsigned Crc at bits 0..7")
        if (counter is None or counter.start != 8 or counter.length != 4 or counter.is_signed
                or counter.maximum != 14):
            problems.append(f"message {name}: Profile11 needs unsigned Counter at bits 8..11 "
                            f"with range 0..14")
        if cfg.data_id_mode not in ("Both", "Nibble"):
            problems.append(f"message {name}: unknown BrdctE2EDataIdMode {cfg.data_id_mode!r}")
        elif cfg.data_id_mode == "Nibble":
            problems.append(f"message {name}: BrdctE2EDataIdMode Nibble is not supported by the codecs")
        if cfg.max_delta_counter > 14:
            problems.append(f"message {name}: Profile11 BrdctE2EMaxDeltaCounter {cfg.max_delta_counter} > 14")
    else:
        if crc is None or crc.start != 0 or crc.length != 16 or crc.is_signed:
            problems.append(f"message {name}: Profile05 needs unsigned 16-bit Crc at bits 0..15")
        if (counter is None or counter.start != 16 or counter.length != 8 or counter.is_signed
                or counter.maximum != 255):
            problems.append(f"message {name}: Profile05 needs unsigned 8-bit Counter at bits 16..23 "
                            f"with range 0..255")
        if cfg.max_delta_counter > 255:
            problems.append(f"message {name}: Profile05 BrdctE2EMaxDeltaCounter {cfg.max_delta_counter} > 255")
    if not 0 <= cfg.data_id <= 0xFFFF:
        problems.append(f"message {name}: BrdctE2EDataId {cfg.data_id} is not 16-bit")
    return problems


def lint_database(db) -> list[str]:
    """Contract violations of ``db`` as human-readable strings (empty list = clean)."""
    problems: list[str] = []
    nodes = {n.name for n in db.nodes}
    data_ids: dict[int, str] = {}
    for message in db.messages:
        try:
            cfg = e2e_config(message)
        except DbcError:
            continue                     # reported per message below
        if cfg is not None:
            other = data_ids.setdefault(cfg.data_id, message.name)
            if other != message.name:
                problems.append(f"message {message.name}: BrdctE2EDataId 0x{cfg.data_id:04X} "
                                f"already used by {other} (data IDs must be unique)")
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
            problems += _e2e_lint(message, by_name)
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
