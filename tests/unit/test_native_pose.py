"""The C rotations, quaternion DMP and orientation reference (fmu_sources/native: rotation, pose_dmp,
orientation_reference) against their numpy specification.

Each C file is compiled with the FMU build's flags (tests/native_lib.py) and compared with the numpy
reference on seeded random inputs to 1e-12 relative (the error divided by max(|reference|, scale)):

* the quaternion algebra of fmu_sources.dmp.quaternion (multiply, conjugate, log, exp,
  rotation_vector, normalise, unit_quaternion, from_matrix's four Shepperd pivots, to_matrix,
  goal_filter_step), bit for bit;
* log3 against pinocchio.log3 and bit for bit against the numba log3, near 0 and near pi included;
* orientation_demonstration, minimum_jerk_slerp and learn_orientation (Ude et al. 2014's f_target,
  least squares; a rank-deficient demonstration too);
* the coupled quaternion DMP (the module docstring of fmu_sources.dmp.quaternion: the DMP with the
  -k_c e_o coupling of eq. (9) on the orientation, the kernel sum of eq. (4), the goal filter, span
  weights) against ReadableCoupledQuaternionDmp call by call;
* whole rollouts of the orientation reference (one phase stop on max(|e|, w_o |e_o|), eq. (8))
  against fmu_sources.cores.orientation_reference.OrientationReference, driven as ControllerCore drives it.

Every refusal must carry the Python's message.
"""

from __future__ import annotations

import ctypes
import dataclasses
import math
import tempfile
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from scipy.linalg.lapack import dgejsv

from fmu_sources.compiled import rotation
from fmu_sources.cores.orientation_reference import OrientationReference
from fmu_sources.dmp import quaternion as quat
from fmu_sources.dmp.canonical import make_canonical
from fmu_sources.dmp.demonstration import Demonstration, from_csv, to_csv
from fmu_sources.dmp.kernels import kernel_widths
from tests.native_lib import NATIVE, compile_library, pointer

TOL = 1e-12
MAXK = 1000
WEIGHT_SCALE = 500.0  # the size learning gives for a turn of about a radian (k = 1600)
SOURCES = ["kernels.c", "canonical.c", "demonstration.c", "rotation.c", "pose_dmp.c", "orientation_reference.c"]
CLOCKS = {"exponential": 0, "linear": 1}
D = ctypes.c_double
DP = ctypes.POINTER(ctypes.c_double)


# ---- the C structs, as ctypes mirrors ------------------------------------------------------------------
class Kernels(ctypes.Structure):
    _fields_ = [
        ("n", ctypes.c_int),
        ("centers", D * MAXK),
        ("widths", D * MAXK),
        ("coef", (D * MAXK) * 3),
        ("safe_lo", D),
        ("safe_hi", D),
    ]


class Canonical(ctypes.Structure):
    _fields_ = [("clock", ctypes.c_int), ("alpha_s", D), ("gating_decay", D)]


class QuatDemo(ctypes.Structure):
    _fields_ = [("count", ctypes.c_int), ("t", DP), ("q", DP), ("omega", DP), ("omega_dot", DP)]


class QuatDmpModel(ctypes.Structure):
    _fields_ = [
        ("canonical_clock", ctypes.c_int),
        ("tau", D),
        ("k", D),
        ("d", D),
        ("alpha_s", D),
        ("start", D * 4),
        ("goal", D * 4),
        ("n_kernels", ctypes.c_int),
        ("centers", D * MAXK),
        ("widths", D * MAXK),
        ("weights", D * (3 * MAXK)),
    ]


class QuatDmp(ctypes.Structure):
    _fields_ = [
        ("kernels", Kernels),
        ("canonical", Canonical),
        ("k", D),
        ("d", D),
        ("k_c", D),
        ("filter", ctypes.c_int),
        ("alpha_g", D),
        ("span", ctypes.c_int),
        ("span_weights", D * (3 * MAXK)),
    ]


class QuatDmpState(ctypes.Structure):
    _fields_ = [
        ("q_d", D * 4),
        ("eta_d", D * 3),
        ("q_r", D * 4),
        ("eta", D * 3),
        ("f", D * 3),
        ("goal", D * 4),
        ("goal_target", D * 4),
        ("q_m", D * 4),
        ("e_o", D * 3),
        ("error_norm", D),
        ("omega_r", D * 3),
        ("omega_r_dot", D * 3),
        ("omega_d", D * 3),
        ("start", D * 4),
        ("weights", D * (3 * MAXK)),
    ]


class OrientationParams(ctypes.Structure):
    _fields_ = [
        ("g_o", D * 4),
        ("error_scale", D),
        ("coupling", ctypes.c_int),
        ("tau", D),
        ("k", D),
        ("d", D),
        ("alpha_s", D),
        ("canonical_clock", ctypes.c_int),
        ("n_kernels", ctypes.c_int),
        ("goal_input", ctypes.c_int),
        ("alpha_g", D),
    ]


class Orientation(ctypes.Structure):
    _fields_ = [
        ("dmp", QuatDmp),
        ("error_scale", D),
        ("synthetic", ctypes.c_int),
        ("tau", D),
        ("k", D),
        ("d", D),
        ("alpha_s", D),
        ("canonical_clock", ctypes.c_int),
        ("n_kernels", ctypes.c_int),
        ("model", QuatDmpModel),
        ("work", DP),
    ]


class OrientationState(ctypes.Structure):
    _fields_ = [("dmp", QuatDmpState), ("start", D * 4), ("g_o", D * 4), ("learned_for", D * 4)]


STRUCTS = {
    "QuatDemo": QuatDemo,
    "QuatDmpModel": QuatDmpModel,
    "QuatDmp": QuatDmp,
    "QuatDmpState": QuatDmpState,
    "OrientationReferenceParams": OrientationParams,
    "OrientationReference": Orientation,
    "OrientationReferenceState": OrientationState,
}
#: the last field of each struct, whose offset checks the mirror's layout
LAST_FIELDS = {name: struct._fields_[-1][0] for name, struct in STRUCTS.items()}


def _layout_source() -> Path:
    """A C file giving sizeof and the offset of the last field of each struct (written for the test only)."""
    lines = ["#include <stddef.h>", '#include "orientation_reference.h"']
    for name, field in LAST_FIELDS.items():
        lines.append(f"size_t size_{name}(void) {{ return sizeof({name}); }}")
        lines.append(f"size_t offset_{name}(void) {{ return offsetof({name}, {field}); }}")
    path = Path(tempfile.gettempdir()) / "dmpcosim_native_pose_layout.c"
    path.write_text("\n".join(lines) + "\n")
    return path


