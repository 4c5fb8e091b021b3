"""The variables of an FMU's modelDescription (as fmpy reads it) by FMI 2.0's scalar names, in both standards.

An FMI 3.0 array ``p`` of 3 is seen as its elements ``p[1]`` .. ``p[3]`` (:class:`ElementVariable`: the
array's value reference, the element's position), so a system, its connections, a plan and the result
columns are the same whichever standard the FMU follows (``co_sim.simulation.fmu_instance``, ``driver``,
``crosscheck``).
"""

from __future__ import annotations

#: FMI 3.0's variable types in FMI 2.0's words (the words of the checks and of the messages)
FMI2_TYPES = {"Float64": "Real", "Float32": "Real", "Int32": "Integer", "Boolean": "Boolean", "String": "String"}


class ElementVariable:
    """One element of an FMI 3.0 variable (``p[2]`` of the array ``p``), as FMI 2.0 would declare it:
    its array's value reference and its position there (``element``), the array's ``size``."""

    def __init__(self, variable, index: int, size: int, array: bool) -> None:
        self.variable = variable
        self.name = f"{variable.name}[{index + 1}]" if array else variable.name
        self.type = FMI2_TYPES.get(variable.type, variable.type)
        self.causality = variable.causality
        self.variability = variable.variability
        self.initial = variable.initial
        self.valueReference = variable.valueReference
        self.element = index
        self.size = size
        self.min, self.max = variable.min, variable.max
        self.unit = getattr(variable, "unit", None)
        self.description = variable.description
        starts = str(variable.start).split() if variable.start not in (None, "") else []
        self.start = starts[index] if index < len(starts) and variable.type != "String" else variable.start


def array_size(variable) -> int:
    """The number of elements of an FMI 3.0 variable (1 for a scalar); fixed sizes only."""
    size = 1
    for dimension in getattr(variable, "dimensions", []) or []:
        if dimension.start is None:
            raise ValueError(f"{variable.name}: an array sized by a structural parameter is not supported")
        size *= int(dimension.start)
    return size


def scalar_variables(description) -> dict:
    """{scalar name: variable} of a modelDescription: FMI 2.0's ScalarVariables, or FMI 3.0's variables with
    each array as its elements ``name[1]`` .. (:class:`ElementVariable`); the independent variable left out."""
    if not str(description.fmiVersion).startswith("3"):
        return {v.name: v for v in description.modelVariables}
    out = {}
    for v in description.modelVariables:
        if v.causality == "independent":
            continue
        array = bool(getattr(v, "dimensions", None))
        size = array_size(v)
        for i in range(size):
            element = ElementVariable(v, i, size, array)
            out[element.name] = element
    return out
