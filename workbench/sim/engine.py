"""The plant-engine protocol: how the sampled-data loop advances a plant without knowing its physics.

The loop (:mod:`workbench.sim.loop`) owns time, the controller, the drive, the measurements and
the controller's log. An engine owns the plant's state and its numerics: it starts from a state,
advances N steps of its step ``dt`` [s] at a held command while recording every ``rec_every``
steps, and hands back what it recorded. :func:`engine_for` picks the engine a plant names
(``engine`` of :class:`plants.protocols.Plant`); a caller may also pass any object that satisfies
:class:`Engine` to :func:`workbench.sim.loop.simulate` (``engine=``).
"""

from __future__ import annotations

from typing import Callable, Protocol

import numpy as np

from plants.stations import Stations
from plants.validation import ConfigError
from workbench.sim.compiled_loop import LoopProgram
from workbench.sim.modal_engine import ModalEngine
from workbench.sim.result import EngineRecord
from workbench.sim.wave_engine import DistributedEngine

__all__ = ["Engine", "ENGINES", "engine_for"]


class Engine(Protocol):
    """A plant's simulator, driven by the sampled-data loop.

    ``output_names``: the outputs :meth:`advance` returns (besides ``torque_friction``); ``n_states``:
    the length of a state row (for ``record_states`` and the memory estimate); ``dt``: the step [s];
    ``stations``: where along the string it records the torque (:class:`plants.stations.Stations`, for
    stress and fatigue), None if nowhere.
    """

    output_names: tuple[str, ...]
    n_states: int
    dt: float
    stations: "Stations | None"
    #: What the engine's discretisation chose, the run's ``config["simulation"]["numerics"]`` (the distributed
    #: engine's cells, cell step [s], substeps and travel-time rounding; empty for the modal-exact engine).
    numerics: dict[str, float]
    #: Whether :meth:`run_compiled` runs a linear controller's closed loop inside the engine's compiled step
    #: (else the loop runs the controller in Python, calling :meth:`advance` once per sample).
    compiles_loops: bool

    def start(self, n_records: int, rec_every: int, record_states: bool,
              initial_state: np.ndarray | None) -> dict[str, float]:
        """Reset to rest with the bit stuck (or to ``initial_state``, the bit slipping) and prepare
        ``n_records`` records, one every ``rec_every`` steps; returns the outputs there (before any command)."""
        ...

    def record_start(self, u: float) -> None:
        """Write record 0 (time 0), seeing the first command ``u`` through the feedthrough."""
        ...

    def advance(self, n_steps: int, t0: float, u: float) -> dict[str, float]:
        """Advance ``n_steps`` steps from time ``t0`` [s] at the held command ``u`` (the plant's input
        unit), recording; returns the outputs and ``torque_friction`` at the end. Raises
        :class:`workbench.errors.SimulationError` when the state cannot be advanced."""
        ...

    def run_compiled(self, n_steps: int, ctrl_every: int, program: "LoopProgram") -> None:
        """With :attr:`compiles_loops`: from the start, record 0 included, ``n_steps`` steps under the
        program's controller, drive and measurements, sampled every ``ctrl_every`` steps
        (:mod:`workbench.sim.compiled_loop`); raises as :meth:`advance` does."""
        ...

    def finish(self) -> EngineRecord:
        """Everything recorded since :meth:`start`."""
        ...


#: Engines by the name a plant gives (``plant.engine``): factory(plant, scenario, dt) -> Engine.
ENGINES: dict[str, Callable[..., Engine]] = {"modal": ModalEngine, "distributed": DistributedEngine}


def engine_for(plant, scenario, dt: float) -> Engine:
    """The engine ``plant.engine`` names, built for ``scenario`` at step ``dt`` [s]."""
    try:
        factory = ENGINES[plant.engine]
    except KeyError:
        raise ConfigError(f"plant {plant.name!r}: engine {plant.engine!r} unknown; expected one of "
                          f"{', '.join(ENGINES)}") from None
    return factory(plant, scenario, dt)