LIB = compile_library([NATIVE / s for s in SOURCES] + [_layout_source()])
S, V, INT, P, SIZE = ctypes.c_char_p, None, ctypes.c_int, ctypes.c_void_p, ctypes.c_size_t
_SIGNATURES = {
    "quat_multiply": (V, [DP, DP, DP]),
    "quat_conjugate": (V, [DP, DP]),
    "quat_log": (V, [DP, DP]),
    "quat_exp": (V, [DP, DP]),
    "quat_rotation_vector": (V, [DP, DP, DP]),
    "quat_normalise": (V, [DP, DP]),
    "quat_unit": (INT, [S, DP, DP, S, SIZE]),
    "quat_from_matrix": (V, [DP, DP]),
    "quat_to_matrix": (V, [DP, DP]),
    "quat_goal_filter_step": (INT, [DP, DP, D, D, DP, S, SIZE]),
    "rot_log3": (V, [DP, DP]),
    "quat_orientation_demonstration": (INT, [INT, DP, DP, P, S, SIZE]),
    "quat_minimum_jerk_slerp": (INT, [DP, DP, D, INT, P, S, SIZE]),
    "quat_dmp_model_check": (INT, [P, S, SIZE]),
    "quat_learn_work_size": (SIZE, [INT]),
    "quat_learn_orientation": (INT, [P, INT, INT, D, D, D, DP, DP, DP, P, S, SIZE]),
    "quat_learn_slerp": (INT, [DP, DP, D, INT, INT, INT, D, D, D, DP, DP, P, S, SIZE]),
    "quat_dmp_init": (INT, [P, P, P, INT, DP, DP, S, SIZE]),
    "quat_dmp_set_model": (V, [P, P, DP, DP, DP]),
    "quat_dmp_reset": (INT, [P, P, DP, S, SIZE]),
    "quat_dmp_set_goal": (INT, [P, DP, S, SIZE]),
    "quat_dmp_approach_goal": (INT, [P, DP, D, D, S, SIZE]),
    "quat_dmp_measure": (V, [P, DP]),
    "quat_dmp_rates": (V, [P, P, D]),
    "quat_dmp_step": (V, [P, P, DP, D, D, D]),
    "quat_dmp_get_state": (V, [P, DP]),
    "quat_dmp_set_state": (INT, [P, DP, S, SIZE]),
    "orientation_reference_work_size": (SIZE, [INT]),
    "orientation_reference_init": (INT, [P, P, P, P, DP, S, SIZE]),
    "orientation_reference_place": (INT, [P, P, DP, DP, S, SIZE]),
    "orientation_reference_follow": (INT, [P, P, DP]),
    "orientation_reference_measure": (INT, [P, P, DP, DP, INT, DP, S, SIZE]),
    "orientation_reference_rates": (V, [P, P, D]),
    "orientation_reference_outputs": (V, [P, DP]),
    "orientation_reference_step": (INT, [P, P, DP, INT, D, D, D, ctypes.POINTER(ctypes.c_int), S, SIZE]),
    "orientation_reference_get_state": (V, [P, DP]),
    "orientation_reference_set_state": (INT, [P, P, DP, S, SIZE]),
    "orientation_reference_goal_warning": (S, [P, DP, S, SIZE]),
}
for _name, (_res, _args) in _SIGNATURES.items():
    getattr(LIB, _name).restype = _res
    getattr(LIB, _name).argtypes = _args
for _name in STRUCTS:
    getattr(LIB, f"size_{_name}").restype = ctypes.c_size_t
    getattr(LIB, f"offset_{_name}").restype = ctypes.c_size_t


# ---- helpers ---------------------------------------------------------------------------------------------
def arr(values, size: int | None = None) -> np.ndarray:
    out = np.ascontiguousarray(np.array(values, dtype=float).reshape(-1))
    assert size is None or out.size == size
    return out


def vec(values) -> DP:
    """A ``double *`` to a fresh copy of ``values`` (kept alive by the caller's argument list)."""
    return pointer(arr(values))


def ref(struct):
    """A ``void *`` argument to ``struct``: a ``byref``, which holds the struct for the call (a
    ``cast`` of it to c_void_p holds nothing, so a temporary struct was freed before the C wrote it)."""
    return ctypes.byref(struct)


def why_buffer():
    return ctypes.create_string_buffer(2000)


def close(a, b, scale: float = 1.0) -> bool:
    """|a - b| <= 1e-12 max(scale, |b|) elementwise."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return bool(np.all(np.abs(a - b) <= TOL * np.maximum(scale, np.abs(b))))


def worst(a, b, scale: float = 1.0) -> float:
    """The largest |a - b| / max(scale, |b|)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.max(np.abs(a - b) / np.maximum(scale, np.abs(b)), initial=0.0))


def call4(name: str, *inputs, size: int = 4) -> tuple:
    """A C function f(inputs..., out) returning out as a tuple."""
    out = np.zeros(size)
    keep = [arr(x) for x in inputs]
    getattr(LIB, name)(*[pointer(k) for k in keep], pointer(out))
    return tuple(out.tolist())


def random_quaternion(rng: np.random.Generator) -> tuple:
    return quat.normalise(tuple(rng.normal(size=4)))


def refused(message_of_python, call, c_names=None) -> None:
    """The C ``call(why, size)`` refuses with NATIVE_REFUSED and the Python's message.

    ``c_names`` (the C's "widths[9] = 0.0") where numpy prints the whole array after "got ": the same
    words up to there, then the element the C names."""
    with pytest.raises(ValueError) as err:
        message_of_python()
    why = why_buffer()
    assert call(why, len(why)) == 1
    if c_names is None:
        assert why.value.decode() == str(err.value)
    else:
        words = str(err.value).split(" got ")[0]
        assert why.value.decode() == f"{words} got {c_names}", (why.value, str(err.value))


# ---- the struct layout ------------------------------------------------------------------------------------
def test_the_ctypes_mirrors_have_the_c_layout():
    for name, struct in STRUCTS.items():
        assert getattr(LIB, f"size_{name}")() == ctypes.sizeof(struct), name
        assert getattr(LIB, f"offset_{name}")() == getattr(struct, LAST_FIELDS[name]).offset, name


# ---- quaternion algebra and log3 -------------------------------------------------------------------------
def quaternion_cases(rng: np.random.Generator) -> list[tuple]:
    """Random quaternions, unnormalised, w < 0, near the identity and tiny vector parts."""
    cases = [quat.IDENTITY, (-1.0, 0.0, 0.0, 0.0), (0.0, 1.0, 0.0, 0.0), (0.0, 0.0, 0.0, -1.0)]
    for _ in range(200):
        cases.append(tuple(rng.normal(size=4) * rng.uniform(0.1, 3.0)))
        cases.append(random_quaternion(rng))
        cases.append(quat.normalise((1.0, *(rng.normal(size=3) * 10.0 ** rng.uniform(-310, -2)))))
    return cases


def test_quaternion_algebra_is_bit_equal_to_the_quaternion_module():
    """multiply, conjugate, log (hemisphere w >= 0), exp (its series below 1e-8), rotation_vector
    2 log(a b^-1), normalise, to_matrix: the same operations in the same order, so the same bits."""
    rng = np.random.default_rng(1)
    cases = quaternion_cases(rng)
    for a, b in zip(cases, cases[1:] + cases[:1]):
        assert call4("quat_multiply", a, b) == quat.multiply(a, b)
        assert call4("quat_conjugate", a) == quat.conjugate(a)
        assert call4("quat_log", a, size=3) == quat.log(a)
        assert call4("quat_normalise", a) == quat.normalise(a)
        assert call4("quat_rotation_vector", a, b, size=3) == quat.rotation_vector(a, b)
        assert call4("quat_to_matrix", a, size=9) == tuple(quat.to_matrix_readable(a).reshape(-1).tolist())
    for scale in (0.0, 1e-300, 1e-12, 1e-9, 9.9e-9, 1.01e-8, 1e-4, 1.0, 3.0, 10.0):
        for _ in range(20):
            r = tuple(rng.normal(size=3) * scale)
            assert call4("quat_exp", r) == quat.exp(r)


