"""Facing friction mu(surface temperature, sliding speed, contact pressure), the two-node thermal
model and the seeded bench spread (plant_sim.friction, .thermal, .variation); each test names
the physics it checks."""
from __future__ import annotations

import dataclasses
import math
import re

import pytest

from brdct_common.paramfile import ParamError
from plant_sim.bench import Bench
from plant_sim.friction import FacingFriction
from plant_sim.params import load_bench_params, load_variant, VARIANT_FILES
from plant_sim.scenarios import make_scenario
from plant_sim.thermal import ClutchThermal, node_constants
from plant_sim.variation import (LEVER_MAP_TOL, SPRING_RATE_TOL, TOUCH_POINT_TOL_M, BenchVariation,
                                 sample_variation, with_spread)
from tests._alloc import assert_allocation_free


@pytest.fixture(scope="module")
def brdct():
    return load_variant("brdct")


@pytest.fixture(scope="module")
def conventional():
    return load_variant("conventional")


@pytest.fixture()
def fr(brdct):
    return FacingFriction(brdct.friction, brdct.pack.R_c)


# ---------------------------------------------------------------------------------------------
# friction coefficient
def test_mu_falls_with_surface_temperature_and_sharply_above_the_fade_onset(brdct, fr):
    """Loughborough pin-on-disc: kinetic mu falls with rising contact temperature; Senatore et al.:
    above 250-300 degC the phenolic binder decomposes and mu declines sharply. The slope above
    temp_fade (250 degC) is several times the slope below it."""
    slip, n = 15.0, 2000.0
    t_fade = brdct.friction.temp_fade
    mus = [fr.kinetic(slip, t, n) for t in (40.0, 100.0, 150.0, 200.0, 240.0)]
    assert all(a > b for a, b in zip(mus, mus[1:]))
    slope_below = (fr.kinetic(slip, t_fade - 100.0, n) - fr.kinetic(slip, t_fade, n)) / 100.0
    slope_above = (fr.kinetic(slip, t_fade, n) - fr.kinetic(slip, t_fade + 50.0, n)) / 50.0
    assert slope_above > 5.0 * slope_below > 0.0
    assert fr.kinetic(slip, 300.0, n) < 0.8 * fr.kinetic(slip, 100.0, n)


def test_mu_falls_with_sliding_speed_and_contact_pressure(brdct, fr):
    """Loughborough pin-on-disc: kinetic mu falls with slip speed (here the sliding speed |slip| R_c);
    and with contact pressure p = N / A_face (assumed sign, [friction] comments)."""
    speeds = (0.0, 5.0, 20.0, 40.0, 100.0)                      # rad/s
    mus = [fr.kinetic(s, 60.0, 2000.0) for s in speeds]
    assert all(a > b for a, b in zip(mus, mus[1:]))
    assert mus[0] - mus[-1] > 0.08 * mus[0]                      # a visible fall over 0..9 m/s
    loads = (100.0, 1000.0, 4000.0, 12000.0)                     # N
    mus_p = [fr.kinetic(20.0, 60.0, n) for n in loads]
    assert all(a > b for a, b in zip(mus_p, mus_p[1:]))
    # p = N / A with A = pi (r_o^2 - r_i^2) of the 111.2 / 74.2 mm ring
    assert fr.contact_pressure(4000.0) == pytest.approx(4000.0 / (math.pi * (0.1112 ** 2 - 0.0742 ** 2)))


def test_static_exceeds_kinetic_and_bounds_hold(brdct, fr):
    """Stick-slip: the breakaway coefficient (Karnopp stick test) is the zero-speed kinetic mu
    times static_over_kinetic > 1, above the kinetic mu at any slip; mu stays inside its bounds
    even for an absurd temperature."""
    for t in (20.0, 100.0, 260.0):
        assert fr.static(t, 3000.0) == pytest.approx(fr.kinetic(0.0, t, 3000.0) * brdct.friction.static_over_kinetic)
        assert fr.static(t, 3000.0) > fr.kinetic(5.0, t, 3000.0)
    assert fr.kinetic(10.0, 1000.0, 3000.0) == brdct.friction.mu_min
    fr.offset = 1.0
    assert fr.kinetic(10.0, 40.0, 3000.0) == brdct.friction.mu_max


def test_facing_ring_matches_the_effective_radius(brdct):
    """Uniform wear: R_c = (r_o + r_i) / 2 = 92.7 mm (Table 2); the loader enforces it."""
    f = brdct.friction
    assert 0.5 * (f.facing_outer_radius + f.facing_inner_radius) == pytest.approx(brdct.pack.R_c, rel=1e-3)


