"""The E2E_SM steady-state path (brdct_common/e2e_state_machine.py, E2EStateMachine.check: VALID
with an OK replacing an OK at the window top), behaviour the mutation run (scripts/mutation.sh,
docs/faults.md "Mutation results") found unpinned: the window keeps rolling on that path (an
ERROR leaves the window exactly window_size frames after it came), and the VALID limits are
applied on it too (a state entered under the looser INIT limits is left on the next OK)."""
from __future__ import annotations

from brdct_common.e2e_state_machine import E2EStateMachine, P_ERROR, P_OK, SM_INIT, SM_INVALID, SM_VALID

# the E2E_SM configuration record of tests/test_e2e_state_machine.py
from test_e2e_state_machine import Cfg


def test_an_error_leaves_the_window_after_window_size_frames_on_the_steady_path():
    """Window 3, VALID tolerating one ERROR: after the ERROR the next two OKs replace OKs (the
    steady path) and the ERROR is still counted; the third OK replaces it (ErrorCount 0, top back
    at the slot after it). A second ERROR after that is again the only one: still VALID."""
    sm = E2EStateMachine(Cfg(3, 1, 0, 1, 1, 1, 0))
    for s in (P_OK, P_OK, P_OK, P_OK):       # NODATA -> INIT (not recorded), INIT -> VALID, fill
        sm.check(s)
    assert sm.state == SM_VALID and sm.ok_count == 3 and sm.window_top == 0
    assert sm.check(P_ERROR) == SM_VALID and sm.error_count == 1 and sm.window_top == 1
    for top in (2, 0):
        assert sm.check(P_OK) == SM_VALID
        assert sm.error_count == 1 and sm.ok_count == 2 and sm.window_top == top
    assert sm.check(P_OK) == SM_VALID
    assert sm.error_count == 0 and sm.ok_count == 3 and sm.window_top == 1
    assert sm.check(P_ERROR) == SM_VALID and sm.error_count == 1


def test_valid_entered_under_the_init_limits_is_judged_by_the_valid_limits_on_the_next_ok():
    """INIT accepts one ERROR with two OKs (window 3), VALID accepts none: OK, ERROR, OK enter
    VALID with ErrorCount 1; the next OK replaces the first OK (the steady path, counts unchanged)
    and the VALID limits then say INVALID, counted as the third transition."""
    sm = E2EStateMachine(Cfg(3, 2, 1, 1, 0, 1, 0))
    assert sm.check(P_OK) == SM_INIT            # NODATA -> INIT, not recorded
    assert sm.check(P_OK) == SM_INIT
    assert sm.check(P_ERROR) == SM_INIT
    assert sm.check(P_OK) == SM_VALID
    assert sm.window_top == 0 and sm.window[0] == P_OK and sm.error_count == 1
    assert sm.check(P_OK) == SM_INVALID
    assert sm.state == SM_INVALID and sm.transitions == 3
    assert sm.ok_count == 2 and sm.error_count == 1 and sm.window_top == 1
