"""Closed-loop stability of the NMPC (issue 12, item 4): its first move linearised at the model's
steady state by central differences of converged solves, the estimator linearised there too (the
true state, or the EKF with its steady gain), closed with the plant and the drive's current loop.
Checked against the nonlinear closed loop: a 0.1 rad/s reference step after 35 s of smooth drilling
on the 2-DOF (the same run without the step subtracted).

The values these tests' docstrings give as measured are, where a test does not set
``controller.friction_smoothing``, the NMPC's with its friction surrogate 0.1 rad/s wide (its default until
2026-12-25); every assertion was checked again at the default since then, 0.5 rad/s."""

from dataclasses import replace

import control
import numpy as np
import pytest

import plants
from controllers import build_controller
from workbench.analysis.stability import nmpc_closed_loop
from workbench.cli import main
from workbench.sim.loop import simulate
from workbench.sim.scenarios import get_scenario

STEP_AT, STEP, PERIOD = 35.0, 0.1, 0.05


def _decay_rate(t, y):
    """Exponential decay rate [1/s] of |y − y_end| fitted over 1–8 s after the step."""
    d = np.abs(y - y[-1])
    m = (t > 1.0) & (t < 8.0) & (d > 0)
    return -np.polyfit(t[m], np.log(d[m]), 1)[0]


@pytest.mark.slow
@pytest.mark.timeout(300)
@pytest.mark.parametrize("estimator", ["true", "ekf"])
def test_linearised_nmpc_predicts_the_step_response(estimator):
    """The linearised loop's response to the step equals the nonlinear one's to 2e-3 RMS (measured
    4.0e-4 true state, 3.8e-4 EKF) and its decay rate to 1 % (measured 0.14 %, 0.12 %)."""
    scenario = replace(get_scenario("phase2-smooth"), duration=50.0)
    plant = plants.build_plant("two-dof", 2)
    settings = {"estimator": estimator}
    runs = [simulate(plant, scenario, build_controller("nmpc", plant, scenario, settings),
                     reference=lambda t, s=s: scenario.omega_d + (s if t >= STEP_AT - 1e-9 else 0.0))
            for s in (0.0, STEP)]
    after = runs[0].t >= STEP_AT - 1e-9
    assert max(r["stuck"][after].max() for r in runs) == 0.0
    response = (runs[1]["omega_bit"][after] - runs[0]["omega_bit"][after])[:: round(PERIOD / 0.01)]
    closed, _ = nmpc_closed_loop(plant, scenario, build_controller("nmpc", plant, scenario, settings))
    t = np.arange(len(response)) * PERIOD
    predicted = np.asarray(control.forced_response(closed, t, np.full(len(t), STEP)).outputs[
        list(closed.output_labels).index("omega_bit")])
    rms = np.sqrt(np.mean((response - predicted) ** 2)) / np.sqrt(np.mean(predicted**2))
    assert rms < 2e-3, rms
    assert _decay_rate(t, response) == pytest.approx(_decay_rate(t, predicted), rel=1e-2)


@pytest.mark.timeout(120)
def test_stability_command_reports_the_nmpc(capsys):
    """`workbench stability --controller nmpc` gives the same report as for the linear controllers."""
    import json

    assert main(["stability", "--plant", "two-dof", "--scenario", "phase2-smooth", "--controller", "nmpc", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["stable"] and 0.0 < report["spectral_radius"] < 1.0
    assert report["least_damping_ratio"] > 0.0 and report["torsional_modes"] and report["gain_margin"] > 1.0
