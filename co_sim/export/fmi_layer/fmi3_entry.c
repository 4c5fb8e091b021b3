/* The FMI 3.0 Co-Simulation entry points of dmp-cosim's FMI layer (layer.h): every fmi3* function, its
 * state table (FMI 3.0 sec. 4.2, Co-Simulation without Event Mode, clocks or structural parameters) and
 * its arguments turned into the layer's calls (layer.c), which hold the checks, the values and the FMU
 * states shared with FMI 2.0 (fmi2_entry.c).
 *
 * FMI 3.0's own, here:
 * - arrays: an array variable has the value reference of its first element, and the layer's table says
 *   how many elements follow (VarInfo.count); every get and set expands the references into the
 *   elements' and checks nValues against them;
 * - the independent variable time, the value reference after the last (config.n_vars), gettable, never
 *   settable;
 * - fmi3Boolean is C's bool: copied through int (the layer's Booleans);
 * - the logger takes the message as it is (not a format string), the instance is the layer's memory;
 * - fmi3EnterInitializationMode carries the experiment (FMI 2.0's fmi2SetupExperiment);
 * - a step refused before it changed anything (a non-finite input, outputs that cannot be computed for
 *   the inputs) answers fmi3Discard and stays in Step Mode, as FMI 3.0 sec. 2.2.4 says ("the FMU is in
 *   the same state as before the call"): the importer may retry. A step that failed after the model
 *   moved answers fmi3Error (FMI 3.0 has no stepFailed state): the instance is then Terminated, and can
 *   be read, restored (fmi3SetFMUState) or reset;
 * - an error moves the instance to Terminated (the layer's error state, FMI 3.0 sec. 2.3.1);
 * - with loggingOn = false the logger is never called (FMI 3.0 sec. 2.3.1): errors go to stderr;
 * - a step past the experiment's stopTime is an error (FMI 3.0 sec. 2.3.2);
 * - Model Exchange, Scheduled Execution, Event Mode, clocks, configuration mode, derivatives: not
 *   offered by the modelDescription, so refused with a message, in every state.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3_types.h"
#include "layer.h"

/* FMI 3.0.2's lists: no get in Instantiated; S_ERROR is FMI 3.0's Terminated after an error */
#define GETTABLE (IN(S_INIT) | IN(S_STEP_COMPLETE) | IN(S_TERMINATED) | IN(S_ERROR))
#define SETTABLE (IN(S_INSTANTIATED) | IN(S_INIT) | IN(S_STEP_COMPLETE))

#define BEGIN(F, ALLOWED)                                                                      \
    Instance *c;                                                                               \
    fmi2Status begin_status;                                                                   \
    if (!layer_begin(instance, F, ALLOWED, &c, &begin_status)) return (fmi3Status)begin_status;

static void log_to_host(Instance *c, fmi2Status status, const char *category, const char *text) {
    fmi3LogMessageCallback logger = (fmi3LogMessageCallback)c->logger;
    logger(c->environment, (fmi3Status)status, category, text);
}

FMI3_EXPORT const char *fmi3GetVersion(void) { return "3.0"; }

/* ---- instantiate / free -------------------------------------------------------------------- */
FMI3_EXPORT fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                                     fmi3String resourcePath, fmi3Boolean visible,
                                                     fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                                     fmi3Boolean earlyReturnAllowed,
                                                     const fmi3ValueReference requiredIntermediateVariables[],
                                                     size_t nRequiredIntermediateVariables,
                                                     fmi3InstanceEnvironment instanceEnvironment,
                                                     fmi3LogMessageCallback logMessage,
                                                     fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    /* logMessage = NULL is legal (sec. 2.3.1: "Each of these pointers can be NULL"): errors go to stderr */
    LayerHost host = {3, "fmi3InstantiateCoSimulation", instanceEnvironment, (void (*)(void))logMessage,
                      logMessage ? log_to_host : NULL, NULL, NULL, NULL};
    /* earlyReturnAllowed: the importer could take an early return; this FMU never returns early (sec. 2.3.1) */
    (void)earlyReturnAllowed;
    if (eventModeUsed) /* sec. 2.3.1: "may only be fmi3True, if hasEventMode = true, otherwise the FMU must raise an error" */
        host.refusal = "eventModeUsed = true, but this FMU has no Event Mode (hasEventMode = false)";
    else if (nRequiredIntermediateVariables > 0) /* they must be intermediateUpdate = "true": none is */
        host.refusal = "requiredIntermediateVariables given, but no variable of this FMU has intermediateUpdate = true "
                       "(providesIntermediateUpdate = false)";
    return layer_instantiate(&host, instanceName, instantiationToken, "instantiationToken", resourcePath, visible,
                             loggingOn);
}

