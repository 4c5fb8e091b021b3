"""The arm's rigid-body dynamics as plain C99, generated at build time from its Pinocchio model.

:func:`generate` writes ``<robot>_dynamics.c``, which implements every function of
``plant/native/dynamics.h``, and ``dynamics_size.h`` (``DYN_NQ``). The C needs nothing but libm
and holds no state: every function is pure, its work in local variables.

How: the model's data is read from Pinocchio (:func:`arm_data`: joint placements, inertias, joint
types and axes, the end-effector frame, gravity, parents); Featherstone's recursive algorithms
are written here over casadi ``SX`` expressions (Pinocchio's Python module has no
``pinocchio.casadi``), and casadi's ``CodeGenerator`` emits each function's body. Of that C only
the body is kept (casadi's wrappers and helpers are external symbols): it becomes a ``static``
function under a ``dyn_*`` wrapper, so nothing but the ``dyn_*`` functions is external.

    dyn_aba       qdd = M^-1 (tau - h)       Articulated-Body Algorithm (Featherstone, RBDA Table 7.1)
    dyn_minverse  M^-1                       ABA's inertia pass once, then its bias and acceleration
                                             passes for unit torques at zero velocity and gravity
                                             (Pinocchio's computeMinverse computes the same columns)
    dyn_gravity   g(q)                       Recursive Newton-Euler Algorithm (RBDA Table 5.1), qd = qdd = 0
    dyn_nonlinear h(q, qd) = C(q, qd) qd + g  RNEA at qdd = 0
    dyn_frame     oMf = oMi(parent) iMf      forward kinematics
    dyn_jacobian  J (LOCAL_WORLD_ALIGNED)    column j: joint j's motion axis in world axes, at the frame origin
    dyn_bias      (J_p qd)'                  the frame's classical acceleration at qdd = 0, world axes

The model is the one the Python plant uses (``plant.robots.load_robot``: locked joints removed by
``pin.buildReducedModel``); ``payload_mass`` stays symbolic: a point mass at the end-effector
frame's origin, added to the inertia of the frame's parent joint (``plant.robots.add_payload``).
Joints: revolute or prismatic, about x, y, z or any axis (Pinocchio's RX..PZ, RevoluteUnaligned,
PrismaticUnaligned); any other joint is a ValueError naming it. A URDF's ``continuous`` joints are
revolute here already (``plant.robots.read_urdf``).

Conventions (Pinocchio's): spatial motion (v, w) and force (f, n), linear part first; a placement
(R, p) maps child coordinates to parent ones, x_parent = R x_child + p; the rigid-body inertia about
a body's origin is [[m 1, -[h]x], [[h]x, I_O]] with h = m c and I_O = I_c + m ([c]x)^T [c]x.

The generated files are cached under ``$DMP_COSIM_CACHE/native/`` (else
``$XDG_CACHE_HOME/dmp-cosim/native/``, default ``~/.cache``), in a folder named after a hash of
the model's data, of this file and of casadi's version, written atomically; an unwritable cache
only costs the generation time.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from plant.robots import RobotModel

SX = ca.SX
#: a spatial motion (v, w) or force (f, n): two 3 x 1 SX
Spatial = tuple[SX, SX]
#: a placement (R 3 x 3, p 3 x 1): child coordinates to parent, x_parent = R x_child + p
Placement = tuple[SX, SX]

_ALIGNED = re.compile(r"JointModel([RP])([XYZ])")
_UNIT = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}


# --- the model's data -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Joint:
    """One 1-DoF joint of the model and the body it carries, in the joint's frame."""

    name: str
    parent: int  # index of the parent joint in ArmData.joints, -1 for the root (Pinocchio's universe)
    prismatic: bool
    axis: np.ndarray  # unit axis of the motion, joint frame
    rotation: np.ndarray  # jointPlacement: R and p of the joint frame in its parent's at q = 0
    translation: np.ndarray
    mass: float  # the body's inertia (model.inertias): mass, centre of mass, inertia about it
    lever: np.ndarray
    inertia: np.ndarray
    armature: float  # added to ABA's D = S^T U (Pinocchio's model.armature)


