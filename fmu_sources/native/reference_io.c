/* Reading the reference parameters and goal inputs from a standalone FMU's values (reference_io.h). */
#include "reference_io.h"

#include <string.h>

#include "demonstration.h"

/* The declared start of the n elements of a Real variable from value reference vr (its start value in
 * the generated table: what the Python flavour's core gets, the input's declaration start). */
static void declared_start(int vr, int n, double *out) {
    for (int i = 0; i < n; i++) out[i] = MODEL_VARIABLES[vr + i].start;
}

void reference_io_read(const ModelIo *io, ReferenceParams *p) {
    reference_default_params(p);
    p->coupling = io->integer[VR_coupling] != 0;
    p->phase_stop = io->integer[VR_phase_stop] != 0;
    p->tau_dmp = io->real[VR_tau_dmp];
    p->k = io->real[VR_k];
    p->d = io->real[VR_d];
    p->alpha_s = io->real[VR_alpha_s];
    p->a_sig = io->real[VR_a_sig];
    p->c_sig = io->real[VR_c_sig];
    declared_start(VR_g, 3, p->g);
    p->demo_file = io->string[SLOT_demo_file];
    p->n_kernels = io->integer[VR_n_kernels];
    p->formulation = io->string[SLOT_formulation];
    p->canonical_clock = io->string[SLOT_canonical_clock];
    p->regression = io->string[SLOT_regression];
    p->integrator = io->string[SLOT_integrator];
    p->goal_input = io->integer[VR_goal_input] != 0;
    p->alpha_g = io->real[VR_alpha_g];
}

/* checks.one_of's refusal: "<name> must be one of a, b, got 'x'". */
static NativeStatus not_one_of(const char *name, const char *list, const char *value, char *why, size_t why_size) {
    char text[256];
    value = value ? value : "";
    return native_refuse(why, why_size, NATIVE_REFUSED, "%s must be one of %s, got %s", name, list,
                         dmp_str_repr(value, strlen(value), text, sizeof text));
}

NativeStatus reference_io_clock(const ReferenceParams *p, DmpClock *clock, char *why, size_t why_size) {
    const char *name = p->canonical_clock ? p->canonical_clock : "";
    const char *formulation = p->formulation ? p->formulation : "";
    int bio = strcmp(formulation, "bio") == 0;
    if (!bio && strcmp(formulation, "classic") != 0) return not_one_of("formulation", "bio, classic", formulation, why, why_size);
    if (strcmp(name, "auto") == 0) *clock = bio ? DMP_CLOCK_EXPONENTIAL : DMP_CLOCK_LINEAR;
    else if (strcmp(name, "exponential") == 0) *clock = DMP_CLOCK_EXPONENTIAL;
    else if (strcmp(name, "linear") == 0) *clock = DMP_CLOCK_LINEAR;
    else return not_one_of("canonical_clock", "auto, exponential, linear", name, why, why_size);
    return NATIVE_OK;
}

void reference_io_inputs(const ModelIo *io, const double p[3], double u[6]) {
    memcpy(u, p, 3 * sizeof(double));
    memcpy(u + 3, &io->real[VR_g], 3 * sizeof(double));
}

#if REFERENCE_IO_ORIENTATION
int reference_io_orientation_mode(const ModelIo *io) {
    const char *mode = io->string[SLOT_orientation];
    if (strcmp(mode, "hold") == 0) return 0;
    if (strcmp(mode, "dmp") == 0) return 1;
    return -1;
}

NativeStatus reference_io_read_orientation(const ModelIo *io, const ReferenceParams *r, OrientationReferenceParams *o,
                                           char *why, size_t why_size) {
    memset(o, 0, sizeof *o);
    declared_start(VR_g_o, 4, o->g_o);
    o->error_scale = io->real[VR_orientation_error_scale];
    o->coupling = r->coupling;
    o->tau = r->tau_dmp;
    o->k = r->k;
    o->d = r->d;
    o->alpha_s = r->alpha_s;
    o->n_kernels = r->n_kernels;
    o->goal_input = r->goal_input;
    o->alpha_g = r->alpha_g;
    return reference_io_clock(r, &o->canonical_clock, why, why_size);
}

void reference_io_orientation_goal(const ModelIo *io, double g_o[4]) {
    memcpy(g_o, &io->real[VR_g_o], 4 * sizeof(double));
}
#endif
