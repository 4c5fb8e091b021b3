/* Reproduces fmu_sources/dmp/quaternion.py: the coupled unit-quaternion DMP (ReadableCoupledQuaternionDmp,
 * compiled as fmu_sources/compiled/pose.py), QuaternionDmpModel's checks and the learning
 * (orientation_demonstration, minimum_jerk_slerp, learn_orientation). See pose_dmp.h. */
#include "pose_dmp.h"

#include <float.h>
#include <math.h>
#include <string.h>

#include "demonstration.h" /* dmp_gradient */
#include "rotation.h"

/* checks.positive(name, value). */
static NativeStatus check_positive(const char *name, double value, char *why, size_t why_size) {
    if (isfinite(value) && value > 0.0) return NATIVE_OK;
    char text[40];
    return native_refuse(why, why_size, NATIVE_REFUSED, "%s must be a finite number > 0, got %s", name,
                         dmp_repr(value, text, sizeof text));
}

/* checks.at_least("n_kernels", n, 2), and the C bound DMP_MAX_KERNELS (the declared maximum). */
static NativeStatus check_kernel_count(int n, char *why, size_t why_size) {
    if (n < 2) return native_refuse(why, why_size, NATIVE_REFUSED, "n_kernels must be an integer >= 2, got %d", n);
    if (n > DMP_MAX_KERNELS) {
        return native_refuse(why, why_size, NATIVE_REFUSED, "n_kernels must be an integer from 2 to %d, got %d",
                             DMP_MAX_KERNELS, n);
    }
    return NATIVE_OK;
}

/* ---- orientation_demonstration ------------------------------------------------------------------- */

/* 2 log(q_{i+1} q_i^-1) / (t_{i+1} - t_i): the angular velocity between samples i and i + 1. */
static void mid_rate(const double *t, const double *q, int i, double out[3]) {
    double dt = t[i + 1] - t[i];
    quat_rotation_vector(q + 4 * (i + 1), q + 4 * i, out);
    for (int a = 0; a < 3; a++) out[a] /= dt;
}

/* Whether the n values are finite. */
static int all_finite(const double *v, int n) {
    for (int i = 0; i < n; i++) {
        if (!isfinite(v[i])) return 0;
    }
    return 1;
}

/* quaternion.orientation_demonstration (omega and omega_dot from the samples). */
NativeStatus quat_orientation_demonstration(int count, const double *t, const double *q, QuatDemo *demo, char *why,
                                            size_t why_size) {
    int increasing = count >= 2;
    for (int i = 0; increasing && i + 1 < count; i++) increasing = t[i + 1] - t[i] > 0;
    if (!increasing) {
        return native_refuse(why, why_size, NATIVE_REFUSED,
                             "demonstration time must hold at least 2 strictly increasing samples");
    }
    for (int i = 0; i < 4 * count; i++) {
        if (!isfinite(q[i])) {
            return native_refuse(why, why_size, NATIVE_REFUSED,
                                 "demonstration orientation has a non-finite value at row %d", i / 4);
        }
    }
    for (int i = 0; i < count; i++) {
        const double *r = q + 4 * i;
        if (!(sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2] + r[3] * r[3]) > 1e-9)) {
            return native_refuse(why, why_size, NATIVE_REFUSED,
                                 "demonstration orientation at row %d is a zero quaternion", i);
        }
    }
    /* q / |q| (np.linalg.norm), then each sample on the hemisphere of the one before */
    double *qo = demo->q;
    for (int i = 0; i < count; i++) {
        const double *r = q + 4 * i;
        double norm = sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2] + r[3] * r[3]);
        double *s = qo + 4 * i;
        for (int c = 0; c < 4; c++) s[c] = r[c] / norm;
        if (i > 0) {
            const double *p = qo + 4 * (i - 1);
            if (s[0] * p[0] + s[1] * p[1] + s[2] * p[2] + s[3] * p[3] < 0.0) {
                for (int c = 0; c < 4; c++) s[c] = -s[c];
            }
        }
    }
    /* omega_i: the neighbouring mid rates averaged, each weighted by the other interval */
    double mid_prev[3], mid[3];
    mid_rate(t, qo, 0, mid);
    for (int a = 0; a < 3; a++) demo->omega[a] = mid[a];
    for (int i = 1; i + 1 < count; i++) {
        memcpy(mid_prev, mid, sizeof mid);
        mid_rate(t, qo, i, mid);
        double w_left = t[i + 1] - t[i], w_right = t[i] - t[i - 1]; /* the nearer interval weighs more */
        for (int a = 0; a < 3; a++) {
            demo->omega[3 * i + a] = (w_left * mid_prev[a] + w_right * mid[a]) / (w_left + w_right);
        }
    }
    for (int a = 0; a < 3; a++) demo->omega[3 * (count - 1) + a] = mid[a];
    dmp_gradient(demo->omega, count, 3, t, count >= 3 ? 2 : 1, demo->omega_dot); /* numpy.gradient */
    if (!all_finite(demo->omega, 3 * count) || !all_finite(demo->omega_dot, 3 * count)) {
        const char *name = all_finite(demo->omega, 3 * count) ? "omega_dot" : "omega";
        return native_refuse(why, why_size, NATIVE_REFUSED,
                             "demonstration %s must be finite with shape (%d, 3), got (%d, 3)", name, count, count);
    }
    double t0 = t[0];
    for (int i = 0; i < count; i++) demo->t[i] = t[i] - t0;
    demo->count = count;
    return NATIVE_OK;
}

