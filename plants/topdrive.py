"""Top-drive descriptions (MODEL.md §2).

Three kinds: ``dc-motor`` (the paper's armature circuit and gearbox; input the
armature voltage [V]), ``torque`` (ideal torque source; input T_td [N·m]) and
``speed`` (ideal speed source; input ω_td [rad/s]).
"""

from __future__ import annotations

from dataclasses import dataclass

from plants.validation import ConfigError, require_nonnegative, require_positive

__all__ = ["TopDrive", "TOP_DRIVE_KINDS", "constant_command"]

#: Top-drive kinds: the paper's armature-circuit motor (input V [V]), an ideal torque source
#: (input T_td [N·m]) and an ideal speed source (input ω_td [rad/s]).
TOP_DRIVE_KINDS = ("dc-motor", "torque", "speed")


@dataclass(frozen=True)
class TopDrive:
    """The top drive: disk inertia [kg·m²], viscous damping to ground [N·m·s/rad],
    and for ``dc-motor`` the armature inductance [H], resistance [Ω], motor
    constant K_m [V·s/rad = N·m/A] and gear ratio n (motor speed / main-shaft speed)."""

    kind: str = "dc-motor"
    inertia: float = 2122.3
    damping: float = 425.0
    inductance: float = 0.005
    resistance: float = 0.01
    motor_constant: float = 6.0
    gear_ratio: float = 7.2

    def __post_init__(self) -> None:
        if self.kind not in TOP_DRIVE_KINDS:
            raise ConfigError(
                f"top_drive.kind = {self.kind!r}: expected one of {', '.join(TOP_DRIVE_KINDS)}"
            )
        require_positive("top_drive.inertia", self.inertia)
        require_nonnegative("top_drive.damping", self.damping)
        if self.kind == "dc-motor":
            require_positive("top_drive.inductance", self.inductance)
            require_positive("top_drive.resistance", self.resistance)
            require_positive("top_drive.motor_constant", self.motor_constant)
            require_positive("top_drive.gear_ratio", self.gear_ratio)

    @property
    def input_name(self) -> str:
        """Name of the linear part's command input for this kind."""
        return {"dc-motor": "voltage", "torque": "torque_td", "speed": "omega_td"}[self.kind]

    def open_loop_command(self, omega_d: float) -> float:
        """The paper's open-loop drive (Eq. 2) for the dc-motor, V = K_m·n·ω_D [V];
        for a speed source the command is ω_D itself [rad/s]."""
        if self.kind == "dc-motor":
            return self.motor_constant * self.gear_ratio * omega_d
        if self.kind == "speed":
            return omega_d
        raise ConfigError(
            "top_drive.kind = 'torque': the open-loop drive of a torque source needs the "
            "scenario's constant motor torque, not a speed"
        )


def constant_command(top_drive: TopDrive, scenario) -> float:
    """The open-loop drive's constant command at ``scenario`` in the plant's input unit: V = K_m·n·ω_D [V]
    (dc-motor), ω_D [rad/s] (speed source) or the scenario's ``torque`` [N·m] (torque source)."""
    if top_drive.kind == "torque":
        if scenario.torque is None:
            raise ConfigError(
                f"scenario {scenario.name!r} has no 'torque': a torque-driven top drive run open "
                "loop needs the constant motor torque [N·m] (--set torque=...)"
            )
        return scenario.torque
    return top_drive.open_loop_command(scenario.omega_d)
