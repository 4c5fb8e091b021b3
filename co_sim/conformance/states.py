"""The FMI 2.0 Co-Simulation state machine (spec sec. 4.2.4) and FMI 3.0's (Co-Simulation without Event
Mode), the legality of a call, and the rules the findings cite (each finding is a violation, a
robustness defect or a liberty, see :data:`CLASSES`).

Both standards share the names of the checker's ops and states; FMI 3.0's states are named in findings
by :data:`STATE_NAMES3` (stepComplete is its Step Mode, error its Terminated after an fmi3Error; it has
no stepFailed)."""

from __future__ import annotations

import math

from co_sim.conformance.case import _FUNCTION3
from co_sim.conformance.facts import DescribedVariable, Facts

# -- the FMI 2.0 Co-Simulation state machine -----------------------------------------------------------------
STATES = ("instantiated", "initializationMode", "stepComplete", "stepFailed", "terminated", "error", "fatal")
_ALL = frozenset(STATES) - {"fatal"}
_GET = frozenset({"initializationMode", "stepComplete", "stepFailed", "terminated", "error"})
_SET = frozenset({"instantiated", "initializationMode", "stepComplete"})
_STATUS = frozenset({"stepComplete", "stepFailed", "terminated"})
STATUS_FUNCTIONS = ("getStatus", "getRealStatus", "getIntegerStatus", "getBooleanStatus", "getStringStatus")
FMI_TYPES = ("Real", "Integer", "Boolean", "String")

#: function -> the states where it may be called (the table of sec. 4.2.4; set* further by the variable,
#: :func:`settable_states`)
ALLOWED: dict[str, frozenset[str]] = {
    "setDebugLogging": _ALL,
    "free": _ALL,
    "setupExperiment": frozenset({"instantiated"}),
    "enterInitializationMode": frozenset({"instantiated"}),
    "exitInitializationMode": frozenset({"initializationMode"}),
    "terminate": frozenset({"stepComplete", "stepFailed"}),
    "reset": _ALL,
    **{f"get{t}": _GET for t in FMI_TYPES},
    **{f"set{t}": _SET for t in FMI_TYPES},
    **dict.fromkeys(
        ("getFMUstate", "setFMUstate", "freeFMUstate", "serializedFMUstateSize", "serializeFMUstate"), _ALL
    ),
    "deSerializeFMUstate": _ALL,
    "getDirectionalDerivative": _GET,
    "setRealInputDerivatives": _SET,
    "getRealOutputDerivatives": frozenset({"stepComplete", "stepFailed", "terminated", "error"}),
    "doStep": frozenset({"stepComplete"}),
    "cancelStep": frozenset(),  # only in stepInProgress, which a synchronous doStep never leaves the FMU in
    **dict.fromkeys(STATUS_FUNCTIONS, _STATUS),
}
#: function -> the state after it answered fmi2OK (others keep the state; see :class:`Replay`)
ON_OK = {
    "enterInitializationMode": frozenset({"initializationMode"}),
    "exitInitializationMode": frozenset({"stepComplete"}),
    "terminate": frozenset({"terminated"}),
    "reset": frozenset({"instantiated"}),
    "doStep": frozenset({"stepComplete"}),
}
#: functions that only store or read values: one answered fmi2OK outside the table is a liberty (FMI 2.0
#: sec. 2.1.3, footnote: fmi2SetXXX functions "just store the passed values in internal buffers")
VALUE_ACCESS = frozenset(
    {f"{a}{t}" for a in ("get", "set") for t in FMI_TYPES}
    | set(STATUS_FUNCTIONS)
    | {"setRealInputDerivatives", "getRealOutputDerivatives", "getDirectionalDerivative", "setDebugLogging"}
)
#: the functions that may answer fmi2Discard (FMI 2.0 sec. 2.1.3, Co-Simulation) or fmi2Pending
MAY_DISCARD = frozenset({f"set{t}" for t in FMI_TYPES} | {"doStep"} | set(STATUS_FUNCTIONS))
MAY_PEND = frozenset({"doStep", "getStatus"})

