"""Sweep specs: the TOML of a sweep, read and validated.

A sweep spec (TOML) names a scenario, the schemes to compare and parameter axes::

    title = "payload mass, proposed against conventional"
    scenario = "experiment-payload"         # a shipped scenario or a scenario TOML (relative to the spec)
    schemes = ["proposed", "conventional"]   # default: every scheme of the scenario
    stop_time = 20.0                         # optional: overrides the scenario's
    rms_after = 12.0                         # RMS of |e_t| over t > rms_after (default 0.6 stop_time)

    [set]                                    # optional: fixed overrides for every case
    "Disturbance.sine_F0" = [0.0, 0.0, 0.0]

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

An axis, a ``[set]`` key or a plot key that is wrong is a ValueError naming it. The values (of
``[set]``, of each axis: its values, a grid's start and stop, a random range's low and high) are
checked against their parameters' declarations by :func:`check_values` once the scenario is known,
by the same rules as a scenario's and ``--set``'s (a number sets every element of a vector).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from co_sim.simulation.system import System, check_keys, read_toml, split_endpoint

#: the shipped specs (package data: co_sim/sweep/specs/*.toml)
SWEEP_DIR = Path(__file__).parent / "specs"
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

_TOP_KEYS = {"title", "scenario", "schemes", "stop_time", "rms_after", "set", "sampling", "axes", "plot"}
_SAMPLING_KEYS = {"method", "samples", "seed"}
_PLOT_KEYS = {"x", "y", "log_x", "log_y", "ratio", "marks"}
_AXIS_KEYS = {"values", "start", "stop", "num", "scale", "low", "high"}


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
    source: str = ""  # the spec's file, named in the errors of its values (else its name)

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
    check_keys(where, table, allowed)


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


def check_values(spec: SweepSpec, system: System) -> None:
    """Every ``[set]`` value and every axis value checked against its parameter's declaration in
    ``system`` (:meth:`~co_sim.simulation.system.System.with_parameters`): an axis's values, a grid's
    start and stop, a random range's low and high (the points between lie within the same bounds).
    ValueError naming the spec's file, the key, the value and what is allowed."""
    where = spec.source or spec.name
    system.with_parameters(spec.fixed, where=f"{where}: set")
    for axis in spec.axes:
        if axis.values is not None:
            values = list(axis.values)
        elif axis.low is not None:
            values = [axis.low, axis.high]
        else:
            values = [axis.start, axis.stop]
        for value in values:
            system.with_parameters({axis.key: value}, where=f"{where}: axes")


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
    return replace(spec_from_dict(read_toml(path), name=path.stem, base=path.parent), source=str(path))
