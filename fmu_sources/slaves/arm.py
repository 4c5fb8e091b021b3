"""FMU skin of the arm plant (plant.arm.ArmModel)."""

from __future__ import annotations

from fmu_sources.slaves.robot_slave import RobotCoreSlave
from plant.arm import ArmModel


class ArmSlave(RobotCoreSlave):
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

    core_class = ArmModel
    feedthrough = False
    default_stop_time = 20.0
