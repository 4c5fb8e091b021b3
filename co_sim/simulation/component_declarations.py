"""The declared variables of a component's FMU, known in the master process before any FMU runs.

The project's FMUs (by model name, from ``fmu_sources.interface.catalogue``: ``CoupledDmp``,
``Disturbance``, ``GoalStep``, ``CoupledDmpController_<robot>``, ``Arm_<robot>``) have their cores'
declarations (``fmu_sources.interface.declarations``): types, sizes, bounds, choices, exactly what
the FMU checks. Any other FMU given as a ``.fmu`` path has what its modelDescription states (types,
sizes, min and max; no choices). So a system's parameter values are checked
(``fmu_sources.interface.checks.check_value``) before a co-simulation starts.
"""

from __future__ import annotations

from dataclasses import replace
from functools import cache
from pathlib import Path

from fmu_sources.interface import catalogue
from fmu_sources.interface.declarations import Variable


@cache
def _core_declarations(fmu: str) -> tuple[Variable, ...] | None:
    """The declarations of a catalogue FMU by model name (its core's), None for another name."""
    if fmu not in {entry.model_name for entry in catalogue.all_fmus()}:
        return None
    entry = catalogue.fmu(fmu)
    core = entry.core_class()
    return tuple(core.declarations(entry.robot) if entry.robot else core.declarations())


@cache
def _file_declarations(path: str, mtime: float) -> tuple[Variable, ...]:
    """The parameters and inputs of the FMU file at ``path`` as its modelDescription states them:
    ``p[1]``, ``p[2]``, ... grouped into a vector ``p`` with the bounds of its first element."""
    from fmpy import read_model_description

    from co_sim.simulation.fmu_instance import element_declaration

    variables = [v for v in read_model_description(path).modelVariables if v.causality in ("parameter", "input")]
    names = {v.name for v in variables}
    out: dict[str, Variable] = {}
    for var in variables:
        decl = element_declaration(var)
        base, bracket, _ = var.name.partition("[")
        if bracket and base not in names:
            size = sum(name.startswith(f"{base}[") for name in names)
            out.setdefault(base, replace(decl, name=base, size=size))
        else:
            out[var.name] = decl
    return tuple(out.values())


def fmu_declarations(fmu: str) -> tuple[Variable, ...] | None:
    """The declared variables of a component's ``fmu`` (a model name or a ``.fmu`` path), None when unknown
    (a model name that is not the project's, a path to no file: the FMU itself is then the check)."""
    if fmu.endswith(".fmu"):
        path = Path(fmu)
        if not path.is_file():
            return None
        try:
            return _file_declarations(str(path.resolve()), path.stat().st_mtime)
        except Exception as err:  # not a zip, no modelDescription.xml, a malformed one
            raise ValueError(f"FMU {fmu!r}: cannot read its modelDescription: {type(err).__name__}: {err}") from None
    return _core_declarations(fmu)
