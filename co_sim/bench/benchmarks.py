"""Micro-benchmarks that print numbers (never timed tests)."""

from __future__ import annotations

import time

import numpy as np

from fmu_sources import dmp
from fmu_sources.interface import catalogue
from plant.arm import ArmModel
from plant.robots import load_robot


def _timings(repeats: int, fn, *args) -> list[float]:
    """Wall seconds of ``repeats`` calls of ``fn(*args)``."""
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(*args)
        out.append(time.perf_counter() - t0)
    return out


def _best_of(repeats: int, fn, *args) -> float:
    """The fastest of ``repeats`` runs (timeit's convention: the others were slowed by the machine)."""
    return min(_timings(repeats, fn, *args))


def bench_dmp(steps: int = 5000, repeats: int = 10) -> dict:
    """Microseconds per online step (evaluate + step) of the coupled 3-D DMP (best and median of
    ``repeats`` runs of ``steps`` steps), and ms per learning."""
    demo = dmp.minimum_jerk([0.0, -0.2, -0.2], [0.4, 0.2, 0.2], duration=4.0, samples=1000)
    model = dmp.learn(demo, n_kernels=30)
    ref = dmp.CoupledDmp(model, coupling=True)
    p = np.array([0.01, -0.19, -0.21])

    def online():
        for _ in range(steps):
            ref.evaluate(p)
            ref.step(p, 1e-3)

    def step_only():
        for _ in range(steps):
            ref.step(p, 1e-3)

    learn_s = _best_of(repeats, lambda: [dmp.learn(demo, n_kernels=30) for _ in range(10)]) / 10
    learn_lwr_s = _best_of(repeats, lambda: [dmp.learn(demo, n_kernels=30, regression="lwr") for _ in range(10)]) / 10
    online_us = sorted(t / steps * 1e6 for t in _timings(repeats, online))
    return {
        "online_step_us": online_us[0],
        "online_step_median_us": online_us[len(online_us) // 2],
        "step_only_us": _best_of(repeats, step_only) / steps * 1e6,
        "learn_1000_samples_ms": learn_s * 1e3,
        "learn_1000_samples_lwr_ms": learn_lwr_s * 1e3,
        "numpy_call_us": numpy_call_us(steps, repeats),
    }


def numpy_call_us(steps: int = 20000, repeats: int = 5) -> float:
    """Machine calibration: microseconds per np.add of two 3-vectors (how fast Python runs now)."""
    a, b = np.zeros(3), np.ones(3)

    def numpy_calls():
        for _ in range(steps):
            np.add(a, b, out=a)

    return _best_of(repeats, numpy_calls) / steps * 1e6


_NO_OP_SLAVE = """from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class {name}(Fmi2Slave):
    \"\"\"Does nothing: the cost of pythonfmu's FMI calls alone (dmp-cosim bench fmu).\"\"\"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.values = [0.0] * {n_out}
        for i in range({n_in}):
            variable = Real(f"u{{i}}", causality=Fmi2Causality.input, getter=float, setter=lambda value: None)
            self.register_variable(variable)
        for i in range({n_out}):
            self.register_variable(Real(f"y{{i}}", causality=Fmi2Causality.output, getter=float))

    def set_real(self, vrs, values):
        pass

    def get_real(self, vrs):
        return self.values

    def do_step(self, current_time, step_size):
        return True
"""


_NO_OP_SKIN = """from fmu_sources.interface.declarations import vector
from fmu_sources.skins.skin import CoreSkin


class _NoOpCore:
    def outputs(self, t, u, y):
        pass

    def step(self, t, h, u):
        pass

    def get_state(self):
        return []

    def set_state(self, state):
        pass


class {name}(CoreSkin):
    \"\"\"The project's skin over a core that computes nothing: the skin's own cost (dmp-cosim bench fmu).\"\"\"

    def declarations(self):
        return [vector("u", "input", {n_in}, "input"), vector("y", "output", {n_out}, "output")]

    def make_core(self, params):
        return _NoOpCore()
"""

#: the no-op FMUs of ``bench fmu``: (slave script, FMI layer)
NO_OP_KINDS = {
    "pythonfmu": (_NO_OP_SLAVE, "pythonfmu"),  # pythonfmu's own binary under a plain no-op slave
    "layer": (_NO_OP_SLAVE, "dmp-cosim"),  # the same slave under the project's FMI layer
    "layer+skin": (_NO_OP_SKIN, "dmp-cosim"),  # the project's skin over a no-op core, the project's layer
}


def bench_call_floor(n_inputs: int, n_outputs: int, steps: int = 5000, kind: str = "pythonfmu") -> dict:
    """Microseconds per set + get + doStep of an FMU that does nothing, with these sizes.

    ``kind`` (see NO_OP_KINDS): pythonfmu's C++ layer under a plain no-op slave (a Python call per
    FMI call, Python lists of value references and values); the project's C layer under the same
    slave (values copied through the slave's get_real / set_real); or the project's C layer under the
    project's skin over a no-op core, the path every FMU of the project takes (inputs written into
    the skin's array, one Python call per doStep and one per getReal after new inputs).
    {"best": us, "median": us} of 10 runs.
    """
    import tempfile
    from pathlib import Path

    from pythonfmu import FmuBuilder

    from co_sim.export.fmu_build import compile_export_layer, package_fmu
    from co_sim.export.targets import ROOT
    from co_sim.simulation.fmu_instance import ExtractedFmu, FmuInstance

    template, layer = NO_OP_KINDS[kind]
    name = f"NoOp{kind.replace('+', '_').title().replace('_', '')}{n_inputs}x{n_outputs}"
    with tempfile.TemporaryDirectory(prefix="dmpcosim_floor_") as tmp:
        script = Path(tmp) / f"{name.lower()}.py"
        script.write_text(template.format(name=name, n_in=n_inputs, n_out=n_outputs))
        if layer == "pythonfmu":
            path = FmuBuilder.build_FMU(script, dest=tmp)
        else:
            binary = compile_export_layer(Path(tmp) / "layer.so")
            path = package_fmu(script, name, [ROOT / "fmu_sources"], Path(tmp) / f"{name}.fmu", binary)
        fmu = ExtractedFmu(path)
        inst = FmuInstance(fmu, "floor")
        try:
            inst.initialize({})
            u = inst.port(*[f"u{i}" if kind != "layer+skin" else f"u[{i + 1}]" for i in range(n_inputs)])
            y = inst.port(*[f"y{i}" if kind != "layer+skin" else f"y[{i + 1}]" for i in range(n_outputs)])

            def loop(n):
                for _ in range(n):
                    u.set()
                    y.get()
                    inst.step(1e-3)

            loop(200)
            times = sorted(t / steps * 1e6 for t in _timings(10, loop, steps))
            return {"best": times[0], "median": times[len(times) // 2]}
        finally:
            inst.free()
            fmu.cleanup()


def bench_skin(n_inputs: int, n_outputs: int, steps: int = 5000) -> float:
    """Microseconds per step of the project's FMU skin over a no-op core, in Python, called as the
    FMI layer calls it (``fmi_refresh`` after new inputs, ``fmi_do_step``) but without FMI.

    The skin's share of every FMU's time: add the layer's own cost (:func:`bench_call_floor`,
    ``layer+skin`` less this) and the core's own time to get an FMU's time, give or take the few
    microseconds the three cost more when they run interleaved.
    """
    namespace: dict = {}
    exec(_NO_OP_SKIN.format(name="NoOpSkin", n_in=n_inputs, n_out=n_outputs), namespace)  # the FMU's slave
    slave = namespace["NoOpSkin"](instance_name="skin")
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    refresh, do_step = slave.fmi_refresh, slave.fmi_do_step

    def loop(n):
        for _ in range(n):
            refresh(1)
            do_step(0.0, 1e-3, 0)

    loop(200)
    return _best_of(3, loop, steps) / steps * 1e6


def bench_controller_core(robot: str = "panda", steps: int = 5000, repeats: int = 10) -> dict[str, float]:
    """Microseconds per outputs + step of the CoupledDmpController core, in Python, no FMI.

    Driven with the inputs of ``bench fmu`` (the robot at home, at rest). {"best": us, "median": us}.
    """
    from fmu_sources.cores.controller import ControllerCore

    core = ControllerCore(robot)
    inputs = _fmu_inputs(f"CoupledDmpController_{robot}")
    u = np.concatenate(list(inputs.values()))
    y = np.zeros(core.n + 24)

    def loop(n):
        for _ in range(n):
            core.outputs(0.0, u, y)
            core.step(0.0, 1e-3, u)

    loop(200)
    us = sorted(t / steps * 1e6 for t in _timings(repeats, loop, steps))
    return {"best": us[0], "median": us[len(us) // 2]}


def _fmu_inputs(name: str) -> dict[str, np.ndarray]:
    """Representative constant inputs per FMU (the arm held near home, the controller at home)."""
    import pinocchio as pin

    if name == "Disturbance":
        return {"p": np.array([0.3, 0.0, 0.5]), "v": np.array([0.01, 0.0, 0.0])}
    if name == "CoupledDmp":
        return {"p": np.array([0.0, -0.2, -0.2])}
    if name == "GoalStep":  # no inputs
        return {}
    entry = catalogue.fmu(name)
    robot = load_robot(entry.robot)
    if entry.core_class() is ArmModel:
        tau = pin.computeGeneralizedGravity(robot.model, robot.model.createData(), robot.q_home)
        return {"tau": tau, "F_ext": np.zeros(3)}
    return {"q": robot.q_home, "qd": np.zeros(robot.nq)}


def bench_fmus(fmu_dir="build/fmus", steps: int = 5000, repeats: int = 10, progress=print) -> dict[str, dict]:
    """Microseconds per 1 ms communication step of each FMU driven by fmpy's FMU2Slave.

    One step = batched setReal of all inputs + batched getReal of all outputs + doStep, on fmpy's
    ctypes functions with value references resolved once (co_sim.simulation.fmu_instance). Per FMU
    {"best": us, "median": us} over ``repeats`` runs of ``steps`` steps.
    """
    from pathlib import Path

    from co_sim.export.targets import targets
    from co_sim.simulation.fmu_instance import ExtractedFmu, FmuInstance

    components = {t.model_name for t in targets()}
    results = {}
    for path in sorted(Path(fmu_dir).glob("*.fmu")):
        if path.stem not in components:  # e.g. a system FMU written by dmp-cosim export-fmu
            continue
        fmu = ExtractedFmu(path)
        inst = FmuInstance(fmu, "bench")
        try:
            inst.initialize({})
            inputs = _fmu_inputs(path.stem)
            u = inst.port(*inputs)
            if inputs:
                u.values[:] = np.concatenate(list(inputs.values()))
            y = inst.port(*fmu.output_names())

            def loop(n, u=u, y=y, inst=inst):
                for _ in range(n):
                    u.set()
                    y.get()
                    inst.step(1e-3)

            loop(200)  # warm up
            us = sorted(t / steps * 1e6 for t in _timings(repeats, loop, steps))
            results[path.stem] = {"best": us[0], "median": us[len(us) // 2]}
            progress(f"{path.stem:34s} {us[0]:8.2f} us per doStep (+ set inputs, get outputs)")
        finally:
            inst.free()
            fmu.cleanup()
    return results


def bench_cosim(fmu_dir="build/fmus", progress=print) -> dict[str, dict[str, float]]:
    """Real-time factors of paper-bounded (cartesian3) and experiment-payload (panda), proposed scheme:
    co-simulated through the FMUs on fmpy, and the same loop stepped in-process on the core objects.

    Wall time of the stepping loop of a second run (instantiation and initialization excluded): the
    first run of a process also loads the compiled cores (their first calls), which is one-off and
    reported apart as ``first_run_extra_s``, the first run's time less the second's.
    """
    from co_sim.simulation.inprocess import simulate_in_process
    from co_sim.simulation.master import Master
    from co_sim.simulation.scenarios import load_scenario

    out = {}
    for name in ("paper-bounded", "experiment-payload"):
        system = load_scenario(name).scheme_system("proposed")
        with Master(system, fmu_dir) as master:
            runs = []
            for _ in range(2):
                t0 = time.perf_counter()
                master.run()
                runs.append(time.perf_counter() - t0)
        cosim = runs[1]
        inproc_runs = []
        for _ in range(2):
            t0 = time.perf_counter()
            simulate_in_process(system)
            inproc_runs.append(time.perf_counter() - t0)
        inproc = inproc_runs[1]
        out[name] = {
            "simulated_s": system.stop_time,
            "cosim_wall_s": cosim,
            "inprocess_wall_s": inproc,
            "cosim_rtf": system.stop_time / cosim,
            "inprocess_rtf": system.stop_time / inproc,
            "cosim_over_inprocess": cosim / inproc,
            "first_run_extra_s": runs[0] - runs[1],
        }
        progress(f"{name}: done")
    return out


def _core_and_ports(name: str):
    """The core of FMU ``name`` with default parameters, its inputs (those of :func:`_fmu_inputs` where
    it has them, the declared starts elsewhere) in one array, and its output array."""
    from co_sim.export.warm_up import default_core

    core, u, y = default_core(catalogue.fmu(name))
    given = _fmu_inputs(name)
    if given:
        values = np.concatenate(list(given.values()))
        u[: values.size] = values  # the bench's inputs are the leading ones (q, qd; tau, F_ext; p, v)
    return core, u, y


def pinocchio_calls(name: str, steps: int = 200, repeats: int = 5, calls: int = 2000) -> dict:
    """The Pinocchio calls FMU ``name``'s core makes per 1 ms step (outputs + step at the inputs of
    ``bench fmu``), and the microseconds they take, called alone from Python with the arguments the core
    passed (best of ``repeats`` runs of ``calls`` calls).

    The calls are seen by wrapping every function of the ``pinocchio`` module while the core is built
    and stepped ``steps`` times (so a core that binds ``pin.aba`` once is seen too). Returns
    {"us": total per step, "per_step": {function: calls per step}}.
    """
    import copy

    import pinocchio as pin

    seen: dict[str, list] = {}
    originals = {key: value for key, value in vars(pin).items() if callable(value) and not isinstance(value, type)}

    def recorder(key, fn):
        def wrapped(*args, **kwargs):
            entry = seen.setdefault(key, [0, None])
            entry[0] += 1
            if entry[1] is None:
                entry[1] = (copy.deepcopy(args), kwargs)
            return fn(*args, **kwargs)

        return wrapped

    for key, fn in originals.items():
        setattr(pin, key, recorder(key, fn))
    try:
        core, u, y = _core_and_ports(name)
        seen.clear()  # construction's own calls (placement, gravity at home) are not per step
        for i in range(steps):
            core.outputs(i * 1e-3, u, y)
            core.step(i * 1e-3, 1e-3, u)
    finally:
        for key, fn in originals.items():
            setattr(pin, key, fn)
    total, per_step = 0.0, {}
    for key, (count, (args, kwargs)) in seen.items():

        def replay(fn=originals[key], args=args, kwargs=kwargs):
            for _ in range(calls):
                fn(*args, **kwargs)

        us = _best_of(repeats, replay) / calls * 1e6
        per_step[key] = count / steps
        total += per_step[key] * us
    return {"us": total, "per_step": per_step}


_PLAIN_HOST = r"""
import json, sys, time
t0 = time.perf_counter()
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
path = sys.argv[1]
md = read_model_description(path)
fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName="start")
t1 = time.perf_counter()
fmu.instantiate()
fmu.setupExperiment(startTime=0.0)
fmu.enterInitializationMode()
fmu.exitInitializationMode()
fmu.doStep(0.0, 1e-3)
t2 = time.perf_counter()
fmu.terminate()
fmu.freeInstance()
print(json.dumps({"load_s": t1 - t0, "start_s": t2 - t1}))
"""


def bench_instantiation(fmu_dir="build/fmus", progress=print) -> dict[str, dict[str, float]]:
    """Seconds from instantiate to the end of the first doStep of each built FMU, in a plain fmpy host
    (a new Python process that never imports the project), first with an empty compiled-core cache
    (``DMP_COSIM_CACHE`` a new folder: the cores compile) and then in a second new process with the
    cache the first one wrote. {model: {"first_s": s, "later_s": s}}."""
    import json
    import os
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    from co_sim.export.targets import targets

    components = {t.model_name for t in targets()}
    out = {}
    for path in sorted(Path(fmu_dir).glob("*.fmu")):
        if path.stem not in components:
            continue
        with tempfile.TemporaryDirectory(prefix="dmpcosim_cache_") as cache:
            env = {**os.environ, "DMP_COSIM_CACHE": cache}
            runs = []
            for _ in range(2):
                done = subprocess.run(
                    [sys.executable, "-c", _PLAIN_HOST, str(path)], env=env, capture_output=True, text=True, check=True
                )
                runs.append(json.loads(done.stdout.strip().splitlines()[-1])["start_s"])
        out[path.stem] = {"first_s": runs[0], "later_s": runs[1]}
        progress(f"{path.stem}: first {runs[0]:.2f} s, later {runs[1]:.2f} s")
    return out


def bench_standalone(fmu_dir="build/fmus", standalone_dir="build/standalone", repeats: int = 5, progress=print) -> dict:
    """Each model that has both flavours, run by the plain C driver (``co_sim.export.driver``) over its
    cross-check inputs (1000 steps of 1 ms): {model: {"standalone_step_us", "python_step_us", "ratio",
    "standalone_start_ms", "python_start_ms"}}. A step is setReal + doStep + getReal, best of ``repeats``
    runs in one process; start is fmi2Instantiate to the end of the first doStep, the first run."""
    import os

    from co_sim.export import driver
    from co_sim.export.fmu_build import build_fmus
    from co_sim.export.standalone import build_standalone

    python = build_fmus(fmu_dir, progress=progress)
    standalone = build_standalone(standalone_dir, progress=progress)
    results = {}
    for model, fmu in standalone.items():
        if model not in python:
            continue
        _, _, _, ours = driver.time_crosscheck(fmu, "linux64", repeat=repeats)
        _, _, _, theirs = driver.time_crosscheck(python[model], "linux64", repeat=repeats, env=dict(os.environ))
        results[model] = {
            "standalone_step_us": ours["step_ns"] / 1e3,
            "python_step_us": theirs["step_ns"] / 1e3,
            "ratio": ours["step_ns"] / theirs["step_ns"],
            "standalone_start_ms": ours["start_ns"] / 1e6,
            "python_start_ms": theirs["start_ns"] / 1e6,
        }
    return results


#: the scenarios of ``bench cosim`` (proposed scheme)
COSIM_SCENARIOS = ("paper-bounded", "experiment-payload")


def _master_stepping_s(system, fmu_dir) -> float:
    """Wall seconds of the second ``Master.run`` of ``system`` over ``fmu_dir`` (one-off loading excluded)."""
    from co_sim.simulation.master import Master

    with Master(system, fmu_dir) as master:
        master.run()
        t0 = time.perf_counter()
        master.run()
        return time.perf_counter() - t0


def _ecos_stepping_s(ssp, stop_time: float, step_size: float, csv: bool = True) -> float:
    """Seconds of Ecos's stepping loop on the package, as Ecos logs it: run as
    :func:`co_sim.conformance.hosts.run_ecos` runs it (its CSV of every variable at every step), or the
    same command with ``--noCsv`` (nothing recorded)."""
    import subprocess
    import tempfile

    from co_sim.conformance.hosts import ecos_executable, ecos_stepping_s, run_ecos, ssp_experiment

    if csv:
        timings: dict = {}
        run_ecos(ssp, stop_time=stop_time, step_size=step_size, timings=timings)
        seconds = timings["stepping_s"]
    else:
        command = [str(ecos_executable()), "simulate", "--path", str(ssp), "--stepSize", repr(step_size)]
        command += ["--stopTime", repr(stop_time + 0.5 * step_size), "-l", "info", "--noCsv"]  # as run_ecos
        command += ["--parameterSet", ssp_experiment(ssp).parameter_set or ""]
        with tempfile.TemporaryDirectory(prefix="dmpcosim_ecos_") as tmp:
            done = subprocess.run(command, cwd=tmp, capture_output=True, text=True, check=True)
        seconds = ecos_stepping_s(done.stdout + done.stderr)
    if seconds is None:
        raise RuntimeError(f"ecos simulate logged no progress line for {ssp}")
    return seconds


def _libcosim_stepping_s(ssp, step_size: float, repeats: int) -> float:
    """Wall seconds of libcosim's ``simulate_until`` over the package (timed in its subprocess), fastest run."""
    from co_sim.conformance.hosts import run_libcosim

    runs = []
    for _ in range(repeats):
        timings: dict = {}
        run_libcosim(ssp, step_size=step_size, timings=timings)
        runs.append(timings["simulate_s"])
    return min(runs)


def jacobi_step(system, fmu_dir="build/fmus") -> float:
    """The system's step, halved until the Jacobi algorithm of Ecos and libcosim runs it
    (:func:`co_sim.conformance.hosts.jacobi_divergence`)."""
    import dataclasses

    from co_sim.conformance.hosts import jacobi_divergence

    step = system.step_size
    while jacobi_divergence(dataclasses.replace(system, step_size=step), fmu_dir):
        step /= 2
    return step


def bench_hosts(
    fmu_dir="build/fmus", standalone_dir="build/standalone", repeats: int = 2, progress=print
) -> dict[str, dict]:
    """Stepping seconds of each :data:`COSIM_SCENARIOS` scenario (proposed scheme) in each host, both flavours.

    {scenario: {"python" | "standalone": {"master": s, "ecos": s, "ecos_no_csv": s, "libcosim": s},
    "simulated_s": T, "step_s": h, "ratios": :func:`host_ratios`}}. Every host steps at ``h``: the
    scenario's step, or where the Jacobi algorithm of Ecos and libcosim diverges at it, :func:`jacobi_step`.
    The project's master: its second run. Ecos: the stepping time it logs, recording its CSV as
    :func:`co_sim.conformance.hosts.run_ecos` does, and with nothing recorded (``ecos_no_csv``). libcosim:
    ``simulate_until`` alone. The hosts run the SSP package of each flavour (written to a temporary
    folder); the fastest of ``repeats`` runs.
    """
    import dataclasses
    import tempfile
    from pathlib import Path

    from co_sim.simulation.scenarios import load_scenario
    from co_sim.system_export.ssp import export_ssp

    out: dict = {}
    with tempfile.TemporaryDirectory(prefix="dmpcosim_hosts_") as tmp:
        for name in COSIM_SCENARIOS:
            system = load_scenario(name).scheme_system("proposed")
            step = jacobi_step(system, fmu_dir)
            system = dataclasses.replace(system, step_size=step)
            out[name] = {"simulated_s": system.stop_time, "step_s": step}
            for flavour, folder in (("python", fmu_dir), ("standalone", standalone_dir)):
                ssp = Path(tmp) / f"{name}-{flavour}.ssp"
                export_ssp(name, "proposed", ssp, fmu_dir=folder, standalone=flavour == "standalone")
                out[name][flavour] = {
                    "master": min(_master_stepping_s(system, folder) for _ in range(repeats)),
                    "ecos": min(_ecos_stepping_s(ssp, system.stop_time, step) for _ in range(repeats)),
                    "ecos_no_csv": min(
                        _ecos_stepping_s(ssp, system.stop_time, step, csv=False) for _ in range(repeats)
                    ),
                    "libcosim": _libcosim_stepping_s(ssp, step, repeats),
                }
                progress(f"{name}, {flavour}: {out[name][flavour]}")
            out[name]["ratios"] = host_ratios(out[name]["python"], out[name]["standalone"])
    return out


def host_ratios(python: dict[str, float], standalone: dict[str, float]) -> dict[str, float]:
    """The ratios of issue 21 from :func:`bench_hosts`'s stepping seconds of one scenario: how many times
    faster the standalone flavour runs (under the master, in each C host) than the Python flavour under
    the master (``standalone_<host>``), and how many times slower the Python flavour runs in each C host
    than under the master (``python_<host>``)."""
    base = python["master"]
    ratios = {f"standalone_{host}": base / seconds for host, seconds in standalone.items()}
    ratios.update({f"python_{host}": seconds / base for host, seconds in python.items() if host != "master"})
    return ratios
