"""Convergence in the time step: halving dt changes the metrics by less than 5e-5 (the issue asked < 0.5 %).

The linear part is exact; the friction is a first-order hold with an implicit
end value and located transitions, so the scheme is second order: measured
changes between dt = 2 ms and 1 ms are at most 8.2e-6 relative for the peak ratio and
period and 0 for the stick fraction (10 ms samples).
"""

import pytest

from tests.conftest import FIDELITIES
from workbench.analysis import metrics


@pytest.mark.parametrize("plant_name", FIDELITIES)
def test_halving_the_step_changes_metrics_below_half_a_percent(run, plant_name):
    coarse, fine = run(plant_name, "phase2-stick-slip", 2e-3), run(plant_name, "phase2-stick-slip", 1e-3)
    for metric in (metrics.omega_bit_peak_ratio, metrics.stick_fraction, metrics.period):
        a, b = metric(coarse), metric(fine)
        # Measured: at most 8.2e-6 relative (200-DOF peak ratio), 0 for the stick fraction; bound 5e-5
        # (6x). A first-order scheme (or a misplaced transition) changes them by ~1e-3.
        assert abs(a - b) <= 5e-5 * abs(b), (metric.__name__, a, b)
