/* dmp-cosim's FMI layer, the part that faces FMI and is the same in both standards: the binary of every
 * dmp-cosim FMU is this file, one entry file (fmi2_entry.c: FMI 2.0; fmi3_entry.c: FMI 3.0) and one backend
 * (layer.h): the Python slave (backend_python.c, the pythonfmu flavour) or the native C model
 * (backend_native.c, the standalone flavour). Both flavours and both standards therefore pass through the
 * same checks. The entry files say which calls each state allows (their standard's state table) and turn
 * their arguments into the calls below; this file does the rest:
 *
 * - the state machine's moves: a call that is illegal in the instance's state returns Error and logs
 *   "<function>: not allowed in state S"; Error moves the instance to the error state, Fatal to the
 *   fatal state (every later call Fatal, no memory touched);
 * - value references and types checked against the variable table (backend_read_config), the GUID /
 *   instantiation token and the resource location checked at instantiate, fixed parameters refused after
 *   initialization, outputs never settable, Booleans 0 or 1;
 * - Real inputs written straight into the model's value array (no backend call per set), one
 *   backend call per doStep and, with direct feedthrough, one per get after new inputs;
 * - never a NaN for the host: non-finite start values are refused at ExitInitializationMode,
 *   non-finite inputs refuse the step (Discard), non-finite outputs are replaced by the last finite
 *   ones and answered Warning from a get, Discard from doStep. After a discarded step the instance can
 *   be read, restored (SetFMUState), reset or terminated; doStep and the setters are refused;
 * - FMU states serialized with a header (magic, version, GUID, size, checksum), foreign or
 *   corrupt states refused.
 *
 * Error messages (status >= Error) reach the logger even when logging is off.
 * No exit-time code: a host that exits, with or without FreeInstance, exits cleanly.
 */
#ifndef _WIN32
#define _GNU_SOURCE
#endif
#include <ctype.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "layer.h"
#include "platform.h"

#define STATE_MAGIC "DMPCOSIM"
#define STATE_VERSION 1u

/* the states by their standard's names (FMI 2.0 sec. 4.2.4, FMI 3.0 sec. 4.2) */
static const char *STATE_NAMES[2][7] = {
    {"instantiated", "initializationMode", "stepComplete", "stepFailed", "terminated", "error", "fatal"},
    {"Instantiated", "InitializationMode", "StepMode", "StepMode after a discarded step", "Terminated",
     "Terminated (after an error)", "fatal"}};

const char *layer_state_name(const Instance *c) { return STATE_NAMES[c->standard == 3][c->state]; }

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

static int blank(const char *text) {
    if (!text) return 1;
    for (; *text; text++)
        if (!isspace((unsigned char)*text)) return 0;
    return 1;
}

/* ---- logging ------------------------------------------------------------------------------- */
static void emit(Instance *c, fmi2Status status, const char *category, const char *text) {
    if (!c) return;
    if (!c->sink || (c->standard == 3 && !c->logging_on)) {
        /* FMI 3.0 sec. 2.3.1: with loggingOn = false the logger must not be called, with logMessage = NULL it
         * cannot be: errors go to stderr */
        if (status >= fmi2Error) {
            fprintf(stderr, "dmp-cosim FMU %s: %s\n", c->name ? c->name : "", text);
            fflush(stderr);
        }
        return;
    }
    if (status < fmi2Error) { /* errors always reach the logger (FMI 2.0 sec. 2.1.5, FMI 3.0 sec. 2.3.1) */
        if (!c->logging_on) return;
        unsigned bit = 0;
        for (unsigned i = 0; i < N_CATEGORIES; i++)
            if (strcmp(category, CATEGORIES[i]) == 0) bit = 1u << i;
        if (c->categories && !(c->categories & (bit | (1u << 4)))) return;
    }
    c->sink(c, status, category, text);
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
    if (!probe->sink || (probe->standard == 3 && !probe->logging_on)) return; /* emit wrote it to stderr */
    fprintf(stderr, "dmp-cosim FMU %s: %s\n", probe->name ? probe->name : "", text);
    fflush(stderr);
}