@dataclass(frozen=True)
class ArmData:
    """What the generated C is made of: the joints in Pinocchio's order (q index = position in
    ``joints``), gravity, and the controlled frame on joint ``frame_joint`` at (frame_rotation,
    frame_translation)."""

    name: str
    joints: tuple[Joint, ...]
    gravity: np.ndarray  # linear gravity, world (model.gravity.linear)
    frame_joint: int
    frame_rotation: np.ndarray
    frame_translation: np.ndarray

    @property
    def nq(self) -> int:
        return len(self.joints)


def _kind(joint, name: str) -> tuple[bool, np.ndarray]:
    """(prismatic, axis) of a Pinocchio joint; ValueError naming it when it is not 1-DoF revolute or prismatic."""
    kind = joint.shortname()
    aligned = _ALIGNED.fullmatch(kind)
    if aligned:
        return aligned.group(1) == "P", np.array(_UNIT[aligned.group(2)])
    if kind in ("JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"):
        return kind == "JointModelPrismaticUnaligned", np.array(joint.extract().axis, dtype=float)
    unbounded = joint.nq == 2 and joint.nv == 1  # Pinocchio's continuous joint: (cos q, sin q)
    continuous = " (a continuous joint: plant.robots.read_urdf reads it as revolute)" if unbounded else ""
    raise ValueError(
        f"joint {name!r} ({kind}, {joint.nq} positions, {joint.nv} velocities) is not supported by the generated "
        f"C dynamics{continuous}: only 1-DoF revolute or prismatic joints, about x, y, z or any fixed axis"
    )


def arm_data(robot: RobotModel) -> ArmData:
    """The data of ``robot.model`` (as given: locked joints already removed) the C is generated from;
    ValueError naming a joint that is not 1-DoF revolute or prismatic."""
    model = robot.model
    joints = []
    for i in range(1, model.njoints):
        name = model.names[i]
        prismatic, axis = _kind(model.joints[i], name)
        if model.joints[i].idx_q != i - 1 or model.joints[i].idx_v != i - 1:
            raise ValueError(f"joint {name!r}: q index {model.joints[i].idx_q}, expected {i - 1}")
        placement, body = model.jointPlacements[i], model.inertias[i]
        joints.append(
            Joint(
                name=name,
                parent=model.parents[i] - 1,
                prismatic=prismatic,
                axis=axis,
                rotation=np.array(placement.rotation),
                translation=np.array(placement.translation),
                mass=float(body.mass),
                lever=np.array(body.lever),
                inertia=np.array(body.inertia),
                armature=float(model.armature[i - 1]),
            )
        )
    frame = model.frames[robot.end_effector_id]
    if frame.parentJoint == 0:
        raise ValueError(f"robot {robot.name!r}: frame {frame.name!r} is on the root body, no joint moves it")
    return ArmData(
        name=robot.name,
        joints=tuple(joints),
        gravity=np.array(model.gravity.linear),
        frame_joint=frame.parentJoint - 1,
        frame_rotation=np.array(frame.placement.rotation),
        frame_translation=np.array(frame.placement.translation),
    )


def data_digest(arm: ArmData) -> str:
    """sha256 of the arm's data (every float exactly, as hex), of this file and of casadi's version (16 hex digits)."""

    def exact(value):
        if isinstance(value, np.ndarray):
            return [float(x).hex() for x in value.ravel()]
        return float(value).hex() if isinstance(value, float) else value

    joints = [{k: exact(v) for k, v in vars(j).items()} for j in arm.joints]
    doc = {k: exact(v) for k, v in vars(arm).items() if k != "joints"}
    digest = hashlib.sha256(json.dumps([doc, joints], sort_keys=True).encode())
    digest.update(Path(__file__).read_bytes())
    digest.update(ca.__version__.encode())
    return digest.hexdigest()[:16]


# --- spatial algebra over SX ------------------------------------------------------------------------


def _const(array) -> SX:
    """A numeric array as SX constants (their zeros and ones simplify away in products)."""
    return SX(ca.DM(np.asarray(array, dtype=float)))


def _skew(v: SX) -> SX:
    """[v]x, the matrix of the cross product v x ."""
    return ca.vertcat(
        ca.horzcat(0, -v[2], v[1]),
        ca.horzcat(v[2], 0, -v[0]),
        ca.horzcat(-v[1], v[0], 0),
    )


