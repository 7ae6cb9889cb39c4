"""The paper's comparison: its four scenarios on the 2-DOF and the 200-DOF model.

Writes, under --out (default reports/paper): one folder per scenario with each
plant's timeseries.csv and metrics.json and the paper's figures, and
summary.md with the metrics table (``make demo`` runs the fidelity study instead;
the study file ``studies/paper.toml`` holds the same eight cases).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from workbench.analysis.metrics import DEFAULT_WINDOW, SSI_DEFINITION
from workbench.cli import output_folder
from workbench.runs import simulate_and_write
from workbench.sim.scenarios import PAPER_SCENARIOS, SCENARIOS

PLANTS = ["two-dof", "multi-dof"]
COLUMNS = ["ssi", "stick_fraction", "omega_bit_peak_ratio", "period", "torque_surface_range", "tracking_rms", "settling_time"]


def _cell(value: float) -> str:
    if math.isnan(value):
        return "–"
    if math.isinf(value):
        return "never"
    return f"{value:.4g}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="reports/paper", type=output_folder)
    args = parser.parse_args(argv)
    out = Path(args.out)
    rows = []
    start = time.perf_counter()
    for name in PAPER_SCENARIOS:
        runs = simulate_and_write(PLANTS, name, {}, out / name)
        for plant, (_, metrics) in runs.items():
            rows.append((name, plant, metrics))
        print(f"  {name}: done", flush=True)
    lines = [
        "# The paper's scenarios on the 2-DOF and the 200-DOF model",
        "",
        f"Metrics over the last {DEFAULT_WINDOW:g} s of each 100 s run. {SSI_DEFINITION}; stick_fraction: share of the window "
        "with |omega_bit| < 0.01 rad/s; period: mean time between stick onsets [s]; torque_surface_range [N·m]; "
        "tracking_rms [rad/s]; settling_time: 5 % band of omega_D [s].",
        "",
        "| scenario | plant | " + " | ".join(COLUMNS) + " |",
        "|---|---|" + "---|" * len(COLUMNS),
    ]
    for name, plant, metrics in rows:
        lines.append(f"| {name} | {plant} | " + " | ".join(_cell(metrics[c]) for c in COLUMNS) + " |")
    lines.append("")
    for name in PAPER_SCENARIOS:
        scenario = SCENARIOS[name]
        lines += [f"## {name}", "", scenario.description, ""]
        for fig in ("speeds", "torque_bit", "torque_friction", "bit_speed_vs_twist"):
            lines.append(f"![{fig}]({name}/{fig}.png)")
        lines.append("")
    lines.append(f"Produced by `python studies/paper_demo.py --out {args.out}` in {time.perf_counter() - start:.1f} s.")
    (out / "summary.md").write_text("\n".join(lines) + "\n")
    print(f"report: {out / 'summary.md'} (figures and per-plant results in {out}/<scenario>/)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