/* Error moves the instance to the error state, Fatal to the fatal state. */
fmi2Status layer_fail(Instance *c, fmi2Status status, const char *fmt, ...) {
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

/* Every entry point begins here: a live instance in an allowed state (a set of IN(state)), or a status
 * to return. ``function`` is the entry point's name, in every message of the call (c->function). */
int layer_begin(void *component, const char *function, unsigned allowed, Instance **out, fmi2Status *status) {
    Instance *c = live(component);
    *out = c;
    if (!c) { *status = fmi2Error; return 0; }
    c->function = function;
    if (c->state == S_FATAL || !backend_usable()) {
        c->state = S_FATAL;
        *status = fmi2Fatal;
        return 0;
    }
    if (!(allowed & IN(c->state))) {
        *status = layer_fail(c, fmi2Error, "%s: not allowed in state %s", function, layer_state_name(c));
        return 0;
    }
    return 1;
}

#define NOT_NULL(F, P)                                                                         \
    if (!(P)) return layer_fail(c, fmi2Error, "%s: argument %s must not be NULL", F, #P);

int layer_declare_array(Config *cfg, unsigned first, unsigned count) {
    if (count < 1 || first + count > cfg->n_vars || cfg->vars[first].count != 1) return 0;
    VarInfo head = cfg->vars[first];
    for (unsigned k = 1; k < count; k++) {
        VarInfo v = cfg->vars[first + k];
        if (v.type != head.type || v.causality != head.causality || v.variability != head.variability ||
            v.count != 1)
            return 0;
    }
    cfg->vars[first].count = count;
    for (unsigned k = 1; k < count; k++) cfg->vars[first + k].count = 0;
    return 1;
}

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
    c->scratch_vrs = calloc(cfg->n_vars + 1, sizeof(unsigned));
    c->scratch_ints = calloc(cfg->n_vars + 1, sizeof(int));
    if (!c->inputs || !c->outputs || !c->last_outputs || !c->scratch_vrs || !c->scratch_ints) return 0;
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
    free(c->scratch_vrs);
    free(c->scratch_ints);
    c->magic = 0;
    void (*release_memory)(void *) = c->release_memory;
    if (release_memory) release_memory(c);
    else free(c);
}

Instance *layer_instantiate(const LayerHost *host, const char *instance_name, const char *token,
                            const char *token_word, const char *resource_location, int visible, int logging_on) {
    Instance probe;
    memset(&probe, 0, sizeof probe);
    probe.standard = host->standard;
    probe.environment = host->environment;
    probe.logger = host->logger;
    probe.sink = host->sink;
    probe.name = (char *)(instance_name ? instance_name : "");
    probe.logging_on = logging_on != 0;
    const char *F = host->function;
    char folder[2048], why[MESSAGE_CHARS];
    if (blank(instance_name)) { /* FMI 2.0 sec. 2.1.5, FMI 3.0 sec. 2.3.1: at least one non-white-space character */
        instantiate_failed(&probe, "%s: instanceName must not be empty or blank", F);
        return NULL;
    }
    if (host->refusal) { instantiate_failed(&probe, "%s: %s", F, host->refusal); return NULL; }
    if (!resource_location || !resource_folder(resource_location, folder, sizeof folder)) {
        instantiate_failed(&probe, "%s: resource location '%s' is not an existing folder (%s)", F,
                           resource_location ? resource_location : "(NULL)",
                           host->standard == 3 ? "an absolute path" : "a file: URI");
        return NULL;
    }
    Config cfg;
    memset(&cfg, 0, sizeof cfg);
    if (!backend_read_config(folder, &cfg, why, sizeof why)) {
        instantiate_failed(&probe, "%s: %s (resource location '%s')", F, why, resource_location);
        return NULL;
    }
    if (!token || strcmp(token, cfg.guid) != 0) {
        instantiate_failed(&probe, "%s: %s '%s' is not this FMU's '%s'", F, token_word, token ? token : "(NULL)",
                           cfg.guid);
        layer_free_config(&cfg);
        return NULL;
    }
    Instance *c = host->allocate ? host->allocate(1, sizeof(Instance)) : calloc(1, sizeof(Instance));
    if (!c) { layer_free_config(&cfg); return NULL; }
    memset(c, 0, sizeof *c);
    c->standard = host->standard;
    c->environment = host->environment;
    c->logger = host->logger;
    c->sink = host->sink;
    c->release_memory = host->allocate ? host->release : free;
    c->function = F;
    c->name = copy_text(instance_name);
    c->config = cfg;
    c->logging_on = logging_on != 0;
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

void layer_free_instance(void *component) {
    Instance *c = live(component);
    if (!c) return;
    layer_lock(&registry_lock);
    for (Instance **p = &registry; *p; p = &(*p)->next)
        if (*p == c) { *p = c->next; break; }
    layer_unlock(&registry_lock);
    backend_free(c);
    release(c);
}

fmi2Status layer_set_debug_logging(Instance *c, int logging_on, size_t n_categories, const char *const categories[]) {
    const char *F = c->function;
    if (n_categories > 0 && !categories) return layer_fail(c, fmi2Error, "%s: categories must not be NULL", F);
    unsigned mask = 0;
    for (size_t i = 0; i < n_categories; i++) {
        unsigned bit = 0;
        for (unsigned k = 0; k < N_CATEGORIES; k++)
            if (categories[i] && !strcmp(categories[i], CATEGORIES[k])) bit = 1u << k;
        if (!bit)
            return layer_fail(c, fmi2Error, "%s: unknown log category '%s'", F, categories[i] ? categories[i] : "(NULL)");
        mask |= bit;
    }
    c->logging_on = logging_on != 0;
    c->categories = mask;
    return fmi2OK;
}

static int refresh(Instance *c, const char *function);

/* ---- the life cycle ------------------------------------------------------------------------ */
fmi2Status layer_setup_experiment(Instance *c, int toleranceDefined, double tolerance, double startTime,
                                  int stopTimeDefined, double stopTime) {
    const char *F = c->function;
    if (!isfinite(startTime)) return layer_fail(c, fmi2Error, "%s: startTime %g is not finite", F, startTime);
    if (stopTimeDefined && !(stopTime >= startTime))
        return layer_fail(c, fmi2Error, "%s: stopTime %g is before startTime %g", F, stopTime, startTime);
    int code = backend_setup_experiment(c, startTime, stopTimeDefined ? stopTime : NAN, toleranceDefined ? tolerance : NAN);
    c->outputs_stale = 1;
    fmi2Status s = settle(c, code);
    if (s <= fmi2Warning) {
        c->time = startTime;
        c->stop_defined = stopTimeDefined != 0;
        c->stop_time = stopTime;
    }
    return s;
}

fmi2Status layer_enter_initialization(Instance *c) {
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
            layer_log(c, fmi2Error, "%s: %s %s = %g is not finite", c->function,
                      causality == 'p' ? "parameter" : "input", var_name(c, vr), value);
            return 0;
        }
        if (largest && (*largest == (unsigned)-1 || fabs(value) > fabs(c->values[*largest]))) *largest = vr;
    }
    return 1;
}

