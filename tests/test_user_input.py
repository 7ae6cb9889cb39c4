"""Inputs a new user types that once broke the workbench (issue 12, items 1–3), each checked
against physics the code under test does not compute: closed-form frequencies, the
catalog's equivalent model, the torque balance of a steady sliding state."""

import json
import math

import numpy as np
import pytest
from scipy.optimize import brentq

import plants
from plants.files import load_plant_file
from workbench.cli import main
from workbench.sim.loop import simulate
from workbench.sim.scenarios import get_scenario, load_scenario_file

pytestmark = pytest.mark.timeout(120)

_DC = """[top_drive]
kind = "dc-motor"
inertia = 2122.3
damping = 425.0
inductance = 0.005
resistance = 0.01
motor_constant = 6.0
gear_ratio = 7.2
"""
_SPEED = """[top_drive]
kind = "speed"
inertia = 1.0
damping = 0.0
"""
_BIT_FRICTION = """[bit]
inertia = {bit}
damping = {bit_damping}
radius = 0.2032
[friction]
mu_static = 0.8
mu_coulomb = 0.5
stribeck_decay = 0.9
"""


def _chain_file(tmp_path, top: str, inertias, stiffness, damping, bit=529.0, bit_damping=40.0):
    path = tmp_path / "chain.toml"
    path.write_text(top + f"[chain]\ninertias = {list(inertias)}\nstiffness = {list(stiffness)}\n"
                    f"damping = {list(damping)}\n" + _BIT_FRICTION.format(bit=bit, bit_damping=bit_damping))
    return path


def test_single_spring_chain_file_is_the_two_dof_model(tmp_path, capsys):
    """A [chain] file with no inner disk (the paper's phase-2 2-DOF written out) runs through
    simulate, linear and reduce, and simulates exactly as the catalog's two-dof. Catches the
    list-valued parameters that made the plant unhashable (TypeError in every command)."""
    path = _chain_file(tmp_path, _DC, [], [473.0], [42.0])
    out = tmp_path / "out"
    assert main(["simulate", "--plant-file", str(path), "--scenario", "phase2-stick-slip", "--duration", "30",
                 "--out", str(out), "--no-plots"]) == 0
    mine = json.loads((out / "chain" / "metrics.json").read_text())["metrics"]
    scenario = get_scenario("phase2-stick-slip")
    from workbench.analysis.metrics import all_metrics
    reference = all_metrics(simulate(plants.build_plant("two-dof", 2), scenario, duration=30.0))
    for key in ("ssi", "stick_fraction", "omega_bit_peak_ratio", "period"):
        assert mine[key] == pytest.approx(reference[key], rel=1e-12), key  # the same model, the same arithmetic
    assert main(["linear", "--plant-file", str(path), "--scenario", "phase2-stick-slip", "--json"]) == 0
    report = json.loads(capsys.readouterr().out.splitlines()[-1])
    # Two free disks on one spring: f = sqrt(k·(1/J_td + 1/J_b))/(2π) exactly.
    assert report["natural_frequencies_hz"][0] == pytest.approx(
        math.sqrt(473.0 * (1 / 2122.3 + 1 / 529.0)) / (2 * math.pi), rel=1e-12)
    assert main(["reduce", "--plant-file", str(path), "--scenario", "phase2-stick-slip", "--order", "2",
                 "--out", str(tmp_path / "rom")]) == 0


def test_speed_driven_chain_of_three_disks(tmp_path):
    """A speed-driven top drive on a chain with one inner disk: the fixed-top frequencies are the
    eigenvalues of the 2×2 stiffness/inertia problem, computed here by hand."""
    J1, Jb, k1, k2 = 300.0, 500.0, 900.0, 1200.0
    path = _chain_file(tmp_path, _SPEED, [J1], [k1, k2], [10.0, 10.0], bit=Jb)
    plant = load_plant_file(path)
    hash(plant)  # a cache key
    # det([[k1+k2 − w²J1, −k2], [−k2, k2 − w²Jb]]) = 0, a quadratic in w².
    a, b, c = J1 * Jb, -((k1 + k2) * Jb + k2 * J1), k1 * k2
    w2 = sorted(np.roots([a, b, c]).real)
    from plants.modes import natural_frequencies
    assert natural_frequencies(plant, 2) == pytest.approx(np.sqrt(w2) / (2 * math.pi), rel=1e-12)
    result = simulate(plant, get_scenario("phase2-smooth"), duration=20.0)
    assert result["omega_td"][-1] == pytest.approx(13.0)  # the speed source holds ω_D


