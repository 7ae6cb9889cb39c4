"""Steady sliding equilibria of a plant under the open-loop command, and their stability.

Speeds in rad/s, torques in N·m, friction slopes in N·m·s/rad.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plants.topdrive import constant_command
from plants.validation import ConfigError

__all__ = ["Equilibrium", "equilibria"]


@dataclass(frozen=True)
class Equilibrium:
    """A steady sliding state: bit speed [rad/s], friction slope [N·m·s/rad], poles, stability."""

    omega_bit: float
    friction_torque: float
    friction_slope: float
    eigenvalues: np.ndarray
    stable: bool

    def as_dict(self) -> dict:
        """As JSON-ready values: ``omega_bit`` [rad/s], ``friction_slope`` [N·m·s/rad], ``eigenvalues`` as [re, im]
        [1/s], ``stable``."""
        return {
            "omega_bit": self.omega_bit,
            "friction_torque": self.friction_torque,
            "friction_slope": self.friction_slope,
            "eigenvalues": [[float(z.real), float(z.imag)] for z in self.eigenvalues],
            "stable": self.stable,
        }


def equilibria(plant, scenario, omega_max: float = 1000.0) -> list[Equilibrium]:
    """Every steady sliding state (ω_b > 0) under the open-loop command at ``scenario`` (its ``omega_d``
    [rad/s] or, for a torque-driven top drive, ``torque`` [N·m], and ``wob`` [N]).

    In steady state ẋ = 0, so ω_b = g_u·u + g_f·T_c(ω_b) with the DC gains
    g = c_b·(−A)⁻¹·B; velocity-weakening friction can give several roots. Each
    is linearised with the friction slope dT_c/dω at that speed,
    A + B_f·(dT_c/dω)·c_b, and is stable when every eigenvalue has Re < 0.
    """
    from scipy.optimize import brentq, minimize_scalar  # ~0.4 s to load: kept out of the command line's start-up

    sys = plant.linear_part()
    names = list(sys.output_labels)
    cb = sys.C[names.index("omega_bit")]
    try:
        dc = -np.linalg.solve(sys.A, sys.B)
    except np.linalg.LinAlgError:
        raise ConfigError(
            f"plant {plant.name!r}: the linear part is singular (no damping to ground), so steady sliding "
            "speeds are not determined"
        ) from None
    g_u, g_f = cb @ dc
    u = constant_command(plant.top_drive, scenario)
    fr, radius, wob = plant.friction, plant.bit_radius, scenario.wob

    def residual(w):
        return w - g_u * u - g_f * fr.sliding_torque(w, radius, wob)

    grid = np.concatenate([[1e-9], np.geomspace(1e-6, omega_max, 20000)])
    values = residual(grid)
    # Two roots close together (near a fold) hide in one grid cell: add each local
    # extremum of the residual as a bracket point, so both are seen.
    extra = []
    for i in np.flatnonzero(np.diff(np.sign(np.diff(values))) != 0) + 1:
        sign = 1.0 if values[i] < values[i - 1] else -1.0
        found = minimize_scalar(lambda w: sign * residual(w), bounds=(grid[i - 1], grid[i + 1]), method="bounded",
                                options={"xatol": 1e-12})
        extra.append(found.x)
    grid = np.sort(np.concatenate([grid, extra]))
    values = residual(grid)
    roots = []
    for i in np.flatnonzero(np.sign(values[:-1]) * np.sign(values[1:]) <= 0):
        if values[i] == 0.0:
            roots.append(grid[i])
        elif values[i + 1] != 0.0:
            roots.append(brentq(residual, grid[i], grid[i + 1], xtol=1e-14, rtol=1e-15, maxiter=200))
    roots = sorted(set(roots))
    result = []
    for w in roots:
        slope = fr.sliding_slope(w, radius, wob)
        A = sys.A + np.outer(sys.B[:, 1], cb) * slope
        lam = np.linalg.eigvals(A)
        lam = lam[np.lexsort((-lam.imag, -lam.real))]  # rightmost first, positive frequency first
        result.append(Equilibrium(float(w), float(fr.sliding_torque(w, radius, wob)), float(slope), lam,
                                  bool(np.max(lam.real) < 0.0)))
    return result
