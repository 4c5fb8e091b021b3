"""A plain FMI 3.0 host for the tests: ctypes and the standard library only, never the project or fmpy.

Run as ``python fmi3_host.py CASE FOLDER [FOLDER ...]`` with each FMU unpacked in a FOLDER; prints one JSON
object. The cases drive the FMI 3.0 Co-Simulation API the way the standard's text has it (FMI 3.0.2 sec.
2.2, 2.3, 4.2): the calls it refuses in each state, arrays and nValues, the types, FMU states and logging.
"""

from __future__ import annotations

import ctypes as ct
import json
import math
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

OK, WARNING, DISCARD, ERROR, FATAL = range(5)
LOGGER = ct.CFUNCTYPE(None, ct.c_void_p, ct.c_int, ct.c_char_p, ct.c_char_p)
VR = ct.c_uint32


class Fmu:
    """One unpacked FMI 3.0 FMU: its binary, its variables by name (value reference, type, size)."""

    def __init__(self, folder: str) -> None:
        self.folder = Path(folder)
        root = ET.parse(self.folder / "modelDescription.xml").getroot()
        assert root.get("fmiVersion") == "3.0", root.get("fmiVersion")
        self.token = root.get("instantiationToken")
        model = root.find("CoSimulation").get("modelIdentifier")
        self.lib = ct.CDLL(str(self.folder / "binaries" / "x86_64-linux" / f"{model}.so"))
        self.vars = {}
        for v in root.find("ModelVariables"):
            dims = v.findall("Dimension")
            size = 1
            for d in dims:
                size *= int(d.get("start"))
            self.vars[v.get("name")] = dict(vr=int(v.get("valueReference")), type=v.tag, size=size,
                                            causality=v.get("causality"), start=v.get("start"))  # fmt: skip
        self.messages: list[tuple[int, str]] = []
        self._logger = LOGGER(lambda env, status, category, message: self.messages.append((status, message.decode())))
        f = self.lib
        f.fmi3InstantiateCoSimulation.restype = ct.c_void_p
        f.fmi3InstantiateCoSimulation.argtypes = [
            ct.c_char_p,
            ct.c_char_p,
            ct.c_char_p,
            ct.c_bool,
            ct.c_bool,
            ct.c_bool,
            ct.c_bool,
            ct.c_void_p,
            ct.c_size_t,
            ct.c_void_p,
            LOGGER,
            ct.c_void_p,
        ]
        f.fmi3InstantiateModelExchange.restype = ct.c_void_p
        f.fmi3InstantiateModelExchange.argtypes = [ct.c_char_p, ct.c_char_p, ct.c_char_p, ct.c_bool, ct.c_bool,
                                                   ct.c_void_p, LOGGER]  # fmt: skip
        f.fmi3FreeInstance.argtypes = [ct.c_void_p]
        f.fmi3FreeInstance.restype = None
        f.fmi3EnterInitializationMode.argtypes = [
            ct.c_void_p,
            ct.c_bool,
            ct.c_double,
            ct.c_double,
            ct.c_bool,
            ct.c_double,
        ]
        f.fmi3DoStep.argtypes = [ct.c_void_p, ct.c_double, ct.c_double, ct.c_bool] + [ct.c_void_p] * 4
        for name in ("fmi3ExitInitializationMode", "fmi3Terminate", "fmi3Reset", "fmi3EnterEventMode",
                     "fmi3EnterStepMode", "fmi3EnterConfigurationMode"):  # fmt: skip
            getattr(f, name).argtypes = [ct.c_void_p]
        for name, ctype in (("Float64", ct.c_double), ("Int32", ct.c_int32), ("Boolean", ct.c_bool),
                            ("String", ct.c_char_p), ("Float32", ct.c_float)):  # fmt: skip
            getattr(f, f"fmi3Get{name}").argtypes = [
                ct.c_void_p,
                ct.POINTER(VR),
                ct.c_size_t,
                ct.POINTER(ctype),
                ct.c_size_t,
            ]
            getattr(f, f"fmi3Set{name}").argtypes = [
                ct.c_void_p,
                ct.POINTER(VR),
                ct.c_size_t,
                ct.POINTER(ctype),
                ct.c_size_t,
            ]
        f.fmi3GetFMUState.argtypes = [ct.c_void_p, ct.POINTER(ct.c_void_p)]
        f.fmi3SetFMUState.argtypes = [ct.c_void_p, ct.c_void_p]
        f.fmi3FreeFMUState.argtypes = [ct.c_void_p, ct.POINTER(ct.c_void_p)]
        f.fmi3SerializedFMUStateSize.argtypes = [ct.c_void_p, ct.c_void_p, ct.POINTER(ct.c_size_t)]
        f.fmi3SerializeFMUState.argtypes = [ct.c_void_p, ct.c_void_p, ct.c_char_p, ct.c_size_t]
        f.fmi3DeserializeFMUState.argtypes = [ct.c_void_p, ct.c_char_p, ct.c_size_t, ct.POINTER(ct.c_void_p)]

    def instantiate(self, name="host", logging=True, event_mode=False, token=None, early_return=False):
        resources = str(self.folder / "resources") + "/"
        return self.lib.fmi3InstantiateCoSimulation(name.encode(), (token or self.token).encode(), resources.encode(),
                                                    False, logging, event_mode, early_return, None, 0, None,
                                                    self._logger, None)  # fmt: skip

    def last(self) -> str:
        return self.messages[-1][1] if self.messages else ""

    def get(self, c, kind, names, n_values=None):
        vrs = [self.vars[n]["vr"] for n in names]
        n = sum(self.vars[x]["size"] for x in names) if n_values is None else n_values
        ctype = {"Float64": ct.c_double, "Int32": ct.c_int32, "Boolean": ct.c_bool, "String": ct.c_char_p}[kind]
        values = (ctype * max(n, 1))()
        status = getattr(self.lib, f"fmi3Get{kind}")(c, (VR * len(vrs))(*vrs), len(vrs), values, n)
        out = [v.decode() if isinstance(v, bytes) else v for v in values[:n]]
        return status, out

    def set(self, c, kind, names, values, n_values=None):
        vrs = [self.vars[n]["vr"] for n in names]
        ctype = {"Float64": ct.c_double, "Int32": ct.c_int32, "Boolean": ct.c_bool, "String": ct.c_char_p}[kind]
        raw = [v.encode() if isinstance(v, str) else v for v in values]
        n = len(values) if n_values is None else n_values
        return getattr(self.lib, f"fmi3Set{kind}")(
            c, (VR * len(vrs))(*vrs), len(vrs), (ctype * max(len(raw), 1))(*raw), n
        )

    def step(self, c, t, h):
        flags = [ct.c_bool(), ct.c_bool(), ct.c_bool()]
        last = ct.c_double()
        status = self.lib.fmi3DoStep(c, t, h, True, *[ct.addressof(f) for f in flags], ct.addressof(last))
        return status, [f.value for f in flags], last.value


