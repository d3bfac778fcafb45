"""DTC memory: each fault code of docs/faults.md as a DTC with ISO 14229-1 status bits, kept
across restarts in a DTC file (the bench's stand-in for the ECU's non-volatile memory).

The tick calls :meth:`DtcStore.observe` with the fault monitor's latched safety code and its
current warning code; it changes status bytes in a preallocated list only when a code changes
(small ints, no allocation). Writing the file is idle work (:meth:`DtcStore.flush`), never in
the tick. The file is validated on load (format tag, known DTCs, status range, checksum); a
missing file starts empty, a corrupt one is logged and the memory starts empty.
"""
from __future__ import annotations

import hashlib
import json
import os
import sys
from pathlib import Path

from ..fault_monitor import FAULT_NAMES, SAFETY_CODES, WARNING_CODES

# ISO 14229-1 D.2 DTC status bits
TEST_FAILED = 0x01
TEST_FAILED_THIS_CYCLE = 0x02
PENDING = 0x04
CONFIRMED = 0x08
NOT_COMPLETED_SINCE_CLEAR = 0x10
FAILED_SINCE_CLEAR = 0x20
NOT_COMPLETED_THIS_CYCLE = 0x40
WARNING_INDICATOR = 0x80
#: status bits this server supports (DTCStatusAvailabilityMask of 0x19 0x01/0x02)
AVAILABILITY_MASK = 0xFF

FILE_FORMAT = "brdct-dtc/1"
# masks as positive constants: ``~x`` at run time would build a new (negative, uncached) int
_KEEP_NOT_FAILED = 0xFF ^ TEST_FAILED
_KEEP_COMPLETED = 0xFF ^ (NOT_COMPLETED_THIS_CYCLE | NOT_COMPLETED_SINCE_CLEAR)
_MAX_CODE = 64


def dtc_of(code: int) -> int:
    """3-byte DTC of fault code ``code``: 0x17 <code> 0x00, shown as P17xx-00 (P1: manufacturer
    powertrain; 0x17xx: transmission), failure-type byte 0."""
    return 0x170000 | (code << 8)


def dtc_text(dtc: int) -> str:
    """ISO 15031-6 text form of a 3-byte DTC, e.g. 0x170A00 -> 'P170A-00'."""
    letter = "PCBU"[(dtc >> 22) & 3]
    return f"{letter}{(dtc >> 20) & 3}{(dtc >> 8) & 0xFFF:03X}-{dtc & 0xFF:02X}"


#: every fault code with a DTC (safety faults confirm on latch; warnings are pending only)
DTC_CODES = tuple(sorted(set(SAFETY_CODES) | set(WARNING_CODES)))


class DtcFileError(ValueError):
    """The DTC file is not a valid DTC memory image."""


