"""FMI cross-check files for the project's FMUs, and their run in fmpy, Ecos and libcosim.

Next to an FMU, the FMI cross-check convention (modelica/fmi-cross-check, the Reference FMUs) keeps

* ``<model>_in.csv``: ``time`` and one column per input, by FMI name (``tau[1]``);
* ``<model>_ref.csv``: ``time`` and one column per output, the reference results;
* ``<model>_ref.opt``: ``StartTime``, ``StopTime``, ``StepSize`` and ``RelTol``, one ``Key, value`` a line.

:func:`write_crosscheck` writes them for one of the FMUs of :func:`co_sim.export.targets.targets`, with
the FMU's default parameters (the declarations' start values) and smooth inputs that exercise it
(:func:`pv_signal`, :func:`p_signal`, :func:`q_signal`, :func:`arm_signal`; GoalStep has no inputs,
:func:`no_signal`); 1 s, 1 ms steps. The reference comes from the core library stepped in this
process, not from the FMU: that is what makes the files a check of the FMU. (With its defaults
every term of Disturbance is off: its reference is F = 0, whatever the inputs. GoalStep's defaults
step g at t = 0.5 s, on the grid: a host whose t_k lands just short of it must still switch there.)

Inputs are sampled and held: the value of row t_i is applied over [t_i, t_i + h]; the row at
StopTime is never applied. Outputs are sampled as fmpy, Ecos and libcosim sample them: row t_0
after initialization with the inputs of t_0, row t_i+1 right after the step over [t_i, t_i + h],
before the next inputs are set (so an output with direct feedthrough is the one for the inputs of
t_i). The core does the same: ``outputs(t_0, u_0)``, then ``step(t_i, h, u_i)`` and
``outputs(t_i+1, u_i)``. Values are written with ``repr`` (they read back as the same doubles).

:func:`run_crosscheck` runs an FMU with the ``_in.csv`` in one host, in its own subprocess (a
crash cannot take the caller down; a run whose process does not exit 0 fails):

* ``fmpy``: ``fmpy.simulate_fmu`` with ``output_interval = StepSize``. fmpy interpolates continuous
  inputs linearly; it gets the inputs as a step table (every t_i twice, first with the value
  held since t_i-1, then with the new one) and sets the value after the event at t_i;
* ``ecos``: ecospy's ``EcosSimulation``: ``set_real`` of every input, then ``step(1)``;
* ``libcosim``: libcosimpy's execution with the FMU as local slave, the inputs set by an override
  manipulator before every step (initial values for t_0), a time-series observer on the outputs.

The host subprocess never imports the project's models: the FMU runs the sources bundled in it.

Comparison. Every host returns doubles (none is read back from a printed CSV). A sample passes
when |out - ref| <= RelTol * max(|ref|, 1), the 1 being FMI's default nominal value (no variable
declares another), with ``RelTol = 1e-9``. Ecos passes doStep exactly StepSize; fmpy and libcosim
pass t_i+1 - t_i (t_i = i * StepSize in doubles), 1 ms give or take an ulp, which the arm's solver
takes as one sub-step like 1 ms (``plant.integrator.H_MAX_SLACK``): every FMU agrees with the
library to ~1e-13 in every host. An input held one step too long, or outputs read before the step
instead of after it, is off by 2e-3 or more: far above RelTol.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path
from xml.etree import ElementTree

import numpy as np

START_TIME = 0.0
STOP_TIME = 1.0
STEP_SIZE = 1e-3
REL_TOL = 1e-9
NOMINAL = 1.0  # FMI's default nominal value: the floor of the scale of a deviation
HOSTS = ("fmpy", "ecos", "libcosim")

Signal = Callable[[float], np.ndarray]


# -- input signals (also used by tests/fmus/test_fmus.py) --------------------------------------------------
def pv_signal(t: float) -> np.ndarray:
    """End-effector p, v of a robot moving smoothly (the Disturbance's inputs)."""
    return np.array([0.1 * np.sin(3 * t), -0.2 + 0.05 * t, 0.3 * t * t, 0.3 * np.cos(3 * t), 0.05, 0.6 * t])


def p_signal(t: float) -> np.ndarray:
    """A robot that lags and is pushed: |p - y| crosses c_sig = 0.13 m around t = 0.3 s."""
    return np.array([0.05 * np.sin(5 * t), -0.2 + 0.4 * t, -0.2 + 0.1 * t])


def no_signal(t: float) -> np.ndarray:
    """No inputs (GoalStep: its goal steps at t_switch = 0.5 s, a point of the 1 ms grid)."""
    return np.zeros(0)


def q_signal(robot_name):
    """The robot's model and q, qd = q_home + 0.05 sin(2 t + j), 0.1 cos(2 t + j) (the controller's inputs)."""
    from plant.robots import load_robot

    model = load_robot(robot_name)
    q0 = model.q_home
    n = model.nq

    def signal(t):
        return np.r_[q0 + 0.05 * np.sin(2 * t + np.arange(n)), 0.1 * np.cos(2 * t + np.arange(n))]

    return model, signal


def arm_signal(robot_name) -> Signal:
    """The arm's cross-check inputs: F_ext = (2 sin t, 0, -1) N and M_ext = (0, 0, 0.2 cos t) N.m on the
    end effector, and the torques that make the rigid body follow q_d(t) = q_home + 0.1 (1 - cos w_j t),
    w_j = 2 + 0.5 j (from rest at home, the arm's start) against them:
    tau = RNEA(q_d, qd_d, qdd_d) - J_v(q_d)^T F_ext - J_w(q_d)^T M_ext (the frame's Jacobian, world axes).
    Open loop, the arm stays near q_d (off its end stops): an arm left to fall under a held
    torque hits its stops again and again, where an ulp of q becomes thousands of ulps of the stop torque,
    and no second implementation could reproduce the run to 1e-9."""
    import pinocchio as pin

    from plant.robots import load_robot

    model = load_robot(robot_name)
    data = model.model.createData()
    n, fid = model.nq, model.end_effector_id
    w = 2.0 + 0.5 * np.arange(n)
    world = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    def signal(t):
        q = model.q_home + 0.1 * (1.0 - np.cos(w * t))
        qd, qdd = 0.1 * w * np.sin(w * t), 0.1 * w**2 * np.cos(w * t)
        wrench = np.array([2.0 * np.sin(t), 0.0, -1.0, 0.0, 0.0, 0.2 * np.cos(t)])
        jacobian = pin.computeFrameJacobian(model.model, data, q, fid, world)
        tau = pin.rnea(model.model, data, q, qd, qdd) - jacobian.T @ wrench
        return np.r_[tau, wrench]

    return signal


def open_loop_arm_signal(robot_name) -> Signal:
    """tau = g(q_home) + 0.5 sin(2 t + j) (the gravity torque at home plus a sine), F_ext = (2 sin t, 0, -1),
    M_ext = (0, 0, 0.2 cos t): the arm falls, into its end stops (tests/fmus/test_joint_limits.py)."""
    import pinocchio as pin

    from plant.robots import load_robot

    model = load_robot(robot_name)
    g0 = pin.computeGeneralizedGravity(model.model, model.model.createData(), model.q_home)
    n = model.nq

    def signal(t):
        return np.r_[g0 + 0.5 * np.sin(2 * t + np.arange(n)), [2.0 * np.sin(t), 0.0, -1.0, 0.0, 0.0, 0.2 * np.cos(t)]]

    return signal


# -- the reference, from the core library ------------------------------------------------------------
def default_parameters(declarations) -> dict:
    """{base name: start value} of the declared parameters, as the FMU hands them to its core."""
    params = {}
    for d in declarations:
        if d.causality != "parameter":
            continue
        if d.kind == "Real":
            params[d.name] = np.array(d.element_starts(), dtype=float) if d.size else float(d.start)
        else:
            params[d.name] = d.start
    return params


def _names(declarations, causality: str) -> list[str]:
    return [name for d in declarations if d.causality == causality for name in d.element_names()]


def _case(model_name: str, target=None):
    """The core of FMU ``model_name`` (of a catalogue robot, or the build target ``target``) with default
    parameters, its input and output names, its signal."""
    from co_sim.export.targets import targets
    from fmu_sources.cores.controller import ControllerCore
    from fmu_sources.cores.coupled_dmp import ReferenceGenerator
    from fmu_sources.cores.disturbance import DisturbanceSource
    from fmu_sources.cores.goal_step import GoalStep
    from fmu_sources.interface import catalogue
    from plant.arm import ArmModel
    from plant.robots import load_robot

    by_name = {target.model_name: target for target in targets(catalogue.robot_names())}
    if target is None and model_name not in by_name:
        raise ValueError(f"no FMU {model_name!r}; known: {', '.join(by_name)}")
    target = target or by_name[model_name]
    robot_ref = target.robot_entry or target.robot
    if target.base_class == "DisturbanceSkin":
        cls, robot, signal = DisturbanceSource, None, pv_signal
    elif target.base_class == "CoupledDmpSkin":
        cls, robot, signal = ReferenceGenerator, None, p_signal
    elif target.base_class == "GoalStepSkin":
        cls, robot, signal = GoalStep, None, no_signal
    elif target.base_class == "ControllerSkin":
        cls, robot, signal = ControllerCore, load_robot(robot_ref), q_signal(robot_ref)[1]
    elif target.base_class == "ArmSkin":
        cls, robot, signal = ArmModel, load_robot(robot_ref), arm_signal(robot_ref)
    else:
        raise ValueError(f"no cross-check for {model_name} ({target.base_class})")
    declarations = cls.declarations() if robot is None else cls.declarations(robot)
    params = default_parameters(declarations)
    core = cls(params) if robot is None else cls(robot, params)
    inputs = _names(declarations, "input")
    starts = [s for d in declarations if d.causality == "input" for s in d.element_starts()]
    moving = len(signal(0.0))
    if moving < len(inputs):  # the inputs after the signal's (the goal g) hold their start values
        held, smooth = np.array(starts[moving:], dtype=float), signal

        def signal(t):
            return np.r_[smooth(t), held]

    return core, inputs, _names(declarations, "output"), signal


def reference_run(core, signal: Signal, n_out: int, steps: int, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Inputs u_i = signal(t_i), i = 0..steps, and the core's outputs sampled as the hosts sample them."""
    times = np.arange(steps + 1) * h
    inputs = np.array([signal(t) for t in times])
    outputs = np.zeros((steps + 1, n_out))
    u = inputs[0].copy()  # one array, rewritten in place, as the FMU holds its inputs
    core.outputs(times[0], u, outputs[0])
    for i in range(steps):
        u[:] = inputs[i]
        core.step(times[i], h, u)
        core.outputs(times[i + 1], u, outputs[i + 1])
    return np.column_stack([times, inputs]), np.column_stack([times, outputs])


def write_table(path: Path, names: list[str], table: np.ndarray) -> None:
    """A CSV with header ``names``; every value as ``repr`` (reads back as the same double)."""
    lines = [",".join(names)]
    lines += [",".join(map(repr, row)) for row in table.tolist()]
    path.write_text("\n".join(lines) + "\n")


def read_table(path: Path) -> tuple[list[str], np.ndarray]:
    """Header names and the values (one row per line) of a cross-check CSV."""
    with path.open() as f:
        names = [name.strip() for name in f.readline().split(",")]
    return names, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def read_options(path: Path) -> dict[str, float]:
    """The ``Key, value`` lines of a ``_ref.opt`` file."""
    options = {}
    for line in path.read_text().splitlines():
        if line.strip():
            key, value = line.split(",", 1)
            options[key.strip()] = float(value)
    return options


def crosscheck_files(model_name: str, folder: Path) -> dict[str, Path]:
    """{"in", "ref", "opt"}: the cross-check files of ``model_name`` in ``folder``."""
    folder = Path(folder)
    return {
        "in": folder / f"{model_name}_in.csv",
        "ref": folder / f"{model_name}_ref.csv",
        "opt": folder / f"{model_name}_ref.opt",
    }


def write_crosscheck(model_name: str, folder: Path, target=None) -> dict[str, Path]:
    """Write ``<model>_in.csv``, ``<model>_ref.csv`` and ``<model>_ref.opt`` into ``folder``
    (for the build target ``target`` when given, else the catalogue FMU ``model_name``).

    The reference is the core library's, stepped in this process (see the module docstring).
    Returns {"in", "ref", "opt"}: the paths written.
    """
    core, inputs, outputs, signal = _case(model_name, target)
    steps = int(round((STOP_TIME - START_TIME) / STEP_SIZE))
    u, y = reference_run(core, signal, len(outputs), steps, STEP_SIZE)
    files = crosscheck_files(model_name, folder)
    files["in"].parent.mkdir(parents=True, exist_ok=True)
    write_table(files["in"], ["time", *inputs], u)
    write_table(files["ref"], ["time", *outputs], y)
    options = {"StartTime": START_TIME, "StopTime": STOP_TIME, "StepSize": STEP_SIZE, "RelTol": REL_TOL}
    files["opt"].write_text("".join(f"{key}, {value!r}\n" for key, value in options.items()))
    return files


# -- comparison --------------------------------------------------------------------------------------
def compare(names: list[str], out: np.ndarray, ref: np.ndarray, rel_tol: float) -> dict[str, dict]:
    """Per output column: max |out - ref|, max |out - ref| / max(|ref|, 1) and pass (<= rel_tol).

    ``out`` and ``ref`` have a time column first (not compared here), then one column per name.
    """
    deviation = np.abs(out[:, 1:] - ref[:, 1:])
    deviation[~np.isfinite(deviation)] = np.inf
    scaled = deviation / np.maximum(np.abs(ref[:, 1:]), NOMINAL)
    result = {}
    for j, name in enumerate(names):
        worst = float(scaled[:, j].max())
        result[name] = {"max_deviation": float(deviation[:, j].max()), "scaled": worst, "passed": worst <= rel_tol}
    return result


def model_name_of(fmu: Path) -> str:
    """The modelName in the FMU's modelDescription.xml."""
    with zipfile.ZipFile(fmu) as z:
        return ElementTree.fromstring(z.read("modelDescription.xml")).get("modelName")


def run_crosscheck(fmu: Path, folder: Path, host: str, timeout: float = 600.0) -> dict:
    """Run ``fmu`` with its cross-check inputs in ``host`` (a subprocess) and compare with the reference.

    Returns {"model", "host", "passed", "rel_tol", "error", "outputs": {name: {"max_deviation",
    "scaled", "passed"}}}: a host process that fails, or results on another time grid, fail with
    ``error`` saying why.
    """
    if host not in HOSTS:
        raise ValueError(f"unknown host {host!r}; known: {', '.join(HOSTS)}")
    fmu = Path(fmu).resolve()
    model = model_name_of(fmu)
    files = crosscheck_files(model, folder)
    rel_tol = read_options(files["opt"])["RelTol"]
    names, ref = read_table(files["ref"])
    report = {"model": model, "host": host, "passed": False, "rel_tol": rel_tol, "error": "", "outputs": {}}
    with tempfile.TemporaryDirectory(prefix=f"dmpcosim_crosscheck_{host}_") as tmp:
        out_csv = Path(tmp) / "out.csv"
        command = [
            sys.executable,
            "-m",
            "co_sim.export.crosscheck",
            host,
            str(fmu),
            str(Path(folder).resolve()),
            str(out_csv),
        ]
        env = os.environ | {"TMPDIR": tmp}  # the host unpacks the FMU here: removed even after a crash
        try:
            done = subprocess.run(command, cwd=tmp, env=env, capture_output=True, text=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            report["error"] = f"{host} did not finish within {timeout} s"
            return report
        if done.returncode != 0 or not out_csv.is_file():
            report["error"] = f"{host} exited with code {done.returncode}: {(done.stderr or done.stdout)[-2000:]}"
            return report
        out_names, out = read_table(out_csv)
    if out_names != names or out.shape != ref.shape:
        report["error"] = f"{host} returned {out.shape} values of {out_names[1:]}, expected {ref.shape} of {names[1:]}"
        return report
    time_deviation = float(np.abs(out[:, 0] - ref[:, 0]).max())
    report["outputs"] = compare(names[1:], out, ref, rel_tol)
    if time_deviation > rel_tol * max(STOP_TIME, NOMINAL):
        report["error"] = f"{host} sampled at other times (max deviation {time_deviation} s)"
        return report
    report["passed"] = all(column["passed"] for column in report["outputs"].values())
    return report


# -- the hosts, in the subprocess ---------------------------------------------------------------------
def _fmpy_columns(fmu: Path, names: list[str]) -> list[tuple[str, int | None, int]]:
    """Each of ``names`` (FMI 2.0's element names, as the cross-check files have them) as fmpy names it:
    (variable, element index, array size), the index None and the size 0 for a scalar. An FMI 3.0 FMU's
    ``p[2]`` is element 1 of its array ``p`` of 3."""
    from fmpy import read_model_description

    from co_sim.export.fmi_variables import scalar_variables

    md = read_model_description(str(fmu))
    if not str(md.fmiVersion).startswith("3"):
        return [(name, None, 0) for name in names]
    variables = scalar_variables(md)
    out = []
    for n in names:
        v = variables[n]
        array = bool(v.variable.dimensions)
        out.append((v.variable.name, v.element if array else None, v.size if array else 0))
    return out


def _simulate_fmpy(fmu: Path, model: str, inputs: list[str], u: np.ndarray, outputs: list[str], opt: dict):
    """fmpy.simulate_fmu, the inputs as a step table: (t_i, u_i-1) then (t_i, u_i); an FMI 3.0 FMU's arrays
    as fmpy takes and gives them (a field of the array's shape)."""
    import fmpy

    times = np.repeat(u[:, 0], 2)[1:]  # t_0, t_1, t_1, t_2, t_2, ..., t_N, t_N
    values = np.repeat(u[:, 1:], 2, axis=0)[:-1]  # u_0, u_0, u_1, u_1, ..., u_N-1, u_N
    in_columns = _fmpy_columns(fmu, inputs)
    sizes = {variable: size for variable, _, size in in_columns}
    if len(set(sizes.values())) > 1:  # fmpy's Input stacks every Float64 input into one table: one size only
        return _simulate_fmpy_slave(fmu, inputs, u, outputs, opt)
    fields = [(v, np.float64, (n,)) if n else (v, np.float64) for v, n in sizes.items()]
    signals = np.zeros(len(times), dtype=[("time", np.float64)] + fields)
    signals["time"] = times
    for j, (variable, element, _) in enumerate(in_columns):
        if element is None:
            signals[variable] = values[:, j]
        else:
            signals[variable][:, element] = values[:, j]
    out_columns = _fmpy_columns(fmu, outputs)
    result = fmpy.simulate_fmu(
        str(fmu),
        start_time=opt["StartTime"],
        stop_time=opt["StopTime"],
        relative_tolerance=opt["RelTol"],
        output_interval=opt["StepSize"],
        fmi_type="CoSimulation",
        input=signals,
        output=list(dict.fromkeys(variable for variable, _, _ in out_columns)),
    )
    columns = [result[v] if e is None else result[v][:, e] for v, e, _ in out_columns]
    return np.column_stack([result["time"]] + columns)


def _simulate_fmpy_slave(fmu: Path, inputs: list[str], u: np.ndarray, outputs: list[str], opt: dict) -> np.ndarray:
    """fmpy's FMU3Slave driven as simulate_fmu drives a Co-Simulation FMU (for FMI 3.0 array inputs of
    different sizes, which fmpy 0.3's simulate_fmu cannot take): u_0 set in Initialization Mode, then the
    inputs u_i set, doStep(t_i, h), the outputs read at t_i+1."""
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Slave

    from co_sim.export.fmi_variables import scalar_variables

    md = read_model_description(str(fmu))
    variables = scalar_variables(md)
    in_arrays = list(dict.fromkeys(variables[n].valueReference for n in inputs))
    out_arrays = list(dict.fromkeys(variables[n].valueReference for n in outputs))
    sizes = {v.valueReference: v.size for v in variables.values()}
    offsets = dict(zip(out_arrays, np.cumsum([0] + [sizes[vr] for vr in out_arrays[:-1]])))
    columns = [int(offsets[variables[n].valueReference]) + variables[n].element for n in outputs]
    slave = FMU3Slave(guid=md.guid, unzipDirectory=extract(str(fmu)), modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="crosscheck")  # fmt: skip
    slave.instantiate()
    t, h = opt["StartTime"], opt["StepSize"]
    slave.enterInitializationMode(startTime=t)
    slave.setFloat64(in_arrays, list(u[0, 1:]))
    slave.exitInitializationMode()
    n_out = sum(sizes[vr] for vr in out_arrays)
    rows = [[t, *np.asarray(slave.getFloat64(out_arrays, n_out))[columns]]]
    for i in range(len(u) - 1):
        slave.setFloat64(in_arrays, list(u[i, 1:]))
        slave.doStep(t + i * h, h)
        rows.append([t + (i + 1) * h, *np.asarray(slave.getFloat64(out_arrays, n_out))[columns]])
    slave.terminate()
    slave.freeInstance()
    return np.array(rows)


def _simulate_ecos(fmu: Path, model: str, inputs: list[str], u: np.ndarray, outputs: list[str], opt: dict):
    """ecospy: every input set, then one step; the outputs read after each step."""
    from ecospy import EcosLib, EcosSimulation, EcosSimulationStructure

    EcosLib.set_log_level("warn")
    structure = EcosSimulationStructure()
    structure.add_model(model, str(fmu))
    sim = EcosSimulation(structure=structure, step_size=opt["StepSize"])
    set_ids = [f"{model}::{name}" for name in inputs]
    get_ids = [f"{model}::{name}" for name in outputs]

    def apply(row: np.ndarray) -> None:
        for identifier, value in zip(set_ids, row.tolist()):
            sim.set_real(identifier, value)

    def read() -> list[float]:
        return [sim.get_time()] + [sim.get_real(identifier) for identifier in get_ids]

    apply(u[0, 1:])
    if not sim.init(opt["StartTime"]):
        raise RuntimeError(f"Ecos could not initialise {model}: {EcosLib.get_last_error()}")
    rows = [read()]
    for i in range(len(u) - 1):
        apply(u[i, 1:])
        sim.step(1)
        rows.append(read())
    sim.terminate()
    sim.free()
    return np.array(rows)


def _simulate_libcosim(fmu: Path, model: str, inputs: list[str], u: np.ndarray, outputs: list[str], opt: dict):
    """libcosim: the FMU as local slave, inputs by an override manipulator, outputs by a time series."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    if opt["StartTime"] != 0.0:
        raise ValueError("the libcosim run starts at time 0")
    steps = len(u) - 1
    execution = CosimExecution.from_step_size(int(round(opt["StepSize"] * 1e9)))
    slave = CosimLocalSlave(fmu_path=str(fmu), instance_name=model)
    index = execution.add_local_slave(slave)
    refs = {var.name.decode(): var.reference for var in execution.slave_variables(index)}
    in_refs = [refs[name] for name in inputs]
    out_refs = [refs[name] for name in outputs]
    manipulator = CosimManipulator.create_override()
    observer = CosimObserver.create_time_series(buffer_size=steps + 16)
    if not (execution.add_manipulator(manipulator) and execution.add_observer(observer)):
        raise RuntimeError("libcosim refused the manipulator or the observer")
    for ref in out_refs:
        observer.start_time_series(index, ref, CosimVariableType.REAL)
    for ref, value in zip(in_refs, u[0, 1:].tolist()):  # applied at initialization: the outputs at t_0
        execution.real_initial_value(index, ref, value)
    for i in range(steps):
        manipulator.slave_real_values(index, in_refs, u[i, 1:].tolist())
        if not execution.step(1):
            raise RuntimeError(f"libcosim failed at step {i}: {execution.status()}")
    columns = []
    for ref in out_refs:
        # libcosimpy drops samples whose step number is 0 from the end of the list it returns:
        # ask for step 0 with two slots, then for steps 1..N (see co_sim.conformance.hosts)
        _, _, first = observer.time_series_real_samples(index, ref, from_step=0, sample_count=2)
        _, _, rest = observer.time_series_real_samples(index, ref, from_step=1, sample_count=steps)
        if len(first) != 1 or len(rest) != steps:
            raise RuntimeError(f"libcosim recorded {len(first) + len(rest)} samples of {steps + 1}")
        columns.append(np.concatenate([first, rest]))
    times = np.arange(steps + 1) * opt["StepSize"]
    return np.column_stack([times, *columns])


_SIMULATE = {"fmpy": _simulate_fmpy, "ecos": _simulate_ecos, "libcosim": _simulate_libcosim}


def main(argv: list[str] | None = None) -> int:
    """``python -m co_sim.export.crosscheck HOST FMU FOLDER OUT``: the host run of :func:`run_crosscheck`."""
    parser = argparse.ArgumentParser(prog="python -m co_sim.export.crosscheck", description=main.__doc__)
    parser.add_argument("host", choices=HOSTS)
    parser.add_argument("fmu", type=Path)
    parser.add_argument("folder", type=Path)
    parser.add_argument("out", type=Path, help="CSV of the host's outputs")
    args = parser.parse_args(argv)
    model = model_name_of(args.fmu)
    files = crosscheck_files(model, args.folder)
    in_names, u = read_table(files["in"])
    out_names, _ = read_table(files["ref"])
    opt = read_options(files["opt"])
    y = _SIMULATE[args.host](args.fmu, model, in_names[1:], u, out_names[1:], opt)
    write_table(args.out, out_names, y)
    return 0


if __name__ == "__main__":
    sys.exit(main())
