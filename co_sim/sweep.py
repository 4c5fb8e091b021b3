"""`dmp-cosim sweep`: parameter sweeps of a scenario on dask.distributed.

A sweep spec (TOML) names a scenario, the schemes to compare and parameter axes::

    title = "payload mass, proposed against conventional"
    scenario = "experiment-payload"         # a shipped scenario or a scenario TOML (relative to the spec)
    schemes = ["proposed", "conventional"]   # default: every scheme of the scenario
    stop_time = 20.0                         # optional: overrides the scenario's
    rms_after = 12.0                         # RMS of |e_t| over t > rms_after (default 0.6 stop_time)

    [set]                                    # optional: fixed overrides for every case
    "Disturbance.F0" = [0.0, 0.0, 0.0]

    [sampling]
    method = "grid"                          # the product of the axes; or "random": `samples` draws, `seed`

    [axes]
    "Arm.payload_mass" = { start = 0.0, stop = 2.0, num = 21 }             # linspace ("scale" = "log": geomspace)
    "Controller.K_d" = [100.0, 200.0]        # values; a number sets every element of a vector parameter
    "Disturbance.pulse_F[3]" = { low = -80.0, high = -20.0 }                # random: uniform (or log-uniform)

    [plot]                                   # optional
    x = "Arm.payload_mass"                   # default: the first axis
    y = ["final_distance_to_goal_m", "phase_stopped_s"]
    log_x = false
    ratio = false                            # a panel proposed / conventional of the first y metric
    marks = [{ x = 1.0, label = "..." }]     # vertical lines

Every case (a point of the axes times a scheme) runs as one task on dask.distributed: a
``LocalCluster`` of worker processes (one thread each) by default, or an existing cluster given by
its scheduler address. Each worker process keeps one :class:`~co_sim.master.Master` per system
structure (the FMUs are loaded once) and resets it between cases (fmi2Reset). A case that fails is a
row with status ``error`` (a bad parameter, rejected at initialization; anything else unexpected) or
``diverged`` (a step failed on a non-finite state, or the metrics are not finite), with its message;
the sweep goes on. A worker that dies mid-case loses nothing: the scheduler runs its cases again on
another worker (up to ``ALLOWED_FAILURES`` deaths per case on the LocalCluster, an existing
cluster's ``distributed.scheduler.allowed-failures`` otherwise; then that case is an ``error`` row).

Results, in the output folder: ``cases.csv`` and ``cases.json`` (one row per case, sorted by case
id: the axis values, the status, the metrics, the error; no wall-clock value, so the same spec run
twice gives identical files), ``run.json`` (workers, wall time, cases per second, per-case wall time
and worker: what does vary between runs) and ``sweep.png``. Files are written atomically.

Workers of an existing cluster must import ``co_sim`` (the same version) and see the FMUs at the
same absolute path (``fmu_dir``; a shared file system); the sweep checks this before it submits.
Give them one thread each (``dask worker --nthreads 1 --nworkers N``): a worker process runs one
case at a time.
"""

from __future__ import annotations

import atexit
import csv
import io
import itertools
import json
import math
import os
import threading
import time
import uuid
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from co_sim.progress import Progress
from co_sim.system import Component, System, read_toml, split_endpoint

SWEEP_DIR = Path(__file__).parent / "sweeps"
#: the metrics of a case, in table order (SI units in the names)
METRICS = (
    "max_tracking_error_m",
    "rms_tracking_error_m",
    "final_tracking_error_m",
    "final_distance_to_goal_m",
    "apparent_stiffness_N_per_m",
    "max_force_N",
    "phase_stopped_s",
    "final_phase",
)
#: how the plot shows each metric: label, unit, factor from SI
METRIC_LABELS = {
    "max_tracking_error_m": ("max |p - y_d|", "mm", 1e3),
    "rms_tracking_error_m": ("RMS |p - y_d|", "mm", 1e3),
    "final_tracking_error_m": ("final |p - y_d|", "mm", 1e3),
    "final_distance_to_goal_m": ("final |p - g|", "mm", 1e3),
    "apparent_stiffness_N_per_m": ("K_a = max|F| / max|e_t|", "N/m", 1.0),
    "max_force_N": ("max |F|", "N", 1.0),
    "phase_stopped_s": ("phase stopped (tau_a > 2 tau)", "s", 1.0),
    "final_phase": ("final phase s", "-", 1.0),
}
STATUSES = ("ok", "error", "diverged")
#: deaths of a worker running the same case after which the scheduler gives that case up
ALLOWED_FAILURES = 3
#: Masters a worker process keeps (one per system structure; the oldest is closed beyond this)
MASTERS_PER_WORKER = 4
GRAVITY = 9.81

_TOP_KEYS = {"title", "scenario", "schemes", "stop_time", "rms_after", "set", "sampling", "axes", "plot"}
_SAMPLING_KEYS = {"method", "samples", "seed"}
_PLOT_KEYS = {"x", "y", "log_x", "log_y", "ratio", "marks"}
_AXIS_KEYS = {"values", "start", "stop", "num", "scale", "low", "high"}


# --------------------------------------------------------------------------------------------- spec


def _tidy(value: float) -> float:
    """12 significant digits: 0.3, not 0.30000000000000004 (the same value on every machine)."""
    return float(f"{float(value):.12g}")


@dataclass(frozen=True)
class Axis:
    """One swept parameter: ``Component.parameter`` or one element ``Component.parameter[i]`` (1-based)."""

    key: str
    values: tuple | None = None  # explicit values: grid points, or the choices of a random draw
    start: float | None = None  # grid: num points from start to stop
    stop: float | None = None
    num: int | None = None
    low: float | None = None  # random: uniform in [low, high]
    high: float | None = None
    scale: str = "linear"  # or "log" (geomspace / log-uniform)

    @property
    def component(self) -> str:
        return split_endpoint(self.key)[0]

    @property
    def parameter(self) -> str:
        """The parameter's name without an element index."""
        return split_endpoint(self.key)[1].split("[")[0]

    @property
    def index(self) -> int | None:
        """The 1-based element of a vector parameter, or None for the whole parameter."""
        variable = split_endpoint(self.key)[1]
        return int(variable[variable.index("[") + 1 : -1]) if "[" in variable else None

    @property
    def continuous(self) -> bool:
        return self.values is None

    def grid(self) -> list:
        """The grid points of this axis."""
        if self.values is not None:
            return list(self.values)
        if self.scale == "log":
            return [_tidy(v) for v in np.geomspace(self.start, self.stop, self.num)]
        return [_tidy(v) for v in np.linspace(self.start, self.stop, self.num)]

    def sample(self, rng: np.random.Generator, n: int) -> list:
        """``n`` random values of this axis from ``rng``."""
        if self.values is not None:
            return [self.values[int(i)] for i in rng.integers(0, len(self.values), n)]
        if self.scale == "log":
            return [_tidy(v) for v in np.exp(rng.uniform(math.log(self.low), math.log(self.high), n))]
        return [_tidy(v) for v in rng.uniform(self.low, self.high, n)]