/* Model Exchange and Scheduled Execution: this FMU is for Co-Simulation only (its modelDescription). */
static fmi3Instance not_this_interface(const char *function, fmi3String instanceName,
                                       fmi3InstanceEnvironment environment, fmi3LogMessageCallback logMessage) {
    if (!logMessage) return NULL;
    LayerHost host = {3, function, environment, (void (*)(void))logMessage, log_to_host, NULL, NULL,
                      "this FMU is for Co-Simulation only (no <ModelExchange> or <ScheduledExecution>)"};
    return layer_instantiate(&host, instanceName && instanceName[0] ? instanceName : "?", NULL, "instantiationToken",
                             NULL, 0, 1);
}
FMI3_EXPORT fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                                      fmi3String resourcePath, fmi3Boolean visible,
                                                      fmi3Boolean loggingOn,
                                                      fmi3InstanceEnvironment instanceEnvironment,
                                                      fmi3LogMessageCallback logMessage) {
    (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    return not_this_interface("fmi3InstantiateModelExchange", instanceName, instanceEnvironment, logMessage);
}
FMI3_EXPORT fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath, fmi3Boolean visible,
    fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment, fmi3LogMessageCallback logMessage,
    fmi3ClockUpdateCallback clockUpdate, fmi3LockPreemptionCallback lockPreemption,
    fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    return not_this_interface("fmi3InstantiateScheduledExecution", instanceName, instanceEnvironment, logMessage);
}

FMI3_EXPORT void fmi3FreeInstance(fmi3Instance instance) { layer_free_instance(instance); }

FMI3_EXPORT fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                                           const fmi3String categories[]) {
    BEGIN("fmi3SetDebugLogging", ANY_BUT_FATAL);
    return (fmi3Status)layer_set_debug_logging(c, loggingOn, nCategories, categories);
}

/* ---- the life cycle ------------------------------------------------------------------------ */
FMI3_EXPORT fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                                   fmi3Float64 tolerance, fmi3Float64 startTime,
                                                   fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    BEGIN("fmi3EnterInitializationMode", IN(S_INSTANTIATED));
    fmi2Status s = layer_setup_experiment(c, toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime);
    if (s > fmi2Warning) return (fmi3Status)s;
    fmi2Status t = layer_enter_initialization(c);
    return (fmi3Status)(t > s ? t : s);
}
FMI3_EXPORT fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    BEGIN("fmi3ExitInitializationMode", IN(S_INIT));
    return (fmi3Status)layer_exit_initialization(c); /* into Step Mode: eventModeUsed is false */
}
FMI3_EXPORT fmi3Status fmi3Terminate(fmi3Instance instance) {
    BEGIN("fmi3Terminate", IN(S_STEP_COMPLETE));
    return (fmi3Status)layer_terminate(c);
}
FMI3_EXPORT fmi3Status fmi3Reset(fmi3Instance instance) {
    BEGIN("fmi3Reset", ANY_BUT_FATAL);
    return (fmi3Status)layer_reset(c);
}

/* ---- value references: arrays expanded, the independent variable -------------------------- */
static unsigned time_reference(const Instance *c) { return c->config.n_vars; }

static const char *FMI3_TYPE_NAMES[] = {"Float64", "Int32", "Boolean", "String"};
static const char *type_name(char t) { return FMI3_TYPE_NAMES[(int)(strchr("RIBS", t) - "RIBS")]; }
static const char *article(const char *type) { return type[0] == 'I' ? "an" : "a"; }

