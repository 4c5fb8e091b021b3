/* Reproduces fmu_sources/dmp/coupled_readable.py (ReadableCoupledDmp) with the RK4 tables of
 * fmu_sources/dmp/coupled.py (rk4_stage_polynomials, rk4_split_polynomials) and the phase stop of
 * fmu_sources/dmp/phase_stop.py; the operations in the order of fmu_sources/compiled/dmp.py. */
#include "coupled_dmp.h"

#include <math.h>
#include <string.h>

/* ---- RK4 tables -------------------------------------------------------------------------------- */

static void matmul4(const double a[4][4], const double b[4][4], double c[4][4]) {
    for (int i = 0; i < 4; i++) {
        for (int j = 0; j < 4; j++) {
            double s = 0.0;
            for (int k = 0; k < 4; k++) s += a[i][k] * b[k][j];
            c[i][j] = s;
        }
    }
}

/* _pair_system and rk4_stage_polynomials / rk4_split_polynomials: with N = delta A0, A0 the matrix of
 * (8), (9) on one axis (X = y_d, y, z_d, z), RK4 over one step is X1 = (sum_n delta^n H_n) S:
 *   H_n[:, :4] = A0^n / n!,  H_n[:, col] = coef_{n-1} (A0^{n-1} vec) / 6 for each input column. */
void dmp_rk4_polynomials(double k, double d, double k_c, int split, double h[5][4][9]) {
    double p[5][4][4] = {{{0}}};
    const double a0[4][4] = {{0.0, 0.0, 1.0, 0.0}, {0.0, 0.0, 0.0, 1.0}, {-k, 0.0, -d, 0.0}, {0.0, -(k - k_c), 0.0, -d}};
    const double bc[4] = {0.0, 0.0, 1.0, 1.0}, bp[4] = {0.0, 0.0, 0.0, -k_c};
    for (int i = 0; i < 4; i++) p[0][i][i] = 1.0;
    memcpy(p[1], a0, sizeof a0);
    matmul4(a0, a0, p[2]);
    matmul4(p[2], a0, p[3]);  /* np.linalg.matrix_power: (A A) A */
    matmul4(p[2], p[2], p[4]); /* and (A^2)(A^2) */
    /* the input columns: (column, coefficients of N^0..N^3, vector) */
    static const double fixed_coef[4][4] = {{1.0, 1.0, 0.5, 0.25}, {4.0, 2.0, 0.5}, {1.0}, {6.0, 3.0, 1.0, 0.25}};
    static const int fixed_len[4] = {4, 3, 1, 4}, fixed_col[4] = {4, 5, 6, 7};
    static const double split_coef[5][4] = {{1.0, 1.0, 0.5, 0.25}, {2.0, 1.0, 0.5}, {2.0, 1.0}, {1.0}, {6.0, 3.0, 1.0, 0.25}};
    static const int split_len[5] = {4, 3, 2, 1, 4}, split_col[5] = {4, 5, 6, 7, 8};
    const double factorial[5] = {1.0, 1.0, 2.0, 6.0, 24.0};
    memset(h, 0, sizeof(double) * 5 * 4 * 9);
    int columns = split ? 5 : 4;
    for (int n = 0; n < 5; n++) {
        for (int i = 0; i < 4; i++) {
            for (int j = 0; j < 4; j++) h[n][i][j] = p[n][i][j] / factorial[n];
        }
        if (n >= 1) {
            int j = n - 1;
            for (int c = 0; c < columns; c++) {
                int len = split ? split_len[c] : fixed_len[c], col = split ? split_col[c] : fixed_col[c];
                double coef = split ? split_coef[c][j < 4 ? j : 0] : fixed_coef[c][j < 4 ? j : 0];
                const double *vec = (col == (split ? 8 : 7)) ? bp : bc;
                if (j >= len) continue;
                for (int i = 0; i < 4; i++) {
                    double s = 0.0;
                    for (int q = 0; q < 4; q++) s += p[j][i][q] * vec[q];
                    h[n][i][col] = coef * s / 6.0;
                }
            }
        }
        if (!split) {
            for (int i = 0; i < 4; i++) h[n][i][8] = h[n][i][4] + h[n][i][5] + h[n][i][6]; /* k g column */
        }
    }
}

