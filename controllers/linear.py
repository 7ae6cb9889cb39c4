"""Linear discrete-time top-drive controllers with anti-windup.

A :class:`LinearController` is x⁺ = A·x + B·v, T* = C·x + D·v at sample
period ``dt`` [s], with v = (ω_ref, ω_td, torque_surface, torque_td): the
desired speed [rad/s] and what a rig measures (top-drive speed, surface torque
from a torque sub, motor torque). Its output is the top-drive torque command
[N·m]. State 0 is the speed-error integrator; while the command is saturated
at ±torque_limit it is not integrated further in the saturating direction
(conditional integration). Controllers that correct the speed error by
c = correction_row·x + correction_feed·v (soft-torque, z-torque) limit it to
±correction_limit·|ω_ref|, as field systems bound their speed modulation. The
same matrices, without the limits, give the linear analysis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["LinearController", "CONTROLLER_INPUTS", "linear_step"]

#: The signals a linear controller reads, in the order of its input vector: the reference speed and
#: the measured top-drive speed [rad/s], surface torque and top-drive torque [N·m].
CONTROLLER_INPUTS = ("omega_ref", "omega_td", "torque_surface", "torque_td")


@dataclass
class LinearController:
    """name, dt [s], (A, B, C, D), torque_limit [N·m], gains: the resolved tuning (SI units)."""

    name: str
    dt: float
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    torque_limit: float
    gains: dict
    correction_row: np.ndarray | None = None
    correction_feed: np.ndarray | None = None
    correction_limit: float = math.inf
    x: np.ndarray = field(init=False)
    commands_torque: bool = field(default=True, init=False)
    reads_truth: bool = field(default=False, init=False)
    assumed_drive: None = field(default=None, init=False)

    @property
    def drive_dt(self) -> float:
        """The drive's current loop runs at the controller's period [s]."""
        return self.dt

    def __post_init__(self) -> None:
        self.x = np.zeros(self.A.shape[0])

    def reset(self) -> None:
        """Zero the controller's state and its held command."""
        self.x = np.zeros(self.A.shape[0])

    def step(self, t: float, y: dict, r: float) -> tuple[float, dict]:
        """One sample: the law ``x+ = A·x + B·y``, ``T* = C·x + D·y`` on the inputs :data:`CONTROLLER_INPUTS`
        (``r`` the reference [rad/s]), saturated at ±``torque_limit`` [N·m] with anti-windup; returns (T* [N·m], info)."""
        v = np.array([r, y["omega_td"], y["torque_surface"], y["torque_td"]])
        x_next = np.empty_like(self.x)
        limited, saturated = linear_step(*self.law(), self.x, v, x_next)
        self.x = x_next
        return limited, {"success": True, "saturated": saturated, "integrator": float(self.x[0])}

    def law(self) -> tuple:
        """The arguments of :func:`linear_step` before the state: (A, B, C, D, correction row and feed
        (zeros without a correction), has_correction, correction_limit, K_p, dt [s], torque_limit [N·m])."""
        has = self.correction_row is not None
        row = self.correction_row if has else np.zeros(self.A.shape[0])
        feed = self.correction_feed if has else np.zeros(len(CONTROLLER_INPUTS))
        return (self.A, self.B, self.C, self.D, row, feed, has, float(self.correction_limit),
                float(self.gains.get("kp", 0.0)), float(self.dt), float(self.torque_limit))

    def linear(self) -> "control.StateSpace":
        """The controller without its limit, as a discrete StateSpace (inputs CONTROLLER_INPUTS)."""
        import control  # loaded when asked for (the command line starts without it)

        return control.ss(self.A, self.B, self.C[None, :], self.D[None, :], self.dt,
                          inputs=list(CONTROLLER_INPUTS), outputs=["torque_cmd"], name=self.name)

    def config(self) -> dict:
        """The gains and settings this controller was built with, its period ``dt`` [s] and torque limit [N·m]."""
        return {"name": self.name, "dt": self.dt, "torque_limit": self.torque_limit, **self.gains}


def linear_step(A, B, C, D, correction_row, correction_feed, has_correction, correction_limit, kp, dt, torque_limit,
                x, v, x_next):
    """One sample of the law: returns (T* [N·m] after the limit, saturated) and writes x⁺ into ``x_next``.

    Plain loops in a fixed order, so that CPython (:meth:`~controllers.linear.LinearController.step`) and the compiled
    closed loop (:mod:`workbench.sim.compiled_loop`, which compiles this function) do the same
    arithmetic and give the same bits. v = (ω_ref, ω_td, torque_surface, torque_td).
    """
    n, m = A.shape[0], v.shape[0]
    command = 0.0
    c = 0.0  # the speed correction's state part (zero rows without a correction)
    for i in range(n):
        command += C[i] * x[i]
        c += correction_row[i] * x[i]
    feed = 0.0
    c_feed = 0.0
    for j in range(m):
        feed += D[j] * v[j]
        c_feed += correction_feed[j] * v[j]
    command += feed
    for i in range(n):
        ax = 0.0
        for j in range(n):
            ax += A[i, j] * x[j]
        bv = 0.0
        for j in range(m):
            bv += B[i, j] * v[j]
        x_next[i] = ax + bv
    if has_correction:  # the speed correction c, limited to ±correction_limit·|ω_ref|
        c += c_feed
        bound = correction_limit * abs(v[0])
        excess = c - min(max(c, -bound), bound)
        command += kp * excess
        x_next[0] += dt * excess
    limited = min(max(command, -torque_limit), torque_limit)
    saturated = limited != command
    if saturated and (x_next[0] - x[0]) * math.copysign(1.0, command) * C[0] > 0.0:
        x_next[0] = x[0]  # anti-windup: hold the integrator while it would push further into the limit
    return limited, saturated
