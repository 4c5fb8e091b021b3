/* Reproduces fmu_sources/dmp/learning.py (learn, _least_squares, _locally_weighted), the DmpModel
 * checks of fmu_sources/dmp/model.py and the coefficients of fmu_sources/dmp/formulation.py. */
#include "dmp_learning.h"

#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

/* drive_coefficients: bio (eq. 5) a = -k (g - y0), b = k; classic a = 0, b = g - y0. */
void dmp_drive_coefficients(DmpFormulation formulation, const double g[3], const double y0[3], double k, double a[3],
                            double b[3]) {
    for (int i = 0; i < 3; i++) {
        if (formulation == DMP_BIO) {
            a[i] = -k * (g[i] - y0[i]);
            b[i] = k;
        } else {
            a[i] = 0.0;
            b[i] = g[i] - y0[i];
        }
    }
}

/* goal_coefficients: bio (-k, k, 0), classic (0, 0, 1). */
void dmp_goal_coefficients(DmpFormulation formulation, double k, double coef[3]) {
    coef[0] = formulation == DMP_BIO ? -k : 0.0;
    coef[1] = formulation == DMP_BIO ? k : 0.0;
    coef[2] = formulation == DMP_BIO ? 0.0 : 1.0;
}

NativeStatus dmp_formulation_from_name(const char *name, DmpFormulation *formulation, char *why, size_t why_size) {
    if (name && strcmp(name, "bio") == 0) *formulation = DMP_BIO;
    else if (name && strcmp(name, "classic") == 0) *formulation = DMP_CLASSIC;
    else return native_refuse(why, why_size, NATIVE_REFUSED, "formulation must be one of bio, classic; got '%s'", name ? name : "");
    return NATIVE_OK;
}

NativeStatus dmp_regression_from_name(const char *name, DmpRegression *regression, char *why, size_t why_size) {
    if (name && strcmp(name, "least_squares") == 0) *regression = DMP_LEAST_SQUARES;
    else if (name && strcmp(name, "lwr") == 0) *regression = DMP_LWR;
    else return native_refuse(why, why_size, NATIVE_REFUSED, "regression must be one of least_squares, lwr; got '%s'", name ? name : "");
    return NATIVE_OK;
}

/* ---- least squares ------------------------------------------------------------------------- */

static double column_norm(const double *v, int len) {
    double s = 0.0;
    for (int i = 0; i < len; i++) s += v[i] * v[i];
    return sqrt(s);
}

/* Householder reflector H = I - tau v v^T with H x = (beta, 0, ...): x (len) becomes (beta, v[1:]). */
static double reflector(double *x, int len) {
    double alpha = x[0], xnorm = len > 1 ? column_norm(x + 1, len - 1) : 0.0;
    if (xnorm == 0.0) return 0.0;
    double beta = -copysign(hypot(alpha, xnorm), alpha);
    double tau = (beta - alpha) / beta, scale = 1.0 / (alpha - beta);
    for (int i = 1; i < len; i++) x[i] *= scale;
    x[0] = beta;
    return tau;
}

/* y (len) -= tau v (v^T y), v = (1, x[1:]). */
static void reflect(const double *v, int len, double tau, double *y) {
    if (tau == 0.0) return;
    double w = y[0];
    for (int i = 1; i < len; i++) w += v[i] * y[i];
    w *= tau;
    y[0] -= w;
    for (int i = 1; i < len; i++) y[i] -= w * v[i];
}

/* Householder QR of A (m x n, column-major, lda m) with column pivoting when perm != NULL
 * (Businger-Golub, with the norm downdating of LAPACK's dlaqp2); reflectors below the diagonal. */
static void qr(int m, int n, double *A, double *taus, int *perm, double *norms) {
    int steps = m < n ? m : n;
    if (perm) {
        for (int j = 0; j < n; j++) {
            perm[j] = j;
            norms[j] = norms[n + j] = column_norm(A + (size_t)m * j, m);
        }
    }
    for (int k = 0; k < steps; k++) {
        if (perm) {
            int p = k;
            for (int j = k + 1; j < n; j++) {
                if (norms[j] > norms[p]) p = j;
            }
            if (p != k) {
                double *a = A + (size_t)m * k, *b = A + (size_t)m * p;
                for (int i = 0; i < m; i++) {
                    double s = a[i];
                    a[i] = b[i];
                    b[i] = s;
                }
                int s = perm[k];
                perm[k] = perm[p];
                perm[p] = s;
                norms[p] = norms[k];
                norms[n + p] = norms[n + k];
            }
        }
        double *col = A + (size_t)m * k + k;
        taus[k] = reflector(col, m - k);
        double beta = col[0];
        col[0] = 1.0;
        for (int j = k + 1; j < n; j++) reflect(col, m - k, taus[k], A + (size_t)m * j + k);
        col[0] = beta;
        if (perm) {
            for (int j = k + 1; j < n; j++) {
                if (norms[j] == 0.0) continue;
                double r = fabs(A[(size_t)m * j + k]) / norms[j];
                double temp = 1.0 - r * r;
                if (temp < 0.0) temp = 0.0;
                double ratio = norms[j] / norms[n + j];
                if (temp * ratio * ratio <= sqrt(DBL_EPSILON)) {
                    norms[j] = norms[n + j] = k + 1 < m ? column_norm(A + (size_t)m * j + k + 1, m - k - 1) : 0.0;
                } else {
                    norms[j] *= sqrt(temp);
                }
            }
        }
    }
}

