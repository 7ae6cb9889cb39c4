"""A study's cases: the product of plants × controllers × scenarios × grid (× the uncertainty's samples), each
fully resolved.

A case's identity is a hash of its resolved configuration (the plant's and the
design plant's parameters, the controller and its settings, the scenario after
grid overrides, duration and window), so it is stable across runs and
machines and changes whenever anything that affects the result does.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import warnings
from dataclasses import dataclass
from functools import lru_cache

from plants.sources import PlantSource
from plants.validation import ConfigError
from workbench.sim.scenarios import SCENARIO_KEYS, apply_scenario_overrides, get_scenario, load_scenario_file
from workbench.study.case_warnings import recording
from workbench.study.spec import StudySpec
from workbench.study.uncertainty import SAMPLE_KEY, draw
from workbench.threads import one_blas_thread

__all__ = ["Case", "plan", "scenario_of", "plant_of", "reference_label"]


@dataclass(frozen=True)
class Case:
    """One run of a study. ``recipe`` holds what a worker needs (plain, picklable data)."""

    id: str
    plant: str
    controller: str
    design: str
    scenario: str
    grid: tuple  # ((key, value), ...)
    recipe: dict
    config: dict


def _values(grid: tuple) -> list[str]:
    """A grid point's values in words (an uncertainty sample by its number), for a message."""
    return [f"uncertainty sample {v}" if k == SAMPLE_KEY else f"{k} = {v:.6g}" if isinstance(v, float) else f"{k} = {v}"
            for k, v in grid]


def _described(case: Case) -> str:
    """A case in words, for a message: its plant, controller (and design plant), scenario and grid point."""
    words = [f"plant {case.plant}", f"controller {case.controller}" + (f"@{case.design}" if case.design else ""),
             f"scenario {case.scenario}"]
    return ", ".join(words + _values(case.grid))


def scenario_of(name: str, overrides: dict):
    """The scenario ``name`` (catalog or .toml file) with scenario-key ``overrides``."""
    base = load_scenario_file(name) if name.endswith(".toml") else get_scenario(name)
    return apply_scenario_overrides(base, overrides)


@lru_cache(maxsize=256)
def _built(kind: str, name: str, phase, overrides: tuple):
    """The plant, and the warnings its building raised (kept with it: each case it serves raises them again)."""
    with recording() as notes:
        plant = PlantSource(kind, name).build(phase, dict(overrides))
    return plant, tuple(notes)


def plant_of(entry: dict, phase, overrides: dict):
    """The plant of a recipe entry ({kind, name, overrides}) for ``phase``, with grid ``overrides`` it accepts;
    the warnings of its building (a ROM's steady gains) are raised on every call, built or cached."""
    source = PlantSource(entry["kind"], entry["name"])
    accepted = source.keys(phase, dict(entry["overrides"]).get("rom.of"))
    extra = {k: v for k, v in overrides.items() if k in accepted}
    plant, notes = _built(entry["kind"], entry["name"], phase,
                          tuple(sorted({**dict(entry["overrides"]), **extra}.items())))
    for category, message in notes:
        warnings.warn(message, category, stacklevel=2)
    return plant


def _entry(p) -> dict:
    return {"label": p.label, "kind": p.kind, "name": p.name, "overrides": list(p.overrides)}


