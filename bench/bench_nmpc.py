"""NMPC benchmarks: per-step solve time over a closed loop, by prediction model and solver.

Prints a Markdown table: for each prediction model (``two-dof``; ``rom`` of
order 16, balanced with the drive closed) and scheme (the converged NLP with each
NLP solver, the real-time iteration with each QP solver this CasADi has and with daqp and the trust region
(``controller.rti_globalization``) or the held start (``controller.rti_start``), and the exported iteration — the
CasADi Function the C is generated from — in CasADi's virtual machine and as the compiled C library,
``controller.backend`` casadi and c, the latter also with the trust region), a closed loop of
phase2-stick-slip at the default horizon (2 s, 40 intervals of 50 ms) with the
true state, on the design model itself and (the ROM) on the 200-DOF, all on one BLAS thread. The time
per sample is the wall time of one NLP solve (converged) or of one iteration's rollout, condensing and QP
(rti): median, p95, p99 and max, and how many exceeded the sample period; the real-time factor is the closed
loop's wall time (solves, estimator, plant) over the simulated time. A run
whose projected wall time exceeds ``MAX_WALL`` is cut to a shorter loop and
says so. A second table gives the median IPOPT solve against the prediction model's states
(the 2-DOF and ROMs of order 8 to 64, 3 s on the 200-DOF): the measurements behind
:data:`controllers.nmpc_setup.MEASURED_SOLVE_TIME`, which estimate a large model's solve time.
"""

from __future__ import annotations

import os
import sys
import time
from contextlib import contextmanager

import numpy as np

from controllers import build_controller
from controllers.nmpc import SOLVERS
from controllers.rti import QP_SOLVERS, missing_qp_plugin
from plants.sources import PlantSource
from workbench.analysis.metrics import solver_metrics
from workbench.sim.loop import simulate
from workbench.sim.scenarios import get_scenario
from workbench.threads import one_blas_thread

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


@contextmanager
def _no_c_stdout():
    """Drops what C libraries print to the process's stdout meanwhile (qpOASES's licence banner, printed when a
    solver is built)."""
    sys.stdout.flush()
    saved = os.dup(1)
    with open(os.devnull, "w") as null:
        os.dup2(null.fileno(), 1)
        try:
            yield
        finally:
            os.dup2(saved, 1)
            os.close(saved)


def _closed_loop(settings, source, scenario, duration):
    kind, name, overrides = source
    plant = PlantSource(kind, name).build(scenario.phase, overrides)
    with _no_c_stdout():
        controller = build_controller("nmpc", plant, scenario, settings)
    start = time.perf_counter()
    result = simulate(plant, scenario, controller, duration=duration)
    return result, time.perf_counter() - start


def against_model_size(scenario, duration: float = 3.0) -> None:
    """Median and p95 solve time against the prediction model's number of states, on the 200-DOF."""
    plant = PlantSource("catalog", "multi-dof").build(scenario.phase, {})
    print(f"\n| prediction model | states | NLP build [s] | solve median [ms] | p95 [ms] |  ({duration:g} s on the 200-DOF, ipopt)")
    print("|---|---:|---:|---:|---:|")
    models = [("two-dof", {"model": "two-dof", "scheme": "converged"})] + [(f"rom {k}", {"model": "rom", "model_order": k, "scheme": "converged"}) for k in (8, 16, 32, 64)]
    for label, settings in models:
        start = time.perf_counter()
        controller = build_controller("nmpc", plant, scenario, settings)
        build = time.perf_counter() - start
        m = solver_metrics(simulate(plant, scenario, controller, duration=duration))
        print(f"| {label} | {controller.description['model_states']} | {build:.1f} | "
              f"{1e3 * m['solve_time_median']:.1f} | {1e3 * m['solve_time_p95']:.1f} |", flush=True)


def _schemes():
    """(label, settings) of every scheme this CasADi offers: the converged NLP per solver, the RTI per QP solver."""
    rows = [(f"converged {solver}", {"scheme": "converged", "solver": solver}) for solver in SOLVERS]
    rows += [(f"rti {qp}", {"scheme": "rti", "qp_solver": qp}) for qp in QP_SOLVERS if not missing_qp_plugin(qp)]
    exported = {"scheme": "rti", "qp_solver": "daqp"}
    rows.append(("rti daqp, trust region", {**exported, "rti_globalization": "trust-region"}))
    rows.append(("rti daqp, held start", {**exported, "rti_start": "held"}))
    return rows + [("rti daqp, exported iteration in CasADi's VM", {**exported, "backend": "casadi"}),
                   ("rti daqp, exported C library", {**exported, "backend": "c"}),
                   ("rti daqp, trust region, exported C library",
                    {**exported, "rti_globalization": "trust-region", "backend": "c"})]


def main() -> None:
    scenario = get_scenario("phase2-stick-slip")
    with one_blas_thread():
        print("| prediction model | scheme | plant | simulated [s] | median [ms] | p95 [ms] | p99 [ms] | max [ms] "
              f"| failures: start-up / steady | over {1e3 * SAMPLE_PERIOD:g} ms | real-time factor |")
        print("|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")
        medians = {}
        for label, settings, (kind, name, overrides) in CASES:
            for scheme, extra in _schemes():
                s = {**settings, **extra}
                source = (kind, name, overrides)
                result, wall = _closed_loop(s, source, scenario, PROBE)
                duration = DURATION
                if wall * DURATION / PROBE > MAX_WALL:
                    duration = PROBE
                else:
                    result, wall = _closed_loop(s, source, scenario, DURATION)
                m = solver_metrics(result)
                medians[(label, name, scheme)] = m["solve_time_median"]
                over = int(np.sum(np.asarray(result.log["solve_time"]) > SAMPLE_PERIOD))
                plant_label = "its own model" if name != "multi-dof" else "multi-dof (200)"
                cut = "" if duration == DURATION else f" (cut: {DURATION:g} s would take ~{wall * DURATION / PROBE / 60:.0f} min)"
                print(f"| {label} | {scheme} | {plant_label} | {duration:g}{cut} | {1e3 * m['solve_time_median']:.3f} | "
                      f"{1e3 * m['solve_time_p95']:.3f} | {1e3 * m['solve_time_p99']:.3f} | {1e3 * m['solve_time_max']:.2f} | "
                      f"{m['nmpc_failures_startup']} / {m['nmpc_failures']} | {over} | {wall / duration:.3f} |", flush=True)
        print()
        for label, _, (_, name, _) in CASES:
            vm, c = (medians[(label, name, f"rti daqp, exported {k}")] for k in ("iteration in CasADi's VM", "C library"))
            print(f"{label} on {name}: the exported C library {vm / c:.2f}x faster than the same iteration in CasADi's "
                  f"VM (median per sample)")
        print("\nTargets: RTI on ROM 16 median <= 1 ms and p99 <= 5 ms, on the 2-DOF median <= 0.3 ms; steady failures 0;"
              " the C library at least 2x faster than the VM.")
        print("Times are per sample: the converged scheme's NLP solve; the RTI's rollout, condensing and QP; "
              "the C library's whole sample (estimator included) through ctypes.")
        print("Real-time factor < 1: the closed loop runs faster than real time.")
        against_model_size(scenario)


if __name__ == "__main__":
    main()