def _joint_rotation(axis: np.ndarray, c: SX, s: SX) -> SX:
    """R_j(q) of a revolute joint: the aligned axes written out, any other by Rodrigues'
    c 1 + s [a]x + (1 - c) a a^T (Pinocchio's toRotationMatrix)."""
    x, y, z = (float(a) for a in axis)
    if (x, y, z) == _UNIT["X"]:
        return ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, c, -s), ca.horzcat(0, s, c))
    if (x, y, z) == _UNIT["Y"]:
        return ca.vertcat(ca.horzcat(c, 0, s), ca.horzcat(0, 1, 0), ca.horzcat(-s, 0, c))
    if (x, y, z) == _UNIT["Z"]:
        return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))
    a = _const(axis)
    return c * SX.eye(3) + s * _skew(a) + (1 - c) * (a @ a.T)


def _joint_placement(joint: Joint, q: SX) -> Placement:
    """liMi = jointPlacement * M_j(q): the joint's frame in its parent's (RBDA's X_J X_T)."""
    R0, p0 = _const(joint.rotation), _const(joint.translation)
    if joint.prismatic:
        return R0, p0 + R0 @ (_const(joint.axis) * q)
    return R0 @ _joint_rotation(joint.axis, ca.cos(q), ca.sin(q)), p0


def _compose(a: Placement, b: Placement) -> Placement:
    """a * b = (R_a R_b, R_a p_b + p_a)."""
    return a[0] @ b[0], a[0] @ b[1] + a[1]


def _motion_to_child(M: Placement, m: Spatial) -> Spatial:
    """iX_lambda m: a motion in parent coordinates seen in the child's, (R^T (v - p x w), R^T w)."""
    R, p = M
    v, w = m
    return R.T @ (v - ca.cross(p, w)), R.T @ w


def _force_to_parent(M: Placement, f: Spatial) -> Spatial:
    """lambda X_i^* f: a force in child coordinates seen in the parent's, (R f, R n + p x R f)."""
    R, p = M
    force = R @ f[0]
    return force, R @ f[1] + ca.cross(p, force)


def _add(a: Spatial, b: Spatial) -> Spatial:
    return a[0] + b[0], a[1] + b[1]


def _motion_cross(a: Spatial, b: Spatial) -> Spatial:
    """a x b (spatial motion cross product) = (w_a x v_b + v_a x w_b, w_a x w_b)."""
    return ca.cross(a[1], b[0]) + ca.cross(a[0], b[1]), ca.cross(a[1], b[1])


def _force_cross(a: Spatial, f: Spatial) -> Spatial:
    """a x* f (spatial force cross product) = (w x f, w x n + v x f)."""
    return ca.cross(a[1], f[0]), ca.cross(a[1], f[1]) + ca.cross(a[0], f[0])


def _stack(m: Spatial) -> SX:
    return ca.vertcat(m[0], m[1])


def _split(x: SX) -> Spatial:
    return x[0:3], x[3:6]


def _symmetric(A: SX) -> SX:
    """A's upper triangle mirrored (so that both triangles are the same expressions)."""
    n = A.shape[0]
    return ca.vertcat(*(ca.horzcat(*(A[min(i, j), max(i, j)] for j in range(n))) for i in range(n)))


def _body_inertia(arm: ArmData, i: int, payload_mass: SX) -> SX:
    """The body's 6 x 6 spatial inertia about joint i's origin, [[m 1, -[h]x], [[h]x, I_O]], the
    payload included when the frame is on joint i: a point mass m_p at the frame origin r adds
    (m_p, m_p r, m_p ([r]x)^T [r]x), linear in m_p (plant.robots.add_payload)."""
    joint = arm.joints[i]
    c = joint.lever
    m = SX(joint.mass)
    h = _const(joint.mass * c)
    I_O = _const(joint.inertia + joint.mass * (c @ c * np.eye(3) - np.outer(c, c)))
    if i == arm.frame_joint:
        r = arm.frame_translation
        m = m + payload_mass
        h = h + payload_mass * _const(r)
        I_O = I_O + payload_mass * _const(r @ r * np.eye(3) - np.outer(r, r))
    H = _skew(h)
    return _symmetric(ca.vertcat(ca.horzcat(m * SX.eye(3), -H), ca.horzcat(H, I_O)))


