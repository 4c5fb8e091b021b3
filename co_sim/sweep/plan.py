"""The case plan of a sweep: the spec made concrete on its scenario and the built FMUs.

The cases are the points of the axes (the grid, first axis slowest, or ``samples`` seeded draws)
times the schemes; every axis and ``[set]`` key is checked against the FMUs' parameters first.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, replace
from functools import cache
from pathlib import Path
from types import MappingProxyType

import numpy as np

from co_sim.simulation.system import System, split_endpoint
from co_sim.sweep.spec import SweepSpec, _bad, check_values

#: the most cases a sweep may have: each is a task on the scheduler and a row held on the client (~1 KB
#: with its result), and a million is already days of work at a LocalCluster's few cases per second
MAX_CASES = 1_000_000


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


def case_count(spec: SweepSpec, schemes: int) -> int:
    """The number of cases, from the axes' sizes (without making them): points x ``schemes``."""
    if spec.method == "grid":
        return math.prod(len(a.values) if a.values is not None else a.num for a in spec.axes) * schemes
    return spec.samples * schemes


def check_case_count(spec: SweepSpec, schemes: int) -> int:
    """:func:`case_count`; ValueError naming it and :data:`MAX_CASES` when larger (before any case is made)."""
    count = case_count(spec, schemes)
    if count > MAX_CASES:
        sizes = " x ".join(str(len(a.values) if a.values is not None else a.num) for a in spec.axes)
        points = sizes if spec.method == "grid" else f"{spec.samples} samples"
        raise ValueError(
            f"{spec.name}: {count:,} cases ({points} points x {schemes} schemes) is more than a sweep may have"
            f" ({MAX_CASES:,}): use fewer points or sampling.method = 'random'"
        )
    return count


def cases(spec: SweepSpec, schemes: tuple[str, ...]) -> list[Case]:
    """Every case, numbered point by point and, within a point, scheme by scheme."""
    check_case_count(spec, len(schemes))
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


def _variables(fmu_dir: Path, fmu: str) -> MappingProxyType:
    """Name -> fmpy ModelVariable of a component's FMU (read once per process)."""
    from co_sim.simulation.master import resolve_fmu

    return _model_variables(str(resolve_fmu(fmu, fmu_dir)))


@cache
def _model_variables(path: str) -> MappingProxyType:
    """Name -> fmpy ModelVariable of the FMU at ``path`` (read-only: the cache is shared)."""
    from fmpy import read_model_description

    return MappingProxyType({v.name: v for v in read_model_description(path).modelVariables})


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
    if variables[name].causality not in ("parameter", "input"):  # an input: its start value (the goal g)
        raise _bad(where, f"{c.fmu}.{parameter} is an {variables[name].causality}, not a parameter")
    if index is not None and not (size and 1 <= index <= size):
        raise _bad(where, f"{c.fmu}.{parameter} has {size or 'no'} elements, not [{index}]")


def plan_sweep(spec: SweepSpec, fmu_dir: str | Path = "build/fmus") -> Plan:
    """Check the spec against its scenario and the built FMUs; the system of every case."""
    from co_sim.simulation.master import check_system
    from co_sim.simulation.scenarios import load_scenario

    fmu_dir = Path(fmu_dir).resolve()
    scenario = load_scenario(spec.scenario)
    schemes = spec.schemes or tuple(scenario.schemes)
    for scheme in schemes:
        if scheme not in scenario.schemes:
            raise _bad(
                f"{spec.name}: schemes",
                f"scenario {scenario.name!r} has no scheme {scheme!r}; schemes: {', '.join(scenario.schemes)}",
            )
    check_case_count(spec, len(schemes))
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
    check_values(spec, scenario.system)
    stop_time = spec.stop_time or scenario.system.stop_time
    rms_after = spec.rms_after if spec.rms_after is not None else 0.6 * stop_time
    if not 0 <= rms_after < stop_time:
        raise _bad(f"{spec.name}: rms_after", f"must be in [0, stop_time = {stop_time}), got {rms_after}")
    base = {}
    for scheme in schemes:
        system = scenario.scheme_system(scheme, spec.fixed)
        try:
            base[scheme] = replace(system, stop_time=stop_time) if spec.stop_time else system
        except ValueError as err:
            raise _bad(f"{spec.name}: stop_time", str(err)) from None
        check_system(base[scheme], fmu_dir, where=f"{spec.name}: scheme {scheme!r}")
    return Plan(spec, scenario.name, tuple(schemes), base, cases(spec, tuple(schemes)), fmu_dir, rms_after)
