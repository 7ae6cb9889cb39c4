"""The top-drive drive: actuator limits and, for a dc-motor, the current loop.

Closed-loop controllers command the top-drive torque T* [N·m]. The drive
rate-limits it [N·m/s], saturates it at ±torque_limit, and turns it into the
plant's input: directly for a ``torque`` top drive; for a ``dc-motor`` by a
current loop run at the controller's sample period,

    I* = T*/(n·K_m),   V = K_m·n·ω_td + R·I* + (L/τ_c)·(I* − I),   |V| <= voltage_limit,

which keeps the paper's armature dynamics (the current lags the command by
about τ_c). A ``speed`` top drive takes no torque command.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plants.validation import ConfigError, require_positive

__all__ = ["DriveLimits", "Drive", "DRIVE_KEYS"]

DRIVE_KEYS = ("torque_limit", "torque_rate_limit", "voltage_limit", "current_time_constant")


@dataclass(frozen=True)
class DriveLimits:
    """torque_limit [N·m], torque_rate_limit [N·m/s], voltage_limit [V], current_time_constant τ_c [s]."""

    torque_limit: float = 60e3
    torque_rate_limit: float = 200e3
    voltage_limit: float = 2000.0
    current_time_constant: float = 0.02

    def __post_init__(self) -> None:
        for name in DRIVE_KEYS:
            require_positive(f"drive.{name}", getattr(self, name))


class Drive:
    """Turns torque commands into the plant's input, one controller sample at a time."""

    def __init__(self, plant, dt: float, limits: DriveLimits = DriveLimits()):
        td = plant.top_drive
        if td.kind == "speed":
            raise ConfigError(
                f"plant {plant.name!r} has a 'speed' top drive: a closed-loop controller needs a torque-commanded "
                "top drive (top_drive.kind = dc-motor or torque)"
            )
        self.kind, self.dt, self.limits = td.kind, dt, limits
        self.gain = td.gear_ratio * td.motor_constant if td.kind == "dc-motor" else 1.0
        self.td = td
        self.previous = 0.0

    def reset(self) -> None:
        self.previous = 0.0

    def torque(self, command: float) -> float:
        """The torque actually commanded after the rate and magnitude limits [N·m]."""
        step = self.limits.torque_rate_limit * self.dt
        limited = min(max(command, self.previous - step), self.previous + step)
        limited = min(max(limited, -self.limits.torque_limit), self.limits.torque_limit)
        self.previous = limited
        return limited

    def input(self, torque: float, y: dict) -> float:
        """The plant input for a (limited) torque command, from the measured ω_td and current."""
        if self.kind == "torque":
            return torque
        td = self.td
        target = torque / self.gain
        volts = self.gain * y["omega_td"] + td.resistance * target + td.inductance / self.limits.current_time_constant * (
            target - y["current"])
        return float(np.clip(volts, -self.limits.voltage_limit, self.limits.voltage_limit))

    def linear_gains(self) -> dict:
        """u = g_torque·T* + g_omega·ω_td + g_current·I, the drive without its limits."""
        if self.kind == "torque":
            return {"torque": 1.0, "omega_td": 0.0, "current": 0.0}
        td, tau = self.td, self.limits.current_time_constant
        return {
            "torque": (td.resistance + td.inductance / tau) / self.gain,
            "omega_td": self.gain,
            "current": -td.inductance / tau,
        }