def _digest(config: dict) -> str:
    text = json.dumps(config, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def reference_label(spec: StudySpec) -> str:
    """The study's reference plant: as given, else the plant with the most states (the highest fidelity)."""
    if spec.reference:
        return spec.reference
    with one_blas_thread(), recording():  # plants are cached: build them as the runner's cases do (their
        return _most_states(spec)         # warnings are the cases': each case records them)


def _most_states(spec: StudySpec) -> str:
    first = spec.scenarios[0]
    phase = scenario_of(first, {}).phase
    sizes = {p.label: plant_of(_entry(p), phase, {}).linear_part().nstates for p in spec.plants}
    return max(sizes, key=sizes.get)


def plan(spec: StudySpec) -> list[Case]:
    """Every case of ``spec``, in a fixed order (plants, controllers, scenarios, grid, samples).

    Plants are built (and cached) on one BLAS thread, as :func:`workbench.study.runner.run_case`
    builds them, so a serial run reuses bit-identical plants. Their warnings (a ROM's steady gains) are not
    shown here: they are the cases', which record them when they run (:mod:`workbench.study.case_warnings`)."""
    with one_blas_thread(), recording():
        return _plan(spec)


def _plan(spec: StudySpec) -> list[Case]:
    keys = [k for k, _ in spec.grid]
    points = list(itertools.product(*[values for _, values in spec.grid])) or [()]
    # each sample: its number and its sampled values, on top of the grid point
    samples = [((SAMPLE_KEY, i), *values) for i, values in enumerate(draw(spec.uncertainty))] \
        if spec.uncertainty is not None else [()]
    by_label = {p.label: p for p in spec.plants}
    cases = []
    for plant, controller, scenario_name, point, sample in itertools.product(spec.plants, spec.controllers,
                                                                             spec.scenarios, points, samples):
        grid = tuple(zip(keys, point)) + tuple(sample)
        scenario_over = {k: v for k, v in grid if k in SCENARIO_KEYS}
        plant_over = {k: v for k, v in grid if k not in SCENARIO_KEYS and k != SAMPLE_KEY}
        at = f" at {', '.join(_values(grid))}" if grid else ""
        try:
            scenario = scenario_of(scenario_name, scenario_over)
        except ConfigError as exc:
            raise ConfigError(f"{spec.path}: scenarios{at}: {exc}") from None
        entry = _entry(plant)
        design = by_label[controller.design] if controller.design else None
        for key in plant_over:
            if not any(key in PlantSource(q.kind, q.name).keys(scenario.phase, dict(q.overrides).get("rom.of"))
                       for q in spec.plants):
                table = "uncertainty.parameters" if spec.uncertainty and key in spec.uncertainty.keys else "grid"
                raise ConfigError(f"{spec.path}: {table}.{key}: not a scenario key ({', '.join(SCENARIO_KEYS)}) "
                                  "nor a parameter of any plant of the study")
        try:
            built = plant_of(entry, scenario.phase, plant_over)
            design_built = plant_of(_entry(design), scenario.phase, plant_over) if design else None
        except ConfigError as exc:
            hint = ("; expected every draw of [uncertainty.parameters] to make a valid plant (narrow the ranges)"
                    if any(k == SAMPLE_KEY for k, _ in grid) else "")
            raise ConfigError(f"{spec.path}: plants ({plant.label}){at}: {exc}{hint}") from None
        config = {
            "plant": built.config(),
            "design_plant": design_built.config() if design_built is not None else None,
            "controller": {"name": controller.name, "settings": dict(controller.settings)},
            "scenario": scenario.config(),
            "duration": spec.duration,
            "window": spec.window,
        }
        if plant.dt is not None:  # (only then: the other cases keep their ids)
            config["dt"] = plant.dt
        recipe = {
            "plant": entry, "design": _entry(design) if design else None,
            "controller": controller.name, "settings": dict(controller.settings),
            "scenario": scenario_name, "scenario_overrides": scenario_over, "plant_overrides": plant_over,
            "duration": spec.duration, "window": spec.window, "dt": plant.dt,
        }
        cases.append(Case(_digest(config), plant.label, controller.label, controller.design or "",
                          scenario.name, grid, recipe, config))
    seen = {}
    for case in cases:
        if case.id in seen:
            raise ConfigError(f"{spec.path}: two cases resolve to the same configuration ({_described(seen[case.id])}; "
                              f"{_described(case)}); expected each plant, controller, scenario and grid value once")
        seen[case.id] = case
    return cases
