/* dmp-cosim's FMI 2.0 Co-Simulation layer, the part that faces FMI: the binary of every dmp-cosim FMU
 * is this file and one backend (fmi2_layer.h): the Python slave (backend_python.c, the pythonfmu
 * flavour) or the native C model (backend_native.c, the standalone flavour). Both flavours therefore
 * pass through the same checked entry points. What this part does:
 *
 * - the FMI 2.0 state machine (spec sec. 4.2.4): a call that is illegal in the instance's state
 *   returns fmi2Error and logs "fmi2X: not allowed in state S"; fmi2Error moves the instance to
 *   the error state, fmi2Fatal to the fatal state (every later call fmi2Fatal, no memory touched);
 * - value references and types checked against the variable table (backend_read_config), the GUID
 *   and the resource location checked at instantiate, fixed parameters refused after
 *   initialization, outputs never settable, Booleans 0 or 1;
 * - Real inputs written straight into the model's value array (no backend call per setReal), one
 *   backend call per doStep and, with direct feedthrough, one per getReal after new inputs;
 * - never a NaN for the host: non-finite start values are refused at fmi2ExitInitializationMode,
 *   non-finite inputs refuse the step (fmi2Discard, stepFailed), non-finite outputs are replaced by
 *   the last finite ones and answered fmi2Warning from fmi2GetReal, fmi2Discard (stepFailed) from
 *   fmi2DoStep. In stepFailed the instance can be read, restored (fmi2SetFMUstate), reset or
 *   terminated; fmi2DoStep and fmi2SetXXX are refused (FMI 2.0 sec. 4.2.4);
 * - FMU states serialized with a header (magic, version, GUID, size, checksum), foreign or
 *   corrupt states refused.
 *
 * Error messages (status >= fmi2Error) reach the logger even when logging is off.
 * No exit-time code: a host that exits, with or without fmi2FreeInstance, exits cleanly.
 */
#ifndef _WIN32
#define _GNU_SOURCE
#endif
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2_layer.h"
#include "platform.h"

#define STATE_MAGIC "DMPCOSIM"
#define STATE_VERSION 1u

static const char *STATE_NAMES[] = {"instantiated",  "initializationMode", "stepComplete", "stepFailed",
                                    "terminated",    "error",              "fatal"};
#define IN(s) (1u << (s))
#define ANY_BUT_FATAL (IN(S_INSTANTIATED) | IN(S_INIT) | IN(S_STEP_COMPLETE) | IN(S_STEP_FAILED) | IN(S_TERMINATED) | IN(S_ERROR))
#define GETTABLE (IN(S_INIT) | IN(S_STEP_COMPLETE) | IN(S_STEP_FAILED) | IN(S_TERMINATED) | IN(S_ERROR))
#define SETTABLE (IN(S_INSTANTIATED) | IN(S_INIT) | IN(S_STEP_COMPLETE))

#define INSTANCE_MAGIC 0x444d50434f53494dULL /* "DMPCOSIM" */

typedef struct SavedState {
    struct SavedState *next;
    size_t size;
    unsigned char *bytes; /* the serialized form: header + backend state */
} SavedState;

typedef struct {
    char magic[8];
    uint32_t version, state;
    char guid[GUID_CHARS];
    double time;
    uint64_t payload_size, checksum;
} StateHeader;

static layer_mutex registry_lock = LAYER_MUTEX_INIT;
static Instance *registry;

static const char *CATEGORIES[] = {"logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal",
                                   "logAll"};
#define N_CATEGORIES 5

static char *copy_text(const char *s) {
    size_t n = strlen(s) + 1;
    char *out = malloc(n);
    if (out) memcpy(out, s, n);
    return out;
}

/* ---- logging ------------------------------------------------------------------------------- */
static void emit(Instance *c, fmi2Status status, const char *category, const char *text) {
    if (!c || !c->callbacks.logger) return;
    if (status < fmi2Error) { /* errors always reach the logger (FMI 2.0 sec. 2.1.5) */
        if (!c->logging_on) return;
        unsigned bit = 0;
        for (unsigned i = 0; i < N_CATEGORIES; i++)
            if (strcmp(category, CATEGORIES[i]) == 0) bit = 1u << i;
        if (c->categories && !(c->categories & (bit | (1u << 4)))) return;
    }
    /* the message is a format string for the host: escape '%' */
    char escaped[2 * MESSAGE_CHARS + 1];
    size_t j = 0;
    for (size_t i = 0; text[i] && j + 2 < sizeof escaped; i++) {
        if (text[i] == '%') escaped[j++] = '%';
        escaped[j++] = text[i];
    }
    escaped[j] = 0;
    c->callbacks.logger(c->callbacks.componentEnvironment, c->name ? c->name : "", status, category, escaped);
}

void layer_emit(Instance *c, fmi2Status status, const char *category, const char *text) {
    emit(c, status, category, text);
}

static const char *category_of(fmi2Status status) {
    switch (status) {
    case fmi2Warning: return "logStatusWarning";
    case fmi2Discard: return "logStatusDiscard";
    case fmi2Error: return "logStatusError";
    case fmi2Fatal: return "logStatusFatal";
    default: return "logAll";
    }
}

/* Format a message into ``text`` (MESSAGE_CHARS) and send it to the host's logger. */
static void vlog(Instance *c, fmi2Status status, char *text, const char *fmt, va_list ap) {
    vsnprintf(text, MESSAGE_CHARS, fmt, ap);
    emit(c, status, category_of(status), text);
}

