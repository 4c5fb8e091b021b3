"""The generated C dynamics (plant/native/codegen.py) against Pinocchio.

For every catalogue arm and two arms from URDFs (one written here, with unaligned, negative,
prismatic, continuous, fixed and locked joints; and the Panda's URDF by robot_from_urdf under
another name) the C is generated into a temporary folder, compiled with the FMU build's flags
(tests/native_lib.py), and every dyn_* of plant/native/dynamics.h is compared with the Pinocchio
function it reproduces on seeded random states, payload 0 and > 0, to 1e-10 of the largest entry
of Pinocchio's result.
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from fmu_sources.interface import catalogue
from fmu_sources.interface.catalogue import Robot, RobotSpec
from plant.native import codegen
from plant.robots import RobotModel, add_payload, check_serial, load_robot, read_urdf, robot_from_urdf, urdf_path
from tests.native_lib import compile_library, pointer

PLANT_NATIVE = Path(codegen.__file__).resolve().parent
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
RTOL = 1e-10
STATES = 4
PAYLOADS = (0.0, 2.5)
FUNCTIONS = ("dyn_aba", "dyn_frame", "dyn_jacobian", "dyn_gravity", "dyn_nonlinear", "dyn_minverse", "dyn_bias")
#: the combined functions: the single ones whose outputs each gives, in its order
COMBINED = {
    "dyn_frame_jacobian": ("dyn_frame", "dyn_jacobian"),
    "dyn_model_jt": ("dyn_frame", "dyn_jacobian", "dyn_gravity"),
    "dyn_model_full": ("dyn_frame", "dyn_jacobian", "dyn_bias", "dyn_nonlinear", "dyn_minverse"),
}

#: a serial arm with every joint kind the generator reads: revolute about z, about -y (Pinocchio:
#: RevoluteUnaligned), about an unaligned axis; prismatic along an unaligned axis and along y; a
#: continuous joint (read as revolute); a fixed joint to the tool; a finger off the chain (locked)
MIXED_URDF = """<?xml version="1.0"?>
<robot name="mixed">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0.01 0.02 0.1" rpy="0.1 0.2 0.3"/><mass value="2.0"/>
    <inertia ixx="0.02" ixy="0.001" ixz="0.002" iyy="0.03" iyz="0.003" izz="0.01"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.15 0 0.01"/><mass value="1.5"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial></link>
  <link name="l3"><inertial><origin xyz="0 0.05 0.1" rpy="0 0.4 0"/><mass value="1.0"/>
    <inertia ixx="0.008" ixy="0.0005" ixz="0" iyy="0.006" iyz="0.0004" izz="0.004"/></inertial></link>
  <link name="l4"><inertial><origin xyz="0.02 0 0.05"/><mass value="0.7"/>
    <inertia ixx="0.003" ixy="0" ixz="0.0002" iyy="0.003" iyz="0" izz="0.002"/></inertial></link>
  <link name="l5"><inertial><origin xyz="0 0.01 0.03" rpy="0.3 0 0"/><mass value="0.4"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.0012" iyz="0" izz="0.0008"/></inertial></link>
  <link name="flange"><inertial><origin xyz="0 0 0.01"/><mass value="0.2"/>
    <inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0001"/></inertial></link>
  <link name="tool"/>
  <link name="finger"><inertial><origin xyz="0 0 0.02"/><mass value="0.05"/>
    <inertia ixx="0.00001" ixy="0" ixz="0" iyy="0.00001" iyz="0" izz="0.00001"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.1" rpy="0 0 0.2"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="50" velocity="2"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0.05 0.2" rpy="1.5708 0 0"/>
    <axis xyz="0 -1 0"/><limit lower="-2" upper="2" effort="50" velocity="2"/></joint>
  <joint name="j3" type="prismatic"><parent link="l2"/><child link="l3"/><origin xyz="0.3 0 0" rpy="0 -1.5708 0.1"/>
    <axis xyz="0.6 0 0.8"/><limit lower="-0.1" upper="0.2" effort="100" velocity="0.5"/></joint>
  <joint name="j4" type="revolute"><parent link="l3"/><child link="l4"/><origin xyz="0 0.1 0.2" rpy="0.3 -0.2 0.1"/>
    <axis xyz="0.267261 0.534522 -0.801784"/><limit lower="-2.5" upper="2.5" effort="20" velocity="2"/></joint>
  <joint name="j5" type="continuous"><parent link="l4"/><child link="l5"/><origin xyz="0.05 0 0.1"/>
    <axis xyz="1 0 0"/></joint>
  <joint name="j6" type="prismatic"><parent link="l5"/><child link="flange"/><origin xyz="0 0 0.05"/>
    <axis xyz="0 1 0"/><limit lower="-0.05" upper="0.05" effort="20" velocity="0.2"/></joint>
  <joint name="tool_joint" type="fixed"><parent link="flange"/><child link="tool"/>
    <origin xyz="0.01 0.02 0.08" rpy="0.5 0.1 -0.3"/></joint>
  <joint name="finger_joint" type="prismatic"><parent link="flange"/><child link="finger"/><origin xyz="0 0 0.03"/>
    <axis xyz="1 0 0"/><limit lower="0" upper="0.04" effort="10" velocity="0.1"/></joint>
