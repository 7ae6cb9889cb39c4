"""The sampled-data loop: time, controller samples and holds, the drive, measurements, recording.

Time is owned here. The plant advances in steps of ``dt`` through its engine
(:mod:`workbench.sim.engine`; the modal-exact engine for every lumped plant); a controller with a
sample period runs at that period and its command is held in between; a constant command (the
open-loop drive) runs the whole duration in one call. A torque-commanding controller's command goes
through the drive (:class:`plants.drive.Drive`), and it sees the rig's measurements
(:mod:`workbench.sim.measurements`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, replace

import numpy as np

from controllers.base import Controller
from controllers.interrupts import noted_during
from controllers.linear import LinearController
from controllers.open_loop import OpenLoop
from plants.drive import LIMIT_FLAGS, Drive, DriveLimits
from plants.validation import ConfigError, require_memory, require_positive, whole_multiple
from workbench.errors import SimulationError, SimulationInterrupted
from workbench.sim.compiled_loop import program_for
from workbench.sim.engine import Engine, engine_for
from workbench.sim.measurements import Measurements, MeasurementSpec
from workbench.sim.result import SimResult
from workbench.sim.scenarios import RECORD_INTERVAL, SIMULATION_STEP, setpoint, with_reference_speed

__all__ = ["simulate", "SimulationError", "LOOPS"]


def simulate(
    plant,
    scenario,
    controller: Controller | None = None,
    *,
    dt: float = SIMULATION_STEP,
    record_interval: float = RECORD_INTERVAL,
    duration: float | None = None,
    record_states: bool = False,
    initial_state: np.ndarray | None = None,
    drive_limits: DriveLimits | None = None,
    measurement: MeasurementSpec | None = None,
    reference=None,
    engine: Engine | None = None,
    loop: str = "auto",
) -> SimResult:
    """Simulate ``plant`` from rest with the bit stuck, under ``scenario``.

    ``controller`` defaults to the paper's open-loop drive. ``dt`` is the
    plant step [s], ``record_interval`` [s] a multiple of it, ``duration`` [s] (a multiple of
    ``record_interval``: the run is recorded to its end) defaults to the scenario's. With ``record_states`` the full state of the
    plant is kept too (``result.states``, one row per sample, labelled ``result.state_labels``;
    costly for large N). ``initial_state`` (in the linear part's state coordinates, with the bit
    slipping: |ω_b| > D_v) replaces the start from rest with the bit stuck.

    A controller with ``commands_torque`` runs at its ``dt`` through the drive
    (:mod:`plants.drive`; its torque limit is the controller's, the other
    limits ``drive_limits``, which must agree with the limits the controller assumes, if it states
    them; the drive's current loop runs every ``controller.drive_dt``) and sees the rig's
    measurements (``measurement``: noise, MWD bit speed; with ``reads_truth`` also ``y["truth"]``, the
    noise-free outputs and ``torque_friction``); its command is held between samples. ``reference``
    (a function of time [s] → rad/s) replaces the scenario's set-point (its constant ω_D, or the filter or
    ramp it names: :func:`workbench.sim.scenarios.setpoint`) as the controller's speed reference. ``engine`` (an :class:`~workbench.sim.engine.Engine` built for this
    plant, scenario and ``dt``) replaces the engine the plant names.

    ``loop``: ``auto`` runs a linear controller (:class:`controllers.linear.LinearController`) inside the
    engine's compiled step when the engine can (:mod:`workbench.sim.compiled_loop`; the same results as the
    Python loop), any other controller in the Python loop; ``compiled`` insists on the former, ``python``
    on the latter. The loop that ran is ``result.config["simulation"]["loop"]`` (``compiled``, ``python``, or
    ``constant`` for a constant command); what the engine's discretisation chose is
    ``result.config["simulation"]["numerics"]`` (:attr:`workbench.sim.engine.Engine.numerics`).

    Ctrl-C (KeyboardInterrupt) in the Python loop raises :class:`~workbench.errors.SimulationInterrupted`
    holding the run as far as it got, the records up to the last whole sample (``config["simulation"]``:
    ``duration`` reached and ``interrupted_of``, the duration asked for); before the first sample it stays a
    plain KeyboardInterrupt. The compiled loop does not look at signals and runs whole: a Ctrl-C during it
    raises :class:`~workbench.errors.SimulationInterrupted` holding the whole run (``duration`` reached =
    ``interrupted_of``) once it has ended.
    """
    if loop not in LOOPS:
        raise ConfigError(f"loop = {loop!r}: expected one of {', '.join(LOOPS)}")
    scenario = with_reference_speed(plant, scenario)
    controller = controller or OpenLoop.from_plant(plant, scenario)
    if not controller.commands_torque:  # (before the engine is built: a large chain's takes long)
        _constant_command_check(controller, scenario, drive_limits=drive_limits, measurement=measurement,
                                reference=reference)
    if measurement is not None:
        measurement.check_plant(plant)
    reference = reference or setpoint(scenario)
    require_positive("dt", dt)
    require_positive("record_interval", record_interval)
    duration = scenario.duration if duration is None else require_positive("duration", duration)
    engine = engine or engine_for(plant, scenario, dt)
    rec_every = whole_multiple(record_interval, dt)
    if not rec_every:
        raise ConfigError(f"record_interval = {record_interval!r}: expected a whole multiple of dt = {dt!r} s")
    ctrl_every, drive_every = None, 1
    if controller.dt is not None:
        # A controller may run its drive (the current loop) faster than itself: every drive_dt [s].
        drive_dt = controller.drive_dt
        ctrl_every = whole_multiple(drive_dt, dt)
        if not ctrl_every:
            name = "controller.dt" if drive_dt == controller.dt else "controller.drive_dt"
            raise ConfigError(
                f"{name} = {drive_dt!r}: expected a positive whole multiple of the simulation step dt = {dt!r} s"
            )
        drive_every = whole_multiple(controller.dt, drive_dt)
        if not drive_every:
            raise ConfigError(f"controller.dt = {controller.dt!r}: expected a whole multiple of "
                              f"controller.drive_dt = {drive_dt!r} s")
    interval = rec_every * dt
    n_intervals = whole_multiple(duration, interval)
    if not n_intervals:
        raise ConfigError(f"duration = {duration!r}: expected a whole multiple of the record interval {interval:g} s "
                          "(the run is recorded to its end; a remainder would be simulated and not recorded)")
    n_steps = n_intervals * rec_every
    n_records = n_intervals + 1
    stations = 0 if engine.stations is None else len(engine.stations)
    columns = len(engine.output_names) + 3 + stations + (engine.n_states if record_states else 0)
    require_memory(f"duration = {duration:g} s recorded every {rec_every * dt:g} s ({n_records} samples)",
                   16.0 * n_records * columns)  # the records and their copy into the result
    rig = None
    if controller.commands_torque:
        limits = replace(drive_limits or DriveLimits(), torque_limit=controller.torque_limit)
        _check_assumed_drive(controller, limits)
        rig = (Drive(plant, ctrl_every * dt, limits), Measurements(measurement or MeasurementSpec(), controller.dt))
    kind = _loop_kind(loop, controller, engine, rig)
    if kind == "compiled":
        *run, stopped = _run_compiled(engine, controller, rig, n_steps, ctrl_every, rec_every, n_records,
                                      record_states, initial_state, reference, scenario.omega_d)
        result = _result(plant, scenario, controller, engine, rig, n_steps, rec_every, n_records, kind, *run)
        if stopped:  # Ctrl-C during the compiled loop, which ran whole: the whole run is kept, then the stop
            result.config["simulation"]["interrupted_of"] = n_steps * dt
            raise SimulationInterrupted(result)
        return result
    *run, done = _run(engine, controller, n_steps, rec_every, n_records, ctrl_every, drive_every, record_states,
                      initial_state, rig, reference or (lambda t: scenario.omega_d))
    if done is None:
        return _result(plant, scenario, controller, engine, rig, n_steps, rec_every, n_records, kind, *run)
    if done == 0:
        raise KeyboardInterrupt  # nothing simulated to keep
    kept = done // rec_every + 1
    partial = _result(plant, scenario, controller, engine, rig, done, rec_every, kept, kind,
                      *_until(done * dt, kept, *run))
    partial.config["simulation"]["interrupted_of"] = n_steps * dt
    raise SimulationInterrupted(partial)


def _constant_command_check(controller, scenario, **given) -> None:
    """Refuse what a constant command (the open loop) would not use: the drive's limits, measurements, a
    reference, or a scenario's set-point filter or ramp."""
    name = controller.config()["name"]
    for key, value in given.items():
        if value is not None:
            raise ConfigError(f"{key}: the {name} controller's constant command runs without the drive, measurements "
                              "or a reference; expected a controller that commands torque")
    for key, value in (("setpoint_filter", scenario.setpoint_filter), ("setpoint_ramp", scenario.setpoint_ramp)):
        if value > 0.0:
            raise ConfigError(f"{key} = {value!r}: the {name} controller's command is constant, with no set-point to "
                              f"shape; expected a controller that commands torque, or {key} = 0")