void layer_log(Instance *c, fmi2Status status, const char *fmt, ...) {
    char text[MESSAGE_CHARS];
    va_list ap;
    va_start(ap, fmt);
    vlog(c, status, text, fmt, ap);
    va_end(ap);
}

/* fmi2Instantiate failed: the host's logger, and stderr too (hosts that drop messages of an
 * instance that never existed still show why). */
static void instantiate_failed(Instance *probe, const char *fmt, ...) {
    char text[MESSAGE_CHARS];
    va_list ap;
    va_start(ap, fmt);
    vlog(probe, fmi2Error, text, fmt, ap);
    va_end(ap);
    fprintf(stderr, "dmp-cosim FMU %s: %s\n", probe->name ? probe->name : "", text);
    fflush(stderr);
}

/* fmi2Error moves the instance to the error state, fmi2Fatal to the fatal state. */
static fmi2Status fail(Instance *c, fmi2Status status, const char *fmt, ...) {
    char text[MESSAGE_CHARS];
    va_list ap;
    va_start(ap, fmt);
    vlog(c, status, text, fmt, ap);
    va_end(ap);
    if (status == fmi2Error && c->state != S_FATAL) c->state = S_ERROR;
    if (status == fmi2Fatal) c->state = S_FATAL;
    return status;
}

int layer_keep_strings(Instance *c, const char *const *strings, size_t n, fmi2String *out) {
    for (size_t i = 0; i < c->n_strings; i++) free(c->strings[i]);
    free(c->strings);
    c->strings = calloc(n ? n : 1, sizeof(char *));
    c->n_strings = c->strings ? n : 0;
    if (!c->strings) return 0;
    for (size_t i = 0; i < n; i++) {
        c->strings[i] = copy_text(strings[i] ? strings[i] : "");
        out[i] = c->strings[i] ? c->strings[i] : "";
    }
    return 1;
}

/* ---- the registry: a call on a pointer that is not a live instance touches nothing -------- */
static Instance *live(fmi2Component component) {
    Instance *found = NULL;
    if (!component) return NULL;
    layer_lock(&registry_lock);
    for (Instance *i = registry; i; i = i->next)
        if (i == component) { found = i; break; }
    layer_unlock(&registry_lock);
    return (found && found->magic == INSTANCE_MAGIC) ? found : NULL;
}

/* Every function begins here: a live instance in an allowed state, or a status to return. */
static int begin(fmi2Component component, const char *function, unsigned allowed, Instance **out,
                 fmi2Status *status) {
    Instance *c = live(component);
    *out = c;
    if (!c) { *status = fmi2Error; return 0; }
    if (c->state == S_FATAL || !backend_usable()) {
        c->state = S_FATAL;
        *status = fmi2Fatal;
        return 0;
    }
    if (!(allowed & IN(c->state))) {
        *status = fail(c, fmi2Error, "%s: not allowed in state %s", function, STATE_NAMES[c->state]);
        return 0;
    }
    return 1;
}

#define BEGIN(F, ALLOWED)                                                                      \
    Instance *c;                                                                               \
    fmi2Status begin_status;                                                                   \
    if (!begin(component, F, ALLOWED, &c, &begin_status)) return begin_status;

