"""``dmp-cosim check-fmu`` on FMI 3.0: small FMI 3.0 C FMUs broken on purpose each fail in their class,
a correct one passes, and the project's FMI 3.0 FMUs (both flavours) pass.

The C FMU is x' = -k x + u, y = g x, with an array output v = (y, -y): one Float64 input, output, array
and fixed parameter (k, min 0), the independent variable time. Each ``BUG_*`` macro breaks it in one way:

* ``BUG_STATE`` (a violation): no state machine, every call answered fmi3OK in every state (FMI 3.0:
  'the FMU must return fmi3Error'), fmi3EnterEventMode included;
* ``BUG_STEP_SIZE`` (robustness): a step of NaN, inf or <= 0 accepted;
* ``BUG_TOKEN`` (a liberty): any instantiationToken accepted (FMI 3.0: the FMU 'can' check it);
* ``BUG_STOP`` (a violation): steps past the stopTime accepted (FMI 3.0: 'has to return fmi3Error');
* ``BUG_EVENT`` (a violation): fmi3DoStep sets eventHandlingNeeded, which eventModeUsed = false forbids.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from co_sim import conformance
from co_sim.conformance import CheckOptions, check_fmu, legal_states
from tests.hosts.test_conformance import compile_fmu

TOKEN = "{3c4e810f-3df3-4a00-8276-176fa3c9f003}"
QUICK = CheckOptions(fuzz=12, timeout=20.0, cycles=8)

C_SOURCE = r"""
/* A tiny FMI 3.0 Co-Simulation FMU: x' = -k x + u, y = g x, v = (y, -y). Correct unless a BUG_* macro is set. */
#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <ctype.h>

typedef void *fmi3Instance;
typedef void *fmi3InstanceEnvironment;
typedef void *fmi3FMUState;
typedef uint32_t fmi3ValueReference;
typedef double fmi3Float64;
typedef bool fmi3Boolean;
typedef const char *fmi3String;
typedef uint8_t fmi3Byte;
typedef enum { fmi3OK, fmi3Warning, fmi3Discard, fmi3Error, fmi3Fatal } fmi3Status;
typedef void (*fmi3LogMessageCallback)(fmi3InstanceEnvironment, fmi3Status, fmi3String, fmi3String);

#define EXPORT __attribute__((visibility("default")))
#define TOKEN "{3c4e810f-3df3-4a00-8276-176fa3c9f003}"
enum { INSTANTIATED = 1, INIT = 2, STEP = 4, TERMINATED = 8 };
enum { VR_TIME, VR_U, VR_Y, VR_K, VR_V };
#define ANY (INSTANTIATED | INIT | STEP | TERMINATED)

typedef struct {
    unsigned magic;
    int state;
    double time, u, x, k, g, stop;
    int stop_defined;
    fmi3LogMessageCallback log;
    fmi3InstanceEnvironment env;
} Inst;

static fmi3Status refuse(Inst *c, const char *why) {
    if (c->log) c->log(c->env, fmi3Error, "logStatusError", why);
#ifdef BUG_STATE
    return fmi3OK;
#else
    return fmi3Error;
#endif
}
#ifdef BUG_STATE
#define CHECK_STATE(c, allowed) (void)0
#else
#define CHECK_STATE(c, allowed) \
    if (!((c)->state & (allowed))) return refuse(c, "not allowed in this state")
#endif
#define BEGIN(allowed)                                        \
    Inst *c = (Inst *)instance;                               \
    if (!c || c->magic != 0xF3F3) return fmi3Error;           \
    CHECK_STATE(c, allowed)

static void defaults(Inst *c) {
    c->state = INSTANTIATED;
    c->time = c->u = c->x = 0.0;
    c->k = 1.0;
    c->g = 2.0;
    c->stop_defined = 0;
}

EXPORT const char *fmi3GetVersion(void) { return "3.0"; }

EXPORT fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String resources,
        fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
        const fmi3ValueReference required[], size_t nRequired, fmi3InstanceEnvironment env,
        fmi3LogMessageCallback log, void *intermediateUpdate) {
    (void)resources; (void)visible; (void)loggingOn; (void)earlyReturnAllowed; (void)required;
    (void)intermediateUpdate;
    int blank = 1;
    for (const char *p = name; p && *p; p++) if (!isspace((unsigned char)*p)) blank = 0;
    if (blank || !token || eventModeUsed || nRequired) return NULL;
#ifndef BUG_TOKEN
    if (strcmp(token, TOKEN) != 0) return NULL;
#endif
    Inst *c = calloc(1, sizeof *c);
    if (!c) return NULL;
    c->magic = 0xF3F3;
    c->log = log;
    c->env = env;
    defaults(c);
    return c;
}

EXPORT void fmi3FreeInstance(fmi3Instance instance) {
    Inst *c = (Inst *)instance;
    if (!c || c->magic != 0xF3F3) return;
    c->magic = 0;
    free(c);
}

