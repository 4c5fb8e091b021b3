/* Reproduces fmu_sources/dmp/canonical.py: the exponential phase (eq. 3) and the linear clock. */
#include "canonical.h"

#include <math.h>
#include <string.h>

#include "kernels.h" /* dmp_repr */

/* make_canonical, ExponentialPhase.__init__ (checks.positive("alpha_s")), LinearClock.__init__. */
NativeStatus dmp_canonical_init(DmpCanonical *c, DmpClock clock, double alpha_s, char *why, size_t why_size) {
    if (clock != DMP_CLOCK_EXPONENTIAL && clock != DMP_CLOCK_LINEAR) {
        return native_refuse(why, why_size, NATIVE_REFUSED, "canonical_clock must be one of exponential, linear; got %d",
                             (int)clock);
    }
    if (clock == DMP_CLOCK_EXPONENTIAL && !(isfinite(alpha_s) && alpha_s > 0.0)) {
        char text[32];
        return native_refuse(why, why_size, NATIVE_REFUSED, "alpha_s must be a finite number > 0, got %s",
                             dmp_repr(alpha_s, text, sizeof text));
    }
    c->clock = clock;
    c->alpha_s = alpha_s;
    c->gating_decay = -log(0.05); /* LINEAR_CLOCK_GATING_DECAY */
    return NATIVE_OK;
}

/* checks.one_of("canonical_clock", name, ("exponential", "linear")). */
NativeStatus dmp_clock_from_name(const char *name, DmpClock *clock, char *why, size_t why_size) {
    if (name && strcmp(name, "exponential") == 0) {
        *clock = DMP_CLOCK_EXPONENTIAL;
    } else if (name && strcmp(name, "linear") == 0) {
        *clock = DMP_CLOCK_LINEAR;
    } else {
        return native_refuse(why, why_size, NATIVE_REFUSED, "canonical_clock must be one of exponential, linear; got '%s'",
                             name ? name : "");
    }
    return NATIVE_OK;
}

double dmp_canonical_start(const DmpCanonical *c) { return c->clock == DMP_CLOCK_LINEAR ? 0.0 : 1.0; }

/* advance: s exp(-alpha_s delta) (exact solution of eq. 3), or x + delta. */
double dmp_canonical_advance(const DmpCanonical *c, double x, double delta) {
    if (c->clock == DMP_CLOCK_LINEAR) return x + delta;
    return x * exp(-c->alpha_s * delta);
}

/* stage_phases: phase and gating at the middle and the end of a step of delta. */
void dmp_canonical_stage_phases(const DmpCanonical *c, double x, double delta, double out[4]) {
    if (c->clock == DMP_CLOCK_LINEAR) {
        double x_mid = x + 0.5 * delta, x_end = x + delta, a_u = c->gating_decay;
        out[0] = x_mid;
        out[1] = x_end;
        out[2] = exp(-a_u * x_mid);
        out[3] = exp(-a_u * x_end);
        return;
    }
    double x_mid = x * exp(-c->alpha_s * (0.5 * delta));
    double x_end = x * exp(-c->alpha_s * delta);
    out[0] = x_mid;
    out[1] = x_end;
    out[2] = x_mid; /* u(s) = s (eq. 4) */
    out[3] = x_end;
}

/* euler_step: x + delta (-alpha_s x) with u = x_end; or x + delta with u = exp(-a_u x_end). */
void dmp_canonical_euler_step(const DmpCanonical *c, double x, double delta, double *x_end, double *u_end) {
    if (c->clock == DMP_CLOCK_LINEAR) {
        *x_end = x + delta;
        *u_end = exp(-c->gating_decay * *x_end);
        return;
    }
    *x_end = x + delta * (-c->alpha_s * x);
    *u_end = *x_end;
}

/* at: exp(-alpha_s t / tau) (eq. 3), or t / tau. */
double dmp_canonical_at(const DmpCanonical *c, double t_over_tau) {
    if (c->clock == DMP_CLOCK_LINEAR) return t_over_tau;
    return exp(-c->alpha_s * t_over_tau);
}

/* gating: u(s) = s (eq. 4), or u(x) = exp(-a_u x). */
double dmp_canonical_gating(const DmpCanonical *c, double x) {
    if (c->clock == DMP_CLOCK_LINEAR) return exp(-c->gating_decay * x);
    return x;
}

/* np.linspace(0.0, 1.0, n): arange(n) * step + 0.0 with step = 1 / (n - 1), the end point set to 1. */
double dmp_linspace01(int i, int n) {
    if (i == n - 1) return 1.0;
    double step = 1.0 / (double)(n - 1);
    return (double)i * step;
}

/* kernel_centers: equally spaced in time over [0, tau]. */
void dmp_canonical_kernel_centers(const DmpCanonical *c, int n, double *centers) {
    for (int i = 0; i < n; i++) centers[i] = dmp_canonical_at(c, dmp_linspace01(i, n));
}
