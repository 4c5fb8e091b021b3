"""A dynamic conformance check of any FMI 2.0 Co-Simulation FMU (``dmp-cosim check-fmu``).

``fmpy validate`` reads only the XML; this calls the binary. Every check is a list of FMI calls
(a *segment*) that :mod:`co_sim.conformance_case` runs by raw ctypes in a child process, a plain
Python host that imports only the standard library. The child reports each call as it happens, so
the record of a crash stops at the call that crashed. The parent plans the segments from the model
description, runs them (two workers), and judges the records against the FMI 2.0 Co-Simulation
state machine (spec sec. 4.2.4, :data:`ALLOWED`):

* ``crash``: killed by a signal, or died, in the middle of a case;
* ``hang``: a case ran longer than the timeout (60 s);
* ``abnormal exit``: the case was over but the process then exited non-zero or by a signal;
* ``silent NaN``: a getReal answered fmi2OK/fmi2Warning with a non-finite value (one not set so);
* ``illegal OK``: a call that is illegal answered fmi2OK (also: an instantiation that must fail
  returned an instance; a garbage serialized state was accepted);
* ``bad value accepted``: a non-finite parameter, or one outside its declared min/max, was accepted
  (exitInitializationMode, or a later setReal of a tunable, returned fmi2OK);
* ``mismatch``: a round trip that must be bit-identical was not;
* ``setup failed``: the FMU could not be instantiated with correct arguments.

Deterministic checks of one kind share a process, each with its own instances, freed at its end; a
crash ends only the case it happened in (the process is started again from the next case) and the
exit of each such process is a case of its own. Every fuzz case, every exit case and every host run
has its own process. FMUs differ in how strictly they follow the state machine, so the judge keeps a
set of states an instance may be in (see :class:`Replay`).
"""

from __future__ import annotations

import json
import math
import os
import random
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

# -- the FMI 2.0 Co-Simulation state machine -----------------------------------------------------------------
STATES = ("instantiated", "initializationMode", "stepComplete", "stepFailed", "terminated", "error", "fatal")
_ALL = frozenset(STATES) - {"fatal"}
_GET = frozenset({"initializationMode", "stepComplete", "stepFailed", "terminated", "error"})
_SET = frozenset({"instantiated", "initializationMode", "stepComplete"})
_STATUS = frozenset({"stepComplete", "stepFailed", "terminated"})

#: function -> the states where it may be called (set* further by the variable, :func:`settable_states`)
ALLOWED: dict[str, frozenset[str]] = {
    "setDebugLogging": _ALL,
    "free": _ALL,
    "setupExperiment": frozenset({"instantiated"}),
    "enterInitializationMode": frozenset({"instantiated"}),
    "exitInitializationMode": frozenset({"initializationMode"}),
    "terminate": frozenset({"stepComplete", "stepFailed"}),
    "reset": _ALL,
    **{f"get{t}": _GET for t in ("Real", "Integer", "Boolean", "String")},
    **{f"set{t}": _SET for t in ("Real", "Integer", "Boolean", "String")},
    **dict.fromkeys(
        ("getFMUstate", "setFMUstate", "freeFMUstate", "serializedFMUstateSize", "serializeFMUstate"), _ALL
    ),
    "deSerializeFMUstate": _ALL,
    "getDirectionalDerivative": _GET,
    "setRealInputDerivatives": _SET,
    "getRealOutputDerivatives": frozenset({"stepComplete", "stepFailed", "terminated", "error"}),
    "doStep": frozenset({"stepComplete"}),
    "cancelStep": frozenset(),  # only in stepInProgress, which a synchronous doStep never leaves the FMU in
    **dict.fromkeys(("getStatus", "getRealStatus", "getIntegerStatus", "getBooleanStatus", "getStringStatus"), _STATUS),
}
#: function -> the state after it answered fmi2OK (others keep the state; see :class:`Replay`)
ON_OK = {
    "enterInitializationMode": frozenset({"initializationMode"}),
    "exitInitializationMode": frozenset({"stepComplete"}),
    "terminate": frozenset({"terminated"}),
    "reset": frozenset({"instantiated"}),
    "doStep": frozenset({"stepComplete"}),
}
FMI_TYPES = ("Real", "Integer", "Boolean", "String")
#: classifications, most severe first (a case's classification is its most severe finding)
CLASSES = (
    "crash",
    "hang",
    "abnormal exit",
    "silent NaN",
    "illegal OK",
    "bad value accepted",
    "mismatch",
    "setup failed",
)
BAD_REALS = (math.nan, math.inf, -math.inf, 1e308)
_STATUS_NAMES = {0: "fmi2OK", 1: "fmi2Warning", 2: "fmi2Discard", 3: "fmi2Error", 4: "fmi2Fatal", 5: "fmi2Pending"}
RUNNER = Path(__file__).with_name("conformance_case.py")


# -- what the model description says ------------------------------------------------------------------------
@dataclass(frozen=True)
class Variable:
    """A scalar variable: ``type`` is Real, Integer (also for Enumeration), Boolean or String."""

    name: str
    vr: int
    type: str
    causality: str
    variability: str
    initial: str | None
    start: object
    min: float | None = None
    max: float | None = None


@dataclass(frozen=True)
class Facts:
    """The model description facts the checks need, and where the FMU was unpacked."""

    path: Path
    unpacked: Path
    model_identifier: str
    guid: str
    variables: tuple[Variable, ...]
    can_get_set: bool = False
    can_serialize: bool = False
    provides_directional_derivative: bool = False
    max_output_derivative_order: int = 0
    has_model_exchange: bool = False
    has_resources: bool = False
    step: float = 1e-3
    categories: tuple[str, ...] = ()

    @property
    def binary(self) -> Path:
        return self.unpacked / "binaries" / "linux64" / f"{self.model_identifier}.so"

    @property
    def resource_uri(self) -> str:
        return (self.unpacked / "resources").as_uri()

    def of_type(self, kind: str) -> dict[int, Variable]:
        return {v.vr: v for v in self.variables if v.type == kind}

    def where(self, kind: str = "Real", causality: str | None = None, variability: str | None = None) -> list:
        return [
            v
            for v in self.variables
            if v.type == kind
            and (causality is None or v.causality == causality)
            and (variability is None or v.variability == variability)
        ]

    @property
    def inputs(self) -> list[Variable]:
        return self.where("Real", "input")

    @property
    def outputs(self) -> list[Variable]:
        return self.where("Real", "output")

    @property
    def past_last_vr(self) -> int:
        return max((v.vr for v in self.variables), default=-1) + 1


def _number(text) -> float | None:
    try:
        return None if text is None else float(text)
    except ValueError:
        return None


def _start(kind: str, text):
    """The start value as a Python value of the FMI type (a neutral one when there is none)."""
    if kind == "Real":
        value = _number(text)
        return 0.0 if value is None or not math.isfinite(value) else value
    if kind == "Integer":
        value = _number(text)
        return 0 if value is None else int(value)
    if kind == "Boolean":
        return 1 if str(text).lower() in ("true", "1") else 0
    return "" if text is None else str(text)


