"""One FMI 2.0 or 3.0 Co-Simulation instance on fmpy's FMU2Slave or FMU3Slave, with names resolved once.

The co-simulation master, the tests and the benchmarks drive FMUs through this: value references
are looked up by name once (vectors written ``p[1..3]`` or ``p``), parameters are set by name,
each value checked against the type the modelDescription declares (the generic check
``fmu_sources.interface.checks.check_value``: a Boolean is a bool, an Integer integral; a vector takes a list
of its size or one number for all; the bounds are the FMU's to refuse, naming them, and a
:class:`~co_sim.simulation.system.System` checks them before any run), and the per-step calls are
batched ``getReal``/``setReal`` on prebuilt ctypes arrays (no lookup by name in the loop).
A non-finite Real is passed on: refusing it is the FMU's part too. Log messages of the FMU are
collected in ``messages``.

Both standards are seen through FMI 2.0's scalar names: an FMI 3.0 array ``p`` of 3 is the elements
``p[1]`` .. ``p[3]`` (:func:`scalar_variables`), so a system, its connections and its result columns
are the same whichever standard its FMUs follow. A port on an FMI 3.0 FMU reads and writes whole
arrays (one ``fmi3GetFloat64`` / ``fmi3SetFloat64`` for all its arrays, ``nValues`` their elements).
"""

from __future__ import annotations

import ctypes
import itertools
import re
import shutil
import tempfile
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    defaultCallbacks,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2Real,
    fmi2ValueReference,
)
from fmpy.fmi3 import FMU3Slave, fmi3Boolean, fmi3Float64, fmi3ValueReference
from fmpy.logging import addLoggerProxy

from co_sim.export import pythonfmu_runtime
from co_sim.export.fmi_variables import scalar_variables
from fmu_sources.interface.checks import check_value
from fmu_sources.interface.declarations import Variable

FMI2_STATUS = {0: "ok", 1: "warning", 2: "discard", 3: "error", 4: "fatal", 5: "pending"}
_RANGE = re.compile(r"^(?P<base>.+)\[(?P<lo>\d+)\.\.(?P<hi>\d+)\]$")


def expand_names(pattern: str, variables, where: str) -> list[str]:
    """``p[1..3]`` -> p[1], p[2], p[3]; a bare vector name -> all its elements; ValueError if unknown."""
    match = _RANGE.match(pattern)
    if match:
        names = [f"{match['base']}[{i}]" for i in range(int(match["lo"]), int(match["hi"]) + 1)]
    elif pattern in variables:
        names = [pattern]
    else:
        names, i = [], 1
        while f"{pattern}[{i}]" in variables:
            names.append(f"{pattern}[{i}]")
            i += 1
    if not names or any(n not in variables for n in names):
        raise ValueError(f"{where} has no variable {pattern!r}")
    return names


def _bound(text: str | None, kind: str) -> float | None:
    if text is None:
        return None
    return int(text) if kind == "Integer" else float(text)


def element_declaration(variable, bounds: bool = True) -> Variable:
    """The declaration of one scalar variable as its modelDescription states it: type, and min and
    max when ``bounds``."""
    kind = variable.type if variable.type in ("Real", "Integer", "Boolean", "String") else "String"
    if kind in ("Real", "Integer") and not bounds:
        return Variable(variable.name, "input", "", kind=kind)
    bounds = {}
    if kind in ("Real", "Integer"):
        bounds = {"min": _bound(variable.min, kind), "max": _bound(variable.max, kind)}
        if bounds["min"] is None and bounds["max"] is None:
            bounds = {"unbounded": "no min or max in the modelDescription"}
    return Variable(variable.name, "input" if variable.causality == "input" else "parameter", "", kind=kind, **bounds)


def typed_value(variable, value, where: str):
    """``value`` for one variable of the FMU, of its type (a Real: any number, NaN too: the FMU refuses
    it); ValueError naming ``where``, the variable, the value and the type."""
    if variable.type == "Real":
        if isinstance(value, bool | np.bool_) or not isinstance(value, int | float | np.integer | np.floating):
            raise ValueError(f"{where}: {variable.name} must be a number, got {value!r}")
        return float(value)
    return check_value(element_declaration(variable, bounds=False), value, where)


