"""Compiled rotation helpers: the log of a rotation matrix and the unit quaternion of one.

* :func:`log3` — the rotation vector of a rotation matrix, Pinocchio's ``log3`` (its generic
  ``log3_impl``, the same operations in the same order: the matrix renormalised, the angle by
  ``acos`` with an expansion within eps^(1/3) of 0, the axis from the largest diagonal entry
  within eps^(1/3) of pi); reference: ``pinocchio.log3``, which it equals bit for bit here.
* :func:`quaternion_from_matrix`, :func:`rotation_vector` — twins of
  ``fmu_sources.dmp.quaternion.from_matrix`` (Shepperd 1978) and ``rotation_vector``
  (2 log(a * b^-1)), operation for operation, so the results are bit-equal.

The inner functions take matrices as 9 floats row-major and return tuples (free inside compiled
code); the ``*_into`` functions write into an output array and are the ones to call from Python.
"""

from __future__ import annotations

import math

import numpy as np

from fmu_sources.compiled.jit import jit

_EPS = float(np.finfo(np.float64).eps)
#: Pinocchio's TaylorSeriesExpansion<double>::precision<2>(): eps^(1/3)
_PREC = _EPS ** (1.0 / 3.0)


@jit
def _theta_axis(i0: int, val: float, r: tuple) -> tuple[float, float, float, float]:
    """(angle, unit axis) near pi from the diagonal entry i0 (Pinocchio's internal::compute_theta_axis).

    ``r`` is the renormalised matrix, 9 floats row-major.
    """
    i1 = (i0 + 1) % 3
    i2 = (i0 + 2) % 3
    sign = 1.0 if r[3 * i2 + i1] >= r[3 * i1 + i2] else -1.0
    s = math.sqrt(val + _EPS + _EPS * _EPS) * sign
    a0 = s / 2.0
    a1 = 1.0 / (2.0 * s) * (r[3 * i1 + i0] + r[3 * i0 + i1])
    a2 = 1.0 / (2.0 * s) * (r[3 * i2 + i0] + r[3 * i0 + i2])
    w = 1.0 / (2.0 * s) * (r[3 * i2 + i1] - r[3 * i1 + i2])
    if i0 == 0:
        x, y, z = a0, a1, a2
    elif i0 == 1:
        x, y, z = a2, a0, a1
    else:
        x, y, z = a1, a2, a0
    norm = math.sqrt(x * x + y * y + z * z)
    angle = 2.0 * math.atan2(norm, w)
    return angle, x / norm, y / norm, z / norm


@jit
def log3(m: tuple) -> tuple[float, float, float]:
    """The rotation vector theta * axis of a rotation matrix, 9 floats row-major (reference: ``pinocchio.log3``).

    The matrix is first renormalised (columns 0 and 1 normalised, then c2 = c0 x c1, c0 = c1 x c2);
    with t its trace and cos = (t - 1) / 2 (p = eps^(1/3)): for cos < -1 + p, theta times the axis
    from the largest of 2 R_ii - t + 1; otherwise theta / sin(theta) times the axial vector of
    (R - R^T) / 2 (the series 1 + n^2/6 + 3 n^4/40 of it below theta = p), theta = acos(cos), or
    sqrt(2 (1 - cos) + eps^2) above t = 3 - p.
    """
    n0 = math.sqrt(m[0] * m[0] + m[3] * m[3] + m[6] * m[6])
    n1 = math.sqrt(m[1] * m[1] + m[4] * m[4] + m[7] * m[7])
    b0, b1, b2 = m[1] / n1, m[4] / n1, m[7] / n1
    a0, a1, a2 = m[0] / n0, m[3] / n0, m[6] / n0
    c0, c1, c2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
    a0, a1, a2 = b1 * c2 - b2 * c1, b2 * c0 - b0 * c2, b0 * c1 - b1 * c0
    r = (a0, b0, c0, a1, b1, c1, a2, b2, c2)
    tr = (b1 + c2) + a0  # the order in which Pinocchio's build sums the trace: bit-equal to pin.log3
    cos_value = (tr - 1.0) / 2.0
    if not cos_value >= -1.0 + _PREC:  # near pi: the axis from the largest diagonal entry
        v0 = 2.0 * a0 - tr + 1.0
        v1 = 2.0 * b1 - tr + 1.0
        v2 = 2.0 * c2 - tr + 1.0
        if v0 >= v1:
            i0, val = (0, v0) if v0 >= v2 else (2, v2)
        else:
            i0, val = (1, v1) if v1 >= v2 else (2, v2)
        theta, x, y, z = _theta_axis(i0, val, r)
        return theta * x, theta * y, theta * z
    # here t >= -1 + 2p, so Pinocchio's theta = pi - sqrt(2 (1 - cos) + eps^2) for t < -1 + p is never the result
    if tr <= 3.0 - _PREC:
        theta = math.acos(cos_value)
    else:
        theta = math.sqrt(2.0 * (1.0 - cos_value) + _EPS * _EPS)
    x = 0.5 * (b2 - c1)
    y = 0.5 * (c0 - a2)
    z = 0.5 * (a1 - b0)
    if theta >= _PREC:
        t = theta / math.sin(theta)
    else:
        n2 = x * x + y * y + z * z
        t = 1.0 + n2 / 6.0 + n2 * n2 * 3.0 / 40.0
    return t * x, t * y, t * z


@jit
def log3_into(R: np.ndarray, out: np.ndarray) -> None:
    """out[:3] = :func:`log3` of the 3 x 3 array R (reference: ``pinocchio.log3``)."""
    out[0], out[1], out[2] = log3((R[0, 0], R[0, 1], R[0, 2], R[1, 0], R[1, 1], R[1, 2], R[2, 0], R[2, 1], R[2, 2]))
