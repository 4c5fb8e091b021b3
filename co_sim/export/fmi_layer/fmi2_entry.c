/* The FMI 2.0 Co-Simulation entry points of dmp-cosim's FMI layer (layer.h): every fmi2* function, its
 * state table (FMI 2.0 sec. 4.2.4) and its arguments turned into the layer's calls (layer.c), which hold
 * the checks, the values and the FMU states shared with FMI 3.0 (fmi3_entry.c).
 *
 * FMI 2.0's own: the host's allocateMemory / freeMemory hold the instance, the logger's message is a
 * format string ('%' escaped), fmi2SetupExperiment, the stepFailed state after a discarded step, the
 * status queries (fmi2GetStatus ...), the GUID.
 */
#include <math.h>
#include <string.h>

#include "layer.h"

#define GETTABLE (IN(S_INIT) | IN(S_STEP_COMPLETE) | IN(S_STEP_FAILED) | IN(S_TERMINATED) | IN(S_ERROR))
#define SETTABLE (IN(S_INSTANTIATED) | IN(S_INIT) | IN(S_STEP_COMPLETE))

#define BEGIN(F, ALLOWED)                                                                      \
    Instance *c;                                                                               \
    fmi2Status begin_status;                                                                   \
    if (!layer_begin(component, F, ALLOWED, &c, &begin_status)) return begin_status;

/* FMI 2.0's logger takes a format string: '%' is escaped. */
static void log_to_host(Instance *c, fmi2Status status, const char *category, const char *text) {
    char escaped[2 * MESSAGE_CHARS + 1];
    size_t j = 0;
    for (size_t i = 0; text[i] && j + 2 < sizeof escaped; i++) {
        if (text[i] == '%') escaped[j++] = '%';
        escaped[j++] = text[i];
    }
    escaped[j] = 0;
    fmi2CallbackLogger logger = (fmi2CallbackLogger)c->logger;
    logger(c->environment, c->name ? c->name : "", status, category, escaped);
}

FMI2_EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
FMI2_EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

FMI2_EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                          fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn) {
    if (!functions || !functions->logger) return NULL; /* nobody to tell what went wrong */
    LayerHost host = {2, "fmi2Instantiate", functions->componentEnvironment, (void (*)(void))functions->logger,
                      log_to_host, functions->allocateMemory, functions->freeMemory, NULL};
    if (!functions->allocateMemory || !functions->freeMemory)
        host.refusal = "the callbacks allocateMemory and freeMemory must not be NULL";
    else if (fmuType != fmi2CoSimulation)
        host.refusal = "this FMU is for Co-Simulation only (fmuType is not fmi2CoSimulation)";
    return layer_instantiate(&host, instanceName, fmuGUID, "GUID", fmuResourceLocation, visible, loggingOn);
}

FMI2_EXPORT void fmi2FreeInstance(fmi2Component component) { layer_free_instance(component); }

FMI2_EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component component, fmi2Boolean loggingOn, size_t nCategories,
                                           const fmi2String categories[]) {
    BEGIN("fmi2SetDebugLogging", ANY_BUT_FATAL);
    return layer_set_debug_logging(c, loggingOn, nCategories, categories);
}

/* ---- the life cycle ------------------------------------------------------------------------ */
FMI2_EXPORT fmi2Status fmi2SetupExperiment(fmi2Component component, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                           fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    BEGIN("fmi2SetupExperiment", IN(S_INSTANTIATED));
    return layer_setup_experiment(c, toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime);
}
FMI2_EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component component) {
    BEGIN("fmi2EnterInitializationMode", IN(S_INSTANTIATED));
    return layer_enter_initialization(c);
}
FMI2_EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component component) {
    BEGIN("fmi2ExitInitializationMode", IN(S_INIT));
    return layer_exit_initialization(c);
}
FMI2_EXPORT fmi2Status fmi2Terminate(fmi2Component component) {
    BEGIN("fmi2Terminate", IN(S_STEP_COMPLETE) | IN(S_STEP_FAILED));
    return layer_terminate(c);
}
FMI2_EXPORT fmi2Status fmi2Reset(fmi2Component component) {
    BEGIN("fmi2Reset", ANY_BUT_FATAL);
    return layer_reset(c);
}

/* ---- values -------------------------------------------------------------------------------- */
FMI2_EXPORT fmi2Status fmi2GetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                   fmi2Real value[]) {
    BEGIN("fmi2GetReal", GETTABLE);
    return layer_get_real(c, vr, nvr, value);
}
FMI2_EXPORT fmi2Status fmi2SetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                   const fmi2Real value[]) {
    BEGIN("fmi2SetReal", SETTABLE);
    return layer_set_real(c, vr, nvr, value);
}
FMI2_EXPORT fmi2Status fmi2GetInteger(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                      fmi2Integer value[]) {
    BEGIN("fmi2GetInteger", GETTABLE);
    return layer_get_other(c, 'I', vr, nvr, value);
}
FMI2_EXPORT fmi2Status fmi2GetBoolean(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                      fmi2Boolean value[]) {
    BEGIN("fmi2GetBoolean", GETTABLE);
    return layer_get_other(c, 'B', vr, nvr, value);
}
FMI2_EXPORT fmi2Status fmi2GetString(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                     fmi2String value[]) {
    BEGIN("fmi2GetString", GETTABLE);
    return layer_get_other(c, 'S', vr, nvr, value);
}
FMI2_EXPORT fmi2Status fmi2SetInteger(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                      const fmi2Integer value[]) {
    BEGIN("fmi2SetInteger", SETTABLE);
    return layer_set_other(c, 'I', vr, nvr, value);
}
FMI2_EXPORT fmi2Status fmi2SetBoolean(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                      const fmi2Boolean value[]) {
    BEGIN("fmi2SetBoolean", SETTABLE);
    return layer_set_other(c, 'B', vr, nvr, value);
}
FMI2_EXPORT fmi2Status fmi2SetString(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                     const fmi2String value[]) {
    BEGIN("fmi2SetString", SETTABLE);
    return layer_set_other(c, 'S', vr, nvr, value);
}

