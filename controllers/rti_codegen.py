"""The real-time iteration as one CasADi Function, for C code generation (``workbench export-nmpc``).

:func:`iteration_function` builds, for a :class:`~controllers.rti.RealTimeIteration` (its prediction model,
horizon, weights and limits fixed as constants), the computation of one iteration of
:meth:`~controllers.rti.RealTimeIteration.step` — the free response at x̂, the nonlinear rollout along the
guess, the condensing, the QP's data and the QP itself (the ``daqp`` conic plug-in, which CasADi generates
as C that calls DAQP's library; with its moves' bounds alone first, the whole QP in a branch that runs only
where that solution violates a row) — with the same formulas in the same order as the numba kernels of
:mod:`controllers.rti`:

    rti_iteration(x_hat[nx], r, u_last, d, guess[N], z0[N], lam_x0[N], lam_a0[rows], radius)
        -> (z[N], lam_x[N], lam_a[rows], plan[N], change, ok, unconverged, predicted)

``radius`` [N·m] bounds every command within it of ``guess`` (the trust region of ``rti_globalization =
trust-region``; ``inf`` leaves the QP unbounded, the same arithmetic as without it) and ``predicted`` is the
decrease of the QP's objective from ``guess`` to its solution; :func:`merit_function` is the NLP's objective
that judges the step, ``rti_merit(x_hat, r, u_last, d, U[N]) -> merit`` (the kernel ``controllers.rti._merit``).

The rollout's safeguarded Newton runs a fixed :data:`NEWTON_STEPS` steps per node, each one a no-op once the
node has converged (by the numba kernel's own tests), so it stops where the kernel stops; ``unconverged``
counts the nodes that had not converged by then (the kernel allows 60 steps: a node that needs more than
:data:`NEWTON_STEPS` is counted, not silently accepted). ``ok`` is 1 when the QP's solution is finite and
meets its bounds and rows (scaled to O(1)) within 1e-5 — the generated code returns no solver status; DAQP's
primal tolerance is 1e-6, and in one sample of an EKF start-up it reported success at a violation between
1e-6 and 1e-5, which a 1e-6 test called a failure. For a dc-motor drive, where that test fails the QP with the
voltage limit softened (``controllers.rti.SoftVoltageQp``) is solved instead, in a branch
(``Function.if_else``) that runs only then, as the kernels do.

The graph is MX: one node's Newton solve is a small SX Function called once per node, the recursions and
the dense products of the condensing and the QP's data are products with constant matrices, so the
generated C stays small and compiles in seconds.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from controllers.rti import QP_SOLVERS, VOLTAGE_SLACK_COST, RealTimeIteration

__all__ = ["iteration_function", "merit_function", "ekf_function", "model_step", "NEWTON_STEPS", "CODEGEN_QP_SOLVERS"]

#: Newton steps per node of the generated rollout.
NEWTON_STEPS = 24
#: QP solvers whose CasADi interface generates C code (daqp: C calling DAQP's static library).
CODEGEN_QP_SOLVERS = ("daqp",)


def _friction(w, ts, tc, gamma, eps):
    root = ca.sqrt(w * w + eps * eps)
    decay = ca.exp(-gamma * (root - eps))
    level = tc + (ts - tc) * decay
    th = ca.tanh(w / eps)
    return th * level, (1.0 - th * th) / eps * level - th * (ts - tc) * decay * gamma * w / root


def _newton_function(rti: RealTimeIteration, beta: float | None = None) -> ca.Function:
    """(c, w_start) -> (w, T̃_f(w), slope, converged): one node's implicit friction solve w = c + β·T̃_f(w) of
    :func:`controllers.rti._rollout`, :data:`NEWTON_STEPS` safeguarded Newton steps (SX; called once per node);
    β the rollout's unless given."""
    m = rti.model
    beta = rti.c.beta if beta is None else beta
    ts, tc, gamma, eps = m.t_static, m.t_coulomb, m.gamma, m.eps
    acc, start = ca.SX.sym("c"), ca.SX.sym("w_start")
    lo, hi = acc - abs(beta) * ts, acc + abs(beta) * ts
    w = ca.fmin(ca.fmax(start, lo), hi)
    done = 0
    for _ in range(NEWTON_STEPS):
        f, s = _friction(w, ts, tc, gamma, eps)
        g = w - acc - beta * f
        stop = ca.logic_or(done, ca.fabs(g) <= 1e-13 * ca.fmax(1.0, ca.fabs(w)))
        hi_new = ca.if_else(g > 0.0, w, hi)
        lo_new = ca.if_else(g > 0.0, lo, w)
        trial = w - g / (1.0 - beta * s)
        w_new = ca.if_else(ca.logic_and(lo_new <= trial, trial <= hi_new), trial, 0.5 * (lo_new + hi_new))
        narrow = hi_new - lo_new <= 1e-15 * ca.fmax(1.0, ca.fabs(w_new))
        w, lo, hi = ca.if_else(stop, w, w_new), ca.if_else(stop, lo, lo_new), ca.if_else(stop, hi, hi_new)
        done = ca.logic_or(stop, narrow)
    f, s = _friction(w, ts, tc, gamma, eps)
    return ca.Function("rti_newton", [acc, start], [w, f, s, done], ["c", "w_start"], ["w", "fr", "slope", "done"])


