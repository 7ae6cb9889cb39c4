"""Simulation: the sampled-data loop (:mod:`~workbench.sim.loop`), the plant-engine protocol and its
engines (:mod:`~workbench.sim.engine`, :mod:`~workbench.sim.modal_engine` with its compiled
:mod:`~workbench.sim.kernel` and :mod:`~workbench.sim.modal` forms), scenarios, measurements and results.

Kept import-free: ``from workbench.sim.loop import simulate`` loads the engine, the command line's
start-up does not.
"""
