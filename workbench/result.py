"""The result of one simulation: sampled signals, events and the resolved configuration."""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["SimResult"]


@dataclass
class SimResult:
    """Signals sampled at ``t`` [s], by the names of MODEL.md §6 (SI units).

    ``stuck`` is 1 where the bit is held by static friction. ``events`` is an
    (k, 2) array of (time [s], kind) with kind 1 = stick onset, 2 = break-away,
    located inside the simulation step. ``config`` is the resolved plant,
    scenario, controller and simulation settings. ``log`` holds the
    controller's ``info`` at its sample instants (``log["t"]`` [s]; numbers as
    arrays, text as lists). ``diagnostics`` counts what the simulator's iterations
    did not resolve to their tolerance (:data:`workbench.kernel.DIAGNOSTICS`) and the
    number of stick/slip transitions; ``versions`` names the numerical stack that ran.
    """

    t: np.ndarray
    signals: dict[str, np.ndarray]
    events: np.ndarray
    config: dict = field(default_factory=dict)
    omega_d: float = float("nan")
    states: np.ndarray | None = None
    log: dict = field(default_factory=dict)
    diagnostics: dict = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "t":
            return self.t
        return self.signals[name]

    @property
    def names(self) -> list[str]:
        return ["t", *self.signals]

    def stick_onsets(self) -> np.ndarray:
        """Times [s] at which the bit became stuck."""
        return self.events[self.events[:, 1] == 1.0, 0]

    def write_csv(self, path: Path) -> None:
        """One header row, one row per sample, columns named as MODEL.md §6."""
        names = self.names
        columns = np.column_stack([self[n] for n in names])
        with open(path, "w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(names)
            np.savetxt(handle, columns, delimiter=",", fmt="%.10g")

    def write_metrics(self, path: Path, metrics: dict) -> None:
        """``metrics.json``: the metrics, the simulator's diagnostics, the resolved configuration and the
        versions of the workbench and its numerical stack."""
        from workbench.provenance import provenance

        body = {"metrics": metrics, "diagnostics": self.diagnostics, "config": self.config, **provenance()}
        Path(path).write_text(json.dumps(body, indent=2, default=float))