/* ---- minimum_jerk_slerp ------------------------------------------------------------------------------ */

/* Sample i of minimum_jerk_slerp(q0, g, duration, samples), axis = log(g q0^-1): t by np.linspace,
 * q = exp(r axis) q0 with r = 10 s^3 - 15 s^4 + 6 s^5, omega = 2 r' axis, omega_dot = 2 r'' axis. */
static void slerp_sample(const double q0[4], const double axis[3], double duration, int samples, int i, double *t,
                         double q[4], double omega[3], double omega_dot[3]) {
    double ti = i == samples - 1 ? duration : (double)i * (duration / (double)(samples - 1)) + 0.0;
    double r = ti / duration;
    double r2 = r * r, r3 = pow(r, 3.0), r4 = pow(r, 4.0), r5 = pow(r, 5.0);
    double shape = 10 * r3 - 15 * r4 + 6 * r5;
    double rate = (30 * r2 - 60 * r3 + 30 * r4) / duration;
    double accel = (60 * r - 180 * r2 + 120 * r3) / pow(duration, 2.0);
    double turn[3] = {shape * axis[0], shape * axis[1], shape * axis[2]}, e[4];
    quat_exp(turn, e);
    quat_multiply(e, q0, q);
    for (int a = 0; a < 3; a++) {
        omega[a] = 2.0 * rate * axis[a];
        omega_dot[a] = 2.0 * accel * axis[a];
    }
    *t = ti;
}

/* minimum_jerk_slerp's checks and its axis log(g q0^-1); q0 and g normalised (unit_quaternion). */
static NativeStatus slerp_setup(const double start[4], const double goal[4], double duration, int samples,
                                double q0[4], double axis[3], char *why, size_t why_size) {
    double g[4], inv[4], prod[4];
    NativeStatus st = quat_unit("start", start, q0, why, why_size);
    if (st == NATIVE_OK) st = quat_unit("goal", goal, g, why, why_size);
    if (st == NATIVE_OK) st = check_positive("duration", duration, why, why_size);
    if (st != NATIVE_OK) return st;
    if (samples < 2) return native_refuse(why, why_size, NATIVE_REFUSED, "samples must be an integer >= 2, got %d", samples);
    quat_conjugate(q0, inv);
    quat_multiply(g, inv, prod);
    quat_log(prod, axis);
    return NATIVE_OK;
}

NativeStatus quat_minimum_jerk_slerp(const double start[4], const double goal[4], double duration, int samples,
                                     QuatDemo *demo, char *why, size_t why_size) {
    double q0[4], axis[3];
    NativeStatus st = slerp_setup(start, goal, duration, samples, q0, axis, why, why_size);
    if (st != NATIVE_OK) return st;
    for (int i = 0; i < samples; i++) {
        slerp_sample(q0, axis, duration, samples, i, demo->t + i, demo->q + 4 * i, demo->omega + 3 * i,
                     demo->omega_dot + 3 * i);
    }
    demo->count = samples;
    return NATIVE_OK;
}

