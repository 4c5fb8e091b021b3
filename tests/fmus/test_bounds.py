"""Bounds declared once (issue 13, point 2): in the declarations, in every modelDescription, in the FMU.

Each parameter's min/max in the built modelDescriptions equals its declaration; every Real and Integer
parameter has a bound or says why it has none; a value just outside each bound (and a String outside
its choices) is refused by the FMU at exitInitializationMode, through fmpy's simulate_fmu with start
values, with a message naming the variable and the value.
"""

from __future__ import annotations

import math
from dataclasses import replace

import fmpy
import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException

from co_sim.simulation.component_declarations import fmu_declarations
from fmu_sources.interface import catalogue
from fmu_sources.interface.checks import check_value
from fmu_sources.interface.declarations import Variable, real
from tests.fmu_fixtures import build_all

MODELS = tuple(entry.model_name for entry in catalogue.fmus())  # every FMU of the catalogue


@pytest.fixture(scope="module")
def unzipped(tmp_path_factory) -> dict[str, str]:
    built = build_all()
    root = tmp_path_factory.mktemp("unzipped")
    return {name: extract(str(built[name]), unzipdir=str(root / name)) for name in MODELS}


def parameters(model: str) -> list[Variable]:
    return [d for d in fmu_declarations(model) if d.causality == "parameter"]


def _number(text: str | None, kind: str):
    if text is None:
        return None
    return int(text) if kind == "Integer" else float(text)


@pytest.mark.parametrize("model", MODELS)
def test_the_model_description_carries_the_declared_bounds(unzipped, model):
    variables = {v.name: v for v in read_model_description(unzipped[model]).modelVariables}
    seen = 0
    for decl in parameters(model):
        for name in decl.element_names():
            var = variables[name]
            assert var.type == decl.kind, name
            if decl.kind not in ("Real", "Integer"):
                assert var.min is None and var.max is None, name
                continue
            assert _number(var.min, decl.kind) == decl.min, name
            assert _number(var.max, decl.kind) == decl.max, name
            nominal = None if decl.kind == "Integer" else decl.nominal
            assert _number(var.nominal, "Real") == nominal, name
            start = _number(var.start, decl.kind)
            check_value(replace(decl, name=name, size=0), start)  # the start lies within the bounds
            seen += 1
    assert seen > 0


@pytest.mark.parametrize("model", MODELS)
def test_every_number_parameter_is_bounded_or_says_why_not(model):
    for decl in parameters(model):
        if decl.kind in ("Real", "Integer"):
            bounded = decl.min is not None or decl.max is not None
            assert bounded or len(decl.unbounded) > 10, decl.name
            assert not (bounded and decl.unbounded), f"{decl.name}: bounded and 'unbounded' at once"
        if decl.kind == "String" and decl.choices:
            assert decl.start in decl.choices, decl.name


def test_a_parameter_without_bounds_or_reason_cannot_be_declared():
    with pytest.raises(ValueError, match="x: give min/max or say why it is unbounded"):
        real("x", "parameter", "a gain")
    assert real("x", "input", "an input").min is None  # inputs and outputs need none


def _outside(decl: Variable) -> list[object]:
    """Values just outside each bound of ``decl`` (the limit itself for an exclusive bound)."""
    out = []
    if decl.kind == "Integer":
        if decl.min is not None:
            out.append(int(decl.min) - 1)
        if decl.max is not None:
            out.append(int(decl.max) + 1)
        return out
    if decl.min is not None:
        out.append(float(decl.min) if decl.min_exclusive else float(np.nextafter(decl.min, -math.inf)))
    if decl.max is not None:
        out.append(float(decl.max) if decl.max_exclusive else float(np.nextafter(decl.max, math.inf)))
    return out


def _cases() -> list[tuple[str, str, object]]:
    cases = []
    for model in MODELS:
        for decl in parameters(model):
            name = decl.element_names()[-1]  # the last element of a vector: not the first by chance
            if decl.kind == "String" and decl.choices:
                cases.append((model, name, "not-a-choice"))
            for value in _outside(decl):
                cases.append((model, name, value))
    return cases


CASES = _cases()


def test_every_bound_has_a_case():
    """Every bounded parameter of every FMU is tried: 2 sides where there are 2."""
    counted = {(m, n) for m, n, _ in CASES}
    for model in MODELS:
        for decl in parameters(model):
            if decl.min is not None or decl.max is not None or decl.choices:
                assert (model, decl.element_names()[-1]) in counted


@pytest.mark.parametrize(("model", "name", "value"), CASES, ids=[f"{m}-{n}={v!r}" for m, n, v in CASES])
def test_a_value_just_outside_a_bound_is_refused_by_the_fmu_naming_it(unzipped, model, name, value):
    messages: list[str] = []

    def logger(component, instance, status, category, message):
        messages.append(message.decode())

    with pytest.raises(FMICallException, match="fmi2ExitInitializationMode"):
        fmpy.simulate_fmu(unzipped[model], start_values={name: value}, stop_time=1e-3, logger=logger)
    refused = [m for m in messages if m.startswith("bad parameter")]
    assert refused, messages
    assert f"{name} must be" in refused[0] and f"got {value!r}" in refused[0], refused[0]


@pytest.mark.parametrize("model", ("CoupledDmp", "Arm_cartesian3"))
def test_a_value_on_an_inclusive_bound_is_accepted(unzipped, model):
    """The other side of the line: the limit of an inclusive bound is a valid start value."""
    decl = next(d for d in parameters(model) if d.min is not None and not d.min_exclusive and d.kind == "Real")
    name = decl.element_names()[-1]
    rows = fmpy.simulate_fmu(unzipped[model], start_values={name: float(decl.min)}, stop_time=2e-3)
    assert len(rows) >= 2
