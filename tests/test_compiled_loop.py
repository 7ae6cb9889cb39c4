"""The compiled closed loop gives the Python loop's results, bit for bit.

Both loops call the same controller law, drive limits and current loop (one compiled, one run by
CPython: the same IEEE operations in the same order) and draw the same noise from the same
generator, so every recorded signal and the controller's log must be equal, not close. The runs
are 20 s of phase-2 stick–slip from rest with the bit stuck, so they include the break-away, the
stick–slip transitions, the drive's rate limit and (the stiff PI) torque saturation; the test
checks that they did, so the comparison covers those paths.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import plants
from controllers import build_controller
from controllers.nmpc_setup import build_nmpc
from plants.drive import LIMIT_FLAGS, DriveLimits
from plants.rom import reduce_plant
from plants.validation import ConfigError
from workbench.sim.loop import simulate
from workbench.sim.measurements import MeasurementSpec
from workbench.sim.scenarios import get_scenario

LINEAR = ("pi", "soft-speed", "soft-torque", "z-torque")
SIGNALS = ("omega_bit", "omega_td", "torque_surface", "torque_td", "current", "voltage", "torque_friction", "stuck")
NOISY = MeasurementSpec(noise={"omega_bit_mwd": 0.3, "omega_td": 0.05, "torque_surface": 300.0, "torque_td": 100.0,
                               "current": 2.0}, seed=7, mwd_period=0.5, mwd_delay=1.0)
#: NOISY without the motor current, which a torque top drive does not have (refused there).
NO_CURRENT = replace(NOISY, noise={k: v for k, v in NOISY.noise.items() if k != "current"})
SCENARIO = replace(get_scenario("phase2-stick-slip"), duration=20.0)


def _plants():
    two = plants.build_plant("two-dof", SCENARIO.phase)
    multi = plants.build_plant("multi-dof", SCENARIO.phase)
    return {"two-dof": two, "multi-dof": multi, "rom-16": reduce_plant(multi, order=16, channels="torque")}


PLANTS = _plants()


def _assert_same(python, compiled):
    for key in SIGNALS:
        if key in python.signals:
            assert np.array_equal(python[key], compiled[key]), key
    assert np.array_equal(python.events, compiled.events)
    assert python.diagnostics == compiled.diagnostics
    assert python.log.keys() == compiled.log.keys()
    for key in python.log:
        assert np.array_equal(np.asarray(python.log[key]), np.asarray(compiled.log[key])), f"log {key}"
    assert python.drive_limits.keys() == compiled.drive_limits.keys() == {"t", *LIMIT_FLAGS}
    for key in python.drive_limits:
        assert np.array_equal(python.drive_limits[key], compiled.drive_limits[key]), f"drive {key}"


#: The four laws as tuned, and the stiff PI with its torque limit lowered to 18 kN·m, which the start-up
#: reaches on every plant here (saturated 8 % of the samples on the 200-DOF and the ROM, 55 % on the
#: 2-DOF, measured): the anti-windup path.
CASES = [(name, {}) for name in LINEAR] + [("pi", {"torque_limit": 18e3})]


@pytest.mark.timeout(240)
@pytest.mark.parametrize("plant_name", list(PLANTS))
@pytest.mark.parametrize("measurement", [None, NOISY], ids=["exact", "noise+mwd"])
def test_compiled_loop_equals_python_loop(plant_name, measurement):
    plant = PLANTS[plant_name]
    for name, settings in CASES:
        controller = build_controller(name, plant, SCENARIO, settings)
        python = simulate(plant, SCENARIO, controller, measurement=measurement, loop="python")
        compiled = simulate(plant, SCENARIO, controller, measurement=measurement)
        assert (python.config["simulation"]["loop"], compiled.config["simulation"]["loop"]) == ("python", "compiled")
        _assert_same(python, compiled)
        assert len(compiled.events) >= 1  # the break-away at least (stick–slip: several)
    assert 0.0 < np.mean(compiled.log["saturated"]) < 0.9
    assert 0.0 < np.mean(compiled.drive_limits["torque_limited"]) < 0.9  # the flags are exercised, not all zero


@pytest.mark.timeout(120)
def test_voltage_limit_is_recorded_alike():
    """The dc-motor's voltage clamp, reached: 570 V against the ~560 V the 2-DOF's PI run needs at speed
    (measured: 582 V peak at the 2000 V default)."""
    plant = PLANTS["two-dof"]
    runs = [simulate(plant, SCENARIO, build_controller("pi", plant, SCENARIO, {}), loop=loop,
                     drive_limits=DriveLimits(voltage_limit=570.0)) for loop in ("python", "compiled")]
    _assert_same(*runs)
    assert 0.0 < np.mean(runs[1].drive_limits["voltage_limited"]) < 0.9


@pytest.mark.timeout(120)
def test_torque_source_states_initial_state_and_time_varying_reference():
    """The other paths through the loop: a torque top drive (no current loop), a slipping initial
    state, recorded states and a reference that changes with time."""
    plant = plants.build_plant("two-dof", 2, {"top_drive.kind": "torque"})
    start = simulate(plant, SCENARIO, build_controller("soft-speed", plant, SCENARIO, {}), duration=5.0,
                     record_states=True)
    x0 = start.states[-1]
    assert start["omega_bit"][-1] > 1.0  # slipping there: a valid initial state
    ramp = lambda t: SCENARIO.omega_d * (1.0 + 0.02 * t)  # noqa: E731
    for name in LINEAR:
        controller = build_controller(name, plant, SCENARIO, {})
        runs = [simulate(plant, SCENARIO, controller, initial_state=x0, record_states=True, reference=ramp,
                         measurement=NO_CURRENT, loop=loop) for loop in ("python", "compiled")]
        _assert_same(*runs)
        assert np.array_equal(runs[0].states, runs[1].states)


def test_loop_choice_is_explained():
    plant = PLANTS["two-dof"]
    open_loop = simulate(plant, SCENARIO, duration=1.0)
    assert open_loop.config["simulation"]["loop"] == "constant"
    with pytest.raises(ConfigError, match="loop = 'fast'"):
        simulate(plant, SCENARIO, duration=1.0, loop="fast")
    nmpc = build_nmpc(plant, SCENARIO, {})
    with pytest.raises(ConfigError, match="has no compiled form"):
        simulate(plant, SCENARIO, nmpc, duration=1.0, loop="compiled")
