"""Joint-space impedance laws on a nominal Pinocchio model: paper eq. (10) and Sec. V.

Each law reads the joint state (q, qd) and a Cartesian reference (y, y_dot, y_ddot) — the
virtual DMP of eq. (9), or the desired one of eq. (8) in the conventional scheme — and returns
the joint torque. ``update(q, qd)`` makes the Pinocchio calls (the frame Jacobian, which places
the frame too; gravity, or h, M^-1 and Jdot_p qd), ``torque(y, y_dot, y_ddot)`` runs the law
compiled (``fmu_sources.compiled.impedance``); one ``pin.Data`` per law, no FMI.

* :class:`InverseDynamicsImpedance` — the target impedance (10) by inverse dynamics;
* :class:`JacobianTransposePd` — the Jacobian-transpose PD + gravity compensation of Sec. V.

Each is the compiled twin (docs/compiled-cores.md) of a readable law whose docstring gives the
equations, :class:`ReadableInverseDynamicsImpedance` and :class:`ReadableJacobianTransposePd` (numpy,
``pin.log3`` and LAPACK ``dposv``): it subclasses it, inherits its checks of the gains, and
overrides ``update``, ``torque`` and the orientation latch; tests/unit/test_compiled_impedance.py
and test_twins.py compare the two.

Conventions: p is the origin of the robot's end-effector frame (``RobotModel.end_effector_id``),
its velocity v and the angular velocity w are world-frame (Pinocchio LOCAL_WORLD_ALIGNED), and
J = [J_p; J_w] (6 x n) maps qd to (v, w). The orientation task exists only on robots with a
revolute joint (cartesian3 has none: J_w = 0); an arm is redundant when it has more joints than
task coordinates (6 with orientation, 3 without). On an arm of prismatic joints only, J, M and
g are constant and C(q, qd) = 0 (the joints translate the bodies without turning them), so the
laws compute them once and update() is forward kinematics alone (on cartesian3 Pinocchio returns
the same bits at every q, qd, which the tests check: the results do not move).

The model is the *nominal* one (no payload unless declared): an unknown payload, friction or a
model error shows up as the disturbance F_e(t) of eq. (10), which is the point of the paper.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dposv

from fmu_sources.compiled import impedance as kernels
from fmu_sources.interface import checks
from plant.robots import RobotModel

_WORLD = pin.LOCAL_WORLD_ALIGNED


def _gains(name: str, value, positive: bool = False) -> np.ndarray:
    """A diagonal gain as 3 floats (a scalar is broadcast); ValueError naming ``name[i]``."""
    arr = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
    check = checks.positive if positive else checks.non_negative
    for i, x in enumerate(arr):
        check(f"{name}[{i + 1}]", x)
    return arr


def _lambda_inverse(Lambda_d) -> tuple[np.ndarray, np.ndarray]:
    """(Lambda_d as given, Lambda_d^-1 as 3 x 3): diagonal (3 entries or a scalar, > 0) or a full SPD 3 x 3."""
    lam = np.asarray(Lambda_d, dtype=float)
    if lam.shape == (3, 3):
        if not (np.all(np.isfinite(lam)) and np.allclose(lam, lam.T) and np.all(np.linalg.eigvalsh(lam) > 0)):
            raise ValueError(f"Lambda_d must be symmetric positive definite, got {lam.tolist()!r}")
        return lam, np.linalg.inv(lam)
    return lam, np.diag(1.0 / _gains("Lambda_d", lam, positive=True))


def _not_positive_definite(info: int) -> ValueError:
    return ValueError(f"task-space matrix is not positive definite (singular configuration?), Cholesky info {info}")


def _spd_solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x = a^-1 b for a symmetric positive definite ``a`` (LAPACK dposv, no numpy.linalg overhead).

    ``a`` is overwritten by its Cholesky factor when it is Fortran-ordered (no copy then).
    """
    x, info = dposv(a, b, overwrite_a=1)[1:]
    if info != 0:
        raise _not_positive_definite(info)
    return x


