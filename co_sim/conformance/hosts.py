"""Independent hosts for the SSP packages: Ecos (its C++ ``ecos simulate``) and libcosim (OSP), and a
reference fixed-step Jacobi master that explains where their results differ from ``co_sim.simulation.master``.

Both hosts are fixed-step Jacobi masters: every FMU steps with the inputs it was given at the start
of the step, and only after all have stepped are the outputs copied to the inputs. In a loop
through a component with direct feedthrough (arm -> controller -> arm) the torque applied over
[t_k, t_k+1] is then computed from the arm's state at t_k-1, one step older than with the project's
Gauss-Seidel master (``co_sim.simulation.master``: the controller reads the arm first). :func:`run_jacobi`
runs that algorithm on the same FMUs through fmpy; it reproduces both hosts (to Ecos's six printed
decimals, and to libcosim's doubles), so the host-vs-master difference is the algorithm's.

The hosts record differently: Ecos re-reads every output after setting the new inputs (the
controller's outputs reflect the arm's new state), libcosim reads the outputs right after the step
(before the new inputs). :class:`JacobiRun` holds both samplings.

Each host runs in a subprocess (a crash cannot take the caller down); results come back as
:class:`co_sim.simulation.results.Results` with columns ``time`` and ``Component.variable``.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import io
import os
import re
import stat
import subprocess
import sys
import tempfile
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from lxml import etree

from co_sim.simulation.fmu_instance import FmuError
from co_sim.simulation.results import Results
from co_sim.simulation.system import System
from co_sim.system_export.ssp import NS, SSD_FILE, prepare_export


@dataclass(frozen=True)
class Experiment:
    """What an SSP package's SSD says about its run: stop time, step, the parameter set's name, and
    the outputs ("Component.variable") its connectors declare."""

    stop_time: float
    step_size: float
    parameter_set: str | None
    outputs: tuple[str, ...] = ()


def ssp_experiment(ssp: str | Path) -> Experiment:
    """Stop time and step of the SSD's DefaultExperiment (step from the OSP annotation, default 1 ms)
    and the name of its first parameter set."""
    ssp = Path(ssp)
    if not ssp.is_file():
        raise ValueError(f"SSP package not found: {ssp}")
    with zipfile.ZipFile(ssp) as z:
        root = etree.parse(io.BytesIO(z.read(SSD_FILE))).getroot()
    experiment = root.find("ssd:DefaultExperiment", NS)
    stop = float(experiment.get("stopTime", "1.0")) if experiment is not None else 1.0
    algorithm = root.find(".//osp:FixedStepAlgorithm", NS)
    step = float(algorithm.get("baseStepSize")) if algorithm is not None else 1e-3
    pset = root.find(".//ssv:ParameterSet", NS)
    outputs = tuple(
        f"{component.get('name')}.{connector.get('name')}"
        for component in root.iter(f"{{{NS['ssd']}}}Component")
        for connector in component.iter(f"{{{NS['ssd']}}}Connector")
        if connector.get("kind") == "output"
    )
    return Experiment(stop, step, pset.get("name") if pset is not None else None, outputs)


# -- Ecos -------------------------------------------------------------------------------------------
def ecos_executable() -> Path:
    """The ``ecos`` command line shipped in the ecospy wheel, made executable (the wheel drops the bit)."""
    spec = importlib.util.find_spec("ecospy")  # locates the package without loading libecosc
    if spec is None or not spec.submodule_search_locations:
        raise ValueError("Ecos is not installed: pip install ecospy (and apt-get install libtbb12 unzip)")
    binaries = Path(list(spec.submodule_search_locations)[0]) / "binaries"
    for name in ("ecos", "proxyfmu"):
        path = binaries / name
        if path.is_file() and not os.access(path, os.X_OK):
            try:
                path.chmod(path.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
            except OSError as err:
                raise ValueError(f"{path} is not executable and cannot be made so ({err}): chmod +x it") from None
    ecos = binaries / "ecos"
    if not ecos.is_file():
        raise ValueError(f"ecospy has no Linux command line at {ecos}")
    return ecos


def read_ecos_csv(path: str | Path, keep: tuple[str, ...] | None = None) -> Results:
    """An Ecos CSV (``time, Comp::var[REAL], ...``) as Results with ``Comp.var`` columns (Reals only;
    only those in ``keep`` when given, in that order)."""
    path = Path(path)
    with path.open() as f:
        header = [h.strip() for h in f.readline().split(",")]
    found = {}
    for i, h in enumerate(header):
        if h.endswith("[REAL]") and "::" in h:
            component, variable = h[: -len("[REAL]")].split("::", 1)
            found[f"{component}.{variable}"] = i
    wanted = [n for n in keep if n in found] if keep is not None else list(found)
    columns = [header.index("time")] + [found[n] for n in wanted]
    names = ["time", *wanted]
    data = np.loadtxt(path, delimiter=",", skiprows=1, usecols=columns, ndmin=2)
    return Results(names, data)


def run_ecos(
    ssp: str | Path,
    stop_time: float | None = None,
    step_size: float | None = None,
    parameter_set: str | None = None,
    timeout: float = 1800.0,
    timings: dict | None = None,
) -> Results:
    """``ecos simulate --path SSP --stepSize h --stopTime T --parameterSet NAME`` in a temporary folder;
    its CSV as Results. Defaults from the package (:func:`ssp_experiment`). With ``timings``, Ecos logs at
    level info and ``timings["stepping_s"]`` gets the seconds it reports for its stepping loop
    (:func:`ecos_stepping_s`), ``timings["process_s"]`` the wall seconds of the whole process."""
    ssp = Path(ssp).resolve()
    exp = ssp_experiment(ssp)
    stop = exp.stop_time if stop_time is None else stop_time
    step = exp.step_size if step_size is None else step_size
    pset = parameter_set or exp.parameter_set
    if stop / step < 10:
        raise ValueError(f"Ecos needs at least 10 steps, got stop time {stop} / step {step}")
    command = [str(ecos_executable()), "simulate", "--path", str(ssp), "--stepSize", repr(step)]
    # Ecos steps while time + h <= stopTime, time a running sum: half a step more makes the last step
    command += ["--stopTime", repr(stop + 0.5 * step), "-l", "warn" if timings is None else "info"]
    if pset:
        command += ["--parameterSet", pset]
    with tempfile.TemporaryDirectory(prefix="dmpcosim_ecos_") as tmp:
        t0 = time.perf_counter()
        done = subprocess.run(command, cwd=tmp, capture_output=True, text=True, timeout=timeout)
        if timings is not None:
            timings["process_s"] = time.perf_counter() - t0
            timings["stepping_s"] = ecos_stepping_s(done.stdout + done.stderr)
        csv = Path(tmp) / f"{ssp.stem}.csv"
        failures = fmu_failures(done.stdout + done.stderr)
        if done.returncode != 0 or not csv.is_file() or failures:
            why = "\n".join(failures) if failures else (done.stderr or done.stdout)[-2000:]
            raise RuntimeError(f"ecos simulate failed (exit code {done.returncode}): {why}")
        results = read_ecos_csv(csv, exp.outputs or None)
    keep = results.time <= stop + 0.5 * step
    return Results(results.names, results.data[keep])


#: what an FMU of this project writes to stderr when fmi2Instantiate fails (whatever the host's logger does)
INSTANTIATE_FAILED = "dmp-cosim FMU "
#: an error or fatal message of any FMU as hosts print them: "[error] ...", "fmi2Error", "fmi2Fatal"
_FMU_ERROR = re.compile(r"\[(error|fatal)\]|\bfmi2(Error|Fatal)\b", re.IGNORECASE)


def fmu_failures(log: str) -> list[str]:
    """The lines of a host's output that say an FMU failed: a project FMU's failed fmi2Instantiate
    (:data:`INSTANTIATE_FAILED`), or an error or fatal message of any FMU. A host that goes on
    after one (Ecos exits 0 with a CSV of zeros when an instance was not made) has not run the system.
    """
    return [line.strip() for line in log.splitlines() if line.startswith(INSTANTIATE_FAILED) or _FMU_ERROR.search(line)]


def ecos_stepping_s(log: str) -> float | None:
    """The seconds of the stepping loop in a log of ``ecos simulate -l info`` (its last "simulated T s in
    W s" progress line: start-up excluded; ms resolution), None when the log has none."""
    found = re.findall(r"complete, simulated [0-9.]+s in ([0-9.]+)s", log)
    return float(found[-1]) if found else None


# -- libcosim -------------------------------------------------------------------------------------
def _libcosim_simulate(ssp: Path, out: Path, stop_time: float, step_size: float) -> float:
    """In this process: libcosim on the package, every Real output recorded at every step, as CSV;
    returns the wall seconds of ``simulate_until`` (the stepping alone)."""
    from libcosimpy.CosimEnums import CosimVariableCausality, CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    step_ns = int(round(step_size * 1e9))
    steps = int(round(stop_time / step_size))
    execution = CosimExecution.from_ssp_file(str(ssp), step_size=step_ns)
    observer = CosimObserver.create_time_series(buffer_size=steps + 16)
    execution.add_observer(observer)
    recorded = []
    for info in sorted(execution.slave_infos(), key=lambda i: i.index):
        for var in execution.slave_variables(info.index):
            if var.causality == CosimVariableCausality.OUTPUT.value and var.type == CosimVariableType.REAL.value:
                observer.start_time_series(info.index, var.reference, CosimVariableType.REAL)
                recorded.append((f"{info.name.decode()}.{var.name.decode()}", info.index, var.reference))
    t0 = time.perf_counter()
    stepped = execution.simulate_until(steps * step_ns)
    simulate_s = time.perf_counter() - t0
    if not stepped:
        raise RuntimeError(f"libcosim failed: {execution.status()}")
    columns = []
    for _, index, reference in recorded:
        # libcosimpy drops samples whose step number is 0 from the end of the list it returns:
        # ask for step 0 with two slots, then for steps 1..N (no step number 0 among them)
        _, _, first = observer.time_series_real_samples(index, reference, from_step=0, sample_count=2)
        _, numbers, rest = observer.time_series_real_samples(index, reference, from_step=1, sample_count=steps)
        if len(first) != 1 or len(rest) != steps:
            raise RuntimeError(f"libcosim recorded {len(first) + len(rest)} samples of {steps + 1}")
        columns.append(np.concatenate([first, rest]))
    times = np.arange(steps + 1) * step_size
    Results(["time"] + [name for name, _, _ in recorded], np.column_stack([times, *columns])).to_csv(out)
    return simulate_s


def run_libcosim(
    ssp: str | Path,
    stop_time: float | None = None,
    step_size: float | None = None,
    timeout: float = 1800.0,
    timings: dict | None = None,
) -> Results:
    """libcosim (libcosimpy) on the package, in a subprocess; every Real output at every step. With
    ``timings``, its ``"simulate_s"`` gets the wall seconds of ``simulate_until`` in the subprocess."""
    ssp = Path(ssp).resolve()
    exp = ssp_experiment(ssp)
    stop = exp.stop_time if stop_time is None else stop_time
    step = exp.step_size if step_size is None else step_size
    if importlib.util.find_spec("libcosimpy") is None:
        raise ValueError("libcosim is not installed: pip install libcosimpy")
    with tempfile.TemporaryDirectory(prefix="dmpcosim_libcosim_") as tmp:
        out = Path(tmp) / "results.csv"
        command = [sys.executable, "-m", "co_sim.conformance.hosts", "libcosim", str(ssp), "--out", str(out)]
        command += ["--stop-time", repr(stop), "--step-size", repr(step)]
        done = subprocess.run(command, capture_output=True, text=True, timeout=timeout)
        failures = fmu_failures(done.stderr)
        if done.returncode != 0 or not out.is_file() or failures:
            why = "\n".join(failures) if failures else (done.stderr or done.stdout)[-2000:]
            raise RuntimeError(f"libcosim failed (exit code {done.returncode}): {why}")
        if timings is not None:
            timings["simulate_s"] = float(out.with_suffix(".seconds").read_text())
        return Results.from_csv(out)


# -- the reference Jacobi master ----------------------------------------------------------------------
@dataclass(frozen=True)
class JacobiRun:
    """A Jacobi run sampled as Ecos records (outputs re-read after the new inputs are set) and as
    libcosim records (outputs read right after the step)."""

    after_inputs: Results
    after_step: Results


def run_jacobi(system: System, fmu_dir: str | Path = "build/fmus") -> JacobiRun:
    """The fixed-step Jacobi algorithm of Ecos and libcosim on the FMUs of ``system`` (through fmpy).

    Initialization: parameters, exit initialization mode, outputs copied to the inputs. Each step:
    every FMU does ``doStep(t_k, h)`` with the inputs it holds, then every output is read and
    copied to the inputs it feeds.
    """
    from co_sim.simulation.master import Master

    with Master(system, fmu_dir) as master:
        nodes = master.nodes
        for node in nodes:
            node.instance.enter_initialization(system.component(node.name).parameters)
        for node in nodes:
            node.instance.exit_initialization()
        h = system.step_size
        steps = int(round(system.stop_time / h))
        width = len(master.column_names)
        after_inputs, after_step = np.empty((steps + 1, width)), np.empty((steps + 1, width))

        def read(row: np.ndarray, t: float) -> None:
            row[0] = t
            col = 1
            for node in nodes:
                row[col : col + node.outputs.size] = node.outputs.get()
                col += node.outputs.size

        for k in range(steps + 1):
            t = k * h
            read(after_step[k], t)
            for node in nodes:  # every source was read above: copy all outputs to the inputs at once
                if node.inputs is not None:
                    node.pull()
            read(after_inputs[k], t)
            if k == steps:
                break
            for node in nodes:
                node.instance.time = t
                node.instance.step(h)
        names = master.column_names
    return JacobiRun(Results(names, after_inputs), Results(names, after_step))


#: seconds of a system that :func:`jacobi_divergence` runs under the Jacobi algorithm
JACOBI_CHECK_S = 1.0


def jacobi_divergence(system: System, fmu_dir: str | Path = "build/fmus", seconds: float = JACOBI_CHECK_S) -> str:
    """Why ``system`` fails under the Jacobi algorithm of Ecos and libcosim in its first ``seconds``
    (:func:`run_jacobi`; "" when it runs). Jacobi adds a step of delay to every loop, so a loop that is
    stable under the project's Gauss-Seidel master can diverge in those hosts at the same step size."""
    short = dataclasses.replace(system, stop_time=min(system.stop_time, seconds))
    try:
        run = run_jacobi(short, fmu_dir)
    except FmuError as err:
        return str(err)
    if not np.all(np.isfinite(run.after_step.data)):
        return "an output became non-finite"
    return ""


def jacobi_warning(
    scenario_name: str,
    scheme: str | None = None,
    fmu_dir: str | Path = "build/fmus",
    overrides: dict[str, object] | None = None,
    standalone: bool = False,
) -> str:
    """The one-line warning ``dmp-cosim export-ssp`` prints when the exported system fails in its first
    seconds under the Jacobi algorithm of Ecos and libcosim (:func:`jacobi_divergence`), else "" (the
    package is written all the same, for a Gauss-Seidel host)."""
    system = prepare_export(scenario_name, scheme, fmu_dir, overrides, standalone)[3]
    failure = jacobi_divergence(system, fmu_dir)
    if not failure:
        return ""
    return (
        f"under the Jacobi algorithm of Ecos and libcosim (one more step of delay in every loop) this "
        f"system fails within its first {JACOBI_CHECK_S:g} s at step_size = {system.step_size:g} s: "
        f"{failure}; run it in a Gauss-Seidel host (the system FMU: dmp-cosim export-fmu) or with a "
        "smaller step"
    )


def main(argv: list[str] | None = None) -> int:
    """``python -m co_sim.conformance.hosts {ecos,libcosim} SSP --out CSV``: run a package in a host."""
    parser = argparse.ArgumentParser(prog="python -m co_sim.conformance.hosts", description=main.__doc__)
    parser.add_argument("host", choices=["ecos", "libcosim"])
    parser.add_argument("ssp", type=Path)
    parser.add_argument("--out", type=Path, required=True, help="CSV of the results")
    parser.add_argument("--stop-time", type=float, default=None)
    parser.add_argument("--step-size", type=float, default=None)
    args = parser.parse_args(argv)
    exp = ssp_experiment(args.ssp)
    stop = exp.stop_time if args.stop_time is None else args.stop_time
    step = exp.step_size if args.step_size is None else args.step_size
    print(f"running {args.ssp} in {args.host}: {stop} s in steps of {step} s", file=sys.stderr)
    if args.host == "libcosim":
        seconds = _libcosim_simulate(args.ssp.resolve(), args.out, stop, step)
        args.out.with_suffix(".seconds").write_text(repr(seconds))  # read by run_libcosim's timings
        rows = sum(1 for _ in args.out.open()) - 1
    else:
        try:
            results = run_ecos(args.ssp, stop, step)
        except (RuntimeError, ValueError) as error:
            print(f"error: {error}", file=sys.stderr)
            return 1
        results.to_csv(args.out)
        rows = results.time.size
    print(f"wrote {args.out}: {rows} rows", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
