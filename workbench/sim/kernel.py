"""The compiled inner loop of the simulator: exact modal steps with an exact bit.

Per step of length h the linear part advances exactly (modal form, O(n)); the
friction torque is a first-order hold between its values at the two ends of
the step, the end value solved implicitly (in closed form to second order when the
bit speed changes little over the step, else by Newton on one scalar). Transitions
are located inside the step: slip → stick when |ω_b| falls to D_v, stick →
slip when |T_e| reaches T_s (regula falsi, Illinois variant). Sticking, the
bit is held by the projected dynamics, so ω_b is exactly zero.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from workbench.sim.compiled_loop import sample

__all__ = ["advance", "advance_in", "record_start", "phi12", "phi_coefficients", "SLIP", "STICK", "STATUS_OK", "STATUS_NONFINITE", "STATUS_EVENTS", "STATUS_SUBSTEPS", "STATUS_COMMAND",
           "DIAG_ROOT", "DIAG_NEWTON", "DIAGNOSTICS", "LIMITS"]

#: The bit's mode in the kernel's state: slipping ...
SLIP = 0.0
#: ... or stuck (held by static friction).
STICK = 1.0
#: Kernel return status: the steps ran.
STATUS_OK = 0
#: A state or input became non-finite.
STATUS_NONFINITE = 1
#: The event buffer is full.
STATUS_EVENTS = 2
#: More transitions inside one step than the limit: the step could not be completed.
STATUS_SUBSTEPS = 3
#: A compiled controller's command was not finite.
STATUS_COMMAND = 4
#: Counters of the ``diag`` array of what hit its iteration limit (its last iterate is used; the
#: simulator reports the counts): this one counts the transition root searches ...
DIAG_ROOT = 0
#: ... and this one the end-of-step friction Newton solves.
DIAG_NEWTON = 1
#: The names of those counters in ``metrics.json``'s ``diagnostics``.
DIAGNOSTICS = ("transition_roots_unconverged", "friction_solves_unconverged")
EVENT_STICK = 1.0
EVENT_SLIP = 2.0

#: Iteration limits of the ``limits`` array (the simulator passes :data:`LIMITS`; tests lower them):
#: stick/slip transitions inside one step, regula-falsi iterations of a transition, Newton
#: iterations of the implicit end friction.
LIMITS = (20, 100, 8)
#: Largest γ·|Δω_b| over a step for the closed-form end friction (see ``advance``).
_QUICK_SPAN = 1e-4
# Every compiled function states fastmath=False: IEEE arithmetic, so a result does not depend on how LLVM
# compiled the kernel. With fused multiply-adds (fastmath={"contract"} on the hot functions, until 2026-12-24)
# it did: a function that states no flags inherits those of the first caller compiled with it, and numba's
# cache keeps whichever it got, so which process compiled what first (two study workers filling an empty
# cache) changed the code: a fresh clone's `make demo` compiled advance_in with 146 fused multiply-adds, a
# later compile of the same source 115, and the 200-DOF's NMPC case in phase 1 gave ssi 0.0845 against
# 0.0835 (the same code on the same machine). Reassociation did too (a study case's ssi 5.7101622449e-6
# against 5.7101622438e-6, compiled in the process and loaded from the cache). Without either, the modal
# sums are split into four partial sums in a fixed order; the loops ran as fast (2026-12-24, measured).


@njit(cache=True, fastmath=False)
def phi12(x):
    """exp(x), φ1(x) = (eˣ−1)/x and φ2(x) = (eˣ−1−x)/x² for complex x, accurate near 0."""
    ex = np.exp(x)
    if abs(x) < 0.5:
        term = 1.0 + 0j
        phi1 = 0j
        phi2 = 0j
        # eˣ = Σ xᵏ/k!: φ1 = Σ xᵏ/(k+1)!, φ2 = Σ xᵏ/(k+2)!; 0.5¹⁸/18! < 1e-20.
        for k in range(18):
            term_1 = term / (k + 1)
            phi1 += term_1
            phi2 += term_1 / (k + 2)
            term = term * x / (k + 1)
        return ex, phi1, phi2
    return ex, (ex - 1.0) / x, (ex - 1.0 - x) / (x * x)


@njit(cache=True, fastmath=False)
def phi_coefficients(lam, tau, b, e, ad, pb, pe, pr):
    """Fill the step coefficients for duration ``tau`` [s].

    ad = exp(λτ); pb = τφ1(λτ)·b (held command); pe = τφ1(λτ)·e (held
    friction); pr = τφ2(λτ)·e (friction ramping from 0 to 1 over the step).
    """
    for i in range(lam.shape[0]):
        x = lam[i] * tau
        ex, phi1, phi2 = phi12(x)
        ad[i] = ex
        pb[i] = tau * phi1 * b[i]
        pe[i] = tau * phi1 * e[i]
        pr[i] = tau * phi2 * e[i]


@njit(cache=True, fastmath=False)
def _sliding(speed_along, ts, tc, decay):
    """T_c at speed σω (negative treated as 0), its slope dT_c/d(σω) and exp(−γ·σω).

    The law of :meth:`plants.friction.FrictionLaw.sliding_torque` with T_s = R_b·W·μ_s,
    T_c,∞ = R_b·W·μ_c and γ = γ_b/ν (the tests check the two agree on every recorded sample).
    """
    s = speed_along if speed_along > 0.0 else 0.0
    e = math.exp(-decay * s)
    slope = -(ts - tc) * decay * e if speed_along > 0.0 else 0.0
    return tc + (ts - tc) * e, slope, e


@njit(cache=True, fastmath=False)
def _sliding_near(speed_along, speed_ref, e_ref, ts, tc, decay):
    """As :func:`_sliding`, reusing e_ref = exp(−γ·speed_ref) when the speed has moved little:
    exp(−γ·s) = e_ref·exp(−γ·(s − s_ref)), the second factor by its Taylor series (to 1e-18)."""
    d = -decay * (speed_along - speed_ref)
    if speed_along <= 0.0 or speed_ref <= 0.0 or abs(d) > 1e-2:
        return _sliding(speed_along, ts, tc, decay)
    e = e_ref * (1.0 + d * (1.0 + d / 2.0 * (1.0 + d / 3.0 * (1.0 + d / 4.0 * (1.0 + d / 5.0 * (1.0 + d / 6.0))))))
    return tc + (ts - tc) * e, -(ts - tc) * decay * e, e


@njit(cache=True, fastmath=False)
def _propagate(z, tau, u, f0, f1, lam, b, e, out):
    """out = z(τ) for a held command u and friction ramping from f0 to f1 over [0, τ]."""
    for i in range(z.shape[0]):
        x = lam[i] * tau
        ex, phi1, phi2 = phi12(x)
        out[i] = ex * z[i] + tau * phi1 * (b[i] * u + e[i] * f0) + tau * phi2 * e[i] * (f1 - f0)


@njit(cache=True, fastmath=False)
def _re_dot(q, z):
    """Re Σ q·z in four interleaved partial sums (independent chains, a fixed order)."""
    m = z.shape[0]
    n4 = m - m % 4
    s0 = s1 = s2 = s3 = 0.0
    for i in range(0, n4, 4):
        s0 += q[i].real * z[i].real - q[i].imag * z[i].imag
        s1 += q[i + 1].real * z[i + 1].real - q[i + 1].imag * z[i + 1].imag
        s2 += q[i + 2].real * z[i + 2].real - q[i + 2].imag * z[i + 2].imag
        s3 += q[i + 3].real * z[i + 3].real - q[i + 3].imag * z[i + 3].imag
    for i in range(n4, m):
        s0 += q[i].real * z[i].real - q[i].imag * z[i].imag
    return (s0 + s1) + (s2 + s3)


@njit(cache=True, inline="always", fastmath=False)
def _sum4(terms, m):
    """Σ terms[:m] in four interleaved partial sums, the order of :func:`_re_dot`."""
    n4 = m - m % 4
    s0 = s1 = s2 = s3 = 0.0
    for i in range(0, n4, 4):
        s0 += terms[i]
        s1 += terms[i + 1]
        s2 += terms[i + 2]
        s3 += terms[i + 3]
    for i in range(n4, m):
        s0 += terms[i]
    return (s0 + s1) + (s2 + s3)


@njit(cache=True, fastmath=False)
def _re_dot_split(qr, qi, zr, zi):
    """:func:`_re_dot` of q and z held as real and imaginary parts."""
    m = zr.shape[0]
    n4 = m - m % 4
    s0 = s1 = s2 = s3 = 0.0
    for i in range(0, n4, 4):
        s0 += qr[i] * zr[i] - qi[i] * zi[i]
        s1 += qr[i + 1] * zr[i + 1] - qi[i + 1] * zi[i + 1]
        s2 += qr[i + 2] * zr[i + 2] - qi[i + 2] * zi[i + 2]
        s3 += qr[i + 3] * zr[i + 3] - qi[i + 3] * zi[i + 3]
    for i in range(n4, m):
        s0 += qr[i] * zr[i] - qi[i] * zi[i]
    return (s0 + s1) + (s2 + s3)


@njit(cache=True, fastmath=False)
def _slip_update(z, hot, f0, f1, terms):
    """z ← a∘z + bu + pep·f0 + pr·f1 (one slipping step); returns Re Σ qa·z of the new z without
    its f1 term (Re Σ qa·pr·f1, added by the caller), in four partial sums as :func:`_re_dot`.

    The hot loop's layout: z = (Re z, Im z) and ``hot`` = (Re a, Im a, Re bu, Im bu, Re pep, Im pep,
    Re pr, Im pr, Re qa, Im qa) as rows (:func:`_prepare`), so that the loop runs on real vectors. It
    writes each mode's term into ``terms`` (at least as long as z): free of the sums' dependency chains,
    it vectorises; :func:`_sum4` then sums them."""
    m = z.shape[1]
    for i in range(m):
        xr = z[0, i]
        xi = z[1, i]
        ar = hot[0, i]
        ai = hot[1, i]
        br = ar * xr - ai * xi + hot[2, i] + hot[4, i] * f0
        bi = ar * xi + ai * xr + hot[3, i] + hot[5, i] * f0
        z[0, i] = br + hot[6, i] * f1
        z[1, i] = bi + hot[7, i] * f1
        terms[i] = hot[8, i] * br - hot[9, i] * bi
    return _sum4(terms, m)


@njit(cache=True, fastmath=False)
def _stick_update(z, hot, terms):
    """z ← a∘z + bu (one stuck step); returns Re Σ qa·z of the new z, in four partial sums (the layout of
    :func:`_slip_update`, ``hot`` = (Re a, Im a, Re bu, Im bu, Re qa, Im qa))."""
    m = z.shape[1]
    for i in range(m):
        xr = z[0, i]
        xi = z[1, i]
        ar = hot[0, i]
        ai = hot[1, i]
        nr = ar * xr - ai * xi + hot[2, i]
        ni = ar * xi + ai * xr + hot[3, i]
        z[0, i] = nr
        z[1, i] = ni
        terms[i] = hot[4, i] * nr - hot[5, i] * ni
    return _sum4(terms, m)


@njit(cache=True, fastmath=False)
def _split(z, parts):
    """parts = (Re z, Im z)."""
    for i in range(z.shape[0]):
        parts[0, i] = z[i].real
        parts[1, i] = z[i].imag


@njit(cache=True, fastmath=False)
def _join(parts, z):
    """z = parts[0] + i·parts[1]."""
    for i in range(z.shape[0]):
        z[i] = complex(parts[0, i], parts[1, i])


@njit(cache=True, fastmath=False)
def _join_live(state, zs_split, zk_split):
    """The current mode's complex modal state from the hot loop's split one (every other function reads
    the complex state)."""
    zs, zk, sc = state
    if sc[0] == STICK:
        _join(zk_split, zk)
    else:
        _join(zs_split, zs)


@njit(cache=True, fastmath=False)
def _root(z, tau_hi, u, f0, f1_fixed, lam, b, e, q, offset, sign, g_lo, g_hi, tmp, max_iter, diag):
    """τ in (0, τ_hi] where sign·(q·z(τ) + offset) crosses 0, g_lo < 0 <= g_hi given.

    Converged when the residual is within 1e-12·(1 + |offset|) (that iterate is returned, whichever
    side it lies on) or the bracket is narrower than 1e-13·τ_hi (its upper end is returned).
    ``f1_fixed`` is the friction at the end of the candidate interval. After ``max_iter``
    iterations without convergence the bracket's upper end is returned and diag[DIAG_ROOT] counted.
    """
    lo, hi = 0.0, tau_hi
    side = 0
    for _ in range(max_iter):
        tau = (lo * g_hi - hi * g_lo) / (g_hi - g_lo)
        if not (lo < tau < hi):
            tau = 0.5 * (lo + hi)
        _propagate(z, tau, u, f0, f1_fixed, lam, b, e, tmp)
        g = sign * (_re_dot(q, tmp) + offset)
        if g >= 0.0:
            hi, g_hi = tau, g
            if side == 1:
                g_lo *= 0.5
            side = 1
        else:
            lo, g_lo = tau, g
            if side == -1:
                g_hi *= 0.5
            side = -1
        if abs(g) <= 1e-12 * (1.0 + abs(offset)):
            return tau  # the crossing, to the residual tolerance (on either side of it)
        if hi - lo <= 1e-13 * tau_hi:
            return hi
    diag[DIAG_ROOT] += 1
    return hi


@njit(cache=True, fastmath=False)
def _to_state(V, w, z, x):
    n, m = V.shape
    for r in range(n):
        acc = 0.0
        for i in range(m):
            acc += (V[r, i] * (w[i] * z[i])).real
        x[r] = acc


@njit(cache=True, fastmath=False)
def _from_state(W, x, z):
    m, n = W.shape
    for i in range(m):
        acc = 0j
        for r in range(n):
            acc += W[i, r] * x[r]
        z[i] = acc


@njit(cache=True, fastmath=False)
def _project(x, cb, bf, cbe):
    """Hold the bit: remove c_b·x along B_f (exactly zero bit speed)."""
    s = 0.0
    for r in range(x.shape[0]):
        s += cb[r] * x[r]
    s /= cbe
    for r in range(x.shape[0]):
        x[r] -= bf[r] * s


@njit(cache=True, fastmath=False)
def _prepare(a, pb, pe, pr, q, qa, hot):
    """The hot loop's coefficients that do not depend on the command (:func:`_slip_update`'s ``hot``: a,
    pep = pe − pr, pr, qa = q∘a) and the scalars Re Σ q·pb (times the command: its share of the row q
    read through the step), Re Σ q·pe, Re Σ q·pr and Re Σ qa·pr (the end friction's share of the next
    step's Re Σ qa·z), each in four partial sums as :func:`_re_dot`. With ``hot`` of 6 rows, the stuck
    form's (a, bu, qa; pe and pr are zero)."""
    stuck = hot.shape[0] == 6
    row_qa = 4 if stuck else 8
    for i in range(a.shape[0]):
        qa[i] = q[i] * a[i]
        hot[0, i] = a[i].real
        hot[1, i] = a[i].imag
        hot[row_qa, i] = qa[i].real
        hot[row_qa + 1, i] = qa[i].imag
        if not stuck:
            pep = pe[i] - pr[i]
            hot[4, i] = pep.real
            hot[5, i] = pep.imag
            hot[6, i] = pr[i].real
            hot[7, i] = pr[i].imag
    return _re_dot(q, pb), _re_dot(q, pe), _re_dot(q, pr), _re_dot(qa, pr)


@njit(cache=True, fastmath=False)
def _hold(pb, u, bu, hot):
    """bu = pb·u: the held command's input over a step, also into the hot rows 2 and 3 (recomputed at each
    new command)."""
    for i in range(pb.shape[0]):
        bu[i] = pb[i] * u
        hot[2, i] = bu[i].real
        hot[3, i] = bu[i].imag


@njit(cache=True, fastmath=False)
def _prepare_forms(u, forms):
    """:func:`_prepare` and :func:`_hold` for both forms, ``forms`` = ((a, p_b, p_e, p_r, q_b, qa, hot, bu) of
    the slipping form, (a, p_b, zero, q_te, qa, hot, bu) of the stuck one): returns Re Σ q_b·p_b, Re Σ q_b·p_e,
    Re Σ q_b·p_r and Re Σ qa·p_r of the slipping form and Re Σ q_te·p_b of the stuck one."""
    a_s, p_b, p_e, p_r, qb_s, qa_s, hot_s, bu_s = forms[0]
    a_k, p_bk, zero_e, qte_k, qa_k, hot_k, bu_k = forms[1]
    c_pb, c_pe, s2, c_qpr = _prepare(a_s, p_b, p_e, p_r, qb_s, qa_s, hot_s)
    c_pb_k = _prepare(a_k, p_bk, zero_e, zero_e, qte_k, qa_k, hot_k)[0]
    _hold(p_b, u, bu_s, hot_s)
    _hold(p_bk, u, bu_k, hot_k)
    return c_pb, c_pe, s2, c_qpr, c_pb_k


@njit(cache=True, fastmath=False)
def _log_event(events, n_events, time, kind):
    if n_events[0] < events.shape[0]:
        events[n_events[0], 0] = time
        events[n_events[0], 1] = kind
        n_events[0] += 1


@njit(cache=True, fastmath=False)
def _outputs(CT, z, d_out, u, stuck, bit_out, out):
    """out = Re(C·z) + d·u for the split state z = (Re z, Im z) and the output rows C as CT = (Re Cᵀ, Im Cᵀ)
    (modes × outputs: each mode's contribution to every output is one vector operation, every output's
    sum still runs over the modes in order); the bit speed is exactly zero while stuck. Returns the sum
    of the outputs before that (plain arithmetic: non-finite if any output is)."""
    n_out = out.shape[0]
    for j in range(n_out):
        out[j] = 0.0
    for i in range(z.shape[1]):
        zr = z[0, i]
        zi = z[1, i]
        for j in range(n_out):
            out[j] = out[j] + CT[0, i, j] * zr - CT[1, i, j] * zi
    total = 0.0
    for j in range(n_out):
        acc = d_out[j] * u + out[j]
        out[j] = acc
        total += acc
    if stuck:
        out[bit_out] = 0.0
    return total


@njit(cache=True, fastmath=False)
def _outputs_now(recorded, sc, zs_split, zk_split, slip, stick, bit, u, rec, out):
    """The outputs now, at the held command ``u``, into ``out``: copied from the record row the last step
    wrote if it did (the same numbers), else computed from the split state of the current mode."""
    if recorded:
        Y, row = rec[2], rec[5][0] - 1
        for j in range(out.shape[0]):
            out[j] = Y[row, j]
    elif sc[0] == STICK:
        _outputs(stick[8], zk_split, bit[0], u, True, bit[1], out)
    else:
        _outputs(slip[12], zs_split, bit[0], u, False, bit[1], out)


@njit(cache=True, fastmath=False)
def record_start(u, state, slip, stick, bit, rec):
    """Write record 0 seeing the first command ``u`` through the feedthrough: from rest (the bit stuck) the
    feedthrough alone with ω_b = 0, else the outputs of the slipping state; (``advance``'s tuples)."""
    zs, _, sc = state
    d_out, bit_out = bit[0], bit[1]
    Y, F, S = rec[2], rec[3], rec[4]
    if sc[0] == STICK:
        for j in range(d_out.shape[0]):
            Y[0, j] = d_out[j] * u
        Y[0, bit_out] = 0.0
        S[0] = 1.0
    else:
        parts = np.empty((2, zs.shape[0]))
        _split(zs, parts)
        _outputs(slip[12], parts, d_out, u, False, bit_out, Y[0])
        F[0] = sc[2]


@njit(cache=True, fastmath=False)
def _end_friction_newton(wf, w1, f1, f0, sigma, s2, e_ref, fric, max_newton, diag):
    """The implicit end friction by Newton on the exact law, from the estimate (w1, f1): returns (ω_b, T_f)
    at the end of the interval; an unconverged solve keeps its last iterate and counts diag[DIAG_NEWTON]."""
    ts, tc, decay, _ = fric
    for _ in range(max_newton):
        val, slope, _ = _sliding_near(sigma * w1, sigma * wf, e_ref, ts, tc, decay)
        dw = -(w1 - wf - s2 * (sigma * val - f0)) / (1.0 - s2 * slope)
        w1 += dw
        f1 = sigma * val + slope * dw  # T_c at the updated speed, to first order in dw
        # Newton converges quadratically: after a correction below 1e-7 the next is ~1e-14.
        if abs(dw) <= 1e-7 * (1.0 + abs(w1)):
            return w1, f1
    diag[DIAG_NEWTON] += 1
    return w1, f1


@njit(cache=True, fastmath=False)
def _slip_into_band(remaining, t_here, u, f0, f1, a_s, bu_s, p_e, p_r, state, slip, stick, bit, fric, work, log):
    """A slipping interval whose end speed falls into the stick band |ω_b| <= D_v: the bit sticks again
    (just broken away, or reaching the band inside the interval, located by regula falsi) or keeps slipping.
    Returns the time [s] of the interval that remains."""
    zs, zk, sc = state
    ls, bs, es, qb_s, qte_s, Vs, ws, Ws = slip[0], slip[1], slip[2], slip[7], slip[8], slip[9], slip[10], slip[11]
    Wk = stick[7]
    cb, bf, cbe, te_cmd = bit[2], bit[3], bit[4], bit[5]
    ts, tc, decay, dv = fric
    zf, tmp_s, x, max_root, diag = work
    events, n_events = log
    sigma = sc[1]
    for i in range(zs.shape[0]):
        zf[i] = a_s[i] * zs[i] + bu_s[i] + p_e[i] * f0
    w0 = _re_dot(qb_s, zs)  # ω_b at the start of the interval
    if sigma * w0 <= dv:
        # Just broken away and not yet out of the band: it sticks again if |T_e| <= T_s.
        for i in range(zs.shape[0]):
            zs[i] = zf[i] + p_r[i] * (f1 - f0)
        sc[2] = f1
        te = _re_dot(qte_s, zs) + te_cmd * u
        if abs(te) <= ts:
            _to_state(Vs, ws, zs, x)
            _project(x, cb, bf, cbe)
            _from_state(Wk, x, zk)
            sc[0] = STICK
            sc[2] = te
            _log_event(events, n_events, t_here + remaining, EVENT_STICK)
        return 0.0
    # The bit reaches the stick band within the interval: friction ramps to σ·T_s there.
    f_end = sigma * ts
    _propagate(zs, remaining, u, f0, f_end, ls, bs, es, tmp_s)
    g_hi = -(sigma * _re_dot(qb_s, tmp_s) - dv)
    if g_hi < 0.0:
        for i in range(zs.shape[0]):
            zs[i] = tmp_s[i]
        w_end = _re_dot(qb_s, zs)
        val, slope, _ = _sliding(sigma * w_end, ts, tc, decay)
        sc[2] = sigma * val
        return 0.0
    g_lo = -(sigma * w0 - dv)
    tau = _root(zs, remaining, u, f0, f_end, ls, bs, es, qb_s, -sigma * dv, -sigma, g_lo, g_hi, tmp_s,
                max_root, diag)
    _propagate(zs, tau, u, f0, f_end, ls, bs, es, tmp_s)
    _to_state(Vs, ws, tmp_s, x)
    _project(x, cb, bf, cbe)
    _from_state(Ws, x, zs)
    te = _re_dot(qte_s, zs) + te_cmd * u
    if abs(te) <= ts:
        _from_state(Wk, x, zk)
        sc[0] = STICK
        sc[2] = te
        _log_event(events, n_events, t_here + tau, EVENT_STICK)
    else:
        sc[1] = 1.0 if te > 0.0 else -1.0
        sc[2] = sc[1] * ts
    return remaining - tau


@njit(cache=True, fastmath=False)
def _break_away(remaining, t_here, u, te, state, slip, stick, bit, fric, work, log):
    """A stuck interval whose end constraint torque exceeds T_s: locate the break-away inside it
    (regula falsi) and switch to slipping there. Returns the time [s] of the interval that remains."""
    zs, zk, sc = state
    Ws = slip[11]
    lk, bk, qte_k, Vk, wk = stick[0], stick[1], stick[4], stick[5], stick[6]
    cb, bf, cbe, te_cmd = bit[2], bit[3], bit[4], bit[5]
    ts = fric[0]
    tmp_k, zero_e, x, max_root, diag = work
    events, n_events = log
    sigma = 1.0 if te > 0.0 else -1.0
    te0 = _re_dot(qte_k, zk) + te_cmd * u
    tau = _root(zk, remaining, u, 0.0, 0.0, lk, bk, zero_e, qte_k, te_cmd * u - sigma * ts, sigma,
                sigma * te0 - ts, sigma * te - ts, tmp_k, max_root, diag)
    _propagate(zk, tau, u, 0.0, 0.0, lk, bk, zero_e, tmp_k)
    _to_state(Vk, wk, tmp_k, x)
    _project(x, cb, bf, cbe)
    _from_state(Ws, x, zs)
    sc[0] = SLIP
    sc[1] = sigma
    sc[2] = sigma * ts
    _log_event(events, n_events, t_here + tau, EVENT_SLIP)
    return remaining - tau


@njit(cache=True, fastmath=False)
def advance(n_steps, h, t0, u, state, slip, stick, bit, fric, rec, log, limits, diag):
    """Advance ``n_steps`` steps of ``h`` [s] from time ``t0`` with command ``u`` held.

    Arguments are grouped in tuples (see :class:`workbench.sim.modal_engine.ModalEngine`):

    - ``state`` = (zs, zk, sc): slip/stick modal coordinates, sc = [mode, σ, T_f, carried, wa] (the last
      two: whether wa holds Re Σ (q∘a)·z for the next step, kept from call to call; start with 0);
    - ``slip`` = (λ, b, e, a, p_b, p_e, p_r, q_b, q_te, V, w, W, CT): the slipping modal form, its step
      coefficients for ``h``, the bit-speed and constraint-torque rows and the (weighted) output rows C as
      CT = (Re Cᵀ, Im Cᵀ), modes × outputs;
    - ``stick`` = (λ, b, a, p_b, q_te, V, w, W, CT): the same for the stuck bit;
    - ``bit`` = (d_out, bit_out, c_b, B_f, c_b·B_f, te_command): feedthrough, index of ω_b, the rows
      that hold the bit;
    - ``fric`` = (T_s, T_c, γ, D_v): the Karnopp–Stribeck law;
    - ``rec`` = (rec_every, rec_state, Y, F, S, rec_pos, y_now): every ``rec_every`` steps
      (``rec_state[0]`` counts steps since the last record) the outputs into Y, the friction torque
      into F and the stuck flag into S at row ``rec_pos[0]``; the outputs at the end into ``y_now``;
    - ``log`` = (events, n_events): events (time, kind);
    - ``limits`` = :data:`LIMITS`; unconverged iterations are counted in ``diag``.

    Returns a status and the time it refers to (STATUS_SUBSTEPS: the step starting then needed
    more transitions than allowed and stops there).
    """
    status, t_status, _ = advance_in(n_steps, h, t0, u, state, slip, stick, bit, fric, rec, log, limits, diag, None)
    return status, t_status


@njit(cache=True, fastmath=False)
def work_for(state, slip, stick):
    """The scratch arrays of :func:`advance_in` for these modal forms: the step coefficients the loop reads
    (copies of the step's, replaced after a transition for the rest of the step and restored at its end),
    the hot loop's coefficients and states split into real and imaginary parts (:func:`_slip_update`) and
    work vectors."""
    zs, zk, _ = state
    ms, mk, n = zs.shape[0], zk.shape[0], slip[9].shape[0]
    c = np.complex128
    return (np.zeros(mk, dtype=c), np.empty(ms, dtype=c), np.empty(ms, dtype=c), np.empty(mk, dtype=c), np.empty(n),
            np.empty(mk, dtype=c), np.empty(mk, dtype=c), slip[3].copy(), slip[4].copy(), slip[5].copy(),
            slip[6].copy(), stick[2].copy(), stick[3].copy(), np.empty(ms, c), np.empty(ms, c), np.empty(mk, c),
            np.empty(mk, c), np.empty((10, ms)), np.empty((6, mk)), np.empty((2, ms)), np.empty((2, mk)),
            np.empty(max(ms, mk)))


@njit(cache=True, fastmath=False)
def advance_in(n_steps, h, t0, u, state, slip, stick, bit, fric, rec, log, limits, diag, program):
    """:func:`advance` with a compiled controller: ``program`` None holds ``u``; else
    (:meth:`workbench.sim.compiled_loop.LoopProgram.args`) every ``program[0]`` steps from step 0 the
    controller samples the outputs and sets ``u`` (:func:`workbench.sim.compiled_loop.sample`; record 0
    is written at the first; the program's drive state starts from zero torque), each sample's
    steps done exactly as one :func:`advance` call of the Python loop (t0 = 0 then). Returns
    :func:`advance`'s status and time, and the input then held."""
    zs, zk, sc = state
    ls, bs, es, ad_s, pb_s, pe_s, pr_s, qb_s, qte_s, Vs, ws, Ws, Cs = slip
    lk, bk, ad_k, pb_k, qte_k, Vk, wk, Wk, Ck = stick
    d_out, bit_out, cb, bf, cbe, te_cmd = bit
    ts, tc, decay, dv = fric
    rec_every, rec_state, Y, F, S, rec_pos, y_now = rec
    events, n_events = log
    max_sub, max_root, max_newton = limits[0], limits[1], limits[2]
    # The loop always reads the coefficients from a_*/p_* (no array rebinding in the hot
    # path); after a transition they are recomputed for the rest of the step, then restored.
    # (allocated here, not passed in: the loop ran 10-15 % slower on the 2-DOF with its scratch arrays
    # coming from the caller)
    (zero_e, zf, tmp_s, tmp_k, x, c_pe_k, c_pr_k, a_s, p_b, p_e, p_r, a_k, p_bk, qa_s, bu_s, qa_k, bu_k,
     hot_s, hot_k, zs_split, zk_split, terms) = work_for(state, slip, stick)
    slip_work = (zf, tmp_s, x, max_root, diag)
    stick_work = (tmp_k, zero_e, x, max_root, diag)
    forms = ((a_s, p_b, p_e, p_r, qb_s, qa_s, hot_s, bu_s), (a_k, p_bk, zero_e, qte_k, qa_k, hot_k, bu_k))
    c_pb, c_pe, s2, c_qpr, c_pb_k = _prepare_forms(u, forms)
    _split(zs, zs_split)
    _split(zk, zk_split)
    replaced = False
    # wa holds Re Σ (q∘a)·z of the current mode's state and the step's coefficients when ``carried``; it
    # does not depend on the command, so it is carried over samples and from call to call (sc[3], sc[4]).
    carried = sc[3] == 1.0
    wa = sc[4]
    recorded = False  # the last step wrote a record: y_now is that row
    next_sample = n_steps if program is None else 0  # the step at which the controller samples next
    t_call = t0  # where the current hold of u began (a sample), and its step
    first = 0
    for step in range(n_steps):
        if step == next_sample and program is not None:
            next_sample += program[0]
            if step > 0:  # what the Python loop's advance call for the previous sample ends with
                _outputs_now(recorded, sc, zs_split, zk_split, slip, stick, bit, u, rec, y_now)
                if n_events[0] >= events.shape[0]:
                    return STATUS_EVENTS, t0 + step * h, u
            u, finite = sample(step // program[0], y_now, program)
            if not finite:
                _join_live(state, zs_split, zk_split)
                return STATUS_COMMAND, t0 + step * h, u
            if step == 0:
                record_start(u, state, slip, stick, bit, rec)
            _hold(p_b, u, bu_s, hot_s)
            _hold(p_bk, u, bu_k, hot_k)
            t_call = t0 + step * h
            first = step
        t_step = t_call + (step - first) * h
        remaining = h
        recorded = False
        for sub in range(max_sub + 1):
            if remaining <= 1e-12 * h:
                break
            if sub == max_sub:
                _join_live(state, zs_split, zk_split)
                return STATUS_SUBSTEPS, t_step, u
            t_here = t_step + (h - remaining)
            use_carry = carried and sub == 0
            carried = False
            if sub > 0:
                phi_coefficients(ls, remaining, bs, es, a_s, p_b, p_e, p_r)
                phi_coefficients(lk, remaining, bk, zero_e, a_k, p_bk, c_pe_k, c_pr_k)
                c_pb, c_pe, s2, c_qpr, c_pb_k = _prepare_forms(u, forms)
                replaced = True
            if sc[0] == SLIP:
                sigma = sc[1]
                f0 = sc[2]
                # ω_b at the end of the interval with the friction held at f0.
                if not use_carry:
                    wa = _re_dot_split(hot_s[8], hot_s[9], zs_split[0], zs_split[1])
                wf = wa + c_pb * u + c_pe * f0
                if not math.isfinite(wf):
                    _join_live(state, zs_split, zk_split)
                    return STATUS_NONFINITE, t_here, u
                # Implicit end friction: ω1 = wf + s2·(σ·T_c(σ·ω1) − f0). With Δ = ω1 − wf and
                # T_c'' = −γ·T_c' (exponential law), to second order in Δ:
                # Δ·(1 − s2·T_c') = s2·(σ·T_c − f0) + s2·σ·T_c''·Δ²/2, solved by one fixed-point
                # correction; the neglected terms are (γΔ)³/6 of (T_s − T_c)·e^(−γσwf) in the
                # friction, <= 1.7e-13 of it under _QUICK_SPAN. Otherwise (breakaway, fast
                # transients) Newton on the exact law.
                val, slope, e_ref = _sliding(sigma * wf, ts, tc, decay)
                den = 1.0 - s2 * slope
                d0 = s2 * (sigma * val - f0) / den
                curv = -decay * slope
                w1 = wf + d0
                f1 = sigma * val
                quick = sigma * wf > 0.0 and abs(decay * d0) <= _QUICK_SPAN
                if quick:
                    d1 = d0 + 0.5 * s2 * sigma * curv * d0 * d0 / den
                    w1 = wf + d1
                    f1 = sigma * val + slope * d1 + 0.5 * sigma * curv * d1 * d1
                    quick = sigma * w1 > 0.0  # the law's kink at zero speed is not crossed
                if not quick:
                    w1, f1 = _end_friction_newton(wf, w1, f1, f0, sigma, s2, e_ref, fric, max_newton, diag)
                if sigma * w1 > dv:  # the common case: still slipping at the end of the step
                    # and the next step's Re(q∘a·z), in the same pass (its f1 part apart)
                    wa = _slip_update(zs_split, hot_s, f0, f1, terms) + c_qpr * f1
                    carried = sub == 0
                    sc[2] = f1
                    remaining = 0.0
                    continue
                _join(zs_split, zs)
                remaining = _slip_into_band(remaining, t_here, u, f0, f1, a_s, bu_s, p_e, p_r, state, slip, stick,
                                            bit, fric, slip_work, log)
                _split(zs, zs_split)
                _split(zk, zk_split)
            else:
                if not use_carry:
                    wa = _re_dot_split(hot_k[4], hot_k[5], zk_split[0], zk_split[1])
                te = wa + c_pb_k * u + te_cmd * u  # T_e at the end of the interval
                if not math.isfinite(te):
                    _join_live(state, zs_split, zk_split)
                    return STATUS_NONFINITE, t_here, u
                if abs(te) <= ts:
                    wa = _stick_update(zk_split, hot_k, terms)  # and the next step's Re(q∘a·z)
                    carried = sub == 0
                    sc[2] = te
                    remaining = 0.0
                    continue
                _join(zk_split, zk)
                remaining = _break_away(remaining, t_here, u, te, state, slip, stick, bit, fric, stick_work, log)
                _split(zs, zs_split)
                _split(zk, zk_split)
        if replaced:  # coefficients were replaced after a transition: restore the step's
            a_s[:] = ad_s
            p_b[:] = pb_s
            p_e[:] = pe_s
            p_r[:] = pr_s
            a_k[:] = ad_k
            p_bk[:] = pb_k
            c_pb, c_pe, s2, c_qpr, c_pb_k = _prepare_forms(u, forms)
            replaced = False
        rec_state[0] += 1
        if rec_state[0] >= rec_every:
            rec_state[0] = 0
            row = rec_pos[0]
            if row < Y.shape[0]:
                if sc[0] == STICK:
                    total = _outputs(Ck, zk_split, d_out, u, True, bit_out, Y[row])
                    S[row] = 1.0
                else:
                    total = _outputs(Cs, zs_split, d_out, u, False, bit_out, Y[row])
                    S[row] = 0.0
                F[row] = sc[2]
                rec_pos[0] = row + 1
                recorded = True
                # Every record also checks the state through all its outputs (the step itself
                # checks only the bit-speed or constraint-torque row).
                if not math.isfinite(total):
                    _join_live(state, zs_split, zk_split)
                    return STATUS_NONFINITE, t_step, u
    _join_live(state, zs_split, zk_split)
    _outputs_now(recorded, sc, zs_split, zk_split, slip, stick, bit, u, rec, y_now)
    sc[3] = 1.0 if carried else 0.0
    sc[4] = wa
    if n_events[0] >= events.shape[0]:
        return STATUS_EVENTS, t0 + n_steps * h, u
    return STATUS_OK, t0 + n_steps * h, u
