"""The NMPC's prediction model: a plant's linear part, the drive, and a smooth bit friction.

State x: the linear part's states (twist coordinates; balanced coordinates for
a ROM). Input: the top-drive torque command T* [N·m]. The drive's current
loop (:func:`plants.drive.drive_closed`) is substituted in continuous time, so for a
dc-motor the plant input is V = g_T·T* + g_ω·ω_td + g_I·I and the current
follows I* = T*/(n·K_m) with rate R/L + 1/τ_c; for a ``torque`` top drive the
input is T* itself. The prediction is

    ẋ = A_d·x + B_T·T* + B_f·T̃_f(ω_b),   ω_b = c_b·x,

with the smooth surrogate of the Karnopp–Stribeck law (MODEL.md §4)

    T̃_f(ω) = tanh(ω/ε)·[T_c + (T_s − T_c)·exp(−γ_b·(√(ω² + ε²) − ε))],

T_s = R_b·W·μ_s, T_c = R_b·W·μ_c. ε [rad/s] (``friction_smoothing``) is the
width of the regularised stick zone: as ε → 0, T̃_f converges to T_c(ω)·sgn(ω)
at every ω ≠ 0, and a stuck bit is modelled as one creeping at
ω ≈ ε·(T_e/T_s) against a steep slope T_s/ε.

One control interval h = ``dt`` is integrated as the simulator does
(:mod:`workbench.sim.kernel`), at the coarser step: the linear part exactly
(matrix exponential, T* held) and the friction as a first-order hold between
its values at the interval's ends,

    x_k+1 = Φ·x_k + Γ_T·T*_k + Γ_0·T̃_f(ω_b,k) + Γ_1·T̃_f(ω_b,k+1),

an implicit (second-order, A-stable) scheme: in the NLP it is an equality
constraint between the shooting nodes; for the estimators the scalar equation
for ω_b,k+1 is solved by safeguarded Newton. The implicit end value is unique
when |c_b·Γ_1|·(T_s − T_c)·γ_b < 1, which is checked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.linalg import expm

from plants.drive import DriveLimits, drive_closed
from plants.validation import ConfigError, require_nonnegative, require_positive

__all__ = ["PredictionModel", "surrogate_friction", "surrogate_slope"]

#: Largest allowed |c_b·Γ_1|·(T_s − T_c)·γ_b (the implicit end friction must be unique).
MAX_FRICTION_COUPLING = 0.9


def surrogate_friction(omega, t_static: float, t_coulomb: float, gamma: float, eps: float):
    """T̃_f(ω) [N·m] for a numpy array or a CasADi expression ω [rad/s]."""
    lib = ca if isinstance(omega, (ca.SX, ca.MX, ca.DM)) else np
    decay = lib.exp(-gamma * (lib.sqrt(omega * omega + eps * eps) - eps))
    return lib.tanh(omega / eps) * (t_coulomb + (t_static - t_coulomb) * decay)


def surrogate_slope(omega: float, t_static: float, t_coulomb: float, gamma: float, eps: float) -> float:
    """dT̃_f/dω [N·m·s/rad] at a speed ω [rad/s] (numpy scalar)."""
    root = math.sqrt(omega * omega + eps * eps)
    decay = math.exp(-gamma * (root - eps))
    level = t_coulomb + (t_static - t_coulomb) * decay
    th = math.tanh(omega / eps)
    return (1.0 - th * th) / eps * level - th * (t_static - t_coulomb) * decay * gamma * omega / root


def _hold_matrices(A: np.ndarray, b_torque: np.ndarray, b_friction: np.ndarray, h: float):
    """Φ, Γ_T (held input), Γ_0, Γ_1 (input ramping between its end values) for one step h [s]."""
    n = A.shape[0]
    M = np.zeros((n + 3, n + 3))
    M[:n, :n] = A
    M[:n, n] = b_friction
    M[n, n + 1] = 1.0  # friction f(s) = f_0 + g·s
    M[:n, n + 2] = b_torque
    E = expm(M * h)
    phi, e_f, e_g, gamma_t = E[:n, :n], E[:n, n], E[:n, n + 1], E[:n, n + 2]
    return phi, gamma_t, e_f - e_g / h, e_g / h


def _drive_closed(plant, limits: DriveLimits):
    """(A_d, b_T, b_f, {output: (row, torque feed)}, {output: friction feed}) with the drive substituted
    (:func:`plants.drive.drive_closed`)."""
    try:
        sys = drive_closed(plant, limits)
    except ConfigError as error:
        raise ConfigError(f"controller.model: {error}") from None
    names = list(sys.output_labels)
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    outputs = {n: (C[i], D[i, 0]) for i, n in enumerate(names)}
    friction_feed = {n: D[i, 1] for i, n in enumerate(names) if D[i, 1] != 0.0}
    return A, B[:, 0], B[:, 1], outputs, friction_feed


@dataclass(frozen=True)
class PredictionModel:
    """The drive-closed linear part, its one-interval matrices, output rows and friction.

    ``outputs``: {name: (row, torque-command feedthrough)}, y = row·x + d·T*
    (plus ``friction_feed``·T̃_f for outputs with a friction feedthrough).
    Torques in N·m, speeds in rad/s, ``dt`` the control interval [s].
    """

    name: str
    A: np.ndarray
    b_torque: np.ndarray
    b_friction: np.ndarray
    outputs: dict
    friction_feed: dict
    voltage: tuple | None  # (row, feed): V = row·x + feed·T* for a dc-motor, else None
    t_static: float
    t_coulomb: float
    gamma: float
    eps: float
    dt: float
    phi: np.ndarray
    gamma_torque: np.ndarray
    gamma_start: np.ndarray
    gamma_end: np.ndarray

    @property
    def nx(self) -> int:
        """The number of states of the prediction model."""
        return self.A.shape[0]

    @property
    def bit_row(self) -> np.ndarray:
        """The output row that reads the bit speed [rad/s] from the state."""
        return self.outputs["omega_bit"][0]

    @classmethod
    def from_plant(cls, plant, wob: float, dt: float, friction_smoothing: float, current_time_constant: float,
                   friction=None) -> "PredictionModel":
        """The model of ``plant`` at weight on bit ``wob`` [N], the drive's current loop at τ_c =
        ``current_time_constant`` [s]; ``friction`` (a FrictionLaw) overrides the plant's."""
        require_positive("controller.friction_smoothing", friction_smoothing)
        require_nonnegative("controller.model_wob", wob)  # off bottom: no bit torque
        A_d, b_t, b_f, outputs, friction_feed = _drive_closed(
            plant, DriveLimits(current_time_constant=require_positive("controller.current_time_constant",
                                                                      current_time_constant)))
        fr = friction or plant.friction
        t_s = fr.static_torque(plant.bit_radius, wob)
        t_c = fr.coulomb_torque(plant.bit_radius, wob)
        gamma = fr.stribeck_decay  # per STRIBECK_SPEED = 1 rad/s
        phi, g_torque, g_start, g_end = _hold_matrices(A_d, b_t, b_f, dt)
        beta = float(outputs["omega_bit"][0] @ g_end)
        if beta >= 0.0:
            raise ConfigError(f"controller.model: in {plant.name!r} the bit friction does not decelerate the bit "
                              f"over one interval (c_b·Γ_1 = {beta:.3g} >= 0); the implicit friction step needs it")
        coupling = abs(beta) * (t_s - t_c) * gamma
        if coupling >= MAX_FRICTION_COUPLING:
            raise ConfigError(
                f"controller.dt = {dt!r} s: too long for the implicit friction step of {plant.name!r} "
                f"(coupling {coupling:.3g} >= {MAX_FRICTION_COUPLING}); shorten dt")
        voltage = outputs.get("voltage") if plant.top_drive.kind == "dc-motor" else None
        return cls(plant.name, A_d, b_t, b_f, outputs, friction_feed, voltage,
                   t_s, t_c, gamma, friction_smoothing, dt, phi, g_torque, g_start, g_end)

    def steady_state(self, omega_bit: float) -> tuple[np.ndarray, float]:
        """The model's steady sliding state at bit speed ``omega_bit`` [rad/s] and the torque command
        T* [N·m] that holds it: A_d·x + b_T·T* + b_f·T̃_f(ω_b) = 0 with c_b·x = ω_b."""
        n = self.nx
        M = np.zeros((n + 1, n + 1))
        M[:n, :n], M[:n, n], M[n, :n] = self.A, self.b_torque, self.bit_row
        rhs = np.concatenate([-self.b_friction * float(self.friction(omega_bit)), [omega_bit]])
        solution = np.linalg.solve(M, rhs)
        return solution[:n], float(solution[n])

    def torque_column(self, x: np.ndarray, torque: float, disturbance: float = 0.0) -> np.ndarray:
        """∂x_k+1/∂T* of :meth:`step` at (x, T*) [1/(N·m) in state units], through the implicit end friction."""
        cb, beta = self.bit_row, float(self.bit_row @ self.gamma_end)
        w = float(cb @ self.step(x, torque, disturbance)[0])
        return self.gamma_torque + self.gamma_end * self.slope(w) * float(cb @ self.gamma_torque) / (
            1.0 - beta * self.slope(w))

    def friction(self, omega):
        """The surrogate friction T̃_f(ω) [N·m] (numpy or CasADi)."""
        return surrogate_friction(omega, self.t_static, self.t_coulomb, self.gamma, self.eps)

    def slope(self, omega: float) -> float:
        """dT̃_f/dω at ω [N·m·s/rad]."""
        return surrogate_slope(omega, self.t_static, self.t_coulomb, self.gamma, self.eps)

    def residual(self, x, x_next, torque, disturbance=0.0):
        """The step's equality constraint x_k+1 − (Φ·x_k + Γ_T·T* + Γ_0·(T̃_f,k + d) + Γ_1·(T̃_f,k+1 + d))
        for CasADi symbols; d [N·m] a constant extra torque at the bit (the estimated disturbance)."""
        cb = ca.DM(self.bit_row)
        f0, f1 = self.friction(ca.dot(cb, x)), self.friction(ca.dot(cb, x_next))
        return x_next - (ca.mtimes(ca.DM(self.phi), x) + ca.DM(self.gamma_torque) * torque
                         + ca.DM(self.gamma_start) * (f0 + disturbance) + ca.DM(self.gamma_end) * (f1 + disturbance))

    def step(self, x: np.ndarray, torque: float, disturbance: float = 0.0):
        """x_k+1, ∂x_k+1/∂x_k and ∂x_k+1/∂d for a numpy state, with a constant bit torque ``disturbance``
        d [N·m] (the implicit end speed by safeguarded Newton)."""
        cb = self.bit_row
        w0 = float(cb @ x)
        f0 = float(self.friction(w0))
        held = self.gamma_start + self.gamma_end
        a = self.phi @ x + self.gamma_torque * torque + self.gamma_start * f0 + held * disturbance
        c, beta = float(cb @ a), float(cb @ self.gamma_end)
        # w = c + β·T̃(w): g(w) = w − c − β·T̃(w) is increasing (coupling < 1); the root lies in c ± |β|·T_s.
        lo, hi = c - abs(beta) * self.t_static, c + abs(beta) * self.t_static
        w = min(max(c + beta * f0, lo), hi)
        for _ in range(100):
            g = w - c - beta * float(self.friction(w))
            if abs(g) <= 1e-13 * max(1.0, abs(w)):
                break
            if g > 0.0:
                hi = w
            else:
                lo = w
            trial = w - g / (1.0 - beta * self.slope(w))
            w = trial if lo <= trial <= hi else 0.5 * (lo + hi)  # Newton, or bisection if it leaves the bracket
            if hi - lo <= 1e-15 * max(1.0, abs(w)):
                break
        x_next = a + self.gamma_end * float(self.friction(w))
        s0, s1 = self.slope(w0), self.slope(w)
        dw = (cb @ self.phi + (cb @ self.gamma_start) * s0 * cb) / (1.0 - beta * s1)
        jac = self.phi + np.outer(self.gamma_start * s0, cb) + np.outer(self.gamma_end * s1, dw)
        jac_d = held + self.gamma_end * s1 * float(cb @ held) / (1.0 - beta * s1)
        return x_next, jac, jac_d

    def output(self, name: str, x, torque=0.0):
        """Output ``name`` (MODEL.md §6) at state x and command T* (numpy or CasADi), friction feedthrough included."""
        row, d = self.outputs[name]
        value = (ca.dot(ca.DM(row), x) if isinstance(x, (ca.SX, ca.MX)) else float(row @ x)) + d * torque
        if name in self.friction_feed:
            value = value + self.friction_feed[name] * self.friction(self.output("omega_bit", x, torque))
        return value
