"""Property test of the fault detection (issue 11 sec 5): hypothesis draws a safety-relevant
fault (kind, magnitude, phase, delay after the phase trigger, clutch as in the campaign), the
variant and a mu-model error (MuModelError, relative, in the tie-up experiment's range); on the
lockstep bench the firmware must reach the safe state (FAULT_SAFE, both clutches < 1 Nm, PS
request 0; a seized clutch exempt) with a code docs/faults.md lists for that fault, and lost
encoder pulses / a seized actuator within the issue's 10 ms / 20 ms."""
from __future__ import annotations

from hypothesis import HealthCheck, Phase, given, settings, strategies as st

from firmware_py import fault_monitor as fm
from tools.analysis import fault_campaign as fc


def _per_clutch(*codes1):
    return lambda k: {c + k - 1 for c in codes1}


#: codes that may be the first (latched) one for each fault on clutch k (docs/faults.md rows)
DETECTING = {
    "encoder_loss": _per_clutch(fm.FAULT_ENC_FORCE1, fm.FAULT_POS_FORCE1),
    "actuator_stall": _per_clutch(fm.FAULT_ACT_SEIZED1, fm.FAULT_ACT_STALL1),
    "force_stuck": _per_clutch(fm.FAULT_FORCE_STUCK1),
    "force_saturate": _per_clutch(fm.FAULT_FORCE1, fm.FAULT_ENC_FORCE1),
    "force_noise": _per_clutch(fm.FAULT_FORCE_NOISY1, fm.FAULT_ENC_FORCE1),
}
#: magnitudes drawn per kind (FaultEvent.value units; None: the kind has none)
VALUES = {"encoder_loss": st.floats(20000.0, 80000.0), "force_noise": st.floats(100.0, 300.0),
          "actuator_stall": st.none(), "force_stuck": st.none(), "force_saturate": st.none()}
LIMIT_MS = {"encoder_loss": 10.0, "actuator_stall": 20.0}


@st.composite
def faults(draw):
    kind = draw(st.sampled_from(sorted(DETECTING)))
    return (kind, draw(VALUES[kind]), draw(st.sampled_from(fc.PHASES)), draw(st.floats(0.0, 0.06)),
            draw(st.sampled_from(fc.VARIANTS)), draw(st.floats(-0.2, 0.2)))


# no shrinking: every example is a campaign run of seconds (CI spent over 5 min shrinking a
# failing one); the printed example names the fault, magnitude, phase, delay, variant and error
@settings(max_examples=6, deadline=None, derandomize=True, phases=(Phase.explicit, Phase.generate),
          suppress_health_check=[HealthCheck.too_slow])
@given(fault=faults())
def test_safe_state_with_a_documented_code(fault):
    kind, value, phase, delay, variant, mu_err = fault
    row = fc.run_case(kind, phase, variant, delay_s=delay, value=value, mu_model_error=mu_err)
    assert not row.crash, row.error
    assert row.detected and row.reaction.startswith(fc.SAFE), row
    assert row.code in DETECTING[kind](row.clutch), (row.code, row.code_name)
    assert row.safe_state, row
    if kind in LIMIT_MS:
        assert row.detection_ms <= LIMIT_MS[kind], row.detection_ms
