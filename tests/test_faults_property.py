"""Property tests: random fault sequences (plant, actuator, parameter and bus faults at random
times and durations) combined with random driver requests, on the lockstep in-process bench.
Every tick the safety invariants of the phase machine must hold on what the firmware actually
commands:

1. FAULT_SAFE: both clutch roles OPEN, actuator drivers in retract (mode 0, current 0), PS in
   torque mode with request 0 -- or, while a seized-actuator code is latched and the inputs are
   valid, the hand-down along the clutch that cannot open (firmware_py/safe_state.py): of the
   sign of that clutch's torque estimate at FAULT_SAFE entry, never above (1 + estimate_margin) x
   the largest estimate since, and zero from entry + sync_max_s + ramp_s on;
2. both clutches in capacity-holding roles only in TORQUE_PHASE;
3. FAULT_SAFE is left only into NEUTRAL, with RESET_FAULT requested, no safety fault latched
   and valid inputs (the documented recovery);
4. no exception in plant or firmware.
"""
from __future__ import annotations

import pytest
from hypothesis import HealthCheck, Phase as HypothesisPhase, given, settings, strategies as st

from brdct_common.bus_faults import BusFaultInjector
from firmware_py.phases import CAPACITY_ROLES, ClutchRole, Phase, PsRole
from firmware_py.safe_state import seized_clutch
from plant_sim.fault_injection import FAULT_KINDS, FaultEvent, campaign_scenario
from plant_sim.scenarios import REQ_DOWNSHIFT, REQ_DRIVE, REQ_LAUNCH, REQ_NEUTRAL, REQ_NONE, REQ_RESET_FAULT, \
    REQ_UPSHIFT
from tools.run.inprocess import InProcessBench

_CAP = frozenset(int(r) for r in CAPACITY_ROLES)
_FAULT = int(Phase.FAULT_SAFE)
_TP = int(Phase.TORQUE_PHASE)
_NEUTRAL = int(Phase.NEUTRAL)
_OPEN = int(ClutchRole.OPEN)
SIM_S = 2.2

fault_events = st.builds(
    FaultEvent,
    kind=st.sampled_from(FAULT_KINDS),
    trigger=st.sampled_from(("time", "launch", "torque", "inertia")),
    delay_s=st.floats(0.0, 1.6),
    duration_s=st.floats(0.002, 0.6),
    clutch=st.sampled_from((1, 2)))
driver_actions = st.lists(st.tuples(
    st.floats(0.0, SIM_S),
    st.sampled_from((REQ_NONE, REQ_LAUNCH, REQ_DRIVE, REQ_UPSHIFT, REQ_DOWNSHIFT, REQ_NEUTRAL, REQ_RESET_FAULT)),
    st.sampled_from((0, 1, 2)),
    st.floats(-20.0, 40.0)), max_size=6)


def _run(events, actions) -> tuple[int, bool, bool]:
    """Run SIM_S seconds checking the invariants each tick; returns (ticks, FAULT_SAFE seen,
    FAULT_SAFE left)."""
    b = InProcessBench("upshift-validation")
    sc = campaign_scenario(events, observe_s=10.0)
    sched = sc.fault_schedule
    sched.bus_plant = BusFaultInjector("tx", seed=3).attach(b.plant_node)
    sched.bus_firmware = BusFaultInjector("tx", seed=4).attach(b.fw_node)
    b.plant.scenario = sc
    b.plant.fault_schedule = sched
    b.plant.start()
    actions = sorted(actions)
    ai = 0
    prev = -1
    ticks = 0
    seen = left = False
    ss = b.app.control.hand_down.cfg
    hand_down_s = ss.sync_max_s + ss.ramp_s + 0.002
    bound = 1.0 + ss.estimate_margin
    t_entry = -1.0
    sign = 0.0
    T_est_max = 0.0
    try:
        while b.plant.bench.t < SIM_S and b.step():
            t = b.plant.bench.t
            while ai < len(actions) and actions[ai][0] <= t:
                _, req, gear, torque = actions[ai]
                r = sc.requests
                r.request, r.target_gear, r.driver_torque_nm = req, gear, torque
                ai += 1
            a = b.app.state
            p = a.pout
            ph = p.phase
            if ph == _FAULT:
                assert p.clutch1_role == _OPEN and p.clutch2_role == _OPEN
                assert p.ps_role == int(PsRole.ZERO)
                assert a.i1_cmd == 0.0 and a.i2_cmd == 0.0
                k = seized_clutch(a.pin.fault_code)
                T_est = (a.pin.T_c1_est if k == 1 else a.pin.T_c2_est) if k else 0.0
                if prev != _FAULT:
                    t_entry, sign, T_est_max = t, (1.0 if T_est > 0.0 else -1.0), 0.0
                T_est_max = max(T_est_max, abs(T_est))
                T_ps = a.T_ps_cmd
                if k == 0 or not a.pin.inputs_valid or t - t_entry > hand_down_s:
                    assert T_ps == 0.0, (t, a.pin.fault_code, T_ps)
                else:
                    assert T_ps * sign >= 0.0 and abs(T_ps) <= bound * T_est_max + 1e-9, (t, T_ps, T_est_max)
                io = b.app.frames
                cmd = io.c_cmd.values
                assert cmd[io.o_m1] == 0.0 and cmd[io.o_m2] == 0.0
                assert cmd[io.o_pst] == pytest.approx(T_ps, abs=0.02)   # sent as requested (DBC LSB)
            if p.clutch1_role in _CAP and p.clutch2_role in _CAP:
                assert ph == _TP, (Phase(ph).name, p.clutch1_role, p.clutch2_role)
            seen |= ph == _FAULT
            if prev == _FAULT and ph != _FAULT:
                left = True
                assert ph == _NEUTRAL
                assert a.pin.driver_request == REQ_RESET_FAULT
                assert b.app.supervision.faults.latched == 0 and a.pin.inputs_valid
            prev = ph
            ticks += 1
    finally:
        b.close()
    assert b.plant.mode != 3, sc.reason          # PLANT_FAULT: an exception in the plant
    return ticks, seen, left


# no shrinking: every example is a bench run of seconds (a failing one shrank for minutes in
# CI); the printed failing example names its fault sequence and driver actions in full
@settings(max_examples=12, deadline=None, derandomize=True, phases=(HypothesisPhase.explicit, HypothesisPhase.generate),
          suppress_health_check=[HealthCheck.too_slow])
@given(events=st.lists(fault_events, min_size=1, max_size=3), actions=driver_actions)
def test_safety_invariants_under_random_faults_and_requests(events, actions):
    """Random fault sequences + random driver requests: invariants 1-4 hold on every tick."""
    assert _run(events, actions)[0] > 100


def test_checker_sees_fault_safe_and_its_documented_exit():
    """The invariant checker is exercised: a 100 ms cable cut in the torque phase drives the
    firmware into FAULT_SAFE, and RESET_FAULT after the cut takes it out into NEUTRAL."""
    ticks, seen, left = _run([FaultEvent("bus_cut", trigger="torque", delay_s=0.01, duration_s=0.1)],
                             [(1.7, REQ_RESET_FAULT, 0, 0.0)])
    assert seen and left