class _LogRouter:
    """Delivers each FMU log message to the instance it belongs to.

    fmpy's native logger proxy (``fmpy.logging.addLoggerProxy``) keeps one logger for the whole
    process: the last one registered receives the messages of every instance. So all instances
    register this one callback, each with its own key as the FMI ``componentEnvironment`` (which an
    FMU passes back with every message), and the router files a message under its key.
    """

    def __init__(self) -> None:
        self._inboxes: dict[int, list[str]] = {}
        self._keys = itertools.count(1)
        self.callback = fmi2CallbackLoggerTYPE(self._deliver)  # lives as long as the process

    def register(self, inbox: list[str]) -> int:
        key = next(self._keys)
        self._inboxes[key] = inbox
        return key

    def unregister(self, key: int) -> None:
        self._inboxes.pop(key, None)

    def _deliver(self, environment, instance_name, status, category, message) -> None:
        inbox = self._inboxes.get(environment or 0)
        if inbox is not None:
            text = message.decode(errors="replace") if message else ""
            name = instance_name.decode(errors="replace") if instance_name else ""
            inbox.append(f"[{FMI2_STATUS.get(status, status)}] {name}: {text}")


#: the one logger every FmuInstance registers (see _LogRouter: fmpy's proxy is process-wide)
_LOG_ROUTER = _LogRouter()


class FmuError(RuntimeError):
    """An FMU call returned an error status; the FMU's log messages are attached."""


class ExtractedFmu:
    """An FMU unpacked once into a temporary folder, with its model description."""

    def __init__(self, path: str | Path) -> None:
        path = Path(path)
        if not path.is_file():
            raise ValueError(f"FMU file not found: {path}")
        self.path = path
        self.description = read_model_description(str(path))
        self.fmi_version = 3 if str(self.description.fmiVersion).startswith("3") else 2
        self.unzipdir = extract(str(path), unzipdir=tempfile.mkdtemp(prefix=f"{path.stem}_"))
        self.variables = scalar_variables(self.description)
        #: FMI 3.0: the first element of each array by its value reference (an array's size and type)
        self.variables_by_vr = {}
        for v in self.variables.values():
            self.variables_by_vr.setdefault(v.valueReference, v)

    def names(self, pattern: str) -> list[str]:
        """Expand ``p[1..3]`` to p[1], p[2], p[3]; a bare vector name ``p`` to all its elements."""
        return expand_names(pattern, self.variables, self.path.name)

    def output_names(self) -> list[str]:
        return [name for name, v in self.variables.items() if v.causality == "output"]

    def input_names(self) -> list[str]:
        return [name for name, v in self.variables.items() if v.causality == "input"]

    def cleanup(self) -> None:
        shutil.rmtree(self.unzipdir, ignore_errors=True)


class RealPort:
    """Batched access to a fixed list of Real variables of one instance (vrs resolved once).

    FMI 3.0: one fmi3GetFloat64 / fmi3SetFloat64 on the arrays the names belong to; when the names are
    those arrays' elements in order (the usual port), ``values`` is the call's buffer itself, else the
    elements are gathered from it (a set needs every element of its arrays)."""

    def __init__(self, instance: FmuInstance, names: list[str]) -> None:
        self.names = names
        self.size = len(names)
        self._instance = instance
        variables = [instance.extracted.variables[n] for n in names]
        self.values = np.zeros(self.size)
        self._gather = None
        if instance.extracted.fmi_version == 2:
            self._vr = (fmi2ValueReference * self.size)(*[v.valueReference for v in variables])
            self._buffer = self.values.ctypes.data_as(ctypes.POINTER(fmi2Real))
            # raw ctypes functions with their arguments converted once: no per-call wrapper or conversion
            self._get_real = instance.raw_function("fmi2GetReal")
            self._set_real = instance.raw_function("fmi2SetReal")
            self._args = (instance.component_pointer, self._vr, ctypes.c_size_t(self.size), self._buffer)
            return
        heads: dict[int, int] = {}  # array value reference -> offset of its first element in the buffer
        for v in variables:
            if v.valueReference not in heads:
                heads[v.valueReference] = sum(instance.extracted.variables_by_vr[h].size for h in heads)
        n_values = sum(instance.extracted.variables_by_vr[h].size for h in heads)
        position = [heads[v.valueReference] + v.element for v in variables]
        self._complete = sorted(position) == list(range(n_values))
        if position == list(range(n_values)):
            self._raw = self.values
        else:
            self._raw = np.zeros(n_values)
            self._gather = np.array(position, dtype=np.intp)
        self._vr = (fmi3ValueReference * len(heads))(*heads)
        self._buffer = self._raw.ctypes.data_as(ctypes.POINTER(fmi3Float64))
        self._get_real = instance.raw_function("fmi3GetFloat64")
        self._set_real = instance.raw_function("fmi3SetFloat64")
        self._args = (instance.component_pointer, self._vr, ctypes.c_size_t(len(heads)), self._buffer,
                      ctypes.c_size_t(n_values))  # fmt: skip

    def get(self) -> np.ndarray:
        """Read the variables into ``values`` (in place) and return it."""
        status = self._get_real(*self._args)
        if status > 1:
            self._instance.raise_status("getReal", status)
        if self._gather is not None:
            self._raw.take(self._gather, out=self.values)
        return self.values

    def set(self, values=None) -> None:
        """Write ``values`` (or the current content of ``self.values``) to the FMU."""
        if values is not None:
            self.values[:] = values
        if self._gather is not None:
            if not self._complete:
                raise ValueError(
                    f"{self._instance.extracted.path.name}: an FMI 3 port sets whole arrays: {', '.join(self.names)}"
                    " is not every element of its arrays"
                )
            self._raw[self._gather] = self.values
        status = self._set_real(*self._args)
        if status > 1:
            self._instance.raise_status("setReal", status)