# ---- the kinematics of the compiled laws -------------------------------------------------------
class EndEffectorKinematics:
    """p, R, J = [J_p; J_w] of the end-effector frame at q, nominal model; v, w = J qd from the law's kernel.

    ``p`` and ``R`` are views of Pinocchio's frame placement (``data.oMf[frame]``), refreshed in
    place by :meth:`update` (``computeFrameJacobian`` places the frame as ``updateFramePlacement``
    does); ``twist`` (v, w) is the law's buffer, written by its torque kernel. ``constant``: an arm
    of prismatic joints only, J computed once (module docstring).
    """

    def __init__(self, robot: RobotModel, twist: np.ndarray) -> None:
        self.model = robot.model
        self.data = self.model.createData()
        self._pose_data = self.model.createData()  # pose() leaves p, R alone
        self.frame = robot.end_effector_id
        self.nv = self.model.nv
        self.orientation = not all(robot.prismatic)
        self.task_dims = 6 if self.orientation else 3
        self.redundant = self.nv > self.task_dims
        self.constant = all(robot.prismatic)
        self._placement = self.data.oMf[self.frame]
        self.p = self._placement.translation  # views: updated in place
        self.R = self._placement.rotation
        self.J = pin.computeFrameJacobian(self.model, self.data, pin.neutral(self.model), self.frame, _WORLD)
        self.twist = twist
        self.v = twist[:3]
        self.w = twist[3:]

    def update(self, q: np.ndarray) -> None:
        """Frame Jacobian (LOCAL_WORLD_ALIGNED) and placement at q; FK and placement only when ``constant``."""
        if self.constant:
            pin.forwardKinematics(self.model, self.data, q)
            pin.updateFramePlacement(self.model, self.data, self.frame)
        else:
            self.J = pin.computeFrameJacobian(self.model, self.data, q, self.frame, _WORLD)

    def pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(p, R) at q by forward kinematics only (no Jacobian); leaves p, R and the cached state alone."""
        pin.forwardKinematics(self.model, self._pose_data, q)
        placement = pin.updateFramePlacement(self.model, self._pose_data, self.frame)
        return placement.translation, placement.rotation


def operational_inertia(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """Lambda_p(q) = (J_p M^-1 J_p^T)^-1 of the nominal model (paper eq. 6), for analysis and tests."""
    model = robot.model
    data = model.createData()
    pin.computeJointJacobians(model, data, q)
    J_p = pin.getFrameJacobian(model, data, robot.end_effector_id, _WORLD)[:3]
    m_inv = pin.computeMinverse(model, data, q)
    return np.linalg.inv(J_p @ m_inv @ J_p.T)


# ---- the readable twins: the equations in numpy (the compiled twins below subclass them) ----------
class ReadableKinematics:
    """p, R, v, w and J = [J_p; J_w] of the end-effector frame at (q, qd), nominal model (readable (numpy) twin)."""

    def __init__(self, robot: RobotModel) -> None:
        self.model = robot.model
        self.data = self.model.createData()
        self.frame = robot.end_effector_id
        self.nv = self.model.nv
        self.orientation = not all(robot.prismatic)
        self.task_dims = 6 if self.orientation else 3
        self.redundant = self.nv > self.task_dims
        self.p = np.zeros(3)
        self.R = np.eye(3)
        self.J = np.zeros((6, self.nv))
        self.twist = np.zeros(6)
        self.v = self.twist[:3]
        self.w = self.twist[3:]

    def update(self, q: np.ndarray, qd: np.ndarray) -> None:
        """Forward kinematics, frame Jacobian (LOCAL_WORLD_ALIGNED) and (v, w) = J qd."""
        model, data = self.model, self.data
        self.J = pin.computeFrameJacobian(model, data, q, self.frame, _WORLD)  # FK of the frame's chain too
        placement = pin.updateFramePlacement(model, data, self.frame)
        self.p = placement.translation
        self.R = placement.rotation
        self.J.dot(qd, out=self.twist)

    def pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(p, R) at q by forward kinematics only (no Jacobian); leaves the cached state alone."""
        pin.forwardKinematics(self.model, self.data, q)
        placement = pin.updateFramePlacement(self.model, self.data, self.frame)
        return placement.translation, placement.rotation


