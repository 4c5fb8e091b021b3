"""The case runner of ``dmp-cosim check-fmu``: runs FMI 2.0 or 3.0 calls on an FMU binary by raw ctypes.

It runs in a child process and imports only the Python standard library, so the FMU is exercised
in a plain host that hides nothing (no exit-time work-arounds, no fmpy). The parent
(:mod:`co_sim.conformance`) sends one JSON object on stdin::

    {"binaries": {"self": "/x/binaries/linux64/M.so", "other": ...}, "segments": [[op, ...], ...], "start": 0,
     "memory_mb": 4096, "standard": 2}

and this runs segments ``start..`` in order, each a list of calls (ops, dicts with key ``op``). It
reports JSON lines on stdout, flushed after each one, so a crash still leaves the record of what
happened before it: ``{"seg": j, "begin": true}``, one ``{"seg": j, "i": i, "op": ..., "status": ...}``
per call (with the values read), ``{"seg": j, "i": i, "log": [instance, status, category, message]}``
per log message, ``{"seg": j, "end": true}``, and ``{"done": true}`` when the body is over. Then it
exits normally (interpreter teardown, C exit handlers, the FMU's static destructors).

The runner keeps the master's view of each instance's time: ``doStep`` uses it (plus ``t_offset``)
unless the op gives ``t``; an accepted step advances it, ``reset`` rewinds it, ``setFMUstate`` and
``deSerializeFMUstate`` restore the time of the state. Calls on an instance that does not exist
(never instantiated, NULL returned, or freed) and on a state that was never got are skipped
(``skipped`` gives the reason). After an fmi2Fatal every later call of the segment is skipped but
fmi2FreeInstance (recorded ``after_fatal``), which hosts call to release the instance; the segment
ends, and so does the process (``{"stopped": j}``): the computations of every instance of the FMU are
corrupted (FMI 2.0 sec. 2.1.3), so the parent runs the next segments in a fresh process.
``deSerializeFMUstate`` with ``garble`` turns a serialized state into garbage of the same size (``random``
bytes, ``zeros``, every byte ``flipped``, or its second half ``random_tail``). ``memory_mb`` limits the
address space of the process (``RLIMIT_AS``).

With ``"standard": 3`` the ops are run as FMI 3.0 calls (:class:`Runner3`): ``instantiate`` is
fmi3InstantiateCoSimulation (eventModeUsed and earlyReturnAllowed false), ``enterInitializationMode``
carries the experiment (``setupExperiment`` does not exist there), ``getFloat64`` and the other types take
``n_values``, ``doStep`` reports its four output arguments.
"""

import ctypes
import json
import math
import os
import random
import resource
import sys

c_vr = ctypes.c_uint32
LOGGER = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p)
_P = ctypes.c_void_p
_STATUS = ctypes.c_int
_SIZE = ctypes.c_size_t
_D = ctypes.c_double
_I = ctypes.c_int


class Callbacks(ctypes.Structure):
    """fmi2CallbackFunctions."""

    _fields_ = [
        ("logger", LOGGER),
        ("allocateMemory", ctypes.c_void_p),
        ("freeMemory", ctypes.c_void_p),
        ("stepFinished", ctypes.c_void_p),
        ("componentEnvironment", ctypes.c_void_p),
    ]


