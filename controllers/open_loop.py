"""The paper's open-loop drive (Eq. 2): a constant command.

dc-motor: V = K_m·n·ω_D [V]; speed source: ω_td = ω_D [rad/s]; torque source:
the scenario's constant motor torque [N·m].
"""

from __future__ import annotations

from dataclasses import dataclass

from plants.topdrive import constant_command

__all__ = ["OpenLoop"]


@dataclass(frozen=True)
class OpenLoop:
    """Constant command ``command`` in the plant's input unit."""

    command: float
    name: str = "open-loop"
    dt: float | None = None
    drive_dt: float | None = None
    commands_torque: bool = False
    reads_truth: bool = False

    @classmethod
    def from_plant(cls, plant, scenario) -> "OpenLoop":
        """The paper's open-loop drive for ``plant`` at ``scenario``: V = K_m·n·ω_D [V] for a dc-motor, ω_D [rad/s]
        for a speed source, the scenario's torque [N·m] for a torque source."""
        return cls(constant_command(plant.top_drive, scenario))

    def reset(self) -> None:
        """Nothing to reset: the command is constant."""
        return None

    def step(self, t: float, y: dict, r: float) -> tuple[float, dict]:
        """The constant command (the plant's input unit), whatever ``t``, ``y`` and ``r``."""
        return self.command, {"success": True}

    def config(self) -> dict:
        """The name and the constant command (the plant's input unit: V, rad/s or N·m)."""
        return {"name": self.name, "command": self.command}
