"""Measurement noise and the MWD channel from the command line (issue 12, item 10): closed loops run
with them, seeded and reproducible, recorded in metrics.json."""

import json

import pytest

from workbench.cli import main

NOISE = ["--set", "measurement.noise.omega_td=0.05", "--set", "measurement.noise.torque_surface=300"]


def _run(tmp_path, name, extra, controller="soft-speed", duration="30"):
    out = tmp_path / name
    assert main(["simulate", "--plant", "two-dof", "--scenario", "phase2-stick-slip", "--controller", controller,
                 "--duration", duration, "--out", str(out), "--no-plots", *extra]) == 0
    return json.loads((out / "two-dof" / "metrics.json").read_text())


@pytest.mark.timeout(120)
def test_noise_is_seeded_and_reaches_the_loop(tmp_path, capsys):
    """The same seed gives the same run; another seed, or no noise, a different one (the noise acts
    on what the controller sees); the spec is recorded; open loop refuses measurement keys."""
    quiet = _run(tmp_path, "quiet", [])
    noisy = _run(tmp_path, "noisy", NOISE)
    again = _run(tmp_path, "again", NOISE)
    other = _run(tmp_path, "other", NOISE + ["--set", "measurement.seed=7"])
    assert noisy["metrics"] == again["metrics"]
    assert noisy["metrics"]["tracking_rms"] != quiet["metrics"]["tracking_rms"]
    assert noisy["metrics"]["tracking_rms"] != other["metrics"]["tracking_rms"]
    assert noisy["config"]["measurement"]["noise"] == {"omega_td": 0.05, "torque_surface": 300}
    assert main(["simulate", "--plant", "two-dof", "--scenario", "phase2-smooth", "--out", str(tmp_path / "x"),
                 *NOISE]) == 2
    assert "closed-loop" in capsys.readouterr().err
    assert main(["simulate", "--plant", "two-dof", "--scenario", "phase2-smooth", "--controller", "pi",
                 "--out", str(tmp_path / "x"), "--set", "measurement.noise.omega_bit=1"]) == 2
    assert "measurement.noise.omega_td" in capsys.readouterr().err  # lists the valid keys


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_nmpc_with_ekf_noise_and_delayed_mwd_still_mitigates(tmp_path):
    """NMPC + EKF on the 2-DOF in phase-2 stick–slip with noisy top-drive speed, surface torque and
    current and an MWD bit speed every 0.5 s, 1 s late, noisy: no stick–slip in the last 40 s of 60
    (measured ssi 0.01505, bound 0.05) and the bit-speed estimate within 0.5 rad/s RMS after 20 s
    (measured 0.39, the late samples fused at their time; 0.46 with no MWD channel; 0.24 when they were fused
    as if current, which the bit's nearly steady speed here forgives; 0.0004 without noise)."""
    record = _run(tmp_path, "nmpc", NOISE + [
        "--set", "controller.estimator=ekf", "--set", "measurement.noise.current=20",
        "--set", "measurement.mwd_period=0.5", "--set", "measurement.mwd_delay=1.0",
        "--set", "measurement.noise.omega_bit_mwd=0.2"], controller="nmpc", duration="60")
    assert record["metrics"]["ssi"] < 0.05 and record["metrics"]["stick_fraction"] == 0.0
    assert record["metrics"]["estimator_rms_omega_bit"] < 0.5
    assert record["config"]["measurement"]["mwd_period"] == 0.5


@pytest.mark.timeout(120)
@pytest.mark.parametrize("plants, controller, extra, message", [
    ("two-dof", "open-loop", ["drive.voltage_limit=500"], "--set drive.voltage_limit: the open-loop drive applies"),
    ("two-dof", "open-loop", ["setpoint_filter=2"], "setpoint_filter = 2.0: the open-loop controller's command is constant"),
    ("two-dof", "soft-speed", ["measurement.mwd_delay=0.5"], "measurement.mwd_delay = 0.5: there is no MWD channel"),
    ("two-dof", "soft-speed", ["measurement.noise.omega_bit_mwd=0.1"],
     "measurement.noise.omega_bit_mwd = 0.1: there is no MWD channel"),
    ("two-dof,navarro-lopez-2dof", "soft-speed", ["measurement.noise.current=1", "controller.kp=2000"],
     "measurement.noise.current: plant 'navarro-lopez-2dof' has no motor current"),
])
def test_a_rig_setting_the_run_would_not_use_is_refused_before_any_run(tmp_path, capsys, plants, controller, extra,
                                                                       message):
    """Each of these ran without a word and without its setting: the open loop's constant 561.6 V under a 500 V
    limit or from t = 0 through a set-point filter, an MWD delay or MWD noise with no MWD channel, current noise on a torque-source top drive (after the
    first plant's run was written)."""
    argv = ["simulate", "--plant", plants, "--scenario", "phase2-smooth", "--controller", controller,
            "--duration", "2", "--out", str(tmp_path / "out"), "--no-plots"]
    assert main(argv + [a for item in extra for a in ("--set", item)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], lines
    assert not (tmp_path / "out").exists()


@pytest.mark.timeout(120)
def test_simulate_refuses_what_a_constant_command_would_not_use():
    import plants
    from plants.drive import DriveLimits
    from plants.validation import ConfigError
    from workbench.sim.loop import simulate
    from workbench.sim.measurements import MeasurementSpec
    from workbench.sim.scenarios import apply_scenario_overrides, get_scenario

    scenario = get_scenario("phase2-smooth")
    plant = plants.build_plant("two-dof", scenario.phase)
    for given in ({"drive_limits": DriveLimits(voltage_limit=500.0)}, {"measurement": MeasurementSpec(seed=3)},
                  {"reference": lambda t: 0.5 * t}):
        with pytest.raises(ConfigError, match=f"{next(iter(given))}: the open-loop controller's constant command"):
            simulate(plant, scenario, duration=0.1, **given)
    with pytest.raises(ConfigError, match="setpoint_ramp = 5.0: the open-loop controller's command is constant"):
        simulate(plant, apply_scenario_overrides(scenario, {"setpoint_ramp": 5.0}), duration=0.1)