fmi2Status layer_exit_initialization(Instance *c) {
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
    code = refresh(c, c->function);
    if (code == A_DISCARD) {
        if (largest != (unsigned)-1)
            layer_log(c, fmi2Error,
                      "%s: the initial outputs are not finite for these start values "
                      "(the largest in magnitude: %s = %g)",
                      c->function, var_name(c, largest), c->values[largest]);
        else
            layer_log(c, fmi2Error, "%s: the initial outputs are not finite", c->function);
        c->state = S_ERROR;
        return fmi2Error;
    }
    return (code == A_OK || code == A_WARNING) ? s : settle(c, code);
}

fmi2Status layer_terminate(Instance *c) {
    fmi2Status s = settle(c, backend_terminate(c));
    if (s <= fmi2Warning) c->state = S_TERMINATED;
    return s;
}

fmi2Status layer_reset(Instance *c) {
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
static const char *TYPE_NAMES[2][4] = {{"Real", "Integer", "Boolean", "String"},
                                       {"Float64", "Int32", "Boolean", "String"}};

static int type_index(char t) { return (int)(strchr(TYPE_CODES, t) - TYPE_CODES); }

/* Check value references of a get or set: known, of the function's type. */
static int check_vrs(Instance *c, const char *function, const fmi2ValueReference vr[], size_t nvr, char type,
                     fmi2Status *status) {
    if (nvr > 0 && !vr) { *status = layer_fail(c, fmi2Error, "%s: argument vr must not be NULL", function); return 0; }
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= c->config.n_vars || !c->config.vars[vr[i]].type) {
            *status = layer_fail(c, fmi2Error, "%s: value reference %u does not exist (this FMU has 0..%u)", function,
                           vr[i], c->config.n_vars ? c->config.n_vars - 1 : 0);
            return 0;
        }
        char t = c->config.vars[vr[i]].type;
        if (t != type) {
            *status = layer_fail(c, fmi2Error, "%s: value reference %u is a %s variable, not a %s", function, vr[i],
                                 TYPE_NAMES[c->standard == 3][type_index(t)],
                                 TYPE_NAMES[c->standard == 3][type_index(type)]);
            return 0;
        }
    }
    return 1;
}

