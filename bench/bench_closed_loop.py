"""Closed loops against the open loop: the Python loop and the compiled loop for each linear controller.

100 s of phase-2 stick–slip (dt = 1 ms, controller every 10 ms) on the 2-DOF, the 200-DOF's ROM of
order 16 (balanced in the torque channels, the ROM closed-loop studies use) and the 200-DOF. Wall
seconds of ``simulate()``, best of three after a warm-up that compiles; the ratio is the compiled
closed loop's time over the open loop's (targets: within 3× on the 2-DOF and the ROM, 1.5× on the 200-DOF).
"""

from __future__ import annotations

import time

import numpy as np

import plants
from controllers import build_controller
from plants.rom import reduce_plant
from workbench.sim.loop import simulate
from workbench.sim.scenarios import get_scenario

LINEAR = ("pi", "soft-speed", "soft-torque", "z-torque")
TARGETS = {"two-dof": 3.0, "rom 16": 3.0, "multi-dof N=200": 1.5}


def _best_of(fn, repeats=3):
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def main() -> None:
    scenario = get_scenario("phase2-stick-slip")
    full = plants.build_plant("multi-dof", scenario.phase)
    plant_set = {"two-dof": plants.build_plant("two-dof", scenario.phase),
                 "rom 16": reduce_plant(full, order=16, channels="torque"), "multi-dof N=200": full}
    print("\n### Closed loops against the open loop (100 s of phase2-stick-slip, dt = 1 ms, controller every 10 ms)\n")
    print("| plant | open loop [s] | controller | Python loop [s] | compiled loop [s] | compiled / open | target |")
    print("|---|---:|---|---:|---:|---:|---|")
    for label, plant in plant_set.items():
        simulate(plant, scenario, duration=1.0)
        t_open = _best_of(lambda: simulate(plant, scenario))
        for name in LINEAR:
            controller = build_controller(name, plant, scenario, {})
            for loop in ("python", "compiled"):
                simulate(plant, scenario, controller, duration=1.0, loop=loop)
            t_python = _best_of(lambda: simulate(plant, scenario, controller, loop="python"), repeats=2)
            t_compiled = _best_of(lambda: simulate(plant, scenario, controller, loop="compiled"))
            ratio = t_compiled / t_open
            verdict = "met" if ratio <= TARGETS[label] else "missed"
            print(f"| {label} | {t_open:.4f} | {name} | {t_python:.3f} | {t_compiled:.4f} | {ratio:.2f}x | "
                  f"<= {TARGETS[label]:g}x: {verdict} |", flush=True)


if __name__ == "__main__":
    main()