</robot>
"""

URDF_ROBOTS = ("mixed", "panda_link8_arm")
ROBOTS = (*catalogue.ROBOTS, *URDF_ROBOTS)


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """DMP_COSIM_CACHE at a folder of this module's for the generated sources."""
    folder = tmp_path_factory.mktemp("dmp_cosim_cache")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("DMP_COSIM_CACHE", str(folder))
        yield folder


def make_robot(name: str, folder: Path) -> RobotModel:
    """A catalogue robot by load_robot, or one of URDF_ROBOTS."""
    if name in catalogue.ROBOTS:
        return load_robot(name)
    if name == "panda_link8_arm":
        return load_robot(robot_from_urdf(urdf_path("panda"), "panda_link8", name=name))
    path = folder / "mixed.urdf"
    path.write_text(MIXED_URDF)
    model, parents = read_urdf(path)
    locked = check_serial(model, "tool", parents, "mixed.urdf")
    spec = RobotSpec(name, "test arm", str(path), "tool", locked, (0.0,) * (model.nq - len(locked)))
    return load_robot(Robot(spec))


def bind(lib: ctypes.CDLL) -> ctypes.CDLL:
    """dynamics.h's argument types on the library's dyn_* functions."""
    ptr, real = ctypes.POINTER(ctypes.c_double), ctypes.c_double
    types = {
        "dyn_aba": (ptr, ptr, ptr, real, ptr),
        "dyn_frame": (ptr, ptr, ptr),
        "dyn_jacobian": (ptr, ptr),
        "dyn_gravity": (ptr, real, ptr),
        "dyn_nonlinear": (ptr, ptr, real, ptr),
        "dyn_minverse": (ptr, real, ptr),
        "dyn_bias": (ptr, ptr, ptr),
        "dyn_model_jt": (ptr, real, ptr, ptr, ptr, ptr),
        "dyn_frame_jacobian": (ptr, ptr, ptr, ptr),
        "dyn_wrench_torque": (ptr, ptr, ptr, ptr),
        "dyn_model_full": (ptr, ptr, real, ptr, ptr, ptr, ptr, ptr, ptr),
    }
    for name, argtypes in types.items():
        getattr(lib, name).argtypes = argtypes
        getattr(lib, name).restype = None
    return lib


@pytest.fixture(scope="module", params=ROBOTS)
def built(request, cache, tmp_path_factory):
    """(robot, its generated files, the compiled library) per robot."""
    folder = tmp_path_factory.mktemp(request.param)
    robot = make_robot(request.param, folder)
    files = codegen.generate(robot, folder / "generated")
    lib = compile_library([files[0]], includes=[files[0].parent, PLANT_NATIVE])
    return robot, files, bind(lib)


def states(robot: RobotModel, seed: int = 7):
    """Seeded random (q, qd, tau): revolute q in [-pi, pi], prismatic in [-0.3, 0.3] m."""
    rng = np.random.default_rng(seed)
    span = np.where(robot.prismatic, 0.3, np.pi)
    for _ in range(STATES):
        yield rng.uniform(-span, span), rng.normal(0.0, 1.5, robot.nq), rng.normal(0.0, 10.0, robot.nq)


