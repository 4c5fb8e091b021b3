"""Any serial arm: the example-robot-data arms of the catalogue, a robot from a URDF file, the
UR5 payload scenario through the master, and bad input named by the CLI."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile

import numpy as np
import pinocchio as pin
import pytest

from co_sim.cli import main
from co_sim.export.fmu_build import build_fmus
from co_sim.export.targets import robot_listing
from co_sim.simulation.fmu_instance import ExtractedFmu
from co_sim.simulation.inprocess import simulate_in_process
from co_sim.simulation.scenario_run import robots_of, run_scenario
from co_sim.simulation.scenarios import load_scenario
from co_sim.simulation.system import system_from_dict
from fmu_sources.cores.controller import controller_defaults
from fmu_sources.interface import catalogue
from plant import posture
from plant.robots import check_serial, load_robot, read_urdf, robot_from_urdf, urdf_path
from tests.fmu_fixtures import FMU_DIR, run_fmu

ARMS = tuple(name for name in catalogue.robot_names() if name != "cartesian3")
#: the arms the catalogue takes from example-robot-data with an automatically chosen posture
AUTO_ARMS = tuple(name for name in ARMS if name != "panda")


# -- the example-robot-data arms: no build -------------------------------------------------------------


@pytest.mark.parametrize("name", ARMS)
def test_each_arm_loads_with_a_start_posture_inside_its_limits_and_away_from_singularities(name):
    robot = load_robot(name)
    model, q = robot.model, robot.q_home
    assert model.nq == model.nv == len(q) >= 6
    assert all(j.nq == j.nv == 1 for j in model.joints[1:])  # continuous joints read as revolute
    span = model.upperPositionLimit - model.lowerPositionLimit
    assert np.all(q - model.lowerPositionLimit >= 0.15 * span) and np.all(model.upperPositionLimit - q >= 0.15 * span)
    J = pin.computeFrameJacobian(model, model.createData(), q, robot.end_effector_id, pin.LOCAL_WORLD_ALIGNED)
    assert np.linalg.svd(J, compute_uv=False)[-1] > 0.1
    assert robot.end_effector_position(q)[2] > 0.1  # above the base


@pytest.mark.parametrize("name", ARMS)
def test_each_arm_locks_exactly_the_joints_off_its_chain(name):
    spec = catalogue.robot(name).spec
    model, parents = read_urdf(urdf_path(name))
    assert check_serial(model, spec.end_effector, parents, name) == spec.locked_joints


@pytest.mark.parametrize("name", AUTO_ARMS)
def test_the_catalogue_posture_goal_and_wrist_gains_are_what_plant_posture_chooses(name):
    entry = catalogue.robot(name)
    again = robot_from_urdf(urdf_path(name), entry.spec.end_effector, name=f"again_{name}")
    assert again.spec.q_home == entry.spec.q_home
    assert again.spec.locked_joints == entry.spec.locked_joints
    assert again.controller == dict(entry.controller)
    robot = load_robot(name)
    home = posture.describe(robot.model, robot.end_effector_id, robot.q_home)
    tool = posture.tool_axis(robot.model, robot.model.createData(), robot.end_effector_id, robot.q_home)
    assert tool[2] <= -np.cos(np.radians(posture.TOOL_DOWN_DEG)) + 1e-12  # the tool points down
    path, worst = posture.track_line(robot.model, robot.end_effector_id, robot.q_home, np.array(entry.controller["g"]))
    assert worst >= 0.5 * home.sigma_min  # the straight line to the goal stays well-conditioned
    assert robot.end_effector_position(path[-1]) == pytest.approx(entry.controller["g"], abs=1e-5)


@pytest.mark.parametrize("name", ARMS)
def test_each_arm_s_damping_is_inside_the_sampled_loop_bound_at_2_ms(name):
    c = catalogue.robot(name).controller
    robot = load_robot(name)
    rate = posture.damping_rate(robot.model, robot.end_effector_id, robot.q_home, c["D_p"], c["D_o"], c["D_null"])
    assert 0.002 * rate <= posture.DAMPING_BOUND < 2.0


def _arm_system(robot: str, h: float, stop: float, payload: float) -> dict:
    n = load_robot(robot).nq
    return system_from_dict(
        {
            "stop_time": stop,
            "step_size": h,
            "connections": [
                [f"Arm.q[1..{n}]", f"Controller.q[1..{n}]"],
                [f"Arm.qd[1..{n}]", f"Controller.qd[1..{n}]"],
                [f"Controller.tau[1..{n}]", f"Arm.tau[1..{n}]"],
            ],
            "components": {
                "Arm": {"fmu": f"Arm_{robot}", "parameters": {"payload_mass": payload}},
                "Controller": {"fmu": f"CoupledDmpController_{robot}"},
            },
        }
    )


@pytest.mark.parametrize("h", [0.002, 0.001])
@pytest.mark.parametrize("name", AUTO_ARMS)
def test_each_arm_s_default_loop_is_stable_at_2_ms_and_1_ms(name, h):
    """3 s of the proposed scheme with an unknown 0.5 kg payload (in process): the joint velocities
    stay those of the motion (an unstable sampled loop grows past them within 0.1 s)."""
    run = simulate_in_process(_arm_system(name, h, 3.0, 0.5))
    qd = run.data[:, [i for i, column in enumerate(run.names) if column.startswith("Arm.qd[")]]
    assert np.all(np.isfinite(run.data))
    assert np.abs(qd).max() < 1.0


def test_an_entry_goes_to_json_and_back_unchanged():
    for entry in catalogue.ROBOTS.values():
        doc = json.loads(json.dumps(catalogue.robot_to_dict(entry)))
        assert catalogue.robot_from_dict(doc) == entry
    with pytest.raises(ValueError, match="not a dmp-cosim robot"):
        catalogue.robot_from_dict({"spec": {}})


def test_build_list_names_every_robot_and_the_fmus(capsys):
    assert main(["build", "--list"]) == 0
    out = capsys.readouterr().out
    assert out.strip() == robot_listing()
    for name, entry in catalogue.ROBOTS.items():
        line = next(line for line in out.splitlines() if line.strip().startswith(f"robot {name}:"))
        assert f"{load_robot(name).nq} joints, frame {entry.spec.end_effector}" in line
        assert "q_home = (" in line and "goal g = (" in line
    assert "Arm_<robot>" in out and "CoupledDmpController_<robot>" in out and "--ee-frame" in out


# -- scenarios name their robot ----------------------------------------------------------------------


def test_a_scenario_names_its_robot_and_a_wrong_one_is_an_error(tmp_path):
    scenario = load_scenario("ur5-payload")
    assert scenario.robot == "ur5" and robots_of(scenario) == ("ur5",)
    wrong = tmp_path / "wrong.toml"
    wrong.write_text('extends = "system-ur5"\nrobot = "panda"\n')
    with pytest.raises(ValueError, match=r"wrong.toml: robot = 'panda', but its FMUs are those of ur5"):
        load_scenario(str(wrong))
    unknown = tmp_path / "unknown.toml"
    unknown.write_text('extends = "system-ur5"\nrobot = "ur99"\n')
    with pytest.raises(ValueError, match=r"robot = 'ur99' is not a catalogue robot"):
        load_scenario(str(unknown))


# -- every arm built -------------------------------------------------------------------------------------


def test_build_robot_name_builds_the_controller_and_the_arm_of_every_arm_that_start_at_q_home():
    built = build_fmus(FMU_DIR, robots=ARMS, progress=lambda message: None)
    for name in ARMS:
        robot = load_robot(name)
        n = robot.nq
        arm = ExtractedFmu(built[f"Arm_{name}"])
        assert arm.input_names()[:n] == [f"tau[{i}]" for i in range(1, n + 1)]
        gravity = pin.computeGeneralizedGravity(robot.model, robot.model.createData(), robot.q_home)
        out = run_fmu(arm, {}, (f"tau[1..{n}]",), (f"q[1..{n}]", "p[1..3]"), lambda t, g=gravity: g, 5, name=name)
        assert out[0, :n] == pytest.approx(robot.q_home, abs=1e-12)
        assert out[-1, n:] == pytest.approx(robot.end_effector_position(robot.q_home), abs=1e-6)  # held by g(q)
        controller = ExtractedFmu(built[f"CoupledDmpController_{name}"])
        assert controller.output_names()[:n] == [f"tau[{i}]" for i in range(1, n + 1)]


# -- the UR5 pair through the master -------------------------------------------------------------------


def test_ur5_payload_through_the_master_proposed_reaches_the_goal_conventional_sags_by_m_g_over_k_p(tmp_path):
    built = build_fmus(FMU_DIR, robots=("ur5",), progress=lambda message: None)
    assert {"Arm_ur5", "CoupledDmpController_ur5"} <= set(built)
    result = run_scenario("ur5-payload", tmp_path / "out", fmu_dir=FMU_DIR, progress=False, plots=False)
    system = load_scenario("ur5-payload").system
    mass = float(system.component("Arm").parameters["payload_mass"])
    K_p = float(np.asarray(system.component("Controller").parameters["K_p"])[2])
    gravity = float(np.linalg.norm(load_robot("ur5").model.gravity.linear))
    goal = np.asarray(system.component("Controller").parameters["g"])
    final = {}
    for scheme, run in result["runs"].items():
        p = run.data[-1, [run.names.index(f"Arm.p[{i}]") for i in (1, 2, 3)]]
        final[scheme] = p - goal
    assert np.linalg.norm(final["proposed"]) < 5e-3
    sag = mass * gravity / K_p
    assert np.linalg.norm(final["conventional"]) == pytest.approx(sag, rel=0.1)
    assert final["conventional"][2] < 0  # it hangs below the goal
    assert result["schemes"]["proposed"]["final_distance_to_goal_m"] < 5e-3


# -- a robot from a URDF file ------------------------------------------------------------------------------

#: a finger on the UR5's last link: a moving joint off the chain to tool0, locked by the build
FINGER = """<link name="finger"><inertial><mass value="0.05"/><origin xyz="0 0 0.02"/>
<inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial></link>
<joint name="finger_joint" type="prismatic"><parent link="wrist_3_link"/><child link="finger"/>
<origin xyz="0 0.1 0"/><axis xyz="1 0 0"/><limit lower="0" upper="0.04" effort="10" velocity="0.1"/></joint>
</robot>"""

_FMPY_RUN = """
import json, sys
import fmpy
result = fmpy.simulate_fmu(sys.argv[1], stop_time=0.05, step_size=0.001, output_interval=0.001)
print(json.dumps({name: result[name].tolist() for name in result.dtype.names}))
"""


def _my_arm(tmp_path, text_of_ur5=None) -> str:
    text = urdf_path("ur5").read_text() if text_of_ur5 is None else text_of_ur5
    path = tmp_path / "my_arm.urdf"
    path.write_text(text.replace("</robot>", FINGER))
    return str(path)


def test_build_a_urdf_robot_whose_fmus_run_in_a_plain_fmpy_process_that_never_registered_it(tmp_path, capsys):
    urdf, out = _my_arm(tmp_path), tmp_path / "fmus"
    assert main(["build", "--robot", urdf, "--ee-frame", "tool0", "--name", "myarm", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "robot myarm: 6 joints, frame tool0; q_home = (" in printed  # the chosen posture is stated
    with zipfile.ZipFile(out / "Arm_myarm.fmu") as z:
        doc = json.loads(z.read("resources/robots/myarm.json"))
        assert z.read("resources/robots/myarm.urdf").decode() == (tmp_path / "my_arm.urdf").read_text()
        page = z.read("documentation/index.html").decode()
        assert "<h2>Robot</h2>" in page and "robot myarm: 6 joints, frame tool0; q_home = (" in page
    entry = catalogue.robot_from_dict(doc)
    assert entry.spec.end_effector == "tool0" and entry.spec.locked_joints == ("finger_joint",)
    assert "myarm" not in catalogue.ROBOTS
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}  # only what the FMU carries
    runs = {}
    for model in ("Arm_myarm", "CoupledDmpController_myarm"):
        done = subprocess.run(
            [sys.executable, "-c", _FMPY_RUN, str(out / f"{model}.fmu")],
            cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300,
        )  # fmt: skip
        assert done.returncode == 0, done.stderr[-2000:]
        runs[model] = json.loads(done.stdout.strip().splitlines()[-1])
    arm, controller = runs["Arm_myarm"], runs["CoupledDmpController_myarm"]
    q0 = [arm[f"q[{i}]"][0] for i in range(1, 7)]
    assert q0 == pytest.approx(entry.spec.q_home, abs=1e-12)  # the bundled start posture
    model = load_robot(entry, urdf=tmp_path / "my_arm.urdf")
    assert [controller[f"p[{i}]"][0] for i in (1, 2, 3)] == pytest.approx(model.end_effector_position(q0), abs=1e-9)
    assert controller_defaults(model)["g"] == entry.controller["g"]
    assert all(np.isfinite(v).all() for v in controller.values())


# -- bad input: exit 2 and one line naming it ------------------------------------------------------------

BRANCH = """<link name="side"><inertial><mass value="1"/><origin xyz="0 0 0"/>
<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
<joint name="side_joint" type="revolute"><parent link="shoulder_link"/><child link="side"/>
<origin xyz="0.2 0 0"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
</robot>"""


@pytest.mark.parametrize(
    ("case", "named"),
    [
        ("unknown", "unknown robot 'ur99'; known robots: cartesian3, panda, ur3, ur5"),
        ("unparsable", "broken.urdf does not parse"),
        ("missing", "my_arm.urdf has no frame 'tool9'; its links: "),
        ("branched", "not a serial arm: the tree branches at link 'shoulder_link'"),
        ("no frame given", "needs --ee-frame FRAME"),
    ],
)
def test_bad_input_is_exit_2_and_one_line_naming_it(tmp_path, capsys, case, named):
    broken = tmp_path / "broken.urdf"
    broken.write_text('<robot name="broken"><link name="a"/><joint name="j" type="revolute">')
    branched = tmp_path / "branched.urdf"
    branched.write_text(urdf_path("ur5").read_text().replace("</robot>", BRANCH))
    args = {
        "unknown": ["--robot", "ur99"],
        "unparsable": ["--robot", str(broken), "--ee-frame", "tool0"],
        "missing": ["--robot", _my_arm(tmp_path), "--ee-frame", "tool9"],
        "branched": ["--robot", str(branched), "--ee-frame", "tool0"],
        "no frame given": ["--robot", _my_arm(tmp_path)],
    }[case]
    assert main(["build", *args, "--out", str(tmp_path / "fmus")]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("dmp-cosim: error: ") and named in lines[0], captured.err
    assert not (tmp_path / "fmus").exists()  # nothing built
