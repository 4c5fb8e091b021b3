"""ur5-pose-disturbance through the master: the pose DMP on a UR5 under a constant disturbance moment
about the tool axis. The conventional scheme keeps the orientation offset |M| / K_o from the goal; the
proposed scheme (the coupling -k e_o on the virtual orientation DMP) brings the tool to the goal."""

from __future__ import annotations

import json

import numpy as np
import pytest

from co_sim.cli import main
from co_sim.simulation.metrics import controller_parameters
from co_sim.simulation.orientation import goal_orientation, hand_orientations, orientation_error_to_goal
from co_sim.simulation.results import Results
from co_sim.simulation.scenarios import load_scenario
from fmu_sources.dmp import quaternion
from plant.robots import load_robot
from tests.fmu_fixtures import FMU_DIR

SCENARIO = "ur5-pose-disturbance"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("pose") / SCENARIO
    assert main(["run", SCENARIO, "--out", str(out), "--fmu-dir", str(FMU_DIR)]) == 0
    return out


def test_conventional_keeps_m_over_k_o_and_proposed_reaches_the_goal_orientation(run):
    record = json.loads((run / "metrics.json").read_text())
    proposed, conventional = record["schemes"]["proposed"], record["schemes"]["conventional"]
    system = load_scenario(SCENARIO).scheme_system("conventional", None)
    params = controller_parameters(system)
    disturbance = next(c for c in system.components if c.name == "Disturbance").parameters
    offset = float(np.linalg.norm(disturbance["moment_M0"])) / float(params["K_o"])  # |M| / K_o, rad
    assert conventional["final_orientation_error_rad"] == pytest.approx(offset, rel=0.02)
    assert proposed["final_orientation_error_rad"] < 0.02 * offset
    for scheme in (proposed, conventional):  # the position still reaches its goal (no force disturbance)
        assert scheme["final_distance_to_goal_m"] < 1e-3


def test_the_recorded_orientation_is_a_unit_quaternion_and_e_o_is_the_offset_to_q_r(run):
    """q_r stays on the unit sphere; e_o = 2 log(q_m q_r^-1) of the recorded q_r and the hand's orientation
    (forward kinematics of Arm.q): the controller's output is the error it states."""
    r = Results.from_csv(run / "proposed.csv")
    q_r = r["Controller.q_r"]
    assert np.abs(np.linalg.norm(q_r, axis=1) - 1.0).max() < 1e-8  # the CSV keeps 10 digits
    q_m = hand_orientations(r, load_robot("ur5"))
    k = len(r.time) - 1
    e_o = quaternion.rotation_vector(tuple(q_m[k]), tuple(q_r[k] / np.linalg.norm(q_r[k])))
    assert np.asarray(e_o) == pytest.approx(r["Controller.e_o"][k], abs=1e-7)


def test_the_goal_is_g_o_times_the_start_and_the_moment_acts_about_the_tool_axis(run):
    r = Results.from_csv(run / "conventional.csv")
    robot = load_robot("ur5")
    q_m = hand_orientations(r, robot)
    g_o = controller_parameters(load_scenario(SCENARIO).scheme_system("conventional", None))["g_o"]
    goal = goal_orientation(q_m[0], g_o)
    assert orientation_error_to_goal(r, robot, {"g_o": g_o})[0] == pytest.approx(
        np.radians(30.0), abs=1e-4
    )  # g_o given to 7 digits
    axis = quaternion.to_matrix(goal)[:, 2]  # the tool's z axis at the goal
    moment = r["Disturbance.M"][-1]
    assert abs(axis @ moment) / np.linalg.norm(moment) > 0.9999  # about the tool axis


def test_the_orientation_figure_is_written(run):
    assert (run / f"{SCENARIO}-orientation.png").stat().st_size > 10_000
