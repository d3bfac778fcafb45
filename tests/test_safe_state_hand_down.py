"""FAULT_SAFE's PS torque request with a clutch that cannot open (firmware_py/safe_state.py).

A seized actuator leaves its clutch clamped. The safe state's PS request then syncs the PS to that
clutch (small slip rate at lock) and hands the torque down to zero along a ramp, instead of a step
to zero that lets the wound-up drive line ring through the closed clutch. Checked on a toy PS +
seized clutch (the controller's own behaviour, bounds and refusals) and on the campaign bench
(the seized on-coming clutch in the inertia phase, both variants, against the figures before
issue 11's changes: "no row may get worse").
"""
from __future__ import annotations

import math

import pytest

from firmware_py.cli import DEFAULT_STRATEGY
from firmware_py.phases import PhaseInputs
from firmware_py.safe_state import SeizedClutchHandDown, seized_clutch
from firmware_py.strategy import load_strategy
from tools.analysis import fault_campaign as fc

DT = 0.0005
J_PS = 0.15
CFG = load_strategy(DEFAULT_STRATEGY).safe_state


class ToyPsOnSeizedClutch:
    """PS inertia J_PS on clutch 2, seized at capacity ``T_cap``; the clutch shaft turns at a
    fixed speed (the vehicle's inertia is large). The firmware's estimate is the capacity times
    (1 + ``est_error``) while slipping (eq 34 on the conventional pack) and what the clutch
    transmits once locked."""

    def __init__(self, T_cap: float, slip0: float, est_error: float = 0.0, w_c: float = 20.0):
        self.T_cap = T_cap
        self.w_c = w_c
        self.w_ps = w_c + slip0
        self.err = est_error
        self.locked = abs(slip0) < 1e-9
        self.T_c = T_cap if slip0 > 0 else -T_cap
        self.pin = PhaseInputs()
        self.pin.inputs_valid = True
        self.pin.fault_code = 34
        self._publish()

    def _publish(self) -> None:
        p = self.pin
        p.w_ps, p.w_c2 = self.w_ps, self.w_c
        p.T_c2_est = self.T_c * (1.0 + self.err) if not self.locked else self.T_c

    def step(self, T_ps: float) -> None:
        if self.locked:
            if abs(T_ps) <= self.T_cap:
                self.T_c = T_ps                      # shaft speed fixed: the clutch carries T_ps
            else:
                self.locked = False
        if not self.locked:
            slip = self.w_ps - self.w_c
            self.T_c = math.copysign(self.T_cap, slip if slip != 0.0 else T_ps)
            w_new = self.w_ps + (T_ps - self.T_c) / J_PS * DT
            if (w_new - self.w_c) * slip <= 0.0 and slip != 0.0:
                w_new = self.w_c                     # slip crosses zero: the seized clamp holds
                self.locked = True
                self.T_c = T_ps
            self.w_ps = w_new
        self._publish()


def _run(toy: ToyPsOnSeizedClutch, hd: SeizedClutchHandDown, T_prev: float, ticks: int):
    out = []
    T = T_prev
    for _ in range(ticks):
        T = hd.step(toy.pin, T)
        out.append((T, toy.w_ps - toy.w_c, toy.pin.T_c2_est, hd.stage, toy.locked))
        toy.step(T)
    return out


def test_codes_of_an_actuator_that_cannot_move_name_its_clutch():
    assert [seized_clutch(c) for c in (26, 33, 27, 34)] == [1, 1, 2, 2]
    assert [seized_clutch(c) for c in (0, 2, 10, 24, 31, 32, 35, 36)] == [0] * 8


@pytest.mark.parametrize("code", [0, 2, 11, 25, 32, 36])
def test_any_other_fault_requests_zero(code):
    """Only a clutch that cannot open gets a hand-down; every other safe state steps to zero."""
    toy = ToyPsOnSeizedClutch(40.0, 20.0)
    toy.pin.fault_code = code
    hd = SeizedClutchHandDown(CFG, J_PS, DT)
    assert all(r[0] == 0.0 for r in _run(toy, hd, 30.0, 200))


def test_seized_open_clutch_has_nothing_to_hand_down():
    """A clutch seized carrying less than torque_min_Nm: zero at once (no PS flare)."""
    toy = ToyPsOnSeizedClutch(0.5 * CFG.torque_min_Nm, 20.0)
    hd = SeizedClutchHandDown(CFG, J_PS, DT)
    assert all(r[0] == 0.0 for r in _run(toy, hd, 30.0, 200))


def test_invalid_inputs_drop_the_request_to_zero_for_good():
    """Speeds and estimates not trusted: zero that tick, and no hand-down resumes afterwards."""
    toy = ToyPsOnSeizedClutch(40.0, 20.0)
    hd = SeizedClutchHandDown(CFG, J_PS, DT)
    assert any(r[0] > 0.0 for r in _run(toy, hd, 30.0, 40))
    toy.pin.inputs_valid = False
    assert hd.step(toy.pin, hd.T_cmd) == 0.0
    toy.pin.inputs_valid = True
    assert all(r[0] == 0.0 for r in _run(toy, hd, 0.0, 200))


