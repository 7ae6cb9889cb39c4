"""Resolve names into plants and scenarios, simulate, and write results to disk."""

from __future__ import annotations

import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np

from controllers import build_controller
from plants import plant_defaults
from plants.distributed import DistributedPlant
from plants.drive import DRIVE_KEYS, DriveLimits
from plants.sources import PlantSource, plant_sources
from plants.validation import AfterRunWarning, ConfigError, require_integer
from workbench.analysis.fatigue import damage_rates
from workbench.analysis.metrics import DEFAULT_WINDOW, SSI_DEFINITION, all_metrics
from workbench.errors import SimulationInterrupted
from workbench.plotting import fatigue_figure, paper_figures, profile_figure
from workbench.sim.loop import simulate
from workbench.sim.measurements import NOISY_CHANNELS, MeasurementSpec
from workbench.sim.scenarios import (RECORD_INTERVAL, SCENARIO_KEYS, apply_scenario_overrides, get_scenario,
                                     load_scenario_file, with_reference_speed)
from workbench.sim.wave_engine import DistributedEngine

__all__ = ["resolve", "split_controller_settings", "split_drive_limits", "split_measurement", "simulate_and_write", "ShortRunWarning",
           "PhaseNotUsedWarning", "route_overrides"]


def split_controller_settings(overrides: dict) -> tuple[dict, dict]:
    """(the ``controller.KEY`` settings without their prefix, the other overrides)."""
    settings = {k.split(".", 1)[1]: v for k, v in overrides.items() if k.startswith("controller.")}
    return settings, {k: v for k, v in overrides.items() if not k.startswith("controller.")}


def split_drive_limits(overrides: dict) -> tuple[DriveLimits, dict]:
    """(the drive limits with the ``drive.KEY`` settings applied, the other overrides)."""
    settings = {k.split(".", 1)[1]: v for k, v in overrides.items() if k.startswith("drive.")}
    for key in settings:
        if key not in DRIVE_KEYS:
            raise ConfigError(f"--set drive.{key}: unknown; valid: {', '.join('drive.' + k for k in DRIVE_KEYS)}")
    if "torque_limit" in settings:
        raise ConfigError("--set drive.torque_limit: the torque limit is the controller's: use controller.torque_limit")
    return DriveLimits(**settings), {k: v for k, v in overrides.items() if not k.startswith("drive.")}


def split_measurement(overrides: dict) -> tuple[MeasurementSpec | None, dict]:
    """(the rig's measurements with the ``measurement.KEY`` settings — ``noise.CHANNEL`` [SI], ``seed``,
    ``mwd_period`` [s], ``mwd_delay`` [s] — or None if there are none, the other overrides)."""
    settings = {k.split(".", 1)[1]: v for k, v in overrides.items() if k.startswith("measurement.")}
    rest = {k: v for k, v in overrides.items() if not k.startswith("measurement.")}
    if not settings:
        return None, rest
    noise, fields = {}, {}
    valid = [f"noise.{c}" for c in NOISY_CHANNELS] + ["seed", "mwd_period", "mwd_delay"]
    for key, value in settings.items():
        if key not in valid:
            raise ConfigError(f"--set measurement.{key}: unknown; valid: {', '.join('measurement.' + k for k in valid)}")
        if key.startswith("noise."):
            noise[key.split(".", 1)[1]] = value
        elif key == "seed":
            fields["seed"] = require_integer("measurement.seed", value, 0)
        else:
            fields[key] = value
    return MeasurementSpec(noise=noise, **fields), rest


def resolve(plant_names: list[str], scenario_name: str | None, overrides: dict,
            plant_files: list[str] = (), scenario_file: str | None = None):
    """The scenario (by name or file) and the plants, with ``--set`` overrides applied
    (``controller.*`` keys are not for this: see :func:`split_controller_settings`).

    Returns (scenario, {label: plant}).
    """
    if (scenario_name is None) == (scenario_file is None):
        raise ConfigError("expected exactly one of --scenario NAME or --scenario-file FILE")
    base = get_scenario(scenario_name) if scenario_file is None else load_scenario_file(scenario_file)
    sources = plant_sources(plant_names, list(plant_files))
    scenario_over, per_source = route_overrides(overrides, sources, base.phase)
    scenario = apply_scenario_overrides(base, scenario_over)
    built = {}
    for source, over in zip(sources, per_source):
        label = source.label
        while label in built:
            label += "'"
        built[label] = source.build(scenario.phase, over)
        if scenario.phase is not None and not source.takes_phase(over.get("rom.of")):
            depth = plant_defaults("two-dof", scenario.phase)["string.length"]
            warnings.warn(f"plant {label!r} has its own string, so the drilling phase {scenario.phase} of scenario "
                          f"{scenario.name!r} (the paper's {depth:g} m well) does not apply to it, only the scenario's "
                          "operating point (omega_d, wob, torque)", PhaseNotUsedWarning, stacklevel=2)
    return scenario, built


