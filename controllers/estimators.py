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
  when present, the MWD bit speed, fused at the sample it was taken (a late
  one arrives after ``mwd_delay``: the filter goes back to that sample's
  prediction, corrects it with the bit speed and that sample's other
  measurements, and runs forward again over the samples since, each corrected
  with its own measurements — the estimate a filter would have had with the
  sample on time). Process noise enters where the model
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
        """Back to rest: the state and the bit-torque disturbance estimate zero, the covariance the process noise Q,
        no sample seen."""
        self.z = np.zeros(self.n)
        self.P = self.Q.copy()
        self.started = False
        self.last_mwd = None
        self.samples = 0
        #: With an MWD channel, the samples since the last MWD sample fused: (index, predicted z, P, the torque,
        #: the channels' values), to fuse a late one at its own sample.
        self.recent: list[tuple] = []

    def new_mwd(self, y: dict) -> tuple[float, int] | None:
        """The MWD bit speed [rad/s] in ``y`` and the index of the sample it was taken at (its time over the
        interval), if it is a sample not fused yet (each once, by its time: a stuck bit's repeated 0.0 too);
        else None."""
        mwd, taken = y.get("omega_bit_mwd"), y.get("omega_bit_mwd_time", math.nan)
        if mwd is None or not math.isfinite(taken) or taken == self.last_mwd:
            return None
        self.last_mwd = taken
        return float(mwd), round(taken / self.model.dt)

    def _predicted(self, z: np.ndarray, P: np.ndarray, torque: float) -> tuple[np.ndarray, np.ndarray]:
        """(z, P) propagated over one interval with the applied ``torque`` [N·m]."""
        x_next, jac, jac_d = self.model.step(z[:-1], torque, float(z[-1]))
        J = np.eye(self.n)
        J[:-1, :-1], J[:-1, -1] = jac, jac_d
        return np.concatenate([x_next, [z[-1]]]), J @ P @ J.T + self.Q

    def _corrected(self, z: np.ndarray, P: np.ndarray, values: list, torque: float,
                   mwd: float | None) -> tuple[np.ndarray, np.ndarray] | None:
        """(z, P) corrected with the channels' measured ``values`` (SI) and, unless None, the MWD bit speed; None
        if a measurement is not finite."""
        m = self.model
        used = [m.outputs[name] for name, _ in self.channels]
        r = [sigma**2 for _, sigma in self.channels]
        values = list(values)
        if mwd is not None:
            used.append(m.outputs["omega_bit"])
            r.append(self.sigma_mwd**2)
            values.append(mwd)
        measured = np.array(values, dtype=float)
        if not np.all(np.isfinite(measured)):
            return None
        predicted = np.array([float(row @ z[:-1]) + d * torque for row, d in used])
        H = np.hstack([np.array([row for row, _ in used]), np.zeros((len(used), 1))])
        S = H @ P @ H.T + np.diag(r)
        K = np.linalg.solve(S, H @ P).T
        I_KH = np.eye(self.n) - K @ H
        return z + K @ (measured - predicted), I_KH @ P @ I_KH.T + K @ np.diag(r) @ K.T  # Joseph form

    def update(self, y: dict, torque: float) -> tuple[np.ndarray, bool]:
        """One predict–correct step: propagate with the applied torque [N·m] over one NMPC interval, then correct
        with the measurements in ``y`` (SI; a late MWD sample at its own sample, the samples since run again);
        returns (state estimate, whether this sample's measurements were finite)."""
        z, P = self._predicted(self.z, self.P, torque) if self.started else (self.z, self.P)
        self.started = True
        k, self.samples = self.samples, self.samples + 1
        values = [y[name] for name, _ in self.channels]
        new = self.new_mwd(y)
        if "omega_bit_mwd" in y:
            self.recent.append((k, z, P, torque, values))
        if new is None or new[1] == k:
            corrected = self._corrected(z, P, values, torque, None if new is None else new[0])
            if new is not None:
                self.recent = []
            ok = corrected is not None
            self.z, self.P = corrected if ok else (z, P)
        else:
            self.z, self.P, ok = self._refiltered(*new)
        return self.x.copy(), ok and bool(np.all(np.isfinite(self.z)) and math.isfinite(float(np.trace(self.P))))

    def _refiltered(self, mwd: float, taken: int) -> tuple[np.ndarray, np.ndarray, bool]:
        """(z, P, whether the newest sample's measurements were finite) at the newest sample kept, with the MWD
        bit speed ``mwd`` [rad/s] fused at sample ``taken`` (among :attr:`recent`); the predictions kept after it
        are replaced by the new ones, those up to it dropped."""
        first = next((i for i, sample in enumerate(self.recent) if sample[0] == taken), None)
        if first is None:
            raise ValueError(f"an MWD sample taken at sample {taken}, outside the samples the filter keeps "
                             f"({self.recent[0][0] if self.recent else 'none'} to {self.samples - 1})")
        _, z, P, torque, values = self.recent[first]
        corrected = self._corrected(z, P, values, torque, mwd)
        for i in range(first + 1, len(self.recent)):
            if corrected is not None:
                z, P = corrected
            k, _, _, torque, values = self.recent[i]
            z, P = self._predicted(z, P, torque)
            self.recent[i] = (k, z, P, torque, values)
            corrected = self._corrected(z, P, values, torque, None)
        del self.recent[:first + 1]
        return (*corrected, True) if corrected is not None else (z, P, False)
