/* The FMI-facing half of dmp-cosim's FMI 2.0 Co-Simulation layer (fmi2_layer.c) and the seam to
 * the model behind it (a backend: backend_python.c, the pythonfmu slave; backend_native.c, the C
 * model of a standalone FMU). One backend is linked into each binary.
 *
 * The layer owns the state machine, the argument checks, the instance registry, logging and the
 * serialized-state header; a backend owns the model, its values and its state payload. Every
 * backend call answers an adapter code (A_*), which the layer maps to an FMI status.
 */
#ifndef DMPCOSIM_FMI2_LAYER_H
#define DMPCOSIM_FMI2_LAYER_H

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
} VarInfo;

typedef struct {
    char guid[GUID_CHARS];
    unsigned n_vars;
    VarInfo *vars;
    void *extra; /* the backend's own configuration */
} Config;

/* ---- the instance -------------------------------------------------------------------------- */
typedef enum { S_INSTANTIATED, S_INIT, S_STEP_COMPLETE, S_STEP_FAILED, S_TERMINATED, S_ERROR, S_FATAL } State;

struct SavedState;

typedef struct Instance {
    uint64_t magic;
    struct Instance *next; /* the registry of live instances */
    State state;
    char *name;
    fmi2CallbackFunctions callbacks;
    int logging_on;
    unsigned categories; /* bit per log category enabled by fmi2SetDebugLogging */
    Config config;
    double time;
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
} Instance;

/* ---- what the layer offers a backend ------------------------------------------------------- */
/* A message to the host's logger (errors always, others when logging is on). */
void layer_log(Instance *c, fmi2Status status, const char *fmt, ...);
/* A message already formatted, in a log category of the backend's choosing (a slave's own log). */
void layer_emit(Instance *c, fmi2Status status, const char *category, const char *text);
/* Keep n strings (copied) as the answer of fmi2GetString, valid until the next call. */
int layer_keep_strings(Instance *c, const char *const *strings, size_t n, fmi2String *out);
/* Reading the variable table from resources/dmpcosim_fmi.txt (the Python flavour) into cfg. */
void layer_free_config(Config *cfg);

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
