"""Errors of the simulator (a light module: the command line imports it at start-up)."""

from __future__ import annotations

__all__ = ["SimulationError"]


class SimulationError(RuntimeError):
    """The simulation could not go on (non-finite state, a failing controller, work it could not do)."""