def read_facts(fmu: str | Path, unpacked: str | Path) -> Facts:
    """Read the model description of ``fmu`` (unpacked in ``unpacked``) with fmpy."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu))
    cs = md.coSimulation
    if cs is None:
        raise ValueError(f"{fmu} is not a Co-Simulation FMU")
    types = {t.name: t for t in md.typeDefinitions}
    variables = []
    for v in md.modelVariables:
        kind = "Integer" if v.type == "Enumeration" else v.type
        declared = types.get(getattr(v.declaredType, "name", None)) if v.declaredType is not None else None
        low = v.min if v.min is not None else getattr(declared, "min", None)
        high = v.max if v.max is not None else getattr(declared, "max", None)
        variables.append(
            Variable(
                v.name,
                int(v.valueReference),
                kind,
                v.causality or "local",
                v.variability or "continuous",
                v.initial,
                _start(kind, v.start),
                _number(low) if kind == "Real" else None,
                _number(high) if kind == "Real" else None,
            )
        )
    resources = Path(unpacked) / "resources"
    experiment = md.defaultExperiment
    step = _number(experiment.stepSize) if experiment is not None else None
    return Facts(
        path=Path(fmu),
        unpacked=Path(unpacked),
        model_identifier=cs.modelIdentifier,
        guid=md.guid,
        variables=tuple(variables),
        can_get_set=bool(cs.canGetAndSetFMUstate),
        can_serialize=bool(cs.canSerializeFMUstate) and bool(cs.canGetAndSetFMUstate),
        provides_directional_derivative=bool(cs.providesDirectionalDerivative),
        max_output_derivative_order=int(cs.maxOutputDerivativeOrder or 0),
        has_model_exchange=md.modelExchange is not None,
        has_resources=resources.is_dir() and any(resources.iterdir()),
        step=step if step and step > 0 and math.isfinite(step) else 1e-3,
        categories=tuple(c.name for c in md.logCategories),
    )


# -- legality of a call ---------------------------------------------------------------------------------------
def settable_states(var: Variable) -> frozenset[str]:
    """Where fmi2Set<type> may set ``var``: instantiated (initial exact/approx, or an input),
    initializationMode (initial exact, or an input), stepComplete (an input, or a tunable parameter);
    never an output, calculatedParameter, local, independent or constant."""
    if var.causality not in ("input", "parameter") or var.variability == "constant":
        return frozenset()
    states = set()
    if var.initial in ("exact", "approx") or var.causality == "input":
        states.add("instantiated")
    if var.initial == "exact" or var.causality == "input":
        states.add("initializationMode")
    if var.causality == "input" or var.variability == "tunable":
        states.add("stepComplete")
    return frozenset(states)


def legal_states(op: dict, facts: Facts) -> frozenset[str]:
    """The states in which ``op`` is a legal call (empty: an argument error, illegal in every state)."""
    name = op["op"]
    if op.get("bad") or op.get("null_c"):
        return frozenset()
    legal = ALLOWED[name]
    if name[:3] in ("get", "set") and name[3:] in FMI_TYPES:
        kind = name[3:]
        known = facts.of_type(kind)
        n = op.get("n", len(op.get("vrs", [])))
        if n and (op.get("null_vr") or op.get("null_values")):
            return frozenset()
        if n != len(op.get("vrs", [])) or any(vr not in known for vr in op.get("vrs", [])):
            return frozenset()
        if name.startswith("set"):
            for vr in op["vrs"]:
                legal = legal & settable_states(known[vr])
    elif name == "doStep":
        if "t" in op or op.get("t_offset") or not (math.isfinite(op["h"]) and op["h"] > 0):
            return frozenset()
    elif name in ("getFMUstate", "setFMUstate", "freeFMUstate") and not facts.can_get_set:
        return frozenset()
    elif name in ("serializedFMUstateSize", "serializeFMUstate", "deSerializeFMUstate") and not facts.can_serialize:
        return frozenset()
    elif name == "getDirectionalDerivative":
        real = facts.of_type("Real")
        if not facts.provides_directional_derivative or any(vr not in real for vr in op["unknown"] + op["known"]):
            return frozenset()
    elif name == "setRealInputDerivatives":
        if any(vr not in {v.vr for v in facts.inputs} for vr in op["vrs"]):
            return frozenset()
    elif name == "getRealOutputDerivatives":
        outputs = {v.vr for v in facts.outputs}
        if any(vr not in outputs for vr in op["vrs"]) or any(
            not 1 <= k <= facts.max_output_derivative_order for k in op["orders"]
        ):
            return frozenset()
    elif name in ("getStatus", "getRealStatus", "getIntegerStatus", "getBooleanStatus", "getStringStatus"):
        if op.get("null_ptr") or op.get("kind", 0) not in (0, 1, 2, 3):
            return frozenset()
    elif name == "setDebugLogging":
        categories = op.get("categories")
        if op.get("n", len(categories or [])) and categories is None:
            return frozenset()
        if any(c not in facts.categories for c in categories or []):
            return frozenset()
    return legal


def is_bad_parameter(var: Variable, value: float) -> bool:
    """A non-finite value, or one outside the declared min/max, for a Real parameter."""
    if var.causality != "parameter" or var.type != "Real":
        return False
    if not math.isfinite(value):
        return True
    return (var.min is not None and value < var.min) or (var.max is not None and value > var.max)


# -- the plan -------------------------------------------------------------------------------------------------
@dataclass
class Segment:
    """One case: a list of ops for the case runner; ``compare`` pairs read tags that must be bit-identical."""

    family: str
    description: str
    ops: list[dict]
    compare: tuple[tuple[str, str], ...] = ()
    seed: int | None = None
    index: int | None = None


@dataclass
class Job:
    """Segments that run in one process (``grouped``: its exit is a case of its own), or a host run."""

    label: str
    segments: list[Segment]
    grouped: bool = False
    host: tuple[str, list[str]] | None = None  # (host name, command) of a host run


class Program:
    """Builds the ops of a segment for one FMU; each op carries its legal states (``legal``)."""

    def __init__(self, facts: Facts) -> None:
        self.facts = facts
        self.ops: list[dict] = []

    def add(self, op: dict, judge: bool = True) -> Program:
        if op["op"] not in ("instantiate", "statm", "getVersion", "getTypesPlatform") and judge:
            op["legal"] = sorted(legal_states(op, self.facts))
        self.ops.append(op)
        return self

    def call(self, name: str, inst: str = "a", **args) -> Program:
        return self.add({"op": name, "inst": inst, **args})

    def instantiate(self, inst: str = "a", **args) -> Program:
        op = {"op": "instantiate", "inst": inst, "name": inst, "type": 1, "guid": self.facts.guid}
        return self.add({**op, "resource": self.facts.resource_uri, "visible": 0, "logging": 1, **args})

    def start(self, inst: str = "a", parameters: dict[int, float] | None = None) -> Program:
        """Instantiate, set Real parameters, setupExperiment, enter and exit initialization mode."""
        self.instantiate(inst)
        for vr, value in (parameters or {}).items():
            self.call("setReal", inst, vrs=[vr], values=[value])
        self.call("setupExperiment", inst, tol_defined=0, tol=0.0, start=0.0, stop_defined=0, stop=0.0)
        return self.call("enterInitializationMode", inst).call("exitInitializationMode", inst)

    def read(self, inst: str = "a", tag: str | None = None) -> Program:
        outputs = [v.vr for v in self.facts.outputs]
        if outputs:
            self.call("getReal", inst, vrs=outputs, **({"tag": tag} if tag else {}))
        return self

    def set_inputs(self, inst: str = "a", k: int = 0) -> Program:
        """All Real inputs in one setReal: their start values, slightly varied with the step count ``k``."""
        inputs = self.facts.inputs
        if inputs:
            self.call("setReal", inst, vrs=[v.vr for v in inputs], values=[v.start + 1e-3 * (k % 5) for v in inputs])
        return self

    def steps(self, n: int, inst: str = "a", tag: str | None = None, no_prior: int = 1) -> Program:
        for k in range(n):
            self.set_inputs(inst, k)
            self.call("doStep", inst, h=self.facts.step, no_prior=no_prior)
            self.read(inst, tag)
        return self

    def end(self, inst: str = "a") -> Program:
        return self.call("terminate", inst).call("free", inst)


@dataclass(frozen=True)
class CheckOptions:
    """What ``check-fmu`` runs: fuzz cases, their seed, per-case timeout, workers, hosts."""

    fuzz: int = 0
    seed: int = 0
    timeout: float = 60.0
    workers: int = 2
    hosts: bool = False
    host_runs: int = 20
    host_steps: int = 20
    cycles: int = 30
    fuzz_calls: int = 40
    memory_mb: int = 4096  # address space of a case process (RLIMIT_AS); 0: no limit


#: reachable states and how a segment reaches them
_REACH: dict[str, Callable[[Program], Program]] = {
    "instantiated": lambda p: p.instantiate(),
    "initializationMode": lambda p: p.instantiate().call("setupExperiment").call("enterInitializationMode"),
    "stepComplete": lambda p: p.start(),
    "terminated": lambda p: p.start().call("doStep", h=p.facts.step).call("terminate"),
}


def _variable_classes(facts: Facts, kind: str) -> list[tuple[str, Variable]]:
    """One variable of type ``kind`` per kind of variable (causality, variability)."""
    seen: dict[str, Variable] = {}
    for v in facts.where(kind):
        label = v.causality if v.causality != "parameter" else f"{v.variability} parameter"
        seen.setdefault(label, v)
    return list(seen.items())


def _calls(facts: Facts) -> list[tuple[str, Callable[[Program], Program]]]:
    """(description, what to add to a program) for every FMI function of an instance, legal arguments."""
    h = facts.step
    calls: list[tuple[str, Callable[[Program], Program]]] = []
    plain = ("setupExperiment", "enterInitializationMode", "exitInitializationMode", "terminate", "reset")
    for name in plain + ("cancelStep",):
        calls.append((f"fmi2{name[0].upper()}{name[1:]}", lambda p, n=name: p.call(n)))
    calls.append(("fmi2DoStep", lambda p: p.call("doStep", h=h)))
    calls.append(("fmi2SetDebugLogging", lambda p: p.call("setDebugLogging", on=1, categories=list(facts.categories))))
    for kind in FMI_TYPES:
        found = facts.where(kind)
        vrs = [found[0].vr] if found else []
        calls.append((f"fmi2Get{kind}", lambda p, k=kind, vrs=vrs: p.call(f"get{k}", vrs=vrs)))
        for label, v in _variable_classes(facts, kind) or [("no variable", None)]:
            values = [v.start] if v else []
            what = (
                f"fmi2Set{kind} on {'an' if label[0] in 'aeiou' else 'a'} {label} ({v.name})" if v else f"fmi2Set{kind}"
            )
            vrs = [v.vr] if v else []
            calls.append((what, lambda p, k=kind, vrs=vrs, values=values: p.call(f"set{k}", vrs=vrs, values=values)))
    for name, kind in (("getStatus", 0), ("getRealStatus", 2), ("getIntegerStatus", 0), ("getBooleanStatus", 3)):
        calls.append((f"fmi2{name[0].upper()}{name[1:]}", lambda p, n=name, k=kind: p.call(n, kind=k)))
    calls.append(("fmi2GetStringStatus", lambda p: p.call("getStringStatus", kind=1)))
    if facts.can_get_set:
        calls.append(("fmi2GetFMUstate", lambda p: p.call("getFMUstate", slot="s")))
        calls.append(("fmi2SetFMUstate", lambda p: p.call("getFMUstate", slot="s").call("setFMUstate", slot="s")))
        calls.append(("fmi2FreeFMUstate", lambda p: p.call("getFMUstate", slot="s").call("freeFMUstate", slot="s")))
    if facts.can_serialize:
        get = lambda p: p.call("getFMUstate", slot="s")  # noqa: E731
        calls.append(("fmi2SerializedFMUstateSize", lambda p: get(p).call("serializedFMUstateSize", slot="s")))
        calls.append(("fmi2SerializeFMUstate", lambda p: get(p).call("serializeFMUstate", slot="s", blob="b")))
        calls.append(
            (
                "fmi2DeSerializeFMUstate",
                lambda p: get(p).call("serializeFMUstate", slot="s", blob="b").call("deSerializeFMUstate", blob="b"),
            )
        )
    inputs, outputs = facts.inputs, facts.outputs
    if inputs:
        vr = inputs[0].vr
        calls.append(
            (
                "fmi2SetRealInputDerivatives",
                lambda p: p.call("setRealInputDerivatives", vrs=[vr], orders=[1], values=[0.0]),
            )
        )
    if outputs and facts.max_output_derivative_order >= 1:
        vr = outputs[0].vr
        calls.append(
            ("fmi2GetRealOutputDerivatives", lambda p: p.call("getRealOutputDerivatives", vrs=[vr], orders=[1]))
        )
    if inputs and outputs and facts.provides_directional_derivative:
        u, y = inputs[0].vr, outputs[0].vr
        calls.append(
            (
                "fmi2GetDirectionalDerivative",
                lambda p: p.call("getDirectionalDerivative", unknown=[y], known=[u], dv=[1.0]),
            )
        )
    return calls


def _family_calls(facts: Facts) -> list[Job]:
    """Family 1: every function in every reachable state, then the argument errors."""
    jobs = []
    for state, reach in _REACH.items():
        segments = []
        for what, call in _calls(facts):
            program = reach(Program(facts))
            call(program)
            last = program.ops[-1]
            verdict = "legal" if state in last.get("legal", []) else "illegal"
            program.call("free")
            segments.append(Segment("calls", f"{what} in {state} ({verdict})", program.ops))
        jobs.append(Job(f"calls in {state}", segments, grouped=True))
    jobs.append(Job("argument errors", _argument_errors(facts), grouped=True))
    return jobs


def _argument_errors(facts: Facts) -> list[Segment]:
    """NULL component and arrays, unknown and wrong-type value references, bad step sizes and times."""
    h = facts.step
    segments = []

    def case(what: str, build: Callable[[Program], Program]) -> None:
        program = build(Program(facts).start())
        segments.append(Segment("calls", what, program.call("free").ops))

    seen = set()
    for what, call in _calls(facts):
        function = what.split(" ")[0]
        if function not in seen:  # one call per function, not one per kind of variable
            seen.add(function)
            case(f"{function} with a NULL component", lambda p, call=call: _null_component(call, p))
    case("fmi2FreeInstance(NULL)", lambda p: p.call("free", null_c=True))
    for kind in FMI_TYPES:
        found = facts.where(kind)
        vr = found[0].vr if found else 0
        value = found[0].start if found else _start(kind, None)
        for side in ("get", "set"):
            extra = {} if side == "get" else {"values": [value]}
            for what, flag in (("NULL value references", "null_vr"), ("NULL values", "null_values")):
                case(
                    f"fmi2{side.capitalize()}{kind} with {what}, nvr = 1",
                    lambda p, s=side, k=kind, f=flag, e=extra, vr=vr: p.call(f"{s}{k}", vrs=[vr], **{f: True}, **e),
                )
            for what, bad in (("one past the last", facts.past_last_vr), ("0xFFFFFFFF", 0xFFFFFFFF)):
                case(
                    f"fmi2{side.capitalize()}{kind} of value reference {what}",
                    lambda p, s=side, k=kind, b=bad, e=extra: p.call(f"{s}{k}", vrs=[b], **e),
                )
            known = facts.of_type(kind)
            for other in FMI_TYPES:
                wrong = [v for v in facts.where(other) if v.vr not in known]
                if other != kind and wrong:
                    v = wrong[0]
                    values = {} if side == "get" else {"values": [_start(kind, None)]}
                    case(
                        f"fmi2{side.capitalize()}{kind} on a {other} variable ({v.name})",
                        lambda p, s=side, k=kind, vr=v.vr, e=values: p.call(f"{s}{k}", vrs=[vr], **e),
                    )
    for what, step in (("h = 0", {"h": 0.0}), ("h < 0", {"h": -h}), ("h = NaN", {"h": math.nan})):
        case(f"fmi2DoStep with {what}", lambda p, s=step: p.call("doStep", **s))
    for what, step in (("h = inf", {"h": math.inf}), ("h = -inf", {"h": -math.inf})):
        case(f"fmi2DoStep with {what}", lambda p, s=step: p.call("doStep", **s))
    for what, step in (
        ("a currentCommunicationPoint one step ahead", {"h": h, "t_offset": h}),
        ("a currentCommunicationPoint 1 s ahead", {"h": h, "t_offset": 1.0}),
        ("currentCommunicationPoint = NaN", {"h": h, "t": math.nan}),
    ):
        case(f"fmi2DoStep with {what}", lambda p, s=step: p.call("doStep", **s))
    case(
        "fmi2DoStep with a currentCommunicationPoint one step behind",
        lambda p: p.steps(1).call("doStep", h=h, t_offset=-h),
    )
    case(
        "fmi2SetDebugLogging with an unknown category",
        lambda p: p.call("setDebugLogging", on=1, categories=["noSuchCategory"]),
    )
    case("fmi2SetDebugLogging with a NULL category", lambda p: p.call("setDebugLogging", on=1, categories=[None]))
    case(
        "fmi2SetDebugLogging with NULL categories, n = 1",
        lambda p: p.call("setDebugLogging", on=1, categories=None, n=1),
    )
    case("fmi2GetStatus with a NULL value pointer", lambda p: p.call("getStatus", kind=0, null_ptr=True))
    case("fmi2GetRealStatus of an unknown status kind", lambda p: p.call("getRealStatus", kind=99))
    if facts.can_get_set:
        case("fmi2GetFMUstate with a NULL pointer", lambda p: p.call("getFMUstate", slot="s", null_ptr=True))
        case("fmi2SetFMUstate(NULL)", lambda p: p.call("setFMUstate", slot=None))
    if facts.can_serialize:
        get = lambda p: p.call("getFMUstate", slot="s")  # noqa: E731
        case(
            "fmi2SerializedFMUstateSize with a NULL size pointer",
            lambda p: get(p).call("serializedFMUstateSize", slot="s", null_ptr=True, bad=True),
        )
        case(
            "fmi2SerializeFMUstate into a buffer one byte short",
            lambda p: get(p).call("serializeFMUstate", slot="s", blob="b", size_delta=-1, bad=True),
        )
    return segments


def _null_component(call: Callable[[Program], Program], program: Program) -> Program:
    """``call`` with a NULL component: its last op (a setup op before it keeps the instance)."""
    call(program)
    program.ops[-1].update(null_c=True, legal=[])  # what the call needs before it stays on the real instance
    return program


def _family_instantiate(facts: Facts) -> Job:
    """Family 2: instantiations that must return NULL (and one that must not)."""
    wrong = [
        ("a wrong GUID", {"guid": "{00000000-0000-0000-0000-000000000000}"}),
        ("a NULL GUID", {"guid": None}),
        ("a NULL instanceName", {"name": None}),
        ("NULL callback functions", {"null_callbacks": True}),
    ]
    if not facts.has_model_exchange:
        wrong.append(("fmuType = fmi2ModelExchange", {"type": 0}))
    if facts.has_resources:
        missing = (facts.unpacked / "no-such-folder" / "resources").as_uri()
        wrong += [
            ("a non-existent resource location", {"resource": missing}),
            ("a NULL resource location", {"resource": None}),
        ]
    segments = [
        Segment(
            "instantiate",
            "fmi2Instantiate with correct arguments (legal)",
            Program(facts).instantiate().call("free").ops,
        ),
        Segment(
            "instantiate",
            "fmi2GetVersion and fmi2GetTypesPlatform (legal)",
            Program(facts).add({"op": "getVersion"}).add({"op": "getTypesPlatform"}).ops,
        ),
    ]
    for what, args in wrong:
        ops = Program(facts).instantiate(expect_null=True, free_if_ok=True, **args).ops
        segments.append(Segment("instantiate", f"fmi2Instantiate with {what} must return NULL", ops))
    return Job("instantiate", segments, grouped=True)


def _outside(var: Variable) -> list[tuple[str, float]]:
    values = [("NaN", math.nan), ("+inf", math.inf), ("-inf", -math.inf)]
    if var.min is not None:
        values.append((f"below min {var.min!r}", var.min - max(1.0, 0.5 * abs(var.min))))
    if var.max is not None:
        values.append((f"above max {var.max!r}", var.max + max(1.0, 0.5 * abs(var.max))))
    return values


def _family_bad_values(facts: Facts) -> list[Job]:
    """Family 3: non-finite and huge inputs, then finite again; non-finite and out-of-range parameters."""
    inputs = []
    for var in facts.inputs:
        for value in BAD_REALS:
            p = Program(facts).start().steps(1)
            p.call("setReal", vrs=[var.vr], values=[value]).call("doStep", h=facts.step).read()
            p.set_inputs().call("doStep", h=facts.step, probe="steps_again").read().end()
            inputs.append(Segment("bad values", f"input {var.name} = {value!r}, then finite again", p.ops))
    parameters = []
    for var in facts.where("Real", "parameter"):
        for what, value in _outside(var):
            if "instantiated" in settable_states(var):
                p = Program(facts).start(parameters={var.vr: value}).steps(1).end()
                parameters.append(Segment("bad values", f"parameter {var.name} = {what} before initialization", p.ops))
            if "stepComplete" in settable_states(var):
                p = Program(facts).start().steps(1).call("setReal", vrs=[var.vr], values=[value]).steps(1).end()
                parameters.append(
                    Segment("bad values", f"tunable parameter {var.name} = {what} after initialization", p.ops)
                )
    jobs = [Job("bad inputs", inputs, grouped=True)] if inputs else []
    return jobs + ([Job("bad parameters", parameters, grouped=True)] if parameters else [])


def _garbage(rng: random.Random, n: int = 64) -> str:
    return bytes(rng.randrange(256) for _ in range(n)).hex()


def _family_round_trips(facts: Facts, other: Facts | None) -> Job:
    """Families 4-6: FMU state and serialization, reset, two instances: bit-identical continuations."""
    n, segments = 10, []
    if facts.can_get_set:
        p = Program(facts).start().steps(3, no_prior=0).call("getFMUstate", slot="s1")
        p.steps(n, tag="A", no_prior=0).call("setFMUstate", slot="s1").steps(n, tag="B", no_prior=0)
        p.call("freeFMUstate", slot="s1").end()
        segments.append(
            Segment("state", "getFMUstate, step, setFMUstate, step again: bit-identical", p.ops, (("A", "B"),))
        )
    if facts.can_serialize:
        p = Program(facts).start().steps(3, no_prior=0).call("getFMUstate", slot="s1")
        p.call("serializedFMUstateSize", slot="s1").call("serializeFMUstate", slot="s1", blob="b1")
        p.steps(n, tag="A", no_prior=0).call("deSerializeFMUstate", blob="b1", slot="s2")
        p.call("setFMUstate", slot="s2").steps(n, tag="B", no_prior=0)
        p.start("b").call("deSerializeFMUstate", "b", blob="b1", slot="s3").call("setFMUstate", "b", slot="s3")
        p.steps(n, "b", tag="C", no_prior=0).end("b").end()
        what = "serialize, deSerialize into the same and a second instance: bit-identical continuations"
        segments.append(Segment("state", what, p.ops, (("A", "B"), ("A", "C"))))
        rng = random.Random(f"{facts.guid}/garbage")
        for what, args in (
            ("64 zero bytes", {"hex": "00" * 64}),
            ("64 random bytes", {"hex": _garbage(rng)}),
            ("one byte", {"hex": "01"}),
            ("the first half of a serialized state", {"blob": "b1", "truncate": "half"}),
            ("NULL bytes, size 16", {"hex": "00" * 16, "null_bytes": True}),
        ):
            p = Program(facts).start().steps(1).call("getFMUstate", slot="s1")
            p.call("serializeFMUstate", slot="s1", blob="b1")
            p.call("deSerializeFMUstate", slot="g", bad=True, **args).steps(1).end()
            segments.append(Segment("state", f"fmi2DeSerializeFMUstate of {what} must not be fmi2OK", p.ops))
        if other is not None:
            p = Program(facts).start().steps(1)
            o = {"op": "instantiate", "inst": "o", "fmu": "other", "name": "o", "type": 1, "guid": other.guid}
            p.add({**o, "resource": other.resource_uri, "visible": 0, "logging": 1})
            for name in ("setupExperiment", "enterInitializationMode", "exitInitializationMode"):
                p.add({"op": name, "inst": "o"}, judge=False)
            p.add({"op": "getFMUstate", "inst": "o", "slot": "os"}, judge=False)
            p.add({"op": "serializeFMUstate", "inst": "o", "slot": "os", "blob": "ob"}, judge=False)
            p.add({"op": "free", "inst": "o"}, judge=False)
            p.call("deSerializeFMUstate", slot="g", blob="ob", bad=True).steps(1).end()
            what = (
                f"fmi2DeSerializeFMUstate of a state of a different FMU ({other.model_identifier}) must not be fmi2OK"
            )
            segments.append(Segment("state", what, p.ops))
    p = Program(facts).start().steps(n, tag="A").call("reset")
    p.call("setupExperiment").call("enterInitializationMode").call("exitInitializationMode").steps(n, tag="B").end()
    segments.append(Segment("reset", "run, fmi2Reset, the same run again: bit-identical", p.ops, (("A", "B"),)))
    changed = _changed_parameter(facts)
    p = Program(facts).start("a").steps(n, "a", tag="A_solo").end("a")
    p.start("b", changed).steps(n, "b", tag="B_solo").end("b")
    p.start("a").start("b", changed)
    for k in range(n):
        for inst in ("a", "b"):
            p.set_inputs(inst, k).call("doStep", inst, h=facts.step).read(inst, tag=f"{inst.upper()}_both")
    p.end("a").end("b")
    what = "two instances (different parameters) stepped interleaved: each equals its solo run"
    segments.append(Segment("two instances", what, p.ops, (("A_solo", "A_both"), ("B_solo", "B_both"))))
    return Job("round trips", segments, grouped=True)


def _changed_parameter(facts: Facts) -> dict[int, float]:
    """A parameter of the second instance: the first Real parameter with a non-zero start, times 1.05."""
    for var in facts.where("Real", "parameter"):
        value = var.start * 1.05
        if var.start and "instantiated" in settable_states(var) and not is_bad_parameter(var, value):
            return {var.vr: value}
    return {}


def _family_memory(facts: Facts, cycles: int) -> Job:
    """Family 7: instantiate/free cycles, resident memory after each."""
    p = Program(facts).add({"op": "statm"})
    for _ in range(cycles):
        p.start().call("doStep", h=facts.step).end().add({"op": "statm"})
    return Job("memory", [Segment("memory", f"{cycles} instantiate/free cycles: resident memory growth", p.ops)])


def _family_exit(facts: Facts) -> list[Job]:
    """Family 9: the process must exit cleanly however the master leaves the FMU."""
    cases = {
        "after terminate and freeInstance": lambda p: p.start().steps(10).end(),
        "without freeInstance": lambda p: p.start().steps(10).call("terminate"),
        "without terminate": lambda p: p.start().steps(10).call("free"),
        "without terminate or freeInstance": lambda p: p.start().steps(10),
        "with two instances alive": lambda p: p.start("a").start("b").steps(10, "a").steps(10, "b"),
    }
    return [
        Job(f"exit {what}", [Segment("exit", f"clean process exit {what}", build(Program(facts)).ops)])
        for what, build in cases.items()
    ]


# -- the fuzz -------------------------------------------------------------------------------------------------
_VALUES = (math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, 0.0, 1.0, -1.0)


def fuzz_segment(facts: Facts, seed: int, index: int, calls: int = 40) -> Segment:
    """A random sequence of legal and illegal calls, reproducible from (seed, index)."""
    rng = random.Random(f"check-fmu/{seed}/{index}")
    p = Program(facts).instantiate()
    guess = "instantiated"
    h = facts.step
    reals = facts.where("Real")
    invalid = [facts.past_last_vr, 0xFFFFFFFF]

    def vrs(kind: str) -> list[int]:
        known = facts.where(kind)
        if not known or rng.random() < 0.1:
            wrong = [v.vr for v in facts.variables if v.vr not in facts.of_type(kind)]
            return [rng.choice(invalid + wrong)]
        return [v.vr for v in rng.sample(known, min(len(known), rng.randint(1, 4)))]

    def value(kind: str, vr: int):
        var = facts.of_type(kind).get(vr)
        if kind == "Real":
            roll = rng.random()
            if roll < 0.35 and var is not None:
                return var.start
            return rng.choice(_VALUES) if roll < 0.7 else rng.uniform(-10.0, 10.0)
        if kind == "Integer":
            return rng.choice([0, 1, -1, 2**31 - 1, -(2**31), var.start if var else 0])
        if kind == "Boolean":
            return rng.choice([0, 1])
        return rng.choice(["", "x", "\u00e9" * 3, var.start if var else ""])

    def advance() -> None:
        nonlocal guess
        if guess == "instantiated":
            p.call("setupExperiment").call("enterInitializationMode")
            guess = "initializationMode"
        elif guess == "initializationMode":
            p.call("exitInitializationMode")
            guess = "stepComplete"
        elif guess == "stepComplete":
            p.set_inputs(k=rng.randrange(5)).call("doStep", h=h, no_prior=0).read()
        else:
            p.call("reset")
            guess = "instantiated"

    def step() -> None:
        choice = rng.random()
        if choice < 0.6:
            p.call("doStep", h=h, no_prior=0)
        elif choice < 0.9:
            p.call("doStep", h=rng.choice([0.0, -h, math.nan, math.inf, 10 * h, 1e-9, 100 * h]), no_prior=0)
        else:
            p.call("doStep", h=h, t_offset=rng.choice([h, -h, 1.0]), no_prior=0)

    def set_get() -> None:
        kind = rng.choice(("Real",) * 6 + ("Integer", "Boolean", "String"))
        chosen = vrs(kind) if kind != "Real" or reals else [facts.past_last_vr]
        if rng.random() < 0.5:
            p.call(f"set{kind}", vrs=chosen, values=[value(kind, vr) for vr in chosen])
        else:
            p.call(f"get{kind}", vrs=chosen)

    def state() -> None:
        slot = rng.choice(("s1", "s2"))
        choice = rng.randrange(5 if facts.can_serialize else 3)
        if choice == 0:
            p.call("getFMUstate", slot=slot)
        elif choice == 1:
            p.call("setFMUstate", slot=slot)
        elif choice == 2:
            p.call("freeFMUstate", slot=slot)
        elif choice == 3:
            p.call("serializeFMUstate", slot=slot, blob="b")
        elif rng.random() < 0.5:
            p.call("deSerializeFMUstate", blob="b", slot=slot)
        else:
            p.call("deSerializeFMUstate", hex=_garbage(rng, rng.randint(1, 48)), slot="g", bad=True)

    def transition() -> None:
        nonlocal guess
        name = rng.choice(
            ("setupExperiment", "enterInitializationMode", "exitInitializationMode", "terminate", "reset")
        )
        p.call(name)
        new = {"enterInitializationMode": "initializationMode", "exitInitializationMode": "stepComplete"}
        if guess in legal_states(p.ops[-1], facts):
            guess = {**new, "terminate": "terminated", "reset": "instantiated"}.get(name, guess)

    def other() -> None:
        name = rng.choice(("setDebugLogging", "getStatus", "getRealStatus", "getBooleanStatus", "cancelStep"))
        if name == "setDebugLogging":
            p.call(name, on=rng.randint(0, 1), categories=rng.choice([[], list(facts.categories), ["noSuchCategory"]]))
        else:
            p.call(name, kind=rng.randint(0, 3))

    actions = [(advance, 4), (step, 3), (set_get, 4), (transition, 1.5), (other, 0.7)]
    if facts.can_get_set:
        actions.append((state, 1.5))
    functions, weights = zip(*actions)
    while len(p.ops) < calls:
        rng.choices(functions, weights)[0]()
    ending = rng.choice(("freeInstance then exit", "exit without freeInstance", "exit without terminate"))
    if ending == "freeInstance then exit":
        p.call("free")
    elif ending == "exit without freeInstance":
        p.call("terminate")
    return Segment("fuzz", f"{len(p.ops)} random calls, {ending}", p.ops, seed=seed, index=index)


# -- running the cases ----------------------------------------------------------------------------------------
@dataclass
class ChildOutcome:
    """What one child process left: its JSON records, exit code (negative: signal), whether it timed out."""

    records: list[dict]
    returncode: int | None
    timed_out: bool
    stderr: str
    seconds: float


def child_env() -> dict[str, str]:
    """The environment of a case process: one thread for the numeric libraries."""
    env = dict(os.environ)
    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
        env[name] = "1"
    return env


def run_child(command: list[str], payload: str | None, timeout: float) -> ChildOutcome:
    """Run ``command``, ``payload`` on its stdin; kill its process group once a case (from one
    ``begin`` record to the next, or to the process's end) takes longer than ``timeout``."""
    start = time.monotonic()
    process = subprocess.Popen(
        command,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=child_env(),
        start_new_session=True,
    )
    records: list[dict] = []
    mark = [start]
    err: list[bytes] = []

    def read_stdout() -> None:
        for line in process.stdout:
            try:
                record = json.loads(line)
            except ValueError:
                continue
            if "begin" in record or "done" in record:
                mark[0] = time.monotonic()
            records.append(record)

    def read_stderr() -> None:
        err.append(process.stderr.read())

    readers = [threading.Thread(target=read_stdout, daemon=True), threading.Thread(target=read_stderr, daemon=True)]
    for reader in readers:
        reader.start()
    try:
        process.stdin.write((payload or "").encode())
        process.stdin.close()
    except OSError:
        pass
    timed_out = False
    try:
        while process.poll() is None:
            if time.monotonic() - mark[0] > timeout:
                timed_out = True
                break
            time.sleep(0.02)
    finally:  # a timeout, or the parent interrupted: end the case's process group
        if process.poll() is None:
            try:
                os.killpg(process.pid, 9)
            except OSError:
                pass
            process.wait()
    for reader in readers:
        reader.join(timeout=5)
    stderr = b"".join(err).decode(errors="replace")[-3000:]
    return ChildOutcome(records, process.returncode, timed_out, stderr, time.monotonic() - start)


# -- judging the records --------------------------------------------------------------------------------------
@dataclass
class CaseResult:
    """The verdict on one case."""

    family: str
    description: str
    findings: list[dict] = field(default_factory=list)
    calls: list[dict] = field(default_factory=list)
    log: list[list] = field(default_factory=list)
    seed: int | None = None
    index: int | None = None
    returncode: int | None = None
    stderr: str = ""
    probes: dict = field(default_factory=dict)

    @property
    def classification(self) -> str:
        found = {f["class"] for f in self.findings}
        return next((c for c in CLASSES if c in found), "ok")

    def add(self, kind: str, detail: str) -> None:
        self.findings.append({"class": kind, "detail": detail})


def _states_text(states: Iterable[str]) -> str:
    return "{" + ", ".join(s for s in STATES if s in states) + "}"


def _bits(values: list) -> list:
    return [struct.pack("<d", v) if isinstance(v, float) else v for v in values]


class Replay:
    """Replays a segment's records against the state machine, keeping a SET of possible states per
    instance: after fmi2Error {previous, error}; after a doStep fmi2Discard {stepComplete, stepFailed};
    fmi2Fatal {fatal}; an fmi2OK collapses the set to the states where the call is legal and applies
    its transition; setFMUstate returns the set the state was taken in. A call is illegal only if it
    is illegal in every state of the set."""

    def __init__(self, facts: Facts, result: CaseResult) -> None:
        self.facts = facts
        self.result = result
        self.states: dict[str, frozenset[str]] = {}
        self.slots: dict[str, frozenset[str]] = {}
        self.blobs: dict[str, frozenset[str]] = {}
        self.set_non_finite: dict[str, set[int]] = {}
        self.pending_bad: dict[str, dict[int, float]] = {}
        self.tags: dict[str, list] = {}

    def record(self, op: dict, rec: dict) -> None:
        name, inst = op["op"], op.get("inst", "a")
        status = rec.get("status")
        if "skipped" in rec or rec.get("missing"):
            return
        if op.get("probe"):
            self.result.probes[op["probe"]] = status in (0, 1)
        if name == "instantiate":
            self._instantiate(op, rec, inst)
            return
        if name in ("statm", "getVersion", "getTypesPlatform"):
            return
        if op.get("null_c"):
            if status == 0:
                self.result.add("illegal OK", f"{_fmi(name)} with a NULL component returned fmi2OK")
            return
        if inst not in self.states:
            return
        if name == "free":
            del self.states[inst]
            return
        before = self.states[inst]
        legal = frozenset(op["legal"]) if "legal" in op else None
        if status in (0, 1):
            if legal is not None and not before & legal:
                if status == 0:
                    why = "an argument error" if not legal else f"legal only in {_states_text(legal)}"
                    detail = f"{_fmi(name)}{_args(op)} in {_states_text(before)} ({why}) returned fmi2OK"
                    self.result.add("illegal OK", detail)
                self._values(op, rec, inst, before)
                return
            now = before & legal if legal is not None else before
            self.states[inst] = self._transition(op, inst, now)
            self._values(op, rec, inst, now)
        elif status == 2:
            self.states[inst] = frozenset({"stepComplete", "stepFailed"}) if name == "doStep" else before
        elif status == 3:
            self.states[inst] = before | {"error"}
        elif status == 4:
            self.states[inst] = frozenset({"fatal"})

    def _instantiate(self, op: dict, rec: dict, inst: str) -> None:
        if op.get("fmu", "self") != "self":
            return
        if op.get("expect_null"):
            if rec.get("ptr"):
                self.result.add("illegal OK", "fmi2Instantiate returned an instance where it must return NULL")
        elif rec.get("ptr"):
            self.states[inst] = frozenset({"instantiated"})
            self.pending_bad[inst], self.set_non_finite[inst] = {}, set()
        else:
            self.result.add("setup failed", "fmi2Instantiate with correct arguments returned NULL")

    def _transition(self, op: dict, inst: str, now: frozenset[str]) -> frozenset[str]:
        name = op["op"]
        if name in ON_OK:
            if name == "reset":
                self.pending_bad[inst], self.set_non_finite[inst] = {}, set()
            return ON_OK[name]
        if name == "getFMUstate":
            self.slots[op["slot"]] = now
        elif name == "serializeFMUstate" and op.get("slot") in self.slots:
            self.blobs[op.get("blob", "b")] = self.slots[op["slot"]]
        elif name == "deSerializeFMUstate":
            self.slots[op.get("slot", "d")] = self.blobs.get(op.get("blob"), _ALL)
        elif name == "setFMUstate" and op.get("slot") in self.slots:
            return self.slots[op["slot"]]
        return now

    def _values(self, op: dict, rec: dict, inst: str, now: frozenset[str]) -> None:
        name, status = op["op"], rec.get("status")
        real = self.facts.of_type("Real")
        if name == "getReal" and "values" in rec:
            if op.get("tag"):
                self.tags.setdefault(op["tag"], []).append(_bits(rec["values"]))
            for vr, value in zip(op["vrs"], rec["values"]):
                if isinstance(value, float) and not math.isfinite(value) and vr not in self.set_non_finite[inst]:
                    var = real.get(vr)
                    label = var.name if var else f"value reference {vr}"
                    self.result.add(
                        "silent NaN", f"fmi2GetReal answered {_STATUS_NAMES[status]} with {label} = {value!r}"
                    )
                    break
        elif name == "setReal" and status == 0 and legal_states(op, self.facts):
            after_init = not now & {"instantiated", "initializationMode"}
            for vr, value in zip(op["vrs"], op["values"]):
                if not math.isfinite(value):
                    self.set_non_finite[inst].add(vr)
                else:
                    self.set_non_finite[inst].discard(vr)
                if not is_bad_parameter(real[vr], value):
                    self.pending_bad[inst].pop(vr, None)
                elif after_init and real[vr].variability == "tunable":
                    self.result.add(
                        "bad value accepted", f"fmi2SetReal of tunable {real[vr].name} = {value!r} returned fmi2OK"
                    )
                elif not after_init:
                    self.pending_bad[inst][vr] = value
        elif name == "exitInitializationMode" and status == 0 and self.pending_bad[inst]:
            bad = ", ".join(f"{real[vr].name} = {v!r}" for vr, v in self.pending_bad[inst].items())
            self.result.add("bad value accepted", f"fmi2ExitInitializationMode returned fmi2OK with {bad}")
            self.pending_bad[inst] = {}

    def compare(self, pairs: Iterable[tuple[str, str]]) -> None:
        for a, b in pairs:
            first, second = self.tags.get(a, []), self.tags.get(b, [])
            if len(first) != len(second):
                self.result.add("mismatch", f"read {len(first)} times in {a} but {len(second)} times in {b}")
                continue
            for k, (x, y) in enumerate(zip(first, second)):
                if x != y:
                    where = next(i for i, (u, v) in enumerate(zip(x, y)) if u != v)
                    name = self.facts.outputs[where].name if where < len(self.facts.outputs) else str(where)
                    self.result.add("mismatch", f"{b} differs from {a} at read {k}, {name}")
                    break


def _fmi(name: str) -> str:
    return {"free": "fmi2FreeInstance"}.get(name, f"fmi2{name[0].upper()}{name[1:]}")


def _args(op: dict) -> str:
    """A short text of the arguments that make a call illegal."""
    parts = []
    for key in ("vrs", "values", "h", "t_offset", "t", "categories", "kind"):
        if key in op:
            value = op[key]
            parts.append(f"{key}={value if not isinstance(value, list) or len(value) <= 4 else value[:4] + ['...']}")
    parts += [key for key in ("null_vr", "null_values", "null_ptr", "null_bytes") if op.get(key)]
    return f"({', '.join(parts)})" if parts else ""


def _compact(op: dict, rec: dict) -> dict:
    call = {k: v for k, v in op.items() if k not in ("legal", "hex")}
    call.update({k: v for k, v in rec.items() if k not in ("seg", "i", "op")})
    if "status" in call and call["status"] in _STATUS_NAMES:
        call["status"] = _STATUS_NAMES[call["status"]]
    for key in ("vrs", "values"):
        if isinstance(call.get(key), list) and len(call[key]) > 8:
            call[key] = call[key][:8] + ["..."]
    return call


def judge_segment(facts: Facts, segment: Segment, records: list[dict], finished: bool) -> CaseResult:
    """The findings of one segment from its records (``finished``: it reached its end)."""
    result = CaseResult(segment.family, segment.description, seed=segment.seed, index=segment.index)
    replay = Replay(facts, result)
    pending = None
    for rec in records:
        if "log" in rec:
            result.log.append(rec["log"])
        elif "call" in rec:
            pending = rec
        elif "op" in rec:
            op, pending = segment.ops[rec["i"]], None
            replay.record(op, rec)
            result.calls.append(_compact(op, rec))
            if op["op"] == "statm":
                result.probes.setdefault("rss_kb", []).append(rec["rss_kb"])
    if pending is not None and not finished:
        result.calls.append({**_compact(segment.ops[pending["i"]], {}), "status": "did not return"})
    if finished:
        replay.compare(segment.compare)
    result.calls, result.log = result.calls[-12:], result.log[-12:]
    return result


def _trimmed(case: CaseResult) -> tuple[list, list]:
    """The last calls and log messages a report keeps: 12 of a failing case, 3 of a passing one."""
    keep = 12 if case.classification != "ok" else 3
    return case.calls[-keep:], case.log[-keep:]


def _died(result: CaseResult, outcome: ChildOutcome, timeout: float) -> None:
    last = _fmi(result.calls[-1]["op"]) if result.calls else "the case's start (before its first call)"
    if outcome.timed_out:
        result.add("hang", f"no end after {timeout:g} s (last call: {last})")
    else:
        result.add("crash", f"{_exit_text(outcome.returncode)} in {last}")
    result.returncode, result.stderr = outcome.returncode, outcome.stderr[-1500:]


def _exit_text(code: int | None) -> str:
    if code is not None and code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


def run_job(
    job: Job, facts: Facts, binaries: dict[str, str], timeout: float, memory_mb: int = 4096
) -> list[CaseResult]:
    """Run a job's segments (again from the next one after a crash or hang); one result per segment,
    and one for the exit of a grouped job's last process."""
    if job.host is not None:
        return [_run_host(job, timeout)]
    results: list[CaseResult] = []
    start = 0
    payload = {"binaries": binaries, "segments": [s.ops for s in job.segments], "memory_mb": memory_mb}
    command = [sys.executable, "-I", str(RUNNER)]
    while start < len(job.segments):
        outcome = run_child(command, json.dumps({**payload, "start": start}), timeout)
        by_segment: dict[int, list[dict]] = {}
        ended, done = set(), False
        for rec in outcome.records:
            if "load_error" in rec:
                for segment in job.segments[start:]:
                    result = CaseResult(segment.family, segment.description, seed=segment.seed, index=segment.index)
                    result.add("setup failed", f"the binary does not load: {rec['load_error']}")
                    results.append(result)
                return results
            if rec.get("done"):
                done = True
            elif "seg" in rec:
                by_segment.setdefault(rec["seg"], []).append(rec)
                if rec.get("end"):
                    ended.add(rec["seg"])
        j = start
        while j < len(job.segments) and j in ended:
            results.append(judge_segment(facts, job.segments[j], by_segment.get(j, []), True))
            j += 1
        if j < len(job.segments):  # died (or hung) in segment j
            result = judge_segment(facts, job.segments[j], by_segment.get(j, []), False)
            _died(result, outcome, timeout)
            results.append(result)
            start = j + 1
            continue
        exit_ok = done and not outcome.timed_out and outcome.returncode == 0
        if job.grouped:
            result = CaseResult(job.segments[0].family, f"clean exit of the process that ran '{job.label}'")
            results.append(result)
        else:
            result = results[-1]
        if outcome.timed_out:
            result.add("hang", f"the process did not exit within {timeout:g} s after its cases")
        elif not exit_ok:
            result.add("abnormal exit", f"after the case: {_exit_text(outcome.returncode)}")
        if not exit_ok:
            result.returncode, result.stderr = outcome.returncode, outcome.stderr[-1500:]
        break
    return results


# -- the hosts -----------------------------------------------------------------------------------------------
_ECOS = """
import sys
from ecospy import EcosSimulation, EcosSimulationStructure
fmu, steps, h = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
structure = EcosSimulationStructure()
structure.add_model("m", fmu)
simulation = EcosSimulation(structure=structure, step_size=h)
simulation.init()
simulation.step(steps)
simulation.terminate()
simulation.free()
structure.free()
print('{"done": true}', flush=True)
"""
_LIBCOSIM = """
import sys
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimSlave import CosimLocalSlave
log_output_level(CosimLogLevel.WARNING)
fmu, steps, h = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
step = int(round(h * 1e9))
execution = CosimExecution.from_step_size(step_size=step)
slave = CosimLocalSlave(fmu_path=fmu, instance_name="m")
execution.add_local_slave(local_slave=slave)
if not execution.simulate_until(target_time=steps * step):
    sys.exit("simulate_until failed")
print('{"done": true}', flush=True)
"""


def host_jobs(facts: Facts, options: CheckOptions) -> list[Job]:
    """Family 10: the FMU alone in Ecos and in libcosim, each run in its own process."""
    try:
        from co_sim.hosts import ecos_executable

        ecos_executable()  # makes the wheel's binaries executable
    except ValueError:
        pass
    jobs = []
    for host, script in (("Ecos", _ECOS), ("libcosim", _LIBCOSIM)):
        command = [
            sys.executable,
            "-I",
            "-c",
            script,
            str(facts.path),
            str(max(options.host_steps, 10)),
            repr(facts.step),
        ]
        for k in range(options.host_runs):
            segment = Segment("hosts", f"{host} run {k + 1}: {max(options.host_steps, 10)} steps", [])
            jobs.append(Job(f"{host} {k + 1}", [segment], host=(host, command)))
    return jobs


def _run_host(job: Job, timeout: float) -> CaseResult:
    segment = job.segments[0]
    result = CaseResult(segment.family, segment.description, probes={"host": job.host[0]})
    outcome = run_child(job.host[1], None, timeout)
    if outcome.timed_out:
        result.add("hang", f"{job.host[0]} did not end within {timeout:g} s")
    elif outcome.returncode != 0:
        done = any(r.get("done") for r in outcome.records)
        result.add(
            "abnormal exit", f"{job.host[0]}: {_exit_text(outcome.returncode)}{' after the run' if done else ''}"
        )
    result.returncode, result.stderr = outcome.returncode, outcome.stderr[-1500:] if outcome.returncode else ""
    return result


# -- the whole check ------------------------------------------------------------------------------------------
@dataclass
class FmuReport:
    """Every case of one FMU, and what the table shows of them."""

    path: str
    model_identifier: str
    cases: list[CaseResult]
    seconds: float
    notes: list[str] = field(default_factory=list)

    def count(self, kind: str, hosts: bool = False) -> int:
        return sum(
            1 for c in self.cases if (c.family == "hosts") == hosts and any(f["class"] == kind for f in c.findings)
        )

    @property
    def passed(self) -> bool:
        return all(c.classification == "ok" for c in self.cases)

    @property
    def memory_kb_per_cycle(self) -> float | None:
        for case in self.cases:
            rss = case.probes.get("rss_kb")
            if case.family == "memory" and rss and len(rss) > 2:
                warm = min(5, len(rss) - 2)  # growth after the first cycles (imports, caches)
                return (rss[-1] - rss[warm]) / (len(rss) - 1 - warm)
        return None

    @property
    def steps_again(self) -> str:
        probes = [c.probes["steps_again"] for c in self.cases if "steps_again" in c.probes]
        if not probes:
            return "n/a"
        if all(probes):
            return "yes"
        return "no" if not any(probes) else f"{sum(probes)}/{len(probes)}"

    def host_runs(self, host: str) -> tuple[int, int]:
        runs = [c for c in self.cases if c.family == "hosts" and c.probes.get("host") == host]
        return len(runs), sum(1 for c in runs if c.classification != "ok")


def plan(facts: Facts, options: CheckOptions, other: Facts | None = None) -> list[Job]:
    """Every job of the check of one FMU: families 1-9 (10 with ``options.hosts``)."""
    jobs = _family_calls(facts) + [_family_instantiate(facts)] + _family_bad_values(facts)
    jobs += [_family_round_trips(facts, other), _family_memory(facts, options.cycles)]
    jobs += [Job(f"fuzz {k}", [fuzz_segment(facts, options.seed, k, options.fuzz_calls)]) for k in range(options.fuzz)]
    jobs += _family_exit(facts)
    if options.hosts:
        jobs += host_jobs(facts, options)
    return jobs


def unpack(fmu: str | Path, folder: Path) -> Facts:
    """Copy ``fmu`` into ``folder``, unpack it there (a rebuild of the original cannot disturb a run)."""
    from fmpy import extract

    fmu = Path(fmu)
    if not fmu.is_file():
        raise ValueError(f"FMU not found: {fmu}")
    folder.mkdir(parents=True, exist_ok=True)
    copy = folder / fmu.name
    shutil.copyfile(fmu, copy)
    unpacked = folder / "unpacked"
    extract(str(copy), str(unpacked))
    facts = read_facts(copy, unpacked)
    if not facts.binary.is_file():
        raise ValueError(f"{fmu} has no Linux binary binaries/linux64/{facts.model_identifier}.so")
    return facts


def check_fmu(
    fmu: str | Path,
    options: CheckOptions = CheckOptions(),
    other: str | Path | None = None,
    progress: bool = True,
) -> FmuReport:
    """Run every check on ``fmu`` (``other``: an FMU whose serialized state it must refuse)."""
    from co_sim.progress import Progress

    began = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="dmpcosim_check_") as tmp:
        facts = unpack(fmu, Path(tmp) / "fmu")
        other_facts = None
        if other is not None:
            other_facts = unpack(other, Path(tmp) / "other")
            if not other_facts.can_serialize or other_facts.guid == facts.guid:
                other_facts = None
        binaries = {"self": str(facts.binary)}
        if other_facts is not None:
            binaries["other"] = str(other_facts.binary)
        jobs = plan(facts, options, other_facts)
        bar = Progress(len(jobs), f"check-fmu {facts.model_identifier}", enabled=progress)
        done = [0]
        lock = threading.Lock()

        def run(job: Job) -> list[CaseResult]:
            results = run_job(job, facts, binaries, options.timeout, options.memory_mb)
            with lock:
                done[0] += 1
                bar.update(done[0])
            return results

        with ThreadPoolExecutor(max_workers=max(options.workers, 1)) as pool:
            cases = [case for results in pool.map(run, jobs) for case in results]
        bar.close()
    notes = []
    if facts.can_serialize and other_facts is None:
        notes.append("no other FMU that serializes its state: the different-FMU deSerialize case did not run")
    if not facts.has_resources:
        notes.append("no resources folder: instantiation with a missing resource location was not checked")
    return FmuReport(str(fmu), facts.model_identifier, cases, time.monotonic() - began, notes)


