"""Judging the records of a case against the state machine: its findings, each of one class.

Every finding has a *kind* (what happened: :data:`KINDS`) and a *class* (what it means,
:data:`~co_sim.conformance.states.CLASSES`): a **violation** breaks an FMI 2.0 "shall"/"must" (the rule
is cited), or is a crash or hang on a legal call sequence; a **robustness** finding is a bad call of the
caller (NULL pointers, a non-finite step size or value, a garbage state, a call FMI 2.0 does not allow)
handled badly; a **liberty** is allowed by FMI 2.0 but refused by the strictest reading (FMI 3.0's rule
is cited where there is one). A case whose calls could not all run (after an fmi2Fatal, or because a
call they need failed) is *not run*, never passed.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable
from dataclasses import dataclass, field

from co_sim.conformance.call_plan import Segment
from co_sim.conformance.facts import Facts
from co_sim.conformance.states import (
    _ALL,
    MAY_PEND,
    ON_OK,
    RULES,
    STATES,
    argument_error,
    function_name,
    is_bad_parameter,
    is_out_of_range,
    liberty_states,
    may_discard,
    rules,
    state_name,
    status_name,
)

#: kinds of findings, most severe first (a case's ``classification`` is its most severe kind)
KINDS = (
    "crash",
    "hang",
    "abnormal exit",
    "silent NaN",
    "illegal OK",
    "bad status",
    "bad value accepted",
    "mismatch",
    "setup failed",
)
#: what a case came to, worst first
OUTCOMES = ("violation", "robustness", "not run", "liberty", "ok")
_MEANINGFUL = frozenset({"initializationMode", "stepComplete", "terminated"})  # values not "for debugging only"
_HUGE = 1e100  # a written value this large may overflow legitimately: no silent NaN is judged after it
_COMPARE_RULES = {"state": "set state", "reset": "reset", "two instances": "instances"}


# -- the verdict on one case ----------------------------------------------------------------------------------
@dataclass
class CaseResult:
    """The verdict on one case: its findings (kind, class, detail, rule), whether all its calls ran
    (``not_run``: why not) and the first bad call the caller made in it (``bad_call``)."""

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
    not_run: str = ""
    bad_call: str = ""
    replayed: bool = False

    @property
    def classification(self) -> str:
        """The most severe kind of its findings ("ok": none)."""
        found = {f["kind"] for f in self.findings}
        return next((k for k in KINDS if k in found), "ok")

    @property
    def outcome(self) -> str:
        """violation, robustness, not run, liberty or ok (the worst that applies)."""
        classes = {f["class"] for f in self.findings}
        if self.not_run:
            classes.add("not run")
        return next(o for o in OUTCOMES if o in classes or o == "ok")

    def add(self, kind: str, cls: str, detail: str, rule: str = "") -> None:
        finding = {"kind": kind, "class": cls, "detail": detail, "rule": rule}
        if finding not in self.findings:
            self.findings.append(finding)

    def add_failure(self, kind: str, detail: str, bad_call: str | None = None) -> None:
        """A crash, hang or abnormal exit: a violation on a legal call sequence, robustness after a bad call."""
        bad = self.bad_call if bad_call is None else bad_call
        if bad:
            self.add(kind, "robustness", f"{detail}, after a bad call: {bad}")
        else:
            self.add(kind, "violation", detail, RULES["crash"])


def finding_text(finding: dict) -> str:
    """A finding's detail with the rule it cites."""
    return f"{finding['detail']} [{finding['rule']}]" if finding.get("rule") else finding["detail"]


def _states_text(states: Iterable[str], facts: Facts | None = None) -> str:
    named = [state_name(facts, s) if facts is not None else s for s in STATES if s in states]
    return "{" + ", ".join(named) + "}"


def _bits(values: list) -> list:
    return [struct.pack("<d", v) if isinstance(v, float) else v for v in values]


