"""``studies/nmpc_minima.py``: replayed from the converged scheme's own warm start, the real-time iteration
reaches IPOPT's minimum where the problem has one (the 2-DOF prediction model on its own plant), so the
partings the script counts on mismatched plants are the NLP's, not the replay's.

The values these tests' docstrings give as measured are, where a test does not set
``controller.friction_smoothing``, the NMPC's with its friction surrogate 0.1 rad/s wide (its default until
2026-12-25); every assertion was checked again at the default since then, 0.5 rad/s."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from controllers.rti import GLOBALIZATIONS, RealTimeIteration

_SPEC = importlib.util.spec_from_file_location(
    "nmpc_minima", Path(__file__).resolve().parents[1] / "studies" / "nmpc_minima.py")
minima = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(minima)


@pytest.mark.timeout(120)
def test_on_its_own_model_the_iteration_reaches_ipopts_minimum_at_every_sample(tmp_path):
    recipe = minima.cases_of("two-dof", "phase2-stick-slip", [0], 1e-12, tmp_path)[0]
    found = minima.census(recipe, duration=10.0)
    assert found["onsets"] == 0  # the NMPC on its own model keeps the bit turning from the start
    # nor does IPOPT from another first barrier parameter part from itself, or fail
    assert found["barrier"] == [] and found["barrier_failed"] == []
    for globalization in GLOBALIZATIONS:
        # 200 samples; the first has no warm start, and every solve succeeds
        assert found[globalization]["compared"] == 199
        assert found[globalization]["partings"] == []
        # measured 2026-12-18: within 2.0e-8 T_n over these 10 s, either globalisation; bound 10x that
        assert found[globalization]["within"] <= 2e-7


@pytest.mark.timeout(120)
def test_on_its_own_model_every_other_start_reaches_ipopts_minimum(tmp_path):
    # where the NLP has one minimum near the plan, the census's other starts reach it too: that none of them
    # reaches IPOPT's point at a parting on a mismatched plant is the NLP's, not a start the iteration cannot use
    recipe = minima.cases_of("two-dof", "phase2-stick-slip", [0], 1e-12, tmp_path)[0]
    _, nmpc, recorder = minima.record(recipe, duration=5.0)
    replayed = [s for s in recorder.samples if s[4] is not None and s[5] is not None]
    assert len(replayed) == 99
    for globalization in GLOBALIZATIONS:
        rti = RealTimeIteration(nmpc.model, nmpc.n, {**nmpc.settings, "rti_globalization": globalization},
                                nmpc.torque_scale)
        for sample in replayed:
            ends = minima.from_starts(rti, sample)
            assert set(ends) == {"shifted", "hold", "mirror", "up", "down"}
            for name, plan in ends.items():
                # measured 2026-12-18 over these 5 s: within 2.9e-8 T_n from every start; bound 10x that
                assert abs(plan[0] - sample[5][0]) <= 3e-7 * nmpc.torque_scale, (name, globalization)


@pytest.mark.timeout(120)
def test_replayed_ipopt_gives_its_own_plan_and_on_its_own_model_another_barrier_start_the_same_point(tmp_path):
    # the census's replay of IPOPT from its recorded warm start is the loop's solve (bit for bit), so where another
    # first barrier parameter reaches another point on a mismatched plant that is IPOPT's path, not the replay
    recipe = minima.cases_of("two-dof", "phase2-stick-slip", [0], 1e-12, tmp_path)[0]
    _, nmpc, recorder = minima.record(recipe, duration=5.0)
    barrier = nmpc.nlp_solver(ipopt_mu_init=minima.MU_INIT)
    replayed = [(s, w) for s, w in zip(recorder.samples, recorder.warm_starts) if w is not None and s[5] is not None]
    assert len(replayed) == 99
    for sample, warm in replayed:
        assert np.array_equal(minima.ipopt_from(nmpc, nmpc.solver, sample, warm), sample[5])
        # measured 2026-12-18 over these 5 s: within 1.5e-9 T_n; bound 2e-8 (13x that)
        assert abs(minima.ipopt_from(nmpc, barrier, sample, warm)[0] - sample[5][0]) <= 2e-8 * nmpc.torque_scale


def test_other_starts_are_the_held_command_the_mirror_and_the_ramps_at_the_rate_limit():
    start = np.array([1.0, 3.0, 6.0, 9.0])
    limits = np.array([-10.0, 10.0, 4.0])  # torque min, max, largest move per sample [N·m]
    starts = minima.other_starts(start, 2.0, limits)
    np.testing.assert_array_equal(starts["hold"], [2.0, 2.0, 2.0, 2.0])
    np.testing.assert_array_equal(starts["mirror"], [3.0, 1.0, -2.0, -5.0])
    np.testing.assert_array_equal(starts["up"], [6.0, 10.0, 10.0, 10.0])
    np.testing.assert_array_equal(starts["down"], [-2.0, -6.0, -10.0, -10.0])