/* ---- helpers ----------------------------------------------------------------------------------- */

static NativeStatus finite3(const char *name, const double v[3], char *why, size_t why_size) {
    char text[128];
    for (int a = 0; a < 3; a++) {
        if (!isfinite(v[a])) {
            return native_refuse(why, why_size, NATIVE_REFUSED, "%s must be finite, got %s", name,
                                 dmp_repr_list(v, 3, text, sizeof text));
        }
    }
    return NATIVE_OK;
}

/* ReadableCoupledDmp._goal_forcing: f = u a_g (g - y0) + (b_0 + b_g (g - y0)) u phi per axis; with
 * span weights u phi is scaled by g - y0. */
static void goal_forcing(const CoupledDmp *dmp, double u, const double g[3], const double uphi[3], double f[3]) {
    const double a_g = dmp->goal_coef[0], b_0 = dmp->goal_coef[1], b_g = dmp->goal_coef[2];
    for (int a = 0; a < 3; a++) {
        double s = g[a] - dmp->model.start[a];
        double h = dmp->span ? uphi[a] * s : uphi[a];
        f[a] = u * a_g * s + (b_0 + b_g * s) * h;
    }
}

/* _set_goal_terms: the drive weights a + b w of c(x) = k g + u (a + b phi) and the goal filter's raw
 * weights; no G(delta) cached for them. */
static void set_goal_terms(CoupledDmp *dmp) {
    const DmpModel *m = &dmp->model;
    double a[3], b[3];
    dmp_drive_coefficients(m->formulation, m->goal, m->start, m->k, a, b);
    for (int i = 0; i < m->kernels.n; i++) {
        for (int c = 0; c < 3; c++) dmp->drive_weights[3 * i + c] = a[c] + b[c] * m->weights[3 * i + c];
    }
    if (dmp->goal_filter) {
        memcpy(dmp->raw_weights, dmp->span ? dmp->span_weights : m->weights, sizeof dmp->raw_weights);
        dmp_goal_coefficients(m->formulation, m->k, dmp->goal_coef);
    }
    dmp->delta = NAN;
}

/* _refresh_drive: f(x) at the current phase and goal. */
static void refresh_drive(CoupledDmp *dmp) {
    const DmpKernels *kern = &dmp->model.kernels;
    double x = dmp->phase, u = dmp_canonical_gating(&dmp->model.canonical, x);
    int far = dmp_kernels_outside(kern, x, x);
    if (!dmp->goal_filter) {
        dmp_kernel_sum(kern, dmp->drive_weights, x, u, far, dmp->f);
        return;
    }
    double uphi[3];
    dmp_kernel_sum(kern, dmp->raw_weights, x, u, far, uphi);
    goal_forcing(dmp, u, dmp->g_f, uphi, dmp->f);
}

/* (|e|, tau_a) of eq. (8) for e = p - y: adaptive_tau(tau, max(|e|, stop_error), a_sig, c_sig);
 * returns 0 for a non-finite error under the phase stop. */
static int error_tau(const CoupledDmp *dmp, const double p[3], double *norm, double *tau_a) {
    double e0 = p[0] - dmp->x[1][0], e1 = p[1] - dmp->x[1][1], e2 = p[2] - dmp->x[1][2];
    *norm = sqrt(e0 * e0 + e1 * e1 + e2 * e2);
    *tau_a = dmp->model.tau;
    if (!dmp->phase_stop) return 1;
    double stop = dmp->stop_error > *norm ? dmp->stop_error : *norm; /* Python's max(|e|, stop_error) */
    if (!isfinite(stop)) {
        *tau_a = stop;
        return 0;
    }
    double exponent = dmp->a_sig * (stop - dmp->c_sig);
    if (DMP_MAX_EXPONENT < exponent) exponent = DMP_MAX_EXPONENT;
    *tau_a = dmp->model.tau * (1.0 + exp(exponent));
    return 1;
}