/* Apply the reflectors of qr() (Q^T) to y (m), in order. */
static void apply_qt(int m, int steps, const double *A, const double *taus, double *y, double *v) {
    for (int k = 0; k < steps; k++) {
        memcpy(v, A + (size_t)m * k + k, sizeof(double) * (size_t)(m - k));
        v[0] = 1.0;
        reflect(v, m - k, taus[k], y + k);
    }
}

int dmp_lstsq(int m, int n, double *A, int nrhs, double *B, double *X) {
    int steps = m < n ? m : n;
    double *taus = malloc(sizeof(double) * ((size_t)4 * n + (size_t)(m > n ? m : n) + 2));
    int *perm = malloc(sizeof(int) * (size_t)n);
    if (!taus || !perm) {
        free(taus);
        free(perm);
        return 0;
    }
    double *norms = taus + n, *v = norms + 2 * n, *y = v + (m > n ? m : n);
    qr(m, n, A, taus, perm, norms);
    /* numerical rank: |R_kk| > rcond |R_00| with lstsq's rcond = eps max(m, n) */
    double tol = DBL_EPSILON * (m > n ? m : n) * fabs(A[0]);
    int rank = 0;
    while (rank < steps && fabs(A[(size_t)m * rank + rank]) > tol) rank++;
    double *T = NULL, *ttaus = NULL;
    if (rank < n && rank > 0) { /* minimum norm: QR of M^T, M = R[0:rank, 0:n] (n x rank) */
        T = malloc(sizeof(double) * ((size_t)n * rank + rank));
        if (!T) {
            free(taus);
            free(perm);
            return 0;
        }
        ttaus = T + (size_t)n * rank;
        for (int i = 0; i < rank; i++) {
            for (int j = 0; j < n; j++) T[(size_t)n * i + j] = j >= i ? A[(size_t)m * j + i] : 0.0;
        }
        qr(n, rank, T, ttaus, NULL, NULL);
    }
    for (int r = 0; r < nrhs; r++) {
        double *b = B + (size_t)m * r, *x = X + (size_t)n * r;
        apply_qt(m, steps, A, taus, b, v);
        for (int j = 0; j < n; j++) y[j] = 0.0;
        if (rank == n) { /* back substitution R y = (Q^T b)[0:n] */
            for (int i = n - 1; i >= 0; i--) {
                double s = b[i];
                for (int j = i + 1; j < n; j++) s -= A[(size_t)m * j + i] * y[j];
                y[i] = s / A[(size_t)m * i + i];
            }
        } else if (rank > 0) { /* M^T = Q2 R2: y = Q2 (R2^-T c, 0) */
            for (int i = 0; i < rank; i++) {
                double s = b[i];
                for (int j = 0; j < i; j++) s -= T[(size_t)n * i + j] * y[j];
                y[i] = s / T[(size_t)n * i + i];
            }
            for (int k = rank - 1; k >= 0; k--) {
                memcpy(v, T + (size_t)n * k + k, sizeof(double) * (size_t)(n - k));
                v[0] = 1.0;
                reflect(v, n - k, ttaus[k], y + k);
            }
        }
        for (int j = 0; j < n; j++) x[perm[j]] = y[j];
    }
    free(T);
    free(taus);
    free(perm);
    return 1;
}

/* ---- learn ----------------------------------------------------------------------------------- */

static NativeStatus positive(const char *name, double value, char *why, size_t why_size) {
    char text[32];
    if (isfinite(value) && value > 0.0) return NATIVE_OK;
    return native_refuse(why, why_size, NATIVE_REFUSED, "%s must be a finite number > 0, got %s", name,
                         dmp_repr(value, text, sizeof text));
}

/* _least_squares: per axis, lstsq of design = basis xi (basis = psi / sum psi) against the target;
 * axes with the same xi share one factorisation; an all-zero design keeps zero weights. */
