"""The FMI 2.0 Co-Simulation state machine (spec sec. 4.2.4) and the legality of a call."""

from __future__ import annotations

import math

from co_sim.conformance.facts import Facts, Variable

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
