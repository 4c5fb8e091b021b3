"""The C impedance laws (fmu_sources/native/impedance.c) against their readable (numpy) twins.

References: ``fmu_sources.cores.impedance.ReadableJacobianTransposePd`` (paper Sec. V) and
``ReadableInverseDynamicsImpedance`` (paper eq. 10), with ``pinocchio.log3`` and LAPACK ``dposv``.
The C laws are fed the dynamics quantities Pinocchio computes here for the same (q, qd): p, R, J
(LOCAL_WORLD_ALIGNED), g or h = C qd + g, M^-1 and Jdot_p qd. Random states, references and gains
from seeded generators on every catalogue arm; torques to 1e-12 relative to max(1, |tau|).

Relative orientations are kept away from pi (more than 0.05 rad), as in tests/unit/test_compiled_impedance.py:
there log3's axis is ill-conditioned, so one rounding of R R0^T moves it by more than 1e-12.
"""

from __future__ import annotations

import ctypes

import numpy as np
import pinocchio as pin
import pytest

from fmu_sources.cores.controller import nominal_model
from fmu_sources.cores.impedance import ReadableInverseDynamicsImpedance, ReadableJacobianTransposePd
from fmu_sources.interface import catalogue
from plant.robots import load_robot
from tests.native_lib import NATIVE, compile_library, pointer

WORLD = pin.LOCAL_WORLD_ALIGNED
MAX_JOINTS = 32  # IMPEDANCE_MAX_JOINTS
INVERSE_DYNAMICS, JACOBIAN_TRANSPOSE = 0, 1
LAWS = {"inverse_dynamics": INVERSE_DYNAMICS, "jacobian_transpose": JACOBIAN_TRANSPOSE}
ROBOTS = catalogue.robot_names()

D3, D9 = ctypes.c_double * 3, ctypes.c_double * 9


class Params(ctypes.Structure):
    _fields_ = [
        ("law", ctypes.c_int),
        ("K_d", D3),
        ("D_d", D3),
        ("Lambda_d", D3),
        ("Lambda_d_full", ctypes.c_int),
        ("Lambda_d_matrix", D9),
        ("K_p", D3),
        ("D_p", D3),
        ("K_o", ctypes.c_double),
        ("D_o", ctypes.c_double),
        ("D_null", ctypes.c_double),
    ]


class Law(ctypes.Structure):
    _fields_ = [
        ("law", ctypes.c_int),
        ("nv", ctypes.c_int),
        ("orientation", ctypes.c_int),
        ("null", ctypes.c_int),
        ("stiffness", D3),
        ("damping", D3),
        ("Lambda_inv", D9),
        ("K_o", ctypes.c_double),
        ("D_o", ctypes.c_double),
        ("D_null", ctypes.c_double),
    ]


class State(ctypes.Structure):
    _fields_ = [("held", ctypes.c_int), ("R0", D9), ("w_r", D3)]


class Dynamics(ctypes.Structure):
    _fields_ = [
        ("p", D3),
        ("R", D9),
        ("J", ctypes.c_double * (6 * MAX_JOINTS)),
        ("qd", ctypes.c_double * MAX_JOINTS),
        ("g", ctypes.c_double * MAX_JOINTS),
        ("Minv", ctypes.c_double * (MAX_JOINTS * MAX_JOINTS)),
        ("bias", D3),
    ]


class Output(ctypes.Structure):
    _fields_ = [("tau", ctypes.c_double * MAX_JOINTS), ("twist", ctypes.c_double * 6), ("a", D3)]


@pytest.fixture(scope="module")
def lib():
    lib = compile_library([NATIVE / "impedance.c", NATIVE / "rotation.c", NATIVE / "kernels.c"])
    ptr = ctypes.POINTER
    lib.impedance_init.argtypes = [ptr(Params), ctypes.c_int, ctypes.c_int, ptr(Law), ptr(State)]
    lib.impedance_init.argtypes += [ctypes.c_char_p, ctypes.c_size_t]
    lib.impedance_torque.argtypes = [ptr(Law), ptr(State), ptr(Dynamics), D3, D3, D3, ptr(Output)]
    lib.impedance_torque.argtypes += [ctypes.c_char_p, ctypes.c_size_t]
    lib.impedance_hold_orientation.argtypes = [ptr(State), D9]
    lib.impedance_track_orientation.argtypes = [ptr(State), D9, D3]
    lib.impedance_spd_solve.argtypes = [ptr(ctypes.c_double)] * 2 + [ctypes.c_int, ptr(ctypes.c_double)]
    return lib


def vec(ctype, values):
    return ctype(*np.asarray(values, dtype=float).reshape(-1).tolist())


