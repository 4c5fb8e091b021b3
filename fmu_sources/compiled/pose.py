"""Compiled cycle of the unit-quaternion DMP pair: measure, rates and one step, each one call.

The reference is ``fmu_sources.dmp.quaternion`` (its module functions and the Python methods of
``ReadableCoupledQuaternionDmp``; the equations are in that module's docstring): the functions
here are the same operations in the same order on tuples of floats, so the numbers agree to
rounding (bit for bit where libm gives the same exp, sin, cos, atan2 as Python's math).

Quaternions are 4-tuples (w, x, y, z), vectors 3-tuples, as in the reference. The constant
parameters are one float64 array ``par`` (layout below) that ``CoupledQuaternionDmp.set_model``
builds: gains, goal filter, the model's start and the kernels with their weights.
"""

from __future__ import annotations

import math

from fmu_sources.compiled.dmp import kernel_sum
from fmu_sources.compiled.jit import jit
from fmu_sources.compiled.quaternion import conjugate, exp, log, multiply, normalise, rotation_vector

# ---- layout of ``par`` --------------------------------------------------------------------------
K, D, K_C = 0, 1, 2  # gains; k_c = k (coupled) or 0
FILTER, ALPHA_G, SPAN = 3, 4, 5  # goal filter on (1.0 / 0.0), its rate, span weights on
START = 6  # the model's start q_0 (4)
N, SAFE_LO, SAFE_HI = 10, 11, 12  # number of kernels n, the span without rescaling
HEAD = 13  # then the kernels (5 n: fmu_sources.dmp.kernels.kernel_table) and the weights (n x 4)


def par_length(n: int) -> int:
    """Length of ``par`` for n kernels."""
    return HEAD + 9 * n


@jit
def forcing(par, x, u, goal):
    """f(x) = u phi(x), times 2 log(goal * q_0^-1) per axis with span weights.
    Reference: ``ReadableCoupledQuaternionDmp._forcing``."""
    n = int(par[N])
    far = x < par[SAFE_LO] or x > par[SAFE_HI]
    fx, fy, fz = kernel_sum(par, HEAD, n, x, u, HEAD + 5 * n, far)
    if par[SPAN] == 0.0:
        return (fx, fy, fz)
    start = (par[START], par[START + 1], par[START + 2], par[START + 3])
    rx, ry, rz = rotation_vector(goal, start)
    return (fx * rx, fy * ry, fz * rz)


@jit
def rhs(par, q, eta, f, q_m, k_c, goal):
    """F = k 2 log(g_o q^-1) - d eta + f - k_c 2 log(q_m q^-1). Reference: ``ReadableCoupledQuaternionDmp._rhs``."""
    k, d = par[K], par[D]
    gx, gy, gz = rotation_vector(goal, q)
    if k_c != 0.0:
        ex, ey, ez = rotation_vector(q_m, q)
    else:
        ex = ey = ez = 0.0
    return (
        k * gx - d * eta[0] + f[0] - k_c * ex,
        k * gy - d * eta[1] + f[1] - k_c * ey,
        k * gz - d * eta[2] + f[2] - k_c * ez,
    )


@jit
def advance(par, q, eta, f0, g0, q_m, k_c, delta, f1, g1):
    """One velocity-Verlet step on the sphere, the second half implicit in -d eta: F with the goal
    and forcing at the step's start (g0, f0), then at its end (g1, f1).
    Reference: ``ReadableCoupledQuaternionDmp._advance``."""
    h = 0.5 * delta
    fx, fy, fz = rhs(par, q, eta, f0, q_m, k_c, g0)
    eta_h = (eta[0] + h * fx, eta[1] + h * fy, eta[2] + h * fz)
    q1 = normalise(multiply(exp((h * eta_h[0], h * eta_h[1], h * eta_h[2])), q))
    fx, fy, fz = rhs(par, q1, (0.0, 0.0, 0.0), f1, q_m, k_c, g1)  # F without its -d eta term
    inv = 1.0 / (1.0 + h * par[D])
    return q1, ((eta_h[0] + h * fx) * inv, (eta_h[1] + h * fy) * inv, (eta_h[2] + h * fz) * inv)


@jit
def filtered_goal(par, goal, target, delta):
    """g_f at the step's end: the goal filter's exact step over delta, or the goal.
    Reference: ``ReadableCoupledQuaternionDmp._filtered_goal``."""
    if par[FILTER] == 0.0 or goal == target:
        return goal
    fraction = 1.0 - math.exp(-par[ALPHA_G] * delta)
    lx, ly, lz = log(multiply(target, conjugate(goal)))
    return normalise(multiply(exp((fraction * lx, fraction * ly, fraction * lz)), goal))


@jit
def step(par, q_d, eta_d, q_r, eta, f, goal, target, q_m, delta, x_end, u_end):
    """Both DMPs (and the goal filter) over delta = dt / tau_a with q_m held; x_end, u_end: phase
    and gating at the end. Returns (q_d, eta_d, q_r, eta, f, goal) after the step.
    Reference: ``ReadableCoupledQuaternionDmp.step``."""
    g1 = filtered_goal(par, goal, target, delta)
    f1 = forcing(par, x_end, u_end, g1)
    q_d1, eta_d1 = advance(par, q_d, eta_d, f, goal, q_m, 0.0, delta, f1, g1)
    k_c = par[K_C]
    if k_c != 0.0:
        q_r1, eta1 = advance(par, q_r, eta, f, goal, q_m, k_c, delta, f1, g1)
    else:  # conventional: the virtual DMP is the desired one
        q_r1, eta1 = q_d1, eta_d1
    return q_d1, eta_d1, q_r1, eta1, f1, g1


@jit
def rates(par, q_r, eta, eta_d, f, q_m, goal, tau_a):
    """(omega_r, omega_d, omega_r_dot) = (eta / tau_a, eta_d / tau_a, F / tau_a^2).
    Reference: ``ReadableCoupledQuaternionDmp.rates``."""
    inv = 1.0 / tau_a
    omega_r = (eta[0] * inv, eta[1] * inv, eta[2] * inv)
    omega_d = (eta_d[0] * inv, eta_d[1] * inv, eta_d[2] * inv)
    fx, fy, fz = rhs(par, q_r, eta, f, q_m, par[K_C], goal)
    inv2 = inv * inv
    return omega_r, omega_d, (fx * inv2, fy * inv2, fz * inv2)