#define NOT_NULL(F, P)                                                                         \
    if (!(P)) return fail(c, fmi2Error, "%s: argument %s must not be NULL", F, #P);

void layer_free_config(Config *cfg) {
    if (cfg->vars)
        for (unsigned i = 0; i < cfg->n_vars; i++) free(cfg->vars[i].name);
    free(cfg->vars);
    cfg->vars = NULL;
    backend_free_config(cfg);
}

/* file:///a/b, file:/a/b, file://localhost/a/b (percent-decoded), or a plain absolute path;
 * on Windows file:///C:/a/b and C:/a/b or C:\a\b too. */
static int resource_folder(const char *uri, char *out, size_t size) {
    const char *p = uri;
    if (!strncmp(p, "file://localhost/", 17)) p += 16;
    else if (!strncmp(p, "file:///", 8)) p += 7;
    else if (!strncmp(p, "file:/", 6)) p += 5;
#ifdef _WIN32
    if (p[0] == '/' && p[1] && p[2] == ':') p++; /* /C:/... */
    int absolute = p[0] == '/' || p[0] == '\\' || (p[0] && p[1] == ':');
#else
    int absolute = p[0] == '/';
#endif
    if (!absolute) return 0;
    size_t j = 0;
    for (; *p && j + 1 < size; p++) {
        if (p[0] == '%' && p[1] && p[2]) {
            char hex[3] = {p[1], p[2], 0};
            char *end;
            long v = strtol(hex, &end, 16);
            if (*end) return 0;
            out[j++] = (char)v;
            p += 2;
        } else out[j++] = *p;
    }
    out[j] = 0;
    while (j > 1 && (out[j - 1] == '/' || out[j - 1] == '\\')) out[--j] = 0;
    return is_folder(out);
}

/* Adapter code to FMI status, and its effect on the state machine. */
static fmi2Status status_of(int code) {
    switch (code) {
    case A_OK: return fmi2OK;
    case A_WARNING: return fmi2Warning;
    case A_DISCARD: case A_STEP_FAILED: return fmi2Discard;
    case A_FATAL: return fmi2Fatal;
    default: return fmi2Error;
    }
}

static fmi2Status settle(Instance *c, int code) {
    fmi2Status status = status_of(code);
    if (status == fmi2Error) c->state = S_ERROR;
    if (status == fmi2Fatal) c->state = S_FATAL;
    if (code == A_STEP_FAILED) c->state = S_STEP_FAILED;
    return status;
}

/* After the backend made a new model (instantiate, reset) or restored one. */
static void attached(Instance *c) {
    c->outputs_stale = 1;
    c->inputs_changed = 0;
    for (unsigned i = 0; i < c->n_outputs; i++) c->last_outputs[i] = c->values[c->outputs[i]];
}

/* The value references of the Real inputs and outputs, from the variable table. */
static int index_ports(Instance *c) {
    const Config *cfg = &c->config;
    c->inputs = calloc(cfg->n_vars + 1, sizeof(unsigned));
    c->outputs = calloc(cfg->n_vars + 1, sizeof(unsigned));
    c->last_outputs = calloc(cfg->n_vars + 1, sizeof(double));
    if (!c->inputs || !c->outputs || !c->last_outputs) return 0;
    for (unsigned vr = 0; vr < cfg->n_vars; vr++) {
        if (cfg->vars[vr].type != 'R') continue;
        if (cfg->vars[vr].causality == 'i') c->inputs[c->n_inputs++] = vr;
        if (cfg->vars[vr].causality == 'o') c->outputs[c->n_outputs++] = vr;
    }
    return 1;
}

/* The first Real input that is NaN or infinite (its index in c->inputs), or -1. */
static int first_bad_input(const Instance *c) {
    const double *values = c->values;
    for (unsigned i = 0; i < c->n_inputs; i++)
        if (!isfinite(values[c->inputs[i]])) return (int)i;
    return -1;
}

/* Never a NaN for the host: outputs that are not all finite are replaced by the last finite ones
 * (the index of the first bad one is returned), else they become the last finite ones (-1). */
static int keep_outputs_finite(Instance *c, double *bad_value) {
    double *values = c->values;
    for (unsigned i = 0; i < c->n_outputs; i++) {
        if (!isfinite(values[c->outputs[i]])) {
            *bad_value = values[c->outputs[i]];
            for (unsigned k = 0; k < c->n_outputs; k++) values[c->outputs[k]] = c->last_outputs[k];
            return (int)i;
        }
    }
    for (unsigned k = 0; k < c->n_outputs; k++) c->last_outputs[k] = values[c->outputs[k]];
    return -1;
}

static const char *var_name(const Instance *c, unsigned vr) {
    return c->config.vars[vr].name ? c->config.vars[vr].name : "?";
}

/* ---- instantiate / free -------------------------------------------------------------------- */
static void release(Instance *c) {
    for (size_t i = 0; i < c->n_strings; i++) free(c->strings[i]);
    free(c->strings);
    for (SavedState *s = c->states, *next; s; s = next) {
        next = s->next;
        free(s->bytes);
        free(s);
    }
    layer_free_config(&c->config);
    free(c->inputs);
    free(c->outputs);
    free(c->last_outputs);
    free(c->name);
    c->magic = 0;
    fmi2CallbackFreeMemory release_memory = c->callbacks.freeMemory;
    if (release_memory) release_memory(c);
    else free(c);
}

FMI2_EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
FMI2_EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

FMI2_EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                          fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn) {
    if (!functions || !functions->logger) return NULL; /* nobody to tell what went wrong */
    Instance probe;
    memset(&probe, 0, sizeof probe);
    memcpy((void *)&probe.callbacks, functions, sizeof probe.callbacks);
    probe.name = (char *)(instanceName ? instanceName : "");
    const char *F = "fmi2Instantiate";
    char folder[2048], why[MESSAGE_CHARS];
    if (!instanceName || !instanceName[0]) { instantiate_failed(&probe, "%s: instanceName must not be empty", F); return NULL; }
    if (!functions->allocateMemory || !functions->freeMemory) {
        instantiate_failed(&probe, "%s: the callbacks allocateMemory and freeMemory must not be NULL", F);
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        instantiate_failed(&probe, "%s: this FMU is for Co-Simulation only (fmuType %d)", F, (int)fmuType);
        return NULL;
    }
    if (!fmuResourceLocation || !resource_folder(fmuResourceLocation, folder, sizeof folder)) {
        instantiate_failed(&probe, "%s: resource location '%s' is not an existing folder (a file: URI)", F,
              fmuResourceLocation ? fmuResourceLocation : "(NULL)");
        return NULL;
    }
    Config cfg;
    memset(&cfg, 0, sizeof cfg);
    if (!backend_read_config(folder, &cfg, why, sizeof why)) {
        instantiate_failed(&probe, "%s: %s (resource location '%s')", F, why, fmuResourceLocation);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, cfg.guid) != 0) {
        instantiate_failed(&probe, "%s: GUID '%s' is not this FMU's '%s'", F, fmuGUID ? fmuGUID : "(NULL)", cfg.guid);
        layer_free_config(&cfg);
        return NULL;
    }
    Instance *c = functions->allocateMemory(1, sizeof(Instance));
    if (!c) { layer_free_config(&cfg); return NULL; }
    memset(c, 0, sizeof *c);
    memcpy((void *)&c->callbacks, functions, sizeof c->callbacks);
    c->name = copy_text(instanceName);
    c->config = cfg;
    c->logging_on = loggingOn != 0;
    c->state = S_INSTANTIATED;
    if (!c->name || !index_ports(c)) {
        instantiate_failed(&probe, "%s: out of memory", F);
        release(c);
        return NULL;
    }
    if (!backend_instantiate(c, folder, visible != 0, why, sizeof why)) {
        instantiate_failed(c, "%s: %s", F, why);
        release(c);
        return NULL;
    }
    attached(c);
    c->magic = INSTANCE_MAGIC;
    layer_lock(&registry_lock);
    c->next = registry;
    registry = c;
    layer_unlock(&registry_lock);
    return c;
}

