"""Energy balance over a 100 s stick–slip run (MODEL.md §3, §4).

Electrical work into the dc-motor = dissipation (motor resistance, string and
ground dampers, bit friction) + change of stored energy (kinetic, elastic,
magnetic). The integrals are trapezoid sums of sampled power; the simulation
itself is exact between samples, so the residual measures the quadrature
(second order in the record interval) and the event location. The issue's
bound is 0.5 % of the work done; we measured 2e-5 % (2-DOF, 1 ms samples) and
6e-4 % (200-DOF, 5 ms samples).
"""

import numpy as np
import pytest

import plants
from workbench.sim.loop import simulate
from workbench.sim.scenarios import get_scenario


@pytest.mark.parametrize("plant_name, record_interval", [("two-dof", 0.001), ("multi-dof", 0.005)])
def test_energy_balance_stick_slip(plant_name, record_interval):
    scenario = get_scenario("phase2-stick-slip")
    plant = plants.build_plant(plant_name, scenario.phase)
    r = simulate(plant, scenario, record_interval=record_interval, record_states=True)
    J, k, c, ground = plant.disk_arrays()
    n = len(J)
    X = r.states
    twist, omega, current = X[:, : n - 1], X[:, n - 1 : 2 * n - 1], X[:, -1]
    td = plant.top_drive
    stored = 0.5 * (omega**2 @ J) + 0.5 * (twist**2 @ k) + 0.5 * td.inductance * current**2
    dissipated = (
        (omega[:, :-1] - omega[:, 1:]) ** 2 @ c
        + omega**2 @ ground
        + td.resistance * current**2
        + r["torque_friction"] * r["omega_bit"]
    )
    work = np.trapezoid(r["voltage"] * current, r.t)
    residual = work - np.trapezoid(dissipated, r.t) - (stored[-1] - stored[0])
    assert r.stick_onsets().size > 5  # it is a stick–slip run
    # Measured residuals: 2.3e-7 (2-DOF) and 6.0e-6 (200-DOF) of the work; bound 3e-5, 5x the worst. A
    # friction torque off by one step's ramp, or a transition missed by a step, breaks it by orders.
    assert abs(residual) < 3e-5 * work
    # The friction dissipates: the bit–rock interface takes a real share of the work.
    assert np.trapezoid(r["torque_friction"] * r["omega_bit"], r.t) > 0.1 * work
