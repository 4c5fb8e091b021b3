"""Tests on the exported .fmu files (not on the Python classes): validity, equality with the cores,
rollback, independence of instances, the arm's physics, and bad input.

The FMUs are built once per session into build/fmus (a rebuild skips what is up to date).
"""

from __future__ import annotations

import subprocess
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pinocchio as pin
import pytest
from fmpy.validation import validate_fmu

from co_sim.export.crosscheck import p_signal as _p_signal
from co_sim.export.crosscheck import pv_signal as _pv_signal
from co_sim.export.crosscheck import q_signal as _q_signal
from co_sim.simulation.fmu_instance import ExtractedFmu, FmuError, FmuInstance
from fmu_sources.cores.controller import ControllerCore
from fmu_sources.cores.coupled_dmp import ReferenceGenerator
from fmu_sources.cores.disturbance import DisturbanceSource
from fmu_sources.interface import catalogue
from plant.arm import ArmModel
from plant.robots import load_robot
from tests.fmu_fixtures import H, build_all, run_fmu

ALL_FMUS = tuple(entry.model_name for entry in catalogue.fmus())  # every FMU of the catalogue


@pytest.fixture(scope="session")
def fmu_paths():
    return build_all()


@pytest.fixture(scope="session")
def fmus(fmu_paths):
    extracted = {name: ExtractedFmu(path) for name, path in fmu_paths.items()}
    yield extracted
    for fmu in extracted.values():
        fmu.cleanup()


# -- validity and documentation -------------------------------------------------------------------


@pytest.mark.parametrize("name", ALL_FMUS)
def test_fmpy_validate_finds_no_problem(fmu_paths, name):
    assert validate_fmu(str(fmu_paths[name])) == []


@pytest.mark.parametrize("name", ALL_FMUS)
def test_model_description_is_complete(fmu_paths, name):
    with zipfile.ZipFile(fmu_paths[name]) as z:
        root = ElementTree.fromstring(z.read("modelDescription.xml"))
        docs = z.read("documentation/index.html").decode()
    units = {u.get("name") for u in root.find("UnitDefinitions")}
    assert root.find("CoSimulation").get("canGetAndSetFMUstate") == "true"
    assert float(root.find("DefaultExperiment").get("stepSize")) == 1e-3
    variables = list(root.find("ModelVariables"))
    for sv in variables:
        assert sv.get("description"), sv.get("name")
        assert sv.get("variability"), sv.get("name")
        real = sv.find("Real")
        if real is not None:
            assert real.get("unit") in units, sv.get("name")
        assert sv.get("name") in docs
    outputs = [sv for sv in variables if sv.get("causality") == "output"]
    structure = root.find("ModelStructure")
    assert len(structure.find("Outputs")) == len(outputs) > 0
    assert len(structure.find("InitialUnknowns")) == len(outputs)


# -- each FMU alone equals its core ---------------------------------------------------------------

DISTURBANCE_PARAMS = {
    "sine_F0": [0.4, 0.4, 1.0],
    "sine_A": [0.2, 0.2, 0.8],
    "sine_omega": 0.785,
    "pulse_F": [0.0, 0.0, -50.0],
    "pulse_on": 0.2,
    "pulse_duration": 0.3,
    "hand_stiffness": 5000.0,
    "hand_damping": 200.0,
    "hand_on": 0.35,
    "hand_off": 0.8,
}


def _as_core_params(params: dict) -> dict:
    return {k: np.asarray(v, dtype=float) if isinstance(v, list) else v for k, v in params.items()}


def _step_core(core, signal, steps: int, n_out: int) -> np.ndarray:
    """The core library stepped directly, as the FMU is: outputs at t_i, then step over [t_i, t_i + h]."""
    ref = np.zeros((steps, n_out))
    for i in range(steps):
        u = signal(i * H)
        core.outputs(i * H, u, ref[i])
        core.step(i * H, H, u)
    return ref