def _inertia_to_parent(M: Placement, inertia: SX) -> SX:
    """lambda X_i^* I iX_lambda: a 6 x 6 (articulated) inertia in child coordinates seen in the
    parent's. With blocks [[A, B], [B^T, C]] rotated to parent axes (R A R^T, R B R^T, R C R^T) and
    P = [p]x: A' = A, B' = B - A P, C' = C + P B + (P B)^T - P A P."""
    R, p = M
    A = R @ inertia[0:3, 0:3] @ R.T
    B = R @ inertia[0:3, 3:6] @ R.T
    C = R @ inertia[3:6, 3:6] @ R.T
    P = _skew(p)
    PB = P @ B
    out = ca.vertcat(ca.horzcat(A, B - A @ P), ca.horzcat((B - A @ P).T, C + PB + PB.T - P @ A @ P))
    return _symmetric(out)


def _subspace(joint: Joint) -> SX:
    """S: the joint's motion subspace, (axis, 0) prismatic, (0, axis) revolute (6 x 1, constant)."""
    zero = np.zeros(3)
    return _const(np.concatenate([joint.axis, zero] if joint.prismatic else [zero, joint.axis]))


# --- the algorithms ---------------------------------------------------------------------------------


def _placements(arm: ArmData, q: SX) -> list[Placement]:
    """liMi for every joint."""
    return [_joint_placement(joint, q[i]) for i, joint in enumerate(arm.joints)]


def _world_placements(arm: ArmData, local: list[Placement]) -> list[Placement]:
    """oMi = oM_lambda(i) liMi (forward kinematics)."""
    world: list[Placement] = []
    for i, joint in enumerate(arm.joints):
        world.append(local[i] if joint.parent < 0 else _compose(world[joint.parent], local[i]))
    return world


def _frame_placement(arm: ArmData, world: list[Placement]) -> Placement:
    """oMf = oMi(parent) iMf."""
    return _compose(world[arm.frame_joint], (_const(arm.frame_rotation), _const(arm.frame_translation)))


def _motions(arm: ArmData, local: list[Placement], qd: SX, a_root: Spatial) -> tuple[list[Spatial], list[Spatial]]:
    """Velocities and accelerations at qdd = 0 (RNEA's forward pass):
    v_i = iX_lambda v_lambda + S_i qd_i, a_i = iX_lambda a_lambda + v_i x S_i qd_i, v_0 = 0, a_0 = a_root."""
    zero = (SX.zeros(3), SX.zeros(3))
    v: list[Spatial] = []
    a: list[Spatial] = []
    for i, joint in enumerate(arm.joints):
        v_parent, a_parent = (zero, a_root) if joint.parent < 0 else (v[joint.parent], a[joint.parent])
        vj = _split(_subspace(joint) * qd[i])
        v.append(_add(_motion_to_child(local[i], v_parent), vj))
        a.append(_add(_motion_to_child(local[i], a_parent), _motion_cross(v[i], vj)))
    return v, a


def _rnea(arm: ArmData, q: SX, qd: SX, payload_mass: SX) -> SX:
    """tau = RNEA(q, qd, qdd = 0) with gravity (RBDA Table 5.1): a_0 = -g, f_i = I_i a_i + v_i x* I_i v_i,
    tau_i = S_i^T f_i, f_lambda += lambda X_i^* f_i."""
    local = _placements(arm, q)
    v, a = _motions(arm, local, qd, (_const(-arm.gravity), SX.zeros(3)))
    f = []
    for i in range(arm.nq):
        inertia = _body_inertia(arm, i, payload_mass)
        momentum = _split(inertia @ _stack(v[i]))
        f.append(_add(_split(inertia @ _stack(a[i])), _force_cross(v[i], momentum)))
    tau = [SX(0)] * arm.nq
    for i in reversed(range(arm.nq)):
        joint = arm.joints[i]
        tau[i] = ca.dot(_subspace(joint), _stack(f[i]))
        if joint.parent >= 0:
            f[joint.parent] = _add(f[joint.parent], _force_to_parent(local[i], f[i]))
    return ca.vertcat(*tau)


