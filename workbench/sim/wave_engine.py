"""The distributed engine: a :class:`plants.distributed.DistributedPlant` by the method of characteristics.

The loop's step ``dt`` is cut into ``substeps`` cell steps, as many as bring the grid nearest the
plant's requested cell count with each section a whole number of cells one wave step long
(:func:`plants.distributed.wave_grid`); the compiled step is :mod:`workbench.sim.wave_kernel`.
Besides the outputs every engine records, this one keeps the energy the run dissipated, by
mechanism (:attr:`DistributedEngine.energy`), and, with ``profile_times``, the speed and torque
at every node at those times (:meth:`DistributedEngine.profiles`); it records the torque at the
plant's stations (:func:`plants.stations.distributed_stations`) with the outputs.
"""

from __future__ import annotations

import warnings

import numpy as np
import scipy.linalg

from plants.distributed import DistributedPlant, WaveGrid, wave_grid
from plants.friction import STRIBECK_SPEED
from plants.stations import distributed_stations
from plants.validation import ConfigError, require_memory
from workbench.errors import SimulationError
from workbench.sim import wave_kernel
from workbench.sim.result import EngineRecord
from workbench.sim.scenarios import Scenario

__all__ = ["DistributedEngine", "CoarseGridWarning", "MAX_EVENTS", "TRAVEL_ROUNDING_WARNING", "grid_for"]

#: Stick/slip events of the bit a run may log.
MAX_EVENTS = 200_000
_KINDS = {"torque": 0, "dc-motor": 1, "speed": 2}


#: A section whose wave travel time the grid rounds by more than this (relative) is warned about: its compliance
#: L/(G·J) = T/Z and its inertia ρ·J·L = Z·T both scale with the travel time T the grid gives it.
TRAVEL_ROUNDING_WARNING = 0.05


class CoarseGridWarning(UserWarning):
    """A section of the string is too short for the grid's cell step: its travel time is rounded by more than
    :data:`TRAVEL_ROUNDING_WARNING`."""


def _warn_coarse_sections(plant: DistributedPlant, grid: WaveGrid) -> None:
    for i, (section, error) in enumerate(zip(plant.sections, grid.travel_errors)):
        if abs(error) > TRAVEL_ROUNDING_WARNING:
            n = int(np.count_nonzero(grid.section_of_segment == i))
            warnings.warn(f"plant {plant.name!r}: section {i + 1} of {len(plant.sections)} ({section.length:g} m) "
                          f"has a wave travel time of {section.travel_time * 1e3:.3g} ms, which the grid makes "
                          f"{n} cell step(s) of {grid.dt * 1e3:.3g} ms ({100 * error:+.3g} % in its compliance and "
                          f"inertia); expected it within {100 * TRAVEL_ROUNDING_WARNING:g} %: merge it into a "
                          "neighbour, or more cells or a shorter dt", CoarseGridWarning, stacklevel=3)


def grid_for(plant: DistributedPlant, dt: float) -> tuple[int, WaveGrid]:
    """The substeps per loop step ``dt`` [s] and the grid at the cell step dt/substeps."""
    travel = sum(s.travel_time for s in plant.sections)
    substeps = max(1, round(dt * plant.cells / travel))
    grid = wave_grid(plant, dt / substeps)
    if grid.n_cells < 2:
        raise ConfigError(f"dt = {dt!r} s: gives {grid.n_cells} cell for plant {plant.name!r}, whose waves cross it "
                          f"in {travel:.3g} s; expected at least 2 cells (more cells or a shorter dt)")
    return substeps, grid


