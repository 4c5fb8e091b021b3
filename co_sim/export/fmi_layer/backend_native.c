/* The native backend of dmp-cosim's FMI layer (layer.h): the model behind the FMI functions
 * is C (the standalone flavour of every FMU), through the glue of fmu_sources/native/model.h.
 *
 * It does for a C model what the Python skin (fmu_sources/skins/skin.py) does for a numpy core,
 * with the same messages:
 * - the variable table, GUID and start values are compiled in (model_variables.c, generated
 *   from the declarations by co_sim/export/standalone.py);
 * - at exitInitializationMode every parameter is checked against its declaration (kind, min/max,
 *   exclusive bounds, choices: fmu_sources.interface.checks.check_value), then the model is built; a bad one
 *   is logged as "bad parameter: <name> must be <allowed>, got <value>" and answered fmi2Error;
 * - in Initialization Mode the outputs are computed from a provisional model (silently);
 * - tunable parameters set between steps rebuild the model with its state kept, or are refused
 *   with the old values kept;
 * - the FMU state is the values and the model's plain-old-data state, copied as bytes.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "layer.h"
#include "model.h"

#define FAILURE_CHARS 1024

/* The part of an instance that is its FMU state (followed by the model's core). */
typedef struct {
    double time;
    int built;        /* the core exists and is up to date with the parameters */
    int initializing; /* between enterInitializationMode and exitInitializationMode */
    char failed[FAILURE_CHARS]; /* sticky: bad parameters, a failed step */
    double real[MODEL_N_VARS];
    int integer[MODEL_N_VARS];
    char string[MODEL_N_STRINGS][STRING_CHARS];
} Values;

typedef struct {
    Instance *c;
    unsigned char *blob; /* Values, then model_core_size() bytes of core */
    size_t blob_size;
    Values *v;
    ModelIo io;
    int quiet; /* a provisional build: no warnings */
    char resources[2048];
} Native;

static Native *native(const Instance *c) { return (Native *)c->backend; }

/* ---- Python's repr of a number, for messages in the words of the numpy code -------------- */
static void repr_double(double x, char *out, size_t size) {
    if (isnan(x)) { snprintf(out, size, "nan"); return; }
    if (isinf(x)) { snprintf(out, size, x > 0 ? "inf" : "-inf"); return; }
    char digits[40];
    int precision = 1;
    for (; precision <= 17; precision++) { /* the shortest that reads back as x */
        snprintf(digits, sizeof digits, "%.*e", precision - 1, x);
        if (strtod(digits, NULL) == x) break;
    }
    int exponent = atoi(strchr(digits, 'e') + 1);
    if (exponent < -4 || exponent >= 16) {
        char mantissa[40];
        snprintf(mantissa, sizeof mantissa, "%.*s", (int)(strchr(digits, 'e') - digits), digits);
        snprintf(out, size, "%se%c%02d", mantissa, exponent < 0 ? '-' : '+', abs(exponent));
        return;
    }
    int decimals = precision - 1 - exponent;
    snprintf(out, size, "%.*f", decimals > 0 ? decimals : 0, x);
    if (decimals <= 0) strncat(out, ".0", size - strlen(out) - 1);
}

/* ---- the declared check of every parameter (fmu_sources.interface.checks.check_value) --------------- */
static int in_bounds(const ModelVariable *d, double x) {
    if (d->has_min && (d->min_exclusive ? x <= d->min : x < d->min)) return 0;
    if (d->has_max && (d->max_exclusive ? x >= d->max : x > d->max)) return 0;
    return 1;
}

static int is_choice(const char *choices, const char *value) {
    if (!choices[0]) return 1;
    for (const char *p = choices; *p; p += strlen(p) + 1)
        if (!strcmp(p, value)) return 1;
    return 0;
}

