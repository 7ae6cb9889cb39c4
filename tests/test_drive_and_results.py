"""The drive in one place, checked against its runtime law; results that carry their units and names."""

from __future__ import annotations

import numpy as np
import pytest

import plants
from controllers import build_controller
from plants.drive import Drive, DriveLimits, drive_closed
from plants.rom import reduce_plant
from plants.validation import ConfigError
from workbench.sim.loop import simulate
from workbench.sim.result import BREAK_AWAY, STICK_ONSET
from workbench.sim.scenarios import get_scenario

SCENARIO = get_scenario("phase2-stick-slip")


def _plant(name, overrides):
    if name == "rom":  # a reduced model offers the same, in its balanced coordinates
        return reduce_plant(plants.build_plant("multi-dof", 2, {"n_dof": 20}), 12, channels="torque")
    return plants.build_plant(name, 2, overrides)


@pytest.mark.timeout(60)
@pytest.mark.parametrize("name, overrides", [("two-dof", {}), ("multi-dof", {"n_dof": 5}),
                                             ("two-dof", {"top_drive.kind": "torque"}), ("rom", {})])
def test_drive_closed_is_the_runtime_drive_law_substituted(name, overrides):
    """ẋ of the drive-closed system at a random state and torque command equals the plant's ẋ under the
    command :class:`Drive` computes there (limits out of reach)."""
    plant = _plant(name, overrides)
    closed, sys = plant.drive_closed(), plant.linear_part()
    assert np.array_equal(closed.A, drive_closed(plant).A)
    assert closed.name == f"{plant.name}_drive_closed"
    assert list(closed.input_labels) == ["torque_cmd", "torque_friction"]
    assert list(closed.output_labels) == list(sys.output_labels)
    assert list(closed.state_labels) == list(sys.state_labels)
    drive = Drive(plant, 0.01, DriveLimits(voltage_limit=1e12))
    rng = np.random.default_rng(1)
    for _ in range(5):
        x, torque, friction = rng.normal(size=sys.nstates) * 10.0, rng.normal() * 1e4, rng.normal() * 1e3
        y = dict(zip(sys.output_labels, sys.C @ x))
        u = drive.input(torque, y)
        expected = sys.A @ x + sys.B[:, 0] * u + sys.B[:, 1] * friction
        got = closed.A @ x + closed.B[:, 0] * torque + closed.B[:, 1] * friction
        assert np.allclose(got, expected, rtol=1e-12, atol=1e-9 * np.abs(expected).max())


@pytest.mark.timeout(60)
def test_drive_limit_flags_by_hand():
    """Three ticks of a dc-motor drive (rate step 2 kN·m per 10 ms tick, limit 3 kN·m, 447 V): a command of
    10 kN·m moves by the whole rate step (rate flag), then reaches the torque limit, then holds it (torque
    flag only); at 10 rad/s and no current the current loop asks n·K_m·ω + (R + L/τ_c)·T/(n·K_m): 444 V
    for 2 kN·m, 450 V for 3 kN·m, so the voltage flag on the last two. One input per torque tick, or the
    record refuses."""
    plant = plants.build_plant("two-dof", 2)
    drive = Drive(plant, 0.01, DriveLimits(torque_limit=3e3, torque_rate_limit=2e5, voltage_limit=447.0))
    y = {"omega_td": 10.0, "current": 0.0}
    torques = [drive.torque(10e3) for _ in range(3)]
    assert torques == [2e3, 3e3, 3e3]
    volts = [drive.input(t, y) for t in torques]
    gain, resistance, inductance, tau, _ = drive.voltage_law()
    free = [gain * 10.0 + (resistance + inductance / tau) * t / gain for t in torques]  # unclamped voltage
    record = drive.limit_record()
    assert record["rate_limited"].tolist() == [1.0, 0.0, 0.0]
    assert record["torque_limited"].tolist() == [0.0, 1.0, 1.0]
    assert np.allclose(free, [444.04, 450.06, 450.06], atol=0.01)
    assert record["voltage_limited"].tolist() == [0.0, 1.0, 1.0]
    assert np.allclose(volts, [free[0], 447.0, 447.0], rtol=1e-12)
    assert np.allclose(record["t"], [0.0, 0.01, 0.02])
    drive.torque(0.0)  # a tick without its input
    with pytest.raises(ValueError, match="one input"):
        drive.limit_record()


@pytest.mark.timeout(60)
def test_drive_closed_refuses_a_speed_source():
    plant = plants.build_plant("two-dof", 2, {"top_drive.kind": "speed"})
    with pytest.raises(ConfigError, match="speed"):
        drive_closed(plant)


@pytest.mark.timeout(120)
def test_a_controller_assuming_another_drive_is_refused():
    """The NMPC predicts the drive's current loop and limits: a run on a different drive is an error, named."""
    plant = plants.build_plant("two-dof", 2)
    nmpc = build_controller("nmpc", plant, SCENARIO, {})
    with pytest.raises(ConfigError, match=r"controller\.current_time_constant = 0\.02.*drive\.current_time_constant = 0\.05"):
        simulate(plant, SCENARIO, nmpc, duration=1.0, drive_limits=DriveLimits(current_time_constant=0.05))


@pytest.mark.timeout(60)
def test_a_result_names_its_units_events_and_states():
    pd = pytest.importorskip("pandas")
    plant = plants.build_plant("two-dof", 2)
    result = simulate(plant, SCENARIO, duration=20.0, record_states=True)
    assert result.state_labels == ("twist[1]", "omega[1]", "omega[2]", "current")
    frame = result.to_pandas(states=True)
    assert isinstance(frame, pd.DataFrame) and frame.index.name == "t"
    assert np.array_equal(frame.index.to_numpy(), result.t)
    assert np.array_equal(frame["omega_bit"].to_numpy(), result["omega_bit"])
    assert np.array_equal(frame["omega[2]"].to_numpy(), result.states[:, 2])
    units = frame.attrs["units"]
    assert units["omega_bit"] == "rad/s" and units["torque_surface"] == "N·m" and units["current"] == "A"
    assert units["twist[1]"] == "rad" and units["omega[1]"] == "rad/s" and units["voltage"] == "V"
    assert set(units) == {"t", *frame.columns}
    # Open loop in phase 2 the bit sticks and breaks away in turn, starting with a break-away.
    kinds = list(frame.attrs["events"]["kind"])
    assert kinds[0] == "break-away" and "stick onset" in kinds
    assert np.array_equal(result.stick_onsets(), result.events[result.events[:, 1] == STICK_ONSET, 0])
    assert len(result.break_aways()) + len(result.stick_onsets()) == len(result.events)
    assert set(result.events[:, 1]) == {STICK_ONSET, BREAK_AWAY}
    with pytest.raises(ValueError, match="record_states"):
        simulate(plant, SCENARIO, duration=1.0).to_pandas(states=True)
