"""The CoupledDmpController_<robot> core: reference generator + impedance law, joint space.

Per communication point t (paper Fig. 1):

    q, qd --FK (nominal model)--> p, v --> e = p - y --> virtual DMP (9) + phase stop (8)
          --> y, y_dot, y_ddot --> impedance law (eq. 10 or Sec. V) --> tau, held over [t, t + h]

``outputs(t, u, y)`` computes tau from (q, qd) at t and the reference at t; ``step(t, h, u)``
advances the DMPs over [t, t + h] with p = FK(q(t)) held (the sampled-data convention of
``fmu_sources.dmp.coupled``). The DMP start and the held end-effector orientation R0 are latched
together at the first ``step`` (before it, ``outputs`` acts as if the motion started at the
current q; see ``fmu_sources.cores.coupled_dmp``).

Orientation (``orientation``): ``hold`` (default) keeps the hand at R0, the moment
K_o log3(R0 R^T) - D_o w; ``dmp`` runs the pose DMP's orientation half
(``fmu_sources.cores.orientation_reference``: desired and virtual quaternion DMPs, coupled by -k e_o,
on the position DMP's phase, one phase stop on max(|e|, w_o |e_o|)), and the moment tracks
q_r: K_o log3(R_r R^T) - D_o (w - w_r). The orientation start q_0 is latched with p's. Outputs
q_r (the held orientation under ``hold``) and e_o = 2 log(q q_r^-1). ``dmp`` needs an
orientation: on cartesian3 (prismatic joints only) it is an error.

Goal inputs: u = [q, qd, g, g_o]. g (``fmu_sources.cores.coupled_dmp``) and the goal orientation g_o
(``fmu_sources.cores.orientation_reference``: the rotation from q_0 to the goal) are read until the start
latch with ``goal_input`` false (a later change ignored, with one warning each), or followed online
through their goal filters (the same alpha_g, the same scaled time) with ``goal_input`` true. Under
``hold`` g_o is read but unused. An input array without the g_o (or g) entries leaves it at the
value the core was built with.

Laws (``law``): ``inverse_dynamics`` — :class:`fmu_sources.cores.impedance.InverseDynamicsImpedance`
with K_d, D_d, Lambda_d; ``jacobian_transpose`` — :class:`fmu_sources.cores.impedance.JacobianTransposePd`
with K_p, D_p. Each law reads only its own gains (``TASK_GAINS``). Both on the nominal model with
``nominal_payload_mass``.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from fmu_sources.compiled.impedance import HOLD, HOLD_HERE, TRACK
from fmu_sources.cores.coupled_dmp import (
    REFERENCE_DEFAULTS,
    REFERENCE_STATE_SIZE,
    ReferenceGenerator,
    goal_declaration,
    reference_outputs,
    reference_parameters,
    split_goal,
)
from fmu_sources.cores.impedance import InverseDynamicsImpedance, JacobianTransposePd
from fmu_sources.cores.orientation_reference import (
    ORIENTATION_DEFAULTS,
    ORIENTATION_STATE_SIZE,
    OrientationReference,
    orientation_goal_declaration,
    orientation_outputs,
    orientation_parameters,
    split_orientation_goal,
)
from fmu_sources.dmp import quaternion
from fmu_sources.interface import catalogue, checks
from fmu_sources.interface.declarations import Variable, real, string, vector
from plant.robots import RobotModel, add_payload, load_robot

LAWS = ("inverse_dynamics", "jacobian_transpose")

CONTROLLER_PARAMETERS = (
    "law",
    "K_d",
    "D_d",
    "Lambda_d",
    "K_p",
    "D_p",
    "K_o",
    "D_o",
    "D_null",
    "nominal_payload_mass",
    *ORIENTATION_DEFAULTS,
)

#: the task-space stiffness and damping parameters of each law: K_d, D_d of eq. (10); K_p, D_p of Sec. V
TASK_GAINS: dict[str, tuple[str, str]] = {"inverse_dynamics": ("K_d", "D_d"), "jacobian_transpose": ("K_p", "D_p")}


def task_gains(params: Mapping[str, object]) -> tuple[np.ndarray, np.ndarray]:
    """(stiffness, damping), 3 each, of the law ``params["law"]`` selects (module docstring)."""
    stiffness, damping = TASK_GAINS[str(params["law"])]
    return tuple(np.broadcast_to(np.asarray(params[k], dtype=float), (3,)).copy() for k in (stiffness, damping))


def controller_defaults(robot: RobotModel | str) -> dict[str, object]:
    """All parameter defaults for ``robot`` (a model or a catalogue name): the reference's, then the
    robot's own from its catalogue entry (:attr:`fmu_sources.interface.catalogue.Robot.controller`; a model
    built from a run-time entry carries it, :attr:`plant.robots.RobotModel.entry`)."""
    if isinstance(robot, str):
        entry = catalogue.robot(robot)
    else:
        entry = robot.entry if robot.entry is not None else catalogue.robot(robot.name)
    return {**REFERENCE_DEFAULTS, **ORIENTATION_DEFAULTS, **entry.controller}


def _robot(robot: RobotModel | str) -> RobotModel:
    return load_robot(robot) if isinstance(robot, str) else robot


def nominal_model(robot: RobotModel, payload_mass: float) -> RobotModel:
    """A private copy of ``robot`` carrying ``payload_mass`` at its end effector (the controller's model)."""
    model = robot.model.copy()
    add_payload(model, robot.end_effector_id, payload_mass)
    return RobotModel(spec=robot.spec, model=model, end_effector_id=robot.end_effector_id, entry=robot.entry)


class ControllerCore:
    """CoupledDmpController_<robot>: inputs q, qd, g, g_o; outputs tau, p, v, y, y_d, e, s, tau_a, q_r, e_o.

    ``ControllerCore(robot, params)``: ``robot`` a :class:`~plant.robots.RobotModel` (an FMU
    loads the URDF in its resources) or a catalogue name; ``params`` {name: value}, missing
    names take the robot's defaults (:meth:`declarations`). The caller's model is not changed.
    """

    def __init__(self, robot: RobotModel | str, params: Mapping[str, object] | None = None) -> None:
        robot = _robot(robot)
        defaults = controller_defaults(robot)
        params, goal = split_goal(params or {}, defaults)  # g: the goal input's initial value
        params, g_o = split_orientation_goal(params, defaults)  # g_o: the goal orientation input's (normalised)
        v = checks.checked_parameters(self.declarations(robot), params)
        law = v["law"]
        K_d, D_d, Lambda_d = v["K_d"], v["D_d"], v["Lambda_d"]
        K_p, D_p = v["K_p"], v["D_p"]
        K_o, D_o, D_null = v["K_o"], v["D_o"], v["D_null"]
        payload = v["nominal_payload_mass"]
        reference = ReferenceGenerator({**{name: v[name] for name in REFERENCE_DEFAULTS if name != "g"}, "g": goal})
        nominal = nominal_model(robot, payload)
        if law == "inverse_dynamics":
            self.law = InverseDynamicsImpedance(nominal, K_d, D_d, Lambda_d, K_o, D_o, D_null)
        else:
            self.law = JacobianTransposePd(nominal, K_p, D_p, K_o, D_o, D_null)
        self.robot: RobotModel = nominal
        self.reference = reference
        self.dmp = reference.dmp
        self.n = nominal.nq
        self.law_name = law
        self.orientation = v["orientation"]
        self.pose: OrientationReference | None = None
        if self.orientation == "dmp":
            if not self.law.kin.orientation:
                raise ValueError(
                    f"orientation = 'dmp' needs a robot with an orientation (a revolute joint); robot "
                    f"{robot.name!r} has prismatic joints only: use orientation = 'hold'"
                )
            cfg = reference.config
            self.pose = OrientationReference(
                g_o,
                v["orientation_error_scale"],
                cfg.coupling,
                cfg.tau,
                cfg.k,
                cfg.d,
                cfg.alpha_s,
                cfg.canonical_clock,
                cfg.n_kernels,
                cfg.demo_file,
                cfg.alpha_g if cfg.goal_input else None,
            )
        self._p, self._R = self.law.kin.p, self.law.kin.R  # views, refreshed in place by law.update
        self._R_r = np.eye(3)
        self._q_seen: list[float] | None = None  # q of the last outputs() call (exact floats)
        self._u: np.ndarray | None = None  # the input array of the last call and its q, qd, g views
        self._q = self._qd = np.zeros(0)
        self._goal: np.ndarray | None = None
        self._goal_o: np.ndarray | None = None  # the g_o view of the input array
        self._g_o_raw: list[float] | None = None  # the g_o input last normalised, and its unit quaternion
        self._g_o_unit: tuple = g_o
        self._g_o_warned = False

    @staticmethod
    def declarations(robot: RobotModel | str) -> list[Variable]:
        """Parameters (reference, law, orientation), inputs q, qd, g, g_o, outputs tau, p, v, y, y_d, e, s,
        tau_a, q_r, e_o."""
        model = _robot(robot)
        d = controller_defaults(model)
        n = model.nq
        ref_out = {var.name: var for var in reference_outputs()}
        return [
            *reference_parameters(d),
            string(
                "law",
                "impedance law: inverse_dynamics (target impedance of eq. 10) or jacobian_transpose "
                "(Jacobian-transpose PD on p - y + nominal gravity compensation, Sec. V)",
                str(d["law"]),
                LAWS,
            ),
            vector(
                "K_d",
                "parameter",
                3,
                "target stiffness K_d of eq. (10) (inverse_dynamics only)",
                "N/m",
                d["K_d"],
                min=0.0,
            ),
            vector(
                "D_d",
                "parameter",
                3,
                "target damping D_d of eq. (10) (inverse_dynamics only)",
                "N.s/m",
                d["D_d"],
                min=0.0,
            ),
            vector(
                "Lambda_d",
                "parameter",
                3,
                "target inertia of eq. (10) (inverse_dynamics only)",
                "kg",
                d["Lambda_d"],
                min=0.0,
                min_exclusive=True,
            ),
            vector(
                "K_p",
                "parameter",
                3,
                "P gain K_p of the Sec. V law (jacobian_transpose only)",
                "N/m",
                d["K_p"],
                min=0.0,
            ),
            vector(
                "D_p", "parameter", 3, "D gain of the Sec. V law (jacobian_transpose only)", "N.s/m", d["D_p"], min=0.0
            ),
            real(
                "K_o",
                "parameter",
                "orientation stiffness: holds the initial hand orientation (orientation = hold) "
                "or tracks q_r (orientation = dmp)",
                "N.m/rad",
                d["K_o"],
                min=0.0,
            ),
            real("D_o", "parameter", "orientation damping", "N.m.s/rad", d["D_o"], min=0.0),
            real(
                "D_null",
                "parameter",
                "joint damping in the null space of the task (redundant arms)",
                "N.m.s/rad",
                d["D_null"],
                min=0.0,
            ),
            real(
                "nominal_payload_mass",
                "parameter",
                "payload mass the controller's model assumes at the end effector (the true one is the arm's)",
                "kg",
                d["nominal_payload_mass"],
                min=0.0,
            ),
            *orientation_parameters(d),
            vector(
                "q",
                "input",
                n,
                "joint positions (start: the robot's home posture)",
                model.position_units[0],
                tuple(model.q_home),
                units=model.position_units,
            ),
            vector("qd", "input", n, "joint velocities", model.velocity_units[0], 0.0, units=model.velocity_units),
            goal_declaration(d),
            orientation_goal_declaration(d),
            vector(
                "tau",
                "output",
                n,
                "joint torques (forces) to hold over the step",
                model.effort_units[0],
                0.0,
                units=model.effort_units,
            ),
            vector("p", "output", 3, "end-effector position, forward kinematics of q (nominal model)", "m"),
            vector("v", "output", 3, "end-effector velocity J_p(q) qd (world frame)", "m/s"),
            ref_out["y"],
            ref_out["y_d"],
            ref_out["e"],
            ref_out["s"],
            ref_out["tau_a"],
            *orientation_outputs(),
        ]

    # ---- core protocol ---------------------------------------------------------------------------
    def outputs(self, t: float, u: np.ndarray, y: np.ndarray) -> None:
        """y = [tau (n), p, v, y, y_d, e (3 each), s, tau_a, q_r (4), e_o (3)] for u = [q (n), qd (n), g (3),
        g_o (4)] at time t (u = [q, qd] leaves the goals at the values the core was built with).

        Pinocchio (``law.update``), the DMPs' evaluation at p, then one compiled kernel: the law's torque
        and every output (``law.outputs``; under ``hold`` q_r = R0 and e_o = 2 log(q q_r^-1) with
        ``quaternion.from_matrix``, ``rotation_vector``; the held R0 = R until the start latch).
        """
        if u is not self._u:  # a host passes the same array every step: slice it once
            self._bind(u)
        law, dmp, q = self.law, self.dmp, self._q
        law.update(q, self._qd)
        self._q_seen = q.tolist()
        if self.pose is not None:
            q_r, e_o = self._track(self._p, self._R)
            law.outputs(dmp.y, dmp.y_dot, dmp.y_ddot, dmp.y_d, dmp.e, dmp.phase, dmp.tau_a, TRACK, y)
            n = self.n
            y[n + 17 : n + 24] = [*q_r, *e_o]
            return
        ref = self.reference
        ref.evaluate(self._p, self._goal)
        mode = HOLD if ref.latched else HOLD_HERE
        law.outputs(dmp.y, dmp.y_dot, dmp.y_ddot, dmp.y_d, dmp.e, dmp.phase, dmp.tau_a, mode, y)

    def _track(self, p: np.ndarray, R: np.ndarray) -> tuple[tuple, tuple]:
        """Pose DMP at (p, R): e_o, the shared tau_a of max(|e|, w_o |e_o|), the position reference,
        then the law's orientation reference R_r, w_r (before the latch: as if starting here)."""
        pose, ref, dmp = self.pose, self.reference, self.dmp
        q_m = quaternion.from_matrix(R)
        if not ref.latched:
            pose.place(q_m, self._orientation_goal())
        ori = pose.dmp
        ori.measure(q_m)
        dmp.stop_error = pose.error_scale * ori.error_norm
        ref.evaluate(p, self._goal)
        ori.rates(dmp.tau_a)
        self.law.track_orientation(quaternion.to_matrix(ori.q_r, out=self._R_r), ori.omega_r)
        return ori.q_r, ori.e_o

    def step(self, t: float, h: float, u: np.ndarray) -> None:
        """Advance the DMPs over [t, t + h] with p = FK(q(t)) held (q = u[:n])."""
        ref = self.reference
        if u is not self._u:
            self._bind(u)
        q = self._q
        same = q.tolist() == self._q_seen  # the usual case: the q of the last outputs() call
        if same:
            p, R = self._p, self._R
        else:
            p, R = self.law.kin.pose(q)
        if self.pose is not None:
            self._step_pose(p, R, h, same)
            return
        if not ref.latched:
            self.law.hold_orientation(R)
        ref.advance(p, h, self._goal)

    def _step_pose(self, p: np.ndarray, R: np.ndarray, h: float, evaluated: bool) -> None:
        """Position DMPs, then the quaternion DMPs on the same delta = h / tau_a and the phase they reached."""
        ref, dmp, ori = self.reference, self.dmp, self.pose.dmp
        if not evaluated:  # e_o and tau_a at this q: what outputs() would have computed
            self._track(p, R)
        q_m = ori.q_m
        tau_a = dmp.tau_a
        g_o = self._orientation_goal()
        if not ref.latched:
            self.pose.place(q_m, g_o)  # the g_o input at the latch (outputs() may have seen another)
        elif g_o is not None and self.pose.follow(g_o) and not self._g_o_warned:
            self._g_o_warned = True
            if ref.warn is not None:
                ref.warn(
                    f"g_o changed to {list(g_o)} after the start of the motion: ignored, the goal orientation "
                    f"stays {list(self.pose.g_o)} (set goal_input = true to move the goal online)"
                )
        ref.advance(p, h, self._goal)
        x_end = dmp.phase
        ori.step(q_m, h / tau_a, x_end, float(dmp.canonical.gating(x_end)))

    def _bind(self, u: np.ndarray) -> None:
        self._u = u
        self._q = u[: self.n]
        self._qd = u[self.n : 2 * self.n]
        self._goal = u[2 * self.n : 2 * self.n + 3] if u.size >= 2 * self.n + 3 else None
        self._goal_o = u[2 * self.n + 3 : 2 * self.n + 7] if u.size >= 2 * self.n + 7 else None

    def _orientation_goal(self) -> tuple | None:
        """The g_o input as a unit quaternion (None without one), normalised again only when it changed."""
        if self._goal_o is None:
            return None
        raw = self._goal_o.tolist()
        if raw != self._g_o_raw:
            self._g_o_unit = quaternion.unit_quaternion("g_o", raw)
            self._g_o_raw = raw
        return self._g_o_unit

    def get_state(self) -> list[float]:
        """The reference state (CoupledDmp state, latch flag, start), the held R0 (9, row-major) and,
        with ``orientation = "dmp"``, the orientation reference's state (quaternion DMPs, q_0, goal)."""
        R0 = self.law.R0 if self.law.R0 is not None else np.eye(3)
        state = [*self.reference.get_state(), *R0.reshape(-1).tolist()]
        if self.pose is not None:
            state += self.pose.get_state()
        return state

    def set_state(self, state) -> None:
        """Restore a :meth:`get_state` list."""
        arr = np.asarray(state, dtype=float).reshape(-1)
        size = REFERENCE_STATE_SIZE + 9 + (ORIENTATION_STATE_SIZE if self.pose is not None else 0)
        if arr.size != size or not np.all(np.isfinite(arr)):
            raise ValueError(f"a ControllerCore state is {size} finite numbers, got {state!r}")
        self.reference.set_state(arr[:REFERENCE_STATE_SIZE])
        self.law.hold_orientation(arr[REFERENCE_STATE_SIZE : REFERENCE_STATE_SIZE + 9].reshape(3, 3))
        if self.pose is not None:
            self.pose.set_state(arr[REFERENCE_STATE_SIZE + 9 :])
            self._q_seen = None  # e_o and tau_a of the last outputs() belong to the old state