/* The elements' (FMI 2.0) references of ``vr`` into c->scratch_vrs, checked against the table and
 * ``nValues``; *has_time when the independent variable is among them. 1, or 0 with *status. */
static int expand(Instance *c, const fmi3ValueReference vr[], size_t nvr, size_t nValues, char type,
                  size_t *total, int *has_time, fmi3Status *status) {
    const char *F = c->function;
    *has_time = 0;
    if (nvr > 0 && !vr) {
        *status = (fmi3Status)layer_fail(c, fmi2Error, "%s: argument valueReferences must not be NULL", F);
        return 0;
    }
    size_t n = 0;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] == time_reference(c)) {
            if (type != 'R') {
                *status = (fmi3Status)layer_fail(c, fmi2Error, "%s: value reference %u is a Float64 variable (time), "
                                                 "not %s %s", F, vr[i], article(type_name(type)), type_name(type));
                return 0;
            }
            *has_time = 1;
            n += 1;
            continue;
        }
        VarInfo v = vr[i] < c->config.n_vars ? c->config.vars[vr[i]] : (VarInfo){0};
        if (!v.type || !v.count) {
            *status = (fmi3Status)layer_fail(c, fmi2Error, "%s: value reference %u does not exist", F, vr[i]);
            return 0;
        }
        if (v.type != type) {
            *status = (fmi3Status)layer_fail(c, fmi2Error, "%s: value reference %u (%s) is %s %s variable, not %s %s",
                                             F, vr[i], v.name, article(type_name(v.type)), type_name(v.type),
                                             article(type_name(type)), type_name(type));
            return 0;
        }
        n += v.count;
    }
    if (n != nValues) {
        *status = (fmi3Status)layer_fail(c, fmi2Error, "%s: nValues is %zu, but the value references hold %zu values",
                                         F, nValues, n);
        return 0;
    }
    if (n > c->config.n_vars) { /* a reference given more than once: more room (not on the hot path) */
        unsigned *more = realloc(c->scratch_vrs, n * sizeof *more);
        int *more_ints = realloc(c->scratch_ints, n * sizeof *more_ints);
        if (more) c->scratch_vrs = more;
        if (more_ints) c->scratch_ints = more_ints;
        if (!more || !more_ints) {
            *status = (fmi3Status)layer_fail(c, fmi2Error, "%s: out of memory", F);
            return 0;
        }
    }
    size_t k = 0;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] == time_reference(c)) { c->scratch_vrs[k++] = 0; continue; } /* fmi3GetFloat64 fills it */
        for (unsigned e = 0; e < c->config.vars[vr[i]].count; e++) c->scratch_vrs[k++] = vr[i] + e;
    }
    *total = n;
    return 1;
}

static fmi3Status values_not_null(Instance *c, const void *values, size_t nValues) {
    if (nValues > 0 && !values) return (fmi3Status)layer_fail(c, fmi2Error, "%s: argument values must not be NULL", c->function);
    return fmi3OK;
}

/* ---- values -------------------------------------------------------------------------------- */
FMI3_EXPORT fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                      size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
    BEGIN("fmi3GetFloat64", GETTABLE);
    size_t n;
    int has_time;
    fmi3Status s;
    if (!expand(c, valueReferences, nValueReferences, nValues, 'R', &n, &has_time, &s)) return s;
    if ((s = values_not_null(c, values, nValues)) != fmi3OK) return s;
    if (!has_time) return (fmi3Status)layer_get_real(c, c->scratch_vrs, n, values);
    s = fmi3OK; /* time among them: each variable in turn (not the hot path) */
    for (size_t i = 0, k = 0; i < nValueReferences; i++) {
        if (valueReferences[i] == time_reference(c)) { values[k++] = c->time; continue; }
        unsigned count = c->config.vars[valueReferences[i]].count;
        fmi3Status one = (fmi3Status)layer_get_real(c, c->scratch_vrs + k, count, values + k);
        if (one > fmi3Warning) return one;
        if (one > s) s = one;
        k += count;
    }
    return s;
}