EXPORT fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean on, size_t n, const fmi3String cats[]) {
    BEGIN(ANY);
    (void)on;
    if (n && !cats) return refuse(c, "NULL categories");
    for (size_t i = 0; i < n; i++)
        if (!cats[i] || strcmp(cats[i], "logStatusError") != 0) return refuse(c, "unknown category");
    return fmi3OK;
}

EXPORT fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean tolDefined, fmi3Float64 tol,
                                              fmi3Float64 start, fmi3Boolean stopDefined, fmi3Float64 stop) {
    BEGIN(INSTANTIATED);
    (void)tolDefined; (void)tol;
    if (!isfinite(start)) return refuse(c, "startTime is not finite");
    c->time = start;
    c->stop_defined = stopDefined;
    c->stop = stop;
    c->state = INIT;
    return fmi3OK;
}

EXPORT fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    BEGIN(INIT);
    if (!(isfinite(c->k) && c->k >= 0.0)) return refuse(c, "k must be finite and >= 0");
    c->state = STEP;
    return fmi3OK;
}

EXPORT fmi3Status fmi3Terminate(fmi3Instance instance) {
    BEGIN(STEP);
    c->state = TERMINATED;
    return fmi3OK;
}

EXPORT fmi3Status fmi3Reset(fmi3Instance instance) {
    BEGIN(ANY);
    defaults(c);
    return fmi3OK;
}

static size_t elements(fmi3ValueReference vr) { return vr == VR_V ? 2 : vr <= VR_K ? 1 : 0; }

EXPORT fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                 fmi3Float64 values[], size_t nValues) {
    BEGIN(INIT | STEP | TERMINATED);
    if (nvr && (!vr || !values)) return refuse(c, "NULL arrays");
    size_t k = 0;
    for (size_t i = 0; i < nvr; i++) {
        size_t n = elements(vr[i]);
        if (!n) return refuse(c, "unknown value reference");
        if (k + n > nValues) return refuse(c, "nValues too small");
        double y = c->g * c->x;
        switch (vr[i]) {
        case VR_TIME: values[k] = c->time; break;
        case VR_U: values[k] = c->u; break;
        case VR_Y: values[k] = y; break;
        case VR_K: values[k] = c->k; break;
        case VR_V: values[k] = y; values[k + 1] = -y; break;
        }
        k += n;
    }
    return k == nValues ? fmi3OK : refuse(c, "nValues differs from the elements");
}

EXPORT fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                 const fmi3Float64 values[], size_t nValues) {
    BEGIN(INSTANTIATED | INIT | STEP);
    if (nvr && (!vr || !values)) return refuse(c, "NULL arrays");
    if (nvr != nValues) return refuse(c, "nValues differs from the elements");
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] == VR_U) continue;
        if (vr[i] == VR_K && (c->state & (INSTANTIATED | INIT))) continue;
        return refuse(c, "not settable (here)");
    }
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] == VR_U) c->u = values[i];
        else c->k = values[i];
    }
    return fmi3OK;
}

EXPORT fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noPrior,
                             fmi3Boolean *event, fmi3Boolean *terminate, fmi3Boolean *early, fmi3Float64 *last) {
    BEGIN(STEP);
    (void)noPrior;
    if (!event || !terminate || !early || !last) return refuse(c, "NULL output arguments");
#ifndef BUG_STEP_SIZE
    if (!(isfinite(h) && h > 0.0)) return refuse(c, "communicationStepSize must be finite and > 0");
#endif
    if (!(fabs(t - c->time) <= 1e-9 * (1.0 + fabs(c->time)))) return refuse(c, "not the current time");
#ifndef BUG_STOP
    if (c->stop_defined && t + h > c->stop * (1.0 + 1e-12)) return refuse(c, "past stopTime");
#endif
    if (!isfinite(c->u)) { *last = c->time; return fmi3Discard; }
    if (h > 1.0) { *last = c->time; return fmi3Discard; }
    if (isfinite(h) && h > 0.0) c->x += h * (-c->k * c->x + c->u);
    c->time = t + h;
#ifdef BUG_EVENT
    *event = true;
#else
    *event = false;
#endif
    *terminate = false;
    *early = false;
    *last = c->time;
    return fmi3OK;
}

EXPORT fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    BEGIN(0);
    return fmi3OK;
}