/* May this variable be set in the instance's state (FMI 2.0 CS state table, fmi2SetXXX; FMI 3.0 sec. 2.2.4,
 * the same rules for the variables this FMU has)? */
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
        return c->standard == 3 ? "a fixed parameter, settable only before fmi3ExitInitializationMode"
                                : "a fixed parameter, settable only before fmi2ExitInitializationMode";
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
            *status = layer_fail(c, fmi2Error, "%s: value reference %u (%s) is %s (state %s)", function, vr[i],
                                 var_name(c, vr[i]), why, layer_state_name(c));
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

/* Real values by FMI 2 (scalar) value reference: the entry file has expanded an FMI 3 array into its
 * elements' references. */
fmi2Status layer_get_real(Instance *c, const fmi2ValueReference vr[], size_t nvr, double value[]) {
    const char *F = c->function;
    fmi2Status status = fmi2OK;
    if (!check_vrs(c, F, vr, nvr, 'R', &status)) return status;
    if (nvr > 0 && !value) return layer_fail(c, fmi2Error, "%s: argument value must not be NULL", F);
    if (c->outputs_stale && c->state != S_ERROR) {
        int code = refresh(c, F);
        /* outputs that cannot be computed for these inputs: the last ones, and Warning (FMI 2.0
         * sec. 2.1.3 allows fmi2Discard from fmi2GetReal in Model Exchange only; FMI 3.0 sec. 2.2.3
         * gives Discard no meaning for a get) */
        if (code == A_DISCARD) status = fmi2Warning;
        else if (code != A_OK && code != A_WARNING) return settle(c, code);
    }
    const double *values = c->values;
    for (size_t i = 0; i < nvr; i++) value[i] = values[vr[i]];
    return status;
}

