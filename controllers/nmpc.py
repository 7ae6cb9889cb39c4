"""Nonlinear MPC of the top-drive torque on CasADi, with a state estimator and a fallback.

Every ``dt`` [s] the controller estimates the prediction model's state
(:mod:`controllers.estimators`) and solves, by multiple shooting over
N = horizon/dt intervals (:mod:`controllers.prediction`: exact linear part, implicit friction hold),

    min  Σ_{k=1..N} w_bit·((ω_b,k − r)/s)² + w_td·((ω_td,k − r)/s)²
              + w_rate·((T*_k−1 − T*_k−2)/T_n)² + w_floor·(σ_k/s)²
              + ρ·σ_V + ρ₂·σ_V²  (dc-motor)
    s.t. x_0 = x̂, x_k+1 = F(x_k, T*_k) (implicit), T_min <= T*_k <= T_max, |ΔT*_k| <= Ṫ_max·dt,
         |V_k| <= V_max·(1 + σ_V), σ_V >= 0 (dc-motor), ω_b,k >= floor·r − σ_k, σ_k >= 0,

with F the prediction model carrying the estimated bit-torque disturbance d
(offset-free: :class:`~controllers.estimators.ExtendedKalman`),
s = max(|r|, 1 rad/s), T_n = T_s (the model's static friction torque), T*_−1 the
torque applied last. The soft floor (``speed_floor``, a fraction of r)
discourages the bit from stalling. The voltage limit is softened by one slack σ_V with an exact penalty
(:data:`controllers.rti.VOLTAGE_SLACK_COST`): the plan is the hard limit's wherever that can be met, and the
problem stays feasible where it cannot (a top drive already faster than the voltage allows). ``scheme = rti`` (default) takes real-time iterations on the condensed
problem (:mod:`controllers.rti`); ``scheme = converged`` builds the NLP once (SX, expanded) and
solves it warm-started from the shifted previous solution. A converged solve that stops at its iteration limit
still leaves its last iterate as the next sample's warm start (not as a plan): from a stuck bit the
first solves do not converge in ``max_iter`` iterations from a cold start, and carrying the iterate
over lets the iterations of successive samples add up instead of starting again each time.

It never raises in the loop. When a solve fails (solver status not a
success, non-finite measurements or estimate, or — with ``deadline`` [s] —
a solve slower than the deadline), it applies the next move of the last good
plan; when that plan is used up, the ``fallback`` controller's command (it
runs on the same measurements every sample so its state is current); with no
usable measurements, the last command is held. ``info`` reports success,
solver status, iterations, solve time [s], and the estimate of ω_bit.
"""

from __future__ import annotations

import math
import time

import casadi as ca
import numpy as np

from controllers.estimators import ExtendedKalman, TrueState
from controllers.interrupts import deferred, delivered_after
from controllers.prediction import PredictionModel
from controllers.rti import VOLTAGE_SLACK_COST, RealTimeIteration
from plants.drive import DRIVE_KEYS, DriveLimits
from plants.validation import one_line

__all__ = ["Nmpc", "NMPC_DEFAULTS", "SCHEMES", "SOLVERS"]

#: The schemes: ``converged`` solves the NLP each sample (``solver``, up to ``max_iter`` iterations);
#: ``rti`` takes up to ``rti_iterations`` real-time iterations (:mod:`controllers.rti`, QP solver ``qp_solver``).
SCHEMES = ("converged", "rti")

#: Solver options offered: name → (CasADi plugin, its options). IPOPT to 1e-8 (and up to ``max_iter`` = 300
#: iterations): at 1e-6 and 25 iterations the converged scheme was not the converged law — predicting the ROM
#: in phase-1 stick–slip with the 2-DOF, 72 % of its solves stopped at 25 iterations, and predicting the
#: 200-DOF its closed-loop ssi was 0.42 at 1e-6, 0.22 at 1e-8 and 0.23 at 1e-10; from 1e-8 to 1e-10 the ssi of
#: the four such cases moved by at most 0.016 (docs/guide/nmpc.md).
SOLVERS = {
    "ipopt": ("ipopt", {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                        "ipopt.warm_start_init_point": "yes", "ipopt.tol": 1e-8,
                        "ipopt.acceptable_tol": 1e-8}),
    "sqp": ("sqpmethod", {"print_time": False, "print_header": False, "print_iteration": False,
                          "print_status": False, "qpsol": "qrqp", "tol_pr": 1e-6, "tol_du": 1e-6,
                          "qpsol_options": {"print_iter": False, "print_header": False, "error_on_fail": False,
                                            "max_iter": 200}}),
}
_ITERATIONS = {"ipopt": "ipopt.max_iter", "sqp": "max_iter"}
#: The options ``nlp_tolerance`` sets, per solver (its default, None, keeps those of :data:`SOLVERS`).
_TOLERANCES = {"ipopt": ("ipopt.tol", "ipopt.acceptable_tol"), "sqp": ("tol_pr", "tol_du")}

