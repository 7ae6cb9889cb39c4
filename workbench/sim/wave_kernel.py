"""The compiled step of the distributed string: the method of characteristics (MODEL.md §8).

In each section the torsional wave equation carries the Riemann invariants w± = τ ± Z·ω (τ the
string torque [N·m], ω the speed [rad/s], Z = J·sqrt(G·ρ) the impedance) unchanged at ±c. The grid's
cells are one wave step long (Δx = c·Δt), so the interior transport is exact: at each step every
node receives w⁺ from the cell above and w⁻ from the cell below. A node is massless; it carries its
share of the friction along the string and of the distributed viscous damping as concentrated
torques. With A the arriving w⁺, B the arriving w⁻, Z_a and Z_b the impedances above and below,
c the node's viscous coefficient and F its friction torque, continuity of speed and the torque jump
F + c·ω give ω = (A − B − F)/(Z_a + Z_b + c), and the node sends τ_b + Z_b·ω down, τ_a − Z_a·ω up.
Friction (Aarsnes–Shor): a node slower than the speed band holds up to its static torque (ω = 0
when |A − B| ≤ F_s, else it slips against F_s); a faster one feels the kinetic torque (constant, or the
Karnopp–Stribeck decay from the static one at the node's last speed), and stops when |A − B| is below it. The energy the waves carry is conserved exactly by the transport; a
node dissipates exactly Δt·(F·ω + c·ω²) per step.

The top drive (node 0) and the bit (node n) are linear ODEs driven by the arriving invariant,
integrated exactly over the step with that invariant linear in time (first-order hold between its
two arrivals): the top drive by its precomputed transition matrices, the bit by the exponential
(ETD) formula with its friction torque linear over the step too, solved implicitly at the end (Newton on one
scalar). The bit sticks where its speed reaches zero (located linearly inside the step) if the
torque on it is within the static torque, and breaks away where that torque crosses it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from workbench.sim.compiled_loop import sample

__all__ = ["advance", "advance_in", "record", "STATUS_OK", "STATUS_NONFINITE", "STATUS_EVENTS", "STATUS_COMMAND", "ENERGY_TERMS", "DIAGNOSTICS"]

#: Status: the steps ran.
STATUS_OK = 0
#: A value became non-finite.
STATUS_NONFINITE = 1
#: The event buffer is full.
STATUS_EVENTS = 2
#: A compiled controller's command was not finite.
STATUS_COMMAND = 4
#: The ``energy`` array's entries [J]: dissipated by the friction along the string, by the string's viscous
#: (these two the kernel keeps per node, as power sums over the steps, ``_interior``, when asked; the engine adds them up)
#: damping, by the bit's friction, by the bit's and the top drive's viscous damping to ground; and the work the
#: top drive's torque did on the main shaft (all by the trapezoid rule over each step, but the nodes' exact sums).
ENERGY_TERMS = ("string_friction", "string_viscous", "bit_friction", "bit_viscous", "top_drive_viscous", "work_in")
#: The ``diag`` array's counters: bit friction solves whose bisection hit its limit (the midpoint is used).
DIAGNOSTICS = ("friction_solves_unconverged",)
_NEWTON = 8
EVENT_STICK = 1.0
EVENT_SLIP = 2.0


@njit(cache=True, fastmath=False)
def _sliding(speed, ts, tc, decay):
    """T_c(|ω|) = T_c∞ + (T_s − T_c∞)·exp(−γ|ω|) [N·m]."""
    return tc + (ts - tc) * math.exp(-decay * abs(speed))


@njit(cache=True, fastmath=False)
def _bit_slip(w0, a0, a1, sigma, bitp, fr, diag):
    """The bit's end speed after slipping in direction ``sigma`` over the step, its friction torque
    linear between T_c(w0) and T_c(w1) (implicit in w1); returns (w1, friction at the end).

    With u = σ·w1 the end condition is g(u) = u − σ·base + p2·T_c(u) = 0. Newton from the explicit guess;
    where it does not converge (a light bit whose friction weakens faster than the string's impedance
    can hold: g is not monotone), bisection on [0, σ·base], where g changes sign; with g(0) ≥ 0 the
    forward slip has no end state and the bit stops (u = 0)."""
    e, p1, p2 = bitp[0], bitp[1], bitp[2]
    ts, tc, decay = fr[0], fr[1], fr[2]
    f0 = sigma * _sliding(w0, ts, tc, decay)
    base = e * w0 + p1 * (a0 - f0) + p2 * (a1 - a0 + f0)
    u = sigma * base - p2 * _sliding(w0, ts, tc, decay)
    for _ in range(_NEWTON):
        g = u - sigma * base + p2 * _sliding(u, ts, tc, decay)
        dg = 1.0 - p2 * (ts - tc) * decay * math.exp(-decay * abs(u))
        if dg <= 0.0:
            break
        step = g / dg
        u -= step
        if abs(step) <= 1e-13 * (1.0 + abs(u)):
            return sigma * u, sigma * _sliding(u, ts, tc, decay)
    lo, hi = 0.0, sigma * base
    if lo - sigma * base + p2 * ts >= 0.0:
        return 0.0, sigma * ts
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid - sigma * base + p2 * _sliding(mid, ts, tc, decay) > 0.0:
            hi = mid
        else:
            lo = mid
        if hi - lo <= 1e-13 * (1.0 + hi):
            u = 0.5 * (lo + hi)
            return sigma * u, sigma * _sliding(u, ts, tc, decay)
    diag[0] += 1
    u = 0.5 * (lo + hi)
    return sigma * u, sigma * _sliding(u, ts, tc, decay)


@njit(cache=True, fastmath=False)
def _bit_step(st, a0, a1, bitp, fr, on_bottom, t, h, events, n_events, diag):
    """Advance the bit (st[0] speed, st[1] stuck flag, st[2] friction) over one step; returns the energy
    its friction dissipated [J] (trapezoid), or −1 if the event buffer is full."""
    w0, stuck, f_start = st[0], st[1], st[2]
    if not on_bottom:
        st[0] = bitp[0] * w0 + bitp[1] * a0 + bitp[2] * (a1 - a0)
        return 0.0
    ts = fr[0]
    if stuck > 0.5:
        if abs(a1) <= ts:
            st[2] = a1
            return 0.0
        # Break-away where |A| crosses T_s, then slip over the rest of the step.
        sigma = 1.0 if a1 > 0.0 else -1.0
        s = (sigma * ts - a0) / (a1 - a0) if a1 != a0 else 0.0
        s = min(max(s, 0.0), 1.0)
        if n_events[0] >= events.shape[0]:
            return -1.0
        events[n_events[0], 0] = t + s * h
        events[n_events[0], 1] = EVENT_SLIP
        n_events[0] += 1
        rest = 1.0 - s
        sub = np.empty(3)
        _bit_coefficients(bitp[3], bitp[4], rest * h, sub)
        a_s = a0 + s * (a1 - a0)
        w1, f1 = _bit_slip(0.0, a_s, a1, sigma, sub, fr, diag)
        st[0], st[1], st[2] = w1, 0.0, f1
        return 0.5 * f1 * w1 * rest * h
    sigma = 1.0 if w0 > 0.0 else -1.0
    w1, f1 = _bit_slip(w0, a0, a1, sigma, bitp, fr, diag)
    if sigma * w1 > 0.0:
        st[0], st[2] = w1, f1
        return 0.5 * (f_start * w0 + f1 * w1) * h
    # The speed reaches zero inside the step (linear estimate of where): the bit sticks there if the
    # torque on it allows, else (the torque beyond the static one, the other way) it slips on through zero.
    s = w0 / (w0 - w1) if w0 != w1 else 1.0
    s = min(max(s, 0.0), 1.0)
    if abs(a1) <= ts:
        if n_events[0] >= events.shape[0]:
            return -1.0
        events[n_events[0], 0] = t + s * h
        events[n_events[0], 1] = EVENT_STICK
        n_events[0] += 1
        st[0], st[1], st[2] = 0.0, 1.0, a1
        return 0.5 * f_start * w0 * s * h
    st[0], st[2] = w1, (1.0 if a1 > 0.0 else -1.0) * _sliding(w1, fr[0], fr[1], fr[2])
    return 0.5 * (f_start * w0 + st[2] * w1) * h


@njit(cache=True, fastmath=False)
def _bit_coefficients(a, inv_j, h, out):
    """ETD coefficients of ω̇ = −a·ω + g/J over ``h`` with g linear: e^{−ah}, (h/J)·φ1(−ah), (h/J)·φ2(−ah)."""
    x = -a * h
    e = math.exp(x)
    if abs(x) < 1e-3:
        phi1 = 1.0 + x / 2.0 + x * x / 6.0 + x * x * x / 24.0
        phi2 = 0.5 + x / 6.0 + x * x / 24.0 + x * x * x / 120.0
    else:
        phi1 = (e - 1.0) / x
        phi2 = (e - 1.0 - x) / (x * x)
    out[0] = e
    out[1] = h * inv_j * phi1
    out[2] = h * inv_j * phi2


# fastmath=False on every compiled function, as in workbench.sim.kernel (which says why): IEEE arithmetic, a
# result independent of how and where the kernel was compiled (this loop was fastmath=True until 2026-12-24).
@njit(cache=True, fastmath=False)
def _interior(n, wp, wm, om, stat, kin, node, law, keep):
    """One step of the interior nodes 1 … n−1 (:func:`_sweep`), with the friction law ``law`` = (speed band
    [rad/s], Stribeck decay γ [s/rad]): Aarsnes & Shor's step to the kinetic torque at γ = 0, the
    Karnopp–Stribeck decay at γ > 0, each sweep compiled for its law (the exponential's test inside the loop
    measured 4× slower on the Aarsnes–Shor law, the exponential being evaluated regardless). Returns the old
    w⁺[n−1], the bit's arrival."""
    if law[1] > 0.0:
        return _sweep(n, wp, wm, om, stat, kin, node, law[0], law[1], keep, True)
    return _sweep(n, wp, wm, om, stat, kin, node, law[0], 0.0, keep, False)


