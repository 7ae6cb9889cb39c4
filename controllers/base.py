"""The controller interface (ARCHITECTURE.md): discrete time, physical units.

A controller owns its sample period ``dt`` [s] (``None`` for a constant
command), ``reset()`` before a run and ``step(t, y, r) -> (u, info)`` at each
sample: ``y`` maps measurement names (MODEL.md §6) to values, ``r`` is the
desired speed ω_D [rad/s], ``u`` the top-drive command in the plant's input
unit, ``info`` a dict that always holds ``success``.
"""

from __future__ import annotations

from typing import Protocol

__all__ = ["Controller"]


class Controller(Protocol):
    name: str
    dt: float | None

    def reset(self) -> None: ...

    def step(self, t: float, y: dict, r: float) -> tuple[float, dict]: ...

    def config(self) -> dict: ...
