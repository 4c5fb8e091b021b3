"""The plan of a check: the case families (segments of FMI calls, grouped in jobs) and the fuzz."""

from __future__ import annotations

import math
import random
import sys
from collections.abc import Callable
from dataclasses import dataclass

from co_sim.conformance.facts import DescribedVariable, Facts, _start
from co_sim.conformance.states import (
    NEVER3,
    function_name,
    is_bad_parameter,
    legal_states,
    rules,
    settable_states,
    state_name,
)

BAD_REALS = (math.nan, math.inf, -math.inf, 1e308)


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
        self.experiment: dict = {}  # FMI 3.0: what fmi2SetupExperiment would set, for fmi3EnterInitializationMode

    def add(self, op: dict, judge: bool = True) -> Program:
        """Append ``op`` with its legal states. FMI 3.0: ``setupExperiment`` is kept for the next
        ``enterInitializationMode``, which carries the experiment; a get or set carries ``n_values``."""
        name = op["op"]
        if self.facts.standard == 3:
            if name == "setupExperiment":
                self.experiment = {k: v for k, v in op.items() if k not in ("op", "inst")}
                return self
            if name == "enterInitializationMode":
                op = {**self.experiment, **op}
                self.experiment = {}
            if name[:3] in ("get", "set") and name[3:] in self.facts.kinds and "n_values" not in op:
                op["n_values"] = len(self.facts.elements(name[3:], op.get("vrs", [])))
        if name not in ("instantiate", "statm", "getVersion", "getTypesPlatform") and judge:
            op["legal"] = sorted(legal_states(op, self.facts))
        self.ops.append(op)
        return self

    def call(self, name: str, inst: str = "a", **args) -> Program:
        return self.add({"op": name, "inst": inst, **args})

    def instantiate(self, inst: str = "a", **args) -> Program:
        op = {"op": "instantiate", "inst": inst, "name": inst, "type": 1, "guid": self.facts.guid}
        return self.add({**op, "resource": self.facts.resource_uri, "visible": 0, "logging": 1, **args})

    def start(self, inst: str = "a", parameters: dict[int, float | list] | None = None) -> Program:
        """Instantiate, set Real parameters (a value for each element, or one for all), setupExperiment,
        enter and exit initialization mode."""
        self.instantiate(inst)
        known = self.facts.of_type(self.facts.real)
        for vr, value in (parameters or {}).items():
            values = value if isinstance(value, list) else [value] * (known[vr].size if vr in known else 1)
            self.call(f"set{self.facts.real}", inst, vrs=[vr], values=values)
        self.call("setupExperiment", inst, tol_defined=0, tol=0.0, start=0.0, stop_defined=0, stop=0.0)
        return self.call("enterInitializationMode", inst).call("exitInitializationMode", inst)

    def read(self, inst: str = "a", tag: str | None = None) -> Program:
        outputs = [v.vr for v in self.facts.outputs]
        if outputs:
            self.call(f"get{self.facts.real}", inst, vrs=outputs, **({"tag": tag} if tag else {}))
        return self

    def set_inputs(self, inst: str = "a", k: int = 0) -> Program:
        """All Real inputs in one setReal: their start values, slightly varied with the step count ``k``."""
        inputs = self.facts.inputs
        if inputs:
            values = [x + 1e-3 * (k % 5) for v in inputs for x in v.start_values]
            self.call(f"set{self.facts.real}", inst, vrs=[v.vr for v in inputs], values=values)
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
    """What ``check-fmu`` runs: fuzz cases, their seed, per-case timeout, workers, hosts; ``strict``: fail on
    robustness findings too (else only violations fail)."""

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
    strict: bool = False


#: reachable states and how a segment reaches them
_REACH: dict[str, Callable[[Program], Program]] = {
    "instantiated": lambda p: p.instantiate(),
    "initializationMode": lambda p: p.instantiate().call("setupExperiment").call("enterInitializationMode"),
    "stepComplete": lambda p: p.start(),
    "terminated": lambda p: p.start().call("doStep", h=p.facts.step).call("terminate"),
}