/* ---- QuaternionDmpModel ------------------------------------------------------------------------------ */

NativeStatus quat_dmp_model_check(QuatDmpModel *m, char *why, size_t why_size) {
    char text[40];
    if (m->canonical_clock != DMP_CLOCK_EXPONENTIAL && m->canonical_clock != DMP_CLOCK_LINEAR) {
        return native_refuse(why, why_size, NATIVE_REFUSED, "canonical_clock must be one of exponential, linear; got %d",
                             (int)m->canonical_clock);
    }
    NativeStatus st = check_positive("tau", m->tau, why, why_size);
    if (st == NATIVE_OK) st = check_positive("k", m->k, why, why_size);
    if (st == NATIVE_OK) st = check_positive("d", m->d, why, why_size);
    if (st == NATIVE_OK) st = check_positive("alpha_s", m->alpha_s, why, why_size);
    if (st == NATIVE_OK) st = quat_unit("start", m->start, m->start, why, why_size);
    if (st == NATIVE_OK) st = quat_unit("goal", m->goal, m->goal, why, why_size);
    if (st == NATIVE_OK) st = check_kernel_count(m->n_kernels, why, why_size);
    if (st != NATIVE_OK) return st;
    const int n = m->n_kernels;
    for (int i = 0; i < n; i++) { /* GaussianKernels; the C names the element (numpy prints the array) */
        if (!(m->widths[i] > 0.0)) {
            return native_refuse(why, why_size, NATIVE_REFUSED, "kernel widths must be %d numbers > 0, got widths[%d] = %s",
                                 n, i, dmp_repr(m->widths[i], text, sizeof text));
        }
    }
    if (!all_finite(m->weights, 3 * n)) {
        return native_refuse(why, why_size, NATIVE_REFUSED, "weights must be a finite array of shape (3, %d), got (3, %d)",
                             n, n);
    }
    return NATIVE_OK;
}

/* ---- least squares (numpy.linalg.lstsq of learn_orientation) ---------------------------------------- */
/* The design rows are folded one at a time into the triangular factor R of a QR decomposition by
 * Givens rotations (3 right-hand sides: the axes), so no sample is stored. The solution is R w = Q^T b
 * by back substitution when R's diagonal shows full rank; otherwise (fewer samples than kernels, or
 * kernels without samples) lstsq's minimum-norm answer from the SVD of R (one-sided Jacobi) with its
 * cut-off rcond = eps max(samples, kernels). Work layout: R (n x n, row-major), Q^T b (n x 3), the
 * row (n), then for the SVD V (n x n). */

size_t quat_learn_work_size(int n_kernels) {
    size_t n = n_kernels > 0 ? (size_t)n_kernels : 0;
    return 2 * n * n + 4 * n;
}

static void lsq_clear(double *work, int n) { memset(work, 0, (size_t)(n * n + 4 * n) * sizeof(double)); }

/* Fold the design row (n, destroyed) with right-hand sides b (3, destroyed) into R and Q^T b. */
static void lsq_add_row(double *work, int n, double *row, double b[3]) {
    double *R = work, *c = work + n * n;
    for (int j = 0; j < n; j++) {
        double a = row[j];
        if (a == 0.0) continue;
        double *rj = R + n * j;
        double rho = hypot(rj[j], a), cs = rj[j] / rho, sn = a / rho;
        rj[j] = rho;
        row[j] = 0.0;
        for (int k = j + 1; k < n; k++) {
            double t = rj[k];
            rj[k] = cs * t + sn * row[k];
            row[k] = cs * row[k] - sn * t;
        }
        for (int e = 0; e < 3; e++) {
            double t = c[3 * j + e];
            c[3 * j + e] = cs * t + sn * b[e];
            b[e] = cs * b[e] - sn * t;
        }
    }
}

/* Weights w (n x 3) minimising |A w - b| for the `samples` rows folded in; the minimum-norm one
 * (lstsq's) when A is rank deficient. */