# -- the FMI 3.0 Co-Simulation state machine (eventModeUsed = false) -------------------------------------------
STATE_NAMES3 = {
    "instantiated": "Instantiated",
    "initializationMode": "InitializationMode",
    "stepComplete": "StepMode",
    "stepFailed": "StepMode (after a discarded step)",
    "terminated": "Terminated",
    "error": "Terminated (after fmi3Error)",
    "fatal": "fatal",
}
#: FMI 3.0 functions for Model Exchange or Event Mode only: a Co-Simulation instance without Event Mode
#: must refuse them in every state
NEVER3 = (
    "enterEventMode",
    "enterStepMode",
    "updateDiscreteStates",
    "exitConfigurationMode",
    "enterContinuousTimeMode",
    "completedIntegratorStep",
    "setTime",
    "getContinuousStates",
    "getNumberOfContinuousStates",
    "getNumberOfEventIndicators",
)
_GET3 = _GET | {"instantiated"}
#: FMI 3.0: function -> the states where it may be called (FMI 3.0 sec. 2.3 and 4.2; set* further by the
#: variable). fmi3Get{VariableType} in Instantiated: 3.0.2's table of the state lists it ("Get variable start
#: values"), its list of allowed calls not; either answer is accepted there
ALLOWED3: dict[str, frozenset[str]] = {
    "setDebugLogging": _ALL,
    "free": _ALL,
    "reset": _ALL,
    "enterInitializationMode": frozenset({"instantiated"}),
    "exitInitializationMode": frozenset({"initializationMode"}),
    "terminate": frozenset({"stepComplete"}),
    **dict.fromkeys(
        ("getFMUstate", "setFMUstate", "freeFMUstate", "serializedFMUstateSize", "serializeFMUstate"), _ALL
    ),
    "deSerializeFMUstate": _ALL,
    "getDirectionalDerivative": _GET,
    "getRealOutputDerivatives": frozenset({"stepComplete", "terminated", "error"}),
    "getNumberOfVariableDependencies": _ALL,
    "doStep": frozenset({"stepComplete"}),
    **dict.fromkeys(NEVER3, frozenset()),
}

# -- the classes of a finding, and the rules they cite --------------------------------------------------------
#: violation: an FMI 2.0 "shall"/"must" broken (or a crash or hang on a legal call sequence); robustness: a
#: bad call of the caller handled badly; liberty: allowed by FMI 2.0, refused by the strictest reading
CLASSES = ("violation", "robustness", "liberty")

FMI3_REFUSE = (
    "FMI 3.0 ('Status Returned by Functions'): 'When detecting illegal arguments or a function call not allowed "
    "in the current state according to the respective state machine, the FMU must return fmi3Error.'"
)
RULES = {
    "state machine": "FMI 2.0 sec. 4.2.4: 'The following state machine defines the supported calling sequences'",
    "discard": (
        "FMI 2.0 sec. 2.1.3: fmi2Discard 'is only possible if explicitly defined for the corresponding function' "
        "(Co-Simulation: fmi2SetReal/Integer/Boolean/String, fmi2DoStep, fmi2GetXXXStatus)"
    ),
    "pending": "FMI 2.0 sec. 2.1.3: fmi2Pending 'Can be returned only by fmi2DoStep and by fmi2GetStatus'",
    "status": "FMI 2.0 sec. 2.1.3: an fmi2Status is one of fmi2OK ... fmi2Pending (0 to 5)",
    "ok": "FMI 2.0 sec. 2.1.3: fmi2OK means 'all well'",
    "guid": (
        "FMI 2.0 sec. 2.1.5: fmuGUID 'is used to check that the modelDescription.xml file ... is compatible "
        "with the C code of the FMU'"
    ),
    "fatal": "FMI 2.0 sec. 2.1.3: after fmi2Fatal 'It is not possible to call any other function'",
    "instantiate": "FMI 2.0 sec. 2.1.5: fmi2Instantiate with correct arguments must succeed for anything to be checked",
    "set state": (
        "FMI 2.0 sec. 2.1.8: fmi2SetFMUstate 'copies the content of the previously copied FMUstate back and uses it "
        "as actual new FMU state'; fmi2DeSerializeFMUstate 'constructs a copy of the FMU state'"
    ),
    "reset": (
        "FMI 2.0 sec. 2.1.6: after fmi2Reset 'The FMU goes into the same state as if fmi2Instantiate would have "
        "been called'"
    ),
    "instances": (
        "FMI 2.0 sec. 2.1.5: 'An FMU can be instantiated many times'; sec. 2.1.3: 'other FMU instances are not "
        "affected'"
    ),
    "crash": "a crash or hang on a legal call sequence",
    "min max": (
        "FMI 2.0 sec. 2.2.7: min/max define 'the region in which the FMU is designed to operate'; FMI 3.0 "
        "('Handling min/max Range Violations'): the FMU may return fmi3Discard or fmi3Error, or handle it gracefully"
    ),
    "resource": (
        "FMI 2.0 sec. 2.1.5 does not say that fmi2Instantiate must fail for a resource location that does not "
        "exist (the FMU may fail later, at fmi2ExitInitializationMode)"
    ),
    "same size": "FMI 2.0 sec. 2.1.8 does not oblige fmi2DeSerializeFMUstate to validate the bytes it is given",
    "value access": "FMI 2.0 sec. 4.2.4 restricts the master; it does not oblige the FMU to refuse. " + FMI3_REFUSE,
}


