"""Modelica-style variable declarations shared by the cores and the FMU skins.

Part of the bottom layer (with ``units`` and ``checks``) that ``plant`` and the cores share; the
cores, the skins (``fmu_sources.skins``) and ``co_sim`` build on it (see ``fmu_sources``).

A core (arm, controller, disturbance, reference generator) declares its parameters, inputs and
outputs as a list of :class:`Variable`. The FMU skin turns each into FMI scalar variables
(vectors become ``name[1]``, ``name[2]``, ... as in Modelica) with its unit and description;
the core never imports an FMI package.

Core protocol (what a skin calls; every core follows it):

* ``Core.declarations(...) -> list[Variable]``: parameters, inputs and outputs;
* ``Core(params)``: build from a dict {base name: value} (vectors as numpy arrays), raising
  ``ValueError`` that names the parameter and its value when one is bad;
* ``core.outputs(t, u, y)``: write the outputs at time t for inputs u (flat float arrays in
  declaration order, vectors expanded) into y in place;
* ``core.step(t, h, u)``: advance the internal state over [t, t + h] with u held;
* ``core.get_state() -> list[float]`` / ``core.set_state(list)``: every internal state, JSON-able.

Bounds: every parameter declares what it accepts, once, and the generic check
``fmu_sources.interface.checks.check_value`` enforces it (in the cores, the FMUs and the CLI alike):

* ``min`` / ``max``: inclusive bounds of a Real or Integer (of every element of a vector); None: none.
  A strict bound x > min is ``min=m, min_exclusive=True`` (``max_exclusive`` likewise): the
  modelDescription carries the inclusive ``min = m`` that FMI 2 can say, the check refuses m itself;
* ``nominal``: the order of magnitude of a Real, written into the modelDescription;
* ``choices``: the values a String parameter may take (empty: any string);
* ``unbounded``: why a Real or Integer parameter has no bound at all (a position, a time, a phase):
  every such parameter says so, so a missing bound is never an oversight.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

Causality = Literal["parameter", "input", "output"]
Kind = Literal["Real", "Integer", "Boolean", "String"]


@dataclass(frozen=True)
class Variable:
    """One declared variable (a scalar, or a vector of ``size`` elements when ``size`` > 0)."""

    name: str
    causality: Causality
    description: str
    unit: str = "1"
    start: float | int | bool | str | tuple = 0.0
    kind: Kind = "Real"
    size: int = 0  # 0: scalar; n: vector name[1..n]
    units: tuple[str, ...] = ()  # per-element units of a vector whose elements differ (joints)
    min: float | None = None
    max: float | None = None
    min_exclusive: bool = False  # min itself refused: x > min (FMI's min stays inclusive)
    max_exclusive: bool = False  # max itself refused: x < max
    nominal: float | None = None
    choices: tuple[str, ...] = ()  # a String parameter's allowed values (empty: any)
    unbounded: str = ""  # why a Real/Integer parameter has neither min nor max

    def __post_init__(self) -> None:
        bounded = self.min is not None or self.max is not None
        if self.causality == "parameter" and self.kind in ("Real", "Integer") and not (bounded or self.unbounded):
            raise ValueError(f"parameter {self.name}: give min/max or say why it is unbounded")
        if self.choices and self.kind != "String":
            raise ValueError(f"{self.name}: choices are for String parameters")

    def element_names(self) -> list[str]:
        """FMI names: ``name`` for a scalar, ``name[1]`` ... ``name[n]`` for a vector."""
        if self.size == 0:
            return [self.name]
        return [f"{self.name}[{i}]" for i in range(1, self.size + 1)]

    def element_units(self) -> list[str]:
        if self.units:
            return list(self.units)
        return [self.unit] * max(self.size, 1)

    def element_starts(self) -> list:
        if self.size == 0:
            return [self.start]
        if isinstance(self.start, tuple):
            if len(self.start) != self.size:
                raise ValueError(f"{self.name}: start has {len(self.start)} entries for size {self.size}")
            return list(self.start)
        return [self.start] * self.size


def vector(
    name: str,
    causality: Causality,
    size: int,
    description: str,
    unit: str = "1",
    start=0.0,
    units=(),
    **bounds,
) -> Variable:
    """A Real vector declaration ``name[1..size]``; ``bounds``: min, max, min_exclusive, nominal, unbounded."""
    start = tuple(float(s) for s in start) if isinstance(start, (tuple, list)) else float(start)
    return Variable(name, causality, description, unit, start, "Real", size, tuple(units), **bounds)


def real(name: str, causality: Causality, description: str, unit: str = "1", start: float = 0.0, **bounds) -> Variable:
    """A Real scalar; ``bounds``: min, max, min_exclusive, max_exclusive, nominal, unbounded."""
    return Variable(name, causality, description, unit, float(start), **bounds)


def integer(name: str, description: str, start: int = 0, **bounds) -> Variable:
    """An Integer parameter; ``bounds``: min, max, unbounded."""
    return Variable(name, "parameter", description, "1", int(start), "Integer", **bounds)


def boolean(name: str, description: str, start: bool = False) -> Variable:
    return Variable(name, "parameter", description, "1", bool(start), "Boolean")


def string(name: str, description: str, start: str = "", choices: tuple[str, ...] = ()) -> Variable:
    """A String parameter, one of ``choices`` when given (else any string, e.g. a file name)."""
    return Variable(name, "parameter", description, "1", str(start), "String", choices=tuple(choices))