def shepperd_branches(rng: np.random.Generator) -> list[np.ndarray]:
    """Rotations near pi about x, y and z (the three pivots other than the trace) and random ones."""
    rotations = []
    for axis in np.eye(3):
        for _ in range(10):
            r = (math.pi - rng.uniform(0.0, 0.3)) * (axis + rng.normal(0.0, 0.05, 3))
            rotations.append(quat.to_matrix_readable(quat.exp(tuple(0.5 * r))))
    rotations += [quat.to_matrix_readable(random_quaternion(rng)) for _ in range(40)]
    rotations += [R + 1e-7 * rng.standard_normal((3, 3)) for R in rotations[:20]]
    return rotations


def test_from_matrix_is_bit_equal_to_shepperds_method_on_every_pivot():
    """from_matrix: the largest of the trace and R_00, R_11, R_22 as pivot (Shepperd 1978), w >= 0."""
    rng = np.random.default_rng(2)
    pivots = set()
    for R in shepperd_branches(rng):
        expected = quat.from_matrix_readable(R)
        assert call4("quat_from_matrix", R) == expected
        m = R.reshape(-1)
        trace = m[0] + m[4] + m[8]
        pivots.add(3 if trace >= max(m[0], m[4], m[8]) else int(np.argmax([m[0], m[4], m[8]])))
    assert pivots == {0, 1, 2, 3}


def test_unit_quaternion_normalises_and_refuses_as_the_python():
    """unit_quaternion: value / |value|; non-finite and zero quaternions refused with the same words."""
    rng = np.random.default_rng(3)
    for _ in range(200):
        value = tuple(rng.normal(size=4) * 10.0 ** rng.uniform(-8, 8))
        out = np.zeros(4)
        assert LIB.quat_unit(b"start", vec(value), pointer(out), None, 0) == 0
        assert tuple(out.tolist()) == quat.unit_quaternion("start", value)
    for bad in ((0.0, 0.0, 0.0, 0.0), (1e-10, 0.0, -1e-10, 0.0), (math.nan, 1.0, 0.0, 0.0), (1.0, math.inf, 0, 0)):
        refused(
            lambda bad=bad: quat.unit_quaternion("g_o", bad),
            lambda why, n, bad=bad: LIB.quat_unit(b"g_o", vec(bad), pointer(np.zeros(4)), why, n),
        )


def test_goal_filter_step_is_bit_equal_and_refuses_a_negative_rate():
    """goal_filter_step: g <- exp((1 - exp(-alpha_g dt)) log(target g^-1)) g, exact over dt."""
    rng = np.random.default_rng(4)
    for _ in range(200):
        goal, target = random_quaternion(rng), random_quaternion(rng)
        alpha_g, dt = float(rng.uniform(0.0, 100.0)), float(rng.uniform(0.0, 0.1))
        out = np.zeros(4)
        assert LIB.quat_goal_filter_step(vec(goal), vec(target), alpha_g, dt, pointer(out), None, 0) == 0
        assert tuple(out.tolist()) == quat.goal_filter_step(goal, target, alpha_g, dt)
    for bad in (-1.0, math.nan, math.inf):
        refused(
            lambda bad=bad: quat.goal_filter_step(quat.IDENTITY, quat.IDENTITY, bad, 0.1),
            lambda why, n, bad=bad: LIB.quat_goal_filter_step(
                vec(quat.IDENTITY), vec(quat.IDENTITY), bad, 0.1, pointer(np.zeros(4)), why, n
            ),
        )


def log3_cases() -> list[np.ndarray]:
    """Rotation matrices: generic, near 0 and exactly 0, near pi and exactly pi (coordinate and random
    axes, both branches of Pinocchio's near-pi formula), slightly non-orthogonal."""
    rng = np.random.default_rng(11)
    cases = [np.eye(3)]

    def rotation_of(angle, axis=None):
        axis = rng.standard_normal(3) if axis is None else np.asarray(axis, dtype=float)
        return pin.exp3(axis / np.linalg.norm(axis) * angle)

    for axis in np.vstack([np.eye(3), -np.eye(3), rng.standard_normal((6, 3))]):
        cases.append(rotation_of(np.pi, axis))
    for _ in range(80):
        cases.append(rotation_of(rng.uniform(0.0, np.pi)))
        cases.append(rotation_of(10.0 ** rng.uniform(-14, -1)))
        cases.append(rotation_of(np.pi - 10.0 ** rng.uniform(-12, -1)))
    for R in list(cases[:100]):
        cases.append(R + 1e-9 * rng.standard_normal((3, 3)))  # log3 renormalises
    return cases


def test_log3_equals_pinocchio_and_the_numba_log3_bit_for_bit_near_0_and_pi():
    """log3: theta axis of R (Pinocchio's log3_impl): acos, its expansions within eps^(1/3) of 0 and of
    pi (the axis from the largest diagonal entry); bit-equal to fmu_sources.compiled.rotation.log3."""
    numba_out = np.zeros(3)
    near_pi = near_0 = 0
    for R in log3_cases():
        c = call4("rot_log3", R, size=3)
        rotation.log3_into(np.ascontiguousarray(R), numba_out)
        assert c == tuple(numba_out.tolist())
        assert close(c, pin.log3(R))
        cos = (np.trace(R) - 1.0) / 2.0
        near_pi += cos < -1.0 + 6.06e-6
        near_0 += float(np.linalg.norm(c)) < 6.06e-6
    assert near_pi >= 20 and near_0 >= 10  # both expansions were exercised


# ---- demonstrations and learning ----------------------------------------------------------------------------
class CDemo:
    """A QuatDemo over numpy arrays of `count` samples (kept alive with it)."""

    def __init__(self, count: int, t=None, q=None) -> None:
        self.t = arr(np.zeros(count) if t is None else t)
        self.q = arr(np.zeros((count, 4)) if q is None else q)
        self.omega = np.zeros(3 * count)
        self.omega_dot = np.zeros(3 * count)
        self.struct = QuatDemo(count, pointer(self.t), pointer(self.q), pointer(self.omega), pointer(self.omega_dot))

    def arrays(self):
        n = self.struct.count
        return self.t[:n], self.q.reshape(-1, 4)[:n], self.omega.reshape(-1, 3)[:n], self.omega_dot.reshape(-1, 3)[:n]