class FmuInstance:
    """An instantiated FMU (FMI 2.0 or 3.0): set parameters by name, initialise, step, read and write ports."""

    def __init__(self, fmu: str | Path | ExtractedFmu, name: str = "instance", logging: bool = False) -> None:
        self.extracted = fmu if isinstance(fmu, ExtractedFmu) else ExtractedFmu(fmu)
        self.fmi = self.extracted.fmi_version
        md = self.extracted.description
        self.messages: list[str] = []
        self.name = name
        slave_class = FMU3Slave if self.fmi == 3 else FMU2Slave
        self.slave = slave_class(
            guid=md.guid,
            unzipDirectory=self.extracted.unzipdir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        if self.fmi == 3:
            # FMI 3.0's logger is per instance (no varargs, no process-wide proxy): this instance's own
            self._log_key = None
            self.slave.instantiate(loggingOn=logging, logMessage=self._deliver_fmi3)
        else:
            self.slave.instantiate(loggingOn=logging, callbacks=self._callbacks())
        self._hold_gil()
        self.component_pointer = ctypes.c_void_p(self.slave.component)
        if self.fmi == 3:
            self._do_step = self.raw_function("fmi3DoStep")
            self._step_flags = [fmi3Boolean(), fmi3Boolean(), fmi3Boolean()]
            self._last_time = fmi3Float64()
            # noSetFMUStatePriorToCurrentPoint and the four output pointers, converted once (no byref per step)
            outputs = [*self._step_flags, self._last_time]
            self._step_tail = (True, *(ctypes.c_void_p(ctypes.addressof(v)) for v in outputs))
            self._do_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_bool] + [
                ctypes.c_void_p
            ] * 4
        else:
            self._do_step = self.raw_function("fmi2DoStep")
            # declared argument types: ctypes converts the two Python floats itself, no c_double per call
            self._do_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
        self.time = 0.0

    def _deliver_fmi3(self, environment, status, category, message) -> None:
        text = message.decode(errors="replace") if message else ""
        self.messages.append(f"[{FMI2_STATUS.get(status, status)}] {self.name}: {text}")

    def _hold_gil(self) -> None:
        """Load the FMU's binary a second time as ctypes.PyDLL (same library, same handle).

        fmpy loads it with CDLL, which releases the GIL around every call; a pythonfmu FMU takes it
        straight back (PyGILState_Ensure). The round trip costs several microseconds per call, a
        large share of a 1 ms step. The per-step calls (:meth:`raw_function`) go through the PyDLL
        and keep the GIL: the master is single-threaded, nothing else waits for it meanwhile.
        """
        self._pydll = ctypes.PyDLL(self.slave.dll._name)

    def raw_function(self, name: str):
        """FMI function ``name`` without fmpy's wrapper or argument conversion (returns the status)."""
        function = getattr(self._pydll, name)
        function.restype = ctypes.c_int
        return function

    def _callbacks(self):
        """fmpy's default callbacks with the process's log router, keyed to this instance's messages."""
        self._log_key = _LOG_ROUTER.register(self.messages)
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = _LOG_ROUTER.callback
        callbacks.allocateMemory = defaultCallbacks.allocateMemory
        callbacks.freeMemory = defaultCallbacks.freeMemory
        callbacks.componentEnvironment = self._log_key
        addLoggerProxy(ctypes.byref(callbacks))
        self._callbacks_struct = callbacks
        return callbacks

    def port(self, *patterns: str) -> RealPort:
        """A batched port on the Real variables named by ``patterns`` (``p[1..3]``, ``tau``, ``s``)."""
        names: list[str] = []
        for pattern in patterns:
            names += self.extracted.names(pattern)
        return RealPort(self, names)

    def set(self, name: str, value, where: str = "") -> None:
        """Set one variable or vector by name, each value checked against its declaration.

        Its type is checked here (a Boolean a bool, an Integer integral, a Real finite); a vector takes a
        list of its size or one value for every element. ValueError naming ``where`` (default: the FMU
        file), the variable, the value and what is allowed. The bounds are the FMU's to refuse.
        """
        where = where or self.extracted.path.name
        names = self.extracted.names(name)
        if isinstance(value, (list, tuple, np.ndarray)):
            values = list(value)
            if len(values) != len(names):
                raise ValueError(
                    f"{where}: {name} must be {len(names)} values (a list of {len(names)}, "
                    f"or one value for every element), got {value!r}"
                )
        else:
            values = [value] * len(names)
        typed = [(self.extracted.variables[n], typed_value(self.extracted.variables[n], v, where))
                 for n, v in zip(names, values)]  # fmt: skip
        if self.fmi == 3:
            self._set_fmi3(typed)
            return
        for var, v in typed:
            vr = [var.valueReference]
            if var.type == "Real":
                self.slave.setReal(vr, [float(v)])
            elif var.type == "Integer":
                self.slave.setInteger(vr, [int(v)])
            elif var.type == "Boolean":
                self.slave.setBoolean(vr, [bool(v)])
            else:
                self.slave.setString(vr, [str(v)])

    def _set_fmi3(self, typed: list) -> None:
        """FMI 3.0: each array written whole (its other elements read first when only some are given)."""
        arrays: dict[int, list] = {}
        for var, v in typed:
            arrays.setdefault(var.valueReference, [var, {}])[1][var.element] = v
        for vr, (var, given) in arrays.items():
            if var.type == "Real":
                current = self.slave.getFloat64([vr], var.size) if len(given) < var.size else [0.0] * var.size
                for k, v in given.items():
                    current[k] = float(v)
                self.slave.setFloat64([vr], current)
                continue
            if len(given) < var.size:
                raise ValueError(f"{self.extracted.path.name}: set every element of {var.variable.name}")
            ordered = [given[k] for k in range(var.size)]
            if var.type == "Integer":
                self.slave.setInt32([vr], [int(v) for v in ordered])
            elif var.type == "Boolean":
                self.slave.setBoolean([vr], [bool(v) for v in ordered])
            else:
                self.slave.setString([vr], [str(v) for v in ordered])

    def get(self, name: str) -> np.ndarray:
        """Read a Real variable or vector by name (outside the hot loop)."""
        names = self.extracted.names(name)
        if self.fmi == 3:
            return self.port(*names).get().copy()
        return np.array(self.slave.getReal([self.extracted.variables[n].valueReference for n in names]))

    def _enter(self, start_time: float, stop_time: float | None) -> None:
        if self.fmi == 3:
            self.slave.enterInitializationMode(startTime=start_time, stopTime=stop_time)
        else:
            self.slave.setupExperiment(startTime=start_time, stopTime=stop_time)
            self.slave.enterInitializationMode()

    def initialize(self, parameters: dict | None = None, start_time: float = 0.0, stop_time: float | None = None):
        """setupExperiment, parameters, enter/exitInitializationMode (FMI 3.0: enterInitializationMode with
        the experiment)."""
        self._enter(start_time, stop_time)
        for name, value in (parameters or {}).items():
            self.set(name, value)
        self.exit_initialization()
        self.time = start_time

    def enter_initialization(self, parameters: dict | None = None, start_time: float = 0.0) -> None:
        self._enter(start_time, None)
        for name, value in (parameters or {}).items():
            self.set(name, value)
        self.time = start_time

    def exit_initialization(self) -> None:
        """exitInitializationMode; FmuError naming what the FMU refused (a bad parameter)."""
        status = self.raw_function(f"fmi{self.fmi}ExitInitializationMode")(self.component_pointer)
        if status > 1:
            self.raise_status("exitInitializationMode", status)

    def step(self, h: float) -> None:
        """doStep(time, h); FmuError (with the FMU's messages) on a non-OK status."""
        if self.fmi == 3:
            status = self._do_step(self.component_pointer, self.time, h, *self._step_tail)
        else:
            status = self._do_step(self.component_pointer, self.time, h, 1)
        if status > 1:
            self.raise_status(f"doStep at t = {self.time}", status)
        self.time += h

    def raise_status(self, call: str, status: int) -> None:
        log = "; ".join(self.messages[-5:]) or "no message (instantiate with logging=True to see them)"
        name = FMI2_STATUS.get(status, str(status)).title()
        raise FmuError(f"{self.extracted.path.name}: {call} returned fmi{self.fmi}{name}: {log}")

    def reset(self) -> None:
        """Reset: the instance is as just instantiated (pythonfmu builds a fresh slave object)."""
        self.slave.reset()
        self.time = 0.0

    def get_state(self):
        return self.slave.getFMUState()

    def set_state(self, state, time: float) -> None:
        self.slave.setFMUState(state)
        self.time = time

    def __enter__(self) -> FmuInstance:
        return self

    def __exit__(self, *exc) -> None:
        self.free()

    def free(self) -> None:
        try:
            self.slave.terminate()
        except Exception:
            pass
        self.slave.freeInstance()
        pythonfmu_runtime.release_runtime(self._pydll)  # a no-op for binaries not made by pythonfmu
        if self._log_key is not None:
            _LOG_ROUTER.unregister(self._log_key)
