"""DBC value tables as IntEnums. GENERATED from dbc/brdct_bench.dbc by
`python -m brdct_common.dbc_values`; do not edit (tests/test_dbc_values.py checks it)."""
from __future__ import annotations

from enum import IntEnum


class Phase(IntEnum):
    """TCU_STATUS.Phase."""

    NEUTRAL = 0
    LAUNCH = 1
    ENGAGED = 2
    PRESELECT = 3
    TORQUE_PHASE = 4
    INERTIA_PHASE = 5
    LOCKUP = 6
    FAULT_SAFE = 7
    EXPERIMENT = 8
    INIT = 9


class DriverRequest(IntEnum):
    """BENCH_DRIVER_REQUEST.Request."""

    NONE = 0
    LAUNCH = 1
    DRIVE = 2
    UPSHIFT = 3
    DOWNSHIFT = 4
    NEUTRAL = 5
    RESET_FAULT = 6


class ScenarioCommand(IntEnum):
    """BENCH_SCENARIO_CTRL.Command."""

    IDLE = 0
    START = 1
    STOP = 2


class ExperimentId(IntEnum):
    """BENCH_SCENARIO_CTRL.ExperimentId."""

    NONE = 0
    LAUNCH_FORWARD = 1
    LAUNCH_BACKWARD = 2
    UPSHIFT_VALIDATION = 3
    TIEUP = 4
    DEMO = 5
    FAULT_CAMPAIGN = 6


class TieupProtocol(IntEnum):
    """BENCH_SCENARIO_CTRL.TieupProtocol."""

    PAPER = 0
    LEGACY = 1


class PsMode(IntEnum):
    """TCU_ACTUATOR_CMD.PS_Mode."""

    OFF = 0
    TORQUE = 1
    SPEED = 2


class ActuatorDriverMode(IntEnum):
    """TCU_ACTUATOR_CMD.C1_Mode."""

    RETRACT = 0
    CURRENT = 1
    HOLD = 2


class PlantMode(IntEnum):
    """BENCH_STATUS.PlantMode."""

    IDLE = 0
    RUNNING = 1
    FINISHED = 2
    FAULT = 3
    STOPPING = 4


__all__ = ['Phase', 'DriverRequest', 'ScenarioCommand', 'ExperimentId', 'TieupProtocol', 'PsMode', 'ActuatorDriverMode', 'PlantMode']