/* The first parameter that its declaration refuses, as "<name> must be <allowed>, got <value>". */
static int check_parameters(const Values *v, char *why, size_t why_size) {
    for (unsigned vr = 0; vr < MODEL_N_VARS; vr++) {
        const ModelVariable *d = &MODEL_VARIABLES[vr];
        if (d->causality != 'p') continue;
        char got[64];
        if (d->type == 'R') {
            double x = v->real[vr];
            if (isfinite(x) && in_bounds(d, x)) continue;
            repr_double(x, got, sizeof got);
        } else if (d->type == 'I') {
            if (in_bounds(d, (double)v->integer[vr])) continue;
            snprintf(got, sizeof got, "%d", v->integer[vr]);
        } else if (d->type == 'S') {
            const char *s = v->string[d->slot];
            if (is_choice(d->choices, s)) continue;
            snprintf(why, why_size, "%s must be %s, got '%s'", d->name, d->allowed, s);
            return 0;
        } else continue;
        snprintf(why, why_size, "%s must be %s, got %s", d->name, d->allowed, got);
        return 0;
    }
    return 1;
}

/* ---- the values ---------------------------------------------------------------------------- */
static void start_values(Native *n) {
    memset(n->blob, 0, n->blob_size);
    Values *v = n->v;
    for (unsigned vr = 0; vr < MODEL_N_VARS; vr++) {
        const ModelVariable *d = &MODEL_VARIABLES[vr];
        if (d->type == 'R') v->real[vr] = d->start;
        else if (d->type == 'I' || d->type == 'B') v->integer[vr] = (int)d->start;
        else if (d->type == 'S') snprintf(v->string[d->slot], STRING_CHARS, "%s", d->start_string);
    }
}

void model_warn(ModelIo *io, const char *fmt, ...) {
    Native *n = (Native *)io->host;
    if (n->quiet) return;
    char text[MESSAGE_CHARS];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    layer_log(n->c, fmi2Warning, "%s", text);
}

/* Check the parameters and build the core; quiet: no log (a provisional core). */
static int build(Native *n, int quiet) {
    char why[FAILURE_CHARS - 64];
    Values *v = n->v;
    n->quiet = quiet;
    memset(n->io.core, 0, n->blob_size - sizeof(Values));
    NativeStatus status = NATIVE_OK;
    why[0] = 0;
    if (!check_parameters(v, why, sizeof why)) status = NATIVE_REFUSED;
    else status = model_build(&n->io, why, sizeof why);
    n->quiet = 0;
    v->built = status == NATIVE_OK;
    if (quiet) return v->built;
    if (status == NATIVE_OK) {
        v->failed[0] = 0;
        return 1;
    }
    snprintf(v->failed, sizeof v->failed, "%s: %s",
             status == NATIVE_REFUSED ? "bad parameter" : "could not build the model", why);
    layer_log(n->c, fmi2Error, "%s", v->failed);
    return 0;
}

/* ---- the backend --------------------------------------------------------------------------- */
void backend_free_config(Config *cfg) { cfg->extra = NULL; }

int backend_read_config(const char *resources, Config *cfg, char *why, size_t why_size) {
    (void)resources;
    memset(cfg, 0, sizeof *cfg);
    snprintf(cfg->guid, sizeof cfg->guid, "%s", MODEL_GUID);
    cfg->n_vars = MODEL_N_VARS;
    cfg->vars = calloc(MODEL_N_VARS, sizeof(VarInfo));
    if (!cfg->vars) { snprintf(why, why_size, "out of memory"); return 0; }
    for (unsigned vr = 0; vr < MODEL_N_VARS; vr++) {
        const ModelVariable *d = &MODEL_VARIABLES[vr];
        size_t len = strlen(d->name) + 1;
        char *name = malloc(len);
        if (!name) { snprintf(why, why_size, "out of memory"); layer_free_config(cfg); return 0; }
        memcpy(name, d->name, len);
        cfg->vars[vr] = (VarInfo){d->type, d->causality, d->variability, d->initial, name, 1};
    }
    for (unsigned a = 0; a < MODEL_N_ARRAYS; a++)
        if (!layer_declare_array(cfg, MODEL_ARRAYS[a][0], MODEL_ARRAYS[a][1])) {
            snprintf(why, why_size, "the compiled variable table's array %u is not one", a);
            layer_free_config(cfg);
            return 0;
        }
    return 1;
}

