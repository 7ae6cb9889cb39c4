"""Validation helpers shared by every configuration dataclass.

Configuration is checked once, where it enters (dataclass construction); an
error names the field, the value and what was expected, in one line.
"""

from __future__ import annotations

import math

__all__ = ["ConfigError", "require_positive", "require_nonnegative", "require_finite"]


class ConfigError(ValueError):
    """A configuration value is missing, unknown or out of range."""


def require_finite(field: str, value: float) -> float:
    """Return ``value`` as float, or raise naming ``field`` if it is not a finite number."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{field} = {value!r}: expected a number") from None
    if not math.isfinite(number):
        raise ConfigError(f"{field} = {value!r}: expected a finite number")
    return number


def require_positive(field: str, value: float) -> float:
    """Return ``value`` if it is finite and > 0, else raise naming ``field``."""
    number = require_finite(field, value)
    if number <= 0.0:
        raise ConfigError(f"{field} = {value!r}: expected a finite number > 0")
    return number


def require_nonnegative(field: str, value: float) -> float:
    """Return ``value`` if it is finite and >= 0, else raise naming ``field``."""
    number = require_finite(field, value)
    if number < 0.0:
        raise ConfigError(f"{field} = {value!r}: expected a finite number >= 0")
    return number
