"""The arm's compiled hot path (fmu_sources.compiled.arm, plant.arm) against its readable (numpy) twin.

The reference is ``ReadableArmModel(...)``: FixedStepRK4 over the derivative closure, numpy
end stops and friction, Pinocchio's ABA and forward kinematics. Every catalogue arm (the general
path: compiled stages around ABA) and two prismatic chains (one kernel per step: qdd = M^-1 (tau - g))
are stepped from random states (joints beyond their limits, at them, at rest), with friction on and
off, F_ext / M_ext on and off, both input layouts and several h and h_max; one step must agree to
1e-12 relative (the general path is the reference's arithmetic: it differs only by the ulps of tanh).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from fmu_sources.compiled.arm import params_layout, prismatic_derivative, work_layout
from fmu_sources.interface import catalogue
from plant.arm import ArmModel, ReadableArmModel
from plant.robots import RobotModel, load_robot, read_urdf

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
RTOL = 1e-12

#: (h, h_max): one sub-step, one sub-step of 1 ms + 1 ulp, three, four and one shorter than h_max
STEPS = [(1e-3, 1e-3), (1e-3 + 2.2e-19, 1e-3), (3e-3, 1e-3), (1e-3, 2.5e-4), (5e-4, 1e-3)]

#: a chain of four prismatic joints on tilted axes with massive, offset links and a tilted tool
SLIDES_URDF = """<?xml version="1.0"?>
<robot name="slides">
  <link name="base"/>
  <link name="a"><inertial><origin xyz="0.1 0.02 -0.03" rpy="0.1 0.2 0.3"/><mass value="2.0"/>
    <inertia ixx="0.01" ixy="0.001" ixz="0" iyy="0.02" iyz="0.002" izz="0.03"/></inertial></link>
  <link name="b"><inertial><origin xyz="-0.05 0.1 0.2"/><mass value="1.5"/>
    <inertia ixx="0.02" ixy="0" ixz="0.001" iyy="0.01" iyz="0" izz="0.02"/></inertial></link>
  <link name="c"><inertial><origin xyz="0 0.03 0.1"/><mass value="0.7"/>
    <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.003"/></inertial></link>
  <link name="d"><inertial><origin xyz="0.02 0 0.05"/><mass value="0.4"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>
  <joint name="j1" type="{j1}"><parent link="base"/><child link="a"/><origin xyz="0 0 0.3" rpy="0 0.4 0"/>
    <axis xyz="1 0 0"/><limit lower="-0.5" upper="0.5" effort="100" velocity="1"/></joint>
  <joint name="j2" type="prismatic"><parent link="a"/><child link="b"/><origin xyz="0.1 0 0" rpy="0.3 0 0.5"/>
    <axis xyz="0 0.6 0.8"/><limit lower="-0.4" upper="0.4" effort="100" velocity="1"/></joint>
  <joint name="j3" type="prismatic"><parent link="b"/><child link="c"/><origin xyz="0 0.1 0" rpy="0 0 -0.7"/>
    <axis xyz="0 0 1"/><limit lower="-0.3" upper="0.3" effort="100" velocity="1"/></joint>
  <joint name="j4" type="prismatic"><parent link="c"/><child link="d"/><origin xyz="0 0 0.05" rpy="0.2 -0.3 0.1"/>
    <axis xyz="0.6 0.8 0"/><limit lower="-0.2" upper="0.2" effort="100" velocity="1"/></joint>
  <link name="tcp"/>
  <joint name="tcp_joint" type="fixed"><parent link="d"/><child link="tcp"/>
    <origin xyz="0.03 -0.02 0.08" rpy="0.5 0 0"/></joint>
