"""Recovery from FAULT_SAFE needs a new RESET_FAULT (phases.py ``recovery_permitted``, row 51).

The request is edge-triggered like LAUNCH and the shifts: a RESET_FAULT still held from the last
recovery must not clear a later FAULT_SAFE on its own once the fault goes away (it did: the
recovery was level-triggered, found by the phases.py mutation run)."""
from firmware_py.phases import DriverRequest, Phase
from test_phases import Rig, _recovery_ready


def _fault(r: Rig, code: int = 2, ticks: int = 3) -> None:
    r.i.fault_code = code
    r.tick(ticks)
    assert r.o.phase == Phase.FAULT_SAFE


def test_held_reset_does_not_recover_a_second_fault():
    """Recover with RESET_FAULT, keep it held, a new fault comes and goes: FAULT_SAFE holds."""
    r = Rig()
    _fault(r)
    _recovery_ready(r)
    r.tick()
    assert r.o.phase == Phase.NEUTRAL
    _fault(r)                         # RESET_FAULT still held
    r.i.fault_code = 0
    r.stays(Phase.FAULT_SAFE, 0.5)


def test_released_and_repeated_reset_recovers_the_second_fault():
    """The same, but the driver releases RESET_FAULT and sends it again: NEUTRAL."""
    r = Rig()
    _fault(r)
    _recovery_ready(r)
    r.tick()
    _fault(r)
    r.i.fault_code = 0
    r.i.driver_request = DriverRequest.NONE
    r.tick()
    assert r.o.phase == Phase.FAULT_SAFE
    r.i.driver_request = DriverRequest.RESET_FAULT
    r.tick()
    assert r.o.phase == Phase.NEUTRAL


def test_reset_held_through_the_fault_recovers_once_it_clears():
    """A RESET_FAULT pressed while the fault is still present was not consumed: the machine
    recovers on the first tick the fault is gone."""
    r = Rig()
    _fault(r)
    _recovery_ready(r)
    r.i.fault_code = 2
    r.stays(Phase.FAULT_SAFE, 0.1)
    r.i.fault_code = 0
    r.tick()
    assert r.o.phase == Phase.NEUTRAL
