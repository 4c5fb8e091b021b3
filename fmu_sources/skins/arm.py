"""FMU skin of the arm plant (plant.arm.ArmModel)."""

from __future__ import annotations

from fmu_sources.skins.robot_skin import RobotCoreSkin
from plant.arm import ArmModel


class ArmSkin(RobotCoreSkin):
    """Rigid-body arm on Pinocchio: true model with payload, joint friction and end stops, driven by joint torques.

    Continuous-time model (Modelica style, plant/arm.py), integrated inside each doStep by classic RK4
    in fixed sub-steps of at most h_max:

        M(q) qdd + C(q, qd) qd + g(q) = tau + tau_f + tau_stop + J_p(q)^T F_ext + J_w(q)^T M_ext
        tau_f = -b qd - f_c tanh(qd / v_s)                     (viscous and Coulomb joint friction)
        tau_stop = -(k e + clamp(d qd, -k |e|, k |e|))         (end stops, e = q - clamp(q, q_min, q_max))

    forward dynamics by Pinocchio's articulated-body algorithm (ABA). F_ext is a world-frame force at
    the end-effector frame origin and M_ext a moment on that frame (world axes); J_p, J_w are the
    linear and angular rows of its world-aligned Jacobian; the payload is a point mass at that
    frame. The end stops (joint_limits, on by default) act only beyond q_min / q_max (the URDF's
    limits): a spring k e and a damper bounded by it, so they push back but never pull (Modelica's
    ElastoGap law); inside the limits they add nothing. Outputs: joint positions and velocities,
    end-effector position p and linear velocity v (world frame), at_limit (1 while any joint is at
    or beyond a limit, stops on or off, else 0) and the stop torques limit_torque.
    No direct feedthrough: the outputs depend on the state only.
    """

    core_class = ArmModel
    feedthrough = False
    default_stop_time = 20.0