@dataclass(frozen=True)
class PlotSpec:
    x: str
    y: tuple[str, ...]
    log_x: bool = False
    log_y: bool = False
    ratio: bool = False
    marks: tuple[tuple[float, str], ...] = ()


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep spec (see the module docstring for the TOML)."""

    name: str
    title: str
    scenario: str  # a shipped scenario name or a path to a scenario TOML
    schemes: tuple[str, ...]  # empty: every scheme of the scenario
    axes: tuple[Axis, ...]
    method: str = "grid"
    samples: int | None = None
    seed: int | None = None
    stop_time: float | None = None
    rms_after: float | None = None  # None: 0.6 stop_time
    fixed: dict = field(default_factory=dict)
    plot: PlotSpec | None = None
    doc: dict = field(default_factory=dict)  # the TOML as read, recorded with the results

    @property
    def axis_keys(self) -> tuple[str, ...]:
        return tuple(a.key for a in self.axes)


def _bad(where: str, message: str) -> ValueError:
    return ValueError(f"{where}: {message}")


def _number(where: str, value, integer: bool = False) -> float | int:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or (integer and not isinstance(value, int)):
        kind = "an integer" if integer else "a number"
        raise _bad(where, f"must be {kind}, got {value!r}")
    if not math.isfinite(value):
        raise _bad(where, f"must be finite, got {value!r}")
    return value


def _unknown_keys(where: str, table: dict, allowed: set[str]) -> None:
    extra = sorted(set(table) - allowed)
    if extra:
        raise _bad(where, f"unknown key {extra[0]!r}; allowed: {', '.join(sorted(allowed))}")


def _parse_axis(where: str, key: str, raw, method: str) -> Axis:
    where = f"{where}: axes.{key!r}"
    try:
        _, variable = split_endpoint(key)
    except ValueError as err:
        raise _bad(where, str(err)) from None
    if "[" in variable and ".." in variable:
        raise _bad(where, "sweep one element 'p[i]' or the whole vector 'p', not a range")
    if "[" in variable and int(variable[variable.index("[") + 1 : -1]) < 1:
        raise _bad(where, "element indices start at 1")
    if isinstance(raw, list):
        raw = {"values": raw}
    if not isinstance(raw, dict):
        raise _bad(where, f"must be a list of values or a table, got {raw!r}")
    _unknown_keys(where, raw, _AXIS_KEYS)
    scale = raw.get("scale", "linear")
    if scale not in ("linear", "log"):
        raise _bad(f"{where}.scale", f"must be 'linear' or 'log', got {scale!r}")
    if "values" in raw:
        values = raw["values"]
        if set(raw) - {"values"}:
            raise _bad(where, "give either 'values' or a range, not both")
        if not isinstance(values, list) or not values:
            raise _bad(f"{where}.values", f"must be a non-empty list, got {values!r}")
        return Axis(key, values=tuple(values))
    if method == "grid":
        if set(raw) - {"start", "stop", "num", "scale"} or not {"start", "stop", "num"} <= set(raw):
            raise _bad(where, "a grid axis is 'values = [...]' or 'start', 'stop', 'num' (and 'scale')")
        start, stop = _number(f"{where}.start", raw["start"]), _number(f"{where}.stop", raw["stop"])
        num = _number(f"{where}.num", raw["num"], integer=True)
        if num < 1:
            raise _bad(f"{where}.num", f"must be >= 1, got {num}")
        if scale == "log" and not (start > 0 and stop > 0):
            raise _bad(where, f"a log scale needs start and stop > 0, got {start}, {stop}")
        return Axis(key, start=float(start), stop=float(stop), num=num, scale=scale)
    if set(raw) - {"low", "high", "scale"} or not {"low", "high"} <= set(raw):
        raise _bad(where, "a random axis is 'values = [...]' (choices) or 'low', 'high' (and 'scale')")
    low, high = _number(f"{where}.low", raw["low"]), _number(f"{where}.high", raw["high"])
    if not low <= high:
        raise _bad(where, f"needs low <= high, got {low}, {high}")
    if scale == "log" and not low > 0:
        raise _bad(where, f"a log scale needs low > 0, got {low}")
    return Axis(key, low=float(low), high=float(high), scale=scale)


def _parse_plot(where: str, raw, axes: tuple[Axis, ...]) -> PlotSpec:
    if not isinstance(raw, dict):
        raise _bad(f"{where}: plot", f"must be a table, got {raw!r}")
    _unknown_keys(f"{where}: plot", raw, _PLOT_KEYS)
    x = raw.get("x", axes[0].key)
    if x not in [a.key for a in axes]:
        raise _bad(f"{where}: plot.x", f"{x!r} is not an axis; axes: {', '.join(a.key for a in axes)}")
    y = raw.get("y", ["max_tracking_error_m", "rms_tracking_error_m", "phase_stopped_s"])
    if isinstance(y, str):
        y = [y]
    for name in y:
        if name not in METRICS:
            raise _bad(f"{where}: plot.y", f"unknown metric {name!r}; metrics: {', '.join(METRICS)}")
    flags = {}
    for flag in ("log_x", "log_y", "ratio"):
        flags[flag] = raw.get(flag, False)
        if not isinstance(flags[flag], bool):
            raise _bad(f"{where}: plot.{flag}", f"must be true or false, got {flags[flag]!r}")
    marks = []
    for i, mark in enumerate(raw.get("marks", [])):
        if not isinstance(mark, dict) or set(mark) - {"x", "label"} or "x" not in mark:
            raise _bad(f"{where}: plot.marks[{i}]", f"must be {{ x = number, label = text }}, got {mark!r}")
        marks.append((float(_number(f"{where}: plot.marks[{i}].x", mark["x"])), str(mark.get("label", ""))))
    return PlotSpec(x=x, y=tuple(y), marks=tuple(marks), **flags)


def spec_from_dict(doc: dict, name: str = "sweep", base: Path | None = None) -> SweepSpec:
    """A :class:`SweepSpec` from a parsed TOML document; ValueError naming the bad key or value."""
    where = name
    if not isinstance(doc, dict):
        raise _bad(where, "a sweep spec is a TOML table")
    _unknown_keys(where, doc, _TOP_KEYS)
    scenario = doc.get("scenario")
    if not isinstance(scenario, str) or not scenario:
        raise _bad(f"{where}: scenario", "is required: a shipped scenario name or a scenario TOML path")
    if scenario.endswith(".toml") and base is not None and not Path(scenario).is_absolute():
        scenario = str(base / scenario)
    schemes = doc.get("schemes", [])
    if isinstance(schemes, str):
        schemes = [schemes]
    if not isinstance(schemes, list) or not all(isinstance(s, str) for s in schemes):
        raise _bad(f"{where}: schemes", f"must be a list of scheme names, got {schemes!r}")
    if len(set(schemes)) != len(schemes):
        raise _bad(f"{where}: schemes", f"lists a scheme twice: {schemes!r}")
    stop_time = doc.get("stop_time")
    if stop_time is not None and not _number(f"{where}: stop_time", stop_time) > 0:
        raise _bad(f"{where}: stop_time", f"must be > 0, got {stop_time!r}")
    rms_after = doc.get("rms_after")
    if rms_after is not None:
        _number(f"{where}: rms_after", rms_after)
        if rms_after < 0 or (stop_time is not None and rms_after >= stop_time):
            raise _bad(f"{where}: rms_after", f"must be in [0, stop_time), got {rms_after!r}")
    fixed = doc.get("set", {})
    if not isinstance(fixed, dict):
        raise _bad(f"{where}: set", f'must be a table of "Component.parameter" = value, got {fixed!r}')
    for key in fixed:
        try:
            split_endpoint(key)
        except ValueError as err:
            raise _bad(f"{where}: set.{key!r}", str(err)) from None
    sampling = doc.get("sampling", {})
    if not isinstance(sampling, dict):
        raise _bad(f"{where}: sampling", f"must be a table, got {sampling!r}")
    _unknown_keys(f"{where}: sampling", sampling, _SAMPLING_KEYS)
    method = sampling.get("method", "grid")
    if method not in ("grid", "random"):
        raise _bad(f"{where}: sampling.method", f"must be 'grid' or 'random', got {method!r}")
    samples = seed = None
    if method == "random":
        if "samples" not in sampling or "seed" not in sampling:
            raise _bad(
                f"{where}: sampling", "method 'random' needs 'samples' and 'seed' (the same seed, the same cases)"
            )
        samples = _number(f"{where}: sampling.samples", sampling["samples"], integer=True)
        seed = _number(f"{where}: sampling.seed", sampling["seed"], integer=True)
        if samples < 1:
            raise _bad(f"{where}: sampling.samples", f"must be >= 1, got {samples}")
        if seed < 0:
            raise _bad(f"{where}: sampling.seed", f"must be >= 0, got {seed}")
    elif set(sampling) - {"method"}:
        raise _bad(f"{where}: sampling", "'samples' and 'seed' are for method 'random'")
    raw_axes = doc.get("axes")
    if not isinstance(raw_axes, dict) or not raw_axes:
        raise _bad(f"{where}: axes", 'needs at least one axis: "Component.parameter" = [values] or a range')
    axes = tuple(_parse_axis(where, key, raw, method) for key, raw in raw_axes.items())
    whole = {(a.component, a.parameter) for a in axes if a.index is None}
    for a in axes:
        if a.index is not None and (a.component, a.parameter) in whole:
            raise _bad(f"{where}: axes.{a.key!r}", f"{a.component}.{a.parameter} is also swept whole")
        if a.key in fixed or f"{a.component}.{a.parameter}" in fixed:
            raise _bad(f"{where}: axes.{a.key!r}", "is also in [set]")
    plot = _parse_plot(where, doc.get("plot", {}), axes)
    title = doc.get("title", name)
    if not isinstance(title, str):
        raise _bad(f"{where}: title", f"must be text, got {title!r}")
    return SweepSpec(
        name=name,
        title=title,
        scenario=scenario,
        schemes=tuple(schemes),
        axes=axes,
        method=method,
        samples=samples,
        seed=seed,
        stop_time=None if stop_time is None else float(stop_time),
        rms_after=None if rms_after is None else float(rms_after),
        fixed=dict(fixed),
        plot=plot,
        doc=doc,
    )


def spec_path(name: str | Path) -> Path:
    """A spec by path, or a shipped spec by name (``payload``, ``frequency``)."""
    path = Path(name)
    if path.suffix == ".toml":
        if not path.is_file():
            raise ValueError(f"sweep spec not found: {path}")
        return path
    path = SWEEP_DIR / f"{name}.toml"
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in SWEEP_DIR.glob("*.toml")))
        raise ValueError(f"unknown sweep spec {str(name)!r}; shipped specs: {known}")
    return path


def load_spec(name: str | Path) -> SweepSpec:
    """Read and validate a sweep spec (a TOML path or a shipped spec's name)."""
    path = spec_path(name)
    return spec_from_dict(read_toml(path), name=path.stem, base=path.parent)


# -------------------------------------------------------------------------------------------- cases


@dataclass(frozen=True)
class Case:
    """One co-simulation of the sweep: a point of the axes with one scheme."""

    case: int
    point: int
    scheme: str
    values: tuple  # one per axis, in spec order


def points(spec: SweepSpec) -> list[tuple]:
    """The points of the axes: the grid (first axis slowest) or ``samples`` draws seeded by ``seed``."""
    if spec.method == "grid":
        return list(itertools.product(*(a.grid() for a in spec.axes)))
    rng = np.random.default_rng(spec.seed)
    columns = [a.sample(rng, spec.samples) for a in spec.axes]
    return list(zip(*columns))


def cases(spec: SweepSpec, schemes: tuple[str, ...]) -> list[Case]:
    """Every case, numbered point by point and, within a point, scheme by scheme."""
    return [
        Case(p * len(schemes) + j, p, scheme, values)
        for p, values in enumerate(points(spec))
        for j, scheme in enumerate(schemes)
    ]


@dataclass
class Plan:
    """A spec made concrete on its scenario and the built FMUs: the system of every case."""

    spec: SweepSpec
    scenario_name: str
    schemes: tuple[str, ...]
    base: dict[str, System]  # per scheme: the scenario's scheme system with [set] and stop_time
    cases: list[Case]
    fmu_dir: Path
    rms_after: float

    def system(self, case: Case) -> System:
        """The complete system of one case (every parameter of every component)."""
        base = self.base[case.scheme]
        overrides: dict[str, object] = {}
        for axis, value in zip(self.spec.axes, case.values):
            name = f"{axis.component}.{axis.parameter}"
            if axis.index is None:
                size = _vector_size(self.fmu_dir, base.component(axis.component).fmu, axis.parameter)
                if size and not isinstance(value, list):
                    value = [value] * size  # a number sets every element of a vector
                overrides[name] = value
            else:
                current = overrides.get(name)
                if current is None:
                    current = _current_vector(self.fmu_dir, base, axis.component, axis.parameter)
                current = list(current)
                current[axis.index - 1] = value
                overrides[name] = current
        return base.with_parameters(overrides)

    def structure(self) -> list[str]:
        return sorted({c.fmu for s in self.base.values() for c in s.components})


_DESCRIPTIONS: dict[str, dict] = {}


def _variables(fmu_dir: Path, fmu: str) -> dict:
    """Name -> fmpy ModelVariable of a component's FMU (read once per process)."""
    from fmpy import read_model_description

    from co_sim.master import resolve_fmu

    path = str(resolve_fmu(fmu, fmu_dir))
    if path not in _DESCRIPTIONS:
        _DESCRIPTIONS[path] = {v.name: v for v in read_model_description(path).modelVariables}
    return _DESCRIPTIONS[path]


def _vector_size(fmu_dir: Path, fmu: str, parameter: str) -> int:
    """The number of elements of a vector parameter, 0 for a scalar."""
    variables = _variables(fmu_dir, fmu)
    if parameter in variables:
        return 0
    n = 0
    while f"{parameter}[{n + 1}]" in variables:
        n += 1
    return n


def _current_vector(fmu_dir: Path, system: System, component: str, parameter: str) -> list:
    """A vector parameter's value in ``system``, else the FMU's start values."""
    c = system.component(component)
    value = c.parameters.get(parameter)
    if isinstance(value, list):
        return value
    variables = _variables(fmu_dir, c.fmu)
    n = _vector_size(fmu_dir, c.fmu, parameter)
    return [float(variables[f"{parameter}[{i}]"].start) for i in range(1, n + 1)]


def _check_parameter(where: str, fmu_dir: Path, system: System, key: str, index: int | None = None) -> None:
    component, parameter = split_endpoint(key)
    parameter = parameter.split("[")[0]
    try:
        c = system.component(component)
    except ValueError as err:
        raise _bad(where, str(err)) from None
    variables = _variables(fmu_dir, c.fmu)
    size = _vector_size(fmu_dir, c.fmu, parameter)
    name = parameter if parameter in variables else f"{parameter}[1]"
    if name not in variables:
        params = sorted({n.split("[")[0] for n, v in variables.items() if v.causality == "parameter"})
        raise _bad(where, f"{c.fmu} has no parameter {parameter!r}; parameters: {', '.join(params)}")
    if variables[name].causality != "parameter":
        raise _bad(where, f"{c.fmu}.{parameter} is an {variables[name].causality}, not a parameter")
    if index is not None and not (size and 1 <= index <= size):
        raise _bad(where, f"{c.fmu}.{parameter} has {size or 'no'} elements, not [{index}]")


def plan_sweep(spec: SweepSpec, fmu_dir: str | Path = "build/fmus") -> Plan:
    """Check the spec against its scenario and the built FMUs; the system of every case."""
    from co_sim.scenarios import load_scenario

    fmu_dir = Path(fmu_dir).resolve()
    scenario = load_scenario(spec.scenario)
    schemes = spec.schemes or tuple(scenario.schemes)
    for scheme in schemes:
        if scheme not in scenario.schemes:
            raise _bad(
                f"{spec.name}: schemes",
                f"scenario {scenario.name!r} has no scheme {scheme!r}; schemes: {', '.join(scenario.schemes)}",
            )
    names = {c.name for c in scenario.system.components}
    for needed in ("Arm", "Controller", "Disturbance"):
        if needed not in names:
            raise _bad(f"{spec.name}: scenario", f"{scenario.name!r} has no component {needed!r} (the metrics need it)")
    for key in spec.fixed:
        _check_parameter(f"{spec.name}: set.{key!r}", fmu_dir, scenario.system, key)
    for axis in spec.axes:
        where = f"{spec.name}: axes.{axis.key!r}"
        _check_parameter(where, fmu_dir, scenario.system, axis.key, axis.index)
        c = scenario.system.component(axis.component)
        element = axis.parameter if axis.index is None and axis.parameter in _variables(fmu_dir, c.fmu) else None
        element = element or f"{axis.parameter}[{axis.index or 1}]"
        kind = _variables(fmu_dir, c.fmu)[element].type
        if axis.continuous and kind != "Real":
            raise _bad(where, f"is an {kind} parameter: give 'values = [...]', not a continuous range")
    stop_time = spec.stop_time or scenario.system.stop_time
    rms_after = spec.rms_after if spec.rms_after is not None else 0.6 * stop_time
    if not 0 <= rms_after < stop_time:
        raise _bad(f"{spec.name}: rms_after", f"must be in [0, stop_time = {stop_time}), got {rms_after}")
    base = {}
    for scheme in schemes:
        system = scenario.scheme_system(scheme, spec.fixed)
        base[scheme] = replace(system, stop_time=stop_time) if spec.stop_time else system
    return Plan(spec, scenario.name, tuple(schemes), base, cases(spec, tuple(schemes)), fmu_dir, rms_after)


# ---------------------------------------------------------------------------------- on the workers

_LOCK = threading.Lock()  # a worker process runs one case at a time (the FMUs share its interpreter)
_MASTERS: dict[str, object] = {}
_STATS = {"fmu_loads": 0, "cases": 0}  # per process: Masters instantiated, cases run


def _structure_key(system: System, fmu_dir: str) -> str:
    return json.dumps(
        [
            str(fmu_dir),
            [(c.name, c.fmu) for c in system.components],
            [(c.source, c.target) for c in system.connections],
            system.stop_time,
            system.step_size,
        ]
    )


def close_masters() -> None:
    """Free this process's Masters (their FMU instances); at exit, or when done with in-process cases."""
    while _MASTERS:
        _, master = _MASTERS.popitem()
        try:
            master.close()
        except Exception:
            pass


def _master(system: System, fmu_dir: str):
    """This process's Master for the structure of ``system`` (FMUs instantiated on first use)."""
    from co_sim.master import Master

    key = _structure_key(system, fmu_dir)
    master = _MASTERS.get(key)
    if master is None:
        if not _MASTERS:
            atexit.register(close_masters)
        while len(_MASTERS) >= MASTERS_PER_WORKER:
            _MASTERS.pop(next(iter(_MASTERS))).close()
        # no parameters in the cached Master: every case sets all of its own
        bare = replace(system, components=tuple(Component(c.name, c.fmu) for c in system.components))
        master = _MASTERS[key] = Master(bare, fmu_dir)
        _STATS["fmu_loads"] += 1
    return master


def _drop_master(system: System, fmu_dir: str) -> None:
    master = _MASTERS.pop(_structure_key(system, fmu_dir), None)
    if master is not None:
        try:
            master.close()
        except Exception:
            pass


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return f"pid {os.getpid()}"


def case_metrics(r, system: System, rms_after: float) -> dict[str, float]:
    """The table's metrics of one run (m, N/m, N, s)."""
    from co_sim.metrics import run_metrics

    controller = system.component("Controller").parameters
    m = run_metrics(r, goal=controller["g"], tau=float(controller["tau"]), transient=rms_after)
    m["rms_tracking_error_m"] = m.pop(f"rms_tracking_error_after_{rms_after:g}s_m")
    return {name: float(m[name]) for name in METRICS}


_NO_MESSAGE = "no message (instantiate with logging=True to see them)"


def _fmu_errors(master) -> list[str]:
    """The error messages the FMUs logged in the last run, from every instance of ``master``."""
    if master is None:
        return []
    return [m.removeprefix("[error] ") for n in master.nodes for m in n.instance.messages if m.startswith("[error]")]


def run_case(system: System, fmu_dir: str, rms_after: float) -> dict:
    """Co-simulate one case on this process's Master; never raises: failures are a status and a message."""
    t0 = time.perf_counter()
    out: dict = {"status": "ok", "error": "", "metrics": dict.fromkeys(METRICS)}
    master = None
    try:
        with _LOCK, warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # overflow on the way to a divergence: a status
            master = _master(system, fmu_dir)
            _STATS["cases"] += 1
            try:
                r = master.run(parameters={c.name: dict(c.parameters) for c in system.components})
            except (ValueError, RuntimeError):
                raise
            except Exception:
                _drop_master(system, fmu_dir)  # in an unknown state: the next case loads the FMUs again
                master = None
                raise
        metrics = case_metrics(r, system, rms_after)
        out["metrics"] = metrics
        finite = ("max_tracking_error_m", "final_tracking_error_m", "rms_tracking_error_m")
        if not all(math.isfinite(metrics[k]) for k in finite):
            out.update(status="diverged", error="the tracking error is not finite")
    except ValueError as err:
        log = _fmu_errors(master)
        out.update(status="error", error="; ".join(log) if log else str(err))
    except RuntimeError as err:
        text, log = str(err), _fmu_errors(master)
        if log and _NO_MESSAGE in text:
            text = text.replace(_NO_MESSAGE, log[-1])
        out.update(status="diverged", error=text)
    except Exception as err:
        out.update(status="error", error=f"{type(err).__name__}: {err}")
    out["wall_s"] = time.perf_counter() - t0
    out["worker"] = _worker_name()
    return out


def load_fmus(system: System, fmu_dir: str) -> float:
    """Instantiate this process's Master for ``system`` ahead of the cases; seconds it took."""
    t0 = time.perf_counter()
    with _LOCK:
        _master(system, fmu_dir)
    return time.perf_counter() - t0


def worker_stats() -> dict[str, int]:
    """This process's count of FMU loads (Masters instantiated) and of cases run."""
    return dict(_STATS)


def missing_files(paths: list[str]) -> list[str]:
    """Which of ``paths`` this process cannot see (run on every worker before a sweep)."""
    return [p for p in paths if not os.path.isfile(p)]


# ---------------------------------------------------------------------------------- on the client


@contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None) -> Iterator:
    """A dask Client: on an existing scheduler, or on a new LocalCluster of worker processes."""
    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        if workers is not None:
            raise ValueError("--workers sizes a LocalCluster; an existing cluster (--scheduler) has its own workers")
        with Client(scheduler) as client:
            yield client
        return
    n = workers or len(os.sched_getaffinity(0))
    if n < 1:
        raise ValueError(f"--workers must be >= 1, got {n}")
    with dask.config.set({"distributed.scheduler.allowed-failures": ALLOWED_FAILURES}):
        cluster = LocalCluster(
            n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
        )
    try:
        with Client(cluster) as client:
            yield client
    finally:
        cluster.close()


