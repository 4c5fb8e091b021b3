"""The fixed-step co-simulation master on fmpy's FMU2Slave.

Ordering (Gauss-Seidel on the outputs, the convention of every runner of this project), at each
communication point t_k = k h:

1. read the outputs of the components without direct feedthrough (the arm: q, qd, p, v at t_k);
2. for the components with direct feedthrough, in the order of their connections (disturbance and
   controller): set their inputs from what was read, read their outputs (F(t_k), tau(t_k));
3. set the inputs of the components without feedthrough (the arm's tau and F_ext);
4. doStep(t_k, h) on every component: each holds its inputs over [t_k, t_k + h].

So the torque applied over a step is computed from the arm's state at its start, as a sampled-data
controller does, with no extra delay. The system's events (``co_sim.simulation.system.Event``) set
their inputs at the start of the communication point t_k they fall on, before 1., and the inputs
hold those values after (no connection feeds them). Value references are resolved once; per step there is one
batched getReal per component, one batched setReal per component with inputs, and one doStep each;
connections are index maps applied with ``np.take`` into preallocated buffers. Results stay in one
numpy array (time and every output of every component, named ``Component.variable``).
"""

from __future__ import annotations

import os
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from co_sim.simulation.fmu_instance import ExtractedFmu, FmuError, FmuInstance
from co_sim.simulation.progress import Progress
from co_sim.simulation.results import Results
from co_sim.simulation.system import System


@dataclass
class _Wire:
    """Copy source outputs (indices into the source's output buffer) into a slice of the target's inputs."""

    source_values: np.ndarray
    source_index: np.ndarray
    target_view: np.ndarray

    def __post_init__(self) -> None:
        idx = self.source_index
        contiguous = idx.size > 0 and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size))
        # a contiguous range (the usual p[1..3]) is a view: one slice copy per step, no gather
        self.source_view = self.source_values[idx[0] : idx[0] + idx.size] if contiguous else None


class _Node:
    def __init__(self, name: str, instance: FmuInstance) -> None:
        self.name = name
        self.instance = instance
        self.output_names = instance.extracted.output_names()
        self.outputs = instance.port(*self.output_names)
        self.feedthrough = any(u.dependencies != [] for u in instance.extracted.description.outputs)
        self.inputs = None
        self.wires: list[_Wire] = []

    def pull(self) -> None:
        """Gather the connected inputs from the sources' output buffers and set them."""
        for w in self.wires:
            if w.source_view is not None:
                w.target_view[:] = w.source_view
            else:
                w.source_values.take(w.source_index, out=w.target_view)
        self.inputs.set()


def resolve_fmu(fmu: str, fmu_dir: Path) -> Path:
    """A component's FMU: a path to a .fmu file, or a model name built into ``fmu_dir``.

    ValueError naming the file when it is missing, not a zip or has no modelDescription.xml."""
    if fmu.endswith(".fmu"):
        path = Path(fmu)
    else:
        path = Path(fmu_dir) / f"{fmu}.fmu"
    if not path.is_file():
        raise ValueError(f"FMU {fmu!r} not found at {path} (run `dmp-cosim build`)")
    try:
        with zipfile.ZipFile(path) as z:
            names = set(z.namelist())
    except (zipfile.BadZipFile, OSError) as err:
        raise ValueError(f"FMU {path} is not an FMU: an FMU is a zip archive ({err})") from None
    if "modelDescription.xml" not in names:
        raise ValueError(f"FMU {path} is not an FMU: the zip has no modelDescription.xml")
    return path