def check_fmus(
    paths: list[str | Path], options: CheckOptions = CheckOptions(), progress: bool = True
) -> list[FmuReport]:
    """:func:`check_fmu` on each FMU, each with the next one as the 'different FMU'."""
    paths = [Path(p) for p in paths]
    for p in paths:
        if not p.is_file():
            raise ValueError(f"FMU not found: {p}")
    reports = []
    for k, path in enumerate(paths):
        other = paths[(k + 1) % len(paths)] if len(paths) > 1 else None
        reports.append(check_fmu(path, options, other, progress))
    return reports


# -- the table and the JSON -----------------------------------------------------------------------------------
_COLUMNS = ("crash", "hang", "abnormal exit", "silent NaN", "illegal OK", "bad value accepted", "mismatch")


def format_table(reports: list[FmuReport], hosts: bool = False) -> str:
    """One row per FMU: cases, each failure class, memory growth, steps again, (hosts), verdict."""
    header = ["FMU", "cases", "crashes", "hangs", "abn. exits", "silent NaN", "illegal OK", "bad value acc."]
    header += ["mismatches", "kB/cycle", "steps again"]
    if hosts:
        header += ["Ecos runs", "Ecos abn.", "libcosim runs", "libcosim abn."]
    header.append("verdict")
    rows = []
    for r in reports:
        memory = r.memory_kb_per_cycle
        row = [r.model_identifier, str(len(r.cases))] + [str(r.count(c)) for c in _COLUMNS]
        row += ["n/a" if memory is None else f"{memory:.1f}", r.steps_again]
        if hosts:
            for host in ("Ecos", "libcosim"):
                row += [str(n) for n in r.host_runs(host)]
        row.append("PASS" if r.passed else "FAIL")
        rows.append(row)
    widths = [max(len(x) for x in column) for column in zip(header, *rows)]
    lines = [
        "  ".join(x.ljust(w) if i == 0 else x.rjust(w) for i, (x, w) in enumerate(zip(line, widths)))
        for line in [header, *rows]
    ]
    return "\n".join([lines[0], "  ".join("-" * w for w in widths), *lines[1:]])


