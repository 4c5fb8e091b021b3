"""Compiled online step of the coupled DMP pair: outputs (evaluate) and one step, each one call.

The reference is ``fmu_sources.dmp.coupled_readable.ReadableCoupledDmp`` (today's numpy code;
the equations are in the docstring of ``fmu_sources.dmp.coupled``): the kernels here do the same
operations in the same order on scalars, so the results agree to rounding (the reference's matrix
products run in BLAS, whose summation order is its own).

Everything lives in two float64 arrays that ``fmu_sources.dmp.coupled.CoupledDmp`` builds:

* ``state`` (``STATE_LEN``, layout below): y_d, y, z_d, z, the phase x, the forcing part f(x) of
  the drive, the goal g_f, the evaluated outputs e, y_dot, y_ddot, tau_a, |e|, the p they were
  evaluated at, and G(delta) of the RK4 polynomial with the delta it was computed for;
* ``par`` (``PAR_HEAD`` numbers, then tables): gains, phase stop, integrator and canonical system,
  goal filter, the RK4 polynomial tables H_n, and the kernels (exponent coefficients, centres,
  widths, drive weights and raw weights, each with a column of ones).

A kernel cannot raise nicely: non-finite |e| (eq. 8) comes back as a code that the caller turns
into the ValueError of ``fmu_sources.dmp.phase_stop.adaptive_tau``.
"""

from __future__ import annotations

import math

from fmu_sources.compiled.jit import jit
from fmu_sources.compiled.phase_stop import stop_exponent, stop_length

# ---- layout of ``state`` ------------------------------------------------------------------------
Y_D, Y, Z_D, Z = 0, 3, 6, 9  # X = (y_d, y, z_d, z): 4 rows of 3
X = 12  # phase (or clock)
F = 13  # forcing part f(x) of the drive c = k g + f(x), at the current phase
G = 16  # goal g_f (the fixed goal without the goal filter)
E, Y_DOT, Y_DDOT = 19, 22, 25  # outputs of evaluate
TAU_A, ERROR = 28, 29  # tau_a and |e| of the last evaluate
P_EVAL, EVALUATED = 30, 33  # p of the last evaluate, and 1.0 while the state has not moved since
DELTA, GMAT = 34, 35  # delta of the cached G(delta), G itself (4 x 9: the rows of y_d, y, z_d, z)
STATE_LEN = GMAT + 36

# ---- layout of ``par`` --------------------------------------------------------------------------
K, D, K_C, K_Y, TAU, A_SIG, C_SIG = 0, 1, 2, 3, 4, 5, 6  # K_Y = k - k_c
PHASE_STOP, EULER, LINEAR = 7, 8, 9  # flags (1.0 / 0.0)
ALPHA_S, DECAY = 10, 11  # exponential phase decay, linear clock's gating decay
FILTER, ALPHA_G, SPAN = 12, 13, 14  # goal filter on, its rate, span weights on
A_G, B_0, B_G = 15, 16, 17  # goal coefficients of the drive (fmu_sources.dmp.formulation)
START = 18  # y0 (3)
N = 21  # number of kernels n
SAFE_LO, SAFE_HI = 22, 23  # phases outside which the kernel sum is rescaled
H = 24  # RK4 polynomial H_n, n = 0..4, each 4 x 9 (fixed goal)
H_GOAL = H + 180  # RK4 polynomial H_n, n = 0..4, each 4 x 9 (goal filter)
PAR_HEAD = H_GOAL + 180  # then per kernel: coef (3 x n), centres (n), -widths (n), weights (n x 4) twice
UNDERFLOW = -746.0  # exp(x) rounds to 0.0 for every x below this

#: codes of :func:`step` (bits; :func:`evaluate` returns minus NON_FINITE or BAD_SIZE for them)
NON_FINITE, TARGET_IGNORED, BAD_SIZE = 1, 2, 4


def par_length(n: int) -> int:
    """Length of ``par`` for n kernels."""
    return PAR_HEAD + 13 * n