def execute(
    client,
    plan: Plan,
    progress: bool = True,
    on_case: Callable[[Case, dict], None] | None = None,
) -> dict[int, dict]:
    """Run every case of ``plan`` on ``client``'s cluster; {case id: result} once all are done."""
    from distributed import as_completed

    fmus = sorted(str(_resolve(plan.fmu_dir, fmu)) for fmu in plan.structure())
    missing = {w: m for w, m in client.run(missing_files, fmus).items() if m}
    if missing:
        worker, files = next(iter(missing.items()))
        raise ValueError(
            f"worker {worker} does not see {files[0]}: the workers need the FMUs at the same path (--fmu-dir)"
        )
    token = uuid.uuid4().hex[:8]
    futures = {}
    for case in plan.cases:
        future = client.submit(
            run_case, plan.system(case), str(plan.fmu_dir), plan.rms_after, key=f"sweep-{token}-{case.case}", pure=False
        )
        futures[future] = case
    bar = Progress(len(futures), label=f"sweep {plan.spec.name}", enabled=progress)
    results: dict[int, dict] = {}
    try:
        for done, future in enumerate(as_completed(futures), start=1):
            case = futures[future]
            try:
                result = future.result()
            except Exception as err:  # e.g. KilledWorker: the case killed ALLOWED_FAILURES workers
                result = {
                    "status": "error",
                    "error": f"{type(err).__name__}: {err}",
                    "metrics": dict.fromkeys(METRICS),
                    "wall_s": None,
                    "worker": "",
                }
            results[case.case] = result
            bar.update(done)
            if on_case is not None:
                on_case(case, result)
    finally:
        bar.close()
        for future in futures:
            future.release()
    return results


