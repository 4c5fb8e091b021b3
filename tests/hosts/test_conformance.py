"""``dmp-cosim check-fmu``: each kind of finding fires on a small FMU broken on purpose, in its class, a
correct one passes, and the command line writes its table and JSON.

The FMUs are compiled here from one C source (a first-order system, x' = -k x + u, y = g x; steps
longer than 1 s are discarded, stepFailed); each ``BUG_*`` macro breaks it in one way. The tests skip
when there is no C compiler. tests/hosts/test_conformance_classes.py has the three classes.
"""

from __future__ import annotations

import ast
import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from co_sim import conformance
from co_sim.conformance import CheckOptions, Program, check_fmu, fuzz_segment, legal_states

ROOT = Path(__file__).resolve().parents[2]
GUID = "{8c4e810f-3df3-4a00-8276-176fa3c9f000}"
OTHER_GUID = "{8c4e810f-3df3-4a00-8276-176fa3c9f001}"
QUICK = CheckOptions(fuzz=12, timeout=20.0, cycles=8)

C_SOURCE = r"""
/* A tiny FMI 2.0 Co-Simulation FMU: x' = -k x + u, y = g x. Correct unless a BUG_* macro is defined. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated } fmi2StatusKind;
typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef struct {
    fmi2CallbackLogger logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

#define EXPORT __attribute__((visibility("default")))
#ifndef GUID
#define GUID "{8c4e810f-3df3-4a00-8276-176fa3c9f000}"
#endif
enum { INSTANTIATED = 1, INIT = 2, STEP_COMPLETE = 4, STEP_FAILED = 8, TERMINATED = 16, ERROR = 32, FATAL = 64 };
enum { VR_U, VR_Y, VR_K, VR_G, VR_N, VR_FLAG, VR_LABEL, NVR };
#define ANY (INSTANTIATED | INIT | STEP_COMPLETE | STEP_FAILED | TERMINATED | ERROR)
#define GET (INIT | STEP_COMPLETE | STEP_FAILED | TERMINATED | ERROR)

typedef struct {
    int state;
    double time, u, x, y, k, g;
    int n, flag, discarded;
    char label[64];
} Data;
typedef struct {
    unsigned magic;
    Data d;
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
    char name[64];
} Inst;
typedef struct {
    char header[16];
    Data d;
} Snapshot;

#ifdef BUG_GLOBAL
static long steps_taken; /* shared by every instance */
#endif
#ifdef BUG_ABORT_AT_EXIT
__attribute__((destructor)) static void at_exit(void) { abort(); }
#endif
#ifdef BUG_FATAL
static int fatal_seen; /* an fmi2Fatal was answered: the FMU aborts at exit once an instance is freed after it */
static void abort_at_exit(void) { abort(); }
#endif

static void say(Inst *c, fmi2Status status, const char *fmt, ...) {
    char buffer[512];
    va_list args;
    va_start(args, fmt);
    vsnprintf(buffer, sizeof buffer, fmt, args);
    va_end(args);
    if (c->logger) c->logger(c->env, c->name, status, status == fmi2Error ? "logError" : "logAll", buffer);
}

#ifdef BUG_ALL_OK
#define REFUSE(c, ...) return fmi2OK
#else
#define REFUSE(c, ...) do { say(c, fmi2Error, __VA_ARGS__); return fmi2Error; } while (0)
#endif
#define BEGIN(F, allowed)                                                          \
    Inst *c = (Inst *)comp;                                                        \
    if (!c || c->magic != 0xF312) return fmi2Error;                               \
    if (!(c->d.state & (allowed))) REFUSE(c, "%s: not allowed in state %d", F, c->d.state)

static void defaults(Data *d) {
    memset(d, 0, sizeof *d);
    d->state = INSTANTIATED;
    d->k = 1.0;
    d->g = 2.0;
    d->n = 3;
    d->flag = 1;
    strcpy(d->label, "x");
}

static void outputs(Data *d) {
    d->y = d->g * d->x;
#ifdef BUG_GLOBAL
    d->y += 1e-9 * (double)steps_taken;
#endif
}

EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

EXPORT fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                                     const fmi2CallbackFunctions *functions, fmi2Boolean visible, fmi2Boolean logging) {
    struct stat info;
#ifndef BUG_ALL_OK
    if (!functions || !functions->logger || !name || !guid) return NULL;
    if (type != fmi2CoSimulation || strcmp(guid, GUID) != 0) return NULL;
#ifndef BUG_LENIENT /* a missing resource location is found out later */
    if (!resources || strncmp(resources, "file://", 7) != 0) return NULL;
    const char *path = resources + 7;
    if (strncmp(path, "localhost/", 10) == 0) path += 9;
    if (stat(path, &info) != 0 || !S_ISDIR(info.st_mode)) return NULL;
#endif
#endif
    Inst *c = calloc(1, sizeof(Inst));
    c->magic = 0xF312;
    c->logger = functions ? functions->logger : NULL;
    c->env = functions ? functions->componentEnvironment : NULL;
    snprintf(c->name, sizeof c->name, "%s", name ? name : "?");
    defaults(&c->d);
    return c;
}

EXPORT void fmi2FreeInstance(fmi2Component comp) {
    Inst *c = (Inst *)comp;
    if (!c || c->magic != 0xF312) return;
    c->magic = 0;
    free(c);
#ifdef BUG_FATAL
    if (fatal_seen) atexit(abort_at_exit);
#endif
}

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean on, size_t n, const fmi2String categories[]) {
    BEGIN("fmi2SetDebugLogging", ANY);
    if (n > 0 && !categories) REFUSE(c, "fmi2SetDebugLogging: categories = NULL");
    for (size_t i = 0; i < n; i++)
        if (!categories[i] || (strcmp(categories[i], "logAll") != 0 && strcmp(categories[i], "logError") != 0))
            REFUSE(c, "fmi2SetDebugLogging: unknown category");
    return fmi2OK;
}

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean tol_defined, fmi2Real tol, fmi2Real start,
                                      fmi2Boolean stop_defined, fmi2Real stop) {
    BEGIN("fmi2SetupExperiment", INSTANTIATED);
    if (!isfinite(start)) REFUSE(c, "fmi2SetupExperiment: start time not finite");
    c->d.time = start;
    return fmi2OK;
}

EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    BEGIN("fmi2EnterInitializationMode", INSTANTIATED);
    c->d.state = INIT;
    return fmi2OK;
}

EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    BEGIN("fmi2ExitInitializationMode", INIT);
#ifdef BUG_FATAL
    if (!isfinite(c->d.g)) {
        fatal_seen = 1;
        say(c, fmi2Fatal, "fmi2ExitInitializationMode: g is not finite");
        return fmi2Fatal;
    }
#endif
#if defined(BUG_LENIENT) /* out of min/max, but finite: accepted */
    if (!isfinite(c->d.k) || !isfinite(c->d.g)) REFUSE(c, "fmi2ExitInitializationMode: bad parameter");
#elif !defined(BUG_ACCEPT_BAD)
    if (!isfinite(c->d.k) || c->d.k < 0 || c->d.k > 100 || !isfinite(c->d.g))
        REFUSE(c, "fmi2ExitInitializationMode: bad parameter");
#endif
    c->d.state = STEP_COMPLETE;
    outputs(&c->d);
    return fmi2OK;
}

EXPORT fmi2Status fmi2Terminate(fmi2Component comp) {
    BEGIN("fmi2Terminate", STEP_COMPLETE | STEP_FAILED);
    c->d.state = TERMINATED;
    return fmi2OK;
}

EXPORT fmi2Status fmi2Reset(fmi2Component comp) {
    BEGIN("fmi2Reset", ANY);
    defaults(&c->d);
    return fmi2OK;
}

static int known(Inst *c, const fmi2ValueReference vr[], size_t n, int lo, int hi) {
    for (size_t i = 0; i < n; i++) {
#ifdef BUG_SEGV_VR
        if (vr[i] >= NVR) *(volatile int *)0 = 1;
#endif
        if ((int)vr[i] < lo || (int)vr[i] > hi) return 0;
    }
    return 1;
}

#define ARRAYS(F)                                                                   \
    if (n > 0 && (!vr || !value)) REFUSE(c, "%s: NULL array", F);

EXPORT fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    BEGIN("fmi2GetReal", GET);
    ARRAYS("fmi2GetReal");
    if (!known(c, vr, n, VR_U, VR_G)) REFUSE(c, "fmi2GetReal: unknown value reference");
#ifdef BUG_DISCARD_GET
    if (c->d.discarded) return fmi2Discard; /* not a status fmi2GetReal may return in Co-Simulation */
#endif
    for (size_t i = 0; i < n; i++) {
        double all[] = {c->d.u, c->d.y, c->d.k, c->d.g};
        value[i] = all[vr[i]];
    }
    return fmi2OK;
}

EXPORT fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    BEGIN("fmi2SetReal", INSTANTIATED | INIT | STEP_COMPLETE);
    ARRAYS("fmi2SetReal");
    if (!known(c, vr, n, VR_U, VR_G)) REFUSE(c, "fmi2SetReal: unknown value reference");
    for (size_t i = 0; i < n; i++) {
#ifndef BUG_LENIENT /* sets of the output and of the fixed parameter in step mode are ignored */
        if (vr[i] == VR_Y) REFUSE(c, "fmi2SetReal: y is an output");
        if (vr[i] == VR_K && c->d.state == STEP_COMPLETE) REFUSE(c, "fmi2SetReal: k is fixed");
#endif
#ifndef BUG_ACCEPT_BAD
        if (vr[i] == VR_G && c->d.state == STEP_COMPLETE && !isfinite(value[i])) REFUSE(c, "fmi2SetReal: bad g");
#endif
    }
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_U) c->d.u = value[i];
        if (vr[i] == VR_K && c->d.state != STEP_COMPLETE) c->d.k = value[i];
        if (vr[i] == VR_G) c->d.g = value[i];
    }
    if (c->d.state == STEP_COMPLETE) outputs(&c->d);
    return fmi2OK;
}

EXPORT fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t n, fmi2Integer value[]) {
    BEGIN("fmi2GetInteger", GET);
    ARRAYS("fmi2GetInteger");
    if (!known(c, vr, n, VR_N, VR_N)) REFUSE(c, "fmi2GetInteger: unknown value reference");
    for (size_t i = 0; i < n; i++) value[i] = c->d.n;
    return fmi2OK;
}

EXPORT fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                                 const fmi2Integer value[]) {
    BEGIN("fmi2SetInteger", INSTANTIATED | INIT);
    ARRAYS("fmi2SetInteger");
    if (!known(c, vr, n, VR_N, VR_N)) REFUSE(c, "fmi2SetInteger: unknown value reference");
    for (size_t i = 0; i < n; i++) c->d.n = value[i];
    return fmi2OK;
}

EXPORT fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t n, fmi2Boolean value[]) {
    BEGIN("fmi2GetBoolean", GET);
    ARRAYS("fmi2GetBoolean");
    if (!known(c, vr, n, VR_FLAG, VR_FLAG)) REFUSE(c, "fmi2GetBoolean: unknown value reference");
    for (size_t i = 0; i < n; i++) value[i] = c->d.flag;
    return fmi2OK;
}

EXPORT fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                                 const fmi2Boolean value[]) {
    BEGIN("fmi2SetBoolean", INSTANTIATED | INIT);
    ARRAYS("fmi2SetBoolean");
    if (!known(c, vr, n, VR_FLAG, VR_FLAG)) REFUSE(c, "fmi2SetBoolean: unknown value reference");
    for (size_t i = 0; i < n; i++) c->d.flag = value[i] != 0;
    return fmi2OK;
}

EXPORT fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t n, fmi2String value[]) {
    BEGIN("fmi2GetString", GET);
    ARRAYS("fmi2GetString");
    if (!known(c, vr, n, VR_LABEL, VR_LABEL)) REFUSE(c, "fmi2GetString: unknown value reference");
    for (size_t i = 0; i < n; i++) value[i] = c->d.label;
    return fmi2OK;
}

EXPORT fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t n, const fmi2String value[]) {
    BEGIN("fmi2SetString", INSTANTIATED | INIT);
    ARRAYS("fmi2SetString");
    if (!known(c, vr, n, VR_LABEL, VR_LABEL)) REFUSE(c, "fmi2SetString: unknown value reference");
    for (size_t i = 0; i < n; i++) {
        if (!value[i]) REFUSE(c, "fmi2SetString: NULL string");
        snprintf(c->d.label, sizeof c->d.label, "%s", value[i]);
    }
    return fmi2OK;
}

EXPORT fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real t, fmi2Real h, fmi2Boolean no_prior) {
    BEGIN("fmi2DoStep", STEP_COMPLETE);
    if (!(h > 0) || !isfinite(h)) REFUSE(c, "fmi2DoStep: bad step size");
    if (!isfinite(t) || fabs(t - c->d.time) > 1e-9 * fmax(1.0, fabs(c->d.time)))
        REFUSE(c, "fmi2DoStep: currentCommunicationPoint is not the current time");
#ifdef BUG_HANG
    if (!isfinite(c->d.u))
        for (volatile int spin = 0;; spin++) {
        }
#endif
#ifdef BUG_FATAL
    if (!isfinite(c->d.u)) {
        fatal_seen = 1;
        say(c, fmi2Fatal, "fmi2DoStep: a non-finite input");
        return fmi2Fatal;
    }
#endif
    if (h > 1.0) { /* longer than the FMU can step: it stops at t (stepFailed, FMI 2.0 sec. 4.2.4) */
        say(c, fmi2Discard, "fmi2DoStep: a step longer than 1 s");
        c->d.discarded = 1;
#ifndef BUG_STEP_FAILED
        c->d.state = STEP_FAILED;
#endif
        return fmi2Discard;
    }
    double x = c->d.x;
    for (int i = 0; i < 10; i++) x += 0.1 * h * (-c->d.k * x + c->d.u);
#ifndef BUG_NAN
    if (!isfinite(x) || !isfinite(c->d.g * x)) REFUSE(c, "fmi2DoStep: the state would not be finite");
#endif
    c->d.x = x;
    c->d.time += h;
#ifdef BUG_GLOBAL
    steps_taken++;
#endif
    outputs(&c->d);
#ifdef BUG_NAN
    c->d.y = NAN;
#endif
    return fmi2OK;
}

EXPORT fmi2Status fmi2CancelStep(fmi2Component comp) {
    BEGIN("fmi2CancelStep", 0);
    return fmi2Error;
}

#ifdef BUG_LENIENT /* statuses can be read in every state */
#define STATUS_STATES ANY
#else
#define STATUS_STATES (STEP_COMPLETE | STEP_FAILED | TERMINATED)
#endif

static fmi2Status status_of(Inst *c, fmi2StatusKind kind, const void *value, int wanted) {
    if (!value) REFUSE(c, "status: NULL value");
    if (kind < fmi2DoStepStatus || kind > fmi2Terminated) REFUSE(c, "status: unknown kind");
    return kind == wanted ? fmi2OK : fmi2Discard;
}

EXPORT fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind kind, fmi2Status *value) {
    BEGIN("fmi2GetStatus", STATUS_STATES);
    return status_of(c, kind, value, -1);
}

EXPORT fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind kind, fmi2Real *value) {
    BEGIN("fmi2GetRealStatus", STATUS_STATES);
    fmi2Status s = status_of(c, kind, value, fmi2LastSuccessfulTime);
    if (s == fmi2OK) *value = c->d.time;
    return s;
}

EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind kind, fmi2Integer *value) {
    BEGIN("fmi2GetIntegerStatus", STATUS_STATES);
    return status_of(c, kind, value, -1);
}

EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind kind, fmi2Boolean *value) {
    BEGIN("fmi2GetBooleanStatus", STATUS_STATES);
    fmi2Status s = status_of(c, kind, value, fmi2Terminated);
    if (s == fmi2OK) *value = 0;
    return s;
}

EXPORT fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind kind, fmi2String *value) {
    BEGIN("fmi2GetStringStatus", STATUS_STATES);
    return status_of(c, kind, value, -1);
}

EXPORT fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *state) {
    BEGIN("fmi2GetFMUstate", ANY);
    if (!state) REFUSE(c, "fmi2GetFMUstate: NULL pointer");
    Snapshot *s = *state ? (Snapshot *)*state : calloc(1, sizeof(Snapshot));
    strcpy(s->header, "conf-state-v1");
    s->d = c->d;
#ifdef BUG_STATE
    s->d.x = 0.0; /* forgets the integrator state */
#endif
    *state = s;
    return fmi2OK;
}

EXPORT fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate state) {
    BEGIN("fmi2SetFMUstate", ANY);
#ifdef BUG_TRUST_STATE /* no check of the state's header; a state word that is not one of the states crashes */
    if (!state) REFUSE(c, "fmi2SetFMUstate: bad state");
    int s = ((Snapshot *)state)->d.state;
    if (s == 0 || (s & ~ANY)) *(volatile int *)0 = 1;
#else
    if (!state || strcmp(((Snapshot *)state)->header, "conf-state-v1") != 0) REFUSE(c, "fmi2SetFMUstate: bad state");
#endif
    c->d = ((Snapshot *)state)->d;
    return fmi2OK;
}

EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *state) {
    BEGIN("fmi2FreeFMUstate", ANY);
    if (!state) REFUSE(c, "fmi2FreeFMUstate: NULL pointer");
    free(*state);
    *state = NULL;
    return fmi2OK;
}

EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate state, size_t *size) {
    BEGIN("fmi2SerializedFMUstateSize", ANY);
    if (!state || !size) REFUSE(c, "fmi2SerializedFMUstateSize: NULL pointer");
    *size = sizeof(Snapshot) + sizeof(GUID);
    return fmi2OK;
}

EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    BEGIN("fmi2SerializeFMUstate", ANY);
    if (!state || !bytes || size < sizeof(Snapshot) + sizeof(GUID)) REFUSE(c, "fmi2SerializeFMUstate: bad buffer");
    memcpy(bytes, GUID, sizeof(GUID));
    memcpy(bytes + sizeof(GUID), state, sizeof(Snapshot));
    return fmi2OK;
}

EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte bytes[], size_t size,
                                          fmi2FMUstate *state) {
    BEGIN("fmi2DeSerializeFMUstate", ANY);
    if (!bytes || !state || size != sizeof(Snapshot) + sizeof(GUID)) REFUSE(c, "fmi2DeSerializeFMUstate: bad size");
#ifndef BUG_TRUST_STATE /* any bytes of the right size are taken */
    if (memcmp(bytes, GUID, sizeof(GUID)) != 0) REFUSE(c, "fmi2DeSerializeFMUstate: not a state of this FMU");
    char header[16];
    memcpy(header, bytes + sizeof(GUID), sizeof header);
    if (strncmp(header, "conf-state-v1", sizeof header) != 0) REFUSE(c, "fmi2DeSerializeFMUstate: bad header");
#endif
    Snapshot *s = *state ? (Snapshot *)*state : calloc(1, sizeof(Snapshot));
    memcpy(s, bytes + sizeof(GUID), sizeof(Snapshot));
    *state = s;
    return fmi2OK;
}

EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference u[], size_t nu,
                                               const fmi2ValueReference z[], size_t nz, const fmi2Real dz[],
                                               fmi2Real du[]) {
    BEGIN("fmi2GetDirectionalDerivative", ANY);
    REFUSE(c, "fmi2GetDirectionalDerivative: not provided");
}

EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                                              const fmi2Integer order[], const fmi2Real value[]) {
    BEGIN("fmi2SetRealInputDerivatives", INSTANTIATED | INIT | STEP_COMPLETE);
    REFUSE(c, "fmi2SetRealInputDerivatives: cannot interpolate inputs");
}

EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                                               const fmi2Integer order[], fmi2Real value[]) {
    BEGIN("fmi2GetRealOutputDerivatives", ANY);
    REFUSE(c, "fmi2GetRealOutputDerivatives: maxOutputDerivativeOrder = 0");
}
"""

