"""Ctrl-C in the sampled-data loop keeps what was simulated (workbench.errors.SimulationInterrupted): the partial
run is the uninterrupted run's beginning, sample for sample, and `workbench simulate` writes it."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import plants
from controllers import build_controller
from workbench import cli
from workbench.errors import SimulationInterrupted
from workbench.sim.loop import simulate
from workbench.sim.scenarios import get_scenario

pytestmark = pytest.mark.timeout(120)

#: When the controller below is interrupted [s]: a sample of its 0.01 s period, after the PI run below has
#: broken away (3.0 s) and stuck again (8.9 s).
STOP = 9.5


def _interrupted_at(controller, stop: float):
    """``controller`` whose step raises KeyboardInterrupt at the first sample at or after ``stop`` [s], as a
    Ctrl-C arriving during that sample's computation would."""
    step = controller.step

    def interrupted(t, y, r):
        if t >= stop - 1e-12:
            raise KeyboardInterrupt
        return step(t, y, r)

    controller.step = interrupted
    return controller


def _stick_slip_pi():
    scenario = get_scenario("phase2-stick-slip")
    plant = plants.build_plant("two-dof", scenario.phase)
    return plant, scenario, build_controller("pi", plant, scenario, {"dt": 0.01})


def test_the_interrupted_run_is_the_beginning_of_the_whole_run():
    plant, scenario, controller = _stick_slip_pi()
    whole = simulate(plant, scenario, controller, duration=12.0, loop="python")
    plant, scenario, controller = _stick_slip_pi()
    with pytest.raises(KeyboardInterrupt) as stopped:  # a plain one escaping would stop pytest itself
        simulate(plant, scenario, _interrupted_at(controller, STOP), duration=12.0, loop="python")
    assert isinstance(stopped.value, SimulationInterrupted)
    part = stopped.value.result
    assert part.config["simulation"]["duration"] == pytest.approx(STOP, abs=1e-9)
    assert part.config["simulation"]["interrupted_of"] == pytest.approx(12.0)
    n = len(part.t)
    assert n == round(STOP / 0.01) + 1 and part.t[-1] == pytest.approx(STOP)
    for name, values in part.signals.items():
        assert len(values) == n and np.array_equal(values, whole.signals[name][:n]), name
    assert len(part.events) and np.array_equal(part.events, whole.events[whole.events[:, 0] <= STOP])
    assert np.array_equal(part.log["t"], whole.log["t"][whole.log["t"] < STOP - 1e-12])
    assert part.stick_onsets().size and part.break_aways().size  # the part holds stick-slip: a break-away, a stick


def test_nothing_simulated_is_a_plain_keyboard_interrupt():
    plant, scenario, controller = _stick_slip_pi()
    with pytest.raises(KeyboardInterrupt) as stopped:
        simulate(plant, scenario, _interrupted_at(controller, 0.0), duration=12.0, loop="python")
    assert not isinstance(stopped.value, SimulationInterrupted)


def test_simulate_writes_and_reports_the_run_it_was_stopped_in(monkeypatch, capsys, tmp_path):
    """The NMPC (the Python loop) interrupted at 9.5 s of 60 s: its folder holds the 9.5 s, metrics.json says so."""
    import workbench.runs

    real = workbench.runs.build_controller
    monkeypatch.setattr(workbench.runs, "build_controller",
                        lambda *args, **kwargs: _interrupted_at(real(*args, **kwargs), STOP))
    argv = ["simulate", "--plant", "two-dof", "--scenario", "phase2-stick-slip", "--controller", "nmpc",
            "--set", "controller.model=two-dof", "--duration", "60", "--no-plots", "--out", str(tmp_path)]
    assert cli.main(argv) == 130
    captured = capsys.readouterr()
    assert "two-dof: interrupted at t = 9.5 s of 60 s; the run so far is written and measured" in captured.out
    assert f"two-dof: written to {tmp_path / 'two-dof'}/" in captured.out
    assert captured.err.strip().endswith("workbench: simulate interrupted")
    written = json.loads((tmp_path / "two-dof" / "metrics.json").read_text())
    assert written["config"]["simulation"]["duration"] == pytest.approx(STOP)
    assert written["config"]["simulation"]["interrupted_of"] == pytest.approx(60.0)
    assert written["config"]["metric_definitions"]["window_s"] == pytest.approx(STOP)  # all of it: < 40 s
    rows = (tmp_path / "two-dof" / "timeseries.csv").read_text().splitlines()
    assert len(rows) == 1 + round(STOP / 0.01) + 1 and math.isclose(float(rows[-1].split(",")[0]), STOP)
