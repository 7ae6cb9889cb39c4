"""Linear analysis of a plant: torsional modes, steady sliding equilibria and their stability.

Units: frequencies in Hz, speeds in rad/s, torques in N·m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.linalg import eigh
from scipy.optimize import brentq, minimize_scalar

from plants.rom import hankel_singular_values
from plants.validation import ConfigError

__all__ = ["natural_frequencies", "Equilibrium", "equilibria", "open_loop_command", "linear_report",
           "with_reference_speed"]


def natural_frequencies(plant, modes: int = 5, fixed_top: bool | None = None) -> np.ndarray:
    """The first ``modes`` undamped torsional frequencies [Hz], ascending, rigid-body mode excluded.

    A lumped plant: K·v = ω²·M·v of the chain, the top end fixed for a ``speed``
    top drive (or when ``fixed_top``) and carrying the top-drive inertia otherwise. A plant without a
    chain (a reduced model): |λ| of the oscillatory poles of its linear part.
    """
    if int(modes) != modes or modes < 1:
        raise ConfigError(f"--modes = {modes!r}: expected an integer >= 1")
    if hasattr(plant, "disk_arrays"):
        inertia, k, _, _ = plant.disk_arrays()
        n = len(inertia)
        K = np.zeros((n, n))
        for i, ki in enumerate(k):
            K[i : i + 2, i : i + 2] += ki * np.array([[1.0, -1.0], [-1.0, 1.0]])
        M = np.diag(inertia)
        fixed = plant.top_drive.kind == "speed" if fixed_top is None else fixed_top
        if fixed:
            K, M = K[1:, 1:], M[1:, 1:]
        omega = np.sqrt(np.clip(np.sort(eigh(K, M, eigvals_only=True)), 0.0, None))
        if not fixed:
            omega = omega[1:]  # the free chain's rigid-body mode (ω = 0)
    else:
        lam = np.linalg.eigvals(plant.linear_part().A)
        omega = np.sort(np.abs(lam[lam.imag > 0]))
    return np.sort(omega)[: int(modes)] / (2.0 * math.pi)


def open_loop_command(plant, scenario) -> float:
    """The constant command of the open-loop drive at the scenario (V, N·m or rad/s)."""
    from controllers.open_loop import OpenLoop

    return OpenLoop.from_plant(plant, scenario).command


@dataclass(frozen=True)
class Equilibrium:
    """A steady sliding state: bit speed [rad/s], friction slope [N·m·s/rad], poles, stability."""

    omega_bit: float
    friction_torque: float
    friction_slope: float
    eigenvalues: np.ndarray
    stable: bool

    def as_dict(self) -> dict:
        return {
            "omega_bit": self.omega_bit,
            "friction_torque": self.friction_torque,
            "friction_slope": self.friction_slope,
            "eigenvalues": [[float(z.real), float(z.imag)] for z in self.eigenvalues],
            "stable": self.stable,
        }


def equilibria(plant, scenario, omega_max: float = 1000.0) -> list[Equilibrium]:
    """Every steady sliding state (ω_b > 0) under the open-loop command at ``scenario``.

    In steady state ẋ = 0, so ω_b = g_u·u + g_f·T_c(ω_b) with the DC gains
    g = c_b·(−A)⁻¹·B; velocity-weakening friction can give several roots. Each
    is linearised with the friction slope dT_c/dω at that speed,
    A + B_f·(dT_c/dω)·c_b, and is stable when every eigenvalue has Re < 0.
    """
    sys = plant.linear_part()
    names = list(sys.output_labels)
    cb = sys.C[names.index("omega_bit")]
    try:
        dc = -np.linalg.solve(sys.A, sys.B)
    except np.linalg.LinAlgError:
        raise ConfigError(
            f"plant {plant.name!r}: the linear part is singular (no damping to ground), so steady sliding "
            "speeds are not determined"
        ) from None
    g_u, g_f = cb @ dc
    u = open_loop_command(plant, scenario)
    fr, radius, wob = plant.friction, plant.bit_radius, scenario.wob

    def residual(w):
        return w - g_u * u - g_f * fr.sliding_torque(w, radius, wob)

    grid = np.concatenate([[1e-9], np.geomspace(1e-6, omega_max, 20000)])
    values = residual(grid)
    # Two roots close together (near a fold) hide in one grid cell: add each local
    # extremum of the residual as a bracket point, so both are seen.
    extra = []
    for i in np.flatnonzero(np.diff(np.sign(np.diff(values))) != 0) + 1:
        sign = 1.0 if values[i] < values[i - 1] else -1.0
        found = minimize_scalar(lambda w: sign * residual(w), bounds=(grid[i - 1], grid[i + 1]), method="bounded",
                                options={"xatol": 1e-12})
        extra.append(found.x)
    grid = np.sort(np.concatenate([grid, extra]))
    values = residual(grid)
    roots = []
    for i in np.flatnonzero(np.sign(values[:-1]) * np.sign(values[1:]) <= 0):
        if values[i] == 0.0:
            roots.append(grid[i])
        elif values[i + 1] != 0.0:
            roots.append(brentq(residual, grid[i], grid[i + 1], xtol=1e-14, rtol=1e-15, maxiter=200))
    roots = sorted(set(roots))
    result = []
    for w in roots:
        slope = fr.sliding_slope(w, radius, wob)
        A = sys.A + np.outer(sys.B[:, 1], cb) * slope
        lam = np.linalg.eigvals(A)
        lam = lam[np.lexsort((-lam.imag, -lam.real))]  # rightmost first, positive frequency first
        result.append(Equilibrium(float(w), float(fr.sliding_torque(w, radius, wob)), float(slope), lam,
                                  bool(np.max(lam.real) < 0.0)))
    return result


def with_reference_speed(plant, scenario):
    """``scenario`` with its reference speed ω_D [rad/s]: as given, or — for a torque-driven top drive
    run at the scenario's constant torque without one — the stable steady sliding speed there.

    Several stable states: the fastest (the one the drill string is run for). None: a
    :class:`ConfigError` listing the sliding states and why each does not qualify.
    """
    if scenario.omega_d is not None:
        return scenario
    if plant.top_drive.kind != "torque" or scenario.torque is None:
        raise ConfigError(
            f"scenario {scenario.name!r} has no omega_d: it is derived only for a torque-driven top drive at the "
            f"scenario's torque (plant {plant.name!r} has top_drive.kind = {plant.top_drive.kind!r}); expected omega_d "
            "(or omega_rpm) in the scenario")
    states = equilibria(plant, scenario)
    stable = [e for e in states if e.stable]
    if not stable:
        found = ", ".join(f"{e.omega_bit:.6g} rad/s (unstable)" for e in states) or "none"
        raise ConfigError(
            f"scenario {scenario.name!r}: omega_d not given and no stable steady sliding state exists for plant "
            f"{plant.name!r} at torque = {scenario.torque:g} N·m, wob = {scenario.wob:g} N (sliding states: {found}); "
            "expected omega_d (or omega_rpm) in the scenario")
    speed = max(e.omega_bit for e in stable)
    return replace(scenario, omega_d=speed, omega_d_source=(
        f"derived: the stable steady sliding speed of plant {plant.name!r} at torque = {scenario.torque:g} N·m, "
        f"wob = {scenario.wob:g} N"))


def linear_report(plant, scenario=None, modes: int = 5) -> dict:
    """The ``workbench linear`` answer as plain data.

    Every part that can be computed is; a part that cannot (Hankel singular values of a plant
    with undamped or rigid-body modes, equilibria of a singular linear part) is None, with the
    reason in ``notes``.
    """
    sections = getattr(plant, "sections", ())
    notes = []

    def attempt(key, compute):
        try:
            return compute()
        except ConfigError as exc:
            notes.append(f"{key}: {exc}")
            return None

    hsv = attempt("hankel_singular_values", lambda: [float(s) for s in hankel_singular_values(plant)])
    report = {
        "plant": plant.name,
        "natural_frequencies_hz": [float(f) for f in natural_frequencies(plant, modes)],
        "wave_speed": [s.wave_speed for s in sections] if sections else None,
        "impedance": [s.impedance for s in sections] if sections else None,
        "equilibria": None,
        "hankel_singular_values": hsv,
    }
    if len(sections) == 1:
        report["wave_speed"], report["impedance"] = report["wave_speed"][0], report["impedance"][0]
    if scenario is not None:
        report["scenario"] = scenario.name
        report["equilibria"] = attempt("equilibria", lambda: [e.as_dict() for e in equilibria(plant, scenario)])
    report["notes"] = notes
    return report
