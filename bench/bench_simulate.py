"""Simulator benchmarks: the paper's scenarios, the solve_ivp reference, cost against N.

Prints Markdown tables. Times are wall-clock seconds of ``simulate()`` alone
(the plant's modal decomposition, done once per plant, is reported apart as
set-up), best of three, after a warm-up run that compiles the kernel.
"""

from __future__ import annotations

import os
import platform
import time

import numpy as np
from solve_ivp_baseline import simulate_solve_ivp

import plants
from workbench.analysis import metrics
from workbench.sim import modal_engine
from workbench.sim.loop import simulate
from workbench.sim.scenarios import PAPER_SCENARIOS, get_scenario

DT = 1e-3


def _best_of(fn, repeats=3):
    best, value = np.inf, None
    for _ in range(repeats):
        start = time.perf_counter()
        value = fn()
        best = min(best, time.perf_counter() - start)
    return best, value


def scenario_table() -> None:
    print("\n### 100 s of each paper scenario (dt = 1 ms, 10 ms records)\n")
    print("| scenario | two-dof [s] | multi-dof N=200 [s] | solve_ivp N=200 [s] | speed-up | peak ratio: workbench / solve_ivp |")
    print("|---|---|---|---|---|---|")
    for name in PAPER_SCENARIOS:
        scenario = get_scenario(name)
        times = {}
        for plant_name in ("two-dof", "multi-dof"):
            plant = plants.build_plant(plant_name, scenario.phase)
            simulate(plant, scenario, dt=DT, duration=1.0)  # compile + decompose
            times[plant_name], result = _best_of(lambda: simulate(plant, scenario, dt=DT))
        start = time.perf_counter()
        t, w = simulate_solve_ivp(plant, scenario, rtol=1e-5, atol=1e-7)
        t_ivp = time.perf_counter() - start
        window = t >= t[-1] - metrics.DEFAULT_WINDOW
        peak_ivp = w[window].max() / scenario.omega_d
        peak = metrics.omega_bit_peak_ratio(result)
        print(f"| {name} | {times['two-dof']:.4f} | {times['multi-dof']:.4f} | {t_ivp:.2f} | "
              f"{t_ivp / times['multi-dof']:.0f}x | {peak:.5f} / {peak_ivp:.5f} ({100 * (peak / peak_ivp - 1):+.3f} %) |",
              flush=True)


def scaling_table() -> None:
    print("\n### Cost against the number of disks (the first 20 s of two phase-2 scenarios; dt = 1 ms)\n")
    print("Each stick/slip transition changes modal basis, an O(N²) product; smooth drilling has none after start-up.\n")
    print("The set-up diagonalises the slip and stick forms; the column after it times, in the same run, the exact\n"
          "eigenvector condition number (an SVD of the slip form's V) that the set-up computed for each form until\n"
          "2026-12-24 and now only where an O(N²) bound does not clear the limit.\n")
    print("| N | states | set-up (eig) [s] | former exact κ₂ check, one form [s] | stick-slip: wall per simulated s [s] | per step per state [ns] "
          "| transitions | smooth: wall per simulated s [s] | per step per state [ns] |")
    print("|---|---|---|---|---|---|---|---|---|")
    for n_dof in (50, 100, 200, 500, 1000):
        modal_engine._modal.cache_clear()
        modal_engine._discretize_cached.cache_clear()
        plant = plants.build_plant("multi-dof", 2, {"n_dof": n_dof})
        start = time.perf_counter()
        modal_engine.discretize(plant, DT)
        setup = time.perf_counter() - start
        eigenvectors = np.linalg.eig(plant.linear_part().A)[1]
        start = time.perf_counter()
        np.linalg.cond(eigenvectors)
        exact_check = time.perf_counter() - start
        n_states = 2 * n_dof
        cells = []
        for name in ("phase2-stick-slip", "phase2-smooth"):
            scenario = get_scenario(name)
            simulate(plant, scenario, dt=DT, duration=0.1)
            wall, result = _best_of(lambda: simulate(plant, scenario, dt=DT, duration=20.0), repeats=2)
            per_second = wall / 20.0
            cells += [f"{per_second:.5f}", f"{1e9 * per_second * DT / n_states:.1f}"]
            if name == "phase2-stick-slip":
                cells.append(str(len(result.events)))
        print(f"| {n_dof} | {n_states} | {setup:.2f} | {exact_check:.2f} | " + " | ".join(cells) + " |", flush=True)


def main() -> None:
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, numpy {np.__version__}")
    scenario_table()
    scaling_table()


if __name__ == "__main__":
    main()