def test_friction_and_thermal_per_substep_code_is_allocation_free(brdct, fr):
    """The bench calls mu and the thermal step every sub-step for both clutches: no containers."""
    th = ClutchThermal(brdct.thermal, brdct.friction)

    def tick(k):
        fr.kinetic(10.0 + 0.001 * k, 60.0, 2500.0)
        fr.static(60.0, 2500.0)
        th.step(3000.0, 0.00025)

    assert_allocation_free(tick)


# ---------------------------------------------------------------------------------------------
# thermal model
def test_friction_power_heats_the_surface_faster_than_the_body(brdct):
    """Friction power enters the thin surface layer: in a 1 s, 4 kW slip (a launch's power) the
    surface rises many times more than the plate body, and its lead approaches P / G_sb."""
    th = ClutchThermal(brdct.thermal, brdct.friction)
    for _ in range(4000):
        th.step(4000.0, 0.00025)
    d_s, d_b = th.T_s - th.ambient, th.T_b - th.ambient
    assert d_s > 3.0 * d_b > 0.0
    assert th.T_s - th.T_b == pytest.approx(4000.0 / th.g_sb, rel=0.15)


def test_thermal_energy_balance_heat_in_equals_stored_plus_convected(brdct):
    """First law of the two-node model: heat in = change of stored heat + heat convected."""
    th = ClutchThermal(brdct.thermal, brdct.friction)
    th.reset(90.0)                    # warm start: convects while it heats
    e0 = th.stored()
    for k in range(20000):
        th.step(2500.0 if k < 8000 else 0.0, 0.00025)
    assert th.heat_out > 0.0
    assert th.heat_in == pytest.approx(th.stored() - e0 + th.heat_out, rel=1e-9)


def test_thermal_constants_from_the_plate_geometry(brdct):
    """C_s = rho c A_h delta_s with A_h = 2 facing sides, C_s + C_b = m c, G_sb = k A_h / (half
    thicknesses), hA = h A: the values the parameter file comments quote."""
    c_s, c_b, g, ha = node_constants(brdct.thermal, brdct.friction)
    th = brdct.thermal
    area = 2.0 * brdct.friction.facing_area
    assert c_s == pytest.approx(th.plate_density * th.plate_heat_capacity * area * th.surface_layer)
    assert c_s + c_b == pytest.approx(th.body_mass * th.plate_heat_capacity)
    assert 100.0 < g < 1000.0 and 0.1 < c_s / g < 1.0          # surface time constant 0.1..1 s
    assert ha == pytest.approx(th.convection * th.convection_area)


# ---------------------------------------------------------------------------------------------
# spread and tolerances
def test_spread_is_reproducible_from_its_seed_and_off_by_default(brdct):
    """Seeded spread: the same seed gives the same draw, another seed another; the shipped
    parameters and the paper scenarios carry no variation; Bench levels are 1 without it."""
    a, b, c = sample_variation(7, brdct), sample_variation(7, brdct), sample_variation(8, brdct)
    assert a == b and a != c
    assert brdct.variation is None and with_spread(brdct, None) is brdct
    nominal = Bench(brdct)
    assert nominal.friction1.level == 1.0 and nominal.friction2.level == 1.0
    varied = Bench(with_spread(brdct, 7))
    assert varied.friction1.level == pytest.approx(a.mu_part_1 * a.mu_run)
    assert varied.friction2.level == pytest.approx(a.mu_part_2 * a.mu_run)
    assert varied.friction1.level != varied.friction2.level          # part-to-part, per clutch
    from plant_sim.scenarios import SHIFT_DISK_TEMP_C
    assert make_scenario("launch-forward").disk_temp_c is None          # launch: bench ambient
    for name in ("upshift-validation", "tieup"):                         # shifts: a working clutch
        assert make_scenario(name).disk_temp_c == SHIFT_DISK_TEMP_C
    assert make_scenario("tieup", disk_temp_c=150.0).disk_temp_c == 150.0
    with pytest.raises(ValueError, match="disk_temp_c 900"):
        make_scenario("tieup", disk_temp_c=900.0)


def test_spread_of_mu_level_has_the_stated_sigma(brdct):
    """Part-to-part mu level: over 400 seeds the sample standard deviation of mu_part_1 is the
    file's mu_part_sigma (5 %) within sampling error, centred on 1."""
    import numpy as np
    xs = np.array([sample_variation(s, brdct).mu_part_1 for s in range(400)])
    assert abs(xs.mean() - 1.0) < 0.01
    assert xs.std() == pytest.approx(brdct.friction.part_sigma, rel=0.15)


