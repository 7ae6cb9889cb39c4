"""The undamped torsional modes of a distributed string: the exact continuum, by transfer matrices.

Along a uniform section of impedance Z and wave speed c, the angle amplitude θ and the torque τ = G·J·θ'
at frequency ω carry over a length l as

    θ(l) = θ(0)·cos(kl) + τ(0)·sin(kl)/(Z·ω),    τ(l) = −Z·ω·θ(0)·sin(kl) + τ(0)·cos(kl),    k = ω/c

(G·J·k = Z·ω). At the top, the top-drive inertia J_td gives τ(0) = −J_td·ω²·θ(0) (or θ(0) = 0 with the top
held: a speed top drive, or ``fixed_top``); at the bottom the bit inertia J_b needs τ(L) − J_b·ω²·θ(L) = 0,
whose roots in ω are the natural frequencies. Friction along the string and damping are left out.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

__all__ = ["distributed_frequencies"]

#: Grid points per lowest-section half period in the root bracketing sweep.
_SWEEP = 64


def _residual(plant, omega: float, fixed: bool) -> float:
    theta, tau = (0.0, 1.0) if fixed else (1.0, -plant.top_drive.inertia * omega * omega)
    for s in plant.sections:
        kl = omega * s.travel_time
        z = s.impedance * omega
        theta, tau = theta * math.cos(kl) + tau * math.sin(kl) / z, -z * theta * math.sin(kl) + tau * math.cos(kl)
    return tau - plant.bit.inertia * omega * omega * theta


def distributed_frequencies(plant, modes: int, fixed_top: bool) -> np.ndarray:
    """The first ``modes`` natural frequencies [Hz] of ``plant`` (a :class:`plants.distributed.DistributedPlant`),
    the rigid-body mode excluded, the top held if ``fixed_top``."""
    travel = sum(s.travel_time for s in plant.sections)
    step = math.pi / travel / _SWEEP  # [rad/s]
    roots: list[float] = []
    lo, g_lo = step * 1e-3, _residual(plant, step * 1e-3, fixed_top)
    while len(roots) < modes:
        hi = lo + step
        g_hi = _residual(plant, hi, fixed_top)
        if g_lo == 0.0 or (g_lo < 0.0) != (g_hi < 0.0):
            roots.append(brentq(lambda w: _residual(plant, w, fixed_top), lo, hi, xtol=1e-13, rtol=1e-14))
        lo, g_lo = hi, g_hi
    return np.array(roots) / (2.0 * math.pi)
