"""Scripted tests of the shift phase state machine (firmware_py/phases.py).

Each test drives the machine tick by tick (0.5 ms) through a sequence a bench would produce
and checks phases, clutch/PS roles, gear consistency, timing of timeouts and the safe state.
"""

from __future__ import annotations

import gc
import math
import re
import sys
from pathlib import Path

import pytest

from build_aware import refused
from firmware_py.phases import (
    CAPACITY_ROLES,
    TIMED_PHASES,
    TRANSITIONS,
    AbortReason,
    ClutchRole,
    DriverRequest,
    ExperimentId,
    Phase,
    PhaseInputs,
    PhaseLimits,
    PhaseMachine,
    PhaseOutputs,
    PsRole,
    shaft_of_gear,
)

DT = 0.0005  # firmware tick, s
W_C1 = 50.0  # clutch shaft 1 speed at the bench's test vehicle speed, rad/s (gear 1)
W_C2 = 30.0  # clutch shaft 2 speed at the same vehicle speed, rad/s (gear 2: lower ratio)
DOC = Path(__file__).resolve().parents[1] / "docs" / "phase_machine.md"


class Rig:
    """Machine + preallocated inputs/outputs + a tick clock."""

    def __init__(self, limits: PhaseLimits | None = None) -> None:
        self.lim = limits or PhaseLimits()
        self.m = PhaseMachine(self.lim)
        self.i = PhaseInputs()
        self.o = PhaseOutputs()
        self.n = 0
        i = self.i
        i.inputs_valid = True
        i.shaft1_engaged_gear = 1
        i.w_ps = 80.0
        i.w_c1 = W_C1
        i.w_c2 = W_C2
        i.driver_torque_Nm = 20.0

    @property
    def t(self) -> float:
        return self.n * DT

    def tick(self, n: int = 1) -> PhaseOutputs:
        for _ in range(n):
            self.n += 1
            self.i.t_s = self.n * DT
            self.m.step(self.i, self.o)
        return self.o

    def until(self, phase: int, max_s: float) -> float:
        """Tick until the output phase equals ``phase``; return the time it took."""
        t0 = self.t
        for _ in range(int(round(max_s / DT)) + 2):
            if self.tick().phase == phase:
                return self.t - t0
        raise AssertionError(f"phase {Phase(phase).name} not reached within {max_s} s "
                             f"(stuck in {Phase(self.o.phase).name})")

    def stays(self, phase: int, dur_s: float) -> None:
        for _ in range(int(round(dur_s / DT))):
            assert self.tick().phase == phase, Phase(self.o.phase).name


# ---------------------------------------------------------------- scripted stages
def to_neutral(r: Rig) -> Rig:
    r.tick()
    assert r.o.phase == Phase.NEUTRAL
    return r


def to_launch(r: Rig) -> Rig:
    to_neutral(r)
    r.i.driver_request = DriverRequest.LAUNCH
    r.i.w_ps = 80.0
    r.tick()
    assert r.o.phase == Phase.LAUNCH
    r.i.clutch1_open = False
    return r


def to_engaged1(r: Rig) -> Rig:
    to_launch(r)
    r.i.w_ps = W_C1 + 1.0
    r.until(Phase.ENGAGED, 0.1)
    r.i.driver_request = DriverRequest.NONE
    r.i.w_ps = W_C1
    r.i.T_c1_est = 20.0
    assert r.o.gear == 1
    return r


def to_preselect_up(r: Rig) -> Rig:
    to_engaged1(r)
    r.i.driver_request = DriverRequest.UPSHIFT
    r.i.target_gear = 2
    r.tick()
    assert r.o.phase == Phase.PRESELECT
    return r


def to_torque_phase_up(r: Rig) -> Rig:
    to_preselect_up(r)
    r.i.shaft2_engaged_gear = 2
    r.tick()
    assert r.o.phase == Phase.TORQUE_PHASE
    r.i.clutch2_open = False
    return r


def to_inertia_phase_up(r: Rig) -> Rig:
    to_torque_phase_up(r)
    r.i.T_c1_est = 0.0
    r.i.T_c2_est = 20.0
    r.tick()
    r.i.clutch1_open = True
    r.tick()
    assert r.o.phase == Phase.INERTIA_PHASE
    return r


def to_lockup_up(r: Rig) -> Rig:
    to_inertia_phase_up(r)
    r.i.w_ps = W_C2 + 0.5
    r.until(Phase.LOCKUP, 0.1)
    return r


def to_engaged2(r: Rig) -> Rig:
    to_lockup_up(r)
    r.until(Phase.ENGAGED, 0.1)
    r.i.driver_request = DriverRequest.NONE
    r.i.target_gear = 0
    r.i.w_ps = W_C2
    assert r.o.gear == 2
    return r