def close(actual, expected, tol=1e-12) -> float:
    """|actual - expected| <= tol max(1, |expected|); returns the error over that scale."""
    actual, expected = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
    scale = max(1.0, float(np.abs(expected).max()))
    error = float(np.abs(actual - expected).max()) / scale
    assert error <= tol, (actual, expected)
    return error


class CLaw:
    """The C law with its state, called like the readable (numpy) twin."""

    def __init__(self, lib, law: str, nv: int, orientation: bool, **gains) -> None:
        self.lib, self.nv = lib, nv
        params = Params(law=LAWS[law])
        for name, value in gains.items():
            if name == "Lambda_d" and np.shape(value) == (3, 3):
                params.Lambda_d_full, params.Lambda_d_matrix = 1, vec(D9, value)
            elif name in ("K_o", "D_o", "D_null"):
                setattr(params, name, float(value))
            else:
                setattr(params, name, vec(D3, np.broadcast_to(value, (3,))))
        self.law, self.state, self.why = Law(), State(), ctypes.create_string_buffer(512)
        self.status = lib.impedance_init(params, nv, int(orientation), self.law, self.state, self.why, 512)

    def torque(self, dyn: Dynamics, y, y_dot, y_ddot) -> tuple[int, Output]:
        out = Output()
        args = (vec(D3, y), vec(D3, y_dot), vec(D3, y_ddot))
        status = self.lib.impedance_torque(self.law, self.state, dyn, *args, out, self.why, 512)
        return status, out


def dynamics(robot, q, qd) -> Dynamics:
    """p, R, J, qd, g, h, M^-1, Jdot_p qd of ``robot`` at (q, qd) by Pinocchio (g into ``g``; h in ``h``)."""
    model, data, frame = robot.model, robot.model.createData(), robot.end_effector_id
    nv = model.nv
    pin.forwardKinematics(model, data, q, qd, np.zeros(nv))
    bias = pin.getFrameClassicalAcceleration(model, data, frame, WORLD).linear
    J = pin.computeFrameJacobian(model, data, q, frame, WORLD)
    placement = pin.updateFramePlacement(model, data, frame)
    dyn = Dynamics(p=vec(D3, placement.translation), R=vec(D9, placement.rotation), bias=vec(D3, bias))
    dyn.J[: 6 * nv] = J.reshape(-1).tolist()
    dyn.qd[:nv] = list(qd)
    dyn.Minv[: nv * nv] = pin.computeMinverse(model, data, q).reshape(-1).tolist()
    dyn.gravity = pin.computeGeneralizedGravity(model, data, q).tolist()
    dyn.h = pin.nonLinearEffects(model, data, q, qd).tolist()
    return dyn


def with_effort(dyn: Dynamics, law: str) -> Dynamics:
    """dyn with g = gravity (Sec. V law) or h = C qd + g (eq. 10 law) in its ``g`` slot."""
    values = dyn.h if law == "inverse_dynamics" else dyn.gravity
    dyn.g[: len(values)] = values
    return dyn


def random_rotation(rng, angle: float | None = None) -> np.ndarray:
    axis = rng.standard_normal(3)
    angle = rng.uniform(0.0, np.pi) if angle is None else angle
    return pin.exp3(axis / np.linalg.norm(axis) * angle)


def rotation_angle(R: np.ndarray) -> float:
    return float(np.linalg.norm(pin.log3(R)))


def law_pair(lib, robot, law: str, rng, D_null: float, zero_gains: bool, full_lambda: bool):
    """(C, reference) laws with the same random gains (all zero with ``zero_gains``)."""

    def gains(high):
        return np.zeros(3) if zero_gains else rng.uniform(0.0, high, 3)

    K_o, D_o = (0.0, 0.0) if zero_gains else (rng.uniform(0.0, 80.0), rng.uniform(0.0, 8.0))
    orientation = not all(robot.prismatic)
    if law == "jacobian_transpose":
        K_p, D_p = gains(400.0), gains(60.0)
        ref = ReadableJacobianTransposePd(robot, K_p=K_p, D_p=D_p, K_o=K_o, D_o=D_o, D_null=D_null)
        kw = dict(K_p=K_p, D_p=D_p, K_o=K_o, D_o=D_o, D_null=D_null)
        return CLaw(lib, law, robot.nq, orientation, **kw), ref
    B = rng.standard_normal((3, 3))
    lam = B @ B.T + 0.5 * np.eye(3) if full_lambda else rng.uniform(0.3, 3.0, 3)
    kw = dict(K_d=gains(400.0), D_d=gains(60.0), Lambda_d=lam, K_o=K_o, D_o=D_o, D_null=D_null)
    return CLaw(lib, law, robot.nq, orientation, **kw), ReadableInverseDynamicsImpedance(robot, **kw)


WORST = {}  # the largest error seen per law, over max(1, |tau|)


