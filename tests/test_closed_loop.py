"""The sampled-data loop, the controllers' linear analysis and their closed-loop behaviour."""

from dataclasses import replace

import control
import numpy as np
import pytest

import plants
from controllers import build_controller
from controllers.industrial import build_pi
from plants.drive import DriveLimits
from plants.rom import reduce_plant
from workbench.analysis import metrics
from workbench.analysis.stability import closed_loop, stability_report
from workbench.sim.loop import simulate
from workbench.sim.measurements import Measurements, MeasurementSpec
from workbench.sim.scenarios import PAPER_SCENARIOS, get_scenario

CLOSED_LOOP = ("pi", "soft-torque", "soft-speed", "z-torque")
WIDE_OPEN = DriveLimits(torque_rate_limit=1e12)


def _constant_friction_plant():
    """Torque-driven 2-DOF with γ_b = 0: while the bit slips the friction is the constant T_s,
    so plant + controller is a linear (affine) sampled-data loop."""
    return plants.build_plant("two-dof", 2, {"top_drive.kind": "torque", "friction.stribeck_decay": 0.0})


def _slipping_start(plant, scenario, omega):
    """The steady state at bit speed ω of a torque-driven plant (twists carrying the torque)."""
    sys = plant.linear_part()
    friction = plant.friction.static_torque(plant.bit_radius, scenario.wob)
    torque = (plant.top_drive.damping + plant.bit.damping) * omega + friction
    return -np.linalg.solve(sys.A, sys.B @ np.array([torque, friction]))


def test_loop_matches_python_control_discrete_simulation():
    """Workbench loop vs python-control: ZOH-discretised plant (c2d) interconnected with the
    same discrete PI; agreement to 1e-6 relative (measured ~1e-12: both are exact)."""
    plant = _constant_friction_plant()
    scenario = replace(get_scenario("phase2-smooth"), duration=20.0)
    pi = build_pi(plant, dt=0.01)
    x0 = _slipping_start(plant, scenario, 12.0)
    ours = simulate(plant, scenario, pi, record_interval=0.01, initial_state=x0, drive_limits=WIDE_OPEN)
    assert ours["stuck"].max() == 0.0 and np.abs(ours["torque_td"]).max() < pi.torque_limit

    plant_d = control.c2d(plant.linear_part(), 0.01, "zoh")
    loop = control.interconnect(
        [plant_d, pi.linear()],
        connections=[[f"{plant_d.name}.torque_td", "pi.torque_cmd"], ["pi.omega_td", f"{plant_d.name}.omega_td"],
                     ["pi.torque_surface", f"{plant_d.name}.torque_surface"]],  # pi ignores torque_td
        inplist=["pi.omega_ref", "torque_friction"], outlist=["omega_td", "omega_bit"], dt=0.01,
        check_unused=False,  # pi.torque_td and some plant outputs are deliberately left open
    )
    t = np.arange(2001) * 0.01
    friction = plant.friction.static_torque(plant.bit_radius, scenario.wob)
    u = np.vstack([np.full_like(t, scenario.omega_d), np.full_like(t, friction)])
    ref = control.forced_response(loop, t, u, X0=np.concatenate([x0, np.zeros(1)]))
    for i, name in enumerate(("omega_td", "omega_bit")):
        scale = np.abs(ref.outputs[i]).max()
        assert np.abs(ours[name] - ref.outputs[i]).max() <= 1e-6 * scale


def test_commands_change_only_at_sample_instants():
    plant = plants.build_plant("two-dof", 2, {"top_drive.kind": "torque"})
    scenario = replace(get_scenario("phase2-stick-slip"), duration=10.0)
    r = simulate(plant, scenario, build_controller("soft-speed", plant, scenario), record_interval=0.001)
    # A sample at t = j ms shows the command held over the step ending there: a command issued
    # at a controller instant 10·i ms first appears at sample 10·i + 1, and never changes in between.
    changes = np.flatnonzero(np.diff(r["torque_td"]) != 0.0) + 1
    assert changes.size > 100
    assert np.all(changes % 10 == 1)


