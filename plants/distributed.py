"""The distributed string: torsional waves along pipe sections, friction along a deviated well (MODEL.md §8).

A :class:`DistributedPlant` is a top drive (any kind), string sections from the top (each a uniform
tube carrying the torsional wave equation with distributed viscous damping κ [1/s]), the bit at the
bottom (an inertia with viscous damping; on bottom the Karnopp–Stribeck law of MODEL.md §4 at the
scenario's WOB, off bottom no bit torque), a well path (:class:`plants.well.Survey`) and the friction
along the string it causes (:class:`plants.well.StringFriction`). The engine ``distributed``
(:mod:`workbench.sim.wave_engine`) simulates it by the method of characteristics on the grid that
:func:`wave_grid` lays out. For controllers and linear analysis, :meth:`DistributedPlant.linear_part`
is a lumped chain of the same sections (:data:`LINEAR_DISKS` disks), the bit friction its input and
the along-string friction left out (its linearisation about a turning string is a viscous term of
zero slope; about a stuck one the string is clamped, which no single linear model covers).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from typing import ClassVar

import numpy as np

from plants.chain import Chain
from plants.drive import DriveLimits, drive_closed
from plants.friction import FrictionLaw
from plants.plant import Bit, LumpedPlant, _hashable
from plants.sections import PipeSection, TorsionalProperties, chain_from_sections
from plants.topdrive import TopDrive
from plants.validation import ConfigError, require_memory, require_nonnegative, require_positive
from plants.well import VERTICAL, StringFriction, Survey, static_torque_per_metre

__all__ = ["StringSection", "DistributedPlant", "WaveGrid", "wave_grid", "LINEAR_DISKS", "MAX_CELLS", "BYTES_PER_CELL"]

#: Disks of the lumped chain that stands for the distributed string in linear analysis and controller design.
LINEAR_DISKS = 200
#: The most cells a grid may have, whatever the memory: at about 3 ns per cell and step, 10⁷ cells take 30 ms
#: per step. (The memory a grid needs, about :data:`BYTES_PER_CELL` per cell, is checked first.)
MAX_CELLS = 10_000_000
#: Bytes a cell costs: its characteristic values, node arrays and the cell layout while it is built.
BYTES_PER_CELL = 400.0
#: Sub-intervals of the trapezoid rule for the friction along the string over one piece of it ...
_FRICTION_QUADRATURE = 8
#: ... and the longest piece [m] when the whole string is integrated.
_FRICTION_PIECE = 0.5


@dataclass(frozen=True)
class StringSection(TorsionalProperties):
    """A uniform tube of the string: length [m], polar moment J [m⁴], cross-section area [m²], outer
    radius [m] (where it touches the hole), shear modulus G [Pa], density ρ [kg/m³] and distributed
    viscous damping κ [1/s] (damping torque ρ·J·κ·ω per metre)."""

    length: float
    polar_moment: float
    area: float
    outer_radius: float
    shear_modulus: float
    density: float
    damping: float = 0.0
    label: str = "string.sections"

    def __post_init__(self) -> None:
        for name in ("length", "polar_moment", "area", "outer_radius", "shear_modulus", "density"):
            require_positive(f"{self.label}.{name}", getattr(self, name))
        require_nonnegative(f"{self.label}.damping", self.damping)

    @classmethod
    def tube(cls, length: float, outer_diameter: float, inner_diameter: float, shear_modulus: float,
             density: float, damping: float = 0.0, label: str = "string.sections") -> "StringSection":
        """A tube of outer and inner diameters [m]: J = π(D⁴ − d⁴)/32, A = π(D² − d²)/4, r_o = D/2."""
        require_positive(f"{label}.outer_diameter", outer_diameter)
        require_nonnegative(f"{label}.inner_diameter", inner_diameter)
        if inner_diameter >= outer_diameter:
            raise ConfigError(f"{label}.inner_diameter = {inner_diameter!r}: expected < outer_diameter "
                              f"({outer_diameter!r})")
        polar = math.pi * (outer_diameter**4 - inner_diameter**4) / 32.0
        area = math.pi * (outer_diameter**2 - inner_diameter**2) / 4.0
        return cls(length, polar, area, outer_diameter / 2.0, shear_modulus, density, damping, label)

    @property
    def travel_time(self) -> float:
        """The time a wave takes through the section, length/c [s]."""
        return self.length / self.wave_speed


@dataclass(frozen=True)
class DistributedPlant:
    """A distributed string plant: top drive, sections from the top, bit (inertia [kg·m²] > 0, damping
    [N·m·s/rad], radius [m]), bit friction law, well path, friction along the string, and the number of
    cells the grid should have (the engine rounds it so that waves cross one cell per step)."""

    #: The method-of-characteristics engine (:mod:`workbench.sim.wave_engine`).
    engine: ClassVar[str] = "distributed"
    name: str
    top_drive: TopDrive
    sections: tuple[StringSection, ...]
    bit: Bit
    friction: FrictionLaw = field(default_factory=FrictionLaw)
    well: Survey = VERTICAL
    string_friction: StringFriction = field(default_factory=StringFriction)
    cells: int = 1000
    parameters: tuple[tuple[str, object], ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "sections", tuple(self.sections))
        if not self.sections:
            raise ConfigError("string.sections: expected at least one section")
        cells = self.cells
        if isinstance(cells, float) and cells.is_integer():
            cells = int(cells)
        if isinstance(cells, bool) or not isinstance(cells, (int, np.integer)) or cells < 2:
            raise ConfigError(f"cells = {self.cells!r}: expected an integer >= 2")
        require_memory(f"cells = {cells}", BYTES_PER_CELL * cells)
        if cells > MAX_CELLS:
            raise ConfigError(f"cells = {cells}: expected at most {MAX_CELLS} (about 30 ms per step there)")
        object.__setattr__(self, "cells", int(cells))
        if self.length > self.well.depth:
            raise ConfigError(f"string length {self.length:g} m: longer than the well survey, which ends at "
                              f"{self.well.depth:g} m MD; expected a survey reaching the bit")
        object.__setattr__(self, "parameters", tuple((str(k), _hashable(v)) for k, v in self.parameters))

    @property
    def length(self) -> float:
        """The string's length, top drive to bit [m]."""
        return float(sum(s.length for s in self.sections))

    @property
    def bit_radius(self) -> float:
        """The bit radius R_b [m]."""
        return self.bit.radius

    @property
    def impedance(self) -> float:
        """The top section's torsional impedance [N·m·s/rad]."""
        return self.sections[0].impedance

    def static_friction_torque(self) -> float:
        """τ_max = ∫ f_s dx over the string [N·m]: the torque that turns the whole string off bottom."""
        total, top = 0.0, 0.0
        for s in self.sections:
            edges = np.linspace(top, top + s.length, int(math.ceil(s.length / _FRICTION_PIECE)) + 1)
            total += float(np.sum(_friction_over(self, s, edges[:-1], edges[1:])))
            top += s.length
        return total

    def lumped(self, disks: int = LINEAR_DISKS) -> LumpedPlant:
        """The lumped chain of the same sections (``disks`` disks in all, the inner ones shared by length;
        MODEL.md §3.2 per section), the distributed damping as ground damping of each disk; the friction along
        the string left out."""
        total = self.length
        inner = int(disks) - 2
        if inner < len(self.sections):
            raise ConfigError(f"n_dof = {disks!r}: expected at least {len(self.sections) + 2} (a disk per section, "
                              "the top drive and the bit)")
        pipes = []
        for i, s in enumerate(self.sections):
            n = max(1, round(inner * s.length / total))
            ground = s.density * s.polar_moment * s.damping * s.length / n
            pipes.append(PipeSection(s.length, s.polar_moment, s.shear_modulus, s.density, n, 0.0, ground,
                                     f"string.sections[{i}]", s.outer_radius))
        chain = chain_from_sections(pipes)
        return LumpedPlant(f"{self.name} (lumped)", self.top_drive, chain, self.bit, self.friction, self.parameters,
                           tuple(pipes))

    def two_dof(self) -> LumpedPlant:
        """The 2-DOF model a designer would derive: one spring of the string's static stiffness
        1/Σ l/(G·J); the drill pipe's inertia (every section but the last) split in halves between the top drive
        and the bit, the last section (the BHA) wholly at the bit (a single section: halves); the distributed
        damping as ground damping where the inertia went; the friction along the string left out."""
        rho_j = [s.density * s.polar_moment * s.length for s in self.sections]
        pipe, bha = (rho_j[:-1], rho_j[-1]) if len(rho_j) > 1 else (rho_j, 0.0)
        kappa = [s.damping for s in self.sections]
        pipe_damp = sum(i * k for i, k in zip(pipe, kappa))
        bha_damp = bha * kappa[-1] if len(rho_j) > 1 else 0.0
        td = replace(self.top_drive, inertia=self.top_drive.inertia + sum(pipe) / 2.0,
                     damping=self.top_drive.damping + pipe_damp / 2.0)
        bit = Bit(self.bit.inertia + sum(pipe) / 2.0 + bha, self.bit.damping + pipe_damp / 2.0 + bha_damp,
                  self.bit.radius)
        stiffness = 1.0 / sum(s.length / (s.shear_modulus * s.polar_moment) for s in self.sections)
        pipes = tuple(PipeSection(s.length, s.polar_moment, s.shear_modulus, s.density, 1, 0.0, 0.0,
                                  f"string.sections[{i}]", s.outer_radius) for i, s in enumerate(self.sections))
        return LumpedPlant(f"{self.name} (2-DOF)", td, Chain((), (stiffness,), (0.0,)), bit, self.friction,
                           self.parameters, pipes)

    def linear_part(self) -> "control.StateSpace":
        """The linear part of :meth:`lumped` (states, inputs and outputs as :meth:`plants.plant.LumpedPlant.linear_part`)."""
        return self.lumped().linear_part()

    def drive_closed(self, limits: DriveLimits = DriveLimits()) -> "control.StateSpace":
        """The lumped linear part with the drive's current loop closed (:func:`plants.drive.drive_closed`)."""
        return drive_closed(self.lumped(), limits)

    def config(self) -> dict:
        """The fully resolved description as plain data (for metrics.json)."""
        return {
            "name": self.name,
            "kind": "distributed",
            "cells": self.cells,
            "length": self.length,
            "parameters": dict(self.parameters),
            "top_drive": asdict(self.top_drive),
            "bit": asdict(self.bit),
            "friction": asdict(self.friction),
            "sections": [asdict(s) for s in self.sections],
            "well": asdict(self.well),
            "string_friction": asdict(self.string_friction),
            "static_friction_torque": self.static_friction_torque(),
        }