@jit
def kernel_sum(par, base, n, x, gain, weights, rescale):
    """gain * phi(x) of eq. (4), (f_x, f_y, f_z), for the n kernels whose block starts at ``base``
    in ``par`` (exponent coefficients -h, 2 h c, -h c^2 (3 x n), centres c, -h) and the weights at
    ``weights`` (n x 4, a column of ones); ``rescale``: the exponents shifted by their largest (a
    phase far outside the kernels). Reference: ``fmu_sources.dmp.kernels.KernelEvaluator``."""
    coef = base
    centres = coef + 3 * n
    neg_widths = centres + n
    peak = 0.0
    if rescale:
        peak = -math.inf
        for i in range(n):
            r = x - par[centres + i]
            ex = (r * r) * par[neg_widths + i]
            if ex > peak:
                peak = ex
    xx = x * x
    s0 = s1 = s2 = total = 0.0
    for i in range(n):
        if rescale:
            r = x - par[centres + i]
            ex = (r * r) * par[neg_widths + i] - peak
        else:
            ex = xx * par[coef + i] + x * par[coef + n + i] + par[coef + 2 * n + i]
        if ex < UNDERFLOW:  # psi_i = exp(ex) = 0.0 exactly: nothing to add
            continue
        psi = math.exp(ex)
        w = weights + 4 * i
        s0 += psi * par[w]
        s1 += psi * par[w + 1]
        s2 += psi * par[w + 2]
        total += psi
    scale = gain / total
    return s0 * scale, s1 * scale, s2 * scale


@jit
def phi(par, x, gain, weights, rescale):
    """:func:`kernel_sum` of the DMP's kernels (the block at PAR_HEAD) for the weights at ``weights``."""
    return kernel_sum(par, PAR_HEAD, int(par[N]), x, gain, weights, rescale)


@jit
def outside(par, x0, x1):
    """Whether either phase lies where the kernel sum must be rescaled (KernelEvaluator)."""
    return min(x0, x1) < par[SAFE_LO] or max(x0, x1) > par[SAFE_HI]


@jit
def gating(par, x):
    """u(x): x for the exponential phase (eq. 4), exp(-a_u x) for the linear clock."""
    if par[LINEAR] != 0.0:
        return math.exp(-par[DECAY] * x)
    return x


@jit
def goal_forcing(par, u, g0, g1, g2, h0, h1, h2):
    """f = u a_g (g - y0) + (b_0 + b_g (g - y0)) u phi per axis, u phi = (h0, h1, h2) (times
    g - y0 with span weights). Reference: ``ReadableCoupledDmp._goal_forcing``."""
    a_g, b_0, b_g = par[A_G], par[B_0], par[B_G]
    s0, s1, s2 = g0 - par[START], g1 - par[START + 1], g2 - par[START + 2]
    if par[SPAN] != 0.0:
        h0, h1, h2 = h0 * s0, h1 * s1, h2 * s2
    return (
        u * a_g * s0 + (b_0 + b_g * s0) * h0,
        u * a_g * s1 + (b_0 + b_g * s1) * h1,
        u * a_g * s2 + (b_0 + b_g * s2) * h2,
    )


@jit
def drive_weights(par):
    """Offset of the drive weights a + b w (n x 4) in ``par``."""
    return PAR_HEAD + 5 * int(par[N])


@jit
def raw_weights(par):
    """Offset of the raw weights (the model's or the span weights, n x 4) in ``par``."""
    return PAR_HEAD + 9 * int(par[N])


@jit
def refresh(state, par):
    """f(x) at the current phase and goal into ``state`` (reset, set_goal).
    Reference: ``ReadableCoupledDmp._refresh_drive``."""
    x = state[X]
    u = gating(par, x)
    far = outside(par, x, x)
    if par[FILTER] == 0.0:
        f0, f1, f2 = phi(par, x, u, drive_weights(par), far)
    else:
        h0, h1, h2 = phi(par, x, u, raw_weights(par), far)
        f0, f1, f2 = goal_forcing(par, u, state[G], state[G + 1], state[G + 2], h0, h1, h2)
    state[F] = f0
    state[F + 1] = f1
    state[F + 2] = f2