@njit(inline="always", fastmath=False)
def _sweep(n, wp, wm, om, stat, kin, node, band, decay, keep, stribeck):
    """The interior nodes in place, without branches but on the loop-invariant ``stribeck`` (inlined where it
    is a literal, so that each law has its own loop) and ``keep``. Node j reads A = w⁺[j−1] and B = w⁻[j] of the last step and
    writes w⁺[j] and w⁻[j−1]: going down the string, the old w⁺[j] is carried to node j+1 before it is
    overwritten, and w⁻[j−1] is no longer needed. The friction torque is A − B clamped to the node's limit
    (static inside the speed ``band``, kinetic outside, blended arithmetically; zero without friction; with
    ``stribeck`` the kinetic one is T_k + (T_s − T_k)·exp(−γ·|ω|) at the node's last speed, γ = ``decay``),
    which is the stuck node's holding torque when within it, else the slipping one's; ω = (A − B − F)/(Z_a +
    Z_b + c). ``node``: (1/(Z_a + Z_b + c), 2·Z_a, 2·Z_b, c, friction power sums, viscous power sums), per
    node; the sums are kept only with ``keep`` (a loop-invariant flag, which the compiler unswitches: the loop
    measured about 40 % faster without them). (A select of the limit, or per-section scalars in place of these
    arrays, measured 2–3× slower. Fast math here, which this loop had until 2026-12-24, measured ~10 % faster,
    about 8 % at 983 cells on 2026-12-24; it is off for IEEE arithmetic, and ``nnan``/``ninf`` alone, which
    would keep the values, measured no faster.)"""
    iz, z2a, z2b, visc, pf, pv = node[0], node[1], node[2], node[3], node[4], node[5]
    a = wp[0]
    for j in range(1, n):
        b = wm[j]
        carry = wp[j]
        d = a - b
        speed = abs(om[j])
        weight = np.float64(speed < band)
        if stribeck:
            weight = max(weight, math.exp(-decay * speed))
        limit = kin[j] + (stat[j] - kin[j]) * weight
        f = min(max(d, -limit), limit)
        w = (d - f) * iz[j]
        if keep:
            pf[j] += f * w
            pv[j] += visc[j] * w * w
        om[j] = w
        wp[j] = b + z2b[j] * w
        wm[j - 1] = a - z2a[j] * w
        a = carry
    return a