def to_inertia_phase_down(r: Rig) -> Rig:
    to_engaged2(r)
    r.i.driver_request = DriverRequest.DOWNSHIFT
    r.i.target_gear = 1
    r.tick()
    assert r.o.phase == Phase.PRESELECT
    r.tick()  # gear 1 still engaged on shaft 1
    assert r.o.phase == Phase.INERTIA_PHASE
    return r


def to_torque_phase_down(r: Rig) -> Rig:
    to_inertia_phase_down(r)
    r.i.w_ps = W_C1 - 0.5
    r.until(Phase.TORQUE_PHASE, 0.1)
    r.i.clutch1_open = False
    return r


def to_lockup_down(r: Rig) -> Rig:
    to_torque_phase_down(r)
    r.i.T_c2_est = 0.2
    r.tick()
    r.i.clutch2_open = True
    r.tick()
    assert r.o.phase == Phase.LOCKUP
    return r


def to_experiment(r: Rig) -> Rig:
    to_neutral(r)
    r.i.experiment_id = ExperimentId.LAUNCH_FORWARD
    r.i.experiment_running = True
    r.tick()
    assert r.o.phase == Phase.EXPERIMENT
    return r


def to_fault(r: Rig) -> Rig:
    to_engaged1(r)
    r.i.fault_code = 3
    r.tick()
    assert r.o.phase == Phase.FAULT_SAFE
    return r


def roles(o: PhaseOutputs) -> tuple[ClutchRole, ClutchRole, PsRole]:
    return ClutchRole(o.clutch1_role), ClutchRole(o.clutch2_role), PsRole(o.ps_role)


# ---------------------------------------------------------------- sequences
def test_init_waits_for_valid_inputs_then_neutral_with_launch_gear_preselected():
    """INIT keeps both clutches open and PS at zero until every control frame is valid, then
    NEUTRAL preselects gear 1 on shaft 1 (TCU_GEAR_CMD) with the clutches still open."""
    r = Rig()
    r.i.inputs_valid = False
    r.stays(Phase.INIT, 1.0)
    assert roles(r.o) == (ClutchRole.OPEN, ClutchRole.OPEN, PsRole.ZERO)
    r.i.inputs_valid = True
    r.tick()
    assert r.o.phase == Phase.NEUTRAL
    assert (r.o.preselect_shaft1, r.o.preselect_shaft2, r.o.gear) == (1, 0, 0)
    assert roles(r.o) == (ClutchRole.OPEN, ClutchRole.OPEN, PsRole.ZERO)


def test_launch_locks_up_at_launch_slip_and_engages_first_after_sync_dwell():
    """LAUNCH slips clutch 1 under driver demand; LOCKUP starts when |w_ps - w_c1| < 3 rad/s;
    ENGAGED(1) follows only after the slip stayed below 2 rad/s for 20 ms."""
    r = to_launch(Rig())
    assert roles(r.o) == (ClutchRole.SLIP_LAUNCH, ClutchRole.OPEN, PsRole.DRIVER_DEMAND)
    assert r.o.gear == 1
    r.i.w_ps = W_C1 + 3.2  # slip 3.2 rad/s: still launching
    r.stays(Phase.LAUNCH, 0.05)
    r.i.w_ps = W_C1 + 2.5  # below the launch threshold, above sync
    r.tick()
    assert r.o.phase == Phase.LOCKUP
    assert roles(r.o) == (ClutchRole.HOLD, ClutchRole.OPEN, PsRole.DRIVER_DEMAND)
    r.stays(Phase.LOCKUP, 0.05)  # slip 2.5 is not synchronised
    r.i.w_ps = W_C1 + 1.0
    t_sync = r.t + DT
    dt = r.until(Phase.ENGAGED, 0.1)
    assert 0.020 <= r.t - t_sync + DT <= 0.020 + 2 * DT, dt
    assert r.o.gear == 1 and r.o.shift_count == 0
    assert roles(r.o) == (ClutchRole.HOLD, ClutchRole.OPEN, PsRole.DRIVER_DEMAND)