@jit
def error_tau(state, par, p, stop_error):
    """(|e|, tau_a) of eq. (8) for e = p - y: tau_a = tau (1 + exp(stop_exponent(max(|e|, stop_error),
    a_sig, c_sig))) (``fmu_sources.compiled.phase_stop``), tau without the phase stop; tau_a = -1 for a
    non-finite error. Reference: ``fmu_sources.dmp.phase_stop.adaptive_tau``."""
    e0, e1, e2 = p[0] - state[Y], p[1] - state[Y + 1], p[2] - state[Y + 2]
    norm = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    tau = par[TAU]
    if par[PHASE_STOP] == 0.0:
        return norm, tau
    stop = stop_length(norm, stop_error)
    if not math.isfinite(stop):
        return norm, -1.0
    return norm, tau * (1.0 + math.exp(stop_exponent(stop, par[A_SIG], par[C_SIG])))


@jit
def evaluate(state, par, p, stop_error):
    """e, |e|, tau_a, y_dot, y_ddot at the current state for the measured ``p`` into ``state``;
    returns tau_a, or -NON_FINITE (a non-finite error) or -BAD_SIZE (p not 3 numbers).

    y_dot = z / tau_a, y_ddot = (k g + f - (k - k_c) y - d z - k_c p) / tau_a^2 (eq. 9).
    Reference: ``ReadableCoupledDmp.evaluate``."""
    if p.size != 3:
        return -float(BAD_SIZE)
    norm, tau_a = error_tau(state, par, p, stop_error)
    state[ERROR] = norm
    if tau_a < 0.0:
        return tau_a
    state[TAU_A] = tau_a
    inv = 1.0 / tau_a
    inv2 = inv * inv
    k, k_y, d, k_c = par[K], par[K_Y], par[D], par[K_C]
    for a in range(3):
        pa, ya, za = p[a], state[Y + a], state[Z + a]
        state[P_EVAL + a] = pa
        state[E + a] = pa - ya
        state[Y_DOT + a] = za * inv
        state[Y_DDOT + a] = ((k * state[G + a] + state[F + a]) - (k_y * ya + d * za + k_c * pa)) * inv2
    state[EVALUATED] = 1.0
    return tau_a


@jit
def evaluate_outputs(state, par, p, stop_error, out):
    """:func:`evaluate`, then out[0:17] = y, y_dot, y_ddot, y_d, e, x, tau_a (the outputs of
    ``fmu_sources.cores.coupled_dmp.reference_outputs``, in their order); returns what evaluate does, or
    -BAD_SIZE for an ``out`` shorter than 17."""
    if out.size < 17:
        return -float(BAD_SIZE)
    tau_a = evaluate(state, par, p, stop_error)
    if tau_a < 0.0:
        return tau_a
    for a in range(3):
        out[a] = state[Y + a]
        out[3 + a] = state[Y_DOT + a]
        out[6 + a] = state[Y_DDOT + a]
        out[9 + a] = state[Y_D + a]
        out[12 + a] = state[E + a]
    out[15] = state[X]
    out[16] = tau_a
    return tau_a


@jit
def polynomial(state, par, table, delta):
    """G(delta) = sum_n delta^n H_n (4 x 9) into ``state`` unless cached for this delta."""
    if state[DELTA] == delta:
        return
    d2 = delta * delta
    d3 = d2 * delta
    d4 = d3 * delta
    size = 36
    for j in range(size):
        state[GMAT + j] = (
            par[table + j]
            + delta * par[table + size + j]
            + d2 * par[table + 2 * size + j]
            + d3 * par[table + 3 * size + j]
            + d4 * par[table + 4 * size + j]
        )
    state[DELTA] = delta


@jit
def stage_phases(par, x, delta):
    """(x_mid, x_end, u_mid, u_end) over a step of delta (eq. 3, or the linear clock).
    Reference: ``ExponentialPhase.stage_phases``, ``LinearClock.stage_phases``."""
    if par[LINEAR] != 0.0:
        x_mid = x + 0.5 * delta
        x_end = x + delta
        a_u = par[DECAY]
        return x_mid, x_end, math.exp(-a_u * x_mid), math.exp(-a_u * x_end)
    alpha_s = par[ALPHA_S]
    x_mid = x * math.exp(-alpha_s * (0.5 * delta))
    x_end = x * math.exp(-alpha_s * delta)
    return x_mid, x_end, x_mid, x_end