class _ReadableLaw:
    """Shared parts of the readable (numpy) twins: kinematics, the held orientation R0, the torque buffer."""

    def __init__(self, robot: RobotModel, K_o: float, D_o: float, D_null: float) -> None:
        self.robot = robot
        self.kin = ReadableKinematics(robot)
        self.K_o = checks.non_negative("K_o", K_o)
        self.D_o = checks.non_negative("D_o", D_o)
        self.D_null = checks.non_negative("D_null", D_null)
        self._held: np.ndarray | None = None  # R0
        self._R0_T = np.eye(3)  # R0 transposed, contiguous
        self.tau = np.zeros(self.kin.nv)
        self._relative = np.zeros((3, 3))
        self._w_r = [0.0, 0.0, 0.0]  # reference angular velocity (0 while holding R0)

    def _pack(self) -> None:
        """Pack the checked parameters for the compiled kernels: nothing here (the compiled twins')."""

    @property
    def R0(self) -> np.ndarray | None:
        """The held (or tracked) orientation; None before it is set."""
        return self._held

    def reset(self) -> None:
        """Forget the held orientation: the next torque call latches R0 = R."""
        self._held = None

    def hold_orientation(self, R0: np.ndarray) -> None:
        """Hold the end-effector orientation at ``R0`` (world frame rotation matrix)."""
        self._held = np.array(R0, dtype=float).reshape(3, 3)
        self._R0_T = np.ascontiguousarray(self._held.T)
        self._w_r = [0.0, 0.0, 0.0]

    def track_orientation(self, R_r: np.ndarray, w_r) -> None:
        """Track the orientation reference R_r (world frame) and its angular velocity w_r (rad/s, world axes).

        The moment becomes K_o log3(R_r R^T) - D_o (w - w_r): the orientation PD on the pose DMP's
        q_r (``fmu_sources.cores.orientation_reference``). The laws have no angular-acceleration feed-forward
        (the orientation is a moment, not an acceleration task), so w_r_dot is not used.
        """
        if self._held is None:
            self._held = np.eye(3)
        self._held[:] = R_r
        self._R0_T[:] = self._held.T
        wx, wy, wz = w_r
        self._w_r = [wx, wy, wz]

    def update(self, q: np.ndarray, qd: np.ndarray) -> None:
        """Kinematics at (q, qd): afterwards ``kin.p``, ``kin.v`` are the measured p, v."""
        self._q = q
        self._qd = qd
        self.kin.update(q, qd)

    def _orientation_moment(self) -> list[float]:
        """m_o = K_o log3(R0 R^T) - D_o (w - w_r) (world frame), R0 latched at the first call.

        w_r = 0 while holding R0 (:meth:`hold_orientation`); R0 = R_r and w_r the reference's under
        :meth:`track_orientation`. Computed as -log3(R R0^T): the inverse rotation, one product on
        contiguous arrays.
        """
        kin = self.kin
        if self._held is None:
            self.hold_orientation(kin.R)
        dx, dy, dz = pin.log3(kin.R.dot(self._R0_T, out=self._relative)).tolist()
        wx, wy, wz = kin.w.tolist()
        rx, ry, rz = self._w_r
        k, d = self.K_o, self.D_o
        return [-k * dx - d * (wx - rx), -k * dy - d * (wy - ry), -k * dz - d * (wz - rz)]