fmi2Status layer_set_real(Instance *c, const fmi2ValueReference vr[], size_t nvr, const double value[]) {
    const char *F = c->function;
    fmi2Status status = fmi2OK;
    int all_inputs;
    if (!check_vrs(c, F, vr, nvr, 'R', &status)) return status;
    if (nvr > 0 && !value) return layer_fail(c, fmi2Error, "%s: argument value must not be NULL", F);
    if (!check_settable(c, F, vr, nvr, &all_inputs, &status)) return status;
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

/* Integer, Boolean (int 0/1) and String values go through the backend (parameters: not on the hot path). */
fmi2Status layer_get_other(Instance *c, char type, const fmi2ValueReference vr[], size_t nvr, void *out) {
    const char *F = c->function;
    fmi2Status status = fmi2OK;
    if (!check_vrs(c, F, vr, nvr, type, &status)) return status;
    if (nvr > 0 && !out) return layer_fail(c, fmi2Error, "%s: argument value must not be NULL", F);
    if (nvr == 0) return fmi2OK;
    return settle(c, backend_get_values(c, type, vr, nvr, out));
}

fmi2Status layer_set_other(Instance *c, char type, const fmi2ValueReference vr[], size_t nvr, const void *in) {
    const char *F = c->function;
    fmi2Status status = fmi2OK;
    int all_inputs;
    if (!check_vrs(c, F, vr, nvr, type, &status)) return status;
    if (nvr > 0 && !in) return layer_fail(c, fmi2Error, "%s: argument value must not be NULL", F);
    if (!check_settable(c, F, vr, nvr, &all_inputs, &status)) return status;
    for (size_t i = 0; i < nvr; i++) {
        if (type == 'S' && !((const fmi2String *)in)[i])
            return layer_fail(c, fmi2Error, "%s: the value of %s is NULL", F, var_name(c, vr[i]));
        if (type == 'B' && ((const int *)in)[i] != 0 && ((const int *)in)[i] != 1)
            return layer_fail(c, fmi2Error, "%s: value %d for value reference %u is neither fmi2True nor fmi2False",
                              F, ((const int *)in)[i], vr[i]);
    }
    if (nvr == 0) return fmi2OK;
    int code = backend_set_values(c, type, vr, nvr, in);
    c->outputs_stale = 1;
    return settle(c, code);
}

/* ---- stepping ------------------------------------------------------------------------------ */
/* One communication step over [t, t + h]. A step that cannot be made answers Discard and puts the
 * instance in S_STEP_FAILED (the entry file says what that means in its standard). */
fmi2Status layer_do_step(Instance *c, double t, double h) {
    const char *F = c->function;
    /* a step refused before any change: logged as an error in FMI 2.0 (so that it is seen with logging off),
     * with the status it returns in FMI 3.0 (sec. 2.3.1) */
    fmi2Status refused = c->standard == 3 ? fmi2Discard : fmi2Error;
    c->step_unchanged = 0;
    if (!(h > 0.0) || !isfinite(h))
        return layer_fail(c, fmi2Error, "%s: communicationStepSize %g must be positive and finite", F, h);
    if (c->standard == 3 && c->stop_defined && t + h > c->stop_time + 1e-9 * fmax(1.0, fabs(c->stop_time)))
        return layer_fail(c, fmi2Error, "%s: the step to %.17g goes past stopTime %.17g (FMI 3.0 sec. 2.3.2)", F,
                          t + h, c->stop_time);
    if (!isfinite(t) || fabs(t - c->time) > 1e-9 * fmax(1.0, fabs(c->time)))
        return layer_fail(c, fmi2Error, "%s: currentCommunicationPoint %.17g is not the FMU's time %.17g", F, t,
                          c->time);
    /* refused before any change (the instance stays in stepComplete and steps once it can) */
    int bad = first_bad_input(c);
    if (bad >= 0) {
        unsigned vr = c->inputs[bad];
        layer_log(c, refused, "%s at t = %g refused: input %s = %g is not finite", F, t, var_name(c, vr),
              c->values[vr]);
        c->step_unchanged = 1;
        return settle(c, A_STEP_FAILED);
    }
    if (c->feedthrough && c->outputs_stale) { /* the outputs the step holds, for these inputs */
        int code = refresh(c, F);
        if (code == A_DISCARD) {
            layer_log(c, refused, "%s at t = %g refused: the outputs cannot be computed for these inputs", F,
                      t);
            c->step_unchanged = 1;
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
            layer_log(c, fmi2Error, "%s at t = %g failed: output %s would be %g", F, t, var_name(c, c->outputs[k]), v);
            code = A_STEP_FAILED;
        }
    }
    if (code <= A_WARNING) {
        c->time = t + h;
        c->inputs_changed = 0;
        c->outputs_stale = c->feedthrough;
    }
    if (code == A_DISCARD) { /* the model refused the step before it changed anything (a backend's Discard) */
        c->step_unchanged = 1;
        code = A_STEP_FAILED; /* Discard from doStep: stepFailed (FMI 2.0 sec. 4.2.4) */
    }
    return settle(c, code);
}

/* ---- FMU states ---------------------------------------------------------------------------- */
static uint64_t fnv1a(const unsigned char *p, size_t n) {
    uint64_t h = 1469598103934665603ULL;
    for (size_t i = 0; i < n; i++) h = (h ^ p[i]) * 1099511628211ULL;
    return h;
}

static SavedState *own_state(Instance *c, void *s) {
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
                             void **FMUstate) {
    if (!target) {
        target = calloc(1, sizeof *target);
        if (!target) {
            free(bytes);
            return layer_fail(c, fmi2Error, "%s: out of memory", function);
        }
        target->next = c->states;
        c->states = target;
    } else free(target->bytes);
    target->bytes = bytes;
    target->size = size;
    *FMUstate = target;
    return fmi2OK;
}

fmi2Status layer_get_state(Instance *c, void **FMUstate) {
    const char *F = c->function;
    NOT_NULL(F, FMUstate);
    SavedState *target = NULL;
    if (*FMUstate) {
        target = own_state(c, *FMUstate);
        if (!target) return layer_fail(c, fmi2Error, "%s: *FMUstate is not a state of this instance", F);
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
    if (!bytes) { free(payload); return layer_fail(c, fmi2Error, "%s: out of memory", F); }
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
    return keep_state(c, F, target, bytes, size, FMUstate);
}

static fmi2Status restore(Instance *c, const char *function, const unsigned char *bytes, size_t size) {
    const char *why = foreign(c, bytes, size);
    if (why) return layer_fail(c, fmi2Error, "%s: refused: %s", function, why);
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

fmi2Status layer_set_state(Instance *c, void *FMUstate) {
    const char *F = c->function;
    SavedState *s = own_state(c, FMUstate);
    if (!s) return layer_fail(c, fmi2Error, "%s: FMUstate is not a state of this instance", F);
    return restore(c, F, s->bytes, s->size);
}

fmi2Status layer_free_state(Instance *c, void **FMUstate) {
    const char *F = c->function;
    NOT_NULL(F, FMUstate);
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
    return layer_fail(c, fmi2Error, "%s: *FMUstate is not a state of this instance", F);
}

fmi2Status layer_state_size(Instance *c, void *FMUstate, size_t *size) {
    const char *F = c->function;
    NOT_NULL(F, size);
    SavedState *s = own_state(c, FMUstate);
    if (!s) return layer_fail(c, fmi2Error, "%s: FMUstate is not a state of this instance", F);
    *size = s->size;
    return fmi2OK;
}

fmi2Status layer_serialize_state(Instance *c, void *FMUstate, char serializedState[], size_t size) {
    const char *F = c->function;
    NOT_NULL(F, serializedState);
    SavedState *s = own_state(c, FMUstate);
    if (!s) return layer_fail(c, fmi2Error, "%s: FMUstate is not a state of this instance", F);
    if (size < s->size)
        return layer_fail(c, fmi2Error, "%s: buffer of %zu bytes, the state needs %zu", F, size, s->size);
    memcpy(serializedState, s->bytes, s->size);
    return fmi2OK;
}

fmi2Status layer_deserialize_state(Instance *c, const char serializedState[], size_t size, void **FMUstate) {
    const char *F = c->function;
    NOT_NULL(F, serializedState);
    NOT_NULL(F, FMUstate);
    const char *why = foreign(c, (const unsigned char *)serializedState, size);
    if (why) return layer_fail(c, fmi2Error, "%s: refused: %s", F, why);
    SavedState *s = NULL;
    if (*FMUstate) {
        s = own_state(c, *FMUstate);
        if (!s) return layer_fail(c, fmi2Error, "%s: *FMUstate is not a state of this instance", F);
    }
    unsigned char *bytes = malloc(size);
    if (!bytes) return layer_fail(c, fmi2Error, "%s: out of memory", F);
    memcpy(bytes, serializedState, size);
    return keep_state(c, F, s, bytes, size, FMUstate);
}
