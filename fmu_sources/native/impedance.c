/* Reproduces fmu_sources/cores/impedance.py: the numpy laws ReadableJacobianTransposePd (paper Sec. V) and
 * ReadableInverseDynamicsImpedance (paper eq. 10), operation for operation as their numba twins in
 * fmu_sources/compiled/impedance.py do; LAPACK dposv replaced by a Cholesky solve. See impedance.h. */
#include "impedance.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "kernels.h"  /* dmp_repr: Python's repr of a float, for the messages */
#include "rotation.h" /* rot_log3 = pinocchio.log3 */

/* _not_positive_definite: the refusal of a failed Cholesky factorisation. */
static NativeStatus not_positive_definite(int info, char *why, size_t why_size) {
    return native_refuse(why, why_size, NATIVE_REFUSED,
                         "task-space matrix is not positive definite (singular configuration?), Cholesky info %d",
                         info);
}

/* np.allclose(a, b) on one pair: |a - b| <= 1e-8 + 1e-5 |b|. */
static int close_enough(double a, double b) { return fabs(a - b) <= 1e-8 + 1e-5 * fabs(b); }

/* _lambda_inverse for a full 3 x 3: finite, np.allclose(lam, lam.T) and every eigenvalue > 0, here as a
 * Cholesky factorisation of its lower triangle (what np.linalg.eigvalsh reads) succeeding. */
static int symmetric_positive_definite(const double m[9]) {
    double lower[9];
    for (int i = 0; i < 9; i++) {
        if (!isfinite(m[i])) return 0;
    }
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 3; j++) {
            if (!close_enough(m[3 * i + j], m[3 * j + i])) return 0;
            lower[3 * i + j] = i >= j ? m[3 * i + j] : m[3 * j + i];
        }
    }
    double b[3] = {0.0, 0.0, 0.0}, x[3];
    return impedance_spd_solve(lower, b, 3, x) == 0; /* reads the upper triangle of lower: the lower of m */
}

/* np.linalg.inv of a 3 x 3 (row-major), by its adjugate over its determinant. */
static void inverse3(const double m[9], double out[9]) {
    double c00 = m[4] * m[8] - m[5] * m[7], c01 = m[5] * m[6] - m[3] * m[8], c02 = m[3] * m[7] - m[4] * m[6];
    double inv_det = 1.0 / (m[0] * c00 + m[1] * c01 + m[2] * c02);
    out[0] = c00 * inv_det;
    out[1] = (m[2] * m[7] - m[1] * m[8]) * inv_det;
    out[2] = (m[1] * m[5] - m[2] * m[4]) * inv_det;
    out[3] = c01 * inv_det;
    out[4] = (m[0] * m[8] - m[2] * m[6]) * inv_det;
    out[5] = (m[2] * m[3] - m[0] * m[5]) * inv_det;
    out[6] = c02 * inv_det;
    out[7] = (m[1] * m[6] - m[0] * m[7]) * inv_det;
    out[8] = (m[0] * m[4] - m[1] * m[3]) * inv_det;
}

/* ReadableJacobianTransposePd.__init__ / ReadableInverseDynamicsImpedance.__init__ (and _ReadableLaw's). */
NativeStatus impedance_init(const ImpedanceParams *params, int nv, int orientation, ImpedanceLaw *law,
                            ImpedanceState *state, char *why, size_t why_size) {
    if (nv < 1 || nv > IMPEDANCE_MAX_JOINTS) {
        return native_refuse(why, why_size, NATIVE_REFUSED, "the impedance law takes 1 to %d joints, got %d",
                             IMPEDANCE_MAX_JOINTS, nv);
    }
    const int id = params->law == IMPEDANCE_INVERSE_DYNAMICS;
    if (id && params->Lambda_d_full && !symmetric_positive_definite(params->Lambda_d_matrix)) {
        const double *m = params->Lambda_d_matrix;
        char t[9][32];
        for (int i = 0; i < 9; i++) dmp_repr(m[i], t[i], sizeof t[i]);
        return native_refuse(why, why_size, NATIVE_REFUSED,
                             "Lambda_d must be symmetric positive definite, got [[%s, %s, %s], [%s, %s, %s], [%s, %s, %s]]",
                             t[0], t[1], t[2], t[3], t[4], t[5], t[6], t[7], t[8]);
    }
    memset(law, 0, sizeof *law);
    law->law = id ? IMPEDANCE_INVERSE_DYNAMICS : IMPEDANCE_JACOBIAN_TRANSPOSE;
    law->nv = nv;
    law->orientation = orientation ? 1 : 0;
    law->K_o = params->K_o;
    law->D_o = params->D_o;
    law->D_null = params->D_null;
    const int task_dims = law->orientation ? 6 : 3;
    for (int i = 0; i < 3; i++) {
        law->stiffness[i] = id ? params->K_d[i] : params->K_p[i];
        law->damping[i] = id ? params->D_d[i] : params->D_p[i];
    }
    if (id) {
        law->null = nv > 3; /* joints left over by the 3-D position task: tau_0 */
        if (params->Lambda_d_full) {
            inverse3(params->Lambda_d_matrix, law->Lambda_inv);
        } else {
            for (int i = 0; i < 3; i++) law->Lambda_inv[4 * i] = 1.0 / params->Lambda_d[i]; /* np.diag(1 / Lambda_d) */
        }
    } else {
        law->null = nv > task_dims && params->D_null > 0.0; /* redundant arm: null-space damping */
    }
    impedance_reset(state);
    return NATIVE_OK;
}