static void lsq_solve(double *work, int n, int samples, double *w) {
    const double *R = work, *c = work + n * n;
    double dmin = INFINITY, dmax = 0.0;
    for (int j = 0; j < n; j++) {
        double r = R[n * j + j]; /* >= 0 by construction */
        if (r < dmin) dmin = r;
        if (r > dmax) dmax = r;
    }
    if (samples >= n && dmin > 1e-8 * dmax) { /* full rank: back substitution */
        for (int j = n - 1; j >= 0; j--) {
            for (int e = 0; e < 3; e++) {
                double s = c[3 * j + e];
                for (int k = j + 1; k < n; k++) s -= R[n * j + k] * w[3 * k + e];
                w[3 * j + e] = s / R[n * j + j];
            }
        }
        return;
    }
    /* one-sided Jacobi: rotate the columns of R (transposed in place: column j at A + n j) until they
     * are orthogonal, R = U S V^T */
    double *A = work, *V = work + n * n + 4 * n;
    for (int i = 0; i < n; i++) {
        for (int j = i + 1; j < n; j++) {
            double t = A[n * i + j];
            A[n * i + j] = A[n * j + i];
            A[n * j + i] = t;
        }
        for (int j = 0; j < n; j++) V[n * j + i] = i == j ? 1.0 : 0.0;
    }
    for (int sweep = 0; sweep < 100; sweep++) {
        int rotated = 0;
        for (int p = 0; p + 1 < n; p++) {
            for (int q = p + 1; q < n; q++) {
                double *ap = A + n * p, *aq = A + n * q;
                double alpha = 0.0, beta = 0.0, gamma = 0.0;
                for (int i = 0; i < n; i++) {
                    alpha += ap[i] * ap[i];
                    beta += aq[i] * aq[i];
                    gamma += ap[i] * aq[i];
                }
                if (gamma == 0.0 || fabs(gamma) <= DBL_EPSILON * sqrt(alpha) * sqrt(beta)) continue;
                rotated = 1;
                double zeta = (beta - alpha) / (2.0 * gamma);
                double t = (zeta >= 0.0 ? 1.0 : -1.0) / (fabs(zeta) + sqrt(1.0 + zeta * zeta));
                double cs = 1.0 / sqrt(1.0 + t * t), sn = cs * t;
                double *vp = V + n * p, *vq = V + n * q;
                for (int i = 0; i < n; i++) {
                    double x = ap[i], y = aq[i];
                    ap[i] = cs * x - sn * y;
                    aq[i] = sn * x + cs * y;
                    x = vp[i], y = vq[i];
                    vp[i] = cs * x - sn * y;
                    vq[i] = sn * x + cs * y;
                }
            }
        }
        if (!rotated) break;
    }
    /* sigma_j = |A_j|; w = sum over sigma_j > rcond sigma_max of V_j (A_j . c) / sigma_j^2 */
    double smax = 0.0;
    for (int j = 0; j < n; j++) {
        double s = 0.0;
        for (int i = 0; i < n; i++) s += A[n * j + i] * A[n * j + i];
        if (sqrt(s) > smax) smax = sqrt(s);
    }
    double rcond = DBL_EPSILON * (double)(samples > n ? samples : n);
    memset(w, 0, (size_t)(3 * n) * sizeof(double));
    for (int j = 0; j < n; j++) {
        const double *aj = A + n * j, *vj = V + n * j;
        double s2 = 0.0;
        for (int i = 0; i < n; i++) s2 += aj[i] * aj[i];
        if (!(sqrt(s2) > rcond * smax)) continue;
        for (int e = 0; e < 3; e++) {
            double dot = 0.0;
            for (int i = 0; i < n; i++) dot += aj[i] * c[3 * i + e];
            double coef = dot / s2;
            for (int i = 0; i < n; i++) w[3 * i + e] += vj[i] * coef;
        }
    }
}

/* ---- learn_orientation ----------------------------------------------------------------------------------- */

