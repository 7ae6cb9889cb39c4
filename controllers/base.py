"""The controller interface (ARCHITECTURE.md): discrete time, physical units.

A controller owns its sample period ``dt`` [s] (``None`` for a constant
command), ``reset()`` before a run and ``step(t, y, r) -> (u, info)`` at each
sample: ``y`` maps measurement names (MODEL.md §6) to values, ``r`` is the
desired speed ω_D [rad/s], ``u`` the top-drive command in the plant's input
unit (the torque command T* [N·m] for a :class:`TorqueController`), ``info`` a dict that always
holds ``success``. The attributes the sampled-data loop and the analysis read are declared here.
"""

from __future__ import annotations

from typing import Protocol

from plants.drive import DriveLimits

__all__ = ["Controller", "TorqueController"]


class Controller(Protocol):
    """name; dt [s] (None: one constant command); drive_dt [s], the period of the drive's ticks between
    samples (a divisor of dt; None with dt None); commands_torque: the command is a torque through the drive;
    reads_truth: ``y["truth"]`` (the noise-free outputs and the bit's friction) is passed to it."""

    name: str
    dt: float | None
    drive_dt: float | None
    commands_torque: bool
    reads_truth: bool

    def reset(self) -> None:
        """Clear the controller's state before a run (integrators, filters, estimates, plans)."""
        ...

    def step(self, t: float, y: dict, r: float) -> tuple[float, dict]:
        """One sample at time ``t`` [s]: measurements ``y`` (name → SI value), desired speed ``r`` [rad/s]
        → (command in the plant's input unit, ``info`` with ``success``)."""
        ...

    def config(self) -> dict:
        """The resolved settings (gains, periods [s], limits [N·m]) as written to ``metrics.json``."""
        ...


class TorqueController(Controller, Protocol):
    """A controller that commands the top-drive torque through the drive: its torque limit [N·m], and the
    drive it assumes (``assumed_drive``: the limits its predictions use, None if it assumes none)."""

    torque_limit: float
    assumed_drive: DriveLimits | None
