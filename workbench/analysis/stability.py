"""Linear closed-loop analysis of plant + drive + controller at a steady sliding state.

The plant is linearised at ω_bit = ω_D (integral action makes that the steady
state) with the friction slope dT_c/dω there, discretised exactly (ZOH) at the
controller's period, and closed through the drive's linear gains and the
controller's matrices. A measurement taken at a sample sees the command held
since the previous one, so the loop carries that command as a state. Poles are
reported in the z-plane and as continuous equivalents s = ln(z)/dt [1/s] (a plant mode above the
Nyquist frequency that the loop leaves at its own frequency, not its alias);
margins are those of the loop broken at the torque command (the gain margin upward, and downward where
a loop around an unstable linearisation is stable only above some gain).
"""

from __future__ import annotations

import math

import control
import numpy as np
from scipy.linalg import expm

from controllers.estimators import TrueState
from controllers.linear import CONTROLLER_INPUTS
from controllers.nmpc import Nmpc
from plants.drive import Drive, DriveLimits
from plants.validation import ConfigError

__all__ = ["closed_loop", "nmpc_closed_loop", "stability_report", "UNFOLD_DISTANCE", "UNFOLD_MARGIN"]

#: Largest |z − exp(λ·dt)| of a closed-loop pole taken as the image of a plant mode λ above the Nyquist
#: frequency (the loop moved it that little: at 10 ms, well under 0.02 Hz; the branch is then unambiguous).
UNFOLD_DISTANCE = 1e-3
#: ... and it must be this many times nearer that image than the next nearest pole is.
UNFOLD_MARGIN = 0.1


def _zoh(A, B, dt):
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * dt)
    return E[:n, :n], E[:n, n:]


def _linearised(plant, scenario):
    """(linear part, its output names, friction slope dT_c/dω at ω_D [N·m·s/rad], the state matrix with that
    slope fed back from the bit speed): the plant about the steady sliding state."""
    sys = plant.linear_part()
    names = list(sys.output_labels)
    fr = plant.friction
    slope = fr.sliding_slope(scenario.omega_d, plant.bit_radius, scenario.wob) if scenario.omega_d != 0 else 0.0
    cb = sys.C[names.index("omega_bit")]
    return sys, names, slope, sys.A + np.outer(sys.B[:, 1], cb) * slope


def _unfolded(z: np.ndarray, dt: float, plant_poles: np.ndarray) -> tuple[np.ndarray, int, int]:
    """Continuous equivalents s = ln(z)/dt [1/s] of the closed-loop poles ``z``, with the plant's modes above the
    Nyquist frequency π/dt at their own frequency; and the number of such modes (conjugate pairs) and of those
    left aliased.

    ln(z)/dt puts every pole below the Nyquist frequency: a string mode above it (sampled at 10 ms, Well B's
    lumped string has them up to 77 Hz) would be reported at its alias (77.2 Hz at 22.8 Hz), with a damping
    ratio inflated by the ratio of the two. Every branch ln(z)/dt + i·2πk/dt is an exact equivalent of z (its
    decay rate is −ln|z|/dt on each); for a pole that is the image exp(λ·dt) of a plant mode λ above the
    Nyquist frequency, moved by the loop less than :data:`UNFOLD_DISTANCE` and nearer it than any other pole
    by :data:`UNFOLD_MARGIN`, the branch nearest λ is taken. The others (a mode the loop moves, a heavily
    damped one among poles crowding z = 0) stay at ln(z)/dt and are counted.
    """
    s = np.log(z.astype(complex)) / dt
    fast = plant_poles[np.abs(plant_poles.imag) > math.pi / dt]
    free = np.ones(len(z), dtype=bool)
    unfolded = 0  # plant modes of positive frequency given their own (one of each conjugate pair)
    for lam in fast:
        distance = np.where(free, np.abs(z - np.exp(lam * dt)), np.inf)
        first, second = np.partition(distance, 1)[:2] if len(z) > 1 else (distance[0], np.inf)
        if first > UNFOLD_DISTANCE or first > UNFOLD_MARGIN * second:
            continue
        j = int(np.argmin(distance))
        free[j] = False
        s[j] += 2j * math.pi / dt * round((lam.imag - s[j].imag) * dt / (2 * math.pi))
        unfolded += int(lam.imag > 0)
    pairs = int(np.sum(fast.imag > 0))
    return s, pairs, pairs - unfolded


