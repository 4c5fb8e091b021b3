"""The Modelica-style arm: rigid-body dynamics of a catalogue robot with payload and joint friction.

States x = (q, qd), inputs u = (tau, F_ext), outputs y = (q, qd, p, v). The model is

    M(q) qdd + C(q, qd) qd + g(q) = tau + tau_f + J_p(q)^T F_ext,
    tau_f = -b qd - f_c tanh(qd / v_s),

the joint-space dynamics of a manipulator with viscous and Coulomb joint friction and an
end-effector force (Siciliano, Sciavicco, Villani & Oriolo, *Robotics: Modelling, Planning and
Control*, 2009, ch. 7, where h_e = -F_ext is the force the arm exerts), with sign(qd) smoothed by
tanh(qd / v_s). F_ext is a pure force at the end-effector frame origin in world axes, so J_p is
the linear part of that frame's LOCAL_WORLD_ALIGNED Jacobian. qdd comes from Pinocchio's
articulated-body algorithm (ABA; Featherstone, *Rigid Body Dynamics Algorithms*, 2008, ch. 7) on a
private copy of the robot model that carries the payload; the solver is
:class:`plant.integrator.FixedStepRK4`. No FMI import: a skin maps FMI variables onto this core
(the core protocol of :mod:`fmu_sources.declarations`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import pinocchio as pin

from fmu_sources import checks
from fmu_sources.declarations import Variable, real, vector
from plant.integrator import FixedStepRK4
from plant.robots import RobotModel, add_payload, load_robot

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
#: smallest h_max accepted (s): with MAX_SUBSTEPS per doStep it bounds a doStep's work
MIN_H_MAX = 1e-6


def _robot(robot: RobotModel | str) -> RobotModel:
    return load_robot(robot) if isinstance(robot, str) else robot


def _viscous_unit(prismatic: bool) -> str:
    return "N.s/m" if prismatic else "N.m.s/rad"


class ArmModel:
    """Arm plant core: ``der`` (dx/dt), ``outputs``, ``step`` (RK4 sub-steps <= h_max), state I/O.

    ``ArmModel(robot, params)``: ``robot`` is a :class:`~plant.robots.RobotModel` or a catalogue
    name; ``params`` maps the parameter names of :meth:`declarations` to values (vectors as arrays
    of n entries); missing ones take their declared start. The payload is added to a private copy
    of the model, so the caller's ``robot`` is left unchanged.

    Flat layouts (declaration order): u = [tau[1..n], F_ext[1..3]],
    y = [q[1..n], qd[1..n], p[1..3], v[1..3]], state = [q[1..n], qd[1..n]].
    """

    # ---- declarations ----------------------------------------------------------------------
    @staticmethod
    def declarations(robot: RobotModel | str) -> list[Variable]:
        """Parameters, inputs and outputs of the arm of ``robot`` (n joints), with SI units."""
        robot = _robot(robot)
        n = robot.nq
        pos, vel, eff = robot.position_units, robot.velocity_units, robot.effort_units
        return [
            real(
                "payload_mass", "parameter", "Point mass carried at the end-effector frame origin", "kg", 0.0, min=0.0
            ),
            vector(
                "q0",
                "parameter",
                n,
                "Initial joint positions",
                start=tuple(robot.q_home),
                units=pos,
                unbounded="joint positions: the URDF's joint limits are not modelled",
            ),
            vector(
                "qd0",
                "parameter",
                n,
                "Initial joint velocities",
                start=0.0,
                units=vel,
                unbounded="joint velocities, either sign",
            ),
            vector(
                "viscous_friction",
                "parameter",
                n,
                "Viscous friction coefficient b of each joint: tau_f = -b qd - ...",
                start=0.0,
                units=[_viscous_unit(p) for p in robot.prismatic],
                min=0.0,
            ),
            vector(
                "coulomb_friction",
                "parameter",
                n,
                "Coulomb friction level f_c of each joint: tau_f = ... - f_c tanh(qd / coulomb_velocity)",
                start=0.0,
                units=eff,
                min=0.0,
            ),
            vector(
                "coulomb_velocity",
                "parameter",
                n,
                "Velocity scale v_s of each joint's tanh-smoothed Coulomb friction (|qd| >> v_s: full f_c; "
                "f_c / v_s is its slope at rest)",
                start=0.01,
                units=vel,
                min=0.0,
                min_exclusive=True,
            ),
            real(
                "h_max",
                "parameter",
                "Largest internal RK4 sub-step of the plant solver (>= 1e-6 s)",
                "s",
                1e-3,
                min=MIN_H_MAX,
            ),
            vector(
                "tau", "input", n, "Joint torques (forces for prismatic joints) applied by the actuators", units=eff
            ),
            vector(
                "F_ext", "input", 3, "External force on the end-effector frame origin, world axes", unit="N", start=0.0
            ),
            vector("q", "output", n, "Joint positions", units=pos),
            vector("qd", "output", n, "Joint velocities", units=vel),
            vector("p", "output", 3, "End-effector frame origin position, world frame", unit="m"),
            vector("v", "output", 3, "End-effector frame origin linear velocity, world frame", unit="m/s"),
        ]

    # ---- construction ----------------------------------------------------------------------
    def __init__(self, robot: RobotModel | str, params: Mapping[str, object] | None = None) -> None:
        robot = _robot(robot)
        model = robot.model
        if model.nq != model.nv:
            raise ValueError(f"robot {robot.name!r}: nq = {model.nq} != nv = {model.nv}; only 1-dof joints supported")
        n = model.nq
        self.n = n
        v = checks.checked_parameters(self.declarations(robot), params or {})
        self.payload_mass = v["payload_mass"]
        q0, qd0 = v["q0"], v["qd0"]
        self.viscous_friction = v["viscous_friction"]
        self.coulomb_friction = v["coulomb_friction"]
        self.coulomb_velocity = v["coulomb_velocity"]
        self.h_max = v["h_max"]
        self.q0, self.qd0 = q0, qd0

        true_model = model.copy()
        add_payload(true_model, robot.end_effector_id, self.payload_mass)
        #: the true robot (with the payload) this plant integrates
        self.robot = RobotModel(spec=robot.spec, model=true_model, end_effector_id=robot.end_effector_id)
        self._model = true_model
        self._data = true_model.createData()
        self._fid = robot.end_effector_id

        # state and views
        self._x = np.concatenate([q0, qd0])
        self._x_prev = self._x.copy()
        self._q = self._x[:n]
        self._qd = self._x[n:]

        # inputs held over a step (u copied once per step), derivative scratch
        self._u = np.zeros(n + 3)
        self._tau_in = self._u[:n]
        self._F = self._u[n:]
        self._f_on = False  # J_p(q)^T F_ext needed at every RK4 stage
        #: J_p of a chain of prismatic joints does not depend on q: J_p^T F_ext is then added once per step
        self._fixed_jp = None
        if all(robot.prismatic):
            self._fixed_jp = pin.computeFrameJacobian(true_model, self._data, q0, self._fid, _LWA)[:3].copy()
        self._tau_ext = np.zeros(n)
        self._tau_held = self._tau_in  # tau, or tau + J_p^T F_ext with a fixed J_p (see _load_inputs)
        self._viscous_on = bool(np.any(self.viscous_friction > 0.0))
        self._coulomb_on = bool(np.any(self.coulomb_friction > 0.0))
        self._derivative = self._make_derivative()

        # outputs cache (valid until the state changes)
        self._y = np.zeros(2 * n + 6)
        self._y_valid = False

        self.integrator = FixedStepRK4(self._derivative, 2 * n, self.h_max)

    @property
    def q(self) -> np.ndarray:
        """Joint positions now (a copy)."""
        return self._q.copy()

    @property
    def qd(self) -> np.ndarray:
        """Joint velocities now (a copy)."""
        return self._qd.copy()

    # ---- core protocol -----------------------------------------------------------------------
    def der(self, x: np.ndarray, u: np.ndarray, t: float, out: np.ndarray) -> None:
        """dx/dt = (qd, qdd) at state x and input u into ``out``: qdd = ABA(q, qd, tau + tau_f + J_p^T F_ext)."""
        self._load_inputs(u)
        self._derivative(x, u, t, out)

    def outputs(self, t: float, u: np.ndarray, y: np.ndarray) -> None:
        """y = (q, qd, p, v) from the current state (no direct feedthrough: u is not read)."""
        if not self._y_valid:
            n, c = self.n, self._y
            q, qd = self._q, self._qd
            c[:n] = q
            c[n : 2 * n] = qd
            m, d, fid = self._model, self._data, self._fid
            pin.forwardKinematics(m, d, q, qd)
            c[2 * n : 2 * n + 3] = pin.updateFramePlacement(m, d, fid).translation
            c[2 * n + 3 :] = pin.getFrameVelocity(m, d, fid, _LWA).linear
            self._y_valid = True
        y[:] = self._y

    def step(self, t: float, h: float, u: np.ndarray) -> None:
        """Advance (q, qd) over [t, t + h] with u held: RK4 in ceil(h / h_max) equal sub-steps.

        A step that makes the state non-finite is undone and raises ValueError naming the inputs.
        """
        if not (h > 0.0 and math.isfinite(h)):
            if h == 0.0:
                return
            raise ValueError(f"step size h must be a finite number >= 0, got {h!r}")
        x = self._x
        self._load_inputs(u)
        self._x_prev[:] = x
        self.integrator.integrate(x, u, t, h)
        self._y_valid = False
        if not math.isfinite(x.dot(x)):
            np.copyto(x, self._x_prev)
            raise ValueError(
                f"arm state became non-finite over [{t!r}, {t + h!r}] with tau = {self._tau_in.tolist()!r}, "
                f"F_ext = {self._F.tolist()!r}; state left at t = {t!r}"
            )

    def get_state(self) -> list[float]:
        """[q[1..n], qd[1..n]]: everything needed to restore the plant bit-identically."""
        return self._x.tolist()

    def set_state(self, state) -> None:
        """Restore a state from :meth:`get_state`."""
        arr = np.array(state, dtype=float).reshape(-1)
        if arr.size != 2 * self.n:
            raise ValueError(f"arm state must have {2 * self.n} entries (q, qd), got {arr.size}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"arm state must be finite, got {arr.tolist()!r}")
        np.copyto(self._x, arr)
        self._y_valid = False

    # ---- helpers -------------------------------------------------------------------------------
    def total_energy(self) -> float:
        """Kinetic + potential energy (J) of the true model at the current state (potential 0 at z = 0)."""
        m, d = self._model, self._data
        kinetic = pin.computeKineticEnergy(m, d, self._q, self._qd)
        return float(kinetic + pin.computePotentialEnergy(m, d, self._q))

    def gravity_torque(self, q=None) -> np.ndarray:
        """g(q) of the true model (payload included): the torque that holds the arm at rest at q."""
        q = self._q if q is None else checks.finite_vector("q", q, self.n)
        return pin.computeGeneralizedGravity(self._model, self._data, q).copy()

    def end_effector_jacobian(self, q=None) -> np.ndarray:
        """J_p(q): linear rows of the end-effector frame Jacobian, LOCAL_WORLD_ALIGNED (3 x n)."""
        q = self._q if q is None else checks.finite_vector("q", q, self.n)
        return pin.computeFrameJacobian(self._model, self._data, q, self._fid, _LWA)[:3].copy()

    # ---- hot path ------------------------------------------------------------------------------
    def _load_inputs(self, u: np.ndarray) -> None:
        u_held = self._u
        u_held[:] = u
        n = self.n
        force = u_held[n] != 0.0 or u_held[n + 1] != 0.0 or u_held[n + 2] != 0.0
        self._f_on = force and self._fixed_jp is None
        self._tau_held = self._tau_in
        if self._f_on:
            self._wrench[:3] = self._F
        elif force:  # fixed J_p: the generalized force J_p^T F_ext is the same at every stage
            self._F.dot(self._fixed_jp, out=self._tau_ext)
            self._tau_held = np.add(self._tau_in, self._tau_ext, out=self._tau_ext)

    def _make_derivative(self):
        """dx/dt with the inputs held by :meth:`_load_inputs` (its u and t are not read again).

        A closure over preallocated buffers: no allocation beyond Pinocchio's returned arrays,
        no attribute lookup but the held torque and the input flag, and the J_p^T F_ext and friction
        terms skipped when they are zero (J_p^T F_ext is in the held torque when J_p is fixed).
        """
        n = self.n
        model, data, fid = self._model, self._data, self._fid
        wrench = self._wrench = np.zeros(6)  # (F_ext, 0): J^T wrench = J_p^T F_ext, no [:3] slice
        tau_buf, tmp = np.zeros(n), np.zeros(n)
        b, f_c, inv_vs = self.viscous_friction, self.coulomb_friction, 1.0 / self.coulomb_velocity
        viscous_on, coulomb_on = self._viscous_on, self._coulomb_on
        aba, jacobian, add, sub, mul, tanh = (
            pin.aba,
            pin.computeFrameJacobian,
            np.add,
            np.subtract,
            np.multiply,
            np.tanh,
        )
        arm = self

        def derivative(x: np.ndarray, u: np.ndarray, t: float, out: np.ndarray) -> None:
            q = x[:n]
            qd = x[n:]
            tau = arm._tau_held
            if arm._f_on:  # tau + J_p(q)^T F_ext
                wrench.dot(jacobian(model, data, q, fid, _LWA), out=tmp)
                tau = add(tau, tmp, out=tau_buf)
            if viscous_on:  # - b qd
                mul(b, qd, out=tmp)
                tau = sub(tau, tmp, out=tau_buf)
            if coulomb_on:  # - f_c tanh(qd / v_s)
                mul(qd, inv_vs, out=tmp)
                tanh(tmp, out=tmp)
                mul(f_c, tmp, out=tmp)
                tau = sub(tau, tmp, out=tau_buf)
            out[:n] = qd
            out[n:] = aba(model, data, q, qd, tau)

        return derivative
