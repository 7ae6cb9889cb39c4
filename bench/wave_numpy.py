"""A straightforward vectorised numpy implementation of the distributed engine's scheme, for the benchmark.

The same method of characteristics as :mod:`workbench.sim.wave_kernel` (interior nodes as whole-array
operations each step, the same top-drive and bit steps for a torque top drive with the bit off bottom) and
the same PI at its sample period with the drive's limits, so that the benchmark compares implementations
of one scheme: ``bench_distributed.py`` checks that both give the same surface torque.
"""

from __future__ import annotations

import numpy as np

from workbench.sim.wave_engine import DistributedEngine


def run_numpy(plant, scenario, kp: float, ki: float, duration: float, dt: float = 1e-3, ctrl_dt: float = 0.01,
              torque_limit: float = 60e3) -> tuple[np.ndarray, np.ndarray]:
    """Surface torque and top-drive speed every ``ctrl_dt`` [s] (N·m, rad/s), the PI ``kp`` [N·m·s/rad], ``ki``
    [N·m/rad] on the scenario's set-point; the top drive torque-driven and the bit off bottom."""
    engine = DistributedEngine(plant, scenario, dt)  # only for its grid and boundary coefficients
    g = engine.grid
    h = engine.h
    n = g.n_cells
    phi, gam_u, gam0, gam1, _ = engine.td
    e, p1, p2 = engine.bitp[:3]
    za, zb = g.impedance[:-1], g.impedance[1:]
    izsum = 1.0 / (za + zb + g.viscous[1:n])
    stat, kin = g.static[1:n], g.kinetic[1:n]
    wp, wm, om = np.zeros(n), np.zeros(n), np.zeros(n - 1)
    x_td, w_bit, a_prev, b_prev = 0.0, 0.0, 0.0, 0.0
    steps_per_sample = round(ctrl_dt / h)
    n_samples = round(duration / ctrl_dt)
    integral, u = 0.0, 0.0
    surface, speed = np.zeros(n_samples), np.zeros(n_samples)
    omega_d, tau = scenario.omega_d, scenario.setpoint_filter
    for k in range(n_samples):
        t = k * ctrl_dt
        ref = omega_d * (1.0 - np.exp(-t / tau)) if tau > 0 else omega_d
        err = ref - x_td
        u = float(np.clip(kp * err + ki * integral, -torque_limit, torque_limit))
        integral += ctrl_dt * err
        for _ in range(steps_per_sample):
            a, b = wp[:-1], wm[1:]
            d = a - b
            limit = np.where(np.abs(om) < plant.string_friction.speed_band, stat, kin)
            f = np.clip(d, -limit, limit)
            w = (d - f) * izsum
            om = w
            new_wp = np.empty(n)
            new_wm = np.empty(n)
            new_wp[1:] = b + 2.0 * zb * w
            new_wm[:-1] = a - 2.0 * za * w
            b1 = wm[0]
            x_td = phi[0, 0] * x_td + gam_u[0] * u + gam0[0] * b_prev + gam1[0] * (b1 - b_prev)
            new_wp[0] = b1 + 2.0 * g.impedance[0] * x_td
            b_prev = b1
            a1 = wp[-1]
            w_bit = e * w_bit + p1 * a_prev + p2 * (a1 - a_prev)
            new_wm[-1] = a1 - 2.0 * g.impedance[-1] * w_bit
            a_prev = a1
            wp, wm = new_wp, new_wm
        surface[k] = wp[0] - g.impedance[0] * x_td
        speed[k] = x_td
    return surface, speed
