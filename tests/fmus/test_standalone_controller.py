"""The standalone CoupledDmpController_<robot> FMUs (fmu_sources/native/fmu_controller.c over controller.c and
the robot's generated dynamics) against the Python core they reproduce (fmu_sources.cores.controller.ControllerCore).

The inputs q, qd, g, g_o of each run come from a closed loop of the Python core with the arm's forward
dynamics (Pinocchio's ABA, a payload the controller does not know); the FMU, fed the same inputs, must give
the same outputs (1e-10 relative to max(1, |value|)) and the same warnings. Parameter sets cover both laws,
orientation hold and dmp (panda), goal_input off (goals latched, a later change warned once) and on, a
nominal payload, the other DMP options and a demonstration file with orientation columns. Bad parameters
are refused at exitInitializationMode with the Python flavour's message; the FMU state (get/set,
serialized) continues bit for bit; the shipped cross-check; win64 under wine equal to linux64.
"""

from __future__ import annotations

import ctypes
import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.validation import validate_fmu

from co_sim.export import driver
from co_sim.export.standalone import build_standalone
from fmu_sources.cores.controller import ControllerCore, controller_defaults, nominal_model
from plant.robots import load_robot

pytestmark = pytest.mark.slow  # builds the standalone FMUs
ROBOTS = ("cartesian3", "panda")
MODELS = [f"CoupledDmpController_{r}" for r in ROBOTS]
HAS_WINE = any(Path(p).is_file() for p in driver.WINE_CANDIDATES)
FMI_WARNING, FMI_ERROR = 1, 3
OUTPUT_NAMES = ("tau", "p", "v", "y", "y_d", "e", "s", "tau_a", "q_r", "e_o")


# ---- fixtures -----------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("standalone_controller")
    built = build_standalone(out, robots=list(ROBOTS), models=MODELS, platforms=("linux64",), progress=lambda m: None)
    return {robot: built[f"CoupledDmpController_{robot}"] for robot in ROBOTS}


@pytest.fixture(scope="module")
def unzipped(fmus, tmp_path_factory):
    out = {}
    for robot, fmu in fmus.items():
        folder = extract(str(fmu), str(tmp_path_factory.mktemp(f"unzipped_{robot}")))
        out[robot] = (folder, read_model_description(folder))
    return out


def rotation(axis, angle) -> tuple:
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    return (math.cos(angle / 2), *(math.sin(angle / 2) * axis))


@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> Path:
    """A demonstration from the Panda's home position, with orientations (not normalised, a sign flip)."""
    model = load_robot("panda")
    data = model.model.createData()
    pin.framesForwardKinematics(model.model, data, model.q_home)
    p0 = data.oMf[model.end_effector_id].translation
    t = np.linspace(0.0, 2.0, 81)
    r = t / t[-1]
    s = 10 * r**3 - 15 * r**4 + 6 * r**5
    y = p0 + np.outer(s, [0.1, -0.05, -0.08]) + np.outer(np.sin(np.pi * r), [0.0, 0.03, 0.0])
    lines = ["t,x,y,z,qw,qx,qy,qz"]
    for i, ti in enumerate(t):
        q = np.array(rotation((0.3, 1.0, -0.2), 0.6 * s[i])) * (1.5 if i % 2 else 1.0) * (-1.0 if i > 60 else 1.0)
        lines.append(",".join(repr(float(x)) for x in (ti, *y[i], *q)))
    path = tmp_path_factory.mktemp("demo") / "pose_demo.csv"
    path.write_text("\n".join(lines) + "\n")
    return path


