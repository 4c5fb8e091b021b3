"""Compiled impedance laws and the controller's per-cycle outputs, on one packed buffer per law.

Twins of the readable (numpy) twins in ``fmu_sources.cores.impedance`` (``ReadableJacobianTransposePd``,
``ReadableInverseDynamicsImpedance``: the equations are in their docstrings), operation for
operation where the reference's order is plain Python, with loops where it calls BLAS (small
matrix products) and a Cholesky factorisation where it calls LAPACK ``dposv``. Pinocchio's
quantities (J, p, R, g or h, M^-1, Jdot_p qd) are computed before, in Python, and passed in.

A law's buffer (float64, :func:`buffer_size`) holds, at the offsets below: its gains, the held
orientation R0 and w_r, the outputs (twist J qd, commanded acceleration a, torque tau) and the
scratch space of the kernels; the Python classes keep views of it.
"""

from __future__ import annotations

import math

import numpy as np

from fmu_sources.compiled.jit import jit
from fmu_sources.compiled.quaternion import from_elements, from_matrix, rotation_vector
from fmu_sources.compiled.rotation import log3

# ---- the buffer of a law -------------------------------------------------------------------------
STIFFNESS = 0  # 3: K_p (jacobian transpose) or K_d (inverse dynamics), diagonal
DAMPING = 3  # 3: D or D_d, diagonal
LAMBDA_INV = 6  # 9: Lambda_d^-1, row-major (inverse dynamics)
K_O = 15  # orientation stiffness
D_O = 16  # orientation damping
D_NULL = 17  # null-space joint damping
ORIENTATION = 18  # 1.0: the law has an orientation task (a revolute joint)
NULL = 19  # 1.0: null-space damping (JT: redundant arm and D_null > 0) or a secondary task (ID: nv > 3)
HELD = 20  # 1.0 once R0 is set
R0 = 21  # 9: the held (or tracked) orientation, row-major
W_R = 30  # 3: the reference angular velocity
TWIST = 33  # 6: v, w = J qd
ACCEL = 39  # 3: a, the commanded operational acceleration (inverse dynamics)
WRENCH = 42  # 6: scratch, the task wrench / right-hand side
SOLUTION = 48  # 6: scratch, the solution of the SPD system
MATRIX = 54  # 36: scratch, the SPD matrix and its Cholesky factor
TAU = 90  # nv: the joint torque; then nv (tau_0) and 3 nv (J_p M^-1) of scratch


def buffer_size(nv: int) -> int:
    """Length of the buffer of a law on ``nv`` joints."""
    return TAU + 5 * nv


# ---- modes of the controller's cycle -------------------------------------------------------------
#: orientation = "dmp": R0, w_r set by the caller (track_orientation); q_r, e_o written by the caller
TRACK = 0
#: orientation = "hold": R0 kept; q_r = R0 and e_o = 2 log(q q_r^-1) written
HOLD = 1
#: orientation = "hold" before the start latch: R0 = R (w_r = 0) first, then as HOLD
HOLD_HERE = 2


@jit
def _hold_here(R: np.ndarray, buf: np.ndarray) -> None:
    """R0 = R, w_r = 0 (``hold_orientation(R)``)."""
    for i in range(3):
        for j in range(3):
            buf[R0 + 3 * i + j] = R[i, j]
        buf[W_R + i] = 0.0
    buf[HELD] = 1.0


@jit
def _twist(J: np.ndarray, qd: np.ndarray, buf: np.ndarray) -> None:
    """(v, w) = J qd into buf[TWIST:TWIST + 6]."""
    nv = qd.shape[0]
    for i in range(6):
        s = 0.0
        for j in range(nv):
            s += J[i, j] * qd[j]
        buf[TWIST + i] = s


