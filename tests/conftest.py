"""Shared fixtures: the paper's runs are simulated once per test session; under pytest-xdist the simulator's
kernels are compiled once before the workers start."""

from __future__ import annotations

import os
import time
from functools import lru_cache

import pytest

import plants
from workbench.sim.loop import simulate
from workbench.sim.scenarios import get_scenario

FIDELITIES = ("two-dof", "multi-dof")


@lru_cache(maxsize=None)
def paper_run(plant_name: str, scenario_name: str, dt: float = 1e-3):
    scenario = get_scenario(scenario_name)
    plant = plants.build_plant(plant_name, scenario.phase)
    return simulate(plant, scenario, dt=dt)


@pytest.fixture(scope="session")
def run():
    return paper_run


#: Short runs that compile most of the simulator's numba kernels (71 of the 110 signatures the suite uses):
#: the modal kernel for each top-drive kind, the compiled loop, the distributed string's kernel, the RTI's.
_WARM_RUNS = (("two-dof", "phase2-stick-slip", None, {}), ("two-dof", "phase2-stick-slip", "pi", {}),
              ("two-dof", "phase2-stick-slip", None, {"top_drive.kind": "speed"}),
              ("navarro-lopez-2dof", "navarro-lopez-stick-slip", None, {}),
              ("aarsnes-shor-well-b", "aarsnes-shor-startup", "pi", {}), ("two-dof", "phase2-stick-slip", "nmpc", {}))


def pytest_sessionstart(session):
    """Under pytest-xdist (``make test``), before its workers start (its own hook runs last): compile the
    kernels of :data:`_WARM_RUNS` into numba's cache, once. On a fresh clone's empty cache every worker, and
    every process a test starts, compiled them anew until one had written them: the suite took 15 min 52 s
    there against 11 min 15 s with the cache warm (2 cores, 2026-12-23); compiling here took 85 s."""
    if not session.config.getoption("numprocesses", None) or "PYTEST_XDIST_WORKER" in os.environ:
        return
    from controllers import build_controller
    from workbench.sim.scenarios import with_reference_speed

    start = time.monotonic()
    for name, scenario_name, controller, overrides in _WARM_RUNS:
        scenario = get_scenario(scenario_name)
        plant = plants.build_plant(name, scenario.phase, overrides)
        scenario = with_reference_speed(plant, scenario)
        simulate(plant, scenario, build_controller(controller, plant, scenario) if controller else None, duration=1.0)
    print(f"\nthe simulator's kernels compiled or loaded from numba's cache in {time.monotonic() - start:.0f} s")
