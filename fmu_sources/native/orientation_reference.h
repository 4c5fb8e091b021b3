/* The orientation half of a pose reference: the quaternion DMPs beside the position reference generator.
 *
 * Reproduces fmu_sources/cores/orientation_reference.py (OrientationReference; the numpy specification is
 * its docstring). With orientation = dmp the controller runs, beside the position DMPs, the desired
 * and virtual unit-quaternion DMPs of pose_dmp.h on the position DMP's phase (eq. 3), gains k, d and
 * tau, the virtual one coupled by -k e_o (eq. 9 on the orientation; none without coupling: q_r = q_d).
 * One phase stop serves both (eq. 8 on the larger error):
 *
 *   tau_a = tau (1 + exp(a_sig (max(|e|, w_o |e_o|) - c_sig)))
 *
 * The position reference generator computes tau_a; this core gives it w_o |e_o|
 * (orientation_reference_measure) and takes back tau_a, the step's delta = h / tau_a and the phase
 * it reached. Start q_0: latched with the position's start (from the measured orientation); goal
 * g_o * q_0, g_o the rotation from q_0 to the goal (an input: read until the latch, then fixed, or
 * followed online through the goal filter on the sphere when goal_input).
 *
 * How ControllerCore (fmu_sources/cores/controller.py) combines the two, per communication point:
 *
 *   outputs: q_m = quat_from_matrix(R(q));
 *            orientation_reference_measure(r, s, q_m, g_o, latched, &stop_error);
 *            position evaluate with stop_error (max(|e|, stop_error) in eq. 8) -> tau_a;
 *            orientation_reference_rates(r, s, tau_a); outputs q_r, e_o (orientation_reference_outputs),
 *            the law tracks quat_to_matrix(q_r) and omega_r = s->dmp.omega_r.
 *   step:    latched = the position reference's latch flag before its step; tau_a of the last evaluate;
 *            position step over h -> the phase x_end it reached, u_end = its gating there;
 *            orientation_reference_step(r, s, g_o, latched, h / tau_a, x_end, u_end, &ignored, ...)
 *            (ignored: a fixed goal and a g_o that differs from it: warn once,
 *            orientation_reference_goal_warning).
 *
 * g_o here is the g_o input as a unit quaternion (quat_unit("g_o", raw), as the controller's
 * _orientation_goal), or NULL when the host gives no g_o input.
 */
#ifndef DMPCOSIM_ORIENTATION_REFERENCE_H
#define DMPCOSIM_ORIENTATION_REFERENCE_H

#include <stddef.h>

#include "native.h"
#include "pose_dmp.h"

/* ORIENTATION_STATE_SIZE: the quaternion DMPs' state, the start q_0, the goal g_f, the relative goal g_o. */
#define ORIENTATION_STATE_SIZE (QUAT_DMP_STATE_SIZE + 12)

/* SYNTHETIC_ORIENTATION_SAMPLES: samples of the synthetic minimum-jerk slerp. */
#define ORIENTATION_SYNTHETIC_SAMPLES 2001

/* OrientationReference's arguments (the controller's parameters; the generic declaration checks done). */
typedef struct {
    double g_o[4];      /* the goal relative to the start (normalised here, unit_quaternion) */
    double error_scale; /* orientation_error_scale w_o (m/rad) */
    int coupling;       /* the position reference's coupling: k_c = k on the virtual DMP */
    double tau, k, d, alpha_s;
    DmpClock canonical_clock;
    int n_kernels;
    int goal_input; /* follow g_o online through the goal filter of rate alpha_g (numpy: alpha_g or None) */
    double alpha_g;
} OrientationReferenceParams;

/* Constants, and the scratch of the learning (the synthetic slerp is learned again when g_o moves
 * before the latch: the functions that may do it take r non-const). */
typedef struct {
    QuatDmp dmp;
    double error_scale;
    int synthetic; /* no demonstrated orientations: the minimum-jerk slerp */
    double tau, k, d, alpha_s;
    DmpClock canonical_clock;
    int n_kernels;
    QuatDmpModel model; /* scratch: the model learned last */
    double *work;       /* orientation_reference_work_size(n_kernels) doubles, the caller's */
} OrientationReference;