static NativeStatus refuse_error(double stop, char *why, size_t why_size) {
    char text[32];
    return native_refuse(why, why_size, NATIVE_REFUSED, "tracking error norm |e| must be finite, got %s",
                         dmp_repr(stop, text, sizeof text));
}

/* G(delta) = sum_n delta^n H_n unless cached for this delta. */
static void polynomial(CoupledDmp *dmp, double h[5][4][9], double delta) {
    if (dmp->delta == delta) return;
    double d2 = delta * delta, d3 = d2 * delta, d4 = d3 * delta;
    for (int r = 0; r < 4; r++) {
        for (int j = 0; j < 9; j++) {
            dmp->gmat[r][j] = h[0][r][j] + delta * h[1][r][j] + d2 * h[2][r][j] + d3 * h[3][r][j] + d4 * h[4][r][j];
        }
    }
    dmp->delta = delta;
}

/* Rows y_d, y, z_d, z of G(delta) S on axis a: the new X from the old and the stack entries s[0..4]
 * that follow X in S. */
static void advance_axis(CoupledDmp *dmp, int a, const double s[5]) {
    double v[9] = {dmp->x[0][a], dmp->x[1][a], dmp->x[2][a], dmp->x[3][a], s[0], s[1], s[2], s[3], s[4]};
    double out[4];
    for (int r = 0; r < 4; r++) {
        double sum = dmp->gmat[r][0] * v[0];
        for (int j = 1; j < 9; j++) sum += dmp->gmat[r][j] * v[j];
        out[r] = sum;
    }
    for (int r = 0; r < 4; r++) dmp->x[r][a] = out[r];
}

/* ---- configuration ------------------------------------------------------------------------------ */

NativeStatus coupled_dmp_init(CoupledDmp *dmp, const DmpModel *model, double a_sig, double c_sig, int coupling,
                              int phase_stop, DmpIntegrator integrator, const double *alpha_g,
                              const double *span_weights, char *why, size_t why_size) {
    char text[32];
    if (!(isfinite(a_sig) && a_sig >= 0.0)) { /* check_phase_stop */
        return native_refuse(why, why_size, NATIVE_REFUSED, "a_sig must be a finite number >= 0, got %s",
                             dmp_repr(a_sig, text, sizeof text));
    }
    if (!(isfinite(c_sig) && c_sig > 0.0)) {
        return native_refuse(why, why_size, NATIVE_REFUSED, "c_sig must be a finite number > 0, got %s",
                             dmp_repr(c_sig, text, sizeof text));
    }
    if (alpha_g && !(isfinite(*alpha_g) && *alpha_g > 0.0)) {
        return native_refuse(why, why_size, NATIVE_REFUSED, "alpha_g must be a finite number > 0, got %s",
                             dmp_repr(*alpha_g, text, sizeof text));
    }
    if (integrator != DMP_RK4 && integrator != DMP_EULER) {
        return native_refuse(why, why_size, NATIVE_REFUSED, "integrator must be one of rk4, euler; got %d", (int)integrator);
    }
    memset(dmp, 0, sizeof *dmp);
    dmp->a_sig = a_sig;
    dmp->c_sig = c_sig;
    dmp->coupling = coupling != 0;
    dmp->phase_stop = phase_stop != 0;
    dmp->integrator = integrator;
    dmp->goal_filter = alpha_g != NULL;
    dmp->alpha_g = alpha_g ? *alpha_g : 0.0;
    dmp->span = span_weights != NULL;
    if (span_weights) memcpy(dmp->span_weights, span_weights, sizeof(double) * 3 * (size_t)model->kernels.n);
    dmp->stop_error = 0.0;
    dmp->tau_a = model->tau;
    coupled_dmp_set_model(dmp, model);
    return NATIVE_OK;
}

void coupled_dmp_set_model(CoupledDmp *dmp, const DmpModel *model) {
    if (&dmp->model != model) memcpy(&dmp->model, model, sizeof *model);
    dmp->k_c = dmp->coupling ? model->k : 0.0;
    dmp->k_y = model->k - dmp->k_c;
    dmp_rk4_polynomials(model->k, model->d, dmp->k_c, 0, dmp->h_fixed);
    if (dmp->goal_filter) dmp_rk4_polynomials(model->k, model->d, dmp->k_c, 1, dmp->h_goal);
    memcpy(dmp->g_f, model->goal, sizeof dmp->g_f);
    memcpy(dmp->goal_target, model->goal, sizeof dmp->goal_target);
    set_goal_terms(dmp);
    coupled_dmp_reset(dmp, NULL, NULL, 0);
}