def test_disturbance_fmu_equals_core(fmus):
    steps = 1000
    out = run_fmu(fmus["Disturbance"], DISTURBANCE_PARAMS, ("p", "v"), ("F",), _pv_signal, steps)
    core = DisturbanceSource(_as_core_params(DISTURBANCE_PARAMS))
    ref = _step_core(core, _pv_signal, steps, 3)
    assert np.abs(out - ref).max() < 1e-9
    assert np.abs(ref).max() > 40.0  # the pulse and the hand were active


@pytest.mark.parametrize("robot", ["cartesian3", "panda"])
def test_arm_fmu_equals_core(fmus, robot):
    model = load_robot(robot)
    n = model.nq
    params = {"payload_mass": 0.3, "viscous_friction": [0.5] * n, "coulomb_friction": [0.2] * n}
    g0 = pin.computeGeneralizedGravity(model.model, model.model.createData(), model.q_home)

    def signal(t):
        return np.r_[g0 + 0.5 * np.sin(2 * t + np.arange(n)), [2.0 * np.sin(t), 0.0, -1.0]]

    steps = 500
    out = run_fmu(fmus[f"Arm_{robot}"], params, ("tau", "F_ext"), ("q", "qd", "p", "v"), signal, steps)
    core = ArmModel(model, _as_core_params(params))
    ref = _step_core(core, signal, steps, out.shape[1])
    assert np.abs(out - ref).max() < 1e-9
    assert np.abs(out[-1, :n] - out[0, :n]).max() > 1e-3  # it moved


def test_coupled_dmp_fmu_equals_core(fmus):
    steps = 1000
    params = {"a_sig": 300.0, "c_sig": 0.13, "g": [0.4, 0.2, 0.2], "tau_dmp": 4.0}
    outputs = ("y", "y_dot", "y_ddot", "y_d", "e", "s", "tau_a")
    out = run_fmu(fmus["CoupledDmp"], params, ("p",), outputs, _p_signal, steps)
    core = ReferenceGenerator(_as_core_params(params))
    ref = _step_core(core, _p_signal, steps, 17)
    assert np.abs(out - ref).max() < 1e-9
    assert out[:, 16].max() > 10 * 4.0  # the phase stop acted (tau_a >> tau)


@pytest.mark.parametrize("robot", ["cartesian3", "panda"])
def test_controller_fmu_equals_core(fmus, robot):
    model, signal = _q_signal(robot)
    steps = 600
    outputs = (f"tau[1..{model.nq}]", "p", "v", "y", "y_d", "e", "s", "tau_a")
    params = {"nominal_payload_mass": 0.1}
    out = run_fmu(fmus[f"CoupledDmpController_{robot}"], params, ("q", "qd"), outputs, signal, steps)
    core = ControllerCore(model, _as_core_params(params))
    ref = _step_core(core, signal, steps, model.nq + 24)[:, : model.nq + 17]  # + q_r, e_o
    assert np.abs(out - ref).max() < 1e-9
    assert np.abs(out[:, : model.nq]).max() > 1.0  # real torques


# -- rollback, instances ----------------------------------------------------------------------------


def _rollback_case(name: str):
    if name == "Disturbance":
        return DISTURBANCE_PARAMS | {"hand_on": 1.2, "hand_off": 1.6}, ("p", "v"), ("F",), _pv_signal
    if name == "CoupledDmp":
        return {}, ("p",), ("y", "y_dot", "y_d", "e", "s", "tau_a"), _p_signal
    if name == "GoalStep":  # no inputs; the goal steps at 1.5 s, inside the rolled-back second
        return {"t_switch": 1.5}, (), ("g", "g_o"), lambda t: np.zeros(0)
    robot = name.split("_")[1]
    if name.startswith("CoupledDmpController"):
        model, signal = _q_signal(robot)
        return {}, ("q", "qd"), (f"tau[1..{model.nq}]", "y", "s", "tau_a"), signal
    model = load_robot(robot)
    g0 = pin.computeGeneralizedGravity(model.model, model.model.createData(), model.q_home)
    return (
        {"payload_mass": 0.2},
        ("tau", "F_ext"),
        ("q", "qd", "p", "v"),
        lambda t: np.r_[g0 + 0.3 * np.sin(t), [0.0, 1.0, 0.0]],
    )


