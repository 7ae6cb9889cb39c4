"""The paper's scenarios (MODEL.md §5) and scenario overrides.

A scenario is an operating point: drilling phase, desired speed ω_D [rad/s],
weight on bit [N], duration [s] and, for a torque-driven top drive run open
loop, the constant motor torque [N·m]; whether the bit is on bottom; and how the controllers'
set-point reaches ω_D (at once, through a first-order filter, or along a linear ramp).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

from plants.equilibria import equilibria
from plants.validation import ConfigError, read_toml, require_finite, require_nonnegative, require_positive

__all__ = ["Scenario", "SCENARIOS", "PAPER_SCENARIOS", "get_scenario", "SCENARIO_KEYS", "apply_scenario_overrides",
           "setting_of", "same_field", "RPM", "with_reference_speed", "setpoint", "RECORD_INTERVAL",
           "SIMULATION_STEP"]

#: One revolution per minute in rad/s.
RPM = 2.0 * math.pi / 60.0
#: Bounds of a physical operating point, far beyond any rig (10^4 rpm, 10^4 t on bit, 10^8 N·m):
#: past them the simulated torques and states overflow.
MAX_SPEED = 1e3  # rad/s
MAX_WOB = 1e8  # N
MAX_TORQUE = 1e8  # N·m
#: The interval [s] at which a run is recorded unless told otherwise (:func:`workbench.sim.loop.simulate`'s
#: ``record_interval``; every case of a study): a run's duration is a whole multiple of its record interval.
RECORD_INTERVAL = 0.01
#: The simulation step [s] unless told otherwise (:func:`workbench.sim.loop.simulate`'s ``dt``, ``workbench
#: simulate --dt``, a study's plant without ``dt``); it divides a controller's sample period and its drive's.
SIMULATION_STEP = 1e-3


@dataclass(frozen=True)
class Scenario:
    """An operating point. phase: 1 or 2 (the paper's plants depend on it) or None;
    omega_d [rad/s]: the desired speed, > 0 (the bit turning forward, as the metrics assume: ssi, the peak
    ratio and the settling band are relative to it; for a torque-driven open loop, the
    reference speed the metrics use; None with a ``torque``: derived per plant as the stable
    steady sliding speed, :func:`with_reference_speed`); wob [N]; duration [s];
    torque [N·m] (> 0) or None; omega_d_source: "given", or how omega_d was derived; on_bottom: the bit on
    bottom (False: no bit torque, and wob must be 0); setpoint_filter [s]: the time constant of a
    first-order filter from 0 to ω_D, or setpoint_ramp [s]: the time of a linear ramp to it (0: a step)."""

    name: str
    phase: int | None
    omega_d: float | None
    wob: float
    duration: float = 100.0
    torque: float | None = None
    description: str = ""
    omega_d_source: str = "given"
    on_bottom: bool = True
    setpoint_filter: float = 0.0
    setpoint_ramp: float = 0.0

    def __post_init__(self) -> None:
        if self.phase not in (1, 2, None):
            raise ConfigError(f"phase = {self.phase!r}: expected 1 or 2 (or none, for a plant that does not depend on it)")
        if self.omega_d is None:
            if self.torque is None:
                raise ConfigError("omega_d: missing; expected omega_d (or omega_rpm), or a torque from which it is derived")
        else:
            _bounded("omega_d", require_positive("omega_d", self.omega_d), MAX_SPEED, "rad/s")
        if not isinstance(self.on_bottom, bool):
            raise ConfigError(f"on_bottom = {self.on_bottom!r}: expected true or false")
        if self.on_bottom:
            _bounded("wob", require_positive("wob", self.wob), MAX_WOB, "N")
        elif require_finite("wob", self.wob) != 0.0:
            raise ConfigError(f"wob = {self.wob!r}: the bit is off bottom (on_bottom = false); expected wob = 0")
        require_positive("duration", self.duration)
        require_nonnegative("setpoint_filter", self.setpoint_filter)
        require_nonnegative("setpoint_ramp", self.setpoint_ramp)
        if self.setpoint_filter > 0.0 and self.setpoint_ramp > 0.0:
            raise ConfigError(f"setpoint_filter = {self.setpoint_filter!r} and setpoint_ramp = {self.setpoint_ramp!r}: "
                              "expected one of them, not both")
        if self.torque is not None:
            _bounded("torque", require_positive("torque", self.torque), MAX_TORQUE, "N·m")

    def config(self) -> dict:
        """Every field of the scenario (SI: ω_D [rad/s], WOB [N], torque [N·m], duration [s]), as ``metrics.json`` holds it."""
        return asdict(self)


def _bounded(field: str, value: float, limit: float, unit: str) -> None:
    if abs(value) > limit:
        raise ConfigError(f"{field} = {value!r}: expected |{field}| <= {limit:g} {unit} (a physical operating point)")


#: The named scenarios (MODEL.md §5 and the published models'): name → :class:`Scenario`.
SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario("phase1-smooth", 1, 20.0, 50e3, 100.0, None,
                 "phase 1 (500 m), 20 rad/s, 50 kN: start-up transient, then smooth rotation"),
        Scenario("phase1-stick-slip", 1, 5.0, 50e3, 100.0, None,
                 "phase 1 (500 m), 5 rad/s, 50 kN: sustained stick-slip, bit peaks near 2x surface speed"),
        Scenario("phase2-smooth", 2, 13.0, 50e3, 100.0, None,
                 "phase 2 (2000 m), 13 rad/s, 50 kN: smooth after the start-up transient"),
        Scenario("phase2-stick-slip", 2, 13.0, 100e3, 100.0, None,
                 "phase 2 (2000 m), 13 rad/s, 100 kN: sustained stick-slip"),
        # Published torque-driven models (REFERENCES.md §1). omega_d (None) is derived per plant: the
        # stable steady sliding speed at that torque and WOB (`workbench linear`), the metrics' reference.
        Scenario("navarro-lopez-smooth", None, None, 50e3, 100.0, 6000.0,
                 "navarro-lopez-2dof: u = 6 kN·m, 50 kN: settles on the sliding equilibrium (4.345 rad/s)"),
        Scenario("navarro-lopez-stick-slip", None, None, 97347.0, 100.0, 10e3,
                 "navarro-lopez-2dof: u = 10 kN·m, 97.347 kN: stick-slip from rest"),
        Scenario("cheng-stick-slip", None, None, 97347.0, 100.0, 10e3,
                 "cheng-4dof: u = 10 kN·m, 97.347 kN: stick-slip from rest"),
        # Aarsnes & Shor 2018, Well B (MODEL.md §8): their start-up, off bottom.
        Scenario("aarsnes-shor-startup", None, 40.0 * 2.0 * math.pi / 60.0, 0.0, 60.0, None,
                 "aarsnes-shor-well-b: off bottom, 40 rpm through a 1 s first-order set-point filter, 60 s",
                 on_bottom=False, setpoint_filter=1.0),
    )
}

#: The paper's four scenarios (MODEL.md §5), run on its 2-DOF and N-DOF models.
PAPER_SCENARIOS = ("phase1-smooth", "phase1-stick-slip", "phase2-smooth", "phase2-stick-slip")

#: Keys of ``--set`` that act on the scenario, with their conversion to SI.
SCENARIO_KEYS = {
    "omega_d": ("omega_d", 1.0),
    "omega_rpm": ("omega_d", RPM),
    "wob": ("wob", 1.0),
    "wob_kN": ("wob", 1e3),
    "duration": ("duration", 1.0),
    "torque": ("torque", 1.0),
    "torque_kNm": ("torque", 1e3),
    "setpoint_filter": ("setpoint_filter", 1.0),
    "setpoint_ramp": ("setpoint_ramp", 1.0),
    "on_bottom": ("on_bottom", None),
}


def get_scenario(name: str) -> Scenario:
    """The named scenario (a key of :data:`SCENARIOS`); an unknown name is a
    :class:`~plants.validation.ConfigError` listing the known ones."""
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ConfigError(f"scenario = {name!r}: unknown; expected one of {', '.join(SCENARIOS)}") from None


def setting_of(key: str) -> str:
    """What override ``key`` sets: the scenario's field for a scenario key (``wob`` for ``wob`` and ``wob_kN``),
    else the key itself (a plant parameter)."""
    return SCENARIO_KEYS[key][0] if key in SCENARIO_KEYS else key


def same_field(keys) -> tuple[str, str] | None:
    """The first two of ``keys`` that set one thing in different units (``wob`` and ``wob_kN``, ``omega_d`` and
    ``omega_rpm``, ``torque`` and ``torque_kNm``), or None."""
    seen = {}
    for key in keys:
        if seen.get(setting_of(key), key) != key:
            return seen[setting_of(key)], key
        seen[setting_of(key)] = key
    return None


def apply_scenario_overrides(scenario: Scenario, overrides: dict) -> Scenario:
    """Return ``scenario`` with the scenario keys of ``overrides`` applied (field units converted); two keys
    of one field (``wob`` and ``wob_kN``) are a :class:`~plants.validation.ConfigError`, not one of them lost."""
    if (pair := same_field(overrides)) is not None:
        a, b = pair
        raise ConfigError(f"{a} = {overrides[a]!r} and {b} = {overrides[b]!r}: both set the scenario's "
                          f"{SCENARIO_KEYS[a][0]}; expected one of them")
    changes = {}
    for key, value in overrides.items():
        field, scale = SCENARIO_KEYS[key]
        if scale is None:  # on_bottom: a flag
            if not isinstance(value, bool):
                raise ConfigError(f"{key} = {value!r}: expected true or false")
            changes[field] = value
            continue
        on_bottom = overrides.get("on_bottom", scenario.on_bottom)
        check = {"wob": require_positive if on_bottom is not False else require_nonnegative,
                 "duration": require_positive, "omega_d": require_positive, "torque": require_positive,
                 "setpoint_filter": require_nonnegative,
                 "setpoint_ramp": require_nonnegative}.get(field, require_finite)
        changes[field] = check(key, value) * scale
        if field in _LIMITS:  # named as typed, in the unit typed
            _bounded(key, changes[field] / scale, _LIMITS[field] / scale, _UNITS[key])
    if changes.get("on_bottom") is False and "wob" not in changes:
        changes["wob"] = 0.0  # off bottom: no weight on the bit
    return replace(scenario, **changes)


def setpoint(scenario):
    """The controllers' speed set-point [rad/s] as a function of time [s], or None for the constant ω_D:
    ω_D·(1 − exp(−t/τ)) with the scenario's ``setpoint_filter`` τ, ω_D·min(1, t/T) with its ``setpoint_ramp`` T."""
    omega, tau, ramp = scenario.omega_d, scenario.setpoint_filter, scenario.setpoint_ramp
    if tau > 0.0:
        return lambda t: omega * (1.0 - math.exp(-t / tau))
    if ramp > 0.0:
        return lambda t: omega * min(1.0, t / ramp)
    return None


_LIMITS = {"omega_d": MAX_SPEED, "wob": MAX_WOB, "torque": MAX_TORQUE}
_UNITS = {"omega_d": "rad/s", "omega_rpm": "rpm", "wob": "N", "wob_kN": "kN", "torque": "N·m", "torque_kNm": "kN·m"}


_FILE_KEYS = ("name", "phase", "description", *SCENARIO_KEYS)


def load_scenario_file(path) -> Scenario:
    """A scenario from TOML: omega_d or omega_rpm, wob or wob_kN, optional torque (or torque_kNm),
    duration [s] (default 100), phase (1 or 2, needed by the paper's plants), name, description.
    With a torque, omega_d may be left out: it is derived per plant (the stable sliding speed)."""
    from pathlib import Path

    path = Path(path)
    table = read_toml(path, "scenario")
    for key in table:
        if key not in _FILE_KEYS:
            raise ConfigError(f"{path}: unknown key {key!r}; allowed: {', '.join(_FILE_KEYS)}")
    if (pair := same_field(table)) is not None:
        raise ConfigError(f"{path}: expected {pair[0]} or {pair[1]}, not both")
    has_torque = "torque" in table or "torque_kNm" in table
    for pair in (("omega_d", "omega_rpm"), ("wob", "wob_kN")):
        if pair[0] == "omega_d" and has_torque:
            continue  # derived from the torque, per plant (with_reference_speed)
        if pair[0] == "wob" and table.get("on_bottom") is False:
            continue  # off bottom: no weight on the bit
        if not any(k in table for k in pair):
            raise ConfigError(f"{path}: missing {pair[0]} (or {pair[1]}); allowed: {', '.join(_FILE_KEYS)}")
    try:
        base = Scenario(str(table.get("name", path.stem)), table.get("phase"), None if has_torque else 1.0, 1.0,
                        torque=1.0 if has_torque else None, description=str(table.get("description", "")))
        return apply_scenario_overrides(base, {k: v for k, v in table.items() if k in SCENARIO_KEYS})
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def with_reference_speed(plant, scenario):
    """``scenario`` with its reference speed ω_D [rad/s]: as given, or — for a torque-driven top drive
    run at the scenario's constant torque without one — the stable steady sliding speed there.

    Several stable states: the fastest (the one the drill string is run for). None: a
    :class:`~plants.validation.ConfigError` listing the sliding states and why each does not qualify.
    """
    if scenario.omega_d is not None:
        return scenario
    if plant.top_drive.kind != "torque" or scenario.torque is None:
        raise ConfigError(
            f"scenario {scenario.name!r} has no omega_d: it is derived only for a torque-driven top drive at the "
            f"scenario's torque (plant {plant.name!r} has top_drive.kind = {plant.top_drive.kind!r}); expected omega_d "
            "(or omega_rpm) in the scenario")
    states = equilibria(plant, scenario)
    stable = [e for e in states if e.stable]
    if not stable:
        found = ", ".join(f"{e.omega_bit:.6g} rad/s (unstable)" for e in states) or "none"
        raise ConfigError(
            f"scenario {scenario.name!r}: omega_d not given and no stable steady sliding state exists for plant "
            f"{plant.name!r} at torque = {scenario.torque:g} N·m, wob = {scenario.wob:g} N (sliding states: {found}); "
            "expected omega_d (or omega_rpm) in the scenario")
    speed = max(e.omega_bit for e in stable)
    return replace(scenario, omega_d=speed, omega_d_source=(
        f"derived: the stable steady sliding speed of plant {plant.name!r} at torque = {scenario.torque:g} N·m, "
        f"wob = {scenario.wob:g} N"))