#: Settings and defaults (units: :func:`controllers.nmpc_setup.build_nmpc`); None = derived.
NMPC_DEFAULTS = {
    "model": None, "model_order": 16, "model_of": "multi-dof", "model_wob": None,
    "model_mu_static": None, "model_mu_coulomb": None, "model_stribeck_decay": None,
    "torque_min": None, "torque_max": None,
    "dt": 0.05, "horizon": 2.0, "drive_dt": 0.01,
    "weight_bit": 1.0, "weight_td": 0.1, "weight_rate": 0.1, "weight_floor": 100.0, "speed_floor": 0.3,
    "friction_smoothing": 0.5, "torque_limit": DriveLimits.torque_limit,
    "torque_rate_limit": DriveLimits.torque_rate_limit, "voltage_limit": DriveLimits.voltage_limit,
    "current_time_constant": DriveLimits.current_time_constant, "scheme": "rti", "qp_solver": "daqp",
    "rti_iterations": 20, "rti_tolerance": 1e-6, "rti_globalization": "none", "rti_start": "shifted",
    "backend": "python",
    "solver": "ipopt", "max_iter": 300, "nlp_tolerance": None, "ipopt_mu_init": 1e-3, "deadline": None,
    "estimator": "true", "fallback": "soft-speed",
    "ekf_sigma_speed": 0.1, "ekf_sigma_torque": 1000.0, "ekf_sigma_current": 50.0, "ekf_sigma_mwd": 0.2,
    "ekf_sigma_bit": 2000.0, "ekf_sigma_td": 500.0, "ekf_sigma_disturbance": 500.0,
}


