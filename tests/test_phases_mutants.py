"""Shift phase machine (firmware_py/phases.py): behaviours the mutation run (scripts/mutation.sh,
docs/faults.md "Mutation results") found unchecked by tests/test_phases.py -- the fresh
outputs and the INIT state, exact phase time limits, held requests, the six-speed down-shift's
shaft bookkeeping, the per-tick diagnostics (entry count, transition row, abort count) and the
start-up validation of PhaseLimits / TRANSITIONS / ROLES. The bench-like rig and the scripted
stages are tests/test_phases.py's."""
from __future__ import annotations

import pytest

import firmware_py.phases as ph
from build_aware import COMPILED, attribute_names, refused
from firmware_py.phases import (
    TRANSITIONS,
    AbortReason,
    ClutchRole,
    DriverRequest,
    Phase,
    PhaseInputs,
    PhaseLimits,
    PhaseMachine,
    PhaseOutputs,
    PsRole,
    shaft_of_gear,
)
from test_phases import (W_C1, W_C2, Rig, roles, to_engaged1, to_engaged2, to_launch,
                         to_neutral, to_preselect_up, to_torque_phase_up)


class CoarseRig(Rig):
    """Rig with a tick of 1/8 s: every time and every phase limit used here is exact in binary,
    so 'phase time == limit' happens on a known tick."""

    def __init__(self, dt: float = 0.125, limits: PhaseLimits | None = None) -> None:
        super().__init__(limits)
        self.dt = dt

    @property
    def t(self) -> float:
        return self.n * self.dt

    def tick(self, n: int = 1) -> PhaseOutputs:
        for _ in range(n):
            self.n += 1
            self.i.t_s = self.n * self.dt
            self.m.step(self.i, self.o)
        return self.o


# ---------------------------------------------------------------- fresh state
def test_fresh_outputs_are_the_safe_init_state():
    """PhaseOutputs before the first step (what a status frame sent then shows): INIT, no gear,
    both clutches OPEN, PS torque ZERO, no shift, all counters 0, no transition (-1)."""
    o = PhaseOutputs()
    assert (o.phase, o.gear, o.target_gear, o.oncoming, o.offgoing) == (Phase.INIT, 0, 0, 0, 0)
    assert (o.clutch1_role, o.clutch2_role, o.ps_role) == (ClutchRole.OPEN, ClutchRole.OPEN, PsRole.ZERO)
    assert (o.phase_time_s, o.phase_entry_count, o.shift_count, o.abort_count) == (0.0, 0, 0, 0)
    assert (o.last_abort_reason, o.preselect_shaft1, o.preselect_shaft2) == (0, 0, 0)
    assert o.shift_direction == 0 and o.last_transition_row == -1
    for name in attribute_names(PhaseOutputs):
        assert type(getattr(o, name)) in (int, float), name


def test_fresh_inputs_are_the_nothing_received_state():
    """PhaseInputs before the first frame: inputs invalid, no request, no target, no torque
    demand, no experiment, no gear reported on either shaft, zero speeds and torque estimates,
    both clutches reported open, no fault."""
    i = PhaseInputs()
    assert i.t_s == 0.0 and i.inputs_valid is False and i.fault_code == 0
    assert (i.driver_request, i.target_gear, i.driver_torque_Nm) == (DriverRequest.NONE, 0, 0.0)
    assert (i.experiment_id, i.experiment_running) == (0, False)
    assert (i.shaft1_engaged_gear, i.shaft2_engaged_gear) == (0, 0)
    assert (i.w_ps, i.w_c1, i.w_c2, i.T_c1_est, i.T_c2_est) == (0.0, 0.0, 0.0, 0.0, 0.0)
    assert i.clutch1_open is True and i.clutch2_open is True
    for name in attribute_names(PhaseInputs):
        assert type(getattr(i, name)) in (int, float, bool), name