MODEL_DESCRIPTION = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="conf" guid="{guid}"
    variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="conf" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUstate="true" canSerializeFMUstate="true"/>
  <LogCategories>
    <Category name="logAll"/>
    <Category name="logError"/>
  </LogCategories>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.01"/>
  <ModelVariables>
    <ScalarVariable name="u" valueReference="0" causality="input" variability="continuous">
      <Real start="0"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="1" causality="output" variability="continuous" initial="calculated">
      <Real/></ScalarVariable>
    <ScalarVariable name="k" valueReference="2" causality="parameter" variability="fixed" initial="exact">
      <Real start="1" min="0" max="100"/></ScalarVariable>
    <ScalarVariable name="g" valueReference="3" causality="parameter" variability="tunable" initial="exact">
      <Real start="2"/></ScalarVariable>
    <ScalarVariable name="n" valueReference="4" causality="parameter" variability="fixed" initial="exact">
      <Integer start="3"/></ScalarVariable>
    <ScalarVariable name="flag" valueReference="5" causality="parameter" variability="fixed" initial="exact">
      <Boolean start="true"/></ScalarVariable>
    <ScalarVariable name="label" valueReference="6" causality="parameter" variability="fixed" initial="exact">
      <String start="x"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="2"/></Outputs>
    <InitialUnknowns><Unknown index="2"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