@dataclass
class _Articulated:
    """ABA's inertia pass: per joint liMi, U_i = IA_i S_i, D_i^-1 and Ia_i = IA_i - U_i D_i^-1 U_i^T."""

    local: list[Placement]
    U: list[SX]
    Dinv: list[SX]
    Ia: list[SX]


def _articulated(arm: ArmData, q: SX, payload_mass: SX) -> _Articulated:
    """Articulated-body inertias, leaves to root (RBDA Table 7.1, second pass, inertia part):
    IA_i = I_i + sum over children lambda X_c^* Ia_c cX_lambda, U_i = IA_i S_i, D_i = S_i^T U_i + armature."""
    local = _placements(arm, q)
    IA = [_body_inertia(arm, i, payload_mass) for i in range(arm.nq)]
    U, Dinv, Ia = [SX(0)] * arm.nq, [SX(0)] * arm.nq, [SX(0)] * arm.nq
    for i in reversed(range(arm.nq)):
        joint = arm.joints[i]
        S = _subspace(joint)
        U[i] = IA[i] @ S
        Dinv[i] = 1.0 / (ca.dot(S, U[i]) + joint.armature)
        Ia[i] = _symmetric(IA[i] - U[i] @ U[i].T * Dinv[i])
        if joint.parent >= 0:
            IA[joint.parent] = IA[joint.parent] + _inertia_to_parent(local[i], Ia[i])
    return _Articulated(local, U, Dinv, Ia)


def _aba_solve(arm: ArmData, art: _Articulated, pA: list[SX], c: list[SX], tau: list[SX], a_root: SX) -> SX:
    """ABA's bias pass (u_i = tau_i - S_i^T pA_i, pa = pA_i + Ia_i c_i + U_i D_i^-1 u_i,
    pA_lambda += lambda X_i^* pa) and acceleration pass (a'_i = iX_lambda a_lambda + c_i,
    qdd_i = D_i^-1 (u_i - U_i^T a'_i), a_i = a'_i + S_i qdd_i), RBDA Table 7.1."""
    pA = list(pA)
    u = [SX(0)] * arm.nq
    for i in reversed(range(arm.nq)):
        joint = arm.joints[i]
        u[i] = tau[i] - ca.dot(_subspace(joint), pA[i])
        if joint.parent >= 0:
            pa = pA[i] + art.Ia[i] @ c[i] + art.U[i] * (art.Dinv[i] * u[i])
            pA[joint.parent] = pA[joint.parent] + _stack(_force_to_parent(art.local[i], _split(pa)))
    a: list[SX] = []
    qdd = [SX(0)] * arm.nq
    for i, joint in enumerate(arm.joints):
        a_parent = a_root if joint.parent < 0 else a[joint.parent]
        a_i = _stack(_motion_to_child(art.local[i], _split(a_parent))) + c[i]
        qdd[i] = art.Dinv[i] * (u[i] - ca.dot(art.U[i], a_i))
        a.append(a_i + _subspace(joint) * qdd[i])
    return ca.vertcat(*qdd)


def _aba(arm: ArmData, q: SX, qd: SX, tau: SX, payload_mass: SX) -> SX:
    """qdd = ABA(q, qd, tau) with gravity: first pass v_i, c_i = v_i x S_i qd_i, pA_i = v_i x* I_i v_i; a_0 = -g."""
    art = _articulated(arm, q, payload_mass)
    v, _ = _motions(arm, art.local, qd, (SX.zeros(3), SX.zeros(3)))
    c, pA = [], []
    for i, joint in enumerate(arm.joints):
        c.append(_stack(_motion_cross(v[i], _split(_subspace(joint) * qd[i]))))
        momentum = _split(_body_inertia(arm, i, payload_mass) @ _stack(v[i]))
        pA.append(_stack(_force_cross(v[i], momentum)))
    a_root = ca.vertcat(_const(-arm.gravity), SX.zeros(3))
    return _aba_solve(arm, art, pA, c, [tau[i] for i in range(arm.nq)], a_root)