# ---- the Python core in a closed loop, and the FMU on its inputs ------------------------------------------
def closed_loop(robot: str, params: dict, steps: int, h: float, goal=None, goal_o=None):
    """(inputs table [q, qd, g, g_o] per step, the core's outputs per step, its warnings)."""
    core = ControllerCore(robot, params)
    warned: list[str] = []
    core.reference.warn = warned.append
    plant = nominal_model(load_robot(robot), 0.2)
    data = plant.model.createData()
    n = plant.nq
    defaults = {**controller_defaults(robot), **params}
    q, qd = np.array(plant.q_home, dtype=float), np.zeros(n)
    u, y = np.zeros(2 * n + 7), np.zeros(n + 24)
    table, out = np.empty((steps, u.size)), np.empty((steps, y.size))
    for k in range(steps):
        t = k * h
        u[:n], u[n : 2 * n] = q, qd
        u[2 * n : 2 * n + 3] = defaults["g"] if goal is None else goal(t)
        u[2 * n + 3 :] = defaults["g_o"] if goal_o is None else goal_o(t)
        table[k] = u
        core.outputs(t, u, y)
        out[k] = y
        core.step(t, h, u)
        for _ in range(10):  # semi-implicit Euler in 10 sub-steps, tau held
            qd = qd + 0.1 * h * pin.aba(plant.model, data, q, qd, y[:n])
            q = q + 0.1 * h * qd
    return table, out, warned


class Instance:
    """One fmpy FMU2Slave of a standalone controller FMU with a logger that keeps (status, message)."""

    count = 0

    def __init__(self, unzipped) -> None:
        folder, md = unzipped
        Instance.count += 1
        self.vars = {v.name: v for v in md.modelVariables}
        self.messages: list[tuple[int, str]] = []

        def log(env, instance, status, category, message):
            self.messages.append((status, (message or b"").decode()))

        self._logger = fmi2CallbackLoggerTYPE(log)
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = self._logger
        libc = ctypes.CDLL(None)
        self._callbacks.allocateMemory = ctypes.cast(libc.calloc, type(self._callbacks.allocateMemory))
        self._callbacks.freeMemory = ctypes.cast(libc.free, type(self._callbacks.freeMemory))
        self.f = FMU2Slave(
            guid=md.guid,
            unzipDirectory=folder,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=f"c{Instance.count}",
        )
        self.f.instantiate(callbacks=self._callbacks, loggingOn=True)
        causal = {c: [v for v in md.modelVariables if v.causality == c] for c in ("input", "output")}
        self.in_vrs = [v.valueReference for v in causal["input"]]
        by_name = {v.name: v.valueReference for v in causal["output"]}
        self.out_vrs = []
        for name in OUTPUT_NAMES:  # the core's order
            self.out_vrs += [by_name[k] for k in by_name if k == name or k.startswith(f"{name}[")]

    def set_parameters(self, params: dict) -> None:
        for name, value in params.items():
            if isinstance(value, list | tuple):
                self.set_parameters({f"{name}[{i}]": x for i, x in enumerate(value, 1)})
                continue
            v = self.vars[name]
            if v.type == "Real":
                self.f.setReal([v.valueReference], [float(value)])
            elif v.type == "Integer":
                self.f.setInteger([v.valueReference], [int(value)])
            elif v.type == "Boolean":
                self.f.setBoolean([v.valueReference], [bool(value)])
            else:
                self.f.setString([v.valueReference], [str(value)])

    def initialize(self, params: dict, u0) -> None:
        self.f.setupExperiment(startTime=0.0)
        self.set_parameters(params)
        self.f.setReal(self.in_vrs, list(map(float, u0)))
        self.f.enterInitializationMode()
        self.f.exitInitializationMode()

    def run(self, table: np.ndarray, h: float, first: int = 0) -> np.ndarray:
        """At step i: inputs = table[i], read the outputs, doStep(t_i, h). One row of outputs per step."""
        out = np.empty((len(table) - first, len(self.out_vrs)))
        for i in range(first, len(table)):
            self.f.setReal(self.in_vrs, table[i].tolist())
            out[i - first] = self.f.getReal(self.out_vrs)
            self.f.doStep(currentCommunicationPoint=i * h, communicationStepSize=h)
        return out

    def warnings(self) -> list[str]:
        return [m for s, m in self.messages if s == FMI_WARNING]

    def free(self) -> None:
        self.f.freeInstance()


def deviation(got: np.ndarray, ref: np.ndarray) -> float:
    return float((np.abs(got - ref) / np.maximum(np.abs(ref), 1.0)).max())


def moving(before, after, at):
    return lambda t: before if t < at else after


