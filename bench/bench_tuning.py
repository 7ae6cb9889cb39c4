"""Notebook responsiveness: the wall time of one slider change in tune_soft_speed.ipynb.

A slider change re-runs ``workbench.tuning.closed_loop`` (soft-speed, phase2-stick-slip, 100 s simulated,
with the linearised closed-loop poles) on one fidelity; the plant's set-up (the ROM's reduction, the modal
forms) is cached by the first call, so the table shows the first call and the best of five after it.
"""

from __future__ import annotations

import time

from workbench import tuning


def main() -> None:
    print("| fidelity | first call [s] | per slider change [s] |")
    print("|---|---:|---:|")
    for label in tuning.FIDELITIES:
        start = time.perf_counter()
        tuning.closed_loop(label, "soft-speed", {"k": 4.0, "f_t": 0.214}, "phase2-stick-slip", 100.0, 124.0, 100.0)
        first = time.perf_counter() - start
        best = min(tuning.closed_loop(label, "soft-speed", {"k": 4.0 + i, "f_t": 0.214}, "phase2-stick-slip",
                                      100.0, 124.0, 100.0).wall_time for i in range(5))
        print(f"| {label} | {first:.2f} | {best:.2f} |", flush=True)
    print("\nTarget: under 1 s per slider change on the 2-DOF and the ROM.")


if __name__ == "__main__":
    main()
