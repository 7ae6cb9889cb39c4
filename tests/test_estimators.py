"""The EKF and a late MWD bit speed: fused at the sample it was taken, as a filter given it on time would have.

The values these tests' docstrings give as measured are, where a test does not set
``controller.friction_smoothing``, the NMPC's with its friction surrogate 0.1 rad/s wide (its default until
2026-12-25); every assertion was checked again at the default since then, 0.5 rad/s."""

import numpy as np
import pytest

import plants
from controllers import build_controller
from controllers.estimators import ExtendedKalman
from controllers.prediction import PredictionModel
from workbench.analysis.metrics import all_metrics
from workbench.sim.loop import simulate
from workbench.sim.measurements import Measurements, MeasurementSpec
from workbench.sim.scenarios import get_scenario

pytestmark = pytest.mark.timeout(180)

DT = 0.05  # s, the NMPC's sample period


def _ekf(plant) -> ExtendedKalman:
    model = PredictionModel.from_plant(plant, 100e3, DT, 0.1, 0.02, None)
    return ExtendedKalman(model, sigma_speed=0.1, sigma_torque=1e3, sigma_current=50.0, sigma_mwd=0.2,
                          sigma_bit=2e3, sigma_td=500.0, sigma_disturbance=500.0)


def test_a_late_mwd_sample_gives_the_estimate_of_one_on_time():
    """20 s of the 2-DOF in stick–slip under soft-speed, its outputs every 50 ms fed to two EKFs, MWD every 1 s:
    one 0.5 s late (10 samples), one on time. From each late sample's arrival until the next sample is taken
    both have fused the same bit speeds, so the late one's estimate must be the on-time one's — measured equal to
    the last bit (the same operations in the same order); bound 1e-9 of the largest state. In the half second
    before an arrival they differ, as they must (the late filter has not seen the newest bit speed): measured
    median 1.3e-4 of the largest state, 90th percentile 5.8e-4; bound on the median 1e-5."""
    plant = plants.build_plant("two-dof", 2)
    scenario = get_scenario("phase2-stick-slip")
    run = simulate(plant, scenario, build_controller("soft-speed", plant, scenario), duration=20.0, record_interval=DT)
    names = ("omega_td", "omega_bit", "torque_surface", "current", "torque_td")
    late, on_time = _ekf(plant), _ekf(plant)
    sensors = {"late": Measurements(MeasurementSpec(mwd_period=1.0, mwd_delay=0.5), DT),
               "on time": Measurements(MeasurementSpec(mwd_period=1.0), DT)}
    apart, same = [], []
    for k in range(len(run.t)):
        outputs = {name: float(run[name][k]) for name in names}
        torque = float(run["torque_td"][k - 1]) if k else 0.0  # (any inputs: the property is the filter's)
        x_late = late.update(sensors["late"](k, outputs), torque)[0]
        x_on_time = on_time.update(sensors["on time"](k, outputs), torque)[0]
        if k == 0:  # (both at rest)
            continue
        gap = float(np.max(np.abs(x_late - x_on_time)) / np.max(np.abs(x_on_time)))
        (same if k >= 10 and k % 20 >= 10 else apart).append((k, gap))
    assert max(g for _, g in same) < 1e-9
    assert np.median([g for k, g in apart if k >= 20]) > 1e-5  # the newest bit speed not yet fused
    assert len(late.recent) <= 20  # kept only since the last sample fused


@pytest.mark.timeout(300)
def test_a_late_mwd_channel_does_not_spoil_the_nmpcs_estimate():
    """NMPC + EKF on the 2-DOF predicting itself, 60 s of phase-2 stick–slip, no noise: without MWD the bit-speed
    estimate is within 4.9e-4 rad/s RMS (measured). An MWD bit speed every 0.5 s, 2 s late, fused as if current,
    made it 0.275 rad/s and the bit's ssi 0.0505 (measured: the bit speed of 2 s before, in a 5 s stick–slip
    cycle); fused at its time: measured 9.9e-4 and ssi 5.4e-4 (no MWD: 2.7e-4), bounds 3e-3 and 2e-3."""
    plant = plants.build_plant("two-dof", 2)
    scenario = get_scenario("phase2-stick-slip")
    late = all_metrics(simulate(plant, scenario, build_controller("nmpc", plant, scenario, {"estimator": "ekf"}),
                                duration=60.0, measurement=MeasurementSpec(mwd_period=0.5, mwd_delay=2.0)))
    assert late["estimator_rms_omega_bit"] < 3e-3
    assert late["ssi"] < 2e-3