def _rollout(rti: RealTimeIteration, q, U):
    """φ, T̃_f(φ), slopes (MX columns) and the count of unconverged nodes along commands U from the free part q."""
    c, n = rti.c, rti.n
    newton = _newton_function(rti)
    u_map, f_map = c.u[0], c.f[0]
    phi, fr, slope, bad = [], [], [], 0
    for k in range(n):
        acc = q[k] + ca.mtimes(ca.DM(u_map[k, :k + 1]).T, U[:k + 1])
        if k:
            acc = acc + ca.mtimes(ca.DM(f_map[k, :k]).T, ca.vertcat(*fr))
        w, f, s, done = newton(acc, acc + c.beta * (fr[k - 1] if k else 0.0))
        phi.append(w)
        fr.append(f)
        slope.append(s)
        bad = bad + (1 - done)
    return ca.vertcat(*phi), ca.vertcat(*fr), ca.vertcat(*slope), bad


def _triangular(rti: RealTimeIteration, q, a, s):
    """(w0, V) with φ = w0 + V·U' (V the sensitivity to U times the lower-triangular ones L₁, U = u_last +
    T_n·L₁·z): (I − L·diag(s))·[w0 V] = [q + L·a, Pu·L₁] by forward substitution, a row at a time (MX), as
    :func:`controllers.rti._condense` solves it. V is lower triangular in its structure too (φ_k depends on
    z_0..z_k), so the products that use it skip its upper part."""
    c, n = rti.c, rti.n
    L, Pu = c.f[0], rti.moves_phi
    rhs = q + ca.mtimes(_sparse(L), a)
    w0, rows = [], []
    for k in range(n):
        diag = 1.0 - L[k, k] * s[k]
        head, row = rhs[k], ca.DM(Pu[k, :k + 1]).T
        if k:
            coupling = (ca.DM(L[k, :k]) * s[:k]).T
            head = head + ca.mtimes(coupling, ca.vertcat(*w0))
            row = row + ca.mtimes(coupling, ca.vertcat(*rows)[:, :k + 1])
        w0.append(head / diag)
        rows.append(ca.horzcat(row / diag, ca.MX(1, n - k - 1)))
    return ca.vertcat(*w0), ca.vertcat(*rows)


def _sparse(matrix: np.ndarray) -> ca.DM:
    """A constant matrix without its zeros (the condensed maps are lower triangular: products skip them)."""
    return ca.sparsify(ca.DM(matrix))