def _resolve(fmu_dir: Path, fmu: str) -> Path:
    from co_sim.master import resolve_fmu

    return resolve_fmu(fmu, fmu_dir).resolve()


def table_rows(plan: Plan, results: dict[int, dict]) -> list[dict]:
    """One row per case, sorted by case id: ids, axis values, status, metrics, error (nothing timed)."""
    rows = []
    for case in sorted(plan.cases, key=lambda c: c.case):
        result = results[case.case]
        row = {"case": case.case, "point": case.point, "scheme": case.scheme}
        row.update(zip(plan.spec.axis_keys, case.values))
        row["status"] = result["status"]
        row.update({m: result["metrics"].get(m) for m in METRICS})
        row["error"] = result["error"]
        rows.append(row)
    return rows


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)  # the shortest text that reads back to the same float
    if isinstance(value, (list, tuple)):
        return json.dumps(list(value))
    return str(value)


def _atomic_write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".partial")
    tmp.write_text(text)
    os.replace(tmp, path)
    return path


def _json_safe(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value


def write_table(rows: list[dict], columns: list[str], path: Path) -> Path:
    """The table as CSV (floats written exactly; empty cells for missing values), atomically."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        writer.writerow([_cell(row.get(c)) for c in columns])
    return _atomic_write(path, buffer.getvalue())


def read_table(path: str | Path) -> list[dict]:
    """Rows of a ``cases.csv``: numbers as floats (ids as ints), empty cells as None."""
    rows = []
    with Path(path).open(newline="") as f:
        for raw in csv.DictReader(f):
            row: dict = {}
            for key, text in raw.items():
                if key in ("case", "point"):
                    row[key] = int(text)
                elif text == "":
                    row[key] = None
                elif key in ("scheme", "status", "error"):
                    row[key] = text
                else:
                    try:
                        row[key] = json.loads(text) if text.startswith("[") else float(text)
                    except ValueError:
                        row[key] = text
            rows.append(row)
    return rows


def run_sweep(
    spec: SweepSpec | str | Path,
    out_dir: str | Path | None = None,
    scheduler: str | None = None,
    workers: int | None = None,
    fmu_dir: str | Path = "build/fmus",
    progress: bool = True,
    plots: bool = True,
    on_case: Callable[[Case, dict], None] | None = None,
) -> dict:
    """Run a sweep: every case on dask (``scheduler``'s cluster, or a LocalCluster of ``workers``).

    Writes ``cases.csv``, ``cases.json``, ``run.json`` and ``sweep.png`` into ``out_dir`` (default
    ``results/sweeps/<spec name>``); returns the rows and the paths. ``on_case(case, result)`` is
    called on the client as each case completes. The LocalCluster spawns its worker processes: a
    script that calls this needs the ``if __name__ == "__main__":`` guard.
    """
    from co_sim.fmu_build import build_fmus
    from co_sim.run import robots_of
    from co_sim.scenarios import load_scenario

    spec = spec if isinstance(spec, SweepSpec) else load_spec(spec)
    out = Path(out_dir) if out_dir is not None else Path("results") / "sweeps" / spec.name
    build_fmus(fmu_dir, robots=robots_of(load_scenario(spec.scenario)), progress=lambda message: None)
    plan = plan_sweep(spec, fmu_dir)
    t0 = time.perf_counter()
    with dask_client(scheduler, workers) as client:
        n_workers = len(client.scheduler_info(n_workers=-1)["workers"])
        results = execute(client, plan, progress=progress, on_case=on_case)
    wall = time.perf_counter() - t0
    rows = table_rows(plan, results)
    columns = ["case", "point", "scheme", *spec.axis_keys, "status", *METRICS, "error"]
    table = write_table(rows, columns, out / "cases.csv")
    record = {
        "spec": spec.name,
        "title": spec.title,
        "scenario": plan.scenario_name,
        "schemes": list(plan.schemes),
        "axes": list(spec.axis_keys),
        "rms_after_s": plan.rms_after,
        "stop_time_s": next(iter(plan.base.values())).stop_time,
        "spec_toml": spec.doc,
        "columns": columns,
        "cases": rows,
    }
    _atomic_write(out / "cases.json", json.dumps(_json_safe(record), indent=1, allow_nan=False) + "\n")
    counts = {s: sum(r["status"] == s for r in rows) for s in STATUSES}
    run = {
        "scheduler": scheduler or "LocalCluster",
        "workers": n_workers,
        "wall_s": wall,
        "cases_per_s": len(rows) / wall if wall > 0 else None,
        "status": counts,
        "cases": [{"case": c, "wall_s": results[c]["wall_s"], "worker": results[c]["worker"]} for c in sorted(results)],
    }
    _atomic_write(out / "run.json", json.dumps(_json_safe(run), indent=1) + "\n")
    plot = plot_sweep(plan, rows, out / "sweep.png") if plots else None
    return {
        "spec": spec.name,
        "out": str(out),
        "table": str(table),
        "plot": str(plot) if plot else None,
        "cases": len(rows),
        "status": counts,
        "workers": n_workers,
        "wall_s": wall,
        "rows": rows,
    }


# ---------------------------------------------------------------------------------------- analysis


def natural_frequencies(system: System) -> dict[str, float]:
    """Paper Sec. III-A, eq. (17): omega_n1 = sqrt(K_d / Lambda_d) of the robot's target impedance
    (10) and omega_n2 = sqrt(k) / tau of the virtual DMP's error dynamics e_r = y - y_d (first axis)."""
    c = system.component("Controller").parameters
    kd = c.get("K_d", [100.0])
    lam = c.get("Lambda_d", [1.0])
    kd = kd[0] if isinstance(kd, list) else kd
    lam = lam[0] if isinstance(lam, list) else lam
    return {"omega_n1": math.sqrt(float(kd) / float(lam)), "omega_n2": math.sqrt(float(c["k"])) / float(c["tau"])}


def linear_rms_prediction(system: System, coupling: bool, omega: float, rms_after: float) -> float:
    """RMS over t > rms_after of |e_t| for F = F0 + A sin(omega t + phi), from the linear analysis.

    Eq. (17): per axis e = G1 F with G1(s) = 1 / (Lambda_d s^2 + D_d s + K_d) (the target
    impedance (10), exact for the inverse-dynamics law with Lambda_d = Lambda_p), and
    e_r = -omega_n2^2 / (s^2 + (d/tau) s + omega_n2^2) e, so the proposed scheme's e_t = e + e_r
    = G1 H F with H(s) = s (s + d/tau) / (s^2 + (d/tau) s + k/tau^2): a constant is rejected
    (H(0) = 0), a sinusoid attenuated by |H(j omega)| < 1 only for omega < omega_n2 / sqrt(2).
    The conventional scheme's e_t = e = G1 F. Steady state, valid while |e| << c_sig (tau_a = tau).
    """
    c = system.component("Controller").parameters
    d = system.component("Disturbance").parameters
    kd, dd, lam = (np.broadcast_to(np.asarray(c[k], dtype=float), (3,)) for k in ("K_d", "D_d", "Lambda_d"))
    f0 = np.asarray(d.get("F0", [0.0] * 3), dtype=float)
    a = np.asarray(d.get("A", [0.0] * 3), dtype=float)
    phi = float(d.get("phi", 0.0))
    s = 1j * omega
    g1 = 1.0 / (lam * s * s + dd * s + kd)
    if coupling:
        b, wn2 = float(c["d"]) / float(c["tau"]), float(c["k"]) / float(c["tau"]) ** 2
        g1 = g1 * (s * (s + b) / (s * s + b * s + wn2))
        const = np.zeros(3)
    else:
        const = f0 / kd
    t = np.arange(0.0, system.stop_time + system.step_size / 2, system.step_size)
    t = t[t > rms_after]
    et = const + (np.abs(g1) * a) * np.sin(omega * t[:, None] + phi + np.angle(g1))
    return float(np.sqrt(np.mean(np.sum(et**2, axis=1))))


def reference_marks(plan: Plan) -> list[tuple[float, str, str]]:
    """Vertical lines the analysis puts on the plot's x axis: (x, label, colour)."""
    x = plan.spec.plot.x
    system = next(iter(plan.base.values()))
    c = system.component("Controller").parameters
    marks = []
    if x == "Disturbance.omega":
        wn = natural_frequencies(system)
        if math.isclose(wn["omega_n1"], wn["omega_n2"]):
            marks.append((wn["omega_n1"], f"ω_n1 = √(K_d/Λ_d) = ω_n2 = √k/τ = {wn['omega_n1']:.3g} rad/s", "k"))
        else:
            marks.append((wn["omega_n1"], f"ω_n1 = √(K_d/Λ_d) = {wn['omega_n1']:.3g} rad/s", "k"))
            marks.append((wn["omega_n2"], f"ω_n2 = √k/τ = {wn['omega_n2']:.3g} rad/s", "0.4"))
        cross = wn["omega_n2"] / math.sqrt(2)
        marks.append((cross, f"ω_n2/√2 = {cross:.3g} rad/s: the coupling stops attenuating", "C1"))
    if x == "Arm.payload_mass":
        kd = c.get("K_d", [100.0])
        kd = float(kd[2] if isinstance(kd, list) else kd)
        m_star = float(c["c_sig"]) * kd / GRAVITY
        marks.append((m_star, f"m g / K_d = c_sig at m = {m_star:.3g} kg: the phase stops", "C1"))
    return marks


def _axis_label(plan: Plan, key: str) -> str:
    """``Disturbance.omega [rad/s]``: the axis key with the FMU's unit and description."""
    axis = next(a for a in plan.spec.axes if a.key == key)
    c = next(iter(plan.base.values())).component(axis.component)
    variables = _variables(plan.fmu_dir, c.fmu)
    v = variables.get(axis.parameter) or variables.get(f"{axis.parameter}[{axis.index or 1}]")
    unit = f" [{v.unit}]" if v is not None and v.unit else ""
    return f"{key}{unit}: {v.description}" if v is not None and v.description else f"{key}{unit}"


def plot_sweep(plan: Plan, rows: list[dict], path: Path) -> Path:
    """The plot of :func:`sweep_figure` saved as a PNG at ``path``."""
    from co_sim.figures import _save

    return _save(sweep_figure(plan, rows), path)


def sweep_figure(plan: Plan, rows: list[dict]) -> object:
    """Each y metric against the x axis, one series per scheme (and per value of the other axes);
    the analysis marks and the band beyond its threshold within the swept range (a matplotlib Figure)."""
    from co_sim.figures import COLORS, _plt

    plt = _plt()
    spec, ps = plan.spec, plan.spec.plot
    others = [k for k in spec.axis_keys if k != ps.x]
    theory = (
        ps.x == "Disturbance.omega"
        and all(s.component("Controller").parameters.get("law") == "inverse_dynamics" for s in plan.base.values())
        and set(plan.schemes) >= {"proposed", "conventional"}
    )
    n_panels = len(ps.y) + (1 if ps.ratio else 0)
    fig, axes = plt.subplots(n_panels, 1, figsize=(8, 2.6 * n_panels + 0.8), sharex=True, squeeze=False)
    axes = axes[:, 0]
    groups: dict[tuple, list[dict]] = {}
    for row in rows:
        groups.setdefault((row["scheme"], *(json.dumps(row[k]) for k in others)), []).append(row)
    line = spec.method == "grid" and len(groups) <= 12
    for key, group in groups.items():
        scheme = key[0]
        label = scheme + "".join(f", {k} = {json.loads(v)}" for k, v in zip(others, key[1:]))
        ok = sorted((r for r in group if r["status"] == "ok"), key=lambda r: r[ps.x])
        xs = [r[ps.x] for r in ok]
        for ax, metric in zip(axes, ps.y):
            scale = METRIC_LABELS[metric][2]
            ys = [r[metric] * scale for r in ok]
            style = "o-" if line else "o"
            ax.plot(xs, ys, style, ms=3.5, lw=1.2, color=COLORS.get(scheme) if not others else None, label=label)
    failed = [r for r in rows if r["status"] != "ok"]
    for ax in axes[: len(ps.y)]:
        if failed:
            ax.plot(
                [r[ps.x] for r in failed],
                [0.0] * len(failed),
                "x",
                color="C3",
                transform=ax.get_xaxis_transform(),
                clip_on=False,
                label=f"{len(failed)} failed (status error / diverged)",
            )
    if theory:
        lo, hi = min(r[ps.x] for r in rows), max(r[ps.x] for r in rows)
        grid = np.geomspace(lo, hi, 200) if lo > 0 else np.linspace(lo, hi, 200)
        curves = {}
        for scheme, coupling in (("proposed", True), ("conventional", False)):
            system = plan.base[scheme]
            curves[scheme] = np.array([linear_rms_prediction(system, coupling, w, plan.rms_after) for w in grid])
            if "rms_tracking_error_m" in ps.y:
                ax = axes[ps.y.index("rms_tracking_error_m")]
                ax.plot(grid, curves[scheme] * 1e3, "--", lw=1, color=COLORS.get(scheme), label=f"{scheme}: eq. (17)")
        if ps.ratio:
            axes[-1].plot(
                grid, curves["proposed"] / curves["conventional"], "k--", lw=1, label="linear analysis, eq. (17)"
            )
    if ps.ratio:
        ax, metric = axes[-1], ps.y[0]
        by_point = {}
        for r in rows:
            if r["status"] == "ok":
                by_point.setdefault(r["point"], {})[r["scheme"]] = r
        pairs = sorted(
            (p["proposed"][ps.x], p["proposed"][metric] / p["conventional"][metric])
            for p in by_point.values()
            if "proposed" in p and "conventional" in p and p["conventional"][metric]
        )
        if pairs:
            ax.plot(*zip(*pairs), "o", ms=3.5, color="C0", label="co-simulation")
        ax.axhline(1.0, color="0.5", lw=0.8)
        ax.set(ylabel=f"proposed / conventional\n{METRIC_LABELS[metric][0]}")
    # The analysis marks hold for the base parameters: drawn only when no other axis sweeps the
    # Controller, and only inside the swept range; the band runs from the threshold (colour C1) to the
    # largest swept value, its label counting the swept values inside it.
    swept = sorted({r[ps.x] for r in rows})
    lo, hi = swept[0], swept[-1]
    theory_marks = [] if any(a.component == "Controller" for a in spec.axes) else reference_marks(plan)
    for mx, label, color in [*theory_marks, *((x, lb, "C2") for x, lb in ps.marks)]:
        if not lo <= mx <= hi:
            continue
        for i, ax in enumerate(axes):
            ax.axvline(mx, color=color, ls=":", lw=1.2, label=label if i == 0 else None)
        if color == "C1":
            inside = sum(1 for x in swept if x >= mx)
            band = f"beyond it: {ps.x} {mx:.3g} to {hi:.3g}, {inside} of {len(swept)} swept values"
            for i, ax in enumerate(axes):
                ax.axvspan(mx, hi, color="C1", alpha=0.08, lw=0, label=band if i == 0 else None)
    for ax, metric in zip(axes, ps.y):
        name, unit, _ = METRIC_LABELS[metric]
        if metric == "rms_tracking_error_m":
            name += f" (t > {plan.rms_after:g} s)"
        ax.set(ylabel=f"{name} [{unit}]")
    for ax in axes:
        ax.grid(True, which="both", alpha=0.4)
        if ps.log_x:
            ax.set_xscale("log")
    if ps.log_y:
        for ax in axes[: len(ps.y)]:
            ax.set_yscale("log")
    axes[0].legend(fontsize=7, loc="best")
    if ps.ratio:
        axes[-1].legend(fontsize=7, loc="best")
    axes[0].set_title(f"{spec.title}\n({plan.scenario_name}, {len(rows)} cases)", fontsize=10)
    axes[-1].set(xlabel=_axis_label(plan, ps.x))
    return fig


# --------------------------------------------------------------------------------------- benchmark


def bench_sweep(
    fmu_dir: str | Path = "build/fmus",
    cases: int = 8,
    scenario: str = "paper-bounded",
    workers: tuple[int, ...] = (1, 2),
    projected_workers: int = 64,
) -> dict:
    """Cases per second of a sweep on a LocalCluster of 1 and of 2 workers, and a projection.

    The cases: ``scenario``'s proposed scheme at ``cases`` disturbance frequencies (10 s simulated
    each for paper-bounded). Timed from submission to the last result, with the FMUs already loaded
    on every worker (loading is once per worker and reported apart). The projection to
    ``projected_workers`` uses the mean cost per case measured on the workers and the parallel
    efficiency measured with 2 workers.
    """
    from co_sim.fmu_build import build_fmus
    from co_sim.run import robots_of
    from co_sim.scenarios import load_scenario

    build_fmus(fmu_dir, robots=robots_of(load_scenario(scenario)), progress=lambda message: None)
    spec = spec_from_dict(
        {
            "scenario": scenario,
            "schemes": ["proposed"],
            "axes": {"Disturbance.omega": {"start": 0.5, "stop": 5.0, "num": cases}},
        },
        name="bench",
    )
    plan = plan_sweep(spec, fmu_dir)
    out: dict = {"scenario": scenario, "cases": cases, "simulated_s": plan.base["proposed"].stop_time, "runs": {}}
    for n in workers:
        with dask_client(workers=n) as client:
            loads = client.run(load_fmus, plan.system(plan.cases[0]), str(plan.fmu_dir))
            ours0, busy0 = sum(client.run(time.process_time).values()) + time.process_time(), _machine_busy_s()
            t0 = time.perf_counter()
            results = execute(client, plan, progress=False)
            wall = time.perf_counter() - t0
            ours = sum(client.run(time.process_time).values()) + time.process_time() - ours0
            others = max(0.0, _machine_busy_s() - busy0 - ours)
        bad = [r["error"] for r in results.values() if r["status"] != "ok"]
        if bad:
            raise RuntimeError(f"benchmark case failed: {bad[0]}")
        out["runs"][n] = {
            "wall_s": wall,
            "cases_per_s": cases / wall,
            "cost_per_case_s": float(np.mean([r["wall_s"] for r in results.values()])),
            "fmu_load_s": float(np.mean(list(loads.values()))),
            "sweep_cpu_cores": ours / wall,  # workers, scheduler and client
            "other_cpu_cores": others / wall,  # other processes on this machine meanwhile
        }
    first, last = out["runs"][workers[0]], out["runs"][workers[-1]]
    speedup = last["cases_per_s"] / first["cases_per_s"]
    efficiency = min(1.0, speedup / (workers[-1] / workers[0]))
    cost = first["cost_per_case_s"]  # one worker alone: the cost of a case itself
    out.update(
        speedup=speedup,
        efficiency=efficiency,
        cost_per_case_s=cost,
        projected_workers=projected_workers,
        projected_cases_per_hour=projected_workers * 3600.0 / cost * efficiency,
        ideal_cases_per_hour=projected_workers * 3600.0 / cost,
    )
    return out


def _machine_busy_s() -> float:
    """CPU seconds used on this machine (all cores; time stolen by a hypervisor included), via psutil."""
    import psutil

    t = psutil.cpu_times()
    return float(sum(getattr(t, f, 0.0) for f in ("user", "nice", "system", "irq", "softirq", "steal")))


def bench_lines(r: dict) -> list[str]:
    """The printed lines of ``dmp-cosim bench sweep``."""
    lines = [
        f"sweep of {r['cases']} cases, {r['scenario']} proposed, {r['simulated_s']:g} s simulated per case"
        " (1 ms steps), LocalCluster of worker processes:"
    ]
    runs = list(r["runs"].items())
    for i, (n, run) in enumerate(runs):
        speedup = run["cases_per_s"] / runs[0][1]["cases_per_s"]
        extra = f"   speed-up {speedup:.2f} x (target >= 1.7)" if i else ""
        lines.append(
            f"  {n} worker{'s' if n > 1 else ' '}: {run['cases_per_s']:6.3f} cases/s,"
            f" {run['cost_per_case_s']:.2f} s per case on a worker"
            f" (FMUs loaded once per worker: {run['fmu_load_s']:.2f} s){extra}"
        )
        if "sweep_cpu_cores" in run:
            lines.append(
                f"             CPU: the sweep {run['sweep_cpu_cores']:.2f} cores, other processes on this machine"
                f" {run['other_cpu_cores']:.2f} cores ({os.cpu_count()} cores here)"
            )
    lines.append(
        f"  {r['projected_workers']} workers (projected from {r['cost_per_case_s']:.2f} s per case and the"
        f" {100 * r['efficiency']:.0f} % parallel efficiency measured): {r['projected_cases_per_hour']:,.0f}"
        f" cases per hour (ideal {r['ideal_cases_per_hour']:,.0f})"
    )
    return lines
