"""The standalone Arm_<robot> FMUs (plant/native/fmu_arm.c over arm.c, end_stops.c, friction.c and the robot's
generated dynamics) against the Python core they reproduce (plant.arm.ArmModel, skin fmu_sources/skins/arm.py).

Each run drives the FMU and ArmModel with the same seeded random inputs tau, F_ext, M_ext, held over steps of
several sizes (some above h_max, so RK4 takes sub-steps); the outputs q, qd, p, v, at_limit, limit_torque at
every communication point must agree to 1e-10 relative to max(1, |value|). No direct feedthrough: the outputs
read before doStep(t, h) are those of the state at t. Parameter sets cover the defaults, payload and friction,
end stops acting from a q0 at or beyond a limit, stops off, and a small h_max. Bad parameters are refused at
exitInitializationMode with the Python flavour's message; a refused step (a non-finite state, too many sub-steps)
answers fmi2Discard and leaves the state as it was; the FMU state (get/set, serialized) continues bit for bit;
the shipped cross-check; win64 under wine equal to linux64.
"""

from __future__ import annotations

import ctypes
import math
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.validation import validate_fmu

from co_sim.export import driver
from co_sim.export.standalone import build_standalone
from plant.arm import MIN_H_MAX, ArmModel, ReadableArmModel
from plant.integrator import MAX_SUBSTEPS

pytestmark = pytest.mark.slow  # builds the standalone FMUs
ROBOTS = ("cartesian3", "panda")
MODELS = [f"Arm_{r}" for r in ROBOTS]
HAS_WINE = any(Path(p).is_file() for p in driver.WINE_CANDIDATES)
FMI_DISCARD, FMI_ERROR = 2, 3
INPUT_NAMES = ("tau", "F_ext", "M_ext")
OUTPUT_NAMES = ("q", "qd", "p", "v", "at_limit", "limit_torque")
STEP_SIZES = (1e-3, 2.5e-3, 4e-4, 3.7e-3, 1e-3)  # cycled; above h_max = 1e-3 the step takes sub-steps


# ---- fixtures -----------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("standalone_arm")
    built = build_standalone(out, robots=list(ROBOTS), models=MODELS, platforms=("linux64",), progress=lambda m: None)
    return {robot: built[f"Arm_{robot}"] for robot in ROBOTS}


@pytest.fixture(scope="module")
def unzipped(fmus, tmp_path_factory):
    out = {}
    for robot, fmu in fmus.items():
        folder = extract(str(fmu), str(tmp_path_factory.mktemp(f"unzipped_{robot}")))
        out[robot] = (folder, read_model_description(folder))
    return out


# ---- inputs and the Python core ------------------------------------------------------------------------
def defaults(robot: str) -> ArmModel:
    return ReadableArmModel(robot)


def skin_params(params: dict) -> dict:
    """The parameters as the Python skin hands them to ArmModel: vectors as float arrays, scalars as floats."""
    return {k: np.array(v, dtype=float) if isinstance(v, list | tuple | np.ndarray) else v for k, v in params.items()}


def random_inputs(robot: str, steps: int, seed: int, scale: float = 2.0) -> np.ndarray:
    """Rows u = [tau, F_ext, M_ext]: gravity compensation at home plus seeded noise, each held 1 to 5 steps."""
    rng = np.random.default_rng(seed)
    g0 = defaults(robot).gravity_torque()
    rows: list[np.ndarray] = []
    while len(rows) < steps:
        u = np.concatenate([g0 + rng.normal(0.0, scale, g0.size), rng.normal(0.0, 5.0, 3), rng.normal(0.0, 0.5, 3)])
        rows += [u] * int(rng.integers(1, 6))
    return np.array(rows[:steps])


def step_sizes(steps: int) -> list[float]:
    return [STEP_SIZES[k % len(STEP_SIZES)] for k in range(steps)]


def drive(arm: ArmModel, table: np.ndarray, hs: list[float], t: float = 0.0) -> np.ndarray:
    """ArmModel's outputs before each step from t and after the last (one row per communication point)."""
    y = np.zeros(3 * arm.n + 7)
    out = np.empty((len(table) + 1, y.size))
    for k, (u, h) in enumerate(zip(table, hs)):
        arm.outputs(t, u, y)
        out[k] = y
        arm.step(t, h, u)
        t += h
    arm.outputs(t, table[-1], y)
    out[-1] = y
    return out