EXPORT fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    BEGIN(0);
    return fmi3OK;
}
"""

MODEL_DESCRIPTION = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="conf3" instantiationToken="{token}">
  <CoSimulation modelIdentifier="conf3" canHandleVariableCommunicationStepSize="true"/>
  <LogCategories><Category name="logStatusError"/></LogCategories>
  <DefaultExperiment stepSize="0.01"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float64 name="u" valueReference="1" causality="input" variability="continuous" start="0"/>
    <Float64 name="y" valueReference="2" causality="output" variability="continuous" initial="calculated"/>
    <Float64 name="k" valueReference="3" causality="parameter" variability="fixed" start="1" min="0"/>
    <Float64 name="v" valueReference="4" causality="output" variability="continuous" initial="calculated">
      <Dimension start="2"/>
    </Float64>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="2"/>
    <Output valueReference="4"/>
    <InitialUnknown valueReference="2"/>
    <InitialUnknown valueReference="4"/>
  </ModelStructure>
</fmiModelDescription>
"""


def build_fmu3(folder: Path, name: str, defines: tuple[str, ...] = ()) -> Path:
    """Compile the C FMU with ``defines`` into ``folder/name.fmu`` (model identifier ``conf3``)."""
    files = {"modelDescription.xml": MODEL_DESCRIPTION.replace("{token}", TOKEN)}
    return compile_fmu(folder, name, C_SOURCE, [f"-D{d}" for d in defines], files, "binaries/x86_64-linux/conf3.so")


@pytest.fixture(scope="module")
def fmus3(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("conformance_fmi3")
    bugs = {"good": (), "state": ("BUG_STATE",), "step_size": ("BUG_STEP_SIZE",), "token": ("BUG_TOKEN",)}
    bugs |= {"stop": ("BUG_STOP",), "event": ("BUG_EVENT",)}
    return {name: build_fmu3(folder, name, defines) for name, defines in bugs.items()}


@pytest.fixture(scope="module")
def reports3(fmus3) -> dict[str, conformance.FmuReport]:
    return {name: check_fmu(fmu, QUICK, progress=False) for name, fmu in fmus3.items()}


def findings(report: conformance.FmuReport, cls: str) -> list[str]:
    return [f"{c.description}: {f['detail']}" for c in report.cases for f in c.findings if f["class"] == cls]


def test_the_fmi3_state_table_and_arrays(fmus3, tmp_path):
    facts = conformance.unpack(fmus3["good"], tmp_path)
    assert facts.standard == 3 and facts.real == "Float64" and facts.of_type("Float64")[4].size == 2
    legal = lambda **op: legal_states(op, facts)  # noqa: E731
    assert legal(op="doStep", h=0.01) == {"stepComplete"}
    assert legal(op="enterEventMode") == legal(op="enterConfigurationMode") == set()  # no Event Mode, no structure
    assert legal(op="setFloat64", vrs=[0], values=[0.0], n_values=1) == set()  # the independent variable
    assert legal(op="getFloat64", vrs=[4], n_values=2) >= {"initializationMode", "stepComplete", "terminated"}
    assert legal(op="getFloat64", vrs=[4], n_values=1) == set()  # nValues must count the array's elements
    assert facts.elements("Float64", [2, 4]) == [facts.of_type("Float64")[2]] + [facts.of_type("Float64")[4]] * 2


def test_a_correct_fmi3_fmu_passes_with_no_violation_or_robustness_finding(reports3):
    report = reports3["good"]
    assert report.passed, findings(report, "violation")
    assert findings(report, "robustness") == []
    assert not any(c.not_run for c in report.cases), [c.description for c in report.cases if c.not_run]
    assert report.steps_again == "yes"
    assert any("stopTime" in c.description for c in report.cases)
    assert any("fmi3EnterEventMode" in c.description for c in report.cases)


def test_no_state_machine_is_a_violation_citing_fmi3s_refusal_rule(reports3):
    report = reports3["state"]
    assert not report.passed
    violations = [f for c in report.cases for f in c.findings if f["class"] == "violation"]
    assert any("must return fmi3Error" in f["rule"] for f in violations)
    details = " ".join(f["detail"] for f in violations)
    assert "fmi3DoStep" in details and "fmi3EnterEventMode" in details and "fmi3SetFloat64" in details


def test_bad_step_sizes_accepted_are_robustness_findings_only(reports3):
    report = reports3["step_size"]
    assert report.passed and findings(report, "violation") == []
    assert any("communicationStepSize = nan" in f for f in findings(report, "robustness"))
    assert not check_fmu(report.path, CheckOptions(**{**QUICK.__dict__, "strict": True}), progress=False).passed


def test_a_wrong_instantiation_token_accepted_is_a_liberty(reports3):
    report = reports3["token"]
    assert report.passed and findings(report, "violation") == findings(report, "robustness") == []
    assert any("wrong instantiationToken" in f for f in findings(report, "liberty"))


def test_a_step_past_stop_time_accepted_is_a_violation(reports3):
    report = reports3["stop"]
    assert not report.passed
    assert any("past stopTime" in f for f in findings(report, "violation"))


def test_an_event_signalled_without_event_mode_is_a_violation(reports3):
    report = reports3["event"]
    assert not report.passed
    assert any("eventHandlingNeeded" in f for f in findings(report, "violation"))