def random_demo_arrays(rng: np.random.Generator, count: int, uniform: bool):
    """Times (uniform or not, not starting at 0) and a smooth turn sampled with random scale and sign."""
    t = (
        np.linspace(0.3, 0.3 + rng.uniform(0.5, 3.0), count)
        if uniform
        else 0.3 + np.cumsum(rng.uniform(0.2, 1.0, count))
    )
    r = np.linspace(0.0, 1.0, count)
    axis = rng.normal(size=3) * rng.uniform(0.2, 1.5)
    start = random_quaternion(rng)
    q = np.array([quat.multiply(quat.exp(tuple(0.5 * (s * axis + 0.1 * np.sin(7 * s)))), start) for s in r])
    q *= rng.uniform(0.5, 2.0, (count, 1)) * rng.choice([-1.0, 1.0], (count, 1))
    return t, q


def c_demonstration(t, q) -> CDemo:
    demo = CDemo(len(t), t, q)
    assert LIB.quat_orientation_demonstration(len(t), pointer(demo.t), pointer(demo.q), ref(demo.struct), None, 0) == 0
    return demo


@pytest.mark.parametrize("case", range(8))
def test_orientation_demonstration_equals_the_python(case):
    """orientation_demonstration: q normalised and sign-continuous, omega from 2 log(q_{i+1} q_i^-1) / dt
    averaged to the samples, omega_dot = numpy.gradient(omega, t) (edge order 2 from 3 samples)."""
    rng = np.random.default_rng(20 + case)
    count = (2, 3, 4, 50, 200)[case % 5]
    t, q = random_demo_arrays(rng, count, uniform=case % 2 == 0)
    expected = quat.orientation_demonstration(t, q)
    ours = c_demonstration(t, q).arrays()
    for got, want in zip(ours, (expected.t, expected.q, expected.omega, expected.omega_dot)):
        assert close(got, want, float(np.abs(want).max())), case


def test_orientation_demonstration_refuses_as_the_python():
    t, q = random_demo_arrays(np.random.default_rng(29), 6, uniform=False)
    bad_t = t.copy()
    bad_t[3] = bad_t[2]
    nan_q, zero_q = q.copy(), q.copy()
    nan_q[4, 2] = math.nan
    zero_q[2] = 0.0
    for tt, qq in ((t[:1], q[:1]), (bad_t, q), (t, nan_q), (t, zero_q)):
        demo = CDemo(len(tt))
        refused(
            lambda tt=tt, qq=qq: quat.orientation_demonstration(tt, qq),
            lambda why, n, tt=tt, qq=qq, demo=demo: LIB.quat_orientation_demonstration(
                len(tt), vec(tt), vec(qq), ref(demo.struct), why, n
            ),
        )


def test_minimum_jerk_slerp_equals_the_python():
    """minimum_jerk_slerp: q = exp(r log(g q0^-1)) q0, r = 10 s^3 - 15 s^4 + 6 s^5, omega = 2 r' log(g q0^-1)."""
    rng = np.random.default_rng(30)
    for samples in (2, 3, 101, 2001):
        start, goal, duration = random_quaternion(rng), random_quaternion(rng), float(rng.uniform(0.5, 8.0))
        expected = quat.minimum_jerk_slerp(start, goal, duration, samples)
        demo = CDemo(samples)
        assert LIB.quat_minimum_jerk_slerp(vec(start), vec(goal), duration, samples, ref(demo.struct), None, 0) == 0
        for got, want in zip(demo.arrays(), (expected.t, expected.q, expected.omega, expected.omega_dot)):
            assert close(got, want, float(np.abs(want).max())), samples
    for args in (
        ((0, 0, 0, 0), quat.IDENTITY, 1.0, 5),
        (quat.IDENTITY, quat.IDENTITY, 0.0, 5),
        (quat.IDENTITY,) * 2 + (1.0, 1),
    ):
        refused(
            lambda args=args: quat.minimum_jerk_slerp(*args),
            lambda why, n, args=args: LIB.quat_minimum_jerk_slerp(
                vec(args[0]), vec(args[1]), args[2], args[3], ref(CDemo(5).struct), why, n
            ),
        )


def accurate_lstsq(a, b, rcond=None):
    """np.linalg.lstsq(a, b, rcond=None)'s definition (the minimum-norm least-squares solution, singular
    values <= eps max(m, n) s_max cut) solved to full accuracy: LAPACK's Jacobi SVD (dgejsv, JOBA = 'C').

    numpy's lstsq (dgelsd, a bidiagonal divide and conquer) is only normwise accurate: on the graded
    designs of a phase that leaves kernels almost without samples (singular values 1 ... 1e-12 above the
    cut) its weights are off by up to 1e-4 of their largest from the exact solution of the same float64
    design (60-digit SVD), where dgejsv, dgelss and the C's Givens QR + one-sided Jacobi SVD agree with
    it to ~1e-14, 1e-11 and 4e-13."""
    assert rcond is None
    m, n = a.shape
    transposed = m < n  # dgejsv wants m >= n: the SVD of a^T, its vectors swapped
    sva, u, v, work, _, info = dgejsv(a.T if transposed else a, joba=0, jobu=0, jobv=0, jobr=0, jobt=0, jobp=0)
    assert info == 0, info
    if transposed:
        u, v = v, u
    s = sva * (work[0] / work[1])
    keep = s > np.finfo(float).eps * max(m, n) * s.max()
    return v[:, keep] @ ((u[:, keep].T @ b) / s[keep, None]), None, int(keep.sum()), s


