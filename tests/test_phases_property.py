"""Property-based (stateful) tests of the shift phase state machine.

A hypothesis RuleBasedStateMachine drives :class:`PhaseMachine` with a small toy bench whose
sensors follow the machine's commands (shift forks engage, clutches confirm open, torque
estimates ramp, the PS speed converges) unless a rule makes them stick, plus arbitrary driver
requests, speed/torque jumps, gear jump-outs, frame losses and faults, with time advancing in
0.5 ms ticks. After **every tick** it checks the invariants listed in :meth:`Checker.check`.

Time limits are drawn small (milliseconds) so that every timeout path is reachable within a
few hundred ticks; the properties must hold for any valid PhaseLimits.
"""

from __future__ import annotations

import math

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, rule

from firmware_py.phases import (
    CAPACITY_ROLES,
    AbortReason,
    TIMED_PHASES,
    TRANSITIONS,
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

DT = 0.0005
EPS = 1e-9
SHIFT_PHASES = {Phase.PRESELECT, Phase.TORQUE_PHASE, Phase.INERTIA_PHASE, Phase.LOCKUP}
CAP = {int(r) for r in CAPACITY_ROLES}
OPENISH = {int(ClutchRole.OPEN), int(ClutchRole.RELEASE_OPEN_LOOP)}
R1 = 1.0  # clutch shaft 1 speed per unit vehicle speed (gear 1)
R2 = 0.6  # clutch shaft 2 speed per unit vehicle speed (gear 2)


class ToyBench:
    """Sensors that follow the firmware's commands, with per-sensor 'stuck' switches."""

    def __init__(self, fork_delay: int, open_delay: int, dT: float, dw: float) -> None:
        self.fork_delay = fork_delay  # ticks until a shaft reports a commanded gear
        self.open_delay = open_delay  # ticks until a released clutch is confirmed open
        self.dT = dT                  # torque-estimate ramp per tick, Nm
        self.dw = dw                  # PS speed change per tick, rad/s
        self.fork_wait = [0, 0]
        self.open_wait = [0, 0]
        self.stuck = {"fork1": False, "fork2": False, "open1": False, "open2": False,
                      "torque": False, "ps": False}
        self.stuck_in = {k: -1 for k in self.stuck}  # stuck only while in this phase
        self.w_v = 40.0               # vehicle-side speed, rad/s
        self.T_drive = 20.0

    def apply(self, i: PhaseInputs, o: PhaseOutputs) -> None:
        # shift forks follow TCU_GEAR_CMD after fork_delay ticks
        for s, cmd in ((0, o.preselect_shaft1), (1, o.preselect_shaft2)):
            rep = i.shaft1_engaged_gear if s == 0 else i.shaft2_engaged_gear
            if self._stuck("fork1" if s == 0 else "fork2", o) or rep == cmd:
                self.fork_wait[s] = 0
                continue
            self.fork_wait[s] += 1
            if self.fork_wait[s] >= self.fork_delay:
                if s == 0:
                    i.shaft1_engaged_gear = cmd
                else:
                    i.shaft2_engaged_gear = cmd
                self.fork_wait[s] = 0
        # clutch-open confirmation by the encoder
        for c, role in ((0, o.clutch1_role), (1, o.clutch2_role)):
            if self._stuck("open1" if c == 0 else "open2", o):
                continue
            if role in OPENISH:
                self.open_wait[c] += 1
                if self.open_wait[c] >= self.open_delay:
                    if c == 0:
                        i.clutch1_open = True
                    else:
                        i.clutch2_open = True
            else:
                self.open_wait[c] = 0
                if c == 0:
                    i.clutch1_open = False
                else:
                    i.clutch2_open = False
        # mu-free torque estimates
        if not self._stuck("torque", o):
            i.T_c1_est = self._torque(o.clutch1_role, i.T_c1_est)
            i.T_c2_est = self._torque(o.clutch2_role, i.T_c2_est)
        # speeds
        i.w_c1 = R1 * self.w_v
        i.w_c2 = R2 * self.w_v
        if not self._stuck("ps", o):
            goal = i.w_ps
            if o.oncoming == 1:
                goal = i.w_c1
            elif o.oncoming == 2:
                goal = i.w_c2
            elif o.phase == Phase.ENGAGED:
                goal = i.w_c1 if shaft_of_gear(o.gear) == 1 else i.w_c2
            elif o.phase in (Phase.NEUTRAL, Phase.FAULT_SAFE, Phase.INIT):
                goal = 60.0
            if o.phase == Phase.TORQUE_PHASE and o.shift_direction > 0:
                goal = i.w_ps
            d = goal - i.w_ps
            i.w_ps += max(-self.dw, min(self.dw, d))

    def _stuck(self, which: str, o: PhaseOutputs) -> bool:
        return self.stuck[which] or self.stuck_in[which] == o.phase

    def _torque(self, role: int, T: float) -> float:
        if role == ClutchRole.TORQUE_RAMP_UP:
            return min(self.T_drive, T + self.dT)
        if role == ClutchRole.TORQUE_RAMP_DOWN:
            return T - self.dT  # may go negative: tie-up if never released
        if role in OPENISH:
            return T - math.copysign(min(abs(T), self.dT), T)
        return self.T_drive


def plausible_request(o: PhaseOutputs, i: PhaseInputs) -> None:
    """What a test driver would ask for next in this phase."""
    i.target_gear = 0
    if o.phase == Phase.NEUTRAL:
        i.driver_request = DriverRequest.LAUNCH
    elif o.phase == Phase.ENGAGED:
        i.driver_request = DriverRequest.UPSHIFT if o.gear == 1 else DriverRequest.DOWNSHIFT
    elif o.phase == Phase.FAULT_SAFE:
        i.fault_code = 0
        i.driver_request = DriverRequest.RESET_FAULT
    else:
        i.driver_request = DriverRequest.NONE


class Checker:
    """Per-tick invariants; remembers the previous tick's outputs."""

    def __init__(self, lim: PhaseLimits) -> None:
        self.lim = lim
        self.limit = {int(p): getattr(lim, f) for p, f in TIMED_PHASES.items()}
        self.budget = lim.shift_budget_s()
        self.prev = None  # tuple of the previous tick's fields
        self.shift_t0 = None
        self.released_in_shift = False
        self.completed_shifts = 0
        self.sync_since = None  # time since the on-coming slip is below sync_slip_rad_s
        self.phases_seen = set()

    def check(self, i: PhaseInputs, o: PhaseOutputs) -> None:
        ph = o.phase
        r1, r2, ps = o.clutch1_role, o.clutch2_role, o.ps_role
        self.phases_seen.add(ph)
        # 1. never both clutches holding capacity outside the torque phase (before release)
        if r1 in CAP and r2 in CAP:
            assert ph == Phase.TORQUE_PHASE, (Phase(ph), r1, r2)
            off_role = r1 if o.offgoing == 1 else r2
            assert off_role == ClutchRole.TORQUE_RAMP_DOWN
        # 2. safe and idle states: both clutches OPEN, PS ZERO, gear 0
        if ph in (Phase.FAULT_SAFE, Phase.NEUTRAL, Phase.INIT):
            assert (r1, r2, ps, o.gear) == (ClutchRole.OPEN, ClutchRole.OPEN, PsRole.ZERO, 0), \
                (Phase(ph), r1, r2, ps, o.gear)
        # 3. output gear matches an engaged shaft (or is 0)
        if o.gear != 0:
            rep = i.shaft1_engaged_gear if shaft_of_gear(o.gear) == 1 else i.shaft2_engaged_gear
            assert rep == o.gear, (Phase(ph), o.gear, i.shaft1_engaged_gear, i.shaft2_engaged_gear)
        if ph == Phase.ENGAGED:
            assert o.gear != 0
            assert (r1 if shaft_of_gear(o.gear) == 1 else r2) == ClutchRole.HOLD
            assert (r2 if shaft_of_gear(o.gear) == 1 else r1) == ClutchRole.OPEN
        # 4. roles only where they belong
        assert (ps == PsRole.HINF) == (ph == Phase.INERTIA_PHASE)
        assert (ps == PsRole.SPEED_CONTROL) == (ph == Phase.EXPERIMENT)
        if ph == Phase.LOCKUP and o.shift_direction == 0:  # lock-up after a launch
            assert o.oncoming == shaft_of_gear(self.lim.launch_gear) and o.offgoing == 0
        elif ph in SHIFT_PHASES:
            assert o.oncoming in (1, 2) and o.offgoing in (1, 2) and o.oncoming != o.offgoing
            assert o.oncoming == shaft_of_gear(o.target_gear)
            assert abs(o.shift_direction) == 1
            pre = o.preselect_shaft1 if o.oncoming == 1 else o.preselect_shaft2
            assert pre == o.target_gear
        # 5. timed phases never outlive their limit
        if ph in self.limit:
            assert o.phase_time_s < self.limit[ph] + EPS, (Phase(ph), o.phase_time_s)
        t = i.t_s
        if self.prev is not None:
            (pph, pentries, pshifts, paborts, pr1, pr2, poff, pon) = self.prev
            # 12. synchronisation: IP->LOCKUP, IP->TP (down-shift) and LOCKUP->ENGAGED only after
            #     the on-coming slip stayed below sync_slip_rad_s for sync_dwell_s in that phase;
            #     LAUNCH->LOCKUP only below the launch lock-up slip
            if pon:
                slip = i.w_ps - (i.w_c1 if pon == 1 else i.w_c2)
                if abs(slip) < self.lim.sync_slip_rad_s:
                    if self.sync_since is None:
                        self.sync_since = t
                else:
                    self.sync_since = None
            if (pph, ph) in ((Phase.INERTIA_PHASE, Phase.LOCKUP),
                             (Phase.INERTIA_PHASE, Phase.TORQUE_PHASE),
                             (Phase.LOCKUP, Phase.ENGAGED)):
                assert self.sync_since is not None, (Phase(pph), Phase(ph), i.w_ps)
                assert t - self.sync_since >= self.lim.sync_dwell_s - EPS
            if (pph, ph) == (Phase.LAUNCH, Phase.LOCKUP):
                assert abs(i.w_ps - i.w_c1) < self.lim.launch_lockup_slip_rad_s
            if ph != pph:
                self.sync_since = None
            # 6. counters are monotone
            assert o.shift_count >= pshifts and o.abort_count >= paborts
            if o.abort_count > paborts:
                assert o.last_abort_reason != 0
            # 7. every observed transition is a row of the table
            row = o.last_transition_row
            if ph != pph:
                assert row >= 0, (Phase(pph), Phase(ph))
                assert TRANSITIONS[row][0] == pph and TRANSITIONS[row][2] == ph, \
                    (row, Phase(pph), Phase(ph))
                assert o.phase_entry_count == pentries + 1
            else:
                assert row == -1 or (TRANSITIONS[row][0] == ph == TRANSITIONS[row][2])
                assert o.phase_entry_count == pentries
            # 8. FAULT_SAFE: entered immediately, left only by the documented recovery
            if pph != Phase.FAULT_SAFE and (i.fault_code != 0 or
                                            (not i.inputs_valid and pph != Phase.INIT)):
                assert ph == Phase.FAULT_SAFE, (Phase(pph), Phase(ph))
            if pph == Phase.FAULT_SAFE and ph != Phase.FAULT_SAFE:
                assert ph == Phase.NEUTRAL
                assert i.fault_code == 0 and i.inputs_valid and i.clutch1_open and i.clutch2_open
                assert i.driver_request == DriverRequest.RESET_FAULT
            # 9. off-going released only at its zero crossing, and never re-engaged in the shift
            if ph == Phase.TORQUE_PHASE:
                off_role = r1 if o.offgoing == 1 else r2
                if off_role == ClutchRole.RELEASE_OPEN_LOOP and not self.released_in_shift:
                    T_off = i.T_c1_est if o.offgoing == 1 else i.T_c2_est
                    assert T_off <= self.lim.torque_zero_Nm + EPS, T_off
                    self.released_in_shift = True
            if self.released_in_shift and ph in SHIFT_PHASES:
                off_role = r1 if o.offgoing == 1 else r2
                assert off_role in OPENISH, off_role
            # 10. up-shift inertia phase starts only with the off-going confirmed open
            if ph == Phase.INERTIA_PHASE and pph == Phase.TORQUE_PHASE:
                assert (i.clutch1_open if o.offgoing == 1 else i.clutch2_open)
            # 11. every shift completes or aborts within the sum of its phase limits
            if pph == Phase.ENGAGED and ph == Phase.PRESELECT:
                self.shift_t0 = t
                self.released_in_shift = False
            if self.shift_t0 is not None:
                assert t - self.shift_t0 <= self.budget + 4 * DT + EPS, (t - self.shift_t0)
                if ph not in SHIFT_PHASES:
                    if ph == Phase.ENGAGED and o.shift_count > pshifts:
                        self.completed_shifts += 1
                    self.shift_t0 = None
                    self.released_in_shift = False
        self.prev = (ph, o.phase_entry_count, o.shift_count, o.abort_count, r1, r2, o.offgoing,
                     o.oncoming)


limits_strategy = st.builds(
    PhaseLimits,
    launch_s=st.floats(0.01, 0.15),
    preselect_s=st.floats(0.002, 0.05),
    torque_phase_s=st.floats(0.005, 0.08),
    inertia_phase_s=st.floats(0.025, 0.12),
    lockup_s=st.floats(0.025, 0.06),
    experiment_s=st.floats(0.01, 0.1),
    init_s=st.floats(0.002, 0.05),
    sync_dwell_s=st.floats(0.0, 0.02),
)


class PhaseMachineProperties(RuleBasedStateMachine):
    """Random drivers, sensors and faults against the phase machine; invariants every tick."""

    @initialize(
        lim=limits_strategy,
        fork_delay=st.integers(1, 40),
        open_delay=st.integers(1, 40),
        dT=st.floats(0.05, 5.0),
        dw=st.floats(0.05, 2.0),
    )
    def setup(self, lim, fork_delay, open_delay, dT, dw):
        self.lim = lim
        self.m = PhaseMachine(lim)
        self.i = PhaseInputs()
        self.o = PhaseOutputs()
        self.bench = ToyBench(fork_delay, open_delay, dT, dw)
        self.chk = Checker(lim)
        self.n = 0
        self.i.w_ps = 60.0
        self.i.driver_torque_Nm = 20.0
        self.auto_driver = True
        self._ticks(1)

    def _ticks(self, k: int) -> None:
        i, o = self.i, self.o
        for _ in range(k):
            if self.auto_driver:
                plausible_request(o, i)
            self.bench.apply(i, o)
            self.n += 1
            i.t_s = self.n * DT
            self.m.step(i, o)
            self.chk.check(i, o)

    # -- time
    @rule(k=st.integers(1, 300))
    def advance(self, k):
        self._ticks(k)

    # -- driver
    @rule(req=st.sampled_from(DriverRequest), gear=st.integers(0, 3), k=st.integers(1, 60))
    def driver_request(self, req, gear, k):
        """An arbitrary request held for k ticks, then the plausible driver again."""
        self.auto_driver = False
        self.i.driver_request = int(req)
        self.i.target_gear = gear
        self._ticks(k)
        self.auto_driver = True

    @rule(req=st.sampled_from(DriverRequest), gear=st.integers(0, 3))
    def driver_request_latched(self, req, gear):
        """An arbitrary request that stays until another driver rule."""
        self.auto_driver = False
        self.i.driver_request = int(req)
        self.i.target_gear = gear

    @rule()
    def plausible_driver(self):
        self.auto_driver = True

    @rule(T=st.floats(-50.0, 120.0))
    def driver_torque(self, T):
        self.i.driver_torque_Nm = T
        self.bench.T_drive = max(T, 0.0)

    @rule(xid=st.sampled_from(ExperimentId), running=st.booleans(), k=st.integers(0, 200))
    def experiment(self, xid, running, k):
        self.i.experiment_id = int(xid)
        self.i.experiment_running = running
        self._ticks(k)

    # -- communication and faults
    @rule(k=st.integers(1, 80))
    def frame_loss(self, k):
        self.i.inputs_valid = False
        self._ticks(k)
        self.i.inputs_valid = True

    @rule(code=st.integers(1, 255), k=st.integers(1, 80))
    def transient_fault(self, code, k):
        self.i.fault_code = code
        self._ticks(k)
        self.i.fault_code = 0

    @rule(code=st.integers(1, 255))
    def latched_fault(self, code):
        self.i.fault_code = code

    @rule()
    def clear_fault(self):
        self.i.fault_code = 0

    # -- sensors: arbitrary jumps and stuck sensors
    @rule(which=st.sampled_from(["fork1", "fork2", "open1", "open2", "torque", "ps"]),
          stuck=st.booleans())
    def stick_sensor(self, which, stuck):
        self.bench.stuck[which] = stuck

    @rule(which=st.sampled_from(["fork1", "fork2", "open1", "open2", "torque", "ps"]),
          phase=st.sampled_from([-1, int(Phase.LAUNCH), int(Phase.PRESELECT),
                                 int(Phase.TORQUE_PHASE), int(Phase.INERTIA_PHASE),
                                 int(Phase.LOCKUP)]))
    def stick_sensor_in_phase(self, which, phase):
        """A sensor that stops following only while the machine is in one phase."""
        self.bench.stuck_in[which] = phase

    @rule(which=st.sampled_from(["driving", "target"]))
    def gear_jumps_out(self, which):
        """The driving or the target gear drops out (its shaft reports neutral)."""
        g = self.o.gear if which == "driving" else self.o.target_gear
        if shaft_of_gear(g) == 1:
            self.i.shaft1_engaged_gear = 0
        elif shaft_of_gear(g) == 2:
            self.i.shaft2_engaged_gear = 0

    @rule(shaft=st.integers(1, 2), gear=st.integers(0, 3))
    def gear_report(self, shaft, gear):
        if shaft == 1:
            self.i.shaft1_engaged_gear = gear
        else:
            self.i.shaft2_engaged_gear = gear

    @rule(c1=st.booleans(), c2=st.booleans())
    def clutch_open_report(self, c1, c2):
        self.i.clutch1_open = c1
        self.i.clutch2_open = c2

    @rule(w_ps=st.floats(-50.0, 200.0), w_v=st.floats(0.0, 100.0))
    def speeds(self, w_ps, w_v):
        self.i.w_ps = w_ps
        self.bench.w_v = w_v

    @rule(T1=st.floats(-40.0, 120.0), T2=st.floats(-40.0, 120.0))
    def torques(self, T1, T2):
        self.i.T_c1_est = T1
        self.i.T_c2_est = T2

    @invariant()
    def phase_is_a_dbc_value(self):
        if hasattr(self, "o"):
            assert self.o.phase in {int(p) for p in Phase}


PhaseMachineProperties.TestCase.settings = settings(
    max_examples=200,
    stateful_step_count=100,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
test_phase_machine_properties = PhaseMachineProperties.TestCase


def test_toy_bench_exercises_every_phase_and_completes_shifts():
    """The toy bench with the plausible driver really completes launches and up/down shifts
    (so the property invariants about shifts are not vacuous), and with a stuck fork, a stuck
    clutch-open sensor and a stuck PS it reaches every timeout/abort path."""
    lim = PhaseLimits(launch_s=0.1, preselect_s=0.02, torque_phase_s=0.05, inertia_phase_s=0.1,
                      lockup_s=0.05, experiment_s=0.05, init_s=0.02)
    m, i, o = PhaseMachine(lim), PhaseInputs(), PhaseOutputs()
    bench = ToyBench(fork_delay=10, open_delay=10, dT=0.5, dw=0.5)
    chk = Checker(lim)
    i.w_ps = 60.0
    i.inputs_valid = True
    n = 0
    reasons = set()
    schedule = [(4000, None), (1500, "fork2"), (1500, "open1"), (1500, "ps"), (1500, None)]
    for ticks, stuck in schedule:
        for key in bench.stuck:
            bench.stuck[key] = key == stuck
        if stuck == "fork2":
            i.shaft2_engaged_gear = 0  # shaft 2 in neutral and its fork stuck: preselect fails
        for _ in range(ticks):
            if stuck == "ps":  # PS cannot follow the H-inf speed request in the inertia phase
                bench.stuck["ps"] = o.phase == Phase.INERTIA_PHASE
            plausible_request(o, i)
            bench.apply(i, o)
            n += 1
            i.t_s = n * DT
            m.step(i, o)
            chk.check(i, o)
            reasons.add(o.last_abort_reason)
        if stuck is None:
            assert chk.completed_shifts >= 2
    assert chk.phases_seen >= {int(p) for p in Phase if p not in (Phase.EXPERIMENT, Phase.INIT)}
    assert o.shift_count >= 4
    assert reasons >= {AbortReason.PRESELECT_TIMEOUT, AbortReason.TORQUE_PHASE_TIMEOUT_RELEASED,
                       AbortReason.INERTIA_PHASE_TIMEOUT}, reasons
