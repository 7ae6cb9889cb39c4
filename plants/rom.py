"""Reduced-order plants by balanced truncation (square-root method, slycot ab09ad via python-control).

The linear part is balanced in per-unit channels: inputs and outputs are
divided by nominal magnitudes (:data:`NOMINAL_SPEED`, :data:`NOMINAL_TORQUE`,
and what they imply for voltage, current and twist), so that one Hankel
singular value compares rad/s with N·m fairly and a tolerance is
dimensionless. The reduced model keeps every input and output of the full
one, and the exact friction law at the bit.

``channels`` says which system is balanced: ``command`` (default) the linear
part as it is, driven by its own command (armature voltage for a dc-motor);
``torque`` the linear part with the drive's current loop closed
(:func:`plants.drive.drive_closed`, the drive's default τ_c), driven by the
torque command — the system every closed-loop controller drives. A voltage-
driven motor is so stiff (back-EMF damping (n·K_m)²/R) that the static gain
from torque to speed is tiny there and its relative error, unimportant in
per-unit voltage channels, becomes large once the current loop makes the top
drive a torque source. The ``torque`` reduction is then reopened (the current
loop taken out again, exactly), so the ROM is a plant like any other.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import ClassVar

import control
import numpy as np
from slycot import ab09ad
from slycot.exceptions import SlycotResultWarning

from plants.drive import DriveLimits, current_loop_outputs, drive_closed
from plants.friction import FrictionLaw
from plants.plant import LumpedPlant
from plants.validation import AfterRunWarning, ConfigError, require_positive

__all__ = [
    "NOMINAL_SPEED", "NOMINAL_TORQUE", "channel_scales", "per_unit", "hankel_singular_values", "balanced_channels",
    "order_for_tolerance", "RomPlant", "reduce_plant", "CHANNELS", "hankel_tail_bounds", "STEADY_OUTPUTS",
    "STEADY_GAIN_TOLERANCE", "steady_gains", "steady_gain_note", "SteadyGainWarning",
]

#: The per-unit scales of balancing: a speed of 10 rad/s [rad/s] ...
NOMINAL_SPEED = 10.0
#: ... and a torque of 10 kN·m [N·m] are one unit.
NOMINAL_TORQUE = 1e4
NOMINAL_TWIST = 1.0  # rad
#: What a ROM is balanced in (``rom.channels``): the top drive's own command, or the torque with the
#: drive's current loop closed.
CHANNELS = ("command", "torque")


def channel_scales(plant, sys: control.StateSpace) -> tuple[np.ndarray, np.ndarray]:
    """Nominal magnitude of each input and output of ``sys`` (SI units)."""
    td = plant.top_drive
    gain = td.motor_constant * td.gear_ratio if td.kind == "dc-motor" else 1.0
    command = {"dc-motor": gain * NOMINAL_SPEED, "torque": NOMINAL_TORQUE, "speed": NOMINAL_SPEED}[td.kind]
    by_name = {"voltage": command, "current": NOMINAL_TORQUE / gain, "twist": NOMINAL_TWIST}
    outputs = np.array([
        by_name.get(n, NOMINAL_SPEED if n.startswith("omega") else NOMINAL_TORQUE) for n in sys.output_labels
    ])
    return np.array([command, NOMINAL_TORQUE]), outputs


def per_unit(sys: control.StateSpace, inputs: np.ndarray, outputs: np.ndarray, inverse: bool = False):
    """The system in per-unit channels (or back, with ``inverse``)."""
    i, o = (1.0 / inputs, 1.0 / outputs) if inverse else (inputs, outputs)
    return control.ss(sys.A, sys.B * i, sys.C / o[:, None], sys.D * i / o[:, None])


class SteadyGainWarning(AfterRunWarning):
    """A reduced plant built for a run whose steady gains miss its full plant's (:func:`steady_gain_note`); the
    command line prints it after the run."""


#: A pole whose real part is above −ZERO_POLE·‖A‖₁ counts as on the imaginary axis: an exact zero (the rigid-body
#: mode of a string with no damping to ground) comes out of LAPACK as ±1e-17 or so, its sign depending on the
#: machine's BLAS, and a mode decaying 1e10 times slower than the system's fastest is not balanceable anyway.
ZERO_POLE = 1e-10


def _slowest_pole(A) -> float:
    """The largest real part of A's eigenvalues [1/s], or 0 where it is zero to working accuracy."""
    A = np.asarray(A, dtype=float)
    worst = float(np.max(np.linalg.eigvals(A).real))
    return 0.0 if worst > -ZERO_POLE * np.linalg.norm(A, 1) else worst


