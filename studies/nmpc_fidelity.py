"""The NMPC's fidelity gap: designed on the 2-DOF or on a ROM, run on the 200-DOF and on its own model.

    python studies/nmpc_fidelity.py --out reports/nmpc [--jobs 2] [--duration 100] [--scheme converged]

For each design model (``two-dof``; ``rom`` = balanced truncation of the
200-DOF to 16 states with the drive closed), estimator (true, ekf) and
stick–slip scenario, the NMPC is simulated on its own design model and on
``multi-dof`` (N = 200). Writes ``OUT/nmpc_fidelity.json`` (every metric of
every run) and ``OUT/nmpc_fidelity.md`` (the table the README quotes).
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from controllers import build_controller
from controllers.nmpc import NMPC_DEFAULTS, SCHEMES
from plants.sources import PlantSource
from workbench.analysis.metrics import DEFAULT_WINDOW, all_metrics
from workbench.cli import output_folder
from workbench.sim.loop import simulate
from workbench.sim.scenarios import get_scenario
from workbench.threads import one_blas_thread

SCENARIOS = ("phase1-stick-slip", "phase2-stick-slip")
ESTIMATORS = ("true", "ekf")
#: design model → (NMPC settings, the simulator plant that *is* that model).
DESIGNS = {
    "two-dof": ({"model": "two-dof"}, ("catalog", "two-dof", {})),
    "rom16": ({"model": "rom", "model_order": 16},
              ("rom", "rom", {"rom.order": 16, "rom.of": "multi-dof", "rom.channels": "torque"})),
}
TRUTH = ("catalog", "multi-dof", {})


def run_case(design: str, estimator: str, scenario_name: str, evaluated_on: str, duration: float,
             scheme: str) -> dict:
    with one_blas_thread():  # reproducible bit for bit (workbench.threads says why)
        return _run_case(design, estimator, scenario_name, evaluated_on, duration, scheme)


def _run_case(design: str, estimator: str, scenario_name: str, evaluated_on: str, duration: float,
              scheme: str) -> dict:
    scenario = get_scenario(scenario_name)
    settings, own = DESIGNS[design]
    kind, name, overrides = own if evaluated_on == "own" else TRUTH
    plant = PlantSource(kind, name).build(scenario.phase, overrides)
    controller = build_controller("nmpc", plant, scenario, {**settings, "estimator": estimator, "scheme": scheme})
    start = time.perf_counter()
    result = simulate(plant, scenario, controller, duration=duration)
    return {"design": design, "estimator": estimator, "scenario": scenario_name,
            "evaluated_on": "multi-dof" if evaluated_on == "truth" else f"{design} (own)",
            "wall_time": time.perf_counter() - start, **all_metrics(result)}


def _table(rows: list[dict]) -> str:
    lines = ["| design model | estimator | scenario | run on | ssi | stick fraction | tracking RMS [rad/s] "
             "| solve median [ms] | failures: start-up / steady |",
             "|---|---|---|---|---:|---:|---:|---:|---:|"]
    for r in sorted(rows, key=lambda r: (r["design"], r["estimator"], r["scenario"], r["evaluated_on"] != f"{r['design']} (own)")):
        lines.append(f"| {r['design']} | {r['estimator']} | {r['scenario']} | {r['evaluated_on']} | {r['ssi']:.3f} | "
                     f"{r['stick_fraction']:.3f} | {r['tracking_rms']:.3f} | {1e3 * r['solve_time_median']:.1f} | "
                     f"{r['nmpc_failures_startup']} / {r['nmpc_failures']} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="reports/nmpc", type=output_folder)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--duration", type=float, default=100.0)
    parser.add_argument("--scheme", choices=SCHEMES, default=NMPC_DEFAULTS["scheme"])
    args = parser.parse_args()
    cases = [(d, e, s, on, args.duration, args.scheme) for d in DESIGNS for e in ESTIMATORS for s in SCENARIOS for on in ("own", "truth")]
    rows = []
    with ProcessPoolExecutor(args.jobs) as pool:
        futures = {pool.submit(run_case, *case): case for case in cases}
        for i, future in enumerate(as_completed(futures), 1):
            row = future.result()
            rows.append(row)
            print(f"[{i}/{len(cases)}] {row['design']} {row['estimator']} {row['scenario']} on {row['evaluated_on']}: "
                  f"ssi {row['ssi']:.3f}, {row['wall_time']:.0f} s", flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "nmpc_fidelity.json").write_text(json.dumps(rows, indent=2, default=float))
    (out / "nmpc_fidelity.md").write_text(
        f"NMPC fidelity gap ({args.duration:g} s runs, metrics over the last {DEFAULT_WINDOW:g} s, the {args.scheme} "
        f"scheme); `python studies/nmpc_fidelity.py --out {args.out} --scheme {args.scheme}`\n\n" + _table(rows))
    print(f"table in {out / 'nmpc_fidelity.md'}")


if __name__ == "__main__":
    main()