@jit
def orientation_moment(R: np.ndarray, buf: np.ndarray) -> tuple[float, float, float]:
    """m_o = -K_o log3(R R0^T) - D_o (w - w_r), R0 latched = R when none is held.

    Twin of ``_ReadableLaw._orientation_moment`` (= K_o log3(R0 R^T) - D_o (w - w_r)); the
    twist must be in the buffer already.
    """
    if buf[HELD] == 0.0:
        _hold_here(R, buf)
    r = (
        R[0, 0] * buf[R0 + 0] + R[0, 1] * buf[R0 + 1] + R[0, 2] * buf[R0 + 2],
        R[0, 0] * buf[R0 + 3] + R[0, 1] * buf[R0 + 4] + R[0, 2] * buf[R0 + 5],
        R[0, 0] * buf[R0 + 6] + R[0, 1] * buf[R0 + 7] + R[0, 2] * buf[R0 + 8],
        R[1, 0] * buf[R0 + 0] + R[1, 1] * buf[R0 + 1] + R[1, 2] * buf[R0 + 2],
        R[1, 0] * buf[R0 + 3] + R[1, 1] * buf[R0 + 4] + R[1, 2] * buf[R0 + 5],
        R[1, 0] * buf[R0 + 6] + R[1, 1] * buf[R0 + 7] + R[1, 2] * buf[R0 + 8],
        R[2, 0] * buf[R0 + 0] + R[2, 1] * buf[R0 + 1] + R[2, 2] * buf[R0 + 2],
        R[2, 0] * buf[R0 + 3] + R[2, 1] * buf[R0 + 4] + R[2, 2] * buf[R0 + 5],
        R[2, 0] * buf[R0 + 6] + R[2, 1] * buf[R0 + 7] + R[2, 2] * buf[R0 + 8],
    )
    dx, dy, dz = log3(r)
    k, d = buf[K_O], buf[D_O]
    return (
        -k * dx - d * (buf[TWIST + 3] - buf[W_R + 0]),
        -k * dy - d * (buf[TWIST + 4] - buf[W_R + 1]),
        -k * dz - d * (buf[TWIST + 5] - buf[W_R + 2]),
    )


@jit
def spd_solve(buf: np.ndarray, n: int, rhs: int) -> int:
    """x = A^-1 b for the symmetric positive definite n x n A (n <= 6) by Cholesky, A = L L^T.

    A is buf[MATRIX:] (row-major, n x n), of which only the upper triangle is read (as ``dposv``
    does by default); its strict lower triangle is overwritten by L, its diagonal by 1 / L_jj (LAPACK
    scales by the reciprocal too). b is buf[rhs:rhs + n], x goes to buf[SOLUTION:]. Returns 0, or
    j + 1 when the leading minor of order j + 1 is not positive definite (LAPACK's ``info``);
    replaces the reference's ``dposv``.
    """
    for j in range(n):
        s = buf[MATRIX + n * j + j]
        for k in range(j):
            s -= buf[MATRIX + n * j + k] * buf[MATRIX + n * j + k]
        if not s > 0.0:
            return j + 1
        inv = 1.0 / math.sqrt(s)
        buf[MATRIX + n * j + j] = inv
        for i in range(j + 1, n):
            s = buf[MATRIX + n * j + i]  # A[i, j] = A[j, i], from the upper triangle
            for k in range(j):
                s -= buf[MATRIX + n * i + k] * buf[MATRIX + n * j + k]
            buf[MATRIX + n * i + j] = s * inv
    for i in range(n):  # L z = b
        s = buf[rhs + i]
        for k in range(i):
            s -= buf[MATRIX + n * i + k] * buf[SOLUTION + k]
        buf[SOLUTION + i] = s * buf[MATRIX + n * i + i]
    for i in range(n - 1, -1, -1):  # L^T x = z
        s = buf[SOLUTION + i]
        for k in range(i + 1, n):
            s -= buf[MATRIX + n * k + i] * buf[SOLUTION + k]
        buf[SOLUTION + i] = s * buf[MATRIX + n * i + i]
    return 0


