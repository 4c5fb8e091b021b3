/* The coupled unit-quaternion DMP (Ude et al. 2014) and its learning.
 *
 * Reproduces fmu_sources/dmp/quaternion.py: ReadableCoupledQuaternionDmp (the specification; the
 * compiled CoupledQuaternionDmp with fmu_sources/compiled/pose.py does the same), QuaternionDmpModel's
 * checks, orientation_demonstration, minimum_jerk_slerp and learn_orientation. The equations are in
 * that module's docstring; in short, with k = alpha_z beta_z, d = alpha_z and the position DMP's
 * phase x (eq. 3) and tau_a (eq. 8):
 *
 *   tau_a deta/dt = k 2 log(g_o * q^-1) - d eta + f(x) - k_c e_o,   tau_a dq/dt = 1/2 eta * q
 *   e_o = 2 log(q_m * q_r^-1),   f(x) = u(x) phi(x)   (phi: the kernel sum of eq. 4, 3 weight rows)
 *
 * k_c = k on the virtual DMP q_r (the coupling of eq. 9 on the orientation), 0 on the desired q_d.
 * One step of delta = dt / tau_a is a velocity-Verlet splitting on the sphere (q by the exponential
 * map), the goal filter (optional) an exact step on the sphere.
 *
 * Weights are kernel-major, 3 per kernel: weights[3 i + a] is kernel i's weight on axis a (the
 * numpy weights (3, n) transposed). Arrays of samples are row-major: q[4 j + c], omega[3 j + a].
 */
#ifndef DMPCOSIM_POSE_DMP_H
#define DMPCOSIM_POSE_DMP_H

#include <stddef.h>

#include "canonical.h"
#include "kernels.h"
#include "native.h"

/* quaternion.QUATERNION_STATE_SIZE: q_d (4), eta_d (3), q_r (4), eta (3), f(x) (3). */
#define QUAT_DMP_STATE_SIZE 17

/* ---- demonstrations and learning ------------------------------------------------------------ */

/* OrientationDemonstration: count samples t (count), q (count x 4, unit, sign-continuous), omega and
 * omega_dot (count x 3, world axes). The arrays belong to the caller. */
typedef struct {
    int count;
    double *t;
    double *q;
    double *omega;
    double *omega_dot;
} QuatDemo;

/* orientation_demonstration(t, q): checks count >= 2 strictly increasing times and finite, nonzero
 * quaternions; writes demo->t = t - t[0], demo->q = q normalised and made sign-continuous, demo->omega
 * from the log maps of consecutive samples and demo->omega_dot by numpy.gradient of omega. The outputs
 * may be the input arrays (in place). Refusals in the words of the numpy ValueError (without the
 * file name from_csv puts in front). */
NativeStatus quat_orientation_demonstration(int count, const double *t, const double *q, QuatDemo *demo, char *why,
                                            size_t why_size);

/* minimum_jerk_slerp(start, goal, duration, samples) into demo (demo->count = samples; its arrays must
 * hold that many samples): q(t) = exp(r(t) log(g q0^-1)) q0, r = 10 s^3 - 15 s^4 + 6 s^5, s = t / T. */
NativeStatus quat_minimum_jerk_slerp(const double start[4], const double goal[4], double duration, int samples,
                                     QuatDemo *demo, char *why, size_t why_size);

/* QuaternionDmpModel: what defines the desired orientation q_d. */
typedef struct {
    DmpClock canonical_clock;
    double tau, k, d, alpha_s;
    double start[4], goal[4];
    int n_kernels;
    double centers[DMP_MAX_KERNELS];
    double widths[DMP_MAX_KERNELS];
    double weights[3 * DMP_MAX_KERNELS]; /* kernel-major */
} QuatDmpModel;

/* QuaternionDmpModel.__post_init__: tau, k, d, alpha_s > 0, start and goal normalised
 * (unit_quaternion, in place), the kernels (n_kernels 2 .. DMP_MAX_KERNELS, widths > 0), finite weights. */
NativeStatus quat_dmp_model_check(QuatDmpModel *m, char *why, size_t why_size);

/* Doubles of the workspace learn_orientation needs for n_kernels kernels (least squares). */
size_t quat_learn_work_size(int n_kernels);

/* learn_orientation(demo, n_kernels, canonical_clock, k, d, alpha_s, tau, goal) into *model: the
 * forcing weights fitted by least squares to f_target = tau^2 omega_dot + d tau omega - k 2 log(g q^-1)
 * (Ude et al. 2014). tau: NULL for the demonstration's duration; goal: NULL for its last sample.
 * work: quat_learn_work_size(n_kernels) doubles. */
