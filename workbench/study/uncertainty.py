"""Uncertain downhole conditions in a study: distributions of plant or scenario keys, sampled by a
low-discrepancy design, and the statistics the report draws from the samples::

    [uncertainty]
    samples = 32                 # cases per (plant, controller, scenario, grid point)
    seed = 7                     # the design's scrambling / permutation seed
    design = "sobol"             # or "lhs" (Latin hypercube); sobol wants a power of 2

    [uncertainty.parameters]
    "friction.mu_static" = { distribution = "uniform", low = 0.7, high = 0.9 }
    wob_kN = { distribution = "truncnormal", mean = 100, std = 15, low = 70, high = 130 }
    "bit.inertia" = { distribution = "lognormal", median = 300, sigma = 0.2 }
    "friction.stribeck_decay" = { distribution = "normal", mean = 0.9, std = 0.05 }

Each sample is a set of overrides like a grid point's (a scenario key or a plant parameter), applied on
top of the grid point, and a case of its own (its id covers the sampled values: resume, ``--jobs`` and
Dask work as for any case). The points come from :mod:`scipy.stats.qmc` (scrambled Sobol or Latin
hypercube, seeded) in the unit cube, mapped through each distribution's inverse CDF; the same file and
seed give the same samples.

The report's statistics (:func:`stick_slip_probability`, :func:`rank_correlations`): the probability of
stick–slip (ssi at or above the verdict's threshold) with its Wilson score interval, percentiles of ssi,
and Spearman rank correlations of each uncertain parameter with ssi (which parameters drive it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats
from scipy.stats import qmc

from plants.validation import ConfigError, check_keys, require_finite, require_integer, require_positive

__all__ = ["Parameter", "Uncertainty", "parse_uncertainty", "draw", "wilson_interval", "stick_slip_probability",
           "percentiles", "rank_correlations", "DISTRIBUTIONS", "DESIGNS", "SAMPLE_KEY", "BANDS"]

#: distribution → its required parameters (uniform and truncnormal need low < high; normal and
#: truncnormal std > 0; lognormal median > 0, sigma > 0: ln X ~ N(ln median, sigma²)).
DISTRIBUTIONS = {
    "uniform": ("low", "high"),
    "normal": ("mean", "std"),
    "truncnormal": ("mean", "std", "low", "high"),
    "lognormal": ("median", "sigma"),
}
#: The low-discrepancy designs.
DESIGNS = ("sobol", "lhs")
#: The percentiles the report gives of each metric over a point's samples.
BANDS = (5, 50, 95)
#: The grid key that numbers a case's sample (0..samples−1).
SAMPLE_KEY = "sample"


@dataclass(frozen=True)
class Parameter:
    """One uncertain key (a scenario key or a plant parameter, as ``--set`` takes it) and its distribution."""

    key: str
    distribution: str
    values: tuple  # ((name, number), ...) in DISTRIBUTIONS order

    @property
    def label(self) -> str:
        """The parameter as the reports write it, e.g. ``wob_kN ~ uniform(low=40, high=110)``."""
        return f"{self.key} ~ {self.distribution}({', '.join(f'{n}={v:g}' for n, v in self.values)})"

    def frozen(self):
        """The scipy.stats frozen distribution."""
        p = dict(self.values)
        if self.distribution == "uniform":
            return stats.uniform(loc=p["low"], scale=p["high"] - p["low"])
        if self.distribution == "normal":
            return stats.norm(loc=p["mean"], scale=p["std"])
        if self.distribution == "truncnormal":
            a, b = (p["low"] - p["mean"]) / p["std"], (p["high"] - p["mean"]) / p["std"]
            return stats.truncnorm(a, b, loc=p["mean"], scale=p["std"])
        return stats.lognorm(s=p["sigma"], scale=p["median"])


@dataclass(frozen=True)
class Uncertainty:
    """The ``[uncertainty]`` table: ``parameters``, ``samples`` per point, ``seed`` and ``design``."""

    parameters: tuple[Parameter, ...]
    samples: int
    seed: int
    design: str

    @property
    def keys(self) -> tuple[str, ...]:
        """The uncertain keys, in the file's order."""
        return tuple(p.key for p in self.parameters)


def _parameter(where: str, key: str, table) -> Parameter:
    where = f"{where}.parameters.{key}"
    if not isinstance(table, dict) or "distribution" not in table:
        raise ConfigError(f"{where}: expected a table with distribution = one of {', '.join(DISTRIBUTIONS)}")
    name = table["distribution"]
    if name not in DISTRIBUTIONS:
        raise ConfigError(f"{where}.distribution = {name!r}: unknown; expected one of {', '.join(DISTRIBUTIONS)}")
    needed = DISTRIBUTIONS[name]
    check_keys(where, table, ("distribution", *needed), ())
    values = {n: require_finite(f"{where}.{n}", table[n]) for n in needed}
    for n in ("std", "sigma", "median"):
        if n in values:
            require_positive(f"{where}.{n}", values[n])
    if "low" in values and not values["low"] < values["high"]:
        raise ConfigError(f"{where}: low = {values['low']!r} is not below high = {values['high']!r}")
    return Parameter(key, name, tuple((n, values[n]) for n in needed))