static int least_squares(int m, int n, const double *basis, const double *xi, const double *target, double *weights) {
    double *A = malloc(sizeof(double) * ((size_t)m * n + (size_t)m * 3 + (size_t)n * 3));
    if (!A) return 0;
    double *B = A + (size_t)m * n, *X = B + (size_t)m * 3;
    int done[3] = {0, 0, 0};
    for (int axis = 0; axis < 3; axis++) {
        if (done[axis]) continue;
        int group[3], size = 0;
        for (int other = axis; other < 3; other++) {
            int same = 1;
            for (int t = 0; t < m && same; t++) same = xi[3 * t + other] == xi[3 * t + axis];
            if (same) group[size++] = other, done[other] = 1;
        }
        int any = 0;
        for (int t = 0; t < m; t++) {
            for (int i = 0; i < n; i++) {
                double v = basis[(size_t)n * t + i] * xi[3 * t + axis];
                A[(size_t)m * i + t] = v;
                any |= v != 0.0;
            }
        }
        if (!any) continue; /* np.any(design) false: zero weights */
        for (int g = 0; g < size; g++) {
            for (int t = 0; t < m; t++) B[(size_t)m * g + t] = target[3 * t + group[g]];
        }
        if (!dmp_lstsq(m, n, A, size, B, X)) {
            free(A);
            return 0;
        }
        for (int g = 0; g < size; g++) {
            for (int i = 0; i < n; i++) weights[3 * i + group[g]] = X[(size_t)n * g + i];
        }
    }
    free(A);
    return 1;
}

/* _locally_weighted: w_i = sum_t psi_i xi target / sum_t psi_i xi^2 where the denominator exceeds
 * 1e-12 of its largest on the axis, else 0 (Ijspeert et al. 2013, eq. 2.14; the paper's eq. 15). */
