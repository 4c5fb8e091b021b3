"""The compiled impedance laws, log3, quaternion helpers and controller outputs against their references.

References: ``pinocchio.log3``; ``fmu_sources.dmp.quaternion.from_matrix`` / ``rotation_vector``;
``fmu_sources.cores.impedance.ReadableJacobianTransposePd`` / ``ReadableInverseDynamicsImpedance`` (numpy,
LAPACK dposv); the controller's outputs assembled from those. Random states and parameters from
seeded generators; torques to 1e-12 relative to max(1, |tau|).

Relative orientations are kept away from pi (more than 0.05 rad): there the rotation vector's axis
is ill-conditioned (1 / sin theta), so one rounding of R R0^T moves log3 by more than 1e-12 in any
two implementations (the compiled log3 itself is checked near pi against pin.log3 below).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from fmu_sources.compiled import impedance as kernels
from fmu_sources.compiled import quaternion as compiled_quaternion
from fmu_sources.compiled import rotation
from fmu_sources.cores.controller import ControllerCore, nominal_model
from fmu_sources.cores.impedance import (
    InverseDynamicsImpedance,
    JacobianTransposePd,
    ReadableInverseDynamicsImpedance,
    ReadableJacobianTransposePd,
)
from fmu_sources.dmp import quaternion
from plant.robots import load_robot

WORLD = pin.LOCAL_WORLD_ALIGNED
#: a redundant arm (panda, xarm7: 7 joints), a non-redundant one with orientation (ur5), prismatic only (cartesian3)
ROBOTS = ("panda", "cartesian3", "ur5", "xarm7")


def close(actual, expected, tol=1e-12) -> None:
    """|actual - expected| <= tol max(1, |expected|) (relative, or absolute on values of order 1)."""
    actual, expected = np.asarray(actual), np.asarray(expected)
    scale = max(1.0, float(np.abs(expected).max()))
    assert np.abs(actual - expected).max() <= tol * scale, (actual, expected)


def random_rotation(rng, angle: float | None = None, axis=None) -> np.ndarray:
    axis = rng.standard_normal(3) if axis is None else np.asarray(axis, dtype=float)
    angle = rng.uniform(0.0, np.pi) if angle is None else angle
    return pin.exp3(axis / np.linalg.norm(axis) * angle)


def rotation_angle(R: np.ndarray) -> float:
    return float(np.linalg.norm(pin.log3(R)))


# ---- log3 and the quaternion helpers ----------------------------------------------------------------
def log3_cases():
    """Rotation matrices: generic, near 0 and exactly 0, near pi and exactly pi (coordinate and
    random axes, both branches of Pinocchio's near-pi formula), slightly non-orthogonal, C and F order."""
    rng = np.random.default_rng(11)
    cases = [np.eye(3)]
    for axis in np.vstack([np.eye(3), -np.eye(3), rng.standard_normal((6, 3))]):
        cases.append(random_rotation(rng, np.pi, axis))
    for _ in range(60):
        cases.append(random_rotation(rng))
        cases.append(random_rotation(rng, 10.0 ** rng.uniform(-14, -1)))
        cases.append(random_rotation(rng, np.pi - 10.0 ** rng.uniform(-12, -1)))
    for R in list(cases[:80]):
        cases.append(R + 1e-9 * rng.standard_normal((3, 3)))  # log3 renormalises
    return [np.asfortranarray(R) if i % 2 else np.ascontiguousarray(R) for i, R in enumerate(cases)]


def test_log3_equals_pinocchio_log3_including_near_0_and_pi():
    out = np.zeros(3)
    for R in log3_cases():
        rotation.log3_into(R, out)
        close(out, pin.log3(R))
    near_pi = [R for R in log3_cases() if (np.trace(R) - 1.0) / 2.0 < -1.0 + 6.06e-6]
    near_0 = [R for R in log3_cases() if rotation_angle(R) < 6.06e-6]
    assert len(near_pi) >= 12 and len(near_0) >= 5  # both expansions were exercised


def test_quaternion_twins_are_bit_equal_to_the_quaternion_module():
    rng = np.random.default_rng(12)
    for R in log3_cases():  # every pivot of Shepperd's method (near pi about x, y, z)
        np.testing.assert_array_equal(compiled_quaternion.from_matrix(R), quaternion.from_matrix_readable(R))
    for k in range(200):
        a = quaternion.normalise(tuple(rng.standard_normal(4)))
        b = a if k % 10 == 0 else quaternion.normalise(tuple(rng.standard_normal(4)))
        np.testing.assert_array_equal(compiled_quaternion.rotation_vector(a, b), quaternion.rotation_vector(a, b))


# ---- the Cholesky solve ---------------------------------------------------------------------------
def test_spd_solve_solves_and_flags_a_matrix_that_is_not_positive_definite():
    rng = np.random.default_rng(13)
    buf = np.zeros(kernels.buffer_size(7))
    for n in (3, 6):
        for _ in range(20):
            B = rng.standard_normal((n, n))
            A, b = B @ B.T + 0.1 * np.eye(n), rng.standard_normal(n)
            buf[kernels.MATRIX : kernels.MATRIX + n * n] = A.reshape(-1)
            buf[kernels.WRENCH : kernels.WRENCH + n] = b
            assert kernels.spd_solve(buf, n, kernels.WRENCH) == 0
            close(buf[kernels.SOLUTION : kernels.SOLUTION + n], np.linalg.solve(A, b), 1e-10)
        A = np.eye(n)
        A[n - 1, n - 1] = -1.0  # indefinite: the last leading minor fails
        buf[kernels.MATRIX : kernels.MATRIX + n * n] = A.reshape(-1)
        assert kernels.spd_solve(buf, n, kernels.WRENCH) == n
        buf[kernels.MATRIX : kernels.MATRIX + n * n] = 0.0  # singular
        assert kernels.spd_solve(buf, n, kernels.WRENCH) == 1


# ---- the laws ---------------------------------------------------------------------------------------
def law_pair(robot, name: str, rng, D_null: float, zero_gains: bool):
    """(compiled, reference) laws with the same random gains (all zero with ``zero_gains``)."""

    def gains(high, size=3):
        return np.zeros(size) if zero_gains else rng.uniform(0.0, high, size)

    K_o, D_o = (0.0, 0.0) if zero_gains else (rng.uniform(0.0, 80.0), rng.uniform(0.0, 8.0))
    if name == "jacobian_transpose":
        kw = dict(K_p=gains(400.0), D_p=gains(60.0), K_o=K_o, D_o=D_o, D_null=D_null)
        return JacobianTransposePd(robot, **kw), ReadableJacobianTransposePd(robot, **kw)
    B = rng.standard_normal((3, 3))
    lam = B @ B.T + 0.5 * np.eye(3) if rng.uniform() < 0.5 else rng.uniform(0.3, 3.0, 3)
    kw = dict(K_d=gains(400.0), D_d=gains(60.0), Lambda_d=lam, K_o=K_o, D_o=D_o, D_null=D_null)
    return InverseDynamicsImpedance(robot, **kw), ReadableInverseDynamicsImpedance(robot, **kw)


def away_from_pi(rng, R: np.ndarray) -> np.ndarray:
    """A random orientation within 3 rad of R (relative rotation away from pi, module docstring)."""
    return random_rotation(rng, rng.uniform(0.0, 3.0)) @ R


@pytest.mark.parametrize("robot_name", ROBOTS)
@pytest.mark.parametrize("law_name", ["jacobian_transpose", "inverse_dynamics"])
def test_compiled_law_equals_the_numpy_reference(robot_name, law_name):
    """Random q (beyond the joint limits too), qd, references and gains; D_null 0 and > 0, zero gains;
    the orientation latched at the first call, held at a given R0 and tracked with w_r; a payload."""
    rng = np.random.default_rng([ROBOTS.index(robot_name), len(law_name)])
    robot = load_robot(robot_name)
    for case in range(24):
        model_robot = nominal_model(robot, 0.6) if case % 4 == 3 else robot
        law, ref = law_pair(model_robot, law_name, rng, D_null=(0.0, 1.5, 12.0)[case % 3], zero_gains=case % 8 == 5)
        spread = 0.3 if case % 2 else 2.5  # near home, or far beyond the joint limits
        for k in range(6):
            q = robot.q_home + spread * rng.standard_normal(robot.nq)
            qd = rng.standard_normal(robot.nq) * (0.0 if k == 0 else 2.0)
            p, R = (x.copy() for x in law.kin.pose(q))
            y, y_dot, y_ddot = p + 0.1 * rng.standard_normal(3), rng.standard_normal(3), 3.0 * rng.standard_normal(3)
            if k == 2:  # held at a given orientation
                R0 = away_from_pi(rng, R)
                law.hold_orientation(R0)
                ref.hold_orientation(R0)
            elif k == 4:  # tracked, with an angular velocity
                R_r, w_r = away_from_pi(rng, R), rng.standard_normal(3)
                law.track_orientation(R_r, w_r)
                ref.track_orientation(R_r, tuple(w_r))
            elif ref.R0 is not None and rotation_angle(R @ ref.R0.T) > np.pi - 0.05:
                continue  # the latched R0 of an earlier q is nearly opposite this one
            law.update(q, qd)
            ref.update(q, qd)
            np.testing.assert_array_equal(law.kin.p, ref.kin.p)
            np.testing.assert_array_equal(law.kin.R, ref.kin.R)
            tau = law.torque(y, y_dot, y_ddot).copy()
            expected = ref.torque(y, y_dot, y_ddot).copy()
            close(tau, expected)
            close(law.kin.twist, ref.kin.twist)
            assert (law.R0 is None) == (ref.R0 is None)  # latched at the same call (or never: no orientation)
            if ref.R0 is not None:
                np.testing.assert_array_equal(law.R0, ref.R0)
            if law_name == "inverse_dynamics":
                close(law.a, ref.a)
        law.reset()
        assert law.R0 is None


@pytest.mark.parametrize("law_name", ["jacobian_transpose", "inverse_dynamics"])
def test_a_matrix_that_is_not_positive_definite_is_a_value_error(law_name):
    robot = load_robot("panda")
    rng = np.random.default_rng(14)
    law, ref = law_pair(robot, law_name, rng, D_null=1.0, zero_gains=False)
    q = robot.q_home
    for each in (law, ref):
        each.update(q, np.zeros(7))
        each.kin.J = np.zeros((6, 7), order="F")  # a rank-deficient Jacobian: J J^T = 0 (and J_p M^-1 J_p^T)
        with pytest.raises(ValueError, match="not positive definite"):
            each.torque(np.zeros(3), np.zeros(3), np.zeros(3))


@pytest.mark.parametrize("payload", [0.0, 0.6])
def test_prismatic_arm_constants_are_exactly_what_pinocchio_returns(payload):
    """On cartesian3 J, g, h = C qd + g, M^-1 and Jdot_p qd are the same bits at every (q, qd), and the
    placement by forward kinematics equals computeFrameJacobian's: the laws' constant path is exact."""
    robot = nominal_model(load_robot("cartesian3"), payload)
    law = InverseDynamicsImpedance(robot)
    assert law.kin.constant and not law.kin.orientation
    model, frame = robot.model, robot.end_effector_id
    data, fk = model.createData(), model.createData()
    rng = np.random.default_rng(15)
    for _ in range(200):
        q = rng.uniform(-3.0, 3.0, 3) * 10.0 ** rng.uniform(-3, 1)
        qd = rng.standard_normal(3) * 10.0 ** rng.uniform(-3, 2)
        np.testing.assert_array_equal(pin.computeFrameJacobian(model, data, q, frame, WORLD), law.kin.J)
        placement = pin.updateFramePlacement(model, data, frame)
        np.testing.assert_array_equal(pin.computeGeneralizedGravity(model, data, q), law._h)
        np.testing.assert_array_equal(pin.nonLinearEffects(model, data, q, qd), law._h)
        np.testing.assert_array_equal(pin.computeMinverse(model, data, q), law._m_inv)
        pin.forwardKinematics(model, data, q, qd, np.zeros(3))
        np.testing.assert_array_equal(pin.getFrameClassicalAcceleration(model, data, frame, WORLD).linear, law._bias)
        law.update(q, qd)
        np.testing.assert_array_equal(law.kin.p, placement.translation)
        np.testing.assert_array_equal(law.kin.R, placement.rotation)
        pin.forwardKinematics(model, fk, q)
        np.testing.assert_array_equal(pin.updateFramePlacement(model, fk, frame).translation, placement.translation)


def test_pose_leaves_the_measured_state_alone():
    law = JacobianTransposePd(load_robot("panda"))
    law.update(law.robot.q_home, np.zeros(7))
    p, R = law.kin.p.copy(), law.kin.R.copy()
    other_p, _ = law.kin.pose(law.robot.q_home + 0.3)
    assert np.abs(other_p - p).max() > 1e-3
    np.testing.assert_array_equal(law.kin.p, p)
    np.testing.assert_array_equal(law.kin.R, R)


# ---- the controller's outputs ---------------------------------------------------------------------------
def reference_outputs(core: ControllerCore, ref_law, q, qd) -> np.ndarray:
    """The outputs as assembled before the compiled cycle: the reference law at the same R0 (w_r), the
    DMP's evaluation of the core's last outputs() call, q_r and e_o by the quaternion module."""
    dmp, n = core.dmp, core.n
    R = core.law.kin.pose(q)[1]
    if core.pose is None:
        ref_law.hold_orientation(core.law.R0)
        q_r = quaternion.from_matrix(core.law.R0)
        e_o = quaternion.rotation_vector(quaternion.from_matrix(R), q_r)
    else:
        ori = core.pose.dmp
        ref_law.track_orientation(quaternion.to_matrix(ori.q_r), ori.omega_r)
        q_r, e_o = ori.q_r, ori.e_o
    ref_law.update(q, qd)
    tau = ref_law.torque(dmp.y, dmp.y_dot, dmp.y_ddot)
    expected = [*tau, *ref_law.kin.p, *ref_law.kin.v, *dmp.y, *dmp.y_d, *dmp.e, dmp.phase, dmp.tau_a, *q_r, *e_o]
    assert len(expected) == n + 24
    return np.array(expected)


CONTROLLERS = [
    ("panda", {}),  # Jacobian transpose, hold
    ("panda", {"law": "inverse_dynamics", "D_null": 0.0}),
    ("cartesian3", {}),  # inverse dynamics, prismatic
    ("cartesian3", {"law": "jacobian_transpose"}),
    ("ur5", {"law": "inverse_dynamics", "orientation": "dmp", "g_o": (0.95, 0.1, -0.2, 0.2)}),
    ("xarm7", {"orientation": "dmp", "g_o": (0.9, 0.3, 0.0, 0.1)}),
]


@pytest.mark.parametrize(("robot_name", "params"), CONTROLLERS)
def test_controller_outputs_equal_the_reference_assembly(robot_name, params):
    """Outputs of ControllerCore along a perturbed run (q, qd random around a moving posture) against
    the reference law + quaternion module; the held R0 follows q until the first step, then stays."""
    robot = load_robot(robot_name)
    core = ControllerCore(robot_name, {"tau_dmp": 2.0, **params})
    law_name = core.law_name
    ref_cls = ReadableJacobianTransposePd if law_name == "jacobian_transpose" else ReadableInverseDynamicsImpedance
    law = core.law
    if law_name == "jacobian_transpose":
        ref_law = ref_cls(core.robot, law.K_p, law.D_p, law.K_o, law.D_o, law.D_null)
    else:
        ref_law = ref_cls(core.robot, law.K_d, law.D_d, law.Lambda_d, law.K_o, law.D_o, law.D_null)
    rng = np.random.default_rng(16)
    n = core.n
    y = np.zeros(n + 24)
    before = []
    for k in range(300):
        q = robot.q_home + 0.05 * np.sin(0.01 * k) + 0.02 * rng.standard_normal(n)
        qd = 0.3 * rng.standard_normal(n)
        u = np.concatenate([q, qd])
        core.outputs(k * 1e-3, u, y)
        close(y, reference_outputs(core, ref_law, q, qd))
        if k < 2:  # before the start latch: the held orientation is the current one
            before.append(y[n + 17 : n + 21].copy())
            if core.pose is None:
                np.testing.assert_array_equal(y[n + 17 : n + 21], quaternion.from_matrix(core.law.kin.R))
                assert np.abs(y[n + 21 :]).max() < 1e-15  # e_o = 2 log(q q^-1): zero to rounding
            if k == 0:
                continue  # a second outputs() call at another q, then the first step
        core.step(k * 1e-3, 1e-3, u)
    if core.pose is None and law.kin.orientation:
        assert np.abs(before[1] - before[0]).max() > 0.0
        np.testing.assert_array_equal(y[n + 17 : n + 21], before[1])  # latched at the first step
        assert np.abs(y[n + 21 :]).max() > 1e-4