def python_learning(demo, **options) -> quat.QuaternionDmpModel:
    """quat.learn_orientation (its design, target and checks) with :func:`accurate_lstsq` for np.linalg.lstsq."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(np.linalg, "lstsq", accurate_lstsq)
        return quat.learn_orientation(demo, **options)


def c_model(m: quat.QuaternionDmpModel) -> QuatDmpModel:
    """The C QuatDmpModel of a Python one (weights kernel-major)."""
    out = QuatDmpModel()
    out.canonical_clock = CLOCKS[m.canonical_clock]
    out.tau, out.k, out.d, out.alpha_s = m.tau, m.k, m.d, m.alpha_s
    out.start[:] = m.start
    out.goal[:] = m.goal
    n = m.centers.size
    out.n_kernels = n
    out.centers[:n] = m.centers.tolist()
    out.widths[:n] = m.widths.tolist()
    out.weights[: 3 * n] = m.weights.T.reshape(-1).tolist()
    return out


def c_weights(model: QuatDmpModel) -> np.ndarray:
    """The (3, n) weights of a C model."""
    n = model.n_kernels
    return np.array(model.weights[: 3 * n]).reshape(n, 3).T


def assert_same_model(ours: QuatDmpModel, expected: quat.QuaternionDmpModel, where) -> float:
    """Options and kernels to 1e-12, start and goal bit for bit, weights to 1e-12 of their largest."""
    n = expected.centers.size
    assert ours.n_kernels == n and ours.canonical_clock == CLOCKS[expected.canonical_clock], where
    assert (ours.tau, ours.k, ours.d, ours.alpha_s) == (expected.tau, expected.k, expected.d, expected.alpha_s), where
    assert tuple(ours.start) == expected.start and tuple(ours.goal) == expected.goal, where
    assert close(ours.centers[:n], expected.centers) and close(ours.widths[:n], expected.widths), where
    scale = max(1.0, float(np.abs(expected.weights).max()))
    assert close(c_weights(ours), expected.weights, scale), (where, worst(c_weights(ours), expected.weights, scale))
    return worst(c_weights(ours), expected.weights, scale)


@pytest.mark.parametrize("case", range(8))
def test_learn_orientation_equals_the_python(case):
    """learn_orientation: least squares of u(x) phi(x) (eq. 4) against f_target = tau^2 omega_dot + d tau omega
    - k 2 log(g q^-1) (Ude et al. 2014), for demonstrations (tau and goal given or not) and the slerp."""
    rng = np.random.default_rng(40 + case)
    clock = ("exponential", "linear")[case % 2]
    n = int(rng.choice([2, 5, 30, 80]))
    k = float(rng.uniform(100.0, 3000.0))
    options = dict(n_kernels=n, canonical_clock=clock, k=k, d=2.0 * math.sqrt(k), alpha_s=float(rng.uniform(1.0, 8.0)))
    tau = float(rng.uniform(0.5, 6.0)) if case % 3 == 0 else None
    goal = random_quaternion(rng) if case % 4 == 1 else None
    work = np.zeros(LIB.quat_learn_work_size(n))
    model = QuatDmpModel()
    c_tau = None if tau is None else pointer(arr([tau]))
    if case < 6:
        t, q = random_demo_arrays(rng, int(rng.integers(n + 5, 400)), uniform=case % 2 == 1)
        demo = quat.orientation_demonstration(t, q)
        expected = python_learning(demo, tau=tau, goal=goal, **options)
        cdemo = c_demonstration(t, q)
        status = LIB.quat_learn_orientation(
            ref(cdemo.struct), n, CLOCKS[clock], options["k"], options["d"], options["alpha_s"], c_tau,
            None if goal is None else vec(goal), pointer(work), ref(model), None, 0,
        )  # fmt: skip
    else:
        start, g, duration = random_quaternion(rng), random_quaternion(rng), float(rng.uniform(0.5, 8.0))
        expected = python_learning(quat.minimum_jerk_slerp(start, g, duration, 2001), tau=tau, **options)
        status = LIB.quat_learn_slerp(
            vec(start), vec(g), duration, 2001, n, CLOCKS[clock], options["k"], options["d"], options["alpha_s"],
            c_tau, pointer(work), ref(model), None, 0,
        )  # fmt: skip
    assert status == 0
    assert_same_model(model, expected, case)


def test_learn_orientation_from_fewer_samples_than_kernels_is_the_minimum_norm_fit():
    """Rank-deficient least squares (6 samples, 30 kernels): lstsq's minimum-norm weights (SVD path)."""
    rng = np.random.default_rng(48)
    t, q = random_demo_arrays(rng, 6, uniform=False)
    expected = python_learning(quat.orientation_demonstration(t, q), n_kernels=30)
    cdemo = c_demonstration(t, q)
    model = QuatDmpModel()
    work = np.zeros(LIB.quat_learn_work_size(30))
    assert (
        LIB.quat_learn_orientation(
            ref(cdemo.struct), 30, 0, 1600.0, 80.0, 4.0, None, None, pointer(work), ref(model), None, 0
        )
        == 0
    )
    assert_same_model(model, expected, "rank deficient")


def test_learning_and_the_model_refuse_as_the_python():
    """learn_orientation's checks (n_kernels >= 2, k, d, tau, alpha_s > 0, a unit goal) and the model's
    (QuaternionDmpModel.__post_init__: tau, k, d, alpha_s > 0, unit start and goal, n >= 2, widths > 0,
    finite weights)."""
    t, q = random_demo_arrays(np.random.default_rng(49), 40, uniform=True)
    demo = quat.orientation_demonstration(t, q)
    cdemo = c_demonstration(t, q)
    work = np.zeros(LIB.quat_learn_work_size(30))
    base = dict(n_kernels=10, canonical_clock="exponential", k=1600.0, d=80.0, alpha_s=4.0, tau=None, goal=None)
    for change in (
        {"n_kernels": 1}, {"k": 0.0}, {"d": -1.0}, {"tau": -2.0}, {"alpha_s": 0.0}, {"k": math.nan},
        {"goal": (0.0, 0.0, 0.0, 0.0)}, {"goal": (1.0, math.nan, 0.0, 0.0)},
    ):  # fmt: skip
        o = {**base, **change}

        def c_call(why, n, o=o):
            return LIB.quat_learn_orientation(
                ref(cdemo.struct), o["n_kernels"], CLOCKS[o["canonical_clock"]], o["k"], o["d"], o["alpha_s"],
                None if o["tau"] is None else vec([o["tau"]]), None if o["goal"] is None else vec(o["goal"]),
                pointer(work), ref(QuatDmpModel()), why, n,
            )  # fmt: skip

        refused(lambda o=o: quat.learn_orientation(demo, **o), c_call)
    good = quat.learn_orientation(demo, n_kernels=10)
    for change in (
        {"tau": 0.0}, {"k": -1.0}, {"d": math.inf}, {"alpha_s": -4.0}, {"start": (0.0,) * 4},
        {"goal": (0, 0, math.inf, 0)}, {"widths": np.r_[good.widths[:-1], 0.0]},
        {"weights": np.where(np.arange(30).reshape(3, 10) == 7, math.nan, 1.0)},
    ):  # fmt: skip
        model = c_model(good)
        for name, value in change.items():
            if name in ("start", "goal"):
                getattr(model, name)[:] = value
            elif name == "widths":
                model.widths[:10] = value.tolist()
            elif name == "weights":
                model.weights[:30] = value.T.reshape(-1).tolist()
            else:
                setattr(model, name, value)

        def python(change=change):
            fields = {f.name: getattr(good, f.name) for f in dataclasses.fields(good)}
            quat.QuaternionDmpModel(**{**fields, **change})

        # GaussianKernels prints the whole array (numpy's repr), the C the first bad element; the FMUs'
        # widths are kernel_widths of the centers, > 0 (or inf) for any parameter: only a C caller gets here
        names = f"widths[9] = {model.widths[9]!r}" if "widths" in change else None
        refused(python, lambda why, n, model=model: LIB.quat_dmp_model_check(ref(model), why, n), names)
    model = c_model(good)
    model.n_kernels = 1
    one_kernel = {"centers": good.centers[:1], "widths": good.widths[:1], "weights": good.weights[:, :1]}
    refused(
        lambda: quat.QuaternionDmpModel(**{**dataclasses.asdict(good), **one_kernel}),
        lambda why, n: LIB.quat_dmp_model_check(ref(model), why, n),
    )


# ---- the coupled quaternion DMP ---------------------------------------------------------------------------
def random_model(rng: np.random.Generator, clock: str) -> quat.QuaternionDmpModel:
    n = int(rng.integers(2, 51))
    canonical = make_canonical(clock, float(rng.uniform(1.0, 8.0)))
    centers = canonical.kernel_centers(n)
    k = float(rng.uniform(10.0, 3000.0))
    return quat.QuaternionDmpModel(
        canonical_clock=clock,
        tau=float(rng.uniform(0.5, 8.0)),
        k=k,
        d=float(2.0 * math.sqrt(k) * rng.uniform(0.5, 1.5)),
        alpha_s=canonical.alpha_s if clock == "exponential" else 4.0,
        start=random_quaternion(rng),
        goal=random_quaternion(rng),
        centers=centers,
        widths=kernel_widths(centers, float(rng.uniform(0.3, 3.0))),
        weights=rng.normal(0.0, WEIGHT_SCALE, (3, n)),
    )


