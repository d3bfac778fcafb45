"""Wear and spring-ageing faults on both packs (issue 11 sec 4): the fault schedule's
``clutch_wear`` and ``spring_ageing`` change the bench's pack, in the pack's own coordinate.

Before this fix the schedule set ``pack.touch_offset`` / ``pack.spring_preload_scale``, which only
the ball-ramp model reads: on the conventional pack both faults injected nothing (the campaign's
conventional rows for them measured a healthy pack)."""
from __future__ import annotations

import math

import pytest

from plant_sim.bench import Bench
from plant_sim.fault_injection import FaultEvent, FaultSchedule, parse_fault_spec
from plant_sim.params import load_variant
from plant_sim.scenarios import FirmwareView
from plant_sim.sensors import BenchSensors

VARIANTS = ("brdct", "conventional")


@pytest.fixture(scope="module", params=VARIANTS)
def bench(request):
    return Bench(load_variant(request.param))


def _inject(bench, ev: FaultEvent) -> FaultSchedule:
    """Fire ``ev`` (trigger time, delay 0, cleared after 1 s) through the schedule, as the plant
    process does."""
    ev.duration_s = 1.0
    p = bench.params
    sensors = BenchSensors(p.sensors, p.actuator.screw_lead)
    sched = FaultSchedule([ev])
    sched.update(0.0, bench, sensors, FirmwareView())
    assert ev.t_fired == 0.0
    return sched


def _clear(bench, sched: FaultSchedule) -> None:
    p = bench.params
    sched.update(2.0, bench, BenchSensors(p.sensors, p.actuator.screw_lead), FirmwareView())
    assert all(ev.t_cleared == 2.0 for ev in sched.events)


def _kiss_travel(pack, x_hi: float) -> float:
    """Release travel x_r [m] where N first exceeds 0, by bisection on the pack's N(x_r)."""
    lo, hi = 0.0, x_hi
    assert pack.normal_force(lo) == 0.0 and pack.normal_force(hi) > 0.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if pack.normal_force(mid) > 0.0:
            hi = mid
        else:
            lo = mid
    return hi


def _release_per_unit(pack) -> float:
    """Release travel [m] per unit of the pack's wear coordinate."""
    return pack.p.release_travel_per_rad if pack.variant == "brdct" else 1.0


def test_wear_shifts_the_torque_vs_actuator_position_curve_by_the_injected_wear(bench):
    """The clutch capacity mu R_c N(x_r) of the worn pack at x_r + shift is the new pack's at x_r
    (the whole curve moves out by the wear), and it is lower at every loaded position; clearing
    the fault restores the new pack exactly. Fails on the old code for the conventional pack
    (its N(x_r) ignored the injected offset)."""
    pack = bench.pack
    x_end = bench.params.actuator.travel_max
    xs = [x_end * k / 200 for k in range(201)]
    cap_new = [pack.R_c * pack.normal_force(x) for x in xs]
    kiss_new = _kiss_travel(pack, x_end)
    ev = FaultEvent("clutch_wear")
    sched = _inject(bench, ev)
    try:
        assert ev.value == pack.default_wear
        dx = ev.value * _release_per_unit(pack)              # the shift in actuator travel [m]
        assert dx > 5e-4
        assert _kiss_travel(pack, x_end) == pytest.approx(kiss_new + dx, abs=1e-9)
        for x, c in zip(xs, cap_new):
            if x + dx <= x_end:
                assert pack.R_c * pack.normal_force(x + dx) == pytest.approx(c, rel=1e-9, abs=1e-6)
            if c > 0.0:
                assert pack.R_c * pack.normal_force(x) < c
        # the load the actuator sees follows (the bench's substep uses load_force)
        x = kiss_new + 0.5 * dx
        assert pack.release_force(x, 0.0) < pack.release_force(x + dx, 0.0)
    finally:
        _clear(bench, sched)
    assert [pack.R_c * pack.normal_force(x) for x in xs] == cap_new


def test_default_wear_is_the_same_plate_travel_on_both_packs():
    """0.004 rad of theta_BR on the BR-DCT and 0.84 mm of release travel on the conventional pack
    both move the pressure plate's kiss point out by 0.21 mm (10 % of the 2.1 mm to it)."""
    br = Bench(load_variant("brdct")).pack
    cv = Bench(load_variant("conventional")).pack
    plate_br = br.rb_tan * br.default_wear                   # eq 5
    plate_cv = cv.default_wear / cv.p.lever_ratio
    assert plate_br == pytest.approx(plate_cv, rel=0.002)
    assert plate_cv == pytest.approx(0.1 * cv.p.xp_touch, rel=0.002)
    assert br.wear_unit.startswith("rad") and cv.wear_unit.startswith("m of release travel")