FMI2_EXPORT void fmi2FreeInstance(fmi2Component component) {
    Instance *c = live(component);
    if (!c) return;
    layer_lock(&registry_lock);
    for (Instance **p = &registry; *p; p = &(*p)->next)
        if (*p == c) { *p = c->next; break; }
    layer_unlock(&registry_lock);
    backend_free(c);
    release(c);
}

FMI2_EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component component, fmi2Boolean loggingOn, size_t nCategories,
                                           const fmi2String categories[]) {
    BEGIN("fmi2SetDebugLogging", ANY_BUT_FATAL);
    if (nCategories > 0 && !categories) return fail(c, fmi2Error, "fmi2SetDebugLogging: categories must not be NULL");
    unsigned mask = 0;
    for (size_t i = 0; i < nCategories; i++) {
        unsigned bit = 0;
        for (unsigned k = 0; k < N_CATEGORIES; k++)
            if (categories[i] && !strcmp(categories[i], CATEGORIES[k])) bit = 1u << k;
        if (!bit)
            return fail(c, fmi2Error, "fmi2SetDebugLogging: unknown log category '%s'",
                        categories[i] ? categories[i] : "(NULL)");
        mask |= bit;
    }
    c->logging_on = loggingOn != 0;
    c->categories = mask;
    return fmi2OK;
}

static int refresh(Instance *c, const char *function);

/* ---- the life cycle ------------------------------------------------------------------------ */
FMI2_EXPORT fmi2Status fmi2SetupExperiment(fmi2Component component, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                           fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    BEGIN("fmi2SetupExperiment", IN(S_INSTANTIATED));
    if (!isfinite(startTime)) return fail(c, fmi2Error, "fmi2SetupExperiment: startTime %g is not finite", startTime);
    if (stopTimeDefined && !(stopTime >= startTime))
        return fail(c, fmi2Error, "fmi2SetupExperiment: stopTime %g is before startTime %g", stopTime, startTime);
    int code = backend_setup_experiment(c, startTime, stopTimeDefined ? stopTime : NAN, toleranceDefined ? tolerance : NAN);
    c->outputs_stale = 1;
    fmi2Status s = settle(c, code);
    if (s <= fmi2Warning) c->time = startTime;
    return s;
}

FMI2_EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component component) {
    BEGIN("fmi2EnterInitializationMode", IN(S_INSTANTIATED));
    int code = backend_enter_initialization(c);
    c->outputs_stale = 1;
    fmi2Status s = settle(c, code);
    if (s <= fmi2Warning) c->state = S_INIT;
    return s;
}

/* The start values every Real variable of ``causality`` ('p' parameter, 'i' input) has at
 * fmi2ExitInitializationMode must be finite: 1 if so, else 0 with the first one that is not named in
 * the log. *largest (if not NULL) becomes the one of largest magnitude, named when the initial
 * outputs overflow. c->values holds every Real (fmi2GetReal reads it). */
static int start_values_finite(Instance *c, char causality, unsigned *largest) {
    for (unsigned vr = 0; vr < c->config.n_vars; vr++) {
        VarInfo v = c->config.vars[vr];
        if (v.type != 'R' || v.causality != causality) continue;
        double value = c->values[vr];
        if (!isfinite(value)) {
            layer_log(c, fmi2Error, "fmi2ExitInitializationMode: %s %s = %g is not finite",
                      causality == 'p' ? "parameter" : "input", var_name(c, vr), value);
            return 0;
        }
        if (largest && (*largest == (unsigned)-1 || fabs(value) > fabs(c->values[*largest]))) *largest = vr;
    }
    return 1;
}

FMI2_EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component component) {
    BEGIN("fmi2ExitInitializationMode", IN(S_INIT));
    unsigned largest = (unsigned)-1;
    if (!start_values_finite(c, 'i', &largest)) { /* the inputs here, the same in both flavours */
        c->state = S_ERROR;
        return fmi2Error;
    }
    int code = backend_exit_initialization(c); /* the parameters: the model's own checks first, */
    c->outputs_stale = 1;                      /* their messages are the sharper */
    fmi2Status s = settle(c, code);
    if (s == fmi2Discard) c->state = S_ERROR, s = fmi2Error;
    if (s > fmi2Warning) return s;
    if (!start_values_finite(c, 'p', &largest)) {
        c->state = S_ERROR;
        return fmi2Error;
    }
    c->state = S_STEP_COMPLETE;
    /* the outputs of the initial state at once: start values for which they cannot be computed
     * (they overflow) are refused here rather than at the first fmi2GetReal */
    code = refresh(c, "fmi2ExitInitializationMode");
    if (code == A_DISCARD) {
        if (largest != (unsigned)-1)
            layer_log(c, fmi2Error,
                      "fmi2ExitInitializationMode: the initial outputs are not finite for these start values "
                      "(the largest in magnitude: %s = %g)",
                      var_name(c, largest), c->values[largest]);
        else
            layer_log(c, fmi2Error, "fmi2ExitInitializationMode: the initial outputs are not finite");
        c->state = S_ERROR;
        return fmi2Error;
    }
    return (code == A_OK || code == A_WARNING) ? s : settle(c, code);
}