class CQuatDmp:
    """The C ReadableCoupledQuaternionDmp: QuatDmp + QuatDmpState with the methods of the Python."""

    def __init__(self, model: quat.QuaternionDmpModel, coupling=True, alpha_g=None, span_weights=None) -> None:
        self.dmp, self.s = QuatDmp(), QuatDmpState()
        self.model = c_model(model)
        span = None if span_weights is None else vec(np.asarray(span_weights).T.reshape(-1))
        alpha = None if alpha_g is None else vec([alpha_g])
        why = why_buffer()
        status = LIB.quat_dmp_init(
            ref(self.dmp), ref(self.s), ref(self.model), int(coupling), alpha, span, why, len(why)
        )
        assert status == 0, why.value

    def __getattr__(self, name):
        value = getattr(self.s, name)
        return value if isinstance(value, float) else tuple(value)

    @property
    def state(self) -> np.ndarray:
        out = np.zeros(17)
        LIB.quat_dmp_get_state(ref(self.s), pointer(out))
        return out

    def measure(self, q_m) -> None:
        LIB.quat_dmp_measure(ref(self.s), vec(q_m))

    def rates(self, tau_a) -> None:
        LIB.quat_dmp_rates(ref(self.dmp), ref(self.s), tau_a)

    def step(self, q_m, delta, x_end, u_end) -> None:
        LIB.quat_dmp_step(ref(self.dmp), ref(self.s), vec(q_m), delta, x_end, u_end)

    def set_goal_target(self, target) -> None:
        self.s.goal_target[:] = target


NAMES = ("q_d", "eta_d", "q_r", "eta", "goal", "goal_target", "e_o", "omega_r", "omega_d", "q_m")


def assert_same_dmp(ours: CQuatDmp, py: quat.ReadableCoupledQuaternionDmp, where, tau_a: float) -> float:
    """Every state and output to 1e-12; f and omega_r_dot relative to the size of their terms."""
    errors = [0.0]
    for name in NAMES:
        errors.append(worst(getattr(ours, name), getattr(py, name)))
        assert close(getattr(ours, name), getattr(py, name)), (where, name, getattr(ours, name), getattr(py, name))
    f_scale = WEIGHT_SCALE * 4.0 * 2.0 * math.pi  # |u phi| <= max |w| (times |2 log(g q_0^-1)| with span weights)
    errors.append(worst(ours.f, py.f, f_scale))
    assert close(ours.f, py.f, f_scale), (where, "f")
    assert close(ours.error_norm, py.error_norm), where
    assert close(ours.start, py.model.start), where
    m = py.model
    terms = (m.k * 2 * math.pi + m.d * np.abs(py.eta) + f_scale + py.k_c * 2 * math.pi) / tau_a**2
    err = np.abs(np.subtract(ours.omega_r_dot, py.omega_r_dot)) / np.maximum(1.0, terms)
    errors.append(float(err.max()))
    assert np.all(err <= TOL), where
    assert close(ours.state, py.state, f_scale), where
    return max(errors)


def dmp_pair(rng: np.random.Generator, case: int):
    model = random_model(rng, ("exponential", "linear")[case % 2])
    filtered = case % 3 != 2
    options = dict(
        coupling=bool(case % 4 != 3),
        alpha_g=float(rng.uniform(1.0, 60.0)) if filtered else None,
        span_weights=rng.normal(0.0, WEIGHT_SCALE, (3, model.centers.size)) if filtered and case % 2 == 0 else None,
    )
    return CQuatDmp(model, **options), quat.ReadableCoupledQuaternionDmp(model, **options)


@pytest.mark.parametrize("case", range(12))
def test_quaternion_dmp_cycles_equal_the_reference(case):
    """measure (e_o = 2 log(q_m q_r^-1)), rates (omega_r = eta / tau_a, omega_r_dot = F / tau_a^2) and step
    (velocity Verlet on the sphere of tau_a deta/dt = k 2 log(g q^-1) - d eta + f(x) - k_c e_o, eq. (9)
    on the orientation; the goal filter; span weights) with random measured orientations and tau_a."""
    rng = np.random.default_rng(case)
    ours, py = dmp_pair(rng, case)
    canonical = py.model.canonical()
    x = float(canonical.start)
    assert_same_dmp(ours, py, "init", py.model.tau)
    for i in range(200):
        if i % 40 == 0:  # the goal filter's target moves (ignored without the filter)
            target = random_quaternion(rng)
            ours.set_goal_target(target)
            py.goal_target = target
        if rng.integers(5) == 0:  # anywhere, up to pi away, either sign
            q_m = random_quaternion(rng)
        else:
            q_m = quat.multiply(quat.exp(tuple(rng.normal(0.0, 0.05, 3))), py.q_r)
            q_m = q_m if rng.integers(2) else tuple(-c for c in q_m)
        tau_a = py.model.tau * (1.0 + float(rng.choice([0.0, rng.uniform(0.0, 1e3)])))
        for dmp in (ours, py):
            dmp.measure(q_m)
            dmp.rates(tau_a)
        assert_same_dmp(ours, py, (i, "rates"), tau_a)
        delta = float(rng.uniform(1e-5, 1e-3)) / tau_a * py.model.tau
        x = canonical.advance(x, delta)
        u = float(canonical.gating(x))
        for dmp in (ours, py):
            dmp.step(q_m, delta, x, u)
            dmp.measure(q_m)
            dmp.rates(tau_a)
        assert_same_dmp(ours, py, (i, "step"), tau_a)