def test_spring_ageing_scales_the_return_spring_preload(bench):
    """Below the touch point the actuator holds the return spring alone; with the preload scaled
    by 0.7 the force there falls by 0.3 x preload (through the pack's lever and spring arms),
    over the whole open travel. Fails on the old code for the conventional pack."""
    pack = bench.pack
    kiss = _kiss_travel(pack, bench.params.actuator.travel_max)
    xs = [0.9 * kiss * k / 50 for k in range(51)]
    f_new = [pack.release_force(x, 0.0) for x in xs]
    sched = _inject(bench, FaultEvent("spring_ageing", value=0.7))
    try:
        f_aged = [pack.release_force(x, 0.0) for x in xs]
    finally:
        _clear(bench, sched)
    preload = pack.p.spring_preload
    for x, a, n in zip(xs, f_aged, f_new):
        if pack.variant == "conventional":
            expect = 0.3 * preload / pack.p.lever_ratio / pack.p.force_sensor_lever
        else:
            th = pack.theta_br(x)
            expect = 0.3 * preload * pack.spring_arm(th) / pack.force_arm(th) / pack.p.force_sensor_lever
        assert n - a == pytest.approx(expect, rel=1e-9)
    assert [pack.release_force(x, 0.0) for x in xs] == f_new


def test_conventional_attributes_are_the_validating_setters():
    """Setting ``touch_offset`` / ``spring_preload_scale`` directly (as older callers do on the
    BR-DCT pack) acts on the conventional pack too, through the same validation."""
    pack = Bench(load_variant("conventional")).pack
    x = 0.5 * (pack.p.xp_touch + pack.p.xp_max) * pack.p.lever_ratio
    n0 = pack.normal_force(x)
    pack.touch_offset = 0.001
    assert pack.normal_force(x + 0.001) == pytest.approx(n0, rel=1e-12)
    pack.touch_offset = 0.0
    assert pack.normal_force(x) == n0
    with pytest.raises(ValueError, match="clutch_wear"):
        pack.touch_offset = -0.001
    with pytest.raises(ValueError, match="spring_ageing"):
        pack.spring_preload_scale = 1.5


@pytest.mark.parametrize("kind,value,field", [
    ("clutch_wear", -0.001, "clutch_wear"), ("clutch_wear", math.inf, "clutch_wear"),
    ("spring_ageing", 1.2, "spring_ageing"), ("spring_ageing", -0.1, "spring_ageing"),
    ("spring_ageing", math.inf, "spring_ageing")])
def test_event_refuses_values_no_pack_can_take(kind, value, field):
    with pytest.raises(ValueError, match=f"FaultEvent {field}.*{value!r}".replace("(", r"\(")):
        FaultEvent(kind, value=value)


def test_cli_spec_errors_name_the_fault_and_value():
    with pytest.raises(ValueError, match="clutch_wear.*-0.5"):
        parse_fault_spec("clutch_wear,value=-0.5")
    with pytest.raises(ValueError, match="spring_ageing.*2.0"):
        parse_fault_spec("spring_ageing,trigger=torque,value=2")


@pytest.mark.parametrize("variant,value", [("conventional", 0.02), ("brdct", 0.2)])
def test_schedule_check_refuses_wear_beyond_the_pack_travel(variant, value):
    """A shift that puts the kiss point beyond the plate's end stop (conventional: 6 mm of release
    travel left after the 8.4 mm to the touch point) or the ramp's end (BR-DCT) is refused before
    the run, naming the fault, value, unit and pack; the pack is left as it was."""
    pack = Bench(load_variant(variant)).pack
    sched = FaultSchedule([FaultEvent("clutch_wear", value=value)])
    with pytest.raises(ValueError, match=rf"clutch_wear value {value!r} \[{pack.wear_unit}\].*{variant} pack"):
        sched.check(pack)
    assert pack.touch_offset == 0.0


def test_schedule_check_resolves_the_pack_default_and_leaves_the_pack_alone(bench):
    pack = bench.pack
    ev = FaultEvent("clutch_wear")
    assert math.isnan(ev.value)
    FaultSchedule([ev, FaultEvent("spring_ageing")]).check(pack)
    assert ev.value == pack.default_wear
    assert pack.touch_offset == 0.0 and pack.spring_preload_scale == 1.0


def test_plant_cli_refuses_a_wear_the_pack_cannot_take(capsys):
    from plant_sim.cli import main
    rc = main(["--scenario", "upshift-validation", "--variant", "conventional", "--fault", "clutch_wear,value=0.03",
               "--bus", "virtual", "--channel", "wear-cli-test"])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "clutch_wear value 0.03" in err[0] and "conventional pack" in err[0]