def python_run(robot: str, params: dict, table: np.ndarray, hs: list[float], compiled: bool = False) -> np.ndarray:
    """:func:`drive` of a new ReadableArmModel (its compiled twin ArmModel with ``compiled``)."""
    return drive((ArmModel if compiled else ReadableArmModel)(robot, skin_params(params)), table, hs)


class Instance:
    """One fmpy FMU2Slave of a standalone arm FMU with a logger that keeps (status, message)."""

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
            instanceName=f"a{Instance.count}",
        )
        self.f.instantiate(callbacks=self._callbacks, loggingOn=True)
        self.in_vrs = self._vrs("input", INPUT_NAMES)
        self.out_vrs = self._vrs("output", OUTPUT_NAMES)
        self.t = 0.0

    def _vrs(self, causality: str, names: tuple[str, ...]) -> list[int]:
        """Value references in the core's flat order (each vector's elements in turn)."""
        by_name = {v.name: v.valueReference for v in self.vars.values() if v.causality == causality}
        vrs: list[int] = []
        for name in names:
            vrs += [by_name[k] for k in by_name if k == name or k.startswith(f"{name}[")]
        return vrs

    def set_parameters(self, params: dict) -> None:
        for name, value in params.items():
            if isinstance(value, list | tuple | np.ndarray):
                self.set_parameters({f"{name}[{i}]": x for i, x in enumerate(value, 1)})
                continue
            v = self.vars[name]
            if v.type == "Real":
                self.f.setReal([v.valueReference], [float(value)])
            else:
                self.f.setBoolean([v.valueReference], [bool(value)])

    def initialize(self, params: dict) -> None:
        self.f.setupExperiment(startTime=0.0)
        self.set_parameters(params)
        self.f.enterInitializationMode()
        self.f.exitInitializationMode()
        self.t = 0.0

    def outputs(self) -> np.ndarray:
        return np.array(self.f.getReal(self.out_vrs))

    def step(self, u: np.ndarray, h: float) -> None:
        self.f.setReal(self.in_vrs, u.tolist())
        self.f.doStep(currentCommunicationPoint=self.t, communicationStepSize=h)
        self.t += h

    def run(self, table: np.ndarray, hs: list[float]) -> np.ndarray:
        """Outputs before each step and after the last, as :func:`python_run`."""
        out = np.empty((len(table) + 1, len(self.out_vrs)))
        for k, (u, h) in enumerate(zip(table, hs)):
            out[k] = self.outputs()
            self.step(u, h)
        out[-1] = self.outputs()
        return out

    def errors(self) -> list[str]:
        return [m for s, m in self.messages if s >= FMI_ERROR]

    def free(self) -> None:
        self.f.freeInstance()


def deviation(got: np.ndarray, ref: np.ndarray) -> float:
    return float((np.abs(got - ref) / np.maximum(np.abs(ref), 1.0)).max())


def fmu_run(unzipped, robot: str, params: dict, table: np.ndarray, hs: list[float]) -> np.ndarray:
    inst = Instance(unzipped[robot])
    try:
        inst.initialize(params)
        got = inst.run(table, hs)
        assert inst.errors() == []
    finally:
        inst.free()
    return got


# ---- the parameter sets ----------------------------------------------------------------------------------
def near_limit_params(robot: str) -> dict:
    """End stops acting: q0 at q_max on one joint and at q_min on another, moving outwards (a start
    beyond a limit is refused); own gains."""
    arm = defaults(robot)
    n = arm.n
    q_min, q_max, q0 = arm.q_min.copy(), arm.q_max.copy(), arm.q0.copy()
    if robot == "cartesian3":
        q_min[:], q_max[:] = -0.3, 0.3
        q0[:] = (0.3, -0.3, 0.1)
    else:
        q0[3] = q_max[3]  # elbow at its upper limit, moving up (qd0 below)
        q0[5] = q_min[5]  # wrist at its lower limit
    qd0 = np.zeros(n)
    qd0[[0, 1, 2]] = (0.4, -0.3, 0.2)
    qd0[3 if robot == "panda" else 0] = 0.5
    return {
        "q0": q0,
        "qd0": qd0,
        "q_min": q_min,
        "q_max": q_max,
        "limit_stiffness": 0.3 * arm.limit_stiffness,
        "limit_damping": 2.0 * arm.limit_damping,
        "h_max": 2.5e-4,
    }


