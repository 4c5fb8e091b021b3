/* The GoalStep FMU's glue (fmu_sources/native/model.h) over the C core goal_step.c: what the skin
 * fmu_sources/skins/goal_step.py is to fmu_sources/cores/goal_step.py. No inputs, no direct
 * feedthrough: the outputs for t + h are computed right after each step; tunable parameters. */
#include <string.h>

#include "goal_step.h"
#include "model.h"

size_t model_core_size(void) { return sizeof(GoalStep); }

static void read_params(const ModelIo *io, GoalStepParams *p) {
    memcpy(p->g_start, &io->real[VR_g_start], sizeof p->g_start);
    memcpy(p->g_end, &io->real[VR_g_end], sizeof p->g_end);
    memcpy(p->g_o_start, &io->real[VR_g_o_start], sizeof p->g_o_start);
    memcpy(p->g_o_end, &io->real[VR_g_o_end], sizeof p->g_o_end);
    p->t_switch = io->real[VR_t_switch];
}

NativeStatus model_build(ModelIo *io, char *why, size_t why_size) {
    GoalStepParams p;
    read_params(io, &p);
    return goal_step_init((GoalStep *)io->core, &p, why, why_size);
}

NativeStatus model_retune(ModelIo *io, const void *old_core, char *why, size_t why_size) {
    (void)old_core; /* no state to keep */
    return model_build(io, why, why_size);
}

NativeStatus model_outputs(ModelIo *io, double t, char *why, size_t why_size) {
    (void)why;
    (void)why_size;
    double y[7];
    goal_step_outputs((const GoalStep *)io->core, t, y);
    memcpy(&io->real[VR_g], y, 3 * sizeof(double));
    memcpy(&io->real[VR_g_o], y + 3, 4 * sizeof(double));
    return NATIVE_OK;
}

NativeStatus model_step(ModelIo *io, double t, double h, char *why, size_t why_size) {
    (void)why;
    (void)why_size;
    goal_step_step((const GoalStep *)io->core, t, h);
    return NATIVE_OK;
}