CASES = {
    "cartesian3": {
        "defaults, g moved after the latch": ({}, moving((0.4, 0.2, 0.2), (0.3, 0.1, 0.25), 0.3), None),
        "jacobian_transpose, payload, goal_input": (
            {"law": "jacobian_transpose", "nominal_payload_mass": 0.3, "goal_input": True, "K_p": [80.0, 120.0, 90.0]},
            moving((0.35, 0.25, 0.1), (0.2, 0.3, 0.3), 0.6),
            None,
        ),
        "classic, euler, lwr, conventional": (
            {"formulation": "classic", "integrator": "euler", "regression": "lwr", "coupling": False, "n_kernels": 12},
            None,
            None,
        ),
        "inverse_dynamics gains": (
            {"K_d": [150.0, 90.0, 60.0], "D_d": [25.0, 25.0, 30.0], "Lambda_d": [1.0, 2.0, 0.5]},
            None,
            None,
        ),
    },
    "panda": {
        "defaults (jacobian_transpose, hold), goal input before the latch": (
            {},
            moving((0.5, 0.05, 0.5), (0.5, 0.0, 0.45), 0.4),
            None,
        ),
        "inverse_dynamics, payload, null-space damping": (
            {"law": "inverse_dynamics", "nominal_payload_mass": 0.5, "D_null": 2.0, "K_o": 30.0, "D_o": 3.0},
            None,
            None,
        ),
        "dmp, fixed goals (g_o moved before and after the latch)": (
            {"orientation": "dmp", "tau_dmp": 3.0},
            moving((0.5, 0.05, 0.5), (0.45, 0.0, 0.5), 0.5),
            moving(rotation((0, 0, 1), 0.5), rotation((1, 0, 0), 0.3), 0.3),
        ),
        "dmp, goal_input, inverse_dynamics": (
            {"orientation": "dmp", "goal_input": True, "law": "inverse_dynamics", "orientation_error_scale": 0.3},
            moving((0.5, 0.05, 0.5), (0.45, 0.1, 0.55), 0.2),
            moving(rotation((0, 1, 0), 0.4), rotation((1, 1, 0), -0.5), 0.5),
        ),
        "dmp, phase stop off": (
            {"orientation": "dmp", "phase_stop": False, "c_sig": 0.01},
            moving((0.5, 0.05, 0.5), (0.45, 0.0, 0.5), 0.5),
            None,
        ),
        "dmp, conventional, linear clock": (
            {"orientation": "dmp", "coupling": False, "canonical_clock": "linear"},
            None,
            lambda t: (0.9, 0.0, 0.3, 0.0),
        ),
    },
}
STEPS = {"cartesian3": (300, 0.005), "panda": (600, 0.001)}


def compare(unzipped, robot: str, params: dict, goal=None, goal_o=None, rel: float = 1e-10) -> list[str]:
    steps, h = STEPS[robot]
    table, ref, ref_warnings = closed_loop(robot, params, steps, h, goal, goal_o)
    inst = Instance(unzipped[robot])
    try:
        inst.initialize(params, table[0])
        got = inst.run(table, h)
        warnings = inst.warnings()
        errors = [m for s, m in inst.messages if s >= FMI_ERROR]
    finally:
        inst.free()
    assert errors == []
    assert deviation(got, ref) <= rel
    assert warnings == ref_warnings
    return warnings


# ---- the interface and the shipped cross-check -----------------------------------------------------------
@pytest.mark.parametrize("robot", ROBOTS)
def test_validates(fmus, robot):
    assert validate_fmu(str(fmus[robot])) == []


@pytest.mark.parametrize("robot", ROBOTS)
def test_crosscheck_linux64(fmus, robot):
    names, table, ref = driver.run_crosscheck(fmus[robot], "linux64")
    assert table.shape == ref.shape
    assert deviation(table[:, 1:], ref[:, 1:]) <= 1e-9


# ---- the options, against the core ---------------------------------------------------------------------
@pytest.mark.parametrize("robot, case", [(r, c) for r in ROBOTS for c in CASES[r]])
def test_options_equal_core(unzipped, robot, case):
    params, goal, goal_o = CASES[robot][case]
    warnings = compare(unzipped, robot, params, goal, goal_o)
    if case.startswith("defaults, g moved") or case.startswith("dmp, fixed goals"):
        assert warnings, "the goal moved after the latch: a warning"