</robot>
"""


def slides(tmp_path: Path, first_joint: str = "prismatic") -> RobotModel:
    """The SLIDES_URDF chain (its first joint revolute with ``first_joint="revolute"``), home at q = 0."""
    path = tmp_path / f"slides_{first_joint}.urdf"
    path.write_text(SLIDES_URDF.replace("{j1}", first_joint))
    model, _ = read_urdf(path)
    spec = dataclasses.replace(
        load_robot("cartesian3").spec,
        name=f"slides_{first_joint}",
        urdf=str(path),
        end_effector="tcp",
        q_home=(0.0,) * 4,
    )
    return RobotModel(spec=spec, model=model, end_effector_id=model.getFrameId("tcp"))


@pytest.fixture(scope="module")
def robots(tmp_path_factory) -> dict[str, RobotModel]:
    folder = tmp_path_factory.mktemp("urdf")
    found = {name: load_robot(name) for name in catalogue.robot_names()}
    found["slides"] = slides(folder)
    found["slides_revolute"] = slides(folder, "revolute")
    return found


def parameter_sets(robot: RobotModel, rng: np.random.Generator) -> list[dict]:
    """Default (stops on, no friction); friction on with a payload; stops off; zero stop gains; and
    each with a sub-step pattern of STEPS."""
    n = robot.nq
    friction = {
        "viscous_friction": rng.uniform(0.0, 2.0, n),
        "coulomb_friction": rng.uniform(0.0, 3.0, n),
        "coulomb_velocity": rng.uniform(0.005, 0.5, n),
        "payload_mass": 0.7,
    }
    return [
        {},
        friction,
        {**friction, "joint_limits": False},
        {"limit_stiffness": np.zeros(n), "limit_damping": np.zeros(n), "viscous_friction": np.full(n, 0.5)},
        {"viscous_friction": np.zeros(n), "coulomb_friction": np.full(n, 0.2)},
    ]


def random_state(arm: ArmModel, rng: np.random.Generator, case: int) -> np.ndarray:
    """q inside the limits (or within pi of home where they are far), one joint beyond a limit by up to
    0.05 in every third case, exactly at one in every fifth; qd random, or 0 in every seventh case."""
    n = arm.n
    lo = np.maximum(arm.q_min, arm.q0 - math.pi)
    hi = np.minimum(arm.q_max, arm.q0 + math.pi)
    q = rng.uniform(lo, hi)
    j = rng.integers(n)
    if case % 3 == 0:
        q[j] = arm.q_max[j] + rng.uniform(0.0, 0.05) if rng.random() < 0.5 else arm.q_min[j] - rng.uniform(0.0, 0.05)
    elif case % 5 == 0:
        q[j] = arm.q_max[j] if rng.random() < 0.5 else arm.q_min[j]
    qd = np.zeros(n) if case % 7 == 0 else rng.normal(0.0, 1.0, n)
    return np.concatenate([q, qd])


def random_input(arm: ArmModel, x: np.ndarray, rng: np.random.Generator, case: int) -> np.ndarray:
    """tau = g(q) + noise; F_ext and M_ext each on in half the cases; every fourth u of n + 3 entries."""
    n = arm.n
    tau = arm.gravity_torque(x[:n]) + rng.normal(0.0, 3.0, n)
    force = rng.normal(0.0, 20.0, 3) if case % 2 == 0 else np.zeros(3)
    moment = rng.normal(0.0, 2.0, 3) if case % 4 in (1, 2) else np.zeros(3)
    return np.concatenate([tau, force]) if case % 4 == 3 else np.concatenate([tau, force, moment])


def assert_close(actual: np.ndarray, expected: np.ndarray, what: str) -> None:
    scale = max(1.0, float(np.abs(expected).max()))
    np.testing.assert_allclose(actual, expected, rtol=RTOL, atol=RTOL * scale, err_msg=what)


NAMES = [*catalogue.robot_names(), "slides", "slides_revolute"]


@pytest.mark.parametrize("name", NAMES)
def test_compiled_step_and_outputs_equal_the_reference(robots, name):
    robot = robots[name]
    rng = np.random.default_rng(sum(map(ord, name)))
    n = robot.nq
    for p, params in enumerate(parameter_sets(robot, rng)):
        h, h_max = STEPS[p % len(STEPS)]
        params = {**params, "h_max": h_max}
        fast, reference = ArmModel(robot, params), ReadableArmModel(robot, params)
        assert type(reference) is ReadableArmModel and isinstance(fast, ReadableArmModel)
        assert fast.prismatic_chain == all(robot.prismatic)
        y_fast, y_reference = np.zeros(3 * n + 7), np.zeros(3 * n + 7)
        for case in range(12):
            x = random_state(fast, rng, case)
            u = random_input(fast, x, rng, case)
            what = f"{name}, parameter set {p}, case {case}"
            for arm in (fast, reference):
                arm.set_state(x)
            fast.outputs(0.0, u, y_fast)
            reference.outputs(0.0, u, y_reference)
            assert_close(y_fast, y_reference, f"outputs at the start, {what}")
            for k in range(2):  # two steps: the second from the compiled path's own state
                fast.step(k * h, h, u)
                reference.step(k * h, h, u)
                assert_close(np.array(fast.get_state()), np.array(reference.get_state()), f"step {k}, {what}")
                reference.set_state(fast.get_state())
            fast.outputs(2 * h, u, y_fast)
            reference.outputs(2 * h, u, y_reference)
            assert_close(y_fast, y_reference, f"outputs after the steps, {what}")
            short_fast, short_reference = np.zeros(2 * n + 6), np.zeros(2 * n + 6)
            fast.outputs(2 * h, u, short_fast)  # from the cache
            reference.outputs(2 * h, u, short_reference)
            assert_close(short_fast, short_reference, f"leading outputs, {what}")


@pytest.mark.parametrize("name", ["cartesian3", "slides"])
def test_prismatic_acceleration_is_aba_and_the_kinematics_are_affine(robots, name):
    """M^-1 (tau - g) with the chain's constant M and g is Pinocchio's ABA (with friction and stops
    the reference derivative) at random states, and p(q_ref) + J_p (q - q_ref), J_p qd are its forward
    kinematics, to 1e-12."""
    robot = robots[name]
    rng = np.random.default_rng(7)
    n = robot.nq
    for params in ({"joint_limits": False, "payload_mass": 0.9}, parameter_sets(robot, rng)[1]):
        arm = ArmModel(robot, {**params, "q0": rng.uniform(-0.2, 0.2, n)})
        assert arm.prismatic_chain
        model, data, fid = arm.robot.model, arm.robot.model.createData(), arm.robot.end_effector_id
        work, packed = arm._work, arm._params
        stage, k1 = work_layout(n)[2], work_layout(n)[3] + 2 * n
        tau_held = work_layout(n)[5]
        out = np.zeros(2 * n)
        y = np.zeros(3 * n + 7)
        for case in range(30):
            x = random_state(arm, rng, case)
            tau = rng.normal(0.0, 10.0, n)
            work[stage : stage + 2 * n] = x
            work[tau_held : tau_held + n] = tau
            prismatic_derivative(work, packed, n, stage, k1)
            arm.der(x, np.concatenate([tau, np.zeros(6)]), 0.0, out)
            assert_close(work[k1 : k1 + 2 * n], out, f"{name}: derivative, case {case}")
            if params.get("joint_limits") is False:
                qdd = pin.aba(model, data, x[:n], x[n:], tau)
                assert_close(work[k1 + n : k1 + 2 * n], qdd, f"{name}: ABA, case {case}")
            arm.set_state(x)
            arm.outputs(0.0, np.zeros(n + 6), y)
            pin.forwardKinematics(model, data, x[:n], x[n:])
            p = pin.updateFramePlacement(model, data, fid).translation
            v = pin.getFrameVelocity(model, data, fid, LWA).linear
            assert_close(y[2 * n : 2 * n + 3], p, f"{name}: p, case {case}")
            assert_close(y[2 * n + 3 : 2 * n + 6], v, f"{name}: v, case {case}")


def test_prismatic_parameters_are_the_chains_constant_mass_matrix_gravity_and_jacobian(robots):
    """The packed M^-1, g and J equal Pinocchio's at a posture far from q_ref (they do not depend on q)."""
    robot = robots["slides"]
    arm = ArmModel(robot, {"payload_mass": 0.5})
    n, packed = arm.n, arm._params
    m_inv, gravity, jacobian = params_layout(n)[8:11]
    model, data = arm.robot.model, arm.robot.model.createData()
    q = np.array([0.4, -0.3, 0.25, -0.15])
    upper = pin.crba(model, data, q)  # the upper triangle
    mass = np.triu(upper) + np.triu(upper, 1).T
    np.testing.assert_allclose(packed[m_inv : m_inv + n * n].reshape(n, n), np.linalg.inv(mass), rtol=1e-12, atol=1e-12)
    g = pin.computeGeneralizedGravity(model, data, q)
    np.testing.assert_allclose(packed[gravity : gravity + n], g, rtol=1e-12, atol=1e-12)
    J = pin.computeFrameJacobian(model, data, q, arm.robot.end_effector_id, LWA)
    np.testing.assert_allclose(packed[jacobian : jacobian + 6 * n].reshape(6, n), J, rtol=1e-12, atol=1e-15)