RULES3 = {
    "state machine": (
        "FMI 3.0 sec. 2.3 and 4.2.1 (the state machine and each state's 'Allowed Function Calls'); " + FMI3_REFUSE
    ),
    "status": "FMI 3.0 sec. 2.2.4: an fmi3Status is one of fmi3OK ... fmi3Fatal (0 to 4)",
    "ok": "FMI 3.0 sec. 2.2.4: fmi3OK: 'The call was successful. The output argument values are defined.'",
    "guid": (
        "FMI 3.0 sec. 2.3.1: instantiationToken 'can be used by the FMU to check that the modelDescription.xml "
        "file ... is compatible with the implementation of the FMU' (can, not must)"
    ),
    "fatal": "FMI 3.0 sec. 2.2.4: after fmi3Fatal 'The importer must not call any other function for any instance'",
    "instantiate": (
        "FMI 3.0 sec. 2.3.1: fmi3InstantiateCoSimulation with correct arguments must succeed for anything to be checked"
    ),
    "set state": (
        "FMI 3.0 sec. 2.2.9: fmi3SetFMUState 'copies the content of the previously copied FMUState back and uses "
        "it as actual new FMU state'; fmi3DeserializeFMUState 'deserializes the byte vector ... and copies "
        "the result into FMUState'"
    ),
    "reset": "FMI 3.0 sec. 2.3.1: after fmi3Reset 'The FMU goes into the same state as if fmi3Instantiate would "
    "have been called'",
    "instances": "FMI 3.0 sec. 2.2.4: 'Other instances of this FMU are not affected by the error'; sec. 2.3.1: "
    "'An FMU can be instantiated many times'",
    "crash": "a crash or hang on a legal call sequence",
    "min max": (
        "FMI 3.0 sec. 2.2.6 'Handling min/max Range Violations': 'the FMU should not rely on the min/max range to "
        "be properly observed'; it may return fmi3Discard or fmi3Error, or handle it gracefully"
    ),
    "resource": (
        "FMI 3.0 sec. 2.3.1: 'If the FMU cannot work without content of the resources folder, fmi3Instantiate "
        "must return NULL'; an FMU that works without it may instantiate"
    ),
    "same size": "FMI 3.0 sec. 2.2.9 does not oblige fmi3DeserializeFMUState to validate the bytes it is given",
    "get after set": (
        "FMI 3.0 sec. 4.2.1, Step Mode: 'Calling fmi3Get{VariableType} is not allowed after fmi3Set{VariableType} "
        "without calling fmi3DoStep in between', a restriction that 'allows for more efficient FMU "
        "implementations': the importer's, which the FMU need not detect"
    ),
    "stop time": (
        "FMI 3.0 sec. 2.3.2: 'If the environment tries to compute past stopTime, the FMU has to return fmi3Error'"
    ),
    "event mode": (
        "FMI 3.0 sec. 2.3.1: eventModeUsed 'may only be fmi3True, if hasEventMode = true, otherwise the FMU must "
        "raise an error'"
    ),
    "no event": (
        "FMI 3.0 sec. 4.2.1: 'eventHandlingNeeded = fmi3True must not be signalled, if the importer indicates to "
        "not support Event Mode by eventModeUsed = fmi3False'"
    ),
    "early return": (
        "FMI 3.0 sec. 4.2.1: 'earlyReturn = fmi3True is only allowed if earlyReturnAllowed = fmi3True in "
        "fmi3InstantiateCoSimulation'"
    ),
}