@jit
def jacobian_transpose_torque(
    J: np.ndarray,
    R: np.ndarray,
    p: np.ndarray,
    qd: np.ndarray,
    g: np.ndarray,
    y: np.ndarray,
    y_dot: np.ndarray,
    buf: np.ndarray,
) -> int:
    """tau = J_p^T (-K_p (p - y) - D (v - y_dot)) + J_w^T m_o + (I - J^T J^T+)(-D_null qd) + g into buf[TAU:].

    Twin of ``ReadableJacobianTransposePd.torque`` (paper Sec. V), the null-space term as
    J^T (D_null (J J^T)^-1 J qd) - D_null qd. Writes the twist first. Returns 0, or the Cholesky
    ``info`` when J J^T is not positive definite.
    """
    nv = qd.shape[0]
    _twist(J, qd, buf)
    for i in range(3):
        buf[WRENCH + i] = -buf[STIFFNESS + i] * (p[i] - y[i]) - buf[DAMPING + i] * (buf[TWIST + i] - y_dot[i])
    dims = 3
    if buf[ORIENTATION] != 0.0:
        dims = 6
        buf[WRENCH + 3], buf[WRENCH + 4], buf[WRENCH + 5] = orientation_moment(R, buf)
    dn = buf[D_NULL]
    null = buf[NULL] != 0.0
    if null:  # (I - J^T (J J^T)^-1 J)(-D_n qd) = J^T (D_n (J J^T)^-1 J qd) - D_n qd: one J^T product
        for i in range(dims):
            for k in range(i, dims):  # the upper triangle of J J^T: what spd_solve reads
                s = 0.0
                for j in range(nv):
                    s += J[i, j] * J[k, j]
                buf[MATRIX + dims * i + k] = s
        info = spd_solve(buf, dims, TWIST)
        if info != 0:
            return info
        for i in range(dims):
            buf[WRENCH + i] += dn * buf[SOLUTION + i]
    for j in range(nv):
        s = 0.0
        for i in range(dims):
            s += buf[WRENCH + i] * J[i, j]
        buf[TAU + j] = s + (g[j] - qd[j] * dn if null else g[j])
    return 0


@jit
def inverse_dynamics_torque(
    J: np.ndarray,
    R: np.ndarray,
    p: np.ndarray,
    qd: np.ndarray,
    h: np.ndarray,
    m_inv: np.ndarray,
    bias: np.ndarray,
    y: np.ndarray,
    y_dot: np.ndarray,
    y_ddot: np.ndarray,
    buf: np.ndarray,
) -> int:
    """tau = J_p^T Lambda_p (a - Jdot_p qd - J_p M^-1 tau_0) + tau_0 + h into buf[TAU:], a into buf[ACCEL:].

    Twin of ``ReadableInverseDynamicsImpedance.torque`` (paper eq. 10 by operational-space
    control): a = y_ddot - Lambda_d^-1 (D_d (v - y_dot) + K_d (p - y)), Lambda_p^-1 = J_p M^-1 J_p^T,
    tau_0 = J_w^T m_o - D_null qd with more than 3 joints (else 0); ``h`` = C qd + g, ``bias`` =
    Jdot_p qd. Writes the twist first. Returns 0, or the Cholesky ``info`` when J_p M^-1 J_p^T is
    not positive definite.
    """
    nv = qd.shape[0]
    _twist(J, qd, buf)
    f0 = buf[DAMPING + 0] * (buf[TWIST + 0] - y_dot[0]) + buf[STIFFNESS + 0] * (p[0] - y[0])
    f1 = buf[DAMPING + 1] * (buf[TWIST + 1] - y_dot[1]) + buf[STIFFNESS + 1] * (p[1] - y[1])
    f2 = buf[DAMPING + 2] * (buf[TWIST + 2] - y_dot[2]) + buf[STIFFNESS + 2] * (p[2] - y[2])
    for i in range(3):
        li = LAMBDA_INV + 3 * i
        a = y_ddot[i] - (buf[li] * f0 + buf[li + 1] * f1 + buf[li + 2] * f2)
        buf[ACCEL + i] = a
        buf[WRENCH + i] = a - bias[i]
    jm = TAU + 2 * nv  # J_p M^-1, 3 x nv row-major
    for i in range(3):
        for j in range(nv):
            s = 0.0
            for k in range(nv):
                s += J[i, k] * m_inv[k, j]
            buf[jm + nv * i + j] = s
    secondary = buf[NULL] != 0.0
    tau0 = TAU + nv
    if secondary:
        dn = buf[D_NULL]
        for j in range(nv):
            buf[tau0 + j] = qd[j] * -dn
        if buf[ORIENTATION] != 0.0:
            m0, m1, m2 = orientation_moment(R, buf)
            for j in range(nv):
                buf[tau0 + j] += m0 * J[3, j] + m1 * J[4, j] + m2 * J[5, j]
        for i in range(3):
            s = 0.0
            for j in range(nv):
                s += buf[jm + nv * i + j] * buf[tau0 + j]
            buf[WRENCH + i] -= s
    for i in range(3):
        for k in range(i, 3):  # the upper triangle of J_p M^-1 J_p^T: what spd_solve reads
            s = 0.0
            for j in range(nv):
                s += buf[jm + nv * i + j] * J[k, j]
            buf[MATRIX + 3 * i + k] = s
    info = spd_solve(buf, 3, WRENCH)
    if info != 0:
        return info
    x0, x1, x2 = buf[SOLUTION], buf[SOLUTION + 1], buf[SOLUTION + 2]
    for j in range(nv):
        s = x0 * J[0, j] + x1 * J[1, j] + x2 * J[2, j]
        buf[TAU + j] = s + (h[j] + buf[tau0 + j] if secondary else h[j])
    return 0


