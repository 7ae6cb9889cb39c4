"""The NMPC's real-time iteration: condensed QPs, the friction linearised along the prediction.

The prediction model (:mod:`controllers.prediction`) is linear but for the bit friction, so over the horizon
every state is an affine function of the torque commands U = (T*_0..T*_N−1) and the friction values
F = (T̃_f,0..T̃_f,N) at the shooting nodes (each F_k an input of the linear part):

    x_k = Φ^k·x̂ + X_u[k]·U + X_f[k]·F + X_d[k]·d,

with X_u, X_f, X_d built once from Φ, Γ_T, Γ_0, Γ_1 (Markov parameters). Only the bit speed φ_k = c_b·x_k feeds the
friction back. Each sample:

1. **Rollout**: from x̂ with the previous plan shifted one interval, the nonlinear prediction is run forward
   (φ_k = q_k + L[k,:k]·F + β·T̃_f(φ_k), a scalar implicit equation per node solved by safeguarded Newton), giving
   the trajectory φ̄, T̃_f(φ̄) and the friction's slopes s_k along it.
2. **Condensing**: with F_k ≈ T̃_f(φ̄_k) + s_k·(φ_k − φ̄_k), the bit speeds solve a lower-triangular N×N system
   (I − L·diag(s))·φ = …, so φ = φ_0 + W·U, and every output the cost and constraints read is y_0 + W_y·U. The
   objective is least squares in those outputs and the moves, so its Hessian is the Gauss–Newton one. The cost of this step grows with N³ (N = 40 intervals), not with the model's order, which only enters the
   free response O·x̂.
3. **QP**: N variables, the moves z_k = (T*_k − T*_k−1)/T_n (the torque-rate limits are then bounds), the
   torque limits and (dc-motor) the voltage limit as rows; the soft speed floor's penalty acts at the nodes
   where the linearisation trajectory is below the floor. Solved by a CasADi ``conic`` plug-in
   (:data:`QP_SOLVERS`), its arrays shared with CasADi without copies, warm-started from the shifted
   previous solution. With the solvers of :data:`BOUNDS_FIRST` the QP with the moves' bounds alone is solved
   first: where its solution meets every row, it is the whole QP's (the optimum of a convex QP that satisfies
   the constraints left out is the optimum with them; the rows' multipliers are zero), and only where a row is
   violated is the whole QP solved (with the 2-DOF in phase-2 stick–slip 87 % of the QPs end at the first, with
   daqp 29 μs against 88 μs for the whole QP, and every plan of the 60 s loop is bit for bit the whole QP's).
   Where it fails (the voltage limit cannot be met: a top drive already faster than the
   voltage allows), the same QP with the voltage limit softened by one slack σ >= 0 and an exact penalty
   (:data:`VOLTAGE_SLACK_COST`) is solved instead, which is always feasible and, wherever the hard limit can
   be met, has the hard QP's solution — so solving it only when the hard one fails changes no plan.

While an iteration moves the plan by more than ``rti_tolerance``·T_n, another follows, linearised along the
new plan, up to ``rti_iterations``.

**Start** (``rti_start``). With ``shifted`` (default) each sample's first iteration is linearised along the
previous sample's plan shifted one interval and its QP warm-started from that plan's shifted solution and
multipliers: where the NLP has several local minima the iteration follows the one it is on. With ``held``
every sample starts as the first does: every command held at the last one, no warm start (the centre of the
moves' bounds). Where the minimum is unique the two end at the same plan, ``held`` after more iterations; near
a stick they can take different minima (docs/guide/nmpc.md, "The iteration's own start").

**Globalisation** (``rti_globalization``). With ``none`` every QP's plan is taken whole. Where the bit is about
to stick or break away the friction's slope along the prediction reaches ~10⁵ N·m·s/rad, valid over a few
hundredths of a rad/s, and full steps can cycle: with the 2-DOF predicting the 200-DOF in phase-2 stick–slip,
16 samples in 2000 ran to the 20-iteration limit, their first move 0.20 T_n (median; up to 1.1 T_n) from the
NLP's optimum (IPOPT to 1e-10 started from the iteration's plan), where every other sample checked was within
2.4e-7 T_n (measured 2026-12-18; docs/guide/nmpc.md). With ``trust-region`` each step is judged by the NLP's own objective as a function of the
plan (``_merit``: the cost along the nonlinear prediction, the voltage slack at its best): the ratio ρ of
the objective's decrease to the QP's predicted one accepts the step (ρ >= :data:`TRUST_ACCEPT`) or rejects it
and re-solves the same QP with every command within r of the current plan (rows of the QP: r = a quarter of the
rejected step), widening r after a good step that reached it; a step whose predicted decrease is below
:data:`TRUST_FLOOR` of the objective is taken unjudged. The first step has no bound, so where full
steps decrease the objective the iterates are the full-step ones. Stopping: a step below the tolerance, a
trust region shrunk below it, a bounded QP that fails (DAQP, at its 1e-6 primal tolerance, can call a region a
few millionths of T_n wide infeasible), or the iteration limit; the last accepted plan is kept.

Iterated at one state, it converges to the converged NMPC's solution: where the linearisation point is the
QP's own solution, the QP's optimality conditions are the NLP's (the Gauss–Newton Hessian, which leaves out
the friction's curvature, changes how fast the iterations get there, not where they stop);
``tests/test_rti.py`` checks it against IPOPT at 1e-12.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numba import njit

from controllers.interrupts import deferred
from controllers.prediction import PredictionModel
from plants.validation import ConfigError

__all__ = ["QP_SOLVERS", "BOUNDS_FIRST", "VOLTAGE_SLACK_COST", "GLOBALIZATIONS", "STARTS", "TRUST_ACCEPT", "TRUST_WIDEN", "TRUST_SHRINK",
           "TRUST_FLOOR", "Condensed", "RealTimeIteration", "missing_qp_plugin"]

#: ``rti_globalization``: ``none`` takes every QP's plan whole, ``trust-region`` judges each by the NLP's objective.
GLOBALIZATIONS = ("none", "trust-region")
#: ``rti_start``: ``shifted`` starts each sample from the previous plan shifted one interval (warm), ``held`` from
#: the last command held (cold).
STARTS = ("shifted", "held")
#: The trust region accepts a step whose objective decrease is at least this fraction of the QP's prediction.
TRUST_ACCEPT = 0.1
#: The trust region widens (×2) after a step whose decrease exceeds this fraction of the prediction and that
#: reached the region's bound.
TRUST_WIDEN = 0.75
#: A rejected step bounds the next within this fraction of its length (largest change of a command).
TRUST_SHRINK = 0.25
#: A step whose predicted decrease is at most this fraction of the objective (or of 1, if the objective is
#: smaller) is taken whole, unjudged: the objective is known to about 1e-14 of itself (the numba kernel and its
#: CasADi graph agree within 1.2e-14, median 2.8e-16, over the 1554 evaluations of 20 s of the 2-DOF predicting
#: the 200-DOF in phase-2 stick–slip, measured 2026-12-18), so the ratio test cannot judge a smaller decrease —
#: there it rejected steps whose predicted decrease was −3.4e-13 and 8.5e-14, and the two implementations
#: judged them differently.
TRUST_FLOOR = 1e-11

#: The voltage limit's slack σ >= 0 (dc-motor drive; |V_k| <= V_max·(1 + σ) at every node): its cost
#: (linear, quadratic) = ρ·σ + ρ₂·σ², in the objective's units. An exact penalty: where the hard limit can be met,
#: σ = 0 and the plan is the hard problem's, as long as ρ exceeds the sum of the voltage rows' multipliers — at
#: most 106 over the NMPC cases of ``studies/fidelity.toml`` (measured 2026-12-17), against ρ = 10⁴. Where it
#: cannot be met, the plan minimises the overshoot instead of the solve failing.
VOLTAGE_SLACK_COST = (1.0e4, 1.0)

#: QP solvers offered for the real-time iteration: name → (CasADi conic plug-in, its options). The QP is
#: condensed (dense, N variables), so HPIPM — whose CasADi interface takes only the uncondensed optimal-control
#: structure — is not among them.
QP_SOLVERS = {
    "daqp": ("daqp", {"error_on_fail": False}),
    "qpoases": ("qpoases", {"error_on_fail": False, "printLevel": "none", "sparse": False}),
    "qrqp": ("qrqp", {"error_on_fail": False, "print_iter": False, "print_header": False, "print_info": False,
                      "max_iter": 200}),
    "osqp": ("osqp", {"error_on_fail": False, "warm_start_primal": True, "warm_start_dual": True,
                      "osqp": {"verbose": False, "eps_abs": 1e-7, "eps_rel": 1e-7, "max_iter": 20000,
                               "polish": False}}),
    "proxqp": ("proxqp", {"error_on_fail": False, "proxqp": {"eps_abs": 1e-7, "max_iter": 1000}}),
}

#: The QP solvers whose QP is solved with the moves' bounds alone first (the module's docstring, 3.). Not
#: qpOASES: it hot-starts each QP from its last working set, and the extra solve costs more than it saves (the
#: 2-DOF in phase-2 stick–slip, 60 s: median 0.51 ms a sample against 0.28 with the whole QP alone; daqp 0.22
#: against 0.26, OSQP 0.31 against 0.90, PROXQP 0.36 against 0.81, qrqp 0.29 against 2.5; 2026-12-25).
BOUNDS_FIRST = ("daqp", "qrqp", "osqp", "proxqp")


def missing_qp_plugin(name: str) -> str | None:
    """The CasADi conic plug-in QP solver ``name`` needs if this CasADi lacks it, else None."""
    plugin = QP_SOLVERS[name][0]
    return None if ca.has_conic(plugin) else plugin


@dataclass(frozen=True)
class Condensed:
    """The horizon's affine maps of one prediction model, N intervals.

    For the bit-speed argument of the friction (φ_k = c_b·x_k, k = 1..N) and the outputs the NMPC reads —
    ω_bit and ω_td at x_k+1 with T*_k's feedthrough, and (dc-motor) the voltage at x_k with T*_k — each map is
    ``free`` (N × nx, times x̂), ``f0`` (N, times T̃_f,0), ``u`` (N × N, times U), ``f`` (N × N, times F_1..F_N,
    lower triangular) and ``d`` (N, times the disturbance d [N·m]). Stacked as rows 0 (φ), 1 (ω_bit), 2 (ω_td),
    3 (voltage, zeros for a torque drive).
    """

    n: int
    free: np.ndarray   # (4, N, nx)
    f0: np.ndarray     # (4, N)
    u: np.ndarray      # (4, N, N)
    f: np.ndarray      # (4, N, N)
    d: np.ndarray      # (4, N)
    bit_row: np.ndarray
    beta: float
    has_voltage: bool

    @classmethod
    def of(cls, m: PredictionModel, n: int) -> "Condensed":
        """The maps of ``m`` over ``n`` intervals, by the recursion x_k+1 = Φ·x_k + Γ_T·T*_k + Γ_0·(F_k + d) +
        Γ_1·(F_k+1 + d)."""
        nx = m.nx
        ox, xu = [np.eye(nx)], [np.zeros((nx, n))]
        xf, xd = [np.zeros((nx, n + 1))], [np.zeros(nx)]
        for k in range(n):
            ox.append(m.phi @ ox[k])
            u = m.phi @ xu[k]
            u[:, k] += m.gamma_torque
            f = m.phi @ xf[k]
            f[:, k] += m.gamma_start
            f[:, k + 1] += m.gamma_end
            xu.append(u)
            xf.append(f)
            xd.append(m.phi @ xd[k] + m.gamma_start + m.gamma_end)
        for name in ("omega_bit", "omega_td", "voltage"):
            if name in m.friction_feed:
                raise ConfigError(f"controller.scheme = rti: in the prediction model {m.name!r} the output {name} "
                                  "reads the bit friction directly, which the condensing does not carry; expected "
                                  "controller.scheme = converged for this model")
        rows = [(m.bit_row, 0.0, 1), m.outputs["omega_bit"] + (1,), m.outputs["omega_td"] + (1,)]
        rows.append(tuple(m.voltage) + (0,) if m.voltage is not None else (np.zeros(nx), 0.0, 0))
        free, f0, uu, ff, dd = (np.zeros((4, n, nx)), np.zeros((4, n)), np.zeros((4, n, n)),
                                np.zeros((4, n, n)), np.zeros((4, n)))
        for i, (row, feed, lead) in enumerate(rows):
            row = np.asarray(row, dtype=float)
            for k in range(n):
                j = k + lead  # the state node this output reads at interval k
                free[i, k] = row @ ox[j]
                uu[i, k] = row @ xu[j]
                uu[i, k, k] += feed if i > 0 else 0.0
                fj = row @ xf[j]
                f0[i, k], ff[i, k] = fj[0], fj[1:]
                dd[i, k] = row @ xd[j]
        return cls(n, free, f0, uu, ff, dd, np.asarray(m.bit_row, dtype=float), float(m.bit_row @ m.gamma_end),
                   m.voltage is not None)


# fastmath=False stated on every compiled function: unstated, a function inherits the flags of the first caller
# compiled with it, and numba's cache keeps those (workbench.sim.kernel says what that did to results).
@njit(cache=True, fastmath=False)
def _friction(w, ts, tc, gamma, eps):
    root = math.sqrt(w * w + eps * eps)
    decay = math.exp(-gamma * (root - eps))
    level = tc + (ts - tc) * decay
    th = math.tanh(w / eps)
    return th * level, (1.0 - th * th) / eps * level - th * (ts - tc) * decay * gamma * w / root


@njit(cache=True, fastmath=False)
def _rollout(q, u_map, f_map, beta, U, ts, tc, gamma, eps, phi, fr, slope):
    """φ_k, T̃_f(φ_k) and its slope for k = 1..N along the nonlinear prediction with commands U (in place);
    ``q`` the free part of φ (x̂, T̃_f,0 and d). Returns the number of nodes whose Newton solve hit its limit."""
    n = q.shape[0]
    unconverged = 0
    for k in range(n):
        c = q[k]
        for j in range(k + 1):
            c += u_map[k, j] * U[j]
        for j in range(k):
            c += f_map[k, j] * fr[j]
        # w = c + β·T̃(w), β < 0: g(w) = w − c − β·T̃(w) increases; the root lies in c ± |β|·T_s
        lo, hi = c - abs(beta) * ts, c + abs(beta) * ts
        w = c + beta * (fr[k - 1] if k > 0 else 0.0)
        w = min(max(w, lo), hi)
        done = False
        for _ in range(60):
            f, s = _friction(w, ts, tc, gamma, eps)
            g = w - c - beta * f
            if abs(g) <= 1e-13 * max(1.0, abs(w)):
                done = True
                break
            if g > 0.0:
                hi = w
            else:
                lo = w
            trial = w - g / (1.0 - beta * s)
            w = trial if lo <= trial <= hi else 0.5 * (lo + hi)
            if hi - lo <= 1e-15 * max(1.0, abs(w)):
                done = True
                break
        if not done:
            unconverged += 1
        f, s = _friction(w, ts, tc, gamma, eps)
        phi[k], fr[k], slope[k] = w, f, s
    return unconverged


@njit(cache=True, fastmath=False)
def _condense(q, y_free, L, moves_phi, moves_out, f_out, phi, fr, slope, tn, u_last, G, base):
    """The outputs ω_bit, ω_td and voltage at the N nodes, stacked (3N), as y = base + G·z in the moves
    z_k = (T*_k − T*_k−1)/T_n, with the friction linearised at the rollout (φ̄, T̃_f(φ̄), s) (in place). ``q`` and
    ``y_free`` (3N) the free parts of φ and of the outputs (x̂, T̃_f,0, d); ``L`` φ's map from F; ``moves_phi``
    and ``moves_out`` (the outputs' stacked, 3N × N) the maps from U times L₁, the lower-triangular ones
    (U = u_last + T_n·L₁·z); ``f_out`` the outputs' maps from F stacked (3N × N)."""
    n = q.shape[0]
    a = fr - slope * phi  # F ≈ a + s∘φ
    # φ = w0 + V·U (V := the sensitivity W times L₁, U = u_last + T_n·L₁·z): (I − L·diag(s))·[w0 V] = [q + L·a,
    # Pu·L₁], forward substitution (lower triangular: φ_k depends on z_0..z_k only)
    w0, V = np.zeros(n), np.zeros((n, n))
    for k in range(n):
        diag = 1.0 - L[k, k] * slope[k]
        acc = q[k]
        for j in range(k + 1):
            acc += L[k, j] * a[j]
        for j in range(k):
            acc += L[k, j] * slope[j] * w0[j]
        w0[k] = acc / diag
        row = V[k]
        for c in range(k + 1):
            row[c] = moves_phi[k, c]
        for j in range(k):
            coupling = L[k, j] * slope[j]
            for c in range(j + 1):
                row[c] += coupling * V[j, c]
        for c in range(k + 1):
            row[c] /= diag
    sV = V * slope.reshape(n, 1)
    G[:, :] = (moves_out + f_out @ sV) * tn
    base[:] = y_free + f_out @ (a + slope * w0) + (u_last / tn) * G[:, 0]


@njit(cache=True, fastmath=False)
def _qp_data(G, base, guess, r, u_last, tn, weights, limits, has_voltage, H, g, At, lba, uba):
    """The parts of the QP in z that change from one iteration to the next (in place), from the outputs
    y = base + G·z (:func:`_condense`): ``H`` (N × N), ``g``, the voltage columns of ``At`` (N × rows: A
    transposed, i.e. A column-major) and the row bounds. Rows: T*_k within the torque limits (their
    coefficients, and the bounds on z, are constant: :class:`RealTimeIteration` sets them once), then
    (dc-motor) |V_k| within the voltage limit. The soft speed floor's penalty w_floor·max(0, r_f − ω_b)² acts at
    the nodes where the bit speed along ``guess`` is below the floor r_f. The cost is the sum of squares of
    S·z + e (tracking of ω_bit and ω_td, the floor), so H = 2·(SᵀS + w_rate·I) and g = 2·Sᵀe."""
    n = G.shape[1]
    wb, wt, wr, wf, floor = weights[0], weights[1], weights[2], weights[3], weights[4]
    t_min, t_max, vmax = limits[0], limits[1], limits[3]
    scale = max(abs(r), 1.0)
    zg = np.empty(n)  # the moves of guess
    previous = u_last
    for k in range(n):
        zg[k] = (guess[k] - previous) / tn
        previous = guess[k]
    bit_guess = base[:n] + G[:n] @ zg
    S, e = np.empty((3 * n, n)), np.empty(3 * n)
    sb, st, sf = math.sqrt(wb) / scale, math.sqrt(wt) / scale, math.sqrt(wf) / scale
    for k in range(n):
        on = 1.0 if bit_guess[k] < floor * r else 0.0
        for j in range(n):
            S[k, j] = sb * G[k, j]
            S[n + k, j] = st * G[n + k, j]
            S[2 * n + k, j] = on * sf * G[k, j]
        e[k] = sb * (base[k] - r)
        e[n + k] = st * (base[n + k] - r)
        e[2 * n + k] = on * sf * (base[k] - floor * r)
    H[:, :] = 2.0 * (S.T @ S)
    g[:] = 2.0 * (S.T @ e)
    for k in range(n):
        H[k, k] += 2.0 * wr
        lba[k], uba[k] = (t_min - u_last) / tn, (t_max - u_last) / tn
    if has_voltage:
        for k in range(n):
            for j in range(n):
                At[j, n + k] = G[2 * n + k, j] / vmax
            lba[n + k], uba[n + k] = (-vmax - base[2 * n + k]) / vmax, (vmax - base[2 * n + k]) / vmax


@njit(cache=True, fastmath=False)
def _merit(y_free, u_maps, f_maps, U, fr, r, u_last, tn, weights, limits, has_voltage):
    """The NLP's objective (:meth:`controllers.nmpc.Nmpc._build_nlp`) as a function of the commands U [N·m] alone,
    its states, floor slacks and voltage slack at their best for U: the outputs y_i = y_free[i] + u_maps[i+1]·U +
    f_maps[i+1]·F along the rollout's friction F = ``fr``, the tracking, rate and floor costs, and the voltage slack
    σ = max(0, max_k |V_k|/V_max − 1) at its cost :data:`VOLTAGE_SLACK_COST` (dc-motor drive)."""
    n = U.shape[0]
    wb, wt, wr, wf, floor = weights[0], weights[1], weights[2], weights[3], weights[4]
    scale = max(abs(r), 1.0)
    total, excess, previous = 0.0, 0.0, u_last
    y = np.zeros(3)
    for k in range(n):
        for i in range(3):
            acc = y_free[i, k]
            for j in range(k + 1):
                acc += u_maps[i + 1, k, j] * U[j]
            for j in range(n):
                acc += f_maps[i + 1, k, j] * fr[j]
            y[i] = acc
        short = max(0.0, floor * r - y[0])
        move = (U[k] - previous) / tn
        total += (wb * ((y[0] - r) / scale) ** 2 + wt * ((y[1] - r) / scale) ** 2 + wr * move * move
                  + wf * (short / scale) ** 2)
        previous = U[k]
        if has_voltage:
            excess = max(excess, abs(y[2]) / limits[3] - 1.0)
    if excess > 0.0:
        total += VOLTAGE_SLACK_COST[0] * excess + VOLTAGE_SLACK_COST[1] * excess * excess
    return total


@njit(cache=True, fastmath=False)
def _rows_hold(At, z, lba, uba):
    """Whether the moves ``z`` meet every row lba <= A·z <= uba (``At``: A transposed), and are finite."""
    n, rows = At.shape
    for k in range(n):
        if not math.isfinite(z[k]):
            return False
    for r in range(rows):
        v = 0.0
        for k in range(n):
            v += At[k, r] * z[k]
        if not lba[r] <= v <= uba[r]:
            return False
    return True


def _bound(qp: ca.Function, arguments: dict, results: dict) -> tuple:
    """``qp``'s evaluation buffer with its arguments and results bound to numpy arrays (shared with CasADi
    without copies): (buffer, evaluate)."""
    buffer, evaluate = qp.buffer()
    for i, name in enumerate(qp.name_in()):
        if name in arguments:
            buffer.set_arg(i, memoryview(arguments[name].reshape(-1)))
    for i, name in enumerate(qp.name_out()):
        buffer.set_res(i, memoryview(results[name]))
    return buffer, evaluate


class SoftVoltageQp:
    """The real-time iteration's QP with the voltage limit softened (dc-motor drive): N + 1 variables (the moves,
    then the slack σ >= 0, cost :data:`VOLTAGE_SLACK_COST`) and 3N rows (the torque limits, V_k/V_max − σ <= 1,
    V_k/V_max + σ >= −1), assembled from the hard QP's arrays when that one fails. Its solution goes back
    into the hard QP's arrays: the moves, their bounds' multipliers, and each voltage row's multiplier as the
    sum of its two one-sided rows' (one of them is zero)."""

    def __init__(self, rti: "RealTimeIteration", plugin: str, options: dict):
        n = rti.n
        nz, rows = n + 1, 3 * n
        self.qp = ca.conic("rti_soft", plugin, {"h": ca.Sparsity.dense(nz, nz), "a": ca.Sparsity.dense(rows, nz)},
                           dict(options))
        self.H, self.g, self.At = np.zeros((nz, nz)), np.zeros(nz), np.zeros((nz, rows))
        self.lba, self.uba, self.lbx, self.ubx = np.zeros(rows), np.zeros(rows), np.zeros(nz), np.zeros(nz)
        self.x0, self.lam_x0, self.lam_a0 = np.zeros(nz), np.zeros(nz), np.zeros(rows)
        self.z, self.cost, self.lam_x, self.lam_a = np.zeros(nz), np.zeros(1), np.zeros(nz), np.zeros(rows)
        linear, quadratic = VOLTAGE_SLACK_COST
        self.g[n], self.H[n, n] = linear, 2.0 * quadratic
        self.lbx[:n], self.ubx[:n] = rti.lbx, rti.ubx
        self.lbx[n], self.ubx[n] = 0.0, np.inf
        self.At[:n, :n] = rti.At[:, :n]  # the torque rows (constant)
        self.At[n, n:2 * n], self.At[n, 2 * n:] = -1.0, 1.0
        self.lba[n:2 * n], self.uba[2 * n:] = -np.inf, np.inf
        self.buffer, self.evaluate = _bound(self.qp, {
            "h": self.H, "g": self.g, "a": self.At, "lba": self.lba, "uba": self.uba, "lbx": self.lbx,
            "ubx": self.ubx, "x0": self.x0, "lam_x0": self.lam_x0, "lam_a0": self.lam_a0},
            {"x": self.z, "cost": self.cost, "lam_x": self.lam_x, "lam_a": self.lam_a})

    def solve(self, rti: "RealTimeIteration") -> tuple[bool, str]:
        """Solve the softened QP of ``rti``'s current data and warm start; its solution into ``rti``'s arrays.
        Returns (ok, status)."""
        n = rti.n
        self.H[:n, :n], self.g[:n] = rti.H, rti.g
        self.At[:n, n:2 * n] = self.At[:n, 2 * n:] = rti.At[:, n:]
        self.lba[:n], self.uba[:n] = rti.lba[:n], rti.uba[:n]
        self.uba[n:2 * n], self.lba[2 * n:] = rti.uba[n:], rti.lba[n:]
        self.x0[:n], self.lam_x0[:n], self.lam_a0[:n] = rti.z0, rti.lam_x0, rti.lam_a0[:n]
        self.x0[n] = self.lam_x0[n] = 0.0
        self.lam_a0[n:2 * n], self.lam_a0[2 * n:] = np.maximum(rti.lam_a0[n:], 0.0), np.minimum(rti.lam_a0[n:], 0.0)
        self.evaluate()
        stats = self.buffer.stats()
        ok = bool(stats.get("success", False)) and bool(np.all(np.isfinite(self.z)))
        rti.z[:], rti.lam_x[:] = self.z[:n], self.lam_x[:n]
        rti.lam_a[:n], rti.lam_a[n:] = self.lam_a[:n], self.lam_a[n:2 * n] + self.lam_a[2 * n:]
        return ok, str(stats.get("return_status", ""))


class RealTimeIteration:
    """Real-time iterations for the NMPC's problem (its cost, limits and soft floor): up to ``rti_iterations`` a
    sample, each a condensed QP."""

    def __init__(self, model: PredictionModel, n: int, settings: dict, torque_scale: float):
        s = settings
        self.model, self.n, self.tn = model, n, torque_scale
        self.iterations, self.tolerance = s["rti_iterations"], s["rti_tolerance"] * torque_scale
        self.trust_region = s["rti_globalization"] == "trust-region"
        self.held_start = s["rti_start"] == "held"
        self.c = Condensed.of(model, n)
        #: The maps from U times L₁ (U = u_last + T_n·L₁·z, L₁ the lower-triangular ones), from the moves z/T_n:
        #: φ's (``moves_phi``, N × N) and the outputs' stacked (``moves_out``, 3N × N); ``f_out`` the outputs' maps
        #: from F stacked (3N × N) (``_condense``).
        moves = self.c.u @ np.tril(np.ones((n, n)))
        self.moves_phi = np.ascontiguousarray(moves[0])
        self.moves_out = np.ascontiguousarray(moves[1:].reshape(3 * n, n))
        self.f_out = np.ascontiguousarray(self.c.f[1:].reshape(3 * n, n))
        self.weights = np.array([s["weight_bit"], s["weight_td"], s["weight_rate"], s["weight_floor"],
                                 s["speed_floor"]])
        self.limits = np.array([s["torque_min"], s["torque_max"], s["torque_rate_limit"] * s["dt"],
                                s["voltage_limit"]])
        rows = 2 * n if self.c.has_voltage else n
        self.qp_plugin = s["qp_solver"]
        plugin, options = QP_SOLVERS[s["qp_solver"]]
        self.qp = ca.conic("rti", plugin, {"h": ca.Sparsity.dense(n, n), "a": ca.Sparsity.dense(rows, n)},
                           dict(options))
        # the QP's arguments and results, shared with CasADi without copies
        self.H, self.g, self.At = np.zeros((n, n)), np.zeros(n), np.zeros((n, rows))
        self.lba, self.uba, self.lbx, self.ubx = np.zeros(rows), np.zeros(rows), np.zeros(n), np.zeros(n)
        self.z0, self.lam_x0, self.lam_a0 = np.zeros(n), np.zeros(n), np.zeros(rows)
        self.z, self.cost, self.lam_x, self.lam_a = np.zeros(n), np.zeros(1), np.zeros(n), np.zeros(rows)
        # constant: the torque rows (T*_k = u_last + T_n·Σ_{j<=k} z_j) and the moves' bounds (the rate limit)
        self.At[:, :n] = np.triu(np.ones((n, n)))
        self.lbx[:], self.ubx[:] = -self.limits[2] / torque_scale, self.limits[2] / torque_scale
        self.buffer, self.evaluate = _bound(self.qp, {
            "h": self.H, "g": self.g, "a": self.At, "lba": self.lba, "uba": self.uba, "lbx": self.lbx,
            "ubx": self.ubx, "x0": self.z0, "lam_x0": self.lam_x0, "lam_a0": self.lam_a0},
            {"x": self.z, "cost": self.cost, "lam_x": self.lam_x, "lam_a": self.lam_a})
        #: The QP with the moves' bounds alone, solved first with the solvers of :data:`BOUNDS_FIRST` (else None).
        self.bounds_first = s["qp_solver"] in BOUNDS_FIRST
        if self.bounds_first:
            bounds_qp = ca.conic("rti_bounds", plugin, {"h": ca.Sparsity.dense(n, n), "a": ca.Sparsity(0, n)},
                                 dict(options))
            self._no_rows = np.zeros(0)  # (its rows' multipliers: none; referenced here while CasADi holds it)
            self.bounds_buffer, self.bounds_evaluate = _bound(bounds_qp, {
                "h": self.H, "g": self.g, "lbx": self.lbx, "ubx": self.ubx, "x0": self.z0, "lam_x0": self.lam_x0},
                {"x": self.z, "cost": self.cost, "lam_x": self.lam_x, "lam_a": self._no_rows})
            _rows_hold(self.At, self.z, self.lba, self.uba)  # compiles the kernel
        #: The QP with the voltage limit softened, solved where the hard one fails (dc-motor drive).
        self.soft = SoftVoltageQp(self, plugin, options) if self.c.has_voltage else None
        self._prepare_data(self.free_parts(np.zeros(model.nx), 0.0), 0.0, 0.0, np.zeros(n))  # compiles the kernels
        if self.trust_region:
            self.merit(np.zeros(model.nx), 0.0, 0.0, 0.0, np.zeros(n))
        #: The iteration and the NLP's objective as CasADi Functions to evaluate instead of the kernels
        #: (controller.backend = casadi: :func:`controllers.rti_codegen.iteration_function` and ``merit_function``);
        #: ``predicted`` the last evaluated iteration's predicted decrease.
        self.function: ca.Function | None = None
        self.merit_function: ca.Function | None = None
        self.predicted = 0.0
        self.reset()

    def reset(self) -> None:
        """Forget the warm start and the plan."""
        self.z0[:], self.lam_x0[:], self.lam_a0[:] = 0.0, 0.0, 0.0
        self.plan: np.ndarray | None = None

    def free_parts(self, x_hat: np.ndarray, disturbance: float) -> tuple[np.ndarray, np.ndarray]:
        """The free parts (no U, no F_1..F_N) of φ and of the three outputs at x̂ with disturbance d [N·m]."""
        c, m = self.c, self.model
        f_start = float(m.friction(float(c.bit_row @ x_hat)))
        free = c.free @ x_hat + c.f0 * f_start + c.d * disturbance  # (4, N)
        return free[0], free[1:]

    def trajectory(self, q: np.ndarray, U: np.ndarray):
        """The nonlinear prediction's bit speed φ_k [rad/s], friction [N·m] and slope [N·m·s/rad] for k = 1..N
        under commands U [N·m] from the free part ``q`` of φ, and the number of nodes whose implicit friction
        solve did not converge."""
        m, n = self.model, self.n
        phi, fr, slope = np.zeros(n), np.zeros(n), np.zeros(n)
        bad = _rollout(q, self.c.u[0], self.c.f[0], self.c.beta, np.ascontiguousarray(U, dtype=float),
                       m.t_static, m.t_coulomb, m.gamma, m.eps, phi, fr, slope)
        return phi, fr, slope, bad

    def merit(self, x_hat: np.ndarray, r: float, u_last: float, disturbance: float, U: np.ndarray) -> float:
        """The NLP's objective at commands U [N·m] from x̂ along the nonlinear prediction (the kernel ``_merit``)."""
        free = self.free_parts(x_hat, disturbance)
        return self._merit_along(free, r, u_last, U, self.trajectory(free[0], U))

    def _merit_along(self, free: tuple, r: float, u_last: float, U: np.ndarray, path: tuple) -> float:
        """:meth:`merit` from the free parts ``free`` = :meth:`free_parts` (x̂, d) of this sample and the rollout
        ``path`` = :meth:`trajectory` along U."""
        return _merit(free[1], self.c.u, self.c.f, np.ascontiguousarray(U, dtype=float), path[1], r, u_last, self.tn,
                      self.weights, self.limits, self.c.has_voltage)

    def _prepare_data(self, free: tuple, r, u_last, guess, path: tuple | None = None) -> int:
        """The QP's data of this sample in the shared arrays from its free parts ``free`` = :meth:`free_parts`
        (x̂, d): rollout along ``guess`` (or ``path``, that rollout if the caller has it), condensing, cost and
        rows. Returns the number of rollout nodes whose implicit friction solve hit its iteration limit."""
        n = self.n
        q, y_free = free
        phi, fr, slope, unconverged = self.trajectory(q, guess) if path is None else path
        G, base = np.empty((3 * n, n)), np.empty(3 * n)
        _condense(q, y_free.reshape(-1), self.c.f[0], self.moves_phi, self.moves_out, self.f_out, phi, fr, slope,
                  self.tn, u_last, G, base)
        _qp_data(G, base, guess, r, u_last, self.tn, self.weights, self.limits, self.c.has_voltage,
                 self.H, self.g, self.At, self.lba, self.uba)
        return unconverged

    def _iteration(self, x_hat, r, u_last, disturbance, guess, radius: float = math.inf,
                   free: tuple | None = None, path: tuple | None = None) -> tuple:
        """One iteration from the warm start in ``z0``/``lam_*0``, its solution in ``z``/``lam_*``: (plan [N·m],
        its largest change from ``guess`` [N·m], ok, the QP's status, unconverged rollout nodes), every command
        within ``radius`` [N·m] of ``guess`` (the trust region; rows of the QP); ``free``: the sample's
        :meth:`free_parts` (x̂, d) and ``path`` the rollout along ``guess`` if the caller has them. By the numba
        kernels and the QP's CasADi interface, or by :attr:`function` (the same iteration as one CasADi Function,
        :func:`controllers.rti_codegen.iteration_function`, evaluated by CasADi's virtual machine) if it is set."""
        if self.function is not None:
            with deferred():  # (a Ctrl-C inside CasADi's bindings: once the results are read)
                out = self.function(x_hat, r, u_last, disturbance, guess, self.z0, self.lam_x0, self.lam_a0, radius)
                self.z[:], self.lam_x[:], self.lam_a[:] = (np.asarray(v).ravel() for v in out[:3])
                self.predicted = float(out[7])
                ok = bool(float(out[5]))
                plan, change, unconverged = np.asarray(out[3]).ravel(), float(out[4]), int(float(out[6]))
            return plan, change, ok, "vm: " + ("solved" if ok else "failed"), unconverged
        bad = self._prepare_data(self.free_parts(x_hat, disturbance) if free is None else free, r, u_last, guess,
                                 path)
        if radius < math.inf:
            n = self.n
            self.lba[:n] = np.maximum(self.lba[:n], (guess - radius - u_last) / self.tn)
            self.uba[:n] = np.maximum(np.minimum(self.uba[:n], (guess + radius - u_last) / self.tn), self.lba[:n])
        ok, status = self._solve_qp()
        if not ok and self.soft is not None:
            ok, status = self.soft.solve(self)
            status = "voltage limit softened: " + status
        plan = u_last + self.tn * np.cumsum(self.z)
        return plan, float(np.max(np.abs(plan - guess))), ok, status, bad

    def _solve_qp(self) -> tuple[bool, str]:
        """Solve the QP in the shared arrays into ``z``/``lam_*``: (:data:`BOUNDS_FIRST`) with the moves' bounds
        alone, and where that solution violates a row, whole (the module's docstring, 3.). Returns (ok, the
        solver's status)."""
        if self.bounds_first:
            self.bounds_evaluate()
            stats = self.bounds_buffer.stats()
            if stats.get("success", False) and _rows_hold(self.At, self.z, self.lba, self.uba):
                self.lam_a[:] = 0.0
                return True, str(stats.get("return_status", ""))
        self.evaluate()
        stats = self.buffer.stats()
        ok = bool(stats.get("success", False)) and bool(np.all(np.isfinite(self.z)))
        return ok, str(stats.get("return_status", ""))

    def _restore(self) -> None:
        """The solution and multipliers of the last accepted plan (its warm start: the previous iteration's, or at
        the first the shifted previous sample's) back in ``z``/``lam_*``, after a rejected step."""
        self.z[:], self.lam_x[:], self.lam_a[:] = self.z0, self.lam_x0, self.lam_a0

    def _predicted_decrease(self, u_last: float, guess: np.ndarray) -> float:
        """The QP's objective at ``guess`` [N·m] less at its solution ``z``: the decrease it predicts (>= 0)."""
        if self.function is not None:
            return self.predicted
        zg = np.diff(np.concatenate([[u_last], guess])) / self.tn
        z = self.z
        return float(0.5 * zg @ self.H @ zg + self.g @ zg - (0.5 * z @ self.H @ z + self.g @ z))

    def step(self, x_hat: np.ndarray, r: float, u_last: float, disturbance: float, info: dict) -> np.ndarray | None:
        """The plan U [N·m] of this sample, or None when a QP fails. The first iteration is linearised along the
        shifted previous plan (with ``rti_start = held``, and after a failed sample, along the last command held);
        while an iteration moves the plan by more than ``rti_tolerance``·T_n, another
        follows, linearised along its plan, up to ``rti_iterations`` in all. ``info`` gets the QP's status,
        the iterations taken, the time [s] (rollouts, condensing and QPs) and ``friction_unconverged``, the
        rollout nodes whose friction solve hit its iteration limit (their last iterate is used). With the trust
        region a step the NLP's objective does not confirm is rejected and its QP solved again closer to the
        plan (a rejected step counts as an iteration; the module's docstring)."""
        n = self.n
        start = time.perf_counter()
        if self.held_start:
            self.reset()
        guess = self.plan if self.plan is not None else np.full(n, u_last)
        unconverged, taken, ok, status = 0, 0, False, ""
        radius = math.inf
        free = self.free_parts(x_hat, disturbance) if self.function is None else None  # the same every iteration

        def objective(U: np.ndarray) -> tuple:
            """The NLP's objective at U and the rollout along U (the next iteration's, if U is accepted)."""
            if self.merit_function is not None:
                with deferred():
                    return float(self.merit_function(x_hat, r, u_last, disturbance, U)), None
            path = self.trajectory(free[0], U)
            return self._merit_along(free, r, u_last, U, path), path

        merit, path = objective(guess) if self.trust_region else (0.0, None)
        while taken < self.iterations:
            plan, change, ok, status, bad = self._iteration(x_hat, r, u_last, disturbance, guess, radius, free, path)
            unconverged += bad
            taken += 1
            if not ok and radius < math.inf:  # a bounded QP failed: the last accepted plan stands
                ok, status = True, f"trust region's QP failed ({status}): the last accepted plan kept"
                self._restore()
                break
            if not ok:
                break
            if self.trust_region and change > self.tolerance:
                trial, trial_path = objective(plan)
                predicted = self._predicted_decrease(u_last, guess)
                if predicted > TRUST_FLOOR * max(1.0, abs(merit)):  # else too small to judge: taken whole
                    if merit - trial < TRUST_ACCEPT * predicted:
                        radius = TRUST_SHRINK * change  # rejected: the same QP again, its plan closer to this one
                        self._restore()
                        if radius <= self.tolerance:
                            break
                        continue
                    if merit - trial > TRUST_WIDEN * predicted and change >= radius * (1.0 - 1e-9):
                        radius *= 2.0
                merit, path = trial, trial_path
            guess = plan
            if change <= self.tolerance:
                break
            self.z0[:] = self.z
            self.lam_x0[:], self.lam_a0[:] = self.lam_x, self.lam_a
        info.update(status=status, iterations=taken, solve_time=time.perf_counter() - start,
                    friction_unconverged=unconverged)
        if not ok:
            self.plan = None
            self.z0[:], self.lam_x0[:], self.lam_a0[:] = 0.0, 0.0, 0.0
            return None
        U, z = guess, self.z
        self.plan = np.concatenate([U[1:], U[-1:]])
        self.z0[:-1], self.z0[-1] = z[1:], 0.0
        self.lam_x0[:-1], self.lam_x0[-1] = self.lam_x[1:], 0.0
        for block in (slice(0, n), slice(n, len(self.lam_a))):
            part = self.lam_a[block]
            self.lam_a0[block] = np.concatenate([part[1:], part[-1:]])
        return U