NativeStatus coupled_dmp_set_goal(CoupledDmp *dmp, const double goal[3], char *why, size_t why_size) {
    NativeStatus status = finite3("goal", goal, why, why_size); /* DmpModel.with_goal */
    if (status != NATIVE_OK) return status;
    memcpy(dmp->model.goal, goal, sizeof dmp->model.goal);
    memcpy(dmp->g_f, goal, sizeof dmp->g_f); /* the fixed goal is the model's too */
    memcpy(dmp->goal_target, goal, sizeof dmp->goal_target);
    set_goal_terms(dmp);
    refresh_drive(dmp);
    return NATIVE_OK;
}

NativeStatus coupled_dmp_reset(CoupledDmp *dmp, const double *start, char *why, size_t why_size) {
    if (start) {
        NativeStatus status = finite3("start", start, why, why_size); /* DmpModel.with_start */
        if (status != NATIVE_OK) return status;
        memcpy(dmp->model.start, start, sizeof dmp->model.start);
        set_goal_terms(dmp);
    }
    memcpy(dmp->g_f, dmp->model.goal, sizeof dmp->g_f);
    memset(dmp->x, 0, sizeof dmp->x);
    memcpy(dmp->x[0], dmp->model.start, sizeof dmp->x[0]);
    memcpy(dmp->x[1], dmp->model.start, sizeof dmp->x[1]);
    dmp->phase = dmp_canonical_start(&dmp->model.canonical);
    refresh_drive(dmp);
    double y[3] = {dmp->x[1][0], dmp->x[1][1], dmp->x[1][2]};
    return coupled_dmp_evaluate(dmp, y, why, why_size);
}

void coupled_dmp_get_state(const CoupledDmp *dmp, double state[COUPLED_DMP_STATE_SIZE]) {
    memcpy(state, dmp->x, sizeof(double) * 12);
    state[12] = dmp->phase;
    memcpy(state + 13, dmp->f, sizeof(double) * 3);
    memcpy(state + 16, dmp->g_f, sizeof(double) * 3);
}

NativeStatus coupled_dmp_set_state(CoupledDmp *dmp, const double state[COUPLED_DMP_STATE_SIZE], char *why,
                                   size_t why_size) {
    char text[32];
    for (int i = 0; i < COUPLED_DMP_STATE_SIZE; i++) { /* numpy prints the whole array; the C names the entry */
        if (!isfinite(state[i])) {
            return native_refuse(why, why_size, NATIVE_REFUSED,
                                 "a CoupledDmp state is %d finite numbers, got state[%d] = %s", COUPLED_DMP_STATE_SIZE,
                                 i, dmp_repr(state[i], text, sizeof text));
        }
    }
    memcpy(dmp->x, state, sizeof(double) * 12);
    dmp->phase = state[12];
    memcpy(dmp->f, state + 13, sizeof(double) * 3);
    if (dmp->goal_filter) memcpy(dmp->g_f, state + 16, sizeof(double) * 3);
    dmp->evaluated = 0;
    return NATIVE_OK;
}

/* ---- the two calls of a cycle ----------------------------------------------------------------- */

/* evaluate: y_dot = z / tau_a, y_ddot = ((k g + f) - ((k - k_c) y + d z + k_c p)) / tau_a^2 (eq. 9). */
NativeStatus coupled_dmp_evaluate(CoupledDmp *dmp, const double p[3], char *why, size_t why_size) {
    double norm, tau_a;
    int ok = error_tau(dmp, p, &norm, &tau_a);
    dmp->error_norm = norm;
    if (!ok) return refuse_error(tau_a, why, why_size);
    dmp->tau_a = tau_a;
    double inv = 1.0 / tau_a, inv2 = inv * inv;
    const double k = dmp->model.k, d = dmp->model.d;
    for (int a = 0; a < 3; a++) {
        double y = dmp->x[1][a], z = dmp->x[3][a];
        dmp->p_eval[a] = p[a];
        dmp->e[a] = p[a] - y;
        dmp->y_dot[a] = z * inv;
        dmp->y_ddot[a] = ((k * dmp->g_f[a] + dmp->f[a]) - (dmp->k_y * y + d * z + dmp->k_c * p[a])) * inv2;
    }
    dmp->evaluated = 1;
    return NATIVE_OK;
}