class DistributedEngine:
    """The method-of-characteristics engine for ``plant`` at ``scenario`` (its WOB; the bit on or off
    bottom), loop step ``dt`` [s] (:class:`workbench.sim.engine.Engine`). ``profile_times`` [s]: keep the
    node speeds and torques along the string at those times (each rounded to the nearest cell step).
    ``keep_energy``: sum the energy the friction along the string and its viscous damping dissipate
    (:attr:`energy`; it costs about 40 % of the interior step). Its grid (cells, cell step [s], substeps per loop
    step, and the largest relative difference between a section's wave travel time and its whole number of cell
    steps) is the run's ``config["simulation"]["numerics"]`` (:attr:`workbench.sim.engine.Engine.numerics`)."""

    compiles_loops = True

    def __init__(self, plant: DistributedPlant, scenario: Scenario, dt: float, profile_times=(),
                 keep_energy: bool = False):
        self.plant, self.dt = plant, float(dt)
        self.substeps, self.grid = grid_for(plant, self.dt)
        self.h = self.dt / self.substeps
        _warn_coarse_sections(plant, self.grid)
        self.on_bottom = scenario.on_bottom
        self.numerics = {"cells": self.grid.n_cells, "cell_step": self.h, "substeps": self.substeps,
                         "travel_time_rounding": float(np.max(np.abs(self.grid.travel_errors)))}
        td = plant.top_drive
        self.kind = _KINDS[td.kind]
        names = ["omega_td", "omega_bit", "torque_td", "torque_surface", "torque_bit", "twist"]
        if td.kind == "dc-motor":
            names += ["current", "voltage"]
        self.output_names = tuple(names)
        n = self.grid.n_cells
        self.n_states = 2 * n + 2
        self.td = _top_drive_step(plant, self.grid.impedance[0], self.h)
        wob = scenario.wob
        fr = plant.friction
        radius = plant.bit_radius
        self.friction = np.array([fr.static_torque(radius, wob), fr.coulomb_torque(radius, wob),
                                  fr.stribeck_decay / STRIBECK_SPEED, fr.velocity_threshold])
        z_bit = self.grid.impedance[-1] + plant.bit.damping
        coeff = np.empty(3)
        wave_kernel._bit_coefficients(z_bit / plant.bit.inertia, 1.0 / plant.bit.inertia, self.h, coeff)
        self.bitp = np.array([*coeff, z_bit / plant.bit.inertia, 1.0 / plant.bit.inertia, plant.bit.damping])
        along = plant.string_friction
        self.law = np.array([along.speed_band, along.stribeck_decay])
        self.keep_energy = bool(keep_energy)
        self.stations = distributed_stations(self.grid, plant)
        times = sorted(float(t) for t in profile_times)
        if any(not np.isfinite(t) or t < 0.0 for t in times):
            raise ConfigError(f"profiles = {times!r}: expected times [s] >= 0")
        steps = np.maximum(1, np.round(np.array(times) / self.h)).astype(np.int64)
        if len(np.unique(steps)) < len(steps):
            i = int(np.flatnonzero(np.diff(steps) == 0)[0])
            raise ConfigError(f"profiles = {times!r}: {times[i]:g} and {times[i + 1]:g} s fall on one cell step "
                              f"(at {steps[i] * self.h:g} s; the step is {self.h:.4g} s); expected distinct times")
        self.profile_steps = steps

    def start(self, n_records: int, rec_every: int, record_states: bool,
              initial_state: np.ndarray | None) -> dict[str, float]:
        """See :meth:`workbench.sim.engine.Engine.start`; a state here is (w⁺ per cell, w⁻ per cell, top-drive
        speed, bit speed) [N·m, N·m, rad/s, rad/s] (a dc-motor starts with zero current)."""
        if record_states:
            raise ConfigError("record_states: the distributed engine records no state rows (its state is two "
                              "values per cell); expected record_states = False, or profiles along the string")
        n = self.grid.n_cells
        wp, wm = np.zeros(n), np.zeros(n)
        x = np.zeros(max(1, self.td[0].shape[0]))
        scal = np.zeros(7)
        scal[1] = 1.0 if self.on_bottom else 0.0
        if initial_state is not None:
            x0 = np.asarray(initial_state, dtype=float)
            if x0.shape != (self.n_states,) or not np.all(np.isfinite(x0)):
                raise ConfigError(f"initial_state: expected {self.n_states} finite values (w+ and w- per cell, "
                                  f"top-drive and bit speeds), got shape {x0.shape}")
            if self.on_bottom and abs(x0[-1]) <= self.friction[3]:
                raise ConfigError(f"initial_state: omega_bit = {x0[-1]!r}; expected a slipping bit, |omega_bit| > D_v")
            wp[:], wm[:] = x0[:n], x0[n:2 * n]
            x[0] = x0[2 * n]
            scal[0], scal[1] = x0[-1], 0.0
            scal[4], scal[5] = wp[-1], wm[0]
        om = np.zeros(n + 1)
        self.state = (wp, wm, om, x, scal, np.zeros(len(x)))
        g = self.grid
        z_above = np.concatenate([[0.0], g.impedance])
        z_below = np.concatenate([g.impedance, [0.0]])
        node = (1.0 / (z_above + z_below + g.viscous), 2.0 * z_above, 2.0 * z_below, g.viscous.copy(),
                np.zeros(n + 1), np.zeros(n + 1))
        self.buffers = (g.impedance, g.static, g.kinetic, node)
        self.Y = np.zeros((n_records, len(self.output_names)))
        self.F = np.zeros(n_records)
        self.S = np.zeros(n_records)
        self.T = np.zeros((n_records, len(self.stations)))
        self.rec = (rec_every * self.substeps, self.Y, self.F, self.S, np.ones(1, dtype=np.int64),
                    self.stations.index, self.T)
        self.events = np.empty((MAX_EVENTS, 2))
        self.n_events = np.zeros(1, dtype=np.int64)
        self.diag = np.zeros(len(wave_kernel.DIAGNOSTICS), dtype=np.int64)
        self._energy = np.zeros(len(wave_kernel.ENERGY_TERMS))
        n_prof = len(self.profile_steps)
        require_memory(f"profiles of {n + 1} nodes at {n_prof} times", 16.0 * n_prof * (n + 1))
        self.prof = (self.profile_steps, np.zeros((n_prof, n + 1)), np.zeros((n_prof, n + 1)),
                     np.zeros(1, dtype=np.int64))
        self._now = (np.zeros((1, len(self.output_names))), np.zeros(1), np.zeros(1))
        return self._outputs(0.0)

    def _outputs(self, u: float) -> dict[str, float]:
        y, f, s = self._now
        wave_kernel.record(0, float(u), self.state, self.td, self.buffers, y, f, s, self.stations.index[:0],
                           self.T[:1, :0])
        out = dict(zip(self.output_names, y[0]))
        out["torque_friction"] = float(f[0])
        return out

    def record_start(self, u: float) -> None:
        """See :meth:`workbench.sim.engine.Engine.record_start`."""
        wave_kernel.record(0, float(u), self.state, self.td, self.buffers, self.Y, self.F, self.S,
                           self.stations.index, self.T)

    def advance(self, n_steps: int, t0: float, u: float) -> dict[str, float]:
        """See :meth:`workbench.sim.engine.Engine.advance` (here ``n_steps``·substeps characteristic steps)."""
        status, t_status = wave_kernel.advance(
            n_steps * self.substeps, self.h, float(t0), float(u), self.state, self.buffers, self.td, self.bitp,
            self.friction, self.on_bottom, self.law, self.rec, (self.events, self.n_events), self.diag,
            self._energy, self.keep_energy, self.prof)
        self._check(status, t_status)
        return self._outputs(u)

    def run_compiled(self, n_steps: int, ctrl_every: int, program) -> None:
        """See :meth:`workbench.sim.engine.Engine.run_compiled`."""
        y, f, s = self._now
        status, t_status, _ = wave_kernel.advance_in(
            n_steps, self.substeps, self.h, self.state, self.buffers, self.td, self.bitp, self.friction,
            self.on_bottom, self.law, self.rec, (self.events, self.n_events), self.diag, self._energy,
            self.keep_energy, self.prof,
            program.args(ctrl_every), y, f, s)
        if status == wave_kernel.STATUS_COMMAND:
            raise SimulationError(f"the compiled controller returned a non-finite command at t = {t_status:.6g} s")
        self._check(status, t_status)

    def _check(self, status: int, t_status: float) -> None:
        """Raise the error a kernel status means."""
        if status == wave_kernel.STATUS_NONFINITE:
            raise SimulationError(f"the state of plant {self.plant.name!r} became non-finite at t = {t_status:.6g} s")
        if status == wave_kernel.STATUS_EVENTS:
            raise SimulationError(f"more than {MAX_EVENTS} stick/slip events by t = {t_status:.6g} s")

    @property
    def energy(self) -> np.ndarray:
        """Energy [J] by :data:`workbench.sim.wave_kernel.ENERGY_TERMS` since :meth:`start` (an engine built with
        ``keep_energy``)."""
        if not self.keep_energy:
            raise ConfigError("energy: this engine was built without keep_energy=True, so the friction along the "
                              "string and its viscous damping were not summed; expected "
                              "DistributedEngine(..., keep_energy=True)")
        out = self._energy.copy()
        node = self.buffers[3]
        out[0], out[1] = np.sum(node[4]) * self.h, np.sum(node[5]) * self.h
        return out

    def stored_energy(self) -> float:
        """The energy in the string (waves), the top drive and the bit now [J] (the dc-motor's inductance
        counted, ½·L·I²)."""
        wp, wm, _, x, scal = self.state[:5]
        imp = self.grid.impedance
        waves = float(np.sum((wp**2 + wm**2) / (4.0 * imp)) * self.h)
        td = self.plant.top_drive
        kinetic_td = 0.5 * td.inertia * x[0] ** 2 if td.kind != "speed" else 0.0
        magnetic = 0.5 * td.inductance * x[1] ** 2 if td.kind == "dc-motor" else 0.0
        return waves + kinetic_td + magnetic + 0.5 * self.plant.bit.inertia * scal[0] ** 2

    def profiles(self) -> dict[str, np.ndarray]:
        """The along-string profiles kept since :meth:`start`: ``t`` [s], ``depth`` [m] of the nodes,
        ``omega`` [rad/s] and ``torque`` [N·m] (the torque just below each node; at the bit, on it), rows by time."""
        rows = int(self.prof[3][0])
        times = self.profile_steps[:rows] * self.h
        return {"t": times, "depth": self.grid.depth.copy(), "omega": self.prof[1][:rows].copy(),
                "torque": self.prof[2][:rows].copy()}

    def finish(self) -> EngineRecord:
        """See :meth:`workbench.sim.engine.Engine.finish`."""
        diagnostics = {name: int(v) for name, v in zip(wave_kernel.DIAGNOSTICS, self.diag)}
        diagnostics["transitions"] = int(self.n_events[0])
        return EngineRecord({name: self.Y[:, j].copy() for j, name in enumerate(self.output_names)}, self.F.copy(),
                            self.S.copy(), self.events[: self.n_events[0]].copy(), diagnostics,
                            station_torque=self.T.copy())