# -- replaying the records ------------------------------------------------------------------------------------
class Replay:
    """Replays a segment's records against the state machine, keeping a SET of possible states per
    instance: after fmi2Error {previous, error}; after a doStep fmi2Discard {stepFailed}; fmi2Fatal
    {fatal}; an fmi2OK collapses the set to the states where the call is legal and applies its
    transition; setFMUstate returns the set the state was taken in. A call answered fmi2OK is illegal
    only if it is illegal in every state of the set; a call is a bad call of the caller unless it is
    legal in every state of the set. An instance is *tainted* once the host wrote a non-finite, huge or
    out-of-range value, or the FMU accepted an illegal call: no silent NaN is judged after that."""

    def __init__(self, facts: Facts, result: CaseResult) -> None:
        self.facts = facts
        self.result = result
        self.states: dict[str, frozenset[str]] = {}
        self.slots: dict[str, tuple[frozenset[str], str]] = {}
        self.blobs: dict[str, tuple[frozenset[str], str]] = {}
        self.pending_bad: dict[str, dict[int, float]] = {}
        self.taint: dict[str, str] = {}
        self.set_since_step: dict[str, bool] = {}  # FMI 3.0: a set in Step Mode, no fmi3DoStep since
        self.rules = rules(facts)
        self.prefix = facts.prefix
        self.ok = f"{facts.prefix}OK"
        self.tags: dict[str, list] = {}
        self.skipped: list[str] = []
        self.fatal_at = ""

    def fn(self, name: str) -> str:
        """The FMI function an op calls."""
        return _fmi(name, self.facts.standard)

    def record(self, i: int, op: dict, rec: dict) -> None:
        name, inst = op["op"], op.get("inst", "a")
        status = rec.get("status")
        if "skipped" in rec:
            reason = rec["skipped"]
            if reason in ("fatal", "no instance") or (self.result.family != "fuzz" and not op.get("optional")):
                self.skipped.append(reason)
            return
        if rec.get("missing"):
            return
        if op.get("probe"):
            self.result.probes[op["probe"]] = status in (0, 1)
        if name == "instantiate":
            self._instantiate(op, rec, inst)
            return
        if name in ("statm", "getVersion", "getTypesPlatform"):
            return
        before = self.states.get(inst)
        self.note_bad(op, before, bool(rec.get("after_fatal")))
        self._judge_status(op, status)
        if status == 4:
            self.fatal_at = f"{self.fn(name)} (call {i + 1})"
        if op.get("null_c"):
            if status == 0:
                why = argument_error(op, self.facts)
                self.result.add("illegal OK", "robustness", f"{self.fn(name)} with {why} returned {self.ok}")
            return
        if before is None:
            return
        if name == "free":
            del self.states[inst]
            return
        legal = frozenset(op["legal"]) if "legal" in op else None
        fmi3 = self.facts.standard == 3
        if fmi3 and self._get_after_set(op, inst, before, status):
            return
        if status in (0, 1):
            if legal is not None and not before & legal:
                if status == 0 or fmi3:  # FMI 3.0: such a call 'must return fmi3Error'
                    self._illegal_ok(op, before, legal, status)
                self._taint(inst, f"{self.fn(name)} was accepted where it is not allowed")
                return
            now = before & legal if legal is not None else before
            self.states[inst] = self._transition(op, inst, now)
            self._values(op, rec, inst, now)
            if fmi3 and name == "doStep":
                self._step_outputs(op, rec)
        elif status == 2:
            stepped = name == "doStep" and "stepComplete" in before and not fmi3  # FMI 3.0: 'the same state'
            self.states[inst] = frozenset({"stepFailed"}) if stepped else before
        elif status == 3:
            self.states[inst] = before | {"error"}
        elif status == 4:
            self.states[inst] = frozenset({"fatal"})

    def _get_after_set(self, op: dict, inst: str, before: frozenset[str], status: int | None) -> bool:
        """FMI 3.0, Step Mode: a get after a set with no fmi3DoStep between is the importer's error; answered OK,
        a liberty (True: judged here, its values are not)."""
        name = op["op"]
        if name.startswith("set") and name[3:] in self.facts.kinds and before <= {"stepComplete"}:
            self.set_since_step[inst] = True
        elif name in ("doStep", "reset", "setFMUstate", "exitInitializationMode", "terminate"):
            self.set_since_step[inst] = False
        elif name.startswith("get") and name[3:] in self.facts.kinds and self.set_since_step.get(inst):
            if before <= {"stepComplete"} and not argument_error(op, self.facts):
                if not self.result.bad_call:
                    self.result.bad_call = (
                        f"{self.fn(name)}{_args(op)} after {self.prefix}Set, before {self.fn('doStep')}"
                    )
                if status in (0, 1):
                    answered = status_name(self.facts, status)
                    detail = (
                        f"{self.fn(name)}{_args(op)} after a set in StepMode, no fmi3DoStep since, returned {answered}"
                    )
                    self.result.add("illegal OK", "liberty", detail, self.rules["get after set"])
                return True
        return False

    def _step_outputs(self, op: dict, rec: dict) -> None:
        """FMI 3.0: fmi3DoStep's output arguments under eventModeUsed = earlyReturnAllowed = false."""
        if rec.get("event"):
            self.result.add(
                "illegal OK", "violation", "fmi3DoStep set eventHandlingNeeded = true", self.rules["no event"]
            )
        if rec.get("early"):
            self.result.add("illegal OK", "violation", "fmi3DoStep set earlyReturn = true", self.rules["early return"])

    def note_bad(self, op: dict, before: frozenset[str] | None, after_fatal: bool = False) -> None:
        """Keep the first bad call of the caller (see :meth:`bad_reason`)."""
        if not self.result.bad_call:
            self.result.bad_call = self.bad_reason(op, before, after_fatal)

    def bad_reason(self, op: dict, before: frozenset[str] | None, after_fatal: bool = False) -> str:
        """Why ``op`` is a bad call of the caller ("" when it is legal in every state it may meet)."""
        name = op["op"]
        if after_fatal:
            return f"{self.fn('free')} after {self.prefix}Fatal ({self.rules['fatal']})"
        if name == "instantiate":
            return f"{self.fn('instantiate')} with {op['bad']}" if op.get("expect_null") else ""
        if "legal" not in op:
            return ""
        why = argument_error(op, self.facts)
        if why:
            return f"{self.fn(name)}{_args(op)} with {why}"
        values = op.get("values", []) if name.startswith("set") else []
        if any(isinstance(v, float) and not math.isfinite(v) for v in values):
            return f"{self.fn(name)}{_args(op)}: a non-finite value"
        legal = frozenset(op["legal"])
        if before is not None and not before <= legal:
            return f"{self.fn(name)}{_args(op)} in {_states_text(before - legal, self.facts)}, where it is not allowed"
        return ""

    def _judge_status(self, op: dict, status: int | None) -> None:
        """A status the function may not return at all (FMI 2.0 sec. 2.1.3)."""
        if status is None:
            return
        name, p = self.fn(op["op"]), self.prefix
        discard = may_discard(self.facts)
        if not (isinstance(status, int) and 0 <= status <= (5 if self.facts.standard == 2 else 4)):
            self.result.add(
                "bad status", "violation", f"{name} returned {status}, not an {p}Status", self.rules["status"]
            )
        elif status == 2 and discard is not None and op["op"] not in discard:
            self.result.add("bad status", "violation", f"{name}{_args(op)} answered {p}Discard", self.rules["discard"])
        elif status == 5 and op["op"] not in MAY_PEND:
            self.result.add("bad status", "violation", f"{name}{_args(op)} answered {p}Pending", self.rules["pending"])

    def _illegal_ok(self, op: dict, before: frozenset[str], legal: frozenset[str], status: int = 0) -> None:
        """An OK (FMI 3.0: or a Warning) to a call that is illegal in every state the instance may be in."""
        name, answered = self.fn(op["op"]), status_name(self.facts, status)
        why = argument_error(op, self.facts)
        if why:
            cls = op.get("ok_class", "robustness")
            rule = self.rules.get(op.get("rule", ""), "") or (self.rules["same size"] if cls == "liberty" else "")
            detail = f"{name}{_args(op)} with {why} returned {answered}"
            self.result.add("illegal OK", cls, detail, rule)
            return
        where = f"in {_states_text(before, self.facts)} (allowed only in {_states_text(legal, self.facts)})"
        if before & liberty_states(op, self.facts):
            detail = f"{name}{_args(op)} {where} returned {answered}"
            self.result.add("illegal OK", "liberty", detail, self.rules["value access"])
        elif op["op"] == "doStep" and "stepFailed" in before:
            detail = f"{name} after a doStep answered fmi2Discard (stepFailed) returned {self.ok}"
            self.result.add("illegal OK", "violation", detail, self.rules["state machine"] + "; " + self.rules["ok"])
        else:
            detail = f"{name}{_args(op)} {where} returned {answered}"
            self.result.add("illegal OK", "violation", detail, self.rules["state machine"] + "; " + self.rules["ok"])

    def _instantiate(self, op: dict, rec: dict, inst: str) -> None:
        if op.get("fmu", "self") != "self":
            return
        if op.get("expect_null"):
            self.note_bad(op, None)
            if rec.get("ptr"):
                detail = f"{self.fn('instantiate')} with {op['bad']} returned an instance"
                self.result.add(
                    "illegal OK", op["expect_null"], detail, self.rules.get(op.get("rule", ""), op.get("rule", ""))
                )
        elif rec.get("ptr"):
            self.states[inst] = frozenset({"instantiated"})
            self.pending_bad[inst], self.taint[inst] = {}, ""
        else:
            detail = f"{self.fn('instantiate')} with correct arguments returned NULL"
            self.result.add("setup failed", "violation", detail, self.rules["instantiate"])

    def _taint(self, inst: str, why: str) -> None:
        if not self.taint.get(inst):
            self.taint[inst] = why

    def _transition(self, op: dict, inst: str, now: frozenset[str]) -> frozenset[str]:
        name = op["op"]
        if name in ON_OK:
            if name == "reset":
                self.pending_bad[inst], self.taint[inst] = {}, ""
            return ON_OK[name]
        if name == "getFMUstate":
            self.slots[op["slot"]] = (now, self.taint.get(inst, ""))
        elif name == "serializeFMUstate" and op.get("slot") in self.slots:
            self.blobs[op.get("blob", "b")] = self.slots[op["slot"]]
        elif name == "deSerializeFMUstate":
            self.slots[op.get("slot", "d")] = self.blobs.get(op.get("blob"), (_ALL, ""))
        elif name == "setFMUstate" and op.get("slot") in self.slots:
            states, self.taint[inst] = self.slots[op["slot"]]
            return states
        return now

    def _values(self, op: dict, rec: dict, inst: str, now: frozenset[str]) -> None:
        name, status = op["op"], rec.get("status")
        real = self.facts.of_type(self.facts.real)
        elements = self.facts.elements(self.facts.real, op.get("vrs", []))
        get, put = f"get{self.facts.real}", f"set{self.facts.real}"
        if name == get and "values" in rec:
            if op.get("tag"):
                self.tags.setdefault(op["tag"], []).append(_bits(rec["values"]))
            if status != 0 or self.taint.get(inst) or not now <= _MEANINGFUL:
                return
            for var, value in zip(elements, rec["values"]):
                if isinstance(value, float) and not math.isfinite(value):
                    label = var.name if var is not None else "an unknown value reference"
                    detail = (
                        f"{self.fn(get)} answered {self.ok} with {label} = {value!r} (only finite values were "
                        "written since it was instantiated or reset)"
                    )
                    self.result.add("silent NaN", "violation", detail, self.rules["ok"])
                    break
        elif name == put:
            after_init = not now & {"instantiated", "initializationMode"}
            first_bad: dict[int, float] = {}  # an array is bad if one of its elements is
            for var, value in zip(elements, op["values"]):
                if not math.isfinite(value) or abs(value) > _HUGE or is_out_of_range(var, value):
                    self._taint(inst, f"the host wrote {var.name} = {value!r}")
                if is_bad_parameter(var, value):
                    first_bad.setdefault(var.vr, value)
            for var in dict.fromkeys(elements):
                value = first_bad.get(var.vr)
                if value is None:
                    self.pending_bad[inst].pop(var.vr, None)
                elif after_init and var.variability == "tunable" and status == 0:
                    self._bad_value(f"{self.fn(put)} of tunable {var.name} = {value!r} returned {self.ok}", [value])
                elif not after_init:
                    self.pending_bad[inst][var.vr] = value
        elif name == "exitInitializationMode" and status == 0 and self.pending_bad[inst]:
            bad = self.pending_bad[inst]
            for finite in (False, True):
                chosen = {vr: v for vr, v in bad.items() if math.isfinite(v) == finite}
                if chosen:
                    text = ", ".join(f"{real[vr].name} = {v!r}" for vr, v in chosen.items())
                    self._bad_value(
                        f"{self.fn('exitInitializationMode')} returned {self.ok} with {text}", list(chosen.values())
                    )
            self.pending_bad[inst] = {}

    def _bad_value(self, detail: str, values: list[float]) -> None:
        """A bad parameter value accepted: robustness if non-finite, a liberty if out of min/max."""
        if all(math.isfinite(v) for v in values):
            self.result.add("bad value accepted", "liberty", detail, self.rules["min max"])
        else:
            rule = (
                "a non-finite parameter is a bad call; FMI 2.0 sec. 2.1.3 (footnote): fmi2SetXXX 'could check "
                "whether the input arguments are in their validity range. If not, these functions could return "
                "with fmi2Discard'"
            )
            self.result.add("bad value accepted", "robustness", detail, rule)

    def compare(self, pairs: Iterable[tuple[str, str]]) -> None:
        rule = self.rules.get(_COMPARE_RULES.get(self.result.family, ""), "")
        for a, b in pairs:
            first, second = self.tags.get(a, []), self.tags.get(b, [])
            if len(first) != len(second):
                detail = f"read {len(first)} times in {a} but {len(second)} times in {b}"
                self.result.add("mismatch", "violation", detail, rule)
                continue
            for k, (x, y) in enumerate(zip(first, second)):
                if x != y:
                    where = next(i for i, (u, v) in enumerate(zip(x, y)) if u != v)
                    name = self.facts.outputs[where].name if where < len(self.facts.outputs) else str(where)
                    self.result.add("mismatch", "violation", f"{b} differs from {a} at read {k}, {name}", rule)
                    break

    def not_run(self, total: int) -> str:
        """Why some calls were skipped ("" when none was)."""
        if not self.skipped:
            return ""
        if self.fatal_at:
            why = f"after {self.prefix}Fatal from {self.fatal_at}"
        elif "no instance" in self.skipped:
            why = "without an instance"
        else:
            why = "because a call they need failed (no FMU state or serialized state)"
        return f"{len(self.skipped)} of its {total} calls did not run, {why}"