@pytest.mark.parametrize("case", range(4))
def test_far_phases_reset_set_model_goals_and_state(case):
    """Phases far outside the kernels (the rescaled kernel sum), reset(start), set_model, set_goal,
    approach_goal, get_state / set_state, and their refusals."""
    rng = np.random.default_rng(60 + case)
    ours, py = dmp_pair(rng, case)
    tau = py.model.tau
    far = (-50.0, -2.0, 1.5, 7.0, 300.0) if py.model.canonical_clock == "exponential" else (-2.0, 7.0, 300.0)
    for x in far:
        u = float(py.model.canonical().gating(x))
        for dmp in (ours, py):
            dmp.measure(dmp.q_r)
            dmp.step(dmp.q_r, 1e-4, x, u)
            dmp.rates(tau)
        assert_same_dmp(ours, py, x, tau)
    start = tuple(rng.normal(size=4) * 3.0)
    py.reset(start)
    assert LIB.quat_dmp_reset(ref(ours.dmp), ref(ours.s), vec(start), None, 0) == 0
    assert ours.start == py.model.start
    assert_same_dmp(ours, py, "reset", tau)
    model = dataclasses.replace(
        py.model, start=random_quaternion(rng), weights=rng.normal(0.0, WEIGHT_SCALE, py.model.weights.shape)
    )
    py.set_model(model)
    LIB.quat_dmp_set_model(
        ref(ours.dmp), ref(ours.s), vec(model.start), vec(model.goal), vec(model.weights.T.reshape(-1))
    )
    assert_same_dmp(ours, py, "set_model", tau)
    goal = tuple(rng.normal(size=4))
    py.set_goal(goal)
    assert LIB.quat_dmp_set_goal(ref(ours.s), vec(goal), None, 0) == 0
    assert ours.start == py.model.start and ours.goal == py.goal
    target, alpha_g, dt = tuple(rng.normal(size=4)), float(rng.uniform(1.0, 50.0)), 0.01
    py.approach_goal(target, alpha_g, dt)
    assert LIB.quat_dmp_approach_goal(ref(ours.s), vec(target), alpha_g, dt, None, 0) == 0
    assert ours.start == py.model.start and ours.goal == py.goal
    q_m = random_quaternion(rng)  # one draw for both
    for dmp in (ours, py):
        dmp.measure(q_m)
        dmp.step(dmp.q_m, 1e-3, 0.5, 0.5)
        dmp.rates(tau)
    assert_same_dmp(ours, py, "goals", tau)
    state = rng.normal(size=17)
    py.set_state(state)
    assert LIB.quat_dmp_set_state(ref(ours.s), vec(state), None, 0) == 0
    assert np.array_equal(ours.state, py.state)
    bad = state.copy()
    bad[5] = math.nan
    refused(lambda: py.set_state(bad.tolist()), lambda why, n: LIB.quat_dmp_set_state(ref(ours.s), vec(bad), why, n))
    refused(
        lambda: py.reset((0, 0, 0, 0)),
        lambda why, n: LIB.quat_dmp_reset(ref(ours.dmp), ref(ours.s), vec((0, 0, 0, 0)), why, n),
    )
    refused(
        lambda: py.set_goal((0, math.nan, 0, 0)),
        lambda why, n: LIB.quat_dmp_set_goal(ref(ours.s), vec((0, math.nan, 0, 0)), why, n),
    )
    refused(
        lambda: py.approach_goal(quat.IDENTITY, -1.0, 0.1),
        lambda why, n: LIB.quat_dmp_approach_goal(ref(ours.s), vec(quat.IDENTITY), -1.0, 0.1, why, n),
    )
    model = c_model(py.model)
    refused(
        lambda: quat.ReadableCoupledQuaternionDmp(py.model, alpha_g=0.0),
        lambda why, n: LIB.quat_dmp_init(ref(QuatDmp()), ref(QuatDmpState()), ref(model), 1, vec([0.0]), None, why, n),
    )


# ---- the orientation reference -----------------------------------------------------------------------------
class COrientation:
    """The C OrientationReference (+ its state and work) with the calls ControllerCore makes."""

    def __init__(self, params: dict, demo: Demonstration | None) -> None:
        self.r, self.s = Orientation(), OrientationState()
        p = OrientationParams()
        p.g_o[:] = params["g_o"]
        p.error_scale, p.coupling, p.tau = params["error_scale"], int(params["coupling"]), params["tau"]
        p.k, p.d, p.alpha_s = params["k"], params["d"], params["alpha_s"]
        p.canonical_clock, p.n_kernels = CLOCKS[params["canonical_clock"]], params["n_kernels"]
        p.goal_input, p.alpha_g = int(params["alpha_g"] is not None), params["alpha_g"] or 0.0
        self.work = np.zeros(LIB.orientation_reference_work_size(params["n_kernels"]))
        self.demo = None if demo is None or demo.q is None else CDemo(demo.t.size, demo.t, demo.q)
        why = why_buffer()
        self.status = LIB.orientation_reference_init(
            ref(self.r), ref(self.s), ref(p), None if self.demo is None else ref(self.demo.struct), pointer(self.work),
            why, len(why),
        )  # fmt: skip
        self.why = why.value.decode()

    def measure(self, q_m, g_o, latched: bool) -> float:
        stop = np.zeros(1)
        g = None if g_o is None else vec(g_o)
        status = LIB.orientation_reference_measure(
            ref(self.r), ref(self.s), vec(q_m), g, int(latched), pointer(stop), None, 0
        )
        assert status == 0
        return float(stop[0])

    def rates(self, tau_a: float) -> None:
        LIB.orientation_reference_rates(ref(self.r), ref(self.s), tau_a)

    def outputs(self) -> tuple:
        y = np.zeros(7)
        LIB.orientation_reference_outputs(ref(self.s), pointer(y))
        return tuple(y.tolist())

    def step(self, g_o, latched: bool, delta: float, x_end: float, u_end: float) -> bool:
        ignored = ctypes.c_int(-1)
        g = None if g_o is None else vec(g_o)
        status = LIB.orientation_reference_step(
            ref(self.r), ref(self.s), g, int(latched), delta, x_end, u_end, ctypes.byref(ignored), None, 0
        )
        assert status == 0
        return bool(ignored.value)

    def get_state(self) -> list:
        out = np.zeros(C_ORIENTATION_STATE_SIZE)
        LIB.orientation_reference_get_state(ref(self.s), pointer(out))
        return out.tolist()

    def set_state(self, state, why=None, size: int = 0) -> int:
        return LIB.orientation_reference_set_state(ref(self.r), ref(self.s), vec(state), why, size)


C_ORIENTATION_STATE_SIZE = 17 + 12


def py_orientation(params: dict, demo_file: str) -> OrientationReference:
    return OrientationReference(
        params["g_o"], params["error_scale"], params["coupling"], params["tau"], params["k"], params["d"],
        params["alpha_s"], params["canonical_clock"], params["n_kernels"], demo_file, params["alpha_g"],
    )  # fmt: skip


def orientation_demo_file(rng: np.random.Generator, folder: Path) -> str:
    """A demonstration CSV with positions and orientations (not normalised, a sign flip), via to_csv."""
    t, q = random_demo_arrays(rng, int(rng.integers(30, 200)), uniform=bool(rng.integers(2)))
    y = np.cumsum(rng.normal(0.0, 0.01, (t.size, 3)), axis=0)
    path = folder / f"demo_{rng.integers(1 << 30)}.csv"
    to_csv(Demonstration(t, y, np.zeros_like(y), np.zeros_like(y), q), path)
    return str(path)


def assert_same_orientation(ours: COrientation, py: OrientationReference, where, tau_a: float) -> float:
    """Outputs, rates and the get_state list to 1e-12 (omega_r_dot relative to the size of its terms)."""
    dmp = py.dmp
    got, want = ours.outputs(), (*dmp.q_r, *dmp.e_o)
    assert close(got, want), (where, got, want)
    errors = [worst(got, want)]
    for name in ("omega_r", "omega_d"):
        errors.append(worst(getattr(ours.s.dmp, name), getattr(dmp, name)))
        assert close(tuple(getattr(ours.s.dmp, name)), getattr(dmp, name)), (where, name)
    terms = (dmp.model.k * 2 * math.pi + dmp.model.d * np.abs(dmp.eta) + 1e4 + dmp.k_c * 2 * math.pi) / tau_a**2
    err = np.abs(np.subtract(tuple(ours.s.dmp.omega_r_dot), dmp.omega_r_dot)) / np.maximum(1.0, terms)
    errors.append(float(err.max()))
    assert np.all(err <= TOL), (where, "omega_r_dot")
    state, expected = ours.get_state(), py.get_state()
    scale = max(1.0, float(np.abs(expected).max()))
    errors.append(worst(state, expected, scale))
    assert close(state, expected, scale), (where, "state", worst(state, expected, scale))
    return max(errors)


