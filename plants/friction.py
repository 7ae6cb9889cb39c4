"""Bit–rock friction: the Karnopp law with Stribeck decay (MODEL.md §4).

Torques in N·m, speeds in rad/s, weight on bit in N, radius in m.
The simulator's compiled loop evaluates the same law on scalars
(the kernel's own copy, in :mod:`workbench.sim.kernel`); the functions here serve analysis, plots and tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from plants.validation import ConfigError, require_nonnegative, require_positive

__all__ = ["FrictionLaw", "STRIBECK_SPEED"]

#: Reference speed ν that makes the Stribeck exponent dimensionless [rad/s].
STRIBECK_SPEED = 1.0


@dataclass(frozen=True)
class FrictionLaw:
    """Karnopp friction with exponential Stribeck decay.

    mu_static, mu_coulomb: dimensionless; stribeck_decay γ_b [s/rad];
    velocity_threshold D_v [rad/s], the half-width of the stick band.
    """

    mu_static: float = 0.8
    mu_coulomb: float = 0.5
    stribeck_decay: float = 0.9
    velocity_threshold: float = 1e-6

    def __post_init__(self) -> None:
        require_positive("friction.mu_static", self.mu_static)
        require_positive("friction.mu_coulomb", self.mu_coulomb)
        require_nonnegative("friction.stribeck_decay", self.stribeck_decay)
        require_positive("friction.velocity_threshold", self.velocity_threshold)
        if self.mu_coulomb > self.mu_static:
            raise ConfigError(
                f"friction.mu_coulomb = {self.mu_coulomb!r}: expected <= friction.mu_static "
                f"({self.mu_static!r}); the Coulomb coefficient cannot exceed the static one"
            )

    def static_torque(self, radius: float, wob: float) -> float:
        """T_s = R_b·W·μ_s [N·m]."""
        return radius * wob * self.mu_static

    def coulomb_torque(self, radius: float, wob: float) -> float:
        """R_b·W·μ_c [N·m], the limit of T_c at high speed."""
        return radius * wob * self.mu_coulomb

    def sliding_torque(self, omega, radius: float, wob: float):
        """T_c(ω) = R_b·W·(μ_c + (μ_s−μ_c)·exp(−γ_b·|ω|/ν)) [N·m], elementwise."""
        speed = np.abs(np.asarray(omega, dtype=float))
        return radius * wob * (
            self.mu_coulomb
            + (self.mu_static - self.mu_coulomb) * np.exp(-self.stribeck_decay * speed / STRIBECK_SPEED)
        )

    def sliding_slope(self, omega: float, radius: float, wob: float) -> float:
        """d(T_c(ω)·sgn ω)/dω at a sliding speed ω ≠ 0 [N·m·s/rad] (negative: velocity weakening)."""
        gamma = self.stribeck_decay / STRIBECK_SPEED
        return -radius * wob * (self.mu_static - self.mu_coulomb) * gamma * math.exp(-gamma * abs(omega))

    def torque(self, omega, torque_external, radius: float, wob: float):
        """Exact Karnopp friction torque T_f(ω_b, T_e) [N·m], elementwise (MODEL.md §4).

        stick: |ω| < D_v and |T_e| <= T_s gives T_f = T_e; break-away: |ω| < D_v and
        |T_e| > T_s gives T_s·sgn(T_e); slip: T_c(ω)·sgn(ω).
        """
        omega = np.asarray(omega, dtype=float)
        torque_external = np.asarray(torque_external, dtype=float)
        t_static = self.static_torque(radius, wob)
        stuck = np.abs(omega) < self.velocity_threshold
        stick = np.clip(torque_external, -t_static, t_static)
        slip = self.sliding_torque(omega, radius, wob) * np.sign(omega)
        return np.where(stuck, stick, slip)