class PhaseNotUsedWarning(AfterRunWarning):
    """A plant with its own string (a published model, a plant file) runs a scenario of one of the paper's wells:
    the scenario's operating point applies to it, its drilling phase does not."""


def simulate_and_write(
    plant_names: list[str],
    scenario_name: str | None,
    overrides: dict,
    out_dir: Path,
    *,
    plant_files: list[str] = (),
    scenario_file: str | None = None,
    controller: str = "open-loop",
    dt: float = 1e-3,
    record_interval: float = RECORD_INTERVAL,
    duration: float | None = None,
    plots: bool = True,
    profiles: tuple[float, ...] = (),
    on_written: Callable[[str, object, dict], None] | None = None,
) -> dict:
    """Simulate each plant under the scenario; write ``out_dir/<plant>/timeseries.csv`` and
    ``metrics.json``, and the paper's figures unless ``plots`` is false; for a plant that knows its
    cross-sections (:mod:`plants.stations`), ``<plant>/fatigue.csv`` (depth [m], largest shear stress range
    [MPa], Miner damage rate [1/h] per station over the metrics' window) and, with ``plots``, ``fatigue.png``
    of them all. The metrics are over the last :data:`~workbench.analysis.metrics.DEFAULT_WINDOW` seconds, or the
    whole run if it is shorter (:class:`ShortRunWarning`). With ``profiles`` (times [s]),
    a distributed plant's speed and torque along the string at those times go to ``profiles.csv``
    and ``profiles.png`` in its folder (only a distributed plant has them: others raise). ``on_written(name,
    result, metrics)`` is called as soon as each plant's files are written, so that a caller can report each run
    as it ends (an interrupted call leaves the plants already written on disk; the figures comparing the plants
    come after the last). A plant's run stopped by Ctrl-C is written as far as it got (its
    ``config["simulation"]``: ``duration`` reached, ``interrupted_of`` asked) and reported to ``on_written``;
    then the :class:`~workbench.errors.SimulationInterrupted` goes on to the caller.

    Returns {plant name: (SimResult, metrics dict)}.
    """
    if duration is not None and "duration" in overrides:
        raise ConfigError(f"--duration {duration:g} and --set duration={overrides['duration']}: both set the run's "
                          "length; expected one of them")
    settings, overrides = split_controller_settings(overrides)
    rig_keys = [k for k in overrides if k.startswith(("drive.", "measurement."))]
    limits, overrides = split_drive_limits(overrides)
    measurement, overrides = split_measurement(overrides)
    if controller == "open-loop" and rig_keys:
        why = ("measures nothing" if rig_keys[0].startswith("measurement.")
               else "applies its constant command without the drive or its limits")
        raise ConfigError(f"--set {rig_keys[0]}: the open-loop drive {why}; expected a closed-loop --controller")
    scenario, plants = resolve(plant_names, scenario_name, overrides, plant_files, scenario_file)
    for plant in plants.values() if measurement is not None else ():
        measurement.check_plant(plant)  # (before the first run: simulate checks it again)
    scenarios = {name: with_reference_speed(plant, scenario) for name, plant in plants.items()}
    controllers = {name: build_controller(controller, plant, scenarios[name], settings)
                   for name, plant in plants.items()}
    out_dir = Path(out_dir)
    runs = {}
    if profiles:
        lumped = [name for name, plant in plants.items() if not isinstance(plant, DistributedPlant)]
        if lumped:
            raise ConfigError(f"--profiles: plant {lumped[0]!r} is not a distributed string; profiles along the "
                              "string are kept for distributed plants only (e.g. aarsnes-shor-well-b)")
    if profiles and max(profiles) > (length := duration or scenario.duration):
        raise ConfigError(f"--profiles: {max(profiles):g} s is after the run's end at {length:g} s; expected times within "
                          "the run")
    engines = {name: DistributedEngine(plant, scenarios[name], dt, profiles) if profiles else None
               for name, plant in plants.items()}  # (each checks its profile times before any run)
    rates = {}
    for name, plant in plants.items():
        engine = engines[name]
        interrupted = None
        try:
            result = simulate(plant, scenarios[name], controllers[name], dt=dt, record_interval=record_interval,
                              duration=duration, drive_limits=None if controller == "open-loop" else limits,
                              measurement=measurement, engine=engine)
        except SimulationInterrupted as stop:  # Ctrl-C: this plant's run so far is written, then the stop goes on
            result, interrupted = stop.result, stop
        window = _window(result.config["simulation"]["duration"])
        along = damage_rates(result, window)
        metrics = all_metrics(result, window, along)
        target = out_dir / name
        target.mkdir(parents=True, exist_ok=True)
        if engine is not None:
            _write_profiles(engine.profiles(), target, f"{name}, {scenario.name}", plots)
        if along is not None:
            rates[name] = along
            np.savetxt(target / "fatigue.csv", np.column_stack([along["depth"], along["stress_range_max"],
                                                                along["damage_rate"]]),
                       delimiter=",", fmt="%.10g", header="depth_m,stress_range_max_MPa,damage_rate_per_h",
                       comments="")
        result.write_csv(target / "timeseries.csv")
        result.config["metric_definitions"] = {"ssi": SSI_DEFINITION, "window_s": window}
        result.write_metrics(target / "metrics.json", metrics)
        runs[name] = (result, metrics)
        if on_written is not None:
            on_written(name, result, metrics)
        if interrupted is not None:
            raise interrupted
    if plots:
        paper_figures({n: r for n, (r, _) in runs.items()}, out_dir, scenario.name)
        if rates:
            fatigue_figure(rates, out_dir / "fatigue.png", f"{scenario.name}, last {window:g} s")
    return runs


