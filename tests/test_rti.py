"""The NMPC's real-time iteration (controllers/rti.py) against independent references: the prediction model's
own implicit step (a separate Newton solve, controllers/prediction.py), finite differences of that step, and
the converged multiple-shooting NLP solved by IPOPT to 1e-12."""

from __future__ import annotations

from functools import lru_cache

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import brentq

import plants
from controllers import build_controller
from controllers.nmpc import SOLVERS
from controllers.rti import _condense
from workbench.analysis.metrics import all_metrics
from workbench.sim.loop import simulate
from workbench.sim.scenarios import get_scenario

SCENARIO = get_scenario("phase2-stick-slip")


@lru_cache(maxsize=None)
def _controller(model: str):
    plant = plants.build_plant("two-dof", SCENARIO.phase)
    settings = {"model": model, "scheme": "rti"}
    if model == "rom":
        settings["model_order"] = 16
    return build_controller("nmpc", plant, SCENARIO, settings)


def _stepped_outputs(model, x, U, d=0.0):
    """ω_bit and ω_td at x_1..x_N and the voltage at x_0..x_N−1 by the prediction model's own step."""
    bit, td, volts = [], [], []
    for u in U:
        if model.voltage is not None:
            volts.append(model.output("voltage", x, u))
        x = model.step(x, u, d)[0]
        bit.append(model.output("omega_bit", x, u))
        td.append(model.output("omega_td", x, u))
    return np.array(bit), np.array(td), np.array(volts)


def _commands(model, n, seed):
    rng = np.random.default_rng(seed)
    return model.t_static * (0.6 + 0.5 * np.cumsum(rng.uniform(-0.1, 0.1, n)))