def _until(t_end: float, n_records: int, record, log: dict, limits: dict) -> tuple:
    """An interrupted run's record, controller log and limit record cut to its first ``n_records`` records
    and the samples and events at or before ``t_end`` [s]."""
    cut = {"outputs": {name: values[:n_records] for name, values in record.outputs.items()},
           "torque_friction": record.torque_friction[:n_records], "stuck": record.stuck[:n_records],
           "events": record.events[record.events[:, 0] <= t_end]}
    if record.states is not None:
        cut["states"] = record.states[:n_records]
    if record.station_torque is not None:
        cut["station_torque"] = record.station_torque[:n_records]

    def samples(table: dict) -> dict:
        keep = np.flatnonzero(np.asarray(table["t"]) <= t_end + 1e-12)
        return {key: (values[keep] if isinstance(values, np.ndarray) else [values[i] for i in keep])
                for key, values in table.items()}

    return replace(record, **cut), samples(log), samples(limits) if limits else limits


#: The ``loop`` choices of :func:`simulate`.
LOOPS = ("auto", "compiled", "python")


def _loop_kind(asked: str, controller, engine, rig) -> str:
    """Which loop runs: ``constant``, ``compiled`` or ``python`` (``asked``: one of :data:`LOOPS`)."""
    if controller.dt is None:
        return "constant"
    why_not = None
    if type(controller) is not LinearController:  # a subclass may step otherwise than linear_step
        why_not = f"controller {controller.name!r} has no compiled form (only linear controllers do)"
    elif not engine.compiles_loops:
        why_not = f"the plant's engine ({type(engine).__name__}) runs no compiled loops"
    elif rig is None:
        why_not = "the controller does not command torque through the drive"
    if asked == "compiled" and why_not:
        raise ConfigError(f"loop = 'compiled': {why_not}; expected loop = 'auto' or 'python'")
    return "python" if asked == "python" or why_not else "compiled"


