/* The CoupledDmpController_<robot> FMU's glue (fmu_sources/native/model.h) over the C core controller.c:
 * what the skin fmu_sources/skins/controller.py (ControllerSkin over RobotCoreSkin) is to
 * fmu_sources/cores/controller.py (ControllerCore).
 *
 * Inputs q, qd, g, g_o; outputs tau, p, v, y, y_d, e, s, tau_a, q_r, e_o (direct feedthrough: computed
 * for the current inputs at each refresh); fixed parameters: the reference's (reference_io.h), law,
 * K_d, D_d, Lambda_d, K_p, D_p, K_o, D_o, D_null, nominal_payload_mass, orientation,
 * orientation_error_scale. model_build learns the DMPs and builds the law on the robot's nominal model
 * (the generated dynamics compiled in with this file); the start is latched at the first step. The
 * warnings of a step (g or g_o changed after the latch with goal_input false) go to the host's logger
 * with the Python's words.
 */
#include <string.h>

#include "controller.h"
#include "model.h"
#include "reference_io.h"

#define ROBOT_PREFIX "CoupledDmpController_"
#define N_INPUTS (2 * DYN_NQ + 7)

size_t model_core_size(void) { return sizeof(Controller); }

/* The robot's name: the model name after CoupledDmpController_ (fmu_build's naming). */
static const char *robot_name(void) {
    const char *name = MODEL_NAME;
    size_t prefix = strlen(ROBOT_PREFIX);
    return strncmp(name, ROBOT_PREFIX, prefix) == 0 ? name + prefix : name;
}

static NativeStatus read_params(const ModelIo *io, ControllerParams *p, char *why, size_t why_size) {
    memset(p, 0, sizeof *p);
    reference_io_read(io, &p->reference);
    OrientationReferenceParams o;
    NativeStatus status = reference_io_read_orientation(io, &p->reference, &o, why, why_size);
    if (status != NATIVE_OK) return status;
    memcpy(p->g_o, o.g_o, sizeof p->g_o); /* the declared start of the g_o input, raw */
    p->orientation_error_scale = o.error_scale;
    p->orientation_dmp = reference_io_orientation_mode(io) == 1;
    const double *r = io->real;
    ImpedanceParams *law = &p->law;
    law->law = strcmp(io->string[SLOT_law], "jacobian_transpose") == 0 ? IMPEDANCE_JACOBIAN_TRANSPOSE
                                                                        : IMPEDANCE_INVERSE_DYNAMICS;
    memcpy(law->K_d, &r[VR_K_d], sizeof law->K_d);
    memcpy(law->D_d, &r[VR_D_d], sizeof law->D_d);
    memcpy(law->Lambda_d, &r[VR_Lambda_d], sizeof law->Lambda_d);
    memcpy(law->K_p, &r[VR_K_p], sizeof law->K_p);
    memcpy(law->D_p, &r[VR_D_p], sizeof law->D_p);
    law->K_o = r[VR_K_o];
    law->D_o = r[VR_D_o];
    law->D_null = r[VR_D_null];
    p->nominal_payload_mass = r[VR_nominal_payload_mass];
    p->robot_name = robot_name();
    return NATIVE_OK;
}

NativeStatus model_build(ModelIo *io, char *why, size_t why_size) {
    ControllerParams p;
    NativeStatus status = read_params(io, &p, why, why_size);
    if (status != NATIVE_OK) return status;
    return controller_init((Controller *)io->core, &p, why, why_size);
}

/* CoreSkin.fmi_set_values after initialization: make_core(params), then set_state(old.get_state()).
 * (The controller's parameters are fixed, so the FMI layer refuses them after initialization; this is
 * for completeness.) */
NativeStatus model_retune(ModelIo *io, const void *old_core, char *why, size_t why_size) {
    const Controller *old = (const Controller *)old_core;
    NativeStatus status = model_build(io, why, why_size);
    if (status != NATIVE_OK) return status;
    Controller *c = (Controller *)io->core;
    double state[CONTROLLER_STATE_SIZE(1)];
    controller_get_state(old, state);
    if (old->pose != c->pose) {
        char text[64 * CONTROLLER_STATE_SIZE(1)];
        return native_refuse(why, why_size, NATIVE_REFUSED, "a ControllerCore state is %d finite numbers, got %s",
                             CONTROLLER_STATE_SIZE(c->pose),
                             dmp_repr_list(state, CONTROLLER_STATE_SIZE(old->pose), text, sizeof text));
    }
    return controller_set_state(c, state, why, why_size);
}

/* u = [q, qd, g, g_o]: every input, as the skin passes them. */
static void inputs(const ModelIo *io, double u[N_INPUTS]) {
    const int n = DYN_NQ;
    memcpy(u, &io->real[VR_q], n * sizeof(double));
    memcpy(u + n, &io->real[VR_qd], n * sizeof(double));
    memcpy(u + 2 * n, &io->real[VR_g], 3 * sizeof(double));
    memcpy(u + 2 * n + 3, &io->real[VR_g_o], 4 * sizeof(double));
}

NativeStatus model_outputs(ModelIo *io, double t, char *why, size_t why_size) {
    const int n = DYN_NQ;
    double u[N_INPUTS], y[CONTROLLER_OUTPUTS(DYN_NQ)];
    inputs(io, u);
    char message[1024];
    NativeStatus status = controller_outputs((Controller *)io->core, t, u, N_INPUTS, y, message, sizeof message);
    if (status != NATIVE_OK) { /* the skin's "outputs at t = ...: <type>: <message>" */
        native_refuse(why, why_size, status, "ValueError: %s", message);
        return status;
    }
    double *r = io->real;
    memcpy(&r[VR_tau], y, n * sizeof(double));
    memcpy(&r[VR_p], y + n, 3 * sizeof(double));
    memcpy(&r[VR_v], y + n + 3, 3 * sizeof(double));
    memcpy(&r[VR_y], y + n + 6, 3 * sizeof(double));
    memcpy(&r[VR_y_d], y + n + 9, 3 * sizeof(double));
    memcpy(&r[VR_e], y + n + 12, 3 * sizeof(double));
    r[VR_s] = y[n + 15];
    r[VR_tau_a] = y[n + 16];
    memcpy(&r[VR_q_r], y + n + 17, 4 * sizeof(double));
    memcpy(&r[VR_e_o], y + n + 21, 3 * sizeof(double));
    return NATIVE_OK;
}

NativeStatus model_step(ModelIo *io, double t, double h, char *why, size_t why_size) {
    double u[N_INPUTS];
    inputs(io, u);
    ControllerWarnings warnings;
    NativeStatus status = controller_step((Controller *)io->core, t, h, u, N_INPUTS, &warnings, why, why_size);
    if (status != NATIVE_OK) return status;
    for (int i = 0; i < warnings.count; i++) model_warn(io, "%s", warnings.text[i]);
    return NATIVE_OK;
}