@jit
def advance_axis(state, a, s4, s5, s6, s7, s8):
    """Rows 0..3 of G(delta) S on axis ``a``: the new y_d, y, z_d, z from the old ones and the
    stack entries (s4..s8) that follow X in S."""
    v0, v1, v2, v3 = state[Y_D + a], state[Y + a], state[Z_D + a], state[Z + a]
    for r in range(4):
        g = GMAT + 9 * r
        state[3 * r + a] = (
            state[g] * v0
            + state[g + 1] * v1
            + state[g + 2] * v2
            + state[g + 3] * v3
            + state[g + 4] * s4
            + state[g + 5] * s5
            + state[g + 6] * s6
            + state[g + 7] * s7
            + state[g + 8] * s8
        )


@jit
def rk4_fixed_goal(state, par, p, delta):
    """RK4 of (3), (8), (9) as X1 = G(delta) S, S = (X, f0, f_mid, f1, p, k g), the goal fixed.
    Reference: ``ReadableCoupledDmp.step`` (its rk4 path without the goal filter)."""
    x_mid, x_end, u_mid, u_end = stage_phases(par, state[X], delta)
    far = outside(par, x_mid, x_end)
    w = drive_weights(par)
    m0, m1, m2 = phi(par, x_mid, u_mid, w, far)
    e0, e1, e2 = phi(par, x_end, u_end, w, far)
    polynomial(state, par, H, delta)
    k = par[K]
    advance_axis(state, 0, state[F], m0, e0, p[0], k * state[G])
    advance_axis(state, 1, state[F + 1], m1, e1, p[1], k * state[G + 1])
    advance_axis(state, 2, state[F + 2], m2, e2, p[2], k * state[G + 2])
    state[F], state[F + 1], state[F + 2] = e0, e1, e2
    state[X] = x_end


@jit
def rk4_goal_filter(state, par, p, target, delta):
    """RK4 of (3), (8), (9) and the goal filter (G) as X1 = G(delta) S, S = (X, c_1..c_4, p),
    g_f's stages in closed form. Reference: ``ReadableCoupledDmp._goal_rk4_step``."""
    x_mid, x_end, u_mid, u_end = stage_phases(par, state[X], delta)
    far = outside(par, x_mid, x_end)
    w = raw_weights(par)
    hm0, hm1, hm2 = phi(par, x_mid, u_mid, w, far)
    he0, he1, he2 = phi(par, x_end, u_end, w, far)
    a = delta * par[ALPHA_G]
    k = par[K]
    g1 = (state[G], state[G + 1], state[G + 2])
    t = (target[0], target[1], target[2])
    g2 = (g1[0] + 0.5 * a * (t[0] - g1[0]), g1[1] + 0.5 * a * (t[1] - g1[1]), g1[2] + 0.5 * a * (t[2] - g1[2]))
    g3 = (g1[0] + 0.5 * a * (t[0] - g2[0]), g1[1] + 0.5 * a * (t[1] - g2[1]), g1[2] + 0.5 * a * (t[2] - g2[2]))
    g4 = (g1[0] + a * (t[0] - g3[0]), g1[1] + a * (t[1] - g3[1]), g1[2] + a * (t[2] - g3[2]))
    a6 = a / 6.0
    g_new = (
        g1[0] + a6 * ((t[0] - g1[0]) + 2.0 * (t[0] - g2[0]) + 2.0 * (t[0] - g3[0]) + (t[0] - g4[0])),
        g1[1] + a6 * ((t[1] - g1[1]) + 2.0 * (t[1] - g2[1]) + 2.0 * (t[1] - g3[1]) + (t[1] - g4[1])),
        g1[2] + a6 * ((t[2] - g1[2]) + 2.0 * (t[2] - g2[2]) + 2.0 * (t[2] - g3[2]) + (t[2] - g4[2])),
    )
    f2 = goal_forcing(par, u_mid, g2[0], g2[1], g2[2], hm0, hm1, hm2)
    f3 = goal_forcing(par, u_mid, g3[0], g3[1], g3[2], hm0, hm1, hm2)
    f4 = goal_forcing(par, u_end, g4[0], g4[1], g4[2], he0, he1, he2)
    polynomial(state, par, H_GOAL, delta)
    for i in range(3):
        c1 = k * g1[i] + state[F + i]
        advance_axis(state, i, c1, k * g2[i] + f2[i], k * g3[i] + f3[i], k * g4[i] + f4[i], p[i])
    f_new = goal_forcing(par, u_end, g_new[0], g_new[1], g_new[2], he0, he1, he2)
    for i in range(3):
        state[G + i] = g_new[i]
        state[F + i] = f_new[i]
    state[X] = x_end


