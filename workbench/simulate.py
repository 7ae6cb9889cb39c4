"""The sampled-data simulator: exact linear part, exact Karnopp bit, ZOH command.

Time is owned here. The plant advances in steps of ``dt`` through the compiled
kernel (:mod:`workbench.kernel`); a controller with a sample period runs at
that period and its command is held in between; a constant command (the
open-loop drive) runs the whole duration in one call.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from functools import lru_cache

import numpy as np

from plants.friction import STRIBECK_SPEED
from plants.validation import ConfigError, require_memory, require_positive
from workbench import kernel
from workbench.drive import Drive, DriveLimits
from workbench.errors import SimulationError
from workbench.measurements import MeasurementSpec, Measurements
from workbench.modal import ModalPair, modal_pair, phi_coefficients
from workbench.result import SimResult

__all__ = ["simulate", "SimulationError", "Discretization", "discretize", "max_time_step"]

#: Ratio of the bit's local period to the largest step that still resolves it.
STEPS_PER_LOCAL_PERIOD = 20.0
#: Largest allowed |∂ω_b(h)/∂T_f(h)|·|dT_c/dω| (the implicit end-friction solve must contract).
MAX_FRICTION_COUPLING = 0.5

_MAX_EVENTS = 200_000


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
    phi_coefficients(lam, dt, b, e, *out)
    return tuple(out)


@lru_cache(maxsize=16)
def _modal(plant) -> tuple[ModalPair, tuple[str, ...], float]:
    """The plant's slip/stick modal forms, output names and the bit's local frequency [rad/s]."""
    sys = plant.linear_part()
    names = tuple(sys.output_labels)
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
    """The plant's modal discretisation for step ``dt`` (cached per plant and step)."""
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


def simulate(
    plant,
    scenario,
    controller=None,
    *,
    dt: float = 1e-3,
    record_interval: float = 0.01,
    duration: float | None = None,
    record_states: bool = False,
    initial_state: np.ndarray | None = None,
    drive_limits: DriveLimits | None = None,
    measurement: MeasurementSpec | None = None,
    reference=None,
) -> SimResult:
    """Simulate ``plant`` from rest with the bit stuck, under ``scenario``.

    ``controller`` defaults to the paper's open-loop drive. ``dt`` is the
    plant step [s], ``record_interval`` [s] a multiple of it, ``duration`` [s]
    defaults to the scenario's. With ``record_states`` the full state of the
    linear part is kept too (``result.states``, one row per sample; costly for large N).
    ``initial_state`` (in the linear part's state coordinates, with the bit
    slipping: |ω_b| > D_v) replaces the start from rest with the bit stuck.

    A controller with ``commands_torque`` runs at its ``dt`` through the drive
    (:mod:`workbench.drive`; its torque limit is the controller's, the other
    limits ``drive_limits``; the drive's current loop runs every
    ``controller.drive_dt`` if the controller has one, else every ``dt``) and sees the rig's measurements (``measurement``:
    noise, MWD bit speed; with ``reads_truth`` also ``y["truth"]``, the
    noise-free outputs and ``torque_friction``); its command is held between samples. ``reference``
    (a function of time [s] → rad/s) replaces the scenario's constant ω_D as the
    controller's speed reference.
    """
    from controllers.open_loop import OpenLoop
    from workbench.linear import with_reference_speed

    scenario = with_reference_speed(plant, scenario)
    require_positive("dt", dt)
    require_positive("record_interval", record_interval)
    duration = scenario.duration if duration is None else require_positive("duration", duration)
    bound = max_time_step(plant, scenario.wob, dt)
    if dt > bound:
        raise ConfigError(
            f"dt = {dt!r} s: too large for the exact bit treatment of plant {plant.name!r} at "
            f"wob = {scenario.wob:g} N; expected dt <= {bound:.3g} s"
        )
    rec_every = round(record_interval / dt)
    if rec_every < 1 or abs(rec_every * dt - record_interval) > 1e-9 * record_interval:
        raise ConfigError(f"record_interval = {record_interval!r}: expected a whole multiple of dt = {dt!r} s")
    controller = controller or OpenLoop.from_plant(plant, scenario)
    ctrl_every, drive_every = None, 1
    if controller.dt is not None:
        # A controller may run its drive (the current loop) faster than itself: every drive_dt [s].
        drive_dt = getattr(controller, "drive_dt", None) or controller.dt
        ctrl_every = round(drive_dt / dt)
        if ctrl_every < 1 or abs(ctrl_every * dt - drive_dt) > 1e-9 * drive_dt:
            name = "controller.dt" if drive_dt == controller.dt else "controller.drive_dt"
            raise ConfigError(
                f"{name} = {drive_dt!r}: expected a positive whole multiple of the simulation step dt = {dt!r} s"
            )
        drive_every = round(controller.dt / drive_dt)
        if abs(drive_every * drive_dt - controller.dt) > 1e-9 * controller.dt or drive_every < 1:
            raise ConfigError(f"controller.dt = {controller.dt!r}: expected a whole multiple of "
                              f"controller.drive_dt = {drive_dt!r} s")
    disc = discretize(plant, dt)
    n_steps = round(duration / dt)
    n_records = n_steps // rec_every + 1
    columns = len(disc.output_names) + 3 + (disc.pair.slip.V.shape[0] if record_states else 0)
    require_memory(f"duration = {duration:g} s recorded every {rec_every * dt:g} s ({n_records} samples)",
                   16.0 * n_records * columns)  # the records and their copy into the result
    loop = None
    if getattr(controller, "commands_torque", False):
        limits = replace(drive_limits or DriveLimits(), torque_limit=controller.torque_limit)
        loop = (Drive(plant, ctrl_every * dt, limits), Measurements(measurement or MeasurementSpec(), controller.dt))
    return _run(plant, scenario, controller, disc, n_steps, rec_every, n_records, ctrl_every, drive_every,
                record_states, initial_state, loop, reference or (lambda t: scenario.omega_d))