def test_init_outputs_show_no_shift_and_nothing_fired():
    """Stepping in INIT with inputs not yet valid: no shift bookkeeping (direction, on/off-coming,
    target, preselects, entries, aborts all 0) and no row fired (-1)."""
    r = Rig()
    r.i.inputs_valid = False
    o = r.tick(3)
    assert o.phase == Phase.INIT
    assert (o.shift_direction, o.oncoming, o.offgoing, o.target_gear, o.gear) == (0, 0, 0, 0, 0)
    assert (o.preselect_shaft1, o.preselect_shaft2, o.phase_entry_count) == (0, 0, 0)
    assert (o.abort_count, o.last_abort_reason, o.last_transition_row) == (0, 0, -1)


def test_init_time_limit_counts_from_the_first_step():
    """The INIT grace (init_s) runs from the first step, whatever the clock reads then: first
    step at t = 5 s, still INIT at 5 s + init_s - 1 tick, FAULT_SAFE (INIT_TIMEOUT) at 5 s + init_s."""
    r = CoarseRig()
    r.i.inputs_valid = False
    r.n = int(5.0 / r.dt) - 1
    r.tick()
    assert r.t == 5.0 and r.o.phase == Phase.INIT
    n_lim = int(r.lim.init_s / r.dt)
    r.tick(n_lim - 1)
    assert r.o.phase == Phase.INIT
    r.tick()
    assert r.o.phase == Phase.FAULT_SAFE and r.o.last_abort_reason == AbortReason.INIT_TIMEOUT


def test_machine_without_limits_uses_the_defaults_and_keeps_its_limits():
    """PhaseMachine() runs on PhaseLimits() defaults; .limits is the object it was given; a
    non-PhaseLimits argument is refused with the type named."""
    m = PhaseMachine()
    assert m.limits == PhaseLimits()
    lim = PhaseLimits(max_gear=4)
    assert PhaseMachine(lim).limits is lim
    with refused(TypeError, r"needs a PhaseLimits, got dict"):
        PhaseMachine({"max_gear": 4})


# ---------------------------------------------------------------- PhaseLimits
def test_shift_budget_is_the_sum_of_the_four_shift_phase_limits():
    """shift_budget_s = preselect_s + torque_phase_s + inertia_phase_s + lockup_s (each limit
    counts: distinct powers of two make every term visible)."""
    lim = PhaseLimits(preselect_s=0.125, torque_phase_s=0.25, inertia_phase_s=0.5, lockup_s=1.0,
                      sync_dwell_s=0.0625)
    assert lim.shift_budget_s() == 1.875


@pytest.mark.parametrize("field", ["launch_gear", "max_gear"])
def test_integer_limits_refuse_floats_and_bools(field):
    """Gear numbers must be ints: 1.0 / True are refused with 'must be an int' naming the field.
    (A compiled build stores True as 1 before the check runs: tests/build_aware.py.)"""
    for bad in (1.0 if field == "launch_gear" else 4.0,) + (() if COMPILED else (True,)):
        with refused(TypeError, rf"PhaseLimits\.{field} must be an int"):
            PhaseLimits(**{field: bad})


def test_limit_boundaries_that_are_allowed_and_refused():
    """sync_dwell_s = 0 is allowed (synchronised on the first tick in the band), < 0 refused
    with its message; a dwell equal to inertia_phase_s is refused (that phase could never
    complete); the launch gear may be the highest gear when that is odd."""
    PhaseLimits(sync_dwell_s=0.0)
    with pytest.raises(ValueError, match=r"sync_dwell_s must be >= 0"):
        PhaseLimits(sync_dwell_s=-0.001)
    with pytest.raises(ValueError, match=r"must be shorter than inertia_phase_s"):
        PhaseLimits(sync_dwell_s=0.3, inertia_phase_s=0.3, lockup_s=0.5)
    assert PhaseLimits(max_gear=3, launch_gear=3).launch_gear == 3


def test_shaft_of_no_gear_is_no_shaft():
    """Gear 0 (neutral) and negative numbers have no shaft: 0."""
    assert shaft_of_gear(0) == 0 and shaft_of_gear(-1) == 0 and shaft_of_gear(-2) == 0


# ---------------------------------------------------------------- table validation
def _with_table(monkeypatch, name, rows):
    monkeypatch.setattr(ph, name, rows)
    return rows