def test_upshift_sequence_releases_offgoing_only_at_zero_crossing():
    """Up-shift 1->2: PRESELECT commands gear 2 on shaft 2 and waits for it; TORQUE_PHASE ramps
    clutch 2 up and clutch 1 down; clutch 1 switches to RELEASE_OPEN_LOOP only once its estimated
    torque is <= 0.5 Nm (section 3.2); INERTIA_PHASE (H-inf) only once clutch 1 is confirmed
    open; LOCKUP at sync; ENGAGED(2) with shift_count 1."""
    r = to_engaged1(Rig())
    r.i.driver_request = DriverRequest.UPSHIFT
    r.i.target_gear = 2
    r.tick()
    assert r.o.phase == Phase.PRESELECT
    assert r.o.preselect_shaft2 == 2 and r.o.preselect_shaft1 == 1
    assert (r.o.oncoming, r.o.offgoing, r.o.gear, r.o.target_gear) == (2, 1, 1, 2)
    assert roles(r.o) == (ClutchRole.HOLD, ClutchRole.OPEN, PsRole.DRIVER_DEMAND)
    r.stays(Phase.PRESELECT, 0.1)  # shaft 2 has not engaged yet
    r.i.shaft2_engaged_gear = 2
    r.tick()
    assert r.o.phase == Phase.TORQUE_PHASE
    assert roles(r.o) == (ClutchRole.TORQUE_RAMP_DOWN, ClutchRole.TORQUE_RAMP_UP,
                          PsRole.DRIVER_DEMAND)
    r.i.clutch2_open = False
    for T in (15.0, 5.0, 0.6):
        r.i.T_c1_est = T
        r.tick()
        assert r.o.clutch1_role == ClutchRole.TORQUE_RAMP_DOWN and r.o.gear == 1, T
    r.i.T_c1_est = 0.4
    r.tick()
    assert r.o.phase == Phase.TORQUE_PHASE
    assert r.o.clutch1_role == ClutchRole.RELEASE_OPEN_LOOP
    assert r.o.gear == 2  # the drive now goes through gear 2
    r.i.T_c1_est = 3.0  # a later positive estimate must not re-engage the off-going clutch
    r.stays(Phase.TORQUE_PHASE, 0.05)
    assert r.o.clutch1_role == ClutchRole.RELEASE_OPEN_LOOP
    r.i.clutch1_open = True
    r.tick()
    assert r.o.phase == Phase.INERTIA_PHASE
    assert roles(r.o) == (ClutchRole.OPEN, ClutchRole.INERTIA_CONTROL, PsRole.HINF)
    r.i.w_ps = W_C2 + 2.5
    r.stays(Phase.INERTIA_PHASE, 0.05)
    r.i.w_ps = W_C2 + 1.0
    r.until(Phase.LOCKUP, 0.03)
    assert roles(r.o) == (ClutchRole.OPEN, ClutchRole.HOLD, PsRole.DRIVER_DEMAND)
    r.until(Phase.ENGAGED, 0.03)
    assert (r.o.gear, r.o.shift_count, r.o.abort_count) == (2, 1, 0)
    assert roles(r.o) == (ClutchRole.OPEN, ClutchRole.HOLD, PsRole.DRIVER_DEMAND)


def test_power_on_downshift_sequence():
    """Power-on down-shift 2->1: INERTIA_PHASE first (clutch 2 SLIP_HOLD, clutch 1 OPEN, PS under
    H-inf raising w_ps), TORQUE_PHASE when w_ps reaches the gear-1 shaft speed, clutch 2 released
    at its zero crossing, LOCKUP on clutch 1 after clutch 2 is open, then ENGAGED(1)."""
    r = to_engaged2(Rig())
    r.i.clutch2_open = False
    r.i.driver_request = DriverRequest.DOWNSHIFT
    r.i.target_gear = 1
    r.i.shaft1_engaged_gear = 0  # idle shaft in neutral: the preselect must be awaited
    r.tick()
    assert r.o.phase == Phase.PRESELECT and r.o.preselect_shaft1 == 1
    assert roles(r.o) == (ClutchRole.OPEN, ClutchRole.HOLD, PsRole.DRIVER_DEMAND)
    r.i.shaft1_engaged_gear = 1
    r.tick()
    assert r.o.phase == Phase.INERTIA_PHASE
    assert roles(r.o) == (ClutchRole.OPEN, ClutchRole.SLIP_HOLD, PsRole.HINF)
    assert (r.o.oncoming, r.o.offgoing, r.o.gear) == (1, 2, 2)
    r.i.w_ps = 40.0  # halfway between shaft 2 (30) and shaft 1 (50)
    r.stays(Phase.INERTIA_PHASE, 0.1)
    r.i.w_ps = W_C1 - 1.5
    r.until(Phase.TORQUE_PHASE, 0.03)
    assert roles(r.o) == (ClutchRole.TORQUE_RAMP_UP, ClutchRole.TORQUE_RAMP_DOWN,
                          PsRole.DRIVER_DEMAND)
    r.i.clutch1_open = False
    r.i.T_c2_est = 0.3
    r.tick()
    assert r.o.clutch2_role == ClutchRole.RELEASE_OPEN_LOOP and r.o.gear == 1
    r.stays(Phase.TORQUE_PHASE, 0.02)  # clutch 2 not yet confirmed open
    r.i.clutch2_open = True
    r.tick()
    assert r.o.phase == Phase.LOCKUP
    assert roles(r.o) == (ClutchRole.HOLD, ClutchRole.OPEN, PsRole.DRIVER_DEMAND)
    r.until(Phase.ENGAGED, 0.05)
    assert (r.o.gear, r.o.shift_count) == (1, 2)


