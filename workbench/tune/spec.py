"""Tuning files (TOML): which controller settings to search, on which design plants, against what::

    name = "robust-soft-speed"
    description = "soft-speed tuned on the ROM over uncertain friction and WOB"
    controller = "soft-speed"
    set = { dt = 0.01 }           # optional: fixed settings of the controller
    duration = 60.0               # s, each run
    window = 30.0                 # s, the analysis window at the end of each run
    scenarios = ["phase1-stick-slip", "phase2-stick-slip"]

    [[design]]                    # the plants the search sees (the tables of a study's [[plants]]);
    name = "rom"                  # the controller is built on the first and run on each
    label = "rom16"
    set = { "rom.order" = 16, "rom.of" = "multi-dof", "rom.channels" = "torque" }

    [[verify]]                    # optional: plants the search never sees, only the final report
    name = "multi-dof"

    [grid]                        # optional: design operating points (as a study's grid)
    [uncertainty]                 # optional: uncertain downhole conditions (as a study's)
    [verdict]                     # optional: thresholds (ssi: what counts as stick–slip)

    [search]                      # the settings searched and their ranges
    k = { low = 1.0, high = 12.0, log = true }
    f_t = { low = 0.1, high = 1.0 }
    horizon = { low = 10, high = 60, integer = true }   # (step = ... for a grid of values)

    [optimiser]
    method = "tpe"                # tpe | cmaes | random (optuna's samplers)
    trials = 40
    batch = 2                     # trials proposed together and evaluated in parallel
    seed = 0

    [objective]
    of = "ssi"                    # a metric, or "stick_slip_probability" (per design point, over samples)
    measure = "cvar"              # worst | mean | cvar (the mean of the worst alpha fraction)
    alpha = 0.25
    weigh = ["tracking_rms_relative"]   # optional further objectives (same measure): a Pareto search

    [constraints]                 # optional
    tracking_rms_relative = 0.3   # a metric's upper bound, on every design case
    gain_margin = 2.0             # on every design plant and scenario: the loop linearised at the
    phase_margin_deg = 30.0       # design point is stable with these margins (workbench.analysis.stability)

    [verification]                # optional: the final report's operating map
    grid = { wob_kN = [40, 60, 80], omega_rpm = [40, 60, 80] }
    samples = 8                   # uncertainty samples per map point (default: the design's)

Paths are relative to the tuning file; unknown keys are errors naming the file and listing the
allowed keys.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

from controllers import CONTROLLERS, controller_keys, sample_periods
from plants.validation import (ConfigError, check_keys, read_toml, require_finite, require_integer, require_positive,
                               whole_multiple)
from workbench.analysis.verdict import Thresholds
from workbench.study.spec import (ControllerEntry, PlantEntry, check_axes, check_sample_periods, parse_durations,
                                  parse_grid, parse_plant, parse_scenario, parse_thresholds)
from workbench.study.uncertainty import Uncertainty, parse_uncertainty

__all__ = ["Range", "Objective", "Optimiser", "TuneSpec", "load_tuning", "METHODS", "MEASURES", "PROBABILITY",
           "MARGINS", "RUN_METRICS", "with_trials", "check_searched_periods"]

#: The optimisers (optuna samplers); tpe takes constraints and several objectives natively, cmaes one objective
#: (constraints as a penalty), random is the baseline.
METHODS = ("tpe", "cmaes", "random")
#: How an objective is taken over the design cases (or points).
MEASURES = ("worst", "mean", "cvar")
#: The objective that is a probability per design point (ssi at or above the verdict's threshold, over samples).
PROBABILITY = "stick_slip_probability"
#: Constraints on the linearised loop (lower bounds): gain margin [factor], phase margin [deg].
MARGINS = ("gain_margin", "phase_margin_deg")

#: The metrics an objective or constraint may name (workbench.analysis.metrics.all_metrics, docs/metrics.md): those
#: of every run, and the drive's (which every run through a drive has).
RUN_METRICS = ("ssi", "stick_fraction", "omega_bit_peak_ratio", "torque_surface_range", "tracking_rms",
               "tracking_rms_relative", "omega_td_oscillation", "torque_oscillation", "settling_time", "energy_in",
               "fatigue_damage_rate_max", "saturation_fraction", "rate_limit_fraction")

_TOP = ("name", "description", "controller", "set", "duration", "window", "scenarios", "design", "verify", "grid",
        "uncertainty", "verdict", "search", "optimiser", "objective", "constraints", "verification")
_REQUIRED = ("name", "controller", "scenarios", "design", "search")


@dataclass(frozen=True)
class Range:
    """A searched setting: ``low``..``high`` (in the setting's unit), log-uniform if ``log``, integers if
    ``integer``, multiples of ``step`` from low if given."""

    key: str
    low: float
    high: float
    log: bool = False
    integer: bool = False
    step: float | None = None


@dataclass(frozen=True)
class Objective:
    """What the search minimises: metric ``of`` (or :data:`PROBABILITY`) taken by ``measure`` over the design
    cases, ``alpha`` the CVaR's tail fraction; ``weigh``: further metrics, each a further objective."""

    of: str = "ssi"
    measure: str = "worst"
    alpha: float = 0.25
    weigh: tuple[str, ...] = ()

    @property
    def names(self) -> tuple[str, ...]:
        """Every objective's metric, the primary first."""
        return (self.of, *self.weigh)

    def label(self, name: str | None = None) -> str:
        """How objective ``name`` (default the primary) is written: ``cvar0.25(ssi)``, ``worst(ssi)``."""
        measure = f"cvar{self.alpha:g}" if self.measure == "cvar" else self.measure
        return f"{measure}({name or self.of})"


@dataclass(frozen=True)
class Optimiser:
    """The search: optuna sampler ``method``, ``trials`` in all, ``batch`` proposed at once, ``seed``."""

    method: str = "tpe"
    trials: int = 40
    batch: int = 2
    seed: int = 0


@dataclass(frozen=True)
class TuneSpec:
    """A validated tuning file; durations in s; ``constraints``: ((name, bound), ...), a metric's upper bound
    or a margin's (:data:`MARGINS`) lower bound; ``map_grid``/``map_samples``: the verification map."""

    path: str
    name: str
    description: str
    controller: str
    fixed: tuple  # ((key, value), ...)
    duration: float
    window: float
    scenarios: tuple[str, ...]
    design: tuple[PlantEntry, ...]
    verify: tuple[PlantEntry, ...]
    grid: tuple
    uncertainty: Uncertainty | None
    search: tuple[Range, ...]
    optimiser: Optimiser = field(default_factory=Optimiser)
    objective: Objective = field(default_factory=Objective)
    constraints: tuple = ()
    verdict: Thresholds = field(default_factory=Thresholds)
    map_grid: tuple = ()
    map_samples: int | None = None


def _range(where: str, key: str, table) -> Range:
    where = f"{where}.{key}"
    check_keys(where, table, ("low", "high"), ("log", "integer", "step"))
    low, high = (require_positive(f"{where}.{n}", table[n]) if table.get("log") else require_finite(f"{where}.{n}", table[n])
                 for n in ("low", "high"))
    if not low < high:
        raise ConfigError(f"{where}: low = {table['low']!r} is not below high = {table['high']!r}")
    for flag in ("log", "integer"):
        if not isinstance(table.get(flag, False), bool):
            raise ConfigError(f"{where}.{flag} = {table[flag]!r}: expected true or false")
    integer = table.get("integer", False)
    if integer and not (float(low).is_integer() and float(high).is_integer()):
        raise ConfigError(f"{where}: integer = true needs whole low and high, got {low!r} and {high!r}")
    step = require_positive(f"{where}.step", table["step"]) if "step" in table else None
    if step is not None and table.get("log"):
        raise ConfigError(f"{where}: step and log = true together; expected one of them")
    return Range(key, low, high, bool(table.get("log", False)), integer, step)


def _search(path: Path, controller: str, table) -> tuple[Range, ...]:
    where = f"{path}: search"
    if not isinstance(table, dict) or not table:
        raise ConfigError(f"{where}: expected a table of KEY = {{ low = ..., high = ... }} with at least one setting")
    valid = controller_keys(controller)
    for key in table:
        if key not in valid:
            raise ConfigError(f"{where}.{key}: not a setting of {controller!r}; valid: {', '.join(valid)}")
    return tuple(_range(where, key, value) for key, value in table.items())


def _optimiser(path: Path, table) -> Optimiser:
    where = f"{path}: optimiser"
    check_keys(where, table, (), ("method", "trials", "batch", "seed"))
    method = table.get("method", "tpe")
    if method not in METHODS:
        raise ConfigError(f"{where}.method = {method!r}: unknown; expected one of {', '.join(METHODS)}")
    return Optimiser(method, require_integer(f"{where}.trials", table.get("trials", 40), 1),
                     require_integer(f"{where}.batch", table.get("batch", 2), 1),
                     require_integer(f"{where}.seed", table.get("seed", 0), 0))


def _metric(where: str, name) -> str:
    if name not in RUN_METRICS:
        raise ConfigError(f"{where} = {name!r}: not a metric; expected one of {', '.join(RUN_METRICS)}")
    return name


def _objective(path: Path, table, uncertainty) -> Objective:
    where = f"{path}: objective"
    check_keys(where, table, (), ("of", "measure", "alpha", "weigh"))
    of = table.get("of", "ssi")
    if of != PROBABILITY:
        _metric(f"{where}.of", of)
    measure = table.get("measure", "worst")
    if measure not in MEASURES:
        raise ConfigError(f"{where}.measure = {measure!r}: unknown; expected one of {', '.join(MEASURES)}")
    alpha = require_finite(f"{where}.alpha", table.get("alpha", 0.25))
    if not 0.0 < alpha <= 1.0:
        raise ConfigError(f"{where}.alpha = {alpha!r}: expected a tail fraction in (0, 1]")
    weigh = table.get("weigh", [])
    if not isinstance(weigh, list):
        raise ConfigError(f"{where}.weigh = {weigh!r}: expected a list of metric names")
    weigh = tuple(_metric(f"{where}.weigh", name) for name in weigh)
    if of in weigh or len(set(weigh)) != len(weigh):
        raise ConfigError(f"{where}.weigh = {list(weigh)!r}: expected metrics other than 'of' = {of!r}, each once")
    if of == PROBABILITY and uncertainty is None:
        raise ConfigError(f"{where}.of = {of!r}: needs an [uncertainty] table (the probability is over its samples)")
    return Objective(of, measure, alpha, weigh)


def _constraints(path: Path, table) -> tuple:
    where = f"{path}: constraints"
    if not isinstance(table, dict):
        raise ConfigError(f"{where}: expected a table of NAME = bound")
    out = []
    for name, bound in table.items():
        if name not in MARGINS:
            _metric(f"{where}.{name} (a metric's upper bound or one of {', '.join(MARGINS)})", name)
        out.append((name, require_finite(f"{where}.{name}", bound)))
    return tuple(out)


def _verification(path: Path, table) -> tuple[tuple, int | None]:
    where = f"{path}: verification"
    check_keys(where, table, (), ("grid", "samples"))
    samples = require_integer(f"{where}.samples", table["samples"], 2) if "samples" in table else None
    return parse_grid(path, table.get("grid", {}), "verification.grid"), samples


def check_searched_periods(path: Path, plants, controller: str, search) -> None:
    """Refuse a searched sample period (a key of :func:`controllers.sample_periods`) that some trials could draw
    as no whole number of a plant's simulation step (its ``dt``, default
    :data:`~workbench.sim.scenarios.SIMULATION_STEP`), whose cases would then fail: a continuous range (its draws
    are almost never such a multiple), or a grid (``step``, or 1 s for ``integer``) whose ``low`` or step is not
    a whole multiple of the plant's step (every value of a grid whose low and step are is one)."""
    periods = sample_periods(controller, {})
    for r in search:
        if r.key not in periods:
            continue
        step = 1.0 if r.integer else r.step
        if step is None:
            raise ConfigError(f"{path}: search.{r.key}: a sample period drawn from a continuous range is almost never "
                              "a whole number of simulation steps, and a trial's cases would fail; expected step = "
                              "a whole multiple of every plant's step (dt)")
        for p in plants:
            for name, value in (("low", r.low), ("integer = true: its step" if r.integer else "step", step)):
                if not whole_multiple(value, p.step):
                    raise ConfigError(f"{path}: search.{r.key}: {name} = {value!r} s is not a whole multiple of the "
                                      f"simulation step dt = {p.step!r} s of plant {p.label!r}; expected a "
                                      "multiple of it (or another dt for that plant)")


def load_tuning(path) -> TuneSpec:
    """Read and validate a tuning file (:class:`~plants.validation.ConfigError` naming the file and key)."""
    path = Path(path)
    table = read_toml(path, "tuning")
    check_keys(str(path), table, _REQUIRED, tuple(k for k in _TOP if k not in _REQUIRED))
    controller = table["controller"]
    if controller not in CONTROLLERS or controller == "open-loop":
        raise ConfigError(f"{path}: controller = {controller!r}: expected one of "
                          f"{', '.join(c for c in CONTROLLERS if c != 'open-loop')} (a controller with settings)")
    fixed = table.get("set", {})
    if not isinstance(fixed, dict):
        raise ConfigError(f"{path}: set: expected a table of KEY = VALUE, got {fixed!r}")
    for key in fixed:
        if key not in controller_keys(controller):
            raise ConfigError(f"{path}: set.{key}: not a setting of {controller!r}; valid: "
                              f"{', '.join(controller_keys(controller))}")
    search = _search(path, controller, table["search"])
    if both := sorted(set(fixed) & {r.key for r in search}):
        raise ConfigError(f"{path}: search.{both[0]}: also in set; expected each setting fixed or searched")
    for key in ("scenarios", "design"):
        if not isinstance(table[key], list) or not table[key]:
            raise ConfigError(f"{path}: {key}: expected a non-empty list")
    design = tuple(parse_plant(path, i, p, "design") for i, p in enumerate(table["design"]))
    verify = tuple(parse_plant(path, i, p, "verify") for i, p in enumerate(table.get("verify", [])))
    labels = [p.label for p in (*design, *verify)]
    if len(set(labels)) != len(labels):
        raise ConfigError(f"{path}: design and verify: plant labels must be unique, got {labels}")
    check_sample_periods(path, (*design, *verify), (ControllerEntry(controller, controller, None, tuple(fixed.items())),),
                         tuple(r.key for r in search))
    check_searched_periods(path, (*design, *verify), controller, search)
    duration, window = parse_durations(path, table, 60.0, 30.0)
    grid = parse_grid(path, table.get("grid", {}))
    uncertainty = parse_uncertainty(path, table["uncertainty"]) if "uncertainty" in table else None
    check_axes(path, grid, uncertainty)
    map_grid, map_samples = _verification(path, table.get("verification", {}))
    check_axes(path, map_grid, None, "verification.grid")  # (its axes replace the uncertain keys they set)
    if map_samples is not None and uncertainty is None:
        raise ConfigError(f"{path}: verification.samples: there is no [uncertainty] table to sample")
    optimiser, objective = _optimiser(path, table.get("optimiser", {})), _objective(path, table.get("objective", {}), uncertainty)
    if optimiser.method == "cmaes" and objective.weigh:
        raise ConfigError(f"{path}: optimiser.method = 'cmaes' searches one objective, but objective.weigh adds "
                          f"{len(objective.weigh)}; expected tpe or random")
    return TuneSpec(
        str(path), str(table["name"]), str(table.get("description", "")), controller, tuple(sorted(fixed.items())),
        duration, window, tuple(parse_scenario(path, i, s) for i, s in enumerate(table["scenarios"])), design, verify,
        grid, uncertainty, search, optimiser, objective, _constraints(path, table.get("constraints", {})),
        parse_thresholds(path, table.get("verdict", {})), map_grid, map_samples)


def with_trials(spec: TuneSpec, trials: int) -> TuneSpec:
    """``spec`` with another trial count (a short run of the same file)."""
    return replace(spec, optimiser=replace(spec.optimiser, trials=trials))