def parse_uncertainty(path, table) -> Uncertainty:
    """The validated ``[uncertainty]`` table of the study file ``path`` (errors name the file and key)."""
    where = f"{path}: uncertainty"
    check_keys(where, table, ("samples", "parameters"), ("seed", "design"))
    samples = require_integer(f"{where}.samples", table["samples"], 2)
    seed = require_integer(f"{where}.seed", table.get("seed", 0), 0)
    design = table.get("design", "sobol")
    if design not in DESIGNS:
        raise ConfigError(f"{where}.design = {design!r}: unknown; expected one of {', '.join(DESIGNS)}")
    if design == "sobol" and samples & (samples - 1):
        raise ConfigError(f"{where}.samples = {samples}: a Sobol design needs a power of 2 (its balance properties); "
                          "expected 2, 4, 8, ... or design = \"lhs\"")
    parameters = table["parameters"]
    if not isinstance(parameters, dict) or not parameters:
        raise ConfigError(f"{where}.parameters: expected a non-empty table of KEY = {{ distribution = ..., ... }}")
    if SAMPLE_KEY in parameters:
        raise ConfigError(f"{where}.parameters.{SAMPLE_KEY}: a reserved name (it numbers the samples)")
    return Uncertainty(tuple(_parameter(where, k, v) for k, v in parameters.items()), samples, seed, design)


def draw(uncertainty: Uncertainty) -> list[tuple]:
    """The samples, each ((key, value), ...) in the parameters' order: the design's points in the unit cube
    mapped through each distribution's inverse CDF (floats)."""
    d = len(uncertainty.parameters)
    if uncertainty.design == "sobol":
        unit = qmc.Sobol(d, scramble=True, seed=uncertainty.seed).random(uncertainty.samples)
    else:
        unit = qmc.LatinHypercube(d, seed=uncertainty.seed).random(uncertainty.samples)
    columns = [p.frozen().ppf(unit[:, j]) for j, p in enumerate(uncertainty.parameters)]
    return [tuple((p.key, float(columns[j][i])) for j, p in enumerate(uncertainty.parameters))
            for i in range(uncertainty.samples)]


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (``successes`` of ``n``) at ``confidence``."""
    if n <= 0:
        raise ValueError(f"wilson_interval: n = {n}: expected at least one trial")
    z = stats.norm.ppf(0.5 + confidence / 2.0)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def percentiles(values, q=BANDS) -> tuple[float, ...]:
    """The ``q`` percentiles of ``values`` with NaN (cases that did not run) left out, as sample values
    (the empirical inverse CDF: an infinite ssi stays one); NaN for each if none is left."""
    values = np.asarray(values, dtype=float)
    values = values[~np.isnan(values)]
    if values.size == 0:
        return tuple(math.nan for _ in q)
    return tuple(float(v) for v in np.percentile(values, q, method="inverted_cdf"))


def stick_slip_probability(ssi, threshold: float) -> dict:
    """Over one point's samples (their ssi; NaN = a case that did not run, left out and counted): the number
    of samples, how many stick–slip (ssi >= ``threshold``, an infinite ssi included), the probability and its
    95 % Wilson interval, and the 5th, 50th and 95th percentiles of ssi (empirical: sample values)."""
    values = np.asarray(ssi, dtype=float)
    ran = values[~np.isnan(values)]
    out = {"samples": int(values.size), "missing": int(values.size - ran.size)}
    if ran.size == 0:
        return {**out, "stick_slip": 0, "probability": math.nan, "low": math.nan, "high": math.nan,
                "ssi_p5": math.nan, "ssi_p50": math.nan, "ssi_p95": math.nan}
    k = int(np.sum(ran >= threshold))
    low, high = wilson_interval(k, ran.size)
    p5, p50, p95 = percentiles(ran, (5, 50, 95))
    return {**out, "stick_slip": k, "probability": k / ran.size, "low": low, "high": high,
            "ssi_p5": p5, "ssi_p50": p50, "ssi_p95": p95}


def rank_correlations(samples: dict, ssi) -> dict:
    """Spearman's rank correlation of each uncertain parameter's sampled values with ssi over one point's
    samples (``samples``: key → values; NaN ssi left out); NaN where either side is constant."""
    y = np.asarray(ssi, dtype=float)
    keep = ~np.isnan(y)
    out = {}
    for key, values in samples.items():
        x = np.asarray(values, dtype=float)[keep]
        if keep.sum() < 3 or np.ptp(x) == 0.0 or np.ptp(np.where(np.isinf(y[keep]), 1e300, y[keep])) == 0.0:
            out[key] = math.nan
        else:
            out[key] = float(stats.spearmanr(x, y[keep]).statistic)
    return out
