"""The paper's scenarios (MODEL.md §5) and scenario overrides.

A scenario is an operating point: drilling phase, desired speed ω_D [rad/s],
weight on bit [N], duration [s] and, for a torque-driven top drive run open
loop, the constant motor torque [N·m].
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

from plants.validation import ConfigError, require_positive, require_finite

__all__ = ["Scenario", "SCENARIOS", "get_scenario", "SCENARIO_KEYS", "apply_scenario_overrides", "RPM"]

#: One revolution per minute in rad/s.
RPM = 2.0 * math.pi / 60.0


@dataclass(frozen=True)
class Scenario:
    """An operating point. omega_d [rad/s], wob [N], duration [s], torque [N·m] or None."""

    name: str
    phase: int
    omega_d: float
    wob: float
    duration: float = 100.0
    torque: float | None = None
    description: str = ""

    def __post_init__(self) -> None:
        if self.phase not in (1, 2):
            raise ConfigError(f"phase = {self.phase!r}: expected 1 or 2")
        require_finite("omega_d", self.omega_d)
        require_positive("wob", self.wob)
        require_positive("duration", self.duration)
        if self.torque is not None:
            require_finite("torque", self.torque)

    def config(self) -> dict:
        return asdict(self)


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
    )
}

#: Keys of ``--set`` that act on the scenario, with their conversion to SI.
SCENARIO_KEYS = {
    "omega_d": ("omega_d", 1.0),
    "omega_rpm": ("omega_d", RPM),
    "wob": ("wob", 1.0),
    "wob_kN": ("wob", 1e3),
    "duration": ("duration", 1.0),
    "torque": ("torque", 1.0),
    "torque_kNm": ("torque", 1e3),
}


def get_scenario(name: str) -> Scenario:
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ConfigError(f"scenario = {name!r}: unknown; expected one of {', '.join(SCENARIOS)}") from None


def apply_scenario_overrides(scenario: Scenario, overrides: dict) -> Scenario:
    """Return ``scenario`` with the scenario keys of ``overrides`` applied (field units converted)."""
    changes = {}
    for key, value in overrides.items():
        field, scale = SCENARIO_KEYS[key]
        check = require_positive if field in ("wob", "duration") else require_finite
        changes[field] = check(key, value) * scale
    return replace(scenario, **changes)
