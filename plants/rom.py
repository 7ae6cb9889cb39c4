"""Reduced-order plants by balanced truncation (square-root method, slycot ab09ad via python-control).

The linear part is balanced in per-unit channels: inputs and outputs are
divided by nominal magnitudes (:data:`NOMINAL_SPEED`, :data:`NOMINAL_TORQUE`,
and what they imply for voltage, current and twist), so that one Hankel
singular value compares rad/s with N·m fairly and a tolerance is
dimensionless. The reduced model keeps every input and output of the full
one, and the exact friction law at the bit.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import control
import numpy as np

from plants.validation import ConfigError, require_positive

__all__ = [
    "NOMINAL_SPEED", "NOMINAL_TORQUE", "channel_scales", "per_unit", "hankel_singular_values",
    "order_for_tolerance", "RomPlant", "reduce_plant",
]

NOMINAL_SPEED = 10.0  # rad/s
NOMINAL_TORQUE = 1e4  # N·m
NOMINAL_TWIST = 1.0  # rad


def channel_scales(plant, sys: control.StateSpace) -> tuple[np.ndarray, np.ndarray]:
    """Nominal magnitude of each input and output of ``sys`` (SI units)."""
    td = plant.top_drive
    gain = td.motor_constant * td.gear_ratio if td.kind == "dc-motor" else 1.0
    command = {"dc-motor": gain * NOMINAL_SPEED, "torque": NOMINAL_TORQUE, "speed": NOMINAL_SPEED}[td.kind]
    by_name = {"voltage": command, "current": NOMINAL_TORQUE / gain, "twist": NOMINAL_TWIST}
    outputs = np.array([
        by_name.get(n, NOMINAL_SPEED if n.startswith("omega") else NOMINAL_TORQUE) for n in sys.output_labels
    ])
    return np.array([command, NOMINAL_TORQUE]), outputs


def per_unit(sys: control.StateSpace, inputs: np.ndarray, outputs: np.ndarray, inverse: bool = False):
    """The system in per-unit channels (or back, with ``inverse``)."""
    i, o = (1.0 / inputs, 1.0 / outputs) if inverse else (inputs, outputs)
    return control.ss(sys.A, sys.B * i, sys.C / o[:, None], sys.D * i / o[:, None])


def _stable_linear_part(plant) -> control.StateSpace:
    sys = plant.linear_part()
    worst = float(np.max(np.linalg.eigvals(sys.A).real))
    if worst >= 0.0:
        raise ConfigError(
            f"plant {plant.name!r}: the linear part has a pole at Re = {worst:.3g} >= 0; with no damping to "
            "ground its rigid-body mode (a pole at 0) makes balanced truncation impossible"
        )
    return sys


@lru_cache(maxsize=8)
def _balanced(plant):
    sys = _stable_linear_part(plant)
    scales = channel_scales(plant, sys)
    unit = per_unit(sys, *scales)
    return sys, scales, unit, np.real(control.hsvd(unit)), float(control.norm(unit, p="inf"))


def hankel_singular_values(plant) -> np.ndarray:
    """Hankel singular values of the per-unit linear part (twist coordinates), descending."""
    return _balanced(plant)[3].copy()


def order_for_tolerance(hsv: np.ndarray, norm: float, tolerance: float) -> int:
    """Smallest r whose a-priori bound 2·Σ_{i>r} σ_i is <= tolerance·‖G‖∞."""
    tails = 2.0 * np.concatenate([np.cumsum(hsv[::-1])[::-1][1:], [0.0]])
    return int(np.flatnonzero(tails <= tolerance * norm)[0]) + 1


@lru_cache(maxsize=16)
def _reduced(plant, order: int) -> control.StateSpace:
    sys, scales, unit, _, _ = _balanced(plant)
    rom = per_unit(control.balred(unit, order, method="truncate"), *scales, inverse=True)
    return control.ss(
        rom.A, rom.B, rom.C, rom.D,
        states=[f"x[{i + 1}]" for i in range(order)],
        inputs=sys.input_labels, outputs=sys.output_labels, name=f"rom{order}",
    )


@dataclass(frozen=True)
class RomPlant:
    """A reduced-order model of ``full`` with ``order`` states; same inputs, outputs and bit."""

    full: object
    order: int

    @property
    def name(self) -> str:
        return "rom"

    @property
    def top_drive(self):
        return self.full.top_drive

    @property
    def friction(self):
        return self.full.friction

    @property
    def bit(self):
        return self.full.bit

    @property
    def bit_radius(self) -> float:
        return self.full.bit_radius

    @property
    def sections(self) -> tuple:
        return self.full.sections

    @property
    def impedance(self) -> float | None:
        return self.full.impedance

    def linear_part(self) -> control.StateSpace:
        return _reduced(self.full, self.order)

    def error_bound(self) -> float:
        """The a-priori bound 2·Σ_{i>r} σ_i of the per-unit H∞ error."""
        return float(2.0 * np.sum(hankel_singular_values(self.full)[self.order:]))

    def config(self) -> dict:
        full = self.full.config()
        return {**full, "name": "rom", "rom": {"of": self.full.name, "order": self.order,
                                                "error_bound_per_unit": self.error_bound()}}


def reduce_plant(full, order: int | None = None, tolerance: float | None = None) -> RomPlant:
    """Balanced truncation of ``full`` to ``order`` states, or to the smallest order whose
    bound meets ``tolerance`` (relative to ‖G‖∞ of the per-unit system)."""
    if (order is None) == (tolerance is None):
        raise ConfigError("rom: give exactly one of rom.order or rom.tolerance")
    sys = _stable_linear_part(full)
    n = sys.nstates
    if tolerance is not None:
        require_positive("rom.tolerance", tolerance)
        _, _, _, hsv, norm = _balanced(full)
        order = order_for_tolerance(hsv, norm, tolerance)
    if isinstance(order, bool) or int(order) != order or not 1 <= order < n:
        raise ConfigError(f"rom.order = {order!r}: expected an integer from 1 to {n - 1} (the full model has {n} states)")
    return RomPlant(full, int(order))
