"""An engine plugs into the sampled-data loop without touching it.

A toy engine — a plain fixed-step RK4 integrator of the 2-DOF plant's linear part with a
stuck/slipping bit (stuck: the friction holds ω_b at 0 while |T_e| <= T_s, the break-away
interpolated inside the step; slipping: the Karnopp–Stribeck law with its band D_v), some
seventy lines written here from the plant's matrices alone — runs through ``simulate`` with a
closed-loop controller, the drive and the measurements, and must reproduce the modal-exact
engine to the accuracy of the two (measured below).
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
    """Fixed-step RK4 on ẋ = A·x + b_u·u + b_f·T_f; the bit held (T_f = T_e) while stuck, Karnopp's band
    D_v around zero speed while slipping."""

    compiles_loops = False
    stations = None

    def __init__(self, plant, scenario, dt):
        sys = plant.linear_part()
        self.A, self.B, self.C, self.D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
        self.output_names, self.n_states, self.dt = tuple(sys.output_labels), self.A.shape[0], dt
        self.numerics = {"rk4_step": dt}
        self.cb = self.C[self.output_names.index("omega_bit")]
        fr, radius, wob = plant.friction, plant.bit_radius, scenario.wob
        self.t_static, self.dv = fr.static_torque(radius, wob), fr.velocity_threshold
        self.law = lambda w: float(fr.sliding_torque(w, radius, wob))

    def _friction(self, x, u):
        hold = -float(self.cb @ (self.A @ x + self.B[:, 0] * u)) / float(self.cb @ self.B[:, 1])  # dω_b/dt = 0
        if self.stuck:
            return hold
        w = float(self.cb @ x)
        # Karnopp: inside the band |ω_b| <= D_v the friction holds the bit as far as T_s allows.
        return float(np.clip(hold, -self.t_static, self.t_static)) if abs(w) <= self.dv else np.sign(w) * self.law(w)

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

    def _rk4(self, x, u, h):
        k1 = self._rate(x, u)
        k2 = self._rate(x + 0.5 * h * k1, u)
        k3 = self._rate(x + 0.5 * h * k2, u)
        k4 = self._rate(x + h * k3, u)
        return x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    def advance(self, n_steps, t0, u):
        h = self.dt
        for step in range(n_steps):
            x = self._rk4(self.x, u, h)
            if self.stuck:
                held, needed = abs(self._friction(self.x, u)), abs(self._friction(x, u))
                if needed > self.t_static:  # break-away inside the step: |T_e| interpolated linearly
                    theta = (self.t_static - held) / (needed - held)
                    x = self._rk4(self.x, u, theta * h)  # stuck up to the break-away, slipping after it
                    self.stuck = False
                    x = self._rk4(x, u, (1.0 - theta) * h)
                    self.events.append((t0 + (step + theta) * h, 2.0))
            elif float(self.cb @ self.x) * float(self.cb @ x) <= 0.0:  # ω_b crossed zero: stuck from the step's end
                self.stuck = True
                self.events.append((t0 + (step + 1) * h, 1.0))
            self.x = x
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
    """The modal engine and the toy, each at step h [s], under soft-speed through the same loop."""
    controller = build_controller("soft-speed", PLANT, SCENARIO, {})
    exact = simulate(PLANT, SCENARIO, controller, duration=DURATION, dt=h)
    toy = simulate(PLANT, SCENARIO, controller, duration=DURATION, dt=h, engine=ToyRK4Engine(PLANT, SCENARIO, h))
    return exact, toy


def _error(exact, toy, name):
    return float(np.max(np.abs(exact[name] - toy[name])))


@pytest.mark.timeout(240)
def test_a_toy_engine_runs_through_the_loop_and_matches_the_modal_engine():
    """The two engines agree to the modal engine's own step error: it steps the linear part exactly but
    holds the friction first-order over a step (second order in h), while the toy's RK4 is fourth order
    with the break-away interpolated. Measured (toy − modal, max over the run): ω_b 2.80e-6 rad/s at
    h = 1 ms and 7.0e-7 at 0.5 ms (ratio 4.0); against a modal run at 0.125 ms the toy is within 5e-8
    at either step. Tolerances: twice the measured; a loop that mis-held the command or mis-timed the
    controller by one sample would differ by ~1e-1 rad/s."""
    (exact, toy), (exact_half, toy_half) = _runs(1e-3), _runs(5e-4)
    assert toy.t.shape == exact.t.shape and toy.names == exact.names
    assert toy.config["controller"] == exact.config["controller"] and "drive" in toy.config
    assert len(toy.log["t"]) == len(exact.log["t"]) == round(DURATION / 0.01)
    # Both break away once at start-up and never stick again (phase 2, smooth under soft-speed).
    assert [k for _, k in exact.events] == [2.0] and [k for _, k in toy.events] == [2.0]
    assert abs(toy.events[0, 0] - exact.events[0, 0]) < 1e-7  # at 2.0467200 s (measured difference 1.3e-8 s)
    errors = [_error(exact, toy, "omega_bit"), _error(exact_half, toy_half, "omega_bit")]
    assert errors[0] < 5.6e-6 and errors[1] < 1.4e-6
    assert 3.2 < errors[0] / errors[1] < 4.8  # second order: the modal engine's friction hold
    assert _error(exact_half, toy_half, "omega_td") < 2e-7  # measured 9.8e-8 rad/s
    assert _error(exact_half, toy_half, "torque_surface") < 5e-4  # measured 2.4e-4 N·m of ~8 kN·m