def _stable_linear_part(plant) -> control.StateSpace:
    sys = plant.linear_part()
    worst = _slowest_pole(sys.A)
    if worst >= 0.0:
        raise ConfigError(
            f"plant {plant.name!r}: the linear part has a pole at Re = {worst:.3g} >= 0 (an undamped mode, or "
            "the rigid-body mode of a string with no damping to ground); balanced truncation needs every pole "
            "in the open left half-plane (add damping)"
        )
    return sys


def _in_channels(plant, channels: str):
    """(the system to balance, its channel scales, (g_T, κ) or None)."""
    if channels not in CHANNELS:
        raise ConfigError(f"rom.channels = {channels!r}: expected one of {', '.join(CHANNELS)}")
    sys = _stable_linear_part(plant)
    scales = channel_scales(plant, sys)
    if channels == "command":
        return sys, scales, None
    closed = drive_closed(plant)
    worst = _slowest_pole(closed.A)
    if worst >= 0.0:
        raise ConfigError(f"plant {plant.name!r}: with the drive closed the linear part has a pole at "
                          f"Re = {worst:.3g} >= 0; balanced truncation needs it stable")
    return closed, (np.array([NOMINAL_TORQUE, NOMINAL_TORQUE]), scales[1]), current_loop_outputs(plant.top_drive, sys.output_labels)


def _friction_free(plant):
    """``plant`` with the default bit friction law: the reductions' cache key. The linear part takes the
    friction torque as an input and does not depend on the law, so plants that differ only in their friction
    (a study's uncertain friction coefficients) share one balancing."""
    if not isinstance(plant, LumpedPlant):
        return plant
    return replace(plant, friction=FrictionLaw(),
                   parameters=tuple((k, v) for k, v in plant.parameters if not k.startswith("friction.")))


def _balanced(plant, channels: str = "command"):
    """(linear part in ``channels``, its per-unit scales, the per-unit system, its Hankel singular values, the
    current loop closed for ``torque`` or None), of ``plant`` without its friction law."""
    free = _friction_free(plant)
    sys, scales, unit, loop = _unit_linear(free, channels)
    return sys, scales, unit, _hankel_values(free, channels), loop


@lru_cache(maxsize=8)
def _unit_linear(plant, channels: str = "command"):
    sys, scales, loop = _in_channels(plant, channels)
    return sys, scales, per_unit(sys, *scales), loop


def _finite_hankel_values(plant, hsv: np.ndarray) -> np.ndarray:
    """``hsv``, refused if any is not a number (python-control's, or those slycot's truncation computes)."""
    if not np.all(np.isfinite(hsv)):
        raise ConfigError(
            f"plant {plant.name!r}: {int(np.sum(~np.isfinite(hsv)))} of {len(hsv)} Hankel singular values are not "
            "computable to working accuracy (its Gramians are not positive definite in floating point: modes "
            "barely damped or many orders of magnitude apart); expected a plant whose modes are all well damped")
    return hsv