@pytest.mark.parametrize("variant", ["brdct", "conventional"])
def test_tolerances_move_the_touch_point_by_at_most_0_2_mm(variant):
    """Touch point +-0.2 mm of pressure-plate travel x_p, spring rates +-5 %, lever map +-2 %,
    over 200 seeds; the band is used (max shift > 0.15 mm)."""
    p = load_variant(variant)
    shifts = []
    for seed in range(200):
        q = with_spread(p, seed)
        pk, pn = q.pack, p.pack
        if variant == "brdct":
            rb_tan = pn.R_b * math.tan(pn.alpha)
            dxp = rb_tan * (pk.theta_touch - pn.theta_touch)
            lever = pk.lever_L0 / pn.lever_L0
        else:
            dxp = pk.xp_touch - pn.xp_touch
            lever = pk.lever_ratio / pn.lever_ratio
        shifts.append(abs(dxp))
        assert abs(dxp) <= TOUCH_POINT_TOL_M + 1e-12
        assert abs(pk.spring_rate / pn.spring_rate - 1.0) <= SPRING_RATE_TOL + 1e-12
        assert abs(pk.cushion_k1 / pn.cushion_k1 - 1.0) <= SPRING_RATE_TOL + 1e-12
        assert abs(lever - 1.0) <= LEVER_MAP_TOL + 1e-12
    assert max(shifts) > 0.15e-3
    # the bench's pack really touches at the moved point: N just beyond it, none just before
    q = with_spread(p, 3)
    b = Bench(q)
    if variant == "brdct":
        x_touch = q.pack.theta_touch * q.pack.release_travel_per_rad
    else:
        x_touch = q.pack.xp_touch * q.pack.lever_ratio
    assert b.pack.normal_force(x_touch * 0.999) == 0.0 < b.pack.normal_force(x_touch * 1.001)


def test_variation_rejects_values_outside_the_tolerance_band():
    """An explicit draw outside the stated tolerances is refused, naming the field."""
    with pytest.raises(ValueError, match="touch_point_dxp_m"):
        BenchVariation(seed=0, touch_point_dxp_m=0.3e-3)
    with pytest.raises(ValueError, match="spring_rate_scale"):
        BenchVariation(seed=0, spring_rate_scale=1.08)
    with pytest.raises(ValueError, match="seed"):
        sample_variation(-1, load_variant("brdct"))


# ---------------------------------------------------------------------------------------------
# warm start
def test_set_disk_temperature_warms_surface_and_body_and_lowers_mu(brdct):
    """A stated warm start sets both nodes; the warm facing's mu is lower (mu falls with T)."""
    b = Bench(brdct)
    mu_cold = b.friction1.kinetic(10.0, b.temp1, 2000.0)
    b.set_disk_temperature(1, 150.0)
    assert b.temp1 == b.thermal1.T_s == b.thermal1.T_b == 150.0
    assert b.temp2 == b.thermal2.T_s == brdct.thermal.ambient
    assert b.friction1.kinetic(10.0, b.temp1, 2000.0) < mu_cold
    with pytest.raises(ValueError):
        b.set_disk_temperature(3, 100.0)
    sc = make_scenario("upshift-validation")
    sc.disk_temp_c = 120.0
    b2 = Bench(brdct)
    sc.start(b2)
    assert b2.thermal1.T_b == b2.thermal2.T_s == 120.0


# ---------------------------------------------------------------------------------------------
# validation on load
def _edited(tmp_path, variant: str, section: str, key: str, value: str | None, name="bad.toml"):
    """The shipped file with one key of one section replaced (value None: key removed), or a
    new key added when it does not exist yet."""
    text = VARIANT_FILES[variant].read_text()
    head, sep, rest = text.partition(f"[{section}]")
    body, nxt, tail = rest.partition("\n[")
    pat = re.compile(rf"^{re.escape(key)}\s*=.*$", re.M)
    if pat.search(body):
        body = pat.sub("" if value is None else f"{key} = {value}", body, count=1)
    else:
        body = body + f"{key} = {value}\n"
    out = tmp_path / name
    out.write_text(head + sep + body + nxt + tail)
    return out