@pytest.mark.parametrize("robot_name", ROBOTS)
@pytest.mark.parametrize("law", ["jacobian_transpose", "inverse_dynamics"])
def test_law_equals_the_numpy_reference(lib, robot_name, law):
    """Sec. V: tau = J_p^T (-K_p (p - y) - D (v - y_dot)) + g + J_w^T m_o + (I - J^T J^T+)(-D_null qd);
    eq. (10): tau = J_p^T Lambda_p (a - Jdot_p qd - J_p M^-1 tau_0) + tau_0 + h, a and (v, w) = J qd too.

    Random q (beyond the joint limits too), qd, references and gains (zero gains once); D_null 0 and > 0;
    Lambda_d diagonal and full; the orientation latched at the first call, held at a given R0 and
    tracked with w_r (orientation = dmp); a nominal payload of 0.6 kg.
    """
    rng = np.random.default_rng([ROBOTS.index(robot_name), len(law)])
    robot = load_robot(robot_name)
    for case in range(12):
        model_robot = nominal_model(robot, 0.6) if case % 4 == 3 else robot
        D_null = (0.0, 1.5, 12.0)[case % 3]
        c, ref = law_pair(lib, model_robot, law, rng, D_null, zero_gains=case == 5, full_lambda=case % 2 == 1)
        assert c.status == 0, c.why.value
        spread = 0.3 if case % 2 else 2.5  # near home, or far beyond the joint limits
        for k in range(5):
            q = robot.q_home + spread * rng.standard_normal(robot.nq)
            qd = rng.standard_normal(robot.nq) * (0.0 if k == 0 else 2.0)
            dyn = with_effort(dynamics(model_robot, q, qd), law)
            R = np.array(dyn.R).reshape(3, 3)
            y = np.array(dyn.p) + 0.1 * rng.standard_normal(3)
            y_dot, y_ddot = rng.standard_normal(3), 3.0 * rng.standard_normal(3)
            if k == 2:  # held at a given orientation
                R0 = random_rotation(rng, rng.uniform(0.0, 3.0)) @ R
                ref.hold_orientation(R0)
                c.lib.impedance_hold_orientation(c.state, vec(D9, R0))
            elif k == 4:  # tracked, with an angular velocity
                R_r, w_r = random_rotation(rng, rng.uniform(0.0, 3.0)) @ R, rng.standard_normal(3)
                ref.track_orientation(R_r, tuple(w_r))
                c.lib.impedance_track_orientation(c.state, vec(D9, R_r), vec(D3, w_r))
            elif ref.R0 is not None and rotation_angle(R @ ref.R0.T) > np.pi - 0.05:
                continue  # the latched R0 of an earlier q is nearly opposite this one
            ref.update(q, qd)
            expected = ref.torque(y, y_dot, y_ddot).copy()
            status, out = c.torque(dyn, y, y_dot, y_ddot)
            assert status == 0, c.why.value
            np.testing.assert_array_equal(dyn.p, ref.kin.p)  # the same Pinocchio quantities
            np.testing.assert_array_equal(np.reshape(dyn.R, (3, 3)), ref.kin.R)
            error = close(out.tau[: robot.nq], expected)
            WORST[law] = max(WORST.get(law, 0.0), error)
            close(out.twist, ref.kin.twist)
            if law == "inverse_dynamics":
                close(out.a, ref.a)
            assert bool(c.state.held) == (ref.R0 is not None)  # latched at the same call, or never
            if ref.R0 is not None:
                np.testing.assert_array_equal(np.reshape(c.state.R0, (3, 3)), ref.R0)
                np.testing.assert_array_equal(c.state.w_r, ref._w_r)


def test_report_worst_error():
    """Prints the worst relative torque error of the comparison above (run with -s to see it)."""
    print(f"worst |tau_C - tau_ref| / max(1, |tau_ref|): {WORST}")


def test_spd_solve_solves_and_gives_lapack_info(lib):
    """The Cholesky solve of dposv: x = A^-1 b, info = the order of the first leading minor that is not
    positive definite (scipy.linalg.lapack.dposv)."""
    from scipy.linalg.lapack import dposv

    rng = np.random.default_rng(13)
    x = np.zeros(6)
    for n in (3, 6):
        for _ in range(20):
            B = rng.standard_normal((n, n))
            A, b = B @ B.T + 0.1 * np.eye(n), rng.standard_normal(n)
            assert lib.impedance_spd_solve(pointer(A), pointer(b), n, pointer(x)) == 0
            close(x[:n], dposv(A, b)[1], 1e-10)
        for k in range(n):
            A = np.eye(n)
            A[k, k] = (-1.0, 0.0)[k % 2]  # the leading minor of order k + 1 fails
            info = dposv(A.copy(), np.ones(n))[2]
            assert info == k + 1
            assert lib.impedance_spd_solve(pointer(A), pointer(np.ones(n)), n, pointer(x)) == info
            A[k, k] = np.nan  # refused too (as the numba kernel; OpenBLAS's dposv returns NaNs, info 0)
            assert lib.impedance_spd_solve(pointer(A), pointer(np.ones(n)), n, pointer(x)) == k + 1


