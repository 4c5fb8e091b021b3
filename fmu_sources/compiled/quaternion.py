"""Compiled unit-quaternion helpers shared by the pose DMP and the controller (tuples of floats).

Quaternions are 4-tuples (w, x, y, z), vectors 3-tuples. The reference is the module functions of
``fmu_sources.dmp.quaternion`` (their docstrings give the formulas): the same operations in the same
order, so the numbers agree bit for bit where libm gives the same sin, cos, atan2 as Python's math.
"""

from __future__ import annotations

import math

from fmu_sources.compiled.jit import jit


@jit
def multiply(a, b):
    """Hamilton product a * b. Reference: ``quaternion.multiply``."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


@jit
def conjugate(q):
    """q^-1 of a unit quaternion. Reference: ``quaternion.conjugate``."""
    return (q[0], -q[1], -q[2], -q[3])


@jit
def log(q):
    """atan2(|v|, w) v / |v| on the hemisphere w >= 0. Reference: ``quaternion.log``."""
    w, x, y, z = q
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    n = math.sqrt(x * x + y * y + z * z)
    scale = math.atan2(n, w) / n if n > 1e-300 else 1.0
    return (scale * x, scale * y, scale * z)


@jit
def exp(r):
    """(cos |r|, sin |r| r / |r|). Reference: ``quaternion.exp``."""
    rx, ry, rz = r
    n = math.sqrt(rx * rx + ry * ry + rz * rz)
    s = math.sin(n) / n if n > 1e-8 else 1.0 - n * n / 6.0
    return (math.cos(n), s * rx, s * ry, s * rz)


@jit
def rotation_vector(a, b):
    """2 log(a * b^-1). Reference: ``quaternion.rotation_vector``."""
    lx, ly, lz = log(multiply(a, conjugate(b)))
    return (2.0 * lx, 2.0 * ly, 2.0 * lz)


@jit
def normalise(q):
    """q / |q|. Reference: ``quaternion.normalise``."""
    w, x, y, z = q
    inv = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    return (w * inv, x * inv, y * inv, z * inv)


@jit
def from_elements(m):
    """The unit quaternion (w >= 0) of a rotation matrix given as 9 floats, row-major (Shepperd 1978).
    Reference: ``quaternion.from_matrix_readable``."""
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = m
    trace = m00 + m11 + m22
    if trace >= max(m00, m11, m22):
        s = 2.0 * math.sqrt(1.0 + trace)
        q = (0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s)
    elif m00 >= m11 and m00 >= m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        q = ((m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s)
    elif m11 >= m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        q = ((m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        q = ((m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s)
    q = normalise(q)
    return q if q[0] >= 0.0 else (-q[0], -q[1], -q[2], -q[3])


@jit
def from_matrix(R):
    """:func:`from_elements` of a 3 x 3 array. Reference: ``quaternion.from_matrix_readable``."""
    return from_elements((R[0, 0], R[0, 1], R[0, 2], R[1, 0], R[1, 1], R[1, 2], R[2, 0], R[2, 1], R[2, 2]))


@jit
def to_matrix(q, out):
    """The rotation matrix of a unit quaternion into ``out`` (3 x 3). Reference: ``quaternion.to_matrix``."""
    w, x, y, z = q
    out[0, 0] = 1 - 2 * (y * y + z * z)
    out[0, 1] = 2 * (x * y - w * z)
    out[0, 2] = 2 * (x * z + w * y)
    out[1, 0] = 2 * (x * y + w * z)
    out[1, 1] = 1 - 2 * (x * x + z * z)
    out[1, 2] = 2 * (y * z - w * x)
    out[2, 0] = 2 * (x * z - w * y)
    out[2, 1] = 2 * (y * z + w * x)
    out[2, 2] = 1 - 2 * (x * x + y * y)