class ReadableJacobianTransposePd(_ReadableLaw):
    """Jacobian-transpose PD on p - y with nominal gravity compensation (paper Sec. V):

        tau = J_p^T (-K_p (p - y) - D_p (v - y_dot)) + g_nom(q)
              + J_w^T (K_o log3(R0 R^T) - D_o w)                        (orientation held at R0)
              + (I - J^T J^T+) (-D_null qd)                             (redundant arms only)

    with J^T+ = (J J^T)^-1 J. R0 is the orientation latched at the first call (or set by
    :meth:`hold_orientation`); under :meth:`track_orientation` R0 = R_r and the damping acts on
    w - w_r. No inertia shaping: the uncompensated dynamics and any unknown
    payload act as the disturbance F_e(t) of eq. (10) with Lambda_d = Lambda_p(q) (Sec. V).
    y_ddot is not used. Gains are diagonal (3 entries or a scalar), K_o/D_o/D_null scalars.

    Without the y_ddot feed-forward of (10) the coupling -k e / tau^2 of eq. (9) closes a loop
    through the arm's inertia Lambda: per axis, near the goal, the characteristic polynomial is
    (s^2 + (d/tau) s)(Lambda s^2 + D_p s + K_p) + (k/tau^2)(D_p s + K_p). With K_p = 200, D_p = 40,
    k = 1600, d = 80 it is stable for Lambda below 9.8 kg at tau = 3 s, 14 kg at 6 s and 21 kg at
    10 s; the Panda's translational inertia with the hand orientation held reaches ~12.7 kg, so
    keep tau >~ 8 s there (the paper's demonstrations lasted 6-12.5 s; the panda scenarios use 10 s).
    """

    def __init__(
        self,
        robot: RobotModel,
        K_p=200.0,
        D_p=40.0,
        K_o: float = 50.0,
        D_o: float = 5.0,
        D_null: float = 1.0,
    ) -> None:
        super().__init__(robot, K_o, D_o, D_null)
        self.K_p = _gains("K_p", K_p)
        self.D_p = _gains("D_p", D_p)
        self._kp = self.K_p.tolist()
        self._dp = self.D_p.tolist()
        self._wrench = np.zeros(self.kin.task_dims)
        self._null = self.kin.redundant and self.D_null > 0.0
        self._jjt = np.zeros((self.kin.task_dims, self.kin.task_dims), order="F")  # dposv factors it in place
        self._jjt_rows = self._jjt.T  # the same memory, C-ordered: J J^T (symmetric) is written here
        self._d_null = np.full(self.kin.nv, self.D_null)
        self._tmp = np.zeros(self.kin.nv)
        self._pack()

    def torque(self, y: np.ndarray, y_dot: np.ndarray, y_ddot: np.ndarray | None = None) -> np.ndarray:
        """Joint torque at the state of the last :meth:`update`; returns ``self.tau`` (reused)."""
        kin = self.kin
        px, py, pz = kin.p.tolist()
        vx, vy, vz = kin.v.tolist()
        rx, ry, rz = y.tolist()
        sx, sy, sz = y_dot.tolist()
        kp, dp = self._kp, self._dp
        wrench = [
            -kp[0] * (px - rx) - dp[0] * (vx - sx),
            -kp[1] * (py - ry) - dp[1] * (vy - sy),
            -kp[2] * (pz - rz) - dp[2] * (vz - sz),
        ]
        if kin.orientation:
            wrench += self._orientation_moment()
        J = kin.J if kin.task_dims == 6 else kin.J[:3]
        g = pin.computeGeneralizedGravity(kin.model, kin.data, self._q)
        if self._null:
            # (I - J^T (J J^T)^-1 J)(-D_n qd) = J^T (D_n (J J^T)^-1 J qd) - D_n qd: one J^T product.
            J.dot(J.T, out=self._jjt_rows)
            x = _spd_solve(self._jjt, kin.twist[: kin.task_dims]).tolist()
            dn = self.D_null
            for i, xi in enumerate(x):
                wrench[i] += dn * xi
            g -= np.multiply(self._qd, self._d_null, out=self._tmp)
        w = self._wrench
        w[:] = wrench
        w.dot(J, out=self.tau)
        self.tau += g
        return self.tau