int backend_usable(void) { return 1; }

int backend_instantiate(Instance *c, const char *resources, int visible, char *why, size_t why_size) {
    (void)visible;
    Native *n = calloc(1, sizeof *n);
    size_t blob_size = sizeof(Values) + model_core_size();
    unsigned char *blob = calloc(1, blob_size);
    if (!n || !blob) {
        free(n);
        free(blob);
        snprintf(why, why_size, "out of memory");
        return 0;
    }
    n->c = c;
    n->blob = blob;
    n->blob_size = blob_size;
    n->v = (Values *)blob;
    snprintf(n->resources, sizeof n->resources, "%s", resources);
    n->io = (ModelIo){n->v->real, n->v->integer, n->v->string, blob + sizeof(Values), n->resources, n};
    start_values(n);
    c->backend = n;
    c->values = n->v->real;
    c->feedthrough = MODEL_FEEDTHROUGH;
    return 1;
}

void backend_free(Instance *c) {
    Native *n = native(c);
    if (!n) return;
    free(n->blob);
    free(n);
    c->backend = NULL;
}

int backend_setup_experiment(Instance *c, double start, double stop, double tolerance) {
    (void)stop;
    (void)tolerance;
    native(c)->v->time = start;
    return A_OK;
}

int backend_enter_initialization(Instance *c) {
    native(c)->v->initializing = 1;
    return A_OK;
}

int backend_exit_initialization(Instance *c) {
    Native *n = native(c);
    n->v->initializing = 0;
    return build(n, 0) ? A_OK : A_ERROR;
}

int backend_terminate(Instance *c) {
    (void)c;
    return A_OK;
}

int backend_reset(Instance *c) {
    start_values(native(c));
    return A_OK;
}

int backend_refresh(Instance *c, int inputs_changed) {
    (void)inputs_changed;
    Native *n = native(c);
    Values *v = n->v;
    if (!v->built) {
        /* no model yet (bad parameters, reported at exitInitializationMode) */
        if (!(v->initializing && !v->failed[0] && build(n, 1))) return A_OK;
    }
    char why[MESSAGE_CHARS / 2];
    char t[64];
    if (model_outputs(&n->io, v->time, why, sizeof why) != NATIVE_OK) {
        repr_double(v->time, t, sizeof t);
        layer_log(c, fmi2Error, "outputs at t = %s: %s", t, why);
        return A_DISCARD;
    }
    return A_OK;
}

int backend_do_step(Instance *c, double t, double h, int inputs_changed) {
    (void)inputs_changed;
    Native *n = native(c);
    Values *v = n->v;
    char why[MESSAGE_CHARS / 2], at[64];
    if (!v->built || v->failed[0]) {
        repr_double(t, at, sizeof at);
        layer_log(c, fmi2Error, "doStep at t = %s refused: %s", at, v->failed[0] ? v->failed : "not initialized");
        return A_DISCARD;
    }
    NativeStatus status = model_step(&n->io, t, h, why, sizeof why);
    if (status == NATIVE_REFUSED) {
        repr_double(t, at, sizeof at);
        layer_log(c, fmi2Error, "doStep at t = %s refused: %s", at, why);
        return A_DISCARD;
    }
    if (status != NATIVE_OK) {
        repr_double(t, at, sizeof at); /* only on the way out: the shortest repr costs about a microsecond */
        snprintf(v->failed, sizeof v->failed, "doStep at t = %s failed: %s", at, why);
        layer_log(c, fmi2Error, "%s", v->failed);
        return A_STEP_FAILED;
    }
    v->time = t + h;
    if (!MODEL_FEEDTHROUGH && model_outputs(&n->io, v->time, why, sizeof why) != NATIVE_OK) {
        repr_double(t, at, sizeof at);
        snprintf(v->failed, sizeof v->failed, "outputs after the doStep at t = %s: %s", at, why);
        layer_log(c, fmi2Error, "%s", v->failed);
        return A_STEP_FAILED;
    }
    return A_OK;
}

