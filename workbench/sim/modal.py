"""Modal forms of the linear part, for the exact sampled simulation.

The plant is ẋ = A·x + B_u·u + B_f·T_f. Slipping, the bit is free and T_f is
an input; sticking, the bit is held (ω_b ≡ 0) and T_f is the constraint torque
T_e, which gives the projected dynamics ẋ = P·A·x + P·B_u·u with
P = I − B_f·c_b/(c_b·B_f) (c_b: the bit-speed row), taken on the null space of c_b. Both are diagonalised once,
A = V·Λ·V⁻¹, so a step of any length τ is exact and costs O(n): every mode
advances by exp(λτ) and the inputs enter through the φ-functions. Only one
mode of each complex-conjugate pair is kept (weight 2), since the state is real.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import null_space

from plants.validation import ConfigError

__all__ = ["ModalForm", "modal_form", "ModalPair", "modal_pair"]

#: Eigenvector condition numbers above this make the modal step untrustworthy.
MAX_EIGENVECTOR_CONDITION = 1e10


@dataclass(frozen=True)
class ModalForm:
    """One diagonalised system: ż = Λz + b·u + e·f, x = Re(V·(w∘z)), z = W·x.

    ``outputs`` are the weighted output rows C·V·diag(w) (take the real part of
    the product with z); ``feedthrough`` is D's command column.
    """

    lam: np.ndarray
    weight: np.ndarray
    V: np.ndarray
    W: np.ndarray
    b: np.ndarray
    e: np.ndarray
    outputs: np.ndarray
    feedthrough: np.ndarray


def modal_form(A: np.ndarray, b: np.ndarray, e: np.ndarray, C: np.ndarray, d: np.ndarray, what: str,
               basis: np.ndarray | None = None) -> ModalForm:
    """Diagonalise (A, b, e, C) keeping one mode of each conjugate pair.

    With ``basis`` Q (orthonormal columns), the dynamics are those of ξ in x = Q·ξ:
    (Qᵀ·A·Q, Qᵀ·b, Qᵀ·e, C·Q), and V, W map to and from x.
    """
    if basis is not None:
        A, b, e, C = basis.T @ A @ basis, basis.T @ b, basis.T @ e, C @ basis
    lam, V = np.linalg.eig(A)
    W = _checked_inverse(V, what)
    keep = lam.imag >= 0.0
    weight = np.where(lam.imag[keep] > 0.0, 2.0, 1.0)
    V, W, lam = V[:, keep], W[keep, :], lam[keep]
    b, e, outputs = W @ b, W @ e, (C @ V) * weight
    if basis is not None:
        V, W = basis @ V, W @ basis.T
    # Complex and C-ordered whatever the spectrum: eig returns real arrays when every eigenvalue is real (an
    # overdamped string), and the compiled kernel would compile a second time for those types.
    return ModalForm(
        lam=_complex(lam),
        weight=weight,
        V=_complex(V),
        W=_complex(W),
        b=_complex(b),
        e=_complex(e),
        outputs=_complex(outputs),
        feedthrough=np.asarray(d, dtype=float),
    )


def _checked_inverse(V: np.ndarray, what: str) -> np.ndarray:
    """V⁻¹, refusing an eigenvector matrix whose 2-norm condition number exceeds
    :data:`MAX_EIGENVECTOR_CONDITION`.

    κ₂(V) = ‖V‖₂·‖V⁻¹‖₂ is bounded above by √(‖V‖₁‖V‖∞‖V⁻¹‖₁‖V⁻¹‖∞) (‖M‖₂² ≤ ‖M‖₁‖M‖∞), which costs
    O(n²) once V⁻¹ is known; only a matrix that bound does not clear gets the exact κ₂ (an SVD, a third
    of the whole build for a chain of thousands of states), so the decision is the exact one.
    """
    try:
        W = np.linalg.inv(V)
    except np.linalg.LinAlgError:
        W = None
    if W is not None:
        norms = [np.linalg.norm(M, order) for M in (V, W) for order in (1, np.inf)]
        if math.sqrt(math.prod(norms)) <= MAX_EIGENVECTOR_CONDITION:
            return W
    condition = np.linalg.cond(V)
    if W is None or not np.isfinite(condition) or condition > MAX_EIGENVECTOR_CONDITION:
        raise ConfigError(
            f"the {what} dynamics are not diagonalisable to working accuracy: eigenvector condition "
            f"{condition:.3g}, expected <= {MAX_EIGENVECTOR_CONDITION:.0e} (inertias, stiffnesses or dampings "
            "many orders of magnitude apart); the exact modal step cannot be used"
        )
    return W


def _complex(values: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(values, dtype=complex)


@dataclass(frozen=True)
class ModalPair:
    """The slip and stick modal forms of one linear part, and the rows the bit logic needs.

    ``bit_speed``: c_b (full state row); ``friction_column``: B_f; ``te_row``,
    ``te_command``: T_e = te_row·x + te_command·u, the torque on the bit if friction were zero.
    """

    slip: ModalForm
    stick: ModalForm
    bit_speed: np.ndarray
    friction_column: np.ndarray
    te_row: np.ndarray
    te_command: float


def modal_pair(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, bit_row: int) -> ModalPair:
    """Build the slip and stick forms from the linear part's matrices.

    B's columns are (command, friction); ``bit_row`` is the index of ω_bit in C.
    The friction must act on the bit speed directly (c_b·B_f ≠ 0), as in every
    lumped chain; a reduced model may also have c_b·B_u ≠ 0, which enters T_e.
    """
    cb = C[bit_row]
    bu, bf = B[:, 0], B[:, 1]
    cbe = float(cb @ bf)
    if abs(cbe) < 1e-12 * np.linalg.norm(cb) * np.linalg.norm(bf):
        raise ConfigError(
            "linear part: the friction input must act on the bit speed directly "
            "(relative degree one from torque_friction to omega_bit); it does not"
        )
    te_row = -(cb @ A) / cbe
    te_command = float(-(cb @ bu) / cbe)
    P = np.eye(A.shape[0]) - np.outer(bf, cb) / cbe
    slip = modal_form(A, bu, bf, C, D[:, 0], "slipping")
    # Sticking, c_b·x ≡ 0: the dynamics live on the null space of c_b (dropping the held bit
    # speed also keeps a 2-DOF speed-driven chain, whose twist then just integrates, diagonal).
    stick = modal_form(P @ A, P @ bu, np.zeros_like(bf), C, D[:, 0], "sticking", null_space(cb[None, :]))
    return ModalPair(slip, stick, cb, bf, te_row, te_command)