# ---- the controller's cycle: the law, then every output ------------------------------------------
@jit
def _write_outputs(
    R: np.ndarray,
    p: np.ndarray,
    y: np.ndarray,
    y_d: np.ndarray,
    e: np.ndarray,
    phase: float,
    tau_a: float,
    mode: int,
    n: int,
    buf: np.ndarray,
    out: np.ndarray,
) -> None:
    """out[:n + 24] = [tau (n), p, v, y, y_d, e, s, tau_a, q_r (4), e_o (3)] (q_r, e_o unless ``mode`` is TRACK).

    Twin of the list ``ControllerCore.outputs`` assembled before, with q_r = from_matrix(R0) and
    e_o = rotation_vector(from_matrix(R), q_r) of ``fmu_sources.dmp.quaternion``.
    """
    for j in range(n):
        out[j] = buf[TAU + j]
    for i in range(3):
        out[n + i] = p[i]
        out[n + 3 + i] = buf[TWIST + i]
        out[n + 6 + i] = y[i]
        out[n + 9 + i] = y_d[i]
        out[n + 12 + i] = e[i]
    out[n + 15] = phase
    out[n + 16] = tau_a
    if mode == TRACK:
        return
    held = buf[R0 : R0 + 9]
    q_r = from_elements((held[0], held[1], held[2], held[3], held[4], held[5], held[6], held[7], held[8]))
    out[n + 17], out[n + 18], out[n + 19], out[n + 20] = q_r
    out[n + 21], out[n + 22], out[n + 23] = rotation_vector(from_matrix(R), q_r)


@jit
def jacobian_transpose_cycle(
    J: np.ndarray,
    R: np.ndarray,
    p: np.ndarray,
    qd: np.ndarray,
    g: np.ndarray,
    y: np.ndarray,
    y_dot: np.ndarray,
    y_d: np.ndarray,
    e: np.ndarray,
    phase: float,
    tau_a: float,
    mode: int,
    buf: np.ndarray,
    out: np.ndarray,
) -> int:
    """The controller's outputs under the Jacobian-transpose law (:func:`jacobian_transpose_torque`).

    ``mode``: TRACK, HOLD or HOLD_HERE (module constants). Returns the torque kernel's ``info``.
    """
    if mode == HOLD_HERE:
        _hold_here(R, buf)
    info = jacobian_transpose_torque(J, R, p, qd, g, y, y_dot, buf)
    if info == 0:
        _write_outputs(R, p, y, y_d, e, phase, tau_a, mode, qd.shape[0], buf, out)
    return info


@jit
def inverse_dynamics_cycle(
    J: np.ndarray,
    R: np.ndarray,
    p: np.ndarray,
    qd: np.ndarray,
    h: np.ndarray,
    m_inv: np.ndarray,
    bias: np.ndarray,
    y: np.ndarray,
    y_dot: np.ndarray,
    y_ddot: np.ndarray,
    y_d: np.ndarray,
    e: np.ndarray,
    phase: float,
    tau_a: float,
    mode: int,
    buf: np.ndarray,
    out: np.ndarray,
) -> int:
    """The controller's outputs under the inverse-dynamics law (:func:`inverse_dynamics_torque`).

    ``mode``: TRACK, HOLD or HOLD_HERE (module constants). Returns the torque kernel's ``info``.
    """
    if mode == HOLD_HERE:
        _hold_here(R, buf)
    info = inverse_dynamics_torque(J, R, p, qd, h, m_inv, bias, y, y_dot, y_ddot, buf)
    if info == 0:
        _write_outputs(R, p, y, y_d, e, phase, tau_a, mode, qd.shape[0], buf, out)
    return info
