"""Stations along the string where the torque is recorded, for the shear stress and fatigue.

A station is a place on the string, at measured depth ``depth`` [m], whose torque T [N·m] the engine
records with the outputs; its cross-section turns that torque into the largest shear stress there,
τ = T·r_o/J (r_o the outer radius, J the polar moment), so ``stress_per_torque`` = r_o/J [1/m³]. A
lumped plant's stations are springs (the torque in spring j acts over the string between its two
disks; the station sits at the middle, with the cross-section of the section there); a one-spring model
(the 2-DOF) has two stations per section, at its top and bottom, all reading its one spring (the torque is
the same all along); a distributed string's are cells
(the torque just below a node, at the cell's middle). Plants without cross-sections (the paper's
chains, which give the polar moment but no diameter; reduced models) have none.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plants.plant import LumpedPlant

__all__ = ["Stations", "MAX_STATIONS", "lumped_stations", "distributed_stations"]

#: The stations of a longer chain or grid: the springs or cells at each section's ends, and the others evenly
#: spread to make this many; a string with more section ends than this has those alone (where the cross-section
#: changes, so does the stress).
MAX_STATIONS = 64


@dataclass(frozen=True)
class Stations:
    """``index``: the springs (lumped) or cells (distributed) recorded; ``depth`` [m] of each station;
    ``stress_per_torque`` r_o/J [1/m³]: shear stress [Pa] per N·m of torque there."""

    index: np.ndarray
    depth: np.ndarray
    stress_per_torque: np.ndarray

    def __len__(self) -> int:
        return len(self.index)


def _pick(n: int, keep: set[int]) -> np.ndarray:
    """The indices, ascending, of the stations among ``n`` elements: all of them where ``n`` is at most
    :data:`MAX_STATIONS`; else ``keep``, the first and the last, and as many others as make
    :data:`MAX_STATIONS` (``keep`` alone where it is more), shared among the gaps between kept ones by their
    lengths (largest remainders) and evenly spaced inside each."""
    if n <= MAX_STATIONS:
        return np.arange(n)
    kept = np.array(sorted(keep | {0, n - 1}), dtype=np.int64)
    room = MAX_STATIONS - len(kept)
    if room <= 0:
        return kept
    inside = np.diff(kept) - 1  # the elements strictly between two kept ones; their sum n - len(kept) >= room
    share = room * inside / inside.sum()
    count = np.floor(share).astype(np.int64)
    count[np.argsort(count - share, kind="stable")[:room - count.sum()]] += 1  # each still <= its gap's inside
    added = [start + np.round(np.arange(1, c + 1) * (stop - start) / (c + 1)).astype(np.int64)
             for start, stop, c in zip(kept[:-1], kept[1:], count) if c]
    return np.union1d(kept, np.concatenate(added)) if added else kept


def lumped_stations(plant) -> Stations | None:
    """The stations of a lumped chain built from sections that all know their outer radius, else None (any
    other plant, a reduced model included)."""
    if not isinstance(plant, LumpedPlant) or not plant.sections:
        return None
    sections = plant.sections
    if any(s.outer_radius is None for s in sections):
        return None
    factor = np.array([s.outer_radius / s.polar_moment for s in sections])
    tops = np.concatenate([[0.0], np.cumsum([s.length for s in sections])])
    n_springs = len(plant.chain.stiffness)
    if n_springs == 1:  # one spring for the whole string: its torque acts all along every section
        depth = np.column_stack([tops[:-1], tops[1:]]).ravel()
        return Stations(np.zeros(len(depth), dtype=np.int64), depth, np.repeat(factor, 2))
    counts = [int(s.elements) for s in sections]
    if n_springs != sum(counts) + 1:
        return None  # a chain not laid out by chain_from_sections: where its springs sit is unknown
    disks = [0.0]
    for s, n, top in zip(sections, counts, tops):
        disks += list(top + (np.arange(n) + 0.5) * s.length / n)
    disks.append(tops[-1])
    middle = 0.5 * (np.array(disks[:-1]) + np.array(disks[1:]))
    section_of = np.minimum(np.searchsorted(tops, middle, side="right") - 1, len(sections) - 1)
    ends = np.flatnonzero(np.diff(section_of) != 0)
    keep = {0, n_springs - 1, *ends.tolist(), *(ends + 1).tolist()}
    index = _pick(n_springs, keep)
    return Stations(index.astype(np.int64), middle[index], factor[section_of[index]])


def distributed_stations(grid, plant) -> Stations:
    """The stations of a distributed string on its grid (:class:`plants.distributed.WaveGrid`): cells,
    evenly spread, each section's first and last among them."""
    sec = grid.section_of_segment
    n = len(sec)
    ends = np.flatnonzero(np.diff(sec) != 0)
    index = _pick(n, {0, n - 1, *ends.tolist(), *(ends + 1).tolist()})
    middle = 0.5 * (grid.depth[:-1] + grid.depth[1:])
    factor = np.array([s.outer_radius / s.polar_moment for s in plant.sections])
    return Stations(index.astype(np.int64), middle[index], factor[sec[index]])