class ShortRunWarning(UserWarning):
    """The run is shorter than the metrics' window: they are taken over the whole run, start-up included."""


def _window(duration: float) -> float:
    """The metrics' window [s] for a run of ``duration`` [s]: the default one, or the whole run if shorter (warned)."""
    if duration >= DEFAULT_WINDOW:
        return DEFAULT_WINDOW
    warnings.warn(f"duration = {duration:g} s: shorter than the metrics' {DEFAULT_WINDOW:g} s window, so they are over "
                  "the whole run, the start-up from rest included (metrics.json's metric_definitions.window_s)",
                  ShortRunWarning, stacklevel=3)
    return float(duration)


def _write_profiles(profiles: dict, target: Path, title: str, plots: bool) -> None:
    """``profiles.csv`` (t [s], depth [m], omega [rad/s], torque [N·m], a row per node and time) and the figure."""
    rows = [(t, d, w, q) for t, omega, torque in zip(profiles["t"], profiles["omega"], profiles["torque"])
            for d, w, q in zip(profiles["depth"], omega, torque)]
    np.savetxt(target / "profiles.csv", np.array(rows).reshape(-1, 4), delimiter=",", fmt="%.10g",
               header="t_s,depth_m,omega_rad_s,torque_Nm", comments="")
    if plots:
        profile_figure(profiles, target / "profiles.png", title)


def route_overrides(overrides: dict, sources: list[PlantSource], phase) -> tuple[dict, list[dict]]:
    """Split ``--set`` into scenario overrides and, per source, the keys it accepts.

    A plant key applies to every source that accepts it and must belong to at least one.
    """
    scenario = {k: v for k, v in overrides.items() if k in SCENARIO_KEYS}
    rom_of = overrides.get("rom.of")
    accepted = [src.keys(phase, rom_of) for src in sources]
    per_source = [{} for _ in sources]
    for key, value in overrides.items():
        if key in SCENARIO_KEYS:
            continue
        owners = [i for i, keys in enumerate(accepted) if key in keys]
        if not owners:
            valid = sorted(set(SCENARIO_KEYS).union(*accepted))
            raise ConfigError(f"--set {key}: unknown key; valid: {', '.join(valid)}")
        for i in owners:
            per_source[i][key] = value
    return scenario, per_source
