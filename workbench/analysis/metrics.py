"""Stick–slip and whole-rig metrics (MODEL.md §7, docs/metrics.md): pure functions of a result.

Every metric but ``settling_time`` is evaluated over an analysis window, by
default the last 40 s of the run. Units: rad/s, s, N·m, J; ratios and fractions are dimensionless.
"""

from __future__ import annotations

import math

import numpy as np

from workbench.analysis.fatigue import damage_rates, fatigue_metrics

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
    "tracking_rms_relative",
    "omega_td_oscillation",
    "torque_oscillation",
    "drive_metrics",
    "settling_time",
    "energy_in",
    "solver_metrics",
    "all_metrics",
]

#: The analysis window: metrics are computed over the last 40 s [s] of a run.
DEFAULT_WINDOW = 40.0
#: |ω_bit| below this counts as stuck for ``stick_fraction`` [rad/s].
STICK_SPEED = 0.01
#: The definition of ``ssi`` in words, written beside every reported number.
SSI_DEFINITION = "ssi = (max omega_bit - min omega_bit) / (2 * mean omega_bit) over the window"


def window_mask(result, window: float = DEFAULT_WINDOW) -> np.ndarray:
    """Samples in the last ``window`` seconds of the run."""
    return result.t >= result.t[-1] - window - 1e-9


def ssi(result, window: float = DEFAULT_WINDOW) -> float:
    """Stick–slip severity (max ω_bit − min ω_bit)/(2·mean ω_bit) over the last ``window`` seconds
    (dimensionless); infinite where the bit does not turn forward on average (mean ω_bit <= 0: the formula,
    made for a drilling bit, would give a harmless-looking or negative value)."""
    w = result["omega_bit"][window_mask(result, window)]
    mean = float(np.mean(w))
    return float((np.max(w) - np.min(w)) / (2.0 * mean)) if mean > 0.0 else math.inf


def stick_fraction(result, window: float = DEFAULT_WINDOW) -> float:
    """Fraction of the window with |ω_bit| < 0.01 rad/s."""
    w = result["omega_bit"][window_mask(result, window)]
    return float(np.mean(np.abs(w) < STICK_SPEED))


def omega_bit_peak_ratio(result, window: float = DEFAULT_WINDOW) -> float:
    """max ω_bit / ω_D over the last ``window`` seconds (dimensionless)."""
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


def tracking_rms_relative(result, window: float = DEFAULT_WINDOW) -> float:
    """:func:`tracking_rms` over |ω_D|: the bit's speed error as a fraction of the set-point
    (dimensionless)."""
    return tracking_rms(result, window) / abs(result.omega_d) if result.omega_d != 0.0 else math.inf


def _half_range_over_mean(w: np.ndarray) -> float:
    spread = float(np.max(w) - np.min(w))
    if spread == 0.0:
        return 0.0
    mean = abs(float(np.mean(w)))
    return spread / (2.0 * mean) if mean != 0.0 else math.inf


def omega_td_oscillation(result, window: float = DEFAULT_WINDOW) -> float:
    """The top drive's speed oscillation (max ω_td − min ω_td)/(2·|mean ω_td|) over the window: the bit's
    ``ssi`` formula on the surface speed (dimensionless; 0 for a constant speed, and for a top drive at rest,
    |ω_td| below the bit's stuck speed :data:`STICK_SPEED` throughout, where the ratio would be one of
    round-off; inf if it swings about a zero mean); ``window`` in seconds."""
    w = result["omega_td"][window_mask(result, window)]
    return 0.0 if np.max(np.abs(w)) < STICK_SPEED else _half_range_over_mean(w)


def torque_oscillation(result, window: float = DEFAULT_WINDOW) -> float:
    """The surface torque's oscillation (max − min)/(2·|mean|) of ``torque_surface`` over the window
    (:func:`torque_surface_range` relative to twice the mean torque; dimensionless); ``window`` in seconds."""
    return _half_range_over_mean(result["torque_surface"][window_mask(result, window)])


