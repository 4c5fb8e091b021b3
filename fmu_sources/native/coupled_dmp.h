/* The online coupled DMP pair: the desired DMP (paper eq. 8) and the virtual DMP with the -k e
 * coupling (eq. 9), one phase (eq. 3) and one phase stop tau_a (eq. 8).
 *
 * Reproduces fmu_sources/dmp/coupled_readable.py (ReadableCoupledDmp, the specification; the
 * compiled fmu_sources/dmp/coupled.py + fmu_sources/compiled/dmp.py do the same operations):
 *
 *   tau_a dy_d/dt = z_d,   tau_a dz_d/dt = -k y_d - d z_d + c(x)                      (8)
 *   tau_a dy/dt   = z,     tau_a dz/dt   = -k y   - d z   + c(x) - k_c (p - y)        (9)
 *   tau_a = tau (1 + exp(min(a_sig (|e| - c_sig), 500))),  e = p - y                   (8)
 *   goal filter (alpha_g given): tau_a dg_f/dt = alpha_g (g_in - g_f)                  (G)
 *
 * c(x) = k g + f(x), f(x) = u(x) (a + b phi(x)) (fmu_sources.dmp.formulation). p is held over a
 * step and tau_a too (sampled data); rk4: the four RK4 stages collapsed into X1 = G(delta) S with
 * G(delta) = sum_n delta^n H_n (rk4_stage_polynomials, rk4_split_polynomials), delta = dt / tau_a;
 * euler: one explicit Euler step with every right-hand side at the step's start.
 *
 * CoupledDmp is plain old data (no pointers, fixed arrays): a copy by memcpy is a saved state.
 */
#ifndef DMPCOSIM_COUPLED_DMP_H
#define DMPCOSIM_COUPLED_DMP_H

#include <stddef.h>

#include "dmp_learning.h" /* DmpModel */
#include "native.h"

/* fmu_sources.compiled.phase_stop.MAX_EXPONENT (tests/unit/test_native_dmp.py checks it) */
#define DMP_MAX_EXPONENT 500.0

/* ReadableCoupledDmp.state: y_d, y, z_d, z, phase, f(x), goal (fmu_sources.dmp.coupled.STATE_SIZE). */
#define COUPLED_DMP_STATE_SIZE 19

typedef enum { DMP_RK4 = 0, DMP_EULER = 1 } DmpIntegrator;

typedef struct {
    /* configuration (the constructor's arguments) */
    double a_sig, c_sig;
    int coupling, phase_stop;
    DmpIntegrator integrator;
    int goal_filter; /* alpha_g given */
    double alpha_g;
    int span;        /* span_weights given (goal filter) */
    double stop_error; /* a second error the phase stop watches: tau_a from max(|e|, stop_error); 0 */
    DmpModel model;
    double span_weights[3 * DMP_MAX_KERNELS]; /* kernel-major, as DmpModel.weights */
    /* from the model (set_model, _set_goal_terms) */
    double k_c, k_y;                          /* k_c = k (coupling) or 0; k_y = k - k_c */
    double h_fixed[5][4][9];                  /* H_n of rk4_stage_polynomials: S = (X, f0, f_mid, f1, p, k g) */
    double h_goal[5][4][9];                   /* H_n of rk4_split_polynomials: S = (X, c_1..c_4, p) */
    double drive_weights[3 * DMP_MAX_KERNELS]; /* a + b w: f(x) = u phi(x) of these */
    double raw_weights[3 * DMP_MAX_KERNELS];   /* goal filter: the model's weights, or the span weights */
    double goal_coef[3];                       /* (a_g, b_0, b_g) of goal_coefficients */
    /* state */
    double x[4][3];      /* y_d, y, z_d, z */
    double phase;        /* s (exponential) or clock x (linear) */
    double f[3];         /* forcing part f(x) of the drive at the current phase and goal */
    double g_f[3];       /* goal: g_f of (G), the model's goal when fixed */
    double goal_target[3]; /* g_in of (G) when step() is given no target */
    /* outputs of the last evaluate */
    double e[3], y_dot[3], y_ddot[3];
    double tau_a, error_norm;
    double p_eval[3];
    int evaluated;       /* evaluate() ran at p_eval and the state has not moved since */
    double delta;        /* delta of the cached G(delta) (NaN: none) */
    double gmat[4][9];
} CoupledDmp;

/* ReadableCoupledDmp(model, a_sig, c_sig, coupling, phase_stop, integrator, alpha_g, span_weights):
 * alpha_g NULL for None (fixed goal); span_weights NULL or 3 per kernel (kernel-major). Checks
 * a_sig >= 0, c_sig > 0, alpha_g > 0 (check_phase_stop, checks.positive); then set_model. */
NativeStatus coupled_dmp_init(CoupledDmp *dmp, const DmpModel *model, double a_sig, double c_sig, int coupling,
                              int phase_stop, DmpIntegrator integrator, const double *alpha_g,
                              const double *span_weights, char *why, size_t why_size);

/* set_model: use the model (goal, start, tau, gains, weights) and reset to its start. */
void coupled_dmp_set_model(CoupledDmp *dmp, const DmpModel *model);

/* set_goal: move the goal at once (spatial scaling), the states keep their values; with the goal
 * filter g_f and the target jump to it. Refuses a goal that is not 3 finite numbers. */
NativeStatus coupled_dmp_set_goal(CoupledDmp *dmp, const double goal[3], char *why, size_t why_size);

/* reset(start): back to rest at the model's start (start NULL) or at start, phase at its start. */
NativeStatus coupled_dmp_reset(CoupledDmp *dmp, const double *start, char *why, size_t why_size);

/* evaluate(p): e, |e|, tau_a, y_dot = z / tau_a, y_ddot = (c - (k - k_c) y - d z - k_c p) / tau_a^2
 * (eq. 9) at the current state. Refuses a non-finite |e| under the phase stop (adaptive_tau). */
NativeStatus coupled_dmp_evaluate(CoupledDmp *dmp, const double p[3], char *why, size_t why_size);

/* evaluate(p), then out[0..16] = y, y_dot, y_ddot, y_d, e, phase, tau_a (reference_outputs' order;
 * out untouched when refused). */
NativeStatus coupled_dmp_outputs(CoupledDmp *dmp, const double p[3], double out[17], char *why, size_t why_size);

/* step(p, dt, target): advance by dt with p held (tau_a that of evaluate() when it ran at this p
 * and state, else from p); target: g_in of the goal filter (NULL: goal_target). *ignored (may be
 * NULL): 1 when the goal is fixed and target differs from it. Refuses a non-finite |e| (nothing
 * changed). */
NativeStatus coupled_dmp_step(CoupledDmp *dmp, const double p[3], double dt, const double *target, int *ignored,
                              char *why, size_t why_size);

/* .state: y_d, y, z_d, z, phase, f(x), goal (COUPLED_DMP_STATE_SIZE numbers). */
void coupled_dmp_get_state(const CoupledDmp *dmp, double state[COUPLED_DMP_STATE_SIZE]);

/* set_state: restore a .state (its goal used with the goal filter only); refuses non-finite numbers. */
NativeStatus coupled_dmp_set_state(CoupledDmp *dmp, const double state[COUPLED_DMP_STATE_SIZE], char *why,
                                   size_t why_size);

/* rk4_stage_polynomials(k, d, k_c) (split = 0) or rk4_split_polynomials (split = 1): H_n, n = 0..4. */
void dmp_rk4_polynomials(double k, double d, double k_c, int split, double h[5][4][9]);

#endif