def rules(facts: Facts) -> dict[str, str]:
    """The rules the findings on ``facts``'s FMU cite: FMI 2.0's, or FMI 3.0's."""
    return RULES if facts.standard == 2 else {**RULES, **RULES3}


def allowed(facts: Facts) -> dict[str, frozenset[str]]:
    """The state table of ``facts``'s standard (FMI 3.0: Configuration Mode where structural parameters are)."""
    if facts.standard == 2:
        return ALLOWED
    table = dict(ALLOWED3)
    table.update({f"get{t}": _GET3 for t in facts.kinds})
    table.update({f"set{t}": _SET for t in facts.kinds})
    configuration = set()
    if facts.structural:
        configuration.add("instantiated")
    if "tunable" in facts.structural:
        configuration.add("stepComplete")
    table["enterConfigurationMode"] = frozenset(configuration)
    return table


def value_access(facts: Facts) -> frozenset[str]:
    """The functions one of which answered OK outside the table is a liberty: FMI 2.0's value accesses (FMI 3.0:
    none, it must refuse every call its state machine does not allow)."""
    return VALUE_ACCESS if facts.standard == 2 else frozenset()


def may_discard(facts: Facts) -> frozenset[str] | None:
    """The functions that may answer Discard (None: every function, FMI 3.0 sec. 2.2.4)."""
    return MAY_DISCARD if facts.standard == 2 else None


def function_name(name: str, standard: int = 2) -> str:
    """The FMI function an op calls, in FMI 2.0 or 3.0 (``doStep``: fmi2DoStep, fmi3DoStep)."""
    if standard == 3:
        special = {"instantiate": "InstantiateCoSimulation", **_FUNCTION3}
        return "fmi3" + special.get(name, name[0].upper() + name[1:])
    return {"free": "fmi2FreeInstance", "instantiate": "fmi2Instantiate"}.get(name, f"fmi2{name[0].upper()}{name[1:]}")


def status_name(facts: Facts, status: int) -> str:
    """fmi2OK ... fmi2Pending, or fmi3OK ... fmi3Fatal (the number when it is none)."""
    names = ("OK", "Warning", "Discard", "Error", "Fatal") + (("Pending",) if facts.standard == 2 else ())
    return f"{facts.prefix}{names[status]}" if isinstance(status, int) and 0 <= status < len(names) else str(status)


def state_name(facts: Facts, state: str) -> str:
    return state if facts.standard == 2 else STATE_NAMES3.get(state, state)


# -- legality of a call ---------------------------------------------------------------------------------------
def settable_states(var: DescribedVariable) -> frozenset[str]:
    """Where fmi2Set<type> may set ``var`` (FMI 2.0 sec. 4.2.4 table, conditions 1, 3 and 6):
    instantiated: initial exact or approx (and inputs, whose start value fmpy sets there; FMI 3.0 lists
    them); initializationMode: initial exact, or an input; stepComplete: an input, or a tunable parameter.
    Never a constant."""
    if var.variability == "constant":
        return frozenset()
    states = set()
    if var.initial in ("exact", "approx") or var.causality == "input":
        states.add("instantiated")
    if var.initial == "exact" or var.causality == "input":
        states.add("initializationMode")
    if var.causality == "input" or (var.causality == "parameter" and var.variability == "tunable"):
        states.add("stepComplete")
    return frozenset(states)


