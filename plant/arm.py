"""The Modelica-style arm: rigid-body dynamics of a catalogue robot with payload, joint friction and end stops.

States x = (q, qd), inputs u = (tau, F_ext, M_ext), outputs y = (q, qd, p, v, at_limit,
limit_torque). The model is

    M(q) qdd + C(q, qd) qd + g(q) = tau + tau_f + tau_stop + J_p(q)^T F_ext + J_w(q)^T M_ext,
    tau_f = -b qd - f_c tanh(qd / v_s),

the joint-space dynamics of a manipulator with viscous and Coulomb joint friction and an
end-effector wrench (Siciliano, Sciavicco, Villani & Oriolo, *Robotics: Modelling, Planning and
Control*, 2009, ch. 7, where h_e = -(F_ext, M_ext) is the wrench the arm exerts), with sign(qd)
smoothed by tanh(qd / v_s). F_ext is a force at the end-effector frame origin and M_ext a moment
on that frame, both in world axes, so J_p and J_w are the linear and angular rows of that frame's
LOCAL_WORLD_ALIGNED Jacobian. tau_stop is the joints' end stops at q_min / q_max (the URDF's
limits by default; :mod:`plant.end_stops`): zero inside the limits, so a motion that stays inside
is the same as without them, bit for bit. qdd comes from Pinocchio's
articulated-body algorithm (ABA; Featherstone, *Rigid Body Dynamics Algorithms*, 2008, ch. 7) on a
private copy of the robot model that carries the payload; the solver is classic RK4 in sub-steps
(:class:`plant.integrator.FixedStepRK4`). No FMI import: a skin maps FMI variables onto this core
(the core protocol of :mod:`fmu_sources.interface.declarations`).

Two implementations of the same step and outputs, twins (docs/compiled-cores.md): the readable
:class:`ReadableArmModel` (numpy, :class:`~plant.integrator.FixedStepRK4` over the derivative
closure, :class:`~plant.end_stops.EndStops`) and :class:`ArmModel`, its compiled subclass
(:mod:`fmu_sources.compiled.arm`): the RK4 stages, friction and end
stops compiled around the Pinocchio calls, with the reference's arithmetic (bit for bit but the
ulps of tanh in Coulomb friction). For a chain of prismatic joints (cartesian3) the compiled path
needs no Pinocchio call at all: M, g and J are constant there (``ArmModel._packed_params`` says why),
so qdd = M^-1 (tau - g) and the whole step is one kernel call.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import pinocchio as pin

from fmu_sources.compiled.arm import (
    arm_begin,
    arm_finish,
    arm_outputs,
    arm_stage,
    arm_stage_state,
    arm_stage_torque_wrench,
    copy_outputs,
    params_layout,
    prismatic_outputs,
    prismatic_step,
    set_tableau,
    work_layout,
)
from fmu_sources.interface import checks
from fmu_sources.interface.declarations import Variable, boolean, real, vector
from plant.end_stops import EndStops, default_stop_gains
from plant.integrator import FixedStepRK4
from plant.robots import RobotModel, add_payload, load_robot

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
#: smallest h_max accepted (s): with MAX_SUBSTEPS per doStep it bounds a doStep's work
MIN_H_MAX = 1e-6


def _robot(robot: RobotModel | str) -> RobotModel:
    return load_robot(robot) if isinstance(robot, str) else robot


def apparent_inertia(robot: RobotModel) -> np.ndarray:
    """I_i = 1 / (M(q_home)^-1)_ii: the inertia (mass) joint i moves with the other joints free, at home."""
    model = robot.model
    inverse = pin.computeMinverse(model, model.createData(), robot.q_home)
    return 1.0 / np.diag(inverse)  # computeMinverse fills the upper triangle, the diagonal included


def _viscous_unit(prismatic: bool) -> str:
    return "N.s/m" if prismatic else "N.m.s/rad"


def _stiffness_unit(prismatic: bool) -> str:
    return "N/m" if prismatic else "N.m/rad"


def _limits(robot: RobotModel) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The model's (URDF's) position limits; an infinite one becomes the largest float (no stop)."""
    big = float(np.finfo(float).max)
    lower = np.nan_to_num(robot.model.lowerPositionLimit, nan=-big, neginf=-big, posinf=big)
    upper = np.nan_to_num(robot.model.upperPositionLimit, nan=big, neginf=-big, posinf=big)
    return tuple(lower.tolist()), tuple(upper.tolist())