@pytest.mark.parametrize("name", ALL_FMUS)
def test_state_rollback_is_bit_identical(fmus, name):
    params, inputs, outputs, signal = _rollback_case(name)
    inst = FmuInstance(fmus[name], "rollback", logging=True)
    try:
        inst.initialize(params)
        u, y = inst.port(*inputs), inst.port(*outputs)

        def run(seconds):
            rows = []
            for _ in range(round(seconds / H)):
                u.set(signal(inst.time))
                rows.append(y.get().copy())
                inst.step(H)
            return np.array(rows)

        run(1.0)
        state, t_saved = inst.get_state(), inst.time
        serialized = inst.slave.serializeFMUState(state)
        first = run(1.0)
        inst.set_state(state, t_saved)
        again = run(1.0)
        inst.set_state(inst.slave.deserializeFMUState(serialized), t_saved)
        from_bytes = run(1.0)
        inst.slave.freeFMUState(state)
    finally:
        inst.free()
    assert np.array_equal(first, again)
    assert np.array_equal(first, from_bytes)
    assert np.ptp(first, axis=0).max() > 0.0


def test_two_instances_are_independent(fmus):
    a = FmuInstance(fmus["Arm_panda"], "a")
    b = FmuInstance(fmus["Arm_panda"], "b")
    try:
        a.initialize({"payload_mass": 0.0})
        b.initialize({"payload_mass": 2.0})
        for inst in (a, b):
            for _ in range(200):
                inst.step(H)
        qa, qb = a.get("q"), b.get("q")
        a2 = FmuInstance(fmus["Arm_panda"], "a2")
        a2.initialize({"payload_mass": 0.0})
        for _ in range(200):
            a2.step(H)
        assert np.array_equal(a2.get("q"), qa)
        assert np.abs(qa - qb).max() > 1e-3
        a2.free()
    finally:
        a.free()
        b.free()


_FRESH_HOST_RUN = """
import json, os, sys
import fmpy
result = fmpy.simulate_fmu(sys.argv[1], stop_time=0.05, output_interval=1e-3)
(script,) = [m for name, m in sys.modules.items() if name.startswith("dmpcosim_")]
origin = script.dmpcosim_instantiate.__code__.co_filename
assert "fmu_sources" not in sys.modules  # the FMU's packages are its own, not the host's
print(json.dumps({"origin": origin, "names": result.dtype.names, "rows": [list(map(float, r)) for r in result]}))
"""


