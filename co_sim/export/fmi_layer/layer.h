/* dmp-cosim's FMI layer: the part the two standards share (layer.c), what the entry files of each
 * standard call (fmi2_entry.c: FMI 2.0 Co-Simulation; fmi3_entry.c: FMI 3.0 Co-Simulation), and the
 * seam to the model behind it (a backend: backend_python.c, the pythonfmu slave; backend_native.c, the C
 * model of a standalone FMU). Each binary links layer.c, one entry file and one backend.
 *
 * The layer owns the state machine, the argument checks, the instance registry, logging and the
 * serialized-state header; a backend owns the model, its values and its state payload. Every
 * backend call answers an adapter code (A_*), which the layer maps to an FMI status. The layer's
 * statuses are fmi2Status values, which FMI 3.0's fmi3Status shares (OK 0 ... Fatal 4).
 */
#ifndef DMPCOSIM_LAYER_H
#define DMPCOSIM_LAYER_H

#include <stdint.h>

#include "fmi2_types.h"

#define CONFIG_FILE "dmpcosim_fmi.txt"
#define GUID_CHARS 64
#define MESSAGE_CHARS 2048

/* codes a backend answers (the Python adapter, fmu_sources/skins/export_adapter.py, uses the same) */
enum { A_OK = 0, A_WARNING = 1, A_DISCARD = 2, A_ERROR = 3, A_FATAL = 4, A_STEP_FAILED = 6, A_MESSAGES = 0x100 };

/* ---- the variable table ------------------------------------------------------------------- */
typedef struct {
    char type;        /* R I B S, 0 = no variable with this value reference */
    char causality;   /* p parameter, c calculatedParameter, i input, o output, l local, n independent */
    char variability; /* k constant, f fixed, t tunable, d discrete, c continuous */
    char initial;     /* e exact, a approx, c calculated, n none */
    char *name;
    unsigned count;   /* FMI 3: the elements of the array this variable begins (1: a scalar); 0: an element
                         after the first of an array (not an FMI 3 variable of its own) */
} VarInfo;

typedef struct {
    char guid[GUID_CHARS];
    unsigned n_vars;
    VarInfo *vars;
    void *extra; /* the backend's own configuration */
} Config;

/* ---- the instance -------------------------------------------------------------------------- */
/* S_STEP_COMPLETE is FMI 3's Step Mode; S_STEP_FAILED follows a discarded step */
typedef enum { S_INSTANTIATED, S_INIT, S_STEP_COMPLETE, S_STEP_FAILED, S_TERMINATED, S_ERROR, S_FATAL } State;
#define IN(s) (1u << (s))
#define ANY_BUT_FATAL (IN(S_INSTANTIATED) | IN(S_INIT) | IN(S_STEP_COMPLETE) | IN(S_STEP_FAILED) | IN(S_TERMINATED) | IN(S_ERROR))

struct Instance;
/* How a message reaches the host's logger: the entry file's (each standard has its own logger type). */
typedef void (*LogSink)(struct Instance *c, fmi2Status status, const char *category, const char *text);

struct SavedState;

typedef struct Instance {
    uint64_t magic;
    struct Instance *next; /* the registry of live instances */
    State state;
    char *name;
    int standard;          /* 2 or 3: the FMI standard of the entry file (the words of its messages) */
    void *environment;     /* the host's, handed back to its logger */
    void (*logger)(void);  /* the host's logger, called by sink only */
    LogSink sink;
    void (*release_memory)(void *); /* frees the instance (FMI 2: the host's freeMemory) */
    const char *function;  /* the entry point being run, named in every message of the call */
    int logging_on;
    unsigned categories; /* bit per log category enabled by fmi2SetDebugLogging */
    Config config;
    double time;
    int stop_defined;   /* the experiment's stop time, if any */
    double stop_time;
    int step_unchanged; /* the last discarded step was refused before it changed anything */
    int outputs_stale;
    int inputs_changed;
    /* set by the backend at instantiate, reset and set-state: */
    int feedthrough;
    double *values; /* the model's Real values, indexed by value reference (read and written by the layer) */
    void *backend;  /* the backend's per-instance data */
    /* the layer's: */
    unsigned *inputs, n_inputs;   /* value references of the Real inputs */
    unsigned *outputs, n_outputs; /* value references of the Real outputs */
    double *last_outputs;         /* the last finite outputs, put back when new ones are not */
    char **strings;               /* fmi2GetString results, valid until the next call */
    size_t n_strings;
    struct SavedState *states; /* FMU states this instance made and has not freed */
    unsigned *scratch_vrs;     /* FMI 3: an array's element references, expanded (n_vars) */
    int *scratch_ints;         /* FMI 3: Booleans as ints (n_vars) */
} Instance;

/* ---- what the entry files call (layer.c) --------------------------------------------------- */
typedef struct {
    int standard;
    const char *function; /* the entry point instantiating, for messages */
    void *environment;
    void (*logger)(void);
    LogSink sink;
    void *(*allocate)(size_t, size_t); /* the instance's memory; NULL: calloc */
    void (*release)(void *);
    const char *refusal; /* not NULL: the entry file refuses the instance for this reason */
} LayerHost;