class ReadableInverseDynamicsImpedance(_ReadableLaw):
    """Inverse-dynamics impedance realising the target dynamics of paper eq. (10) (Hogan 1984):

        Lambda_d (p_dd - y_dd) + D_d (v - y_dot) + K_d (p - y) = F_ext                      (10)

    by the commanded operational acceleration a = y_dd - Lambda_d^-1 (D_d (v - y_dot) + K_d (p - y))
    and (Khatib's operational-space control, nominal model M, h = C qd + g, Lambda_p = (J_p M^-1 J_p^T)^-1)

        tau = J_p^T Lambda_p (a - Jdot_p qd - J_p M^-1 tau_0) + tau_0 + h(q, qd),

    so J_p qdd + Jdot_p qd = a exactly on the nominal model. With more than 3 joints tau_0 =
    J_w^T (K_o log3(R0 R^T) - D_o w) - D_null qd holds the orientation and damps the self-motion
    in the dynamically consistent null space of the position task (it adds no p_dd); otherwise
    tau_0 = 0; under :meth:`track_orientation` its moment is K_o log3(R_r R^T) - D_o (w - w_r). F_ext
    is not measured, so the closed loop is Lambda_d (p_dd - y_dd) + ... =
    Lambda_d Lambda_p^-1 F_ext: eq. (10) holds exactly only when Lambda_d = Lambda_p, e.g. on
    cartesian3 (1 kg point mass, M = Lambda_p = I) with Lambda_d = I (the paper's Sec. IV).
    ``Lambda_d`` is diagonal (3 entries or a scalar) or a full symmetric positive definite 3 x 3.
    """

    def __init__(
        self,
        robot: RobotModel,
        K_d=100.0,
        D_d=20.0,
        Lambda_d=1.0,
        K_o: float = 50.0,
        D_o: float = 5.0,
        D_null: float = 1.0,
    ) -> None:
        super().__init__(robot, K_o, D_o, D_null)
        self.K_d = _gains("K_d", K_d)
        self.D_d = _gains("D_d", D_d)
        self.Lambda_d, inv = _lambda_inverse(Lambda_d)
        self._lambda_inv = inv.tolist()
        self._kd = self.K_d.tolist()
        self._dd = self.D_d.tolist()
        nv = self.kin.nv
        self._zero = np.zeros(nv)
        self._secondary = self.kin.nv > 3  # joints left over by the 3-D position task
        self._bias = [0.0, 0.0, 0.0]
        self._rhs = np.zeros(3)
        self._jm = np.zeros((3, nv))
        self._lp_inv = np.zeros((3, 3))
        self._tau0 = np.zeros(nv)
        self.a = np.zeros(3)  # commanded operational acceleration of the last call
        self._pack()

    def update(self, q: np.ndarray, qd: np.ndarray) -> None:
        """Kinematics at (q, qd) and the bias acceleration Jdot_p qd (classical, world frame)."""
        model, data = self.kin.model, self.kin.data
        pin.forwardKinematics(model, data, q, qd, self._zero)
        self._bias = pin.getFrameClassicalAcceleration(model, data, self.kin.frame, _WORLD).linear.tolist()
        super().update(q, qd)

    def torque(self, y: np.ndarray, y_dot: np.ndarray, y_ddot: np.ndarray) -> np.ndarray:
        """Joint torque at the state of the last :meth:`update`; returns ``self.tau`` (reused)."""
        kin, model, data = self.kin, self.kin.model, self.kin.data
        q, qd = self._q, self._qd
        px, py, pz = kin.p.tolist()
        vx, vy, vz = kin.v.tolist()
        rx, ry, rz = y.tolist()
        sx, sy, sz = y_dot.tolist()
        ax, ay, az = y_ddot.tolist()
        kd, dd = self._kd, self._dd
        fx = dd[0] * (vx - sx) + kd[0] * (px - rx)
        fy = dd[1] * (vy - sy) + kd[1] * (py - ry)
        fz = dd[2] * (vz - sz) + kd[2] * (pz - rz)
        l0, l1, l2 = self._lambda_inv
        a = [
            ax - (l0[0] * fx + l0[1] * fy + l0[2] * fz),
            ay - (l1[0] * fx + l1[1] * fy + l1[2] * fz),
            az - (l2[0] * fx + l2[1] * fy + l2[2] * fz),
        ]
        self.a[:] = a
        bx, by, bz = self._bias
        rhs = self._rhs
        rhs[:] = [a[0] - bx, a[1] - by, a[2] - bz]
        J_p = kin.J[:3]
        h = pin.nonLinearEffects(model, data, q, qd)
        m_inv = pin.computeMinverse(model, data, q)
        x_m = J_p.dot(m_inv, out=self._jm)  # J_p M^-1 (3 x n)
        if self._secondary:
            tau0 = np.multiply(qd, -self.D_null, out=self._tau0)
            if kin.orientation:
                tau0 += np.dot(self._orientation_moment(), kin.J[3:])
            rhs -= np.dot(x_m, tau0)
            h += tau0
        x = _spd_solve(x_m.dot(J_p.T, out=self._lp_inv), rhs)  # Lambda_p (a - Jdot qd - J_p M^-1 tau_0)
        x.dot(J_p, out=self.tau)
        self.tau += h
        return self.tau