@pytest.mark.parametrize("row, match", [
    ((Phase.NEUTRAL, "no_such_guard", Phase.LAUNCH, "none"), r"row \d+: unknown guard 'no_such_guard'"),
    ((Phase.NEUTRAL, "launch_requested", Phase.LAUNCH, "no_such_action"),
     r"row \d+: unknown action 'no_such_action'"),
    ((Phase.NEUTRAL, "timeout", Phase.FAULT_SAFE, "none"), r"row \d+: timeout guard in untimed phase NEUTRAL"),
])
def test_bad_transition_rows_are_refused_at_start_up(monkeypatch, row, match):
    """A TRANSITIONS row naming a guard or action that does not exist, or a timeout in a phase
    without a time limit, stops the start-up with a ValueError naming the row."""
    _with_table(monkeypatch, "TRANSITIONS", TRANSITIONS + (row,))
    with pytest.raises(ValueError, match=match):
        PhaseMachine()


def _roles_without(phase):
    return tuple(r for r in ph.ROLES if r[0] != phase)


@pytest.mark.parametrize("edit, match", [
    ("bad_case", r"ROLES row \d+: unknown case 'sideways'"),
    ("bad_ref", r"ROLES row \d+: unknown reference 'left'"),
    ("int_role_a", r"roles must be ClutchRole, ClutchRole, PsRole"),
    ("int_role_b", r"roles must be ClutchRole, ClutchRole, PsRole"),
    ("int_ps", r"roles must be ClutchRole, ClutchRole, PsRole"),
    ("mixed", r"ROLES row \d+: TORQUE_PHASE mixes cases of different kinds"),
    ("twice", r"ROLES row \d+: NEUTRAL case 'any' given twice"),
    ("missing", r"ROLES: no row for phase LOCKUP"),
    ("half_pair", r"ROLES: phase INERTIA_PHASE lacks one case of its pair"),
    ("other_half", r"ROLES: phase INERTIA_PHASE lacks one case of its pair"),
])
def test_bad_roles_tables_are_refused_at_start_up(monkeypatch, edit, match):
    """The roles table is checked complete and well-typed at start-up; each defect is refused
    with a message naming the row or phase."""
    roles_ = list(ph.ROLES)
    neutral = next(k for k, r in enumerate(roles_) if r[0] == Phase.NEUTRAL)
    p, case, ref, ra, rb, ps, g = roles_[neutral]
    if edit == "bad_case":
        roles_[neutral] = (p, "sideways", ref, ra, rb, ps, g)
    elif edit == "bad_ref":
        roles_[neutral] = (p, case, "left", ra, rb, ps, g)
    elif edit == "int_role_a":
        roles_[neutral] = (p, case, ref, int(ra), rb, ps, g)
    elif edit == "int_role_b":
        roles_[neutral] = (p, case, ref, ra, int(rb), ps, g)
    elif edit == "int_ps":
        roles_[neutral] = (p, case, ref, ra, rb, int(ps), g)
    elif edit == "mixed":
        roles_.append((Phase.TORQUE_PHASE, "up", "offgoing", ClutchRole.OPEN, ClutchRole.OPEN, PsRole.ZERO, True))
    elif edit == "twice":
        roles_.append(roles_[neutral])
    elif edit == "missing":
        roles_ = list(_roles_without(Phase.LOCKUP))
    elif edit == "half_pair":
        roles_ = [r for r in roles_ if not (r[0] == Phase.INERTIA_PHASE and r[1] == "down")]
    elif edit == "other_half":
        roles_ = [r for r in roles_ if not (r[0] == Phase.INERTIA_PHASE and r[1] == "up")]
    _with_table(monkeypatch, "ROLES", tuple(roles_))
    with refused(ValueError, match):
        PhaseMachine()


# ---------------------------------------------------------------- exact time limits
def test_preselect_times_out_on_the_tick_its_time_reaches_the_limit():
    """PRESELECT lasts at most preselect_s: with exact times, still PRESELECT one tick before
    the phase time reaches the limit, ENGAGED (PRESELECT_TIMEOUT) on the tick it does."""
    r = CoarseRig()
    to_preselect_up(r)
    n_lim = int(r.lim.preselect_s / r.dt)
    r.tick(n_lim - 1)
    assert r.o.phase == Phase.PRESELECT and r.o.phase_time_s == r.lim.preselect_s - r.dt
    r.tick()
    assert r.o.phase == Phase.ENGAGED and r.o.last_abort_reason == AbortReason.PRESELECT_TIMEOUT