@lru_cache(maxsize=8)
def _hankel_values(plant, channels: str = "command") -> np.ndarray:
    """The Hankel singular values of the per-unit system (python-control's ``hsvd``): only the values themselves
    and a tolerance need them (a truncation to an order does not: at 1000 states they took 41 s of 56)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a negative Gramian eigenvalue: checked below
        return _finite_hankel_values(plant, np.real(control.hsvd(_unit_linear(plant, channels)[2])))


@lru_cache(maxsize=8)
def _hinf_norm(plant, channels: str = "command") -> float:
    """‖G‖∞ of the per-unit system balanced truncation sees (only a tolerance needs it: at 1000 states it
    takes three times as long as the Hankel singular values)."""
    return float(control.norm(_unit_linear(plant, channels)[2], p="inf"))


def balanced_channels(plant, channels: str = "command") -> control.StateSpace:
    """``plant``'s linear part in per-unit ``channels`` — the system balanced truncation sees (for
    ``torque``, with the drive's current loop closed), in the full plant's scales for a ROM too."""
    full = plant.full if isinstance(plant, RomPlant) else plant
    sys = _in_channels(plant, channels)[0]
    return per_unit(sys, *_unit_linear(_friction_free(full), channels)[1])


def hankel_singular_values(plant, channels: str = "command") -> np.ndarray:
    """Hankel singular values of the per-unit linear part (twist coordinates; ``channels`` as above), descending."""
    return _balanced(plant, channels)[3].copy()


def hankel_tail_bounds(hsv: np.ndarray) -> np.ndarray:
    """The a-priori H∞ error bound 2·Σ_{i>r} σ_i of balanced truncation to r = 1, 2, …, n states
    (entry r − 1; the last is 0), from the Hankel singular values ``hsv`` in descending order."""
    return 2.0 * np.concatenate([np.cumsum(hsv[::-1])[::-1][1:], [0.0]])


def order_for_tolerance(hsv: np.ndarray, norm: float, tolerance: float) -> int:
    """Smallest r whose a-priori bound 2·Σ_{i>r} σ_i is <= tolerance·‖G‖∞ (per unit: ``tolerance`` is
    dimensionless)."""
    tails = hankel_tail_bounds(hsv)
    return int(np.flatnonzero(tails <= tolerance * norm)[0]) + 1


def _truncated(plant, unit: control.StateSpace, order: int, channels: str) -> control.StateSpace:
    """Square-root balanced truncation of the stable per-unit system ``unit`` to ``order`` states (slycot
    ab09ad, as ``control.balred`` calls it); an order past the realisation ab09ad finds numerically minimal,
    which it cuts to that order (and ``control.balred`` then failed on the sizes), is a
    :class:`~plants.validation.ConfigError` naming the minimal order."""
    A, B, C = (np.asarray(m, dtype=float) for m in (unit.A, unit.B, unit.C))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SlycotResultWarning)  # the order it cut to: checked here
        minimal, Ar, Br, Cr, hsv = ab09ad("C", "B", "N", A.shape[0], B.shape[1], C.shape[0], A, B, C, nr=order,
                                          tol=0.0)
    _finite_hankel_values(plant, hsv)
    if minimal < order:
        raise ConfigError(
            f"balanced truncation (slycot ab09ad) finds the realisation of plant {plant.name!r} ({channels} "
            f"channels) numerically minimal at {minimal} states; expected an order from 1 to {minimal}")
    return control.ss(Ar, Br, Cr, unit.D)


def _reduced(plant, order: int, channels: str = "command") -> control.StateSpace:
    return _reduced_linear(_friction_free(plant), order, channels)


@lru_cache(maxsize=16)
def _reduced_linear(plant, order: int, channels: str = "command") -> control.StateSpace:
    _, scales, unit, loop = _unit_linear(plant, channels)
    sys = plant.linear_part()
    rom = per_unit(_truncated(plant, unit, order, channels), *scales, inverse=True)
    A, B, C, D = (np.asarray(m, dtype=float) for m in (rom.A, rom.B, rom.C, rom.D))
    if loop is not None:  # reopen: take the current loop out again (exact in the reduced coordinates)
        g_t, kappa = loop
        D = np.asarray(sys.D, dtype=float)
        b_u = B[:, 0] / g_t
        k_x = kappa @ C
        A, B, C = A - np.outer(b_u, k_x), np.column_stack([b_u, B[:, 1]]), C - np.outer(D[:, 0], k_x)
    return control.ss(
        A, B, C, D,
        states=[f"x[{i + 1}]" for i in range(order)],
        inputs=sys.input_labels, outputs=sys.output_labels, name=f"rom{order}",
    )


@dataclass(frozen=True)
class RomPlant:
    """A reduced-order model of ``full`` with ``order`` states; same inputs, outputs and bit."""

    engine: ClassVar[str] = "modal"
    full: object
    order: int
    channels: str = "command"

    @property
    def name(self) -> str:
        """Always ``"rom"``; the full plant is ``full``."""
        return "rom"

    @property
    def top_drive(self):
        """The full plant's top drive (kind, inertia [kg·m²], damping [N·m·s/rad], motor)."""
        return self.full.top_drive

    @property
    def friction(self):
        """The full plant's bit friction law (kept exact at the bit of the ROM)."""
        return self.full.friction

    @property
    def bit(self):
        """The full plant's bit (inertia [kg·m²], damping [N·m·s/rad], radius [m])."""
        return self.full.bit

    @property
    def bit_radius(self) -> float:
        """The bit radius R_b [m] of the full plant."""
        return self.full.bit_radius

    @property
    def sections(self) -> tuple:
        """The full plant's pipe sections (empty if it was not built from sections)."""
        return self.full.sections

    @property
    def impedance(self) -> float | None:
        """The full plant's top-pipe torsional impedance Z [N·m·s/rad], or None."""
        return self.full.impedance

    def linear_part(self) -> control.StateSpace:
        """The reduced linear part: a ``control.StateSpace`` with the full plant's inputs (top-drive command in
        its unit, ``torque_friction`` [N·m]) and outputs (speeds [rad/s], torques [N·m], ...)."""
        return _reduced(self.full, self.order, self.channels)

    def drive_closed(self, limits: DriveLimits = DriveLimits()) -> control.StateSpace:
        """The reduced linear part with the drive's current loop closed (:func:`plants.drive.drive_closed`)."""
        return drive_closed(self, limits)

    def error_bound(self) -> float:
        """The a-priori bound 2·Σ_{i>r} σ_i of the per-unit H∞ error (in its ``channels``)."""
        return float(hankel_tail_bounds(hankel_singular_values(self.full, self.channels))[self.order - 1])

    def config(self) -> dict:
        """The reduced model's description: the full plant's config, the order and channels, the Hankel bound."""
        full = self.full.config()
        return {**full, "name": "rom", "rom": {"of": self.full.name, "order": self.order, "channels": self.channels,
                                                "error_bound_per_unit": self.error_bound()}}