def _minverse(arm: ArmData, q: SX, payload_mass: SX) -> SX:
    """M^-1, column k = ABA(q, qd = 0, tau = e_k) without gravity: the inertia pass shared, the
    bias and acceleration passes per column (the unit torques' zeros simplify away)."""
    art = _articulated(arm, q, payload_mass)
    zero = [SX.zeros(6) for _ in range(arm.nq)]
    columns = []
    for k in range(arm.nq):
        unit = [SX(1.0 if i == k else 0.0) for i in range(arm.nq)]
        columns.append(_aba_solve(arm, art, zero, zero, unit, SX.zeros(6)))
    return ca.horzcat(*columns)


def _jacobian(arm: ArmData, world: list[Placement]) -> SX:
    """J (6 x n, LOCAL_WORLD_ALIGNED): for joint j supporting the frame, with world axis
    (v_j, w_j) = oR_j S_j, column j = (v_j + w_j x (p_f - p_j), w_j); other columns 0."""
    _, p_f = _frame_placement(arm, world)
    support, j = set(), arm.frame_joint
    while j >= 0:
        support.add(j)
        j = arm.joints[j].parent
    columns = []
    for j, joint in enumerate(arm.joints):
        if j not in support:
            columns.append(SX.zeros(6))
            continue
        R, p = world[j]
        v, w = (R @ x for x in _split(_subspace(joint)))
        columns.append(ca.vertcat(v + ca.cross(w, p_f - p), w))
    return ca.horzcat(*columns)


def _bias(arm: ArmData, q: SX, qd: SX) -> SX:
    """The frame's classical acceleration at qdd = 0 in world axes: with the frame's spatial
    (v, w) and a at qdd = 0, no gravity, oR_f (a_lin + w x v)."""
    local = _placements(arm, q)
    world = _world_placements(arm, local)
    v, a = _motions(arm, local, qd, (SX.zeros(3), SX.zeros(3)))
    iMf = (_const(arm.frame_rotation), _const(arm.frame_translation))
    vf = _motion_to_child(iMf, v[arm.frame_joint])
    af = _motion_to_child(iMf, a[arm.frame_joint])
    R_f, _ = _frame_placement(arm, world)
    return R_f @ (af[0] + ca.cross(vf[1], vf[0]))


def _row_major(A: SX) -> SX:
    """A's entries row by row, as a dense column."""
    return ca.densify(ca.reshape(A.T, A.numel(), 1))


#: the combined functions (the arm's outputs, the controller's per-cycle model) and the single ones
#: whose outputs each gives, in its order
COMBINED: dict[str, tuple[str, ...]] = {
    "dyn_frame_jacobian": ("dyn_frame", "dyn_jacobian"),
    "dyn_model_jt": ("dyn_frame", "dyn_jacobian", "dyn_gravity"),
    "dyn_model_full": ("dyn_frame", "dyn_jacobian", "dyn_bias", "dyn_nonlinear", "dyn_minverse"),
}


def functions(arm: ArmData) -> dict[str, ca.Function]:
    """The casadi functions the C is generated from, by dyn_* name, with dynamics.h's arguments in
    its order (every output dense, matrices row-major)."""
    n = arm.nq
    q, qd, tau, mp = SX.sym("q", n), SX.sym("qd", n), SX.sym("tau", n), SX.sym("payload_mass")
    world = _world_placements(arm, _placements(arm, q))
    R_f, p_f = _frame_placement(arm, world)
    J = _jacobian(arm, world)
    # the arm's J^T w, summed as the C loop it replaces did (each sum from 0 over the rows in order)
    wrench = SX.sym("wrench", 6)
    torque = [tau[j] + sum((wrench[r] * J[r, j] for r in range(6)), SX(0)) for j in range(n)]
    made = {
        "dyn_aba": ([q, qd, tau, mp], [_aba(arm, q, qd, tau, mp)]),
        "dyn_frame": ([q], [p_f, _row_major(R_f)]),
        "dyn_jacobian": ([q], [_row_major(J)]),
        "dyn_gravity": ([q, mp], [_rnea(arm, q, SX.zeros(n), mp)]),
        "dyn_nonlinear": ([q, qd, mp], [_rnea(arm, q, qd, mp)]),
        "dyn_minverse": ([q, mp], [_row_major(_minverse(arm, q, mp))]),
        "dyn_bias": ([q, qd], [_bias(arm, q, qd)]),
        "dyn_wrench_torque": ([q, wrench, tau], [ca.vertcat(*torque)]),
    }
    # several functions in one call each, so their shared subexpressions (every joint's sin and cos,
    # the world placements) are computed once (casadi's cse merges them)
    for name, parts in COMBINED.items():
        inputs = [x for x in (q, qd, tau, mp) if any(x is a for part in parts for a in made[part][0])]
        made[name] = (inputs, [y for part in parts for y in made[part][1]])
    return {
        name: ca.Function(name, inputs, [ca.densify(x) for x in outputs], {"cse": True})
        for name, (inputs, outputs) in made.items()
    }


