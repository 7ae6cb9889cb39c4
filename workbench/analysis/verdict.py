"""A run's verdict over the whole rig: which criteria its metrics fail (docs/metrics.md, "Verdict").

A run passes when no criterion fails. Each criterion compares one metric of
:func:`workbench.analysis.metrics.all_metrics` with a threshold; the run fails
the criterion when the metric is at or above it. A criterion whose metric the
run does not have (no drive for an open-loop run, no solver for a linear
controller) does not apply and does not fail. Pure functions of the metrics:
a study's verdicts are recomputed from its stored metrics whenever its
thresholds (a study file's ``[verdict]`` table) change.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from plants.validation import require_positive

__all__ = ["Criterion", "CRITERIA", "Thresholds", "applies", "failures", "verdict", "PASS"]

#: The verdict of a run that fails no criterion.
PASS = "pass"


@dataclass(frozen=True)
class Criterion:
    """``name`` as the verdict names it, the part of the rig it judges, and its metric (also the
    :class:`Thresholds` field that sets its threshold)."""

    name: str
    part: str
    metric: str


#: The whole-rig verdict's criteria, in report order: name, the part of the rig it judges, its metric.
CRITERIA = (
    Criterion("stick-slip", "bit", "ssi"),
    Criterion("poor tracking", "bit", "tracking_rms_relative"),
    Criterion("top-drive oscillation", "top drive", "omega_td_oscillation"),
    Criterion("torque oscillation", "string", "torque_oscillation"),
    Criterion("torque saturation", "actuator", "saturation_fraction"),
    Criterion("rate limiting", "actuator", "rate_limit_fraction"),
    Criterion("solver failures", "controller", "nmpc_failure_fraction"),
    Criterion("fallback", "controller", "fallback_fraction"),
)


@dataclass(frozen=True)
class Thresholds:
    """The threshold of each criterion, by its metric; a run fails where metric >= threshold.

    Defaults and why:

    - ``ssi`` 0.15: the bit's speed swinging ±15 % about its mean; the mitigation criterion the
      workbench has always used (field reports use SSI with thresholds of this order, REFERENCES.md §4).
    - ``tracking_rms_relative`` 0.20: the bit's RMS speed error a fifth of the set-point. A soft
      controller's slow integral may leave the bit ~10 % off the set-point over the window (soft-speed
      on the 200-DOF in phase 2: 12–13 %); a fifth is a deficit the driller sees on the rate of penetration.
    - ``omega_td_oscillation`` 0.15: the top drive's speed ±15 % about its mean, the bit's scale applied
      at the surface, where the driller's rpm readout and the drive's protection see it. A soft
      controller that damps the wave moves the top drive a few percent (at most 5 % in ``make demo``).
    - ``torque_oscillation`` 0.25: the surface torque ±25 % about its mean. Above the residue of the
      start-up wave that a stiff top drive still shows in the window in a smooth scenario (up to ±18 %
      open loop in ``make demo``), below sustained oscillation (±55 %) and stick–slip (±65–110 %).
    - ``saturation_fraction`` 0.05: 5 % of the window at the torque (or voltage) limit: a drive that
      rides its limit has no authority left to damp a wave.
    - ``rate_limit_fraction`` 0.05: 5 % of the window moving the torque at the rate limit, likewise.
    - ``nmpc_failure_fraction`` 0.05: one solve in twenty failing in steady operation; a failure the
      NMPC's own shifted plan covers costs little, so this bound is the looser of the two.
    - ``fallback_fraction`` 0.02: 2 % of the window commanded by the fallback controller (or held): then
      another controller, not the NMPC being judged, is steering the rig.
    """

    ssi: float = 0.15
    tracking_rms_relative: float = 0.20
    omega_td_oscillation: float = 0.15
    torque_oscillation: float = 0.25
    saturation_fraction: float = 0.05
    rate_limit_fraction: float = 0.05
    nmpc_failure_fraction: float = 0.05
    fallback_fraction: float = 0.02

    def __post_init__(self) -> None:
        for f in fields(self):
            require_positive(f"verdict.{f.name}", getattr(self, f.name))


def applies(value) -> bool:
    """Whether a criterion applies to a run whose metric is ``value`` (None or NaN: the run lacks it)."""
    return value is not None and not math.isnan(float(value))


def _fails(value, threshold: float) -> bool:
    return applies(value) and float(value) >= threshold


def failures(metrics: dict, thresholds: Thresholds = Thresholds()) -> tuple[str, ...]:
    """The names of the criteria (in :data:`CRITERIA` order) that ``metrics`` fail; a metric missing or NaN
    does not apply."""
    return tuple(c.name for c in CRITERIA if _fails(metrics.get(c.metric), getattr(thresholds, c.metric)))


def verdict(metrics: dict, thresholds: Thresholds = Thresholds()) -> str:
    """:data:`PASS`, or the failed criteria's names joined by ", "."""
    failed = failures(metrics, thresholds)
    return ", ".join(failed) if failed else PASS