FMI2_EXPORT fmi2Status fmi2Terminate(fmi2Component component) {
    BEGIN("fmi2Terminate", IN(S_STEP_COMPLETE) | IN(S_STEP_FAILED));
    fmi2Status s = settle(c, backend_terminate(c));
    if (s <= fmi2Warning) c->state = S_TERMINATED;
    return s;
}

FMI2_EXPORT fmi2Status fmi2Reset(fmi2Component component) {
    BEGIN("fmi2Reset", ANY_BUT_FATAL);
    int code = backend_reset(c);
    if (code <= A_WARNING) attached(c);
    fmi2Status s = settle(c, code);
    if (s <= fmi2Warning) {
        c->state = S_INSTANTIATED;
        c->time = 0.0;
    }
    return s;
}

/* ---- values -------------------------------------------------------------------------------- */
static const char TYPE_CODES[] = "RIBS";
static const char *TYPE_NAMES[] = {"Real", "Integer", "Boolean", "String"};

static int type_index(char t) { return (int)(strchr(TYPE_CODES, t) - TYPE_CODES); }

/* Check value references of a get or set: known, of the function's type. */
static int check_vrs(Instance *c, const char *function, const fmi2ValueReference vr[], size_t nvr, char type,
                     fmi2Status *status) {
    if (nvr > 0 && !vr) { *status = fail(c, fmi2Error, "%s: argument vr must not be NULL", function); return 0; }
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= c->config.n_vars || !c->config.vars[vr[i]].type) {
            *status = fail(c, fmi2Error, "%s: value reference %u does not exist (this FMU has 0..%u)", function,
                           vr[i], c->config.n_vars ? c->config.n_vars - 1 : 0);
            return 0;
        }
        char t = c->config.vars[vr[i]].type;
        if (t != type) {
            *status = fail(c, fmi2Error, "%s: value reference %u is a %s variable, not a %s", function, vr[i],
                           TYPE_NAMES[type_index(t)], TYPE_NAMES[type_index(type)]);
            return 0;
        }
    }
    return 1;
}

/* May this variable be set in the instance's state (FMI 2.0 CS state table, fmi2SetXXX)? */
static const char *not_settable(const Instance *c, VarInfo v) {
    if (v.variability == 'k') return "a constant";
    if (v.causality == 'o') return "an output";
    if (v.causality == 'c') return "a calculated parameter";
    if (v.causality == 'l') return "a local variable";
    if (v.causality == 'n') return "the independent variable";
    switch (c->state) {
    case S_INSTANTIATED: /* inputs too: FMI 2.0 requires their start value, which fmpy sets here */
        return (v.initial == 'e' || v.initial == 'a' || v.causality == 'i') ? NULL : "not settable before initialization";
    case S_INIT: return (v.initial == 'e' || v.causality == 'i') ? NULL : "not settable in initialization mode";
    case S_STEP_COMPLETE:
        if (v.causality == 'i') return NULL;
        if (v.causality == 'p' && v.variability == 't') return NULL;
        return "a fixed parameter, settable only before fmi2ExitInitializationMode";
    default: return "not settable";
    }
}

static int check_settable(Instance *c, const char *function, const fmi2ValueReference vr[], size_t nvr,
                          int *all_inputs, fmi2Status *status) {
    *all_inputs = 1;
    for (size_t i = 0; i < nvr; i++) {
        VarInfo v = c->config.vars[vr[i]];
        const char *why = not_settable(c, v);
        if (why) {
            *status = fail(c, fmi2Error, "%s: value reference %u is %s (state %s)", function, vr[i], why,
                           STATE_NAMES[c->state]);
            return 0;
        }
        if (v.causality != 'i') *all_inputs = 0;
    }
    return 1;
}

/* Outputs for the current state and inputs; A_DISCARD (last outputs kept) when they cannot be. */
static int refresh(Instance *c, const char *function) {
    int bad = first_bad_input(c);
    if (bad >= 0) {
        unsigned vr = c->inputs[bad];
        layer_log(c, fmi2Discard, "%s: outputs kept from before: input %s = %g is not finite", function, var_name(c, vr),
              c->values[vr]);
        return A_DISCARD;
    }
    int code = backend_refresh(c, c->inputs_changed);
    if (code <= A_WARNING) {
        double v;
        int k = keep_outputs_finite(c, &v);
        if (k >= 0) {
            layer_log(c, fmi2Discard, "%s: outputs kept from before: output %s would be %g at t = %g", function,
                  var_name(c, c->outputs[k]), v, c->time);
            return A_DISCARD;
        }
        c->outputs_stale = 0;
        c->inputs_changed = 0;
    }
    return code;
}