def compile_fmu(folder: Path, name: str, source: str, flags: list[str], files: dict[str, str], binary: str) -> Path:
    """Compile ``source`` with ``flags`` into ``folder/name.fmu``: the shared library at ``binary``, and
    ``files`` (archive name: text)."""
    compiler = shutil.which("gcc") or shutil.which("cc")
    if compiler is None:
        pytest.skip("no C compiler")
    c_file, library = folder / f"{name}.c", folder / f"{name}.so"
    c_file.write_text(source)
    subprocess.run([compiler, "-shared", "-fPIC", "-O1", *flags, "-o", str(library), str(c_file), "-lm"], check=True)
    fmu = folder / f"{name}.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        for entry, text in files.items():
            z.writestr(entry, text)
        z.write(library, binary)
    return fmu


def build_fmu(folder: Path, name: str, defines: tuple[str, ...] = (), guid: str = GUID) -> Path:
    """Compile the C FMU with ``defines`` into ``folder/name.fmu`` (model identifier ``conf``)."""
    files = {
        "modelDescription.xml": MODEL_DESCRIPTION.replace("{guid}", guid),
        "resources/readme.txt": "resources of the conformance test FMU",
    }
    flags = [f"-D{d}" for d in defines] + [f'-DGUID="{guid}"']
    return compile_fmu(folder, name, C_SOURCE, flags, files, "binaries/linux64/conf.so")


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("conformance_fmus")
    built = {"good": build_fmu(folder, "good"), "other": build_fmu(folder, "other", guid=OTHER_GUID)}
    for bug in ("NAN", "SEGV_VR", "ALL_OK", "HANG", "ABORT_AT_EXIT", "ACCEPT_BAD", "STATE", "GLOBAL"):
        built[bug] = build_fmu(folder, bug.lower(), (f"BUG_{bug}",))
    return built