class DtcStore:
    """Status byte per fault code; ``path`` None keeps the memory in RAM only."""

    def __init__(self, path: str | Path | None = None, log=None):
        self.path = Path(path) if path is not None else None
        self._log = log if log is not None else (lambda m: print(f"brdct firmware: {m}", file=sys.stderr))
        self.codes = DTC_CODES
        self.safety = frozenset(SAFETY_CODES)
        self.status = [0] * _MAX_CODE          # indexed by fault code
        self.dirty = False
        self.load_error = ""
        self._last_latched = 0
        self._last_warning = 0
        self._cycle_started = False
        self.load()
        self.start_operation_cycle()

    # ------------------------------------------------------------------ file
    def load(self) -> None:
        if self.path is None or not self.path.exists():
            return
        try:
            image = json.loads(self.path.read_text())
            self._apply_image(image)
        except (OSError, ValueError, DtcFileError) as exc:
            self.status = [0] * _MAX_CODE
            self.load_error = f"{self.path}: {exc}"
            self._log(f"DTC file {self.load_error}; DTC memory starts empty")
            self.dirty = True                  # the next flush replaces the corrupt image

    def _apply_image(self, image) -> None:
        if not isinstance(image, dict) or image.get("format") != FILE_FORMAT:
            raise DtcFileError(f"field 'format' is not {FILE_FORMAT!r}")
        dtcs = image.get("dtcs")
        if not isinstance(dtcs, dict):
            raise DtcFileError("field 'dtcs' is not a table")
        if image.get("sha256") != _checksum(dtcs):
            raise DtcFileError("field 'sha256' does not match the DTC table")
        by_dtc = {dtc_of(c): c for c in self.codes}
        for key, entry in dtcs.items():
            try:
                dtc = int(key, 16)
            except ValueError:
                raise DtcFileError(f"dtcs key {key!r} is not a hex DTC") from None
            if dtc not in by_dtc:
                raise DtcFileError(f"dtcs key {key!r} is not a DTC of this firmware")
            status = entry.get("status") if isinstance(entry, dict) else None
            if not isinstance(status, int) or not 0 <= status <= 0xFF:
                raise DtcFileError(f"dtcs.{key}.status {status!r} is not a status byte 0..255")
            self.status[by_dtc[dtc]] = status

    def image(self) -> dict:
        dtcs = {f"0x{dtc_of(c):06X}": {"status": self.status[c], "fault_code": c,
                                       "text": dtc_text(dtc_of(c)), "name": FAULT_NAMES.get(c, "")}
                for c in self.codes if self.status[c]}
        return {"format": FILE_FORMAT, "dtcs": dtcs, "sha256": _checksum(dtcs)}

    def flush(self) -> None:
        """Write the memory if it changed (idle work; atomic replace)."""
        if not self.dirty:
            return
        self.dirty = False
        if self.path is None:
            return
        tmp = self.path.with_name(self.path.name + ".tmp")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            tmp.write_text(json.dumps(self.image(), indent=1))
            os.replace(tmp, self.path)
        except OSError as exc:
            self._log(f"cannot write DTC file {self.path}: {exc.strerror}")

    # ------------------------------------------------------------------ cycle / tick
    def start_operation_cycle(self) -> None:
        """Power-on or soft reset: a new operation cycle (bits 1 and 6 per ISO 14229-1 D.2)."""
        st = self.status
        for c in self.codes:
            st[c] = (st[c] & ~(TEST_FAILED | TEST_FAILED_THIS_CYCLE)) | NOT_COMPLETED_THIS_CYCLE
        self._last_latched = 0
        self._last_warning = 0
        self._cycle_started = True

    def observe(self, latched: int, warning: int) -> None:
        """Per tick (allocation-free): the fault monitor's latched code and current warning."""
        if self._cycle_started:
            # every monitor runs every tick: after the first tick all tests have completed
            st = self.status
            for c in self.codes:
                st[c] &= _KEEP_COMPLETED
            self._cycle_started = False
            self.dirty = True
        if latched != self._last_latched:
            if self._last_latched:
                self.status[self._last_latched] &= _KEEP_NOT_FAILED
            if latched:
                self.status[latched] |= (TEST_FAILED | TEST_FAILED_THIS_CYCLE | PENDING | CONFIRMED
                                         | FAILED_SINCE_CLEAR | WARNING_INDICATOR)
            self._last_latched = latched
            self.dirty = True
        if warning != self._last_warning:
            if self._last_warning:
                self.status[self._last_warning] &= _KEEP_NOT_FAILED
            if warning:
                self.status[warning] |= TEST_FAILED | TEST_FAILED_THIS_CYCLE | PENDING | FAILED_SINCE_CLEAR
            self._last_warning = warning
            self.dirty = True

    # ------------------------------------------------------------------ services
    def matching(self, mask: int) -> list[tuple[int, int]]:
        """(DTC, status) of every DTC whose status has a bit of ``mask`` (0x19 0x01/0x02)."""
        return [(dtc_of(c), self.status[c]) for c in self.codes if self.status[c] & mask]

    def clear(self) -> None:
        """ClearDiagnosticInformation: status to 'tests not completed since clear' (0x50)."""
        for c in self.codes:
            self.status[c] = NOT_COMPLETED_SINCE_CLEAR | NOT_COMPLETED_THIS_CYCLE
        self._last_latched = 0
        self._last_warning = 0
        self._cycle_started = True
        self.dirty = True


def _checksum(dtcs: dict) -> str:
    return hashlib.sha256(json.dumps(dtcs, sort_keys=True).encode()).hexdigest()


__all__ = ["DtcStore", "DtcFileError", "dtc_of", "dtc_text", "DTC_CODES", "AVAILABILITY_MASK",
           "CONFIRMED", "TEST_FAILED", "PENDING"]