@njit(cache=True, fastmath=False)
def _td_power(kind, u, x, tau0, w_td, tdp):
    """The power the top drive's torque delivers to the main shaft, T_td·ω_td [W]."""
    if kind == 0:
        return u * w_td
    if kind == 1:
        return tdp[1] * x[1] * w_td
    return (tau0 + tdp[2] * w_td) * w_td


@njit(cache=True, fastmath=False)
def record(k, u, st, td, grid, Y, F, S, cells, T):
    """Write record row ``k`` from the current state at command ``u`` (output columns: omega_td,
    omega_bit, torque_td, torque_surface, torque_bit, twist, then current and voltage for a dc-motor), and
    into row ``k`` of ``T`` the torque in each of ``cells`` (the stations: w⁺ − Z·ω just below the node)."""
    wp, wm, x = st[0], st[1], st[3]
    scal = st[4]
    imp = grid[0]
    n = imp.shape[0]
    kind = td[4][0]
    w_td = u if kind == 2 else x[0]
    tau0 = wp[0] - imp[0] * w_td  # B + Z·ω, B the w⁻ that arrived at the top
    if kind == 0:
        t_td = u
    elif kind == 1:
        t_td = td[4][1] * x[1]
    else:
        t_td = tau0 + td[4][2] * w_td
    w_b = scal[0]
    tau_b = scal[4] - imp[n - 1] * w_b  # A − Z·ω, A the w⁺ that arrived at the bit
    Y[k, 0] = w_td
    Y[k, 1] = w_b
    Y[k, 2] = t_td
    Y[k, 3] = tau0
    Y[k, 4] = tau_b
    Y[k, 5] = scal[3]
    if Y.shape[1] > 6:
        Y[k, 6] = x[1]
        Y[k, 7] = u
    F[k] = scal[2]
    S[k] = scal[1]
    om = st[2]
    for i in range(cells.shape[0]):
        j = cells[i]
        T[k, i] = wp[j] - imp[j] * om[j]