def names_of(fmu: Fmu, causality: str, kind: str = "Float64") -> list[str]:
    return [n for n, v in fmu.vars.items() if v["causality"] == causality and v["type"] == kind]


def states_case(fmu: Fmu) -> dict:
    """The state machine's refusals and moves, with the messages."""
    out = {}
    c = fmu.instantiate()
    outputs = names_of(fmu, "output")
    out["get_in_instantiated"] = [fmu.get(c, "Float64", outputs[:1])[0], fmu.last()]
    fmu.lib.fmi3Reset(c)
    out["step_in_instantiated"] = [fmu.step(c, 0.0, 1e-3)[0], fmu.last()]
    fmu.lib.fmi3Reset(c)
    out["event_mode"] = [fmu.lib.fmi3EnterEventMode(c), fmu.last()]
    fmu.lib.fmi3Reset(c)
    out["configuration_mode"] = [fmu.lib.fmi3EnterConfigurationMode(c), fmu.last()]
    fmu.lib.fmi3Reset(c)
    out["enter"] = fmu.lib.fmi3EnterInitializationMode(c, False, 0.0, 0.0, True, 0.01)
    out["set_output"] = [fmu.set(c, "Float64", outputs[:1], [0.0] * fmu.vars[outputs[0]]["size"]), fmu.last()]
    fmu.lib.fmi3Reset(c)
    fmu.lib.fmi3EnterInitializationMode(c, False, 0.0, 0.0, True, 0.01)
    out["exit"] = fmu.lib.fmi3ExitInitializationMode(c)
    out["step_mode"] = fmu.step(c, 0.0, 1e-3)
    out["enter_step_mode"] = [fmu.lib.fmi3EnterStepMode(c), fmu.last()]
    fmu.lib.fmi3Reset(c)
    fmu.lib.fmi3EnterInitializationMode(c, False, 0.0, 0.0, True, 0.002)
    fmu.lib.fmi3ExitInitializationMode(c)
    fmu.step(c, 0.0, 1e-3)
    fmu.step(c, 1e-3, 1e-3)
    out["past_stop_time"] = [fmu.step(c, 2e-3, 1e-3)[0], fmu.last()]
    out["after_error_get"] = fmu.get(c, "Float64", outputs[:1])[0]
    out["after_error_terminate"] = [fmu.lib.fmi3Terminate(c), fmu.last()]
    out["after_error_reset"] = fmu.lib.fmi3Reset(c)
    fmu.lib.fmi3FreeInstance(c)
    bad = fmu.instantiate(token="not-the-token")
    out["wrong_token"] = [bad is None, fmu.last()]
    events = fmu.instantiate(event_mode=True)
    out["event_mode_used"] = [events is None, fmu.last()]
    early = fmu.instantiate(early_return=True)  # the importer could take an early return: the FMU never returns one
    fmu.lib.fmi3EnterInitializationMode(early, False, 0.0, 0.0, False, 0.0)
    fmu.lib.fmi3ExitInitializationMode(early)
    out["early_return_allowed"] = [early is not None, fmu.step(early, 0.0, 1e-3)]
    fmu.lib.fmi3FreeInstance(early)
    me = fmu.lib.fmi3InstantiateModelExchange(b"me", fmu.token.encode(), str(fmu.folder / "resources").encode(),
                                              False, True, None, fmu._logger)  # fmt: skip
    out["model_exchange"] = [me is None, fmu.last()]
    return out