void impedance_reset(ImpedanceState *state) {
    memset(state, 0, sizeof *state);
}

void impedance_hold_orientation(ImpedanceState *state, const double R0[9]) {
    for (int i = 0; i < 9; i++) state->R0[i] = R0[i];
    for (int i = 0; i < 3; i++) state->w_r[i] = 0.0;
    state->held = 1;
}

void impedance_track_orientation(ImpedanceState *state, const double R_r[9], const double w_r[3]) {
    for (int i = 0; i < 9; i++) state->R0[i] = R_r[i];
    for (int i = 0; i < 3; i++) state->w_r[i] = w_r[i];
    state->held = 1;
}

/* _ReadableLaw._orientation_moment: m_o = -K_o log3(R R0^T) - D_o (w - w_r) (= K_o log3(R0 R^T) - ...). */
void impedance_orientation_moment(const ImpedanceLaw *law, ImpedanceState *state, const double R[9],
                                  const double w[3], double m[3]) {
    if (!state->held) impedance_hold_orientation(state, R);
    const double *R0 = state->R0;
    double rel[9], d[3];
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 3; j++) { /* (R R0^T)_ij = sum_k R_ik R0_jk */
            rel[3 * i + j] = R[3 * i] * R0[3 * j] + R[3 * i + 1] * R0[3 * j + 1] + R[3 * i + 2] * R0[3 * j + 2];
        }
    }
    rot_log3(rel, d);
    for (int i = 0; i < 3; i++) m[i] = -law->K_o * d[i] - law->D_o * (w[i] - state->w_r[i]);
}

/* _spd_solve (LAPACK dposv, upper triangle): A = U^T U, here as L = U^T kept in the strict lower
 * triangle of a copy, with the reciprocals of its diagonal (fmu_sources.compiled.impedance.spd_solve). */
int impedance_spd_solve(const double *A, const double *b, int n, double *x) {
    double f[36], inv[6];
    for (int j = 0; j < n; j++) {
        double s = A[n * j + j];
        for (int k = 0; k < j; k++) s -= f[n * j + k] * f[n * j + k];
        if (!(s > 0.0)) return j + 1; /* LAPACK's info: the leading minor of order j + 1 (NaN too) */
        inv[j] = 1.0 / sqrt(s);
        for (int i = j + 1; i < n; i++) {
            double t = A[n * j + i]; /* A[i, j] = A[j, i], from the upper triangle */
            for (int k = 0; k < j; k++) t -= f[n * i + k] * f[n * j + k];
            f[n * i + j] = t * inv[j];
        }
    }
    for (int i = 0; i < n; i++) { /* L z = b */
        double s = b[i];
        for (int k = 0; k < i; k++) s -= f[n * i + k] * x[k];
        x[i] = s * inv[i];
    }
    for (int i = n - 1; i >= 0; i--) { /* L^T x = z */
        double s = x[i];
        for (int k = i + 1; k < n; k++) s -= f[n * k + i] * x[k];
        x[i] = s * inv[i];
    }
    return 0;
}

/* ReadableJacobianTransposePd.torque (Sec. V), the null-space term as
 * (I - J^T (J J^T)^-1 J)(-D_n qd) = J^T (D_n (J J^T)^-1 J qd) - D_n qd. */
static NativeStatus jacobian_transpose(const ImpedanceLaw *law, ImpedanceState *state, const ImpedanceDynamics *dyn,
                                       const double y[3], const double y_dot[3], ImpedanceOutput *out, char *why,
                                       size_t why_size) {
    const int nv = law->nv;
    const double *J = dyn->J, *v = out->twist;
    double wrench[6];
    for (int i = 0; i < 3; i++) {
        wrench[i] = -law->stiffness[i] * (dyn->p[i] - y[i]) - law->damping[i] * (v[i] - y_dot[i]);
    }
    int dims = 3;
    if (law->orientation) {
        dims = 6;
        impedance_orientation_moment(law, state, dyn->R, out->twist + 3, wrench + 3);
    }
    const double dn = law->D_null;
    if (law->null) {
        double jjt[36], x[6];
        for (int i = 0; i < dims; i++) {
            for (int k = i; k < dims; k++) { /* the upper triangle of J J^T: what the solve reads */
                double s = 0.0;
                for (int j = 0; j < nv; j++) s += J[nv * i + j] * J[nv * k + j];
                jjt[dims * i + k] = s;
            }
        }
        int info = impedance_spd_solve(jjt, out->twist, dims, x); /* (J J^T)^-1 J qd */
        if (info != 0) return not_positive_definite(info, why, why_size);
        for (int i = 0; i < dims; i++) wrench[i] += dn * x[i];
    }
    for (int j = 0; j < nv; j++) {
        double s = 0.0;
        for (int i = 0; i < dims; i++) s += wrench[i] * J[nv * i + j];
        out->tau[j] = s + (law->null ? dyn->g[j] - dyn->qd[j] * dn : dyn->g[j]);
    }
    return NATIVE_OK;
}