@pytest.mark.parametrize("name", ALL_FMUS)
def test_a_host_without_the_project_runs_the_sources_inside_the_fmu(fmu_paths, tmp_path, name):
    """A host that never imported the project (plain fmpy in a fresh process, outside the checkout)
    runs the Python sources bundled in the FMU, leaves no module of theirs in its sys.modules, and
    they give the outputs the FMU gives in this process."""
    import json
    import sys

    import fmpy

    command = [sys.executable, "-c", _FRESH_HOST_RUN, str(fmu_paths[name])]
    done = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout.strip().splitlines()[-1])
    origin = Path(report["origin"])
    assert origin.parts[-4:] == ("resources", "fmu_sources", "skins", "export_adapter.py"), origin
    assert Path(__file__).resolve().parents[2] not in origin.parents
    here = fmpy.simulate_fmu(str(fmu_paths[name]), stop_time=0.05, output_interval=1e-3)
    assert tuple(report["names"]) == here.dtype.names
    ours = np.array([list(row) for row in here.tolist()], dtype=float)
    assert np.allclose(np.array(report["rows"]), ours, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("name", ["Disturbance", "Arm_panda", "CoupledDmpController_panda"])
def test_hundred_instantiate_free_cycles(fmus, name):
    for k in range(100):
        inst = FmuInstance(fmus[name], f"cycle{k}")
        inst.initialize({})
        inst.step(H)
        inst.free()


# -- the arm's physics through the FMU --------------------------------------------------------------


def test_arm_held_by_gravity_torque_stays_still(fmus):
    """tau = Pinocchio's gravity torque g(q) of the measured q, 10 s at 1 ms: p moves < 1e-6 m."""
    model = load_robot("panda")
    data = model.model.createData()
    inst = FmuInstance(fmus["Arm_panda"], "gravity")
    try:
        inst.initialize({})
        tau, q, p = inst.port("tau"), inst.port("q"), inst.port("p")
        p0 = p.get().copy()
        drift = 0.0
        for _ in range(10_000):
            tau.set(pin.computeGeneralizedGravity(model.model, data, q.get()))
            inst.step(H)
            drift = max(drift, np.linalg.norm(p.get() - p0))
    finally:
        inst.free()
    assert drift < 1e-6


def test_arm_energy_is_conserved_without_torque_and_friction(fmus):
    """tau = 0, no friction: total energy drifts < 1e-6 (relative) over 2 s of free motion."""
    model = load_robot("panda")
    data = model.model.createData()
    inst = FmuInstance(fmus["Arm_panda"], "energy")

    def energy(q, qd):
        return pin.computeKineticEnergy(model.model, data, q, qd) + pin.computePotentialEnergy(model.model, data, q)

    try:
        inst.initialize({"joint_limits": False})  # the free fall passes the joint limits: no end stops
        q, qd = inst.port("q"), inst.port("qd")
        e0 = energy(q.get(), qd.get())
        worst = 0.0
        for _ in range(2000):
            inst.step(H)
            worst = max(worst, abs(energy(q.get(), qd.get()) - e0))
        moved = np.abs(q.get() - model.q_home).max()
    finally:
        inst.free()
    assert moved > 0.1  # it fell
    assert worst / abs(e0) < 1e-6


# -- bad input -----------------------------------------------------------------------------------


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
@pytest.mark.parametrize(
    "name,inputs",
    [("Disturbance", "p[2]"), ("Arm_panda", "tau[3]"), ("CoupledDmp", "p[1]"), ("CoupledDmpController_panda", "qd[7]")],
)
def test_non_finite_input_fails_the_step_with_a_message(fmus, name, inputs, bad):
    """The doStep is refused (fmi2Discard) before any change, and the instance is in stepFailed (FMI 2.0
    sec. 4.2.4): a further doStep is refused, the outputs read as before (fmi2GetReal: never fmi2Discard),
    and after fmi2SetFMUstate to a state taken before, the FMU steps on as if the bad step never happened."""
    inst = FmuInstance(fmus[name], "bad_input", logging=True)
    twin = FmuInstance(fmus[name], "good_input")
    try:
        for each in (inst, twin):
            each.initialize({})
            each.step(H)
        u = inst.port(*fmus[name].input_names())
        y = inst.port(*fmus[name].output_names())
        good_inputs = u.get().copy()
        outputs_before = y.get().copy()
        saved, time_before = inst.get_state(), inst.time
        inst.set(inputs, bad)
        with pytest.raises(FmuError, match=r"doStep.*fmi2Discard.*" + inputs.replace("[", r"\[").replace("]", r"\]")):
            inst.step(H)
        assert np.array_equal(y.get(), outputs_before)  # fmi2OK or fmi2Warning, else FmuError
        with pytest.raises(FmuError, match="fmi2Error"):
            inst.step(H)
        assert "fmi2DoStep: not allowed in state stepFailed" in inst.messages[-1]
        inst.set_state(saved, time_before)
        u.set(good_inputs)
        inst.step(H)
        twin.step(H)
        assert np.array_equal(y.get(), twin.port(*fmus[name].output_names()).get())
    finally:
        inst.free()
        twin.free()


def test_log_messages_reach_the_instance_they_are_about(fmus):
    """fmpy's logger proxy is process-wide: each message must still land in its own instance's list."""
    first = FmuInstance(fmus["Disturbance"], "first", logging=True)
    second = FmuInstance(fmus["Disturbance"], "second", logging=True)
    later = FmuInstance(fmus["Arm_panda"], "later", logging=True)  # the last one registered
    try:
        for inst in (first, second, later):
            inst.initialize({})
        first.set("p[2]", float("nan"))
        with pytest.raises(FmuError, match=r"first: fmi2DoStep.*p\[2\]"):
            first.step(H)
        second.set("v[1]", float("inf"))
        with pytest.raises(FmuError, match=r"second: fmi2DoStep.*v\[1\]"):
            second.step(H)
        assert any("first" in m and "p[2]" in m for m in first.messages)
        assert not any("second" in m for m in first.messages)
        assert any("second" in m and "v[1]" in m for m in second.messages)
        assert not any("first" in m for m in second.messages)
        assert later.messages == []
    finally:
        for inst in (first, second, later):
            inst.free()


@pytest.mark.parametrize(
    "name,parameter,value",
    [
        ("Disturbance", "hand_stiffness", -1.0),
        ("Disturbance", "pulse_duration", 0.0),
        ("Disturbance", "table_file", "/nonexistent/forces.csv"),
        ("Arm_panda", "payload_mass", -0.5),
        ("Arm_panda", "h_max", 0.0),
        ("Arm_panda", "viscous_friction[2]", -1.0),
        ("CoupledDmp", "tau_dmp", 0.0),
        ("CoupledDmp", "tau_dmp", -4.0),
        ("CoupledDmp", "c_sig", 0.0),
        ("CoupledDmp", "k", -1600.0),
        ("CoupledDmp", "demo_file", "/nonexistent/demo.csv"),
        ("CoupledDmp", "formulation", "spline"),
        ("CoupledDmp", "n_kernels", 2147483647),  # found by check-fmu's fuzz: learning it never ended
        ("CoupledDmpController_panda", "K_p[2]", -200.0),
        ("CoupledDmpController_panda", "c_sig", -0.05),
        ("CoupledDmpController_panda", "law", "magic"),
        ("CoupledDmpController_cartesian3", "D_d[1]", -20.0),
    ],
)
def test_bad_parameter_is_reported_at_initialization(fmus, name, parameter, value):
    inst = FmuInstance(fmus[name], "bad_parameter", logging=False)  # errors are logged even so
    try:
        with pytest.raises(FmuError, match="exitInitializationMode returned fmi2Error"):
            inst.initialize({parameter: value})
        errors = [m for m in inst.messages if m.startswith("[error]")]
        assert errors and parameter.split("[")[0] in errors[0] and str(value) in errors[0]
        with pytest.raises(FmuError, match="not allowed in state error"):
            inst.step(H)
    finally:
        inst.free()


@pytest.mark.parametrize(
    "content,problem",
    [
        ("t,x,y,z\n0,0,0,0\n", "sample"),
        ("t,x,y\n0,0,0\n1,1,1\n", "column"),
        ("t,x,y,z\n0,0,0,0\n0.5,1,nan,1\n", "non-finite"),
    ],
)
def test_malformed_demo_file_is_reported_at_initialization(fmus, tmp_path, content, problem):
    demo = tmp_path / "demo.csv"
    demo.write_text(content)
    inst = FmuInstance(fmus["CoupledDmp"], "bad_demo", logging=True)
    try:
        with pytest.raises(FmuError, match="exitInitializationMode returned fmi2Error"):
            inst.initialize({"demo_file": str(demo)})
        errors = [m for m in inst.messages if m.startswith("[error]")]
        assert errors and "demo" in errors[0] and problem in errors[0]
    finally:
        inst.free()


def test_demo_file_is_learned(fmus, tmp_path):
    """A CSV demonstration reproduces the synthetic one it was written from."""
    from fmu_sources import dmp

    demo = tmp_path / "demo.csv"
    dmp.to_csv(dmp.minimum_jerk([0.0, -0.2, -0.2], [0.4, 0.2, 0.2], duration=4.0, samples=2001), demo)
    p0 = np.array([0.0, -0.2, -0.2])
    runs = [
        run_fmu(fmus["CoupledDmp"], params, ("p",), ("y_d",), lambda t: p0, 5000, name="demo")
        for params in ({"demo_file": str(demo)}, {})
    ]
    assert np.abs(runs[0] - runs[1]).max() < 1e-3


def test_unknown_robot_is_refused_by_the_build(tmp_path, capsys):
    from co_sim.cli import main

    assert main(["build", "--out", str(tmp_path), "--robot", "ur99"]) == 2
    err = capsys.readouterr().err
    assert "unknown robot 'ur99'" in err and "cartesian3" in err
    assert not list(tmp_path.glob("*.fmu"))


# -- the benchmark ---------------------------------------------------------------------------------


def test_bench_fmu_prints_every_fmu_the_floor_skin_core_and_calibration(fmu_paths, capsys):
    """`dmp-cosim bench fmu`: per FMU its time, its Pinocchio calls' time and its margin over pythonfmu's
    floor (a no-op FMU) plus them; below, the layers' own cost, the skin's (a no-op core) and the core's alone."""
    import re

    from co_sim.cli import main
    from tests.fmu_fixtures import FMU_DIR

    assert main(["bench", "fmu", "--steps", "300", "--fmu-dir", str(FMU_DIR)]) == 0
    out = capsys.readouterr().out
    rows = re.finditer(
        r"^(\w+)\s+([0-9.]+)\s+([0-9.]+)\s+([0-9.]+)\s+(-?[0-9.]+) us \(target <= 6: (ok|over)\)", out, re.M
    )
    per_fmu = {m[1]: [float(m[2]), float(m[4]), float(m[5])] for m in rows}
    assert set(per_fmu) == set(ALL_FMUS)
    floor = float(re.search(r"pythonfmu floor.*?([0-9.]+) us per 1 ms step", out)[1])
    for name, (us, pin_us, over) in per_fmu.items():
        assert over == pytest.approx(us - floor - pin_us, abs=0.011), name  # the margin is what it says
        assert (pin_us > 0.0) == (name == "Arm_panda" or name.startswith("CoupledDmpController")), name
    for layer in ("dmp-cosim layer, plain slave", "dmp-cosim layer \\+ project skin"):
        assert float(re.search(layer + r".*?([0-9.]+) us per 1 ms step", out)[1]) > 0.0
    skin = float(re.search(r"project skin.*?([0-9.]+) us per 1 ms step", out)[1])
    core = float(re.search(r"controller core.*?([0-9.]+) us per 1 ms step", out)[1])
    assert skin > 0.0 and core > 0.0
    assert re.search(r"machine calibration: .* [0-9.]+ us", out)


def test_bench_counts_the_pinocchio_calls_of_a_step():
    """Arm_panda: one ABA per RK4 stage, four per 1 ms step at h_max = 1 ms; the prismatic cartesian3
    arm needs none (constant M, g, J); the panda controller one frame Jacobian and one gravity."""
    from co_sim.bench.benchmarks import pinocchio_calls

    arm = pinocchio_calls("Arm_panda", steps=20, calls=10)
    assert arm["per_step"]["aba"] == 4.0 and arm["us"] > 0.0
    assert pinocchio_calls("Arm_cartesian3", steps=20, calls=10) == {"us": 0.0, "per_step": {}}
    controller = pinocchio_calls("CoupledDmpController_panda", steps=20, calls=10)["per_step"]
    assert controller["computeFrameJacobian"] == 1.0 and controller["computeGeneralizedGravity"] == 1.0


@pytest.mark.parametrize("name", ["CoupledDmp", "Arm_panda"])
def test_the_fmu_says_what_a_host_needs_and_how_to_install_it(fmu_paths, name):
    """The modelDescription's description and documentation/index.html of a Python-flavour FMU give
    the Python version, the glibc, and the one pip command with the build's versions, by pip name."""
    import platform
    import sys
    import zipfile
    from importlib import metadata

    from fmpy import read_model_description

    version = f"{sys.version_info.major}.{sys.version_info.minor}"
    pins = ["numpy", "scipy", "numba"] + (["pin"] if name.startswith("Arm") else [])
    command = f"python{version} -m pip install " + " ".join(f"{p}=={metadata.version(p)}" for p in pins)
    with zipfile.ZipFile(fmu_paths[name]) as fmu:
        page = fmu.read("documentation/index.html").decode()
    description = read_model_description(str(fmu_paths[name])).description
    for text in (description, page):
        assert f"CPython {version} exactly" in text and command in text, text[-600:]
        assert f"glibc {platform.libc_ver()[1]} or newer" in text
