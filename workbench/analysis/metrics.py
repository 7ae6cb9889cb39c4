"""Stick–slip metrics (MODEL.md §7): pure functions of a result.

Every metric but ``settling_time`` is evaluated over an analysis window, by
default the last 40 s of the run. Units: rad/s, s, N·m, J.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "DEFAULT_WINDOW",
    "STICK_SPEED",
    "SSI_DEFINITION",
    "window_mask",
    "ssi",
    "stick_fraction",
    "omega_bit_peak_ratio",
    "period",
    "torque_surface_range",
    "tracking_rms",
    "settling_time",
    "energy_in",
    "solver_metrics",
    "all_metrics",
]

DEFAULT_WINDOW = 40.0
#: |ω_bit| below this counts as stuck for ``stick_fraction`` [rad/s].
STICK_SPEED = 0.01
SSI_DEFINITION = "ssi = (max omega_bit - min omega_bit) / (2 * mean omega_bit) over the window"


def window_mask(result, window: float = DEFAULT_WINDOW) -> np.ndarray:
    """Samples in the last ``window`` seconds of the run."""
    return result.t >= result.t[-1] - window - 1e-9


def ssi(result, window: float = DEFAULT_WINDOW) -> float:
    """Stick–slip severity (max ω_bit − min ω_bit)/(2·mean ω_bit) over the window."""
    w = result["omega_bit"][window_mask(result, window)]
    mean = float(np.mean(w))
    return float((np.max(w) - np.min(w)) / (2.0 * mean)) if mean != 0.0 else math.inf


def stick_fraction(result, window: float = DEFAULT_WINDOW) -> float:
    """Fraction of the window with |ω_bit| < 0.01 rad/s."""
    w = result["omega_bit"][window_mask(result, window)]
    return float(np.mean(np.abs(w) < STICK_SPEED))


def omega_bit_peak_ratio(result, window: float = DEFAULT_WINDOW) -> float:
    """max ω_bit / ω_D over the window."""
    w = result["omega_bit"][window_mask(result, window)]
    return float(np.max(w) / result.omega_d)


def period(result, window: float = DEFAULT_WINDOW) -> float:
    """Mean time between stick onsets in the window [s] (NaN with fewer than two).

    Onsets are the simulator's located events (exact within the step).
    """
    onsets = result.stick_onsets()
    onsets = onsets[onsets >= result.t[-1] - window]
    if len(onsets) < 2:
        return math.nan
    return float((onsets[-1] - onsets[0]) / (len(onsets) - 1))


def torque_surface_range(result, window: float = DEFAULT_WINDOW) -> float:
    """max − min of the string torque below the top drive over the window [N·m]."""
    w = result["torque_surface"][window_mask(result, window)]
    return float(np.max(w) - np.min(w))


def tracking_rms(result, window: float = DEFAULT_WINDOW) -> float:
    """RMS of ω_bit − ω_D over the window [rad/s]."""
    w = result["omega_bit"][window_mask(result, window)]
    return float(np.sqrt(np.mean((w - result.omega_d) ** 2)))


def settling_time(result, tolerance: float = 0.05) -> float:
    """First time after which |ω_bit − ω_D| <= tolerance·ω_D for the rest of the run [s] (inf if never)."""
    outside = np.abs(result["omega_bit"] - result.omega_d) > tolerance * abs(result.omega_d)
    if not outside.any():
        return float(result.t[0])
    last = int(np.flatnonzero(outside)[-1])
    return float(result.t[last + 1]) if last + 1 < len(result.t) else math.inf


def energy_in(result, window: float = DEFAULT_WINDOW) -> float:
    """Work done by the top drive on the main shaft over the window, ∫ T_td·ω_td dt [J]."""
    mask = window_mask(result, window)
    power = result["torque_td"][mask] * result["omega_td"][mask]
    return float(np.trapezoid(power, result.t[mask]))


def solver_metrics(result, window: float = DEFAULT_WINDOW) -> dict:
    """For a model-predictive controller (its log has ``solve_time``): solve time median, p95 and max [s]
    over the whole run, ``nmpc_failures`` (samples whose solve did not succeed), and, when the
    controller logs ``omega_bit_est``, ``estimator_rms_omega_bit``: the RMS of the estimate's error
    against the simulated bit speed over the window [rad/s]. Empty for other controllers."""
    log = result.log
    if "solve_time" not in log:
        return {}
    times = np.asarray(log["solve_time"], dtype=float)
    out = {
        "solve_time_median": float(np.median(times)),
        "solve_time_p95": float(np.percentile(times, 95)),
        "solve_time_max": float(np.max(times)),
        "nmpc_failures": int(np.sum(np.asarray(log["success"]) == 0.0)),
    }
    if "omega_bit_est" in log:
        t = np.asarray(log["t"])
        mask = t >= result.t[-1] - window - 1e-9
        truth = np.interp(t[mask], result.t, result["omega_bit"])
        out["estimator_rms_omega_bit"] = float(np.sqrt(np.mean((np.asarray(log["omega_bit_est"])[mask] - truth) ** 2)))
    return out


def all_metrics(result, window: float = DEFAULT_WINDOW) -> dict:
    """Every metric of MODEL.md §7 by name (and :func:`solver_metrics` for an NMPC run)."""
    return {
        "ssi": ssi(result, window),
        "stick_fraction": stick_fraction(result, window),
        "omega_bit_peak_ratio": omega_bit_peak_ratio(result, window),
        "period": period(result, window),
        "torque_surface_range": torque_surface_range(result, window),
        "tracking_rms": tracking_rms(result, window),
        "settling_time": settling_time(result),
        "energy_in": energy_in(result, window),
        **solver_metrics(result, window),
    }
