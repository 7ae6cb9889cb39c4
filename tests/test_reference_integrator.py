"""The exact modal simulator against an independent event-driven solve_ivp integration.

The reference (bench/solve_ivp_baseline.py) integrates the same linear part
with BDF at rtol 1e-10 and locates stick/slip transitions by root finding.
On the 2-DOF (periodic, not chaotic) the largest bit-speed difference over
60 s must fall by more than 3 per halving of dt (second order: measured
4.4e-4, 1.1e-4, 2.7e-5, 6.5e-6 rad/s at dt = 2, 1, 0.5, 0.25 ms) and be
below 5e-4 rad/s at the default 1 ms.
"""

import importlib.util
from dataclasses import replace
from pathlib import Path

import numpy as np

import plants
from workbench.sim.loop import simulate
from workbench.sim.scenarios import get_scenario

_SPEC = importlib.util.spec_from_file_location(
    "solve_ivp_baseline", Path(__file__).resolve().parents[1] / "bench" / "solve_ivp_baseline.py"
)
baseline = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(baseline)


def _max_error(plant, scenario, dt, t_ref, w_ref) -> float:
    ours = simulate(plant, scenario, dt=dt)
    index = np.rint(t_ref / 0.01).astype(int)
    return float(np.max(np.abs(ours["omega_bit"][index] - w_ref)))


def test_two_dof_stick_slip_converges_to_solve_ivp():
    scenario = replace(get_scenario("phase2-stick-slip"), duration=60.0)
    plant = plants.build_plant("two-dof", 2)
    t_ref, w_ref = baseline.simulate_solve_ivp(plant, scenario, rtol=1e-10, atol=1e-12)
    # The reference adds the event instants to the 10 ms grid; compare on the grid only.
    phase = (t_ref / 0.01) % 1.0
    on_grid = (phase < 1e-6) | (phase > 1 - 1e-6)
    t_ref, w_ref = t_ref[on_grid], w_ref[on_grid]
    _, first = np.unique(np.rint(t_ref / 0.01), return_index=True)
    t_ref, w_ref = t_ref[first], w_ref[first]
    assert t_ref.size == 6001
    errors = [_max_error(plant, scenario, dt, t_ref, w_ref) for dt in (2e-3, 1e-3, 5e-4)]
    assert errors[1] < 5e-4  # rad/s, against a peak of 28.5 rad/s
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all(ratios > 3.0), (errors, ratios)  # second order in dt: ~4 per halving