/* ReadableInverseDynamicsImpedance.torque (eq. 10 by operational-space control). */
static NativeStatus inverse_dynamics(const ImpedanceLaw *law, ImpedanceState *state, const ImpedanceDynamics *dyn,
                                     const double y[3], const double y_dot[3], const double y_ddot[3],
                                     ImpedanceOutput *out, char *why, size_t why_size) {
    const int nv = law->nv;
    const double *J = dyn->J, *v = out->twist, *L = law->Lambda_inv;
    double f[3], rhs[3], jm[3 * IMPEDANCE_MAX_JOINTS], tau0[IMPEDANCE_MAX_JOINTS];
    for (int i = 0; i < 3; i++) f[i] = law->damping[i] * (v[i] - y_dot[i]) + law->stiffness[i] * (dyn->p[i] - y[i]);
    for (int i = 0; i < 3; i++) { /* a = y_ddot - Lambda_d^-1 (D_d (v - y_dot) + K_d (p - y)) */
        out->a[i] = y_ddot[i] - (L[3 * i] * f[0] + L[3 * i + 1] * f[1] + L[3 * i + 2] * f[2]);
        rhs[i] = out->a[i] - dyn->bias[i];
    }
    for (int i = 0; i < 3; i++) { /* J_p M^-1, 3 x nv */
        for (int j = 0; j < nv; j++) {
            double s = 0.0;
            for (int k = 0; k < nv; k++) s += J[nv * i + k] * dyn->Minv[nv * k + j];
            jm[nv * i + j] = s;
        }
    }
    if (law->null) { /* tau_0 = J_w^T m_o - D_null qd; rhs -= J_p M^-1 tau_0 */
        for (int j = 0; j < nv; j++) tau0[j] = dyn->qd[j] * -law->D_null;
        if (law->orientation) {
            double m[3];
            impedance_orientation_moment(law, state, dyn->R, out->twist + 3, m);
            for (int j = 0; j < nv; j++) tau0[j] += m[0] * J[nv * 3 + j] + m[1] * J[nv * 4 + j] + m[2] * J[nv * 5 + j];
        }
        for (int i = 0; i < 3; i++) {
            double s = 0.0;
            for (int j = 0; j < nv; j++) s += jm[nv * i + j] * tau0[j];
            rhs[i] -= s;
        }
    }
    double lp_inv[9], x[3];
    for (int i = 0; i < 3; i++) {
        for (int k = i; k < 3; k++) { /* the upper triangle of Lambda_p^-1 = J_p M^-1 J_p^T */
            double s = 0.0;
            for (int j = 0; j < nv; j++) s += jm[nv * i + j] * J[nv * k + j];
            lp_inv[3 * i + k] = s;
        }
    }
    int info = impedance_spd_solve(lp_inv, rhs, 3, x); /* Lambda_p (a - Jdot_p qd - J_p M^-1 tau_0) */
    if (info != 0) return not_positive_definite(info, why, why_size);
    for (int j = 0; j < nv; j++) {
        double s = x[0] * J[j] + x[1] * J[nv + j] + x[2] * J[2 * nv + j];
        out->tau[j] = s + (law->null ? dyn->g[j] + tau0[j] : dyn->g[j]);
    }
    return NATIVE_OK;
}

NativeStatus impedance_torque(const ImpedanceLaw *law, ImpedanceState *state, const ImpedanceDynamics *dyn,
                              const double y[3], const double y_dot[3], const double y_ddot[3],
                              ImpedanceOutput *out, char *why, size_t why_size) {
    const int nv = law->nv;
    for (int i = 0; i < 6; i++) { /* ReadableKinematics.update: (v, w) = J qd */
        double s = 0.0;
        for (int j = 0; j < nv; j++) s += dyn->J[nv * i + j] * dyn->qd[j];
        out->twist[i] = s;
    }
    if (law->law == IMPEDANCE_JACOBIAN_TRANSPOSE) {
        out->a[0] = out->a[1] = out->a[2] = 0.0;
        return jacobian_transpose(law, state, dyn, y, y_dot, out, why, why_size);
    }
    return inverse_dynamics(law, state, dyn, y, y_dot, y_ddot, out, why, why_size);
}