/* learn_orientation's checks; the model's options, kernels and start/goal left to the caller. */
static NativeStatus learn_setup(int n_kernels, DmpClock clock, double k, double d, double alpha_s, double tau,
                                QuatDmpModel *m, DmpCanonical *canonical, char *why, size_t why_size) {
    NativeStatus st = check_kernel_count(n_kernels, why, why_size);
    if (st == NATIVE_OK) st = check_positive("k", k, why, why_size);
    if (st == NATIVE_OK) st = check_positive("d", d, why, why_size);
    if (st == NATIVE_OK) st = check_positive("tau", tau, why, why_size);
    if (st == NATIVE_OK) st = dmp_canonical_init(canonical, clock, alpha_s, why, why_size);
    if (st != NATIVE_OK) return st;
    m->canonical_clock = clock;
    m->tau = tau, m->k = k, m->d = d, m->alpha_s = alpha_s;
    m->n_kernels = n_kernels;
    dmp_canonical_kernel_centers(canonical, n_kernels, m->centers);
    dmp_kernel_widths(m->centers, n_kernels, 1.0, m->widths);
    return NATIVE_OK;
}

/* One sample (t, q, omega, omega_dot) folded into the regression: the row u(x) psi(x) / sum psi(x)
 * (psi_i = exp(-h_i (x - c_i)^2), GaussianKernels.activations; x = canonical.at(t / tau)) against
 * f_target = tau^2 omega_dot + d tau omega - k 2 log(g q^-1). */
static void learn_sample(const QuatDmpModel *m, const DmpCanonical *canonical, const double goal[4], double t,
                         const double q[4], const double omega[3], const double omega_dot[3], double *work) {
    const int n = m->n_kernels;
    double *row = work + n * n + 3 * n;
    double to_goal[3], target[3];
    quat_rotation_vector(goal, q, to_goal);
    double tau2 = pow(m->tau, 2.0), dtau = m->d * m->tau;
    for (int a = 0; a < 3; a++) target[a] = tau2 * omega_dot[a] + dtau * omega[a] - m->k * to_goal[a];
    double x = dmp_canonical_at(canonical, t / m->tau);
    double u = dmp_canonical_gating(canonical, x);
    double total = 0.0;
    for (int i = 0; i < n; i++) {
        double r = x - m->centers[i];
        row[i] = exp(-m->widths[i] * (r * r));
        total += row[i];
    }
    for (int i = 0; i < n; i++) row[i] = row[i] / total * u;
    lsq_add_row(work, n, row, target);
}

NativeStatus quat_learn_orientation(const QuatDemo *demo, int n_kernels, DmpClock canonical_clock, double k, double d,
                                    double alpha_s, const double *tau, const double *goal, double *work,
                                    QuatDmpModel *model, char *why, size_t why_size) {
    const int count = demo->count;
    double duration = tau ? *tau : demo->t[count - 1] - demo->t[0];
    DmpCanonical canonical;
    double g[4];
    NativeStatus st = learn_setup(n_kernels, canonical_clock, k, d, alpha_s, duration, model, &canonical, why, why_size);
    if (st != NATIVE_OK) return st;
    if (goal) {
        st = quat_unit("goal", goal, g, why, why_size);
        if (st != NATIVE_OK) return st;
    } else {
        memcpy(g, demo->q + 4 * (count - 1), sizeof g);
    }
    lsq_clear(work, n_kernels);
    for (int j = 0; j < count; j++) {
        learn_sample(model, &canonical, g, demo->t[j], demo->q + 4 * j, demo->omega + 3 * j, demo->omega_dot + 3 * j,
                     work);
    }
    lsq_solve(work, n_kernels, count, model->weights);
    memcpy(model->start, demo->q, sizeof model->start);
    memcpy(model->goal, g, sizeof g);
    return quat_dmp_model_check(model, why, why_size);
}