def test_power_off_downshift_and_out_of_range_shifts_are_refused():
    """A down-shift with negative driver torque (power-off) is not a sequence this machine
    implements, an up-shift beyond max_gear and a jump of two gears are refused: ENGAGED stays."""
    r = to_engaged2(Rig())
    r.i.driver_torque_Nm = -5.0
    r.i.driver_request = DriverRequest.DOWNSHIFT
    r.stays(Phase.ENGAGED, 0.01)
    r.i.driver_request = DriverRequest.UPSHIFT  # gear 3 does not exist on the bench
    r.i.target_gear = 3
    r.stays(Phase.ENGAGED, 0.01)
    r = to_engaged1(Rig())
    r.i.driver_request = DriverRequest.UPSHIFT
    r.i.target_gear = 3  # 1 -> 3 skips a gear (and 3 is on the same shaft)
    r.stays(Phase.ENGAGED, 0.01)
    assert r.o.gear == 1


def test_held_shift_request_starts_only_one_shift():
    """The request signal is a level: after a shift aborts, the still-held UPSHIFT does not
    start another shift; releasing the request and asking again does."""
    r = to_preselect_up(Rig())
    r.until(Phase.ENGAGED, 0.6)  # preselect timeout, shaft 2 never engages
    r.stays(Phase.ENGAGED, 0.1)
    r.i.driver_request = DriverRequest.NONE
    r.tick()
    r.i.driver_request = DriverRequest.UPSHIFT
    r.tick()
    assert r.o.phase == Phase.PRESELECT


def test_experiment_phase_only_for_launch_experiments():
    """LAUNCH_FORWARD/BACKWARD run in EXPERIMENT (clutch 1 under experiment control, PS speed
    controlled) and return to NEUTRAL when stopped; UPSHIFT_VALIDATION, TIEUP and DEMO do not."""
    for xid in (ExperimentId.LAUNCH_FORWARD, ExperimentId.LAUNCH_BACKWARD):
        r = to_neutral(Rig())
        r.i.experiment_id = xid
        r.i.experiment_running = True
        r.tick()
        assert r.o.phase == Phase.EXPERIMENT
        assert roles(r.o) == (ClutchRole.EXPERIMENT, ClutchRole.OPEN, PsRole.SPEED_CONTROL)
        assert r.o.gear == 1
        r.stays(Phase.EXPERIMENT, 0.2)
        r.i.experiment_running = False
        r.tick()
        assert r.o.phase == Phase.NEUTRAL
    for xid in (ExperimentId.UPSHIFT_VALIDATION, ExperimentId.TIEUP, ExperimentId.DEMO):
        r = to_neutral(Rig())
        r.i.experiment_id = xid
        r.i.experiment_running = True
        r.stays(Phase.NEUTRAL, 0.01)


def test_neutral_request_opens_both_clutches():
    """Request NEUTRAL in ENGAGED (and during LAUNCH) opens both clutches with PS torque zero."""
    for stage in (to_engaged1, to_launch, to_engaged2):
        r = stage(Rig())
        r.i.driver_request = DriverRequest.NEUTRAL
        r.tick()
        assert r.o.phase == Phase.NEUTRAL, stage.__name__
        assert roles(r.o) == (ClutchRole.OPEN, ClutchRole.OPEN, PsRole.ZERO)
        assert r.o.gear == 0


# ---------------------------------------------------------------- timeouts
def _exit_time(r: Rig, phase: int) -> float:
    """Time spent in ``phase`` from its entry tick until the tick that left it."""
    assert r.o.phase == phase
    t_entry = r.t - r.o.phase_time_s
    for _ in range(100000):
        r.tick()
        if r.o.phase != phase:
            return r.t - t_entry
    raise AssertionError("never left")


def test_preselect_timeout_withdraws_preselect_and_keeps_old_gear():
    """PRESELECT expires after 0.5 s when the idle shaft never engages: back to ENGAGED(1),
    shaft-2 command withdrawn to 0, reason PRESELECT_TIMEOUT counted."""
    r = to_preselect_up(Rig())
    dt = _exit_time(r, Phase.PRESELECT)
    assert 0.5 <= dt <= 0.5 + 1.5 * DT
    assert (r.o.phase, r.o.gear, r.o.preselect_shaft2) == (Phase.ENGAGED, 1, 0)
    assert r.o.last_abort_reason == AbortReason.PRESELECT_TIMEOUT and r.o.abort_count == 1
    assert roles(r.o) == (ClutchRole.HOLD, ClutchRole.OPEN, PsRole.DRIVER_DEMAND)


def test_torque_phase_timeout_before_release_returns_to_old_gear():
    """TORQUE_PHASE expires after 1.0 s with the off-going clutch never released (its torque
    stays positive): on-coming opened, ENGAGED(1) with clutch 1 holding."""
    r = to_torque_phase_up(Rig())
    dt = _exit_time(r, Phase.TORQUE_PHASE)
    assert 1.0 <= dt <= 1.0 + 1.5 * DT
    assert (r.o.phase, r.o.gear) == (Phase.ENGAGED, 1)
    assert roles(r.o) == (ClutchRole.HOLD, ClutchRole.OPEN, PsRole.DRIVER_DEMAND)
    assert r.o.last_abort_reason == AbortReason.TORQUE_PHASE_TIMEOUT