def format_failures(reports: list[FmuReport], limit: int = 40) -> str:
    """The failing cases, one line each (fuzz cases with their seed and index), at most ``limit`` per FMU."""
    lines = []
    for r in reports:
        failing = [c for c in r.cases if c.classification != "ok"]
        for c in failing[:limit]:
            where = f" [seed {c.seed}, index {c.index}]" if c.index is not None else ""
            detail = next(f["detail"] for f in c.findings if f["class"] == c.classification)
            lines.append(f"{r.model_identifier}: {c.classification}: {c.family}: {c.description}{where}: {detail}")
        if len(failing) > limit:
            lines.append(f"{r.model_identifier}: ... and {len(failing) - limit} more failing cases (see the JSON)")
    return "\n".join(lines)


def _plain(value):
    """JSON without NaN/Infinity: non-finite floats as strings."""
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def report_json(reports: list[FmuReport], options: CheckOptions) -> dict:
    """Every case of every FMU, with its classification, findings, last calls and log messages."""
    fmus = []
    for r in reports:
        summary = {c: r.count(c) for c in CLASSES}
        summary.update(
            cases=len(r.cases),
            memory_kb_per_cycle=r.memory_kb_per_cycle,
            steps_again=r.steps_again,
            passed=r.passed,
            seconds=round(r.seconds, 1),
        )
        if options.hosts:
            summary["hosts"] = {h: dict(zip(("runs", "abnormal_exits"), r.host_runs(h))) for h in ("Ecos", "libcosim")}
        cases = []
        for c in r.cases:
            case = {"family": c.family, "description": c.description, "classification": c.classification}
            if c.index is not None:
                case.update(seed=c.seed, index=c.index)
            calls, log = _trimmed(c)
            case.update(findings=c.findings, last_calls=calls, log=log)
            if c.returncode:
                case.update(returncode=c.returncode, stderr=c.stderr)
            cases.append(case)
        fmus.append(
            {
                "path": r.path,
                "model_identifier": r.model_identifier,
                "summary": summary,
                "notes": r.notes,
                "cases": cases,
            }
        )
    options_dict = {k: getattr(options, k) for k in CheckOptions.__dataclass_fields__}
    return _plain({"options": options_dict, "passed": all(r.passed for r in reports), "fmus": fmus})


def write_json(reports: list[FmuReport], options: CheckOptions, path: str | Path) -> Path:
    """:func:`report_json` to ``path`` (written whole, then renamed into place)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + ".partial")
    partial.write_text(json.dumps(report_json(reports, options), indent=1))
    partial.replace(path)
    return path