def iteration_function(rti: RealTimeIteration, name: str = "rti_iteration") -> ca.Function:
    """One real-time iteration of ``rti`` as a CasADi Function (module docstring), with its QP solver."""
    if rti.qp_plugin not in CODEGEN_QP_SOLVERS:
        raise ValueError(f"qp_solver {rti.qp_plugin!r} has no C code generation; expected one of "
                         f"{', '.join(CODEGEN_QP_SOLVERS)}")
    m, c, n, tn = rti.model, rti.c, rti.n, rti.tn
    rows = 2 * n if c.has_voltage else n
    x_hat, r, u_last, d = ca.MX.sym("x_hat", m.nx), ca.MX.sym("r"), ca.MX.sym("u_last"), ca.MX.sym("d")
    guess, z0 = ca.MX.sym("guess", n), ca.MX.sym("z0", n)
    lam_x0, lam_a0, radius = ca.MX.sym("lam_x0", n), ca.MX.sym("lam_a0", rows), ca.MX.sym("radius")
    free = _free_parts(rti, x_hat, d)
    q = free[0]
    phi, fr, slope, unconverged = _rollout(rti, q, guess)
    # condensing (controllers.rti._condense): the outputs stacked, y = base + G·z
    a = fr - slope * phi
    w0, V = _triangular(rti, q, a, slope)
    sV = V * ca.repmat(slope, 1, n)
    f_out = _sparse(rti.f_out)
    G = (_sparse(rti.moves_out) + ca.mtimes(f_out, sV)) * tn
    base = ca.vertcat(*free[1:]) + ca.mtimes(f_out, a + slope * w0) + (u_last / tn) * G[:, 0]
    # the QP's data (controllers.rti._qp_data)
    wb, wt, wr, wf, floor = (float(v) for v in rti.weights)
    t_min, t_max, _, vmax = (float(v) for v in rti.limits)
    scale = ca.fmax(ca.fabs(r), 1.0)
    zg = (guess - ca.vertcat(u_last, guess[:-1])) / tn  # the moves of guess
    bit_guess = base[:n] + ca.mtimes(G[:n, :], zg)
    active = ca.if_else(bit_guess < floor * r, 1.0, 0.0)
    sb, st, sf = np.sqrt(wb) / scale, np.sqrt(wt) / scale, np.sqrt(wf) / scale
    S = ca.vertcat(sb * G[:n, :], st * G[n:2 * n, :], ca.repmat(active * sf, 1, n) * G[:n, :])
    e = ca.vertcat(sb * (base[:n] - r), st * (base[n:2 * n] - r), active * sf * (base[:n] - floor * r))
    H = ca.densify(2.0 * ca.mtimes(S.T, S) + 2.0 * wr * ca.DM.eye(n))
    g = 2.0 * ca.mtimes(S.T, e)
    A = ca.DM(np.tril(np.ones((n, n))))
    lba, uba = ca.repmat((t_min - u_last) / tn, n, 1), ca.repmat((t_max - u_last) / tn, n, 1)
    lba = ca.fmax(lba, (guess - radius - u_last) / tn)  # the trust region (RealTimeIteration._iteration)
    uba = ca.fmax(ca.fmin(uba, (guess + radius - u_last) / tn), lba)
    if c.has_voltage:
        A = ca.vertcat(A, G[2 * n:, :] / vmax)
        lba = ca.vertcat(lba, (-vmax - base[2 * n:]) / vmax)
        uba = ca.vertcat(uba, (vmax - base[2 * n:]) / vmax)
    A = ca.densify(ca.MX(A))
    rate = float(rti.limits[2]) / tn
    lbx, ubx = ca.DM.ones(n) * -rate, ca.DM.ones(n) * rate
    plugin, options = QP_SOLVERS[rti.qp_plugin]
    # the moves' bounds alone first, the whole QP only where that solution violates a row (RealTimeIteration._solve_qp)
    bounds_qp = ca.conic("rti_bounds_qp", plugin, {"h": ca.Sparsity.dense(n, n), "a": ca.Sparsity(0, n)},
                         dict(options))
    first = bounds_qp(h=H, g=g, lbx=lbx, ubx=ubx, x0=z0, lam_x0=lam_x0)
    Az = ca.mtimes(A, first["x"])
    # (no solver status in the generated code: the bounds QP's solution judged as _solved judges, its rows exactly)
    in_bounds = ca.mmax(ca.vertcat(lbx - first["x"], first["x"] - ubx)) <= 1e-5
    rows_hold = ca.logic_and(ca.logic_and(ca.mmin(Az - lba) >= 0.0, ca.mmax(Az - uba) <= 0.0),
                             ca.logic_and(in_bounds, ca.fabs(ca.sum1(first["x"])) < ca.inf))
    data = [H, g, A, lba, uba, z0, lam_x0, lam_a0]
    symbols = [ca.MX.sym(f"b{i}", v.sparsity()) for i, v in enumerate(data + [first["x"], first["lam_x"]])]
    taken = ca.Function("rti_bounds_taken", symbols, [symbols[-2], symbols[-1], ca.MX(ca.DM.zeros(rows, 1)),
                                                       ca.MX(1.0)])
    qp = ca.conic("rti_qp", plugin, {"h": ca.Sparsity.dense(n, n), "a": ca.Sparsity.dense(rows, n)}, dict(options))
    H_, g_, A_, lba_, uba_, z0_, lam_x0_, lam_a0_ = symbols[:8]
    sol = qp(h=H_, g=g_, a=A_, lba=lba_, uba=uba_, lbx=lbx, ubx=ubx, x0=z0_, lam_x0=lam_x0_, lam_a0=lam_a0_)
    whole = ca.Function("rti_whole", symbols, [sol["x"], sol["lam_x"], sol["lam_a"],
                                               _solved(A_, sol["x"], lba_, uba_, lbx, ubx)])
    z, lam_x, lam_a, ok = ca.Function.if_else("rti_rows", taken, whole)(rows_hold, *data, first["x"],
                                                                        first["lam_x"])
    if c.has_voltage:  # the softened QP where the hard one failed (controllers.rti.SoftVoltageQp)
        symbols = [ca.MX.sym(f"a{i}", v.sparsity()) for i, v in enumerate(data + [z, lam_x, lam_a])]
        keep = ca.Function("rti_hard", symbols, symbols[-3:] + [ca.MX(1.0)])
        soft = ca.Function("rti_soft", symbols, _soft_qp(rti, *symbols[:8], lbx, ubx))
        z, lam_x, lam_a, ok = ca.Function.if_else("rti_voltage", keep, soft)(ok, *data, z, lam_x, lam_a)
    plan = u_last + tn * ca.cumsum(z)
    change = ca.mmax(ca.fabs(plan - guess))
    # RealTimeIteration._predicted_decrease, zg the moves of guess (above)
    predicted = (0.5 * ca.bilin(H, zg, zg) + ca.dot(g, zg)) - (0.5 * ca.bilin(H, z, z) + ca.dot(g, z))
    return ca.Function(name, [x_hat, r, u_last, d, guess, z0, lam_x0, lam_a0, radius],
                       [z, lam_x, lam_a, plan, change, ok, unconverged, predicted],
                       ["x_hat", "r", "u_last", "d", "guess", "z0", "lam_x0", "lam_a0", "radius"],
                       ["z", "lam_x", "lam_a", "plan", "change", "ok", "unconverged", "predicted"])