NativeStatus quat_learn_slerp(const double start[4], const double goal[4], double duration, int samples,
                              int n_kernels, DmpClock canonical_clock, double k, double d, double alpha_s,
                              const double *tau, double *work, QuatDmpModel *model, char *why, size_t why_size) {
    double q0[4], axis[3], t, q[4], omega[3], omega_dot[3], first[4], last[4];
    NativeStatus st = slerp_setup(start, goal, duration, samples, q0, axis, why, why_size);
    if (st != NATIVE_OK) return st;
    double t_last;
    slerp_sample(q0, axis, duration, samples, samples - 1, &t_last, last, omega, omega_dot);
    double t_first;
    slerp_sample(q0, axis, duration, samples, 0, &t_first, first, omega, omega_dot);
    DmpCanonical canonical;
    st = learn_setup(n_kernels, canonical_clock, k, d, alpha_s, tau ? *tau : t_last - t_first, model, &canonical, why,
                     why_size);
    if (st != NATIVE_OK) return st;
    lsq_clear(work, n_kernels);
    for (int j = 0; j < samples; j++) { /* the goal: the last sample */
        slerp_sample(q0, axis, duration, samples, j, &t, q, omega, omega_dot);
        learn_sample(model, &canonical, last, t, q, omega, omega_dot, work);
    }
    lsq_solve(work, n_kernels, samples, model->weights);
    memcpy(model->start, first, sizeof first);
    memcpy(model->goal, last, sizeof last);
    return quat_dmp_model_check(model, why, why_size);
}

/* ---- ReadableCoupledQuaternionDmp ----------------------------------------------------------------------- */

/* _forcing: f(x) = u phi(x) (eq. 4, 3 weight rows), or u phi(x) 2 log(goal * q_0^-1) per axis with span weights. */
static void forcing(const QuatDmp *dmp, const QuatDmpState *s, double x, double u, const double goal[4],
                    double out[3]) {
    const double *weights = dmp->span ? dmp->span_weights : s->weights;
    dmp_kernel_sum(&dmp->kernels, weights, x, u, dmp_kernels_outside(&dmp->kernels, x, x), out);
    if (!dmp->span) return;
    double r[3];
    quat_rotation_vector(goal, s->start, r);
    for (int a = 0; a < 3; a++) out[a] *= r[a];
}

/* _rhs: F = k 2 log(g_o q^-1) - d eta + f - k_c 2 log(q_m q^-1), g_o = goal (the right-hand side above). */
static void rhs(const QuatDmp *dmp, const double q[4], const double eta[3], const double f[3], const double q_m[4],
                double k_c, const double goal[4], double out[3]) {
    double g[3], e[3] = {0.0, 0.0, 0.0};
    quat_rotation_vector(goal, q, g);
    if (k_c != 0.0) quat_rotation_vector(q_m, q, e);
    for (int a = 0; a < 3; a++) out[a] = dmp->k * g[a] - dmp->d * eta[a] + f[a] - k_c * e[a];
}

/* _advance: one velocity-Verlet step on the sphere, the second half implicit in -d eta; F with the
 * goal and forcing at the step's start (g0, f0), then at its end (g1, f1). */
static void advance(const QuatDmp *dmp, double q[4], double eta[3], const double f0[3], const double g0[4],
                    const double q_m[4], double k_c, double delta, const double f1[3], const double g1[4]) {
    static const double zero[3] = {0.0, 0.0, 0.0};
    double h = 0.5 * delta, F[3], eta_h[3], turn[3], e[4], q1[4];
    rhs(dmp, q, eta, f0, q_m, k_c, g0, F);
    for (int a = 0; a < 3; a++) eta_h[a] = eta[a] + h * F[a];
    for (int a = 0; a < 3; a++) turn[a] = h * eta_h[a];
    quat_exp(turn, e);
    quat_multiply(e, q, q1);
    quat_normalise(q1, q1);
    rhs(dmp, q1, zero, f1, q_m, k_c, g1, F); /* F without its -d eta term */
    double inv = 1.0 / (1.0 + h * dmp->d);
    for (int a = 0; a < 3; a++) eta[a] = (eta_h[a] + h * F[a]) * inv;
    memcpy(q, q1, sizeof q1);
}

/* _filtered_goal: g_f at the step's end, the goal filter's exact step over delta (goal_filter_step). */
static void filtered_goal(const QuatDmp *dmp, const QuatDmpState *s, double delta, double out[4]) {
    if (!dmp->filter || quat_equal(s->goal, s->goal_target)) {
        memcpy(out, s->goal, 4 * sizeof(double));
        return;
    }
    double fraction = 1.0 - exp(-dmp->alpha_g * delta);
    double inv[4], prod[4], l[3], e[4];
    quat_conjugate(s->goal, inv);
    quat_multiply(s->goal_target, inv, prod);
    quat_log(prod, l);
    for (int a = 0; a < 3; a++) l[a] = fraction * l[a];
    quat_exp(l, e);
    quat_multiply(e, s->goal, prod);
    quat_normalise(prod, out);
}