def test_linear_reports_the_modes_of_an_undamped_fixed_top_string(tmp_path, capsys):
    """An undamped pipe held at the top by a speed source with a collar at the bottom: `linear`
    gives its modes (against the exact root of (ωl/c)·tan(ωl/c) = ρI_p·l/J_b), wave speed and
    impedance, and Hankel singular values null with the reason in notes."""
    path = tmp_path / "undamped.toml"
    length, outer, inner, g, rho, jb, n = 1000.0, 0.127, 0.1086, 79.6e9, 7850.0, 200.0, 200
    path.write_text(_SPEED + f"""[[string.sections]]
length = {length}
outer_diameter = {outer}
inner_diameter = {inner}
shear_modulus = {g}
density = {rho}
elements = {n}
""" + _BIT_FRICTION.format(bit=jb, bit_damping=0.0))
    assert main(["linear", "--plant-file", str(path), "--json"]) == 0
    report = json.loads(capsys.readouterr().out.splitlines()[-1])
    ip = math.pi * (outer**4 - inner**4) / 32
    c = math.sqrt(g / rho)
    ratio = rho * ip * length / jb
    beta = brentq(lambda x: x * math.tan(x) - ratio, 1e-9, math.pi / 2 - 1e-9)
    f1 = beta * c / length / (2 * math.pi)
    # Measured with 200 elements: relative error 3.0e-7 (second order in 1/n); bound 1.5e-6 (5x).
    assert report["natural_frequencies_hz"][0] == pytest.approx(f1, rel=1.5e-6)
    assert report["wave_speed"] == pytest.approx(c, rel=1e-12)
    assert report["impedance"] == pytest.approx(ip * math.sqrt(g * rho), rel=1e-12)
    assert report["hankel_singular_values"] is None
    assert len(report["notes"]) == 1 and "hankel_singular_values" in report["notes"][0]
    assert "left half-plane" in report["notes"][0]


def test_torque_scenario_file_derives_its_reference_speed(tmp_path, capsys):
    """A torque-driven scenario file without omega_d runs: omega_d is the stable sliding speed, at
    which the torque balance u − (C_td + C_b)·ω = T_c(ω) holds (the Navarro-López 2-DOF, both disks
    at ω, solved here with brentq); the output and metrics.json say it was derived; with no
    stable sliding state the error says so."""
    scen = tmp_path / "torque.toml"
    scen.write_text("torque = 6000.0\nwob = 50000.0\nduration = 10.0\n")
    assert main(["simulate", "--plant", "navarro-lopez-2dof", "--scenario-file", str(scen),
                 "--out", str(tmp_path / "o"), "--no-plots"]) == 0
    printed = capsys.readouterr().out
    assert "derived" in printed
    cfg = json.loads((tmp_path / "o" / "navarro-lopez-2dof" / "metrics.json").read_text())["config"]["scenario"]
    plant = plants.build_plant("navarro-lopez-2dof", None)
    law = plant.friction
    balance = lambda w: 6000.0 - (425.0 + 50.0) * w - float(law.sliding_torque(w, plant.bit_radius, 50e3))
    expected = brentq(balance, 2.0, 10.0, xtol=1e-13)
    assert cfg["omega_d"] == pytest.approx(expected, rel=1e-9)
    assert cfg["omega_d_source"].startswith("derived")
    assert load_scenario_file(scen).omega_d is None  # nothing is invented before a plant is known
    # Far too little torque to overcome Coulomb friction: no sliding state at all.
    weak = tmp_path / "weak.toml"
    weak.write_text("torque = 100.0\nwob = 50000.0\n")
    assert main(["simulate", "--plant", "navarro-lopez-2dof", "--scenario-file", str(weak),
                 "--out", str(tmp_path / "w"), "--no-plots"]) == 2
    assert "no stable steady sliding state" in capsys.readouterr().err
    # linear needs no reference speed
    assert main(["linear", "--plant", "navarro-lopez-2dof", "--scenario-file", str(scen)]) == 0


def test_the_word_true_names_the_true_state_estimator(tmp_path):
    """``--set controller.estimator=true`` (read as a boolean by the command line) is the true-state estimator,
    the default: both runs give the same torque sequence, bit for bit."""
    runs = {}
    for name, extra in (("default", []), ("word", ["--set", "controller.estimator=true"])):
        out = tmp_path / name
        assert main(["simulate", "--plant", "two-dof", "--scenario", "phase2-stick-slip", "--controller", "nmpc",
                     "--duration", "1", "--no-plots", "--out", str(out), *extra]) == 0
        metrics = json.loads((out / "two-dof" / "metrics.json").read_text())
        assert metrics["config"]["controller"]["estimator"] == "true"
        runs[name] = np.loadtxt(out / "two-dof" / "timeseries.csv", delimiter=",", skiprows=1)
    assert np.array_equal(runs["default"], runs["word"])