class Nmpc:
    """The NMPC controller (interface of :mod:`controllers.base`); built by ``build_nmpc``."""

    commands_torque = True
    reads_truth = True

    def __init__(self, model: PredictionModel, settings: dict, fallback, description: dict):
        s = settings
        self.name, self.model, self.settings = "nmpc", model, s
        self.dt, self.drive_dt, self.torque_limit = s["dt"], s["drive_dt"], s["torque_limit"]
        #: The drive the prediction model and the constraints assume (the loop checks it is the simulated one).
        self.assumed_drive = DriveLimits(**{key: s[key] for key in DRIVE_KEYS})
        self.fallback, self.description = fallback, description
        self.n = round(s["horizon"] / s["dt"])
        #: The torque [N·m] that scales the moves in the cost and the QP: the bit's static torque at the model's WOB, or,
        #: off bottom (no bit torque), the drive's torque limit.
        self.torque_scale = max(model.t_static, 1.0) if model.t_static > 0.0 else s["torque_limit"]
        self.rti = RealTimeIteration(model, self.n, s, self.torque_scale) if s["scheme"] == "rti" else None
        self._nlp = None
        if self.rti is None:
            self._build_nlp()
        if s["estimator"] == "true":
            self.estimator = TrueState(model)
        else:
            self.estimator = ExtendedKalman(
                model, sigma_speed=s["ekf_sigma_speed"], sigma_torque=s["ekf_sigma_torque"],
                sigma_current=s["ekf_sigma_current"], sigma_mwd=s["ekf_sigma_mwd"],
                sigma_bit=s["ekf_sigma_bit"], sigma_td=s["ekf_sigma_td"],
                sigma_disturbance=s["ekf_sigma_disturbance"])
        self.compiled = None
        if s["backend"] == "casadi":  # the exported iteration, evaluated by CasADi's virtual machine
            from controllers.rti_codegen import iteration_function, merit_function

            self.rti.function = iteration_function(self.rti)
            if self.rti.trust_region:
                self.rti.merit_function = merit_function(self.rti)
        elif s["backend"] == "c":  # the exported C library runs the whole sample (controllers.nmpc_export)
            from controllers.nmpc_export import compiled_nmpc

            self.compiled = compiled_nmpc(self)
        self.reset()

    # -- the NLP ------------------------------------------------------------------------------
    def _build_nlp(self) -> None:
        """The multiple-shooting NLP and its solver (the converged scheme; built on demand for the RTI's
        :meth:`linearised_law`)."""
        m, s, n = self.model, self.settings, self.n
        x0, r, u_last, dist = ca.SX.sym("x0", m.nx), ca.SX.sym("r"), ca.SX.sym("u_last"), ca.SX.sym("d")
        scale = ca.fmax(ca.fabs(r), 1.0)
        X = [ca.SX.sym(f"x{k}", m.nx) for k in range(n + 1)]
        U = [ca.SX.sym(f"u{k}") for k in range(n)]
        S = [ca.SX.sym(f"s{k}") for k in range(n)]
        w, g, lbg, ubg, cost = [], [], [], [], 0
        rate = s["torque_rate_limit"] * s["dt"]
        lbw, ubw = [], []
        slack = ca.SX.sym("voltage_slack")  # σ, the last variable (dc-motor drive)
        for k in range(n + 1):
            w.append(X[k])
            lbw += [-np.inf] * m.nx
            ubw += [np.inf] * m.nx
            if k == 0:
                g.append(X[0] - x0)
                lbg += [0.0] * m.nx
                ubg += [0.0] * m.nx
            if k == n:
                break
            w += [U[k], S[k]]
            lbw += [s["torque_min"], 0.0]
            ubw += [s["torque_max"], np.inf]
            previous = u_last if k == 0 else U[k - 1]
            g.append(U[k] - previous)
            lbg.append(-rate)
            ubg.append(rate)
            if m.voltage is not None:  # V_k/V_max − σ <= 1 and V_k/V_max + σ >= −1
                row, d = m.voltage
                v = (ca.dot(ca.DM(row), X[k]) + d * U[k]) / s["voltage_limit"]
                g += [v - slack, v + slack]
                lbg += [-np.inf, -1.0]
                ubg += [1.0, np.inf]
            g.append(m.output("omega_bit", X[k + 1], U[k]) - s["speed_floor"] * r + S[k])
            lbg.append(0.0)
            ubg.append(np.inf)
            g.append(m.residual(X[k], X[k + 1], U[k], dist))
            lbg += [0.0] * m.nx
            ubg += [0.0] * m.nx
            e_bit = (m.output("omega_bit", X[k + 1], U[k]) - r) / scale
            e_td = (m.output("omega_td", X[k + 1], U[k]) - r) / scale
            du = (U[k] - previous) / self.torque_scale
            cost += s["weight_bit"] * e_bit**2 + s["weight_td"] * e_td**2 + s["weight_rate"] * du**2 \
                + s["weight_floor"] * (S[k] / scale) ** 2
        if m.voltage is not None:
            w.append(slack)
            lbw.append(0.0)
            ubw.append(np.inf)
            linear, quadratic = VOLTAGE_SLACK_COST
            cost += linear * slack + quadratic * slack**2
        self.layout = (m.nx, n)
        self.slack_start = np.zeros(1 if m.voltage is not None else 0)  # σ_V's start, after x_N
        self.lbw, self.ubw = np.array(lbw), np.array(ubw)
        self.lbg, self.ubg = np.array(lbg), np.array(ubg)
        nlp = {"x": ca.vertcat(*w), "f": cost, "g": ca.vertcat(*g), "p": ca.vertcat(x0, r, u_last, dist)}
        self._nlp = nlp
        self.solver = self.nlp_solver()

    def nlp_solver(self, **changes) -> ca.Function:
        """The converged scheme's solver of the NLP (``_build_nlp``) with the settings ``solver``, ``max_iter``,
        ``nlp_tolerance`` and ``ipopt_mu_init``, those named in ``changes`` changed (``studies/nmpc_minima.py``
        solves the same NLP from the same start with another first barrier parameter)."""
        s = {**self.settings, **changes}
        plugin, options = SOLVERS[s["solver"]]
        options = {**options, "expand": True, _ITERATIONS[s["solver"]]: int(s["max_iter"])}
        if s["nlp_tolerance"] is not None:
            options.update(dict.fromkeys(_TOLERANCES[s["solver"]], s["nlp_tolerance"]))
        if s["solver"] == "ipopt":
            options["ipopt.mu_init"] = float(s["ipopt_mu_init"])
        return ca.nlpsol("nmpc", plugin, self._nlp, options)

    def _unpack(self, wv: np.ndarray):
        nx, n = self.layout
        stride = nx + 2
        X = np.array([wv[k * stride: k * stride + nx] for k in range(n + 1)])
        U = np.array([wv[k * stride + nx] for k in range(n)])
        return X, U

    def _rollout(self, x_hat: np.ndarray) -> np.ndarray:
        """A cold start: the model run from x̂ with the last command held, no slack."""
        parts, x = [], x_hat
        for _ in range(self.n):
            parts += [x, [self.applied, 0.0]]
            x = self.model.step(x, self.applied, self.estimator.disturbance)[0]
        parts += [x, self.slack_start]
        return np.concatenate(parts)

    def _shifted(self, wv: np.ndarray) -> np.ndarray:
        """The solution moved one interval forward, its last interval repeated from x_N."""
        nx, n = self.layout
        stride = nx + 2
        end = n * stride + nx
        last_x, last_us = wv[n * stride:end], wv[(n - 1) * stride + nx: n * stride]
        return np.concatenate([wv[stride: n * stride], last_x, last_us, last_x, wv[end:]])

    # -- the controller interface ------------------------------------------------------------
    def reset(self) -> None:
        """Clear the plan, the warm start, the estimator and the fallback controller before a run."""
        self.estimator.reset()
        if self.compiled is not None:
            self.compiled.reset()
        if self.rti is not None:
            self.rti.reset()
        if self.fallback is not None:
            self.fallback.reset()
        if self._nlp is not None:
            self.w0 = np.zeros(len(self.lbw))
            self.lam_x0 = np.zeros(len(self.lbw))
            self.lam_g0 = np.zeros(len(self.lbg))
        self.warm = False  # w0 and the multipliers hold a (shifted) iterate to start the next solve from
        self.plan: np.ndarray | None = None
        self.solution: np.ndarray | None = None
        self.iterated: tuple | None = None  # the RTI's last good sample: (x̂, plan [N·m], disturbance [N·m])
        self.plan_index = 0
        self.applied = 0.0

    def step(self, t: float, y: dict, r: float) -> tuple[float, dict]:
        """One sample: estimate the state, solve the NLP warm-started from the shifted plan and return its first
        torque move [N·m] (or the next move of the last good plan, the fallback's, or the held command) with
        ``info`` (``success``, solve time [s], source of the command)."""
        finite = all(math.isfinite(float(v)) for k, v in y.items() if k not in ("truth", "omega_bit_mwd_time"))
        if self.compiled is not None:
            return self._step_compiled(t, y, r, finite)
        x_hat, measured = self.estimator.update(y, self.applied)
        fallback_u = None
        if self.fallback is not None and finite:
            fallback_u, _ = self.fallback.step(t, y, r)
        info = {"success": False, "status": "", "iterations": 0, "solve_time": 0.0, "late": False,
                "friction_unconverged": 0,
                "omega_bit_est": float(self.model.output("omega_bit", x_hat, self.applied)),
                "disturbance_est": float(self.estimator.disturbance), "source": "nmpc"}
        if measured and finite and np.all(np.isfinite(x_hat)):
            command, ok = self._solve(x_hat, r, info) if self.rti is None else self._iterate(x_hat, r, info)
        else:
            info["status"] = "measurement not finite"
            command, ok = None, False
        if not ok:
            command = self._recover(fallback_u, info)
        rate = self.settings["torque_rate_limit"] * self.dt
        command = min(max(command, self.applied - rate), self.applied + rate)
        command = min(max(command, self.settings["torque_min"]), self.settings["torque_max"])
        self.applied = command
        return command, info

    def _step_compiled(self, t: float, y: dict, r: float, finite: bool) -> tuple[float, dict]:
        """One sample by the exported C library (estimator, iterations, recovery and limits in ``nmpc_step``);
        the fallback controller runs here, its command passed in."""
        fallback_u = self.fallback.step(t, y, r)[0] if self.fallback is not None and finite else None
        start = time.perf_counter()
        command, ok, iterations, unconverged, source, bit, d = self.compiled.step(t, y, r, finite, fallback_u)
        elapsed = time.perf_counter() - start
        if source == "fallback":
            source = f"fallback {self.fallback.name}"
        info = {"success": ok, "status": "c: " + ("solved" if ok else "failed" if finite else "measurement not finite"),
                "iterations": iterations, "solve_time": elapsed, "late": False, "friction_unconverged": unconverged,
                "omega_bit_est": bit, "disturbance_est": d, "source": source}
        self.applied = command
        return command, info

    def solve_from(self, solver: ca.Function, x_hat: np.ndarray, r: float, u_last: float, disturbance: float,
                   w0: np.ndarray, lam_x0: np.ndarray, lam_g0: np.ndarray) -> dict:
        """``solver`` (the scheme's own or one of :meth:`nlp_solver`) on the NLP at estimate x̂, set-point r [rad/s],
        last command [N·m] and disturbance [N·m], from the variables ``w0`` (their x_0 replaced by x̂) and
        multipliers: CasADi's result (``studies/nmpc_minima.py`` replays recorded solves by it)."""
        w0 = w0.copy()
        w0[:self.layout[0]] = x_hat
        with delivered_after():  # a Ctrl-C during the solve stops the run, not only the solve
            return solver(x0=w0, p=np.concatenate([x_hat, [r, u_last, disturbance]]), lbx=self.lbw, ubx=self.ubw,
                          lbg=self.lbg, ubg=self.ubg, lam_x0=lam_x0, lam_g0=lam_g0)

    def _solve(self, x_hat, r, info) -> tuple[float | None, bool]:
        w0 = self.w0 if self.warm else self._rollout(x_hat)
        start = time.perf_counter()
        try:
            sol = self.solve_from(self.solver, x_hat, r, self.applied, self.estimator.disturbance, w0,
                                  self.lam_x0, self.lam_g0)
            with deferred():  # CasADi's results read: a Ctrl-C stops the run once they are
                stats = self.solver.stats()
                wv, lam_x, lam_g = (np.array(sol[key]).ravel() for key in ("x", "lam_x", "lam_g"))
        except RuntimeError as error:  # CasADi raises on evaluation errors; the loop must go on
            info.update(status=f"error: {one_line(error)}", solve_time=time.perf_counter() - start)
            return None, False
        elapsed = time.perf_counter() - start
        ok = bool(stats.get("success", False)) and bool(np.all(np.isfinite(wv)))
        info.update(status=str(stats.get("return_status", "")), iterations=int(stats.get("iter_count", 0)),
                    solve_time=elapsed)
        late = self._late(info)
        if not late:  # converged or stopped at the iteration limit in time: the next solve starts from here
            self._keep_iterate(wv, lam_x, lam_g)
        if not ok or late:
            return None, False
        self.solution = wv
        _, U = self._unpack(wv)
        self.plan, self.plan_index = U, 1
        info["success"] = True
        return float(U[0]), True

    def _iterate(self, x_hat, r, info) -> tuple[float | None, bool]:
        """One real-time iteration; like a solve, a failed or late one applies no command of its own."""
        plan = self.rti.step(x_hat, r, self.applied, self.estimator.disturbance, info)
        late = self._late(info)
        if plan is None or late:
            return None, False
        self.plan, self.plan_index = plan, 1
        self.iterated = (x_hat.copy(), plan.copy(), float(self.estimator.disturbance))
        info["success"] = True
        return float(plan[0]), True

    def _late(self, info) -> bool:
        """Whether this sample's ``solve_time`` exceeded ``deadline`` (recorded in ``info``: ``late``, and the
        status marked)."""
        deadline = self.settings["deadline"]
        info["late"] = late = deadline is not None and info["solve_time"] > deadline
        if late:
            info["status"] += " (late)"
        return late

    def _keep_iterate(self, wv: np.ndarray, lam_x: np.ndarray, lam_g: np.ndarray) -> None:
        """Warm-start the next solve from this one's iterate and multipliers, shifted one interval (if finite)."""
        if np.all(np.isfinite(wv)) and np.all(np.isfinite(lam_x)) and np.all(np.isfinite(lam_g)):
            self.w0, self.lam_x0, self.lam_g0, self.warm = self._shifted(wv), lam_x, lam_g, True

    def _recover(self, fallback_u, info) -> float:
        if self.plan is not None and self.plan_index < len(self.plan):
            info["source"] = "shifted plan"
            command = float(self.plan[self.plan_index])
            self.plan_index += 1
            return command
        if fallback_u is not None:
            info["source"] = f"fallback {self.fallback.name}"
            return float(fallback_u)
        info["source"] = "hold"
        return self.applied

    def linearised_law(self, x: np.ndarray, r: float, u_last: float, disturbance: float = 0.0,
                       rel_step: float = 1e-4) -> dict:
        """The first optimal move T*_0(x̂, r, T*_−1, d) linearised at a point, by central differences of
        converged solves (IPOPT to 1e-12, warm-started from the solution at the point).

        Returns ``command`` [N·m] at the point and the derivatives ``state`` (∂T*/∂x̂, one per model
        state), ``reference`` (∂T*/∂r [N·m·s/rad]), ``last`` (∂T*/∂T*_−1) and ``disturbance`` (∂T*/∂d).
        Each step is ``rel_step`` of the quantity's scale (its magnitude at the point, at least 1).
        """
        if self._nlp is None:
            self._build_nlp()
        precise = ca.nlpsol("nmpc_precise", "ipopt", self._nlp, {
            **SOLVERS["ipopt"][1], "expand": True, "ipopt.tol": 1e-12, "ipopt.acceptable_tol": 1e-12,
            "ipopt.max_iter": 500, "ipopt.mu_init": 1e-8})
        nx, n = self.layout
        base = np.concatenate([np.asarray(x, float), [r, u_last, disturbance]])
        guess = np.concatenate([np.concatenate([base[:nx], [u_last, 0.0]]) for _ in range(n)]
                               + [base[:nx], self.slack_start])

        def solve(p, start, lam_x, lam_g):
            with delivered_after():
                sol = precise(x0=start, p=p, lbx=self.lbw, ubx=self.ubw, lbg=self.lbg, ubg=self.ubg,
                              lam_x0=lam_x, lam_g0=lam_g)
            if not precise.stats().get("success", False):
                raise RuntimeError(f"NMPC linearisation: a solve did not converge ({precise.stats()['return_status']})")
            return sol

        at = solve(base, guess, np.zeros(len(self.lbw)), np.zeros(len(self.lbg)))
        warm = (np.array(at["x"]).ravel(), np.array(at["lam_x"]).ravel(), np.array(at["lam_g"]).ravel())
        derivative = np.zeros(len(base))
        for i in range(len(base)):
            h = rel_step * max(abs(base[i]), 1.0)
            moves = []
            for sign in (1.0, -1.0):
                p = base.copy()
                p[i] += sign * h
                start = warm[0].copy()
                start[:nx] = p[:nx]
                moves.append(float(np.array(solve(p, start, warm[1], warm[2])["x"]).ravel()[nx]))
            derivative[i] = (moves[0] - moves[1]) / (2.0 * h)
        return {"command": float(warm[0][nx]), "state": derivative[:nx], "reference": float(derivative[nx]),
                "last": float(derivative[nx + 1]), "disturbance": float(derivative[nx + 2])}

    def predicted(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The last successful plan and its prediction: (states x_0..x_N, torque commands T*_0..T*_N−1 [N·m]),
        or None. For the real-time iteration the states are the prediction model run from that sample's
        estimate under the plan (the trajectory its next iteration linearises along)."""
        if self.rti is None:
            return None if self.solution is None else self._unpack(self.solution)
        if self.iterated is None:
            return None
        x, plan, disturbance = self.iterated
        states = [x]
        for torque in plan:
            states.append(self.model.step(states[-1], torque, disturbance)[0])
        return np.array(states), plan

    def config(self) -> dict:
        """The resolved NMPC settings (weights, horizon [s], periods [s], limits, prediction model, estimator)."""
        return {"name": self.name, **self.settings, **self.description,
                "intervals": self.n}
