"""What the rest of the workbench may ask of a plant (explicit, instead of probing attributes).

Every plant — a lumped chain (:class:`plants.plant.LumpedPlant`), a reduced model
(:class:`plants.rom.RomPlant`) and whatever engine-backed plant comes next — offers these. The
simulator picks its engine by ``engine``; controllers tune on ``top_drive``, ``impedance`` and the
linear part; analysis reads the rest. Units SI (MODEL.md).
"""

from __future__ import annotations

from typing import Protocol

from plants.drive import DriveLimits
from plants.friction import FrictionLaw
from plants.topdrive import TopDrive

__all__ = ["Plant"]


class Plant(Protocol):
    """name; engine: the simulator engine's name (:data:`workbench.sim.engine.ENGINES`); top_drive;
    friction: the bit's law; bit_radius [m]; sections: the pipe sections it was built from (may be empty);
    impedance: the top pipe's torsional impedance [N·m·s/rad] or None."""

    name: str
    engine: str
    top_drive: TopDrive
    friction: FrictionLaw
    bit_radius: float
    sections: tuple
    impedance: float | None

    def linear_part(self) -> "control.StateSpace":
        """The string and top drive as a StateSpace: inputs (command, torque_friction), outputs MODEL.md §6."""
        ...

    def drive_closed(self, limits: DriveLimits = ...) -> "control.StateSpace":
        """The linear part with the drive's current loop closed, inputs (torque_cmd, torque_friction)."""
        ...

    def config(self) -> dict:
        """The fully resolved description as plain data."""
        ...