def values_case(fmu: Fmu) -> dict:
    """Arrays and nValues, value references that are no variable, every type, the independent variable."""
    out = {}
    c = fmu.instantiate()
    fmu.lib.fmi3EnterInitializationMode(c, False, 0.0, 0.0, False, 0.0)
    arrays = [n for n, v in fmu.vars.items() if v["size"] > 1]
    array = arrays[0]
    size = fmu.vars[array]["size"]
    kind = fmu.vars[array]["type"]
    out["array"] = [array, size, kind]
    out["n_values_wrong"] = [fmu.get(c, kind, [array], n_values=size - 1)[0], fmu.last()]
    status, values = fmu.get(c, kind, [array])
    out["n_values_right"] = [status, values]
    element = fmu.vars[array]["vr"] + 1
    vrs = (VR * 1)(element)
    buffer = (ct.c_double * 1)()
    out["element_reference"] = [fmu.lib.fmi3GetFloat64(c, vrs, 1, buffer, 1), fmu.last()]
    fmu.lib.fmi3Reset(c)
    fmu.lib.fmi3EnterInitializationMode(c, False, 0.0, 0.5, False, 0.0)
    vrs = (VR * 1)(10**6)
    out["unknown_reference"] = [fmu.lib.fmi3GetFloat64(c, vrs, 1, buffer, 1), fmu.last()]
    fmu.lib.fmi3Reset(c)
    fmu.lib.fmi3EnterInitializationMode(c, False, 0.0, 0.5, False, 0.0)
    out["time"] = fmu.get(c, "Float64", ["time"])
    out["set_time"] = [fmu.set(c, "Float64", ["time"], [1.0]), fmu.last()]
    fmu.lib.fmi3Reset(c)
    fmu.lib.fmi3EnterInitializationMode(c, False, 0.0, 0.0, False, 0.0)
    for kind in ("Int32", "Boolean", "String"):
        params = names_of(fmu, "parameter", kind)
        if params:
            out[kind] = [*fmu.get(c, kind, params[:1]), params[0]]
    wrong_type = names_of(fmu, "parameter", "Float64")[:1] or names_of(fmu, "input")[:1]
    out["wrong_type"] = [fmu.get(c, "Int32", wrong_type)[0], fmu.last()]
    fmu.lib.fmi3FreeInstance(c)
    return out


