"""The tuner's optimisers compared at the same budget: which sampler ``workbench tune`` uses by default.

Two problems, each searched by every method of :data:`workbench.tune.spec.METHODS` from several seeds through
the tuner's own loop (:func:`workbench.tune.search.search`):

- analytic: minimise (x − 2)² + (ln y − ln 0.5)² + (z − 3)² over x ∈ [0, 4], y ∈ [0.05, 5] (log), z ∈ [0, 10],
  subject to x + z ≤ 4; the optimum is x = 1.5, z = 2.5, y = 0.5 with value 0.5;
- soft-speed on the paper's 2-DOF in both stick–slip scenarios over 4 samples of uncertain friction and WOB:
  the CVaR(0.5) of ssi, with gain margin ≥ 2 and phase margin ≥ 30° (the tuner's real evaluator, serial).

The table gives, per method, the best feasible objective after the budget: median and worst over the seeds.
"""

from __future__ import annotations

import math
import tempfile
import time
from pathlib import Path

import numpy as np

from workbench import tune
from workbench.tune.evaluate import Evaluator
from workbench.tune.search import Evaluation, best_trial, search
from workbench.tune.spec import METHODS, Optimiser, Range

SEEDS = (0, 1, 2, 3, 4)
ANALYTIC_TRIALS = 40
REAL_TRIALS = 30
SPACE = (Range("x", 0.0, 4.0), Range("y", 0.05, 5.0, log=True), Range("z", 0.0, 10.0))

REAL = """
name = "bench-optimisers"
controller = "soft-speed"
duration = 40.0
window = 20.0
scenarios = ["phase1-stick-slip", "phase2-stick-slip"]
[[design]]
name = "two-dof"
[uncertainty]
samples = 4
seed = 3
[uncertainty.parameters]
"friction.mu_static" = { distribution = "uniform", low = 0.7, high = 0.9 }
wob_kN = { distribution = "uniform", low = 40, high = 70 }
[search]
k = { low = 0.5, high = 12.0, log = true }
f_t = { low = 0.05, high = 1.0, log = true }
j_comp = { low = 0.0, high = 200.0 }
[objective]
measure = "cvar"
alpha = 0.5
[constraints]
gain_margin = 2.0
phase_margin_deg = 30.0
"""


def analytic(batch: list[dict]) -> list[Evaluation]:
    out = []
    for p in batch:
        value = (p["x"] - 2.0) ** 2 + (math.log(p["y"]) - math.log(0.5)) ** 2 + (p["z"] - 3.0) ** 2
        out.append(Evaluation((value,), {"sum": p["x"] + p["z"] - 4.0}))
    return out


def _best(history) -> float:
    best = best_trial(history)
    return best["evaluation"].values[0] if best is not None and best["evaluation"].feasible else math.inf


def main() -> None:
    print(f"| method | analytic, {ANALYTIC_TRIALS} trials: gap to 0.5, median / worst of {len(SEEDS)} seeds "
          f"| soft-speed on the 2-DOF, {REAL_TRIALS} trials: best CVaR(0.5) of ssi, median / worst | wall [s] |")
    print("|---|---:|---:|---:|")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.toml"
        path.write_text(REAL)
        spec = tune.load(path)
        default = Evaluator(spec, Path(tmp) / "cases")([{}])[0]
        for method in METHODS:
            start = time.perf_counter()
            gaps = [_best(search(SPACE, analytic, Optimiser(method, ANALYTIC_TRIALS, 2, seed), 1,
                                 constraints=("sum",), progress=False)) - 0.5 for seed in SEEDS]
            real = []
            for seed in SEEDS[:3]:
                evaluator = Evaluator(spec, Path(tmp) / "cases")
                real.append(_best(search(spec.search, evaluator, Optimiser(method, REAL_TRIALS, 2, seed), 1,
                                         constraints=evaluator.constraint_names, start=tune.default_start(spec),
                                         progress=False)))
            print(f"| {method} | {np.median(gaps):.3g} / {max(gaps):.3g} | {np.median(real):.3g} / {max(real):.3g} "
                  f"| {time.perf_counter() - start:.1f} |", flush=True)
    held = "meets" if default.feasible else "violates"
    print(f"\nThe default tuning on the real problem: CVaR(0.5) of ssi {default.values[0]:.3g}; it {held} the constraints "
          f"(least margins: {', '.join(f'{k} {v:.3g}' for k, v in default.details.items() if k.endswith('(least)'))}).")


if __name__ == "__main__":
    main()