@pytest.mark.parametrize("section,key,value,message", [
    ("friction", "mu_ref", "0.95", "[friction].mu_ref: must be <= 0.8, got 0.95"),
    ("friction", "temp_fade_C", "30.0", "[friction].temp_fade_C: must be >= 100.0, got 30.0"),
    ("friction", "facing_inner_radius_mm", "60.0", "[friction].facing_outer_radius_mm: (r_o + r_i)/2"),
    ("friction", "mu_part_sigma", "-0.1", "[friction].mu_part_sigma: must be >= 0.0, got -0.1"),
    ("friction", "stick_speed_rad_s", None, "[friction].stick_speed_rad_s: missing"),
    ("friction", "mu_0", "0.4", "[friction].mu_0: unknown parameter"),
    ("thermal", "plate_heat_capacity_J_per_kgK", "5000.0",
     "[thermal].plate_heat_capacity_J_per_kgK: must be <= 1000.0, got 5000.0"),
    ("thermal", "convection_W_per_m2K", "0.0", "[thermal].convection_W_per_m2K: must be >= 1.0, got 0.0"),
    ("thermal", "body_mass_kg", "0.5", "[thermal].surface_layer_mm: thermal: surface layer"),
    ("thermal", "body_mass_kg", None, "[thermal].body_mass_kg: missing"),
    ("thermal", "heat_capacity_J_per_K", "1500.0", "[thermal].heat_capacity_J_per_K: unknown parameter"),
])
def test_bad_friction_and_thermal_parameters_give_one_line_naming_file_key_value(
        tmp_path, section, key, value, message):
    """Out of range, missing or unknown friction/thermal keys: ParamError, one line, with the
    file, the [section].key and the value."""
    bad = _edited(tmp_path, "brdct", section, key, value)
    with pytest.raises(ParamError) as exc:
        load_bench_params(bad)
    text = str(exc.value)
    assert "\n" not in text
    assert text.startswith(str(bad))
    assert message in text, text


def test_bad_friction_parameter_exits_2_from_the_clis(tmp_path, capsys):
    """`brdct bench`, `brdct plant` and the plot tool refuse a bad [friction] value with exit 2
    and one line on stderr; `brdct plant --spread-seed -1` too."""
    from plant_sim.cli import main as plant_main
    from plant_sim.friction_plot import main as plot_main
    from tools.cli.bench import main as bench_main
    bad = _edited(tmp_path, "brdct", "friction", "mu_max", "2.0")
    for main, argv in ((bench_main, ["e2e", "--params", str(bad), "--out", str(tmp_path / "o1")]),
                       (plant_main, ["--params", str(bad), "--out", str(tmp_path / "o2")]),
                       (plot_main, ["--params", str(bad), "--out", str(tmp_path / "x.png")])):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "[friction].mu_max: must be <= 1.2, got 2.0" in err[0], err
    assert plant_main(["--spread-seed", "-1", "--out", str(tmp_path / "o3")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--spread-seed" in err[0]


def test_both_variant_files_share_friction_and_thermal():
    """Only the pack differs between the two bench files (sec 3.1): same facing, same plates."""
    a, b = load_variant("brdct"), load_variant("conventional")
    assert a.friction == b.friction and a.thermal == b.thermal


def test_plot_tool_writes_the_figure(tmp_path, capsys):
    """`python -m plant_sim.friction_plot` prints the operating points and writes the PNG."""
    from plant_sim.friction_plot import main as plot_main
    out = tmp_path / "mu.png"
    assert plot_main(["--out", str(out)]) == 0
    assert out.stat().st_size > 10_000
    assert "launch end" in capsys.readouterr().out


def test_sweep_switches_the_spread_on_per_sample_and_pairs_the_variants():
    """`brdct sweep` draws one spread seed per sample (the same for both variants: paired) and
    the run's bench carries that draw; the nominal path (seed None) carries none."""
    from tools.analysis.sweep import draw_samples, make_tasks, perturbed_params
    draws = draw_samples(5, 3)
    assert len({d.spread_seed for d in draws}) == 3
    tasks = make_tasks(draws[:1], ("tieup",), ("brdct", "conventional"))
    assert tasks[0]["spread_seed"] == tasks[1]["spread_seed"] == draws[0].spread_seed
    p = perturbed_params("brdct", 0.05, 1, tasks[0]["spread_seed"])
    assert p.variation == sample_variation(draws[0].spread_seed, load_variant("brdct"))
    assert p.sensors.seed == 1
    assert perturbed_params("brdct", 0.05, 1).variation is None


def test_kinetic_static_returns_kinetic_and_static_bit_for_bit(brdct):
    """The bench substep's one-call mu pair equals kinetic(|slip|, T, N) and static(T, N)
    exactly, over slip, temperature (through the fade point) and pressure, with the injected
    offset and scale."""
    fr = FacingFriction(brdct.friction)
    for offset, scale in ((0.0, 1.0), (-0.05, 1.3)):
        fr.offset = offset
        fr.scale = scale
        for slip in (0.0, 0.3, 5.0, 80.0, 400.0):
            for t in (-20.0, 25.0, 90.0, 250.0, 420.0):
                for n in (0.0, 150.0, 3000.0, 12000.0):
                    mu = fr.kinetic_static(slip, t, n)
                    assert mu == fr.kinetic(slip, t, n)
                    assert fr.last_static == fr.static(t, n)
