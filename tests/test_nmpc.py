"""The NMPC (issue 5): its prediction model, closed loops on the 2-DOF, estimator, fallback path.

The values these tests' docstrings give as measured are, where a test does not set
``controller.friction_smoothing``, the NMPC's with its friction surrogate 0.1 rad/s wide (its default until
2026-12-25); every assertion was checked again at the default since then, 0.5 rad/s."""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import pytest

import plants
from controllers import build_controller
from controllers.prediction import PredictionModel, surrogate_friction
from workbench.analysis.metrics import all_metrics
from workbench.sim.loop import simulate
from workbench.sim.scenarios import get_scenario

#: After this the closed loop has left its start-up (the bit breaks away within ~7 s in every case) [s].
START_UP = 10.0


@lru_cache(maxsize=None)
def nmpc_run(scenario_name: str, estimator: str, duration: float = 60.0, scheme: str = "converged",
             max_iter: int | None = None, **extra):
    """The NMPC on the 2-DOF predicting with itself; the converged scheme unless ``scheme`` says otherwise (the
    real-time iteration's own tests are in tests/test_rti.py), at its default iteration limit unless given;
    ``extra``: further ``controller.*`` settings."""
    scenario = get_scenario(scenario_name)
    plant = plants.build_plant("two-dof", scenario.phase)
    settings = {"estimator": estimator, "scheme": scheme, **extra}
    if max_iter is not None:
        settings["max_iter"] = max_iter
    controller = build_controller("nmpc", plant, scenario, settings)
    return simulate(plant, scenario, controller, duration=duration)


def test_surrogate_friction_converges_to_the_exact_law():
    """T̃_f is odd, bounded by T_s, and tends to T_c(ω)·sgn ω for |ω| >= 0.05 rad/s as ε → 0."""
    law = plants.FrictionLaw()
    t_s, t_c = law.static_torque(0.2, 1e5), law.coulomb_torque(0.2, 1e5)
    omega = np.concatenate([-np.geomspace(0.05, 30, 200), np.geomspace(0.05, 30, 200)])
    exact = law.sliding_torque(omega, 0.2, 1e5) * np.sign(omega)
    errors = []
    for eps in (0.1, 0.01, 0.001):
        smooth = surrogate_friction(omega, t_s, t_c, law.stribeck_decay, eps)
        assert np.allclose(smooth[:200], -smooth[200:], rtol=0, atol=1e-9 * t_s)  # odd
        assert np.all(np.abs(smooth) <= t_s * (1 + 1e-12))
        errors.append(np.max(np.abs(smooth - exact)) / t_s)
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 1e-3  # at ε = 1 mrad/s: within 0.1 % of T_s everywhere beyond 50 ε


@lru_cache(maxsize=None)
def _slipping_reference():
    """The torque-driven Navarro-López model from rest at a fine step, states every 0.1 s
    (the bit slips from ~1 s on, between 2.3 and 3.5 rad/s over 10–12 s)."""
    scenario = get_scenario("navarro-lopez-smooth")
    plant = plants.build_plant("navarro-lopez-2dof", None)
    result = simulate(plant, scenario, duration=14.0, dt=2.5e-4, record_states=True, record_interval=0.1)
    return plant, scenario, result