def _check_assumed_drive(controller, limits: DriveLimits) -> None:
    """A controller that predicts the drive (the NMPC) must predict the one it runs on."""
    assumed = controller.assumed_drive
    if assumed is None:
        return
    simulated = asdict(limits)
    for key, ours in asdict(assumed).items():
        theirs = simulated[key]
        if ours != theirs:
            raise ConfigError(f"controller.{key} = {ours!r}: the controller assumes a drive other than the "
                              f"simulated one (drive.{key} = {theirs!r}); expected the same value")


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


def _run(engine, controller, n_steps, rec_every, n_records, ctrl_every, drive_every, record_states, initial_state,
         rig, reference) -> tuple:
    """The Python loop: (the engine's record, the controller's log, the drive's limit record or {}, None), or
    after Ctrl-C (KeyboardInterrupt) the same with the whole steps done instead of None: the records up to
    them are complete."""
    stopped = None
    dt = engine.dt
    y = engine.start(n_records, rec_every, record_states, initial_state)
    controller.reset()
    if rig is not None:
        drive, measure = rig
        drive.reset()
        measure.reset()
    t = 0.0
    first = True
    chunk = n_steps if ctrl_every is None else ctrl_every
    done = 0
    k = 0
    tick = 0
    log = _Log()
    try:
        while done < n_steps:
            if tick % drive_every == 0:
                seen = y if rig is None else measure(k, y)
                if controller.reads_truth:
                    seen = {**seen, "truth": y}
                command, info = controller.step(t, seen, reference(t))
                if not math.isfinite(command):
                    raise SimulationError(
                        f"controller {controller.name!r} returned a non-finite command {command!r} at t = {t:.6g} s")
                log.add(t, info)
                k += 1
                u = command if rig is None else drive.input(drive.torque(command), seen)
            else:  # a drive tick between controller samples: the current loop reads its own sensors
                u = drive.input(drive.torque(command), y)
            tick += 1
            if first:  # the t = 0 sample sees the command just applied (feedthrough)
                engine.record_start(u)
                first = False
            steps = min(chunk, n_steps - done)
            y = engine.advance(steps, t, u)
            done += steps
            t = done * dt
    except KeyboardInterrupt:  # the steps counted in ``done`` are whole: the caller keeps them
        stopped = done
    return engine.finish(), log.arrays(), {} if rig is None else rig[0].limit_record(), stopped


