"""A trial's objectives and constraints from its design cases (pure functions).

A design case is a record ``{"plant", "scenario", "grid": {key: value}, "metrics": {name: value}}``. An
objective is a metric taken over the design cases by a measure — ``worst`` (the largest), ``mean``, or
``cvar`` (the mean of the largest ⌈α·n⌉ values: the conditional value at risk at level α) — or the probability
of stick–slip (:data:`~workbench.tune.spec.PROBABILITY`), which is first taken per design point (plant,
scenario, grid point: the fraction of its uncertainty samples with ssi at or above the threshold) and then by
the measure over the points.

Constraints are returned as violations, ``<= 0`` where one holds: a metric bound ``b`` gives worst/b − 1
(worst − b if b = 0), a lower bound ``m`` on a margin gives m/margin − 1 (0 − 1 where the margin is infinite:
the loop gain never reaches 1, or its phase never −180°), and an unstable linearised loop violates each margin
by its spectral radius.
"""

from __future__ import annotations

import math

import numpy as np

from workbench.study.uncertainty import SAMPLE_KEY
from workbench.tune.spec import PROBABILITY, Objective

__all__ = ["measure", "point_probabilities", "objective_values", "metric_bounds", "margin_violations", "dominated"]


def measure(values, how: str, alpha: float = 0.25) -> float:
    """``values`` taken by ``how`` (worst | mean | cvar with tail fraction ``alpha``); NaN values raise."""
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        raise ValueError("no values to measure")
    if np.isnan(x).any():
        raise ValueError(f"{int(np.isnan(x).sum())} of {x.size} values are NaN")
    if how == "worst":
        return float(x.max())
    if how == "mean":
        return float(x.mean())
    tail = max(1, math.ceil(alpha * x.size))
    return float(np.sort(x)[-tail:].mean())


def point_probabilities(cases: list[dict], threshold: float) -> dict:
    """{(plant, scenario, grid point without the sample number): fraction of its cases with ssi >= threshold}."""
    counts: dict = {}
    for case in cases:
        point = (case["plant"], case["scenario"], tuple(sorted((k, v) for k, v in case["grid"].items() if k != SAMPLE_KEY)))
        hits, total = counts.get(point, (0, 0))
        counts[point] = (hits + (case["metrics"]["ssi"] >= threshold), total + 1)
    return {point: hits / total for point, (hits, total) in counts.items()}


def _values(cases: list[dict], name: str, threshold: float) -> list[float]:
    if name == PROBABILITY:
        return list(point_probabilities(cases, threshold).values())
    missing = [c for c in cases if name not in c["metrics"]]
    if missing:
        raise ValueError(f"metric {name!r} is not in the results of {len(missing)} of {len(cases)} design cases")
    return [c["metrics"][name] for c in cases]


def objective_values(cases: list[dict], objective: Objective, threshold: float) -> tuple[float, ...]:
    """Every objective of ``objective`` (the primary first) over the design ``cases``; ``threshold`` the ssi at
    which a case counts as stick–slip."""
    return tuple(measure(_values(cases, name, threshold), objective.measure, objective.alpha) for name in objective.names)


def metric_bounds(cases: list[dict], bounds: dict) -> dict:
    """{metric: (worst over the cases, violation)} for upper ``bounds`` {metric: bound}."""
    out = {}
    for name, bound in bounds.items():
        worst = measure(_values(cases, name, math.inf), "worst")
        out[name] = (worst, worst / bound - 1.0 if bound > 0 else worst - bound)
    return out


def margin_violations(reports: list[dict], minimum: dict) -> dict:
    """{margin: (least over the linearised loops, violation)} for lower bounds ``minimum`` {"gain_margin": factor,
    "phase_margin_deg": deg} over stability ``reports`` (:func:`workbench.analysis.stability.stability_report`);
    an infinite margin is reported as inf."""
    keys = {"gain_margin": "gain_margin", "phase_margin_deg": "phase_margin"}
    out = {}
    for name, low in minimum.items():
        least, violation = math.inf, -math.inf
        for report in reports:
            value = report[keys[name]]
            value = math.inf if value is None else value
            if not report["stable"]:
                v = report["spectral_radius"]
            elif value <= 0.0:
                v = 1.0
            else:
                v = low / value - 1.0
            least, violation = min(least, value), max(violation, v)
        out[name] = (least, violation)
    return out


def dominated(points: np.ndarray) -> np.ndarray:
    """For rows of objective values (all minimised): True where another row is no worse in every objective and
    better in one."""
    points = np.asarray(points, dtype=float)
    out = np.zeros(len(points), dtype=bool)
    for i, p in enumerate(points):
        out[i] = bool(np.any(np.all(points <= p, axis=1) & np.any(points < p, axis=1)))
    return out
