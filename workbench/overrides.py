"""``--set KEY=VALUE`` overrides: parsing (routing is :func:`workbench.runs.route_overrides`)."""

from __future__ import annotations

from plants.validation import ConfigError

__all__ = ["parse_assignments"]


def _value(text: str):
    if text.lower() in ("true", "false"):
        return text.lower() == "true"
    for convert in (int, float):
        try:
            return convert(text)
        except ValueError:
            pass
    return text


def parse_assignments(items: list[str] | None) -> dict:
    """Parse ``["KEY=VALUE", ...]`` into a dict (numbers and true/false converted, others kept as text)."""
    result = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE")
        result[key.strip()] = _value(value.strip())
    return result
