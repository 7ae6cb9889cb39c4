"""The lumped torsional chain between the top drive and the bit (MODEL.md §3).

A :class:`Chain` holds the disks strictly between the top-drive disk and the
bit disk, and the N−1 springs/dampers joining all N disks in order from the top.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plants.validation import ConfigError, require_dense_states, require_finite, require_nonnegative, require_positive

__all__ = ["Chain", "uniform_pipe_chain"]


@dataclass(frozen=True)
class Chain:
    """inertias: the N−2 inner disks [kg·m²]; stiffness, damping: the N−1
    springs [N·m/rad] and dampers [N·m·s/rad] from the top; ground_damping:
    viscous (mud) damping of each inner disk to ground [N·m·s/rad]."""

    inertias: tuple[float, ...]
    stiffness: tuple[float, ...]
    damping: tuple[float, ...]
    ground_damping: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "inertias", _numbers("chain.inertias", self.inertias))
        object.__setattr__(self, "stiffness", _numbers("chain.stiffness", self.stiffness))
        object.__setattr__(self, "damping", _numbers("chain.damping", self.damping))
        ground = _numbers("chain.ground_damping", self.ground_damping) or (0.0,) * len(self.inertias)
        object.__setattr__(self, "ground_damping", ground)
        n_springs = len(self.inertias) + 1
        for field, values in (("stiffness", self.stiffness), ("damping", self.damping)):
            if len(values) != n_springs:
                raise ConfigError(
                    f"chain.{field} has {len(values)} entries: expected {n_springs} "
                    f"(one more than chain.inertias, which has {len(self.inertias)})"
                )
        if len(ground) != len(self.inertias):
            raise ConfigError(
                f"chain.ground_damping has {len(ground)} entries: expected {len(self.inertias)} "
                "(one per entry of chain.inertias)"
            )
        for i, value in enumerate(self.inertias):
            require_positive(f"chain.inertias[{i}]", value)
        for i, value in enumerate(self.stiffness):
            require_positive(f"chain.stiffness[{i}]", value)
        for i, value in enumerate(self.damping):
            require_nonnegative(f"chain.damping[{i}]", value)
        for i, value in enumerate(ground):
            require_nonnegative(f"chain.ground_damping[{i}]", value)

    @property
    def n_disks(self) -> int:
        """Number of disks including top drive and bit."""
        return len(self.inertias) + 2

    @property
    def static_stiffness(self) -> float:
        """Series stiffness of all springs, top drive to bit [N·m/rad]."""
        return 1.0 / float(np.sum(1.0 / np.asarray(self.stiffness)))


def _numbers(field: str, values) -> tuple[float, ...]:
    """``values`` as a tuple of finite floats, or a ConfigError naming ``field``."""
    if not isinstance(values, (list, tuple, np.ndarray)):
        raise ConfigError(f"{field} = {values!r}: expected an array of numbers")
    return tuple(require_finite(f"{field}[{i}]", v) for i, v in enumerate(values))


def uniform_pipe_chain(
    n_disks: int,
    length: float,
    polar_moment: float,
    shear_modulus: float,
    density: float,
    kv_damping: float,
    ground_damping: float = 0.0,
) -> Chain:
    """The N-DOF chain of MODEL.md §3.2 for a uniform pipe.

    n_s = N − 2 pipe disks of inertia ρ·I_p·l/n_s [kg·m²]; inner springs
    K = n_s·G·I_p/l [N·m/rad] with Kelvin–Voigt damping d·K; the first and the
    last spring are half segments (2K, 2d·K), so the total compliance is l/(G·I_p).
    ``kv_damping`` is d [s]; ``ground_damping`` is per pipe disk [N·m·s/rad].
    """
    count = require_finite("n_dof", n_disks)
    if int(count) != count or count < 3:
        raise ConfigError(f"n_dof = {n_disks!r}: expected an integer >= 3")
    n_disks = int(count)
    require_dense_states(f"n_dof = {n_disks}", n_disks)  # before the disks' tuples are built
    require_positive("string.length", length)
    require_positive("string.polar_moment", polar_moment)
    require_positive("string.shear_modulus", shear_modulus)
    require_positive("string.density", density)
    require_nonnegative("string.kv_damping", kv_damping)
    require_nonnegative("string.ground_damping", ground_damping)
    n_seg = n_disks - 2
    inertia = density * polar_moment * length / n_seg
    k_seg = n_seg * shear_modulus * polar_moment / length
    stiffness = (2 * k_seg,) + (k_seg,) * (n_seg - 1) + (2 * k_seg,)
    damping = tuple(kv_damping * k for k in stiffness)
    return Chain(
        inertias=(inertia,) * n_seg,
        stiffness=stiffness,
        damping=damping,
        ground_damping=(ground_damping,) * n_seg,
    )