def run(fmu: Fmu, c, steps: int, h: float, t0: float = 0.0) -> list[list[float]]:
    outputs = names_of(fmu, "output")
    rows = []
    for k in range(steps):
        status, values = fmu.get(c, "Float64", outputs)
        assert status <= WARNING, (status, fmu.last())
        rows.append(values)
        status, _, _ = fmu.step(c, t0 + k * h, h)
        assert status == OK, (status, fmu.last())
    return rows


def fmu_state_case(fmu: Fmu) -> dict:
    """An FMU state taken after 50 steps, serialized, restored: the next 50 steps repeat; foreign bytes refused."""
    out = {}
    h = 1e-3
    c = fmu.instantiate()
    fmu.lib.fmi3EnterInitializationMode(c, False, 0.0, 0.0, False, 0.0)
    fmu.lib.fmi3ExitInitializationMode(c)
    run(fmu, c, 50, h)
    state = ct.c_void_p()
    out["get_state"] = fmu.lib.fmi3GetFMUState(c, ct.byref(state))
    size = ct.c_size_t()
    fmu.lib.fmi3SerializedFMUStateSize(c, state, ct.byref(size))
    buffer = ct.create_string_buffer(size.value)
    out["serialize"] = fmu.lib.fmi3SerializeFMUState(c, state, buffer, size.value)
    first = run(fmu, c, 50, h, 50 * h)
    restored = ct.c_void_p()
    out["deserialize"] = fmu.lib.fmi3DeserializeFMUState(c, buffer.raw, size.value, ct.byref(restored))
    out["set_state"] = fmu.lib.fmi3SetFMUState(c, restored)
    second = run(fmu, c, 50, h, 50 * h)
    out["repeat_max_diff"] = max(abs(a - b) for ra, rb in zip(first, second) for a, b in zip(ra, rb))
    corrupt = bytearray(buffer.raw)
    corrupt[-1] ^= 0xFF
    other = ct.c_void_p()
    out["corrupt"] = [fmu.lib.fmi3DeserializeFMUState(c, bytes(corrupt), size.value, ct.byref(other)), fmu.last()]
    fmu.lib.fmi3FreeInstance(c)
    return out


def discard_case(fmu: Fmu) -> dict:
    """A non-finite input refuses the step with fmi3Discard and the FMU stays in Step Mode; a finite one steps."""
    out = {}
    c = fmu.instantiate()
    fmu.lib.fmi3EnterInitializationMode(c, False, 0.0, 0.0, False, 0.0)
    fmu.lib.fmi3ExitInitializationMode(c)
    inputs = names_of(fmu, "input")
    name = inputs[0]
    size = fmu.vars[name]["size"]
    _, good = fmu.get(c, "Float64", [name])
    fmu.set(c, "Float64", [name], [math.nan] * size)
    status, flags, last = fmu.step(c, 0.0, 1e-3)
    out["nan_step"] = [status, flags, last, fmu.last()]
    fmu.set(c, "Float64", [name], good)
    status, flags, last = fmu.step(c, 0.0, 1e-3)
    out["retry"] = [status, last]
    status, _, _ = fmu.step(c, 1e-3, 1e6)  # too many sub-steps for an arm: refused before any change
    out["long_step"] = [status, fmu.last()]
    out["after_long_step"] = fmu.step(c, 1e-3, 1e-3)[0]
    fmu.lib.fmi3FreeInstance(c)
    return out