def failing(report: conformance.FmuReport, kind: str, cls: str | None = None) -> list[str]:
    """The cases with a finding of ``kind`` (of class ``cls`` when given)."""
    return [
        c.description for c in report.cases if any(f["kind"] == kind and cls in (None, f["class"]) for f in c.findings)
    ]


def test_case_runner_imports_only_the_standard_library():
    tree = ast.parse((ROOT / "co_sim" / "conformance" / "case.py").read_text())
    names = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    names |= {n.module.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    assert names and names <= set(sys.stdlib_module_names), names - set(sys.stdlib_module_names)


def test_legality_follows_the_state_machine(fmus, tmp_path):
    facts = conformance.unpack(fmus["good"], tmp_path)
    legal = lambda **op: legal_states(op, facts)  # noqa: E731
    assert legal(op="doStep", h=0.01) == {"stepComplete"}
    assert (
        legal(op="doStep", h=0.0)
        == legal(op="doStep", h=float("nan"))
        == legal(op="doStep", h=0.01, t_offset=1)
        == set()
    )
    assert legal(op="setReal", vrs=[1], values=[0.0]) == set()  # an output
    assert legal(op="setReal", vrs=[2], values=[0.0]) == {"instantiated", "initializationMode"}  # fixed parameter
    assert legal(op="setReal", vrs=[3], values=[0.0]) == {"instantiated", "initializationMode", "stepComplete"}
    assert legal(op="setReal", vrs=[4], values=[0.0]) == set()  # an Integer's value reference
    assert legal(op="getReal", vrs=[0], null_values=True) == set()
    assert "instantiated" not in legal(op="getReal", vrs=[0])
    assert legal(op="setDebugLogging", on=1, categories=["noSuchCategory"]) == set()
    assert legal(op="cancelStep") == set()


def test_replay_keeps_a_set_of_states(fmus, tmp_path):
    """After an fmi2Error the FMU may still be where it was: a doStep that then answers fmi2OK is legal;
    after fmi2Fatal nothing is."""
    facts = conformance.unpack(fmus["good"], tmp_path)
    p = Program(facts).start().call("doStep", h=-1.0).call("doStep", h=0.01).call("setupExperiment")
    segment = conformance.Segment("calls", "replay", p.ops)
    statuses = [None, 0, 0, 0, 3, 0, 0]
    records = [{"seg": 0, "i": i, "op": op["op"], "status": s} for i, (op, s) in enumerate(zip(p.ops, statuses))]
    records[0]["ptr"] = True
    result = conformance.judge_segment(facts, segment, records, True)
    assert [f["detail"].split(" ")[0] for f in result.findings] == ["fmi2SetupExperiment"]
    assert result.classification == "illegal OK"


def test_a_correct_fmu_passes_every_family(fmus):
    report = check_fmu(fmus["good"], QUICK, other=fmus["other"], progress=False)
    assert report.passed, conformance.format_failures([report])
    families = {c.family for c in report.cases}
    assert families >= {
        "calls",
        "instantiate",
        "bad values",
        "state",
        "reset",
        "two instances",
        "memory",
        "fuzz",
        "exit",
        "step failed",
    }
    assert any("different FMU" in c.description for c in report.cases)
    assert report.steps_again == "yes"
    assert report.memory_kb_per_cycle is not None and report.memory_kb_per_cycle < 50
    table = conformance.format_table([report])
    assert "conf" in table and "PASS" in table


@pytest.mark.parametrize(
    ("bug", "kind", "cls", "expected"),
    [
        ("NAN", "silent NaN", "violation", "input u = nan, then finite again"),
        ("SEGV_VR", "crash", "robustness", "fmi2GetReal of value reference 0xFFFFFFFF"),
        ("ALL_OK", "illegal OK", "violation", "fmi2Instantiate with a wrong GUID: NULL expected (violation)"),
        ("ABORT_AT_EXIT", "abnormal exit", "violation", "clean process exit after terminate and freeInstance"),
        ("ACCEPT_BAD", "bad value accepted", "liberty", "parameter k = above max 100.0 before initialization"),
        ("ACCEPT_BAD", "bad value accepted", "robustness", "parameter k = NaN before initialization"),
        ("STATE", "mismatch", "violation", "getFMUstate, step, setFMUstate, step again: bit-identical"),
        (
            "GLOBAL",
            "mismatch",
            "violation",
            "two instances (different parameters) stepped interleaved: each equals its solo run",
        ),
    ],
)
def test_each_kind_fires_in_its_class(fmus, bug, kind, cls, expected):
    """The verdict is FAIL only on a violation."""
    report = check_fmu(fmus[bug], QUICK, progress=False)
    assert expected in failing(report, kind, cls)
    assert report.passed == (report.count_class("violation") == 0)
    assert report.count_class(cls) > 0 and (cls != "violation" or not report.passed)


def test_an_fmu_that_answers_ok_to_everything_is_caught_in_every_state(fmus):
    report = check_fmu(fmus["ALL_OK"], CheckOptions(fuzz=5, cycles=4), progress=False)
    illegal = failing(report, "illegal OK")
    for state in ("instantiated", "initializationMode", "stepComplete", "terminated"):
        assert f"fmi2DoStep in {state} (illegal)" in illegal or state == "stepComplete"
        assert f"fmi2EnterInitializationMode in {state} (illegal)" in illegal or state == "instantiated"
    assert "fmi2DoStep with h = NaN" in failing(report, "illegal OK", "robustness")
    assert "fmi2DoStep in instantiated (illegal)" in failing(report, "illegal OK", "violation")
    assert any(c.family == "fuzz" for c in report.cases if c.classification == "illegal OK")


def test_a_hang_is_killed_and_the_other_cases_still_run(fmus):
    report = check_fmu(fmus["HANG"], CheckOptions(fuzz=0, timeout=2.0, cycles=4), progress=False)
    assert set(failing(report, "hang", "robustness")) == {
        f"input u = {v}, then finite again" for v in ("nan", "inf", "-inf")
    }
    assert "input u = 1e+308, then finite again" in [c.description for c in report.cases]
    assert report.count("crash") == 0


def test_fuzz_cases_are_reproducible(fmus, tmp_path):
    facts = conformance.unpack(fmus["good"], tmp_path)
    first, again, other = fuzz_segment(facts, 7, 3), fuzz_segment(facts, 7, 3), fuzz_segment(facts, 7, 4)
    assert json.dumps(first.ops) == json.dumps(again.ops) != json.dumps(other.ops)
    assert (first.seed, first.index) == (7, 3) and len(first.ops) >= 40


def test_hosts_run_the_fmu(fmus):
    pytest.importorskip("ecospy")
    pytest.importorskip("libcosimpy")
    options = CheckOptions(hosts=True, host_runs=2, cycles=4)
    report = check_fmu(fmus["good"], options, progress=False)
    assert report.host_runs("Ecos") == (2, 0) and report.host_runs("libcosim") == (2, 0)
    assert "libcosim runs" in conformance.format_table([report], hosts=True)


def test_check_fmu_command_writes_the_table_and_the_json(tmp_path):
    """On a built FMU of the project (whether it passes is for the FMU layer's tests to say)."""
    from tests.fmu_fixtures import FMU_DIR, build_all

    build_all()
    fmu = tmp_path / "Disturbance.fmu"
    shutil.copyfile(FMU_DIR / "Disturbance.fmu", fmu)
    out = tmp_path / "check.json"
    command = [str(Path(sys.executable).with_name("dmp-cosim")), "check-fmu", str(fmu), "--fuzz", "4"]
    done = subprocess.run([*command, "--seed", "5", "--json", str(out)], capture_output=True, text=True, timeout=600)
    assert done.returncode in (0, 1), done.stderr[-2000:]
    header = done.stdout.splitlines()[0].split()
    assert header[:5] == ["FMU", "cases", "violations", "robustness", "liberties"] and header[-1] == "verdict"
    row = next(line for line in done.stdout.splitlines() if line.startswith("Disturbance"))
    assert row.split()[-1] == ("PASS" if done.returncode == 0 else "FAIL")
    assert "check-fmu Disturbance" in done.stderr  # progress
    report = json.loads(out.read_text())
    (entry,) = report["fmus"]
    assert entry["summary"]["cases"] == len(entry["cases"]) > 100
    fuzz = [c for c in entry["cases"] if c["family"] == "fuzz"]
    assert [(c["seed"], c["index"]) for c in fuzz] == [(5, k) for k in range(4)]
    for case in entry["cases"]:
        assert {"family", "description", "outcome", "classification", "findings", "last_calls", "log"} <= case.keys()
        assert case["classification"] in ("ok", *conformance.KINDS) and case["outcome"] in conformance.OUTCOMES
        assert all(f["class"] in conformance.CLASSES and f["kind"] in conformance.KINDS for f in case["findings"])


#: seeded random call sequences per FMU in the suite's acceptance run (300 by hand)
FUZZ_CASES = 100


@pytest.mark.slow
def test_the_projects_default_fmus_pass_check_fmu_with_fuzz_cases_and_20_runs_in_each_host(tmp_path):
    """The acceptance run through the CLI on copies of build/fmus: every FMU, every case family,
    FUZZ_CASES seeded random call sequences each, 20 runs in Ecos and 20 in libcosim: no violation,
    robustness finding or liberty, no case not run, and none of any kind. (The full acceptance run,
    ``dmp-cosim check-fmu build/fmus/*.fmu --fuzz 300 --hosts`` on every built robot, takes about an
    hour on 2 cores and is run by hand; here 100 cases per FMU keep the suite under 45 minutes.)"""
    from co_sim.export.targets import targets
    from tests.fmu_fixtures import FMU_DIR, build_all

    build_all()
    names = [t.model_name for t in targets()]
    for name in names:
        shutil.copyfile(FMU_DIR / f"{name}.fmu", tmp_path / f"{name}.fmu")
    out = tmp_path / "check.json"
    command = [str(Path(sys.executable).with_name("dmp-cosim")), "check-fmu", "--fuzz", str(FUZZ_CASES), "--hosts"]
    command += [str(tmp_path / f"{name}.fmu") for name in names] + ["--json", str(out)]
    done = subprocess.run(command, capture_output=True, text=True, timeout=2400)
    print(done.stdout)  # the table, in pytest's report when it fails
    assert done.returncode == 0, done.stdout[-4000:]
    report = json.loads(out.read_text())
    assert report["passed"] and [entry["model_identifier"] for entry in report["fmus"]] == names
    for entry in report["fmus"]:
        summary = entry["summary"]
        assert all(summary[c] == 0 for c in (*conformance.CLASSES, "not run", *conformance.KINDS)), summary
        assert sum(c["family"] == "fuzz" for c in entry["cases"]) == FUZZ_CASES
        assert summary["hosts"] == {
            "Ecos": {"runs": 20, "abnormal_exits": 0},
            "libcosim": {"runs": 20, "abnormal_exits": 0},
        }
        no_inputs = entry["model_identifier"] == "GoalStep"  # no input to set to a bad value
        assert summary["steps_again"] == ("n/a" if no_inputs else "yes")
