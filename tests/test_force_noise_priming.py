"""The force-sensor noise check primes on the first readings (fault_monitor._force_sensor).

Found by the fault_monitor mutation run: the first valid reading was differenced against the
reset value 0 N, so a clutch already clamped when the sensors first became valid (a firmware
restart while driving) read as a kN force step and latched FAULT_FORCE_NOISY."""
import pytest

from firmware_py import fault_monitor as fm
from firmware_py.cli import DEFAULT_STRATEGY
from firmware_py.strategy import load_strategy

STRATEGY = load_strategy(DEFAULT_STRATEGY)
TICK = 0.0005


def _run(f1_of_tick, n=200):
    f = fm.FaultMonitor(STRATEGY, TICK)
    for i in range(n):
        f.update(True, 1000, 1000, f1_of_tick(i), 100.0 + (i % 7) * 0.6, 50.0, True)
        if f.finish_tick():
            return f, i
    return f, None


@pytest.mark.parametrize("clamp_N", [800.0, 1500.0, 1950.0])
def test_clamped_clutch_at_first_valid_reading_is_not_noise(clamp_N):
    """A steady, live clamp force (up to just below force_plausible_max_N) from the very first
    valid reading: no noise fault, and the noise EWMA stays at the level of the sensor's own ripple, not of the clamp force."""
    f, latched_at = _run(lambda i: clamp_N + 0.2 * (i % 3))
    assert latched_at is None, f"latched {f.latched} at tick {latched_at}"
    assert f.dF_ewma_max[0] < 1.0


def test_noisy_sensor_still_latches_after_priming():
    """A sensor whose reading jumps by 60 N every tick is still found noisy: priming only skips
    the two readings that have no predecessor."""
    f, latched_at = _run(lambda i: 1500.0 + (60.0 if i % 2 else -60.0))
    assert f.latched == fm.FAULT_FORCE_NOISY1 and latched_at is not None
