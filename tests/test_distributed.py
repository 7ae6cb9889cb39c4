"""The distributed string (plants.distributed, the method-of-characteristics engine) against independent references:
the analytic modes of a shaft with end inertias, the lumped N-DOF model at large N, Aarsnes & Shor's published
code (its numbers, run outside the project), the analytic bounds of off-bottom friction, and the energy balance."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest
from scipy.optimize import brentq

from controllers.industrial import build_pi
from plants.catalog import build_plant
from plants.distributed import DistributedPlant, StringSection
from plants.drive import DriveLimits
from plants.plant import Bit
from plants.topdrive import TopDrive
from workbench.analysis import metrics
from workbench.runs import PhaseNotUsedWarning, ShortRunWarning, simulate_and_write
from workbench.sim.loop import simulate
from workbench.sim.scenarios import apply_scenario_overrides, get_scenario
from workbench.sim.wave_engine import CoarseGridWarning, DistributedEngine
from workbench.sim.wave_kernel import ENERGY_TERMS

PAPER = {"polar_moment": 1.884e-5, "shear_modulus": 79.6e9, "density": 7850.0}


def _paper_pipe(length: float) -> StringSection:
    return StringSection(length, PAPER["polar_moment"], 1.0, 0.1, PAPER["shear_modulus"], PAPER["density"], 0.0)


def _shaft_roots(length, j_top, j_bit, count):
    """Undamped ω [rad/s] of a uniform shaft with end inertias: (J_t + J_b)·ω·cos(kL) + (Z − J_t·J_b·ω²/Z)·sin(kL) = 0,
    k = ω/c (from θ = a·cos kx + b·sin kx with J_t·θ̈(0) = GJ·θ'(0), J_b·θ̈(L) = −GJ·θ'(L))."""
    c = math.sqrt(PAPER["shear_modulus"] / PAPER["density"])
    z = PAPER["polar_moment"] * math.sqrt(PAPER["shear_modulus"] * PAPER["density"])

    def f(w):
        kl = w * length / c
        return (j_top + j_bit) * w * math.cos(kl) + (z - j_top * j_bit * w * w / z) * math.sin(kl)

    grid = np.linspace(1e-3, 200.0, 400_001)
    values = np.array([f(w) for w in grid])
    roots = [brentq(f, grid[i], grid[i + 1]) for i in np.nonzero(np.sign(values[:-1]) != np.sign(values[1:]))[0]]
    return np.array(roots[:count])


@pytest.mark.timeout(120)
@pytest.mark.parametrize("length", [500.0, 2000.0])
def test_modes_match_the_shaft_with_end_inertias(length):
    """The engine's one-step map (probed state by state, boundaries' previous arrivals included) has the
    eigenvalues e^{iωh} of the analytic modes: a torque top drive (25 kg·m², no damping), the bit off bottom (312)."""
    plant = DistributedPlant("shaft", TopDrive("torque", 25.0, 0.0), (_paper_pipe(length),), Bit(312.0, 0.0, 0.2),
                             cells=200)
    scenario = apply_scenario_overrides(get_scenario("phase2-smooth"), {"on_bottom": False})
    engine = DistributedEngine(plant, scenario, 1e-3)
    engine.start(4, 1, False, None)
    wp, wm, _, x, scal = engine.state[:5]
    n = len(wp)
    slots = [(wp, i) for i in range(n)] + [(wm, i) for i in range(n)] + [(x, 0), (scal, 0), (scal, 4), (scal, 5)]
    step = np.zeros((len(slots), len(slots)))
    for col, (arr, i) in enumerate(slots):
        for a, k in slots:
            a[k] = 0.0
        arr[i] = 1.0
        engine.advance(1, 0.0, 0.0)
        step[:, col] = [a[k] for a, k in slots]
    z = np.linalg.eigvals(step)
    omega = np.sort(np.abs(np.angle(z[np.abs(z) > 0.5])) / engine.h)
    omega = np.unique(np.round(omega[omega > 1e-6], 9))
    expected = _shaft_roots(length, 25.0, 312.0, 3)
    found = np.array([omega[np.argmin(np.abs(omega - w))] for w in expected])
    # Measured: 7.8e-5 to 1.0e-4, the grid's rounding of the travel time (1.1e-4); bound 1e-3.
    assert np.all(np.abs(found / expected - 1.0) < 1e-3), (found, expected)
    assert np.all(np.abs(z) <= 1.0 + 1e-9)  # no growing mode


_SCENARIOS = ("phase1-smooth", "phase1-stick-slip", "phase2-smooth", "phase2-stick-slip")


@pytest.mark.timeout(900)
@pytest.mark.parametrize("name", _SCENARIOS)
def test_paper_scenarios_match_the_lumped_model_at_large_n(name):
    """The vertical string without along-string friction is the paper's N-DOF model in the limit: at N = 800
    (Kelvin–Voigt damping 0, as the wave equation here has none) ssi, peak ratio and period within 2 %, stick
    fraction within 0.01. Measured: within 0.2 % and 0.005."""
    scenario = get_scenario(name)
    length, radius, damping = (500.0, 0.3302, 30.0) if scenario.phase == 1 else (2000.0, 0.2032, 40.0)
    plant = DistributedPlant("paper-distributed", TopDrive("dc-motor", 25.0, 425.0), (_paper_pipe(length),),
                             Bit(312.0, damping, radius), cells=1200)
    lumped = build_plant("multi-dof", scenario.phase, {"n_dof": 800, "string.kv_damping": 0.0})
    ours, theirs = simulate(plant, scenario), simulate(lumped, scenario)
    for metric in ("ssi", "omega_bit_peak_ratio", "period"):
        a, b = getattr(metrics, metric)(ours), getattr(metrics, metric)(theirs)
        if math.isnan(b):
            assert math.isnan(a), (metric, a, b)
        else:
            assert abs(a / b - 1.0) < 0.02, (metric, a, b)
    assert abs(metrics.stick_fraction(ours) - metrics.stick_fraction(theirs)) < 0.01


#: Aarsnes & Shor's published code (github.com/Open-Source-Drilling-Community/Aarsnes-and-Shor-Torsional-Model,
#: MAIN.m with parameters_WellB and torsionalWaveStep as published, plots removed), run with GNU Octave 7 on
#: 2026-12-17: Well B at 2500 m, 40 rpm, off bottom, μ = 0.3, ratio 0.65, band 1.5 rad/s, 60 s at 0.01 s.
#: Over the last 30 s: motor torque mean, min and max [N·m], the bottom cell's peak speed [rad/s].
AARSNES_SHOR_WELL_B = {"mean": 14555.8, "min": 6132.67, "max": 24925.2, "bit_peak": 12.6004, "tau_max": 19531.0}


def _well_b_startup(overrides=None, scenario_overrides=None, record_interval=0.01):
    plant = build_plant("aarsnes-shor-well-b", None, overrides or {})
    scenario = apply_scenario_overrides(get_scenario("aarsnes-shor-startup"), scenario_overrides or {})
    controller = build_pi(plant, dt=0.01, kp=38e3, ki=100e3)
    engine = DistributedEngine(plant, scenario, 1e-3, keep_energy=True)
    result = simulate(plant, scenario, controller, engine=engine, record_interval=record_interval,
                      drive_limits=DriveLimits(torque_rate_limit=1e9))
    return plant, engine, result


@pytest.mark.timeout(300)
def test_well_b_startup_matches_aarsnes_shor():
    """Their case as their code has it (the BHA's polar moment with its extra π, MODEL.md §8; κ as their code's
    viscous term amounts to): the surface torque over the last 30 s within 10 % of theirs in mean, minimum and
    maximum, the bit's peak speed too; and within the analytic bounds τ_min = τ_max·(1 − 2·(1 − 0.65)) and
    τ_max = ∫ f_s dx, beyond them by at most the PI's own overshoot (measured: 0.1 % below τ_min, 20 % above τ_max;
    theirs: 5 % above τ_min, 28 % above τ_max)."""
    their_polar = math.pi * build_plant("aarsnes-shor-well-b", None).sections[1].polar_moment
    plant, _, result = _well_b_startup({"bha.polar_moment": their_polar})
    tau_max = plant.static_friction_torque()
    assert abs(tau_max / AARSNES_SHOR_WELL_B["tau_max"] - 1.0) < 1e-4
    last = result.t >= 30.0
    torque = result.signals["torque_td"][last]
    ours = {"mean": torque.mean(), "min": torque.min(), "max": torque.max(),
            "bit_peak": result.signals["omega_bit"][last].max()}
    for key, value in ours.items():  # measured: −6.6 %, −4.5 %, −5.8 %, +0.2 %
        assert abs(value / AARSNES_SHOR_WELL_B[key] - 1.0) < 0.10, (key, value, AARSNES_SHOR_WELL_B[key])
    tau_min = tau_max * (1.0 - 2.0 * (1.0 - 0.65))
    assert 0.95 * tau_min < ours["min"] < tau_max < ours["max"] < 1.3 * tau_max
    assert abs(result.signals["omega_td"][last].mean() / (40 * math.pi / 30) - 1.0) < 0.01


@pytest.mark.timeout(300)
@pytest.mark.parametrize("on_bottom", [False, True])
def test_energy_balance_with_friction_along_the_string(on_bottom):
    """Work in by the top drive (from the recorded torque and speed, trapezoid at every step) equals what friction
    along the string, the viscous damping and the bit dissipated plus the energy stored at the end. Measured
    residuals (the 20 kg·m² bit): 1.6e-5 off bottom, 1.4e-5 on bottom (100 kN); bound 2e-4, the issue's 0.5 % far
    above."""
    over = {"on_bottom": True, "wob_kN": 100.0} if on_bottom else {}
    _, engine, result = _well_b_startup(scenario_overrides=over, record_interval=1e-3)
    power = result.signals["torque_td"] * result.signals["omega_td"]
    work = float(np.sum(power[1:] + power[:-1]) * 1e-3 / 2.0)
    spent = dict(zip(ENERGY_TERMS, engine.energy))
    dissipated = sum(v for k, v in spent.items() if k != "work_in")
    assert spent["string_friction"] > 0.5 * work  # the friction along the string holds most of it
    if on_bottom:
        assert spent["bit_friction"] > 0.1 * work
    residual = (work - dissipated - engine.stored_energy()) / work
    assert abs(residual) < 2e-4, residual


@pytest.mark.timeout(60)
def test_continuum_modes_by_transfer_matrices():
    """``linear``'s modes of a distributed plant (transfer matrices through the sections) against the closed form of
    a uniform shaft (to the root finder's tolerance), and, for Well B's two sections, against the lumped chain of
    200 disks that stands for it in linear analysis (a discretisation, whose error grows with the mode: measured
    9e-7 to 1.2e-4 on the first four, bound 5e-4)."""
    from plants.modes import natural_frequencies

    shaft = DistributedPlant("shaft", TopDrive("torque", 25.0, 0.0), (_paper_pipe(2000.0),), Bit(312.0, 0.0, 0.2))
    expected = _shaft_roots(2000.0, 25.0, 312.0, 3) / (2 * math.pi)
    assert np.allclose(natural_frequencies(shaft, 3), expected, rtol=1e-10, atol=0.0)
    well = build_plant("aarsnes-shor-well-b", None)
    for fixed in (False, True):
        ours = natural_frequencies(well, 4, fixed_top=fixed)
        lumped = natural_frequencies(well.lumped(), 4, fixed_top=fixed)
        assert np.allclose(ours, lumped, rtol=5e-4, atol=0.0), (ours, lumped)


@pytest.mark.timeout(60)
def test_the_models_a_designer_derives_keep_the_strings_totals():
    """The 2-DOF and the 200-DOF derived from Well B: the same static stiffness 1/Σ l/(G·J) and total inertia
    (top drive, pipe, BHA, bit) as the distributed string, computed here from the section data."""
    well = build_plant("aarsnes-shor-well-b", None)
    compliance = sum(s.length / (s.shear_modulus * s.polar_moment) for s in well.sections)
    inertia = well.top_drive.inertia + well.bit.inertia + sum(s.density * s.polar_moment * s.length
                                                              for s in well.sections)
    for name in ("well-b-2dof", "well-b-200dof"):
        lumped = build_plant(name, None)
        stiffness = 1.0 / sum(1.0 / k for k in lumped.chain.stiffness)
        assert stiffness == pytest.approx(1.0 / compliance, rel=1e-12), name
        assert lumped.disk_arrays()[0].sum() == pytest.approx(inertia, rel=1e-12), name
    two = build_plant("well-b-2dof", None)
    pipe = well.sections[0].density * well.sections[0].polar_moment * well.sections[0].length
    assert two.top_drive.inertia == pytest.approx(well.top_drive.inertia + pipe / 2, rel=1e-12)


@pytest.mark.timeout(60)
def test_the_set_point_filter_is_first_order():
    """The start-up scenario's set-point, ω_D·(1 − e^(−t/1 s)) against the closed form, and a linear ramp."""
    from workbench.sim.scenarios import setpoint

    scenario = get_scenario("aarsnes-shor-startup")
    reference = setpoint(scenario)
    omega = 40 * math.pi / 30
    for t in (0.0, 0.5, 1.0, 3.0):
        assert reference(t) == pytest.approx(omega * (1 - math.exp(-t)), rel=1e-14, abs=1e-15)
    ramped = apply_scenario_overrides(scenario, {"setpoint_filter": 0.0, "setpoint_ramp": 2.0})
    assert setpoint(ramped)(1.0) == pytest.approx(omega / 2) and setpoint(ramped)(5.0) == pytest.approx(omega)


@pytest.mark.timeout(120)
def test_second_order_convergence_where_the_interior_is_exact():
    """A uniform section whose travel time is a whole number of steps at every resolution (0.8 s): the transport is
    exact, so what converges is the top drive's and the bit's steps (first-order hold of the arriving invariant)
    and the damping lumped at the nodes — second order. Bit speed after 4 s of a 5 kN·m torque step, cell steps
    4 ms / 1, 2, 4, 8, 16 against 4 ms / 32: measured orders 2.02, 2.02, 2.07, 2.32; asserted >= 1.8 on the first
    three. (Several sections add the rounding of each travel time to whole steps: first order, irregular in N.)"""
    scenario = apply_scenario_overrides(get_scenario("aarsnes-shor-startup"),
                                        {"torque": 5000.0, "duration": 4.0, "setpoint_filter": 0.0})
    pipe = StringSection.tube(0.8 * math.sqrt(61e9 / 7850.0), 0.146529, 0.123024, 61e9, 7850.0, 0.05)
    speeds = {}
    for per in (1, 2, 4, 8, 32):
        dt = 0.004 / per
        plant = DistributedPlant("uniform", TopDrive("torque", 2900.0, 0.0), (pipe,), Bit(270.0, 0.0, 0.15),
                                 cells=round(0.8 / dt))
        speeds[per] = simulate(plant, scenario, dt=dt, record_interval=0.004)["omega_bit"][-1]
    errors = [abs(speeds[p] - speeds[32]) for p in (1, 2, 4, 8)]
    orders = [math.log2(errors[i] / errors[i + 1]) for i in range(3)]
    assert all(order >= 1.8 for order in orders), orders


@pytest.mark.timeout(120)
@pytest.mark.parametrize("decay", [0.0, 0.05])
def test_steady_rotation_feels_the_cells_kinetic_law(decay):
    """A horizontal well (constant f_s per metre), the top drive turning the string at a constant 10 rad/s, the bit
    off bottom: once the waves have died out (κ = 2 1/s) the surface torque is what every cell's kinetic law gives at
    that speed, Aarsnes–Shor's r·τ_max at γ = 0 and the Karnopp–Stribeck τ_max·(r + (1 − r)·e^{−γω}) at γ > 0, plus
    the viscous ρ·J·κ·L·ω and the bit's damping·ω. (γ = 0.05 s/rad keeps the friction's velocity weakening, 0.06
    N·m·s/rad per metre, below the viscous 0.19: steady sliding is stable.) Measured: 1.9e-4 below it in both cases,
    the grid's odd–even mode (cells one wave step long make two interleaved lattices; the start-up leaves a static
    ±2.4 N·m zig-zag of the node torques, which no damping acts on, and half of it shows at each end); bound 1e-3."""
    from plants.well import StringFriction, Survey

    section = StringSection.tube(2000.0, 0.127, 0.1086, 79.6e9, 7850.0, damping=2.0)
    along = StringFriction(mu_static=0.3, kinetic_ratio=0.6, speed_band=0.5, stribeck_decay=decay)
    plant = DistributedPlant("horizontal", TopDrive("speed", 25.0, 0.0), (section,), Bit(50.0, 40.0, 0.1),
                             well=Survey((0.0, 3000.0), (90.0, 90.0)), string_friction=along, cells=400)
    scenario = apply_scenario_overrides(get_scenario("phase2-smooth"), {"on_bottom": False, "omega_d": 10.0,
                                                                        "wob": 0.0})
    result = simulate(plant, scenario, duration=30.0)
    surface = result.signals["torque_surface"][result.t >= 28.0]
    omega = 10.0
    kinetic = 0.6 + (0.4 * math.exp(-decay * omega) if decay > 0.0 else 0.0)
    expected = (plant.static_friction_torque() * kinetic
                + section.density * section.polar_moment * 2.0 * 2000.0 * omega + 40.0 * omega)
    assert np.ptp(surface) < 1e-5 * expected  # steady
    assert surface.mean() == pytest.approx(expected, rel=1e-3)


@pytest.mark.parametrize("mud_density", [0.0, 1200.0, 2000.0, 3200.0])
def test_the_strings_wellbore_friction_is_that_of_its_buoyed_weight(mud_density):
    """A 1600 kg/m³ composite pipe lying in a horizontal hole: τ_max = μ·g·ρ·A·|1 − ρ_mud/ρ|·r_o·L by hand. In
    2000 kg/m³ mud it floats against the high side as hard as it lies in 1200 kg/m³ (|1 − ρ_mud/ρ| = 0.25 both);
    the signed buoyancy factor gave −0.25 and a friction that drove the string (−2861 N·m for Well B's steel
    in 9000 kg/m³ mud, with energy_in < 0)."""
    from plants.well import GRAVITY, StringFriction, Survey

    section = StringSection.tube(2000.0, 0.127, 0.1086, 20e9, 1600.0, damping=2.0)
    plant = DistributedPlant("horizontal", TopDrive("speed", 25.0, 0.0), (section,), Bit(50.0, 40.0, 0.1),
                             well=Survey((0.0, 3000.0), (90.0, 90.0), mud_density=mud_density),
                             string_friction=StringFriction(mu_static=0.3), cells=400)
    by_hand = 0.3 * GRAVITY * 1600.0 * section.area * abs(1.0 - mud_density / 1600.0) * 0.127 / 2 * 2000.0
    assert plant.static_friction_torque() == pytest.approx(by_hand, rel=1e-12)
    assert plant.static_friction_torque() > 0.0


@pytest.mark.timeout(120)
@pytest.mark.parametrize("dt", [1e-3, 5e-4])
def test_the_run_reports_the_grid_it_rounded_to(tmp_path, dt):
    """Every section's cell count is its travel time L·√(ρ/G) over the cell step, rounded (docs/model.md); the
    run's configuration and its ``metrics.json`` carry the cells, the step and the largest relative rounding as
    computed here from the geometry (Well B at 1 ms: 893 cells, 0.35 % in the BHA), and a lumped run reports
    nothing (its engine is exact)."""
    plant = build_plant("aarsnes-shor-well-b", None)
    travel = [s.length * math.sqrt(s.density / s.shear_modulus) for s in plant.sections]
    substeps = max(1, round(dt * plant.cells / sum(travel)))
    step = dt / substeps
    counts = [max(1, round(t / step)) for t in travel]
    rounding = max(abs(n * step - t) / t for n, t in zip(counts, travel))
    # 0.2 s: the grid is what is tested, not the metrics; Well B keeps its own string under phase 2
    with pytest.warns(ShortRunWarning), pytest.warns(PhaseNotUsedWarning, match="'aarsnes-shor-well-b'"):
        runs = simulate_and_write(["aarsnes-shor-well-b", "two-dof"], "phase2-smooth", {}, tmp_path,
                                  controller="pi", dt=dt, duration=0.2, plots=False)
    numerics = runs["aarsnes-shor-well-b"][0].config["simulation"]["numerics"]
    assert numerics["cells"] == sum(counts) and numerics["substeps"] == substeps
    assert numerics["cell_step"] == pytest.approx(step, rel=1e-12)
    assert numerics["travel_time_rounding"] == pytest.approx(rounding, rel=1e-9) and rounding > 1e-4
    written = json.loads((tmp_path / "aarsnes-shor-well-b" / "metrics.json").read_text())
    assert written["config"]["simulation"]["numerics"] == pytest.approx(numerics, rel=1e-12)
    assert runs["two-dof"][0].config["simulation"]["numerics"] == {}


@pytest.mark.timeout(60)
def test_a_section_shorter_than_the_cell_step_is_warned_about():
    """A 3 m sub under 1000 m of pipe at 200 cells and a 10 ms loop step: the cell step is the loop step over
    round(10 ms · 200 / (1003 m / c)) = 6 (1.67 ms, c = √(G/ρ) = 3184 m/s), the sub's travel time 0.94 ms is one
    cell, +77 % in its compliance and inertia. The pipe alone is not warned about (0.2 % at 200 cells)."""
    c = math.sqrt(PAPER["shear_modulus"] / PAPER["density"])
    step = 0.01 / round(0.01 * 200 / (1003.0 / c))
    error = step / (3.0 / c) - 1.0
    pipe, sub = _paper_pipe(1000.0), _paper_pipe(3.0)
    top, bit = TopDrive("torque", 25.0, 0.0), Bit(312.0, 0.0, 0.2)
    scenario = apply_scenario_overrides(get_scenario("phase2-smooth"), {"on_bottom": False})
    expected = rf"section 2 of 2 \(3 m\).* 1 cell step\(s\) of {step * 1e3:.3g} ms \({100 * error:+.3g} %"
    with pytest.warns(CoarseGridWarning, match=expected.replace("+", r"\+")):
        DistributedEngine(DistributedPlant("with-sub", top, (pipe, sub), bit, cells=200), scenario, 0.01)
    with warnings.catch_warnings():
        warnings.simplefilter("error", CoarseGridWarning)
        DistributedEngine(DistributedPlant("pipe", top, (pipe,), bit, cells=200), scenario, 0.01)