FMI2_EXPORT fmi2Status fmi2GetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                   fmi2Real value[]) {
    BEGIN("fmi2GetReal", GETTABLE);
    fmi2Status status = fmi2OK;
    if (!check_vrs(c, "fmi2GetReal", vr, nvr, 'R', &status)) return status;
    if (nvr > 0 && !value) return fail(c, fmi2Error, "fmi2GetReal: argument value must not be NULL");
    if (c->outputs_stale && c->state != S_ERROR) {
        int code = refresh(c, "fmi2GetReal");
        /* outputs that cannot be computed for these inputs: the last ones, and fmi2Warning (FMI 2.0
         * sec. 2.1.3 allows fmi2Discard from fmi2GetReal in Model Exchange only) */
        if (code == A_DISCARD) status = fmi2Warning;
        else if (code != A_OK && code != A_WARNING) return settle(c, code);
    }
    const double *values = c->values;
    for (size_t i = 0; i < nvr; i++) value[i] = values[vr[i]];
    return status;
}

FMI2_EXPORT fmi2Status fmi2SetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                   const fmi2Real value[]) {
    BEGIN("fmi2SetReal", SETTABLE);
    fmi2Status status = fmi2OK;
    int all_inputs;
    if (!check_vrs(c, "fmi2SetReal", vr, nvr, 'R', &status)) return status;
    if (nvr > 0 && !value) return fail(c, fmi2Error, "fmi2SetReal: argument value must not be NULL");
    if (!check_settable(c, "fmi2SetReal", vr, nvr, &all_inputs, &status)) return status;
    if (all_inputs) { /* the hot path: straight into the model's value array */
        double *values = c->values;
        for (size_t i = 0; i < nvr; i++) values[vr[i]] = value[i];
        c->inputs_changed = 1;
        if (c->feedthrough || c->state != S_STEP_COMPLETE) c->outputs_stale = 1;
        return fmi2OK;
    }
    int code = backend_set_values(c, 'R', vr, nvr, value);
    c->outputs_stale = 1;
    return settle(c, code);
}

/* Integer, Boolean and String values go through the backend (parameters: not on the hot path). */
static fmi2Status get_other(Instance *c, const char *function, char type, const fmi2ValueReference vr[], size_t nvr,
                            void *out) {
    fmi2Status status = fmi2OK;
    if (!check_vrs(c, function, vr, nvr, type, &status)) return status;
    if (nvr > 0 && !out) return fail(c, fmi2Error, "%s: argument value must not be NULL", function);
    if (nvr == 0) return fmi2OK;
    return settle(c, backend_get_values(c, type, vr, nvr, out));
}

static fmi2Status set_other(Instance *c, const char *function, char type, const fmi2ValueReference vr[], size_t nvr,
                            const void *in) {
    fmi2Status status = fmi2OK;
    int all_inputs;
    if (!check_vrs(c, function, vr, nvr, type, &status)) return status;
    if (nvr > 0 && !in) return fail(c, fmi2Error, "%s: argument value must not be NULL", function);
    if (!check_settable(c, function, vr, nvr, &all_inputs, &status)) return status;
    for (size_t i = 0; i < nvr; i++) {
        if (type == 'S' && !((const fmi2String *)in)[i])
            return fail(c, fmi2Error, "%s: the value of value reference %u is NULL", function, vr[i]);
        if (type == 'B' && ((const int *)in)[i] != 0 && ((const int *)in)[i] != 1)
            return fail(c, fmi2Error, "%s: value %d for value reference %u is neither fmi2True nor fmi2False",
                        function, ((const int *)in)[i], vr[i]);
    }
    if (nvr == 0) return fmi2OK;
    int code = backend_set_values(c, type, vr, nvr, in);
    c->outputs_stale = 1;
    return settle(c, code);
}

FMI2_EXPORT fmi2Status fmi2GetInteger(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                      fmi2Integer value[]) {
    BEGIN("fmi2GetInteger", GETTABLE);
    return get_other(c, "fmi2GetInteger", 'I', vr, nvr, value);
}
FMI2_EXPORT fmi2Status fmi2GetBoolean(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                      fmi2Boolean value[]) {
    BEGIN("fmi2GetBoolean", GETTABLE);
    return get_other(c, "fmi2GetBoolean", 'B', vr, nvr, value);
}
FMI2_EXPORT fmi2Status fmi2GetString(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                     fmi2String value[]) {
    BEGIN("fmi2GetString", GETTABLE);
    return get_other(c, "fmi2GetString", 'S', vr, nvr, value);
}
FMI2_EXPORT fmi2Status fmi2SetInteger(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                      const fmi2Integer value[]) {
    BEGIN("fmi2SetInteger", SETTABLE);
    return set_other(c, "fmi2SetInteger", 'I', vr, nvr, value);
}
FMI2_EXPORT fmi2Status fmi2SetBoolean(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                      const fmi2Boolean value[]) {
    BEGIN("fmi2SetBoolean", SETTABLE);
    return set_other(c, "fmi2SetBoolean", 'B', vr, nvr, value);
}
FMI2_EXPORT fmi2Status fmi2SetString(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                     const fmi2String value[]) {
    BEGIN("fmi2SetString", SETTABLE);
    return set_other(c, "fmi2SetString", 'S', vr, nvr, value);
}

