"""Convergence in the time step (issue: halving dt changes the metrics by < 0.5 %).

The linear part is exact; the friction is a first-order hold with an implicit
end value and located transitions, so the scheme is second order: measured
changes between dt = 2 ms and 1 ms are below 0.002 % for the peak ratio and
period and 0 for the stick fraction (10 ms samples).
"""

import pytest

from tests.conftest import FIDELITIES
from workbench import metrics


@pytest.mark.parametrize("plant_name", FIDELITIES)
def test_halving_the_step_changes_metrics_below_half_a_percent(run, plant_name):
    coarse, fine = run(plant_name, "phase2-stick-slip", 2e-3), run(plant_name, "phase2-stick-slip", 1e-3)
    for metric in (metrics.omega_bit_peak_ratio, metrics.stick_fraction, metrics.period):
        a, b = metric(coarse), metric(fine)
        assert abs(a - b) <= 0.005 * abs(b), (metric.__name__, a, b)
