/* The CoupledDmp FMU's core: the reference generator of the paper's Fig. 1 (left block).
 *
 * Reproduces fmu_sources/cores/coupled_dmp.py (ReferenceGenerator, DmpSource, the parameters of
 * parse_reference_parameters): the desired DMP (8) and the virtual DMP with the -k e coupling (9)
 * (coupled_dmp.h), learned once at initialization from demo_file (a CSV, demonstration.h) or from a
 * synthetic minimum-jerk motion, and placed at the start the robot is at.
 *
 * Inputs u = [p (3), g (3)] (g optional: nu = 3 leaves the goal at params.g). Outputs (17, the
 * order of reference_outputs): y, y_dot, y_ddot, y_d, e (3 each), s, tau_a.
 *
 * Start latch: the start is latched from p at the first reference_step; before it every
 * reference_outputs call places the motion at rest at the current p (towards the input g).
 * goal_input false: g is read until the latch, then fixed (a later change is ignored: the step
 * returns *warning = 1 once, with the message in why, for the glue to log); true: the DMPs follow g
 * through the goal filter tau_a dg_f/dt = alpha_g (g - g_f).
 *
 * ReferenceState is plain old data (no pointers): the FMU state is a memcpy of it.
 */
#ifndef DMPCOSIM_REFERENCE_GENERATOR_H
#define DMPCOSIM_REFERENCE_GENERATOR_H

#include <stddef.h>

#include "coupled_dmp.h"
#include "native.h"

/* fmu_sources.cores.coupled_dmp.SYNTHETIC_SAMPLES and MAX_KERNELS */
#define REFERENCE_SYNTHETIC_SAMPLES 2001
#define REFERENCE_MAX_KERNELS DMP_MAX_KERNELS
#define REFERENCE_OUTPUTS 17

/* The parameters (reference_parameters), already checked against their declarations. */
typedef struct {
    int coupling;                /* true: proposed scheme (eq. 9, k_c = k); false: conventional (k_c = 0) */
    int phase_stop;              /* true: tau_a of eq. 8; false: tau_a = tau (the phase-stop ablation) */
    double tau_dmp, k, d, alpha_s, a_sig, c_sig;
    double g[3];                 /* the initial value of the goal input g */
    const char *demo_file;       /* "" or NULL: synthetic minimum-jerk motion */
    int n_kernels;
    const char *formulation;     /* "bio" or "classic" */
    const char *canonical_clock; /* "auto", "exponential" or "linear" */
    const char *regression;      /* "least_squares" or "lwr" */
    const char *integrator;      /* "rk4" or "euler" */
    int goal_input;
    double alpha_g;
} ReferenceParams;

typedef struct {
    CoupledDmp dmp;
    DmpModel base;   /* DmpSource._base: the learned DMP (unit span for the synthetic motion) */
    int synthetic;   /* demo_file empty */
    int latched;     /* the start has been latched (first step) */
    int warned;      /* the ignored-goal warning was given */
    double start[3]; /* the start the motion is placed at (provisional before the latch) */
    double goal[3];  /* the goal the motion is placed with */
} ReferenceState;

/* REFERENCE_DEFAULTS (the paper's Sec. IV). */
void reference_default_params(ReferenceParams *params);

/* ReferenceGenerator(params): learns the DMP (may take a while for many kernels; reads demo_file),
 * placed provisionally at start = goal = g. Refusals name the parameter as the Python does. */
NativeStatus reference_init(ReferenceState *state, const ReferenceParams *params, char *why, size_t why_size);

/* outputs(t, u, y): y[0..16] for the inputs u (nu = 3: p; nu >= 6: p, g). Refuses a non-finite p
 * or g before the latch, a non-finite error after it (y untouched). */
NativeStatus reference_outputs(ReferenceState *state, double t, const double *u, int nu, double y[REFERENCE_OUTPUTS],
                               char *why, size_t why_size);

/* step(t, h, u): latch the start at the first call, then advance over [t, t + h] with u held.
 * *warning (may be NULL) = 1 once when g changed after the latch with goal_input false (the message
 * in why). Refuses h <= 0, a non-finite p or g before the latch, a non-finite error (no change). */
NativeStatus reference_step(ReferenceState *state, double t, double h, const double *u, int nu, int *warning, char *why,
                            size_t why_size);

#endif