NativeStatus coupled_dmp_outputs(CoupledDmp *dmp, const double p[3], double out[17], char *why, size_t why_size) {
    NativeStatus status = coupled_dmp_evaluate(dmp, p, why, why_size);
    if (status != NATIVE_OK) return status;
    for (int a = 0; a < 3; a++) {
        out[a] = dmp->x[1][a];
        out[3 + a] = dmp->y_dot[a];
        out[6 + a] = dmp->y_ddot[a];
        out[9 + a] = dmp->x[0][a];
        out[12 + a] = dmp->e[a];
    }
    out[15] = dmp->phase;
    out[16] = dmp->tau_a;
    return NATIVE_OK;
}

/* RK4 of (3), (8), (9), the goal fixed: X1 = G(delta) S, S = (X, f0, f_mid, f1, p, k g). */
static void rk4_fixed_goal(CoupledDmp *dmp, const double p[3], double delta) {
    const DmpKernels *kern = &dmp->model.kernels;
    double st[4], f_mid[3], f_end[3];
    dmp_canonical_stage_phases(&dmp->model.canonical, dmp->phase, delta, st);
    int far = dmp_kernels_outside(kern, st[0], st[1]); /* one KernelEvaluator call for both phases */
    dmp_kernel_sum(kern, dmp->drive_weights, st[0], st[2], far, f_mid);
    dmp_kernel_sum(kern, dmp->drive_weights, st[1], st[3], far, f_end);
    polynomial(dmp, dmp->h_fixed, delta);
    const double k = dmp->model.k;
    for (int a = 0; a < 3; a++) {
        double s[5] = {dmp->f[a], f_mid[a], f_end[a], p[a], k * dmp->g_f[a]};
        advance_axis(dmp, a, s);
    }
    memcpy(dmp->f, f_end, sizeof f_end); /* f(x1) is the next step's f(x0) */
    dmp->phase = st[1];
}

/* _goal_rk4_step: RK4 of (3), (8), (9), (G); with a = alpha_g delta, g_1 = g_f,
 * g_2 = g_1 + a/2 (g_in - g_1), g_3 = g_1 + a/2 (g_in - g_2), g_4 = g_1 + a (g_in - g_3),
 * g_f += a/6 [(g_in - g_1) + 2 (g_in - g_2) + 2 (g_in - g_3) + (g_in - g_4)];
 * X1 = G(delta) S, S = (X, c_1..c_4, p), c_j = k g_j + f(x_j, g_j). */
static void rk4_goal_filter(CoupledDmp *dmp, const double p[3], const double t[3], double delta) {
    const DmpKernels *kern = &dmp->model.kernels;
    double st[4], hm[3], he[3];
    dmp_canonical_stage_phases(&dmp->model.canonical, dmp->phase, delta, st);
    int far = dmp_kernels_outside(kern, st[0], st[1]);
    dmp_kernel_sum(kern, dmp->raw_weights, st[0], st[2], far, hm);
    dmp_kernel_sum(kern, dmp->raw_weights, st[1], st[3], far, he);
    const double a = delta * dmp->alpha_g, k = dmp->model.k, a6 = a / 6.0;
    double g1[3], g2[3], g3[3], g4[3], g_new[3];
    for (int i = 0; i < 3; i++) {
        g1[i] = dmp->g_f[i];
        g2[i] = g1[i] + 0.5 * a * (t[i] - g1[i]);
        g3[i] = g1[i] + 0.5 * a * (t[i] - g2[i]);
        g4[i] = g1[i] + a * (t[i] - g3[i]);
        g_new[i] = g1[i] + a6 * ((t[i] - g1[i]) + 2.0 * (t[i] - g2[i]) + 2.0 * (t[i] - g3[i]) + (t[i] - g4[i]));
    }
    double f2[3], f3[3], f4[3], f_new[3];
    goal_forcing(dmp, st[2], g2, hm, f2);
    goal_forcing(dmp, st[2], g3, hm, f3);
    goal_forcing(dmp, st[3], g4, he, f4);
    polynomial(dmp, dmp->h_goal, delta);
    for (int i = 0; i < 3; i++) {
        double s[5] = {k * g1[i] + dmp->f[i], k * g2[i] + f2[i], k * g3[i] + f3[i], k * g4[i] + f4[i], p[i]};
        advance_axis(dmp, i, s);
    }
    goal_forcing(dmp, st[3], g_new, he, f_new);
    memcpy(dmp->g_f, g_new, sizeof g_new);
    memcpy(dmp->f, f_new, sizeof f_new);
    dmp->phase = st[1];
}

