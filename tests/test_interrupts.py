"""Ctrl-C during compiled work (controllers/interrupts.py): during an NMPC solve it stops the run (CasADi's IPOPT
interface catches the KeyboardInterrupt itself and reports a failed solve, which the NMPC would cover by its
fallback and go on); during the compiled closed loop, which runs whole, the whole run is kept."""

from __future__ import annotations

import os
import signal
import threading

import casadi as ca
import numpy as np
import pytest

import plants
from controllers import build_controller
from controllers.interrupts import deferred, delivered_after
from workbench.errors import SimulationInterrupted
from workbench.sim.loop import simulate
from workbench.sim.scenarios import get_scenario, with_reference_speed

pytestmark = pytest.mark.timeout(120)


@pytest.fixture(autouse=True)
def python_handles_sigint():
    """Python's own SIGINT handler, as in a terminal (a shell starts background jobs, CI's among them, with
    SIGINT ignored, and then Python installs none)."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def _rosenbrock_interrupted_at_iteration(k: int) -> ca.Function:
    """IPOPT on the Rosenbrock function, with an iteration callback that sends this process SIGINT at
    iteration ``k``: the interrupt arrives while IPOPT is running, as a user's Ctrl-C would."""

    class Interrupter(ca.Callback):
        def __init__(self, nlp):
            ca.Callback.__init__(self)
            self.nx, self.ng, self.calls = nlp["x"].numel(), nlp["g"].numel(), 0
            self.construct("interrupter", {})

        def get_n_in(self):
            return ca.nlpsol_n_out()

        def get_n_out(self):
            return 1

        def get_name_in(self, i):
            return ca.nlpsol_out(i)

        def get_name_out(self, i):
            return "ret"

        def get_sparsity_in(self, i):
            n = ca.nlpsol_out(i)
            size = {"f": 1, "x": self.nx, "lam_x": self.nx, "g": self.ng, "lam_g": self.ng}.get(n, 0)
            return ca.Sparsity.dense(size, 1)

        def eval(self, arg):
            self.calls += 1
            if self.calls == k:
                signal.raise_signal(signal.SIGINT)
            return [0]

    x = ca.SX.sym("x", 2)
    nlp = {"x": x, "f": (1 - x[0]) ** 2 + 100 * (x[1] - x[0] ** 2) ** 2, "g": ca.SX(0, 1)}
    interrupter = Interrupter(nlp)
    solver = ca.nlpsol("rosenbrock", "ipopt", nlp, {"iteration_callback": interrupter, "print_time": False,
                                                     "ipopt.print_level": 0, "ipopt.sb": "yes"})
    solver.interrupter = interrupter  # kept alive with the solver
    return solver


def test_casadi_swallows_a_ctrl_c_during_ipopt_and_the_wrapper_delivers_it():
    solver = _rosenbrock_interrupted_at_iteration(3)
    try:
        solver(x0=[-1.2, 1.0])  # without the wrapper: no KeyboardInterrupt, a failed solve
    except KeyboardInterrupt:  # (caught: one escaping would stop pytest itself)
        pytest.fail("CasADi now delivers a Ctrl-C during IPOPT itself: controllers.interrupts is not needed")
    assert not solver.stats()["success"] and solver.stats()["return_status"] == "User_Requested_Stop"
    solver = _rosenbrock_interrupted_at_iteration(3)
    with pytest.raises(KeyboardInterrupt):
        with delivered_after():
            solver(x0=[-1.2, 1.0])
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # the handler is restored
    with delivered_after():  # no interrupt: the solve is untouched
        solution = _rosenbrock_interrupted_at_iteration(10_000)(x0=[-1.2, 1.0])
    assert [float(v) for v in solution["x"].full().ravel()] == pytest.approx([1.0, 1.0], abs=1e-6)