NativeStatus quat_dmp_init(QuatDmp *dmp, QuatDmpState *s, const QuatDmpModel *model, int coupling,
                           const double *alpha_g, const double *span_weights, char *why, size_t why_size) {
    if (alpha_g) {
        NativeStatus st = check_positive("alpha_g", *alpha_g, why, why_size);
        if (st != NATIVE_OK) return st;
    }
    NativeStatus st = dmp_kernels_init(&dmp->kernels, model->centers, model->widths, model->n_kernels, why, why_size);
    if (st == NATIVE_OK) st = dmp_canonical_init(&dmp->canonical, model->canonical_clock, model->alpha_s, why, why_size);
    if (st != NATIVE_OK) return st;
    dmp->k = model->k;
    dmp->d = model->d;
    dmp->k_c = coupling ? model->k : 0.0;
    dmp->filter = alpha_g != NULL;
    dmp->alpha_g = alpha_g ? *alpha_g : 0.0;
    dmp->span = span_weights != NULL;
    if (span_weights) memmove(dmp->span_weights, span_weights, (size_t)(3 * model->n_kernels) * sizeof(double));
    memset(s, 0, sizeof *s);
    quat_dmp_set_model(dmp, s, model->start, model->goal, model->weights);
    return NATIVE_OK;
}

/* set_model: goal = goal_target = the model's goal, then reset. */
void quat_dmp_set_model(const QuatDmp *dmp, QuatDmpState *s, const double start[4], const double goal[4],
                        const double *weights) {
    memmove(s->start, start, sizeof s->start);
    memmove(s->weights, weights, (size_t)(3 * dmp->kernels.n) * sizeof(double));
    memmove(s->goal, goal, sizeof s->goal);
    memcpy(s->goal_target, s->goal, sizeof s->goal);
    quat_dmp_reset(dmp, s, NULL, NULL, 0);
}

/* reset: model.with_start(start) normalises twice (unit_quaternion, then the model's own check);
 * rest at the start, the forcing at the initial phase, measure(q_r). */
NativeStatus quat_dmp_reset(const QuatDmp *dmp, QuatDmpState *s, const double *start, char *why, size_t why_size) {
    if (start) {
        double q[4];
        NativeStatus st = quat_unit("start", start, q, why, why_size);
        if (st != NATIVE_OK) return st;
        quat_unit("start", q, s->start, why, why_size);
    }
    memcpy(s->q_d, s->start, sizeof s->q_d);
    memcpy(s->q_r, s->start, sizeof s->q_r);
    memset(s->eta_d, 0, sizeof s->eta_d);
    memset(s->eta, 0, sizeof s->eta);
    double x0 = dmp_canonical_start(&dmp->canonical);
    forcing(dmp, s, x0, dmp_canonical_gating(&dmp->canonical, x0), s->goal, s->f);
    double q_r[4];
    memcpy(q_r, s->q_r, sizeof q_r);
    quat_dmp_measure(s, q_r);
    return NATIVE_OK;
}

/* set_goal: model.with_goal(goal) (the model's start normalised again by its check, the goal twice). */
NativeStatus quat_dmp_set_goal(QuatDmpState *s, const double goal[4], char *why, size_t why_size) {
    double g[4];
    NativeStatus st = quat_unit("goal", goal, g, why, why_size);
    if (st != NATIVE_OK) return st;
    quat_unit("start", s->start, s->start, why, why_size);
    quat_unit("goal", g, s->goal, why, why_size);
    memcpy(s->goal_target, s->goal, sizeof s->goal);
    return NATIVE_OK;
}

