"""Validation helpers shared by every configuration dataclass.

Configuration is checked once, where it enters (dataclass construction); an
error names the field, the value and what was expected, in one line.
"""

from __future__ import annotations

import math

__all__ = ["ConfigError", "AfterRunWarning", "require_positive", "require_nonnegative", "require_finite", "require_integer", "check_keys", "read_toml",
           "require_memory", "require_dense_states", "memory_budget", "one_line", "whole_multiple"]


#: The largest magnitude of any configuration number in SI units: seven orders above the largest
#: physical one (the shear modulus of steel, 8e10 Pa); past it the linear part's arithmetic overflows.
MAX_MAGNITUDE = 1e18
#: The smallest magnitude of a nonzero configuration number: its reciprocal (a 1/J or 1/L in the linear
#: part) must stay below MAX_MAGNITUDE too.
MIN_MAGNITUDE = 1.0 / MAX_MAGNITUDE


class ConfigError(ValueError):
    """A configuration value is missing, unknown or out of range."""


def one_line(message) -> str:
    """``message`` (an error's text) on one line, whole: its lines stripped and joined by spaces, blank ones
    dropped. Its first line alone can say nothing: CasADi's errors begin with where in CasADi they were
    raised ("Error in Function::call for 'f' [MXFunction] at .../function.cpp:514:"), the reason after."""
    return " ".join(line.strip() for line in str(message).splitlines() if line.strip())


def whole_multiple(value: float, step: float) -> int:
    """How many ``step``s make ``value`` (both > 0, in one unit) if it is a whole number of them, at least one,
    to 1e-9 of ``value``; else 0."""
    n = round(value / step)
    return n if n >= 1 and abs(n * step - value) <= 1e-9 * value else 0


class AfterRunWarning(UserWarning):
    """A remark on the input that the command line prints once the command has run: an input it then refuses
    gets its one error line alone (a warning that must come before a long run is a plain UserWarning)."""


def require_finite(field: str, value: float) -> float:
    """Return ``value`` as float, or raise naming ``field`` if it is not a finite number."""
    if isinstance(value, bool):  # float(True) is 1.0: a TOML true is not a number
        raise ConfigError(f"{field} = {value!r}: expected a number")
    if isinstance(value, str):  # float("100") is 100.0: a quoted TOML value is text (--set converts numbers first)
        raise ConfigError(f"{field} = {value!r}: expected a number, got text")
    try:
        number = float(value)
    except (TypeError, ValueError, OverflowError):
        raise ConfigError(f"{field} = {value!r}: expected a number") from None
    if not math.isfinite(number):
        raise ConfigError(f"{field} = {value!r}: expected a finite number")
    if abs(number) > MAX_MAGNITUDE:
        raise ConfigError(f"{field} = {value!r}: expected a finite number of magnitude <= {MAX_MAGNITUDE:g} (SI units)")
    if 0.0 < abs(number) < MIN_MAGNITUDE:
        raise ConfigError(f"{field} = {value!r}: expected 0 or a number of magnitude >= {MIN_MAGNITUDE:g} (SI units)")
    return number


def require_positive(field: str, value: float) -> float:
    """Return ``value`` if it is finite and > 0, else raise naming ``field``."""
    number = require_finite(field, value)
    if number <= 0.0:
        raise ConfigError(f"{field} = {value!r}: expected a finite number > 0")
    return number


def require_integer(field: str, value, least: int) -> int:
    """Return ``value`` if it is an integer (not a bool) >= ``least``, else raise naming ``field``."""
    if isinstance(value, bool) or not isinstance(value, int) or value < least:
        raise ConfigError(f"{field} = {value!r}: expected an integer >= {least}")
    return value


def require_nonnegative(field: str, value: float) -> float:
    """Return ``value`` if it is finite and >= 0, else raise naming ``field``."""
    number = require_finite(field, value)
    if number < 0.0:
        raise ConfigError(f"{field} = {value!r}: expected a finite number >= 0")
    return number


def check_keys(where: str, table: dict, required, optional) -> None:
    """Raise naming ``where`` if ``table`` is not a table, has a key outside required + optional,
    or lacks a required one; the message lists the allowed keys."""
    allowed = tuple(required) + tuple(optional)
    if not isinstance(table, dict):
        raise ConfigError(f"{where} = {table!r}: expected a table with keys from {', '.join(allowed)}")
    for key in table:
        if key not in allowed:
            raise ConfigError(f"{where}: unknown key {key!r}; allowed: {', '.join(allowed)}")
    for key in required:
        if key not in table:
            raise ConfigError(f"{where}: missing required key {key!r}; allowed: {', '.join(allowed)}")


def read_toml(path, kind: str) -> dict:
    """Parse the TOML file ``path`` (a ``kind`` file: plant, scenario, study); errors name the file."""
    import tomllib
    from pathlib import Path

    path = Path(path)
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such {kind} file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None


def memory_budget() -> int:
    """Bytes one run may allocate: half of this machine's physical memory."""
    import os

    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") // 2
    except (ValueError, OSError, AttributeError):  # not a POSIX system: assume 8 GiB of memory
        return 4 << 30


def require_memory(what: str, needed: float) -> None:
    """Raise, before anything is allocated, if ``what`` would need more than :func:`memory_budget` bytes."""
    budget = memory_budget()
    if needed > budget:
        raise ConfigError(f"{what}: needs an estimated {_bytes(needed)} of memory; expected at most {_bytes(budget)} "
                          "(half of this machine's memory)")


def require_dense_states(what: str, disks: int) -> None:
    """Raise, before anything is built, if a plant of ``disks`` disks (2·disks states) would not fit: its
    linear part is dense and the simulator diagonalises it, about twelve n×n arrays of 16 bytes at the
    peak (A, its eigenvectors and their inverse, for slip and stick)."""
    states = 2 * int(disks)
    require_memory(f"{what} ({states} states)", 12 * 16.0 * float(states) ** 2)


def _bytes(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:.3g} {unit}"
        n /= 1024
