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
with K_p = K_d, D = D_d (Lambda_d unused). Both on the nominal model with ``nominal_payload_mass``.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from fmu_sources import checks
from fmu_sources.declarations import Variable, real, string, vector
from fmu_sources.impedance import InverseDynamicsImpedance, JacobianTransposePd
from fmu_sources.reference import (
    REFERENCE_DEFAULTS,
    REFERENCE_STATE_SIZE,
    ReferenceGenerator,
    reference_outputs,
    reference_parameters,
)
from plant.robots import RobotModel, add_payload, load_robot

LAWS = ("inverse_dynamics", "jacobian_transpose")

#: Sec. V (DESIGN §5): Panda goal = p0 + (0.35, -0.13, 0.23) m, the paper's displacement, from
#: p0 = (0.2, 0.065, 0.33) m with the hand pointing down; also a well-conditioned straight move
#: from the Panda's q_home (p = (0.307, 0, 0.487) m). Smallest singular value of J along both
#: lines >= 0.11.
PANDA_GOAL = (0.55, -0.065, 0.56)

#: Per-robot defaults (DESIGN §5). K_o, D_o, D_null: stiff wrist orientation, light self-motion
#: damping. The Panda's sampled closed loop with them is stable at h = 1 ms and 2 ms (spectral
#: radius of the linearised one-step map 0.9986 / 0.9972, the neutral self-motion position
#: aside); the limit is the hand's small rotational inertia (joint 7: 6.7e-3 kg m2): D_o >= 15
#: N.m.s/rad is unstable at 1 ms (>= 10 at 2 ms), D_null = 10 too with inverse_dynamics.
#: jacobian_transpose needs a slow enough DMP (tau >~ 8 s on the Panda, see JacobianTransposePd).
ROBOT_DEFAULTS: dict[str, dict[str, object]] = {
    "cartesian3": {
        "law": "inverse_dynamics",
        "K_d": 100.0,
        "D_d": 20.0,
        "Lambda_d": 1.0,
        "K_o": 50.0,
        "D_o": 5.0,
        "D_null": 1.0,
        "nominal_payload_mass": 0.0,
        "tau": 4.0,
        "a_sig": 300.0,
        "c_sig": 0.13,
        "g": (0.4, 0.2, 0.2),
    },
    "panda": {
        "law": "jacobian_transpose",
        "K_d": 200.0,
        "D_d": 40.0,
        "Lambda_d": 1.0,
        "K_o": 50.0,
        "D_o": 5.0,
        "D_null": 1.0,
        "nominal_payload_mass": 0.0,
        "tau": 10.0,
        "a_sig": 500.0,
        "c_sig": 0.05,
        "g": PANDA_GOAL,
    },
}

CONTROLLER_PARAMETERS = ("law", "K_d", "D_d", "Lambda_d", "K_o", "D_o", "D_null", "nominal_payload_mass")


def controller_defaults(robot: RobotModel | str) -> dict[str, object]:
    """All parameter defaults (reference + controller) for ``robot`` (a model or a catalogue name)."""
    name = robot if isinstance(robot, str) else robot.name
    own = ROBOT_DEFAULTS.get(name, ROBOT_DEFAULTS["panda"])
    return {**REFERENCE_DEFAULTS, **own}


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
        params = dict(params or {})
        v = checks.checked_parameters(self.declarations(robot), params)
        law = v["law"]
        K_d, D_d, Lambda_d = v["K_d"], v["D_d"], v["Lambda_d"]
        K_o, D_o, D_null = v["K_o"], v["D_o"], v["D_null"]
        payload = v["nominal_payload_mass"]
        reference = ReferenceGenerator({name: v[name] for name in REFERENCE_DEFAULTS})
        nominal = nominal_model(robot, payload)
        if law == "inverse_dynamics":
            self.law = InverseDynamicsImpedance(nominal, K_d, D_d, Lambda_d, K_o, D_o, D_null)
        else:
            self.law = JacobianTransposePd(nominal, K_d, D_d, K_o, D_o, D_null)
        self.robot: RobotModel = nominal
        self.reference = reference
        self.dmp = reference.dmp
        self.n = nominal.nq
        self.law_name = law
        self._q_seen: list[float] | None = None  # q of the last outputs() call (exact floats)
        self._u: np.ndarray | None = None  # the input array of the last call and its q, qd views
        self._q = self._qd = np.zeros(0)

    @staticmethod
    def declarations(robot: RobotModel | str) -> list[Variable]:
        """Parameters (reference, then law), inputs q, qd, outputs tau, p, v, y, y_d, e, s, tau_a."""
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
                "K_d", "parameter", 3, "target stiffness K_d of eq. (10) (= K_p of Sec. V)", "N/m", d["K_d"], min=0.0
            ),
            vector("D_d", "parameter", 3, "target damping D_d of eq. (10) (= D of Sec. V)", "N.s/m", d["D_d"], min=0.0),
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
        """y = [tau (n), p, v, y, y_d, e (3 each), s, tau_a] for u = [q (n), qd (n)] at time t."""
        n = self.n
        law, ref, dmp = self.law, self.reference, self.dmp
        if u is not self._u:  # a host passes the same array every step: slice it once
            self._bind(u)
        q = self._q
        law.update(q, self._qd)
        kin = law.kin
        self._q_seen = q.tolist()
        ref.evaluate(kin.p)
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
        ref.advance(p, h)

    def _bind(self, u: np.ndarray) -> None:
        self._u = u
        self._q = u[: self.n]
        self._qd = u[self.n : 2 * self.n]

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