def closed_loop(plant, scenario, controller, limits: DriveLimits = DriveLimits()):
    """(closed-loop discrete StateSpace from ω_ref to the outputs, open loop broken at the torque
    command as a discrete StateSpace)."""
    sys, names, slope, A = _linearised(plant, scenario)
    dt = controller.dt
    Phi, Gam = _zoh(A, sys.B[:, [0]], dt)
    gains = Drive(plant, dt, limits).linear_gains()
    channels = list(CONTROLLER_INPUTS[1:]) + (["current"] if "current" in names else [])
    Cm = np.array([sys.C[names.index(c)] for c in channels])
    Dm = np.array([sys.D[names.index(c), 0] for c in channels])
    n, nc = A.shape[0], controller.A.shape[0]
    N = n + nc + 1
    My = np.hstack([Cm, np.zeros((len(channels), nc)), Dm[:, None]])  # measurements from X = (x, xc, u_prev)
    Dc_y, Bc_y = controller.D[1:], controller.B[:, 1:]
    MT = Dc_y @ My[:3] + np.concatenate([np.zeros(n), controller.C, [0.0]])  # torque command from X
    drive_y = gains["omega_td"] * My[0] + (gains["current"] * My[3] if "current" in channels else 0.0)

    def loop(torque_row, torque_in):
        """State matrix with torque = torque_row·X + torque_in·T_in, and the T_in column."""
        Mu = gains["torque"] * torque_row + drive_y
        F = np.zeros((N, N))
        F[:n, :n] = Phi
        F[n:n + nc, n:n + nc] = controller.A
        F[:n] += Gam @ Mu[None, :]
        F[n:n + nc] += Bc_y @ My[:3]
        F[-1] = Mu
        G = np.zeros((N, 1))
        G[:n, 0] = Gam[:, 0] * gains["torque"] * torque_in
        G[-1, 0] = gains["torque"] * torque_in
        return F, G

    F, _ = loop(MT, 0.0)
    # The reference enters the controller (B column 0, D entry 0) and through it the torque.
    G = np.zeros((N, 1))
    G[n:n + nc, 0] = controller.B[:, 0]
    ref_torque = controller.D[0]
    G[:n, 0] += Gam[:, 0] * gains["torque"] * ref_torque
    G[-1, 0] += gains["torque"] * ref_torque
    Cx = np.hstack([sys.C, np.zeros((len(names), nc)), sys.D[:, [0]]])
    closed = control.ss(F, G, Cx, np.zeros((len(names), 1)), dt, inputs=["omega_ref"], outputs=names)
    Fo, Go = loop(np.zeros(N), 1.0)
    opened = control.ss(Fo, Go, MT[None, :], np.zeros((1, 1)), dt, inputs=["torque_in"], outputs=["torque_cmd"])
    return closed, opened


def _margins(opened, dt) -> tuple[float | None, float | None, float | None]:
    """Gain margin (factor), phase margin [deg] and downward gain margin (factor) of L = −opened (negative-feedback
    convention), from its frequency response on a dense grid up to the Nyquist frequency.

    At each frequency where the phase crosses −180° the loop reaches instability when its gain is scaled by
    1/|L| there: the gain margin is the least such factor above 1 (where |L| < 1), the downward gain margin the
    largest below 1 (where |L| > 1: a loop around an unstable linearisation, a negative friction slope, is
    stable only above some gain). None where there is no such crossing (an infinite margin), and the phase
    margin None where the loop gain never crosses 1."""
    omega = np.geomspace(1e-4, math.pi / dt * 0.999, 6000)
    # Frequency response through the modal form: O(n) per frequency instead of a solve.
    lam, V = np.linalg.eig(opened.A)
    left = opened.C @ V
    right = np.linalg.solve(V, opened.B)[:, 0]
    zs = np.exp(1j * omega * dt)
    L = -((left[0] * right)[None, :] / (zs[:, None] - lam[None, :])).sum(axis=1) - opened.D[0, 0]
    mag, phase = np.abs(L), np.unwrap(np.angle(L))
    pm = None
    cross = np.flatnonzero(np.diff(np.sign(mag - 1.0)) != 0)
    if cross.size:
        pm_all = [180.0 + math.degrees(phase[i]) % 360.0 - (360.0 if math.degrees(phase[i]) % 360.0 > 180 else 0.0)
                  for i in cross]
        pm = float(min(pm_all, key=abs))
    wrapped = (np.degrees(phase) + 180.0) % 360.0 - 180.0  # phase in (−180°, 180°]
    flips = np.flatnonzero((np.abs(np.diff(wrapped)) > 180.0) & (np.abs(wrapped[:-1]) > 90.0))
    factors = 1.0 / mag[flips]
    up, down = factors[factors > 1.0], factors[factors < 1.0]
    return (float(up.min()) if up.size else None), pm, (float(down.max()) if down.size else None)


