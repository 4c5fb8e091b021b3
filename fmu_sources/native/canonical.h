/* Canonical systems: the phase x that drives a DMP and its gating u(x).
 *
 * Reproduces fmu_sources/dmp/canonical.py (ExponentialPhase, LinearClock, make_canonical).
 * Both are written in the time scaled by tau_a (eq. 8): advancing by delta = dt / tau_a.
 *
 *   exponential: tau_a ds/dt = -alpha_s s, s(0) = 1, u(s) = s                  (3), (4)
 *   linear:      tau_a dx/dt = 1, x(0) = 0, u(x) = exp(-a_u x), a_u = -ln 0.05
 */
#ifndef DMPCOSIM_CANONICAL_H
#define DMPCOSIM_CANONICAL_H

#include <stddef.h>

#include "native.h"

typedef enum { DMP_CLOCK_EXPONENTIAL = 0, DMP_CLOCK_LINEAR = 1 } DmpClock;

typedef struct {
    DmpClock clock;
    double alpha_s;      /* exponential phase decay (eq. 3) */
    double gating_decay; /* a_u of the linear clock's gating */
} DmpCanonical;

/* make_canonical(name, alpha_s): the exponential phase checks alpha_s > 0; the linear clock
 * ignores alpha_s and uses a_u = -ln 0.05 (LINEAR_CLOCK_GATING_DECAY). */
NativeStatus dmp_canonical_init(DmpCanonical *c, DmpClock clock, double alpha_s, char *why, size_t why_size);

/* The clock named "exponential" or "linear" into *clock; else refused as make_canonical. */
NativeStatus dmp_clock_from_name(const char *name, DmpClock *clock, char *why, size_t why_size);

/* .start: 1 (exponential) or 0 (linear). */
double dmp_canonical_start(const DmpCanonical *c);

/* .advance(x, delta): exact solution over delta = dt / tau_a. */
double dmp_canonical_advance(const DmpCanonical *c, double x, double delta);

/* .stage_phases(x, delta): out = (x_mid, x_end, u_mid, u_end). */
void dmp_canonical_stage_phases(const DmpCanonical *c, double x, double delta, double out[4]);

/* .euler_step(x, delta): one explicit Euler step, *x_end and the gating *u_end there. */
void dmp_canonical_euler_step(const DmpCanonical *c, double x, double delta, double *x_end, double *u_end);

/* .at(t / tau): the phase at scaled time t_over_tau from the start. */
double dmp_canonical_at(const DmpCanonical *c, double t_over_tau);

/* .gating(x): u(x). */
double dmp_canonical_gating(const DmpCanonical *c, double x);

/* .kernel_centers(n) into centers[0..n-1]: exp(-alpha_s linspace(0, 1, n)) or linspace(0, 1, n). */
void dmp_canonical_kernel_centers(const DmpCanonical *c, int n, double *centers);

/* np.linspace(0, 1, n)[i] (n >= 2): i * (1 / (n - 1)), the last exactly 1. */
double dmp_linspace01(int i, int n);

#endif
