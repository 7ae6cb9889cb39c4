"""The simulator drops no work silently (issue 12, item 6): a step that needs more stick/slip
transitions than allowed raises SimulationError with the time and the state; transition roots and
end-of-step friction solves that hit their iteration limit are counted in ``diagnostics``
(written to metrics.json). The limits are lowered to provoke each."""

import json

import pytest

import plants
from workbench.cli import main
from workbench.errors import SimulationError
from workbench.provenance import code_fingerprint
from workbench.sim import kernel
from workbench.sim.loop import simulate
from workbench.sim.scenarios import get_scenario

pytestmark = pytest.mark.timeout(120)

SCENARIO = get_scenario("phase2-stick-slip")


@pytest.fixture(autouse=True)
def _no_fingerprint_of_lowered_limits():
    """The code fingerprint (cached per process) includes kernel.LIMITS: one computed while a test has
    lowered them must not outlive the test (a later study in this process would stamp its cases with it)."""
    yield
    code_fingerprint.cache_clear()


@pytest.fixture(scope="module")
def two_dof():
    return plants.build_plant("two-dof", 2)


def test_default_limits_leave_nothing_unresolved(two_dof):
    """On the paper's stick–slip runs every root search and friction solve converges (measured: 0 of
    each on the 2-DOF and the 200-DOF); transitions are counted (the 2-DOF in phase 2: 2 per cycle)."""
    for plant in (two_dof, plants.build_plant("multi-dof", 2)):
        d = simulate(plant, SCENARIO, duration=40.0).diagnostics
        assert d["transition_roots_unconverged"] == 0 and d["friction_solves_unconverged"] == 0
        assert d["transitions"] >= 8  # at least four stick–slip cycles in 40 s (period 4.8–6.9 s)


def test_too_many_transitions_in_a_step_raises(monkeypatch, two_dof):
    """With one transition allowed per step, the first step that needs a second (the bit breaking
    away and, within the same step, a friction hold) cannot be completed: an error naming the time,
    the bit's state and the friction, never a step recorded as whole."""
    monkeypatch.setattr(kernel, "LIMITS", (1, 100, 8))
    with pytest.raises(SimulationError, match=r"transitions inside the step at t = [0-9.]+ s \(bit (stuck|slipping), "
                                              r"omega_bit = .* rad/s, friction .* N·m"):
        simulate(two_dof, SCENARIO, duration=20.0)


def test_unconverged_root_searches_are_counted(monkeypatch, two_dof, tmp_path):
    """Two regula-falsi iterations cannot locate a transition to 1e-13 of the step: each such
    search is counted and the count reaches metrics.json."""
    monkeypatch.setattr(kernel, "LIMITS", (20, 2, 8))
    d = simulate(two_dof, SCENARIO, duration=20.0).diagnostics
    assert d["transition_roots_unconverged"] >= 1
    assert main(["simulate", "--plant", "two-dof", "--scenario", "phase2-stick-slip", "--duration", "20",
                 "--out", str(tmp_path), "--no-plots"]) == 0
    written = json.loads((tmp_path / "two-dof" / "metrics.json").read_text())["diagnostics"]
    assert written == d


def test_unconverged_friction_solves_are_counted(monkeypatch, two_dof):
    """With no Newton iteration allowed, every implicit end-friction solve that the closed form does
    not cover (break-aways) ends unconverged: each is counted, not passed over (measured: 4 in 30 s
    of the 2-DOF in phase 2; with the default limit of 8 Newton converges within one iteration)."""
    monkeypatch.setattr(kernel, "LIMITS", (20, 100, 0))
    assert simulate(two_dof, SCENARIO, duration=30.0).diagnostics["friction_solves_unconverged"] >= 2
