"""The Python side of dmp-cosim's FMI export layer (``co_sim/export/fmi_layer/layer.c``, ``backend_python.c``).

The C layer keeps the FMI 2.0 / 3.0 state machine and checks every value reference; it calls into
Python only through one :class:`Adapter` per instance, made by :func:`instantiate`. The adapter
wraps a pythonfmu slave (``pythonfmu.Fmi2Slave``: its Python API and modelDescription stay):

* ``address``: the address of a float64 array holding every Real value, indexed by value
  reference. The C layer writes Real inputs into it and reads Real values from it directly;
* ``refresh(inputs_changed)`` and ``do_step(t, h, inputs_changed)`` are the per-step calls;
* every call answers an int code: 0 ok, 1 warning, 2 discard (nothing changed: the call may be
  repeated), 3 error, 4 fatal, 6 step failed (doStep changed the state and failed), plus
  ``MESSAGES`` when the slave queued log messages (the C layer then calls ``take_messages``).

A project slave (:class:`fmu_sources.skins.skin.CoreSkin`) provides these itself (``fmi_*``
methods, no copy of values); any other pythonfmu slave is served by copying its values through
its ``get_real``/``set_real`` (slower, same semantics).
"""

from __future__ import annotations

import enum
import gc
import importlib
import json
import math

OK, WARNING, DISCARD, ERROR, FATAL, STEP_FAILED = 0, 1, 2, 3, 4, 6
MESSAGES = 0x100
ERROR_STATUS = 3  # fmi2Error / fmi3Error, for log messages
#: the FMI 2.0 entry point an adapter call serves -> the FMI 3.0 one (messages in the FMU's standard)
FMI3_CALLS = {
    "fmi2SetupExperiment": "fmi3EnterInitializationMode",
    "fmi2EnterInitializationMode": "fmi3EnterInitializationMode",
    "fmi2ExitInitializationMode": "fmi3ExitInitializationMode",
    "fmi2Terminate": "fmi3Terminate",
    "fmi2Reset": "fmi3Reset",
    "fmi2Set": "fmi3Set",
    "fmi2GetReal": "fmi3GetFloat64",
    "fmi2DoStep": "fmi3DoStep",
    "fmi2SetFMUstate": "fmi3SetFMUState",
}


def instantiate(resources: str, module: str, class_name: str, instance_name: str, visible: int) -> Adapter:
    """fmi2Instantiate: the slave class of the FMU's script ``module`` (imported already by the C
    layer, with the FMU's own copy of its packages), wrapped.

    An exception here (a missing package, a bad URDF) makes fmi2Instantiate log it and return NULL.
    """
    slave_class = getattr(importlib.import_module(module), class_name)
    return Adapter(slave_class, dict(instance_name=instance_name, resources=resources, visible=bool(visible)))


def _clear_own_parts(core: object) -> None:
    """Empty the attribute dict of ``core`` and of each part it holds that is an instance of the
    FMU's own classes (made for this instance: its laws, DMPs, kinematics), which keep bound methods
    of themselves. Enum members, classes and functions are shared and left alone."""
    if not hasattr(core, "__dict__"):
        return
    parts = [core]
    for value in list(vars(core).values()):
        if isinstance(value, (type, enum.Enum)) or not hasattr(value, "__dict__") or callable(value):
            continue
        if type(value).__module__.split(".")[0] in ("fmu_sources", "plant"):
            parts.append(value)
    for part in parts:
        part.__dict__.clear()