class ReadableArmModel:
    """Arm plant core: ``der`` (dx/dt), ``outputs``, ``step`` (RK4 sub-steps <= h_max), state I/O.

    ``ReadableArmModel(robot, params)``, and its compiled twin ``ArmModel(robot, params)``: ``robot``
    is a :class:`~plant.robots.RobotModel` or a catalogue name; ``params`` maps the parameter names
    of :meth:`declarations` to values (vectors as arrays of n entries); missing ones take their
    declared start. The payload is added to a private copy
    of the model, so the caller's ``robot`` is left unchanged.

    Flat layouts (declaration order): u = [tau[1..n], F_ext[1..3], M_ext[1..3]],
    y = [q[1..n], qd[1..n], p[1..3], v[1..3], at_limit, limit_torque[1..n]],
    state = [q[1..n], qd[1..n]]. For callers of the layouts before M_ext and the limit outputs,
    u may also be [tau, F_ext] (M_ext = 0) and y any leading part of the outputs (y = [q, qd, p, v]).

    End stops (``joint_limits``, on by default): ``q_min`` / ``q_max`` start at the URDF's limits;
    ``at_limit`` is 1.0 while any joint is at or beyond one of them, whether or not the stops are on
    (a Real 0/1 flag: the co-simulation reads and records Real outputs), and ``limit_torque`` is
    tau_stop at the current state (0 with the stops off).

    This class steps by the readable path (module docstring); :class:`ArmModel` by the compiled one.
    ``der`` is always the readable derivative, and a caller that replaces ``integrator.der`` (to
    watch the stages) gets the readable step.
    """

    # ---- declarations ----------------------------------------------------------------------
    @staticmethod
    def declarations(robot: RobotModel | str) -> list[Variable]:
        """Parameters, inputs and outputs of the arm of ``robot`` (n joints), with SI units."""
        robot = _robot(robot)
        n = robot.nq
        pos, vel, eff = robot.position_units, robot.velocity_units, robot.effort_units
        lower, upper = _limits(robot)
        stop_stiffness, stop_damping = default_stop_gains(apparent_inertia(robot), robot.prismatic)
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
                unbounded="joint positions: may start beyond q_min / q_max (the end stop then pushes back)",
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
            boolean(
                "joint_limits",
                "true: a stiff, damped end stop acts beyond q_min and q_max of each joint; false: none "
                "(the joints pass through; at_limit still reports it)",
                True,
            ),
            vector(
                "q_min",
                "parameter",
                n,
                "Lower position limit of each joint, where its end stop begins (start: the URDF's)",
                start=lower,
                units=pos,
                unbounded="a joint position, below q_max (the largest float: no stop)",
            ),
            vector(
                "q_max",
                "parameter",
                n,
                "Upper position limit of each joint, where its end stop begins (start: the URDF's)",
                start=upper,
                units=pos,
                unbounded="a joint position, above q_min (the largest float: no stop)",
            ),
            vector(
                "limit_stiffness",
                "parameter",
                n,
                "End-stop stiffness k of each joint: tau_stop = -(k e + clamp(d qd, -k |e|, k |e|)), "
                "e the penetration beyond the limit (0: no stop)",
                start=stop_stiffness,
                units=[_stiffness_unit(p) for p in robot.prismatic],
                min=0.0,
            ),
            vector(
                "limit_damping",
                "parameter",
                n,
                "End-stop damping d of each joint (acts only while the joint penetrates, bounded by k |e|: "
                "never pulls)",
                start=stop_damping,
                units=[_viscous_unit(p) for p in robot.prismatic],
                min=0.0,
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
            vector("M_ext", "input", 3, "External moment on the end-effector frame, world axes", unit="N.m", start=0.0),
            vector("q", "output", n, "Joint positions", units=pos),
            vector("qd", "output", n, "Joint velocities", units=vel),
            vector("p", "output", 3, "End-effector frame origin position, world frame", unit="m"),
            vector("v", "output", 3, "End-effector frame origin linear velocity, world frame", unit="m/s"),
            real(
                "at_limit",
                "output",
                "1 while any joint is at or beyond q_min / q_max (an end stop is hit), else 0",
                "1",
            ),
            vector(
                "limit_torque",
                "output",
                n,
                "End-stop torque (force for prismatic joints) on each joint now: 0 inside the limits",
                units=eff,
            ),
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
        self.joint_limits = bool(v["joint_limits"])
        self.q_min, self.q_max = v["q_min"], v["q_max"]
        self.limit_stiffness, self.limit_damping = v["limit_stiffness"], v["limit_damping"]
        for i, (lo, hi) in enumerate(zip(self.q_min.tolist(), self.q_max.tolist()), start=1):
            if not lo < hi:
                raise ValueError(f"q_min[{i}] = {lo!r} must be below q_max[{i}] = {hi!r}")
        #: the end stops (evaluated whether on or not: at_limit reports a joint beyond its limit either way)
        self.end_stops = EndStops(self.q_min, self.q_max, self.limit_stiffness, self.limit_damping)
        self._stops_on = self.joint_limits and bool(np.any(self.limit_stiffness > 0.0))
        if self._stops_on:  # an arm started beyond an end stop would be thrown back by it at once
            for i, (q, lo, hi) in enumerate(zip(q0.tolist(), self.q_min.tolist(), self.q_max.tolist()), start=1):
                if not lo <= q <= hi:
                    raise ValueError(
                        f"q0[{i}] = {q!r} is outside the joint's limits q_min[{i}] = {lo!r}, q_max[{i}] = {hi!r}: "
                        "start the arm inside them, or set joint_limits false"
                    )

        true_model = model.copy()
        add_payload(true_model, robot.end_effector_id, self.payload_mass)
        #: the true robot (with the payload) this plant integrates
        self.robot = RobotModel(spec=robot.spec, model=true_model, end_effector_id=robot.end_effector_id)
        self._model = true_model
        self._data = true_model.createData()
        self._fid = robot.end_effector_id

        # state and views: in the compiled path's work array (fmu_sources.compiled.arm.work_layout)
        x_at, x_prev_at, stage_at, _, _, _, tau_stage_at, _, _, y_at, work_size = work_layout(n)
        self._work = np.zeros(work_size)
        self._x = self._work[x_at : x_at + 2 * n]
        self._x[:n] = q0
        self._x[n:] = qd0
        self._x_prev = self._work[x_prev_at : x_prev_at + 2 * n]
        self._q = self._x[:n]
        self._qd = self._x[n:]
        self._q_stage = self._work[stage_at : stage_at + n]
        self._qd_stage = self._work[stage_at + n : stage_at + 2 * n]
        self._tau_stage = self._work[tau_stage_at : tau_stage_at + n]
        self._u_sizes = (n + 6, n + 3)

        # inputs held over a step (u copied once per step), derivative scratch
        self._u = np.zeros(n + 6)
        self._u_no_moment = self._u[: n + 3]  # u = [tau, F_ext] (the layout before M_ext)
        self._tau_in = self._u[:n]
        self._F = self._u[n : n + 3]
        self._M = self._u[n + 3 :]
        self._f_on = False  # J(q)^T (F_ext, M_ext) needed at every RK4 stage
        #: the Jacobian of a chain of prismatic joints does not depend on q: J_p^T F_ext + J_w^T M_ext
        #: is then added once per step (J_w = 0 there: a moment moves no prismatic joint)
        self._fixed_jp = self._fixed_jw = None
        if all(robot.prismatic):
            jacobian = pin.computeFrameJacobian(true_model, self._data, q0, self._fid, _LWA)
            self._fixed_jp, self._fixed_jw = jacobian[:3].copy(), jacobian[3:].copy()
        self._moment_moves = self._fixed_jw is None or bool(np.any(self._fixed_jw != 0.0))
        self._tau_ext = np.zeros(n)
        self._tau_held = self._tau_in  # tau, or tau + J_p^T F_ext with a fixed J_p (see _load_inputs)
        self._viscous_on = bool(np.any(self.viscous_friction > 0.0))
        self._coulomb_on = bool(np.any(self.coulomb_friction > 0.0))
        self._derivative = self._make_derivative()

        # outputs cache (valid until the state changes)
        self._y = self._work[y_at : y_at + 3 * n + 7]
        self._y_valid = False
        self._y_stop = self._y[2 * n + 7 :]  # limit_torque
        self._y_stop_zero = True

        #: the reference solver: FixedStepRK4 over the derivative closure (numpy and Pinocchio)
        self.integrator = FixedStepRK4(self._derivative, 2 * n, self.h_max)

        #: prismatic chain: constant M, g and J, the whole step and the outputs in one kernel call each
        self.prismatic_chain = self._fixed_jp is not None
        self._pack()

    def _pack(self) -> None:
        """The step and the outputs of this implementation: the readable path (the compiled twin packs
        the checked parameters for its kernels here)."""
        self._step_now, self._outputs_now = self._readable_step, self._readable_outputs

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
        """dx/dt = (qd, qdd) at state x and input u into ``out``:
        qdd = ABA(q, qd, tau + tau_f + tau_stop + J_p^T F_ext + J_w^T M_ext)."""
        self._load_inputs(u)
        self._derivative(x, u, t, out)

    def outputs(self, t: float, u: np.ndarray, y: np.ndarray) -> None:
        """y = (q, qd, p, v, at_limit, limit_torque) from the current state (no direct feedthrough:
        u is not read); a shorter y gets the leading outputs."""
        if self._y_valid:
            copy_outputs(self._y, y)
        else:
            self._outputs_now(y)
            self._y_valid = True

    def step(self, t: float, h: float, u: np.ndarray) -> None:
        """Advance (q, qd) over [t, t + h] with u held: RK4 in ceil(h / h_max) equal sub-steps.

        The compiled path (:class:`ArmModel`) and the readable one (this class, or when a caller has
        replaced ``integrator.der`` to watch the stages) take the same sub-steps. A step that makes
        the state non-finite is undone and raises ValueError naming the inputs.
        """
        if not (h > 0.0 and math.isfinite(h)):
            if h == 0.0:
                return
            raise ValueError(f"step size h must be a finite number >= 0, got {h!r}")
        if self.integrator.der is self._derivative:
            finite = self._step_now(t, h, u)
        else:
            finite = self._readable_step(t, h, u)
        self._y_valid = False
        if not finite:
            self._load_inputs(u)
            np.copyto(self._x, self._x_prev)
            raise ValueError(
                f"arm state became non-finite over [{t!r}, {t + h!r}] with tau = {self._tau_in.tolist()!r}, "
                f"F_ext = {self._F.tolist()!r}, M_ext = {self._M.tolist()!r}; state left at t = {t!r}"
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

    def end_effector_angular_jacobian(self, q=None) -> np.ndarray:
        """J_w(q): angular rows of the end-effector frame Jacobian, LOCAL_WORLD_ALIGNED (3 x n)."""
        q = self._q if q is None else checks.finite_vector("q", q, self.n)
        return pin.computeFrameJacobian(self._model, self._data, q, self._fid, _LWA)[3:].copy()

    # ---- the readable path: numpy and Pinocchio, FixedStepRK4 over the derivative closure -------
    def _readable_step(self, t: float, h: float, u: np.ndarray) -> bool:
        """The reference step (FixedStepRK4 over :meth:`_make_derivative`'s closure); whether x is finite."""
        x = self._x
        self._load_inputs(u)
        self._x_prev[:] = x
        self.integrator.integrate(x, u, t, h)
        return math.isfinite(x.dot(x))

    def _readable_outputs(self, y: np.ndarray) -> None:
        """The reference outputs: Pinocchio's forward kinematics, numpy end stops."""
        n, c = self.n, self._y
        q, qd = self._q, self._qd
        c[:n] = q
        c[n : 2 * n] = qd
        m, d, fid = self._model, self._data, self._fid
        pin.forwardKinematics(m, d, q, qd)
        c[2 * n : 2 * n + 3] = pin.updateFramePlacement(m, d, fid).translation
        c[2 * n + 3 : 2 * n + 6] = pin.getFrameVelocity(m, d, fid, _LWA).linear
        stops = self.end_stops
        at_limit = stops.at_limit(q)
        c[2 * n + 6] = 1.0 if at_limit else 0.0
        if at_limit and self._stops_on and stops.penetrating(q):
            stops.torque(qd, self._y_stop)
            self._y_stop_zero = False
        elif not self._y_stop_zero:
            self._y_stop[:] = 0.0
            self._y_stop_zero = True
        if y.shape[0] == c.shape[0]:
            y[:] = c
        else:
            y[:] = c[: y.shape[0]]

    # ---- hot path ------------------------------------------------------------------------------
    def _load_inputs(self, u: np.ndarray) -> None:
        u_held = self._u
        n = self.n
        size = len(u)
        if size == n + 6:
            u_held[:] = u
        elif size == n + 3:  # [tau, F_ext]: no moment
            self._u_no_moment[:] = u
            self._M[:] = 0.0
        else:
            raise ValueError(f"arm input u must have {n + 6} entries (tau, F_ext, M_ext), got {size}")
        force = u_held[n] != 0.0 or u_held[n + 1] != 0.0 or u_held[n + 2] != 0.0
        moment = self._moment_moves and (u_held[n + 3] != 0.0 or u_held[n + 4] != 0.0 or u_held[n + 5] != 0.0)
        self._f_on = (force or moment) and self._fixed_jp is None
        self._tau_held = self._tau_in
        if self._f_on:
            self._wrench[:3] = self._F
            self._wrench[3:] = self._M
        elif force or moment:  # fixed J: the generalized force J^T (F_ext, M_ext) is the same at every stage
            tau_ext = self._tau_ext
            if force:
                self._F.dot(self._fixed_jp, out=tau_ext)
            else:
                tau_ext[:] = 0.0
            if moment:
                tau_ext += self._M.dot(self._fixed_jw)
            self._tau_held = np.add(self._tau_in, tau_ext, out=tau_ext)

    def _make_derivative(self):
        """dx/dt with the inputs held by :meth:`_load_inputs` (its u and t are not read again).

        A closure over preallocated buffers: no allocation beyond Pinocchio's returned arrays,
        no attribute lookup but the held torque and the input flag, and the J^T (F_ext, M_ext) and
        friction terms skipped when they are zero (J^T (F_ext, M_ext) is in the held torque when J is
        fixed). The end stops cost one clamp and a count of non-zero penetrations per stage
        (:meth:`~plant.end_stops.EndStops.penetrating`); their torque is computed and added only while a
        joint is beyond a limit.
        """
        n = self.n
        model, data, fid = self._model, self._data, self._fid
        wrench = self._wrench = np.zeros(6)  # (F_ext, M_ext): J^T wrench = J_p^T F_ext + J_w^T M_ext
        tau_buf, tmp, stop_buf = np.zeros(n), np.zeros(n), np.zeros(n)
        b, f_c, inv_vs = self.viscous_friction, self.coulomb_friction, 1.0 / self.coulomb_velocity
        viscous_on, coulomb_on = self._viscous_on, self._coulomb_on
        stops_on, penetrating, stop_torque = self._stops_on, self.end_stops.penetrating, self.end_stops.torque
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
            if arm._f_on:  # tau + J_p(q)^T F_ext + J_w(q)^T M_ext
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
            if stops_on and penetrating(q):  # + tau_stop (plant.end_stops), only beyond a limit
                tau = add(tau, stop_torque(qd, stop_buf), out=tau_buf)
            out[:n] = qd
            out[n:] = aba(model, data, q, qd, tau)

        return derivative


class ArmModel(ReadableArmModel):
    """The arm of :class:`ReadableArmModel`, stepped by the compiled path (:mod:`fmu_sources.compiled.arm`):
    the RK4 stages, friction and end stops compiled around Pinocchio's ABA, or for a prismatic chain
    the whole step in one kernel. Construction, validation, state and ``der`` are the readable twin's."""

    def _pack(self) -> None:
        """The compiled step and outputs, the parameters packed once for their kernels."""
        self._params = self._packed_params()
        self._dt = math.nan  # sub-step length of the tableau in the work array
        #: the arguments of every ABA call: the stage state and torque, views into the work array
        self._aba_args = (self._model, self._data, self._q_stage, self._qd_stage, self._tau_stage)
        if self.prismatic_chain:
            self._step_now, self._outputs_now = self._prismatic_step, self._prismatic_outputs
        else:
            self._step_now, self._outputs_now = self._aba_step, self._aba_outputs

    # ---- the compiled path (fmu_sources.compiled.arm) -------------------------------------------------
    def _packed_params(self) -> np.ndarray:
        """The parameters in the layout of :func:`fmu_sources.compiled.arm.params_layout`.

        For a prismatic chain also M^-1, g, J = (J_p; J_w), p(q_ref) and q_ref = q0. Every link of such
        a chain keeps its orientation, so the kinetic energy 1/2 sum_i m_i |v_ci|^2 has v_ci = sum_j a_j qd_j
        with constant world axes a_j: M(q) is constant, the Coriolis and centrifugal terms (from dM/dq)
        are zero, and the potential sum_i m_i g0 . p_ci is linear in q, so g(q) is constant. Hence
        ABA(q, qd, tau) = M^-1 (tau - g) exactly (to rounding), and the frame position p(q) =
        p(q_ref) + J_p (q - q_ref) and its velocity v = J_p qd are exact (Featherstone 2008, ch. 7, for
        the dynamics; Siciliano et al. 2009, ch. 3, for the Jacobian of a prismatic joint: its axis).
        """
        n = self.n
        viscous, coulomb, inv_vs, q_min, q_max, stiffness, damping, flags = params_layout(n)[:8]
        m_inv, gravity, jacobian, p_ref, q_ref, size = params_layout(n)[8:]
        p = np.zeros(size)
        p[viscous : viscous + n] = self.viscous_friction
        p[coulomb : coulomb + n] = self.coulomb_friction
        p[inv_vs : inv_vs + n] = 1.0 / self.coulomb_velocity
        p[q_min : q_min + n] = self.q_min
        p[q_max : q_max + n] = self.q_max
        p[stiffness : stiffness + n] = self.limit_stiffness
        p[damping : damping + n] = self.limit_damping
        p[flags : flags + 3] = (float(self._viscous_on), float(self._coulomb_on), float(self._stops_on))
        if self.prismatic_chain:
            model, data, q0 = self._model, self._model.createData(), self.q0
            upper = pin.computeMinverse(model, data, q0)  # fills the upper triangle
            inverse = np.triu(upper) + np.triu(upper, 1).T
            p[m_inv : m_inv + n * n] = inverse.reshape(-1)
            p[gravity : gravity + n] = pin.computeGeneralizedGravity(model, data, q0)
            p[jacobian : jacobian + 6 * n] = np.vstack([self._fixed_jp, self._fixed_jw]).reshape(-1)
            pin.framesForwardKinematics(model, data, q0)
            p[p_ref : p_ref + 3] = data.oMf[self._fid].translation
            p[q_ref : q_ref + n] = q0
        return p

    def _checked_input(self, u) -> np.ndarray:
        """u as a float array of n + 6 or n + 3 entries (the two layouts), else ValueError."""
        if u.__class__ is not np.ndarray or u.shape[0] not in self._u_sizes:
            u = np.asarray(u, dtype=float)
            if u.shape[0] not in self._u_sizes:
                raise ValueError(f"arm input u must have {self.n + 6} entries (tau, F_ext, M_ext), got {u.shape[0]}")
        return u

    def _prismatic_step(self, t: float, h: float, u: np.ndarray) -> bool:
        """The whole step in one kernel (:func:`fmu_sources.compiled.arm.prismatic_step`); whether x is finite."""
        u = self._checked_input(u)
        substeps = self.integrator.substeps(h)
        return prismatic_step(self.n, substeps, h / substeps, self._work, self._params, u)

    def _prismatic_outputs(self, y: np.ndarray) -> None:
        prismatic_outputs(self.n, self._work, self._params, y)

    def _aba_step(self, t: float, h: float, u: np.ndarray) -> bool:
        """Compiled RK4 stages around four Pinocchio ABA calls per sub-step (and four Jacobians with a
        wrench): the reference's arithmetic, bit for bit but Coulomb friction's tanh (the platform's
        libm instead of numpy's own); whether x is finite."""
        if u.__class__ is not np.ndarray or u.shape[0] not in self._u_sizes:
            u = self._checked_input(u)
        substeps = self.integrator.substeps(h)
        dt = h / substeps
        work, params, n = self._work, self._params, self.n
        if dt != self._dt:
            set_tableau(work, n, dt)
            self._dt = dt
        model, data, q, qd, tau = self._aba_args
        aba = pin.aba
        finite = True
        last = substeps - 1
        if arm_begin(n, work, params, u):  # a wrench: J(q)^T (F_ext, M_ext) at every stage
            jacobian, fid = pin.computeFrameJacobian, self._fid
            for i in range(substeps):
                arm_stage_torque_wrench(work, params, jacobian(model, data, q, fid, _LWA))
                qdd = aba(model, data, q, qd, tau)
                for stage in (2, 3, 4):
                    arm_stage_state(stage, work, qdd)
                    arm_stage_torque_wrench(work, params, jacobian(model, data, q, fid, _LWA))
                    qdd = aba(model, data, q, qd, tau)
                finite = arm_finish(work, params, qdd, i < last)
        else:
            for i in range(substeps):
                qdd = aba(model, data, q, qd, tau)
                arm_stage(2, work, params, qdd)
                qdd = aba(model, data, q, qd, tau)
                arm_stage(3, work, params, qdd)
                qdd = aba(model, data, q, qd, tau)
                arm_stage(4, work, params, qdd)
                qdd = aba(model, data, q, qd, tau)
                finite = arm_finish(work, params, qdd, i < last)
        return finite

    def _aba_outputs(self, y: np.ndarray) -> None:
        m, d, fid = self._model, self._data, self._fid
        pin.forwardKinematics(m, d, self._q, self._qd)
        position = pin.updateFramePlacement(m, d, fid).translation
        velocity = pin.getFrameVelocity(m, d, fid, _LWA).linear
        arm_outputs(self.n, self._work, self._params, position, velocity, y)
