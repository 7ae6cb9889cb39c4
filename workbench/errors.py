"""Errors of the simulator (a light module: the command line imports it at start-up)."""

from __future__ import annotations

__all__ = ["SimulationError", "SimulationInterrupted"]


class SimulationError(RuntimeError):
    """The simulation could not go on (non-finite state, a failing controller, work it could not do)."""


class SimulationInterrupted(KeyboardInterrupt):
    """Ctrl-C stopped a run in the sampled-data loop; ``result`` holds what was simulated until then (a
    :class:`workbench.sim.result.SimResult` whose ``config["simulation"]`` gives ``duration``, the time
    reached [s], and ``interrupted_of``, the duration asked for [s]; the two are equal when the Ctrl-C came
    during the compiled loop, which runs whole). Handled as any KeyboardInterrupt where the partial run is
    not wanted."""

    def __init__(self, result):
        super().__init__(f"interrupted at t = {result.config['simulation']['duration']:g} s")
        self.result = result
