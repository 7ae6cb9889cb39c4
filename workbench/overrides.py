"""``--set KEY=VALUE`` overrides: parsing and routing to scenario or plant."""

from __future__ import annotations

from plants import PLANTS, plant_defaults
from plants.validation import ConfigError
from workbench.scenarios import SCENARIO_KEYS

__all__ = ["parse_assignments", "split_overrides"]


def _value(text: str):
    for convert in (int, float):
        try:
            return convert(text)
        except ValueError:
            pass
    return text


def parse_assignments(items: list[str] | None) -> dict:
    """Parse ``["KEY=VALUE", ...]`` into a dict (numbers converted, others kept as text)."""
    result = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE")
        result[key.strip()] = _value(value.strip())
    return result


def split_overrides(overrides: dict, plant_names: list[str], phase: int) -> tuple[dict, dict[str, dict]]:
    """Split into scenario overrides and, per plant, the plant overrides it accepts.

    A plant key applies to every listed plant that has it and must belong to at least one.
    """
    scenario = {k: v for k, v in overrides.items() if k in SCENARIO_KEYS}
    per_plant = {name: {} for name in plant_names}
    for key, value in overrides.items():
        if key in SCENARIO_KEYS:
            continue
        owners = [name for name in plant_names if key in plant_defaults(name, phase)]
        if not owners:
            valid = sorted(set(SCENARIO_KEYS).union(*(plant_defaults(n, phase) for n in plant_names)))
            raise ConfigError(f"--set {key}: unknown key; valid: {', '.join(valid)}")
        for name in owners:
            per_plant[name][key] = value
    for name in plant_names:
        if name not in PLANTS:
            raise ConfigError(f"plant = {name!r}: unknown; expected one of {', '.join(PLANTS)}")
    return scenario, per_plant