def test_a_revolute_joint_takes_the_general_path(robots):
    for name in NAMES:
        assert ArmModel(robots[name]).prismatic_chain == (name in ("cartesian3", "slides"))


@pytest.mark.parametrize("name", ["panda", "cartesian3"])
def test_non_finite_step_is_undone_and_reported_on_both_compiled_paths(robots, name):
    arm = ArmModel(robots[name], {"h_max": 5e-4})
    n = arm.n
    arm.step(0.0, 1e-3, np.concatenate([arm.gravity_torque(), np.zeros(6)]))
    before = arm.get_state()
    y_before = np.zeros(3 * n + 7)
    arm.outputs(0.0, np.zeros(n + 6), y_before)
    for u in (np.concatenate([[math.nan], np.zeros(n + 5)]), np.concatenate([np.full(n, 1e300), [1e300, 0, 0]])):
        with pytest.raises(ValueError, match=r"non-finite .* tau = \["):
            arm.step(1e-3, 1e-3, u)
        assert arm.get_state() == before
    y = np.zeros(3 * n + 7)
    arm.outputs(1e-3, np.zeros(n + 6), y)
    np.testing.assert_array_equal(y, y_before)
    with pytest.raises(ValueError, match=rf"arm input u must have {n + 6} entries .*, got {n + 1}"):
        arm.step(1e-3, 1e-3, np.zeros(n + 1))
    with pytest.raises(ValueError, match="sub-steps"):
        arm.step(1e-3, 10.0, np.zeros(n + 6))
    assert arm.get_state() == before


def test_an_output_array_longer_than_the_outputs_is_refused(robots):
    for name in ("panda", "cartesian3"):
        arm = ArmModel(robots[name])
        with pytest.raises(ValueError, match="more entries than the arm's outputs"):
            arm.outputs(0.0, np.zeros(arm.n + 6), np.zeros(3 * arm.n + 8))
