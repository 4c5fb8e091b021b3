"""A co-simulation system: components (an FMU and parameter values) and connections by name.

Buildable in Python or loadable from TOML::

    stop_time = 10.0
    step_size = 0.001
    connections = [["Arm.q[1..3]", "Controller.q[1..3]"], ["Controller.tau[1..3]", "Arm.tau[1..3]"]]

    [components.Arm]
    fmu = "Arm_cartesian3"              # a built FMU's model name (build/fmus/<name>.fmu) or a path
    parameters = { q0 = [0.0, -0.2, -0.2] }

Events set inputs that no connection feeds at given times (a goal moved during the motion)::

    [[events]]
    time = 2.0                          # s: applied at the first communication point t_k >= time
    set = { "Controller.g" = [0.45, -0.1, 0.45] }

Connections go from an output to an input; a vector is written ``p[1..3]`` (or ``p[2]`` for one
element). Parameter values are numbers, booleans, strings or lists (vectors), each checked against
the declaration of its FMU's parameter (``co_sim.simulation.component_declarations``, the generic check
``fmu_sources.interface.checks.check_value``) when the system is read and when overrides are applied: a Boolean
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

from co_sim.simulation.component_declarations import fmu_declarations
from fmu_sources.interface import catalogue
from fmu_sources.interface.checks import check_value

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
class Event:
    """At ``time`` (s) the inputs ``values`` {"Component.input": value} take their values: from the first
    communication point t_k >= time on (t_k = k h, k = ceil(time / h) up to rounding), held after."""

    time: float
    values: dict

    def step_index(self, step_size: float) -> int:
        """k of the first communication point t_k = k h at or after ``time`` (within 1e-9 h)."""
        return max(0, math.ceil(self.time / step_size - 1e-9))


@dataclass(frozen=True)
class System:
    components: tuple[Component, ...]
    connections: tuple[Connection, ...]
    stop_time: float = 10.0
    step_size: float = 1e-3
    events: tuple[Event, ...] = ()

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


#: keys of a system document, of each of its [components.<name>] tables and of each [[events]] table
SYSTEM_KEYS = {"components", "connections", "stop_time", "step_size", "events"}
COMPONENT_KEYS = {"fmu", "parameters"}
EVENT_KEYS = {"time", "set"}


def check_keys(where: str, table: dict, allowed: set[str]) -> None:
    """ValueError naming ``where`` and the first key of ``table`` not in ``allowed`` (a typo is never ignored)."""
    extra = sorted(set(table) - allowed)
    if extra:
        raise ValueError(f"{where}: unknown key {extra[0]!r}; allowed: {', '.join(sorted(allowed))}")


def _check_model(where: str, model_name: str) -> None:
    """ValueError naming ``where`` when ``model_name`` is not an FMU of :mod:`fmu_sources.interface.catalogue`."""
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
        system = System(tuple(components), tuple(connections), stop_time=float(stop_time), step_size=float(step_size))
    except ValueError as err:
        raise ValueError(f"{where}: {err}") from None
    events = doc.get("events", [])
    if not isinstance(events, list):
        raise ValueError(f"{where}: events must be a list of [[events]] tables, got {events!r}")
    checked = tuple(checked_event(system, event, f"{where}: events[{i}]") for i, event in enumerate(events))
    return replace(system, events=checked)


def checked_event(system: System, table, where: str) -> Event:
    """An [[events]] table (keys ``time``, ``set``) checked against ``system``: 0 <= time <= stop_time;
    each key of ``set`` an input of its component's FMU that no connection feeds, its value checked
    against the input's declaration (:func:`checked_value`). ValueError naming ``where`` and the key."""
    if not isinstance(table, dict):
        raise ValueError(f"{where}: an event is a table with time and set, got {table!r}")
    check_keys(where, table, EVENT_KEYS)
    if "time" not in table or "set" not in table:
        raise ValueError(f"{where}: an event needs both time (s) and set (a table of inputs)")
    time, values = table["time"], table["set"]
    if isinstance(time, bool) or not isinstance(time, (int, float)) or not (0.0 <= time <= system.stop_time):
        allowed = f"a number of seconds from 0 to stop_time = {system.stop_time:g}"
        raise ValueError(f"{where}: time must be {allowed}, got {time!r}")
    if not isinstance(values, dict) or not values:
        raise ValueError(f"{where}: set must be a table of 'Component.input' = value, got {values!r}")
    fed = {split_endpoint(c.target) for c in system.connections}
    checked = {}
    for key, value in values.items():
        try:
            name, variable = split_endpoint(key)
            component = system.component(name)
        except ValueError as err:
            raise ValueError(f"{where}: {err}") from None
        base = variable.partition("[")[0]
        declarations = fmu_declarations(component.fmu)
        if declarations is not None:
            inputs = [d.name for d in declarations if d.causality == "input"]
            if base not in inputs:
                raise ValueError(f"{where}: {key}: {component.fmu} has no input {base!r}; inputs: {', '.join(inputs)}")
        if any(c == name and v.partition("[")[0] == base for c, v in fed):
            raise ValueError(f"{where}: {key} is fed by a connection: an event sets only an unconnected input")
        checked[key] = checked_value(component, variable, value, where)
    return Event(float(time), checked)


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
    declaration of its FMU's parameter and returned as plain data (a vector as a list of floats). An
    input's start value is set the same way (the goal ``g`` of the controller, an input).

    From the command line (``where`` is :data:`SET`) a Boolean may be 1 or 0. Unchanged when the FMU's
    declarations are unknown (then the FMU checks it). ValueError naming ``where``, the key, the value
    and what is allowed; an unknown parameter too.
    """
    declarations = fmu_declarations(component.fmu)
    if declarations is None:
        return value
    here = f"{where}: {component.name}.{parameter}"
    declared = {d.name: d for d in declarations if d.causality == "parameter"}
    declared.update({d.name: d for d in declarations if d.causality == "input" and d.name not in declared})
    base, bracket, index = parameter.partition("[")
    decl = declared.get(base)
    if decl is None:
        parameters = ", ".join(d.name for d in declarations if d.causality == "parameter")
        raise ValueError(f"{here}: {component.fmu} has no parameter {base!r}; parameters: {parameters}")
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