def test_a_ctrl_c_during_a_converged_nmpc_run_stops_the_run():
    """SIGINT 1 s after the first sample of a 60 s run of the converged scheme (IPOPT about 9 ms a sample, most of the loop's time):
    before the wrapper the run went on to the end with one NonIpopt_Exception_Thrown sample; now it stops there,
    keeping the part simulated (SimulationInterrupted)."""
    scenario = get_scenario("phase2-stick-slip")
    plant = plants.build_plant("two-dof", scenario.phase)
    controller = build_controller("nmpc", plant, scenario, {"scheme": "converged", "model": "two-dof"})
    timer = threading.Timer(1.0, lambda: os.kill(os.getpid(), signal.SIGINT))
    step = controller.step

    def first_sample_starts_the_timer(t, y, r):  # so that the interrupt lands in the loop, not in its set-up
        if t == 0.0:
            timer.start()
        return step(t, y, r)

    controller.step = first_sample_starts_the_timer
    try:
        with pytest.raises(KeyboardInterrupt) as stopped:
            simulate(plant, scenario, controller, duration=60.0)
    finally:
        timer.cancel()
    assert isinstance(stopped.value, SimulationInterrupted)  # stopped at the interrupt, not at the end of the run
    assert 0.0 < stopped.value.result.config["simulation"]["duration"] < 60.0


def test_a_ctrl_c_during_the_compiled_loop_keeps_the_whole_run():
    """The compiled loop (numba) does not look at signals, so a Ctrl-C during it took effect after the whole run
    had been computed, and threw it away (measured: `workbench simulate --plant multi-dof --controller soft-speed
    --duration 15000`, SIGINT 12 s in: 9.5 s more, then "interrupted" and nothing written). Here the SIGINT is sent
    as the compiled loop starts: the run is computed to its end, kept whole in SimulationInterrupted, and equal
    to the same run uninterrupted."""
    scenario = get_scenario("phase2-stick-slip")
    plant = plants.build_plant("two-dof", scenario.phase)
    whole = simulate(plant, scenario, build_controller("soft-speed", plant, scenario, {}), duration=30.0)
    assert whole.config["simulation"]["loop"] == "compiled"
    from workbench.sim.engine import engine_for

    engine = engine_for(plant, with_reference_speed(plant, scenario), 1e-3)
    run_compiled = engine.run_compiled

    def interrupted_as_it_starts(*args):
        signal.raise_signal(signal.SIGINT)  # Python's handler runs now, as for a Ctrl-C at the loop's start
        return run_compiled(*args)

    engine.run_compiled = interrupted_as_it_starts
    try:
        simulate(plant, scenario, build_controller("soft-speed", plant, scenario, {}), duration=30.0, engine=engine)
    except KeyboardInterrupt as stop:  # (caught: one escaping would stop pytest itself)
        stopped = stop
    else:
        pytest.fail("the run ended without the interrupt")
    assert isinstance(stopped, SimulationInterrupted), "a plain KeyboardInterrupt: the computed run was thrown away"
    kept = stopped.result
    assert kept.config["simulation"]["duration"] == kept.config["simulation"]["interrupted_of"] == 30.0
    for name in ("omega_bit", "omega_td", "torque_surface"):
        assert np.array_equal(kept[name], whole[name]), name
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # the handler is put back


def test_a_ctrl_c_while_casadis_results_are_read_stops_after_them():
    """Fresh-clone CI once had a SIGINT land while the converged scheme read IPOPT's result into numpy, inside
    CasADi's bindings: ``SystemError: <function DM.__array__> returned a result with an exception set`` instead
    of the interrupt. :func:`deferred` holds it to the end of such a stretch: the stretch completes, then
    KeyboardInterrupt (also instead of an error the stretch raised after it), the handler put back; without a
    SIGINT nothing changes. (The race itself is not reproducible on demand.)"""
    x = ca.MX.sym("x", 3)
    f = ca.Function("f", [x], [2 * x])
    read = []
    with pytest.raises(KeyboardInterrupt):
        with deferred():
            signal.raise_signal(signal.SIGINT)
            read.append(np.array(f(ca.DM([1.0, 2.0, 3.0]))).ravel())
    assert np.array_equal(read[0], [2.0, 4.0, 6.0])
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    with pytest.raises(KeyboardInterrupt):
        with deferred():
            signal.raise_signal(signal.SIGINT)
            f(ca.DM([1.0, 2.0]))  # CasADi's RuntimeError: a wrong shape
    with deferred():
        read.append(np.array(f(ca.DM([1.0, 1.0, 1.0]))).ravel())
    assert np.array_equal(read[1], [2.0, 2.0, 2.0])
