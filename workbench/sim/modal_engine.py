"""The modal-exact engine: every plant of the form linear string + Karnopp–Stribeck friction at the bit.

The 2-DOF and N-DOF chains, plant files and reduced models all have a linear part
ẋ = A·x + B_u·u + B_f·T_f with one nonlinearity, the bit's friction. The linear part is
diagonalised once per plant (slip and stick forms, :mod:`workbench.sim.modal`) and stepped
exactly by the compiled kernel (:mod:`workbench.sim.kernel`), the bit's transitions located
inside the step. This module builds the kernel's grouped arguments and buffers and turns its
status codes into errors.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from plants.friction import STRIBECK_SPEED
from plants.plant import spring_torque_rows
from plants.stations import lumped_stations
from plants.validation import ConfigError
from workbench.errors import SimulationError
from workbench.sim import kernel
from workbench.sim.compiled_loop import LoopProgram
from workbench.sim.modal import ModalPair, modal_pair
from workbench.sim.result import EngineRecord

__all__ = ["ModalEngine", "Discretization", "discretize", "max_time_step", "MAX_EVENTS", "SlowSetUpWarning",
           "SLOW_SETUP_STATES", "MEASURED_SETUP_TIME", "expected_setup_time"]

#: Ratio of the bit's local period to the largest step that still resolves it.
STEPS_PER_LOCAL_PERIOD = 20.0
#: Largest allowed |∂ω_b(h)/∂T_f(h)|·|dT_c/dω| (the implicit end-friction solve must contract).
MAX_FRICTION_COUPLING = 0.5
#: Stick/slip events a run may log (a run with more stops with a SimulationError).
MAX_EVENTS = 200_000
#: A linear part of at least this many states announces its diagonalisation (:class:`SlowSetUpWarning`).
SLOW_SETUP_STATES = 2000
#: (states, seconds) to build the slip and stick modal forms of the paper's chain (N = states/2) on a 2-core
#: AMD EPYC, measured 2026-12-24 (``bench/bench_simulate.py``'s set-up column and a 3000-state build).
MEASURED_SETUP_TIME = ((400, 0.65), (1000, 3.5), (2000, 14.2), (3000, 39.6))


class SlowSetUpWarning(UserWarning):
    """A linear part so large that diagonalising it (once per plant and process) takes a noticeable time."""


def expected_setup_time(n_states: int) -> float:
    """The time [s] to build the modal forms of an ``n_states`` linear part on the machine of
    :data:`MEASURED_SETUP_TIME`: interpolated log-log in it, beyond it grown as n³ (the eigendecompositions')."""
    points = MEASURED_SETUP_TIME
    if n_states <= points[0][0]:
        return points[0][1] * (n_states / points[0][0]) ** 3
    for (n0, t0), (n1, t1) in zip(points, points[1:]):
        if n_states <= n1:
            return t0 * (t1 / t0) ** (math.log(n_states / n0) / math.log(n1 / n0))
    return points[-1][1] * (n_states / points[-1][0]) ** 3


@dataclass(frozen=True)
class Discretization:
    """A linear part diagonalised for one step ``dt`` [s], with its step coefficients."""

    pair: ModalPair
    dt: float
    output_names: tuple[str, ...]
    slip_coeffs: tuple[np.ndarray, ...]
    stick_coeffs: tuple[np.ndarray, ...]
    s2: float
    local_frequency: float


def _coefficients(lam, b, e, dt):
    out = [np.empty(lam.shape[0], dtype=complex) for _ in range(4)]
    kernel.phi_coefficients(lam, dt, b, e, *out)
    return tuple(out)


@lru_cache(maxsize=16)
def _modal(plant) -> tuple[ModalPair, tuple[str, ...], float]:
    """The plant's slip/stick modal forms, output names and the bit's local frequency [rad/s]."""
    sys = plant.linear_part()
    names = tuple(sys.output_labels)
    if sys.nstates >= SLOW_SETUP_STATES:
        warnings.warn(f"{plant.name!r} has {sys.nstates} states: diagonalising them for the exact modal step takes "
                      f"about {expected_setup_time(sys.nstates):.2g} s on 2 cores (once per plant and process; "
                      "the time grows as the cube of the states)", SlowSetUpWarning, stacklevel=2)
    pair = modal_pair(sys.A, sys.B, sys.C, sys.D, names.index("omega_bit"))
    cb, bf = pair.bit_speed, pair.friction_column
    # Local frequency of the bit on the string: ω_loc² = |c_b·A²·B_f| / |c_b·B_f| (Markov parameters).
    local = math.sqrt(abs(cb @ sys.A @ sys.A @ bf) / abs(cb @ bf))
    return pair, names, local


@lru_cache(maxsize=32)
def _discretize_cached(plant, dt: float) -> Discretization:
    pair, names, local = _modal(plant)
    slip = _coefficients(pair.slip.lam, pair.slip.b, pair.slip.e, dt)
    stick = _coefficients(pair.stick.lam, pair.stick.b, pair.stick.e, dt)
    qb = pair.slip.outputs[names.index("omega_bit")]
    s2 = float(np.real(qb @ slip[3]))
    return Discretization(pair, dt, names, slip, stick, s2, local)


def discretize(plant, dt: float) -> Discretization:
    """The plant's modal discretisation for the step ``dt`` [s] (cached per plant and step)."""
    return _discretize_cached(plant, float(dt))


def max_time_step(plant, wob: float, dt: float = 1e-3) -> float:
    """Largest simulation step [s] the exact bit treatment admits at weight on bit ``wob`` [N].

    Two bounds: the step resolves the bit's local oscillation on the string
    (h <= 2π/(20·ω_loc), ω_loc² = |c_b·A²·B_f|/|c_b·B_f|), and the implicit
    end-of-step friction is a contraction (|∂ω_b(h)/∂T_f(h)|·(T_s − R_b·W·μ_c)·γ_b
    <= 0.5). The sensitivity ∂ω_b/∂T_f ≈ −h/(2·J_b) is proportional to h; it is
    evaluated at step ``dt`` and scaled.
    """
    disc = discretize(plant, dt)
    fr = plant.friction
    slope = (fr.static_torque(plant.bit_radius, wob) - fr.coulomb_torque(plant.bit_radius, wob)) * fr.stribeck_decay / STRIBECK_SPEED
    h_local = 2.0 * math.pi / (STEPS_PER_LOCAL_PERIOD * disc.local_frequency) if disc.local_frequency > 0 else math.inf
    h_contract = MAX_FRICTION_COUPLING * dt / (abs(disc.s2) * slope) if slope > 0 else math.inf
    return min(h_local, h_contract)


def _transposed_parts(rows: np.ndarray) -> np.ndarray:
    """Complex output rows (outputs × modes) as the kernel reads them: (Re, Im) of their transpose."""
    return np.ascontiguousarray(np.stack([rows.real.T, rows.imag.T]))


class ModalEngine:
    """The modal-exact engine for ``plant`` at the scenario's weight on bit, step ``dt`` [s]
    (:class:`workbench.sim.engine.Engine`); it runs linear controllers' closed loops compiled, and records
    the torque at the plant's stations (:func:`plants.stations.lumped_stations`) as extra output rows."""

    compiles_loops = True

    def __init__(self, plant, scenario, dt: float):
        wob = scenario.wob
        bound = max_time_step(plant, wob, dt)
        if dt > bound:
            raise ConfigError(
                f"dt = {dt!r} s: too large for the exact bit treatment of plant {plant.name!r} at "
                f"wob = {wob:g} N; expected dt <= {bound:.3g} s"
            )
        self.plant, self.dt = plant, dt
        self.disc = disc = discretize(plant, dt)
        self.output_names = disc.output_names
        self.n_states = disc.pair.slip.V.shape[0]
        fr = plant.friction
        # floats whatever number type the configuration holds (a TOML 3 is an int), so the kernel compiles once
        self.friction = tuple(float(v) for v in (fr.static_torque(plant.bit_radius, wob),
                                                 fr.coulomb_torque(plant.bit_radius, wob),
                                                 fr.stribeck_decay / STRIBECK_SPEED, fr.velocity_threshold))
        self._sliding = lambda w: float(fr.sliding_torque(w, plant.bit_radius, wob))
        self.stations = lumped_stations(plant)
        self.numerics = {}  # the linear part stepped exactly, the bit's transitions located inside the step

    def start(self, n_records: int, rec_every: int, record_states: bool,
              initial_state: np.ndarray | None) -> dict[str, float]:
        """See :meth:`workbench.sim.engine.Engine.start`."""
        disc, names = self.disc, self.output_names
        pair = disc.pair
        slip, stick = pair.slip, pair.stick
        bit = names.index("omega_bit")
        out_s, out_k, d_out = slip.outputs, stick.outputs, slip.feedthrough
        if self.stations is not None:  # the stations' spring torques as extra output rows
            rows, command = spring_torque_rows(self.plant, self.stations.index)
            out_s = np.vstack([out_s, (rows @ slip.V) * slip.weight])
            out_k = np.vstack([out_k, (rows @ stick.V) * stick.weight])
            d_out = np.concatenate([d_out, command])
        if record_states:  # the identity as extra output rows
            n = slip.V.shape[0]
            out_s = np.vstack([out_s, slip.V * slip.weight])
            out_k = np.vstack([out_k, stick.V * stick.weight])
            d_out = np.concatenate([d_out, np.zeros(n)])
        self.record_states = record_states
        zs = np.zeros(slip.lam.shape[0], dtype=complex)
        zk = np.zeros(stick.lam.shape[0], dtype=complex)
        sc = np.array([kernel.STICK, 1.0, 0.0, 0.0, 0.0])
        if initial_state is not None:
            x0 = np.asarray(initial_state, dtype=float)
            if x0.shape != (self.n_states,) or not np.all(np.isfinite(x0)):
                raise ConfigError(f"initial_state: expected {self.n_states} finite values, got shape {x0.shape}")
            w0 = float(pair.bit_speed @ x0)
            if abs(w0) <= self.friction[3]:
                raise ConfigError(f"initial_state: omega_bit = {w0!r}; expected a slipping bit, |omega_bit| > D_v")
            sigma = 1.0 if w0 > 0 else -1.0
            zs[:] = slip.W @ x0
            sc[:3] = (kernel.SLIP, sigma, sigma * self._sliding(w0))
        self.Y = np.zeros((n_records, len(d_out)))
        self.F = np.zeros(n_records)
        self.S = np.zeros(n_records)
        self.events = np.empty((MAX_EVENTS, 2))  # rows below n_events only: not zeroed (3.2 MB per call)
        self.n_events = np.zeros(1, dtype=np.int64)
        self.limits = np.array(kernel.LIMITS, dtype=np.int64)
        self.diag = np.zeros(len(kernel.DIAGNOSTICS), dtype=np.int64)
        self.y_now = np.zeros(len(d_out))
        self.state = (zs, zk, sc)
        qte_s = (pair.te_row @ slip.V) * slip.weight
        qte_k = (pair.te_row @ stick.V) * stick.weight
        self.slip = (slip.lam, slip.b, slip.e, *disc.slip_coeffs, slip.outputs[bit], qte_s,
                     slip.V, slip.weight, slip.W, _transposed_parts(out_s))
        self.stick = (stick.lam, stick.b, disc.stick_coeffs[0], disc.stick_coeffs[1], qte_k,
                      stick.V, stick.weight, stick.W, _transposed_parts(out_k))
        self.bit = (d_out, bit, pair.bit_speed, pair.friction_column, float(pair.bit_speed @ pair.friction_column),
                    pair.te_command)
        self.rec = (rec_every, np.zeros(1, dtype=np.int64), self.Y, self.F, self.S, np.ones(1, dtype=np.int64),
                    self.y_now)
        self.log = (self.events, self.n_events)
        if initial_state is not None:
            self.y_now[:] = np.real(out_s @ zs)
        y = dict(zip(names, self.y_now))
        y["torque_friction"] = 0.0
        return y

    def record_start(self, u: float) -> None:
        """See :meth:`workbench.sim.engine.Engine.record_start`."""
        kernel.record_start(float(u), self.state, self.slip, self.stick, self.bit, self.rec)

    def advance(self, n_steps: int, t0: float, u: float) -> dict[str, float]:
        """See :meth:`workbench.sim.engine.Engine.advance` (here: the compiled kernel's exact modal steps)."""
        status, t_status = kernel.advance(n_steps, self.dt, t0, float(u), self.state, self.slip, self.stick, self.bit,
                                          self.friction, self.rec, self.log, self.limits, self.diag)
        self._check(status, t_status, u)
        y = dict(zip(self.output_names, self.y_now))
        y["torque_friction"] = float(self.state[2][2])
        return y

    def run_compiled(self, n_steps: int, ctrl_every: int, program: LoopProgram) -> None:
        """See :meth:`workbench.sim.engine.Engine.run_compiled`."""
        status, t_status, u = kernel.advance_in(n_steps, self.dt, 0.0, 0.0, self.state, self.slip, self.stick, self.bit,
                                                self.friction, self.rec, self.log, self.limits, self.diag,
                                                program.args(ctrl_every))
        if status == kernel.STATUS_COMMAND:
            raise SimulationError(f"the compiled controller returned a non-finite command at t = {t_status:.6g} s")
        self._check(status, t_status, u)

    def _check(self, status: int, t_status: float, u: float) -> None:
        """Raise the error a kernel status means."""
        zs, _, sc = self.state
        if status == kernel.STATUS_NONFINITE:
            raise SimulationError(f"the state of plant {self.plant.name!r} became non-finite at t = {t_status:.6g} s")
        if status == kernel.STATUS_EVENTS:
            raise SimulationError(f"more than {MAX_EVENTS} stick/slip events by t = {t_status:.6g} s")
        if status == kernel.STATUS_SUBSTEPS:
            stuck = sc[0] == kernel.STICK
            speed = 0.0 if stuck else float(np.real(self.slip[7] @ zs))
            raise SimulationError(
                f"more than {kernel.LIMITS[0]} stick/slip transitions inside the step at t = {t_status:.9g} s "
                f"(bit {'stuck' if stuck else 'slipping'}, omega_bit = {speed:.6g} rad/s, friction {sc[2]:.6g} N·m, "
                f"command {u:.6g}); the step could not be completed: lower dt")

    def finish(self) -> EngineRecord:
        """See :meth:`workbench.sim.engine.Engine.finish`."""
        names = self.output_names
        diagnostics = {name: int(v) for name, v in zip(kernel.DIAGNOSTICS, self.diag)}
        diagnostics["transitions"] = int(self.n_events[0])
        after = len(names) + (0 if self.stations is None else len(self.stations))
        torque = None if self.stations is None else self.Y[:, len(names):after].copy()
        states, labels = None, ()
        if self.record_states:
            states = self.Y[:, after:].copy()
            labels = tuple(self.plant.linear_part().state_labels)
        return EngineRecord({name: self.Y[:, j].copy() for j, name in enumerate(names)}, self.F, self.S,
                            self.events[: self.n_events[0]].copy(), diagnostics, states, labels, torque)
