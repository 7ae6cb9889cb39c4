"""Stick–slip mitigation by the industrial controllers, with their default tuning from each plant.

For phase1-stick-slip and phase2-stick-slip, on two-dof, multi-dof (N = 200) and multi-dof
with a realistic top drive (top_drive.inertia = 2122.3 kg·m²): ssi, stick_fraction and
torque_surface_range [kN·m] of open-loop, pi, soft-torque, soft-speed and z-torque.
Prints a Markdown table. Usage: python studies/mitigation.py
"""

from __future__ import annotations

import sys

import plants
from controllers import build_controller
from workbench.analysis import metrics
from workbench.sim.loop import simulate
from workbench.sim.scenarios import get_scenario

CONTROLLERS = ("open-loop", "pi", "soft-torque", "soft-speed", "z-torque")
PLANTS = (("two-dof", {}), ("multi-dof", {}), ("multi-dof J_td=2122.3", {"top_drive.inertia": 2122.3}))


def main() -> int:
    print("| scenario | plant | " + " | ".join(CONTROLLERS) + " |")
    print("|---|---|" + "---|" * len(CONTROLLERS))
    for scenario_name in ("phase1-stick-slip", "phase2-stick-slip"):
        scenario = get_scenario(scenario_name)
        for label, overrides in PLANTS:
            plant = plants.build_plant(label.split()[0], scenario.phase, overrides)
            cells = []
            for name in CONTROLLERS:
                r = simulate(plant, scenario, build_controller(name, plant, scenario))
                cells.append(f"{metrics.ssi(r):.3f} / {metrics.stick_fraction(r):.3f} / "
                             f"{metrics.torque_surface_range(r) / 1e3:.1f}")
            print(f"| {scenario_name} | {label} | " + " | ".join(cells) + " |", flush=True)
    print("\nCells: ssi / stick_fraction / torque_surface_range [kN·m], last {metrics.DEFAULT_WINDOW:g} s of 100 s.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