def test_torque_phase_timeout_after_release_goes_fault_safe():
    """Off-going released but never confirmed open: no consistent gear, so the TORQUE_PHASE
    timeout ends in FAULT_SAFE."""
    r = to_torque_phase_up(Rig())
    r.i.T_c1_est = 0.0
    r.tick()
    assert r.o.clutch1_role == ClutchRole.RELEASE_OPEN_LOOP
    dt = _exit_time(r, Phase.TORQUE_PHASE)
    assert 1.0 <= dt <= 1.0 + 1.5 * DT
    assert r.o.phase == Phase.FAULT_SAFE
    assert r.o.last_abort_reason == AbortReason.TORQUE_PHASE_TIMEOUT_RELEASED


@pytest.mark.parametrize(
    "stage, phase, limit_s, reason, after",
    [
        (to_inertia_phase_up, Phase.INERTIA_PHASE, 1.5, AbortReason.INERTIA_PHASE_TIMEOUT,
         Phase.FAULT_SAFE),
        (to_inertia_phase_down, Phase.INERTIA_PHASE, 1.5, AbortReason.INERTIA_PHASE_TIMEOUT,
         Phase.FAULT_SAFE),
        (to_launch, Phase.LAUNCH, 6.0, AbortReason.LAUNCH_TIMEOUT, Phase.NEUTRAL),
    ],
    ids=["inertia_up", "inertia_down", "launch"],
)
def test_phase_timeout_without_progress(stage, phase, limit_s, reason, after):
    """Inertia phase that never synchronises (w_ps held off the on-coming speed) and a launch
    whose slip never closes expire after their limits into the documented phase."""
    r = stage(Rig())
    r.i.w_ps = 120.0  # far from every shaft speed
    dt = _exit_time(r, phase)
    assert limit_s <= dt <= limit_s + 1.5 * DT
    assert r.o.phase == after and r.o.last_abort_reason == reason


def test_lockup_timeout_when_slip_breaks_away():
    """LOCKUP whose slip rises above the sync threshold (clutch cannot hold) expires after
    0.3 s into FAULT_SAFE."""
    r = to_lockup_up(Rig())
    r.i.w_ps = W_C2 + 5.0
    dt = _exit_time(r, Phase.LOCKUP)
    assert 0.3 <= dt <= 0.3 + 1.5 * DT
    assert (r.o.phase, r.o.last_abort_reason) == (Phase.FAULT_SAFE, AbortReason.LOCKUP_TIMEOUT)


def test_experiment_and_init_timeouts():
    """EXPERIMENT expires into NEUTRAL after experiment_s; INIT without valid inputs into
    FAULT_SAFE after init_s."""
    lim = PhaseLimits(experiment_s=0.2, init_s=0.1)
    r = to_experiment(Rig(lim))
    dt = _exit_time(r, Phase.EXPERIMENT)
    assert 0.2 <= dt <= 0.2 + 1.5 * DT
    assert (r.o.phase, r.o.last_abort_reason) == (Phase.NEUTRAL, AbortReason.EXPERIMENT_TIMEOUT)
    r = Rig(lim)
    r.i.inputs_valid = False
    r.until(Phase.FAULT_SAFE, 0.11)
    assert r.t >= 0.1 and r.o.last_abort_reason == AbortReason.INIT_TIMEOUT


def test_target_gear_lost_in_torque_phase_aborts_to_old_gear():
    """If the target gear drops out before the off-going clutch is released, the shift aborts
    back to ENGAGED(1) (clutch 1 still holds)."""
    r = to_torque_phase_up(Rig())
    r.i.shaft2_engaged_gear = 0
    r.tick()
    assert (r.o.phase, r.o.gear, r.o.last_abort_reason) == (
        Phase.ENGAGED, 1, AbortReason.TARGET_GEAR_LOST)


def test_driving_gear_lost_goes_fault_safe():
    """ENGAGED(n) only while the shaft of gear n reports n: a gear jumping out goes FAULT_SAFE."""
    r = to_engaged2(Rig())
    r.i.shaft2_engaged_gear = 0
    r.tick()
    assert (r.o.phase, r.o.gear, r.o.last_abort_reason) == (
        Phase.FAULT_SAFE, 0, AbortReason.GEAR_LOST)


# ---------------------------------------------------------------- faults and recovery
STAGES = {
    Phase.NEUTRAL: to_neutral,
    Phase.LAUNCH: to_launch,
    Phase.ENGAGED: to_engaged1,
    Phase.PRESELECT: to_preselect_up,
    Phase.TORQUE_PHASE: to_torque_phase_up,
    Phase.INERTIA_PHASE: to_inertia_phase_up,
    Phase.LOCKUP: to_lockup_up,
    Phase.EXPERIMENT: to_experiment,
}
EXTRA = {"ENGAGED2": to_engaged2, "INERTIA_DOWN": to_inertia_phase_down,
         "TORQUE_DOWN": to_torque_phase_down, "LOCKUP_DOWN": to_lockup_down}
