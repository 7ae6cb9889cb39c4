"""Resolve names into plants and scenarios, simulate, and write results to disk."""

from __future__ import annotations

from pathlib import Path

from plants import build_plant
from workbench.metrics import SSI_DEFINITION, all_metrics
from workbench.overrides import split_overrides
from workbench.plotting import paper_figures
from workbench.scenarios import apply_scenario_overrides, get_scenario
from workbench.simulate import simulate

__all__ = ["resolve", "simulate_and_write"]


def resolve(plant_names: list[str], scenario_name: str, overrides: dict):
    """The scenario and the plants it names, with ``--set`` overrides applied."""
    base = get_scenario(scenario_name)
    scenario_over, plant_over = split_overrides(overrides, plant_names, base.phase)
    scenario = apply_scenario_overrides(base, scenario_over)
    plants = {name: build_plant(name, scenario.phase, plant_over[name]) for name in plant_names}
    return scenario, plants


def simulate_and_write(
    plant_names: list[str],
    scenario_name: str,
    overrides: dict,
    out_dir: Path,
    *,
    dt: float = 1e-3,
    record_interval: float = 0.01,
    duration: float | None = None,
    plots: bool = True,
) -> dict:
    """Simulate each plant under the scenario; write ``out_dir/<plant>/timeseries.csv`` and
    ``metrics.json``, and the paper's figures unless ``plots`` is false.

    Returns {plant name: (SimResult, metrics dict)}.
    """
    scenario, plants = resolve(plant_names, scenario_name, overrides)
    out_dir = Path(out_dir)
    runs = {}
    for name, plant in plants.items():
        result = simulate(plant, scenario, dt=dt, record_interval=record_interval, duration=duration)
        metrics = all_metrics(result)
        target = out_dir / name
        target.mkdir(parents=True, exist_ok=True)
        result.write_csv(target / "timeseries.csv")
        result.config["metric_definitions"] = {"ssi": SSI_DEFINITION, "window_s": 40.0}
        result.write_metrics(target / "metrics.json", metrics)
        runs[name] = (result, metrics)
    if plots:
        paper_figures({n: r for n, (r, _) in runs.items()}, out_dir, scenario.name)
    return runs