@pytest.mark.parametrize(
    "robot_name, law",
    [
        ("panda", "jacobian_transpose"),  # redundant: J J^T of the null-space term (6 x 6)
        ("xarm7", "jacobian_transpose"),
        ("panda", "inverse_dynamics"),  # Lambda_p^-1 (3 x 3)
        ("ur5", "inverse_dynamics"),
        ("cartesian3", "inverse_dynamics"),
    ],
)
def test_a_matrix_that_is_not_positive_definite_is_refused_in_the_same_words(lib, robot_name, law):
    """J J^T (Sec. V null-space term) or Lambda_p^-1 = J_p M^-1 J_p^T (eq. 10) singular: a Jacobian with
    one zero row k gives the Cholesky info k + 1, refused with the numpy law's ValueError message."""
    robot = load_robot(robot_name)
    rng = np.random.default_rng(14)
    for row in range(6 if law == "jacobian_transpose" else 3):
        c, ref = law_pair(lib, robot, law, rng, D_null=1.0, zero_gains=False, full_lambda=row == 1)
        q, qd = robot.q_home, np.zeros(robot.nq)  # qd = 0: the twist does not depend on J
        dyn = with_effort(dynamics(robot, q, qd), law)
        ref.update(q, qd)
        J = ref.kin.J.copy()
        J[row] = 0.0
        ref.kin.J = J
        dyn.J[: J.size] = J.reshape(-1).tolist()
        with pytest.raises(ValueError, match="not positive definite") as err:
            ref.torque(np.zeros(3), np.zeros(3), np.zeros(3))
        status, _ = c.torque(dyn, np.zeros(3), np.zeros(3), np.zeros(3))
        assert status == 1  # NATIVE_REFUSED
        assert c.why.value.decode() == str(err.value)
        assert str(err.value).endswith(f"info {row + 1}")


@pytest.mark.parametrize(
    "Lambda_d",
    [
        [[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],  # not symmetric
        [[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]],  # indefinite
        [[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]],  # singular
        [[1.0, 0.0, 0.0], [0.0, float("nan"), 0.0], [0.0, 0.0, 1.0]],
        [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, float("inf")]],
        [[-1.0, 0.0, 0.0], [0.0, 1e-05, 0.0], [0.0, 0.0, 0.1]],
    ],
)
def test_a_full_lambda_d_that_is_not_spd_is_refused_in_the_same_words(lib, Lambda_d):
    """Eq. (10)'s Lambda_d as a full 3 x 3 must be symmetric positive definite (_lambda_inverse)."""
    robot = load_robot("panda")
    with pytest.raises(ValueError, match="symmetric positive definite") as err:
        ReadableInverseDynamicsImpedance(robot, Lambda_d=np.array(Lambda_d))
    c = CLaw(lib, "inverse_dynamics", 7, True, Lambda_d=np.array(Lambda_d))
    assert c.status == 1
    assert c.why.value.decode() == str(err.value)


def test_a_full_lambda_d_is_inverted_and_a_diagonal_one_reciprocated(lib):
    """Lambda_d^-1 of eq. (10): np.linalg.inv of a full SPD 3 x 3, 1 / Lambda_d of a diagonal."""
    rng = np.random.default_rng(15)
    for _ in range(20):
        B = rng.standard_normal((3, 3))
        lam = B @ B.T + 0.2 * np.eye(3)
        c = CLaw(lib, "inverse_dynamics", 7, True, Lambda_d=lam)
        close(np.reshape(c.law.Lambda_inv, (3, 3)), np.linalg.inv(lam))
    diag = rng.uniform(0.1, 5.0, 3)
    c = CLaw(lib, "inverse_dynamics", 7, True, Lambda_d=diag)
    np.testing.assert_array_equal(np.reshape(c.law.Lambda_inv, (3, 3)), np.diag(1.0 / diag))


def test_a_joint_count_out_of_range_is_refused(lib):
    """No numpy counterpart (numpy has no fixed sizes): nv from 1 to IMPEDANCE_MAX_JOINTS."""
    for nv in (0, MAX_JOINTS + 1):
        c = CLaw(lib, "jacobian_transpose", nv, True)
        assert c.status == 1
        assert c.why.value.decode() == f"the impedance law takes 1 to {MAX_JOINTS} joints, got {nv}"
