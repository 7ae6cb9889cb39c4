"""The NMPC's default prediction model (issue 14, item 3): a plant of more than a few dozen states is
predicted with its balanced ROM, not itself; asking for the large plant itself warns with the
expected solve time, as one line on the command line."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings

import control
import numpy as np
import pytest

import plants
from controllers import build_controller
from controllers.nmpc_setup import (MAX_DEFAULT_MODEL_STATES, MEASURED_SOLVE_TIME, PoorModelWarning, SlowModelWarning,
                                    expected_solve_time)
from controllers.prediction import PredictionModel
from plants.drive import DriveLimits
from workbench.sim.scenarios import get_scenario

SCENARIO = get_scenario("phase2-stick-slip")
TAU_C = DriveLimits().current_time_constant  # the NMPC's default drive [s]


def _short_run(line: str) -> bool:
    """The command line's warning that a run this short has its metrics over the whole run (not what these
    tests are about: they run 0.1 s to see the NMPC's set-up warnings)."""
    return "shorter than the metrics' 40 s window" in line


def _bit_speed_after_a_torque_step(model, steps: int = 60) -> np.ndarray:
    """ω_b [rad/s] over ``steps`` samples of the prediction model from its steady sliding at 10 rad/s,
    the torque command 2 kN·m above the one that holds it."""
    x, torque = model.steady_state(10.0)
    speeds = []
    for _ in range(steps):
        x = model.step(x, torque + 2000.0)[0]
        speeds.append(float(model.bit_row @ x))
    return np.array(speeds)


@pytest.mark.timeout(240)
def test_a_large_plant_is_predicted_by_its_own_balanced_rom_and_a_small_one_by_itself():
    plant = plants.build_plant("multi-dof", SCENARIO.phase, {"n_dof": 30, "string.length": 1500.0})  # 60 states
    assert plant.linear_part().nstates == 60 > MAX_DEFAULT_MODEL_STATES
    nmpc = build_controller("nmpc", plant, SCENARIO, {})
    d = nmpc.description
    assert d["model_states"] == 16 and d["model_rom"] == {"of": "multi-dof", "order": 16, "channels": "torque"}
    assert "60 states" in d["model_default"] and "order 16" in d["model_default"]
    # The ROM is this plant's, not the catalog's 2000 m string that controller.model = rom reduces: its
    # response to a torque step follows the plant's own full model (max 0.083 rad/s apart over a 4.1 rad/s
    # swing, measured; bound 0.2), while the 2000 m string's full model is 0.87 rad/s away.
    own = PredictionModel.from_plant(plant, SCENARIO.wob, nmpc.dt, nmpc.model.eps, TAU_C)
    catalog = PredictionModel.from_plant(plants.build_plant("multi-dof", SCENARIO.phase, {"n_dof": 30}),
                                         SCENARIO.wob, nmpc.dt, nmpc.model.eps, TAU_C)
    reference = _bit_speed_after_a_torque_step(own)
    assert np.ptp(reference) > 3.0
    assert np.max(np.abs(_bit_speed_after_a_torque_step(nmpc.model) - reference)) < 0.2
    assert np.max(np.abs(_bit_speed_after_a_torque_step(catalog) - reference)) > 0.5
    two = plants.build_plant("two-dof", SCENARIO.phase)
    small = build_controller("nmpc", two, SCENARIO, {}).description
    assert small["model_used"] == two.name and "model_rom" not in small and "model_default" not in small


def test_the_expected_solve_time_interpolates_the_measured_medians_and_brackets_beyond():
    for n, t in MEASURED_SOLVE_TIME:
        assert expected_solve_time(n) == pytest.approx((t, t), rel=1e-12)
    low, high = expected_solve_time(24)  # between the measured 16 and 32: log-log interpolation
    t16, t32 = dict(MEASURED_SOLVE_TIME)[16], dict(MEASURED_SOLVE_TIME)[32]
    assert low == high == pytest.approx(t16 * (t32 / t16) ** (np.log(24 / 16) / np.log(2)), rel=1e-12)
    low, high = expected_solve_time(400)
    t64 = dict(MEASURED_SOLVE_TIME)[64]
    assert low == pytest.approx(t64 * (400 / 64) ** 2.3) and high == pytest.approx(t64 * (400 / 64) ** 3)


