"""The top-drive drive: actuator limits and, for a dc-motor, the current loop.

Closed-loop controllers command the top-drive torque T* [N·m]. The drive
rate-limits it [N·m/s], saturates it at ±torque_limit, and turns it into the
plant's input: directly for a ``torque`` top drive; for a ``dc-motor`` by a
current loop run at the controller's sample period,

    I* = T*/(n·K_m),   V = K_m·n·ω_td + R·I* + (L/τ_c)·(I* − I),   |V| <= voltage_limit,

which keeps the paper's armature dynamics (the current lags the command by
about τ_c). A ``speed`` top drive takes no torque command.

Without its limits the law is linear, u = g_T·T* + g_ω·ω_td + g_I·I (:func:`current_loop_gains`);
:func:`drive_closed` substitutes it into a plant's linear part, giving the torque-commanded system
every closed-loop controller drives (the simulator, the ROM's torque-channel balancing, the NMPC's
prediction model and the stability analysis all use these two functions).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plants.validation import ConfigError, require_positive

__all__ = ["DriveLimits", "Drive", "DRIVE_KEYS", "LIMIT_FLAGS", "AT_LIMIT", "at_limit", "limited_torque", "drive_voltage",
           "current_loop_gains", "current_loop_outputs", "drive_closed"]

#: The ``drive.*`` keys: torque limit [N·m], torque rate limit [N·m/s], voltage limit [V] and the
#: current loop's time constant [s].
DRIVE_KEYS = ("torque_limit", "torque_rate_limit", "voltage_limit", "current_time_constant")
#: What the drive records at each tick (1 where the limit is reached, else 0): the torque moved by the
#: whole rate-limit step, the torque at ±torque_limit, the dc-motor's voltage at ±voltage_limit.
LIMIT_FLAGS = ("rate_limited", "torque_limited", "voltage_limited")
#: A limit counts as reached within this relative margin: a controller that limits its own command to
#: the drive's limits (the NMPC) lands on them up to rounding.
AT_LIMIT = 1e-9


@dataclass(frozen=True)
class DriveLimits:
    """torque_limit [N·m], torque_rate_limit [N·m/s], voltage_limit [V], current_time_constant τ_c [s]."""

    torque_limit: float = 60e3
    torque_rate_limit: float = 200e3
    voltage_limit: float = 2000.0
    current_time_constant: float = 0.02

    def __post_init__(self) -> None:
        for name in DRIVE_KEYS:
            require_positive(f"drive.{name}", getattr(self, name))


class Drive:
    """Turns torque commands [N·m] into the plant's input (the torque, or the dc-motor's voltage [V]), one
    controller sample at a time, within the :class:`DriveLimits`."""

    def __init__(self, plant, dt: float, limits: DriveLimits = DriveLimits()):
        td = plant.top_drive
        if td.kind == "speed":
            raise ConfigError(
                f"plant {plant.name!r} has a 'speed' top drive: a closed-loop controller needs a torque-commanded "
                "top drive (top_drive.kind = dc-motor or torque)"
            )
        self.kind, self.dt, self.limits = td.kind, dt, limits
        self.gain = td.gear_ratio * td.motor_constant if td.kind == "dc-motor" else 1.0
        self.td = td
        self.previous = 0.0
        self.torque_flags: list[tuple[float, float]] = []
        self.voltage_flags: list[float] = []

    def reset(self) -> None:
        """Back to rest: the last commanded torque 0 N·m, no limit flags recorded."""
        self.previous = 0.0
        self.torque_flags = []
        self.voltage_flags = []

    def torque(self, command: float) -> float:
        """The torque actually commanded after the rate and magnitude limits [N·m]; the tick's rate- and
        torque-limit flags recorded (:meth:`limit_record`)."""
        max_step, torque_limit = self.limits.torque_rate_limit * self.dt, self.limits.torque_limit
        torque = limited_torque(command, self.previous, max_step, torque_limit)
        self.torque_flags.append((at_limit(torque - self.previous, max_step), at_limit(torque, torque_limit)))
        self.previous = torque
        return torque

    def input(self, torque: float, y: dict) -> float:
        """The plant input for a (limited) torque command, from the measured ω_td and current; a dc-motor's
        voltage-limit flag recorded (:meth:`limit_record`)."""
        if self.kind == "torque":
            return torque
        law = self.voltage_law()
        volts = drive_voltage(torque, y["omega_td"], y["current"], *law)
        self.voltage_flags.append(at_limit(volts, law[-1]))
        return volts

    def limit_record(self) -> dict:
        """{``t``: tick times [s], and per :data:`LIMIT_FLAGS` name an array of 0/1 per tick} since the reset:
        one tick per :meth:`torque` call, each followed by its :meth:`input` (as the loop calls them)."""
        flags = np.array(self.torque_flags, dtype=float).reshape(-1, 2)
        volts = np.array(self.voltage_flags, dtype=float) if self.kind == "dc-motor" else np.zeros(len(flags))
        if len(volts) != len(flags):
            raise ValueError(f"Drive.limit_record: {len(flags)} torque() ticks but {len(volts)} input() calls; "
                             "expected one input() per torque()")
        return {"t": np.arange(len(flags)) * self.dt, LIMIT_FLAGS[0]: flags[:, 0], LIMIT_FLAGS[1]: flags[:, 1],
                LIMIT_FLAGS[2]: volts}

    def voltage_law(self) -> tuple[float, float, float, float, float]:
        """The constants of :func:`drive_voltage` after ω_td and I: (n·K_m [V·s/rad], R [Ω], L [H],
        τ_c [s], voltage limit [V]) (a dc-motor)."""
        td = self.td
        return (self.gain, td.resistance, td.inductance, self.limits.current_time_constant, self.limits.voltage_limit)

    def linear_gains(self) -> dict:
        """u = g_torque·T* + g_omega·ω_td + g_current·I, the drive without its limits."""
        return current_loop_gains(self.td, self.limits.current_time_constant)


def at_limit(value: float, limit: float) -> float:
    """1.0 where |``value``| has reached ``limit`` (within :data:`AT_LIMIT`), else 0.0. Plain arithmetic: the
    compiled closed loop compiles this same function."""
    return 1.0 if abs(value) >= limit * (1.0 - AT_LIMIT) else 0.0


def limited_torque(command: float, previous: float, max_step: float, torque_limit: float) -> float:
    """``command`` [N·m] limited to ``previous`` ± ``max_step`` (the rate limit over one drive tick) and then
    to ±``torque_limit``. Plain arithmetic: the compiled closed loop compiles this same function."""
    limited = min(max(command, previous - max_step), previous + max_step)
    return min(max(limited, -torque_limit), torque_limit)


def drive_voltage(torque: float, omega_td: float, current: float, gain: float, resistance: float, inductance: float,
                  current_time_constant: float, voltage_limit: float) -> float:
    """The dc-motor's armature voltage [V] for torque ``torque`` [N·m] from the measured ``omega_td`` [rad/s] and
    ``current`` [A]: the back-emf, the resistive drop of the target current I* = T/(n·K_m) and the current loop
    L/τ_c·(I* − I), clamped to ±``voltage_limit``. Plain arithmetic: the compiled closed loop compiles it too."""
    target = torque / gain
    volts = gain * omega_td + resistance * target + inductance / current_time_constant * (target - current)
    return min(max(volts, -voltage_limit), voltage_limit)


def current_loop_gains(top_drive, current_time_constant: float) -> dict:
    """{torque: g_T, omega_td: g_ω, current: g_I} of u = g_T·T* + g_ω·ω_td + g_I·I, the drive's law without
    its limits (:meth:`Drive.input`): for a dc-motor g_T = (R + L/τ_c)/(n·K_m) [V/(N·m)], g_ω = n·K_m [V·s/rad],
    g_I = −L/τ_c [V/A]; for a torque source u = T*. ``current_time_constant`` τ_c [s]."""
    if top_drive.kind == "torque":
        return {"torque": 1.0, "omega_td": 0.0, "current": 0.0}
    if top_drive.kind != "dc-motor":
        raise ConfigError(f"top_drive.kind = {top_drive.kind!r}: a speed source takes no torque command")
    gain = top_drive.gear_ratio * top_drive.motor_constant
    return {
        "torque": (top_drive.resistance + top_drive.inductance / current_time_constant) / gain,
        "omega_td": gain,
        "current": -top_drive.inductance / current_time_constant,
    }


def current_loop_outputs(top_drive, output_names, limits: DriveLimits = DriveLimits()) -> tuple[float, np.ndarray]:
    """(g_T, κ): the current loop as u = g_T·T* + κ·y on outputs y named ``output_names`` (κ holds g_ω at
    omega_td, g_I at current and 0 elsewhere; :func:`current_loop_gains`)."""
    gains = current_loop_gains(top_drive, limits.current_time_constant)
    kappa = np.array([gains[n] if n in ("omega_td", "current") else 0.0 for n in output_names])
    return gains["torque"], kappa


def drive_closed(plant, limits: DriveLimits = DriveLimits()) -> "control.StateSpace":
    """``plant``'s linear part with the drive's current loop closed (no limits): inputs ``torque_cmd`` T* [N·m]
    and ``torque_friction`` [N·m], the plant's outputs and states, named ``<plant>_drive_closed``.

    With u = g_T·T* + k·y (k from :func:`current_loop_gains` on omega_td and current), ẋ = (A + b_u·k·C)·x +
    b_u·g_T·T* + B_f·T_f and y = (C + d_u·k·C)·x + d_u·g_T·T* + d_f·T_f (the loop reads outputs without
    command feedthrough; checked)."""
    import control  # python-control loads scipy.signal: kept out of the command line's start-up

    if plant.top_drive.kind == "speed":
        raise ConfigError(f"plant {plant.name!r} has a 'speed' top drive: it takes no torque command "
                          "(top_drive.kind = dc-motor or torque)")
    sys = plant.linear_part()
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    g_t, kappa = current_loop_outputs(plant.top_drive, sys.output_labels, limits)
    k_x = np.zeros(C.shape[1])
    for row in np.flatnonzero(kappa):
        if D[row, 0] != 0.0:
            raise ConfigError(f"plant {plant.name!r}: output {sys.output_labels[row]} has a command feedthrough; "
                              "the drive's current loop needs it to be a function of the state")
        k_x = k_x + kappa[row] * C[row]
    return control.ss(A + np.outer(B[:, 0], k_x), np.column_stack([B[:, 0] * g_t, B[:, 1]]),
                      C + np.outer(D[:, 0], k_x), np.column_stack([D[:, 0] * g_t, D[:, 1]]),
                      states=list(sys.state_labels), inputs=["torque_cmd", "torque_friction"], outputs=list(sys.output_labels),
                      name=f"{plant.name}_drive_closed")
