"""Judging the records of a case against the state machine: its findings and classification."""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable
from dataclasses import dataclass, field

from co_sim.conformance.facts import Facts
from co_sim.conformance.plan import Segment
from co_sim.conformance.states import _ALL, ON_OK, STATES, is_bad_parameter, legal_states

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
_STATUS_NAMES = {0: "fmi2OK", 1: "fmi2Warning", 2: "fmi2Discard", 3: "fmi2Error", 4: "fmi2Fatal", 5: "fmi2Pending"}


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