def call_c(lib: ctypes.CDLL, name: str, n: int, q, qd, tau, mp: float) -> np.ndarray:
    """dyn_<name> at (q, qd, tau, payload mp), its outputs concatenated (each pre-filled with NaN)."""
    q, qd, tau = (np.ascontiguousarray(x, dtype=float) for x in (q, qd, tau))
    sizes = {"dyn_frame": (3, 9), "dyn_jacobian": (6 * n,), "dyn_minverse": (n * n,), "dyn_bias": (3,)}
    sizes["dyn_model_jt"] = (3, 9, 6 * n, n)
    sizes["dyn_frame_jacobian"] = (3, 9, 6 * n)
    sizes["dyn_model_full"] = (3, 9, 6 * n, 3, n, n * n)
    outs = [np.full(size, np.nan) for size in sizes.get(name, (n,))]
    inputs = {
        "dyn_aba": (q, qd, tau, mp),
        "dyn_frame": (q,),
        "dyn_jacobian": (q,),
        "dyn_gravity": (q, mp),
        "dyn_nonlinear": (q, qd, mp),
        "dyn_minverse": (q, mp),
        "dyn_bias": (q, qd),
        "dyn_model_jt": (q, mp),
        "dyn_frame_jacobian": (q,),
        "dyn_model_full": (q, qd, mp),
    }[name]
    args = [x if isinstance(x, float) else pointer(x) for x in inputs]
    getattr(lib, name)(*args, *(pointer(o) for o in outs))
    return np.concatenate(outs)


def call_pinocchio(name: str, model: pin.Model, ee: int, q, qd, tau) -> np.ndarray:
    """The Pinocchio function dyn_<name> reproduces (matrices row-major)."""
    data = model.createData()
    if name == "dyn_aba":
        return pin.aba(model, data, q, qd, tau)
    if name == "dyn_frame":
        pin.forwardKinematics(model, data, q)
        placement = pin.updateFramePlacement(model, data, ee)
        return np.concatenate([placement.translation, placement.rotation.ravel()])
    if name == "dyn_jacobian":
        return pin.computeFrameJacobian(model, data, q, ee, LWA).ravel()
    if name == "dyn_gravity":
        return pin.computeGeneralizedGravity(model, data, q)
    if name == "dyn_nonlinear":
        return pin.nonLinearEffects(model, data, q, qd)
    if name == "dyn_minverse":
        upper = np.triu(pin.computeMinverse(model, data, q))  # Pinocchio fills the upper triangle
        return (upper + np.triu(upper, 1).T).ravel()
    pin.forwardKinematics(model, data, q, qd, np.zeros(model.nv))
    return pin.getFrameClassicalAcceleration(model, data, ee, LWA).linear


@pytest.mark.parametrize("function", FUNCTIONS)
def test_generated_function_equals_pinocchio(built, function):
    robot, _, lib = built
    for mp in PAYLOADS:
        model = pin.Model(robot.model)
        add_payload(model, robot.end_effector_id, mp)
        for q, qd, tau in states(robot):
            got = call_c(lib, function, robot.nq, q, qd, tau, mp)
            want = call_pinocchio(function, model, robot.end_effector_id, q, qd, tau)
            scale = np.abs(want).max()
            assert np.all(np.isfinite(got)), f"{function} left outputs unwritten: {got}"
            error = np.abs(got - want).max()
            assert error <= RTOL * scale + 1e-300, (
                f"{robot.name} {function} payload {mp}: error {error:.3g} against Pinocchio (scale {scale:.3g}) "
                f"at q = {q.tolist()}"
            )


@pytest.mark.parametrize("combined", COMBINED)
def test_combined_function_equals_its_parts(built, combined):
    """dyn_model_jt / dyn_model_full (the controller's model in one call) give each single function's
    outputs, each part to 1e-13 of its own scale (the singles are checked against Pinocchio above)."""
    robot, _, lib = built
    for mp in PAYLOADS:
        for q, qd, tau in states(robot):
            got = call_c(lib, combined, robot.nq, q, qd, tau, mp)
            start = 0
            for part in COMBINED[combined]:
                want = call_c(lib, part, robot.nq, q, qd, tau, mp)
                piece = got[start : start + want.size]
                start += want.size
                assert np.all(np.isfinite(piece)), f"{combined} left {part}'s outputs unwritten"
                error = np.abs(piece - want).max()
                assert error <= 1e-13 * np.abs(want).max() + 1e-300, (
                    f"{robot.name} {combined}: {part} off by {error:.3g}"
                )
            assert start == got.size


