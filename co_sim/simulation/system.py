"""A co-simulation system: components (an FMU and parameter values) and connections by name.

Buildable in Python or loadable from TOML::

    stop_time = 10.0
    step_size = 0.001
    connections = [["Arm.q[1..3]", "Controller.q[1..3]"], ["Controller.tau[1..3]", "Arm.tau[1..3]"]]

    [components.Arm]
    fmu = "Arm_cartesian3"              # a built FMU's model name (build/fmus/<name>.fmu) or a path
    parameters = { q0 = [0.0, -0.2, -0.2] }

Connections go from an output to an input; a vector is written ``p[1..3]`` (or ``p[2]`` for one
element). Parameter values are numbers, booleans, strings or lists (vectors), each checked against
the declaration of its FMU's parameter (``co_sim.simulation.declarations``, the generic check
``fmu_sources.checks.check_value``) when the system is read and when overrides are applied: a Boolean
is true or false (on the command line also 1 or 0), an Integer integral, a vector a list of its size
or one number for every element, every value within its declared bounds; an error names the source
(the file, or --set), the key, the value and what is allowed.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from co_sim.simulation.declarations import fmu_declarations
from fmu_sources import catalogue
from fmu_sources.checks import check_value

#: the source of command-line values, ``--set``: there a Boolean may also be written 1 or 0
SET = "--set"
_ENDPOINT = re.compile(r"^(?P<component>[A-Za-z_]\w*)\.(?P<variable>[A-Za-z_]\w*(\[\d+(\.\.\d+)?\])?)$")


@dataclass(frozen=True)
class Component:
    """One FMU instance of the system."""

    name: str
    fmu: str  # model name of a built FMU, or a path to a .fmu file
    parameters: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Connection:
    """output ``source`` ("Component.var[1..3]") feeds input ``target``."""

    source: str
    target: str

    def endpoints(self) -> tuple[tuple[str, str], tuple[str, str]]:
        return split_endpoint(self.source), split_endpoint(self.target)


@dataclass(frozen=True)
class System:
    components: tuple[Component, ...]
    connections: tuple[Connection, ...]
    stop_time: float = 10.0
    step_size: float = 1e-3

    def __post_init__(self) -> None:
        names = [c.name for c in self.components]
        if len(set(names)) != len(names):
            raise ValueError(f"component names must be unique, got {names}")
        check_times(self.stop_time, self.step_size)
        for connection in self.connections:
            for component, _ in connection.endpoints():
                if component not in names:
                    raise ValueError(
                        f"connection {connection.source} -> {connection.target}: no component {component!r}"
                    )

    @property
    def steps(self) -> int:
        """The number of communication steps: round(stop_time / step_size), >= 1."""
        return int(round(self.stop_time / self.step_size))

    def component(self, name: str) -> Component:
        for c in self.components:
            if c.name == name:
                return c
        raise ValueError(f"no component {name!r}; components: {', '.join(c.name for c in self.components)}")

    def with_parameters(self, overrides: dict[str, object], where: str = SET) -> System:
        """A copy with ``{"Component.parameter": value}`` applied, each value checked
        (:func:`checked_value`); ``where`` names the overrides' source in an error."""
        components = {c.name: dict(c.parameters) for c in self.components}
        for key, value in overrides.items():
            try:
                component, parameter = split_endpoint(key)
                target = self.component(component)
            except ValueError as err:
                raise ValueError(f"{where}: {err}") from None
            components[component][parameter] = checked_value(target, parameter, value, where)
        return replace(self, components=tuple(replace(c, parameters=components[c.name]) for c in self.components))


def split_endpoint(text: str) -> tuple[str, str]:
    """ "Arm.q[1..3]" -> ("Arm", "q[1..3]"); ValueError naming the text when malformed."""
    match = _ENDPOINT.match(text.strip())
    if not match:
        raise ValueError(f"{text!r} is not 'Component.variable' (vectors as 'p[1..3]')")
    return match["component"], match["variable"]


#: keys of a system document, and of each of its [components.<name>] tables
SYSTEM_KEYS = {"components", "connections", "stop_time", "step_size"}
COMPONENT_KEYS = {"fmu", "parameters"}


def check_keys(where: str, table: dict, allowed: set[str]) -> None:
    """ValueError naming ``where`` and the first key of ``table`` not in ``allowed`` (a typo is never ignored)."""
    extra = sorted(set(table) - allowed)
    if extra:
        raise ValueError(f"{where}: unknown key {extra[0]!r}; allowed: {', '.join(sorted(allowed))}")


def _check_model(where: str, model_name: str) -> None:
    """ValueError naming ``where`` when ``model_name`` is not an FMU of :mod:`fmu_sources.catalogue`."""
    try:
        catalogue.fmu(model_name)
    except ValueError as err:
        raise ValueError(f"{where}: {err} (or a path to a .fmu file)") from None