class Adapter:
    """One FMU instance seen from the C layer: the slave, its value array, the per-call codes."""

    def __init__(self, slave_class: type, kwargs: dict) -> None:
        self._slave_class = slave_class
        self._kwargs = kwargs
        self._messages: list[tuple[int, str, str]] = []
        self._fmi3 = False
        self._new_slave()

    def set_fmi_version(self, version: int) -> int:
        """The FMU's standard (the C layer calls this once for an FMI 3.0 FMU): its messages' words."""
        self._fmi3 = version == 3
        return OK

    def _new_slave(self) -> None:
        self.slave = self._slave_class(**self._kwargs)
        fast = getattr(self.slave, "fmi_values", None)
        self._copying = fast is None
        if self._copying:
            self._values = _ValueCopy(self.slave)
            self.values = self._values.values
            self.feedthrough = 1
            self.refresh = self._copy_refresh
            self.do_step = self._copy_do_step
        else:
            self.values = fast()
            self.feedthrough = int(self.slave.feedthrough)
            self.refresh = self.slave.fmi_refresh  # called by C directly: no adapter frame per step
            self.do_step = self.slave.fmi_do_step
        # not values.ctypes.data: numpy's ctypes view looks up a new name string each time, which
        # CPython's type attribute cache keeps (one entry per instance until its 4096 are full)
        self.address = int(self.values.__array_interface__["data"][0])

    # -- messages --------------------------------------------------------------------------------
    def _flag(self, code: int) -> int:
        return code | MESSAGES if (self.slave.log_queue or self._messages) else code

    def _error(self, call: str, err: BaseException) -> int:
        if self._fmi3:
            call = FMI3_CALLS.get(call, call)
        self._messages.append((ERROR_STATUS, "logStatusError", f"{call}: {type(err).__name__}: {err}"))
        return ERROR | MESSAGES

    def take_messages(self) -> list[tuple[int, str, str]]:
        """The queued log messages as (FMI status, category, text); the queues are emptied."""
        out = list(self._messages)
        self._messages.clear()
        queue = self.slave.log_queue
        for msg in queue:
            out.append((int(msg.status), str(msg.category or "logAll"), str(msg.msg)))
        queue.clear()
        return out

    # -- life cycle ------------------------------------------------------------------------------
    def setup_experiment(self, start: float, stop: float, tolerance: float) -> int:
        try:
            stop_time = None if math.isnan(stop) else stop
            self.slave.setup_experiment(start, stop_time, None if math.isnan(tolerance) else tolerance)
        except Exception as err:
            return self._error("fmi2SetupExperiment", err)
        return self._flag(OK)

    def enter_initialization_mode(self) -> int:
        try:
            self.slave.enter_initialization_mode()
        except Exception as err:
            return self._error("fmi2EnterInitializationMode", err)
        return self._flag(OK)

    def exit_initialization_mode(self) -> int:
        try:
            if self._copying:
                self._values.push_all()
            ok = getattr(self.slave, "fmi_exit_initialization_mode", None)
            code = ok() if ok else (self.slave.exit_initialization_mode() or OK)
            if self._copying:
                self._values.pull()
        except Exception as err:
            return self._error("fmi2ExitInitializationMode", err)
        return self._flag(code if isinstance(code, int) else OK)

    def terminate(self) -> int:
        try:
            self.slave.terminate()
        except Exception as err:
            return self._error("fmi2Terminate", err)
        return self._flag(OK)

    def reset(self) -> int:
        """fmi2Reset: a new slave, as just instantiated (the C layer reads the new value array)."""
        try:
            self._new_slave()
        except Exception as err:
            return self._error("fmi2Reset", err)
        return self._flag(OK)

    def free(self) -> int:
        """fmi2FreeInstance. The slave's variables refer back to it (pythonfmu getters), a cycle that
        only the garbage collector would free, with the model (a robot's Pinocchio model is C++ memory
        Python does not count, so no collection is triggered by it), and so does the core: both are
        broken here, so the slave, its core and its model are freed now."""
        slave, self.slave = self.slave, None
        if slave is not None:
            core = getattr(slave, "_core", None)
            slave.__dict__.clear()
            _clear_own_parts(core)
            gc.collect(1)  # any cycle left, while young (0.2 ms; a full collection takes 100 ms)
        self.__dict__.pop("refresh", None)
        self.__dict__.pop("do_step", None)
        return OK

    # -- values ----------------------------------------------------------------------------------
    def set_values(self, kind: str, vrs: list[int], values: list) -> int:
        """A set of parameters (any type) or of non-Real variables; the C layer checked the vrs."""
        try:
            fast = getattr(self.slave, "fmi_set_values", None)
            if fast is not None:
                return self._flag(fast(kind, vrs, values))
            setter = {"R": "set_real", "I": "set_integer", "B": "set_boolean", "S": "set_string"}[kind]
            if kind == "R" and self._copying:
                self._values.push_all()
            getattr(self.slave, setter)(vrs, values)
            if self._copying:
                self._values.pull()
        except Exception as err:
            return self._error("fmi2Set", err)
        return self._flag(OK)

    def get_values(self, kind: str, vrs: list[int]) -> list:
        getter = {"I": "get_integer", "B": "get_boolean", "S": "get_string"}[kind]
        return list(getattr(self.slave, getter)(vrs))

    # -- the generic path: a pythonfmu slave without the fmi_* methods ---------------------------
    def _copy_refresh(self, inputs_changed: int) -> int:
        try:
            if inputs_changed:
                self._values.push_inputs()
            self._values.pull()
        except Exception as err:
            return self._error("fmi2GetReal", err)
        return self._flag(OK)

    def _copy_do_step(self, t: float, h: float, inputs_changed: int) -> int:
        try:
            if inputs_changed:
                self._values.push_inputs()
            ok = self.slave.do_step(t, h)  # the outputs are pulled by the next refresh (feedthrough = 1)
        except Exception as err:
            self._error("fmi2DoStep", err)
            return STEP_FAILED | MESSAGES
        return self._flag(OK if ok else STEP_FAILED)

    # -- FMU state -------------------------------------------------------------------------------
    def get_state(self) -> bytes:
        return json.dumps(self.slave._get_fmu_state(), allow_nan=True).encode("utf-8")

    def set_state(self, payload: bytes) -> int:
        try:
            self.slave._set_fmu_state(json.loads(payload.decode("utf-8")))
            if self._copying:
                self._values.pull()
        except Exception as err:
            return self._error("fmi2SetFMUstate", err)
        return self._flag(OK)


class _ValueCopy:
    """A float64 array of a pythonfmu slave's Real values, copied through its get_real/set_real."""

    def __init__(self, slave) -> None:
        import numpy as np

        real = [var for var in slave.vars.values() if type(var).__name__ == "Real"]
        size = max([var.value_reference for var in slave.vars.values()], default=-1) + 1
        self.values = np.zeros(max(size, 1))
        self._real = [var.value_reference for var in real]
        self._from_slave = [var.value_reference for var in real if var.causality.name != "input"]
        self._inputs = [var.value_reference for var in real if var.causality.name == "input"]
        self._settable = [
            var.value_reference for var in real if var.causality.name in ("input", "parameter") and var.setter
        ]
        self._slave = slave
        self.values[self._real] = [var.getter() if var.getter else 0.0 for var in real]

    def pull(self) -> None:
        """The slave's outputs and parameters into the array (the inputs are the C layer's)."""
        if self._from_slave:
            values, got = self.values, self._slave.get_real(self._from_slave)
            for vr, value in zip(self._from_slave, got):
                values[vr] = value

    def push_inputs(self) -> None:
        if self._inputs:
            self._slave.set_real(self._inputs, self.values[self._inputs].tolist())

    def push_all(self) -> None:
        if self._settable:
            self._slave.set_real(self._settable, self.values[self._settable].tolist())