@dataclass(frozen=True)
class WaveGrid:
    """The characteristic grid of a plant for the cell step ``dt`` [s]: nodes 0 (top drive) … n (bit), n
    segments (cells) between them. Per segment: impedance [N·m·s/rad]; per node: measured
    depth [m], static friction torque [N·m] (the integral of f_s over the node's share of the string),
    kinetic torque [N·m] and viscous coefficient [N·m·s/rad]. ``travel_errors``: per section, the relative
    difference between its whole number of steps and its wave travel time (n·dt/T − 1, signed)."""

    dt: float
    impedance: np.ndarray
    depth: np.ndarray
    static: np.ndarray
    kinetic: np.ndarray
    viscous: np.ndarray
    section_of_segment: np.ndarray
    travel_errors: np.ndarray

    @property
    def n_cells(self) -> int:
        """The number of segments (cells)."""
        return len(self.impedance)


def _friction_over(plant: DistributedPlant, section: StringSection, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """∫ f_s dx [N·m] over each interval [lo, hi] [m] of ``section`` (the trapezoid rule on sub-samples)."""
    weights = np.ones(_FRICTION_QUADRATURE + 1)
    weights[[0, -1]] = 0.5
    weights /= _FRICTION_QUADRATURE
    x = lo[:, None] + (hi - lo)[:, None] * np.linspace(0.0, 1.0, _FRICTION_QUADRATURE + 1)
    f = static_torque_per_metre(plant.well, plant.string_friction, x, section.area, section.outer_radius,
                                section.density)
    return (f @ weights) * (hi - lo)


def cells_for(plant: DistributedPlant, dt_cell: float) -> list[int]:
    """Each section's cell count for the cell step ``dt_cell`` [s] (at least 1: a wave crosses one per step)."""
    return [max(1, round(s.travel_time / dt_cell)) for s in plant.sections]


def wave_grid(plant: DistributedPlant, dt_cell: float) -> WaveGrid:
    """Lay out ``plant``'s grid for the cell step ``dt_cell`` [s] (raises if it has more than :data:`MAX_CELLS` cells)."""
    counts = cells_for(plant, dt_cell)
    total = sum(counts)
    if total > MAX_CELLS:
        raise ConfigError(f"cells: a step of {dt_cell:.3g} s gives {total} cells; expected at most {MAX_CELLS} "
                          "(fewer cells or a longer step)")
    require_memory(f"a distributed string of {total} cells", BYTES_PER_CELL * total)
    imp, sec_of = [], []
    depth = [0.0]
    for i, (s, n) in enumerate(zip(plant.sections, counts)):
        imp += [s.impedance] * n
        sec_of += [i] * n
        depth += list(depth[-1] + s.length * np.arange(1, n + 1) / n)
    depth = np.array(depth)
    depth[-1] = plant.length
    n = total
    static = np.zeros(n + 1)
    viscous = np.zeros(n + 1)
    sec = np.array(sec_of)
    lo, hi = depth[:-1], depth[1:]
    mid = 0.5 * (lo + hi)
    for part_lo, part_hi, node in ((lo, mid, np.arange(n)), (mid, hi, np.arange(1, n + 1))):
        for i, s in enumerate(plant.sections):  # each half segment goes to its nearer node
            rows = sec == i
            np.add.at(static, node[rows], _friction_over(plant, s, part_lo[rows], part_hi[rows]))
            np.add.at(viscous, node[rows], s.density * s.polar_moment * s.damping * (part_hi - part_lo)[rows])
    # The end nodes are the top drive and the bit, whose own laws act there: their half cells' friction
    # and damping go to the nearest string node (a shift of half a cell, so that the integral is kept).
    if n >= 2:
        static[1] += static[0]
        viscous[1] += viscous[0]
        static[n - 1] += static[n]
        viscous[n - 1] += viscous[n]
        static[0] = static[n] = viscous[0] = viscous[n] = 0.0
    kinetic = static * plant.string_friction.kinetic_ratio
    errors = np.array([c * dt_cell / s.travel_time - 1.0 for s, c in zip(plant.sections, counts)])
    return WaveGrid(dt_cell, np.array(imp), depth, static, kinetic, viscous,
                    np.array(sec_of, dtype=np.int64), errors)

