"""Reduced-order models: simulation speed against the full 200-DOF model, and the cost of reducing.

Wall-clock seconds, best of seven after a warm-up (kernel compiled, modal forms cached).
"""

from __future__ import annotations

import time

import numpy as np

import plants
from plants import rom as rom_module
from plants.rom import reduce_plant
from workbench.analysis import metrics
from workbench.sim.loop import simulate
from workbench.sim.scenarios import get_scenario

ORDERS = (12, 16, 20)


def _timed(plant, scenario, repeats=7):
    simulate(plant, scenario, duration=1.0)
    best, result = np.inf, None
    for _ in range(repeats):
        start = time.perf_counter()
        result = simulate(plant, scenario)
        best = min(best, time.perf_counter() - start)
    return best, result


def speed_table() -> None:
    print("\n### 100 s simulated: full 200-DOF against its balanced truncations (dt = 1 ms)\n")
    print("| scenario | full [s] | " + " | ".join(f"ROM {r} [s]" for r in ORDERS)
          + " | speed-up ROM 16 | ROM 16 vs full: ssi, peak ratio, period, stick fraction |")
    print("|---|---|" + "---|" * len(ORDERS) + "---|---|")
    for name in ("phase1-stick-slip", "phase2-stick-slip"):
        scenario = get_scenario(name)
        full = plants.build_plant("multi-dof", scenario.phase)
        t_full, r_full = _timed(full, scenario)
        times, r16 = [], None
        for order in ORDERS:
            t, r = _timed(reduce_plant(full, order), scenario)
            times.append(t)
            if order == 16:
                r16 = r
        rel = [100 * (m(r16) / m(r_full) - 1) for m in (metrics.ssi, metrics.omega_bit_peak_ratio, metrics.period)]
        d_stick = metrics.stick_fraction(r16) - metrics.stick_fraction(r_full)
        print(f"| {name} | {t_full:.4f} | " + " | ".join(f"{t:.4f}" for t in times)
              + f" | {t_full / times[1]:.1f}x | {rel[0]:+.2f} %, {rel[1]:+.2f} %, {rel[2]:+.2f} %, {d_stick:+.4f} |",
              flush=True)


def cost_table() -> None:
    print("\n### Cost of the reduction against N (phase 2, to order 16; Hankel SVD + truncation, slycot)\n")
    print("The H∞ norm is computed only for a reduction to a tolerance (until 2026-12-24 with every balancing).\n")
    print("| N | states | Hankel singular values [s] | truncation [s] | H∞ norm, a tolerance only [s] |")
    print("|---|---|---|---|---|")
    for n_dof in (50, 100, 200, 400):
        for cached in (rom_module._unit_linear, rom_module._hankel_values, rom_module._reduced_linear,
                       rom_module._hinf_norm):
            cached.cache_clear()
        full = plants.build_plant("multi-dof", 2, {"n_dof": n_dof})
        start = time.perf_counter()
        rom_module.hankel_singular_values(full)
        t_hsv = time.perf_counter() - start
        start = time.perf_counter()
        reduce_plant(full, 16).linear_part()
        t_red = time.perf_counter() - start
        start = time.perf_counter()
        rom_module._hinf_norm(full)
        t_norm = time.perf_counter() - start
        print(f"| {n_dof} | {2 * n_dof} | {t_hsv:.2f} | {t_red:.2f} | {t_norm:.2f} |", flush=True)


def main() -> None:
    speed_table()
    cost_table()


if __name__ == "__main__":
    main()