/* approach_goal: dataclasses.replace(model, goal=goal_filter_step(...)) (its check normalises both). */
NativeStatus quat_dmp_approach_goal(QuatDmpState *s, const double target[4], double alpha_g, double dt, char *why,
                                    size_t why_size) {
    double t[4], g[4];
    NativeStatus st = quat_unit("target", target, t, why, why_size);
    if (st == NATIVE_OK) st = quat_goal_filter_step(s->goal, t, alpha_g, dt, g, why, why_size);
    if (st != NATIVE_OK) return st;
    quat_unit("start", s->start, s->start, why, why_size);
    quat_unit("goal", g, s->goal, why, why_size);
    return NATIVE_OK;
}

/* measure: e_o = 2 log(q_m * q_r^-1) (rad, world axes) and |e_o|. */
void quat_dmp_measure(QuatDmpState *s, const double q_m[4]) {
    memmove(s->q_m, q_m, sizeof s->q_m);
    quat_rotation_vector(s->q_m, s->q_r, s->e_o);
    double ex = s->e_o[0], ey = s->e_o[1], ez = s->e_o[2];
    s->error_norm = sqrt(ex * ex + ey * ey + ez * ez);
}

/* rates: omega_r = eta / tau_a, omega_r_dot = F / tau_a^2 (tau_a held), omega_d = eta_d / tau_a. */
void quat_dmp_rates(const QuatDmp *dmp, QuatDmpState *s, double tau_a) {
    double inv = 1.0 / tau_a, F[3];
    for (int a = 0; a < 3; a++) {
        s->omega_r[a] = s->eta[a] * inv;
        s->omega_d[a] = s->eta_d[a] * inv;
    }
    rhs(dmp, s->q_r, s->eta, s->f, s->q_m, dmp->k_c, s->goal, F);
    double inv2 = inv * inv;
    for (int a = 0; a < 3; a++) s->omega_r_dot[a] = F[a] * inv2;
}

/* step: the goal filter to g1, the forcing f1 at the end, then q_d (k_c = 0) and q_r (k_c; or q_r = q_d
 * when conventional), each by advance. */
void quat_dmp_step(const QuatDmp *dmp, QuatDmpState *s, const double q_m_in[4], double delta, double x_end,
                   double u_end) {
    double q_m[4], g1[4], f1[3];
    memcpy(q_m, q_m_in, sizeof q_m);
    filtered_goal(dmp, s, delta, g1);
    forcing(dmp, s, x_end, u_end, g1, f1);
    advance(dmp, s->q_d, s->eta_d, s->f, s->goal, q_m, 0.0, delta, f1, g1);
    if (dmp->k_c != 0.0) {
        advance(dmp, s->q_r, s->eta, s->f, s->goal, q_m, dmp->k_c, delta, f1, g1);
    } else { /* conventional: the virtual DMP is the desired one */
        memcpy(s->q_r, s->q_d, sizeof s->q_r);
        memcpy(s->eta, s->eta_d, sizeof s->eta);
    }
    memcpy(s->f, f1, sizeof f1);
    memcpy(s->goal, g1, sizeof g1);
}

void quat_dmp_get_state(const QuatDmpState *s, double out[QUAT_DMP_STATE_SIZE]) {
    memcpy(out, s->q_d, 4 * sizeof(double));
    memcpy(out + 4, s->eta_d, 3 * sizeof(double));
    memcpy(out + 7, s->q_r, 4 * sizeof(double));
    memcpy(out + 11, s->eta, 3 * sizeof(double));
    memcpy(out + 14, s->f, 3 * sizeof(double));
}

NativeStatus quat_dmp_set_state(QuatDmpState *s, const double in[QUAT_DMP_STATE_SIZE], char *why, size_t why_size) {
    if (!all_finite(in, QUAT_DMP_STATE_SIZE)) {
        char text[1000];
        return native_refuse(why, why_size, NATIVE_REFUSED, "a CoupledQuaternionDmp state is %d finite numbers, got %s",
                             QUAT_DMP_STATE_SIZE, dmp_repr_list(in, QUAT_DMP_STATE_SIZE, text, sizeof text));
    }
    memcpy(s->q_d, in, 4 * sizeof(double));
    memcpy(s->eta_d, in + 4, 3 * sizeof(double));
    memcpy(s->q_r, in + 7, 4 * sizeof(double));
    memcpy(s->eta, in + 11, 3 * sizeof(double));
    memcpy(s->f, in + 14, 3 * sizeof(double));
    return NATIVE_OK;
}