FMI3_EXPORT fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                      size_t nValueReferences, const fmi3Float64 values[], size_t nValues) {
    BEGIN("fmi3SetFloat64", SETTABLE);
    size_t n;
    int has_time;
    fmi3Status s;
    if (!expand(c, valueReferences, nValueReferences, nValues, 'R', &n, &has_time, &s)) return s;
    if (has_time)
        return (fmi3Status)layer_fail(c, fmi2Error, "%s: value reference %u is the independent variable time, "
                                      "never settable", c->function, time_reference(c));
    if ((s = values_not_null(c, values, nValues)) != fmi3OK) return s;
    return (fmi3Status)layer_set_real(c, c->scratch_vrs, n, values);
}

FMI3_EXPORT fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, fmi3Int32 values[], size_t nValues) {
    BEGIN("fmi3GetInt32", GETTABLE);
    size_t n;
    int has_time;
    fmi3Status s;
    if (!expand(c, valueReferences, nValueReferences, nValues, 'I', &n, &has_time, &s)) return s;
    if ((s = values_not_null(c, values, nValues)) != fmi3OK) return s;
    return (fmi3Status)layer_get_other(c, 'I', c->scratch_vrs, n, values);
}

FMI3_EXPORT fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 values[], size_t nValues) {
    BEGIN("fmi3SetInt32", SETTABLE);
    size_t n;
    int has_time;
    fmi3Status s;
    if (!expand(c, valueReferences, nValueReferences, nValues, 'I', &n, &has_time, &s)) return s;
    if ((s = values_not_null(c, values, nValues)) != fmi3OK) return s;
    return (fmi3Status)layer_set_other(c, 'I', c->scratch_vrs, n, values);
}

FMI3_EXPORT fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                      size_t nValueReferences, fmi3Boolean values[], size_t nValues) {
    BEGIN("fmi3GetBoolean", GETTABLE);
    size_t n;
    int has_time;
    fmi3Status s;
    if (!expand(c, valueReferences, nValueReferences, nValues, 'B', &n, &has_time, &s)) return s;
    if ((s = values_not_null(c, values, nValues)) != fmi3OK) return s;
    s = (fmi3Status)layer_get_other(c, 'B', c->scratch_vrs, n, c->scratch_ints);
    if (s <= fmi3Warning)
        for (size_t i = 0; i < n; i++) values[i] = c->scratch_ints[i] != 0;
    return s;
}

FMI3_EXPORT fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                      size_t nValueReferences, const fmi3Boolean values[], size_t nValues) {
    BEGIN("fmi3SetBoolean", SETTABLE);
    size_t n;
    int has_time;
    fmi3Status s;
    if (!expand(c, valueReferences, nValueReferences, nValues, 'B', &n, &has_time, &s)) return s;
    if ((s = values_not_null(c, values, nValues)) != fmi3OK) return s;
    for (size_t i = 0; i < n; i++) c->scratch_ints[i] = values[i] ? 1 : 0;
    return (fmi3Status)layer_set_other(c, 'B', c->scratch_vrs, n, c->scratch_ints);
}

FMI3_EXPORT fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                     size_t nValueReferences, fmi3String values[], size_t nValues) {
    BEGIN("fmi3GetString", GETTABLE);
    size_t n;
    int has_time;
    fmi3Status s;
    if (!expand(c, valueReferences, nValueReferences, nValues, 'S', &n, &has_time, &s)) return s;
    if ((s = values_not_null(c, values, nValues)) != fmi3OK) return s;
    return (fmi3Status)layer_get_other(c, 'S', c->scratch_vrs, n, values);
}

FMI3_EXPORT fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                     size_t nValueReferences, const fmi3String values[], size_t nValues) {
    BEGIN("fmi3SetString", SETTABLE);
    size_t n;
    int has_time;
    fmi3Status s;
    if (!expand(c, valueReferences, nValueReferences, nValues, 'S', &n, &has_time, &s)) return s;
    if ((s = values_not_null(c, values, nValues)) != fmi3OK) return s;
    return (fmi3Status)layer_set_other(c, 'S', c->scratch_vrs, n, values);
}

