"""The lock-up's extra clamp (control.Control._lockup_clamp_factor, docs/control.md) acts only
where the facing cannot close the slip with the HOLD clamp, both variants, in-process bench:

- the nominal standstill lock-up of ``upshift-validation`` (LAUNCH ends at its first tick, the
  clutch enters LOCKUP open and first travels to the disk) keeps factor 1 in every tick, and the
  drive line up to the up-shift request is the same, bit for bit, as with the clamp switched off
  (before it existed). With the factor 1.3-1.4 the clamp had left there, the gear-1 clutch no
  longer slipped through the drive-shaft wind-up after lock-up, the shuffle lasted into the
  conventional up-shift's torque phase and the slip guard saw tie-ups (test_slip_guard.py);
- the hot-disk launch (+450 K on the clutch-1 facing, the fault campaign's ``hot_disk`` row, mu
  ~0.15 where the clamp assumes 0.3), which the clamp was made for, still locks up within the
  LOCKUP limit with a factor above 1 (or the mu adaptation's lower mu_hold), and the same run
  with both switched off ends in FAULT_SAFE with LOCKUP_TIMEOUT (code 2): the clamp is what
  saves it.

"Switched off" is the calibration's bound: ``lockup_boost_max`` 1 on the running firmware.
"""
from __future__ import annotations

import math

import pytest

from firmware_py.fault_monitor import FAULT_PHASE_TIMEOUT
from firmware_py.phases import AbortReason, Phase
from plant_sim.fault_injection import FaultEvent, campaign_scenario
from tools.run.inprocess import InProcessBench

PH_LOCKUP = int(Phase.LOCKUP)
PH_ENGAGED = int(Phase.ENGAGED)
PH_FAULT = int(Phase.FAULT_SAFE)
PH_PRESELECT = int(Phase.PRESELECT)


def _standstill_run(variant: str, clamp: bool):
    """Launch + standstill lock-up + ENGAGED in gear 1, until the up-shift's PRESELECT: the
    plant's truth per tick and the clamp factor of every LOCKUP/ENGAGED tick."""
    bench = InProcessBench("upshift-validation", variant=variant)
    ctl = bench.app.control
    if not clamp:
        ctl._boost_max = 1.0
    st = bench.app.state
    p = bench.plant.bench
    truth, factors, phases = [], [], []
    try:
        while bench.step():
            ph = st.pout.phase
            if ph == PH_PRESELECT:
                break
            truth.append((p.w_ps, p.w_d, p.T_c1, p.N1, p.stuck1))
            phases.append(ph)
            if ph in (PH_LOCKUP, PH_ENGAGED):
                factors.append(ctl.lockup_boost)
    finally:
        bench.close()
    return truth, factors, phases


@pytest.mark.parametrize("variant", ["brdct", "conventional"])
def test_nominal_standstill_lockup_is_the_same_as_without_the_extra_clamp(variant):
    truth, factors, phases = _standstill_run(variant, clamp=True)
    truth_off, _, phases_off = _standstill_run(variant, clamp=False)
    assert PH_LOCKUP in phases and PH_ENGAGED in phases          # the lock-up happened
    n_lockup = phases.count(PH_LOCKUP)
    assert n_lockup * 0.0005 > 0.1                  # the 125-135 ms standstill lock-up (> the 80 ms delay)
    assert set(factors) == {1.0}
    assert phases == phases_off
    assert truth == truth_off                       # bit for bit up to the up-shift's PRESELECT


def _hot_disk_lockup(variant: str, clamp: bool):
    """The campaign's hot_disk row at launch, up to the end of the standstill LOCKUP: (final phase,
    LOCKUP duration [s], factor at the end, fault code, abort reason, clutch 1's mu factor at the
    end). ``clamp`` False switches
    off both ways to more clamp at low mu: the lock-up's growing factor and the mu adaptation
    (which lowers mu_hold once a slip episode saw the low mu)."""
    bench = InProcessBench("upshift-validation", variant=variant)
    ev = FaultEvent("hot_disk", trigger="launch", delay_s=0.03, duration_s=math.inf, clutch=1, value=math.nan)
    sc = campaign_scenario([ev])
    bench.plant.scenario = sc
    bench.plant.fault_schedule = sc.fault_schedule
    bench.plant.start()
    ctl = bench.app.control
    if not clamp:
        ctl._boost_max = 1.0
        ctl.mu_adapt.enabled = False
    st = bench.app.state
    t_lockup = 0.0
    seen_lockup = False
    b_end = 1.0
    try:
        while bench.step() and bench.plant.bench.t < 1.0:
            ph = st.pout.phase
            if ph == PH_LOCKUP:
                seen_lockup = True
                t_lockup += 0.0005
                b_end = ctl.lockup_boost
            elif seen_lockup:
                break
        code = bench.app.supervision.faults.status_code
        abort = int(st.pout.last_abort_reason)
        k1 = ctl.mu_adapt.k1
    finally:
        bench.close()
    return ph, t_lockup, b_end, code, abort, k1


@pytest.mark.parametrize("variant", ["brdct", "conventional"])
def test_hot_disk_launch_locks_up_with_the_extra_clamp_and_times_out_without(variant):
    ph, t_lock, b_end, code, _, k1 = _hot_disk_lockup(variant, clamp=True)
    assert ph == PH_ENGAGED, (Phase(ph).name, code)
    # the clamp acted: the factor grew, or the adaptation had already lowered mu_hold (the
    # BR-DCT's episodes see the faded facing within the lock-up and lock it before the factor's delay)
    assert b_end > 1.2 or k1 < 0.9
    ph_off, t_off, b_off, code_off, abort_off, _ = _hot_disk_lockup(variant, clamp=False)
    assert b_off == 1.0
    assert ph_off == PH_FAULT and code_off == FAULT_PHASE_TIMEOUT
    assert AbortReason(abort_off) == AbortReason.LOCKUP_TIMEOUT
    assert t_lock < t_off                          # locked before the limit that ended the other run


def test_the_growing_clamp_factor_is_allocation_free():
    """The hot-disk launch's LOCKUP, every firmware tick traced by the allocation checker
    (tests/_alloc.py, as tests/test_tick_allocation_trace.py): the kiss-point clock and the
    growing factor (nominal runs no longer reach that branch) create nothing in the tick."""
    from _alloc import TickAllocationChecker, register_codec_sources
    from test_tick_allocation_trace import KNOWN, TracedRun

    chk = TickAllocationChecker(allow=KNOWN)
    run = TracedRun(chk)
    bench = InProcessBench("upshift-validation", variant="brdct")
    register_codec_sources(bench.fw_node.codebook)
    ev = FaultEvent("hot_disk", trigger="launch", delay_s=0.03, duration_s=math.inf, clutch=1, value=math.nan)
    sc = campaign_scenario([ev])
    bench.plant.scenario = sc
    bench.plant.fault_schedule = sc.fault_schedule
    bench.plant.start()
    ctl = bench.app.control
    st = bench.app.state
    hook = lambda fw, t, k: run.tick(bench, t, k)  # noqa: E731
    try:
        while bench.step(hook) and not (st.pout.phase == PH_ENGAGED and ctl.lockup_boost > 1.0):
            pass
    finally:
        bench.close()
    assert ctl.lockup_boost > 1.2                   # the growth branch ran
    assert run.by_phase["LOCKUP"] > 400
    chk.assert_clean()
