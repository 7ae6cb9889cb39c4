"""The Karnopp–Stribeck law (MODEL.md §4) and its invariants in simulation."""

import numpy as np
import pytest

from plants import FrictionLaw
from tests.conftest import FIDELITIES

R, W = 0.2032, 100e3
LAW = FrictionLaw()
T_S = R * W * 0.8


def test_stick_returns_external_torque_inside_the_static_limit():
    te = np.linspace(-T_S, T_S, 11)
    assert np.array_equal(LAW.torque(np.zeros_like(te), te, R, W), te)


def test_break_away_is_clamped_to_static_torque():
    te = np.array([-2 * T_S, 1.5 * T_S])
    assert np.allclose(LAW.torque(np.zeros(2), te, R, W), [-T_S, T_S], rtol=0, atol=1e-9)


def test_slip_opposes_motion_and_decays_from_static_to_coulomb():
    omega = np.array([-50.0, -1.0, 1e-3, 1.0, 50.0])
    tf = LAW.torque(omega, np.zeros(5), R, W)
    assert np.all(np.sign(tf) == np.sign(omega))
    # Continuous at break-away (μ(0+) = μ_s), Coulomb at high speed (e^{-45} ~ 3e-20).
    assert LAW.sliding_torque(0.0, R, W) == pytest.approx(T_S, rel=1e-15)
    assert LAW.sliding_torque(50.0, R, W) == pytest.approx(R * W * 0.5, rel=1e-12)
    speeds = np.linspace(0, 20, 50)
    assert np.all(np.diff(LAW.sliding_torque(speeds, R, W)) < 0)  # velocity weakening


def test_slope_matches_finite_difference():
    h = 1e-6
    numeric = (LAW.sliding_torque(2.0 + h, R, W) - LAW.sliding_torque(2.0 - h, R, W)) / (2 * h)
    assert LAW.sliding_slope(2.0, R, W) == pytest.approx(numeric, rel=1e-6)


@pytest.mark.parametrize("plant_name", FIDELITIES)
def test_simulated_friction_obeys_the_law(run, plant_name):
    r = run(plant_name, "phase2-stick-slip")
    stuck = r["stuck"] == 1.0
    t_s = 0.2032 * 100e3 * 0.8
    assert stuck.sum() > 100 and (~stuck).sum() > 100
    # Stuck: |T_f| <= T_s (to rounding of the located break-away, 1e-9 relative) and T_f = T_e.
    assert np.all(np.abs(r["torque_friction"][stuck]) <= t_s * (1 + 1e-9))
    bit_damping = r.config["plant"]["bit"]["damping"]
    t_e = r["torque_bit"] - bit_damping * r["omega_bit"]
    assert np.allclose(r["torque_friction"][stuck], t_e[stuck], rtol=0, atol=1e-6 * t_s)
    # Slipping (outside the D_v band): friction opposes the bit's motion.
    moving = ~stuck & (np.abs(r["omega_bit"]) > 1e-6)
    assert np.all(np.sign(r["torque_friction"][moving]) == np.sign(r["omega_bit"][moving]))
    # Slipping friction equals the sliding law at the recorded speed, 1e-12 relative: the kernel's closed-form
    # end friction neglects at most 1.7e-13 of T_s − T_c (kernel._QUICK_SPAN), its Newton stops ~1e-14 (measured
    # worst: 1.6e-14 two-dof, 3.7e-14 multi-dof).
    expected = LAW.sliding_torque(r["omega_bit"][moving], 0.2032, 100e3) * np.sign(r["omega_bit"][moving])
    assert np.allclose(r["torque_friction"][moving], expected, rtol=1e-12, atol=0)


@pytest.mark.parametrize("plant_name", FIDELITIES)
def test_bit_never_moves_while_stuck(run, plant_name):
    r = run(plant_name, "phase2-stick-slip")
    stuck = r["stuck"] == 1.0
    # Exactly zero: the stick phase holds the bit by the projected dynamics, no chattering.
    assert np.all(r["omega_bit"][stuck] == 0.0)
    # Between a stick onset and the next break-away the bit angle θ_bit = θ_td − twist
    # is constant: the twist grows exactly by the top drive's rotation ∫ω_td dt.
    # Tolerance 1e-4 rad: the trapezoid error of ∫ω_td at 10 ms samples (measured below 2e-5 rad).
    onsets, breaks = r.events[r.events[:, 1] == 1, 0], r.events[r.events[:, 1] == 2, 0]
    assert len(onsets) >= 5
    checked = 0
    for t_on in onsets[:-1]:
        t_off = breaks[breaks > t_on][0]
        inside = (r.t > t_on) & (r.t < t_off)
        if inside.sum() < 10:
            continue
        assert np.all(r["stuck"][inside] == 1.0)
        top_rotation = np.trapezoid(r["omega_td"][inside], r.t[inside])
        twist_change = r["twist"][inside][-1] - r["twist"][inside][0]
        assert abs(top_rotation - twist_change) < 1e-4
        checked += 1
    assert checked >= 3


def test_speed_driven_two_dof_sticks_exactly():
    # Stuck, its only other state (the twist) just integrates the top-drive speed: the held
    # dynamics are reduced to the null space of the bit speed, so this is no defective case.
    import plants
    from workbench.sim.loop import simulate
    from workbench.sim.scenarios import get_scenario

    r = simulate(plants.build_plant("two-dof", 2, {"top_drive.kind": "speed"}), get_scenario("phase2-stick-slip"))
    stuck = r["stuck"] == 1.0
    assert r.stick_onsets().size > 5 and np.all(r["omega_bit"][stuck] == 0.0)
    assert np.all(r["omega_td"] == 13.0)  # an ideal speed source
