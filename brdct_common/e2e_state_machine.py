"""The AUTOSAR E2E receive state machine E2E_SM of one message (E2E_SMCheck).

AUTOSAR SWS E2E Library / PRS E2E Protocol, "E2E state machine": the per-frame profile check
status (:data:`P_OK` ... :data:`P_NONEWDATA`) is fed into a window of the last
``window_size`` statuses; OkCount / ErrorCount are the numbers of OK / ERROR statuses in it
(REPEATED, WRONGSEQUENCE, NOTAVAILABLE and NONEWDATA count as neither).  States and
transitions (E2E_SMCheck, single window size as in releases before R20-11):

=========  ==============================================================  =========
state      on a status                                                     next
=========  ==============================================================  =========
NODATA     not ERROR and not NONEWDATA (the status is *not* recorded)      INIT
INIT       record; ErrorCount <= MaxErrorStateInit and OkCount >=           VALID
           MinOkStateInit; else ErrorCount > MaxErrorStateInit              INVALID
VALID      record; ErrorCount <= MaxErrorStateValid and OkCount >=          VALID
           MinOkStateValid, otherwise                                       INVALID
INVALID    record; ErrorCount <= MaxErrorStateInvalid and OkCount >=        VALID
           MinOkStateInvalid
=========  ==============================================================  =========

E2E_SMCheckInit (:meth:`E2EStateMachine.reset`) fills the window with NOTAVAILABLE and
enters NODATA.  Entering INVALID keeps the window (ClearToInvalid = false).

Per-frame :meth:`E2EStateMachine.check` is allocation-free: the window is a preallocated
list of small ints, the counts are kept incrementally.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from brdct_common.dbc import E2EConfig

# E2E_PCheckStatusType (profile-independent check status), AUTOSAR values
P_OK = 0x00
P_REPEATED = 0x01
P_WRONGSEQUENCE = 0x02
P_ERROR = 0x03
P_NOTAVAILABLE = 0x04
P_NONEWDATA = 0x05
P_STATUS_NAMES = ("OK", "REPEATED", "WRONGSEQUENCE", "ERROR", "NOTAVAILABLE", "NONEWDATA")

# E2E_SMStateType, AUTOSAR values (also the codes of TCU_DIAG.RxE2EState)
SM_VALID = 0x00
SM_DEINIT = 0x01
SM_NODATA = 0x02
SM_INIT = 0x03
SM_INVALID = 0x04
SM_STATE_NAMES = {SM_VALID: "VALID", SM_DEINIT: "DEINIT", SM_NODATA: "NODATA",
                  SM_INIT: "INIT", SM_INVALID: "INVALID"}
#: Severity for aggregating states into one diagnostic value (higher = worse).
SM_SEVERITY = {SM_VALID: 0, SM_INIT: 1, SM_NODATA: 2, SM_DEINIT: 3, SM_INVALID: 4}


class E2EStateMachine:
    """E2E_SM of one message; ``config`` is a :class:`brdct_common.dbc.E2EConfig` (or any
    object with its window_size / min_ok_* / max_error_* fields: E2EConfig is not a compiled
    class, so the compiled build does not check its type either; only the fields are read).

    Attributes: state (SM_*), ok_count, error_count, window (list of P_* statuses),
    window_top (next slot), transitions (number of state changes, for diagnostics).
    """

    __slots__ = ("window_size", "min_ok_init", "max_error_init", "min_ok_valid", "max_error_valid",
                 "min_ok_invalid", "max_error_invalid", "window", "window_top", "ok_count",
                 "error_count", "state", "transitions")

    def __init__(self, config: E2EConfig):
        self.window_size = int(config.window_size)
        if self.window_size < 1:
            raise ValueError(f"E2E_SM window size {config.window_size} must be >= 1")
        self.min_ok_init = int(config.min_ok_state_init)
        self.max_error_init = int(config.max_error_state_init)
        self.min_ok_valid = int(config.min_ok_state_valid)
        self.max_error_valid = int(config.max_error_state_valid)
        self.min_ok_invalid = int(config.min_ok_state_invalid)
        self.max_error_invalid = int(config.max_error_state_invalid)
        self.window = [P_NOTAVAILABLE] * self.window_size
        self.transitions = 0
        self.reset()

    def reset(self) -> None:
        """E2E_SMCheckInit: window all NOTAVAILABLE, counts 0, state NODATA."""
        window = self.window
        for i in range(self.window_size):
            window[i] = P_NOTAVAILABLE
        self.window_top = 0
        self.ok_count = 0
        self.error_count = 0
        self.state = SM_NODATA

    def check(self, status: int) -> int:
        """E2E_SMCheck with the profile status of one reception; returns the new state."""
        state = self.state
        if state == SM_VALID and status == P_OK:
            # the steady state of every received frame: when the window top being replaced
            # is also OK, E2E_SMAddStatus leaves OkCount and ErrorCount as they are and only
            # moves the top (the general path below gives the same state and counts)
            window = self.window
            top = self.window_top
            if window[top] == P_OK:
                top += 1
                self.window_top = 0 if top >= self.window_size else top
                if self.error_count <= self.max_error_valid and self.ok_count >= self.min_ok_valid:
                    return SM_VALID
                self.state = SM_INVALID
                self.transitions += 1
                return SM_INVALID
        if state == SM_NODATA:
            if status != P_ERROR and status != P_NONEWDATA:
                new = SM_INIT
            else:
                new = state
        else:
            # E2E_SMAddStatus: put the status at the window top, keep OkCount/ErrorCount
            # (inline: this runs per received frame, a call costs more than the step)
            window = self.window
            top = self.window_top
            old = window[top]
            ok = self.ok_count
            err = self.error_count
            if old == P_OK:
                ok -= 1
            elif old == P_ERROR:
                err -= 1
            window[top] = status
            if status == P_OK:
                ok += 1
            elif status == P_ERROR:
                err += 1
            self.ok_count = ok
            self.error_count = err
            top += 1
            self.window_top = 0 if top >= self.window_size else top
            if state == SM_INIT:
                if err <= self.max_error_init and ok >= self.min_ok_init:
                    new = SM_VALID
                elif err > self.max_error_init:
                    new = SM_INVALID
                else:
                    new = SM_INIT
            elif state == SM_VALID:
                new = SM_VALID if err <= self.max_error_valid and ok >= self.min_ok_valid else SM_INVALID
            else:   # SM_INVALID
                new = SM_VALID if err <= self.max_error_invalid and ok >= self.min_ok_invalid else SM_INVALID
        if new != state:
            self.state = new
            self.transitions += 1
        return new

    def __repr__(self) -> str:
        return (f"E2EStateMachine({SM_STATE_NAMES[self.state]}, ok={self.ok_count}, "
                f"error={self.error_count}, window={self.window_size})")