@pytest.mark.parametrize("est_error", [0.0, 0.4, -0.3])
def test_sync_locks_gently_then_hands_down_to_zero(est_error):
    """Slipping at 20 rad/s on 40 Nm: the PS is pulled onto the clutch with a small slip rate at
    lock (the clutch torque meets the locked torque without a step), also with the estimate 40 %
    high or 30 % low (the slip-rate integral); then the request falls monotonically to zero
    within ramp_s; it stays within (1 + estimate_margin) x the estimate and never changes sign."""
    toy = ToyPsOnSeizedClutch(40.0, 20.0, est_error=est_error)
    hd = SeizedClutchHandDown(CFG, J_PS, DT)
    rows = _run(toy, hd, -6.5, int((CFG.sync_max_s + CFG.ramp_s + 0.1) / DT))
    T = [r[0] for r in rows]
    assert all(0.0 <= t <= (1.0 + CFG.estimate_margin) * max(r[2] for r in rows) + 1e-12 for t in T)
    i_lock = next(i for i, r in enumerate(rows) if r[4])
    assert i_lock * DT < CFG.sync_max_s                       # locked by the sync, not by its time limit
    # slip rate over the last 5 ms before lock: a few times sync_decel_min, not the ~130 rad/s^2
    # a step to zero would give (40 Nm / 0.15 kg m^2 = 267 rad/s^2)
    rate = abs(rows[i_lock - 10][1] - rows[i_lock - 1][1]) / (9 * DT)
    assert rate < 4.0 * CFG.sync_decel_min_rad_s2, rate
    # the torque step at lock: the clutch carried the capacity, now it carries the request
    assert abs(40.0 - T[i_lock]) < 0.25 * 40.0, T[i_lock]
    i_ramp = next(i for i, r in enumerate(rows) if r[3] == 2)
    ramp = T[i_ramp:]
    assert all(b <= a + 1e-12 for a, b in zip(ramp, ramp[1:]))
    i_zero = next(i for i, t in enumerate(T) if i > i_ramp and t == 0.0)
    assert (i_zero - i_ramp) * DT == pytest.approx(CFG.ramp_s, abs=2 * DT)
    assert all(t == 0.0 for t in T[i_zero:])


def test_locked_at_entry_hands_down_from_the_present_request():
    """Seized while holding (locked): start from the request the PS has (20 Nm), never from the
    estimate (48 Nm, a clamp's capacity on the conventional pack), then ramp to zero."""
    toy = ToyPsOnSeizedClutch(48.0, 0.0)
    toy.pin.T_c2_est = 48.0
    hd = SeizedClutchHandDown(CFG, J_PS, DT)
    T0 = hd.step(toy.pin, 20.0)
    assert T0 == pytest.approx(20.0)
    toy.step(T0)
    rows = _run(toy, hd, T0, int((CFG.ramp_s + 0.01) / DT))
    assert max(r[0] for r in rows) <= 20.0 and rows[-1][0] == 0.0


def test_leaving_fault_safe_resets_the_hand_down():
    """reset() (the Control calls it outside FAULT_SAFE): the next FAULT_SAFE starts afresh."""
    toy = ToyPsOnSeizedClutch(40.0, 20.0)
    hd = SeizedClutchHandDown(CFG, J_PS, DT)
    toy.pin.inputs_valid = False
    assert hd.step(toy.pin, 10.0) == 0.0          # done: zero for the rest of this FAULT_SAFE
    hd.reset()
    toy.pin.inputs_valid = True
    assert hd.step(toy.pin, 10.0) > 0.0


@pytest.mark.parametrize("variant, before_Nm", [("brdct", -7.7), ("conventional", -10.0)])
def test_seized_oncoming_clutch_in_the_inertia_phase_does_not_ring_the_drive_line(variant, before_Nm):
    """The campaign row: clutch 2 seizes in the inertia phase. Detected (code 34) within 20 ms,
    the PS handed down to zero, and the peak negative clutch torque no worse than before issue
    11's changes (15feb5c: -7.7 Nm BR-DCT, -10.0 Nm conventional; with a step to zero it was
    -14.5 / -30.9 Nm on e74804f)."""
    row = fc.run_case("actuator_stall", "inertia", variant)
    assert row.code == 34 and row.detection_ms <= 20.0, row
    assert row.safe_state, row
    assert row.peak_negative_torque_Nm >= before_Nm, row.peak_negative_torque_Nm


@pytest.mark.pure_only("switches the hand-down off by replacing a method, which compiled code never looks up")
def test_the_bench_check_sees_the_step_to_zero(monkeypatch):
    """Counter-check of the test above: with the hand-down replaced by the old step to zero, the
    conventional row rings again (peak below -20 Nm), so the bound above measures the hand-down."""
    monkeypatch.setattr(SeizedClutchHandDown, "step", lambda self, pin, T_prev: 0.0)
    row = fc.run_case("actuator_stall", "inertia", "conventional")
    assert row.code == 34 and row.peak_negative_torque_Nm < -20.0, row.peak_negative_torque_Nm