def test_wrench_torque_is_tau_plus_jacobian_transpose_wrench(built):
    """dyn_wrench_torque = tau + J^T (F_ext, M_ext), the arm's external torque (plant/arm.py), with
    J from dyn_jacobian (checked against Pinocchio above)."""
    robot, _, lib = built
    n = robot.nq
    rng = np.random.default_rng(3)
    for q, _, tau in states(robot):
        wrench = np.ascontiguousarray(rng.normal(0.0, 20.0, 6))
        jacobian = call_c(lib, "dyn_jacobian", n, q, q, tau, 0.0).reshape(6, n)
        q, tau = np.ascontiguousarray(q), np.ascontiguousarray(tau)
        got = np.full(n, np.nan)
        lib.dyn_wrench_torque(pointer(q), pointer(wrench), pointer(tau), pointer(got))
        want = tau + jacobian.T @ wrench
        assert np.abs(got - want).max() <= 1e-13 * np.abs(want).max(), f"{robot.name}: {got} != {want}"


def test_size_header_defines_the_number_of_joints(built):
    robot, (source, header), _ = built
    assert source.name == f"{robot.name}_dynamics.c"
    assert f"#define DYN_NQ {robot.nq}\n" in header.read_text()


def test_generated_c_is_strict_c99_and_exports_only_the_dyn_functions(cache, tmp_path):
    compiler, nm = shutil.which("cc") or shutil.which("gcc"), shutil.which("nm")
    if compiler is None or nm is None:
        pytest.skip("needs cc and nm")
    source, _ = codegen.generate(make_robot("mixed", tmp_path), tmp_path / "generated")
    obj = tmp_path / "dynamics.o"
    flags = ["-std=c99", "-pedantic-errors", "-Wall", "-Wextra", "-Werror", "-O0", "-c"]
    includes = [f"-I{source.parent}", f"-I{PLANT_NATIVE}"]
    subprocess.run([compiler, *flags, *includes, str(source), "-o", str(obj)], check=True)
    symbols = subprocess.run([nm, "-g", str(obj)], check=True, capture_output=True, text=True).stdout.split("\n")
    defined = {line.split()[-1] for line in symbols if line.strip() and not line.split()[-2] == "U"}
    undefined = {line.split()[-1] for line in symbols if len(line.split()) == 2 and line.split()[0] == "U"}
    assert defined == set(FUNCTIONS) | set(COMBINED) | {"dyn_wrench_torque"}
    assert undefined <= {"sin", "cos", "sincos"}  # libm only (gcc on glibc merges sin and cos into sincos)


def test_generation_is_cached_by_the_models_data(cache, tmp_path, monkeypatch):
    robot = load_robot("ur3")
    first = [p.read_bytes() for p in codegen.generate(robot, tmp_path / "a")]

    def refuse(arm):
        raise AssertionError("generated again although cached")

    monkeypatch.setattr(codegen, "c_source", refuse)
    assert [p.read_bytes() for p in codegen.generate(robot, tmp_path / "b")] == first
    heavier = load_robot("ur3", payload_mass=1.0)  # other inertias: another cache entry, generated
    with pytest.raises(AssertionError, match="generated again"):
        codegen.generate(heavier, tmp_path / "c")


def test_unwritable_cache_still_generates(tmp_path, monkeypatch):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    monkeypatch.setenv("DMP_COSIM_CACHE", str(blocker))
    source, header = codegen.generate(load_robot("cartesian3"), tmp_path / "out")
    assert "void dyn_aba(" in source.read_text() and "#define DYN_NQ 3" in header.read_text()


@pytest.mark.parametrize(
    "joint, words",
    [(pin.JointModelSpherical(), "JointModelSpherical"), (pin.JointModelRUBZ(), "continuous joint")],
)
def test_unsupported_joint_is_refused_by_name(joint, words):
    model = pin.Model()
    first = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "shoulder")
    odd = model.addJoint(first, joint, pin.SE3.Identity(), "odd_joint")
    model.appendBodyToJoint(odd, pin.Inertia.Random(), pin.SE3.Identity())
    ee = model.addFrame(pin.Frame("tip", odd, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    robot = RobotModel(RobotSpec("odd", "", "", "tip"), model, ee)
    with pytest.raises(ValueError, match=f"joint 'odd_joint' .*{words}"):
        codegen.arm_data(robot)