# ---- the compiled twins the controller runs: Pinocchio, then one compiled kernel -----------------
class _CompiledLaw:
    """The compiled twins' shared parts: the packed buffer (``kernels.buffer_size``), the kinematics
    whose twist is in it, the held orientation R0; mixed in before the readable law, whose checked
    parameters it packs (:meth:`_pack`, called at the end of the readable constructor)."""

    def _pack(self) -> None:
        nv = self.robot.model.nv
        self._buf = buf = np.zeros(kernels.buffer_size(nv))
        self.kin = kin = EndEffectorKinematics(self.robot, buf[kernels.TWIST : kernels.TWIST + 6])
        buf[kernels.K_O], buf[kernels.D_O], buf[kernels.D_NULL] = self.K_o, self.D_o, self.D_null
        buf[kernels.ORIENTATION] = 1.0 if kin.orientation else 0.0
        self.tau = buf[kernels.TAU : kernels.TAU + nv]
        self._R0 = buf[kernels.R0 : kernels.R0 + 9].reshape(3, 3)
        self._w_r = buf[kernels.W_R : kernels.W_R + 3]
        self._qd = np.zeros(nv)
        # bound once for the hot path: p and R are views refreshed in place
        self._model, self._data, self._frame, self._constant = kin.model, kin.data, kin.frame, kin.constant
        self._p, self._R = kin.p, kin.R

    @property
    def R0(self) -> np.ndarray | None:
        """The held (or tracked) orientation, a view of the buffer; None before it is set."""
        return self._R0 if self._buf[kernels.HELD] else None

    def reset(self) -> None:
        """Forget the held orientation: the next torque call latches R0 = R."""
        self._buf[kernels.HELD] = 0.0

    def hold_orientation(self, R0: np.ndarray) -> None:
        """Hold the end-effector orientation at ``R0`` (world frame rotation matrix)."""
        self._R0[:] = np.asarray(R0, dtype=float).reshape(3, 3)
        self._w_r[:] = 0.0
        self._buf[kernels.HELD] = 1.0

    def track_orientation(self, R_r: np.ndarray, w_r) -> None:
        """Track the orientation reference R_r (world frame) and its angular velocity w_r (rad/s, world axes).

        The moment becomes K_o log3(R_r R^T) - D_o (w - w_r), as in the reference
        (:meth:`_ReadableLaw.track_orientation`); w_r_dot is not used.
        """
        self._R0[:] = R_r
        self._w_r[:] = w_r
        self._buf[kernels.HELD] = 1.0


class JacobianTransposePd(_CompiledLaw, ReadableJacobianTransposePd):
    """Jacobian-transpose PD on p - y with nominal gravity compensation (paper Sec. V), compiled:

        tau = J_p^T (-K_p (p - y) - D_p (v - y_dot)) + g_nom(q) + J_w^T (K_o log3(R0 R^T) - D_o (w - w_r))
              + (I - J^T J^T+) (-D_null qd)                             (redundant arms only)

    ``kernels.impedance.jacobian_transpose_torque``; the equations, the orientation latch and the
    stability limit on tau (keep tau >~ 8 s on the Panda) are those of the readable (numpy) twin
    :class:`ReadableJacobianTransposePd`. y_ddot is not used. Gains are diagonal (3 entries or a
    scalar), K_o/D_o/D_null scalars.
    """

    def _pack(self) -> None:
        super()._pack()
        buf, kin = self._buf, self.kin
        buf[kernels.STIFFNESS : kernels.STIFFNESS + 3] = self.K_p
        buf[kernels.DAMPING : kernels.DAMPING + 3] = self.D_p
        buf[kernels.NULL] = 1.0 if kin.redundant and self.D_null > 0.0 else 0.0
        self._g = pin.computeGeneralizedGravity(kin.model, kin.data, pin.neutral(kin.model))  # constant arms

    def update(self, q: np.ndarray, qd: np.ndarray) -> None:
        """Kinematics and nominal gravity g(q) at (q, qd): afterwards ``kin.p``, ``kin.R`` are the measured ones."""
        if self._constant:
            self.kin.update(q)
        else:  # kin.update inlined: the frame Jacobian places the frame too
            self.kin.J = pin.computeFrameJacobian(self._model, self._data, q, self._frame, _WORLD)
            self._g = pin.computeGeneralizedGravity(self._model, self._data, q)
        self._qd = qd

    def torque(self, y: np.ndarray, y_dot: np.ndarray, y_ddot: np.ndarray | None = None) -> np.ndarray:
        """Joint torque at the state of the last :meth:`update`; returns ``self.tau`` (reused)."""
        info = kernels.jacobian_transpose_torque(self.kin.J, self._R, self._p, self._qd, self._g, y, y_dot, self._buf)
        if info:
            raise _not_positive_definite(info)
        return self.tau

    def outputs(self, y, y_dot, y_ddot, y_d, e, phase: float, tau_a: float, mode: int, out: np.ndarray) -> None:
        """The torque of :meth:`torque`, then the controller's outputs into ``out``
        (``kernels.impedance.jacobian_transpose_cycle``; ``mode``: TRACK, HOLD, HOLD_HERE)."""
        info = kernels.jacobian_transpose_cycle(
            self.kin.J, self._R, self._p, self._qd, self._g, y, y_dot, y_d, e, phase, tau_a, mode, self._buf, out
        )
        if info:
            raise _not_positive_definite(info)