ALL_STAGES = {p.name: f for p, f in STAGES.items()} | EXTRA


@pytest.mark.parametrize("cause", ["fault_code", "inputs_invalid"])
@pytest.mark.parametrize("stage", list(ALL_STAGES), ids=list(ALL_STAGES))
def test_fault_entry_from_every_phase(stage, cause):
    """A fault code or invalid inputs in any phase lead to FAULT_SAFE in the same tick: both
    clutches OPEN, PS torque ZERO, gear 0, abort reason recorded."""
    r = ALL_STAGES[stage](Rig())
    before = r.o.abort_count
    if cause == "fault_code":
        r.i.fault_code = 17
    else:
        r.i.inputs_valid = False
    r.tick()
    assert r.o.phase == Phase.FAULT_SAFE
    assert roles(r.o) == (ClutchRole.OPEN, ClutchRole.OPEN, PsRole.ZERO)
    assert r.o.gear == 0 and r.o.abort_count == before + 1
    want = AbortReason.FAULT_CODE if cause == "fault_code" else AbortReason.INPUTS_INVALID
    assert r.o.last_abort_reason == want


def test_fault_code_in_init_goes_fault_safe():
    """A fault code during start-up goes FAULT_SAFE even before inputs are valid."""
    r = Rig()
    r.i.inputs_valid = False
    r.i.fault_code = 2
    r.tick()
    assert r.o.phase == Phase.FAULT_SAFE


def _recovery_ready(r: Rig) -> None:
    r.i.fault_code = 0
    r.i.inputs_valid = True
    r.i.clutch1_open = True
    r.i.clutch2_open = True
    r.i.driver_request = DriverRequest.RESET_FAULT


def test_documented_recovery_goes_to_neutral():
    """fault_code 0, inputs valid, both clutches confirmed open and RESET_FAULT -> NEUTRAL."""
    r = to_fault(Rig())
    r.stays(Phase.FAULT_SAFE, 0.05)
    _recovery_ready(r)
    r.tick()
    assert r.o.phase == Phase.NEUTRAL
    assert roles(r.o) == (ClutchRole.OPEN, ClutchRole.OPEN, PsRole.ZERO)


@pytest.mark.parametrize("missing", ["fault_code", "inputs_valid", "clutch1_open", "clutch2_open",
                                     "request_none", "request_launch", "request_drive"])
def test_recovery_refused_when_a_condition_is_missing(missing):
    """Every recovery condition is necessary: with one missing, FAULT_SAFE holds for 0.5 s."""
    r = to_fault(Rig())
    _recovery_ready(r)
    if missing == "fault_code":
        r.i.fault_code = 1
    elif missing == "inputs_valid":
        r.i.inputs_valid = False
    elif missing == "clutch1_open":
        r.i.clutch1_open = False
    elif missing == "clutch2_open":
        r.i.clutch2_open = False
    elif missing == "request_none":
        r.i.driver_request = DriverRequest.NONE
    elif missing == "request_launch":
        r.i.driver_request = DriverRequest.LAUNCH
    else:
        r.i.driver_request = DriverRequest.DRIVE
    r.stays(Phase.FAULT_SAFE, 0.5)
    assert roles(r.o) == (ClutchRole.OPEN, ClutchRole.OPEN, PsRole.ZERO)


# ---------------------------------------------------------------- table and limits
def test_transition_table_structure():
    """Every non-safe phase checks fault and (except INIT) invalid inputs first; FAULT_SAFE has
    exactly one exit (the recovery, to NEUTRAL); every timed phase has a timeout row; the only
    internal row is the off-going release in the torque phase."""
    by_phase = {p: [row for row in TRANSITIONS if row[0] == p] for p in Phase}
    for p, rows in by_phase.items():
        assert rows, p.name
        if p == Phase.FAULT_SAFE:
            assert rows == [(Phase.FAULT_SAFE, "recovery_permitted", Phase.NEUTRAL, "recover")]
            continue
        assert rows[0][1] == "fault_present" and rows[0][2] == Phase.FAULT_SAFE, p.name
        if p != Phase.INIT:
            assert rows[1][1] == "inputs_invalid" and rows[1][2] == Phase.FAULT_SAFE, p.name
        has_timeout = any(g.startswith("timeout") for _, g, _, _ in rows)
        assert has_timeout == (p in TIMED_PHASES), p.name
    internal = [row for row in TRANSITIONS if row[0] == row[2]]
    assert internal == [(Phase.TORQUE_PHASE, "offgoing_torque_zero", Phase.TORQUE_PHASE,
                         "release_offgoing")]
    assert shaft_of_gear(1) == shaft_of_gear(3) == shaft_of_gear(5) == 1
    assert shaft_of_gear(2) == shaft_of_gear(4) == shaft_of_gear(6) == 2
    assert ClutchRole.OPEN not in CAPACITY_ROLES and ClutchRole.RELEASE_OPEN_LOOP not in CAPACITY_ROLES