def test_released_torque_phase_times_out_on_the_tick_its_time_reaches_the_limit():
    """Off-going released but never confirmed open: TORQUE_PHASE goes FAULT_SAFE
    (TORQUE_PHASE_TIMEOUT_RELEASED) exactly when its phase time reaches torque_phase_s."""
    r = CoarseRig()
    to_torque_phase_up(r)
    r.i.T_c1_est = 0.0
    n_lim = int(r.lim.torque_phase_s / r.dt)
    r.tick(n_lim - 1)
    assert r.o.phase == Phase.TORQUE_PHASE and r.o.clutch1_role == ClutchRole.RELEASE_OPEN_LOOP
    r.tick()
    assert r.o.phase == Phase.FAULT_SAFE
    assert r.o.last_abort_reason == AbortReason.TORQUE_PHASE_TIMEOUT_RELEASED


def test_zero_sync_dwell_synchronises_on_the_first_tick_in_the_band():
    """sync_dwell_s = 0: LOCKUP after a launch completes on the first tick the slip is inside
    sync_slip_rad_s (the dwell condition is 'at least the dwell')."""
    r = Rig(PhaseLimits(sync_dwell_s=0.0))
    to_launch(r)
    r.i.w_ps = W_C1 + 2.5            # inside the launch band, outside the sync band
    r.tick()
    assert r.o.phase == Phase.LOCKUP
    r.tick(5)
    assert r.o.phase == Phase.LOCKUP
    r.i.w_ps = W_C1 + 1.0
    r.tick()
    assert r.o.phase == Phase.ENGAGED


# ---------------------------------------------------------------- requests
def test_launch_aborted_by_its_time_limit_is_not_restarted_by_the_held_request():
    """LAUNCH times out back to NEUTRAL while the driver still holds LAUNCH: no new launch
    until the request is released and given again."""
    r = CoarseRig()
    to_launch(r)
    r.i.w_ps = W_C1 + 10.0          # never closes the slip
    r.tick(int(r.lim.launch_s / r.dt))
    assert r.o.phase == Phase.NEUTRAL and r.o.last_abort_reason == AbortReason.LAUNCH_TIMEOUT
    r.tick(4)
    assert r.o.phase == Phase.NEUTRAL
    r.i.driver_request = DriverRequest.NONE
    r.tick()
    r.i.driver_request = DriverRequest.LAUNCH
    r.tick()
    assert r.o.phase == Phase.LAUNCH


def test_no_shift_without_a_request_in_gear_two():
    """ENGAGED(2) with no driver request (and TargetGear 0): no down-shift starts."""
    r = to_engaged2(Rig())
    r.stays(Phase.ENGAGED, 0.05)
    assert r.o.gear == 2 and r.o.target_gear == 2 and r.o.shift_direction == 0


def test_downshift_request_with_target_zero_means_the_next_lower_gear():
    """DOWNSHIFT with TargetGear 0 asks for gear - 1 (2 -> 1), as for the up-shift."""
    r = to_engaged2(Rig())
    r.i.driver_request = DriverRequest.DOWNSHIFT
    r.i.target_gear = 0
    r.tick()
    assert r.o.phase == Phase.PRESELECT and r.o.target_gear == 1 and r.o.shift_direction == -1


def test_downshift_at_exactly_the_power_on_minimum_torque_is_power_on():
    """Driver torque equal to power_on_min_torque_Nm counts as power-on: the down-shift starts."""
    r = to_engaged2(Rig(PhaseLimits(power_on_min_torque_Nm=5.0)))
    r.i.driver_torque_Nm = 5.0
    r.i.driver_request = DriverRequest.DOWNSHIFT
    r.i.target_gear = 1
    r.tick()
    assert r.o.phase == Phase.PRESELECT