@pytest.mark.timeout(240)
def test_asking_for_a_large_plant_itself_warns_with_the_expected_solve_time(tmp_path):
    plant = plants.build_plant("multi-dof", SCENARIO.phase, {"n_dof": 21})  # 42 states
    n = plant.linear_part().nstates
    assert n > MAX_DEFAULT_MODEL_STATES
    with pytest.warns(SlowModelWarning, match=rf"{n} states; expect about {expected_solve_time(n)[0]:.2g} s per solve"):
        nmpc = build_controller("nmpc", plant, SCENARIO, {"model": "plant", "scheme": "converged"})
    assert nmpc.description["model_states"] >= n  # the plant itself
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the real-time iteration does not slow down with the order: no warning
        assert build_controller("nmpc", plant, SCENARIO, {"model": "plant"}).description["model_states"] >= n
    proc = subprocess.run(
        [sys.executable, "-m", "workbench", "simulate", "--plant", "multi-dof", "--set", "n_dof=21", "--scenario", "phase2-stick-slip",
         "--controller", "nmpc", "--set", "controller.model=plant", "--set", "controller.scheme=converged",
         "--duration", "0.1", "--no-plots",
         "--out", str(tmp_path)], capture_output=True, text=True, timeout=200)
    assert proc.returncode == 0, proc.stderr
    warning = [line for line in proc.stderr.splitlines() if "warning" in line and not _short_run(line)]
    assert warning == [f"workbench: warning: controller.model = plant: 'multi-dof' has {n} states; expect about "
                       f"{expected_solve_time(n)[0]:.2g} s per solve against a 0.05 s sample period (its ROM of "
                       f"order 16, the default for more than {MAX_DEFAULT_MODEL_STATES} states, about "
                       f"{dict(MEASURED_SOLVE_TIME)[16] * 1e3:.0f} ms)"], proc.stderr
    metrics = json.loads((tmp_path / "multi-dof" / "metrics.json").read_text())
    assert "model_default" not in json.dumps(metrics)


@pytest.mark.timeout(240)
def test_a_default_rom_that_loses_the_steady_response_warns(tmp_path):
    """Well B's string (damping to ground only through κ = 0.0833 1/s, distributed) turns steadily at
    ω = τ / (ρ·κ·Σ J_i·L_i) = τ / 56.35 N·m·s/rad in any model of it: the full linearisation does (checked
    against that sum), its balanced ROM 16 does not, and the NMPC's default warns; the paper's 200-DOF, whose
    ROM keeps it, does not warn."""
    well_b = plants.build_plant("aarsnes-shor-well-b", None)
    damping = sum(s.density * s.damping * s.polar_moment * s.length for s in well_b.sections)
    assert np.asarray(control.dcgain(well_b.linear_part()))[:2, 0] == pytest.approx([1.0 / damping] * 2, rel=1e-9)
    scenario = get_scenario("aarsnes-shor-startup")
    with pytest.warns(PoorModelWarning, match=r"balanced ROM of order 16, whose steady speed per torque is 100% off"):
        build_controller("nmpc", well_b, scenario, {})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        build_controller("nmpc", plants.build_plant("multi-dof", SCENARIO.phase), SCENARIO, {})
        build_controller("nmpc", well_b, scenario, {"model": "well-b-2dof"})
    proc = subprocess.run(
        [sys.executable, "-m", "workbench", "simulate", "--plant", "aarsnes-shor-well-b", "--scenario",
         "aarsnes-shor-startup", "--controller", "nmpc", "--duration", "0.1", "--no-plots", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=200)
    assert proc.returncode == 0, proc.stderr
    assert [line for line in proc.stderr.splitlines() if "warning" in line and not _short_run(line)] == [
        "workbench: warning: controller.model: 'aarsnes-shor-well-b' has 399 states and is predicted by default with "
        "its balanced ROM of order 16, whose steady speed per torque is 100% off the plant's (balanced truncation "
        "ranked its slow modes low); name a model (controller.model = a catalog plant or a plant file) or raise "
        "controller.model_order"], proc.stderr