def test_docs_table_matches_transition_table():
    """docs/phase_machine.md lists exactly the rows of TRANSITIONS, in order."""
    text = DOC.read_text(encoding="utf-8")
    rows = re.findall(r"^\|\s*(\d+)\s*\|\s*(\w+)\s*\|\s*`(\w+)`\s*\|\s*(\w+)\s*\|\s*`(\w+)`\s*\|",
                      text, flags=re.M)
    got = [(int(i), f, g, t, a) for i, f, g, t, a in rows]
    want = [(k, p.name, g, q.name, a) for k, (p, g, q, a) in enumerate(TRANSITIONS)]
    assert got == want


def test_dbc_value_tables_match_enums():
    """Phase and Request constants equal the DBC value tables of TCU_STATUS.Phase and
    BENCH_DRIVER_REQUEST.Request (and ExperimentId)."""
    cantools = pytest.importorskip("cantools")
    db = cantools.database.load_file(str(DOC.parents[1] / "dbc" / "brdct_bench.dbc"))
    for msg, sig, enum in (("TCU_STATUS", "Phase", Phase),
                           ("BENCH_DRIVER_REQUEST", "Request", DriverRequest),
                           ("BENCH_SCENARIO_CTRL", "ExperimentId", ExperimentId)):
        choices = db.get_message_by_name(msg).get_signal_by_name(sig).choices
        assert {int(k): str(v) for k, v in choices.items()} == {e.value: e.name for e in enum}


@pytest.mark.parametrize("field, value, match", [
    ("preselect_s", 0.0, "preselect_s"),
    ("lockup_s", -1.0, "lockup_s"),
    ("torque_phase_s", math.inf, "torque_phase_s"),
    ("sync_slip_rad_s", 0.0, "sync_slip_rad_s"),
    ("sync_dwell_s", 0.5, "sync_dwell_s"),
    ("launch_gear", 2, "launch_gear"),
    ("max_gear", 7, "max_gear"),
    ("torque_zero_Nm", "0.5", "torque_zero_Nm"),
])
def test_limits_validation_names_the_field(field, value, match):
    """Bad limits are rejected with an error naming the field (a compiled build's own type check
    may refuse the wrongly typed one first: tests/build_aware.py)."""
    with refused((ValueError, TypeError), match):
        PhaseLimits(**{field: value})


def test_general_gear_parity_for_six_speed():
    """With max_gear 6 an up-shift 3->4 pre-selects on shaft 2 and hands over clutch 1 -> 2;
    a down-shift 4->3 pre-selects on shaft 1 (odd/even shaft rule)."""
    r = Rig(PhaseLimits(max_gear=6))
    to_engaged1(r)
    m = r.m
    m._gear = 3  # jump the machine to ENGAGED(3) as if shifted there
    r.i.shaft1_engaged_gear = 3
    r.i.driver_request = DriverRequest.UPSHIFT
    r.i.target_gear = 0  # 0 = next gear
    r.tick()
    assert r.o.phase == Phase.PRESELECT and r.o.preselect_shaft2 == 4
    assert (r.o.oncoming, r.o.offgoing, r.o.target_gear) == (2, 1, 4)