def case_params(robot: str, case: str) -> dict:
    n = defaults(robot).n
    ramp = np.linspace(0.5, 1.5, n)
    if case == "defaults":
        return {}
    if case == "payload, friction, qd0":
        return {
            "payload_mass": 0.8,
            "viscous_friction": 0.4 * ramp,
            "coulomb_friction": 0.6 * ramp[::-1],
            "coulomb_velocity": 0.05 * ramp,
            "qd0": 0.3 * np.sin(np.arange(1, n + 1)),
        }
    if case == "end stops, small h_max":
        return near_limit_params(robot)
    if case == "end stops off, friction":
        return {**near_limit_params(robot), "joint_limits": False, "coulomb_friction": [0.5] * n}
    if case == "one stop without stiffness":
        params = near_limit_params(robot)
        params["limit_stiffness"] = params["limit_stiffness"].copy()
        params["limit_stiffness"][0] = 0.0
        return {**params, "viscous_friction": [0.2] * n}
    raise KeyError(case)


CASES = (
    "defaults",
    "payload, friction, qd0",
    "end stops, small h_max",
    "end stops off, friction",
    "one stop without stiffness",
)
STEPS = 200


def at_limit_column(robot: str) -> int:
    return 2 * defaults(robot).n + 6


# ---- the interface and the shipped cross-check -----------------------------------------------------------
@pytest.mark.parametrize("robot", ROBOTS)
def test_validates(fmus, robot):
    assert validate_fmu(str(fmus[robot])) == []


@pytest.mark.parametrize("robot", ROBOTS)
def test_crosscheck_linux64(fmus, robot):
    names, table, ref = driver.run_crosscheck(fmus[robot], "linux64")
    assert table.shape == ref.shape
    assert deviation(table[:, 1:], ref[:, 1:]) <= 1e-9


# ---- the parameter sets, against the core ------------------------------------------------------------
@pytest.mark.parametrize("robot, case", [(r, c) for r in ROBOTS for c in CASES])
def test_outputs_equal_core(unzipped, robot, case):
    params = case_params(robot, case)
    table, hs = random_inputs(robot, STEPS, seed=len(case) + len(robot)), step_sizes(STEPS)
    ref = python_run(robot, params, table, hs)
    got = fmu_run(unzipped, robot, params, table, hs)
    assert deviation(got, ref) <= 1e-10
    n = defaults(robot).n
    if case.startswith("end stops") or case.startswith("one stop"):
        assert ref[:, at_limit_column(robot)].any(), "a joint starts at or beyond a limit"
        stops = ref[:, 2 * n + 7 :]
        assert stops.any() == (case != "end stops off, friction"), "the stops act only when on"


@pytest.mark.parametrize("robot", ROBOTS)
def test_compiled_core_too(unzipped, robot):
    """The Python flavour's own core (ArmModel's default compiled path), friction and a wrench on."""
    params = case_params(robot, "payload, friction, qd0")
    table, hs = random_inputs(robot, STEPS, seed=7), step_sizes(STEPS)
    ref = python_run(robot, params, table, hs, compiled=True)
    assert deviation(fmu_run(unzipped, robot, params, table, hs), ref) <= 1e-10


# ---- bad parameters ---------------------------------------------------------------------------------------
def python_message(robot: str, params: dict) -> str:
    """What the Python flavour's skin logs for params (CoreSkin._build_core)."""
    try:
        ArmModel(robot, skin_params(params))
    except ValueError as err:
        return f"bad parameter: {err}"
    raise AssertionError(f"the Python core accepts {params}")