def drive_metrics(result, window: float = DEFAULT_WINDOW) -> dict:
    """For a run through the drive (``result.drive_limits`` holds its ticks): ``saturation_fraction``, the
    fraction of the window's drive ticks at the torque limit or the dc-motor's voltage limit, and
    ``rate_limit_fraction``, the fraction at the torque-rate limit. Empty for a run without a drive."""
    ticks = result.drive_limits
    if not ticks:
        return {}
    mask = np.asarray(ticks["t"]) >= result.t[-1] - window - 1e-9
    at_limit = np.maximum(ticks["torque_limited"][mask], ticks["voltage_limited"][mask])
    return {"saturation_fraction": float(np.mean(at_limit)),
            "rate_limit_fraction": float(np.mean(ticks["rate_limited"][mask]))}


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
    """For a model-predictive controller (its log has ``solve_time``): solve time median, p95, p99 and max [s]
    over the whole run; ``deadline_misses``, the samples slower than the controller's ``deadline`` (counted as
    failed; 0 without a deadline); ``prediction_friction_unconverged``, the real-time iteration's rollout nodes
    whose implicit friction solve hit its iteration limit (0 for the converged scheme); the samples whose solve did not succeed over the whole run, counted apart for the
    start-up from the stuck bit (``nmpc_failures_startup``: samples before the bit first slips; all of them
    if it never does) and after it (``nmpc_failures``, steady operation); over the
    window, ``nmpc_failure_fraction`` (the fraction of samples whose solve failed) and ``fallback_fraction``
    (the fraction whose command came from the fallback controller or was held, not from an optimised
    plan); and, when the controller logs ``omega_bit_est``, ``estimator_rms_omega_bit``: the RMS of the
    estimate's error against the simulated bit speed over the window [rad/s]. Empty for other controllers."""
    log = result.log
    if "solve_time" not in log:
        return {}
    times = np.asarray(log["solve_time"], dtype=float)
    t = np.asarray(log["t"])
    mask = t >= result.t[-1] - window - 1e-9
    failed = np.asarray(log["success"]) == 0.0
    slipping = np.flatnonzero(np.asarray(result["stuck"]) == 0.0)
    breakaway = result.t[slipping[0]] if slipping.size else math.inf
    startup = t < breakaway
    fallback = np.array([str(s).startswith("fallback") or s == "hold" for s in log["source"]], dtype=bool)
    out = {
        "solve_time_median": float(np.median(times)),
        "solve_time_p95": float(np.percentile(times, 95)),
        "solve_time_p99": float(np.percentile(times, 99)),
        "solve_time_max": float(np.max(times)),
        "deadline_misses": int(np.sum(np.asarray(log["late"], dtype=bool))) if "late" in log else 0,
        "prediction_friction_unconverged": int(np.sum(log["friction_unconverged"])) if "friction_unconverged" in log else 0,
        "nmpc_failures_startup": int(np.sum(failed & startup)),
        "nmpc_failures": int(np.sum(failed & ~startup)),
        "nmpc_failure_fraction": float(np.mean(failed[mask])),
        "fallback_fraction": float(np.mean(fallback[mask])),
    }
    if "omega_bit_est" in log:
        truth = np.interp(t[mask], result.t, result["omega_bit"])
        out["estimator_rms_omega_bit"] = float(np.sqrt(np.mean((np.asarray(log["omega_bit_est"])[mask] - truth) ** 2)))
    return out


def all_metrics(result, window: float = DEFAULT_WINDOW, rates: dict | None = None) -> dict:
    """Every metric of MODEL.md §7 and docs/metrics.md by name (with the fatigue metrics of
    :func:`workbench.analysis.fatigue.fatigue_metrics`, NaN for a plant without cross-sections,
    :func:`drive_metrics` for a run through the drive and :func:`solver_metrics` for an NMPC run), over the
    last ``window`` seconds; ``rates``: the run's :func:`workbench.analysis.fatigue.damage_rates` over that
    window if the caller has them already (else they are computed here); each metric's
    unit is in its own function's docstring and in docs/metrics.md."""
    return {
        "ssi": ssi(result, window),
        "stick_fraction": stick_fraction(result, window),
        "omega_bit_peak_ratio": omega_bit_peak_ratio(result, window),
        "period": period(result, window),
        "torque_surface_range": torque_surface_range(result, window),
        "tracking_rms": tracking_rms(result, window),
        "tracking_rms_relative": tracking_rms_relative(result, window),
        "omega_td_oscillation": omega_td_oscillation(result, window),
        "torque_oscillation": torque_oscillation(result, window),
        "settling_time": settling_time(result),
        "energy_in": energy_in(result, window),
        **fatigue_metrics(damage_rates(result, window) if rates is None else rates),
        **drive_metrics(result, window),
        **solver_metrics(result, window),
    }
