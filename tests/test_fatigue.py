"""Fatigue along the string (workbench.analysis.fatigue, plants.stations) against independent references: the
S–N curve's damage per cycle for constant-amplitude cycles (DNVGL-RP-C203 Table 2-1 numbers written here), an
ASTM E1049-85 rainflow count written here and the library's own count on a random signal, the tube's
torsion formula, and the engines' own torque outputs and profiles at the stations."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import rainflow

from controllers import build_controller
from plants.catalog import build_plant
from plants.sections import chain_from_sections
from plants.stations import MAX_STATIONS, lumped_stations
from workbench.analysis.fatigue import DNV_B1_AIR, damage_rates, miner_damage
from workbench.analysis.metrics import all_metrics
from workbench.runs import simulate_and_write
from workbench.sim.loop import simulate
from workbench.sim.scenarios import apply_scenario_overrides, get_scenario, load_scenario_file
from workbench.sim.wave_engine import DistributedEngine

SMOOTH = "studies/scenario_files/well-b-smooth.toml"
STICK_SLIP = "studies/scenario_files/well-b-stick-slip.toml"


def _cycles_to_failure_b1(stress_range_mpa: float) -> float:
    """DNVGL-RP-C203 (2016) Table 2-1, B1 in air: log N = 15.117 − 4·log Δσ above 10⁷ cycles' stress
    (106.97 MPa), log N = 17.146 − 5·log Δσ below."""
    if stress_range_mpa >= 106.97:
        return 10.0 ** (15.117 - 4.0 * math.log10(stress_range_mpa))
    return 10.0 ** (17.146 - 5.0 * math.log10(stress_range_mpa))


@pytest.mark.timeout(30)
@pytest.mark.parametrize("stress_range", [50.0, 200.0])
def test_constant_amplitude_cycles_give_the_curves_damage_per_cycle(stress_range):
    """n cycles of range Δσ (about a mean, which is not corrected for) do n/N(Δσ) damage, on either slope.
    Measured: 2.2e-16 and 0 relative; bound 1e-12."""
    n_cycles, per_cycle = 37, 50
    k = np.arange(n_cycles * per_cycle + 1)
    stress = 80.0 + 0.5 * stress_range * np.cos(2.0 * np.pi * k / per_cycle)
    expected = n_cycles / _cycles_to_failure_b1(stress_range)
    assert miner_damage(stress, DNV_B1_AIR) == pytest.approx(expected, rel=1e-12)


@pytest.mark.timeout(30)
def test_the_curve_is_continuous_at_its_knee():
    """Both slopes give 10⁷ cycles at the fatigue limit, 106.97 MPa (the table's value, to its 5 digits), to
    the table's rounding: its intercepts have three decimals, and log a₂ = 17.146 gives 9.994·10⁶ there
    (measured; 0.06 %), so the bound is 0.1 %."""
    assert DNV_B1_AIR.knee_stress == pytest.approx(106.97, abs=0.005)
    below, above = DNV_B1_AIR.cycles_to_failure(np.array([106.9670, 106.9671]))
    assert below == pytest.approx(1e7, rel=1e-3) and above == pytest.approx(1e7, rel=1e-3)


def _astm_rainflow(series):
    """ASTM E1049-85 §5.4.4 rainflow counting, written from the standard: (range, count) pairs."""
    x = list(series)
    reversals = [x[0]]
    for prev, here, nxt in zip(x, x[1:], x[2:]):
        if (here - prev) * (nxt - here) < 0.0:
            reversals.append(here)
        elif here == nxt and here != prev:  # a plateau: its start is the reversal if the slope changes after it
            continue
    reversals.append(x[-1])
    stack, cycles = [], []
    for point in reversals:
        stack.append(point)
        while len(stack) >= 3:
            x_range, y_range = abs(stack[-1] - stack[-2]), abs(stack[-2] - stack[-3])
            if x_range < y_range:
                break
            if len(stack) == 3:
                cycles.append((y_range, 0.5))
                stack.pop(0)
            else:
                cycles.append((y_range, 1.0))
                del stack[-3:-1]
    cycles += [(abs(b - a), 0.5) for a, b in zip(stack, stack[1:])]
    return cycles


@pytest.mark.timeout(60)
def test_damage_of_a_random_signal_matches_independent_counts():
    """A seeded random stress history spanning both slopes: the damage equals Miner's sum over an ASTM count
    written here and over the library's count of the raw signal (not of the turning points we hand it). Measured:
    7.8e-16 and 2.2e-16 relative (the sums' order over 1257 cycles); bound 1e-12."""
    rng = np.random.default_rng(20261217)
    stress = 60.0 * np.cumsum(rng.normal(size=20_000)) / np.sqrt(50.0)
    stress = stress - np.convolve(stress, np.ones(400) / 400.0, mode="same")  # keep it stationary
    ours = miner_damage(stress)
    astm = sum(c / _cycles_to_failure_b1(r) for r, c in _astm_rainflow(stress) if r > 0.0)
    library = sum(c / _cycles_to_failure_b1(r) for r, c in rainflow.count_cycles(stress))
    assert ours > 0.0
    assert ours == pytest.approx(astm, rel=1e-12)
    assert ours == pytest.approx(library, rel=1e-12)


@pytest.mark.timeout(30)
def test_a_constant_stress_does_no_damage():
    assert miner_damage(np.full(1000, 150.0)) == 0.0


@pytest.mark.timeout(120)
def test_stations_read_the_tube_formula_and_the_engines_torques():
    """Stress per torque is 16·D/(π·(D⁴ − d⁴)) of each Well B section; the lumped stations at the ends read
    torque_surface and torque_bit; the distributed ones read the engine's own profiles at the same step. Measured:
    equal (the same arithmetic); bound 1e-12 relative."""
    plant = build_plant("aarsnes-shor-well-b", None, {})
    scenario = load_scenario_file(STICK_SLIP)
    dp, bha = plant.sections
    for lumped in (plant.lumped(), plant.two_dof()):
        stations = lumped_stations(lumped)
        tube = 16.0 * 0.146529 / (math.pi * (0.146529**4 - 0.123024**4))
        assert stations.stress_per_torque[0] == pytest.approx(tube, rel=1e-12)
        assert stations.stress_per_torque[-1] == pytest.approx(bha.outer_radius / bha.polar_moment, rel=1e-12)
        result = simulate(lumped, scenario, build_controller("pi", lumped, scenario, {}), duration=5.0, dt=2.5e-4)
        torque = result.stations["torque"]
        np.testing.assert_allclose(torque[:, 0], result["torque_surface"], rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(torque[:, -1], result["torque_bit"], rtol=1e-12, atol=1e-9)
    engine = DistributedEngine(plant, scenario, 1e-3, profile_times=(2.0,))
    result = simulate(plant, scenario, build_controller("pi", plant, scenario, {}), duration=2.0, engine=engine)
    cells = engine.stations.index
    profile = engine.profiles()
    np.testing.assert_allclose(result.stations["torque"][-1], profile["torque"][0][cells], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(result.stations["torque"][:, 0], result["torque_surface"], rtol=1e-12, atol=1e-9)


def _check_stations_around_joints(stations, sections):
    """Each station reads its own section's r_o/I_p (by its depth), and every joint between sections has a
    station on each side within one element length of it."""
    tops = np.concatenate([[0.0], np.cumsum([s.length for s in sections])])
    within = np.minimum(np.searchsorted(tops, stations.depth, side="right") - 1, len(sections) - 1)
    np.testing.assert_allclose(stations.stress_per_torque,
                               [sections[i].outer_radius / sections[i].polar_moment for i in within], rtol=1e-12)
    for j, joint in enumerate(tops[1:-1]):
        above = joint - stations.depth[stations.depth <= joint].max()
        below = stations.depth[stations.depth > joint].min() - joint
        # one element's length at most (the spring a disk above the joint's is that far; 1e-9 for rounding)
        assert above <= sections[j].length / sections[j].elements * (1 + 1e-9), (j, above)
        assert below <= sections[j + 1].length / sections[j + 1].elements * (1 + 1e-9), (j, below)


@pytest.mark.timeout(60)
def test_a_long_chains_stations_are_its_section_ends_and_the_rest_evenly_spread():
    """Well B's lumped chain (199 springs, two sections): exactly MAX_STATIONS stations, the first and the last
    spring and both sides of the joint among them, the others evenly spread (no two more than ceil(198/63) + 1
    springs apart; measured 4). Forty sections of 3 elements (121 springs, 39 joints: more section ends than
    MAX_STATIONS): the top and bottom springs and the two at each joint alone, 2 + 2·39 = 80."""
    plant = build_plant("aarsnes-shor-well-b", None, {})
    lumped = plant.lumped()
    stations = lumped_stations(lumped)
    n = len(lumped.chain.stiffness)
    assert len(stations) == MAX_STATIONS and n > MAX_STATIONS
    assert stations.index[0] == 0 and stations.index[-1] == n - 1 and np.all(np.diff(stations.index) > 0)
    assert np.diff(stations.index).max() <= math.ceil((n - 1) / (MAX_STATIONS - 1)) + 1
    _check_stations_around_joints(stations, lumped.sections)

    dp, bha = lumped.sections
    sections = [dataclasses.replace(template, length=template.length / 20, elements=3)
                for _ in range(20) for template in (dp, bha)]
    many = dataclasses.replace(lumped, chain=chain_from_sections(sections), sections=sections)
    stations = lumped_stations(many)
    assert len(stations) == 2 + 2 * 39
    assert stations.index[0] == 0 and stations.index[-1] == 120 and np.all(np.diff(stations.index) > 0)
    _check_stations_around_joints(stations, many.sections)


@pytest.mark.timeout(120)
def test_fatigue_metrics_in_every_run(tmp_path):
    """The paper's chain (a polar moment, no diameter) has no stations: NaN, said so; the 2-DOF of Well B puts
    its uniform torque's damage at the top of the drill pipe (the thinner tube), and writes fatigue.csv."""
    paper = simulate(build_plant("multi-dof", 2, {}), get_scenario("phase2-stick-slip"), duration=10.0)
    assert not paper.stations
    assert math.isnan(all_metrics(paper, 5.0)["fatigue_damage_rate_max"])
    runs = simulate_and_write(["well-b-2dof"], None, {}, tmp_path, scenario_file=STICK_SLIP, controller="pi",
                              duration=60.0, plots=False)
    result, metrics = runs["well-b-2dof"]
    assert metrics["fatigue_damage_rate_max"] > 0.0
    assert metrics["fatigue_critical_depth"] == 0.0
    table = np.loadtxt(tmp_path / "well-b-2dof" / "fatigue.csv", delimiter=",", skiprows=1)
    rates = damage_rates(result, 40.0)
    np.testing.assert_allclose(table[:, 2], rates["damage_rate"], rtol=1e-9)
    assert table.shape == (4, 3)