def with_element(robot: str, name: str, index: int, value: float) -> dict:
    """{name: the default vector with element index (0-based) set to value}."""
    vector = np.array(getattr(defaults(robot), name), dtype=float)
    vector[index] = value
    return {name: vector}


def bad_params(robot: str, which: str) -> dict:
    arm = defaults(robot)
    if which == "q_min == q_max":
        return {"q_min": arm.q_min, **with_element(robot, "q_max", 1, arm.q_min[1])}
    if which == "q_min > q_max":
        return {"q_max": arm.q_max, **with_element(robot, "q_min", arm.n - 1, arm.q_max[-1] + 0.25)}
    if which == "h_max too small":
        return {"h_max": 0.5 * MIN_H_MAX}
    if which == "h_max zero":
        return {"h_max": 0.0}
    if which == "h_max infinite":
        return {"h_max": math.inf}
    if which == "payload_mass nan":
        return {"payload_mass": math.nan}
    if which == "payload_mass negative":
        return {"payload_mass": -0.5}
    if which == "q0 infinite":
        return with_element(robot, "q0", 1, -math.inf)
    if which == "q0 beyond q_max":  # the end stops are on by default
        return with_element(robot, "q0", arm.n - 1, arm.q_max[-1] + 0.5)
    if which == "q0 below q_min":
        return with_element(robot, "q0", 0, arm.q_min[0] - 1e-9)
    if which == "qd0 nan":
        return with_element(robot, "qd0", 0, math.nan)
    if which == "viscous_friction negative":
        return with_element(robot, "viscous_friction", 2, -0.1)
    if which == "coulomb_velocity zero":
        return with_element(robot, "coulomb_velocity", 1, 0.0)
    if which == "limit_stiffness negative":
        return with_element(robot, "limit_stiffness", 0, -1.0)
    if which == "limit_damping nan":
        return with_element(robot, "limit_damping", 2, math.nan)
    raise KeyError(which)


BAD = (
    "q_min == q_max",
    "q_min > q_max",
    "h_max too small",
    "h_max zero",
    "h_max infinite",
    "payload_mass nan",
    "payload_mass negative",
    "q0 infinite",
    "q0 beyond q_max",
    "q0 below q_min",
    "qd0 nan",
    "viscous_friction negative",
    "coulomb_velocity zero",
    "limit_stiffness negative",
    "limit_damping nan",
)


@pytest.mark.parametrize("robot, which", [(r, b) for r in ROBOTS for b in BAD])
def test_bad_parameter(unzipped, robot, which):
    params = bad_params(robot, which)
    expected = python_message(robot, params)
    inst = Instance(unzipped[robot])
    try:
        inst.f.setupExperiment(startTime=0.0)
        inst.set_parameters(params)
        inst.f.enterInitializationMode()
        with pytest.raises(FMICallException) as info:
            inst.f.exitInitializationMode()
        assert info.value.status == FMI_ERROR
        assert (FMI_ERROR, expected) in inst.messages
    finally:
        inst.free()


# ---- refused steps ----------------------------------------------------------------------------------------
def refused_step(robot: str, which: str) -> tuple[dict, np.ndarray, float]:
    """(parameters, inputs u, step size h) of a step ArmModel refuses."""
    n = defaults(robot).n
    if which == "non-finite state":
        return {}, np.concatenate([np.full(n, 1e300), np.zeros(6)]), 1e-3
    if which == "too many sub-steps":
        h_max = 2 * MIN_H_MAX
        return {"h_max": h_max}, np.zeros(n + 6), 1.5 * MAX_SUBSTEPS * h_max
    raise KeyError(which)


