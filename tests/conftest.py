"""Shared fixtures: one BLAS thread for every test; the paper's runs are simulated once per test session."""

from __future__ import annotations

from functools import lru_cache

import pytest

import plants
from workbench.sim.loop import simulate
from workbench.sim.scenarios import get_scenario
from workbench.threads import one_blas_thread

FIDELITIES = ("two-dof", "multi-dof")


@pytest.fixture(scope="session", autouse=True)
def _one_blas_thread():
    """Every test's linear algebra on one BLAS thread, as a study's cases and the command line run theirs. A
    closed loop near stick–slip amplifies the last digits that BLAS threading changes, and the plants' caches
    keep whichever digits built them first: left threaded, a test's outcome depended on which tests its worker
    ran before it (the trust region rejected four steps at sample 7 of a run, or none)."""
    with one_blas_thread():
        yield


@lru_cache(maxsize=None)
def paper_run(plant_name: str, scenario_name: str, dt: float = 1e-3):
    scenario = get_scenario(scenario_name)
    plant = plants.build_plant(plant_name, scenario.phase)
    return simulate(plant, scenario, dt=dt)


@pytest.fixture(scope="session")
def run():
    return paper_run