/* A new instance, or NULL with the reason on the host's logger and stderr. token_word names the token
 * in messages ("GUID", "instantiationToken"). */
Instance *layer_instantiate(const LayerHost *host, const char *instance_name, const char *token,
                            const char *token_word, const char *resource_location, int visible, int logging_on);
void layer_free_instance(void *component);
/* 1 with *c a live instance in one of the states ``allowed`` (a set of IN(state)); else 0 and *status. */
int layer_begin(void *component, const char *function, unsigned allowed, Instance **c, fmi2Status *status);
/* Log; Error moves the instance to the error state, Fatal to the fatal state. */
fmi2Status layer_fail(Instance *c, fmi2Status status, const char *fmt, ...);
const char *layer_state_name(const Instance *c);
fmi2Status layer_set_debug_logging(Instance *c, int logging_on, size_t n_categories, const char *const categories[]);
fmi2Status layer_setup_experiment(Instance *c, int tolerance_defined, double tolerance, double start_time,
                                  int stop_time_defined, double stop_time);
fmi2Status layer_enter_initialization(Instance *c);
fmi2Status layer_exit_initialization(Instance *c);
fmi2Status layer_terminate(Instance *c);
fmi2Status layer_reset(Instance *c);
fmi2Status layer_do_step(Instance *c, double t, double h);
/* values by FMI 2 (scalar) value reference; Booleans as int 0/1 */
fmi2Status layer_get_real(Instance *c, const fmi2ValueReference vr[], size_t nvr, double value[]);
fmi2Status layer_set_real(Instance *c, const fmi2ValueReference vr[], size_t nvr, const double value[]);
fmi2Status layer_get_other(Instance *c, char type, const fmi2ValueReference vr[], size_t nvr, void *out);
fmi2Status layer_set_other(Instance *c, char type, const fmi2ValueReference vr[], size_t nvr, const void *in);
fmi2Status layer_get_state(Instance *c, void **state);
fmi2Status layer_set_state(Instance *c, void *state);
fmi2Status layer_free_state(Instance *c, void **state);
fmi2Status layer_state_size(Instance *c, void *state, size_t *size);
fmi2Status layer_serialize_state(Instance *c, void *state, char bytes[], size_t size);
fmi2Status layer_deserialize_state(Instance *c, const char bytes[], size_t size, void **state);

/* ---- what the layer offers a backend ------------------------------------------------------- */
/* A message to the host's logger (errors always, others when logging is on). */
void layer_log(Instance *c, fmi2Status status, const char *fmt, ...);
/* A message already formatted, in a log category of the backend's choosing (a slave's own log). */
void layer_emit(Instance *c, fmi2Status status, const char *category, const char *text);
/* Keep n strings (copied) as the answer of fmi2GetString, valid until the next call. */
int layer_keep_strings(Instance *c, const char *const *strings, size_t n, fmi2String *out);
void layer_free_config(Config *cfg);
/* Mark vars first..first+count-1 (each count 1 so far, of one type, causality and variability) as one
 * FMI 3 array; 0 if they are not. */
int layer_declare_array(Config *cfg, unsigned first, unsigned count);

/* ---- what a backend provides (see the two backends for their meaning in each flavour) ------ */
/* The GUID and the variable table (cfg->vars), from the resources folder or compiled in. */
int backend_read_config(const char *resources, Config *cfg, char *why, size_t why_size);
void backend_free_config(Config *cfg);
/* 0 when no instance can be used any more (the host's Python is exiting): every call is fatal. */
int backend_usable(void);
/* Make the model; 1 on success (c->backend, c->values, c->feedthrough set), else 0 and why. */
int backend_instantiate(Instance *c, const char *resources, int visible, char *why, size_t why_size);
void backend_free(Instance *c);
int backend_setup_experiment(Instance *c, double start, double stop, double tolerance);
int backend_enter_initialization(Instance *c);
int backend_exit_initialization(Instance *c);
int backend_terminate(Instance *c);
/* Back to the instantiated state with the start values; c->values and c->feedthrough set again. */
int backend_reset(Instance *c);
/* Outputs for the state and the current (finite) inputs, written into c->values. */
int backend_refresh(Instance *c, int inputs_changed);
/* Advance over [t, t + h] with the inputs held (finite: the layer checked them). */
int backend_do_step(Instance *c, double t, double h, int inputs_changed);
/* Values that are not Real inputs: Real parameters, Integer and Boolean (int), String (fmi2String). */
int backend_set_values(Instance *c, char type, const fmi2ValueReference *vr, size_t n, const void *values);
/* Integer and Boolean (int) or String (fmi2String, kept through layer_keep_strings) values. */
int backend_get_values(Instance *c, char type, const fmi2ValueReference *vr, size_t n, void *values);
/* The model's state as bytes (malloc'd, freed by the layer) and back; set: c->values set again. */
int backend_get_state(Instance *c, unsigned char **payload, size_t *size);
int backend_set_state(Instance *c, const unsigned char *payload, size_t size);

#endif