NativeStatus quat_learn_orientation(const QuatDemo *demo, int n_kernels, DmpClock canonical_clock, double k, double d,
                                    double alpha_s, const double *tau, const double *goal, double *work,
                                    QuatDmpModel *model, char *why, size_t why_size);

/* learn_orientation(minimum_jerk_slerp(start, goal, duration, samples), ...) without storing the
 * samples (each is computed where the learning needs it; the same numbers). */
NativeStatus quat_learn_slerp(const double start[4], const double goal[4], double duration, int samples,
                              int n_kernels, DmpClock canonical_clock, double k, double d, double alpha_s,
                              const double *tau, double *work, QuatDmpModel *model, char *why, size_t why_size);

/* ---- the online desired + virtual pair (ReadableCoupledQuaternionDmp) ------------------------- */

/* Constants: set by quat_dmp_init. */
typedef struct {
    DmpKernels kernels;
    DmpCanonical canonical;
    double k, d, k_c; /* k_c = k (coupling) or 0 */
    int filter;       /* goal filter on, with rate alpha_g */
    double alpha_g;
    int span; /* span_weights given: f = u phi 2 log(g_f q_0^-1) per axis */
    double span_weights[3 * DMP_MAX_KERNELS];
} QuatDmp;

/* Everything that changes: plain old data (saved and restored by memcpy). */
typedef struct {
    double q_d[4], eta_d[3], q_r[4], eta[3], f[3]; /* the 17 numbers of the numpy state */
    double goal[4], goal_target[4];                /* g_f and g_in of the goal filter */
    double q_m[4], e_o[3], error_norm;             /* of the last measure */
    double omega_r[3], omega_r_dot[3], omega_d[3]; /* of the last rates */
    double start[4];                               /* the model's start q_0 */
    double weights[3 * DMP_MAX_KERNELS];           /* the model's weights (kernel-major) */
} QuatDmpState;

/* ReadableCoupledQuaternionDmp(model, coupling, alpha_g, span_weights): alpha_g NULL for no goal
 * filter (else checked > 0), span_weights NULL or n_kernels x 3 (kernel-major); then set_model(model).
 * The model is taken as it is (quat_dmp_model_check is what constructing it checks). */
NativeStatus quat_dmp_init(QuatDmp *dmp, QuatDmpState *s, const QuatDmpModel *model, int coupling,
                           const double *alpha_g, const double *span_weights, char *why, size_t why_size);

/* set_model for a model with the kernels, gains and clock given to quat_dmp_init and this start,
 * goal and weights (n_kernels x 3; may be s->weights): goal = goal_target = goal, then reset. */
void quat_dmp_set_model(const QuatDmp *dmp, QuatDmpState *s, const double start[4], const double goal[4],
                        const double *weights);

/* reset(start): back to rest at the model's start, or at unit_quaternion(start) (start not NULL). */
NativeStatus quat_dmp_reset(const QuatDmp *dmp, QuatDmpState *s, const double *start, char *why, size_t why_size);

/* set_goal(goal): the goal (and the filter's target) moved at once to unit_quaternion(goal). */
NativeStatus quat_dmp_set_goal(QuatDmpState *s, const double goal[4], char *why, size_t why_size);

/* approach_goal(target, alpha_g, dt): the goal one goal_filter_step towards unit_quaternion(target). */
NativeStatus quat_dmp_approach_goal(QuatDmpState *s, const double target[4], double alpha_g, double dt, char *why,
                                    size_t why_size);

/* measure(q_m): e_o = 2 log(q_m * q_r^-1) and its norm. */
void quat_dmp_measure(QuatDmpState *s, const double q_m[4]);

/* rates(tau_a): omega_r = eta / tau_a, omega_r_dot = F / tau_a^2, omega_d = eta_d / tau_a. */
void quat_dmp_rates(const QuatDmp *dmp, QuatDmpState *s, double tau_a);

/* step(q_m, delta, x_end, u_end): both DMPs (and the goal filter) over delta = dt / tau_a with q_m
 * held; x_end, u_end: the phase and gating at the step's end (the position DMP's). */
void quat_dmp_step(const QuatDmp *dmp, QuatDmpState *s, const double q_m[4], double delta, double x_end,
                   double u_end);

/* .state: q_d, eta_d, q_r, eta, f. */
void quat_dmp_get_state(const QuatDmpState *s, double out[QUAT_DMP_STATE_SIZE]);

/* set_state(state): refused unless the 17 numbers are finite. */
NativeStatus quat_dmp_set_state(QuatDmpState *s, const double in[QUAT_DMP_STATE_SIZE], char *why, size_t why_size);

#endif
