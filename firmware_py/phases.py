"""Shift phase state machine of the TCU (supervision layer).

Decides the shift phase (the DBC value table of ``TCU_STATUS.Phase``) and the role of each
clutch and of the power source (PS) every 0.5 ms tick. It does not compute torques, currents
or references: the shift controller, the actuator control and the PS command read the roles
written into :class:`PhaseOutputs` and act on them.

Paper background (section 1, Fig. 2; section 3.2; section 3.3.3):

* A DCT shift has a *torque phase* (TP), where torque is handed over from the off-going to the
  on-coming clutch, and an *inertia phase* (IP), where the slip of the on-coming clutch is
  synchronised with the power source.
* Tie-up: if the off-going clutch is still engaged when its torque reaches zero, it goes
  negative and both shafts are loaded against each other. The BR-DCT therefore releases the
  off-going clutch **open-loop once its estimated (mu-free, eq 15) torque crosses zero**
  (section 3.2) -- role :data:`ClutchRole.RELEASE_OPEN_LOOP`.
* In the up-shift experiment of section 3.3.3 the inertia phase starts when the off-going
  clutch torque has become zero; the H-infinity MIMO controller (section 3.2.2) then drives PS
  torque and on-coming clutch torque (ps role :data:`PsRole.HINF`).

The transition table :data:`TRANSITIONS` is data: rows ``(from_phase, guard, to_phase, action)``.
At construction :class:`PhaseMachine` binds every guard/action name to its method and stores
them in preallocated per-phase lists, so :meth:`PhaseMachine.step` evaluates only the current
phase's rows, in table order, and fires at most one row per tick. A row whose ``to_phase``
equals its ``from_phase`` is an *internal* transition (no phase re-entry, phase timer kept).
``docs/phase_machine.md`` is the human-readable copy of the table.

Per-tick code is allocation-free: ints, floats, bools and preallocated lists only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from enum import IntEnum

from brdct_common.generated.dbc_values import DriverRequest, ExperimentId, Phase
from types import MappingProxyType

__all__ = [
    "Phase",
    "DriverRequest",
    "ExperimentId",
    "ClutchRole",
    "PsRole",
    "AbortReason",
    "CAPACITY_ROLES",
    "TIMED_PHASES",
    "TRANSITIONS",
    "ROLES",
    "NO_ACTION",
    "PhaseLimits",
    "PhaseInputs",
    "PhaseOutputs",
    "PhaseMachine",
    "shaft_of_gear",
]


# Phase (TCU_STATUS.Phase), DriverRequest (BENCH_DRIVER_REQUEST.Request) and ExperimentId
# (BENCH_SCENARIO_CTRL.ExperimentId) are the DBC's value tables, generated into
# brdct_common/generated/dbc_values.py. Only LAUNCH_FORWARD and LAUNCH_BACKWARD (sections
# 3.3.1, 3.3.2) use phase EXPERIMENT; the other experiments are normal driving with driver
# shift requests.


class ClutchRole(IntEnum):
    """What the clutch controller must do with one clutch this tick."""

    OPEN = 0               #: retracted, zero capacity
    SLIP_LAUNCH = 1        #: slipping launch clutch, torque from driver demand
    HOLD = 2               #: locked, full capacity
    TORQUE_RAMP_UP = 3     #: on-coming clutch in the torque phase
    TORQUE_RAMP_DOWN = 4   #: off-going clutch in the torque phase, before zero crossing
    RELEASE_OPEN_LOOP = 5  #: off-going released open-loop after its torque crossed zero (3.2)
    INERTIA_CONTROL = 6    #: on-coming clutch under the H-infinity controller (3.2.2)
    SLIP_HOLD = 7          #: off-going slipping at torque in a power-on down-shift inertia phase
    EXPERIMENT = 8         #: clutch under experiment control (launch experiments 3.3.1/3.3.2)


class PsRole(IntEnum):
    """What the power source (PMSM) command must do this tick."""

    ZERO = 0           #: torque request zero (safe state)
    DRIVER_DEMAND = 1  #: torque = driver demand
    HINF = 2           #: torque from the H-infinity inertia-phase controller
    SPEED_CONTROL = 3  #: speed-controlled by the experiment (BENCH_SCENARIO_CTRL.PS_SpeedSetpoint)


class AbortReason(IntEnum):
    """Code stored in :attr:`PhaseOutputs.last_abort_reason`."""

    NONE = 0
    PRESELECT_TIMEOUT = 1
    TORQUE_PHASE_TIMEOUT = 2        #: off-going not yet released: back to the old gear
    TORQUE_PHASE_TIMEOUT_RELEASED = 3  #: off-going already released: no consistent gear
    INERTIA_PHASE_TIMEOUT = 4
    LOCKUP_TIMEOUT = 5
    LAUNCH_TIMEOUT = 6
    EXPERIMENT_TIMEOUT = 7
    INIT_TIMEOUT = 8
    FAULT_CODE = 9
    INPUTS_INVALID = 10
    GEAR_LOST = 11                  #: the driving gear's shaft no longer reports that gear
    TARGET_GEAR_LOST = 12           #: the target shaft lost the target before release


#: Clutch roles that hold or build capacity (everything except OPEN and RELEASE_OPEN_LOOP).
#: Both clutches may carry such roles at the same time only in TORQUE_PHASE.
CAPACITY_ROLES = frozenset(
    {
        ClutchRole.SLIP_LAUNCH,
        ClutchRole.HOLD,
        ClutchRole.TORQUE_RAMP_UP,
        ClutchRole.TORQUE_RAMP_DOWN,
        ClutchRole.INERTIA_CONTROL,
        ClutchRole.SLIP_HOLD,
        ClutchRole.EXPERIMENT,
    }
)

# plain-int aliases for the per-tick path
_NEUTRAL = int(Phase.NEUTRAL)
_LAUNCH = int(Phase.LAUNCH)
_ENGAGED = int(Phase.ENGAGED)
_PRESELECT = int(Phase.PRESELECT)
_TP = int(Phase.TORQUE_PHASE)
_IP = int(Phase.INERTIA_PHASE)
_LOCKUP = int(Phase.LOCKUP)
_FAULT = int(Phase.FAULT_SAFE)
_EXPERIMENT = int(Phase.EXPERIMENT)
_INIT = int(Phase.INIT)
_N_PHASES = len(Phase)

_R_LAUNCH = int(DriverRequest.LAUNCH)
_R_UPSHIFT = int(DriverRequest.UPSHIFT)
_R_DOWNSHIFT = int(DriverRequest.DOWNSHIFT)
_R_NEUTRAL = int(DriverRequest.NEUTRAL)
_R_RESET = int(DriverRequest.RESET_FAULT)
_R_NONE = int(DriverRequest.NONE)

_X_FWD = int(ExperimentId.LAUNCH_FORWARD)
_X_BWD = int(ExperimentId.LAUNCH_BACKWARD)

_OPEN = int(ClutchRole.OPEN)
_SLIP_LAUNCH = int(ClutchRole.SLIP_LAUNCH)
_HOLD = int(ClutchRole.HOLD)
_RAMP_UP = int(ClutchRole.TORQUE_RAMP_UP)
_RAMP_DOWN = int(ClutchRole.TORQUE_RAMP_DOWN)
_RELEASE = int(ClutchRole.RELEASE_OPEN_LOOP)
_INERTIA = int(ClutchRole.INERTIA_CONTROL)
_SLIP_HOLD = int(ClutchRole.SLIP_HOLD)
_XROLE = int(ClutchRole.EXPERIMENT)

_PS_ZERO = int(PsRole.ZERO)
_PS_DRIVER = int(PsRole.DRIVER_DEMAND)
_PS_HINF = int(PsRole.HINF)
_PS_SPEED = int(PsRole.SPEED_CONTROL)

#: Phases with a finite time limit (field of :class:`PhaseLimits` giving it).
TIMED_PHASES = MappingProxyType({
    Phase.INIT: "init_s",
    Phase.LAUNCH: "launch_s",
    Phase.PRESELECT: "preselect_s",
    Phase.TORQUE_PHASE: "torque_phase_s",
    Phase.INERTIA_PHASE: "inertia_phase_s",
    Phase.LOCKUP: "lockup_s",
    Phase.EXPERIMENT: "experiment_s",
})

_P: type[Phase] = Phase   # annotated: bound again below, after del (mypy)
#: The transition table: (from_phase, guard_name, to_phase, action_name).
#: Rows of one phase are evaluated in this order; the first true guard fires.
#: Guards and actions are methods ``_g_<guard>`` / ``_a_<action>`` of PhaseMachine; action
#: ``"none"`` does nothing (the roles follow from the phase via ROLES, and the phase timer and
#: synchronisation dwell restart on every phase entry).
TRANSITIONS: tuple[tuple[Phase, str, Phase, str], ...] = (
    # start-up: the caller reports inputs_valid False until every control frame has arrived
    (_P.INIT, "fault_present", _P.FAULT_SAFE, "enter_fault_code"),
    (_P.INIT, "inputs_valid", _P.NEUTRAL, "enter_neutral"),
    (_P.INIT, "timeout", _P.FAULT_SAFE, "abort_init_timeout"),
    # neutral: both clutches open, launch gear preselected
    (_P.NEUTRAL, "fault_present", _P.FAULT_SAFE, "enter_fault_code"),
    (_P.NEUTRAL, "inputs_invalid", _P.FAULT_SAFE, "enter_fault_inputs"),
    (_P.NEUTRAL, "launch_experiment_started", _P.EXPERIMENT, "start_experiment"),
    (_P.NEUTRAL, "launch_requested", _P.LAUNCH, "start_launch"),
    # launch on the launch clutch
    (_P.LAUNCH, "fault_present", _P.FAULT_SAFE, "enter_fault_code"),
    (_P.LAUNCH, "inputs_invalid", _P.FAULT_SAFE, "enter_fault_inputs"),
    (_P.LAUNCH, "driving_gear_lost", _P.FAULT_SAFE, "enter_fault_gear_lost"),
    (_P.LAUNCH, "neutral_requested", _P.NEUTRAL, "enter_neutral"),
    (_P.LAUNCH, "launch_slip_closed", _P.LOCKUP, "none"),
    (_P.LAUNCH, "timeout", _P.NEUTRAL, "abort_launch_timeout"),
    # driving in gear n
    (_P.ENGAGED, "fault_present", _P.FAULT_SAFE, "enter_fault_code"),
    (_P.ENGAGED, "inputs_invalid", _P.FAULT_SAFE, "enter_fault_inputs"),
    (_P.ENGAGED, "driving_gear_lost", _P.FAULT_SAFE, "enter_fault_gear_lost"),
    (_P.ENGAGED, "neutral_requested", _P.NEUTRAL, "enter_neutral"),
    (_P.ENGAGED, "upshift_requested", _P.PRESELECT, "start_upshift"),
    (_P.ENGAGED, "downshift_requested", _P.PRESELECT, "start_downshift"),
    # target gear commanded on the idle shaft
    (_P.PRESELECT, "fault_present", _P.FAULT_SAFE, "enter_fault_code"),
    (_P.PRESELECT, "inputs_invalid", _P.FAULT_SAFE, "enter_fault_inputs"),
    (_P.PRESELECT, "driving_gear_lost", _P.FAULT_SAFE, "enter_fault_gear_lost"),
    (_P.PRESELECT, "upshift_target_engaged", _P.TORQUE_PHASE, "none"),
    (_P.PRESELECT, "downshift_target_engaged", _P.INERTIA_PHASE, "none"),
    (_P.PRESELECT, "timeout", _P.ENGAGED, "abort_preselect_timeout"),
    # torque hand-over; off-going released open-loop at its zero crossing (section 3.2)
    (_P.TORQUE_PHASE, "fault_present", _P.FAULT_SAFE, "enter_fault_code"),
    (_P.TORQUE_PHASE, "inputs_invalid", _P.FAULT_SAFE, "enter_fault_inputs"),
    (_P.TORQUE_PHASE, "driving_gear_lost", _P.FAULT_SAFE, "enter_fault_gear_lost"),
    (_P.TORQUE_PHASE, "target_lost_before_release", _P.ENGAGED, "abort_target_gear_lost"),
    (_P.TORQUE_PHASE, "upshift_offgoing_open", _P.INERTIA_PHASE, "none"),
    (_P.TORQUE_PHASE, "downshift_offgoing_open", _P.LOCKUP, "none"),
    (_P.TORQUE_PHASE, "timeout_offgoing_held", _P.ENGAGED, "abort_torque_phase_timeout"),
    (_P.TORQUE_PHASE, "timeout_offgoing_released", _P.FAULT_SAFE, "abort_torque_phase_released"),
    # internal row last: an expired phase is aborted, not extended by a release in that tick
    (_P.TORQUE_PHASE, "offgoing_torque_zero", _P.TORQUE_PHASE, "release_offgoing"),
    # speed synchronisation (H-infinity, section 3.2.2)
    (_P.INERTIA_PHASE, "fault_present", _P.FAULT_SAFE, "enter_fault_code"),
    (_P.INERTIA_PHASE, "inputs_invalid", _P.FAULT_SAFE, "enter_fault_inputs"),
    (_P.INERTIA_PHASE, "driving_gear_lost", _P.FAULT_SAFE, "enter_fault_gear_lost"),
    (_P.INERTIA_PHASE, "target_lost_before_release", _P.ENGAGED, "abort_target_gear_lost"),
    (_P.INERTIA_PHASE, "upshift_synchronized", _P.LOCKUP, "none"),
    (_P.INERTIA_PHASE, "downshift_synchronized", _P.TORQUE_PHASE, "none"),
    (_P.INERTIA_PHASE, "timeout", _P.FAULT_SAFE, "abort_inertia_timeout"),
    # on-coming clutch closed to full capacity, slip confirmed below threshold
    (_P.LOCKUP, "fault_present", _P.FAULT_SAFE, "enter_fault_code"),
    (_P.LOCKUP, "inputs_invalid", _P.FAULT_SAFE, "enter_fault_inputs"),
    (_P.LOCKUP, "driving_gear_lost", _P.FAULT_SAFE, "enter_fault_gear_lost"),
    (_P.LOCKUP, "lockup_confirmed", _P.ENGAGED, "complete_engagement"),
    (_P.LOCKUP, "timeout", _P.FAULT_SAFE, "abort_lockup_timeout"),
    # launch experiments (sections 3.3.1, 3.3.2)
    (_P.EXPERIMENT, "fault_present", _P.FAULT_SAFE, "enter_fault_code"),
    (_P.EXPERIMENT, "inputs_invalid", _P.FAULT_SAFE, "enter_fault_inputs"),
    (_P.EXPERIMENT, "driving_gear_lost", _P.FAULT_SAFE, "enter_fault_gear_lost"),
    (_P.EXPERIMENT, "experiment_finished", _P.NEUTRAL, "enter_neutral"),
    (_P.EXPERIMENT, "timeout", _P.NEUTRAL, "abort_experiment_timeout"),
    # safe state: the only exit is the documented recovery
    (_P.FAULT_SAFE, "recovery_permitted", _P.NEUTRAL, "recover"),
)
del _P

#: No action: the row only changes the phase.
NO_ACTION = "none"

_P = Phase
_R = ClutchRole
_S = PsRole
#: The roles table: what each clutch and the power source do in each phase, by the phase's case.
#: Rows ``(phase, case, reference, role of the reference clutch, role of the other clutch, ps role,
#: shows_gear)``:
#:
#: * ``case``: ``"any"``; ``"held"`` / ``"released"`` (the off-going clutch not yet / already
#:   released in this shift); ``"up"`` / ``"down"`` (shift direction > 0 / otherwise).
#: * ``reference``: which clutch the first role is for: ``"gear"`` (the shaft of the output gear),
#:   ``"oncoming"``, ``"offgoing"``; clutch 1 if that is 1, else clutch 2. ``"none"``: the two roles
#:   are clutch 1's and clutch 2's.
#: * ``shows_gear``: output ``gear`` is the driving gear (else 0: NEUTRAL, INIT, FAULT_SAFE).
#:
#: Bound at start-up into flat per-(phase, case) lists (:class:`PhaseMachine`), checked complete:
#: every phase has one ``any`` row or both rows of one case pair. ``docs/phase_machine.md`` shows it.
ROLES: tuple[tuple[Phase, str, str, ClutchRole, ClutchRole, PsRole, bool], ...] = (
    (_P.INIT, "any", "none", _R.OPEN, _R.OPEN, _S.ZERO, False),
    (_P.NEUTRAL, "any", "none", _R.OPEN, _R.OPEN, _S.ZERO, False),
    (_P.LAUNCH, "any", "gear", _R.SLIP_LAUNCH, _R.OPEN, _S.DRIVER_DEMAND, True),
    (_P.ENGAGED, "any", "gear", _R.HOLD, _R.OPEN, _S.DRIVER_DEMAND, True),
    (_P.PRESELECT, "any", "offgoing", _R.HOLD, _R.OPEN, _S.DRIVER_DEMAND, True),
    (_P.TORQUE_PHASE, "held", "offgoing", _R.TORQUE_RAMP_DOWN, _R.TORQUE_RAMP_UP, _S.DRIVER_DEMAND, True),
    (_P.TORQUE_PHASE, "released", "offgoing", _R.RELEASE_OPEN_LOOP, _R.TORQUE_RAMP_UP, _S.DRIVER_DEMAND, True),
    (_P.INERTIA_PHASE, "up", "offgoing", _R.OPEN, _R.INERTIA_CONTROL, _S.HINF, True),
    (_P.INERTIA_PHASE, "down", "offgoing", _R.SLIP_HOLD, _R.OPEN, _S.HINF, True),
    (_P.LOCKUP, "any", "oncoming", _R.HOLD, _R.OPEN, _S.DRIVER_DEMAND, True),
    (_P.EXPERIMENT, "any", "gear", _R.EXPERIMENT, _R.OPEN, _S.SPEED_CONTROL, True),
    (_P.FAULT_SAFE, "any", "none", _R.OPEN, _R.OPEN, _S.ZERO, False),
)
del _P, _R, _S

#: case name -> (case kind, index within the kind's pair)
_CASES = {"any": (0, 0), "held": (1, 0), "released": (1, 1), "up": (2, 0), "down": (2, 1)}
_REFS = {"none": 0, "gear": 1, "oncoming": 2, "offgoing": 3}
_REF_NONE, _REF_GEAR, _REF_ONCOMING, _REF_OFFGOING = 0, 1, 2, 3
_CASE_ANY, _CASE_RELEASE, _CASE_DIRECTION = 0, 1, 2


def shaft_of_gear(gear: int) -> int:
    """Clutch/shaft number carrying ``gear``: odd gears on shaft 1, even gears on shaft 2, 0 for 0."""
    if gear <= 0:
        return 0
    return 1 if gear & 1 else 2


@dataclass(frozen=True)
class PhaseLimits:
    """Time limits and thresholds of the phase machine (SI units).

    Time limits are the longest a phase may last; expiry aborts (see docs/phase_machine.md).
    The input-invalid timeout is the caller's (rx supervision): it reports ``inputs_valid``.
    """

    launch_s: float = 6.0
    preselect_s: float = 0.5
    torque_phase_s: float = 1.0
    inertia_phase_s: float = 1.5
    lockup_s: float = 0.3
    experiment_s: float = 60.0       #: longest launch experiment in phase EXPERIMENT
    init_s: float = 2.0              #: start-up grace until every control frame is valid
    sync_slip_rad_s: float = 2.0     #: |w_ps - w_c,on-coming| below this counts as synchronised
    sync_dwell_s: float = 0.020      #: ... continuously for this long
    launch_lockup_slip_rad_s: float = 3.0  #: launch clutch slip that ends LAUNCH
    torque_zero_Nm: float = 0.5      #: off-going est. torque <= this counts as zero crossing
    power_on_min_torque_Nm: float = 0.0  #: down-shift only if driver torque >= this (power-on)
    launch_gear: int = 1
    max_gear: int = 2                #: highest gear fitted (bench: 2; general DCT: up to 6)

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.type in ("int", int):
                if isinstance(v, bool) or not isinstance(v, int):
                    raise TypeError(f"PhaseLimits.{f.name} must be an int, got {v!r}")
            else:
                if isinstance(v, bool) or not isinstance(v, (int, float)):
                    raise TypeError(f"PhaseLimits.{f.name} must be a number, got {v!r}")
                if not math.isfinite(v):
                    raise ValueError(f"PhaseLimits.{f.name} must be finite, got {v!r}")
        for name in ("launch_s", "preselect_s", "torque_phase_s", "inertia_phase_s",
                     "lockup_s", "experiment_s", "init_s", "sync_slip_rad_s",
                     "launch_lockup_slip_rad_s", "torque_zero_Nm"):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"PhaseLimits.{name} must be > 0, got {getattr(self, name)!r}")
        if self.sync_dwell_s < 0.0:
            raise ValueError(f"PhaseLimits.sync_dwell_s must be >= 0, got {self.sync_dwell_s!r}")
        for name in ("inertia_phase_s", "lockup_s"):
            if self.sync_dwell_s >= getattr(self, name):
                raise ValueError(
                    f"PhaseLimits.sync_dwell_s={self.sync_dwell_s!r} must be shorter than "
                    f"{name}={getattr(self, name)!r}, else that phase can never complete")
        if not 2 <= self.max_gear <= 6:
            raise ValueError(f"PhaseLimits.max_gear must be in 2..6, got {self.max_gear!r}")
        if not (1 <= self.launch_gear <= self.max_gear and self.launch_gear & 1):
            raise ValueError(
                f"PhaseLimits.launch_gear must be an odd gear in 1..max_gear={self.max_gear}, "
                f"got {self.launch_gear!r}")

    def limit_s(self, phase: int) -> float:
        """Time limit of ``phase`` in s (math.inf for NEUTRAL, ENGAGED, FAULT_SAFE)."""
        name = TIMED_PHASES.get(Phase(phase))
        return math.inf if name is None else float(getattr(self, name))

    def shift_budget_s(self) -> float:
        """Longest possible shift: PRESELECT + TORQUE_PHASE + INERTIA_PHASE + LOCKUP limits."""
        return self.preselect_s + self.torque_phase_s + self.inertia_phase_s + self.lockup_s


class PhaseInputs:
    """Per-tick inputs of the phase machine; preallocated, updated in place by the caller.

    Speeds in rad/s, torques in Nm, time in s. ``T_c1_est``/``T_c2_est`` are the mu-free
    observer's clutch torques (eq 15), positive in drive direction.
    """

    __slots__ = (
        "t_s", "inputs_valid", "driver_request", "target_gear", "driver_torque_Nm",
        "experiment_id", "experiment_running", "shaft1_engaged_gear", "shaft2_engaged_gear",
        "w_ps", "w_c1", "w_c2", "T_c1_est", "T_c2_est", "clutch1_open", "clutch2_open",
        "fault_code",
    )

    def __init__(self) -> None:
        self.t_s = 0.0
        self.inputs_valid = False
        self.driver_request = 0
        self.target_gear = 0
        self.driver_torque_Nm = 0.0
        self.experiment_id = 0
        self.experiment_running = False
        self.shaft1_engaged_gear = 0
        self.shaft2_engaged_gear = 0
        self.w_ps = 0.0
        self.w_c1 = 0.0
        self.w_c2 = 0.0
        self.T_c1_est = 0.0
        self.T_c2_est = 0.0
        self.clutch1_open = True
        self.clutch2_open = True
        self.fault_code = 0


class PhaseOutputs:
    """Per-tick outputs; preallocated, written in place by :meth:`PhaseMachine.step`.

    ``gear`` is the gear whose clutch carries (or is about to carry) the drive torque: the old
    gear until the off-going clutch is released in the torque phase, the target gear after it;
    the launch gear in LAUNCH/EXPERIMENT; 0 in NEUTRAL, INIT and FAULT_SAFE. Whenever it is not
    0, the shaft of that gear reports it engaged in the same tick's inputs.
    ``oncoming``/``offgoing`` are clutch numbers (0 = none). ``last_transition_row`` is the index
    into :data:`TRANSITIONS` of the row fired this tick (-1 if none).
    """

    __slots__ = (
        "phase", "gear", "target_gear", "oncoming", "offgoing", "clutch1_role", "clutch2_role",
        "ps_role", "phase_time_s", "phase_entry_count", "shift_count", "abort_count",
        "last_abort_reason", "preselect_shaft1", "preselect_shaft2", "shift_direction",
        "last_transition_row",
    )

    def __init__(self) -> None:
        self.phase = _INIT
        self.gear = 0
        self.target_gear = 0
        self.oncoming = 0
        self.offgoing = 0
        self.clutch1_role = _OPEN
        self.clutch2_role = _OPEN
        self.ps_role = _PS_ZERO
        self.phase_time_s = 0.0
        self.phase_entry_count = 0
        self.shift_count = 0
        self.abort_count = 0
        self.last_abort_reason = 0
        self.preselect_shaft1 = 0
        self.preselect_shaft2 = 0
        self.shift_direction = 0  #: +1 up-shift, -1 down-shift, 0 none
        self.last_transition_row = -1


class PhaseMachine:
    """Table-driven shift phase state machine; one :meth:`step` per firmware tick."""

    def __init__(self, limits: PhaseLimits | None = None) -> None:
        if limits is None:
            limits = PhaseLimits()
        if not isinstance(limits, PhaseLimits):
            raise TypeError(f"PhaseMachine(limits=...) needs a PhaseLimits, got {type(limits).__name__}")
        self.limits = limits
        self._limit_s = [limits.limit_s(p) for p in range(_N_PHASES)]
        self._sync_slip = float(limits.sync_slip_rad_s)
        self._sync_dwell = float(limits.sync_dwell_s)
        self._launch_slip = float(limits.launch_lockup_slip_rad_s)
        self._t_zero = float(limits.torque_zero_Nm)
        self._power_on_min = float(limits.power_on_min_torque_Nm)
        self._launch_gear = int(limits.launch_gear)
        self._max_gear = int(limits.max_gear)

        # per-phase preallocated row lists (bound methods created once, here)
        self._guards: list[list] = [[] for _ in range(_N_PHASES)]
        self._targets: list[list[int]] = [[] for _ in range(_N_PHASES)]
        self._actions: list[list] = [[] for _ in range(_N_PHASES)]
        self._row_ids: list[list[int]] = [[] for _ in range(_N_PHASES)]
        for idx, (src, guard, dst, action) in enumerate(TRANSITIONS):
            g = getattr(self, "_g_" + guard, None)
            a = None if action == NO_ACTION else getattr(self, "_a_" + action, None)
            if g is None:
                raise ValueError(f"TRANSITIONS row {idx}: unknown guard {guard!r}")
            if a is None and action != NO_ACTION:
                raise ValueError(f"TRANSITIONS row {idx}: unknown action {action!r}")
            if guard.startswith("timeout") and not math.isfinite(self._limit_s[int(src)]):
                raise ValueError(f"TRANSITIONS row {idx}: timeout guard in untimed phase {src.name}")
            self._guards[int(src)].append(g)
            self._targets[int(src)].append(int(dst))
            self._actions[int(src)].append(a)
            self._row_ids[int(src)].append(idx)
        self._n_rows = [len(r) for r in self._guards]
        self._bind_roles()

        # state
        self._phase = _INIT
        self._t_entry = 0.0
        self._started = False
        self._gear = 0          # driving gear (see PhaseOutputs.gear)
        self._target = 0
        self._direction = 0
        self._oncoming = 0
        self._offgoing = 0
        self._released = False
        self._consumed_request = _R_NONE
        self._sync_since = -1.0
        self._synced = False
        self._pre1 = 0
        self._pre2 = 0
        self._entries = 0
        self._shifts = 0
        self._aborts = 0
        self._last_abort = 0
        self._t = 0.0
        self._limit_now = self._limit_s[_INIT]

    # ------------------------------------------------------------------ per tick
    @property
    def phase(self) -> int:
        return self._phase

    def step(self, inp: PhaseInputs, out: PhaseOutputs) -> None:
        """Advance one tick: derive slip/dwell, fire the first true row, write outputs."""
        t = inp.t_s
        self._t = t
        if not self._started:
            self._started = True
            self._t_entry = t
        # a consumed (level) request re-arms once the driver request changes
        if inp.driver_request != self._consumed_request:
            self._consumed_request = _R_NONE
        self._update_sync(inp)

        phase = self._phase
        self._limit_now = self._limit_s[phase]
        guards = self._guards[phase]
        n = self._n_rows[phase]
        fired = -1
        i = 0
        while i < n:
            if guards[i](inp):
                action = self._actions[phase][i]
                if action is not None:
                    action(inp)
                dst = self._targets[phase][i]
                fired = self._row_ids[phase][i]
                if dst != phase:
                    self._phase = dst
                    self._t_entry = t
                    self._entries += 1
                    self._sync_since = -1.0
                    self._synced = False
                break
            i += 1
        self._write(out, fired)

    def _update_sync(self, inp: PhaseInputs) -> None:
        """Synchronisation of the on-coming clutch: |w_ps - w_c| < threshold for the dwell."""
        on = self._oncoming
        if on == 0:
            self._sync_since = -1.0
            self._synced = False
            return
        slip = inp.w_ps - (inp.w_c1 if on == 1 else inp.w_c2)
        if -self._sync_slip < slip < self._sync_slip:
            if self._sync_since < 0.0:
                self._sync_since = inp.t_s
            self._synced = inp.t_s - self._sync_since >= self._sync_dwell
        else:
            self._sync_since = -1.0
            self._synced = False

    def _bind_roles(self) -> None:
        """Start-up: ROLES into flat lists indexed by 2 * phase + case index; every phase covered
        exactly once (one ``any`` row, or both rows of one case pair)."""
        n = 2 * _N_PHASES
        self._case_kind = [-1] * _N_PHASES
        self._role_ref = [-1] * n
        self._role_a = [_OPEN] * n
        self._role_b = [_OPEN] * n
        self._role_ps = [_PS_ZERO] * n
        self._role_gear = [False] * n
        for idx, (phase, case, ref, r_a, r_b, ps, shows_gear) in enumerate(ROLES):
            if case not in _CASES:
                raise ValueError(f"ROLES row {idx}: unknown case {case!r}")
            if ref not in _REFS:
                raise ValueError(f"ROLES row {idx}: unknown reference {ref!r}")
            if not (isinstance(r_a, ClutchRole) and isinstance(r_b, ClutchRole) and isinstance(ps, PsRole)):
                raise ValueError(f"ROLES row {idx}: roles must be ClutchRole, ClutchRole, PsRole")
            kind, k = _CASES[case]
            p = int(phase)
            if self._case_kind[p] not in (-1, kind):
                raise ValueError(f"ROLES row {idx}: {phase.name} mixes cases of different kinds")
            self._case_kind[p] = kind
            j = 2 * p + k
            if self._role_ref[j] != -1:
                raise ValueError(f"ROLES row {idx}: {phase.name} case {case!r} given twice")
            self._role_ref[j] = _REFS[ref]
            self._role_a[j] = int(r_a)
            self._role_b[j] = int(r_b)
            self._role_ps[j] = int(ps)
            self._role_gear[j] = bool(shows_gear)
        for p in range(_N_PHASES):
            kind = self._case_kind[p]
            if kind == -1:
                raise ValueError(f"ROLES: no row for phase {Phase(p).name}")
            if self._role_ref[2 * p] == -1 or (kind != _CASE_ANY and self._role_ref[2 * p + 1] == -1):
                raise ValueError(f"ROLES: phase {Phase(p).name} lacks one case of its pair")

    def _write(self, out: PhaseOutputs, fired: int) -> None:
        phase = self._phase
        on = self._oncoming
        off = self._offgoing
        gear = self._gear
        # the roles of this phase and case (ROLES, bound in _bind_roles)
        j = phase + phase
        kind = self._case_kind[phase]
        if kind == _CASE_RELEASE:
            if self._released:
                j += 1
        elif kind == _CASE_DIRECTION:
            if self._direction <= 0:
                j += 1
        ref = self._role_ref[j]
        if ref == _REF_NONE:
            r1 = self._role_a[j]
            r2 = self._role_b[j]
        else:
            if ref == _REF_GEAR:
                c = shaft_of_gear(gear)
            elif ref == _REF_ONCOMING:
                c = on
            else:
                c = off
            if c == 1:
                r1 = self._role_a[j]
                r2 = self._role_b[j]
            else:
                r2 = self._role_a[j]
                r1 = self._role_b[j]
        ps = self._role_ps[j]
        if not self._role_gear[j]:
            gear = 0
        out.phase = phase
        out.gear = gear
        out.target_gear = self._target if self._direction != 0 else gear
        out.oncoming = on
        out.offgoing = off
        out.clutch1_role = r1
        out.clutch2_role = r2
        out.ps_role = ps
        out.phase_time_s = self._t - self._t_entry
        out.phase_entry_count = self._entries
        out.shift_count = self._shifts
        out.abort_count = self._aborts
        out.last_abort_reason = self._last_abort
        out.preselect_shaft1 = self._pre1
        out.preselect_shaft2 = self._pre2
        out.shift_direction = self._direction
        out.last_transition_row = fired

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _shaft_reports(inp: PhaseInputs, gear: int) -> bool:
        """True when the shaft of ``gear`` (odd: 1, even: 2) reports ``gear`` engaged."""
        if gear <= 0:
            return False
        if gear & 1:
            return inp.shaft1_engaged_gear == gear
        return inp.shaft2_engaged_gear == gear

    def _clutch_open(self, inp: PhaseInputs, clutch: int) -> bool:
        return inp.clutch1_open if clutch == 1 else inp.clutch2_open

    def _shift_target(self, inp: PhaseInputs, step: int) -> int:
        """Requested target gear: the explicit TargetGear or, if 0, the neighbouring gear."""
        tg = inp.target_gear
        if tg == 0:
            tg = self._gear + step
        return tg

    def _set_preselect(self, shaft: int, gear: int) -> None:
        if shaft == 1:
            self._pre1 = gear
        else:
            self._pre2 = gear

    def _clear_shift(self) -> None:
        self._target = 0
        self._direction = 0
        self._oncoming = 0
        self._offgoing = 0
        self._released = False

    def _abort(self, reason: int) -> None:
        self._aborts += 1
        self._last_abort = reason

    def _to_fault(self, reason: int) -> None:
        self._abort(reason)
        self._clear_shift()
        self._gear = 0

    # ------------------------------------------------------------------ guards
    def _g_fault_present(self, inp: PhaseInputs) -> bool:
        return inp.fault_code != 0

    def _g_inputs_invalid(self, inp: PhaseInputs) -> bool:
        return not inp.inputs_valid

    def _g_inputs_valid(self, inp: PhaseInputs) -> bool:
        return bool(inp.inputs_valid)

    def _g_timeout(self, inp: PhaseInputs) -> bool:
        return self._t - self._t_entry >= self._limit_now

    def _g_timeout_offgoing_held(self, inp: PhaseInputs) -> bool:
        return (not self._released) and self._t - self._t_entry >= self._limit_now

    def _g_timeout_offgoing_released(self, inp: PhaseInputs) -> bool:
        return self._released and self._t - self._t_entry >= self._limit_now

    def _g_driving_gear_lost(self, inp: PhaseInputs) -> bool:
        return not self._shaft_reports(inp, self._gear)

    def _g_launch_requested(self, inp: PhaseInputs) -> bool:
        return (inp.driver_request == _R_LAUNCH and self._consumed_request != _R_LAUNCH
                and self._shaft_reports(inp, self._launch_gear))

    def _g_launch_experiment_started(self, inp: PhaseInputs) -> bool:
        x = inp.experiment_id
        return (bool(inp.experiment_running) and (x == _X_FWD or x == _X_BWD)
                and self._shaft_reports(inp, self._launch_gear))

    def _g_experiment_finished(self, inp: PhaseInputs) -> bool:
        x = inp.experiment_id
        return not (inp.experiment_running and (x == _X_FWD or x == _X_BWD))

    def _g_neutral_requested(self, inp: PhaseInputs) -> bool:
        return inp.driver_request == _R_NEUTRAL

    def _g_launch_slip_closed(self, inp: PhaseInputs) -> bool:
        w_c = inp.w_c1 if shaft_of_gear(self._gear) == 1 else inp.w_c2
        slip = inp.w_ps - w_c
        return -self._launch_slip < slip < self._launch_slip

    def _g_upshift_requested(self, inp: PhaseInputs) -> bool:
        if inp.driver_request != _R_UPSHIFT or self._consumed_request == _R_UPSHIFT:
            return False
        tg = self._shift_target(inp, 1)
        return tg == self._gear + 1 and tg <= self._max_gear

    def _g_downshift_requested(self, inp: PhaseInputs) -> bool:
        if inp.driver_request != _R_DOWNSHIFT or self._consumed_request == _R_DOWNSHIFT:
            return False
        tg = self._shift_target(inp, -1)
        return tg == self._gear - 1 and tg >= 1 and inp.driver_torque_Nm >= self._power_on_min

    def _g_upshift_target_engaged(self, inp: PhaseInputs) -> bool:
        return self._direction > 0 and self._shaft_reports(inp, self._target)

    def _g_downshift_target_engaged(self, inp: PhaseInputs) -> bool:
        return self._direction < 0 and self._shaft_reports(inp, self._target)

    def _g_target_lost_before_release(self, inp: PhaseInputs) -> bool:
        return (not self._released) and not self._shaft_reports(inp, self._target)

    def _g_offgoing_torque_zero(self, inp: PhaseInputs) -> bool:
        if self._released:
            return False
        T_off = inp.T_c1_est if self._offgoing == 1 else inp.T_c2_est
        return T_off <= self._t_zero

    def _g_upshift_offgoing_open(self, inp: PhaseInputs) -> bool:
        return self._direction > 0 and self._released and self._clutch_open(inp, self._offgoing)

    def _g_downshift_offgoing_open(self, inp: PhaseInputs) -> bool:
        return self._direction < 0 and self._released and self._clutch_open(inp, self._offgoing)

    def _g_upshift_synchronized(self, inp: PhaseInputs) -> bool:
        return self._direction > 0 and self._synced

    def _g_downshift_synchronized(self, inp: PhaseInputs) -> bool:
        return self._direction < 0 and self._synced

    def _g_lockup_confirmed(self, inp: PhaseInputs) -> bool:
        return self._synced and self._shaft_reports(inp, self._gear)

    def _g_recovery_permitted(self, inp: PhaseInputs) -> bool:
        # edge-triggered like every other request: a RESET_FAULT still held from the last
        # recovery must not clear a later FAULT_SAFE by itself (no re-engagement without a new
        # driver action); _consumed_request falls back to NONE when the request changes
        return (inp.fault_code == 0 and bool(inp.inputs_valid) and bool(inp.clutch1_open)
                and bool(inp.clutch2_open) and inp.driver_request == _R_RESET
                and self._consumed_request != _R_RESET)

    # ------------------------------------------------------------------ actions
    def _a_enter_fault_code(self, inp: PhaseInputs) -> None:
        self._to_fault(AbortReason.FAULT_CODE.value)

    def _a_enter_fault_inputs(self, inp: PhaseInputs) -> None:
        self._to_fault(AbortReason.INPUTS_INVALID.value)

    def _a_enter_fault_gear_lost(self, inp: PhaseInputs) -> None:
        self._to_fault(AbortReason.GEAR_LOST.value)

    def _a_abort_init_timeout(self, inp: PhaseInputs) -> None:
        self._to_fault(AbortReason.INIT_TIMEOUT.value)

    def _a_abort_inertia_timeout(self, inp: PhaseInputs) -> None:
        self._to_fault(AbortReason.INERTIA_PHASE_TIMEOUT.value)

    def _a_abort_lockup_timeout(self, inp: PhaseInputs) -> None:
        self._to_fault(AbortReason.LOCKUP_TIMEOUT.value)

    def _a_abort_torque_phase_released(self, inp: PhaseInputs) -> None:
        self._to_fault(AbortReason.TORQUE_PHASE_TIMEOUT_RELEASED.value)

    def _a_enter_neutral(self, inp: PhaseInputs) -> None:
        """Both clutches open; the launch gear stays/gets preselected on its shaft."""
        self._clear_shift()
        self._gear = 0
        self._set_preselect(shaft_of_gear(self._launch_gear), self._launch_gear)

    def _a_recover(self, inp: PhaseInputs) -> None:
        self._consumed_request = _R_RESET
        self._a_enter_neutral(inp)

    def _a_abort_launch_timeout(self, inp: PhaseInputs) -> None:
        self._abort(AbortReason.LAUNCH_TIMEOUT.value)
        self._a_enter_neutral(inp)

    def _a_abort_experiment_timeout(self, inp: PhaseInputs) -> None:
        self._abort(AbortReason.EXPERIMENT_TIMEOUT.value)
        self._a_enter_neutral(inp)

    def _a_start_launch(self, inp: PhaseInputs) -> None:
        self._consumed_request = _R_LAUNCH
        self._clear_shift()
        self._gear = self._launch_gear
        self._oncoming = shaft_of_gear(self._launch_gear)

    def _a_start_experiment(self, inp: PhaseInputs) -> None:
        self._clear_shift()
        self._gear = self._launch_gear

    def _start_shift(self, inp: PhaseInputs, direction: int, request: int) -> None:
        self._consumed_request = request
        self._direction = direction
        self._target = self._gear + direction
        self._offgoing = shaft_of_gear(self._gear)
        self._oncoming = shaft_of_gear(self._target)
        self._released = False
        self._set_preselect(self._oncoming, self._target)

    def _a_start_upshift(self, inp: PhaseInputs) -> None:
        self._start_shift(inp, 1, _R_UPSHIFT)

    def _a_start_downshift(self, inp: PhaseInputs) -> None:
        self._start_shift(inp, -1, _R_DOWNSHIFT)

    def _a_abort_preselect_timeout(self, inp: PhaseInputs) -> None:
        """Withdraw the preselect (idle shaft to neutral) and stay in the old gear."""
        self._abort(AbortReason.PRESELECT_TIMEOUT.value)
        self._set_preselect(self._oncoming, 0)
        self._clear_shift()

    def _a_abort_torque_phase_timeout(self, inp: PhaseInputs) -> None:
        """On-coming opened, off-going (never released) holds the old gear again."""
        self._abort(AbortReason.TORQUE_PHASE_TIMEOUT.value)
        self._clear_shift()

    def _a_abort_target_gear_lost(self, inp: PhaseInputs) -> None:
        self._abort(AbortReason.TARGET_GEAR_LOST.value)
        self._clear_shift()

    def _a_release_offgoing(self, inp: PhaseInputs) -> None:
        """Section 3.2: off-going torque crossed zero -> open-loop release; drive moves to target."""
        self._released = True
        self._gear = self._target

    def _a_complete_engagement(self, inp: PhaseInputs) -> None:
        if self._direction != 0:
            self._shifts += 1
        self._clear_shift()