def _free_parts(rti: RealTimeIteration, x_hat, d) -> list:
    """The free parts of φ and the three outputs at x̂ with disturbance d (MX; RealTimeIteration.free_parts)."""
    m, c = rti.model, rti.c
    f_start = _friction(ca.mtimes(ca.DM(c.bit_row).T, x_hat), m.t_static, m.t_coulomb, m.gamma, m.eps)[0]
    return [ca.mtimes(ca.DM(c.free[i]), x_hat) + ca.DM(c.f0[i]) * f_start + ca.DM(c.d[i]) * d for i in range(4)]


def merit_function(rti: RealTimeIteration, name: str = "rti_merit") -> ca.Function:
    """The NLP's objective at commands U [N·m] along the nonlinear prediction from x̂ (MX), as the kernel
    ``controllers.rti._merit`` computes it: ``(x_hat, r, u_last, d, U) -> merit``."""
    m, c, n, tn = rti.model, rti.c, rti.n, rti.tn
    x_hat, r, u_last, d = ca.MX.sym("x_hat", m.nx), ca.MX.sym("r"), ca.MX.sym("u_last"), ca.MX.sym("d")
    U = ca.MX.sym("U", n)
    free = _free_parts(rti, x_hat, d)
    fr = _rollout(rti, free[0], U)[1]
    y = [free[i + 1] + ca.mtimes(_sparse(c.u[i + 1]), U) + ca.mtimes(_sparse(c.f[i + 1]), fr) for i in range(3)]
    wb, wt, wr, wf, floor = (float(v) for v in rti.weights)
    scale = ca.fmax(ca.fabs(r), 1.0)
    moves = (U - ca.vertcat(u_last, U[:-1])) / tn
    short = ca.fmax(0.0, floor * r - y[0])
    total = ca.sum1(wb * ((y[0] - r) / scale) ** 2 + wt * ((y[1] - r) / scale) ** 2 + wr * moves * moves
                    + wf * (short / scale) ** 2)
    if c.has_voltage:
        excess = ca.fmax(0.0, ca.mmax(ca.fabs(y[2])) / float(rti.limits[3]) - 1.0)
        total = total + VOLTAGE_SLACK_COST[0] * excess + VOLTAGE_SLACK_COST[1] * excess * excess
    return ca.Function(name, [x_hat, r, u_last, d, U], [total], ["x_hat", "r", "u_last", "d", "U"], ["merit"])


