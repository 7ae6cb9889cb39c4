"""Torsional modes of a plant: the undamped natural frequencies [Hz]."""

from __future__ import annotations

import math

import numpy as np

from plants.distributed import DistributedPlant
from plants.plant import LumpedPlant
from plants.validation import ConfigError
from plants.wave_modes import distributed_frequencies

__all__ = ["natural_frequencies"]


def natural_frequencies(plant, modes: int = 5, fixed_top: bool | None = None) -> np.ndarray:
    """The first ``modes`` undamped torsional frequencies [Hz], ascending, rigid-body mode excluded.

    A lumped plant: K·v = ω²·M·v of the chain, the top end fixed for a ``speed``
    top drive (or when ``fixed_top``) and carrying the top-drive inertia otherwise. A distributed plant:
    the continuum's modes with the same end conditions (:mod:`plants.wave_modes`). A plant without a
    chain (a reduced model): |λ| of the oscillatory poles of its linear part.
    """
    if int(modes) != modes or modes < 1:
        raise ConfigError(f"--modes = {modes!r}: expected an integer >= 1")
    from scipy.linalg import eigh  # scipy.linalg loads in ~0.2 s: kept out of the command line's start-up

    if isinstance(plant, DistributedPlant):  # the continuum's modes (plants.wave_modes)
        fixed = plant.top_drive.kind == "speed" if fixed_top is None else fixed_top
        return distributed_frequencies(plant, int(modes), fixed)
    if isinstance(plant, LumpedPlant):
        inertia, k, _, _ = plant.disk_arrays()
        n = len(inertia)
        K = np.zeros((n, n))
        for i, ki in enumerate(k):
            K[i : i + 2, i : i + 2] += ki * np.array([[1.0, -1.0], [-1.0, 1.0]])
        M = np.diag(inertia)
        fixed = plant.top_drive.kind == "speed" if fixed_top is None else fixed_top
        if fixed:
            K, M = K[1:, 1:], M[1:, 1:]
        omega = np.sqrt(np.clip(np.sort(eigh(K, M, eigvals_only=True)), 0.0, None))
        if not fixed:
            omega = omega[1:]  # the free chain's rigid-body mode (ω = 0)
    else:
        lam = np.linalg.eigvals(plant.linear_part().A)
        omega = np.sort(np.abs(lam[lam.imag > 0]))
    return np.sort(omega)[: int(modes)] / (2.0 * math.pi)