static void locally_weighted(int m, int n, const double *psi, const double *xi, const double *target, double *den,
                             double *weights) {
    double scale[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (int i = 0; i < n; i++) {
        double num[3] = {0.0, 0.0, 0.0};
        double *d = den + 3 * i;
        d[0] = d[1] = d[2] = 0.0;
        for (int t = 0; t < m; t++) {
            double p = psi[(size_t)n * t + i];
            for (int a = 0; a < 3; a++) {
                double x = xi[3 * t + a];
                num[a] += p * (x * target[3 * t + a]);
                d[a] += p * (x * x);
            }
        }
        for (int a = 0; a < 3; a++) {
            weights[3 * i + a] = num[a];
            if (d[a] > scale[a]) scale[a] = d[a];
        }
    }
    for (int a = 0; a < 3; a++) {
        if (scale[a] < DBL_MIN) scale[a] = DBL_MIN; /* np.maximum(..., np.finfo(float).tiny) */
    }
    for (int i = 0; i < 3 * n; i++) {
        double d = den[i];
        weights[i] = d > 1e-12 * scale[i % 3] ? weights[i] / d : 0.0;
    }
}

NativeStatus dmp_learn(const DmpDemonstration *demo, const DmpLearnOptions *o, DmpModel *model, char *why,
                       size_t why_size) {
    char text[128];
    NativeStatus status;
    if (o->n_kernels < 2) {
        return native_refuse(why, why_size, NATIVE_REFUSED, "n_kernels must be an integer >= 2, got %d", o->n_kernels);
    }
    if (o->n_kernels > DMP_MAX_KERNELS) {
        return native_refuse(why, why_size, NATIVE_REFUSED, "n_kernels must be an integer from 2 to %d, got %d",
                             DMP_MAX_KERNELS, o->n_kernels);
    }
    if (o->regression != DMP_LEAST_SQUARES && o->regression != DMP_LWR) {
        return native_refuse(why, why_size, NATIVE_REFUSED, "regression must be one of least_squares, lwr; got %d",
                             (int)o->regression);
    }
    if ((status = positive("k", o->k, why, why_size)) != NATIVE_OK) return status;
    if ((status = positive("d", o->d, why, why_size)) != NATIVE_OK) return status;
    const int m = demo->n, n = o->n_kernels;
    double tau = demo->t[m - 1] - demo->t[0]; /* Demonstration.duration */
    if (o->tau) {
        if ((status = positive("tau", *o->tau, why, why_size)) != NATIVE_OK) return status;
        tau = *o->tau;
    }
    if ((status = dmp_canonical_init(&model->canonical, o->clock, o->alpha_s, why, why_size)) != NATIVE_OK) return status;
    double centers[DMP_MAX_KERNELS], widths[DMP_MAX_KERNELS];
    dmp_canonical_kernel_centers(&model->canonical, n, centers);
    dmp_kernel_widths(centers, n, 1.0, widths);
    if ((status = dmp_kernels_init(&model->kernels, centers, widths, n, why, why_size)) != NATIVE_OK) return status;

    double start[3], goal[3];
    for (int a = 0; a < 3; a++) {
        start[a] = demo->y[a];
        goal[a] = o->goal ? o->goal[a] : demo->y[3 * (m - 1) + a];
    }
    for (int a = 0; a < 3; a++) {
        if (!isfinite(goal[a])) {
            return native_refuse(why, why_size, NATIVE_REFUSED, "goal must be finite, got %s",
                                 dmp_repr_list(goal, 3, text, sizeof text));
        }
    }
    if (o->formulation != DMP_BIO && o->formulation != DMP_CLASSIC) {
        return native_refuse(why, why_size, NATIVE_REFUSED, "formulation must be one of bio, classic; got %d",
                             (int)o->formulation);
    }
    double a[3], b[3];
    dmp_drive_coefficients(o->formulation, goal, start, o->k, a, b);

    /* per sample: phase x = canonical.at(t / tau), gating u, target (eq. 15), xi = u b, psi */
    double *work = malloc(sizeof(double) * ((size_t)m * 7 + (size_t)m * n * 2 + 3 * (size_t)n));
    if (!work) return native_refuse(why, why_size, NATIVE_FAILED, "learning: out of memory");
    double *u = work, *target = u + m, *xi = target + 3 * (size_t)m, *psi = xi + 3 * (size_t)m,
           *basis = psi + (size_t)m * n, *den = basis + (size_t)m * n;
    double extent = 0.0;
    for (int t = 0; t < m; t++) {
        for (int c = 0; c < 3; c++) {
            double dy = fabs(demo->y[3 * t + c] - start[c]);
            if (dy > extent) extent = dy;
        }
    }
    if (!(extent >= 1.0)) extent = 1.0; /* max(extent, 1.0) */
    for (int c = 0; c < 3; c++) {
        if (!(fabs(b[c]) > 1e-9 * extent)) b[c] = 0.0; /* a span of rounding noise is no span */
    }
    const double tau2 = tau * tau, dtau = o->d * tau;
    for (int t = 0; t < m; t++) {
        double x = dmp_canonical_at(&model->canonical, demo->t[t] / tau);
        u[t] = dmp_canonical_gating(&model->canonical, x);
        for (int c = 0; c < 3; c++) {
            size_t j = 3 * (size_t)t + c;
            target[j] = tau2 * demo->ydd[j] + dtau * demo->yd[j] + o->k * demo->y[j] - o->k * goal[c] - u[t] * a[c];
            xi[j] = u[t] * b[c];
        }
        double *row = psi + (size_t)n * t, total = 0.0;
        dmp_kernel_activations(&model->kernels, x, row);
        for (int i = 0; i < n; i++) total += row[i];
        if (!(total > 0.0) && o->regression == DMP_LEAST_SQUARES) {
            /* numpy: psi / psi.sum() is NaN there and lstsq raises LinAlgError */
            char at[32], text[32];
            free(work);
            return native_refuse(why, why_size, NATIVE_REFUSED,
                                 "least-squares learning failed: no kernel is active at t = %s s of the demonstration "
                                 "(the phase has run out before the demonstration ends; tau = %s s)",
                                 dmp_repr(demo->t[t], at, sizeof at), dmp_repr(tau, text, sizeof text));
        }
        for (int i = 0; i < n; i++) basis[(size_t)n * t + i] = row[i] / total;
    }
    memset(model->weights, 0, sizeof model->weights);
    if (o->regression == DMP_LEAST_SQUARES) {
        if (!least_squares(m, n, basis, xi, target, model->weights)) {
            free(work);
            return native_refuse(why, why_size, NATIVE_FAILED, "learning: out of memory");
        }
    } else {
        locally_weighted(m, n, psi, xi, target, den, model->weights);
    }
    free(work);
    /* DmpModel.__post_init__ */
    if ((status = positive("alpha_s", o->alpha_s, why, why_size)) != NATIVE_OK) return status;
    for (int i = 0; i < 3 * n; i++) {
        if (!isfinite(model->weights[i])) {
            return native_refuse(why, why_size, NATIVE_REFUSED,
                                 "weights must be finite numbers, got a non-finite weight (shape (3, %d))", n);
        }
    }
    model->formulation = o->formulation;
    model->tau = tau;
    model->k = o->k;
    model->d = o->d;
    model->alpha_s = o->alpha_s;
    memcpy(model->start, start, sizeof start);
    memcpy(model->goal, goal, sizeof goal);
    return NATIVE_OK;
}