#: The outputs whose steady gains :func:`steady_gains` compares: bit speed and surface torque.
STEADY_OUTPUTS = ("omega_bit", "torque_surface")
#: A ROM whose steady (DC) gain misses the full plant's by more than this, per unit (a nominal input's error as a
#: fraction of the nominal output: 0.05 is 500 N·m of surface torque for the command of 10 rad/s), is flagged:
#: balanced truncation bounds the error's peak over frequency, not its value at zero.
STEADY_GAIN_TOLERANCE = 0.05


def _steady(sys: control.StateSpace) -> np.ndarray:
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    return C @ np.linalg.solve(-A, B) + D


def steady_gains(rom: RomPlant) -> dict[str, tuple[float, float, float]]:
    """{"input->output": (the full plant's steady gain, the ROM's, their difference per unit)} for every input and
    each of :data:`STEADY_OUTPUTS`, in the plants' own channels (SI units; per unit: times the input's nominal
    magnitude over the output's, :func:`channel_scales`)."""
    sys = rom.full.linear_part()
    inputs, outputs = channel_scales(rom.full, sys)
    full, reduced = _steady(sys), _steady(rom.linear_part())
    names = list(sys.output_labels)
    gains = {}
    for output in STEADY_OUTPUTS:
        i = names.index(output)
        for j, inp in enumerate(sys.input_labels):
            a, b = float(full[i, j]), float(reduced[i, j])
            gains[f"{inp}->{output}"] = (a, b, abs(b - a) * float(inputs[j]) / float(outputs[i]))
    return gains


def steady_gain_note(rom: RomPlant, torque_channels: str) -> str | None:
    """One sentence on the channel whose steady gain is furthest from the full plant's, if that is more than
    :data:`STEADY_GAIN_TOLERANCE` per unit, else None; for a dc-motor balanced in its voltage channel it names
    ``torque_channels``, the caller's way of asking for the torque-balanced ROM (``--channels torque``)."""
    channel, (full, reduced, error) = max(steady_gains(rom).items(), key=lambda item: item[1][2])
    if error <= STEADY_GAIN_TOLERANCE:
        return None
    hint = (f" (try {torque_channels}: balanced with the drive's current loop closed, where a dc-motor's back-EMF "
            "does not hide the torques)" if rom.channels == "command" and rom.full.top_drive.kind == "dc-motor" else "")
    return (f"the ROM's steady gain of {channel} is {reduced:.4g} against the full plant's {full:.4g}, {error:.2g} per "
            f"unit (more than {STEADY_GAIN_TOLERANCE:g}): its steady operating point is off{hint}")


def reduce_plant(full, order: int | None = None, tolerance: float | None = None,
                 channels: str = "command", keys: tuple[str, str] = ("rom.order", "rom.tolerance")) -> RomPlant:
    """Balanced truncation of ``full`` to ``order`` states, or to the smallest order whose
    bound meets ``tolerance`` (relative to ‖G‖∞ of the per-unit system), in ``channels``; ``keys``: the names
    of the order and the tolerance in the caller's input, for its errors (``workbench reduce``: its options)."""
    order_key, tolerance_key = keys
    if (order is None) == (tolerance is None):
        raise ConfigError(f"rom: give exactly one of {order_key} or {tolerance_key}")
    sys = _stable_linear_part(full)
    n = sys.nstates
    if channels not in CHANNELS:
        raise ConfigError(f"rom.channels = {channels!r}: expected one of {', '.join(CHANNELS)}")
    if tolerance is not None:
        require_positive(tolerance_key, tolerance)
        hsv, norm = _balanced(full, channels)[3], _hinf_norm(_friction_free(full), channels)
        order = order_for_tolerance(hsv, norm, tolerance)
        if order >= n:
            raise ConfigError(
                f"{tolerance_key} = {tolerance!r}: no reduced model of plant {full.name!r} meets it (with {n - 1} "
                f"states, one fewer than the full model, the bound is {hankel_tail_bounds(hsv)[n - 2] / norm:.3g} of "
                "||G||_inf); expected a larger tolerance, or the full plant")
    elif isinstance(order, bool) or int(order) != order or not 1 <= order < n:
        raise ConfigError(f"{order_key} = {order!r}: expected an integer from 1 to {n - 1} (the full model has {n} states)")
    try:
        _reduced(full, int(order), channels)  # computed here (and kept), so that an order it cannot give is refused here
    except ConfigError as exc:
        asked = f"{order_key} = {order!r}" if tolerance is None else f"{tolerance_key} = {tolerance!r} asks for {order} states"
        raise ConfigError(f"{asked}: {exc}") from None
    return RomPlant(full, int(order), channels)