#: name -> (restype, argtypes); every array or pointer argument is a void pointer, so NULL can be passed
PROTOTYPES = {
    "fmi2GetTypesPlatform": (ctypes.c_char_p, []),
    "fmi2GetVersion": (ctypes.c_char_p, []),
    "fmi2SetDebugLogging": (_STATUS, [_P, _I, _SIZE, _P]),
    "fmi2Instantiate": (_P, [ctypes.c_char_p, _I, ctypes.c_char_p, ctypes.c_char_p, _P, _I, _I]),
    "fmi2FreeInstance": (None, [_P]),
    "fmi2SetupExperiment": (_STATUS, [_P, _I, _D, _D, _I, _D]),
    "fmi2EnterInitializationMode": (_STATUS, [_P]),
    "fmi2ExitInitializationMode": (_STATUS, [_P]),
    "fmi2Terminate": (_STATUS, [_P]),
    "fmi2Reset": (_STATUS, [_P]),
    "fmi2GetReal": (_STATUS, [_P, _P, _SIZE, _P]),
    "fmi2GetInteger": (_STATUS, [_P, _P, _SIZE, _P]),
    "fmi2GetBoolean": (_STATUS, [_P, _P, _SIZE, _P]),
    "fmi2GetString": (_STATUS, [_P, _P, _SIZE, _P]),
    "fmi2SetReal": (_STATUS, [_P, _P, _SIZE, _P]),
    "fmi2SetInteger": (_STATUS, [_P, _P, _SIZE, _P]),
    "fmi2SetBoolean": (_STATUS, [_P, _P, _SIZE, _P]),
    "fmi2SetString": (_STATUS, [_P, _P, _SIZE, _P]),
    "fmi2GetFMUstate": (_STATUS, [_P, _P]),
    "fmi2SetFMUstate": (_STATUS, [_P, _P]),
    "fmi2FreeFMUstate": (_STATUS, [_P, _P]),
    "fmi2SerializedFMUstateSize": (_STATUS, [_P, _P, _P]),
    "fmi2SerializeFMUstate": (_STATUS, [_P, _P, _P, _SIZE]),
    "fmi2DeSerializeFMUstate": (_STATUS, [_P, _P, _SIZE, _P]),
    "fmi2GetDirectionalDerivative": (_STATUS, [_P, _P, _SIZE, _P, _SIZE, _P, _P]),
    "fmi2SetRealInputDerivatives": (_STATUS, [_P, _P, _SIZE, _P, _P]),
    "fmi2GetRealOutputDerivatives": (_STATUS, [_P, _P, _SIZE, _P, _P]),
    "fmi2DoStep": (_STATUS, [_P, _D, _D, _I]),
    "fmi2CancelStep": (_STATUS, [_P]),
    "fmi2GetStatus": (_STATUS, [_P, _I, _P]),
    "fmi2GetRealStatus": (_STATUS, [_P, _I, _P]),
    "fmi2GetIntegerStatus": (_STATUS, [_P, _I, _P]),
    "fmi2GetBooleanStatus": (_STATUS, [_P, _I, _P]),
    "fmi2GetStringStatus": (_STATUS, [_P, _I, _P]),
}
_ELEMENT = {"Real": _D, "Integer": _I, "Boolean": _I, "String": ctypes.c_char_p}
_PAD = {"Real": 0.0, "Integer": 0, "Boolean": 0, "String": ""}


def emit(record: dict) -> None:
    """One JSON line on stdout, flushed at once."""
    sys.stdout.write(json.dumps(record) + "\n")
    sys.stdout.flush()


def _text(raw) -> str | None:
    return None if raw is None else raw.decode("utf-8", errors="replace")


def _array(kind, values) -> ctypes.Array:
    """A ctypes array of ``values`` (at least one element, so an empty call still has a valid pointer)."""
    array = (kind * max(len(values), 1))()
    for i, v in enumerate(values):
        array[i] = v.encode() if kind is ctypes.c_char_p and v is not None else v
    return array