def available_memory() -> int:
    """Bytes of memory available to a new allocation: MemAvailable of /proc/meminfo, else free pages."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")


def check_result_size(system: System, columns: int, where: str = "co-simulation") -> int:
    """The bytes of a run's result array, (steps + 1) rows x ``columns`` x 8; ValueError when larger than
    the available memory, naming both (so a huge stop_time is refused before any step, not mid-run)."""
    rows = system.steps + 1
    size = rows * columns * np.dtype(float).itemsize
    free = available_memory()
    if size > free:
        raise ValueError(
            f"{where}: the results of stop_time = {system.stop_time:g} s at step_size = {system.step_size:g} s"
            f" ({rows:,} rows x {columns} columns x 8 bytes = {_bytes(size)}) exceed the available memory"
            f" ({_bytes(free)}): shorten stop_time or lengthen step_size"
        )
    return size


def result_columns(system: System, fmu_dir: str | Path) -> int:
    """The columns of a run's results, read from the FMUs' model descriptions: time and every output."""
    from fmpy import read_model_description

    count = 1
    for component in system.components:
        description = read_model_description(str(resolve_fmu(component.fmu, Path(fmu_dir))))
        count += sum(v.causality == "output" for v in description.modelVariables)
    return count


def check_system(system: System, fmu_dir: str | Path, where: str = "co-simulation") -> None:
    """Before any work: every FMU of ``system`` is there and is an FMU, and its results fit in memory."""
    check_result_size(system, result_columns(system, fmu_dir), where)


def _bytes(size: float) -> str:
    """1234567 -> '1.2 MiB'."""
    units = ("bytes", "KiB", "MiB", "GiB", "TiB", "PiB")
    i = 0
    while size >= 1024 and i < len(units) - 1:
        size /= 1024
        i += 1
    return f"{size:.1f} {units[i]}"


class Master:
    """Instantiates the FMUs of a :class:`System` and wires them; :meth:`run` co-simulates it."""

    def __init__(self, system: System, fmu_dir: str | Path = "build/fmus", logging: bool = True) -> None:
        self.system = system
        self.fmu_dir = Path(fmu_dir)
        self._extracted: dict[str, ExtractedFmu] = {}
        self.nodes: list[_Node] = []
        try:
            for component in system.components:
                path = resolve_fmu(component.fmu, self.fmu_dir)
                fmu = self._extracted.get(str(path)) or ExtractedFmu(path)
                self._extracted[str(path)] = fmu
                self.nodes.append(_Node(component.name, FmuInstance(fmu, component.name, logging=logging)))
            self._by_name = {n.name: n for n in self.nodes}
            self._wire()
            self._order()
            self._events = self._resolve_events()
        except BaseException:
            self.close()  # a system that cannot be wired leaves no instance or extracted FMU behind
            raise
        self.column_names = ["time"] + [f"{n.name}.{v}" for n in self.nodes for v in n.output_names]
        self._initialized = False

    def _wire(self) -> None:
        targets: dict[str, list[tuple[list[str], _Node, list[int]]]] = {}
        for connection in self.system.connections:
            (src_c, src_v), (dst_c, dst_v) = connection.endpoints()
            src, dst = self._by_name[src_c], self._by_name[dst_c]
            src_names = src.instance.extracted.names(src_v)
            dst_names = dst.instance.extracted.names(dst_v)
            if len(src_names) != len(dst_names):
                raise ValueError(f"connection {connection.source} -> {connection.target}: sizes differ")
            for n in src_names:
                if n not in src.output_names:
                    raise ValueError(f"connection {connection.source}: {src_c}.{n} is not an output")
            for n in dst_names:
                if dst.instance.extracted.variables[n].causality != "input":
                    raise ValueError(f"connection {connection.target}: {dst_c}.{n} is not an input")
            index = [src.output_names.index(n) for n in src_names]
            targets.setdefault(dst_c, []).append((dst_names, src, index))
        for dst_name, items in targets.items():
            dst = self._by_name[dst_name]
            names = [n for dst_names, _, _ in items for n in dst_names]
            if len(set(names)) != len(names):
                raise ValueError(f"an input of {dst_name} is connected twice")
            dst.inputs = dst.instance.port(*names)
            offset = 0
            for dst_names, src, index in items:
                view = dst.inputs.values[offset : offset + len(dst_names)]
                dst.wires.append(_Wire(src.outputs.values, np.array(index, dtype=np.intp), view))
                offset += len(dst_names)

    def _resolve_events(self) -> list[tuple[int, list]]:
        """[(k, [(port, values)])] of the system's events, by communication point k (ports resolved once)."""
        by_step: dict[int, list] = {}
        for event in self.system.events:
            k = event.step_index(self.system.step_size)
            for key, value in event.values.items():
                component, variable = key.split(".", 1)
                port = self._by_name[component].instance.port(variable)
                values = np.broadcast_to(np.asarray(value, dtype=float), (port.size,)).copy()
                by_step.setdefault(k, []).append((port, values))
        return sorted(by_step.items(), key=lambda item: item[0])

    def _order(self) -> None:
        """Gauss-Seidel order: state-only outputs first, then feedthrough components topologically."""
        self.free_nodes = [n for n in self.nodes if not n.feedthrough]
        pending = [n for n in self.nodes if n.feedthrough]
        ordered: list[_Node] = []
        while pending:
            ready = [
                n
                for n in pending
                if all(w.source_values is not m.outputs.values for w in n.wires for m in pending if m is not n)
            ]
            if not ready:
                raise ValueError(f"algebraic loop between {', '.join(n.name for n in pending)}")
            ordered += ready
            pending = [n for n in pending if n not in ready]
        self.feedthrough_nodes = ordered

    def _initialize(self, parameters: dict[str, dict]) -> None:
        for node in self.nodes:
            if self._initialized:
                node.instance.reset()  # fmi2Reset: back to the state after instantiation
            node.instance.messages.clear()
            node.instance.enter_initialization(parameters.get(node.name, {}))
        for node in self.nodes:
            try:
                node.instance.exit_initialization()  # fmi2Error on a bad parameter, naming it
            except FmuError:
                bad = [m for m in node.instance.messages if m.startswith("[error]")]
                raise ValueError(f"{node.name}: {bad[0] if bad else 'exitInitializationMode failed'}") from None
        self._initialized = True

    def run(self, progress: Progress | None = None, parameters: dict[str, dict] | None = None) -> Results:
        """Co-simulate from 0 to stop_time with the system's parameters updated by ``parameters``
        ({component: {parameter: value}}). A Master runs any number of times: from the second run
        on, every FMU is reset (fmi2Reset) first, so the FMUs are loaded once."""
        system = self.system
        extra = parameters or {}
        params = {c.name: {**c.parameters, **extra.get(c.name, {})} for c in system.components}
        self._initialize(params)
        h = system.step_size
        steps = system.steps
        check_result_size(system, len(self.column_names))
        data = np.empty((steps + 1, len(self.column_names)))
        columns = []
        col = 1
        for node in self.nodes:
            columns.append((node.outputs.values, data[:, col : col + node.outputs.size]))
            col += node.outputs.size
        free, feed, nodes = self.free_nodes, self.feedthrough_nodes, self.nodes
        free_inputs = [n for n in free if n.inputs is not None]
        progress = progress or Progress(steps, label="co-simulation", enabled=False)
        events = iter(self._events)
        next_event = next(events, None)
        t = 0.0
        try:
            for k in range(steps + 1):
                t = k * h
                while next_event is not None and next_event[0] <= k:
                    for port, values in next_event[1]:
                        port.set(values)
                    next_event = next(events, None)
                for n in free:
                    n.outputs.get()
                for n in feed:
                    if n.inputs is not None:
                        n.pull()
                    n.outputs.get()
                data[k, 0] = t
                for values, target in columns:
                    target[k] = values
                if k == steps:
                    break
                for n in free_inputs:
                    n.pull()
                for n in nodes:
                    n.instance.time = t
                    n.instance.step(h)
                progress.update(k + 1)
        except FmuError as err:
            raise RuntimeError(f"co-simulation failed at t = {t:.4f} s: {err}") from None
        finally:
            progress.close()
        return Results(self.column_names, data)

    def close(self) -> None:
        for node in self.nodes:
            node.instance.free()
        for fmu in self._extracted.values():
            fmu.cleanup()

    def __enter__(self) -> Master:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def simulate(system: System, fmu_dir: str | Path = "build/fmus", progress: Progress | None = None) -> Results:
    """Instantiate, co-simulate and free: one run of ``system``."""
    with Master(system, fmu_dir) as master:
        return master.run(progress)
