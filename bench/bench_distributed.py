"""The distributed engine: Well B's start-up (Aarsnes & Shor), compiled against a vectorised numpy version of the
same scheme (``wave_numpy.py``), and its cost against the number of cells.

100 s of ``aarsnes-shor-startup`` on ``aarsnes-shor-well-b`` (off bottom, friction along the string; the PI
38 kN·m·s/rad, 100 kN·m/rad every 10 ms, the drive's rate limit lifted as their code has none), wall seconds of
``simulate()`` on one core after a warm-up that compiles (the engine as ``simulate`` builds it: without the per-node
energy sums, which the numpy version does not keep either). Target: ≤ 0.5 s at 1000 cells and ≥ 20× faster than
numpy. The numpy version runs 5 s, scaled to 100 s (it is linear in time); the two alternate over five rounds and
the best of each is reported; the numpy surface torque is checked against the engine's over those 5 s.
"""

from __future__ import annotations

import time

import numpy as np

import plants
from controllers.industrial import build_pi
from plants.drive import DriveLimits
from bench_closed_loop import _best_of
from wave_numpy import run_numpy
from workbench.sim.loop import simulate
from workbench.sim.scenarios import get_scenario
from workbench.sim.wave_engine import grid_for

DURATION = 100.0
#: The loop step: a 10 ms controller period over 11, which puts the grid at 983 cells (1000 would need a cell step
#: of 0.893 ms, not a divisor of the controller period).
DT = 0.01 / 11
NUMPY_DURATION = 5.0
#: The Stribeck decay of the friction along the string in the Karnopp–Stribeck row [s/rad] (the bit's law's).
STRIBECK_DECAY = 0.9
#: Rounds of one compiled and one numpy run each; the best of each is reported.
ROUNDS = 5
TARGET_SECONDS = 0.5
TARGET_SPEEDUP = 20.0


def _run(plant, scenario, duration, dt=DT):
    controller = build_pi(plant, dt=0.01, kp=38e3, ki=100e3)
    return simulate(plant, scenario, controller, dt=dt, duration=duration,
                    drive_limits=DriveLimits(torque_rate_limit=1e9))


def main() -> None:
    scenario = get_scenario("aarsnes-shor-startup")
    plant = plants.build_plant("aarsnes-shor-well-b", None)
    _run(plant, scenario, 1.0)  # compile
    result = _run(plant, scenario, NUMPY_DURATION)
    surface, _ = run_numpy(plant, scenario, 38e3, 100e3, NUMPY_DURATION, dt=DT)
    ours = result.signals["torque_surface"][1:]
    agreement = float(np.max(np.abs(ours - surface)) / np.max(np.abs(surface)))
    cells = grid_for(plant, DT)[1].n_cells
    compiled, numpy_seconds = np.inf, np.inf
    for _ in range(ROUNDS):  # interleaved, so that the machine's slow spells hit both alike
        compiled = min(compiled, _best_of(lambda: _run(plant, scenario, DURATION), repeats=1))
        numpy_seconds = min(numpy_seconds, _best_of(lambda: run_numpy(plant, scenario, 38e3, 100e3, NUMPY_DURATION,
                                                                      dt=DT), repeats=1) * DURATION / NUMPY_DURATION)
    print(f"\n### Distributed string: {DURATION:g} s of Well B's start-up ({cells} cells, "
          f"loop step {DT * 1e3:.3f} ms), one core\n")
    print("| implementation | wall [s] | speed-up | target |")
    print("|---|---:|---:|---|")
    print(f"| compiled engine (`simulate`) | {compiled:.3f} | 1 | <= {TARGET_SECONDS} s: "
          f"{'met' if compiled <= TARGET_SECONDS else 'NOT met'} |")
    print(f"| vectorised numpy ({NUMPY_DURATION:g} s, ×{DURATION / NUMPY_DURATION:g}) | {numpy_seconds:.2f} | {numpy_seconds / compiled:.0f}× slower | "
          f">= {TARGET_SPEEDUP:g}×: {'met' if numpy_seconds / compiled >= TARGET_SPEEDUP else 'NOT met'} |")
    stribeck = plants.build_plant("aarsnes-shor-well-b", None, {"string_friction.stribeck_decay": STRIBECK_DECAY})
    _run(stribeck, scenario, 1.0)
    with_decay = min(_best_of(lambda: _run(stribeck, scenario, DURATION), repeats=1) for _ in range(3))
    print(f"| compiled, Karnopp–Stribeck cells (γ = {STRIBECK_DECAY:g} s/rad) | {with_decay:.3f} | "
          f"{with_decay / compiled:.1f}× the above | |")
    print(f"\nsame scheme: the numpy surface torque differs from the engine's by at most {agreement:.1e} of its range\n")
    print("| cells | cell step [ms] | wall [s] | ns per cell-step |")
    print("|---:|---:|---:|---:|")
    for per_sample in (1, 2, 4, 11, 22, 44):  # cell steps per 10 ms controller sample: 89 to 3929 cells
        dt = 0.01 / per_sample
        p = plants.build_plant("aarsnes-shor-well-b", None, {"cells": round(0.893 / dt)})
        seconds = _best_of(lambda: _run(p, scenario, DURATION, dt))
        _, grid = grid_for(p, dt)
        steps = DURATION / grid.dt
        print(f"| {grid.n_cells} | {grid.dt * 1e3:.3f} | {seconds:.3f} | {seconds / (steps * grid.n_cells) * 1e9:.2f} |")


if __name__ == "__main__":
    main()
