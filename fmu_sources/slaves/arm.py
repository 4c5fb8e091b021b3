"""FMU skin of the arm plant (plant.arm.ArmModel)."""

from __future__ import annotations

from fmu_sources.slaves.robot_slave import bundled_robot
from fmu_sources.slaves.skin import CoreSlave
from plant.arm import ArmModel


class ArmSlave(CoreSlave):
    """Rigid-body arm on Pinocchio: true model with payload and joint friction, driven by joint torques.

    Continuous-time model (Modelica style, plant/arm.py), integrated inside each doStep by classic RK4
    in fixed sub-steps of at most h_max:

        M(q) qdd + C(q, qd) qd + g(q) = tau + tau_f + J_p(q)^T F_ext
        tau_f = -b qd - f_c tanh(qd / v_s)                     (viscous and Coulomb joint friction)

    forward dynamics by Pinocchio's articulated-body algorithm (ABA). F_ext is a world-frame force at
    the end-effector frame origin; the payload is a point mass at that frame. Outputs: joint
    positions and velocities, end-effector position p and linear velocity v (world frame).
    No direct feedthrough: the outputs depend on the state only.
    """

    robot_name = ""
    feedthrough = False
    default_stop_time = 20.0

    def __init__(self, **kwargs) -> None:
        self._robot = bundled_robot(self.robot_name, kwargs.get("resources"))
        super().__init__(**kwargs)

    def declarations(self):
        return ArmModel.declarations(self._robot)

    def make_core(self, params: dict):
        return ArmModel(self._robot, params)
