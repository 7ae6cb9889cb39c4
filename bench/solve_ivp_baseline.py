"""A straightforward reference: the same plant integrated by scipy's solve_ivp.

Event-driven Karnopp switching: slipping, the bit is free with T_f = T_c(ω_b)·sgn(ω_b)
and a terminal event at ω_b = 0; sticking, the bit row is held (projected
dynamics) and a terminal event at |T_e| = T_s. Stiff integrator (BDF) with the
exact Jacobian. Used only by the benchmarks, to time the workbench's kernel
against and to cross-check its results.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp
from scipy.sparse import csr_matrix

__all__ = ["simulate_solve_ivp"]


def simulate_solve_ivp(plant, scenario, *, rtol=1e-7, atol=1e-9, record_interval=0.01, method="BDF"):
    """Return (t, omega_bit) sampled every ``record_interval`` [s] over the scenario."""
    sys = plant.linear_part()
    A, B, C = sys.A, sys.B, sys.C
    names = list(sys.output_labels)
    cb = C[names.index("omega_bit")]
    bu, bf = B[:, 0], B[:, 1]
    cbe = cb @ bf
    te_row = -(cb @ A) / cbe
    P = np.eye(A.shape[0]) - np.outer(bf, cb) / cbe
    A_stick, bu_stick = P @ A, P @ bu
    u = plant.top_drive.open_loop_command(scenario.omega_d)
    fr, radius, wob = plant.friction, plant.bit_radius, scenario.wob
    t_static = fr.static_torque(radius, wob)
    jac_slip, jac_stick = csr_matrix(A), csr_matrix(A_stick)

    def slip_rhs(t, x, s):  # s: the slip direction, fixed over a slip segment
        w = cb @ x
        return A @ x + bu * u + bf * (s * fr.sliding_torque(max(s * w, 0.0), radius, wob))

    def stick_rhs(t, x):
        return A_stick @ x + bu_stick * u

    t_end = scenario.duration
    grid = np.arange(0.0, t_end + 1e-9, record_interval)
    out_t, out_w = [0.0], [0.0]
    x = np.zeros(A.shape[0])
    t, stuck, sigma = 0.0, True, 1.0
    while t < t_end - 1e-12:
        t_eval = grid[(grid > t + 1e-12) & (grid <= t_end)]
        if stuck:
            def breakaway(tt, xx):
                return abs(te_row @ xx) - t_static
            breakaway.terminal, breakaway.direction = True, 1
            sol = solve_ivp(stick_rhs, (t, t_end), x, method=method, jac=jac_stick, rtol=rtol, atol=atol,
                            events=breakaway, t_eval=t_eval)
        else:
            def stop(tt, xx, s=sigma):
                return s * (cb @ xx)
            stop.terminal, stop.direction = True, -1
            sol = solve_ivp(slip_rhs, (t, t_end), x, method=method, jac=jac_slip, rtol=rtol, atol=atol,
                            events=stop, t_eval=t_eval, args=(sigma,))
        out_t.extend(sol.t)
        out_w.extend(np.zeros_like(sol.t) if stuck else cb @ sol.y)
        if sol.status < 0:
            raise RuntimeError(f"solve_ivp failed at t = {sol.t[-1]:.6g} s: {sol.message}")
        if sol.t_events[0].size == 0:
            break
        t = sol.t_events[0][0]
        x = P @ sol.y_events[0][0]
        te = te_row @ x
        if stuck:
            stuck, sigma = False, np.sign(te)
        elif abs(te) <= t_static:
            stuck = True
        else:
            sigma = np.sign(te)
    return np.array(out_t), np.array(out_w)