def _variable_classes(facts: Facts, kind: str) -> list[tuple[str, DescribedVariable]]:
    """One variable of type ``kind`` per kind of variable (causality, variability)."""
    seen: dict[str, DescribedVariable] = {}
    for v in facts.where(kind):
        label = v.causality if v.causality != "parameter" else f"{v.variability} parameter"
        seen.setdefault(label, v)
    return list(seen.items())


def _calls(facts: Facts) -> list[tuple[str, Callable[[Program], Program]]]:
    """(description, what to add to a program) for every FMI function of an instance, legal arguments
    (FMI 3.0: also the functions of Event Mode, Configuration Mode and Model Exchange, which a
    Co-Simulation instance without Event Mode must refuse)."""
    h, fmi2 = facts.step, facts.standard == 2

    def fn(name: str) -> str:
        return function_name(name, facts.standard)

    calls: list[tuple[str, Callable[[Program], Program]]] = []
    plain = ("setupExperiment",) if fmi2 else ()
    plain += ("enterInitializationMode", "exitInitializationMode", "terminate", "reset")
    plain += ("cancelStep",) if fmi2 else (*NEVER3, "enterConfigurationMode")
    for name in plain:
        calls.append((fn(name), lambda p, n=name: p.call(n)))
    calls.append((fn("doStep"), lambda p: p.call("doStep", h=h)))
    calls.append((fn("setDebugLogging"), lambda p: p.call("setDebugLogging", on=1, categories=list(facts.categories))))
    for kind in facts.kinds:
        found = facts.where(kind)
        vrs = [found[0].vr] if found else []
        calls.append((fn(f"get{kind}"), lambda p, k=kind, vrs=vrs: p.call(f"get{k}", vrs=vrs)))
        for label, v in _variable_classes(facts, kind) or [("no variable", None)]:
            values = v.start_values if v else []
            what = fn(f"set{kind}")
            if v:
                what += f" on {'an' if label[0] in 'aeiou' else 'a'} {label} ({v.name})"
            vrs = [v.vr] if v else []
            calls.append((what, lambda p, k=kind, vrs=vrs, values=values: p.call(f"set{k}", vrs=vrs, values=values)))
    if fmi2:
        for name, kind in (("getStatus", 0), ("getRealStatus", 2), ("getIntegerStatus", 0), ("getBooleanStatus", 3)):
            calls.append((fn(name), lambda p, n=name, k=kind: p.call(n, kind=k)))
        calls.append(("fmi2GetStringStatus", lambda p: p.call("getStringStatus", kind=1)))
    elif facts.outputs:
        vr = facts.outputs[0].vr
        calls.append(
            (fn("getNumberOfVariableDependencies"), lambda p: p.call("getNumberOfVariableDependencies", vr=vr))
        )
    if facts.can_get_set:
        calls.append((fn("getFMUstate"), lambda p: p.call("getFMUstate", slot="s")))
        calls.append((fn("setFMUstate"), lambda p: p.call("getFMUstate", slot="s").call("setFMUstate", slot="s")))
        calls.append((fn("freeFMUstate"), lambda p: p.call("getFMUstate", slot="s").call("freeFMUstate", slot="s")))
    if facts.can_serialize:
        get = lambda p: p.call("getFMUstate", slot="s")  # noqa: E731
        calls.append((fn("serializedFMUstateSize"), lambda p: get(p).call("serializedFMUstateSize", slot="s")))
        calls.append((fn("serializeFMUstate"), lambda p: get(p).call("serializeFMUstate", slot="s", blob="b")))
        calls.append(
            (
                fn("deSerializeFMUstate"),
                lambda p: get(p).call("serializeFMUstate", slot="s", blob="b").call("deSerializeFMUstate", blob="b"),
            )
        )
    inputs, outputs = facts.inputs, facts.outputs
    if inputs and fmi2:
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
            (fn("getRealOutputDerivatives"), lambda p: p.call("getRealOutputDerivatives", vrs=[vr], orders=[1]))
        )
    if inputs and outputs and facts.provides_directional_derivative:
        u, y = inputs[0].vr, outputs[0].vr
        calls.append(
            (
                fn("getDirectionalDerivative"),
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
            segments.append(Segment("calls", f"{what} in {state_name(facts, state)} ({verdict})", program.ops))
        jobs.append(Job(f"calls in {state_name(facts, state)}", segments, grouped=True))
    jobs.append(Job("argument errors", _argument_errors(facts), grouped=True))
    return jobs


def _argument_errors(facts: Facts) -> list[Segment]:
    """NULL component and arrays, unknown and wrong-type value references, bad step sizes and times (FMI 3.0:
    also a wrong nValues, NULL output arguments of fmi3DoStep, a step past stopTime)."""
    h, fmi2 = facts.step, facts.standard == 2
    segments = []

    def fn(name: str) -> str:
        return function_name(name, facts.standard)

    def case(what: str, build: Callable[[Program], Program]) -> None:
        program = build(Program(facts).start())
        segments.append(Segment("calls", what, program.call("free").ops))

    seen = set()
    for what, call in _calls(facts):
        function = what.split(" ")[0]
        if function not in seen:  # one call per function, not one per kind of variable
            seen.add(function)
            case(f"{function} with a NULL component", lambda p, call=call: _null_component(call, p))
    case(f"{fn('free')}(NULL) (legal: ignored)", lambda p: p.call("free", null_c=True))
    for kind in facts.kinds:
        found = facts.where(kind)
        vr = found[0].vr if found else 0
        value = found[0].start_values if found else [_start(kind, None)]
        for side in ("get", "set"):
            extra = {} if side == "get" else {"values": value}
            for what, flag in (("NULL value references", "null_vr"), ("NULL values", "null_values")):
                case(
                    f"{fn(side + kind)} with {what}, nvr = 1",
                    lambda p, s=side, k=kind, f=flag, e=extra, vr=vr: p.call(f"{s}{k}", vrs=[vr], **{f: True}, **e),
                )
            for what, bad in (("one past the last", facts.past_last_vr), ("0xFFFFFFFF", 0xFFFFFFFF)):
                one = {} if side == "get" else {"values": [_start(kind, None)]}
                case(
                    f"{fn(side + kind)} of value reference {what}",
                    lambda p, s=side, k=kind, b=bad, e=one: p.call(f"{s}{k}", vrs=[b], **e),
                )
            known = facts.of_type(kind)
            for other in facts.kinds:
                wrong = [v for v in facts.where(other) if v.vr not in known]
                if other != kind and wrong:
                    v = wrong[0]
                    values = {} if side == "get" else {"values": [_start(kind, None)] * v.size}
                    case(
                        f"{fn(side + kind)} on a {other} variable ({v.name})",
                        lambda p, s=side, k=kind, vr=v.vr, e=values, n=v.size: p.call(
                            f"{s}{k}", vrs=[vr], **e, **({} if fmi2 else {"n_values": n})
                        ),
                    )
            if not fmi2 and found:
                n = found[0].size
                short = {} if side == "get" else {"values": value[:-1]}
                case(
                    f"{fn(side + kind)} of {found[0].name} with nValues = {n - 1}, one short",
                    lambda p, s=side, k=kind, vr=vr, e=short, n=n: p.call(f"{s}{k}", vrs=[vr], n_values=n - 1, **e),
                )
    for what, step in (("h = 0", {"h": 0.0}), ("h < 0", {"h": -h}), ("h = NaN", {"h": math.nan})):
        case(f"{fn('doStep')} with {what}", lambda p, s=step: p.call("doStep", **s))
    for what, step in (("h = inf", {"h": math.inf}), ("h = -inf", {"h": -math.inf})):
        case(f"{fn('doStep')} with {what}", lambda p, s=step: p.call("doStep", **s))
    for what, step in (
        ("a currentCommunicationPoint one step ahead", {"h": h, "t_offset": h}),
        ("a currentCommunicationPoint 1 s ahead", {"h": h, "t_offset": 1.0}),
        ("currentCommunicationPoint = NaN", {"h": h, "t": math.nan}),
    ):
        case(f"{fn('doStep')} with {what}", lambda p, s=step: p.call("doStep", **s))
    case(
        f"{fn('doStep')} with a currentCommunicationPoint one step behind",
        lambda p: p.steps(1).call("doStep", h=h, t_offset=-h),
    )
    if not fmi2:
        case("fmi3DoStep with NULL output arguments", lambda p: p.call("doStep", h=h, null_outputs=True))
        segments.append(_past_stop_time(facts))
    case(
        f"{fn('setDebugLogging')} with an unknown category",
        lambda p: p.call("setDebugLogging", on=1, categories=["noSuchCategory"]),
    )
    case(f"{fn('setDebugLogging')} with a NULL category", lambda p: p.call("setDebugLogging", on=1, categories=[None]))
    case(
        f"{fn('setDebugLogging')} with NULL categories, n = 1",
        lambda p: p.call("setDebugLogging", on=1, categories=None, n=1),
    )
    if fmi2:
        case("fmi2GetStatus with a NULL value pointer", lambda p: p.call("getStatus", kind=0, null_ptr=True))
        case("fmi2GetRealStatus of an unknown status kind", lambda p: p.call("getRealStatus", kind=99))
    if facts.can_get_set:
        case(f"{fn('getFMUstate')} with a NULL pointer", lambda p: p.call("getFMUstate", slot="s", null_ptr=True))
        case(f"{fn('setFMUstate')}(NULL)", lambda p: p.call("setFMUstate", slot=None))
    if facts.can_serialize:
        get = lambda p: p.call("getFMUstate", slot="s")  # noqa: E731
        case(
            f"{fn('serializedFMUstateSize')} with a NULL size pointer",
            lambda p: get(p).call("serializedFMUstateSize", slot="s", null_ptr=True, bad="a NULL size pointer"),
        )
        case(
            f"{fn('serializeFMUstate')} into a buffer one byte short",
            lambda p: get(p).call("serializeFMUstate", slot="s", blob="b", size_delta=-1, bad="a short buffer"),
        )
    return segments


def _past_stop_time(facts: Facts) -> Segment:
    """FMI 3.0 sec. 2.3.2: a step past the stopTime given to fmi3EnterInitializationMode must be refused with
    fmi3Error; one that ends on it is legal."""
    h = facts.step
    p = Program(facts).instantiate().call("setupExperiment", stop_defined=1, stop=2 * h)
    p.call("enterInitializationMode").call("exitInitializationMode").steps(2)
    p.set_inputs().call("doStep", h=h, bad="a step past stopTime", ok_class="violation", rule="stop time")
    return Segment("calls", f"fmi3DoStep past stopTime = {2 * h:g} s must be fmi3Error (violation)", p.call("free").ops)


def _null_component(call: Callable[[Program], Program], program: Program) -> Program:
    """``call`` with a NULL component: its last op (a setup op before it keeps the instance)."""
    call(program)
    program.ops[-1].update(null_c=True, legal=[])  # what the call needs before it stays on the real instance
    return program


def _family_instantiate(facts: Facts) -> Job:
    """Family 2: instantiations that should return NULL (and one that must not); each that returns an
    instance is a finding of the class given (a wrong GUID: FMI 2.0 sec. 2.1.5; NULL arguments: a bad
    call; a missing resource: FMI 2.0 does not say fmi2Instantiate must fail)."""
    if facts.standard == 3:
        return _family_instantiate3(facts)
    RULES = rules(facts)
    wrong = [
        ("a wrong GUID", {"guid": "{00000000-0000-0000-0000-000000000000}"}, "violation", RULES["guid"]),
        ("a NULL GUID", {"guid": None}, "robustness", "FMI 2.0 sec. 2.1.5: fmuGUID 'cannot be null'"),
        (
            "a NULL instanceName",
            {"name": None},
            "robustness",
            "FMI 2.0 sec. 2.1.5: instanceName: 'It is not allowed to provide a null pointer'",
        ),
        ("NULL callback functions", {"null_callbacks": True}, "robustness", "a NULL pointer from the caller"),
    ]
    if not facts.has_model_exchange:
        wrong.append(("fmuType = fmi2ModelExchange", {"type": 0}, "robustness", "the FMU has no Model Exchange"))
    if facts.has_resources:
        missing = (facts.unpacked / "no-such-folder" / "resources").as_uri()
        wrong += [
            ("a non-existent resource location", {"resource": missing}, "liberty", RULES["resource"]),
            ("a NULL resource location", {"resource": None}, "liberty", RULES["resource"]),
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
    for what, args, kind, rule in wrong:
        ops = Program(facts).instantiate(expect_null=kind, rule=rule, bad=what, free_if_ok=True, **args).ops
        segments.append(Segment("instantiate", f"fmi2Instantiate with {what}: NULL expected ({kind})", ops))
    return Job("instantiate", segments, grouped=True)


def _family_instantiate3(facts: Facts) -> Job:
    """Family 2 in FMI 3.0 (sec. 2.3.1): a wrong instantiationToken may be accepted (the FMU 'can' check it:
    a liberty); a NULL one 'must not' be passed, nor an instanceName that is NULL or blank (robustness);
    eventModeUsed = true without hasEventMode 'must raise an error', and fmi3InstantiateModelExchange is
    'allowed ... only if modelDescription.xml includes a <ModelExchange> element' (violations); a missing
    resource folder (a liberty unless the FMU cannot work without it); logMessage = NULL is legal."""
    token = "{00000000-0000-0000-0000-000000000000}"
    refuse = rules(facts)["state machine"]
    wrong = [
        ("a wrong instantiationToken", {"guid": token}, "liberty", "guid"),
        ("a NULL instantiationToken", {"guid": None}, "robustness", "FMI 3.0 sec. 2.3.1: 'must not be a NULL pointer'"),
        ("a NULL instanceName", {"name": None}, "robustness", "FMI 3.0 sec. 2.3.1: 'must be a non empty string'"),
        ("a blank instanceName", {"name": "  "}, "robustness", "FMI 3.0 sec. 2.3.1: 'must be a non empty string'"),
    ]
    if not facts.has_event_mode:
        wrong.append(("eventModeUsed = true (hasEventMode = false)", {"event_mode": 1}, "violation", "event mode"))
    if not facts.has_model_exchange:
        rule = "FMI 3.0 sec. 2.3.1: fmi3InstantiateModelExchange 'is allowed ... only if modelDescription.xml "
        wrong.append(
            ("Model Exchange", {"type": 0}, "violation", rule + "includes a <ModelExchange> element'; " + refuse)
        )
    if facts.has_resources:
        missing = str(facts.unpacked / "no-such-folder" / "resources") + "/"
        wrong += [
            ("a non-existent resourcePath", {"resource": missing}, "liberty", "resource"),
            ("resourcePath = NULL", {"resource": None}, "liberty", "resource"),
        ]
    segments = [
        Segment(
            "instantiate",
            "fmi3InstantiateCoSimulation with correct arguments (legal)",
            Program(facts).instantiate().call("free").ops,
        ),
        Segment("instantiate", "fmi3GetVersion (legal)", Program(facts).add({"op": "getVersion"}).ops),
        Segment(
            "instantiate",
            "fmi3InstantiateCoSimulation with logMessage = NULL (legal: no logging), then a run",
            Program(facts).instantiate(null_callbacks=True).steps(0).call("free").ops,
        ),
    ]
    for what, args, kind, rule in wrong:
        ops = Program(facts).instantiate(expect_null=kind, rule=rule, bad=what, free_if_ok=True, **args).ops
        function = "fmi3InstantiateModelExchange" if args.get("type") == 0 else "fmi3InstantiateCoSimulation"
        segments.append(Segment("instantiate", f"{function} with {what}: NULL expected ({kind})", ops))
    return Job("instantiate", segments, grouped=True)


def _outside(var: DescribedVariable) -> list[tuple[str, float]]:
    values = [("NaN", math.nan), ("+inf", math.inf), ("-inf", -math.inf)]
    if var.min is not None:
        values.append((f"below min {var.min!r}", var.min - max(1.0, 0.5 * abs(var.min))))
    if var.max is not None:
        values.append((f"above max {var.max!r}", var.max + max(1.0, 0.5 * abs(var.max))))
    return values


def _family_bad_values(facts: Facts) -> list[Job]:
    """Family 3: non-finite and huge inputs, then finite again after the recovery FMI 2.0 gives a refused
    or discarded step (fmi2SetFMUstate to a state from before it, else fmi2Reset: the probe ``steps_again``);
    non-finite and out-of-range parameters."""
    inputs = []
    for var in facts.inputs:
        for value in BAD_REALS:
            p = Program(facts).start().steps(1)
            if facts.can_get_set:
                p.call("getFMUstate", slot="before")
            p.call(f"set{facts.real}", vrs=[var.vr], values=[value] * var.size).call("doStep", h=facts.step).read()
            if facts.can_get_set:
                p.call("setFMUstate", slot="before")
            else:
                p.call("reset").call("setupExperiment").call("enterInitializationMode").call("exitInitializationMode")
            p.set_inputs().call("doStep", h=facts.step, probe="steps_again").read().end()
            inputs.append(Segment("bad values", f"input {var.name} = {value!r}, then finite again", p.ops))
    parameters = []
    for var in facts.where(facts.real, "parameter"):
        for what, value in _outside(var):
            if "instantiated" in settable_states(var):
                p = Program(facts).start(parameters={var.vr: value}).steps(1).end()
                parameters.append(Segment("bad values", f"parameter {var.name} = {what} before initialization", p.ops))
            if "stepComplete" in settable_states(var):
                p = Program(facts).start().steps(1)
                p.call(f"set{facts.real}", vrs=[var.vr], values=[value] * var.size).steps(1).end()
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

    def fn(name: str) -> str:
        return function_name(name, facts.standard)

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
            p.call("deSerializeFMUstate", slot="g", bad=f"a garbage state ({what})", **args).steps(1).end()
            what = f"{fn('deSerializeFMUstate')} of {what} must not be {facts.prefix}OK"
            segments.append(Segment("state", what, p.ops))
        for what, garble in (
            ("random bytes", "random"),
            ("zero bytes", "zeros"),
            ("every byte of a serialized state flipped", "flipped"),
            ("a serialized state with random bytes in its second half", "random_tail"),
        ):
            p = Program(facts).start().steps(2).call("getFMUstate", slot="s1")
            p.call("serializeFMUstate", slot="s1", blob="b1")
            bad, seed = f"a garbage state of the right size ({what})", rng.randrange(2**31)
            p.call("deSerializeFMUstate", slot="g", blob="b1", garble=garble, seed=seed, bad=bad, ok_class="liberty")
            p.call("setFMUstate", slot="g", bad=bad, ok_class="liberty", optional=True).steps(2).end()
            what = (
                f"{fn('deSerializeFMUstate')} and {fn('setFMUstate')} of {what}, of the size of a real one, then steps"
            )
            segments.append(Segment("state", what, p.ops))
        if other is not None:
            p = Program(facts).start().steps(1)
            o = {"op": "instantiate", "inst": "o", "fmu": "other", "name": "o", "type": 1, "guid": other.guid}
            p.add({**o, "resource": other.resource_uri, "visible": 0, "logging": 1})
            for name in ("setupExperiment", "enterInitializationMode", "exitInitializationMode"):
                p.add({"op": name, "inst": "o"}, judge=False)
            p.add({"op": "getFMUstate", "inst": "o", "slot": "os"}, judge=False)
            p.add({"op": "serializeFMUstate", "inst": "o", "slot": "os", "blob": "ob"}, judge=False)
            p.add({"op": "free", "inst": "o"}, judge=False)
            p.call("deSerializeFMUstate", slot="g", blob="ob", bad="a state of a different FMU").steps(1).end()
            what = (
                f"{fn('deSerializeFMUstate')} of a state of a different FMU ({other.model_identifier}) must not be "
                f"{facts.prefix}OK"
            )
            segments.append(Segment("state", what, p.ops))
    p = Program(facts).start().steps(n, tag="A").call("reset")
    p.call("setupExperiment").call("enterInitializationMode").call("exitInitializationMode").steps(n, tag="B").end()
    segments.append(Segment("reset", f"run, {fn('reset')}, the same run again: bit-identical", p.ops, (("A", "B"),)))
    if facts.only_one_instance:
        return Job("round trips", segments, grouped=True)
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


def _family_step_failed(facts: Facts) -> Job:
    """Family 8: a step 1000 times the default one; if answered fmi2Discard the slave is in stepFailed
    (FMI 2.0 sec. 4.2.4): fmi2DoStep must not be fmi2OK there, the outputs and statuses can be read,
    fmi2SetFMUstate (when it can) and fmi2Reset recover. FMI 3.0 has no stepFailed: after fmi3Discard the
    instance is in the same state (sec. 2.2.4), after fmi3Error Terminated."""
    h, segments, fmi2 = facts.step, [], facts.standard == 2
    reset, set_state = function_name("reset", facts.standard), function_name("setFMUstate", facts.standard)
    recover = [(reset, lambda p: p.call("reset").call("setupExperiment"))]
    if facts.can_get_set:
        recover.insert(0, (set_state, lambda p: p.call("setFMUstate", slot="s")))
    for what, back in recover:
        p = Program(facts).start().steps(1)
        if facts.can_get_set:
            p.call("getFMUstate", slot="s")
        p.set_inputs().call("doStep", h=1000 * h).read().call("doStep", h=h)
        if fmi2:
            p.call("getRealStatus", kind=2).call("getBooleanStatus", kind=3)
        back(p)
        if what == reset:
            p.call("enterInitializationMode").call("exitInitializationMode")
        p.steps(2).end()
        if fmi2:
            description = f"a step of {1000 * h:g} s; if discarded (stepFailed): no fmi2DoStep, then {what} recovers"
        else:
            description = (
                f"a step of {1000 * h:g} s; if refused (fmi3Discard: the same state; fmi3Error: Terminated), "
                f"{what} recovers"
            )
        segments.append(Segment("step failed", description, p.ops))
    return Job("step failed", segments, grouped=True)


def _changed_parameter(facts: Facts) -> dict[int, list]:
    """A parameter of the second instance: the first Real parameter with a non-zero start, times 1.05."""
    for var in facts.where(facts.real, "parameter"):
        values = [x * 1.05 for x in var.start_values]
        good = not any(is_bad_parameter(var, x) for x in values)
        if var.start and "instantiated" in settable_states(var) and good:
            return {var.vr: values}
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
    if facts.only_one_instance:
        del cases["with two instances alive"]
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
    reals = facts.where(facts.real)
    real, others = facts.real, tuple(k for k in facts.kinds if k != facts.real)
    invalid = [facts.past_last_vr, 0xFFFFFFFF]

    def vrs(kind: str) -> list[int]:
        known = facts.where(kind)
        if not known or rng.random() < 0.1:
            wrong = [v.vr for v in facts.variables if v.vr not in facts.of_type(kind)]
            return [rng.choice(invalid + wrong)]
        return [v.vr for v in rng.sample(known, min(len(known), rng.randint(1, 4)))]

    def value(kind: str, vr: int):
        var = facts.of_type(kind).get(vr)
        if kind in ("Real", "Float64", "Float32"):
            roll = rng.random()
            if roll < 0.35 and var is not None:
                return var.start
            return rng.choice(_VALUES) if roll < 0.7 else rng.uniform(-10.0, 10.0)
        if kind == "Boolean":
            return rng.choice([0, 1])
        if kind == "String":
            return rng.choice(["", "x", "\u00e9" * 3, var.start if var else ""])
        if kind == "Binary":
            return rng.choice(["", "00", "ff" * 7, var.start if var else ""])
        if kind.startswith("UInt"):
            return rng.choice([0, 1, 2 ** int(kind[4:]) - 1, var.start if var else 0])
        bits = 32 if kind == "Integer" else int(kind[3:])
        return rng.choice([0, 1, -1, 2 ** (bits - 1) - 1, -(2 ** (bits - 1)), var.start if var else 0])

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
        kind = rng.choice((real,) * 6 + others)
        chosen = vrs(kind) if kind != real or reals else [facts.past_last_vr]
        if rng.random() < 0.5:
            known = facts.of_type(kind)
            sizes = [known[vr].size if vr in known else 1 for vr in chosen]
            p.call(f"set{kind}", vrs=chosen, values=[value(kind, vr) for vr, n in zip(chosen, sizes) for _ in range(n)])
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
        elif rng.random() < 0.5:
            p.call("deSerializeFMUstate", hex=_garbage(rng, rng.randint(1, 48)), slot="g", bad="a garbage state")
        else:
            bad = "a garbage state of the right size"
            garble = rng.choice(("random", "zeros", "flipped", "random_tail"))
            args = {"garble": garble, "seed": rng.randrange(2**31), "bad": bad, "ok_class": "liberty"}
            p.call("deSerializeFMUstate", blob="b", slot="g", **args)
            p.call("setFMUstate", slot="g", bad=bad, ok_class="liberty")

    def transition() -> None:
        nonlocal guess
        first = ("setupExperiment",) if facts.standard == 2 else ()  # FMI 3.0: part of enterInitializationMode
        name = rng.choice((*first, "enterInitializationMode", "exitInitializationMode", "terminate", "reset"))
        p.call(name)
        new = {"enterInitializationMode": "initializationMode", "exitInitializationMode": "stepComplete"}
        if guess in legal_states(p.ops[-1], facts):
            guess = {**new, "terminate": "terminated", "reset": "instantiated"}.get(name, guess)

    def other() -> None:
        if facts.standard == 2:
            name = rng.choice(("setDebugLogging", "getStatus", "getRealStatus", "getBooleanStatus", "cancelStep"))
        else:
            name = rng.choice(("setDebugLogging", "enterEventMode", "enterConfigurationMode", "updateDiscreteStates"))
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
    """Family 10: the FMU alone in Ecos and in libcosim (FMI 3.0: in Ecos), each run in its own process."""
    try:
        from co_sim.conformance.hosts import ecos_executable

        ecos_executable()  # makes the wheel's binaries executable
    except ValueError:
        pass
    jobs = []
    hosts = (("Ecos", _ECOS), ("libcosim", _LIBCOSIM)) if facts.standard == 2 else (("Ecos", _ECOS),)
    for host, script in hosts:  # libcosim does not load FMI 3.0 FMUs (it crashes on them: its issue 741)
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


def plan(facts: Facts, options: CheckOptions, other: Facts | None = None) -> list[Job]:
    """Every job of the check of one FMU: families 1-9 and the fuzz (10 with ``options.hosts``)."""
    jobs = _family_calls(facts) + [_family_instantiate(facts)] + _family_bad_values(facts)
    jobs += [_family_round_trips(facts, other), _family_step_failed(facts), _family_memory(facts, options.cycles)]
    jobs += [Job(f"fuzz {k}", [fuzz_segment(facts, options.seed, k, options.fuzz_calls)]) for k in range(options.fuzz)]
    jobs += _family_exit(facts)
    if options.hosts:
        jobs += host_jobs(facts, options)
    return jobs
