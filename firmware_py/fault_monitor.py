"""Fault detection of the firmware inputs: plausibility of the bench sensors.

Receive supervision (timeouts, counters, CRC) is done by the CAN layer; its result reaches the
phase machine as ``inputs_valid``. This module adds plausibility checks of decoded values that
passed the CAN checks, debounces them (``fault_debounce_s``) and latches the first fault code
until the documented recovery (driver request RESET_FAULT with the condition gone). The codes
go out on TCU_STATUS.FaultCode; all active conditions on TCU_DIAG.FaultFlags.
"""
from __future__ import annotations

from .strategy import ShiftStrategy

FAULT_NONE = 0
FAULT_INPUT_TIMEOUT = 1          # control-relevant frames invalid after having been valid
FAULT_FORCE1 = 10                # force sensor clutch 1 saturated / implausible
FAULT_FORCE2 = 11
FAULT_ENCODER1 = 12              # encoder outside the mechanical travel
FAULT_ENCODER2 = 13
FAULT_SPEED = 14                 # power-source speed implausible

FAULT_NAMES = {FAULT_NONE: "none", FAULT_INPUT_TIMEOUT: "input frames timed out",
               FAULT_FORCE1: "clutch-1 force sensor implausible", FAULT_FORCE2: "clutch-2 force sensor implausible",
               FAULT_ENCODER1: "clutch-1 encoder implausible", FAULT_ENCODER2: "clutch-2 encoder implausible",
               FAULT_SPEED: "power-source speed implausible"}

# bit of each condition in TCU_DIAG.FaultFlags
_BIT = {FAULT_INPUT_TIMEOUT: 1, FAULT_FORCE1: 2, FAULT_FORCE2: 4, FAULT_ENCODER1: 8,
        FAULT_ENCODER2: 16, FAULT_SPEED: 32}
REQ_RESET_FAULT = 6


class FaultMonitor:
    def __init__(self, s: ShiftStrategy, tick_s: float):
        self.f_max = s.force_plausible_max_N
        self.enc_min = s.encoder_plausible_min_count
        self.enc_max = s.encoder_plausible_max_count
        self.w_max = s.speed_plausible_max_rad_s
        self.debounce_ticks = max(1, int(round(s.fault_debounce_s / tick_s)))
        self._cnt = [0] * 64
        self.flags = 0
        self.latched = FAULT_NONE
        self.latched_at_tick = -1
        self.ticks = 0
        self.ever_valid = False
        self.reset_requested = False

    def _cond(self, code: int, active: bool) -> None:
        c = self._cnt
        if active:
            if c[code] < self.debounce_ticks:
                c[code] += 1
            if c[code] >= self.debounce_ticks:
                self.flags |= _BIT[code]
                if self.latched == FAULT_NONE:
                    self.latched = code
                    self.latched_at_tick = self.ticks
        else:
            c[code] = 0
            self.flags &= ~_BIT[code]

    def update(self, sensors_valid: bool, v, i_enc1: int, i_enc2: int, i_f1: int, i_f2: int,
               i_wps: int) -> int:
        """Check this tick's decoded sensor values ``v`` (BENCH_SENSORS codec values); returns
        the latched fault code (0 = none)."""
        self.ticks += 1
        if sensors_valid:
            self.ever_valid = True
            f1 = v[i_f1]
            f2 = v[i_f2]
            self._cond(FAULT_FORCE1, f1 > self.f_max or f1 < -self.f_max)
            self._cond(FAULT_FORCE2, f2 > self.f_max or f2 < -self.f_max)
            e1 = v[i_enc1]
            e2 = v[i_enc2]
            self._cond(FAULT_ENCODER1, e1 < self.enc_min or e1 > self.enc_max)
            self._cond(FAULT_ENCODER2, e2 < self.enc_min or e2 > self.enc_max)
            w = v[i_wps]
            self._cond(FAULT_SPEED, w > self.w_max or w < -self.w_max)
            self._cond(FAULT_INPUT_TIMEOUT, False)
        elif self.ever_valid:
            self._cond(FAULT_INPUT_TIMEOUT, True)
        if self.reset_requested and self.flags == 0:
            self.latched = FAULT_NONE
            self.latched_at_tick = -1
        return self.latched
