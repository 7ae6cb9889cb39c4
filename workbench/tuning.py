"""Closed loops for interactive tuning, as the notebooks in ``studies/notebooks`` run them.

One call runs a controller on one of the three fidelities the workbench
compares (``two-dof``, ``rom16`` — the 200-DOF balanced to 16 states with the
drive closed — and ``multi-dof``) and returns what a tuning view shows: the
simulated result, its metrics, the linearised closed-loop poles (linear
controllers) and the wall time it took [s].
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import lru_cache

from controllers import LinearController, build_controller
from plants.sources import PlantSource
from workbench.analysis.metrics import DEFAULT_WINDOW, all_metrics
from workbench.sim.loop import simulate
from workbench.sim.scenarios import apply_scenario_overrides, get_scenario

__all__ = ["FIDELITIES", "TuningRun", "fidelity_plant", "closed_loop"]

#: label → (plant source kind, name, overrides)
FIDELITIES = {
    "two-dof": ("catalog", "two-dof", {}),
    "rom16": ("rom", "rom", {"rom.order": 16, "rom.of": "multi-dof", "rom.channels": "torque"}),
    "multi-dof": ("catalog", "multi-dof", {}),
}


@dataclass
class TuningRun:
    """One closed loop of the tuning helpers: its ``SimResult``, ``metrics`` (:func:`~workbench.analysis.metrics.all_metrics`),
    the linearised loop's ``stability`` report (None if not asked for or not linear), the ``wall_time`` of the
    simulation [s] and the ``controller``."""

    result: object
    metrics: dict
    stability: dict | None
    wall_time: float
    controller: object


@lru_cache(maxsize=16)
def fidelity_plant(label: str, phase: int):
    """The plant of fidelity ``label`` for drilling ``phase`` (cached: the ROM is reduced once)."""
    kind, name, overrides = FIDELITIES[label]
    return PlantSource(kind, name).build(phase, dict(overrides))


def closed_loop(label: str, controller: str = "soft-speed", settings: dict | None = None,
                scenario: str = "phase2-stick-slip", wob_kN: float | None = None, omega_rpm: float | None = None,
                duration: float | None = None, poles: bool = True) -> TuningRun:
    """Run ``controller`` (with ``settings``) on fidelity ``label`` under ``scenario`` at the given WOB [kN]
    and rotary speed [rpm]; ``poles`` adds the linearised closed loop's poles (linear controllers)."""
    from workbench.analysis.stability import stability_report

    over = {k: v for k, v in (("wob_kN", wob_kN), ("omega_rpm", omega_rpm)) if v is not None}
    sc = apply_scenario_overrides(get_scenario(scenario), over)
    start = time.perf_counter()
    plant = fidelity_plant(label, sc.phase)
    ctrl = build_controller(controller, plant, sc, dict(settings or {}))
    result = simulate(plant, sc, ctrl, duration=duration)
    report = stability_report(plant, sc, ctrl) if poles and isinstance(ctrl, LinearController) else None
    return TuningRun(result, all_metrics(result, min(DEFAULT_WINDOW, result.t[-1] / 2)), report,
                     time.perf_counter() - start, ctrl)
