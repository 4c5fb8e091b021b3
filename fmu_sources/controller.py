"""The CoupledDmpController_<robot> core: reference generator + impedance law, joint space.

Per communication point t (paper Fig. 1):

    q, qd --FK (nominal model)--> p, v --> e = p - y --> virtual DMP (9) + phase stop (8)
          --> y, y_dot, y_ddot --> impedance law (eq. 10 or Sec. V) --> tau, held over [t, t + h]

``outputs(t, u, y)`` computes tau from (q, qd) at t and the reference at t; ``step(t, h, u)``
advances the DMPs over [t, t + h] with p = FK(q(t)) held (the sampled-data convention of
``fmu_sources.dmp.coupled``). The DMP start and the held end-effector orientation R0 are latched
together at the first ``step`` (before it, ``outputs`` acts as if the motion started at the
current q; see ``fmu_sources.reference``).

Laws (``law``): ``inverse_dynamics`` — :class:`fmu_sources.impedance.InverseDynamicsImpedance`
with K_d, D_d, Lambda_d; ``jacobian_transpose`` — :class:`fmu_sources.impedance.JacobianTransposePd`
with K_p, D_p. Each law reads only its own gains (``TASK_GAINS``). Both on the nominal model with
``nominal_payload_mass``.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from fmu_sources import catalogue, checks
from fmu_sources.declarations import Variable, real, string, vector
from fmu_sources.impedance import InverseDynamicsImpedance, JacobianTransposePd
from fmu_sources.reference import (
    REFERENCE_DEFAULTS,
    REFERENCE_STATE_SIZE,
    ReferenceGenerator,
    goal_declaration,
    reference_outputs,
    reference_parameters,
    split_goal,
)
from plant.robots import RobotModel, add_payload, load_robot

LAWS = ("inverse_dynamics", "jacobian_transpose")

CONTROLLER_PARAMETERS = ("law", "K_d", "D_d", "Lambda_d", "K_p", "D_p", "K_o", "D_o", "D_null", "nominal_payload_mass")

#: the task-space stiffness and damping parameters of each law: K_d, D_d of eq. (10); K_p, D_p of Sec. V
TASK_GAINS: dict[str, tuple[str, str]] = {"inverse_dynamics": ("K_d", "D_d"), "jacobian_transpose": ("K_p", "D_p")}


def task_gains(params: Mapping[str, object]) -> tuple[np.ndarray, np.ndarray]:
    """(stiffness, damping), 3 each, of the law ``params["law"]`` selects (module docstring)."""
    stiffness, damping = TASK_GAINS[str(params["law"])]
    return tuple(np.broadcast_to(np.asarray(params[k], dtype=float), (3,)).copy() for k in (stiffness, damping))


def controller_defaults(robot: RobotModel | str) -> dict[str, object]:
    """All parameter defaults for ``robot`` (a model or a catalogue name): the reference's, then the
    robot's own from its catalogue entry (:attr:`fmu_sources.catalogue.Robot.controller`)."""
    name = robot if isinstance(robot, str) else robot.name
    return {**REFERENCE_DEFAULTS, **catalogue.robot(name).controller}


def _robot(robot: RobotModel | str) -> RobotModel:
    return load_robot(robot) if isinstance(robot, str) else robot


def nominal_model(robot: RobotModel, payload_mass: float) -> RobotModel:
    """A private copy of ``robot`` carrying ``payload_mass`` at its end effector (the controller's model)."""
    model = robot.model.copy()
    add_payload(model, robot.end_effector_id, payload_mass)
    return RobotModel(spec=robot.spec, model=model, end_effector_id=robot.end_effector_id)


class ControllerCore:
    """CoupledDmpController_<robot>: inputs q, qd; outputs tau, p, v, y, y_d, e, s, tau_a.

    ``ControllerCore(robot, params)``: ``robot`` a :class:`~plant.robots.RobotModel` (an FMU
    loads the URDF in its resources) or a catalogue name; ``params`` {name: value}, missing
    names take the robot's defaults (:meth:`declarations`). The caller's model is not changed.
    """

    def __init__(self, robot: RobotModel | str, params: Mapping[str, object] | None = None) -> None:
        robot = _robot(robot)
        params, goal = split_goal(params or {}, controller_defaults(robot))  # g: the goal input's initial value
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
        self._q_seen: list[float] | None = None  # q of the last outputs() call (exact floats)
        self._u: np.ndarray | None = None  # the input array of the last call and its q, qd, g views
        self._q = self._qd = np.zeros(0)
        self._goal: np.ndarray | None = None

    @staticmethod
    def declarations(robot: RobotModel | str) -> list[Variable]:
        """Parameters (reference, then law), inputs q, qd, g, outputs tau, p, v, y, y_d, e, s, tau_a."""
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
                "orientation stiffness holding the initial hand orientation",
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
        ]

    # ---- core protocol ---------------------------------------------------------------------------
    def outputs(self, t: float, u: np.ndarray, y: np.ndarray) -> None:
        """y = [tau (n), p, v, y, y_d, e (3 each), s, tau_a] for u = [q (n), qd (n), g (3)] at time t
        (u = [q, qd] leaves the goal at the value the core was built with)."""
        n = self.n
        law, ref, dmp = self.law, self.reference, self.dmp
        if u is not self._u:  # a host passes the same array every step: slice it once
            self._bind(u)
        q = self._q
        law.update(q, self._qd)
        kin = law.kin
        self._q_seen = q.tolist()
        ref.evaluate(kin.p, self._goal)
        if not ref.latched:
            law.hold_orientation(kin.R)
        tau = law.torque(dmp.y, dmp.y_dot, dmp.y_ddot)
        y[: n + 17] = [
            *tau.tolist(),
            *kin.p.tolist(),
            *kin.v.tolist(),
            *dmp.y.tolist(),
            *dmp.y_d.tolist(),
            *dmp.e.tolist(),
            dmp.phase,
            dmp.tau_a,
        ]

    def step(self, t: float, h: float, u: np.ndarray) -> None:
        """Advance the DMPs over [t, t + h] with p = FK(q(t)) held (q = u[:n])."""
        ref, kin = self.reference, self.law.kin
        if u is not self._u:
            self._bind(u)
        q = self._q
        if q.tolist() == self._q_seen:  # the usual case: the q of the last outputs() call
            p, R = kin.p, kin.R
        else:
            p, R = kin.pose(q)
        if not ref.latched:
            self.law.hold_orientation(R)
        ref.advance(p, h, self._goal)

    def _bind(self, u: np.ndarray) -> None:
        self._u = u
        self._q = u[: self.n]
        self._qd = u[self.n : 2 * self.n]
        self._goal = u[2 * self.n : 2 * self.n + 3] if u.size >= 2 * self.n + 3 else None

    def get_state(self) -> list[float]:
        """The reference state (CoupledDmp state, latch flag, start) and the held R0 (9, row-major)."""
        R0 = self.law.R0 if self.law.R0 is not None else np.eye(3)
        return [*self.reference.get_state(), *R0.reshape(-1).tolist()]

    def set_state(self, state) -> None:
        """Restore a :meth:`get_state` list."""
        arr = np.asarray(state, dtype=float).reshape(-1)
        if arr.size != REFERENCE_STATE_SIZE + 9 or not np.all(np.isfinite(arr)):
            raise ValueError(f"a ControllerCore state is {REFERENCE_STATE_SIZE + 9} finite numbers, got {state!r}")
        self.reference.set_state(arr[:REFERENCE_STATE_SIZE])
        self.law.hold_orientation(arr[REFERENCE_STATE_SIZE:].reshape(3, 3))
