"""State estimators for model-based controllers, on a :class:`~controllers.prediction.PredictionModel`.

Each has ``reset()`` and ``update(y, torque) -> (x̂, ok)``: ``y`` the
controller's measurements at this sample, ``torque`` the command T* [N·m]
applied over the previous interval; ``ok`` is false when the measurements were
not usable (non-finite), in which case the estimate is only propagated.

- :class:`TrueState` (``estimator = "true"``) reads the simulator's noise-free
  outputs (``y["truth"]``, the ideal for reference): when the model's state is
  fixed by the outputs ω_td, ω_bit, twist (and current), as for a lumped 2-DOF,
  it is solved from them exactly; otherwise (a reduced model, whose states are
  balanced coordinates) it is the model driven by the truth's own bit friction
  and the torque command — the model's best account of what the rig does.
- :class:`ExtendedKalman` (``estimator = "ekf"``) uses only what a rig
  measures: top-drive speed, surface torque, motor current (dc-motor) and,
  when present, the MWD bit speed (fused when a new sample arrives, as if
  current; its delay is not modelled). Process noise enters where the model
  is uncertain: a torque at the bit (σ_bit, the friction) and at the top
  drive (σ_td), Q = σ²·b·bᵀ·dt for each. The state is augmented with a
  constant bit-torque disturbance d [N·m] (a random walk, σ_d [N·m/√s]) that
  absorbs the model's steady error, so the NMPC tracks without offset.

Both expose ``disturbance`` d (0 for :class:`TrueState`).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["TrueState", "ExtendedKalman", "ESTIMATORS"]

#: The NMPC's estimators (``controller.estimator``): the simulator's true state, or the EKF.
ESTIMATORS = ("true", "ekf")
_MATCH = ("omega_td", "omega_bit", "twist", "current")


class TrueState:
    """The model state from the truth's noise-free outputs (exact), or the model fed the truth's friction."""

    disturbance = 0.0

    def __init__(self, model):
        self.model = model
        names = [n for n in _MATCH if n in model.outputs]
        rows = np.array([model.outputs[n][0] for n in names])
        self.names, self.rows = names, rows
        self.exact = np.linalg.matrix_rank(rows) == model.nx
        self.reset()

    def reset(self) -> None:
        """Back to rest: the state zero, no bit friction held from a previous interval."""
        self.x = np.zeros(self.model.nx)
        self.last_friction = None

    def update(self, y: dict, torque: float) -> tuple[np.ndarray, bool]:
        """The prediction model's state from the simulator's noise-free outputs (``y["truth"]``) after the command
        ``torque`` [N·m] was applied over the last interval; returns (state, True)."""
        truth = y["truth"]
        if self.exact:
            values = np.array([truth[n] for n in self.names])
            self.x = np.linalg.lstsq(self.rows, values, rcond=None)[0]
            return self.x.copy(), True
        friction = truth["torque_friction"]
        if self.last_friction is not None:  # the interval just ended: T* held, the truth's friction at its ends
            m = self.model
            self.x = (m.phi @ self.x + m.gamma_torque * torque + m.gamma_start * self.last_friction
                      + m.gamma_end * friction)
        self.last_friction = friction
        return self.x.copy(), True


class ExtendedKalman:
    """Discrete EKF on the prediction model's one-interval map F(x, T*, d) (:meth:`~controllers.prediction.PredictionModel.step`),
    state (x, d).

    sigma_speed [rad/s], sigma_torque [N·m], sigma_current [A], sigma_mwd [rad/s]:
    measurement noise; sigma_bit, sigma_td [N·m]: process torques at bit and top drive;
    sigma_disturbance [N·m/√s]: the drift of d.
    """

    def __init__(self, model, *, sigma_speed: float, sigma_torque: float,
                 sigma_current: float, sigma_mwd: float, sigma_bit: float, sigma_td: float,
                 sigma_disturbance: float):
        self.model = model
        self.n = model.nx + 1
        channels = [("omega_td", sigma_speed), ("torque_surface", sigma_torque)]
        if "current" in model.outputs:
            channels.append(("current", sigma_current))
        self.channels = channels
        self.sigma_mwd = sigma_mwd
        dt = model.dt
        q_bit = np.outer(model.b_friction, model.b_friction) * sigma_bit**2 * dt
        q_td = np.outer(model.b_torque, model.b_torque) * sigma_td**2 * dt
        Q = np.zeros((self.n, self.n))
        Q[:-1, :-1] = q_bit + q_td + 1e-12 * np.eye(model.nx)
        Q[-1, -1] = sigma_disturbance**2 * dt
        self.Q = Q
        self.reset()

    @property
    def disturbance(self) -> float:
        """The estimated constant bit-torque disturbance [N·m]."""
        return float(self.z[-1])

    @property
    def x(self) -> np.ndarray:
        """The estimated state of the prediction model (its own coordinates and units)."""
        return self.z[:-1]

    def reset(self) -> None:
        """Back to rest: the state and the bit-torque disturbance estimate zero, the covariance the process noise Q."""
        self.z = np.zeros(self.n)
        self.P = self.Q.copy()
        self.started = False
        self.last_mwd = None

    def _rows(self, y: dict, torque: float):
        """Measurement rows H, values z, predictions h and variances r for the usable channels."""
        m = self.model
        H, z, h, r = [], [], [], []
        for name, sigma in self.channels:
            row, d = m.outputs[name]
            H.append(row)
            z.append(y[name])
            h.append(float(row @ self.x) + d * torque)
            r.append(sigma**2)
        mwd, taken = y.get("omega_bit_mwd"), y.get("omega_bit_mwd_time", math.nan)
        if mwd is not None and math.isfinite(taken) and taken != self.last_mwd:  # each sample once, by its time
            row, d = m.outputs["omega_bit"]
            H.append(row)
            z.append(mwd)
            h.append(float(row @ self.x) + d * torque)
            r.append(self.sigma_mwd**2)
            self.last_mwd = taken
        return np.array(H), np.array(z, dtype=float), np.array(h), np.array(r)

    def update(self, y: dict, torque: float) -> tuple[np.ndarray, bool]:
        """One predict–correct step: propagate with the applied torque [N·m] over one NMPC interval, then correct
        with the measurements in ``y`` (SI); returns (state estimate, whether the measurements were finite)."""
        if self.started:
            x_next, jac, jac_d = self.model.step(self.x, torque, self.disturbance)
            J = np.eye(self.n)
            J[:-1, :-1], J[:-1, -1] = jac, jac_d
            self.z = np.concatenate([x_next, [self.disturbance]])
            self.P = J @ self.P @ J.T + self.Q
        self.started = True
        H, z, h, r = self._rows(y, torque)
        if not np.all(np.isfinite(z)):
            return self.x.copy(), False
        H = np.hstack([H, np.zeros((H.shape[0], 1))])
        S = H @ self.P @ H.T + np.diag(r)
        K = np.linalg.solve(S, H @ self.P).T
        self.z = self.z + K @ (z - h)
        I_KH = np.eye(self.n) - K @ H
        self.P = I_KH @ self.P @ I_KH.T + K @ np.diag(r) @ K.T  # Joseph form: stays symmetric positive
        return self.x.copy(), bool(np.all(np.isfinite(self.z)) and math.isfinite(float(np.trace(self.P))))
