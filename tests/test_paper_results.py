"""The paper's qualitative results (MODEL.md §5) on both fidelities."""

import numpy as np
import pytest

from tests.conftest import FIDELITIES
from workbench.analysis import metrics

START_UP = 30.0  # [s] the paper's start-up transients are over by then (its Figs. 7–18)


@pytest.mark.parametrize("plant_name", FIDELITIES)
@pytest.mark.parametrize("scenario", ["phase1-smooth", "phase2-smooth"])
def test_smooth_scenarios_do_not_stick_after_start_up(run, plant_name, scenario):
    r = run(plant_name, scenario)
    after = r.t > START_UP
    assert np.all(r["stuck"][after] == 0.0)
    assert np.all(r["omega_bit"][after] > 0.5 * r.omega_d)
    assert r.stick_onsets().size == 0 or r.stick_onsets().max() < START_UP
    assert metrics.stick_fraction(r) == 0.0


@pytest.mark.parametrize("plant_name", FIDELITIES)
@pytest.mark.parametrize("scenario", ["phase1-stick-slip", "phase2-stick-slip"])
def test_stick_slip_scenarios_sustain_stick_slip(run, plant_name, scenario):
    r = run(plant_name, scenario)
    window_onsets = r.stick_onsets()[r.stick_onsets() > r.t[-1] - metrics.DEFAULT_WINDOW]
    assert window_onsets.size >= 4  # sticking keeps recurring to the end of the run
    assert metrics.stick_fraction(r) > 0.05
    # "the bit peaks near 2x the surface speed": well above it.
    assert metrics.omega_bit_peak_ratio(r) > 1.8
    assert metrics.ssi(r) > 0.8