/* ---- stepping ------------------------------------------------------------------------------ */
FMI2_EXPORT fmi2Status fmi2DoStep(fmi2Component component, fmi2Real currentCommunicationPoint,
                                  fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    BEGIN("fmi2DoStep", IN(S_STEP_COMPLETE));
    return layer_do_step(c, currentCommunicationPoint, communicationStepSize);
}

FMI2_EXPORT fmi2Status fmi2CancelStep(fmi2Component component) {
    BEGIN("fmi2CancelStep", 0u); /* doStep never runs asynchronously: there is no step to cancel */
    return fmi2Error;
}

static fmi2Status status_query(fmi2Component component, const char *function, const void *value) {
    BEGIN(function, IN(S_STEP_COMPLETE) | IN(S_STEP_FAILED) | IN(S_TERMINATED));
    if (!value) return layer_fail(c, fmi2Error, "%s: argument value must not be NULL", function);
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetStatus(fmi2Component component, const fmi2StatusKind s, fmi2Status *value) {
    fmi2Status st = status_query(component, "fmi2GetStatus", value);
    if (st != fmi2OK) return st;
    if (s == fmi2DoStepStatus) { *value = fmi2OK; return fmi2OK; }
    return fmi2Discard;
}
FMI2_EXPORT fmi2Status fmi2GetRealStatus(fmi2Component component, const fmi2StatusKind s, fmi2Real *value) {
    fmi2Status st = status_query(component, "fmi2GetRealStatus", value);
    if (st != fmi2OK) return st;
    if (s == fmi2LastSuccessfulTime) { *value = ((Instance *)component)->time; return fmi2OK; }
    return fmi2Discard;
}
FMI2_EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component component, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s;
    fmi2Status st = status_query(component, "fmi2GetIntegerStatus", value);
    return st != fmi2OK ? st : fmi2Discard;
}
FMI2_EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component component, const fmi2StatusKind s, fmi2Boolean *value) {
    fmi2Status st = status_query(component, "fmi2GetBooleanStatus", value);
    if (st != fmi2OK) return st;
    if (s == fmi2Terminated) { *value = fmi2False; return fmi2OK; }
    return fmi2Discard;
}
FMI2_EXPORT fmi2Status fmi2GetStringStatus(fmi2Component component, const fmi2StatusKind s, fmi2String *value) {
    (void)s;
    fmi2Status st = status_query(component, "fmi2GetStringStatus", value);
    return st != fmi2OK ? st : fmi2Discard;
}

/* Capabilities this FMU does not declare (modelDescription: all false / 0). */
FMI2_EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component component, const fmi2ValueReference vr[],
                                                   size_t nvr, const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    BEGIN("fmi2SetRealInputDerivatives", ANY_BUT_FATAL);
    return layer_fail(c, fmi2Error, "fmi2SetRealInputDerivatives: not supported (canInterpolateInputs = false)");
}
FMI2_EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component component, const fmi2ValueReference vr[],
                                                    size_t nvr, const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    BEGIN("fmi2GetRealOutputDerivatives", ANY_BUT_FATAL);
    return layer_fail(c, fmi2Error, "fmi2GetRealOutputDerivatives: not supported (maxOutputDerivativeOrder = 0)");
}
FMI2_EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component component, const fmi2ValueReference vUnknown_ref[],
                                                    size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                                    size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    BEGIN("fmi2GetDirectionalDerivative", ANY_BUT_FATAL);
    return layer_fail(c, fmi2Error, "fmi2GetDirectionalDerivative: not supported (providesDirectionalDerivative = false)");
}

/* ---- FMU states ---------------------------------------------------------------------------- */
FMI2_EXPORT fmi2Status fmi2GetFMUstate(fmi2Component component, fmi2FMUstate *FMUstate) {
    BEGIN("fmi2GetFMUstate", ANY_BUT_FATAL);
    return layer_get_state(c, FMUstate);
}
FMI2_EXPORT fmi2Status fmi2SetFMUstate(fmi2Component component, fmi2FMUstate FMUstate) {
    BEGIN("fmi2SetFMUstate", ANY_BUT_FATAL);
    return layer_set_state(c, FMUstate);
}
FMI2_EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component component, fmi2FMUstate *FMUstate) {
    BEGIN("fmi2FreeFMUstate", ANY_BUT_FATAL);
    return layer_free_state(c, FMUstate);
}
FMI2_EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component component, fmi2FMUstate FMUstate, size_t *size) {
    BEGIN("fmi2SerializedFMUstateSize", ANY_BUT_FATAL);
    return layer_state_size(c, FMUstate, size);
}
FMI2_EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component component, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                             size_t size) {
    BEGIN("fmi2SerializeFMUstate", ANY_BUT_FATAL);
    return layer_serialize_state(c, FMUstate, serializedState, size);
}
FMI2_EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component component, const fmi2Byte serializedState[], size_t size,
                                               fmi2FMUstate *FMUstate) {
    BEGIN("fmi2DeSerializeFMUstate", ANY_BUT_FATAL);
    return layer_deserialize_state(c, serializedState, size, FMUstate);
}