def test_prediction_interval_is_second_order_accurate():
    """From the simulated state at 10 s, 2 s of prediction (constant torque, ε = 1e-4 rad/s) follow the
    exact simulator: the largest bit-speed error at the 0.1 s samples falls by more than 3 per halving of
    the interval (4 for a second-order friction hold; measured 4.9 and 7.6) and is below 1e-4 rad/s at
    25 ms (measured 1.9e-5, about 4e-6·ω_D)."""
    plant, scenario, result = _slipping_reference()
    i0 = 100
    assert np.all(result["omega_bit"][i0:i0 + 21] > 1.0)  # slipping throughout
    errors = []
    for dt in (0.1, 0.05, 0.025):
        model = PredictionModel.from_plant(plant, scenario.wob, dt, 1e-4, 0.02)
        x, per, worst = result.states[i0], round(0.1 / dt), 0.0
        for k in range(round(2.0 / dt)):
            x = model.step(x, scenario.torque)[0]
            if (k + 1) % per == 0:
                worst = max(worst, abs(model.output("omega_bit", x) - result["omega_bit"][i0 + (k + 1) // per]))
        errors.append(worst)
    assert errors[-1] < 1e-4
    assert errors[0] / errors[1] > 3.0 and errors[1] / errors[2] > 3.0, errors


def test_prediction_jacobian_matches_finite_differences():
    plant, scenario, result = _slipping_reference()
    model = PredictionModel.from_plant(plant, scenario.wob, 0.05, 0.1, 0.02)
    x = result.states[100]
    _, jac, jac_d = model.step(x, scenario.torque, 100.0)
    h = 1e-6 * (1 + np.abs(x))
    numeric = np.column_stack([
        (model.step(x + h[i] * e, scenario.torque, 100.0)[0] - model.step(x - h[i] * e, scenario.torque, 100.0)[0])
        / (2 * h[i]) for i, e in enumerate(np.eye(len(x)))])
    assert np.allclose(jac, numeric, rtol=1e-5, atol=1e-8)
    numeric_d = (model.step(x, scenario.torque, 101.0)[0] - model.step(x, scenario.torque, 99.0)[0]) / 2.0
    assert np.allclose(jac_d, numeric_d, rtol=1e-5, atol=1e-12)


def _stuck_after(result, t0):
    return result.stick_onsets()[result.stick_onsets() > t0]


@pytest.mark.slow
@pytest.mark.parametrize("scenario_name", ["phase2-stick-slip", "phase1-stick-slip"])
def test_nmpc_with_true_state_removes_stick_slip_on_the_2dof(scenario_name):
    """Open loop these scenarios stick–slip (ssi > 1, tests/test_paper_results.py); the NMPC on its own model does not:
    measured ssi 3.5e-8 (phase 2) and 0 (phase 1); bound 1e-4 (a swing of 0.1 % of ω_D would exceed it)."""
    result = nmpc_run(scenario_name, "true")
    metrics = all_metrics(result)
    assert metrics["ssi"] < 1e-4
    assert metrics["stick_fraction"] == 0.0
    assert len(_stuck_after(result, START_UP)) == 0
    assert not np.any(result["stuck"][result.t > START_UP])


@pytest.mark.slow
@pytest.mark.parametrize("scenario_name", ["phase2-stick-slip", "phase1-stick-slip"])
def test_nmpc_with_ekf_converges_and_still_mitigates(scenario_name):
    """The EKF's bit-speed estimate after 20 s: measured RMS 5.6e-5·ω_D (phase 2), 1.3e-5·ω_D (phase 1),
    bound 3e-4·ω_D; the loop's ssi 4.0e-4 and 8.4e-5, bound 2e-3 (5x the worst each)."""
    result = nmpc_run(scenario_name, "ekf")
    omega_d = get_scenario(scenario_name).omega_d
    t = result.log["t"]
    late = t >= 20.0
    truth = np.interp(t[late], result.t, result["omega_bit"])
    rms = math.sqrt(np.mean((result.log["omega_bit_est"][late] - truth) ** 2))
    assert rms < 3e-4 * omega_d
    metrics = all_metrics(result)
    assert metrics["ssi"] < 2e-3
    assert metrics["estimator_rms_omega_bit"] < 3e-4 * omega_d
    assert len(_stuck_after(result, START_UP)) == 0


def _failures_around_breakaway(result) -> tuple[int, int]:
    """Failed solves before the bit first slips and after, counted from the log and the stuck flag."""
    breakaway = result.t[np.argmax(result["stuck"] == 0.0)]
    failed = result.log["success"] == 0.0
    before = result.log["t"] < breakaway
    return int(np.sum(failed & before)), int(np.sum(failed & ~before))


@pytest.mark.parametrize("scenario", ["phase1-stick-slip", "phase2-stick-slip"])
def test_start_up_from_the_stuck_bit_and_steady_operation_have_no_failed_solves(scenario):
    """At 25 iterations a solve, with each solve's last iterate carried to the next sample, only the first
    (cold) solve fails: measured 1 start-up failure in each scenario, where a cold start after every failure
    failed 10 (phase 1) and 39 (phase 2) solves, all while the bit was still stuck; steady operation has none.
    With the friction surrogate 0.1 rad/s wide (the default before 2026-12-25), kept here so that a start-up
    failure is there to be counted apart: at the default 0.5 rad/s even the cold solve converges (measured, 0
    failures in either scenario)."""
    result = nmpc_run(scenario, "true", max_iter=25, friction_smoothing=0.1)
    metrics = all_metrics(result)
    startup, steady = _failures_around_breakaway(result)
    assert (metrics["nmpc_failures_startup"], metrics["nmpc_failures"]) == (startup, steady)
    assert steady == 0
    assert 1 <= startup <= 3  # the t = 0 solve starts cold from a held-command rollout of the stuck bit


def test_solver_metrics_are_reported():
    result = nmpc_run("phase2-stick-slip", "true")
    metrics = all_metrics(result)
    times = result.log["solve_time"]
    assert metrics["solve_time_median"] == pytest.approx(np.median(times))
    assert metrics["solve_time_max"] >= metrics["solve_time_p95"] >= metrics["solve_time_median"] > 0.0
    assert metrics["nmpc_failures_startup"] + metrics["nmpc_failures"] == int(np.sum(result.log["success"] == 0.0))
    assert len(times) == round(60.0 / 0.05)  # one solve per sample


def test_iteration_limit_zero_runs_on_the_fallback():
    """Every solve fails: the run completes on soft-speed, every sample is counted, nothing raises."""
    scenario = get_scenario("phase2-stick-slip")
    plant = plants.build_plant("two-dof", 2)
    controller = build_controller("nmpc", plant, scenario, {"scheme": "converged", "max_iter": 0})
    result = simulate(plant, scenario, controller, duration=5.0)
    n = round(5.0 / 0.05)
    assert len(result.log["t"]) == n
    metrics = all_metrics(result)
    assert metrics["nmpc_failures_startup"] + metrics["nmpc_failures"] == n
    assert (metrics["nmpc_failures_startup"], metrics["nmpc_failures"]) == _failures_around_breakaway(result)
    assert set(result.log["source"]) == {"fallback soft-speed"}
    assert np.all(np.isfinite(result["omega_td"]))


def _casadi_error():
    """CasADi's own RuntimeError (a Function called with an input of the wrong shape): its first line says only
    where in CasADi it was raised, the reason follows."""
    import casadi as ca

    x = ca.MX.sym("x", 2)
    try:
        ca.Function("f", [x], [2 * x])(ca.DM([1.0, 2.0, 3.0]))
    except RuntimeError as error:
        return error
    raise AssertionError("CasADi accepted an input of the wrong shape")


def test_a_solve_that_raises_keeps_casadis_reason_in_the_status(monkeypatch):
    """The status of a sample whose solve raised was the message's first line cut to 120 characters: for a
    CasADi error, "error: Error in Function::call for 'f' [MXFunction] at .../function.cpp:514:", no reason."""
    scenario = get_scenario("phase2-stick-slip")
    plant = plants.build_plant("two-dof", 2)
    controller = build_controller("nmpc", plant, scenario, {"scheme": "converged"})
    error = _casadi_error()
    assert "mismatching shape" not in str(error).splitlines()[0]

    def raising(*args, **kwargs):
        raise error

    monkeypatch.setattr(controller, "solve_from", raising)
    result = simulate(plant, scenario, controller, duration=0.2)
    status = result.log["status"][0]
    assert status.startswith("error: Error in Function::call for 'f'") and "\n" not in status
    assert "Input 0 (i0) has mismatching shape. Got 3-by-1." in status
    assert status.endswith("(P must be a multiple of 1 for consistency with previous inputs)")


class _NaNMeasurements:
    """Wraps a controller; replaces the measured top-drive speed by NaN for samples in [t0, t1)."""

    def __init__(self, inner, t0, t1):
        self.inner, self.t0, self.t1 = inner, t0, t1
        for name in ("name", "dt", "drive_dt", "torque_limit", "commands_torque", "reads_truth", "assumed_drive"):
            setattr(self, name, getattr(inner, name))

    def reset(self):
        self.inner.reset()

    def step(self, t, y, r):
        if self.t0 <= t < self.t1:
            y = {**y, "omega_td": float("nan")}
        return self.inner.step(t, y, r)

    def config(self):
        return self.inner.config()


@pytest.mark.parametrize("estimator", ["true", "ekf"])
def test_nan_measurements_use_the_shifted_plan_and_are_counted(estimator):
    scenario = get_scenario("phase2-stick-slip")
    plant = plants.build_plant("two-dof", 2)
    nmpc = build_controller("nmpc", plant, scenario, {"estimator": estimator})
    result = simulate(plant, scenario, _NaNMeasurements(nmpc, 15.0, 15.5), duration=20.0)
    log = result.log
    bad = (log["t"] >= 15.0) & (log["t"] < 15.5)
    assert bad.sum() == 10
    assert all(log["status"][i] == "measurement not finite" for i in np.flatnonzero(bad))
    assert all(log["source"][i] == "shifted plan" for i in np.flatnonzero(bad))  # a 40-move plan covers 10 samples
    assert np.all(log["success"][bad] == 0.0)
    startup, steady = _failures_around_breakaway(result)
    assert all_metrics(result)["nmpc_failures"] == steady >= 10  # the NaN samples, long after the break-away
    assert all_metrics(result)["nmpc_failures_startup"] == startup
    after = log["t"] >= 16.0
    assert np.all(log["success"][after] == 1.0)  # it recovers
    assert not np.any(result["stuck"][result.t > START_UP])


@pytest.mark.timeout(240)
@pytest.mark.parametrize("estimator", ["true", "ekf"])
def test_off_bottom_the_nmpc_spins_the_string_up_to_the_set_point(estimator):
    """Off bottom there is no bit torque, so the moves are scaled by the drive's torque limit, not the bit's static
    torque (zero): Well B's 2-DOF from rest, 40 rpm through Aarsnes & Shor's 1 s filter, with no friction at all is
    a linear plant the NMPC must bring to the set-point exactly. Measured RMS error of the bit speed over 30-60 s:
    1.1e-13 rad/s (true state: round-off; bound 1e-10) and 4.4e-7 rad/s (EKF; bound 5e-6, 11x). Scaled by
    1 N·m, as before, the NMPC hardly moved the torque (3.0 rad/s RMS error; the bit at 0.11 rad/s after 10 s)."""
    scenario = get_scenario("aarsnes-shor-startup")
    plant = plants.build_plant("well-b-2dof", None)
    controller = build_controller("nmpc", plant, scenario, {"estimator": estimator})
    assert controller.torque_scale == controller.torque_limit
    result = simulate(plant, scenario, controller, duration=60.0)
    late = result.t >= 30.0
    assert scenario.omega_d == pytest.approx(40.0 * math.pi / 30.0)
    error = np.sqrt(np.mean((result["omega_bit"][late] - scenario.omega_d) ** 2))
    assert error < {"true": 1e-10, "ekf": 5e-6}[estimator]
    metrics = all_metrics(result)
    assert metrics["nmpc_failures_startup"] + metrics["nmpc_failures"] == 0
