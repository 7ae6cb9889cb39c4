"""The NMPC's real-time iteration (controllers/rti.py) against independent references: the prediction model's
own implicit step (a separate Newton solve, controllers/prediction.py), finite differences of that step, and
the converged multiple-shooting NLP solved by IPOPT to 1e-12.

The values these tests' docstrings give as measured are, where a test does not set
``controller.friction_smoothing``, the NMPC's with its friction surrogate 0.1 rad/s wide (its default until
2026-12-25); every assertion was checked again at the default since then, 0.5 rad/s."""

from __future__ import annotations

from functools import lru_cache

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import brentq

import plants
from controllers import build_controller
from controllers.nmpc import SOLVERS
from controllers.rti import GLOBALIZATIONS, _condense
from controllers.rti_codegen import merit_function
from workbench.analysis.metrics import all_metrics
from workbench.sim.loop import simulate
from workbench.sim.scenarios import get_scenario

SCENARIO = get_scenario("phase2-stick-slip")


@lru_cache(maxsize=None)
def _controller(model: str, **extra):
    plant = plants.build_plant("two-dof", SCENARIO.phase)
    settings = {"model": model, "scheme": "rti", **extra}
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
    """At the linearisation point the condensed outputs y = base + G·z (z the moves from the last command)
    equal the stepped ones (measured within 5.6e-15 of their largest value, 2026-12-25; bound 1e-12); their
    derivatives in each command, (G[:, j] − G[:, j+1])/T_n, equal central differences of the stepped outputs in
    that command, step 1e-4·T_s (measured within 8.5e-8 relative on the ROM and 2.4e-9 on the 2-DOF, the
    differences' own error; bound 1e-6)."""
    nmpc = _controller(model)
    m, rti = nmpc.model, nmpc.rti
    n = rti.n
    x = m.steady_state(0.5 * SCENARIO.omega_d)[0]
    U = _commands(m, n, 2)
    u_last = 0.9 * U[0]
    q, y_free = rti.free_parts(x, 0.0)
    phi, fr, slope, _ = rti.trajectory(q, U)
    G, base = np.zeros((3 * n, n)), np.zeros(3 * n)
    _condense(q, y_free.reshape(-1), rti.c.f[0], rti.moves_phi, rti.moves_out, rti.f_out, phi, fr, slope, rti.tn,
              u_last, G, base)
    z = np.diff(np.concatenate([[u_last], U])) / rti.tn
    y = base + G @ z
    stepped = _stepped_outputs(m, x, U)
    outputs = 3 if m.voltage is not None else 2
    for i in range(outputs):
        ref = stepped[i]
        np.testing.assert_allclose(y[i * n:(i + 1) * n], ref, rtol=0, atol=1e-12 * np.max(np.abs(ref)))
    h = 1e-4 * m.t_static
    by_command = (G - np.hstack([G[:, 1:], np.zeros((3 * n, 1))])) / rti.tn  # ∂y/∂T*_j: z_j less z_j+1
    for j in (0, n // 2, n - 1):
        up, down = U.copy(), U.copy()
        up[j] += h
        down[j] -= h
        columns = [(a - b) / (2 * h) for a, b in zip(_stepped_outputs(m, x, up), _stepped_outputs(m, x, down))]
        for i in range(outputs):
            column = columns[i]
            np.testing.assert_allclose(by_command[i * n:(i + 1) * n, j], column, rtol=1e-6,
                                       atol=1e-6 * np.max(np.abs(column)))


def _whole_qp_by_qpoases(rti):
    """The iteration's QP in ``rti``'s arrays, every row in it, solved by qpOASES (another active-set solver)."""
    n, rows = rti.At.shape
    qp = ca.conic("reference", "qpoases", {"h": ca.Sparsity.dense(n, n), "a": ca.Sparsity.dense(rows, n)},
                  {"printLevel": "none", "sparse": False})
    sol = qp(h=rti.H, g=rti.g, a=rti.At.T, lba=rti.lba, uba=rti.uba, lbx=rti.lbx, ubx=rti.ubx)
    return np.asarray(sol["x"]).ravel(), np.asarray(sol["lam_a"]).ravel()


@pytest.mark.parametrize("case", ["no row binds", "torque limit binds"])
def test_the_qp_solved_bounds_first_is_the_whole_qps_solution(case):
    """daqp solves the QP with the moves' bounds alone first and the whole QP only where a row is violated
    (controllers.rti.BOUNDS_FIRST): at 60 % of ω_D from steady state no row binds and the whole QP is not
    solved; starting at 97 % of the torque limit towards three times ω_D the torque rows bind (32 measured) and
    it is. Either way the moves and the rows' multipliers are qpOASES's on the whole QP: the moves measured
    within 1.4e-14 and 3.9e-14 of the largest move, the multipliers within 0 and 1.5e-15 of the largest (or of
    1); bound 1e-12 for both (25× the largest measured)."""
    nmpc = _controller("two-dof")
    m, rti = nmpc.model, nmpc.rti
    assert rti.bounds_first
    n = rti.n
    if case == "no row binds":
        x, u_last = m.steady_state(0.6 * SCENARIO.omega_d)
        r = SCENARIO.omega_d
    else:
        x, u_last = m.steady_state(SCENARIO.omega_d)[0], 0.97 * rti.limits[1]
        r = 3.0 * SCENARIO.omega_d
    rti._prepare_data(rti.free_parts(x, 0.0), r, u_last, np.full(n, u_last))
    rti.evaluate()  # (a call counted, so that the whole QP's count below has a start)
    before = rti.buffer.stats()["n_call_solver"]
    rti.lam_a[:] = 1.0  # (stale multipliers: the bounds' pass must set the rows' to zero)
    ok, _ = rti._solve_qp()
    whole_solves = rti.buffer.stats()["n_call_solver"] - before
    z, lam_a = _whole_qp_by_qpoases(rti)
    assert ok
    assert whole_solves == (0 if case == "no row binds" else 1)
    assert (np.count_nonzero(lam_a) == 0) == (case == "no row binds")
    np.testing.assert_allclose(rti.z, z, rtol=0, atol=1e-12 * np.max(np.abs(z)))
    np.testing.assert_allclose(rti.lam_a, lam_a, rtol=0, atol=1e-12 * max(1.0, np.max(np.abs(lam_a))))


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
    rti._prepare_data(rti.free_parts(x, 0.0), r, u, U)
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


def test_ipopt_mu_init_sets_the_converged_schemes_first_barrier_parameter():
    """``controller.ipopt_mu_init`` reaches IPOPT: from the sliding state of the test above, at 1e-12, unset it is
    1e-3, the same solve bit for bit; at IPOPT's own default 0.1 IPOPT takes another path (23 iterations against
    20, measured) to the same stationary point, the RTI's fixed point within 5.1e-9 of the largest command
    (bound 5e-8, as above)."""
    nmpc = _controller("two-dof")
    x, u = nmpc.model.steady_state(0.6 * SCENARIO.omega_d)
    fixed_point, _, _ = _iterated(nmpc, x, u, SCENARIO.omega_d)
    plant = plants.build_plant("two-dof", SCENARIO.phase)
    plans, iterations = {}, {}
    for mu in (None, 1e-3, 0.1):
        settings = {"scheme": "converged", "nlp_tolerance": 1e-12} | ({} if mu is None else {"ipopt_mu_init": mu})
        converged = build_controller("nmpc", plant, SCENARIO, settings)
        converged.applied = u
        info = {}
        _, ok = converged._solve(x, SCENARIO.omega_d, info)
        assert ok, info["status"]
        plans[mu], iterations[mu] = converged.plan, info["iterations"]
    assert np.array_equal(plans[None], plans[1e-3]) and iterations[None] == iterations[1e-3]
    assert iterations[0.1] != iterations[1e-3]
    assert np.max(np.abs(plans[0.1] - fixed_point)) < 5e-8 * np.max(np.abs(fixed_point))


#: A sample where full steps cycle: the 2-DOF's state [x̂] and last command [N·m] at t = 88.6 s of phase-2 stick–slip
#: on the 200-DOF (the bit about to stick), and the plan of the sample before, shifted, that the iteration starts
#: from [N·m] (recorded 2026-12-18 from a closed loop of the 2-DOF predicting the 200-DOF).
CYCLING_STATE = ([8.112244976734363, -24.334147271988464, 42.40122061817412, 137.68334042217296], 8630.379212522248)
CYCLING_GUESS = np.array([18630.379212523025, 28630.379212523512, 38630.37921252334, 48630.37921252288, 58630.37921252305,
    60000.00000000025, 59999.99999999998, 60000.00000000012, 59999.999999999796, 59999.99999999987,
    59999.999999999745, 60000.00000000005, 59999.999999999665, 60000.00000000008, 60000.000000000065,
    60000.00000000007, 60000.00000000028, 60000.000000000415, 60000.00000000002, 59999.999999999876,
    60000.00000000004, 60000.000000000065, 60000.00000000007, 60000.00000000013, 60000.00000000016,
    60000.00000000002, 60000.000000000015, 58104.429604373036, 50297.1403112043, 40528.82995214239,
    30992.39671134603, 22693.217782934058, 15942.585481723765, 10745.004071863683, 6960.654491746764,
    4422.544516801805, 2911.8426709199957, 2188.803588115936, 1969.8052128124464, 1969.8052128124464])


def _from_plan(nmpc, x, r, U):
    """The NLP's variables for the commands U [N·m] from x: the states by the model's step, the floor slacks and the
    voltage slack at their best."""
    m, s, parts = nmpc.model, nmpc.settings, []
    for u in U:
        x_next = m.step(x, u)[0]
        parts += [x, [u, max(0.0, s["speed_floor"] * r - m.output("omega_bit", x_next, u))]]
        x = x_next
    return np.concatenate(parts + [x, nmpc.slack_start])


def test_the_trust_region_reaches_the_nlps_optimum_where_full_steps_cycle():
    """At :data:`CYCLING_STATE` full steps cycle (period 3) to the 20-iteration limit and end 0.55 T_n (first command)
    and 9.3e-3 (objective, relative) from the optimum IPOPT to 1e-12 finds started from their plan (asserted over 0.3
    and 5e-3). In the same 20 iterations the trust region, every step decreasing the objective, ends 0.057 T_n and
    1.3e-4 from the optimum IPOPT finds from its plan (bounds 0.1 and 3e-4). The state was found with the friction
    surrogate 0.1 rad/s wide (the default before 2026-12-25), which this test keeps: at the default 0.5 rad/s full
    steps converge there in 5 iterations (measured), the smoother NLP having no cycle to break."""
    x, u = np.array(CYCLING_STATE[0]), CYCLING_STATE[1]
    r = SCENARIO.omega_d
    full = _controller("two-dof", friction_smoothing=0.1)
    trust = _controller("two-dof", friction_smoothing=0.1, rti_globalization="trust-region")
    full._build_nlp()
    precise = ca.nlpsol("precise", "ipopt", full._nlp, {
        **SOLVERS["ipopt"][1], "expand": True, "ipopt.tol": 1e-12, "ipopt.acceptable_tol": 1e-12,
        "ipopt.max_iter": 1000, "ipopt.mu_init": 1e-8})
    tn = full.torque_scale
    found = {}
    for name, nmpc in (("full", full), ("trust", trust)):
        rti, info = nmpc.rti, {}
        rti.reset()
        rti.plan = CYCLING_GUESS.copy()
        U = rti.step(x, r, u, 0.0, info)
        assert U is not None, info["status"]
        full.applied = u
        sol = precise(x0=_from_plan(full, x, r, U), p=np.concatenate([x, [r, u, 0.0]]), lbx=full.lbw, ubx=full.ubw,
                      lbg=full.lbg, ubg=full.ubg)
        assert precise.stats()["success"]
        optimum = full._unpack(np.array(sol["x"]).ravel())[1]
        found[name] = (info["iterations"], abs(U[0] - optimum[0]) / tn,
                       (rti.merit(x, r, u, 0.0, U) - float(sol["f"])) / float(sol["f"]))
    assert found["full"][0] == 20 and found["full"][1] > 0.3 and found["full"][2] > 5e-3
    assert found["trust"][1] < 0.1 and found["trust"][2] < 3e-4


@pytest.mark.timeout(180)
def test_the_held_start_reaches_the_converged_schemes_plans_where_the_minimum_is_unique():
    """On the 2-DOF predicting itself through 20 s of phase-2 stick–slip from the stuck bit (no stick after the
    start-up: the NLP's minimum is the one the warm start is on), starting every sample from the last command
    held ends at the converged scheme's plans: the drive torque equals IPOPT's at 1e-12 (the multiple-shooting
    NLP, another formulation) within 2.3e-8 of its largest value, as the shifted start's within 1.8e-8
    (measured; bound 1e-7), after more iterations than the shifted start (1073 against 794, measured; asserted
    more than 1.2×: a start that is not cold would not need them)."""
    plant = plants.build_plant("two-dof", SCENARIO.phase)
    runs = {name: simulate(plant, SCENARIO, build_controller("nmpc", plant, SCENARIO, settings), duration=20.0)
            for name, settings in (("shifted", {"scheme": "rti"}), ("held", {"scheme": "rti", "rti_start": "held"}),
                                   ("ipopt", {"scheme": "converged", "nlp_tolerance": 1e-12}))}
    for run in runs.values():
        assert np.all(np.asarray(run.log["success"], dtype=bool))
    scale = np.max(np.abs(runs["ipopt"]["torque_td"]))
    for name in ("shifted", "held"):
        assert np.max(np.abs(runs[name]["torque_td"] - runs["ipopt"]["torque_td"])) < 1e-7 * scale
    assert np.sum(runs["held"].log["iterations"]) > 1.2 * np.sum(runs["shifted"].log["iterations"])


def test_the_trust_region_takes_the_full_steps_where_they_decrease_the_objective():
    """On the 2-DOF predicting itself through phase-2 stick–slip, start-up from the stuck bit included, every full
    step decreases the NLP's objective enough: the closed loop is the same, bit for bit, with either globalisation
    (measured: 1594 iterations in 60 s, none rejected)."""
    plant = plants.build_plant("two-dof", SCENARIO.phase)
    runs = [simulate(plant, SCENARIO, build_controller("nmpc", plant, SCENARIO,
                                                       {"scheme": "rti", "rti_globalization": g}), duration=30.0)
            for g in GLOBALIZATIONS]
    for signal in ("omega_bit", "current"):
        assert np.array_equal(runs[0][signal], runs[1][signal])
    assert np.array_equal(runs[0].log["iterations"], runs[1].log["iterations"])


@pytest.mark.parametrize("ramp", [1.0, -1.0])
def test_the_merit_is_the_nlps_objective_at_the_plans_own_states(ramp):
    """:meth:`RealTimeIteration.merit` against the NLP's objective evaluated by CasADi at the variables the plan
    implies (states by the model's own step, the floor slacks and the voltage slack at their best), from the steady
    state at 97 % of the voltage limit under commands ramped at the rate limit: up (the voltage limit broken, σ = 0.38)
    and down (the bit up to 38 rad/s below the speed floor). Measured agreement 6.4e-15 and 7.7e-16 (relative);
    bound 1e-12. The objective's CasADi graph, which the exported C and the VM backend judge steps by
    (:func:`controllers.rti_codegen.merit_function`), is held to the same reference and bound (measured 7.0e-15
    and 5.8e-16)."""
    nmpc = _controller("two-dof")
    m, rti, s = nmpc.model, nmpc.rti, nmpc.settings
    w = _speed_at_voltage(nmpc, 0.97)
    x, u = m.steady_state(w)
    U = np.clip(u + ramp * s["torque_rate_limit"] * nmpc.dt * np.arange(1, rti.n + 1), s["torque_min"], s["torque_max"])
    nmpc._build_nlp()
    objective = ca.Function("f", [nmpc._nlp["x"], nmpc._nlp["p"]], [nmpc._nlp["f"]])
    r = w if ramp > 0 else 4.0 * w  # down: a reference the floor (30 % of it) puts above the slowing bit
    v = _from_plan(nmpc, x, r, U)
    states = nmpc._unpack(v)[0]
    volts = [m.output("voltage", xk, uk) for xk, uk in zip(states, U)]
    v[-1] = max(0.0, max(abs(volt) for volt in volts) / s["voltage_limit"] - 1.0)
    floor_slacks = v[m.nx + 1: -1 - m.nx: m.nx + 2]
    assert (v[-1] > 0.01) if ramp > 0 else (np.max(floor_slacks) > 1.0)
    reference = float(objective(v, np.concatenate([x, [r, u, 0.0]])))
    assert abs(rti.merit(x, r, u, 0.0, U) - reference) <= 1e-12 * reference
    assert abs(float(merit_function(rti)(x, r, u, 0.0, U)) - reference) <= 1e-12 * reference