def bad_parameter_case(fmu: Fmu, name: str, value: float) -> dict:
    c = fmu.instantiate()
    fmu.lib.fmi3EnterInitializationMode(c, False, 0.0, 0.0, False, 0.0)
    fmu.set(c, "Float64", [name], [value] * fmu.vars[name]["size"])
    status = fmu.lib.fmi3ExitInitializationMode(c)
    out = {"exit": [status, fmu.last()]}
    fmu.lib.fmi3FreeInstance(c)
    return out


def silent_case(fmu: Fmu) -> dict:
    """loggingOn = false: the logger is never called, not even for an error (FMI 3.0 sec. 2.3.1)."""
    fmu.messages.clear()
    c = fmu.instantiate(logging=False)
    status = fmu.step(c, 0.0, 1e-3)[0]
    fmu.lib.fmi3FreeInstance(c)
    return {"status": status, "messages": len(fmu.messages)}


def together_case(fmus: list[Fmu]) -> dict:
    """Every FMU given, one instance each, in one process: each steps 100 times with finite outputs."""
    instances = []
    for k, fmu in enumerate(fmus):
        c = fmu.instantiate(f"i{k}")
        fmu.lib.fmi3EnterInitializationMode(c, False, 0.0, 0.0, False, 0.0)
        fmu.lib.fmi3ExitInitializationMode(c)
        instances.append((fmu, c))
    finite = {}
    for fmu, c in instances:
        rows = run(fmu, c, 100, 1e-3)
        finite[fmu.folder.name] = all(math.isfinite(x) for row in rows for x in row)
    for fmu, c in instances:
        fmu.lib.fmi3Terminate(c)
        fmu.lib.fmi3FreeInstance(c)
    return finite