def _engaged3(r):
    """Six-speed rig in ENGAGED(3) (jumped there as test_phases' six-speed test does)."""
    to_engaged1(r)
    r.m._gear = 3
    r.i.shaft1_engaged_gear = 3
    r.tick()
    assert r.o.phase == Phase.ENGAGED and r.o.gear == 3
    return r


def test_held_downshift_request_starts_only_one_downshift():
    """Six speeds, ENGAGED(3): a DOWNSHIFT held through the whole shift to 2 does not start a
    second one to 1."""
    r = _engaged3(Rig(PhaseLimits(max_gear=6)))
    r.i.driver_request = DriverRequest.DOWNSHIFT
    r.i.target_gear = 0
    r.tick()
    assert r.o.phase == Phase.PRESELECT and r.o.target_gear == 2
    r.i.shaft2_engaged_gear = 2
    r.tick()
    assert r.o.phase == Phase.INERTIA_PHASE
    r.i.w_ps = W_C2 + 0.5
    r.until(Phase.TORQUE_PHASE, 0.1)
    r.i.clutch2_open = False
    r.i.T_c1_est = 0.0
    r.tick()
    r.i.clutch1_open = True
    r.until(Phase.LOCKUP, 0.01)
    r.until(Phase.ENGAGED, 0.1)
    assert r.o.gear == 2 and r.o.shift_count == 1
    r.stays(Phase.ENGAGED, 0.05)


@pytest.mark.parametrize("which_open", [1, 2])
def test_six_speed_downshift_waits_for_its_offgoing_clutch_1(which_open):
    """Down-shift 3 -> 2: the off-going clutch is clutch 1 (gear 3's shaft). After its release
    the torque phase ends only when clutch 1 reports open; clutch 2 (on-coming) being open
    instead does not end it."""
    r = _engaged3(Rig(PhaseLimits(max_gear=6)))
    r.i.driver_request = DriverRequest.DOWNSHIFT
    r.i.target_gear = 2
    r.tick()
    assert (r.o.oncoming, r.o.offgoing) == (2, 1)
    assert (r.o.preselect_shaft1, r.o.preselect_shaft2) == (1, 2)
    r.i.shaft2_engaged_gear = 2
    r.tick()
    r.i.w_ps = W_C2 + 0.5
    r.until(Phase.TORQUE_PHASE, 0.1)
    r.i.T_c1_est = 0.0
    r.tick()
    assert r.o.clutch1_role == ClutchRole.RELEASE_OPEN_LOOP
    r.i.clutch1_open = which_open == 1
    r.i.clutch2_open = which_open == 2
    r.tick(3)
    assert r.o.phase == (Phase.LOCKUP if which_open == 1 else Phase.TORQUE_PHASE)


def test_downshift_torque_phase_judges_the_offgoing_clutch_2_torque():
    """Down-shift 2 -> 1: the off-going clutch is clutch 2; it is released when ITS estimated
    torque crosses zero, not when clutch 1's (the on-coming's) is low."""
    r = to_engaged2(Rig())
    r.i.driver_request = DriverRequest.DOWNSHIFT
    r.i.target_gear = 1
    r.tick(2)
    assert r.o.phase == Phase.INERTIA_PHASE
    r.i.w_ps = W_C1 - 0.5
    r.until(Phase.TORQUE_PHASE, 0.1)
    r.i.clutch1_open = False
    r.i.T_c1_est = 0.0
    r.i.T_c2_est = 20.0
    r.tick(5)
    assert r.o.phase == Phase.TORQUE_PHASE and r.o.clutch2_role == ClutchRole.TORQUE_RAMP_DOWN
    r.i.T_c2_est = r.lim.torque_zero_Nm          # exactly the threshold counts as zero
    r.tick()
    assert r.o.clutch2_role == ClutchRole.RELEASE_OPEN_LOOP