ORIENTATION_CASES = [  # (demonstration, coupling, goal input, clock)
    (False, True, False, "exponential"),
    (False, True, True, "exponential"),
    (False, False, False, "linear"),
    (False, True, True, "linear"),
    (True, True, False, "exponential"),
    (True, True, True, "linear"),
    (True, False, True, "exponential"),
    (False, False, True, "exponential"),
]


@pytest.mark.parametrize("case", range(len(ORIENTATION_CASES)))
def test_orientation_reference_rollouts_equal_the_python(case, tmp_path):
    """Whole runs of the C orientation reference against OrientationReference, driven as ControllerCore
    drives it (place before the latch, measure, w_o |e_o| into the phase stop of eq. 8, rates, step on the
    position's delta and phase; g_o moving before and after the latch, with and without the goal filter, no
    g_o input at all for a while), get_state / set_state on the way."""
    demonstrated, coupling, goal_input, clock = ORIENTATION_CASES[case]
    rng = np.random.default_rng(70 + case)
    k = float(rng.uniform(200.0, 2500.0))
    params = dict(
        g_o=tuple(rng.normal(size=4) * 2.0), error_scale=float(rng.uniform(0.0, 0.5)), coupling=coupling,
        tau=float(rng.uniform(0.5, 4.0)), k=k, d=2.0 * math.sqrt(k), alpha_s=float(rng.uniform(1.0, 8.0)),
        canonical_clock=clock, n_kernels=int(rng.choice([2, 10, 30])),
        alpha_g=float(rng.uniform(1.0, 40.0)) if goal_input else None,
    )  # fmt: skip
    demo_file = orientation_demo_file(rng, tmp_path) if demonstrated else ""
    py = py_orientation(params, demo_file)
    ours = COrientation(params, from_csv(demo_file) if demo_file else None)
    assert ours.status == 0, ours.why
    assert bool(ours.r.synthetic) == py.synthetic == (not demonstrated)
    canonical = make_canonical(clock, params["alpha_s"])
    a_sig, c_sig = 100.0, 0.05
    x, latched, tau_a, worst_error = float(canonical.start), False, params["tau"], 0.0
    q_true = random_quaternion(rng)  # the "measured" hand orientation, wandering
    g_o = None
    saved = None
    for i in range(300):
        if i % 37 == 5:  # the g_o input moves (or vanishes): before the latch placed, after it followed or ignored
            g_o = None if rng.integers(4) == 0 else quat.unit_quaternion("g_o", tuple(rng.normal(size=4)))
        latched = latched or i >= 20
        q_true = quat.normalise(quat.multiply(quat.exp(tuple(rng.normal(0.0, 0.02, 3))), q_true))
        q_m = q_true if rng.integers(2) else tuple(-c for c in q_true)
        # outputs(): ControllerCore._track
        if not latched:
            py.place(q_m, g_o)
        py.dmp.measure(q_m)
        stop_py = py.error_scale * py.dmp.error_norm
        stop = ours.measure(q_m, g_o, latched)
        assert close(stop, stop_py), (i, "stop error")
        tau_a = params["tau"] * (1.0 + math.exp(a_sig * (max(float(rng.uniform(0.0, 0.06)), stop_py) - c_sig)))
        py.dmp.rates(tau_a)
        ours.rates(tau_a)
        worst_error = max(worst_error, assert_same_orientation(ours, py, (i, "outputs"), tau_a))
        # step(): ControllerCore._step_pose (q_m the last measured one)
        h = float(rng.uniform(1e-4, 2e-3))
        delta = h / tau_a
        x = canonical.advance(x, delta)
        u = float(canonical.gating(x))
        q_last = py.dmp.q_m
        ignored_py = False
        if not latched:
            py.place(q_last, g_o)
        elif g_o is not None:
            ignored_py = py.follow(g_o)
        py.dmp.step(q_last, delta, x, u)
        assert ours.step(g_o, latched, delta, x, u) == ignored_py, i
        py.dmp.measure(q_last)
        py.dmp.rates(tau_a)
        LIB.quat_dmp_measure(ref(ours.s.dmp), vec(q_last))
        ours.rates(tau_a)
        worst_error = max(worst_error, assert_same_orientation(ours, py, (i, "step"), tau_a))
        if i == 150:
            saved = (py.get_state(), x)
        if i == 220:  # back to the saved state: both restore it
            state, x = saved
            py.set_state(state)
            assert ours.set_state(state) == 0
            assert ours.get_state() == py.get_state()
    assert worst_error <= TOL


def test_orientation_reference_refuses_as_the_python(tmp_path):
    """The constructor's checks (a zero or non-finite g_o, w_o < 0), a demonstration's, set_state's
    (29 finite numbers) and the ignored-goal warning's words."""
    base = dict(
        g_o=quat.IDENTITY, error_scale=0.1, coupling=True, tau=2.0, k=1600.0, d=80.0, alpha_s=4.0,
        canonical_clock="exponential", n_kernels=10, alpha_g=None,
    )  # fmt: skip
    for change in ({"g_o": (0.0, 0.0, 0.0, 0.0)}, {"g_o": (1.0, math.nan, 0.0, 0.0)}, {"error_scale": -0.5}):
        params = {**base, **change}
        with pytest.raises(ValueError) as err:
            py_orientation(params, "")
        ours = COrientation(params, None)
        assert (ours.status, ours.why) == (1, str(err.value))
    t, q = random_demo_arrays(np.random.default_rng(79), 20, uniform=True)
    demo = Demonstration(t, np.zeros((t.size, 3)), np.zeros((t.size, 3)), np.zeros((t.size, 3)), q)
    demo.t[5] = demo.t[4]  # not increasing: orientation_demonstration refuses (from_csv would first)
    with pytest.raises(ValueError) as err:
        quat.orientation_demonstration(demo.t, demo.q)
    ours = COrientation(base, demo)
    assert (ours.status, ours.why) == (1, str(err.value))
    py, ours = py_orientation(base, ""), COrientation(base, None)
    bad = py.get_state()
    bad[20] = math.inf
    refused(lambda: py.set_state(bad), lambda why, n: ours.set_state(bad, why, n))
    py.place(quat.IDENTITY)
    py.g_o = quat.IDENTITY
    g_o = quat.unit_quaternion("g_o", (0.9, 0.1, 0.0, 0.3))
    buf = ctypes.create_string_buffer(2000)
    message = f"g_o changed to {list(g_o)} after the start of the motion: ignored, the goal orientation stays {list(py.g_o)} (set goal_input = true to move the goal online)"  # noqa: E501
    assert LIB.orientation_reference_goal_warning(ref(ours.s), vec(g_o), buf, len(buf)).decode() == message