@njit(cache=True, fastmath=False)
def advance(n_steps, h, t0, u, st, grid, td, bitp, fr, on_bottom, law, rec, log, diag, energy, keep, prof):
    """Advance ``n_steps`` steps of ``h`` [s] from ``t0`` at the held command ``u``.

    ``st``: (w⁺ [n], w⁻ [n], node speeds [n+1], top-drive state, scalars: bit speed, bit stuck flag, bit
    friction, twist, arrived w⁺ at the bit, arrived w⁻ at the top, step counter; then the top drive's work array); ``grid``: (impedance [n],
    static torque [n+1], kinetic torque [n+1], the node arrays of ``_interior``); ``td``: (Φ, Γ_u, Γ_B0, Γ_B1, (kind,
    torque gain, damping), Z_0); ``bitp``: (e, p1, p2, a, 1/J) for the step; ``fr``: (T_s, T_c∞, γ, D_v) at the
    scenario's WOB; ``rec``: (every, Y, F, S, row counter, station cells, station torques T); ``log``: (events, count);
    ``energy``: :data:`ENERGY_TERMS`, the string's two per node only with ``keep``; ``prof``: (the step counts
    at which to keep a profile, ascending; rows of node speeds, rows of torques, row counter). Returns (status, time)."""
    wp, wm, om, x, scal = st[0], st[1], st[2], st[3], st[4]
    imp, stat, kin, node = grid[0], grid[1], grid[2], grid[3]
    phi, gam_u, gam0, gam1, tdp = td[0], td[1], td[2], td[3], td[4]
    kind = tdp[0]
    z0 = imp[0]
    every, Y, F, S, row, cells, T = rec[0], rec[1], rec[2], rec[3], rec[4], rec[5], rec[6]
    events, n_events = log[0], log[1]
    p_steps, p_omega, p_tau, p_row = prof[0], prof[1], prof[2], prof[3]
    n = imp.shape[0]
    m = x.shape[0]
    xn = st[5]
    e_bit = 0.0
    done = int(scal[6])
    rec_left = every - done % every
    p_next = p_steps[p_row[0]] if p_row[0] < p_steps.shape[0] else -1
    for k in range(n_steps):
        t = t0 + k * h
        # The arrivals at the ends, before the interior overwrites them: w⁻[0] at the top, w⁺[n−1] at the bit.
        b1 = wm[0]
        w_top0 = u if kind == 2 else x[0]
        p_td0 = _td_power(kind, u, x, wp[0] - z0 * w_top0, w_top0, tdp)
        a1 = _interior(n, wp, wm, om, stat, kin, node, law, keep)
        # Top drive: the arriving w⁻ goes from scal[5] (last arrival) to b1 over the step.
        b0 = scal[5]
        if kind != 2:
            for i in range(m):
                acc = gam_u[i] * u + gam0[i] * b0 + gam1[i] * (b1 - b0)
                for jj in range(m):
                    acc += phi[i, jj] * x[jj]
                xn[i] = acc
            for i in range(m):
                x[i] = xn[i]
        w_top = u if kind == 2 else x[0]
        energy[4] += 0.5 * tdp[2] * (w_top0 * w_top0 + w_top * w_top) * h
        om[0] = w_top
        wp[0] = b1 + 2.0 * z0 * w_top
        energy[5] += 0.5 * (p_td0 + _td_power(kind, u, x, b1 + z0 * w_top, w_top, tdp)) * h
        scal[5] = b1
        # The bit: the arriving w⁺ goes from scal[4] to a1.
        a0 = scal[4]
        w_bit0 = scal[0]
        spent = _bit_step(scal, a0, a1, bitp, fr, on_bottom, t, h, events, n_events, diag)  # scal[0:3]: the bit
        if spent < 0.0:
            return 2, t
        e_bit += spent
        w_bit = scal[0]
        energy[3] += 0.5 * bitp[5] * (w_bit0 * w_bit0 + w_bit * w_bit) * h
        om[n] = w_bit
        wm[n - 1] = a1 - 2.0 * imp[n - 1] * w_bit
        scal[4] = a1
        scal[3] += 0.5 * (w_top0 - w_bit0 + w_top - w_bit) * h
        done += 1
        scal[6] = done
        if not (math.isfinite(w_top) and math.isfinite(w_bit) and math.isfinite(wp[n // 2])):
            return 1, t + h
        rec_left -= 1
        if rec_left == 0:
            rec_left = every
            r = row[0]
            if r < Y.shape[0]:
                record(r, u, (wp, wm, om, x, scal), td, grid, Y, F, S, cells, T)
                row[0] = r + 1
        if done == p_next:
            r = p_row[0]
            for j in range(n + 1):
                p_omega[r, j] = om[j]
            for j in range(n):
                p_tau[r, j] = wp[j] - imp[j] * om[j]
            p_tau[r, n] = scal[4] - imp[n - 1] * om[n]
            p_row[0] = r + 1
            p_next = p_steps[r + 1] if r + 1 < p_steps.shape[0] else -1
    energy[2] += e_bit
    return 0, t0 + n_steps * h


@njit(cache=True, fastmath=False)
def advance_in(n_steps, substeps, h, st, grid, td, bitp, fr, on_bottom, law, rec, log, diag, energy, keep, prof, program,
               y_now, f_now, s_now):
    """:func:`advance` under a compiled controller (:mod:`workbench.sim.compiled_loop`): every ``program[0]``
    loop steps of ``substeps`` cell steps, from step 0, the controller samples the outputs (as the Python loop's
    engine hands them over: :func:`record` into ``y_now``) and sets the held
    input; record 0 is written at the first sample. Returns (status, time, the input then held)."""
    every = program[0]
    u = 0.0
    n_samples = -(-n_steps // every)
    no_cells = rec[5][:0]
    no_torque = rec[6][:1, :0]
    for k in range(n_samples):
        record(0, u, st, td, grid, y_now, f_now, s_now, no_cells, no_torque)
        u, finite = sample(k, y_now[0], program)
        if not finite:
            return STATUS_COMMAND, k * every * substeps * h, u
        if k == 0:
            record(0, u, st, td, grid, rec[1], rec[2], rec[3], rec[5], rec[6])
        steps = min(every, n_steps - k * every)
        status, t_status = advance(steps * substeps, h, k * every * substeps * h, u, st, grid, td, bitp, fr,
                                   on_bottom, law, rec, log, diag, energy, keep, prof)
        if status != 0:
            return status, t_status, u
    return 0, n_steps * substeps * h, u
