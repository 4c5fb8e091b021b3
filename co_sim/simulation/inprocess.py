"""The same system stepped in one process through the core objects, without FMI.

Same ordering as ``co_sim.simulation.master`` (state-only outputs, then feedthrough components, then the
inputs of the rest, then every step), same cores as inside the FMUs: the reference the
co-simulation is measured against (equal trajectories, and the cost of FMI in ``bench cosim``).
"""

from __future__ import annotations

import numpy as np

from co_sim.simulation.fmu_instance import expand_names
from co_sim.simulation.results import Results
from co_sim.simulation.system import System
from fmu_sources.interface import catalogue
from fmu_sources.interface.declarations import Variable
from plant.robots import load_robot


def core_of(fmu: str, params: dict):
    """(core, declarations, feedthrough) for a component's FMU model name, from its catalogue entry:
    the entry's core class (with its robot loaded, for a robot FMU); feedthrough as the slave declares."""
    entry = catalogue.fmu(fmu)
    params = {k: np.asarray(v, dtype=float) if isinstance(v, list) else v for k, v in params.items()}
    core, feedthrough = entry.core_class(), entry.skin_class().feedthrough
    if entry.robot:
        robot = load_robot(entry.robot)
        return core(robot, params), core.declarations(robot), feedthrough
    return core(params), core.declarations(), feedthrough


def _names(decls: list[Variable], causality: str) -> list[str]:
    return [n for d in decls if d.causality == causality for n in d.element_names()]


class _Node:
    def __init__(self, name: str, fmu: str, params: dict) -> None:
        self.name = name
        self.core, decls, self.feedthrough = core_of(fmu, params)
        self.input_names = _names(decls, "input")
        self.output_names = _names(decls, "output")
        self.u = np.zeros(len(self.input_names))
        self.y = np.zeros(len(self.output_names))
        starts = [s for d in decls if d.causality == "input" for s in d.element_starts()]
        self.u[:] = starts
        offset = 0
        for d in decls:  # an input named among the parameters starts there, as the master sets it
            if d.causality == "input":
                size = max(d.size, 1)
                if d.name in params:
                    self.u[offset : offset + size] = np.broadcast_to(np.asarray(params[d.name], dtype=float), size)
                offset += size
        self.wires: list[tuple[np.ndarray, np.ndarray]] = []  # (source outputs, target inputs) views

    def pull(self) -> None:
        """Copy the connected source outputs into the inputs (slice copies, no allocation)."""
        for source, target in self.wires:
            target[:] = source


def _block(array: np.ndarray, index: list[int]) -> np.ndarray:
    """``array[index]`` as a view: the connections of the shipped systems are contiguous ranges."""
    lo = index[0]
    if index != list(range(lo, lo + len(index))):
        raise ValueError(f"in-process runs need contiguous connections, got elements {index}")
    return array[lo : lo + len(index)]


class InProcessSystem:
    """``system``'s cores wired together, advanced one communication step at a time.

    :meth:`outputs` at t (state-only components first, then the feedthrough ones), then
    :meth:`step` over [t, t + h]: the ordering of ``co_sim.simulation.master``. :meth:`get_state` and
    :meth:`set_state` hold every core's state, so a step can be repeated from the same point
    (what a linearisation of the one-step map needs, ``co_sim.paper.loop_modes``).
    """

    def __init__(self, system: System) -> None:
        self.system = system
        self.nodes = {c.name: _Node(c.name, c.fmu, c.parameters) for c in system.components}
        nodes = self.nodes
        for connection in system.connections:
            (sc, sv), (dc, dv) = connection.endpoints()
            src, dst = nodes[sc], nodes[dc]
            s_idx = [src.output_names.index(n) for n in expand_names(sv, src.output_names, sc)]
            d_idx = [dst.input_names.index(n) for n in expand_names(dv, dst.input_names, dc)]
            dst.wires.append((_block(src.y, s_idx), _block(dst.u, d_idx)))
        self.order = list(nodes.values())
        self._free = [n for n in self.order if not n.feedthrough]
        self._feed = [n for n in self.order if n.feedthrough]  # the shipped systems have no chains among these

    def outputs(self, t: float) -> None:
        """Every component's outputs at t, inputs pulled from the connections."""
        for n in self._free:
            n.core.outputs(t, n.u, n.y)
        for n in self._feed:
            n.pull()
            n.core.outputs(t, n.u, n.y)

    def step(self, t: float, h: float) -> None:
        """Advance every component over [t, t + h] (after :meth:`outputs` at t)."""
        for n in self._free:
            n.pull()
        for n in self.order:
            n.core.step(t, h, n.u)

    def get_state(self) -> dict[str, list[float]]:
        """{component: its core's state} (the components with a state)."""
        return {n.name: n.core.get_state() for n in self.order if hasattr(n.core, "get_state")}

    def set_state(self, state: dict[str, list[float]]) -> None:
        for name, values in state.items():
            self.nodes[name].core.set_state(values)


def simulate_in_process(system: System) -> Results:
    """Co-simulate ``system`` with the cores directly (no FMI)."""
    run = InProcessSystem(system)
    order = run.order
    h = system.step_size
    steps = int(round(system.stop_time / h))
    names = ["time"] + [f"{n.name}.{v}" for n in order for v in n.output_names]
    data = np.empty((steps + 1, len(names)))
    columns, col = [], 1
    for n in order:
        columns.append((n.y, data[:, col : col + n.y.size]))
        col += n.y.size
    events = []  # (k, input array, indices, value): resolved once, as the master does
    for event in system.events:
        for key, value in event.values.items():
            name, variable = key.split(".", 1)
            node = run.nodes[name]
            index = [node.input_names.index(n) for n in expand_names(variable, node.input_names, node.name)]
            events.append((event.step_index(h), node.u, index, value))
    events.sort(key=lambda item: item[0])
    for k in range(steps + 1):
        t = k * h
        while events and events[0][0] <= k:  # the system's events, as the master applies them
            _, u, index, value = events.pop(0)
            u[index] = value
        run.outputs(t)
        data[k, 0] = t
        for values, target in columns:
            target[k] = values
        if k == steps:
            break
        run.step(t, h)
    return Results(names, data)
