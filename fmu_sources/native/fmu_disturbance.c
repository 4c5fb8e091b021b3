/* The Disturbance FMU's glue (fmu_sources/native/model.h) over the C core disturbance.c: what the skin
 * fmu_sources/skins/disturbance.py (DisturbanceSkin) is to fmu_sources/cores/disturbance (DisturbanceSource).
 *
 * Inputs p[1..3], v[1..3]; outputs F[1..3] (direct feedthrough of p and v) and M[1..3]; every
 * parameter tunable (the core is rebuilt, the hand's latch and grab point kept, as the skin's
 * set_state(get_state())). The table_file parameter is a path read as the Python flavour reads it:
 * the String value itself (absolute, or relative to the host process's working folder), not a file
 * of the FMU's resources. Its samples live in io->core (fixed-size arrays, plain old data): a table
 * of more than DISTURBANCE_TABLE_MAX_ROWS data rows (or a file over DISTURBANCE_TABLE_MAX_BYTES) is
 * refused with a message naming the limit, where the Python flavour has none.
 */
#include <string.h>

#include "disturbance.h"
#include "model.h"

/* io->core: what the parameters make (constant until a retune) and the state. */
typedef struct {
    Disturbance d;
    DisturbanceState s;
} DisturbanceCore;

/* The declared sizes the glue reads (a compile error if a declaration changes). */
typedef char disturbance_sizes_checked[(N_p == 3 && N_v == 3 && N_F == 3 && N_M == 3 && N_sine_F0 == 3 && N_sine_A == 3 &&
                                        N_pulse_F == 3 && N_wall_point == 3 && N_wall_normal == 3 && N_moment_M0 == 3)
                                           ? 1
                                           : -1];

size_t model_core_size(void) { return sizeof(DisturbanceCore); }

/* DisturbanceSkin.parameters(): every declared parameter from the values, by value reference. */
static void read_params(const ModelIo *io, DisturbanceParams *p) {
    const double *r = io->real;
    disturbance_default_params(p);
    memcpy(p->sine_F0, &r[VR_sine_F0], sizeof p->sine_F0);
    memcpy(p->sine_A, &r[VR_sine_A], sizeof p->sine_A);
    p->sine_omega = r[VR_sine_omega];
    p->sine_phi = r[VR_sine_phi];
    memcpy(p->pulse_F, &r[VR_pulse_F], sizeof p->pulse_F);
    p->pulse_on = r[VR_pulse_on];
    p->pulse_duration = r[VR_pulse_duration];
    p->weight_mass = r[VR_weight_mass];
    p->weight_on = r[VR_weight_on];
    p->weight_g = r[VR_weight_g];
    p->hand_stiffness = r[VR_hand_stiffness];
    p->hand_damping = r[VR_hand_damping];
    p->hand_on = r[VR_hand_on];
    p->hand_off = r[VR_hand_off];
    p->wall_stiffness = r[VR_wall_stiffness];
    p->wall_damping = r[VR_wall_damping];
    memcpy(p->wall_point, &r[VR_wall_point], sizeof p->wall_point);
    memcpy(p->wall_normal, &r[VR_wall_normal], sizeof p->wall_normal);
    p->table_file = io->string[SLOT_table_file]; /* the path as given, as ForceTable.from_csv(table) */
    memcpy(p->moment_M0, &r[VR_moment_M0], sizeof p->moment_M0);
    p->moment_on = r[VR_moment_on];
    p->moment_off = r[VR_moment_off];
}

/* u = (p, v) from the inputs. */
static void read_inputs(const ModelIo *io, double u[6]) {
    memcpy(u, &io->real[VR_p], 3 * sizeof(double));
    memcpy(u + 3, &io->real[VR_v], 3 * sizeof(double));
}

/* DisturbanceSkin.make_core: DisturbanceSource(params), the state before any evaluation. */
NativeStatus model_build(ModelIo *io, char *why, size_t why_size) {
    DisturbanceCore *core = (DisturbanceCore *)io->core;
    DisturbanceParams p;
    read_params(io, &p);
    NativeStatus status = disturbance_init(&core->d, &p, why, why_size);
    disturbance_reset(&core->s);
    return status;
}

/* The skin's retune: core = make_core(parameters()); core.set_state(old.get_state()). */
NativeStatus model_retune(ModelIo *io, const void *old_core, char *why, size_t why_size) {
    NativeStatus status = model_build(io, why, why_size);
    if (status != NATIVE_OK) return status;
    double state[4];
    disturbance_get_state(&((const DisturbanceCore *)old_core)->s, state);
    return disturbance_set_state(&((DisturbanceCore *)io->core)->s, state, 4, why, why_size);
}

NativeStatus model_outputs(ModelIo *io, double t, char *why, size_t why_size) {
    (void)why;
    (void)why_size;
    DisturbanceCore *core = (DisturbanceCore *)io->core;
    double u[6], y[6];
    read_inputs(io, u);
    disturbance_outputs(&core->d, &core->s, t, u, y);
    memcpy(&io->real[VR_F], y, 3 * sizeof(double));
    memcpy(&io->real[VR_M], y + 3, 3 * sizeof(double));
    return NATIVE_OK;
}

NativeStatus model_step(ModelIo *io, double t, double h, char *why, size_t why_size) {
    (void)why;
    (void)why_size;
    DisturbanceCore *core = (DisturbanceCore *)io->core;
    double u[6];
    read_inputs(io, u);
    disturbance_step(&core->d, &core->s, t, h, u);
    return NATIVE_OK;
}
