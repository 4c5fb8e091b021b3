"""The hand's orientation in a run's results: measured from the arm's joints, and its error to the goal.

The controllers output the virtual orientation q_r and the error e_o = 2 log(q_m q_r^-1) to it
(``fmu_sources.cores.orientation_reference``), not the measured orientation q_m: that is forward
kinematics of the recorded joint positions ``Arm.q`` on the robot's model. The goal of the pose
DMP is g_o * q_0, q_0 the hand's orientation at the start (the latch at the first step, i.e. at
t = 0), so the error to the goal is the angle |2 log(q_m (g_o q_0)^-1)| (rad).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import pinocchio as pin

from co_sim.simulation.results import Results
from fmu_sources.dmp import quaternion
from plant.robots import RobotModel, load_robot


def hand_orientations(r: Results, robot: RobotModel | str, arm: str = "Arm") -> np.ndarray:
    """q_m (w, x, y, z) of the end-effector frame at every communication point (steps x 4)."""
    robot = load_robot(robot) if isinstance(robot, str) else robot
    model, data, frame = robot.model, robot.model.createData(), robot.end_effector_id
    q = r[f"{arm}.q"]
    out = np.empty((len(q), 4))
    for k, q_k in enumerate(q):
        pin.framesForwardKinematics(model, data, q_k)
        out[k] = quaternion.from_matrix(data.oMf[frame].rotation)
    return out


def goal_orientation(start, g_o) -> tuple[float, float, float, float]:
    """The pose DMP's goal g_o * q_0 for the relative goal ``g_o`` and the start orientation ``start``."""
    return quaternion.normalise(quaternion.multiply(quaternion.unit_quaternion("g_o", g_o), tuple(start)))


def orientation_error_to_goal(r: Results, robot: RobotModel | str, controller: Mapping[str, object]) -> np.ndarray:
    """|2 log(q_m (g_o q_0)^-1)| (rad) at every communication point, g_o from ``controller``'s parameters."""
    q_m = hand_orientations(r, robot)
    goal = goal_orientation(q_m[0], controller["g_o"])
    return np.array([math.sqrt(sum(c * c for c in quaternion.rotation_vector(tuple(q), goal))) for q in q_m])


def orientation_metrics(r: Results, robot: RobotModel | str, controller: Mapping[str, object]) -> dict[str, float]:
    """The final and the largest hand-to-goal orientation error (rad), for a run with ``orientation = "dmp"``."""
    error = orientation_error_to_goal(r, robot, controller)
    return {"final_orientation_error_rad": float(error[-1]), "max_orientation_error_rad": float(error.max())}