def argument_error(op: dict, facts: Facts) -> str:
    """Why the arguments of ``op`` are wrong in every state ("" when they are right)."""
    name = op["op"]
    if op.get("null_c"):
        return "" if name == "free" else "a NULL component"  # fmi2FreeInstance(NULL) 'is ignored' (sec. 2.1.5)
    if op.get("bad"):
        return op["bad"] if isinstance(op["bad"], str) else "a bad argument"
    if name[:3] in ("get", "set") and name[3:] in facts.kinds:
        known = facts.of_type(name[3:])
        vrs = op.get("vrs", [])
        n = op.get("n", len(vrs))
        if n and op.get("null_vr"):
            return "NULL value references"
        if n and op.get("null_values"):
            return "NULL values"
        if n != len(vrs):
            return "nvr differs from the number of value references"
        unknown = [vr for vr in vrs if vr not in known]
        if unknown:
            other = any(v.vr == unknown[0] for v in facts.variables)
            return f"value reference {unknown[0]} {'is not a ' + name[3:] if other else 'is unknown'}"
        if facts.standard == 3 and op.get("n_values", len(facts.elements(name[3:], vrs))) != len(
            facts.elements(name[3:], vrs)
        ):
            return "nValues differs from the number of the variables' elements"
    elif name == "doStep":
        if not (math.isfinite(op["h"]) and op["h"] > 0):
            return f"communicationStepSize = {op['h']!r}"
        if "t" in op or op.get("t_offset"):
            return "a currentCommunicationPoint that is not the current time"
        if op.get("null_outputs"):
            return "NULL pointers for the output arguments"
    elif name in ("getFMUstate", "setFMUstate", "freeFMUstate") and not facts.can_get_set:
        return "canGetAndSetFMUstate is false"
    elif name in ("serializedFMUstateSize", "serializeFMUstate", "deSerializeFMUstate") and not facts.can_serialize:
        return "canSerializeFMUstate is false"
    elif name == "getFMUstate" and op.get("null_ptr"):
        return "a NULL FMUstate pointer"
    elif name == "setFMUstate" and op.get("slot", "") is None:
        return "a NULL FMUstate"
    elif name == "getDirectionalDerivative":
        real = facts.of_type("Real")
        if not facts.provides_directional_derivative:
            return "providesDirectionalDerivative is false"
        if any(vr not in real for vr in op["unknown"] + op["known"]):
            return "a value reference that is not a Real"
    elif name == "setRealInputDerivatives":
        if any(vr not in {v.vr for v in facts.inputs} for vr in op["vrs"]):
            return "a value reference that is not a Real input"
    elif name == "getRealOutputDerivatives":
        outputs = {v.vr for v in facts.outputs}
        if any(vr not in outputs for vr in op["vrs"]):
            return "a value reference that is not a Real output"
        if any(not 1 <= k <= facts.max_output_derivative_order for k in op["orders"]):
            return "an order above maxOutputDerivativeOrder"
    elif name in STATUS_FUNCTIONS:
        if op.get("null_ptr"):
            return "a NULL value pointer"
        if op.get("kind", 0) not in (0, 1, 2, 3):
            return f"status kind {op.get('kind')}"
    elif name == "setDebugLogging":
        categories = op.get("categories")
        if op.get("n", len(categories or [])) and categories is None:
            return "NULL categories"
        if any(c is None for c in categories or []):
            return "a NULL category"
        if any(c not in facts.categories for c in categories or []):
            return "a category the model description does not list"
    return ""


def legal_states(op: dict, facts: Facts) -> frozenset[str]:
    """The states in which ``op`` is a legal call (empty: an argument error, illegal in every state)."""
    name = op["op"]
    if argument_error(op, facts):
        return frozenset()
    legal = allowed(facts)[name]
    if name.startswith("set") and name[3:] in facts.kinds:
        known = facts.of_type(name[3:])
        for vr in op.get("vrs", []):
            legal = legal & settable_states(known[vr])
    return legal


def liberty_states(op: dict, facts: Facts) -> frozenset[str]:
    """The states where an fmi2OK to ``op``, illegal there, is a liberty (a value access with right
    arguments outside the table, e.g. a fixed parameter set in stepComplete, or fmi2GetRealStatus in error)."""
    if op["op"] not in value_access(facts) or argument_error(op, facts):
        return frozenset()
    return _ALL - legal_states(op, facts)


def is_bad_parameter(var: DescribedVariable, value: float) -> bool:
    """A non-finite value, or one outside the declared min/max, for a Real (Float64) parameter."""
    if var.causality != "parameter" or var.type not in ("Real", "Float64"):
        return False
    return not math.isfinite(value) or is_out_of_range(var, value)


def is_out_of_range(var: DescribedVariable, value: float) -> bool:
    """A finite value outside the declared min/max of ``var``."""
    if not math.isfinite(value):
        return False
    return (var.min is not None and value < var.min) or (var.max is not None and value > var.max)