def test_downshift_preselects_and_withdraws_on_the_target_shaft_1():
    """Down-shift 2 -> 1: gear 1 is commanded on shaft 1 (shaft 2 keeps gear 2); when shaft 1
    never reports it, the preselect timeout withdraws shaft 1's command only."""
    r = to_engaged2(Rig())
    r.i.shaft1_engaged_gear = 0           # shaft 1 in neutral: gear 1 does not engage
    r.i.driver_request = DriverRequest.DOWNSHIFT
    r.i.target_gear = 1
    r.tick()
    assert r.o.phase == Phase.PRESELECT
    assert (r.o.preselect_shaft1, r.o.preselect_shaft2) == (1, 2)
    r.until(Phase.ENGAGED, r.lim.preselect_s + 0.01)
    assert r.o.last_abort_reason == AbortReason.PRESELECT_TIMEOUT
    assert (r.o.preselect_shaft1, r.o.preselect_shaft2, r.o.gear) == (0, 2, 2)


# ---------------------------------------------------------------- diagnostics
def test_diagnostic_outputs_through_an_upshift():
    """Through an up-shift: phase_entry_count rises by exactly one per phase change,
    last_transition_row is the TRANSITIONS index of the row fired on that tick and -1 on ticks
    without one (also after the internal release row); shift_direction is +1 during the shift
    and 0 after; target_gear equals the driving gear outside a shift; no clutch is on-coming or
    off-going once ENGAGED."""
    r = to_engaged1(Rig())
    assert r.o.target_gear == 1 and (r.o.oncoming, r.o.offgoing) == (0, 0)
    e0 = r.o.phase_entry_count
    r.tick()
    assert r.o.last_transition_row == -1 and r.o.phase_entry_count == e0
    r.i.driver_request = DriverRequest.UPSHIFT
    r.i.target_gear = 2
    r.tick()
    assert TRANSITIONS[r.o.last_transition_row][1:3] == ("upshift_requested", Phase.PRESELECT)
    assert r.o.phase_entry_count == e0 + 1 and r.o.shift_direction == 1
    r.i.shaft2_engaged_gear = 2
    r.tick()
    assert TRANSITIONS[r.o.last_transition_row][1] == "upshift_target_engaged"
    assert r.o.phase_entry_count == e0 + 2
    r.i.clutch2_open = False
    r.i.T_c1_est = 0.0
    r.tick()
    assert TRANSITIONS[r.o.last_transition_row][1] == "offgoing_torque_zero"
    assert r.o.phase_entry_count == e0 + 2           # internal row: no re-entry
    r.tick(3)                                        # released, clutch 1 not yet open
    assert r.o.phase == Phase.TORQUE_PHASE and r.o.last_transition_row == -1
    r.i.clutch1_open = True
    r.tick()
    assert r.o.phase == Phase.INERTIA_PHASE and r.o.phase_entry_count == e0 + 3
    r.i.w_ps = W_C2 + 0.5
    r.until(Phase.LOCKUP, 0.1)
    r.until(Phase.ENGAGED, 0.1)
    assert TRANSITIONS[r.o.last_transition_row][1] == "lockup_confirmed"
    assert r.o.phase_entry_count == e0 + 5 and r.o.shift_direction == 0
    assert r.o.target_gear == 2 and (r.o.oncoming, r.o.offgoing) == (0, 0)


def test_aborts_are_counted_one_by_one():
    """Two preselect timeouts in a row: abort_count 2; the shift bookkeeping is cleared after
    each (no on-coming/off-going clutch in ENGAGED)."""
    r = to_preselect_up(Rig())
    r.until(Phase.ENGAGED, r.lim.preselect_s + 0.01)
    assert r.o.abort_count == 1 and (r.o.oncoming, r.o.offgoing) == (0, 0)
    r.i.driver_request = DriverRequest.NONE
    r.tick()
    r.i.driver_request = DriverRequest.UPSHIFT
    r.tick()
    assert r.o.phase == Phase.PRESELECT
    r.until(Phase.ENGAGED, r.lim.preselect_s + 0.01)
    assert r.o.abort_count == 2 and r.o.last_abort_reason == AbortReason.PRESELECT_TIMEOUT
    assert (r.o.oncoming, r.o.offgoing, r.o.shift_direction) == (0, 0, 0)
    assert roles(r.o) == (ClutchRole.HOLD, ClutchRole.OPEN, PsRole.DRIVER_DEMAND)