@pytest.mark.parametrize("robot, which", [(r, w) for r in ROBOTS for w in ("non-finite state", "too many sub-steps")])
def test_refused_step_keeps_the_state(unzipped, robot, which):
    params, bad_u, bad_h = refused_step(robot, which)
    table = random_inputs(robot, 30, seed=11)
    hs = [1e-5 if which == "too many sub-steps" else 1e-3] * len(table)
    split = 10
    arm = ReadableArmModel(robot, skin_params(params))
    drive(arm, table[:split], hs[:split])
    t = 0.0
    for h in hs[:split]:  # the FMU's time, added up as the host does
        t += h
    y = np.zeros(3 * arm.n + 7)
    arm.outputs(t, bad_u, y)
    with pytest.raises(ValueError) as refusal, np.errstate(over="ignore", invalid="ignore"):
        arm.step(t, bad_h, bad_u)
    expected = f"doStep at t = {t} refused: {refusal.value}"
    ref_tail = drive(arm, table[split:], hs[split:], t)

    inst = Instance(unzipped[robot])
    try:
        inst.initialize(params)
        inst.run(table[:split], hs[:split])
        saved = inst.f.getFMUstate()
        inst.f.setReal(inst.in_vrs, bad_u.tolist())
        with pytest.raises(FMICallException) as info:
            inst.f.doStep(currentCommunicationPoint=inst.t, communicationStepSize=bad_h)
        assert info.value.status == FMI_DISCARD
        assert (FMI_ERROR, expected) in inst.messages
        assert deviation(inst.outputs(), y) <= 1e-10  # readable in stepFailed: the state before the refused step
        with pytest.raises(FMICallException) as again:  # stepFailed (FMI 2.0 sec. 4.2.4): no further step
            inst.f.doStep(currentCommunicationPoint=inst.t, communicationStepSize=hs[split])
        assert again.value.status == FMI_ERROR
        inst.f.setFMUstate(saved)  # the recovery: the state from before, then on as if nothing happened
        tail = inst.run(table[split:], hs[split:])
    finally:
        inst.free()
    assert deviation(tail, ref_tail) <= 1e-10


# ---- FMU state -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("robot", ROBOTS)
def test_fmu_state_continuation(unzipped, robot):
    coulomb = [0.3] * defaults(robot).n
    params = {**case_params(robot, "end stops, small h_max"), "payload_mass": 0.4, "coulomb_friction": coulomb}
    table, hs = random_inputs(robot, 120, seed=5), step_sizes(120)
    ref = python_run(robot, params, table, hs)
    split = 40
    inst, other = Instance(unzipped[robot]), Instance(unzipped[robot])
    try:
        inst.initialize(params)
        start_state = inst.f.getFMUstate()
        head = inst.run(table[:split], hs[:split])[:-1]
        t_split = inst.t
        state = inst.f.getFMUstate()
        blob = inst.f.serializeFMUstate(state)
        tail = inst.run(table[split:], hs[split:])
        assert deviation(np.vstack([head, tail]), ref) <= 1e-10
        inst.f.setFMUstate(state)
        inst.t = t_split
        assert np.array_equal(inst.run(table[split:], hs[split:]), tail)
        inst.f.setFMUstate(start_state)
        inst.t = 0.0
        assert np.array_equal(inst.run(table[:split], hs[:split])[:-1], head)
        other.initialize({})  # the defaults: the state carries the parameters
        restored = other.f.deSerializeFMUstate(blob)
        other.f.setFMUstate(restored)
        other.t = t_split
        assert np.array_equal(other.run(table[split:], hs[split:]), tail)
        other.f.freeFMUstate(restored)
        inst.f.freeFMUstate(state)
        inst.f.freeFMUstate(start_state)
    finally:
        inst.free()
        other.free()


# ---- win64 -----------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def both_platforms(tmp_path_factory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("standalone_arm_win64")
    built = build_standalone(
        out, robots=list(ROBOTS), models=MODELS, platforms=("linux64", "win64"), progress=lambda m: None
    )
    return {robot: built[f"Arm_{robot}"] for robot in ROBOTS}


@pytest.mark.skipif(not HAS_WINE, reason="wine is not installed")
@pytest.mark.parametrize("robot", ROBOTS)
def test_win64_equals_linux64(both_platforms, robot):
    names, win, ref = driver.run_crosscheck(both_platforms[robot], "win64")
    _, linux, _ = driver.run_crosscheck(both_platforms[robot], "linux64")
    assert (np.abs(win[:, 1:] - linux[:, 1:]) / np.maximum(np.abs(linux[:, 1:]), 1.0)).max() <= 1e-12
    assert deviation(win[:, 1:], ref[:, 1:]) <= 1e-9
