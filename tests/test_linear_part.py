"""The linear part against analytic results (MODEL.md §3, REFERENCES.md §2)."""

import numpy as np
import pytest
from scipy.optimize import brentq

import plants

G, IP, RHO, J_BHA = 79.6e9, 1.884e-5, 7850.0, 312.0
UNDAMPED_2DOF = {"top_drive.damping": 0.0, "string.damping": 0.0, "bit.damping": 0.0}


def _first_frequency_hz(system) -> float:
    lam = np.linalg.eigvals(system.A)
    oscillatory = lam[np.abs(lam.imag) > 1e-6]
    return float(np.min(np.abs(oscillatory.imag)) / (2 * np.pi))


@pytest.mark.parametrize("phase", [1, 2])
def test_two_dof_free_free_frequency(phase):
    # Torque-driven, undamped: ω = sqrt(k·(1/J_td + 1/J_b)), plus the rigid-body mode at 0.
    p = plants.build_plant("two-dof", phase, {"top_drive.kind": "torque", **UNDAMPED_2DOF})
    k, j1, j2 = p.chain.stiffness[0], p.top_drive.inertia, p.bit.inertia
    lam = np.sort_complex(np.linalg.eigvals(p.linear_part().A))
    assert np.allclose(lam.real, 0.0, atol=1e-12)
    assert np.abs(lam.imag).max() == pytest.approx(np.sqrt(k * (1 / j1 + 1 / j2)), rel=1e-12)
    assert np.abs(lam).min() < 1e-12


@pytest.mark.parametrize("phase", [1, 2])
def test_two_dof_fixed_top_frequency(phase):
    # Speed-driven (top end fixed), undamped: ω = sqrt(k/J_b).
    p = plants.build_plant("two-dof", phase, {"top_drive.kind": "speed", **UNDAMPED_2DOF})
    lam = np.linalg.eigvals(p.linear_part().A)
    assert np.abs(lam.imag).max() == pytest.approx(np.sqrt(p.chain.stiffness[0] / p.bit.inertia), rel=1e-12)


@pytest.mark.parametrize("phase, length", [(1, 500.0), (2, 2000.0)])
@pytest.mark.parametrize("n_dof", [3, 50, 200])
def test_multi_dof_static_stiffness_is_g_ip_over_l(phase, length, n_dof):
    # Fixed top (speed source at rest), friction T on the bit (acting as −T): twist = T / (G·I_p/l).
    p = plants.build_plant("multi-dof", phase, {"n_dof": n_dof, "top_drive.kind": "speed"})
    sys = p.linear_part()
    x = np.linalg.solve(sys.A, -sys.B[:, 1] * 1000.0)
    twist = (sys.C @ x)[sys.output_labels.index("twist")]
    assert 1000.0 / twist == pytest.approx(G * IP / length, rel=1e-10)
    assert p.chain.static_stiffness == pytest.approx(G * IP / length, rel=1e-12)


@pytest.mark.parametrize("phase, length", [(1, 500.0), (2, 2000.0)])
def test_multi_dof_first_frequency_converges(phase, length):
    """Fixed top, undamped: the first mode tends to the root of x·tan x = ρ·I_p·l/J_B, x = ωl/c.

    The lumped chain is a second-order discretisation: the error must fall by
    about 4 per doubling of N (accepted 3–5), and be below 1e-5 at N = 50
    (measured 3.4e-6 and 6.2e-6).
    """
    c = np.sqrt(G / RHO)
    x = brentq(lambda x: x * np.tan(x) - RHO * IP * length / J_BHA, 1e-9, np.pi / 2 - 1e-12)
    exact = x * c / length / (2 * np.pi)
    errors = []
    for n_dof in (50, 100, 200, 400):
        p = plants.build_plant(
            "multi-dof", phase, {"n_dof": n_dof, "top_drive.kind": "speed", "string.kv_damping": 0.0, "bit.damping": 0.0}
        )
        errors.append(abs(_first_frequency_hz(p.linear_part()) - exact) / exact)
    assert errors[0] < 1e-5
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 3.0) & (ratios < 5.0)), ratios


@pytest.mark.parametrize("phase", [1, 2])
def test_paper_multi_dof_first_frequency_converges_in_n(phase):
    # The paper's plant (dc-motor, damped): successive changes of f1 shrink by ~4 per doubling.
    freqs = [_first_frequency_hz(plants.build_plant("multi-dof", phase, {"n_dof": n}).linear_part()) for n in (50, 100, 200, 400)]
    steps = np.abs(np.diff(freqs))
    assert np.all(steps[1:] < steps[:-1] / 3.0)
    assert steps[-1] / freqs[-1] < 1e-6


def test_linear_part_is_stable_and_labelled():
    for name in ("two-dof", "multi-dof"):
        for phase in (1, 2):
            sys = plants.build_plant(name, phase).linear_part()
            assert np.max(np.linalg.eigvals(sys.A).real) < 0  # twist coordinates: no rigid-body pole
            assert sys.input_labels == ["voltage", "torque_friction"]
            assert {"omega_td", "omega_bit", "torque_surface", "torque_bit", "twist"} <= set(sys.output_labels)
            assert sys.state_labels[0] == "twist[1]" and sys.state_labels[-1] == "current"
