"""The modal forms' announcement of a long set-up, and their refusal of a system that is not diagonalisable to working accuracy
(workbench.sim.modal.MAX_EIGENVECTOR_CONDITION, the eigenvector matrix's 2-norm condition number).

The reference is the condition number by an SVD (numpy's cond) of the eigenvectors the code sees, for
matrices built with chosen eigenvector conditioning, and the analytic one of a perturbed Jordan block."""

import warnings

import numpy as np
import pytest

import plants
from plants.validation import ConfigError
from workbench.sim import modal_engine
from workbench.sim.modal import MAX_EIGENVECTOR_CONDITION, modal_form
from workbench.sim.modal_engine import SlowSetUpWarning
from workbench.sim.scenarios import get_scenario

pytestmark = pytest.mark.timeout(60)


def _system(n: int, condition: float, seed: int = 0):
    """A = V·diag(λ)·V⁻¹ with distinct real λ, κ₂(V) ≈ ``condition`` and unit columns."""
    rng = np.random.default_rng(seed)
    U, _ = np.linalg.qr(rng.standard_normal((n, n)))
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    V = U @ np.diag(np.geomspace(1.0, 1.0 / condition, n)) @ Q.T
    V /= np.linalg.norm(V, axis=0)
    lam = -np.linspace(1.0, 2.0, n)
    return V @ np.diag(lam) @ np.linalg.inv(V)


def _form(A):
    n = A.shape[0]
    return modal_form(A, np.ones(n), np.zeros(n), np.eye(n)[:1], np.zeros(1), "test")


def test_a_condition_under_the_limit_is_accepted_where_only_the_exact_value_clears_it():
    # κ₂ set to 2e9: on one BLAS thread (the suite's) κ₂ of the computed eigenvectors is 0.28 of the limit and
    # the norm bound 2.8× it (on two threads 0.40 and 4.1×); at 1e9 the bound was 1.96× on one thread.
    A = _system(200, 2e9)
    V = np.linalg.eig(A)[1]
    W = np.linalg.inv(V)
    condition = np.linalg.cond(V)  # the reference: κ₂ of the eigenvectors the code sees, by an SVD
    bound = np.sqrt(np.prod([np.linalg.norm(M, o) for M in (V, W) for o in (1, np.inf)]))
    assert condition < MAX_EIGENVECTOR_CONDITION / 2 < 4 * MAX_EIGENVECTOR_CONDITION < 2 * bound
    form = _form(A)
    # The form reproduces A: V·diag(λ)·W over the kept modes (all real here, weight 1); measured 7.9e-8
    # relative (3.1e-7 at κ₂ 1e9 on another machine), under the scale κ₂·ε = 6.2e-7; the bound 5× κ₂·ε
    # (LAPACK differs by machine).
    rebuilt = np.real((form.V * (form.weight * form.lam)) @ form.W)
    assert np.max(np.abs(rebuilt - A)) < 3e-6 * np.max(np.abs(A))


@pytest.mark.parametrize("coupling", [1e-24, 0.0])
def test_a_nearly_or_exactly_defective_matrix_is_refused_naming_it(coupling):
    # A perturbed Jordan block (a critically damped pair): eigenvalues −1 ± √coupling, eigenvectors
    # (1, ±√coupling) nearly parallel, κ₂ ≈ 1/√coupling = 1e12; at 0 one eigenvector only.
    A = np.array([[-1.0, 1.0], [coupling, -1.0]])
    with pytest.raises(ConfigError, match=r"^the test dynamics are not diagonalisable to working accuracy: "
                                          r"eigenvector condition .*, expected <= 1e\+10"):
        _form(A)


def test_a_large_linear_part_announces_its_diagonalisation(monkeypatch):
    scenario = get_scenario("phase2-stick-slip")
    monkeypatch.setattr(modal_engine, "SLOW_SETUP_STATES", 400)  # the 200-DOF chain's 400 states
    modal_engine._modal.cache_clear()  # and the discretisations, which another test may have made of these plants
    modal_engine._discretize_cached.cache_clear()
    with warnings.catch_warnings():
        warnings.simplefilter("error", SlowSetUpWarning)
        modal_engine.discretize(plants.build_plant("two-dof", scenario.phase), 1e-3)  # 4 states: silent
    expected = f"{modal_engine.expected_setup_time(400):.2g}"
    with pytest.warns(SlowSetUpWarning, match=rf"^'multi-dof' has 400 states: .* takes about {expected} s on 2 cores"):
        modal_engine.discretize(plants.build_plant("multi-dof", scenario.phase), 1e-3)
    assert expected == "0.65"  # the measurement at 400 states


def test_the_expected_set_up_time_follows_the_measurements_and_grows_as_the_cube_beyond():
    (n0, t0), (n1, t1) = modal_engine.MEASURED_SETUP_TIME[-2:]
    assert modal_engine.expected_setup_time(n1) == pytest.approx(t1, rel=1e-12)
    assert t0 < modal_engine.expected_setup_time((n0 + n1) // 2) < t1
    assert modal_engine.expected_setup_time(2 * n1) == pytest.approx(8 * t1, rel=1e-12)
