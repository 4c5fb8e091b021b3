/* Reproduces fmu_sources/cores/goal_step.py (GoalStep). See goal_step.h. */
#include "goal_step.h"

#include <string.h>

#include "kernels.h" /* dmp_repr_list */
#include "rotation.h"  /* quat_unit */

/* GoalStep.declarations: the starts (goal_source.DEFAULT_G_END, IDENTITY, DEFAULT_T_SWITCH). */
void goal_step_default_params(GoalStepParams *p) {
    memset(p, 0, sizeof *p);
    p->g_end[0] = 0.1;
    p->g_o_start[0] = 1.0;
    p->g_o_end[0] = 1.0;
    p->t_switch = 0.5;
}

/* GoalStep.__init__: _before = g_start + g_o_start, _after = g_end + g_o_end (normalised). */
NativeStatus goal_step_init(GoalStep *goal, const GoalStepParams *p, char *why, size_t why_size) {
    double start[4], end[4];
    if (quat_unit("g_o_start", p->g_o_start, start, why, why_size) != NATIVE_OK) return NATIVE_REFUSED;
    if (quat_unit("g_o_end", p->g_o_end, end, why, why_size) != NATIVE_OK) return NATIVE_REFUSED;
    for (int i = 0; i < 3; i++) {
        goal->before[i] = p->g_start[i];
        goal->after[i] = p->g_end[i];
    }
    for (int i = 0; i < 4; i++) {
        goal->before[3 + i] = start[i];
        goal->after[3 + i] = end[i];
    }
    goal->threshold = p->t_switch - GOAL_STEP_TIME_TOLERANCE;
    return NATIVE_OK;
}

/* GoalStep.outputs: the end values from t >= t_switch - TIME_TOLERANCE on. */
void goal_step_outputs(const GoalStep *goal, double t, double y[7]) {
    memcpy(y, t >= goal->threshold ? goal->after : goal->before, 7 * sizeof y[0]);
}

/* GoalStep.step: nothing. */
void goal_step_step(const GoalStep *goal, double t, double h) {
    (void)goal;
    (void)t;
    (void)h;
}

/* GoalStep.set_state: "GoalStep has no state: set_state takes [], got [...]". */
NativeStatus goal_step_set_state(const double *values, size_t n, char *why, size_t why_size) {
    if (n == 0) return NATIVE_OK;
    char text[400];
    return native_refuse(why, why_size, NATIVE_REFUSED, "GoalStep has no state: set_state takes [], got %s",
                         dmp_repr_list(values, (int)n, text, sizeof text));
}