/* Types this FMU has no variable of: no value reference is of them. */
static fmi3Status no_variable_of(fmi3Instance instance, const char *function, unsigned allowed, const char *type,
                                 const fmi3ValueReference vr[], size_t nvr) {
    BEGIN(function, allowed);
    if (nvr == 0) return fmi3OK;
    if (!vr) return (fmi3Status)layer_fail(c, fmi2Error, "%s: argument valueReferences must not be NULL", function);
    VarInfo v = vr[0] < c->config.n_vars ? c->config.vars[vr[0]] : (VarInfo){0};
    if (vr[0] == time_reference(c))
        return (fmi3Status)layer_fail(c, fmi2Error, "%s: value reference %u is a Float64 variable (time), not %s %s",
                                      function, vr[0], article(type), type);
    if (!v.type || !v.count)
        return (fmi3Status)layer_fail(c, fmi2Error, "%s: value reference %u does not exist", function, vr[0]);
    return (fmi3Status)layer_fail(c, fmi2Error, "%s: value reference %u (%s) is %s %s variable, not %s %s", function,
                                  vr[0], v.name, article(type_name(v.type)), type_name(v.type), article(type), type);
}

#define NO_VARIABLES_OF(TYPE, CTYPE)                                                                               \
    FMI3_EXPORT fmi3Status fmi3Get##TYPE(fmi3Instance instance, const fmi3ValueReference valueReferences[],       \
                                         size_t nValueReferences, CTYPE values[], size_t nValues) {               \
        (void)values; (void)nValues;                                                                               \
        return no_variable_of(instance, "fmi3Get" #TYPE, GETTABLE, #TYPE, valueReferences, nValueReferences);    \
    }                                                                                                              \
    FMI3_EXPORT fmi3Status fmi3Set##TYPE(fmi3Instance instance, const fmi3ValueReference valueReferences[],       \
                                         size_t nValueReferences, const CTYPE values[], size_t nValues) {         \
        (void)values; (void)nValues;                                                                               \
        return no_variable_of(instance, "fmi3Set" #TYPE, SETTABLE, #TYPE, valueReferences, nValueReferences);    \
    }

NO_VARIABLES_OF(Float32, fmi3Float32)
NO_VARIABLES_OF(Int8, fmi3Int8)
NO_VARIABLES_OF(UInt8, fmi3UInt8)
NO_VARIABLES_OF(Int16, fmi3Int16)
NO_VARIABLES_OF(UInt16, fmi3UInt16)
NO_VARIABLES_OF(UInt32, fmi3UInt32)
NO_VARIABLES_OF(Int64, fmi3Int64)
NO_VARIABLES_OF(UInt64, fmi3UInt64)

FMI3_EXPORT fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                     size_t nValueReferences, size_t valueSizes[], fmi3Binary values[],
                                     size_t nValues) {
    (void)valueSizes; (void)values; (void)nValues;
    return no_variable_of(instance, "fmi3GetBinary", GETTABLE, "Binary", valueReferences, nValueReferences);
}
FMI3_EXPORT fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                     size_t nValueReferences, const size_t valueSizes[], const fmi3Binary values[],
                                     size_t nValues) {
    (void)valueSizes; (void)values; (void)nValues;
    return no_variable_of(instance, "fmi3SetBinary", SETTABLE, "Binary", valueReferences, nValueReferences);
}

/* ---- stepping ------------------------------------------------------------------------------ */
FMI3_EXPORT fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                                  fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                  fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                                  fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    (void)noSetFMUStatePriorToCurrentPoint;
    BEGIN("fmi3DoStep", IN(S_STEP_COMPLETE));
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime)
        return (fmi3Status)layer_fail(c, fmi2Error, "fmi3DoStep: the arguments eventHandlingNeeded, "
                                      "terminateSimulation, earlyReturn and lastSuccessfulTime must not be NULL");
    fmi3Status s = (fmi3Status)layer_do_step(c, currentCommunicationPoint, communicationStepSize);
    if (s == fmi3Discard) {
        if (c->step_unchanged) c->state = S_STEP_COMPLETE; /* refused before any change: Step Mode, may retry */
        else { /* the model's state moved: not a Discard (FMI 3.0 sec. 2.2.4, 4.2.1) but an Error */
            layer_fail(c, fmi2Error, "fmi3DoStep at t = %g failed: the model's state cannot be kept as it was, so the "
                       "step is an error, not a discard (restore an FMU state or reset)", currentCommunicationPoint);
            s = fmi3Error;
        }
    }
    *eventHandlingNeeded = fmi3False;
    *earlyReturn = fmi3False;
    *terminateSimulation = fmi3False;
    *lastSuccessfulTime = c->time;
    return s;
}