/* ---- stepping ------------------------------------------------------------------------------ */
FMI2_EXPORT fmi2Status fmi2DoStep(fmi2Component component, fmi2Real currentCommunicationPoint,
                                  fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    BEGIN("fmi2DoStep", IN(S_STEP_COMPLETE));
    double t = currentCommunicationPoint, h = communicationStepSize;
    if (!(h > 0.0) || !isfinite(h))
        return fail(c, fmi2Error, "fmi2DoStep: communicationStepSize %g must be positive and finite", h);
    if (!isfinite(t) || fabs(t - c->time) > 1e-9 * fmax(1.0, fabs(c->time)))
        return fail(c, fmi2Error, "fmi2DoStep: currentCommunicationPoint %.17g is not the FMU's time %.17g", t,
                    c->time);
    /* refused before any change (the instance stays in stepComplete and steps once it can) */
    int bad = first_bad_input(c);
    if (bad >= 0) {
        unsigned vr = c->inputs[bad];
        layer_log(c, fmi2Error, "fmi2DoStep at t = %g refused: input %s = %g is not finite", t, var_name(c, vr),
              c->values[vr]);
        return settle(c, A_STEP_FAILED);
    }
    if (c->feedthrough && c->outputs_stale) { /* the outputs the step holds, for these inputs */
        int code = refresh(c, "fmi2DoStep");
        if (code == A_DISCARD) {
            layer_log(c, fmi2Error, "fmi2DoStep at t = %g refused: the outputs cannot be computed for these inputs", t);
            return settle(c, A_STEP_FAILED);
        }
        if (code > A_WARNING) return settle(c, code);
    }
    int code = backend_do_step(c, t, h, c->inputs_changed);
    if (code == A_ERROR) code = A_STEP_FAILED; /* an error in doStep: fmi2Discard, stepFailed */
    if (code <= A_WARNING && !c->feedthrough) {   /* the model computed the new outputs */
        double v;
        int k = keep_outputs_finite(c, &v);
        if (k >= 0) {
            layer_log(c, fmi2Error, "fmi2DoStep at t = %g failed: output %s would be %g", t, var_name(c, c->outputs[k]), v);
            code = A_STEP_FAILED;
        }
    }
    if (code <= A_WARNING) {
        c->time = t + h;
        c->inputs_changed = 0;
        c->outputs_stale = c->feedthrough;
    }
    if (code == A_DISCARD) code = A_STEP_FAILED; /* fmi2Discard from fmi2DoStep: stepFailed (FMI 2.0 sec. 4.2.4) */
    return settle(c, code);
}

FMI2_EXPORT fmi2Status fmi2CancelStep(fmi2Component component) {
    BEGIN("fmi2CancelStep", 0u); /* doStep never runs asynchronously: there is no step to cancel */
    return fmi2Error;
}

static fmi2Status status_query(fmi2Component component, const char *function, const void *value) {
    BEGIN(function, IN(S_STEP_COMPLETE) | IN(S_STEP_FAILED) | IN(S_TERMINATED));
    NOT_NULL(function, value);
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
    return fail(c, fmi2Error, "fmi2SetRealInputDerivatives: not supported (canInterpolateInputs = false)");
}
FMI2_EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component component, const fmi2ValueReference vr[],
                                                    size_t nvr, const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    BEGIN("fmi2GetRealOutputDerivatives", ANY_BUT_FATAL);
    return fail(c, fmi2Error, "fmi2GetRealOutputDerivatives: not supported (maxOutputDerivativeOrder = 0)");
}
FMI2_EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component component, const fmi2ValueReference vUnknown_ref[],
                                                    size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                                    size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    BEGIN("fmi2GetDirectionalDerivative", ANY_BUT_FATAL);
    return fail(c, fmi2Error, "fmi2GetDirectionalDerivative: not supported (providesDirectionalDerivative = false)");
}

/* ---- FMU states ---------------------------------------------------------------------------- */
static uint64_t fnv1a(const unsigned char *p, size_t n) {
    uint64_t h = 1469598103934665603ULL;
    for (size_t i = 0; i < n; i++) h = (h ^ p[i]) * 1099511628211ULL;
    return h;
}

static SavedState *own_state(Instance *c, fmi2FMUstate s) {
    for (SavedState *i = c->states; i; i = i->next)
        if ((void *)i == s) return i;
    return NULL;
}

/* Is this serialized state one of this FMU's (magic, version, GUID, size, checksum)? */
static const char *foreign(const Instance *c, const unsigned char *bytes, size_t size) {
    StateHeader h;
    if (size < sizeof h) return "it is shorter than a state header";
    memcpy(&h, bytes, sizeof h);
    if (memcmp(h.magic, STATE_MAGIC, 8) != 0) return "it is not a dmp-cosim FMU state";
    if (h.version != STATE_VERSION) return "it is of another state format version";
    if (strncmp(h.guid, c->config.guid, GUID_CHARS) != 0) return "it belongs to another FMU (GUID)";
    if (h.payload_size != size - sizeof h) return "its size does not match its header";
    if (h.checksum != fnv1a(bytes + sizeof h, size - sizeof h)) return "its checksum does not match";
    if (h.state > S_ERROR) return "its instance state is invalid";
    return NULL;
}

