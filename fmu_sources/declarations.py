"""Modelica-style variable declarations shared by the cores and the FMU skins.

Part of the bottom layer (with ``units`` and ``checks``) that ``plant`` and the cores share; the
cores, the skins (``fmu_sources.slaves``) and ``co_sim`` build on it (see ``fmu_sources``).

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


def vector(name: str, causality: Causality, size: int, description: str, unit: str = "1", start=0.0, units=()):
    """A Real vector declaration ``name[1..size]``."""
    start = tuple(float(s) for s in start) if isinstance(start, (tuple, list)) else float(start)
    return Variable(name, causality, description, unit, start, "Real", size, tuple(units))


def real(name: str, causality: Causality, description: str, unit: str = "1", start: float = 0.0) -> Variable:
    return Variable(name, causality, description, unit, float(start))


def integer(name: str, description: str, start: int = 0) -> Variable:
    return Variable(name, "parameter", description, "1", int(start), "Integer")


def boolean(name: str, description: str, start: bool = False) -> Variable:
    return Variable(name, "parameter", description, "1", bool(start), "Boolean")


def string(name: str, description: str, start: str = "") -> Variable:
    return Variable(name, "parameter", description, "1", str(start), "String")