# ---------------------------------------------------------------- allocation
class CoopBench:
    """Minimal cooperative bench for the allocation test: sensors follow the commands, speeds
    and torques move toward what each role asks for. Plain ints/floats only."""

    def __init__(self) -> None:
        self.last_phase = -1
        self.ticks_in = 0
        self.round = 0
        self.shifts0 = 0  # shift_count at the start of this round
        self.T1 = 0.0
        self.T2 = 0.0

    @staticmethod
    def _torque(role: int, T: float) -> float:
        if role == ClutchRole.TORQUE_RAMP_UP:
            return T + 0.1 if T < 20.0 else 20.0
        if role == ClutchRole.TORQUE_RAMP_DOWN:
            return T - 0.1
        if role == ClutchRole.OPEN or role == ClutchRole.RELEASE_OPEN_LOOP:
            return 0.0
        return 20.0

    def apply(self, i: PhaseInputs, o: PhaseOutputs) -> None:
        ph = o.phase
        if ph != self.last_phase:
            self.last_phase = ph
            self.ticks_in = 0
        else:
            self.ticks_in += 1
        k = self.ticks_in
        i.shaft1_engaged_gear = o.preselect_shaft1
        i.shaft2_engaged_gear = o.preselect_shaft2
        r1 = o.clutch1_role
        r2 = o.clutch2_role
        i.clutch1_open = r1 == ClutchRole.OPEN or r1 == ClutchRole.RELEASE_OPEN_LOOP
        i.clutch2_open = r2 == ClutchRole.OPEN or r2 == ClutchRole.RELEASE_OPEN_LOOP
        self.T1 = self._torque(r1, self.T1)
        self.T2 = self._torque(r2, self.T2)
        i.T_c1_est = self.T1
        i.T_c2_est = self.T2
        w_goal = i.w_ps
        if o.oncoming == 1:
            w_goal = W_C1
        elif o.oncoming == 2:
            w_goal = W_C2
        elif ph == Phase.ENGAGED:
            w_goal = W_C1 if o.gear == 1 else W_C2
        elif ph == Phase.NEUTRAL:
            w_goal = 80.0
        if ph == Phase.TORQUE_PHASE and o.shift_direction > 0:
            w_goal = i.w_ps  # up-shift torque phase: PS speed unchanged
        d = w_goal - i.w_ps
        i.w_ps = i.w_ps + (0.1 if d > 0.1 else (-0.1 if d < -0.1 else d))
        req = DriverRequest.NONE
        if ph == Phase.NEUTRAL:
            i.fault_code = 0
            if k >= 20:
                if self.round % 3 == 1:
                    i.experiment_id = ExperimentId.LAUNCH_FORWARD
                    i.experiment_running = True
                else:
                    req = DriverRequest.LAUNCH
        elif ph == Phase.EXPERIMENT:
            if k >= 100:
                i.experiment_running = False
                self.round += 1
        elif ph == Phase.ENGAGED and k >= 100:
            if o.gear == 1 and o.shift_count - self.shifts0 >= 2:
                req = DriverRequest.NEUTRAL
                self.round += 1
                self.shifts0 = o.shift_count
            elif o.gear == 1:
                req = DriverRequest.UPSHIFT
            else:
                req = DriverRequest.DOWNSHIFT
        elif ph == Phase.TORQUE_PHASE and self.round % 3 == 2 and k == 5:
            i.fault_code = 7
        elif ph == Phase.FAULT_SAFE and k >= 50:
            i.fault_code = 0
            req = DriverRequest.RESET_FAULT
            self.round += 1
            self.shifts0 = o.shift_count
        i.driver_request = req
        i.target_gear = 0


def test_step_is_allocation_free_through_every_phase():
    """>= 20,000 ticks cycling NEUTRAL, LAUNCH, LOCKUP, ENGAGED, PRESELECT, TORQUE_PHASE,
    INERTIA_PHASE (up and down), EXPERIMENT and FAULT_SAFE: sys.getallocatedblocks() does not
    grow and no garbage collection runs (gc.callbacks)."""
    r = Rig()
    bench = CoopBench()
    i, o, m = r.i, r.o, r.m
    visits = [0] * len(Phase)
    n_warm = 3000
    n_meas = 24000
    visits[o.phase] += 1  # fresh outputs report INIT
    for n in range(1, n_warm + 1):
        bench.apply(i, o)
        i.t_s = n * DT
        m.step(i, o)
        visits[o.phase] += 1
    assert visits[Phase.INIT] >= 1
    for p in range(len(visits)):
        visits[p] = 0
    gc_events = []
    cb = lambda phase, info: gc_events.append(phase)  # noqa: E731
    gc.collect()
    gc.callbacks.append(cb)
    try:
        n = n_warm + 1
        n_end = n_warm + n_meas
        blocks0 = sys.getallocatedblocks()
        while n <= n_end:
            bench.apply(i, o)
            i.t_s = n * DT
            m.step(i, o)
            visits[o.phase] += 1
            n += 1
        blocks1 = sys.getallocatedblocks()
    finally:
        gc.callbacks.remove(cb)
    seen = {Phase(p).name for p in range(len(visits)) if visits[p]}
    assert seen == {p.name for p in Phase if p != Phase.INIT}, seen
    assert o.shift_count >= 4 and o.abort_count >= 1
    assert gc_events == []
    # live objects swapped in place (10 visit counters > 256, the latest floats and counters)
    # account for a few blocks; any per-tick allocation kept alive would show >= n_meas blocks
    assert blocks1 - blocks0 < 32, (blocks0, blocks1)


def test_zero_crossing_in_the_expiry_tick_does_not_extend_the_torque_phase():
    """Regression (found by the property test): if the off-going torque crosses zero in the very
    tick the torque phase reaches its limit, the phase is aborted (ENGAGED(old), off-going never
    released) instead of releasing and outliving its limit by a tick."""
    r = to_torque_phase_up(Rig())
    t_entry = r.t
    while r.t + DT - t_entry < 1.0 - 1e-12:
        r.tick()
    assert r.o.phase == Phase.TORQUE_PHASE and r.o.clutch1_role == ClutchRole.TORQUE_RAMP_DOWN
    r.i.T_c1_est = 0.0
    r.tick()
    assert (r.o.phase, r.o.gear, r.o.last_abort_reason) == (
        Phase.ENGAGED, 1, AbortReason.TORQUE_PHASE_TIMEOUT)
    assert r.o.phase_time_s == 0.0