@jit
def euler(state, par, p, target, delta):
    """One explicit Euler step of (3), (8), (9) (and (G) with the goal filter) over delta, every
    right-hand side at the step's start; then f(x) at the new phase.
    Reference: ``ReadableCoupledDmp._euler_step``."""
    k, d, k_y, k_c = par[K], par[D], par[K_Y], par[K_C]
    for a in range(3):
        yd, y, zd, z = state[Y_D + a], state[Y + a], state[Z_D + a], state[Z + a]
        c = k * state[G + a] + state[F + a]
        state[Y_D + a] = yd + delta * zd
        state[Y + a] = y + delta * z
        state[Z_D + a] = zd + delta * (c - (k * yd + d * zd))
        state[Z + a] = z + delta * (c - (k_y * y + d * z + k_c * p[a]))
    x = state[X]
    if par[LINEAR] != 0.0:
        x_end = x + delta
        u_end = math.exp(-par[DECAY] * x_end)
    else:
        x_end = x + delta * (-par[ALPHA_S] * x)
        u_end = x_end
    state[X] = x_end
    far = outside(par, x_end, x_end)
    if par[FILTER] == 0.0:
        f0, f1, f2 = phi(par, x_end, u_end, drive_weights(par), far)
    else:
        rate = delta * par[ALPHA_G]  # (G) by Euler: g_f += delta alpha_g (g_in - g_f)
        for a in range(3):
            state[G + a] = state[G + a] + rate * (target[a] - state[G + a])
        h0, h1, h2 = phi(par, x_end, u_end, raw_weights(par), far)
        f0, f1, f2 = goal_forcing(par, u_end, state[G], state[G + 1], state[G + 2], h0, h1, h2)
    state[F], state[F + 1], state[F + 2] = f0, f1, f2


@jit
def step(state, par, p, target, dt, stop_error):
    """Advance the pair and the phase by ``dt`` with ``p`` held, towards ``target`` (the goal
    filter's g_in); tau_a from :func:`evaluate` when it ran at this p and state, else from p.

    Returns 0, NON_FINITE or BAD_SIZE (nothing changed: a non-finite error, p or target not 3
    numbers), or TARGET_IGNORED (stepped; the goal is fixed and ``target`` differs from it).
    Reference: ``ReadableCoupledDmp.step``."""
    if p.size != 3 or target.size != 3:
        return BAD_SIZE
    if state[EVALUATED] != 0.0 and p[0] == state[P_EVAL] and p[1] == state[P_EVAL + 1] and p[2] == state[P_EVAL + 2]:
        tau_a = state[TAU_A]
    else:
        tau_a = error_tau(state, par, p, stop_error)[1]
        if tau_a < 0.0:
            return NON_FINITE
    state[EVALUATED] = 0.0
    delta = dt / tau_a
    if par[EULER] != 0.0:
        euler(state, par, p, target, delta)
    elif par[FILTER] != 0.0:
        rk4_goal_filter(state, par, p, target, delta)
    else:
        rk4_fixed_goal(state, par, p, delta)
    code = 0
    if par[FILTER] == 0.0 and (target[0] != state[G] or target[1] != state[G + 1] or target[2] != state[G + 2]):
        code = TARGET_IGNORED
    return code