# --- the C ------------------------------------------------------------------------------------------

#: each dyn_* of dynamics.h: its C parameters (in casadi's input order, then its outputs) and its comment
_SIGNATURES: dict[str, tuple[tuple[str, ...], tuple[str, ...], str]] = {
    "dyn_aba": (("q", "qd", "tau", "payload_mass"), ("qdd",), "qdd = M(q)^-1 (tau - h(q, qd)) (pin.aba)"),
    "dyn_frame": (("q",), ("p", "R"), "oMf = oMi(parent) iMf (pin.updateFramePlacement)"),
    "dyn_jacobian": (("q",), ("J",), "J, LOCAL_WORLD_ALIGNED (pin.computeFrameJacobian)"),
    "dyn_gravity": (("q", "payload_mass"), ("g",), "g(q) (pin.computeGeneralizedGravity)"),
    "dyn_nonlinear": (("q", "qd", "payload_mass"), ("h",), "h = C(q, qd) qd + g(q) (pin.nonLinearEffects)"),
    "dyn_minverse": (("q", "payload_mass"), ("Minv",), "M(q)^-1, both triangles (pin.computeMinverse)"),
    "dyn_bias": (("q", "qd"), ("bias",), "(J_p qd)' at qdd = 0 (pin.getFrameClassicalAcceleration)"),
    "dyn_wrench_torque": (("q", "wrench", "tau"), ("tau_w",), "tau_w = tau + J^T (F_ext, M_ext), J as dyn_jacobian"),
    "dyn_frame_jacobian": (("q",), ("p", "R", "J"), "dyn_frame and dyn_jacobian in one"),
    "dyn_model_jt": (("q", "payload_mass"), ("p", "R", "J", "g"), "dyn_frame, dyn_jacobian and dyn_gravity in one"),
    "dyn_model_full": (
        ("q", "qd", "payload_mass"),
        ("p", "R", "J", "bias", "h", "Minv"),
        "dyn_frame, dyn_jacobian, dyn_bias, dyn_nonlinear and dyn_minverse in one",
    ),
}

_CASADI_BODY = re.compile(
    r"^static int casadi_f0\(const casadi_real\*\* arg, casadi_real\*\* res, casadi_int\* iw, "
    r"casadi_real\* w, int mem\) \{\n(.*?)^\}$",
    re.M | re.S,
)


def _casadi_body(function: ca.Function) -> str:
    """The body casadi's CodeGenerator writes for ``function`` (plain C over arg[] and res[]), its
    only helper casadi_sq renamed dyn_sq; RuntimeError if casadi's output has another shape."""
    generator = ca.CodeGenerator(f"{function.name()}.c", {"with_header": False, "verbose": False})
    generator.add(function)
    found = _CASADI_BODY.search(generator.dump())
    if found is None:
        raise RuntimeError(f"casadi {ca.__version__}'s C for {function.name()} has no casadi_f0 body where expected")
    body = found.group(1).replace("casadi_real", "double").replace("casadi_sq(", "dyn_sq(")
    other = re.search(r"\bcasadi_\w+|\b(?:iw|w|mem)\b", body)
    if other:
        raise RuntimeError(f"casadi's C for {function.name()} uses {other.group(0)}, which the generated file lacks")
    return body if "arg[" in body else "  (void)arg; /* a constant function */\n" + body