class InverseDynamicsImpedance(_CompiledLaw, ReadableInverseDynamicsImpedance):
    """Inverse-dynamics impedance realising the target dynamics of paper eq. (10) (Hogan 1984), compiled:

        tau = J_p^T Lambda_p (a - Jdot_p qd - J_p M^-1 tau_0) + tau_0 + h(q, qd),
        a = y_dd - Lambda_d^-1 (D_d (v - y_dot) + K_d (p - y)),   Lambda_p = (J_p M^-1 J_p^T)^-1

    ``kernels.impedance.inverse_dynamics_torque``; tau_0 (orientation and null-space damping with
    more than 3 joints) and when eq. (10) holds exactly are as in the readable (numpy) twin
    :class:`ReadableInverseDynamicsImpedance`. ``Lambda_d`` is diagonal (3 entries or a scalar) or
    a full symmetric positive definite 3 x 3. ``a``: the commanded acceleration of the last call.
    """

    def _pack(self) -> None:
        super()._pack()
        _, inverse = _lambda_inverse(self.Lambda_d)
        buf, kin = self._buf, self.kin
        buf[kernels.STIFFNESS : kernels.STIFFNESS + 3] = self.K_d
        buf[kernels.DAMPING : kernels.DAMPING + 3] = self.D_d
        buf[kernels.LAMBDA_INV : kernels.LAMBDA_INV + 9] = inverse.reshape(-1)
        buf[kernels.NULL] = 1.0 if kin.nv > 3 else 0.0  # joints left over by the 3-D position task
        self.a = buf[kernels.ACCEL : kernels.ACCEL + 3]
        model, data, nv = kin.model, kin.data, kin.nv
        self._zero = np.zeros(nv)
        q0 = pin.neutral(model)
        pin.forwardKinematics(model, data, q0, self._zero, self._zero)  # constant arms: h, M^-1, bias at rest
        self._bias = pin.getFrameClassicalAcceleration(model, data, kin.frame, _WORLD).linear
        self._h = pin.nonLinearEffects(model, data, q0, self._zero)
        self._m_inv = pin.computeMinverse(model, data, q0)

    def update(self, q: np.ndarray, qd: np.ndarray) -> None:
        """Kinematics, the bias acceleration Jdot_p qd (classical, world frame), h = C qd + g and M^-1 at (q, qd)."""
        if self._constant:
            self.kin.update(q)
        else:
            model, data = self._model, self._data
            pin.forwardKinematics(model, data, q, qd, self._zero)
            self._bias = pin.getFrameClassicalAcceleration(model, data, self._frame, _WORLD).linear
            self.kin.J = pin.computeFrameJacobian(model, data, q, self._frame, _WORLD)  # places the frame too
            self._h = pin.nonLinearEffects(model, data, q, qd)
            self._m_inv = pin.computeMinverse(model, data, q)
        self._qd = qd

    def torque(self, y: np.ndarray, y_dot: np.ndarray, y_ddot: np.ndarray) -> np.ndarray:
        """Joint torque at the state of the last :meth:`update`; returns ``self.tau`` (reused)."""
        info = kernels.inverse_dynamics_torque(
            self.kin.J, self._R, self._p, self._qd, self._h, self._m_inv, self._bias, y, y_dot, y_ddot, self._buf
        )
        if info:
            raise _not_positive_definite(info)
        return self.tau

    def outputs(self, y, y_dot, y_ddot, y_d, e, phase: float, tau_a: float, mode: int, out: np.ndarray) -> None:
        """The torque of :meth:`torque`, then the controller's outputs into ``out``
        (``kernels.impedance.inverse_dynamics_cycle``; ``mode``: TRACK, HOLD, HOLD_HERE)."""
        info = kernels.inverse_dynamics_cycle(
            self.kin.J,
            self._R,
            self._p,
            self._qd,
            self._h,
            self._m_inv,
            self._bias,
            y,
            y_dot,
            y_ddot,
            y_d,
            e,
            phase,
            tau_a,
            mode,
            self._buf,
            out,
        )
        if info:
            raise _not_positive_definite(info)
