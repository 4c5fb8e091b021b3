/* The CoupledDmp FMU's glue (fmu_sources/native/model.h) over the C core reference_generator.c: what
 * the skin fmu_sources/skins/coupled_dmp.py (CoupledDmpSkin over CoreSkin) is to
 * fmu_sources/cores/coupled_dmp.py (ReferenceGenerator).
 *
 * Inputs p, g; outputs y, y_dot, y_ddot, y_d, e, s, tau_a (direct feedthrough: computed for the
 * current inputs at each refresh); fixed parameters (the reference parameters, reference_io.h).
 * model_build learns the DMP (demo_file, or the synthetic minimum-jerk motion) and places it
 * provisionally; the start (and, with goal_input false, the goal) is latched from the inputs at the
 * first step. The one warning (g changed after the latch with goal_input false) goes to the host's
 * logger with the Python's words.
 */
#include <string.h>

#include "model.h"
#include "reference_generator.h"
#include "reference_io.h"

size_t model_core_size(void) { return sizeof(ReferenceState); }

NativeStatus model_build(ModelIo *io, char *why, size_t why_size) {
    ReferenceParams p;
    reference_io_read(io, &p);
    return reference_init((ReferenceState *)io->core, &p, why, why_size);
}

/* CoreSkin.fmi_set_values after initialization: make_core(params), then set_state(old.get_state()):
 * placed at the old start and goal, the CoupledDmp state restored, the latch flag kept. (CoupledDmp's
 * parameters are fixed, so the FMI layer refuses them after initialization; this is for completeness.) */
NativeStatus model_retune(ModelIo *io, const void *old_core, char *why, size_t why_size) {
    const ReferenceState *old = (const ReferenceState *)old_core;
    NativeStatus status = model_build(io, why, why_size);
    if (status != NATIVE_OK) return status;
    ReferenceState *s = (ReferenceState *)io->core;
    double u[6], y[REFERENCE_OUTPUTS], state[COUPLED_DMP_STATE_SIZE];
    memcpy(u, old->start, sizeof old->start);
    memcpy(u + 3, old->goal, sizeof old->goal);
    /* before the latch, outputs(u = [start, goal]) places the motion at start towards goal (ReferenceGenerator._place) */
    status = reference_outputs(s, 0.0, u, 6, y, why, why_size);
    if (status != NATIVE_OK) return status;
    coupled_dmp_get_state(&old->dmp, state);
    status = coupled_dmp_set_state(&s->dmp, state, why, why_size);
    if (status != NATIVE_OK) return status;
    s->latched = old->latched;
    s->warned = old->warned;
    return NATIVE_OK;
}

NativeStatus model_outputs(ModelIo *io, double t, char *why, size_t why_size) {
    double u[6], y[REFERENCE_OUTPUTS];
    reference_io_inputs(io, &io->real[VR_p], u);
    char message[512];
    NativeStatus status = reference_outputs((ReferenceState *)io->core, t, u, 6, y, message, sizeof message);
    if (status != NATIVE_OK) { /* the skin's "outputs at t = ...: <type>: <message>" */
        native_refuse(why, why_size, status, "ValueError: %s", message);
        return status;
    }
    memcpy(&io->real[VR_y], y, 3 * sizeof(double));
    memcpy(&io->real[VR_y_dot], y + 3, 3 * sizeof(double));
    memcpy(&io->real[VR_y_ddot], y + 6, 3 * sizeof(double));
    memcpy(&io->real[VR_y_d], y + 9, 3 * sizeof(double));
    memcpy(&io->real[VR_e], y + 12, 3 * sizeof(double));
    io->real[VR_s] = y[15];
    io->real[VR_tau_a] = y[16];
    return NATIVE_OK;
}

NativeStatus model_step(ModelIo *io, double t, double h, char *why, size_t why_size) {
    double u[6];
    reference_io_inputs(io, &io->real[VR_p], u);
    int warning = 0;
    NativeStatus status = reference_step((ReferenceState *)io->core, t, h, u, 6, &warning, why, why_size);
    if (status == NATIVE_OK && warning) model_warn(io, "%s", why);
    return status;
}
