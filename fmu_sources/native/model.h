/* The model behind a standalone FMU: what the FMI layer's native backend
 * (co_sim/export/fmi_layer/backend_native.c) calls. One glue file per FMU kind implements it
 * (fmu_sources/native/fmu_<kind>.c) over the kind's C core, as a Python skin
 * (fmu_sources/skins/) does over the numpy core.
 *
 * The backend owns the values and checks every parameter against its declaration before
 * model_build (the generated table MODEL_VARIABLES: kind, min/max, exclusive bounds, choices;
 * the same check and message as fmu_sources.interface.checks.check_value). The glue reads parameters and
 * inputs from io->real / io->integer / io->string by the generated value references (VR_<name>,
 * the first element of a vector; SLOT_<name> for a String) and writes the outputs into io->real.
 * io->core is the kind's own plain-old-data state (model_core_size() bytes, no pointers): the FMU
 * state is a copy of the values and of it.
 */
#ifndef DMPCOSIM_MODEL_H
#define DMPCOSIM_MODEL_H

#include <stddef.h>

#include "model_variables.h" /* generated from the declarations: MODEL_N_VARS, VR_*, SLOT_*, ... */
#include "native.h"

#define STRING_CHARS 1024

typedef struct ModelIo {
    double *real;                   /* every Real value, by value reference */
    int *integer;                   /* every Integer and Boolean value, by value reference */
    char (*string)[STRING_CHARS];   /* every String value, by slot (SLOT_<name>) */
    void *core;                     /* model_core_size() bytes, zeroed before model_build */
    const char *resources;          /* the FMU's resources folder */
    void *host;                     /* the backend's, for model_warn */
} ModelIo;

/* The size of the kind's state. */
size_t model_core_size(void);
/* Build the core from the parameters (exitInitializationMode; also silently in Initialization
 * Mode for provisional outputs): the checks beyond the declared bounds, learning, latching. */
NativeStatus model_build(ModelIo *io, char *why, size_t why_size);
/* The outputs at time t for the state and the current inputs, into io->real. */
NativeStatus model_outputs(ModelIo *io, double t, char *why, size_t why_size);
/* Advance over [t, t + h] with the inputs held: NATIVE_REFUSED before any change, NATIVE_FAILED midway. */
NativeStatus model_step(ModelIo *io, double t, double h, char *why, size_t why_size);
/* Tunable parameters changed after initialization: build io->core from the new values, keeping
 * the state of old_core (the core before the change). */
NativeStatus model_retune(ModelIo *io, const void *old_core, char *why, size_t why_size);

/* A warning for the host's logger (e.g. an input that is ignored); provided by the backend. */
void model_warn(ModelIo *io, const char *fmt, ...);

#endif