def fuzz_case(fmu: Fmu, seed: int, calls: int) -> dict:
    """Random calls in random states with random arguments (bad references, wrong nValues, NULL arrays,
    non-finite values and step sizes, garbage FMU states): the process must not crash or hang, and an output
    read with fmi3OK or fmi3Warning is finite."""
    import random

    rng = random.Random(seed)
    lib = fmu.lib
    outputs = names_of(fmu, "output")
    reals = [n for n, v in fmu.vars.items() if v["type"] == "Float64"]
    specials = [math.nan, math.inf, -math.inf, 0.0, -1.0, 1e308, 1e-3]
    c, t, state, serialized, statuses = None, 0.0, ct.c_void_p(), b"", {}
    for _ in range(calls):
        op = rng.choice(["inst", "free", "enter", "exit", "step", "step", "step", "get", "get", "set", "set",
                         "int", "bool", "string", "term", "reset", "getstate", "setstate", "serialize",
                         "deserialize", "event", "null"])  # fmt: skip
        if op == "inst" or c is None:
            if c is not None:
                lib.fmi3FreeInstance(c)
            c, t, state = fmu.instantiate(logging=rng.random() < 0.5), 0.0, ct.c_void_p()
            continue
        if op == "free":
            lib.fmi3FreeInstance(c)
            c = None
            continue
        if op == "enter":
            stop = rng.choice([0.01, 1.0, math.nan, -1.0])
            status = lib.fmi3EnterInitializationMode(c, rng.random() < 0.5, 1e-6, 0.0, rng.random() < 0.5, stop)
        elif op == "exit":
            status = lib.fmi3ExitInitializationMode(c)
        elif op == "step":
            h = rng.choice([1e-3, 1e-3, 1e-3, 0.0, -1e-3, math.nan, math.inf, 10.0])
            at = t if rng.random() < 0.9 else t + 1.0
            status, _, _ = fmu.step(c, at, h)
            if status <= WARNING:
                t += h
        elif op == "get":
            names = rng.sample(reals, k=min(len(reals), rng.randint(1, 3)))
            n = sum(fmu.vars[x]["size"] for x in names) + rng.choice([0, 0, 0, -1, 1])
            status, values = fmu.get(c, "Float64", names, n_values=max(n, 0))
            if status <= WARNING and n == sum(fmu.vars[x]["size"] for x in names):
                k = 0
                for name in names:
                    size = fmu.vars[name]["size"]
                    if name in outputs and not all(math.isfinite(v) for v in values[k : k + size]):
                        return {"silent_nan": [name, values[k : k + size], status]}
                    k += size
        elif op == "set":
            name = rng.choice(reals)
            size = fmu.vars[name]["size"]
            values = [rng.choice(specials) for _ in range(size)]
            status = fmu.set(c, "Float64", [name], values, n_values=size + rng.choice([0, 0, 0, -1, 1]))
        elif op in ("int", "bool", "string"):
            kind = {"int": "Int32", "bool": "Boolean", "string": "String"}[op]
            names = names_of(fmu, "parameter", kind) or reals[:1]
            value = {"Int32": rng.choice([0, -5, 3, 2**31 - 1]), "Boolean": rng.random() < 0.5,
                     "String": rng.choice(["", "x", "rk4", "a" * 5000])}[kind]  # fmt: skip
            status = fmu.set(c, kind, names[:1], [value]) if rng.random() < 0.5 else fmu.get(c, kind, names[:1])[0]
        elif op == "term":
            status = lib.fmi3Terminate(c)
        elif op == "reset":
            status = lib.fmi3Reset(c)
            t = 0.0
        elif op == "getstate":
            status = lib.fmi3GetFMUState(c, ct.byref(state))
        elif op == "setstate":
            status = lib.fmi3SetFMUState(c, state if rng.random() < 0.8 else ct.c_void_p(12345))
        elif op == "serialize":
            size = ct.c_size_t()
            status = lib.fmi3SerializedFMUStateSize(c, state, ct.byref(size))
            if status == OK:
                buffer = ct.create_string_buffer(size.value)
                status = lib.fmi3SerializeFMUState(c, state, buffer, size.value)
                serialized = buffer.raw
        elif op == "deserialize":
            data = bytes(rng.getrandbits(8) for _ in range(len(serialized))) if rng.random() < 0.3 else serialized
            other = ct.c_void_p()
            status = lib.fmi3DeserializeFMUState(c, data, len(data), ct.byref(other))
        elif op == "event":
            status = rng.choice([lib.fmi3EnterEventMode, lib.fmi3EnterStepMode, lib.fmi3EnterConfigurationMode])(c)
        else:  # NULL arrays with a count
            status = lib.fmi3GetFloat64(c, None, 2, None, 2)
        statuses[status] = statuses.get(status, 0) + 1
    if c is not None:
        lib.fmi3FreeInstance(c)
    return {"statuses": {str(k): v for k, v in sorted(statuses.items())}}


def main() -> None:
    case = sys.argv[1]
    if case == "fuzz":  # FOLDER SEED CALLS
        print(json.dumps(fuzz_case(Fmu(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]))))
        return
    if case == "bad_parameter":  # FOLDER NAME VALUE
        print(json.dumps(bad_parameter_case(Fmu(sys.argv[2]), sys.argv[3], float(sys.argv[4]))))
        return
    fmus = [Fmu(folder) for folder in sys.argv[2:]]
    if case == "together":
        result = together_case(fmus)
    else:
        result = {"states": states_case, "values": values_case, "fmu_state": fmu_state_case,
                  "discard": discard_case, "silent": silent_case}[case](fmus[0])  # fmt: skip
    print(json.dumps(result))


if __name__ == "__main__":
    main()
