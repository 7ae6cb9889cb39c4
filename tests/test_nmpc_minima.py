"""``studies/nmpc_minima.py``: replayed from the converged scheme's own warm start, the real-time iteration
reaches IPOPT's minimum where the problem has one (the 2-DOF prediction model on its own plant), so the
partings the script counts on mismatched plants are the NLP's, not the replay's."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from controllers.rti import GLOBALIZATIONS

_SPEC = importlib.util.spec_from_file_location(
    "nmpc_minima", Path(__file__).resolve().parents[1] / "studies" / "nmpc_minima.py")
minima = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(minima)


@pytest.mark.timeout(120)
def test_on_its_own_model_the_iteration_reaches_ipopts_minimum_at_every_sample(tmp_path):
    recipe = minima.cases_of("two-dof", "phase2-stick-slip", [0], 1e-12, tmp_path)[0]
    found = minima.census(recipe, duration=10.0)
    assert found["onsets"] == 0  # the NMPC on its own model keeps the bit turning from the start
    for globalization in GLOBALIZATIONS:
        # 200 samples; the first has no warm start, and every solve succeeds
        assert found[globalization]["compared"] == 199
        assert found[globalization]["partings"] == []
        # measured 2026-12-18: within 2.0e-8 T_n over these 10 s, either globalisation; bound 10x that
        assert found[globalization]["within"] <= 2e-7