def _top_drive_step(plant: DistributedPlant, z0: float, h: float) -> tuple:
    """The top drive's exact step over ``h`` [s] with the arriving w⁻ linear in time: (Φ, Γ_u, Γ_B0, Γ_B1,
    (kind, torque gain n·K_m, damping C_td)) for x⁺ = Φ·x + Γ_u·u + Γ_B0·B₀ + Γ_B1·(B₁ − B₀)."""
    td = plant.top_drive
    j, c = td.inertia, td.damping
    if td.kind == "torque":
        M = np.array([[-(c + z0) / j]])
        nu, nb = np.array([1.0 / j]), np.array([-1.0 / j])
        gain = 0.0
    elif td.kind == "dc-motor":
        gain = td.gear_ratio * td.motor_constant
        M = np.array([[-(c + z0) / j, gain / j], [-gain / td.inductance, -td.resistance / td.inductance]])
        nu, nb = np.array([0.0, 1.0 / td.inductance]), np.array([-1.0 / j, 0.0])
    else:  # speed: no state (the speed is the command)
        zero = np.zeros((1, 1))
        return (zero, np.zeros(1), np.zeros(1), np.zeros(1), np.array([2.0, 0.0, c]))
    m = M.shape[0]
    aug = np.zeros((m + 3, m + 3))
    aug[:m, :m] = M
    aug[:m, m] = nu
    aug[:m, m + 1] = nb
    aug[m + 1, m + 2] = 1.0 / h
    E = scipy.linalg.expm(aug * h)
    kind = float(_KINDS[td.kind])
    return (np.ascontiguousarray(E[:m, :m]), E[:m, m].copy(), E[:m, m + 1].copy(), E[:m, m + 2].copy(),
            np.array([kind, gain, c]))