def _run_compiled(engine, controller, rig, n_steps, ctrl_every, rec_every, n_records, record_states, initial_state,
                  reference, omega_d) -> tuple:
    """The compiled loop (:mod:`workbench.sim.compiled_loop`): (the engine's record, the controller's log and
    the drive's limit record, as the Python loop's, and whether a Ctrl-C came during it: the loop runs whole).
    ``reference`` None: the constant ``omega_d`` [rad/s]."""
    drive, measure = rig
    engine.start(n_records, rec_every, record_states, initial_state)
    n_samples = -(-n_steps // ctrl_every)
    times = np.arange(n_samples) * ctrl_every * engine.dt
    speeds = np.full(n_samples, float(omega_d)) if reference is None else np.array([float(reference(t)) for t in times])
    program = program_for(controller, drive, measure, engine.output_names, n_samples, speeds)
    with noted_during() as interrupts:
        engine.run_compiled(n_steps, ctrl_every, program)
    log = {"t": times, "success": np.ones(n_samples), "saturated": program.saturated,
           "integrator": program.integrator}
    limits = {"t": times, **{name: program.limits[:, j] for j, name in enumerate(LIMIT_FLAGS)}}
    return engine.finish(), log, limits, bool(interrupts)


def _result(plant, scenario, controller, engine, rig, n_steps, rec_every, n_records, kind, record, log,
            limits) -> SimResult:
    dt = engine.dt
    t_axis = np.arange(n_records) * rec_every * dt
    signals = dict(record.outputs)
    signals["torque_friction"] = record.torque_friction
    signals["wob"] = np.full(n_records, scenario.wob)
    signals["stuck"] = record.stuck
    config = {
        "plant": plant.config(),
        "scenario": scenario.config(),
        "controller": controller.config(),
        "simulation": {"dt": dt, "record_interval": rec_every * dt, "duration": n_steps * dt, "loop": kind,
                       "numerics": dict(engine.numerics)},
    }
    if rig is not None:
        config["drive"] = asdict(rig[0].limits)
        config["measurement"] = asdict(rig[1].spec)
    stations = {}
    if engine.stations is not None:
        stations = {"depth": engine.stations.depth, "stress_per_torque": engine.stations.stress_per_torque,
                    "torque": record.station_torque}
    return SimResult(t_axis, signals, record.events, config, scenario.omega_d, states=record.states,
                     log=log, diagnostics=record.diagnostics, state_labels=record.state_labels, drive_limits=limits,
                     stations=stations)