class Runner:
    """Executes ops on loaded FMU binaries; keeps instances, FMU states, serialized states and times."""

    prefix = "fmi2"
    prototypes = PROTOTYPES

    def __init__(self, binaries: dict[str, str]) -> None:
        self.paths = binaries
        self.libraries: dict[str, ctypes.CDLL] = {}
        self.instances: dict[str, tuple[int, ctypes.CDLL]] = {}
        self.times: dict[str, float] = {}
        self.states: dict[str, tuple[ctypes.c_void_p, str, float]] = {}  # slot -> (pointer, instance, time)
        self.blobs: dict[str, tuple[bytes, float]] = {}
        self.fatal = False  # an fmi2Fatal was answered in this segment
        self.where = {"seg": -1, "i": -1}
        self.functions = _FUNCTION
        self.logger = self._make_logger()
        libc = ctypes.CDLL(None)
        if self.prefix == "fmi2":
            allocate, release = ctypes.cast(libc.calloc, ctypes.c_void_p), ctypes.cast(libc.free, ctypes.c_void_p)
            self.callbacks = Callbacks(self.logger, allocate, release, None, None)
        self.library("self")

    def _make_logger(self):
        return LOGGER(self._log)

    def _log(self, environment, instance_name, status, category, message) -> None:
        emit({**self.where, "log": [_text(instance_name), status, _text(category), _text(message)]})

    def library(self, key: str) -> ctypes.CDLL:
        """The binary ``key`` (``self`` or ``other``), loaded on first use, its prototypes declared."""
        if key not in self.libraries:
            library = ctypes.CDLL(self.paths[key])
            for name, (restype, argtypes) in self.prototypes.items():
                function = getattr(library, name, None)
                if function is not None:
                    function.restype, function.argtypes = restype, argtypes
            self.libraries[key] = library
        return self.libraries[key]

    def run(self, op: dict) -> dict:
        """One op; the record of what it did (``status`` None for void calls and skipped ones)."""
        name = op["op"]
        if name == "statm":
            with open("/proc/self/statm") as f:
                resident = int(f.read().split()[1])
            return {"rss_kb": resident * os.sysconf("SC_PAGE_SIZE") // 1024}
        if name == "instantiate":
            return self.instantiate(op)
        if name in ("getVersion", "getTypesPlatform"):
            function = getattr(self.library(op.get("fmu", "self")), self.prefix + name[0].upper() + name[1:], None)
            return {"missing": True} if function is None else {"value": _text(function())}
        inst = op.get("inst", "a")
        after_fatal = self.fatal and name == "free" and not op.get("null_c")
        if self.fatal and not after_fatal:
            return {"skipped": "fatal"}
        if inst not in self.instances and not op.get("null_c"):
            return {"skipped": "no instance"}
        component, library = self.instances.get(inst, (None, self.library("self")))
        if op.get("null_c"):
            component = None
        function = getattr(library, self.prefix + self.functions[name], None)
        if function is None:
            return {"missing": True}
        record = getattr(self, "_" + name, self._plain)(op, inst, component, function)
        if record.get("status") == 4:
            self.fatal = True
        return {**record, "after_fatal": True} if after_fatal else record

    def instantiate(self, op: dict) -> dict:
        if self.fatal:
            return {"skipped": "fatal"}
        library = self.library(op.get("fmu", "self"))
        name = op.get("name")
        callbacks = None if op.get("null_callbacks") else ctypes.byref(self.callbacks)
        component = library.fmi2Instantiate(
            None if name is None else name.encode(),
            op.get("type", 1),
            None if op.get("guid") is None else op["guid"].encode(),
            None if op.get("resource") is None else op["resource"].encode(),
            callbacks,
            op.get("visible", 0),
            op.get("logging", 1),
        )
        record = {"ptr": component is not None}
        if component is not None and op.get("free_if_ok"):
            library.fmi2FreeInstance(component)
            record["freed"] = True
        elif component is not None:
            self.instances[op.get("inst", "a")] = (component, library)
            self.times[op.get("inst", "a")] = 0.0
        return record

    def _plain(self, op, inst, component, function) -> dict:
        return {"status": function(component)}

    def _free(self, op, inst, component, function) -> dict:
        function(component)
        if not op.get("null_c"):
            del self.instances[inst]
        return {}

    def _reset(self, op, inst, component, function) -> dict:
        status = function(component)
        if status in (0, 1):
            self.times[inst] = 0.0
        return {"status": status}

    def _setDebugLogging(self, op, inst, component, function) -> dict:
        categories = op.get("categories") or []
        array = _array(ctypes.c_char_p, categories)
        pointer = None if op.get("categories") is None else array
        return {"status": function(component, op.get("on", 1), op.get("n", len(categories)), pointer)}

    def _setupExperiment(self, op, inst, component, function) -> dict:
        start = op.get("start", 0.0)
        args = (op.get("tol_defined", 0), op.get("tol", 0.0), start, op.get("stop_defined", 0), op.get("stop", 0.0))
        status = function(component, *args)
        self.times[inst] = start
        return {"status": status}

    def _get(self, op, inst, component, function, kind) -> dict:
        vrs = op.get("vrs", [])
        n = op.get("n", len(vrs))
        vr_array, values = _array(c_vr, vrs + [0] * (n - len(vrs))), (_ELEMENT[kind] * max(n, 1))()
        status = function(
            component, None if op.get("null_vr") else vr_array, n, None if op.get("null_values") else values
        )
        if op.get("null_values") or status not in (0, 1):  # strings are pointers: read only what was answered
            return {"status": status}
        read = [values[i] for i in range(n)]
        return {"status": status, "values": [_text(v) for v in read] if kind == "String" else read}

    def _getReal(self, op, inst, component, function) -> dict:
        return self._get(op, inst, component, function, "Real")

    def _getInteger(self, op, inst, component, function) -> dict:
        return self._get(op, inst, component, function, "Integer")

    def _getBoolean(self, op, inst, component, function) -> dict:
        return self._get(op, inst, component, function, "Boolean")

    def _getString(self, op, inst, component, function) -> dict:
        return self._get(op, inst, component, function, "String")

    def _set(self, op, inst, component, function, kind) -> dict:
        vrs, values = op.get("vrs", []), op.get("values", [])
        n = op.get("n", len(vrs))
        vr_array, value_array = (
            _array(c_vr, vrs + [0] * (n - len(vrs))),
            _array(_ELEMENT[kind], values + [_PAD[kind]] * (n - len(values))),
        )
        status = function(
            component, None if op.get("null_vr") else vr_array, n, None if op.get("null_values") else value_array
        )
        return {"status": status}

    def _setReal(self, op, inst, component, function) -> dict:
        return self._set(op, inst, component, function, "Real")

    def _setInteger(self, op, inst, component, function) -> dict:
        return self._set(op, inst, component, function, "Integer")

    def _setBoolean(self, op, inst, component, function) -> dict:
        return self._set(op, inst, component, function, "Boolean")

    def _setString(self, op, inst, component, function) -> dict:
        return self._set(op, inst, component, function, "String")

    def _doStep(self, op, inst, component, function) -> dict:
        now = self.times.get(inst, 0.0)
        t = op["t"] if "t" in op else now + op.get("t_offset", 0.0)
        h = op["h"]
        status = function(component, t, h, op.get("no_prior", 1))
        accepted = status in (0, 1) and "t" not in op and not op.get("t_offset") and math.isfinite(h) and h > 0
        if accepted and not op.get("null_c"):
            self.times[inst] = now + h
        return {"status": status, "t": t}

    def _getFMUstate(self, op, inst, component, function) -> dict:
        slot = op.get("slot", "s")
        previous = self.states.get(slot)
        pointer = ctypes.c_void_p(previous[0].value if previous else None)
        status = function(component, None if op.get("null_ptr") else ctypes.byref(pointer))
        if pointer.value is not None:
            self.states[slot] = (pointer, inst, self.times.get(inst, 0.0))
        return {"status": status, "ptr": pointer.value is not None}

    def _state(self, op) -> ctypes.c_void_p | None:
        return self.states[op["slot"]][0] if op.get("slot") in self.states else None

    def _setFMUstate(self, op, inst, component, function) -> dict:
        if op.get("slot") is not None and op["slot"] not in self.states:
            return {"skipped": "no state"}
        status = function(component, self._state(op))
        if status in (0, 1) and op.get("slot") is not None:
            self.times[inst] = self.states[op["slot"]][2]
        return {"status": status}

    def _freeFMUstate(self, op, inst, component, function) -> dict:
        if op.get("slot") not in self.states:
            return {"skipped": "no state"}
        pointer = self.states[op["slot"]][0]
        status = function(component, ctypes.byref(pointer))
        if pointer.value is None or status in (0, 1):
            del self.states[op["slot"]]
        return {"status": status}

    def _serializedFMUstateSize(self, op, inst, component, function) -> dict:
        if op.get("slot") not in self.states:
            return {"skipped": "no state"}
        size = ctypes.c_size_t(0)
        status = function(component, self._state(op), None if op.get("null_ptr") else ctypes.byref(size))
        return {"status": status, "size": size.value}

    def _serializeFMUstate(self, op, inst, component, function) -> dict:
        if op.get("slot") not in self.states:
            return {"skipped": "no state"}
        size = ctypes.c_size_t(0)
        size_function = getattr(self.instances[inst][1], self.prefix + self.functions["serializedFMUstateSize"])
        size_status = size_function(component, self._state(op), ctypes.byref(size))
        if size_status not in (0, 1):
            return {"status": None, "size_status": size_status}
        n = max(size.value + op.get("size_delta", 0), 0)
        buffer = ctypes.create_string_buffer(max(n, 1))
        status = function(component, self._state(op), buffer, n)
        if status in (0, 1):
            self.blobs[op.get("blob", "b")] = (buffer.raw[:n], self.states[op["slot"]][2])
        return {"status": status, "size": n}

    def _deSerializeFMUstate(self, op, inst, component, function) -> dict:
        if "hex" in op:
            data, time = bytes.fromhex(op["hex"]), 0.0
        elif op.get("blob") in self.blobs:
            data, time = self.blobs[op["blob"]]
            data = data[: len(data) // 2] if op.get("truncate") == "half" else _garbled(data, op)
        else:
            return {"skipped": "no serialized state"}
        slot = op.get("slot", "d")
        previous = self.states.get(slot)
        pointer = ctypes.c_void_p(previous[0].value if previous else None)
        buffer = ctypes.create_string_buffer(data, max(len(data), 1))
        size = op.get("size", len(data))
        status = function(component, None if op.get("null_bytes") else buffer, size, ctypes.byref(pointer))
        if pointer.value is not None and status in (0, 1):
            self.states[slot] = (pointer, inst, time)
        return {"status": status, "ptr": pointer.value is not None}

    def _getDirectionalDerivative(self, op, inst, component, function) -> dict:
        unknown, known, dv = op.get("unknown", []), op.get("known", []), op.get("dv", [])
        out = (_D * max(len(unknown), 1))()
        args = (_array(c_vr, unknown), len(unknown), _array(c_vr, known), len(known), _array(_D, dv), out)
        status = function(component, *args)
        return {"status": status, "values": [out[i] for i in range(len(unknown))]}

    def _setRealInputDerivatives(self, op, inst, component, function) -> dict:
        vrs = op.get("vrs", [])
        args = (_array(c_vr, vrs), len(vrs), _array(_I, op.get("orders", [])), _array(_D, op.get("values", [])))
        return {"status": function(component, *args)}

    def _getRealOutputDerivatives(self, op, inst, component, function) -> dict:
        vrs = op.get("vrs", [])
        out = (_D * max(len(vrs), 1))()
        status = function(component, _array(c_vr, vrs), len(vrs), _array(_I, op.get("orders", [])), out)
        return {"status": status, "values": [out[i] for i in range(len(vrs))]}

    def _status_call(self, op, component, function, kind) -> dict:
        value = kind()
        status = function(component, op.get("kind", 0), None if op.get("null_ptr") else ctypes.byref(value))
        if status not in (0, 1) or op.get("null_ptr"):
            return {"status": status}
        return {"status": status, "value": _text(value.value) if kind is ctypes.c_char_p else value.value}

    def _getStatus(self, op, inst, component, function) -> dict:
        return self._status_call(op, component, function, _I)

    def _getRealStatus(self, op, inst, component, function) -> dict:
        return self._status_call(op, component, function, _D)

    def _getIntegerStatus(self, op, inst, component, function) -> dict:
        return self._status_call(op, component, function, _I)

    def _getBooleanStatus(self, op, inst, component, function) -> dict:
        return self._status_call(op, component, function, _I)

    def _getStringStatus(self, op, inst, component, function) -> dict:
        return self._status_call(op, component, function, ctypes.c_char_p)


def _garbled(data: bytes, op: dict) -> bytes:
    """``data`` turned into garbage of the same size as ``op["garble"]`` says (unchanged without it)."""
    how, rng = op.get("garble"), random.Random(op.get("seed", 0))
    if how == "random":
        return bytes(rng.randrange(256) for _ in data)
    if how == "zeros":
        return bytes(len(data))
    if how == "flipped":
        return bytes(b ^ 0xFF for b in data)
    if how == "random_tail":
        half = len(data) // 2
        return data[:half] + bytes(rng.randrange(256) for _ in data[half:])
    return data


#: op name -> the FMI function name after ``fmi2``
_FUNCTION = {
    "free": "FreeInstance",
    "setDebugLogging": "SetDebugLogging",
    "setupExperiment": "SetupExperiment",
    "enterInitializationMode": "EnterInitializationMode",
    "exitInitializationMode": "ExitInitializationMode",
    "terminate": "Terminate",
    "reset": "Reset",
    "doStep": "DoStep",
    "cancelStep": "CancelStep",
    **{f"{a}{t}": f"{a.capitalize()}{t}" for a in ("get", "set") for t in ("Real", "Integer", "Boolean", "String")},
    "getFMUstate": "GetFMUstate",
    "setFMUstate": "SetFMUstate",
    "freeFMUstate": "FreeFMUstate",
    "serializedFMUstateSize": "SerializedFMUstateSize",
    "serializeFMUstate": "SerializeFMUstate",
    "deSerializeFMUstate": "DeSerializeFMUstate",
    "getDirectionalDerivative": "GetDirectionalDerivative",
    "setRealInputDerivatives": "SetRealInputDerivatives",
    "getRealOutputDerivatives": "GetRealOutputDerivatives",
    "getStatus": "GetStatus",
    "getRealStatus": "GetRealStatus",
    "getIntegerStatus": "GetIntegerStatus",
    "getBooleanStatus": "GetBooleanStatus",
    "getStringStatus": "GetStringStatus",
}


# -- FMI 3.0 -------------------------------------------------------------------------------------------------
LOGGER3 = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p)
_B = ctypes.c_bool
#: FMI 3.0 type -> its C element type (Binary: a pointer, with a size per value)
_ELEMENT3 = {
    "Float64": _D,
    "Float32": ctypes.c_float,
    "Int8": ctypes.c_int8,
    "UInt8": ctypes.c_uint8,
    "Int16": ctypes.c_int16,
    "UInt16": ctypes.c_uint16,
    "Int32": ctypes.c_int32,
    "UInt32": ctypes.c_uint32,
    "Int64": ctypes.c_int64,
    "UInt64": ctypes.c_uint64,
    "Boolean": _B,
    "String": ctypes.c_char_p,
    "Binary": ctypes.c_void_p,
}
PROTOTYPES3 = {
    "fmi3GetVersion": (ctypes.c_char_p, []),
    "fmi3SetDebugLogging": (_STATUS, [_P, _B, _SIZE, _P]),
    "fmi3InstantiateCoSimulation": (
        _P,
        [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p, _B, _B, _B, _B, _P, _SIZE, _P, _P, _P],
    ),
    "fmi3InstantiateModelExchange": (_P, [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p, _B, _B, _P, _P]),
    "fmi3FreeInstance": (None, [_P]),
    "fmi3EnterInitializationMode": (_STATUS, [_P, _B, _D, _D, _B, _D]),
    "fmi3ExitInitializationMode": (_STATUS, [_P]),
    "fmi3Terminate": (_STATUS, [_P]),
    "fmi3Reset": (_STATUS, [_P]),
    **{f"fmi3Get{t}": (_STATUS, [_P, _P, _SIZE, _P, _SIZE]) for t in _ELEMENT3 if t != "Binary"},
    **{f"fmi3Set{t}": (_STATUS, [_P, _P, _SIZE, _P, _SIZE]) for t in _ELEMENT3 if t != "Binary"},
    "fmi3GetBinary": (_STATUS, [_P, _P, _SIZE, _P, _P, _SIZE]),
    "fmi3SetBinary": (_STATUS, [_P, _P, _SIZE, _P, _P, _SIZE]),
    "fmi3GetFMUState": (_STATUS, [_P, _P]),
    "fmi3SetFMUState": (_STATUS, [_P, _P]),
    "fmi3FreeFMUState": (_STATUS, [_P, _P]),
    "fmi3SerializedFMUStateSize": (_STATUS, [_P, _P, _P]),
    "fmi3SerializeFMUState": (_STATUS, [_P, _P, _P, _SIZE]),
    "fmi3DeserializeFMUState": (_STATUS, [_P, _P, _SIZE, _P]),
    "fmi3GetDirectionalDerivative": (_STATUS, [_P, _P, _SIZE, _P, _SIZE, _P, _SIZE, _P, _SIZE]),
    "fmi3GetOutputDerivatives": (_STATUS, [_P, _P, _SIZE, _P, _P, _SIZE]),
    "fmi3GetNumberOfVariableDependencies": (_STATUS, [_P, c_vr, _P]),
    "fmi3DoStep": (_STATUS, [_P, _D, _D, _B, _P, _P, _P, _P]),
    "fmi3EnterEventMode": (_STATUS, [_P]),
    "fmi3EnterStepMode": (_STATUS, [_P]),
    "fmi3EnterConfigurationMode": (_STATUS, [_P]),
    "fmi3ExitConfigurationMode": (_STATUS, [_P]),
    "fmi3EnterContinuousTimeMode": (_STATUS, [_P]),
    "fmi3UpdateDiscreteStates": (_STATUS, [_P, _P, _P, _P, _P, _P, _P]),
    "fmi3CompletedIntegratorStep": (_STATUS, [_P, _B, _P, _P]),
    "fmi3SetTime": (_STATUS, [_P, _D]),
    "fmi3GetContinuousStates": (_STATUS, [_P, _P, _SIZE]),
    "fmi3GetNumberOfContinuousStates": (_STATUS, [_P, _P]),
    "fmi3GetNumberOfEventIndicators": (_STATUS, [_P, _P]),
}
_FUNCTION3 = {
    **{k: v.replace("FMUstate", "FMUState") for k, v in _FUNCTION.items()},
    **{f"{a}{t}": f"{a.capitalize()}{t}" for a in ("get", "set") for t in _ELEMENT3},
    "deSerializeFMUstate": "DeserializeFMUState",
    "getRealOutputDerivatives": "GetOutputDerivatives",
    "getNumberOfVariableDependencies": "GetNumberOfVariableDependencies",
    **{
        name: name[0].upper() + name[1:]
        for name in (
            "enterEventMode",
            "enterStepMode",
            "enterConfigurationMode",
            "exitConfigurationMode",
            "enterContinuousTimeMode",
            "updateDiscreteStates",
            "completedIntegratorStep",
            "setTime",
            "getContinuousStates",
            "getNumberOfContinuousStates",
            "getNumberOfEventIndicators",
        )
    },
}


class Runner3(Runner):
    """Runs the ops as FMI 3.0 calls (the same ops and records as :class:`Runner`)."""

    prefix = "fmi3"
    prototypes = PROTOTYPES3

    def __init__(self, binaries: dict[str, str]) -> None:
        super().__init__(binaries)
        self.functions = _FUNCTION3

    def _make_logger(self):
        return LOGGER3(self._log3)

    def _log3(self, environment, status, category, message) -> None:
        emit({**self.where, "log": [None, status, _text(category), _text(message)]})

    def __getattr__(self, name: str):
        if name.startswith(("_get", "_set")) and name[4:] in _ELEMENT3 and name[4:] != "Binary":
            kind = name[4:]
            return lambda op, inst, component, function: (self._get3 if name[1] == "g" else self._set3)(
                op, inst, component, function, kind
            )
        raise AttributeError(name)  # getattr's default: the call with the instance alone

    def instantiate(self, op: dict) -> dict:
        if self.fatal:
            return {"skipped": "fatal"}
        library = self.library(op.get("fmu", "self"))
        name = op.get("name")
        required = _array(c_vr, op.get("required", []))
        arguments = (
            None if name is None else name.encode(),
            None if op.get("guid") is None else op["guid"].encode(),
            None if op.get("resource") is None else op["resource"].encode(),
            bool(op.get("visible", 0)),
            bool(op.get("logging", 1)),
        )
        if op.get("type", 1) == 0:
            if not hasattr(library, "fmi3InstantiateModelExchange"):
                return {"missing": True}
            component = library.fmi3InstantiateModelExchange(*arguments, None, self.logger)
        else:
            component = library.fmi3InstantiateCoSimulation(
                *arguments,
                bool(op.get("event_mode", 0)),
                bool(op.get("early_return", 0)),
                required if op.get("required") else None,
                len(op.get("required", [])),
                None,
                None if op.get("null_callbacks") else self.logger,
                None,
            )
        record = {"ptr": component is not None}
        if component is not None and op.get("free_if_ok"):
            library.fmi3FreeInstance(component)
            record["freed"] = True
        elif component is not None:
            self.instances[op.get("inst", "a")] = (component, library)
            self.times[op.get("inst", "a")] = 0.0
        return record

    def _enterInitializationMode(self, op, inst, component, function) -> dict:
        start = op.get("start", 0.0)
        status = function(
            component,
            bool(op.get("tol_defined", 0)),
            op.get("tol", 0.0),
            start,
            bool(op.get("stop_defined", 0)),
            op.get("stop", 0.0),
        )
        if status in (0, 1):
            self.times[inst] = start
        return {"status": status}

    def _get3(self, op, inst, component, function, kind) -> dict:
        vrs = op.get("vrs", [])
        n, m = op.get("n", len(vrs)), op.get("n_values", len(vrs))
        vr_array, values = _array(c_vr, vrs + [0] * (n - len(vrs))), (_ELEMENT3[kind] * max(m, 1))()
        status = function(
            component, None if op.get("null_vr") else vr_array, n, None if op.get("null_values") else values, m
        )
        if op.get("null_values") or status not in (0, 1):
            return {"status": status}
        read = [values[i] for i in range(m)]
        return {"status": status, "values": [_text(v) for v in read] if kind == "String" else read}

    def _set3(self, op, inst, component, function, kind) -> dict:
        vrs, values = op.get("vrs", []), op.get("values", [])
        n, m = op.get("n", len(vrs)), op.get("n_values", len(values))
        pad = "" if kind == "String" else 0
        vr_array = _array(c_vr, vrs + [0] * (n - len(vrs)))
        value_array = _array(_ELEMENT3[kind], values + [pad] * (m - len(values)))
        status = function(
            component, None if op.get("null_vr") else vr_array, n, None if op.get("null_values") else value_array, m
        )
        return {"status": status}

    def _getBoolean(self, op, inst, component, function) -> dict:  # the base class's are FMI 2.0's
        return self._get3(op, inst, component, function, "Boolean")

    def _setBoolean(self, op, inst, component, function) -> dict:
        return self._set3(op, inst, component, function, "Boolean")

    def _getString(self, op, inst, component, function) -> dict:
        return self._get3(op, inst, component, function, "String")

    def _setString(self, op, inst, component, function) -> dict:
        return self._set3(op, inst, component, function, "String")

    def _getBinary(self, op, inst, component, function) -> dict:
        vrs = op.get("vrs", [])
        n, m = op.get("n", len(vrs)), op.get("n_values", len(vrs))
        sizes, values = (_SIZE * max(m, 1))(), (ctypes.c_void_p * max(m, 1))()
        vr_array = _array(c_vr, vrs + [0] * (n - len(vrs)))
        status = function(
            component, None if op.get("null_vr") else vr_array, n, sizes, None if op.get("null_values") else values, m
        )
        if op.get("null_values") or status not in (0, 1):
            return {"status": status}
        read = [ctypes.string_at(values[i], sizes[i]).hex() if values[i] else None for i in range(m)]
        return {"status": status, "values": read}

    def _setBinary(self, op, inst, component, function) -> dict:
        vrs, values = op.get("vrs", []), [bytes.fromhex(v) for v in op.get("values", [])]
        n, m = op.get("n", len(vrs)), op.get("n_values", len(values))
        buffers = [ctypes.create_string_buffer(v, max(len(v), 1)) for v in values]
        sizes = _array(_SIZE, [len(v) for v in values] + [0] * (m - len(values)))
        pointers = _array(ctypes.c_void_p, [ctypes.addressof(b) for b in buffers] + [None] * (m - len(values)))
        vr_array = _array(c_vr, vrs + [0] * (n - len(vrs)))
        status = function(
            component, None if op.get("null_vr") else vr_array, n, sizes, None if op.get("null_values") else pointers, m
        )
        return {"status": status}

    def _doStep(self, op, inst, component, function) -> dict:
        now = self.times.get(inst, 0.0)
        t = op["t"] if "t" in op else now + op.get("t_offset", 0.0)
        h = op["h"]
        event, terminate, early, last = _B(False), _B(False), _B(False), _D(math.nan)
        outputs = (
            (None,) * 4 if op.get("null_outputs") else tuple(ctypes.byref(x) for x in (event, terminate, early, last))
        )
        status = function(component, t, h, bool(op.get("no_prior", 1)), *outputs)
        accepted = status in (0, 1) and "t" not in op and not op.get("t_offset") and math.isfinite(h) and h > 0
        if accepted and not op.get("null_c"):
            self.times[inst] = now + h
        record = {"status": status, "t": t}
        if status in (0, 1) and not op.get("null_outputs"):
            record.update(event=event.value, terminate=terminate.value, early=early.value, last=last.value)
        return record

    def _getDirectionalDerivative(self, op, inst, component, function) -> dict:
        unknown, known, dv = op.get("unknown", []), op.get("known", []), op.get("dv", [])
        out = (_D * max(len(unknown), 1))()
        args = (_array(c_vr, unknown), len(unknown), _array(c_vr, known), len(known), _array(_D, dv), len(dv))
        status = function(component, *args, out, len(unknown))
        return {"status": status, "values": [out[i] for i in range(len(unknown))]}

    def _getRealOutputDerivatives(self, op, inst, component, function) -> dict:
        vrs = op.get("vrs", [])
        out = (_D * max(len(vrs), 1))()
        status = function(component, _array(c_vr, vrs), len(vrs), _array(_I, op.get("orders", [])), out, len(vrs))
        return {"status": status, "values": [out[i] for i in range(len(vrs))]}

    def _getNumberOfVariableDependencies(self, op, inst, component, function) -> dict:
        n = _SIZE(0)
        return {"status": function(component, op.get("vr", 0), ctypes.byref(n)), "value": n.value}

    def _updateDiscreteStates(self, op, inst, component, function) -> dict:
        flags, time = [_B(False) for _ in range(5)], _D(0.0)
        return {"status": function(component, *(ctypes.byref(f) for f in flags), ctypes.byref(time))}

    def _completedIntegratorStep(self, op, inst, component, function) -> dict:
        event, terminate = _B(False), _B(False)
        return {"status": function(component, True, ctypes.byref(event), ctypes.byref(terminate))}

    def _setTime(self, op, inst, component, function) -> dict:
        return {"status": function(component, self.times.get(inst, 0.0))}

    def _getContinuousStates(self, op, inst, component, function) -> dict:
        return {"status": function(component, (_D * 1)(), 0)}

    def _getNumberOfContinuousStates(self, op, inst, component, function) -> dict:
        n = _SIZE(0)
        return {"status": function(component, ctypes.byref(n))}

    def _getNumberOfEventIndicators(self, op, inst, component, function) -> dict:
        return self._getNumberOfContinuousStates(op, inst, component, function)


def main() -> None:
    """Read the job from stdin, run its segments, report on stdout, then exit normally."""
    job = json.loads(sys.stdin.read())
    if job.get("memory_mb"):  # an FMU that allocates without bound fails its allocation, not the machine
        limit = job["memory_mb"] * 1024 * 1024
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    try:
        runner = (Runner3 if job.get("standard", 2) == 3 else Runner)(job["binaries"])
    except OSError as err:
        emit({"load_error": str(err)})
        sys.exit(3)
    segments = job["segments"]
    for j in range(job.get("start", 0), len(segments)):
        runner.where = {"seg": j, "i": -1}
        runner.states.clear()  # FMU states and serialized states belong to the instances of their segment
        runner.blobs.clear()
        emit({"seg": j, "begin": True})
        for i, op in enumerate(segments[j]):
            runner.where = {"seg": j, "i": i}
            emit({"seg": j, "i": i, "call": op["op"]})
            emit({"seg": j, "i": i, "op": op["op"], **runner.run(op)})
        runner.where = {"seg": j, "i": -1}
        emit({"seg": j, "end": True})
        if runner.fatal:  # no later segment in this process: the parent starts a fresh one
            emit({"stopped": j})
            break
    emit({"done": True})


if __name__ == "__main__":
    main()