def _fmi(name: str, standard: int = 2) -> str:
    return function_name(name, standard)


def _args(op: dict) -> str:
    """A short text of the arguments that make a call illegal."""
    parts = []
    for key in ("vrs", "values", "h", "t_offset", "t", "categories", "kind"):
        if key in op:
            value = op[key]
            parts.append(f"{key}={value if not isinstance(value, list) or len(value) <= 4 else value[:4] + ['...']}")
    parts += [key for key in ("null_vr", "null_values", "null_ptr", "null_bytes") if op.get(key)]
    return f"({', '.join(parts)})" if parts else ""


def _compact(op: dict, rec: dict, facts: Facts) -> dict:
    call = {k: v for k, v in op.items() if k not in ("legal", "hex", "rule")}
    call.update({k: v for k, v in rec.items() if k not in ("seg", "i", "op")})
    if isinstance(call.get("status"), int):
        call["status"] = status_name(facts, call["status"])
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
            replay.record(rec["i"], op, rec)
            result.calls.append(_compact(op, rec, facts))
            if op["op"] == "statm":
                result.probes.setdefault("rss_kb", []).append(rec["rss_kb"])
    if pending is not None and not finished:
        op = segment.ops[pending["i"]]
        after_fatal = bool(replay.fatal_at) and op["op"] == "free"
        replay.note_bad(op, replay.states.get(op.get("inst", "a")), after_fatal)
        result.calls.append({**_compact(op, {}, facts), "status": "did not return"})
    if finished:
        replay.compare(segment.compare)
    result.not_run = replay.not_run(len(segment.ops))
    result.calls, result.log = result.calls[-12:], result.log[-12:]
    return result