def c_source(arm: ArmData) -> str:
    """``<robot>_dynamics.c``: each dyn_* of dynamics.h over a static body of casadi's."""
    parts = [
        f"/* Rigid-body dynamics of robot {arm.name} ({arm.nq} joints: {', '.join(j.name for j in arm.joints)}),\n"
        f" * generated by plant/native/codegen.py with casadi {ca.__version__} from the robot's Pinocchio model\n"
        f" * (model data hash {data_digest(arm)}). Do not edit: regenerate.\n"
        " * Reproduces Pinocchio's functions as plant/arm.py calls them (the specification); the algorithms\n"
        " * (Featherstone's ABA and RNEA, forward kinematics, the frame Jacobian) are in codegen.py's docstrings.\n"
        " * Declarations and conventions: dynamics.h. */\n"
        "#include <math.h>\n\n"
        '#include "dynamics.h"\n'
    ]
    bodies = {name: _casadi_body(f) for name, f in functions(arm).items()}
    if any("dyn_sq(" in body for body in bodies.values()):
        parts.append("\nstatic double dyn_sq(double x) { return x * x; }\n")
    for name, body in bodies.items():
        inputs, outputs, comment = _SIGNATURES[name]
        params = ", ".join(
            [f"double {p}" if p == "payload_mass" else f"const double *{p}" for p in inputs]
            + [f"double *{p}" for p in outputs]
        )
        args = "".join(
            f"    arg[{k}] = {'&' if p == 'payload_mass' else ''}{p};\n" for k, p in enumerate(inputs)
        ) + "".join(f"    res[{k}] = {p};\n" for k, p in enumerate(outputs))
        parts.append(
            f"\n/* {comment}: casadi's body. */\n"
            f"static int {name}_body(const double **arg, double **res)\n{{\n{body}}}\n\n"
            f"void {name}({params})\n{{\n"
            f"    const double *arg[{len(inputs)}];\n    double *res[{len(outputs)}];\n{args}"
            f"    (void){name}_body(arg, res);\n}}\n"
        )
    return "".join(parts)


def size_header(arm: ArmData) -> str:
    """``dynamics_size.h``: DYN_NQ, the number of joints."""
    return (
        f"/* Generated by plant/native/codegen.py for robot {arm.name}. Do not edit. */\n"
        "#ifndef DMPCOSIM_DYNAMICS_SIZE_H\n#define DMPCOSIM_DYNAMICS_SIZE_H\n\n"
        f"#define DYN_NQ {arm.nq}\n\n#endif\n"
    )


def cache_root() -> Path:
    """$DMP_COSIM_CACHE/native, else $XDG_CACHE_HOME/dmp-cosim/native (``~/.cache`` without XDG_CACHE_HOME)."""
    explicit = os.environ.get("DMP_COSIM_CACHE")
    if explicit:
        return Path(explicit) / "native"
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "dmp-cosim" / "native"


def _cached_sources(arm: ArmData) -> Path | None:
    """The cache folder holding the arm's two files, generated into it (atomically: a new folder
    renamed into place) when missing; None when the cache cannot be written."""
    root = cache_root()
    folder = root / f"{arm.name}-{data_digest(arm)}"
    if folder.is_dir():
        return folder
    try:
        root.mkdir(parents=True, exist_ok=True)
        partial = Path(tempfile.mkdtemp(prefix=f".{folder.name}-", dir=root))
    except OSError:
        return None
    try:
        (partial / f"{arm.name}_dynamics.c").write_text(c_source(arm))
        (partial / "dynamics_size.h").write_text(size_header(arm))
        os.rename(partial, folder)
    except OSError:
        shutil.rmtree(partial, ignore_errors=True)  # another process won the race, or the cache is read-only
        if not folder.is_dir():
            return None
    return folder


def generate(robot: RobotModel, folder: str | Path) -> list[Path]:
    """Write ``<robot>_dynamics.c`` and ``dynamics_size.h`` for ``robot`` (its model as given: locked
    joints removed, payload_mass left to the C) into ``folder``, from the cache when it has them;
    the two paths. ValueError naming a joint the C does not support."""
    arm = arm_data(robot)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    targets = [folder / f"{arm.name}_dynamics.c", folder / "dynamics_size.h"]
    cached = _cached_sources(arm)
    if cached is not None:
        for target in targets:
            shutil.copyfile(cached / target.name, target)
    else:
        targets[0].write_text(c_source(arm))
        targets[1].write_text(size_header(arm))
    return targets