def test_mwd_measurement_rate_and_delay():
    spec = MeasurementSpec(mwd_period=0.5, mwd_delay=1.0)
    m = Measurements(spec, 0.01)
    seen = [m(k, {"omega_bit": float(k)})["omega_bit_mwd"] for k in range(400)]
    # At sample k the newest MWD value is the bit speed of sample floor((k − 100)/50)·50.
    expected = [0.0 if k < 100 else float((k - 100) // 50 * 50) for k in range(400)]
    assert seen == expected
    noisy = Measurements(MeasurementSpec(noise={"omega_td": 0.1}, seed=3), 0.01)
    a = [noisy(k, {"omega_td": 1.0})["omega_td"] for k in range(2000)]
    noisy.reset()
    assert a == [noisy(k, {"omega_td": 1.0})["omega_td"] for k in range(2000)]  # seeded: reproducible
    assert np.std(a) == pytest.approx(0.1, rel=0.1)  # 2000 samples: std of the std estimate ~1.6 %


def _plant(name, phase):
    if name == "rom":
        return reduce_plant(plants.build_plant("multi-dof", phase), 16)
    return plants.build_plant(name, phase)


@pytest.mark.parametrize("plant_name", ["two-dof", "multi-dof", "rom"])
@pytest.mark.parametrize("scenario_name", PAPER_SCENARIOS)
def test_linearised_closed_loop_is_stable(plant_name, scenario_name):
    scenario = get_scenario(scenario_name)
    plant = _plant(plant_name, scenario.phase)
    for name in CLOSED_LOOP:
        report = stability_report(plant, scenario, build_controller(name, plant, scenario))
        assert report["stable"], (name, report["spectral_radius"])
        assert report["least_damping_ratio"] > 0.0


@pytest.mark.parametrize("scenario_name", ["phase1-smooth", "phase2-smooth"])
@pytest.mark.parametrize("plant_name", ["two-dof", "multi-dof"])
@pytest.mark.parametrize("name", CLOSED_LOOP)
def test_poles_agree_with_the_simulated_step_response(plant_name, name, scenario_name):
    """A 0.1 rad/s reference step after 150 s of smooth drilling: the nonlinear simulation's
    bit-speed response (with the same run without the step subtracted, so that what is left of
    the start-up does not count) equals the linearised closed loop's, whose poles are the
    report's, to within 2e-5 RMS of the response over the 60 s after the step (measured at most
    3.4e-6, two-dof pi phase 2; 6e-10 to 2e-6 otherwise: in slip the friction is nearly flat at
    these speeds, so the loop is close to linear). A wrong sign or delay in the loop model is O(1)."""
    scenario = replace(get_scenario(scenario_name), duration=210.0)
    plant = plants.build_plant(plant_name, scenario.phase)
    step_at, step = 150.0, 0.1
    runs = [simulate(plant, scenario, build_controller(name, plant, scenario),
                     reference=lambda t, s=s: scenario.omega_d + (s if t >= step_at - 1e-9 else 0.0))
            for s in (0.0, step)]
    after = runs[0].t >= step_at - 1e-9
    assert max(r["stuck"][after].max() for r in runs) == 0.0
    response = runs[1]["omega_bit"][after] - runs[0]["omega_bit"][after]
    closed, _ = closed_loop(plant, scenario, build_controller(name, plant, scenario))
    n = after.sum()
    linear = control.forced_response(closed, np.arange(n) * 0.01, np.full(n, step))
    predicted = np.asarray(linear.outputs[list(closed.output_labels).index("omega_bit")])
    err = np.sqrt(np.mean((response - predicted) ** 2)) / np.sqrt(np.mean(predicted**2))
    assert err < 2e-5, err


@pytest.mark.parametrize("name", CLOSED_LOOP)
@pytest.mark.parametrize("scenario_name", ["phase1-smooth", "phase2-smooth"])
def test_zero_steady_state_tracking_error(name, scenario_name):
    """Integral action: after 390 s the top drive runs at ω_D to 0.1 % (the slowest closed-loop
    pole, soft-speed on the paper's 25 kg·m² top drive, has a 52 s time constant; measured
    errors at 300 s are at most 1.2e-3, mostly below 1e-5)."""
    scenario = replace(get_scenario(scenario_name), duration=400.0)
    for plant_name, overrides in (("two-dof", {}), ("multi-dof", {}), ("multi-dof", {"top_drive.inertia": 2122.3})):
        plant = plants.build_plant(plant_name, scenario.phase, overrides)
        r = simulate(plant, scenario, build_controller(name, plant, scenario))
        late = r.t > 390.0
        assert abs(np.mean(r["omega_td"][late]) - scenario.omega_d) < 1e-3 * scenario.omega_d, (plant_name, overrides)
        assert r["stuck"][r.t > 100.0].max() == 0.0


def test_anti_windup_holds_the_integrator_at_the_limit():
    plant = plants.build_plant("two-dof", 2)
    pi = build_pi(plant, torque_limit=5e3)
    pi.reset()
    y = {"omega_td": 0.0, "torque_surface": 0.0, "torque_td": 0.0}
    held = [pi.step(0.0, y, 13.0) for _ in range(500)]
    assert all(cmd == 5e3 and info["saturated"] for cmd, info in held)
    assert pi.x[0] == 0.0  # saturated from the first sample: nothing integrated into the limit
    over = {"omega_td": 13.1, "torque_surface": 0.0, "torque_td": 0.0}  # just above the reference
    pi.step(0.0, over, 13.0)
    assert pi.x[0] == pytest.approx(-0.001, rel=1e-9)  # out of the limit it integrates again
    # In closed loop a start-up into a 15 kN·m limit settles without integrator wind-up overshoot.
    scenario = replace(get_scenario("phase2-smooth"), duration=150.0)
    heavy = plants.build_plant("multi-dof", 2, {"top_drive.inertia": 2122.3})
    r = simulate(heavy, scenario, build_pi(heavy, torque_limit=15e3))
    # The command is clamped at 15 kN·m; the motor torque n·K_m·I follows it through the sampled
    # current loop and may overshoot it slightly (measured 0.23 %; 1 % allowed).
    assert np.abs(r["torque_td"]).max() <= 15e3 * 1.01
    assert (np.abs(r["torque_td"]) > 0.99 * 15e3).sum() > 10  # the limit was reached at start-up
    assert r["omega_td"].max() < 1.1 * scenario.omega_d


def test_soft_controllers_mitigate_on_the_200_dof():
    """The issue's target on the 200-DOF, with the paper's and with a realistic top drive:
    ssi < 0.15 and no sticking, default tuning (measured ssi ≤ 0.051)."""
    for scenario_name, overrides in [(s, o) for s in ("phase1-stick-slip", "phase2-stick-slip")
                                     for o in ({}, {"top_drive.inertia": 2122.3})]:
        scenario = get_scenario(scenario_name)
        plant = plants.build_plant("multi-dof", scenario.phase, overrides)
        for name in ("soft-torque", "soft-speed", "z-torque"):
            r = simulate(plant, scenario, build_controller(name, plant, scenario))
            assert metrics.ssi(r) < 0.15 and metrics.stick_fraction(r) == 0.0, (scenario_name, overrides, name)


@pytest.mark.timeout(120)
def test_string_modes_above_the_nyquist_frequency_are_reported_at_their_own_frequency():
    """Well B's lumped string sampled at 10 ms has 100 modes above the 50 Hz Nyquist frequency (up to 77.2 Hz);
    soft-speed acts below 1 Hz and leaves them, so the report gives each at the continuous plant's own frequency
    and damping ratio (the eigenvalues of its linear part; off bottom there is no friction slope), not at its
    alias below 50 Hz: before, the least damped mode was reported at 49.97 Hz, damping ratio 1.3e-4, where the
    plant's is 77.2 Hz at 6.9e-5. Measured: frequencies within 2.6e-9 and damping ratios within 4.3e-6 of the
    plant's (relative); the bounds 1e-7 and 1e-4."""
    scenario = get_scenario("aarsnes-shor-startup")
    plant = plants.build_plant("aarsnes-shor-well-b", None)
    report = stability_report(plant, scenario, build_controller("soft-speed", plant, scenario))
    lam = np.linalg.eigvals(plant.linear_part().A)
    fast = lam[lam.imag > np.pi / 0.01]
    assert report["nyquist_hz"] == 50.0 and report["modes_above_nyquist"] == len(fast) == 100
    assert report["modes_aliased"] == 0
    frequency = np.array([m["frequency_hz"] for m in report["torsional_modes"]])
    damping = np.array([m["damping_ratio"] for m in report["torsional_modes"]])
    for mode in fast:
        own, ratio = mode.imag / (2 * np.pi), -mode.real / abs(mode)
        j = np.argmin(np.abs(frequency - own))
        assert abs(frequency[j] - own) <= 1e-7 * own and abs(damping[j] - ratio) <= 1e-4 * ratio, (own, ratio)
    top = fast[np.argmax(fast.imag)]
    assert report["least_damped_mode_hz"] == pytest.approx(top.imag / (2 * np.pi), rel=1e-7)
    assert report["least_damping_ratio"] == pytest.approx(-top.real / abs(top), rel=1e-4)
    # the 2-DOF has no mode above it: nothing unfolded
    two = plants.build_plant("two-dof", 2)
    small = stability_report(two, get_scenario("phase2-smooth"), build_controller("pi", two, get_scenario("phase2-smooth")))
    assert small["modes_above_nyquist"] == 0 and all(m["frequency_hz"] < 50.0 for m in small["torsional_modes"])