def _solved(A, z, lba, uba, lbx, ubx):
    """1 where the QP's solution z is finite and meets its bounds and rows within 1e-5 (module docstring)."""
    Az = ca.mtimes(A, z)
    violation = ca.fmax(ca.mmax(ca.vertcat(lba - Az, Az - uba)), ca.mmax(ca.vertcat(lbx - z, z - ubx)))
    finite = ca.fabs(ca.sum1(z)) < ca.inf  # false for NaN and ±inf
    return ca.logic_and(violation <= 1e-5, finite)


def _soft_qp(rti: RealTimeIteration, H, g, A, lba, uba, z0, lam_x0, lam_a0, lbx, ubx) -> list:
    """The QP with the voltage limit softened, built from the hard QP's data as
    :meth:`controllers.rti.SoftVoltageQp.solve` builds it: (moves, their multipliers, the hard rows'
    multipliers, ok)."""
    n = rti.n
    linear, quadratic = VOLTAGE_SLACK_COST
    ones, inf = ca.DM.ones(n), ca.inf * ca.DM.ones(n)
    volts = A[n:, :]
    A_s = ca.vertcat(ca.horzcat(A[:n, :], ca.DM(n, 1)), ca.horzcat(volts, -ones), ca.horzcat(volts, ones))
    lba_s, uba_s = ca.vertcat(lba[:n], -inf, lba[n:]), ca.vertcat(uba[:n], uba[n:], inf)
    lbx_s, ubx_s = ca.vertcat(lbx, 0.0), ca.vertcat(ubx, ca.inf)
    plugin, options = QP_SOLVERS[rti.qp_plugin]
    qp = ca.conic("rti_soft_qp", plugin, {"h": ca.Sparsity.dense(n + 1, n + 1), "a": ca.Sparsity.dense(3 * n, n + 1)},
                  dict(options))
    sol = qp(h=ca.densify(ca.diagcat(H, ca.DM(2.0 * quadratic))), g=ca.vertcat(g, linear), a=ca.densify(A_s),
             lba=lba_s, uba=uba_s, lbx=lbx_s, ubx=ubx_s, x0=ca.vertcat(z0, 0.0), lam_x0=ca.vertcat(lam_x0, 0.0),
             lam_a0=ca.vertcat(lam_a0[:n], ca.fmax(lam_a0[n:], 0.0), ca.fmin(lam_a0[n:], 0.0)))
    z, lam_a = sol["x"], sol["lam_a"]
    return [z[:n], sol["lam_x"][:n], ca.vertcat(lam_a[:n], lam_a[n:2 * n] + lam_a[2 * n:]),
            _solved(A_s, z, lba_s, uba_s, lbx_s, ubx_s)]


