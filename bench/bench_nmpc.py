"""NMPC benchmarks: per-step solve time over a closed loop, by prediction model and solver.

Prints a Markdown table: for each prediction model (``two-dof``; ``rom`` of
order 16, balanced with the drive closed) and solver option, a closed loop of
phase2-stick-slip at the default horizon (2 s, 40 intervals of 50 ms) with the
true state, on the design model itself and (the ROM) on the 200-DOF. Solve
time is the wall time of one NLP solve; the real-time factor is the closed
loop's wall time (solves, estimator, plant) over the simulated time. A run
whose projected wall time exceeds ``MAX_WALL`` is cut to a shorter loop and
says so. A second table gives the median IPOPT solve against the prediction model's states
(the 2-DOF and ROMs of order 8 to 64, 3 s on the 200-DOF): the measurements behind
:data:`controllers.nmpc_setup.MEASURED_SOLVE_TIME`, which estimate a large model's solve time.
"""

from __future__ import annotations

import time

from controllers import build_controller
from controllers.nmpc import SOLVERS
from plants.sources import PlantSource
from workbench.analysis.metrics import solver_metrics
from workbench.sim.loop import simulate
from workbench.sim.scenarios import get_scenario

DURATION = 60.0  # s of simulated closed loop
PROBE = 0.5  # s simulated first, to project the wall time
MAX_WALL = 240.0  # s of wall time allowed for one benchmark row
SAMPLE_PERIOD = 0.05  # s, the NMPC's default dt

CASES = (  # (label, NMPC settings, truth plant source)
    ("two-dof", {"model": "two-dof"}, ("catalog", "two-dof", {})),
    ("rom 16", {"model": "rom", "model_order": 16},
     ("rom", "rom", {"rom.order": 16, "rom.of": "multi-dof", "rom.channels": "torque"})),
    ("rom 16", {"model": "rom", "model_order": 16}, ("catalog", "multi-dof", {})),
)


def _closed_loop(settings, source, scenario, duration):
    kind, name, overrides = source
    plant = PlantSource(kind, name).build(scenario.phase, overrides)
    controller = build_controller("nmpc", plant, scenario, settings)
    start = time.perf_counter()
    result = simulate(plant, scenario, controller, duration=duration)
    return result, time.perf_counter() - start


def against_model_size(scenario, duration: float = 3.0) -> None:
    """Median and p95 solve time against the prediction model's number of states, on the 200-DOF."""
    plant = PlantSource("catalog", "multi-dof").build(scenario.phase, {})
    print(f"\n| prediction model | states | NLP build [s] | solve median [ms] | p95 [ms] |  ({duration:g} s on the 200-DOF, ipopt)")
    print("|---|---:|---:|---:|---:|")
    models = [("two-dof", {"model": "two-dof"})] + [(f"rom {k}", {"model": "rom", "model_order": k}) for k in (8, 16, 32, 64)]
    for label, settings in models:
        start = time.perf_counter()
        controller = build_controller("nmpc", plant, scenario, settings)
        build = time.perf_counter() - start
        m = solver_metrics(simulate(plant, scenario, controller, duration=duration))
        print(f"| {label} | {controller.description['model_states']} | {build:.1f} | "
              f"{1e3 * m['solve_time_median']:.1f} | {1e3 * m['solve_time_p95']:.1f} |", flush=True)


def main() -> None:
    scenario = get_scenario("phase2-stick-slip")
    print("| prediction model | solver | plant | simulated [s] | solve median [ms] | p95 [ms] | max [ms] "
          "| failures: start-up / steady | real-time factor |")
    print("|---|---|---|---:|---:|---:|---:|---:|---:|")
    for label, settings, (kind, name, overrides) in CASES:
        for solver in SOLVERS:
            s = {**settings, "solver": solver}
            source = (kind, name, overrides)
            result, wall = _closed_loop(s, source, scenario, PROBE)
            duration = DURATION
            if wall * DURATION / PROBE > MAX_WALL:
                duration = PROBE
            else:
                result, wall = _closed_loop(s, source, scenario, DURATION)
            m = solver_metrics(result)
            plant_label = "its own model" if name != "multi-dof" else "multi-dof (200)"
            cut = "" if duration == DURATION else f" (cut: {DURATION:g} s would take ~{wall * DURATION / PROBE / 60:.0f} min)"
            print(f"| {label} | {solver} | {plant_label} | {duration:g}{cut} | {1e3 * m['solve_time_median']:.2f} | "
                  f"{1e3 * m['solve_time_p95']:.2f} | {1e3 * m['solve_time_max']:.1f} | {m['nmpc_failures_startup']} / {m['nmpc_failures']} | "
                  f"{wall / duration:.3f} |", flush=True)
    print(f"\nTargets (2-DOF prediction model): median <= 5 ms, max < the sample period ({1e3 * SAMPLE_PERIOD:g} ms).")
    print("Real-time factor < 1: the closed loop runs faster than real time.")
    against_model_size(scenario)


if __name__ == "__main__":
    main()
