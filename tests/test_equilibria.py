"""Steady sliding states and their stability (Navarro-López 2-DOF, torque-driven)."""

from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import brentq

import plants
from plants.equilibria import equilibria
from workbench.sim.loop import simulate
from workbench.sim.scenarios import get_scenario, with_reference_speed

PLANT = plants.build_plant("navarro-lopez-2dof", None)
SCENARIO = get_scenario("navarro-lopez-stick-slip")


def _torque_balance(plant, omega, scenario):
    """u − (c_table + c_bit)·ω − T_c(ω), computed from the parameters alone."""
    ground = plant.top_drive.damping + plant.bit.damping
    return scenario.torque - ground * omega - plant.friction.sliding_torque(omega, plant.bit_radius, scenario.wob)


def _steady_state(plant, scenario, omega):
    sys = plant.linear_part()
    friction = plant.friction.sliding_torque(omega, plant.bit_radius, scenario.wob)
    return -np.linalg.solve(sys.A, sys.B @ np.array([scenario.torque, friction]))


@pytest.mark.parametrize("name", ["navarro-lopez-smooth", "navarro-lopez-stick-slip"])
def test_equilibria_satisfy_the_torque_balance(name):
    scenario = get_scenario(name)
    found = equilibria(PLANT, scenario)
    assert len(found) == 2  # velocity weakening: a slow unstable and a fast stable branch
    assert [e.stable for e in found] == [False, True]
    for e in found:
        assert abs(_torque_balance(PLANT, e.omega_bit, scenario)) <= 1e-9 * scenario.torque
    # The catalog's reference speed is derived: the stable branch, which is the speed the catalog
    # printed before it was derived (4.3450 and 5.0050 rad/s, to those 4 decimals).
    assert with_reference_speed(PLANT, scenario).omega_d == found[1].omega_bit
    assert found[1].omega_bit == pytest.approx({"navarro-lopez-smooth": 4.3450, "navarro-lopez-stick-slip": 5.0050}[name],
                                               abs=1e-4)


def test_stability_agrees_with_the_simulator():
    """Started 0.01 rad/s off each equilibrium: the stable one attracts, the unstable one repels."""
    for e in equilibria(PLANT, SCENARIO):
        x0 = _steady_state(PLANT, SCENARIO, e.omega_bit)
        x0[PLANT.linear_part().state_labels.index("omega[2]")] += 0.01
        r = simulate(PLANT, SCENARIO, duration=60.0, initial_state=x0)
        late = np.abs(r["omega_bit"][r.t > 40.0] - e.omega_bit)
        if e.stable:
            assert late.max() < 1e-3  # decays at -0.166/s: 0.01·e^{-6.6} ≈ 1.4e-5
        else:
            assert late.max() > 0.5  # leaves (to stick-slip)


def _fast_branch(wob):
    return max(equilibria(PLANT, replace(SCENARIO, wob=wob)), key=lambda e: e.omega_bit)


def _swing(r, start, stop):
    w = r["omega_bit"][(r.t >= start) & (r.t < stop)]
    return w.max() - w.min()


def test_stable_branch_disappears_where_the_eigenvalues_say():
    """Raising WOB at u = 10 kN·m, the fast (stable) branch loses stability where a complex
    pair of its eigenvalues crosses Re = 0 (a Hopf point, found here by root finding on the
    rightmost real part), before the two branches meet in a fold. The simulator agrees:
    300 N below the crossing a perturbation of the equilibrium decays, 300 N above it grows."""
    assert _fast_branch(97347.0).stable
    hopf = brentq(lambda w: _fast_branch(w).eigenvalues[0].real, 97347.0, 106500.0, xtol=1e-6)
    crossing = _fast_branch(hopf).eigenvalues[0]
    assert abs(crossing.real) < 1e-8 and abs(crossing.imag) > 1.0  # a complex pair: oscillatory loss
    assert len(equilibria(PLANT, replace(SCENARIO, wob=110e3))) == 0  # past the fold none are left
    for offset, stable in ((-300.0, True), (300.0, False)):
        e = _fast_branch(hopf + offset)
        scenario = replace(SCENARIO, wob=hopf + offset, omega_d=e.omega_bit)  # past the Hopf point none is stable
        assert e.stable is stable
        x0 = _steady_state(PLANT, scenario, e.omega_bit)
        x0[PLANT.linear_part().state_labels.index("omega[2]")] += 0.01
        r = simulate(PLANT, scenario, duration=60.0, initial_state=x0)
        ratio = _swing(r, 50.0, 60.0) / _swing(r, 0.0, 10.0)
        assert (ratio < 0.3) if stable else (ratio > 3.0), ratio


def test_speed_driven_plant_has_the_one_equilibrium_at_omega_d():
    plant = plants.build_plant("two-dof", 2, {"top_drive.kind": "speed"})
    found = equilibria(plant, get_scenario("phase2-smooth"))
    assert len(found) == 1 and found[0].omega_bit == pytest.approx(13.0, rel=1e-12)


def test_published_models_stick_slip_as_their_authors_show():
    for plant_name, scenario_name in (("navarro-lopez-2dof", "navarro-lopez-stick-slip"), ("cheng-4dof", "cheng-stick-slip")):
        r = simulate(plants.build_plant(plant_name, None), get_scenario(scenario_name))
        assert r.stick_onsets()[r.stick_onsets() > 60.0].size >= 3
    r = simulate(PLANT, get_scenario("navarro-lopez-smooth"))
    assert r.stick_onsets().size == 0 or r.stick_onsets().max() < 30.0
    assert abs(r["omega_bit"][-1] - 4.345) < 1e-3