/* Everything that changes: plain old data (saved and restored by memcpy). */
typedef struct {
    QuatDmpState dmp;     /* the desired and virtual quaternion DMPs (and their weights) */
    double start[4];      /* q_0 as measured (the identity until the first placement) */
    double g_o[4];        /* the relative goal the motion is placed with */
    double learned_for[4]; /* the g_o the synthetic weights were learned for */
} OrientationReferenceState;

/* Doubles of the workspace for n_kernels kernels (the learning's least squares). */
size_t orientation_reference_work_size(int n_kernels);

/* OrientationReference(g_o, error_scale, coupling, tau, k, d, alpha_s, canonical_clock, n_kernels,
 * demo, alpha_g): g_o normalised, w_o >= 0; the orientation DMP learned from demo (the demonstration
 * from_csv read: demo->t, demo->q of demo->count samples; its arrays, omega and omega_dot included,
 * are overwritten by orientation_demonstration) or, demo NULL or demo->count 0, the minimum-jerk
 * slerp from the identity to g_o lasting tau; with goal_input on the slerp, the span weights learned
 * on 1 rad about x. work: orientation_reference_work_size(n_kernels) doubles, kept for relearning. */
NativeStatus orientation_reference_init(OrientationReference *r, OrientationReferenceState *s,
                                        const OrientationReferenceParams *p, QuatDemo *demo, double *work, char *why,
                                        size_t why_size);

/* place(q_m, g_o): start at rest at q_m towards g_o * q_m (g_o NULL: the goal so far), when either
 * changed; the synthetic slerp learned again for a new g_o (without span weights). */
NativeStatus orientation_reference_place(OrientationReference *r, OrientationReferenceState *s, const double q_m[4],
                                         const double *g_o, char *why, size_t why_size);

/* follow(g_o), after the latch: with the goal filter its target becomes g_o * q_0 (returns 0);
 * without, returns whether g_o differs from the latched goal (a change to warn about). */
int orientation_reference_follow(const OrientationReference *r, OrientationReferenceState *s, const double g_o[4]);

/* ControllerCore._track before the position's evaluation: before the latch (latched 0) place at q_m
 * towards g_o; then measure(q_m). *stop_error = w_o |e_o|, the position phase stop's second error. */
NativeStatus orientation_reference_measure(OrientationReference *r, OrientationReferenceState *s, const double q_m[4],
                                           const double *g_o, int latched, double *stop_error, char *why,
                                           size_t why_size);

/* ControllerCore._track after it: rates(tau_a), omega_r, omega_r_dot, omega_d for the law. */
void orientation_reference_rates(const OrientationReference *r, OrientationReferenceState *s, double tau_a);

/* The orientation outputs (orientation_outputs): y = [q_r (4), e_o (3)]. */
void orientation_reference_outputs(const OrientationReferenceState *s, double y[7]);

/* ControllerCore._step_pose's orientation half: before the latch place at the last measured q_m towards
 * g_o, after it follow(g_o) (*goal_ignored: its answer); then both quaternion DMPs step by delta =
 * h / tau_a to the phase x_end, u_end the position DMP reached, q_m (the last measured) held. */
NativeStatus orientation_reference_step(OrientationReference *r, OrientationReferenceState *s, const double *g_o,
                                        int latched, double delta, double x_end, double u_end, int *goal_ignored,
                                        char *why, size_t why_size);

/* get_state: the quaternion DMPs' 17 numbers, q_0, g_f, g_o (ORIENTATION_STATE_SIZE numbers). The FMU
 * state is a memcpy of the whole OrientationReferenceState; this list is the numpy one. */
void orientation_reference_get_state(const OrientationReferenceState *s, double out[ORIENTATION_STATE_SIZE]);

/* set_state(state) of a get_state list: placed at its q_0 and g_o (learned again if need be), then g_f
 * and the 17 numbers bit for bit; refused unless all are finite. */
NativeStatus orientation_reference_set_state(OrientationReference *r, OrientationReferenceState *s,
                                             const double in[ORIENTATION_STATE_SIZE], char *why, size_t why_size);

/* The controller's warning when g_o changes after the latch with a fixed goal, into buf. */
char *orientation_reference_goal_warning(const OrientationReferenceState *s, const double g_o[4], char *buf,
                                         size_t size);

#endif
