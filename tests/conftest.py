"""Shared fixtures: the paper's runs are simulated once per test session."""

from __future__ import annotations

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