static void store(Values *v, char type, const fmi2ValueReference *vr, size_t count, const void *values) {
    for (size_t i = 0; i < count; i++) {
        if (type == 'R') v->real[vr[i]] = ((const double *)values)[i];
        else if (type == 'S') snprintf(v->string[MODEL_VARIABLES[vr[i]].slot], STRING_CHARS, "%s", ((const fmi2String *)values)[i]);
        else v->integer[vr[i]] = ((const int *)values)[i];
    }
}

int backend_set_values(Instance *c, char type, const fmi2ValueReference *vr, size_t count, const void *values) {
    Native *n = native(c);
    Values *v = n->v;
    if (type == 'S')
        for (size_t i = 0; i < count; i++)
            if (strlen(((const fmi2String *)values)[i]) >= STRING_CHARS) {
                layer_log(c, fmi2Error, "%s: the value of %s is longer than %d characters", c->function,
                          MODEL_VARIABLES[vr[i]].name, STRING_CHARS - 1);
                return A_ERROR;
            }
    if (!v->built || v->initializing) {
        store(v, type, vr, count, values);
        if (v->initializing) v->built = 0; /* the provisional core is rebuilt from the new values when read */
        return A_OK;
    }
    /* after initialization (tunable parameters): the new values must make a model, else the old stay */
    unsigned char *old = malloc(n->blob_size);
    if (!old) {
        layer_log(c, fmi2Error, "%s: out of memory", c->function);
        return A_ERROR;
    }
    memcpy(old, n->blob, n->blob_size);
    store(v, type, vr, count, values);
    char why[FAILURE_CHARS - 64];
    NativeStatus status = check_parameters(v, why, sizeof why) ? NATIVE_OK : NATIVE_REFUSED;
    if (status == NATIVE_OK) {
        memset(n->io.core, 0, n->blob_size - sizeof(Values));
        status = model_retune(&n->io, old + sizeof(Values), why, sizeof why);
    }
    if (status != NATIVE_OK) {
        memcpy(n->blob, old, n->blob_size);
        free(old);
        layer_log(c, fmi2Error, "setReal refused, old value kept: %s", why);
        return A_ERROR;
    }
    free(old);
    return A_OK;
}

int backend_get_values(Instance *c, char type, const fmi2ValueReference *vr, size_t count, void *values) {
    Values *v = native(c)->v;
    if (type == 'S') {
        const char **texts = malloc(count * sizeof(char *));
        int ok = texts != NULL;
        for (size_t i = 0; ok && i < count; i++) texts[i] = v->string[MODEL_VARIABLES[vr[i]].slot];
        ok = ok && layer_keep_strings(c, texts, count, (fmi2String *)values);
        free(texts);
        if (!ok) {
            layer_log(c, fmi2Error, "%s: out of memory", c->function);
            return A_ERROR;
        }
        return A_OK;
    }
    for (size_t i = 0; i < count; i++) {
        int x = v->integer[vr[i]];
        ((int *)values)[i] = type == 'B' ? (x != 0) : x;
    }
    return A_OK;
}

int backend_get_state(Instance *c, unsigned char **payload, size_t *size) {
    Native *n = native(c);
    *payload = malloc(n->blob_size);
    if (!*payload) {
        layer_log(c, fmi2Error, "%s: out of memory", c->function);
        return A_ERROR;
    }
    memcpy(*payload, n->blob, n->blob_size);
    *size = n->blob_size;
    return A_OK;
}

int backend_set_state(Instance *c, const unsigned char *payload, size_t size) {
    Native *n = native(c);
    if (size != n->blob_size) {
        layer_log(c, fmi2Error, "%s: refused: a state of %zu bytes, this model's has %zu", c->function, size,
                  n->blob_size);
        return A_ERROR;
    }
    const Values *v = (const Values *)payload;
    if ((v->built != 0 && v->built != 1) || (v->initializing != 0 && v->initializing != 1) ||
        !memchr(v->failed, 0, sizeof v->failed)) {
        layer_log(c, fmi2Error, "%s: refused: its content is not a state of this model", c->function);
        return A_ERROR;
    }
    memcpy(n->blob, payload, size);
    return A_OK;
}