/* Store serialized bytes (owned from here on) in ``target``, or in a new state of the instance. */
static fmi2Status keep_state(Instance *c, const char *function, SavedState *target, unsigned char *bytes, size_t size,
                             fmi2FMUstate *FMUstate) {
    if (!target) {
        target = calloc(1, sizeof *target);
        if (!target) {
            free(bytes);
            return fail(c, fmi2Error, "%s: out of memory", function);
        }
        target->next = c->states;
        c->states = target;
    } else free(target->bytes);
    target->bytes = bytes;
    target->size = size;
    *FMUstate = target;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetFMUstate(fmi2Component component, fmi2FMUstate *FMUstate) {
    BEGIN("fmi2GetFMUstate", ANY_BUT_FATAL);
    NOT_NULL("fmi2GetFMUstate", FMUstate);
    SavedState *target = NULL;
    if (*FMUstate) {
        target = own_state(c, *FMUstate);
        if (!target) return fail(c, fmi2Error, "fmi2GetFMUstate: *FMUstate is not a state of this instance");
    }
    unsigned char *payload = NULL;
    size_t n = 0;
    int code = backend_get_state(c, &payload, &n);
    if (code > A_WARNING) {
        free(payload);
        return settle(c, code);
    }
    size_t size = sizeof(StateHeader) + n;
    unsigned char *bytes = malloc(size);
    if (!bytes) { free(payload); return fail(c, fmi2Error, "fmi2GetFMUstate: out of memory"); }
    StateHeader h;
    memset(&h, 0, sizeof h);
    memcpy(h.magic, STATE_MAGIC, 8);
    h.version = STATE_VERSION;
    h.state = (uint32_t)c->state;
    snprintf(h.guid, GUID_CHARS, "%s", c->config.guid);
    h.time = c->time;
    h.payload_size = (uint64_t)n;
    if (n) memcpy(bytes + sizeof h, payload, n);
    free(payload);
    h.checksum = fnv1a(bytes + sizeof h, n);
    memcpy(bytes, &h, sizeof h);
    return keep_state(c, "fmi2GetFMUstate", target, bytes, size, FMUstate);
}

static fmi2Status restore(Instance *c, const char *function, const unsigned char *bytes, size_t size) {
    const char *why = foreign(c, bytes, size);
    if (why) return fail(c, fmi2Error, "%s: refused: %s", function, why);
    StateHeader h;
    memcpy(&h, bytes, sizeof h);
    int code = backend_set_state(c, bytes + sizeof h, (size_t)h.payload_size);
    if (code <= A_WARNING) {
        attached(c);
        c->state = (State)h.state;
        c->time = h.time;
        c->outputs_stale = 1;
        c->inputs_changed = 1;
    }
    return settle(c, code);
}

FMI2_EXPORT fmi2Status fmi2SetFMUstate(fmi2Component component, fmi2FMUstate FMUstate) {
    BEGIN("fmi2SetFMUstate", ANY_BUT_FATAL);
    SavedState *s = own_state(c, FMUstate);
    if (!s) return fail(c, fmi2Error, "fmi2SetFMUstate: FMUstate is not a state of this instance");
    return restore(c, "fmi2SetFMUstate", s->bytes, s->size);
}

FMI2_EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component component, fmi2FMUstate *FMUstate) {
    BEGIN("fmi2FreeFMUstate", ANY_BUT_FATAL);
    NOT_NULL("fmi2FreeFMUstate", FMUstate);
    if (!*FMUstate) return fmi2OK;
    for (SavedState **p = &c->states; *p; p = &(*p)->next) {
        if ((void *)*p == *FMUstate) {
            SavedState *s = *p;
            *p = s->next;
            free(s->bytes);
            free(s);
            *FMUstate = NULL;
            return fmi2OK;
        }
    }
    return fail(c, fmi2Error, "fmi2FreeFMUstate: *FMUstate is not a state of this instance");
}

FMI2_EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component component, fmi2FMUstate FMUstate, size_t *size) {
    BEGIN("fmi2SerializedFMUstateSize", ANY_BUT_FATAL);
    NOT_NULL("fmi2SerializedFMUstateSize", size);
    SavedState *s = own_state(c, FMUstate);
    if (!s) return fail(c, fmi2Error, "fmi2SerializedFMUstateSize: FMUstate is not a state of this instance");
    *size = s->size;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component component, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                             size_t size) {
    BEGIN("fmi2SerializeFMUstate", ANY_BUT_FATAL);
    NOT_NULL("fmi2SerializeFMUstate", serializedState);
    SavedState *s = own_state(c, FMUstate);
    if (!s) return fail(c, fmi2Error, "fmi2SerializeFMUstate: FMUstate is not a state of this instance");
    if (size < s->size)
        return fail(c, fmi2Error, "fmi2SerializeFMUstate: buffer of %zu bytes, the state needs %zu", size, s->size);
    memcpy(serializedState, s->bytes, s->size);
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component component, const fmi2Byte serializedState[], size_t size,
                                               fmi2FMUstate *FMUstate) {
    BEGIN("fmi2DeSerializeFMUstate", ANY_BUT_FATAL);
    NOT_NULL("fmi2DeSerializeFMUstate", serializedState);
    NOT_NULL("fmi2DeSerializeFMUstate", FMUstate);
    const char *why = foreign(c, (const unsigned char *)serializedState, size);
    if (why) return fail(c, fmi2Error, "fmi2DeSerializeFMUstate: refused: %s", why);
    SavedState *s = NULL;
    if (*FMUstate) {
        s = own_state(c, *FMUstate);
        if (!s) return fail(c, fmi2Error, "fmi2DeSerializeFMUstate: *FMUstate is not a state of this instance");
    }
    unsigned char *bytes = malloc(size);
    if (!bytes) return fail(c, fmi2Error, "fmi2DeSerializeFMUstate: out of memory");
    memcpy(bytes, serializedState, size);
    return keep_state(c, "fmi2DeSerializeFMUstate", s, bytes, size, FMUstate);
}
