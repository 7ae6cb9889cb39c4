"""Study files (TOML): which plants, controllers, scenarios and grid a study runs::

    name = "fidelity"
    description = "every controller on three fidelities"
    duration = 100.0            # s, each run
    window = 40.0               # s, the analysis window at the end of each run (default: the metrics window)
    reference = "multi-dof"     # label of the plant mismatch is measured against (default: most states)
    scenarios = ["phase1-stick-slip", "scenario_files/heavy.toml"]

    [[plants]]
    name = "two-dof"            # a catalog name or "rom"; or file = "plant_files/x.toml"
    label = "two-dof"           # optional (default: the name or the file's stem)
    set = { "rom.order" = 16 }  # optional overrides (the keys of --set)
    dt = 2.5e-4                 # optional: the simulation step of this plant [s] (default 0.001)

    [[controllers]]
    name = "soft-speed"
    label = "soft-speed@two-dof"   # optional
    design = "two-dof"             # optional: tuned on (nmpc: predicting with) this plant label;
                                   # default the plant it runs on
    set = { k = 4.0 }              # optional controller settings
    tuned = "reports/x/tuned.toml" # optional: the settings `workbench tune` wrote (set overrides them)

    [grid]                      # optional: every combination is a case
    wob_kN = [40, 60]
    omega_rpm = [60, 90]

    [uncertainty]               # optional: uncertain plant or scenario keys, sampled per grid point
    samples = 16                # (workbench.study.uncertainty: distributions, designs, statistics)
    [uncertainty.parameters]
    "friction.mu_static" = { distribution = "uniform", low = 0.7, high = 0.9 }

    [verdict]                   # optional: thresholds of the whole-rig verdict, by metric
    ssi = 0.15                  # (workbench.analysis.verdict.Thresholds: the keys and their defaults)
    omega_td_oscillation = 0.15

Paths are relative to the study file. Unknown keys are errors naming the
file and listing the allowed keys.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path

from controllers import CONTROLLERS, check_settings, controller_keys, sample_periods
from plants.validation import ConfigError, check_keys, read_toml, require_positive, whole_multiple
from workbench.analysis.metrics import DEFAULT_WINDOW
from workbench.analysis.verdict import Thresholds
from workbench.sim.scenarios import RECORD_INTERVAL, SIMULATION_STEP, setting_of
from workbench.study.uncertainty import Uncertainty, parse_uncertainty

__all__ = ["PlantEntry", "ControllerEntry", "StudySpec", "load_study", "parse_plant", "parse_scenario", "parse_grid",
           "parse_thresholds", "parse_durations", "check_axes", "check_sample_periods"]

_TOP = ("name", "description", "duration", "window", "reference", "scenarios", "plants", "controllers", "grid",
        "verdict", "uncertainty")
_PLANT = ("name", "file", "label", "set", "dt")
_CONTROLLER = ("name", "label", "design", "set", "tuned")


@dataclass(frozen=True)
class PlantEntry:
    """A plant of the study: ``kind`` catalog | rom | file, ``name`` (or path), ``overrides``; ``dt`` its simulation
    step [s] (None: the simulator's default)."""

    label: str
    kind: str
    name: str
    overrides: tuple  # ((key, value), ...)
    dt: float | None = None

    @property
    def step(self) -> float:
        """Its simulation step [s]: ``dt``, or the simulator's default
        :data:`~workbench.sim.scenarios.SIMULATION_STEP`."""
        return self.dt if self.dt is not None else SIMULATION_STEP


@dataclass(frozen=True)
class ControllerEntry:
    """A controller of the study: its ``label`` in the report, controller ``name``, the ``design`` plant label it
    is tuned on (None: the plant it runs on) and its ``settings`` as ((key, value), ...)."""

    label: str
    name: str
    design: str | None
    settings: tuple  # ((key, value), ...)


@dataclass(frozen=True)
class StudySpec:
    """A validated study. ``grid``: ((key, (values...)), ...); durations in s; ``verdict``: the thresholds
    the report judges each case by; ``uncertainty``: the sampled keys (None: none)."""

    path: str
    name: str
    description: str
    plants: tuple[PlantEntry, ...]
    controllers: tuple[ControllerEntry, ...]
    scenarios: tuple[str, ...]
    grid: tuple
    duration: float
    window: float
    reference: str
    verdict: Thresholds = field(default_factory=Thresholds)
    uncertainty: Uncertainty | None = None


def _settings(where: str, value) -> tuple:
    if not isinstance(value, dict):
        raise ConfigError(f"{where}.set: expected a table of KEY = VALUE, got {value!r}")
    return tuple(sorted(value.items()))


def parse_plant(path: Path, i: int, table: dict, section: str = "plants") -> PlantEntry:
    """Entry ``i`` of the plant list ``section`` of file ``path`` (errors name the file, list and key)."""
    where = f"{path}: {section}[{i}]"
    check_keys(where, table, (), _PLANT)
    if ("name" in table) == ("file" in table):
        raise ConfigError(f"{where}: give exactly one of 'name' (catalog or 'rom') or 'file'")
    if "file" in table:
        file = (path.parent / table["file"]).resolve()
        if not file.is_file():
            raise ConfigError(f"{where}.file = {table['file']!r}: no such plant file")
        kind, name, label = "file", str(file), Path(table["file"]).stem
    else:
        from plants import PLANTS

        name = str(table["name"])
        if name != "rom" and name not in PLANTS:
            raise ConfigError(f"{where}.name = {name!r}: unknown; expected one of {', '.join([*PLANTS, 'rom'])}")
        kind, label = ("rom" if name == "rom" else "catalog"), name
    dt = require_positive(f"{where}.dt", table["dt"]) if "dt" in table else None
    if dt is not None and not whole_multiple(RECORD_INTERVAL, dt):
        raise ConfigError(f"{where}.dt = {dt!r} s: expected a simulation step that divides the record interval "
                          f"{RECORD_INTERVAL:g} s (every case is recorded at it)")
    return PlantEntry(str(table.get("label", label)), kind, name, _settings(where, table.get("set", {})), dt)


def _controller(path: Path, i: int, table: dict, labels: set) -> ControllerEntry:
    where = f"{path}: controllers[{i}]"
    check_keys(where, table, ("name",), tuple(k for k in _CONTROLLER if k != "name"))
    name = str(table["name"])
    if name not in CONTROLLERS:
        raise ConfigError(f"{where}.name = {name!r}: unknown; expected one of {', '.join(CONTROLLERS)}")
    design = table.get("design")
    if design is not None and design not in labels:
        raise ConfigError(f"{where}.design = {design!r}: not a plant label of the study; expected one of {', '.join(sorted(labels))}")
    label = str(table.get("label", name if design is None else f"{name}@{design}"))
    settings = dict(_settings(where, table.get("set", {})))
    if "tuned" in table:  # the tuned.toml of `workbench tune`; set overrides it
        from workbench.overrides import read_controller_file

        tuned, given = read_controller_file(path.parent / str(table["tuned"]), f"{where}.tuned")
        if tuned != name:
            raise ConfigError(f"{where}.tuned = {table['tuned']!r}: holds settings of {tuned!r}; expected {name!r}")
        settings = {**given, **settings}
    if unknown := [k for k in settings if k not in controller_keys(name)]:  # (found here, not in each case's run)
        valid = ", ".join(controller_keys(name)) or f"none, the {name} controller has no settings"
        raise ConfigError(f"{where}.set.{unknown[0]}: not a setting of {name!r}; valid: {valid}")
    try:
        check_settings(name, settings)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    return ControllerEntry(label, name, design, tuple(sorted(settings.items())))


def parse_scenario(path: Path, i: int, value) -> str:
    """Entry ``i`` of the file's ``scenarios``: a catalog name, or a .toml file (made absolute)."""
    from workbench.sim.scenarios import SCENARIOS

    value = str(value)
    if value.endswith(".toml"):
        file = (path.parent / value).resolve()
        if not file.is_file():
            raise ConfigError(f"{path}: scenarios[{i}] = {value!r}: no such scenario file")
        return str(file)
    if value not in SCENARIOS:
        raise ConfigError(f"{path}: scenarios[{i}] = {value!r}: unknown; expected one of {', '.join(SCENARIOS)} or a .toml file")
    return value


def parse_grid(path: Path, table, where: str = "grid") -> tuple:
    """A ``[grid]`` table (KEY = [values]) as ((key, (values...)), ...)."""
    if not isinstance(table, dict):
        raise ConfigError(f"{path}: {where}: expected a table of KEY = [values]")
    out = []
    for key, values in table.items():
        if not isinstance(values, list) or not values:
            raise ConfigError(f"{path}: {where}.{key} = {values!r}: expected a non-empty list of values")
        out.append((key, tuple(values)))
    return tuple(out)


def check_axes(path: Path, grid: tuple, uncertainty: Uncertainty | None, where: str = "grid") -> None:
    """Refuse two axes of the cases that set one thing, where one would override the other: a key both on the
    grid (table ``where``) and uncertain, or two keys of one scenario field in different units (``wob_kN`` and
    ``wob``)."""
    axes = [(f"{where}.{k}", k) for k, _ in grid]
    axes += [(f"uncertainty.parameters.{k}", k) for k in (uncertainty.keys if uncertainty is not None else ())]
    named = {}
    for axis, key in axes:
        if (other := named.get(setting_of(key))) is not None:
            if other[1] == key:
                raise ConfigError(f"{path}: {axis}: also {other[0]}; expected each key in one of grid and uncertainty")
            raise ConfigError(f"{path}: {axis}: sets the scenario's {setting_of(key)}, as {other[0]} does; "
                              "expected one of them")
        named[setting_of(key)] = (axis, key)


def check_sample_periods(path: Path, plants, controllers, searched: tuple[str, ...] = ()) -> None:
    """Refuse a controller whose sample period, or its drive's (:func:`controllers.sample_periods`, the given or
    default ``dt`` and ``drive_dt``), is not a whole number of a plant's simulation steps (its ``dt``, default
    :data:`~workbench.sim.scenarios.SIMULATION_STEP`): each of its cases on that plant would fail. ``searched``:
    settings a tuner varies (never among a controller's fixed ones), not checked here: the tuner checks
    the values it can draw (:func:`workbench.tune.spec.check_searched_periods`)."""
    for c in controllers:
        try:
            periods = {k: v for k, v in sample_periods(c.name, dict(c.settings)).items() if k not in searched}
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from None
        for p in plants:
            for key, period in periods.items():
                if not whole_multiple(period, p.step):
                    raise ConfigError(f"{path}: controller {c.label!r}: controller.{key} = {period!r} s is not a "
                                      f"whole multiple of the simulation step dt = {p.step!r} s of plant {p.label!r}; "
                                      "expected a multiple of it (or another dt for that plant)")


def parse_durations(path: Path, table: dict, duration: float, window: float) -> tuple[float, float]:
    """The file's ``duration`` and ``window`` [s] (defaults given), each > 0, the window no longer than a run, the
    duration a whole multiple of the record interval :data:`~workbench.sim.scenarios.RECORD_INTERVAL`."""
    try:
        duration = require_positive("duration", table.get("duration", duration))
        window = require_positive("window", table.get("window", window))
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    if window > duration:
        raise ConfigError(f"{path}: window = {window!r}: expected <= duration = {duration!r} s")
    if not whole_multiple(duration, RECORD_INTERVAL):
        raise ConfigError(f"{path}: duration = {duration!r}: expected a whole multiple of the record interval "
                          f"{RECORD_INTERVAL:g} s (each case is recorded to its end)")
    return duration, window


def parse_thresholds(path: Path, table) -> Thresholds:
    """A ``[verdict]`` table as :class:`~workbench.analysis.verdict.Thresholds`."""
    check_keys(f"{path}: verdict", table, (), tuple(f.name for f in fields(Thresholds)))
    try:
        return Thresholds(**table)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def load_study(path) -> StudySpec:
    """Read and validate a study file (:class:`~plants.validation.ConfigError` naming the file and key on bad input)."""
    path = Path(path)
    table = read_toml(path, "study")
    required = ("name", "plants", "controllers", "scenarios")
    check_keys(str(path), table, required, tuple(k for k in _TOP if k not in required))
    for key in ("plants", "controllers", "scenarios"):
        if not isinstance(table[key], list) or not table[key]:
            raise ConfigError(f"{path}: {key}: expected a non-empty list")
    plants = tuple(parse_plant(path, i, p) for i, p in enumerate(table["plants"]))
    labels = [p.label for p in plants]
    if len(set(labels)) != len(labels):
        raise ConfigError(f"{path}: plants: labels must be unique, got {labels}")
    controllers = tuple(_controller(path, i, c, set(labels)) for i, c in enumerate(table["controllers"]))
    if len({c.label for c in controllers}) != len(controllers):
        raise ConfigError(f"{path}: controllers: labels must be unique, got {[c.label for c in controllers]}")
    check_sample_periods(path, plants, controllers)
    scenarios = tuple(parse_scenario(path, i, s) for i, s in enumerate(table["scenarios"]))
    duration, window = parse_durations(path, table, 100.0, DEFAULT_WINDOW)
    reference = table.get("reference")
    if reference is not None and reference not in labels:
        raise ConfigError(f"{path}: reference = {reference!r}: not a plant label; expected one of {', '.join(labels)}")
    grid = parse_grid(path, table.get("grid", {}))
    uncertainty = parse_uncertainty(path, table["uncertainty"]) if "uncertainty" in table else None
    check_axes(path, grid, uncertainty)
    return StudySpec(str(path), str(table["name"]), str(table.get("description", "")), plants, controllers,
                     scenarios, grid, duration, window, reference or "",
                     parse_thresholds(path, table.get("verdict", {})), uncertainty)
