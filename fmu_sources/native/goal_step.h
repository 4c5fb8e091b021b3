/* A goal that steps once, in plain C: the goal source of a moving-goal system.
 *
 * Reproduces fmu_sources/cores/goal_step.py (GoalStep). No inputs; outputs y = (g[3], g_o[4]):
 *
 *   g(t)   = g_start     for t < t_switch,   g_end     for t >= t_switch    (m, world frame)
 *   g_o(t) = g_o_start   for t < t_switch,   g_o_end   for t >= t_switch    (w, x, y, z, normalised)
 *
 * with t counted as t_switch from t_switch - GOAL_STEP_TIME_TOLERANCE on (the rounding of a
 * communication point t_k = k h). No direct feedthrough and no state: the FMU computes the outputs
 * for t + h right after each step (fmu_sources/skins/goal_step.py, feedthrough = False) and
 * keeps t itself, so the FMU state holds nothing of this core.
 */
#ifndef DMPCOSIM_GOAL_STEP_H
#define DMPCOSIM_GOAL_STEP_H

#include <stddef.h>

#include "native.h"

/* goal_source.TIME_TOLERANCE (s). */
#define GOAL_STEP_TIME_TOLERANCE 1e-9

/* The parameters by their declared names (GoalStep.declarations), already checked against their
 * declarations (finite; g_o elements in [-1, 1]; t_switch >= 0). goal_step_init checks the rest:
 * g_o_start and g_o_end non-zero quaternions. */
typedef struct {
    double g_start[3], g_end[3];
    double g_o_start[4], g_o_end[4];
    double t_switch;
} GoalStepParams;

/* What goal_step_init derives: the outputs before and after the switch, and the switching time. */
typedef struct {
    double before[7]; /* g_start, g_o_start normalised */
    double after[7];  /* g_end, g_o_end normalised */
    double threshold; /* t_switch - GOAL_STEP_TIME_TOLERANCE */
} GoalStep;

/* GoalStep.declarations' starts: g_start 0, g_end (0.1, 0, 0), identities, t_switch 0.5. */
void goal_step_default_params(GoalStepParams *params);

/* GoalStep.__init__: quaternion.unit_quaternion of g_o_start then g_o_end (refused, naming it,
 * when |g_o| <= 1e-9); *goal unchanged on refusal. */
NativeStatus goal_step_init(GoalStep *goal, const GoalStepParams *params, char *why, size_t why_size);

/* GoalStep.outputs: y[0..6] = (g(t), g_o(t)). */
void goal_step_outputs(const GoalStep *goal, double t, double y[7]);

/* GoalStep.step: nothing to integrate (the outputs depend on t only). */
void goal_step_step(const GoalStep *goal, double t, double h);

/* GoalStep.set_state: there is no state, so only n = 0 is taken (get_state is []). */
NativeStatus goal_step_set_state(const double *values, size_t n, char *why, size_t why_size);

#endif