def model_step(rti: RealTimeIteration, x, torque, d):
    """x_k+1, ∂x_k+1/∂x_k and ∂x_k+1/∂d of the prediction model over one interval (MX), as
    :meth:`controllers.prediction.PredictionModel.step` computes them (the implicit end speed by the same
    safeguarded Newton, :data:`NEWTON_STEPS` steps, latched once converged); also whether it converged."""
    m = rti.model
    cb = ca.DM(m.bit_row)
    g_t, g_0, g_1 = ca.DM(m.gamma_torque), ca.DM(m.gamma_start), ca.DM(m.gamma_end)
    held = g_0 + g_1
    w0 = ca.mtimes(cb.T, x)
    f0, s0 = _friction(w0, m.t_static, m.t_coulomb, m.gamma, m.eps)
    a = ca.mtimes(ca.DM(m.phi), x) + g_t * torque + g_0 * f0 + held * d
    c, beta = ca.mtimes(cb.T, a), float(m.bit_row @ m.gamma_end)
    w, f1, s1, done = _newton_function(rti, beta)(c, c + beta * f0)
    x_next = a + g_1 * f1
    dw = (ca.mtimes(cb.T, ca.DM(m.phi)) + float(m.bit_row @ m.gamma_start) * s0 * cb.T) / (1.0 - beta * s1)
    jac = ca.DM(m.phi) + ca.mtimes(g_0 * s0, cb.T) + ca.mtimes(g_1 * s1, dw)
    jac_d = held + g_1 * s1 * float(m.bit_row @ (m.gamma_start + m.gamma_end)) / (1.0 - beta * s1)
    return x_next, jac, jac_d, done


def ekf_function(rti: RealTimeIteration, estimator, with_mwd: bool, name: str) -> ca.Function:
    """One predict–correct step of :class:`controllers.estimators.ExtendedKalman` ``estimator`` on ``rti``'s
    model as a CasADi Function (MX): ``(z[nx+1], P[(nx+1)²], y[channels], torque, started) -> (z, P, done)``, the
    channels those of the estimator (ω_td, surface torque, and the current for a dc-motor drive) and, with
    ``with_mwd``, the MWD bit speed last; ``done`` 0 if the predict step's friction solve did not converge."""
    m = rti.model
    n = m.nx + 1
    names = [c for c, _ in estimator.channels] + (["omega_bit"] if with_mwd else [])
    sigmas = [s for _, s in estimator.channels] + ([estimator.sigma_mwd] if with_mwd else [])
    z, P_flat = ca.MX.sym("z", n), ca.MX.sym("P", n * n)
    y, torque, started = ca.MX.sym("y", len(names)), ca.MX.sym("torque"), ca.MX.sym("started")
    P = ca.reshape(P_flat, n, n)
    x, d = z[:m.nx], z[m.nx]
    x_next, jac, jac_d, done = model_step(rti, x, torque, d)
    J = ca.vertcat(ca.horzcat(jac, jac_d), ca.horzcat(ca.MX(1, m.nx), ca.MX.ones(1, 1)))
    z_pred, P_pred = ca.vertcat(x_next, d), ca.mtimes([J, P, J.T]) + ca.DM(estimator.Q)
    z_p, P_p = ca.if_else(started, z_pred, z), ca.if_else(started, P_pred, P)
    done = ca.if_else(started, done, 1)
    rows = np.array([m.outputs[c][0] for c in names])
    feeds = np.array([m.outputs[c][1] for c in names])
    H = ca.DM(np.hstack([rows, np.zeros((len(names), 1))]))
    h = ca.mtimes(ca.DM(rows), z_p[:m.nx]) + ca.DM(feeds) * torque
    R = ca.DM(np.diag(np.square(sigmas)))
    S = ca.mtimes([H, P_p, H.T]) + R
    K = ca.solve(S, ca.mtimes(H, P_p)).T
    z_new = z_p + ca.mtimes(K, y - h)
    I_KH = ca.DM.eye(n) - ca.mtimes(K, H)
    P_new = ca.mtimes([I_KH, P_p, I_KH.T]) + ca.mtimes([K, R, K.T])
    return ca.Function(name, [z, P_flat, y, torque, started],
                       [z_new, ca.reshape(P_new, n * n, 1), z_p, ca.reshape(P_p, n * n, 1), done],
                       ["z", "P", "y", "torque", "started"], ["z_next", "P_next", "z_predicted", "P_predicted", "done"])