FMI3_EXPORT fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                                size_t nValueReferences, const fmi3Int32 orders[],
                                                fmi3Float64 values[], size_t nValues) {
    (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
    BEGIN("fmi3GetOutputDerivatives", ANY_BUT_FATAL);
    return (fmi3Status)layer_fail(c, fmi2Error, "fmi3GetOutputDerivatives: not supported (maxOutputDerivativeOrder = 0)");
}

/* ---- what the modelDescription does not offer: refused in every state ---------------------- */
#define REFUSED(NAME, WHY, ...)                                                                 \
    FMI3_EXPORT fmi3Status NAME(fmi3Instance instance, __VA_ARGS__) {                           \
        BEGIN(#NAME, ANY_BUT_FATAL);                                                            \
        return (fmi3Status)layer_fail(c, fmi2Error, "%s: not supported (%s)", #NAME, WHY);     \
    }
/* calls that only a mode this FMU never enters allows: "not allowed in state ..." */
#define NEVER_ALLOWED(NAME, ...)                                                                \
    FMI3_EXPORT fmi3Status NAME(fmi3Instance instance, __VA_ARGS__) {                           \
        BEGIN(#NAME, 0u);                                                                       \
        return fmi3Error;                                                                       \
    }
#define NEVER_ALLOWED0(NAME)                                                                    \
    FMI3_EXPORT fmi3Status NAME(fmi3Instance instance) {                                        \
        BEGIN(#NAME, 0u);                                                                       \
        return fmi3Error;                                                                       \
    }

REFUSED(fmi3GetDirectionalDerivative, "providesDirectionalDerivatives = false", const fmi3ValueReference unknowns[],
        size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
        fmi3Float64 sensitivity[], size_t nSensitivity)
REFUSED(fmi3GetAdjointDerivative, "providesAdjointDerivatives = false", const fmi3ValueReference unknowns[],
        size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
        fmi3Float64 sensitivity[], size_t nSensitivity)
REFUSED(fmi3GetNumberOfVariableDependencies, "providesPerElementDependencies = false",
        fmi3ValueReference valueReference, size_t *nDependencies)
REFUSED(fmi3GetVariableDependencies, "providesPerElementDependencies = false", fmi3ValueReference dependent,
        size_t elementIndicesOfDependent[], fmi3ValueReference independents[], size_t elementIndicesOfIndependents[],
        fmi3DependencyKind dependencyKinds[], size_t nDependencies)

/* no structural parameters: no Configuration Mode (FMI 3.0 sec. 2.3.3) */
NEVER_ALLOWED0(fmi3EnterConfigurationMode)
NEVER_ALLOWED0(fmi3ExitConfigurationMode)
/* no Event Mode (hasEventMode = false, eventModeUsed = false) */
NEVER_ALLOWED0(fmi3EnterEventMode)
NEVER_ALLOWED0(fmi3EnterStepMode)
NEVER_ALLOWED0(fmi3EvaluateDiscreteStates)
NEVER_ALLOWED(fmi3UpdateDiscreteStates, fmi3Boolean *discreteStatesNeedUpdate, fmi3Boolean *terminateSimulation,
              fmi3Boolean *nominalsOfContinuousStatesChanged, fmi3Boolean *valuesOfContinuousStatesChanged,
              fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime)
/* no clocks */
NEVER_ALLOWED(fmi3GetClock, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Clock values[])
NEVER_ALLOWED(fmi3SetClock, const fmi3ValueReference valueReferences[], size_t nValueReferences,
              const fmi3Clock values[])
NEVER_ALLOWED(fmi3GetIntervalDecimal, const fmi3ValueReference valueReferences[], size_t nValueReferences,
              fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[])
NEVER_ALLOWED(fmi3GetIntervalFraction, const fmi3ValueReference valueReferences[], size_t nValueReferences,
              fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
NEVER_ALLOWED(fmi3GetShiftDecimal, const fmi3ValueReference valueReferences[], size_t nValueReferences,
              fmi3Float64 shifts[])
NEVER_ALLOWED(fmi3GetShiftFraction, const fmi3ValueReference valueReferences[], size_t nValueReferences,
              fmi3UInt64 counters[], fmi3UInt64 resolutions[])
NEVER_ALLOWED(fmi3SetIntervalDecimal, const fmi3ValueReference valueReferences[], size_t nValueReferences,
              const fmi3Float64 intervals[])
NEVER_ALLOWED(fmi3SetIntervalFraction, const fmi3ValueReference valueReferences[], size_t nValueReferences,
              const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
NEVER_ALLOWED(fmi3SetShiftDecimal, const fmi3ValueReference valueReferences[], size_t nValueReferences,
              const fmi3Float64 shifts[])
NEVER_ALLOWED(fmi3SetShiftFraction, const fmi3ValueReference valueReferences[], size_t nValueReferences,
              const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
/* Model Exchange's and Scheduled Execution's (never instantiated as such) */
NEVER_ALLOWED0(fmi3EnterContinuousTimeMode)
NEVER_ALLOWED(fmi3CompletedIntegratorStep, fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *enterEventMode,
              fmi3Boolean *terminateSimulation)
NEVER_ALLOWED(fmi3SetTime, fmi3Float64 time)
NEVER_ALLOWED(fmi3SetContinuousStates, const fmi3Float64 continuousStates[], size_t nContinuousStates)
NEVER_ALLOWED(fmi3GetContinuousStateDerivatives, fmi3Float64 derivatives[], size_t nContinuousStates)
NEVER_ALLOWED(fmi3GetEventIndicators, fmi3Float64 eventIndicators[], size_t nEventIndicators)
NEVER_ALLOWED(fmi3GetContinuousStates, fmi3Float64 continuousStates[], size_t nContinuousStates)
NEVER_ALLOWED(fmi3GetNominalsOfContinuousStates, fmi3Float64 nominals[], size_t nContinuousStates)
NEVER_ALLOWED(fmi3GetNumberOfEventIndicators, size_t *nEventIndicators)
NEVER_ALLOWED(fmi3GetNumberOfContinuousStates, size_t *nContinuousStates)
NEVER_ALLOWED(fmi3ActivateModelPartition, fmi3ValueReference clockReference, fmi3Float64 activationTime)

/* ---- FMU states ---------------------------------------------------------------------------- */
FMI3_EXPORT fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    BEGIN("fmi3GetFMUState", ANY_BUT_FATAL);
    return (fmi3Status)layer_get_state(c, FMUState);
}
FMI3_EXPORT fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    BEGIN("fmi3SetFMUState", ANY_BUT_FATAL);
    return (fmi3Status)layer_set_state(c, FMUState);
}
FMI3_EXPORT fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    BEGIN("fmi3FreeFMUState", ANY_BUT_FATAL);
    return (fmi3Status)layer_free_state(c, FMUState);
}
FMI3_EXPORT fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    BEGIN("fmi3SerializedFMUStateSize", ANY_BUT_FATAL);
    return (fmi3Status)layer_state_size(c, FMUState, size);
}
FMI3_EXPORT fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                             size_t size) {
    BEGIN("fmi3SerializeFMUState", ANY_BUT_FATAL);
    return (fmi3Status)layer_serialize_state(c, FMUState, (char *)serializedState, size);
}
FMI3_EXPORT fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                               fmi3FMUState *FMUState) {
    BEGIN("fmi3DeserializeFMUState", ANY_BUT_FATAL);
    return (fmi3Status)layer_deserialize_state(c, (const char *)serializedState, size, FMUState);
}