def _steady_estimator(model, estimator, plant_outputs: dict, x_star, torque_star):
    """The estimator linearised at the model's steady state, in the form

        z_k+1 = Ez·z_k + Ex·x_k + Ex1·x_k+1 + Et·T*_k,   x̂_k = Sz·z_k + Sx·x_k,   d̂_k = dz·z_k,

    with x the plant's state, z the estimator's own (none for a state solved from the outputs)."""
    nx = model.nx
    if isinstance(estimator, TrueState) and estimator.exact:  # x̂ solved from the truth's outputs
        rows = np.array([plant_outputs[n] for n in estimator.names])
        Sx = np.linalg.lstsq(estimator.rows, rows, rcond=None)[0]
        return (np.zeros((0, 0)), np.zeros((0, Sx.shape[1])), np.zeros((0, Sx.shape[1])), np.zeros(0),
                np.zeros((nx, 0)), Sx, np.zeros(0))
    n_plant = plant_outputs["omega_bit"].shape[0]
    if isinstance(estimator, TrueState):  # the model driven by the truth's friction (slope s at the point)
        slope = plant_outputs["friction_slope"]
        cb = plant_outputs["omega_bit"]
        return (model.phi, np.outer(model.gamma_start, cb) * slope, np.outer(model.gamma_end, cb) * slope,
                model.gamma_torque, np.eye(nx), np.zeros((nx, n_plant)), np.zeros(nx))
    # Extended Kalman filter with its steady-state gain at the point (Riccati iterated to convergence).
    _, jac, jac_d = model.step(x_star, torque_star, 0.0)
    J = np.eye(nx + 1)
    J[:nx, :nx], J[:nx, nx] = jac, jac_d
    G = np.concatenate([model.torque_column(x_star, torque_star), [0.0]])
    H = np.array([np.concatenate([model.outputs[n][0], [0.0]]) for n, _ in estimator.channels])
    hd = np.array([model.outputs[n][1] for n, _ in estimator.channels])
    R = np.diag([sigma**2 for _, sigma in estimator.channels])
    P = estimator.Q.copy()
    for _ in range(20000):
        P_pred = J @ P @ J.T + estimator.Q
        K = np.linalg.solve(H @ P_pred @ H.T + R, H @ P_pred).T
        I_KH = np.eye(nx + 1) - K @ H
        updated = I_KH @ P_pred @ I_KH.T + K @ R @ K.T
        if np.max(np.abs(updated - P)) <= 1e-13 * np.max(np.abs(updated)):
            break
        P = updated
    else:
        raise ConfigError("stability: the EKF's covariance does not converge at the steady state (no steady gain)")
    C_meas = np.array([plant_outputs[n] for n, _ in estimator.channels])
    I_KH = np.eye(nx + 1) - K @ H
    Sz = np.hstack([np.eye(nx), np.zeros((nx, 1))])
    dz = np.concatenate([np.zeros(nx), [1.0]])
    return I_KH @ J, np.zeros((nx + 1, n_plant)), K @ C_meas, I_KH @ G - K @ hd, Sz, np.zeros((nx, n_plant)), dz