@pytest.mark.parametrize("orientation", ["hold", "dmp"])
def test_demo_file_with_orientations(unzipped, demo, orientation):
    params = {"demo_file": str(demo), "orientation": orientation, "tau_dmp": 3.0}
    compare(unzipped, "panda", params, goal_o=lambda t: rotation((0, 0, 1), 0.2))


# ---- errors --------------------------------------------------------------------------------------------
def python_message(robot: str, params: dict) -> str:
    """What the Python flavour's skin logs for params (CoreSkin._build_core)."""
    try:
        ControllerCore(robot, params)
    except ValueError as err:
        return f"bad parameter: {err}"
    raise AssertionError(f"the Python core accepts {params}")


BAD = [
    ("cartesian3", {"orientation": "dmp"}),
    ("cartesian3", {"law": "pd"}),
    ("cartesian3", {"K_d": [100.0, -1.0, 100.0]}),
    ("panda", {"Lambda_d": [1.0, 0.0, 1.0]}),
    ("panda", {"orientation": "spin"}),
    ("panda", {"orientation_error_scale": -0.1}),
    ("panda", {"nominal_payload_mass": -1.0}),
    ("panda", {"demo_file": "/no/such/demo.csv", "orientation": "dmp"}),
    ("panda", {"tau_dmp": 0.0}),
    ("panda", {"n_kernels": 1}),
]


@pytest.mark.parametrize("robot, params", BAD, ids=[f"{r}-{next(iter(p))}" for r, p in BAD])
def test_bad_parameter(unzipped, robot, params):
    inst = Instance(unzipped[robot])
    try:
        inst.f.setupExperiment(startTime=0.0)
        inst.set_parameters(params)
        inst.f.enterInitializationMode()
        with pytest.raises(FMICallException) as info:
            inst.f.exitInitializationMode()
        assert info.value.status == FMI_ERROR
        assert (FMI_ERROR, python_message(robot, params)) in inst.messages
    finally:
        inst.free()


# ---- FMU state -------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "robot, params",
    [("cartesian3", {}), ("panda", {"orientation": "dmp", "goal_input": True})],
    ids=["cartesian3", "panda_dmp"],
)
def test_fmu_state_continuation(unzipped, robot, params):
    steps, h = STEPS[robot]
    table, ref, _ = closed_loop(robot, params, steps, h, goal_o=lambda t: rotation((0, 1, 0), 0.3 if t > 0.1 else 0.2))
    split = steps // 3
    inst, other = Instance(unzipped[robot]), Instance(unzipped[robot])
    try:
        inst.initialize(params, table[0])
        start_state = inst.f.getFMUstate()  # before the latch
        head = inst.run(table[:split], h)
        state = inst.f.getFMUstate()
        blob = inst.f.serializeFMUstate(state)
        tail = inst.run(table, h, first=split)
        assert deviation(np.vstack([head, tail]), ref) <= 1e-10
        inst.f.setFMUstate(state)
        assert np.array_equal(inst.run(table, h, first=split), tail)
        inst.f.setFMUstate(start_state)
        assert np.array_equal(inst.run(table[:split], h), head)
        other.initialize({}, table[0])  # the defaults: the state carries the parameters
        restored = other.f.deSerializeFMUstate(blob)
        other.f.setFMUstate(restored)
        assert np.array_equal(other.run(table, h, first=split), tail)
        other.f.freeFMUstate(restored)
        inst.f.freeFMUstate(state)
        inst.f.freeFMUstate(start_state)
    finally:
        inst.free()
        other.free()


# ---- win64 -----------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def both_platforms(tmp_path_factory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("standalone_controller_win64")
    built = build_standalone(
        out, robots=list(ROBOTS), models=MODELS, platforms=("linux64", "win64"), progress=lambda m: None
    )
    return {robot: built[f"CoupledDmpController_{robot}"] for robot in ROBOTS}


@pytest.mark.skipif(not HAS_WINE, reason="wine is not installed")
@pytest.mark.parametrize("robot", ROBOTS)
def test_win64_equals_linux64(both_platforms, robot):
    names, win, ref = driver.run_crosscheck(both_platforms[robot], "win64")
    _, linux, _ = driver.run_crosscheck(both_platforms[robot], "linux64")
    assert deviation(win[:, 1:], linux[:, 1:]) <= 1e-12
    assert deviation(win[:, 1:], ref[:, 1:]) <= 1e-9