class _Log:
    """The controller's ``info`` at each sample: numbers (and flags) as arrays, text as lists."""

    def __init__(self):
        self.t: list[float] = []
        self.entries: dict[str, list] = {}

    def add(self, t: float, info: dict) -> None:
        n = len(self.t)
        self.t.append(t)
        for key, value in info.items():
            column = self.entries.setdefault(key, [None] * n)
            column.append(value)
        for column in self.entries.values():
            if len(column) < n + 1:
                column.append(None)

    def arrays(self) -> dict:
        out = {"t": np.array(self.t)}
        for key, column in self.entries.items():
            if all(isinstance(v, (bool, int, float, np.floating, np.integer)) or v is None for v in column):
                out[key] = np.array([np.nan if v is None else float(v) for v in column])
            else:
                out[key] = list(column)
        return out


def _run(plant, scenario, controller, disc, n_steps, rec_every, n_records, ctrl_every, drive_every, record_states,
         initial_state, loop, reference) -> SimResult:
    pair, names, dt = disc.pair, disc.output_names, disc.dt
    slip, stick = pair.slip, pair.stick
    fr, wob = plant.friction, scenario.wob
    ts = fr.static_torque(plant.bit_radius, wob)
    tc = fr.coulomb_torque(plant.bit_radius, wob)
    bit = names.index("omega_bit")
    qte_s = (pair.te_row @ slip.V) * slip.weight
    qte_k = (pair.te_row @ stick.V) * stick.weight
    cbe = float(pair.bit_speed @ pair.friction_column)
    out_s, out_k, d_out = slip.outputs, stick.outputs, slip.feedthrough
    if record_states:  # the identity as extra output rows
        n = slip.V.shape[0]
        out_s = np.vstack([out_s, slip.V * slip.weight])
        out_k = np.vstack([out_k, stick.V * stick.weight])
        d_out = np.concatenate([d_out, np.zeros(n)])

    zs = np.zeros(slip.lam.shape[0], dtype=complex)
    zk = np.zeros(stick.lam.shape[0], dtype=complex)
    sc = np.array([kernel.STICK, 1.0, 0.0])
    if initial_state is not None:
        x0 = np.asarray(initial_state, dtype=float)
        if x0.shape != (slip.V.shape[0],) or not np.all(np.isfinite(x0)):
            raise ConfigError(f"initial_state: expected {slip.V.shape[0]} finite values, got shape {x0.shape}")
        w0 = float(pair.bit_speed @ x0)
        if abs(w0) <= fr.velocity_threshold:
            raise ConfigError(f"initial_state: omega_bit = {w0!r}; expected a slipping bit, |omega_bit| > D_v")
        sigma = 1.0 if w0 > 0 else -1.0
        zs[:] = slip.W @ x0
        sc[:] = (kernel.SLIP, sigma, sigma * float(fr.sliding_torque(w0, plant.bit_radius, wob)))
    Y = np.zeros((n_records, len(d_out)))
    F = np.zeros(n_records)
    S = np.zeros(n_records)
    events = np.empty((_MAX_EVENTS, 2))  # rows below n_events only: not zeroed (3.2 MB per call)
    n_events = np.zeros(1, dtype=np.int64)
    limits = np.array(kernel.LIMITS, dtype=np.int64)
    diag = np.zeros(len(kernel.DIAGNOSTICS), dtype=np.int64)
    rec_pos = np.ones(1, dtype=np.int64)
    rec_state = np.zeros(1, dtype=np.int64)
    y_now = np.zeros(len(d_out))

    controller.reset()
    if loop is not None:
        drive, measure = loop
        drive.reset()
        measure.reset()
    t = 0.0
    y = dict(zip(names, y_now))
    if initial_state is not None:
        y = dict(zip(names, np.real(out_s @ zs)[: len(names)]))
    y["torque_friction"] = 0.0
    first = True
    chunk = n_steps if ctrl_every is None else ctrl_every
    done = 0
    k = 0
    tick = 0
    truth = getattr(controller, "reads_truth", False)
    log = _Log()
    while done < n_steps:
        if tick % drive_every == 0:
            seen = y if loop is None else measure(k, y)
            if truth:
                seen = {**seen, "truth": y}
            command, info = controller.step(t, seen, reference(t))
            if not math.isfinite(command):
                raise SimulationError(
                    f"controller {controller.name!r} returned a non-finite command {command!r} at t = {t:.6g} s")
            log.add(t, info)
            k += 1
            u = command if loop is None else drive.input(drive.torque(command), seen)
        else:  # a drive tick between controller samples: the current loop reads its own sensors
            u = drive.input(drive.torque(command), y)
        tick += 1
        if first:  # the t = 0 sample sees the command just applied (feedthrough)
            if initial_state is None:
                Y[0] = d_out * u
                Y[0, bit] = 0.0
                S[0] = 1.0
            else:
                Y[0] = np.real(out_s @ zs) + d_out * u
                F[0] = sc[2]
            first = False
        steps = min(chunk, n_steps - done)
        status, t_status = kernel.advance(
            steps, dt, t, float(u), zs, zk, sc,
            slip.lam, slip.b, slip.e, *disc.slip_coeffs, disc.s2, slip.outputs[bit], qte_s,
            slip.V, slip.weight, slip.W, out_s,
            stick.lam, stick.b, disc.stick_coeffs[0], disc.stick_coeffs[1], qte_k,
            stick.V, stick.weight, stick.W, out_k,
            d_out, bit, pair.bit_speed, pair.friction_column, cbe, pair.te_command,
            ts, tc, fr.stribeck_decay / STRIBECK_SPEED, fr.velocity_threshold,
            rec_every, rec_state, Y, F, S, rec_pos, events, n_events, y_now, limits, diag,
        )
        if status == kernel.STATUS_NONFINITE:
            raise SimulationError(
                f"the state of plant {plant.name!r} became non-finite at t = {t_status:.6g} s"
            )
        if status == kernel.STATUS_EVENTS:
            raise SimulationError(f"more than {_MAX_EVENTS} stick/slip events by t = {t_status:.6g} s")
        if status == kernel.STATUS_SUBSTEPS:
            stuck = sc[0] == kernel.STICK
            speed = 0.0 if stuck else float(np.real(slip.outputs[bit] @ zs))
            raise SimulationError(
                f"more than {kernel.LIMITS[0]} stick/slip transitions inside the step at t = {t_status:.9g} s "
                f"(bit {'stuck' if stuck else 'slipping'}, omega_bit = {speed:.6g} rad/s, friction {sc[2]:.6g} N·m, "
                f"command {u:.6g}); the step could not be completed: lower dt")
        done += steps
        t = done * dt
        y = dict(zip(names, y_now))
        y["torque_friction"] = float(sc[2])

    t_axis = np.arange(n_records) * rec_every * dt
    signals = {name: Y[:, j].copy() for j, name in enumerate(names)}
    signals["torque_friction"] = F
    signals["wob"] = np.full(n_records, wob)
    signals["stuck"] = S
    config = {
        "plant": plant.config(),
        "scenario": scenario.config(),
        "controller": controller.config(),
        "simulation": {"dt": dt, "record_interval": rec_every * dt, "duration": n_steps * dt},
    }
    if loop is not None:
        config["drive"] = asdict(loop[0].limits)
        config["measurement"] = asdict(loop[1].spec)
    diagnostics = {name: int(v) for name, v in zip(kernel.DIAGNOSTICS, diag)}
    diagnostics["transitions"] = int(n_events[0])
    result = SimResult(t_axis, signals, events[: n_events[0]].copy(), config, scenario.omega_d, log=log.arrays(),
                       diagnostics=diagnostics)
    if record_states:
        result.states = Y[:, len(names):].copy()
    return result
