"""Start values and step failures at the FMI boundary, on both flavours (the Python FMUs of
``build/fmus`` and the standalone ones of ``build/standalone``), driven by raw FMI calls:

- a non-finite start value of a Real parameter or input is refused at fmi2ExitInitializationMode
  (fmi2Error) naming the variable and the value; so are start values for which the initial outputs
  overflow (the model's message, or the layer's naming the start value of largest magnitude);
- an arm started beyond an end stop is refused there, naming the joint and its limits;
- a Boolean other than 0 and 1 is refused;
- fmi2GetReal never answers fmi2Discard (FMI 2.0 sec. 2.1.3 allows it from fmi2GetReal in Model
  Exchange only): outputs it cannot compute for a non-finite input are the last ones, fmi2Warning;
- a doStep answered fmi2Discard leaves the instance in stepFailed (FMI 2.0 sec. 4.2.4): the next
  doStep and fmi2SetReal are refused, the outputs can be read, and fmi2SetFMUstate to an earlier
  state or fmi2Reset recovers it.
"""

from __future__ import annotations

import ctypes

import pytest
from fmpy.fmi2 import fmi2Boolean, fmi2ValueReference

from co_sim.export.standalone import build_standalone
from co_sim.simulation.fmu_instance import ExtractedFmu
from tests.fmu_fixtures import ROOT, build_all
from tests.fmus.test_fmi_layer import DISCARD, ERROR, OK, WARNING, Raw

FLAVOURS = ["python", pytest.param("standalone", marks=pytest.mark.slow)]


@pytest.fixture(scope="module", params=FLAVOURS)
def fmus(request):
    if request.param == "python":
        paths = build_all()
    else:
        paths = build_standalone(ROOT / "build" / "standalone", progress=lambda message: None)
    extracted = {name: ExtractedFmu(path) for name, path in paths.items()}
    yield extracted
    for fmu in extracted.values():
        fmu.cleanup()


def initialized(fmu: ExtractedFmu, reals: dict[str, float]) -> tuple[Raw, int]:
    """A new instance with ``reals`` set in initialization mode, and exitInitializationMode's status."""
    inst = Raw(fmu, logging=True)
    assert inst.call("fmi2SetupExperiment", 0, ctypes.c_double(0.0), ctypes.c_double(0.0), 0, ctypes.c_double(0)) == OK
    assert inst.call("fmi2EnterInitializationMode") == OK
    assert inst.set_real(list(reals), list(reals.values())) == OK
    return inst, inst.call("fmi2ExitInitializationMode")


@pytest.mark.parametrize(
    "model, name, value, words",
    [
        ("CoupledDmp", "g[1]", float("nan"), "input g[1] = nan is not finite"),
        ("CoupledDmpController_panda", "g[2]", -float("inf"), "input g[2] = -inf is not finite"),
        ("Disturbance", "p[1]", float("nan"), "input p[1] = nan is not finite"),
        ("CoupledDmp", "g[3]", 1e308, "1e+308"),  # the model's message, or the layer's naming the largest
    ],
)  # fmt: skip
def test_non_finite_and_overflowing_start_values_are_refused_naming_them(fmus, model, name, value, words):
    if name not in fmus[model].variables:
        pytest.skip(f"{model} has no {name}")
    inst, status = initialized(fmus[model], {name: value})
    try:
        assert status == ERROR
        assert any(words in m for m in inst.errors()), inst.errors()
        assert inst.step(0.0) == ERROR  # error state: nothing steps
    finally:
        inst.free()


def test_an_arm_started_beyond_its_end_stop_is_refused(fmus):
    fmu = fmus["Arm_panda"]
    q_min, q_max = (float(fmu.variables[f"{name}[3]"].start) for name in ("q_min", "q_max"))
    inst, status = initialized(fmu, {"q0[3]": 100.0})
    try:
        assert status == ERROR
        assert any(
            f"q0[3] = 100.0 is outside the joint's limits q_min[3] = {q_min!r}, q_max[3] = {q_max!r}" in m
            for m in inst.errors()
        ), inst.errors()
    finally:
        inst.free()


def test_a_boolean_other_than_0_and_1_is_refused(fmus):
    inst = Raw(fmus["Arm_panda"], logging=True)
    try:
        vr = (fmi2ValueReference * 1)(inst.vr["joint_limits"])
        status = inst.call("fmi2SetBoolean", vr, ctypes.c_size_t(1), (fmi2Boolean * 1)(7))
        assert status == ERROR
        assert "value 7 for value reference" in inst.errors()[-1]
    finally:
        inst.free()


def test_get_real_never_discards_and_a_discarded_step_is_step_failed(fmus):
    fmu = fmus["CoupledDmpController_panda"]
    outputs = fmu.output_names()
    inst, status = initialized(fmu, {})
    try:
        assert status == OK
        assert inst.step(0.0) == OK
        state = ctypes.c_void_p()
        assert inst.call("fmi2GetFMUstate", ctypes.byref(state)) == OK
        status, before = inst.get_real(outputs)
        assert status == OK
        assert inst.set_real(["qd[7]"], [float("nan")]) == OK
        status, after = inst.get_real(outputs)  # feedthrough: new outputs are due, and cannot be computed
        assert status == WARNING and after == before
        assert inst.step(0.001) == DISCARD
        assert inst.step(0.001) == ERROR
        assert inst.errors()[-1] == "fmi2DoStep: not allowed in state stepFailed"
    finally:
        inst.free()
    inst, _ = initialized(fmu, {})
    try:
        assert inst.step(0.0) == OK
        state = ctypes.c_void_p()
        assert inst.call("fmi2GetFMUstate", ctypes.byref(state)) == OK
        assert inst.set_real(["qd[7]"], [float("nan")]) == OK
        assert inst.step(0.001) == DISCARD
        assert inst.get_real(outputs)[0] in (OK, WARNING)  # readable in stepFailed
        assert inst.set_real(["qd[7]"], [0.0]) == ERROR  # not settable in stepFailed
        assert inst.call("fmi2SetFMUstate", state) == OK  # the recovery: an earlier state ...
        assert inst.step(0.001) == OK
        assert inst.call("fmi2Reset") == OK  # ... or a reset
    finally:
        inst.free()