/* _euler_step: y_d += delta z_d, z_d += delta (c - k y_d - d z_d)  (8);
 * y += delta z, z += delta (c - (k - k_c) y - d z - k_c p)  (9); the phase by Euler (3); with the
 * goal filter g_f += delta alpha_g (g_in - g_f) (G); then f(x) at the new phase. */
static void euler(CoupledDmp *dmp, const double p[3], const double target[3], double delta) {
    const double k = dmp->model.k, d = dmp->model.d, k_y = dmp->k_y, k_c = dmp->k_c;
    for (int a = 0; a < 3; a++) {
        double yd = dmp->x[0][a], y = dmp->x[1][a], zd = dmp->x[2][a], z = dmp->x[3][a];
        double c = k * dmp->g_f[a] + dmp->f[a];
        dmp->x[0][a] = yd + delta * zd;
        dmp->x[1][a] = y + delta * z;
        dmp->x[2][a] = zd + delta * (c - (k * yd + d * zd));
        dmp->x[3][a] = z + delta * (c - (k_y * y + d * z + k_c * p[a]));
    }
    double x_end, u_end;
    dmp_canonical_euler_step(&dmp->model.canonical, dmp->phase, delta, &x_end, &u_end);
    dmp->phase = x_end;
    const DmpKernels *kern = &dmp->model.kernels;
    int far = dmp_kernels_outside(kern, x_end, x_end);
    if (!dmp->goal_filter) {
        dmp_kernel_sum(kern, dmp->drive_weights, x_end, u_end, far, dmp->f);
        return;
    }
    double rate = delta * dmp->alpha_g, uphi[3];
    for (int a = 0; a < 3; a++) dmp->g_f[a] = dmp->g_f[a] + rate * (target[a] - dmp->g_f[a]);
    dmp_kernel_sum(kern, dmp->raw_weights, x_end, u_end, far, uphi);
    goal_forcing(dmp, u_end, dmp->g_f, uphi, dmp->f);
}

NativeStatus coupled_dmp_step(CoupledDmp *dmp, const double p[3], double dt, const double *target, int *ignored,
                              char *why, size_t why_size) {
    double tau_a;
    if (ignored) *ignored = 0;
    if (dmp->evaluated && p[0] == dmp->p_eval[0] && p[1] == dmp->p_eval[1] && p[2] == dmp->p_eval[2]) {
        tau_a = dmp->tau_a;
    } else {
        double norm;
        if (!error_tau(dmp, p, &norm, &tau_a)) return refuse_error(tau_a, why, why_size);
    }
    const double *t = target ? target : dmp->goal_target;
    dmp->evaluated = 0;
    double delta = dt / tau_a;
    if (dmp->integrator == DMP_EULER) {
        euler(dmp, p, t, delta);
    } else if (dmp->goal_filter) {
        rk4_goal_filter(dmp, p, t, delta);
    } else {
        rk4_fixed_goal(dmp, p, delta);
    }
    if (!dmp->goal_filter && ignored && (t[0] != dmp->g_f[0] || t[1] != dmp->g_f[1] || t[2] != dmp->g_f[2])) {
        *ignored = 1;
    }
    return NATIVE_OK;
}