def nmpc_closed_loop(plant, scenario, nmpc: Nmpc, limits: DriveLimits = DriveLimits()):
    """(closed loop, loop broken at the torque command) of the NMPC as :func:`closed_loop` gives them.

    The NMPC's first move is linearised at its prediction model's steady state at ω_D
    (:meth:`~controllers.nmpc.Nmpc.linearised_law`), its estimator there too; the plant (friction
    slope at ω_D) runs the drive's current loop every ``drive_dt`` with the command held over
    ``dt``. The loop's state is (plant, estimator, last command); margins as for linear controllers.
    """
    sys, names, slope, A = _linearised(plant, scenario)
    tau, ticks = nmpc.drive_dt, round(nmpc.dt / nmpc.drive_dt)
    Phi, Gam = _zoh(A, sys.B[:, [0]], tau)
    gains = Drive(plant, tau, limits).linear_gains()
    k_y = gains["omega_td"] * sys.C[names.index("omega_td")]
    if "current" in names:
        k_y = k_y + gains["current"] * sys.C[names.index("current")]
    step = Phi + np.outer(Gam[:, 0], k_y)
    M, N = np.eye(len(A)), np.zeros(len(A))
    for _ in range(ticks):  # over one controller period, the command held
        M, N = step @ M, step @ N + Gam[:, 0] * gains["torque"]
    model = nmpc.model
    x_star, torque_star = model.steady_state(scenario.omega_d)
    law = nmpc.linearised_law(x_star, scenario.omega_d, torque_star, 0.0)
    outputs = {n: sys.C[i] for i, n in enumerate(names)}
    outputs["friction_slope"] = slope
    Ez, Ex, Ex1, Et, Sz, Sx, dz = _steady_estimator(model, nmpc.estimator, outputs, x_star, torque_star)
    n, nz = len(A), Ez.shape[0]
    tx, tz, tu = law["state"] @ Sx, law["state"] @ Sz + law["disturbance"] * dz, law["last"]

    def loop(torque_row, torque_in):
        """State matrix with T* = torque_row·X + torque_in·T_in, and the T_in column."""
        F = np.zeros((n + nz + 1, n + nz + 1))
        F[:n, :n] = M
        F[n:n + nz, n:n + nz] = Ez
        F[n:n + nz, :n] = Ex + Ex1 @ M
        column = np.concatenate([N, Ex1 @ N + Et, [1.0]])
        return F + np.outer(column, torque_row), (column * torque_in)[:, None]

    torque_row = np.concatenate([tx, tz, [tu]])
    F, G = loop(torque_row, 1.0)
    G = G * law["reference"]  # the reference enters through the first move only
    Cx = np.hstack([sys.C + np.outer(sys.D[:, 0], k_y), np.zeros((len(names), nz)), sys.D[:, [0]] * gains["torque"]])
    closed = control.ss(F, G, Cx, np.zeros((len(names), 1)), nmpc.dt, inputs=["omega_ref"], outputs=names)
    Fo, Go = loop(np.zeros(n + nz + 1), 1.0)
    opened = control.ss(Fo, Go, torque_row[None, :], np.zeros((1, 1)), nmpc.dt, inputs=["torque_in"],
                        outputs=["torque_cmd"])
    return closed, opened


def stability_report(plant, scenario, controller, limits: DriveLimits = DriveLimits()) -> dict:
    """Closed-loop poles, modal damping, speed-loop margins and the verdict, as plain data
    (a linear controller as it is; the NMPC linearised, :func:`nmpc_closed_loop`)."""
    if isinstance(controller, Nmpc):
        closed, opened = nmpc_closed_loop(plant, scenario, controller, limits)
    else:
        closed, opened = closed_loop(plant, scenario, controller, limits)
    dt = controller.dt
    z = np.linalg.eigvals(closed.A)
    z = z[np.argsort(-np.abs(z))]
    finite = np.abs(z) > 1e-12  # z = 0: the loop's one-sample delays, infinitely fast
    _, _, slope, A = _linearised(plant, scenario)
    s, above, aliased = _unfolded(z[finite], dt, np.linalg.eigvals(A))
    s = s[np.lexsort((-s.imag, -s.real))]
    zeta = -s.real / np.abs(s)
    upper = s.imag > 1e-9
    modes = sorted(({"frequency_hz": float(si.imag / (2 * math.pi)), "damping_ratio": float(zi)}
                    for si, zi in zip(s[upper], zeta[upper])), key=lambda m: m["damping_ratio"])
    gm, pm, gm_down = _margins(opened, dt)
    stable = bool(np.max(np.abs(z)) < 1.0)
    least = modes[0] if modes else None
    return {
        "plant": plant.name,
        "controller": controller.config(),
        "scenario": scenario.name,
        "omega_d": scenario.omega_d,
        "friction_slope": slope,
        "poles": [[float(v.real), float(v.imag)] for v in s],
        "poles_z": [[float(v.real), float(v.imag)] for v in z],
        "stable": stable,
        "spectral_radius": float(np.max(np.abs(z))),
        "least_damping_ratio": least["damping_ratio"] if least else None,
        "least_damped_mode_hz": least["frequency_hz"] if least else None,
        "torsional_modes": modes,
        "nyquist_hz": 0.5 / dt,
        "modes_above_nyquist": above,
        "modes_aliased": aliased,
        "gain_margin": gm,
        "gain_margin_down": gm_down,
        "phase_margin": pm,
    }