def system_from_dict(doc: dict, base: Path | None = None, where: str = "system") -> System:
    """A :class:`System` from a parsed TOML document (keys: components, connections, stop_time, step_size).

    ``where`` (the file) starts the error messages; an unknown key is an error."""
    check_keys(where, doc, SYSTEM_KEYS)
    if "components" not in doc or not isinstance(doc["components"], dict):
        raise ValueError(f"{where}: a system needs a [components.<name>] table per component")
    components = []
    for name, table in doc["components"].items():
        if not isinstance(table, dict):
            raise ValueError(f"{where}: components.{name} must be a table, got {table!r}")
        check_keys(f"{where}: components.{name}", table, COMPONENT_KEYS)
        if "fmu" not in table:
            raise ValueError(f"{where}: component {name!r} has no 'fmu'")
        fmu = str(table["fmu"])
        if fmu.endswith(".fmu") and base is not None and not Path(fmu).is_absolute():
            fmu = str(base / fmu)
        elif not fmu.endswith(".fmu"):
            _check_model(f"{where}: components.{name}.fmu", fmu)
        table_parameters = table.get("parameters", {})
        if not isinstance(table_parameters, dict):
            raise ValueError(f"{where}: components.{name}.parameters must be a table, got {table_parameters!r}")
        component = Component(name, fmu)
        parameters = {k: checked_value(component, k, v, where) for k, v in table_parameters.items()}
        components.append(replace(component, parameters=parameters))
    connections = []
    for item in doc.get("connections", []):
        if not (isinstance(item, list) and len(item) == 2):
            raise ValueError(f"{where}: a connection is [source, target], got {item!r}")
        connections.append(Connection(str(item[0]), str(item[1])))
    stop_time, step_size = doc.get("stop_time", 10.0), doc.get("step_size", 1e-3)
    try:
        check_times(stop_time, step_size)
        return System(tuple(components), tuple(connections), stop_time=float(stop_time), step_size=float(step_size))
    except ValueError as err:
        raise ValueError(f"{where}: {err}") from None


def check_times(stop_time: float, step_size: float) -> None:
    """0 < step_size <= stop_time < inf (s): at least one step (a fixed-step run of stop_time / step_size steps)."""
    for key, value in (("stop_time", stop_time), ("step_size", step_size)):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{key} must be a number of seconds > 0, got {value!r}")
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{key} must be a finite number of seconds > 0, got {value!r}")
    if step_size > stop_time:
        raise ValueError(f"step_size = {step_size:g} s is longer than stop_time = {stop_time:g} s: no step to run")


def load_system(path: str | Path) -> System:
    path = Path(path)
    return system_from_dict(read_toml(path), base=path.parent, where=str(path))


def read_toml(path: Path) -> dict:
    if not path.is_file():
        raise ValueError(f"file not found: {path}")
    try:
        return tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"{path}: {err}") from None


def checked_value(component: Component, parameter: str, value, where: str):
    """``value`` for ``component``'s ``parameter`` (a name, or one element ``p[i]``), checked against the
    declaration of its FMU's parameter and returned as plain data (a vector as a list of floats).

    From the command line (``where`` is :data:`SET`) a Boolean may be 1 or 0. Unchanged when the FMU's
    declarations are unknown (then the FMU checks it). ValueError naming ``where``, the key, the value
    and what is allowed; an unknown parameter too.
    """
    declarations = fmu_declarations(component.fmu)
    if declarations is None:
        return value
    here = f"{where}: {component.name}.{parameter}"
    declared = {d.name: d for d in declarations if d.causality == "parameter"}
    base, bracket, index = parameter.partition("[")
    decl = declared.get(base)
    if decl is None:
        raise ValueError(f"{here}: {component.fmu} has no parameter {base!r}; parameters: {', '.join(declared)}")
    if bracket:
        if not (index[:-1].isdigit() and 1 <= int(index[:-1]) <= decl.size):
            raise ValueError(f"{here}: {base} has {decl.size or 'no'} elements: give {base} or {base}[1] ... [n]")
        decl = replace(decl, name=parameter, size=0)
    if where == SET and decl.kind == "Boolean" and type(value) is int and value in (0, 1):
        value = bool(value)
    checked = check_value(decl, value, here)
    return checked.tolist() if isinstance(checked, np.ndarray) else checked


def parse_assignment(text: str) -> tuple[str, object]:
    """ "Controller.K_d=[200, 200, 200]" -> ("Controller.K_d", [200, 200, 200]): the value read as TOML
    (true, false, numbers, lists, quoted strings), a bare word as a string; checked when applied
    (:meth:`System.with_parameters`)."""
    key, sep, raw = text.partition("=")
    if not sep:
        raise ValueError(f"--set expects Component.parameter=value, got {text!r}")
    split_endpoint(key)
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return key.strip(), value
