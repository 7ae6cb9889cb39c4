"""The compiled closed loop: a linear controller, the drive and the measurements inside the engine's step.

The sampled-data loop (:mod:`workbench.sim.loop`) runs a controller that is a discrete linear
system with saturation and anti-windup (:class:`controllers.linear.LinearController`: ``pi``,
``soft-speed``, ``soft-torque``, ``z-torque``) here when the plant's engine can run it
(:attr:`workbench.sim.engine.Engine.compiles_loops`; the modal kernel calls :func:`sample` inside its
step loop), with the Python loop's semantics: at each
controller sample k (t = k·ctrl_every·dt) the measurements are the engine's outputs plus seeded
noise, drawn in the Python loop's order from the same generator (pre-drawn here, one row per
sample); the controller's law (:func:`controllers.linear.linear_step`), the drive's rate and
magnitude limits (:func:`plants.drive.limited_torque`) and, for a dc-motor, its current loop
(:func:`plants.drive.drive_voltage`) are the very functions the Python loop calls, compiled, so both
loops do the same arithmetic; the command is held over the sample's ``ctrl_every`` steps. An MWD
channel only takes its draws from the generator: no linear controller reads it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from controllers.linear import LinearController, linear_step
from plants.drive import LIMIT_FLAGS, Drive, at_limit, drive_voltage, limited_torque
from workbench.sim.measurements import Measurements

__all__ = ["LoopProgram", "program_for", "sample", "MEASURED"]

#: The measured channels a compiled sample fills, in slot order (a last slot takes the draws of a
#: channel no linear controller or drive reads, such as ``omega_bit_mwd``).
MEASURED = ("omega_td", "torque_surface", "torque_td", "current")
# fastmath=False stated: a compiled function that does not state its flags inherits those of the first
# caller that compiles it, and numba's cache keeps them (workbench.sim.kernel says what that did to results);
# stated, it does CPython's arithmetic wherever it is compiled.
_law_step = njit(cache=True, fastmath=False)(linear_step)
_limited = njit(cache=True, fastmath=False)(limited_torque)
_volts = njit(cache=True, fastmath=False)(drive_voltage)
_at = njit(cache=True, fastmath=False)(at_limit)


@dataclass(frozen=True)
class LoopProgram:
    """A linear controller, its drive and measurements as arrays for the compiled loop.

    ``law``: :meth:`~controllers.linear.LinearController.law`; ``x``: the controller state (updated in place); ``drive``:
    (dc-motor?, rate step per sample [N·m], torque limit [N·m], then :meth:`~plants.drive.Drive.voltage_law`);
    ``slots``: the engine output index of each :data:`MEASURED` channel (-1: absent); ``noise_slot``,
    ``noise_std``, ``noise``: each noisy channel's slot, standard deviation and its pre-drawn standard
    normals (one row per sample); ``reference``: ω_ref [rad/s] at each sample; ``saturated``,
    ``integrator``: the controller's log per sample, ``limits``: the drive's :data:`plants.drive.LIMIT_FLAGS`
    per sample (one drive tick per sample), filled by the run.
    """

    law: tuple
    x: np.ndarray
    drive: tuple
    slots: np.ndarray
    noise_slot: np.ndarray
    noise_std: np.ndarray
    noise: np.ndarray
    reference: np.ndarray
    saturated: np.ndarray
    integrator: np.ndarray
    limits: np.ndarray

    def args(self, ctrl_every: int) -> tuple:
        """The argument of :func:`sample` (and of the engine's compiled step) for a controller sampled every
        ``ctrl_every`` engine steps, with the work arrays: x⁺, the law's input v, the drive's last torque,
        the measured slots."""
        return (ctrl_every, self.law, self.x, np.empty_like(self.x), self.drive, self.slots, self.noise_slot,
                self.noise_std, self.noise, self.reference, self.saturated, self.integrator, np.empty(4), np.zeros(1),
                np.zeros(len(MEASURED) + 1), self.limits)


def program_for(controller: LinearController, drive: Drive, measurements: Measurements, output_names, n_samples: int,
                reference: np.ndarray) -> LoopProgram:
    """The compiled form of ``controller`` driving ``drive`` through ``measurements`` over ``n_samples`` samples,
    with the speed reference ω_ref [rad/s] at each sample ``reference``."""
    names = list(output_names)
    channels = [*names, "torque_friction"]
    if measurements.spec.mwd_period is not None:
        channels += ["omega_bit_mwd", "omega_bit_mwd_time"]
    plan = measurements.noise_plan(channels)
    measurements.reset()
    noise = measurements.rng.standard_normal((n_samples, len(plan)))  # the Python loop's draws, in its order
    slot_of = {name: i for i, name in enumerate(MEASURED)}
    noise_slot = np.array([slot_of.get(c, len(MEASURED)) for c, _ in plan], dtype=np.int64)
    slots = np.array([names.index(c) if c in names else -1 for c in MEASURED], dtype=np.int64)
    dc = drive.kind == "dc-motor"
    law_of_volts = drive.voltage_law() if dc else (1.0, 0.0, 0.0, 1.0, math.inf)
    numbers = (drive.limits.torque_rate_limit * drive.dt, drive.limits.torque_limit, *law_of_volts)
    drive_args = (dc, *(float(v) for v in numbers))  # floats, whatever the configuration's types: one compilation
    controller.reset()
    return LoopProgram(controller.law(), controller.x, drive_args, slots, noise_slot,
                       np.array([std for _, std in plan], dtype=float), noise,
                       np.asarray(reference, dtype=float), np.zeros(n_samples),
                       np.zeros(n_samples), np.zeros((n_samples, len(LIMIT_FLAGS))))


@njit(cache=True, fastmath=False)
def sample(k, y_now, program):
    """The plant input for controller sample ``k`` from the engine's outputs ``y_now`` (measure, run the law,
    limit, drive; ``program``: :meth:`LoopProgram.args`). Returns (input, whether the command is finite)."""
    (_, law, x, x_next, drive, slots, noise_slot, noise_std, noise, reference, saturated, integrator, v, previous,
     seen, limits) = program
    for i in range(slots.shape[0]):
        seen[i] = y_now[slots[i]] if slots[i] >= 0 else 0.0
    for j in range(noise_slot.shape[0]):
        seen[noise_slot[j]] = seen[noise_slot[j]] + noise_std[j] * noise[k, j]
    v[0] = reference[k]
    v[1] = seen[0]
    v[2] = seen[1]
    v[3] = seen[2]
    A, B, C, D, row, feed, has, climit, kp, cdt, tlimit = law
    limited, sat = _law_step(A, B, C, D, row, feed, has, climit, kp, cdt, tlimit, x, v, x_next)
    x[:] = x_next
    saturated[k] = 1.0 if sat else 0.0
    integrator[k] = x[0]
    if not math.isfinite(limited):
        return 0.0, False
    dc, max_step, torque_limit, gain, resistance, inductance, tau, v_limit = drive
    torque = _limited(limited, previous[0], max_step, torque_limit)
    limits[k, 0] = _at(torque - previous[0], max_step)
    limits[k, 1] = _at(torque, torque_limit)
    previous[0] = torque
    if not dc:
        return torque, True
    volts = _volts(torque, seen[0], seen[3], gain, resistance, inductance, tau, v_limit)
    limits[k, 2] = _at(volts, v_limit)
    return volts, True
