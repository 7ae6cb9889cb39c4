"""An engine plugs into the sampled-data loop without touching it.

A toy engine — a plain fixed-step RK4 integrator of the 2-DOF plant's linear part with a
stuck/slipping bit (stuck: the friction holds ω_b at 0 while |T_e| <= T_s; slipping: the
Karnopp–Stribeck law), a few dozen lines written here from the plant's matrices alone — runs
through ``simulate`` with a closed-loop controller, the drive and the measurements, and must
reproduce the modal-exact engine to the toy's own accuracy (its error is first order in its step,
from locating the break-away only to a step; measured below).
"""

from __future__ import annotations

import numpy as np
import pytest

import plants
from controllers import build_controller
from workbench.sim.loop import simulate
from workbench.sim.result import EngineRecord
from workbench.sim.scenarios import get_scenario


class ToyRK4Engine:
    """Fixed-step RK4 on ẋ = A·x + b_u·u + b_f·T_f; the bit held (T_f = T_e) while stuck."""

    def __init__(self, plant, scenario, dt):
        sys = plant.linear_part()
        self.A, self.B, self.C, self.D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
        self.output_names, self.n_states, self.dt = tuple(sys.output_labels), self.A.shape[0], dt
        self.cb = self.C[self.output_names.index("omega_bit")]
        fr, radius, wob = plant.friction, plant.bit_radius, scenario.wob
        self.t_static = fr.static_torque(radius, wob)
        self.law = lambda w: float(np.sign(w) * fr.sliding_torque(w, radius, wob))

    def _friction(self, x, u):
        if self.stuck:  # the torque that keeps dω_b/dt = 0
            return -float(self.cb @ (self.A @ x + self.B[:, 0] * u)) / float(self.cb @ self.B[:, 1])
        return self.law(float(self.cb @ x))

    def _rate(self, x, u):
        return self.A @ x + self.B[:, 0] * u + self.B[:, 1] * self._friction(x, u)

    def _outputs(self, u):
        y = self.C @ self.x + self.D[:, 0] * u + self.D[:, 1] * self.f
        return dict(zip(self.output_names, y), torque_friction=self.f)

    def start(self, n_records, rec_every, record_states, initial_state):
        self.x, self.stuck, self.f, self.rows, self.rec_every, self.count = np.zeros(self.n_states), True, 0.0, [], rec_every, 0
        self.events = []
        return self._outputs(0.0)

    def record_start(self, u):
        self.rows.append((*self._outputs(u).values(), 1.0))

    def advance(self, n_steps, t0, u):
        h = self.dt
        for step in range(n_steps):
            if self.stuck and abs(self._friction(self.x, u)) > self.t_static:
                self.stuck = False  # break-away, located to the step
                self.events.append((t0 + step * h, 2.0))
            w0 = float(self.cb @ self.x)
            k1 = self._rate(self.x, u)
            k2 = self._rate(self.x + 0.5 * h * k1, u)
            k3 = self._rate(self.x + 0.5 * h * k2, u)
            k4 = self._rate(self.x + h * k3, u)
            self.x = self.x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            if not self.stuck and w0 * float(self.cb @ self.x) <= 0.0:  # the bit speed crossed zero: it sticks
                self.stuck = True
                self.events.append((t0 + (step + 1) * h, 1.0))
            self.f = self._friction(self.x, u)
            self.count += 1
            if self.count % self.rec_every == 0:
                self.rows.append((*self._outputs(u).values(), float(self.stuck)))
        return self._outputs(u)

    def finish(self):
        rows = np.array(self.rows)
        outputs = {name: rows[:, j] for j, name in enumerate(self.output_names)}
        return EngineRecord(outputs, rows[:, -2], rows[:, -1], np.array(self.events).reshape(-1, 2),
                            {"transitions": len(self.events)})


SCENARIO = get_scenario("phase2-smooth")
PLANT = plants.build_plant("two-dof", 2)
DURATION = 20.0


def _runs(h):
    controller = build_controller("soft-speed", PLANT, SCENARIO, {})
    exact = simulate(PLANT, SCENARIO, controller, duration=DURATION)
    toy = simulate(PLANT, SCENARIO, controller, duration=DURATION, dt=h, engine=ToyRK4Engine(PLANT, SCENARIO, h))
    return exact, toy


def _error(exact, toy, name):
    return float(np.max(np.abs(exact[name] - toy[name])))


@pytest.mark.timeout(120)
def test_a_toy_engine_runs_through_the_loop_and_matches_the_modal_engine():
    exact, toy = _runs(2.5e-4)
    assert toy.t.shape == exact.t.shape and toy.names == exact.names
    assert toy.config["controller"] == exact.config["controller"] and "drive" in toy.config
    assert len(toy.log["t"]) == len(exact.log["t"]) == round(DURATION / 0.01)
    # Both break away once at start-up and never stick again (phase 2, smooth under soft-speed).
    assert [k for _, k in exact.events] == [2.0] and [k for _, k in toy.events] == [2.0]
    assert abs(toy.events[0, 0] - exact.events[0, 0]) <= 2.5e-4
    # Measured: omega_bit 4.7e-4 rad/s, omega_td 4.9e-5 rad/s, torque_surface 1.5 N·m (of ~10 kN·m) at
    # h = 0.25 ms; tolerances twice that. A loop that mis-held the command or mis-timed the
    # controller by one sample would differ by ~1e-1 rad/s.
    assert _error(exact, toy, "omega_bit") < 1e-3
    assert _error(exact, toy, "omega_td") < 1e-4
    assert _error(exact, toy, "torque_surface") < 3.0


@pytest.mark.timeout(200)
def test_the_toy_engine_converges_to_the_modal_engine_at_first_order():
    errors = [_error(*_runs(h), "omega_bit") for h in (5e-4, 2.5e-4)]
    # Halving the step halves the error (measured ratio 2.0); an engine the loop drove wrongly
    # would not converge at all.
    assert 1.6 < errors[0] / errors[1] < 2.6
