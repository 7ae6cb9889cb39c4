"""The well path and the friction it puts along the string (MODEL.md §8).

A :class:`Survey` is the well's path: measured depths [m] with their inclinations [deg] (azimuth
optional, read and kept but not used: the soft-string normal force here is the size of the buoyed
weight's component across the hole, g·ρ_pipe·A·|1 − ρ_mud/ρ_pipe|·|sin(inclination)|; the curvature–tension
term of a full soft-string model is left out, which is exact in the straight and constant-angle parts
of the hole and ignores the extra side force where the build section bends the pipe under tension).
:class:`StringFriction` is the Aarsnes–Shor friction law of a string cell: a cell slower than the speed
band holds whatever torque keeps it still, up to μ·N·r_o per metre; a faster one feels the kinetic part.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plants.chain import _numbers
from plants.validation import ConfigError, require_finite, require_nonnegative, require_positive

__all__ = ["Survey", "StringFriction", "static_torque_per_metre", "GRAVITY", "VERTICAL"]

#: Standard gravity [m/s²].
GRAVITY = 9.81


@dataclass(frozen=True)
class Survey:
    """Measured depths [m] (from 0, strictly increasing) and inclinations [deg] (0 vertical, 90 horizontal,
    within 0–180), optionally azimuths [deg]; ``mud_density`` [kg/m³] buoys the string (0: in air, as the
    published Aarsnes–Shor code)."""

    measured_depth: tuple[float, ...]
    inclination: tuple[float, ...]
    azimuth: tuple[float, ...] = ()
    mud_density: float = 0.0

    def __post_init__(self) -> None:
        md = _numbers("well.measured_depth", self.measured_depth)
        inc = _numbers("well.inclination", self.inclination)
        az = _numbers("well.azimuth", self.azimuth)
        object.__setattr__(self, "measured_depth", md)
        object.__setattr__(self, "inclination", inc)
        object.__setattr__(self, "azimuth", az)
        require_nonnegative("well.mud_density", self.mud_density)
        if len(md) < 2:
            raise ConfigError(f"well.measured_depth = {list(md)!r}: expected at least two stations")
        if md[0] != 0.0:
            raise ConfigError(f"well.measured_depth[0] = {md[0]!r}: expected 0 (the survey starts at the surface)")
        for i in range(1, len(md)):
            if md[i] <= md[i - 1]:
                raise ConfigError(f"well.measured_depth[{i}] = {md[i]!r}: expected depths that increase "
                                  f"(the station before is at {md[i - 1]!r} m)")
        if len(inc) != len(md):
            raise ConfigError(f"well.inclination has {len(inc)} entries: expected {len(md)}, one per measured depth")
        for i, value in enumerate(inc):
            if not 0.0 <= value <= 180.0:
                raise ConfigError(f"well.inclination[{i}] = {value!r}: expected degrees within 0–180")
        if az and len(az) != len(md):
            raise ConfigError(f"well.azimuth has {len(az)} entries: expected {len(md)}, one per measured depth, or none")

    @property
    def depth(self) -> float:
        """The survey's last measured depth [m]."""
        return self.measured_depth[-1]

    def inclination_at(self, md) -> np.ndarray:
        """Inclination [rad] at measured depths ``md`` [m], linear between stations."""
        return np.radians(np.interp(md, self.measured_depth, self.inclination))

    def buoyancy(self, pipe_density) -> np.ndarray:
        """The buoyancy factor 1 − ρ_mud/ρ_pipe (dimensionless) for pipe densities [kg/m³] (a scalar or an array)."""
        return 1.0 - self.mud_density / np.asarray(pipe_density)


@dataclass(frozen=True)
class StringFriction:
    """Friction along the string: static coefficient μ (dimensionless; 0 for none), kinetic/static
    ratio r in (0, 1], and the speed band [rad/s] below which a cell is stuck (holding up to the static torque).
    A moving cell feels r·f_s (Aarsnes & Shor's law, ``stribeck_decay`` = 0), or with ``stribeck_decay`` γ
    [s/rad] > 0 the Karnopp–Stribeck form f_s·(r + (1 − r)·exp(−γ·|ω|)), the bit's law (MODEL.md §4) per cell."""

    mu_static: float = 0.0
    kinetic_ratio: float = 1.0
    speed_band: float = 1.5
    stribeck_decay: float = 0.0

    def __post_init__(self) -> None:
        require_nonnegative("string_friction.mu_static", self.mu_static)
        ratio = require_finite("string_friction.kinetic_ratio", self.kinetic_ratio)
        if not 0.0 < ratio <= 1.0:
            raise ConfigError(f"string_friction.kinetic_ratio = {self.kinetic_ratio!r}: expected a ratio in (0, 1]")
        require_positive("string_friction.speed_band", self.speed_band)
        require_nonnegative("string_friction.stribeck_decay", self.stribeck_decay)


def static_torque_per_metre(survey: Survey, friction: StringFriction, md, area, outer_radius, density) -> np.ndarray:
    """f_s = μ·g·ρ·A·|1 − ρ_mud/ρ|·|sin(inclination)|·r_o [N·m/m] at measured depths ``md`` [m] (area [m²],
    outer radius [m], pipe density [kg/m³], each a scalar or one per depth): the normal force is the size of
    the buoyed weight's component across the hole — a pipe lighter than the mud (a composite string in heavy
    mud) floats against the high side and rubs there as hard."""
    weight = GRAVITY * np.asarray(density) * np.asarray(area) * np.abs(survey.buoyancy(density))
    return friction.mu_static * weight * np.abs(np.sin(survey.inclination_at(md))) * np.asarray(outer_radius)


#: A vertical well in air: no friction along the string.
VERTICAL = Survey((0.0, 1e5), (0.0, 0.0))
