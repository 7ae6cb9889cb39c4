"""The paper's open-loop drive (Eq. 2): a constant command.

dc-motor: V = K_m·n·ω_D [V]; speed source: ω_td = ω_D [rad/s]; torque source:
the scenario's constant motor torque [N·m].
"""

from __future__ import annotations

from dataclasses import dataclass

from plants.validation import ConfigError

__all__ = ["OpenLoop"]


@dataclass(frozen=True)
class OpenLoop:
    """Constant command ``command`` in the plant's input unit."""

    command: float
    name: str = "open-loop"
    dt: float | None = None

    @classmethod
    def from_plant(cls, plant, scenario) -> "OpenLoop":
        td = plant.top_drive
        if td.kind == "torque":
            if scenario.torque is None:
                raise ConfigError(
                    f"scenario {scenario.name!r} has no 'torque': a torque-driven top drive run open "
                    "loop needs the constant motor torque [N·m] (--set torque=...)"
                )
            return cls(scenario.torque)
        return cls(td.open_loop_command(scenario.omega_d))

    def reset(self) -> None:
        return None

    def step(self, t: float, y: dict, r: float) -> tuple[float, dict]:
        return self.command, {"success": True}

    def config(self) -> dict:
        return {"name": self.name, "command": self.command}