@pytest.mark.parametrize("model", ["two-dof", "rom"])
@pytest.mark.parametrize("start", ["stuck", "sliding"])
def test_rollout_is_the_prediction_models_implicit_step(model, start):
    """φ_k along the rollout equals c_b·x_k from the model's own step (its own Newton): measured agreement
    within 6.5e-13 rad/s (ω_D ≈ 10 rad/s); bound 1e-11 rad/s."""
    nmpc = _controller(model)
    m, rti = nmpc.model, nmpc.rti
    x = np.zeros(m.nx) if start == "stuck" else m.steady_state(SCENARIO.omega_d)[0]
    U = _commands(m, rti.n, 1)
    for d in (0.0, 300.0):
        q, _ = rti.free_parts(x, d)
        phi, fr, slope, bad = rti.trajectory(q, U)
        bit, _, _ = _stepped_outputs(m, x, U, d)
        assert bad == 0
        np.testing.assert_allclose(phi, bit, rtol=0, atol=1e-11)
        np.testing.assert_allclose(fr, m.friction(phi), rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("model", ["two-dof", "rom"])
def test_condensed_outputs_are_exact_at_the_rollout_and_their_derivative_is_the_steps(model):
    """At the linearisation point the condensed outputs equal the stepped ones (measured within 1e-14 of their
    largest value; bound 1e-12); their columns W_y equal central differences of the stepped outputs in each
    command (measured within 1.5e-6 relative, the differences' own truncation error; bound 1e-5)."""
    nmpc = _controller(model)
    m, rti = nmpc.model, nmpc.rti
    n = rti.n
    x = m.steady_state(0.5 * SCENARIO.omega_d)[0]
    U = _commands(m, n, 2)
    q, y_free = rti.free_parts(x, 0.0)
    phi, fr, slope, _ = rti.trajectory(q, U)
    y0, Y = np.zeros((3, n)), np.zeros((3, n, n))
    _condense(q, y_free, rti.c.u, rti.c.f, phi, fr, slope, y0, Y)
    stepped = _stepped_outputs(m, x, U)
    for i, ref in enumerate(stepped[:2] + (stepped[2],) if m.voltage is not None else stepped[:2]):
        np.testing.assert_allclose(y0[i] + Y[i] @ U, ref, rtol=0, atol=1e-12 * np.max(np.abs(ref)))
    h = 1e-3 * m.t_static
    for j in (0, n // 2, n - 1):
        up, down = U.copy(), U.copy()
        up[j] += h
        down[j] -= h
        columns = [(a - b) / (2 * h) for a, b in zip(_stepped_outputs(m, x, up), _stepped_outputs(m, x, down))]
        for i, column in enumerate(columns[:3] if m.voltage is not None else columns[:2]):
            np.testing.assert_allclose(Y[i][:, j], column, rtol=1e-5, atol=1e-5 * np.max(np.abs(column)))


@pytest.mark.parametrize("model", ["two-dof", "rom"])
def test_rti_fixed_point_is_the_converged_nlp_solution(model):
    """Iterated at one state without shifting, the RTI converges to the multiple-shooting NLP's solution solved
    by IPOPT to 1e-12 (a separate formulation: states as variables, the friction step as equality
    constraints, slacks for the floor). Measured: the plans agree within 5.5e-9 (2-DOF) and 4.2e-9 (ROM 16) of
    the largest command; bound 1e-7."""
    nmpc = _controller(model)
    m, rti = nmpc.model, nmpc.rti
    x, u = m.steady_state(0.6 * SCENARIO.omega_d)
    info = {}
    for _ in range(30):
        U = rti.step(x, SCENARIO.omega_d, u, 0.0, info)
        rti.plan = U.copy()  # iterate at the same sample
        rti.z0[:] = 0.0
    nmpc._build_nlp()
    precise = ca.nlpsol("precise", "ipopt", nmpc._nlp, {
        **SOLVERS["ipopt"][1], "expand": True, "ipopt.tol": 1e-12, "ipopt.acceptable_tol": 1e-12,
        "ipopt.max_iter": 500, "ipopt.mu_init": 1e-8, "ipopt.warm_start_init_point": "no"})
    nmpc.applied = u
    start = nmpc._rollout(x)
    sol = precise(x0=start, p=np.concatenate([x, [SCENARIO.omega_d, u, 0.0]]), lbx=nmpc.lbw, ubx=nmpc.ubw,
                  lbg=nmpc.lbg, ubg=nmpc.ubg)
    assert precise.stats()["success"]
    _, reference = nmpc._unpack(np.array(sol["x"]).ravel())
    assert np.max(np.abs(U - reference)) < 1e-7 * np.max(np.abs(reference))
    rate = nmpc.settings["torque_rate_limit"] * nmpc.dt
    limited = np.abs(np.abs(np.diff(np.concatenate([[u], reference]))) - rate) < 1e-6 * rate
    assert model != "two-dof" or limited.sum() >= 2  # the 2-DOF's plan starts on the rate limit: active bounds agree
    np.testing.assert_allclose(np.abs(np.diff(np.concatenate([[u], U])))[limited], rate, rtol=1e-9)


def _iterated(nmpc, x, u, r):
    """The RTI iterated at one sample until its plan stops moving: (plan [N·m], QP solution, multipliers)."""
    rti, info = nmpc.rti, {}
    rti.reset()
    for _ in range(40):
        U = rti.step(x, r, u, 0.0, info)
        assert U is not None, info["status"]
        rti.plan = U.copy()
        rti.z0[:] = 0.0
    return U, rti.z.copy(), rti.lam_a.copy()


def _ipopt_plan(nmpc, x, u, r, hard: bool):
    """The multiple-shooting NLP by IPOPT to 1e-12 with its bounds held exactly; ``hard`` fixes the voltage
    slack at 0 (the voltage limit as a hard constraint). Returns (status, plan [N·m], slack)."""
    nmpc._build_nlp()
    precise = ca.nlpsol("precise", "ipopt", nmpc._nlp, {
        **SOLVERS["ipopt"][1], "expand": True, "ipopt.tol": 1e-12, "ipopt.acceptable_tol": 1e-12,
        "ipopt.max_iter": 500, "ipopt.mu_init": 1e-8, "ipopt.warm_start_init_point": "no",
        "ipopt.bound_relax_factor": 0.0})
    nmpc.applied = u
    ubw = nmpc.ubw.copy()
    if hard:
        ubw[-1] = 0.0
    sol = precise(x0=nmpc._rollout(x), p=np.concatenate([x, [r, u, 0.0]]), lbx=nmpc.lbw, ubx=ubw,
                  lbg=nmpc.lbg, ubg=nmpc.ubg)
    wv = np.array(sol["x"]).ravel()
    return precise.stats()["return_status"], nmpc._unpack(wv)[1], float(wv[-1])


def _speed_at_voltage(nmpc, fraction: float) -> float:
    """The steady speed [rad/s] at which the prediction model's drive needs ``fraction`` of the voltage limit."""
    m = nmpc.model
    row, feed = m.voltage

    def excess(w):
        x, u = m.steady_state(w)
        return float(row @ x + feed * u) - fraction * nmpc.settings["voltage_limit"]

    return brentq(excess, 1.0, 300.0)


@pytest.mark.timeout(120)
@pytest.mark.parametrize("factor", [1.2, 1.5, 2.0])
def test_the_soft_voltage_limit_is_exact_where_the_hard_one_can_be_met(factor):
    """From the steady state at 97 % of the voltage limit, asked for `factor` times that speed: the plan rides
    the voltage limit (at least 10 of its rows active) and is the one IPOPT finds with the limit hard (slack
    fixed at 0), measured within 7.1e-10, 1.9e-10 and 2.0e-10 of the largest command, bound 1e-8. The softened
    QP on the same data (the one solved where the hard one fails) gives the same moves with σ = 0, as the exact
    penalty promises (the sums of the voltage multipliers 4.0–8.6 against ρ = 10⁴): measured within 3.4e-11–5.4e-11
    of the largest move, bound 1e-9; and so does the converged scheme's softened NLP (IPOPT: measured
    1.9e-8–8.4e-8, its slack interior to its bound; bound 1e-6)."""
    nmpc = _controller("two-dof")
    rti, n = nmpc.rti, nmpc.rti.n
    w = _speed_at_voltage(nmpc, 0.97)
    x, u = nmpc.model.steady_state(w)
    r = factor * w
    U, z, lam = _iterated(nmpc, x, u, r)
    assert np.count_nonzero(np.abs(lam[n:]) > 1e-9) >= 10
    status, hard, _ = _ipopt_plan(nmpc, x, u, r, hard=True)
    assert status == "Solve_Succeeded"
    assert np.max(np.abs(U - hard)) <= 1e-8 * np.max(np.abs(hard))
    rti._prepare_data(x, r, u, 0.0, U)
    rti.z0[:], rti.lam_x0[:], rti.lam_a0[:] = z, 0.0, lam
    ok, _ = rti.soft.solve(rti)
    assert ok and abs(rti.soft.z[n]) <= 1e-12
    np.testing.assert_allclose(rti.z, z, rtol=0, atol=1e-9 * np.max(np.abs(z)))
    status, soft, _ = _ipopt_plan(nmpc, x, u, r, hard=False)
    assert status == "Solve_Succeeded"
    assert np.max(np.abs(soft - hard)) <= 1e-6 * np.max(np.abs(hard))


@pytest.mark.timeout(120)
def test_a_state_beyond_the_voltage_limit_still_gets_a_plan_that_minimises_the_overshoot():
    """The top drive already at the speed that needs 110 % of the voltage limit, at that steady torque: the
    hard problem is infeasible (IPOPT says so: no torque within one rate-limited move brings the voltage
    down), the RTI's hard QP fails and its softened QP gives the plan and slack of the soft problem by IPOPT,
    the overshoot σ > 0 (0.070): measured within 2.4e-10 of the largest command and 1.5e-11 relative in σ;
    bounds 1e-8 and 1e-9."""
    nmpc = _controller("two-dof")
    w = _speed_at_voltage(nmpc, 1.10)
    x, u = nmpc.model.steady_state(w)
    r = 0.3 * w
    assert _ipopt_plan(nmpc, x, u, r, hard=True)[0] == "Infeasible_Problem_Detected"
    U, _, _ = _iterated(nmpc, x, u, r)
    status, reference, slack = _ipopt_plan(nmpc, x, u, r, hard=False)
    assert status == "Solve_Succeeded" and slack > 0.01
    assert nmpc.rti.soft.z[nmpc.rti.n] == pytest.approx(slack, rel=1e-9)
    assert np.max(np.abs(U - reference)) <= 1e-8 * np.max(np.abs(reference))
    info = {}
    nmpc.rti.reset()
    nmpc.rti.step(x, r, u, 0.0, info)
    assert info["status"].startswith("voltage limit softened")


@pytest.mark.parametrize("scenario_name", ["phase2-stick-slip", "phase1-stick-slip"])
def test_rti_on_its_own_model_removes_stick_slip_without_failed_iterations(scenario_name):
    """As the converged scheme (tests/test_nmpc.py): on the 2-DOF predicting with itself, from the stuck bit, no
    stick–slip after the start-up and not one failed QP, start-up included."""
    scenario = get_scenario(scenario_name)
    plant = plants.build_plant("two-dof", scenario.phase)
    nmpc = build_controller("nmpc", plant, scenario, {"scheme": "rti"})
    result = simulate(plant, scenario, nmpc, duration=60.0)
    metrics = all_metrics(result)
    assert metrics["ssi"] < 1e-4
    assert metrics["nmpc_failures_startup"] == metrics["nmpc_failures"] == 0
    assert not np.any(result["stuck"][result.t > 10.0])
    assert set(result.log["source"]) == {"nmpc"}


def test_a_deadline_shorter_than_every_iteration_counts_every_sample_and_runs_on_the_fallback():
    plant = plants.build_plant("two-dof", SCENARIO.phase)
    nmpc = build_controller("nmpc", plant, SCENARIO, {"scheme": "rti", "deadline": 1e-9})
    result = simulate(plant, SCENARIO, nmpc, duration=5.0)
    metrics = all_metrics(result)
    n = round(5.0 / 0.05)
    assert metrics["deadline_misses"] == n
    assert metrics["nmpc_failures_startup"] + metrics["nmpc_failures"] == n
    assert set(result.log["source"]) == {"fallback soft-speed"}


def test_nlp_tolerance_sets_the_converged_schemes_precision():
    """``controller.nlp_tolerance`` reaches IPOPT: one converged solve from a sliding state at 1e-12 gives the RTI's
    fixed point at that sample (a separate method: condensed Gauss–Newton QPs iterated to rest) within 5.2e-9 of the
    largest command (bound 5e-8), at 1e-4 only within 3.8e-4 (asserted worse than 1e-5); left unset it is IPOPT's
    default 1e-8, the same solve as at 1e-8 (2.6e-6, 13 iterations, both)."""
    nmpc = _controller("two-dof")
    m = nmpc.model
    x, u = m.steady_state(0.6 * SCENARIO.omega_d)
    fixed_point, _, _ = _iterated(nmpc, x, u, SCENARIO.omega_d)
    plant = plants.build_plant("two-dof", SCENARIO.phase)
    errors, iterations = {}, {}
    for tolerance in (None, 1e-4, 1e-8, 1e-12):
        settings = {"scheme": "converged"} | ({} if tolerance is None else {"nlp_tolerance": tolerance})
        converged = build_controller("nmpc", plant, SCENARIO, settings)
        converged.applied = u
        info = {}
        _, ok = converged._solve(x, SCENARIO.omega_d, info)
        assert ok, info["status"]
        errors[tolerance] = np.max(np.abs(converged.plan - fixed_point)) / np.max(np.abs(fixed_point))
        iterations[tolerance] = info["iterations"]
    assert errors[1e-12] < 5e-8
    assert errors[1e-4] > 1e-5
    assert errors[None] == errors[1e-8] and iterations[None] == iterations[1e-8]
