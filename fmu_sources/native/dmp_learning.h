/* A learned DMP (fmu_sources/dmp/model.py: DmpModel) and learning its weights from a demonstration
 * (fmu_sources/dmp/learning.py: learn, least_squares and lwr; the drive coefficients of
 * fmu_sources/dmp/formulation.py).
 *
 * With the drive c = k g + u (a + b phi), a demonstration (y, yd, ydd) over tau asks at each sample
 *     target_t = tau^2 ydd + d tau yd + k y - k g - u a = xi_t phi(x_t),   xi = u b      (15)
 * bio (eq. 5): a = -k (g - y0), b = k; classic: a = 0, b = g - y0.
 * least_squares: min_w sum_t (target_t - xi_t phi(x_t))^2 per axis (numpy: np.linalg.lstsq, an SVD;
 * here Householder QR with column pivoting, and the minimum-norm solution when rank-deficient);
 * lwr: w_i = sum_t psi_i xi target / sum_t psi_i xi^2 (Ijspeert et al. 2013, eq. 2.14).
 *
 * Learning runs at initialization: it allocates its work arrays and frees them before returning.
 */
#ifndef DMPCOSIM_DMP_LEARNING_H
#define DMPCOSIM_DMP_LEARNING_H

#include <stddef.h>

#include "canonical.h"
#include "demonstration.h"
#include "kernels.h"
#include "native.h"

typedef enum { DMP_BIO = 0, DMP_CLASSIC = 1 } DmpFormulation;
typedef enum { DMP_LEAST_SQUARES = 0, DMP_LWR = 1 } DmpRegression;

/* DmpModel: everything that defines a 3-D DMP's desired motion (eqs. 3-5, 8). Plain old data. */
typedef struct {
    DmpFormulation formulation;
    DmpCanonical canonical; /* the clock (and alpha_s for the exponential phase) */
    double tau, k, d, alpha_s;
    double start[3], goal[3];
    DmpKernels kernels;
    double weights[3 * DMP_MAX_KERNELS]; /* kernel-major: weights[3 i + a] */
} DmpModel;

/* The options of learn() (its keyword arguments). */
typedef struct {
    int n_kernels;
    DmpFormulation formulation;
    DmpClock clock;
    double k, d, alpha_s;
    const double *tau;  /* NULL: the demonstration's duration */
    DmpRegression regression;
    const double *goal; /* NULL: the demonstration's last sample (3 numbers otherwise) */
} DmpLearnOptions;

/* learn(demo, ...): the DmpModel fitted to demo (kernels at canonical.kernel_centers, widths by
 * kernel_widths, weights by the regression). Refusals as the Python's ValueError. */
NativeStatus dmp_learn(const DmpDemonstration *demo, const DmpLearnOptions *options, DmpModel *model, char *why,
                       size_t why_size);

/* formulation.drive_coefficients: the per-axis (a, b) of c = k g + u (a + b phi). */
void dmp_drive_coefficients(DmpFormulation formulation, const double g[3], const double y0[3], double k, double a[3],
                            double b[3]);

/* formulation.goal_coefficients: (a_g, b_0, b_g) with a = a_g (g - y0), b = b_0 + b_g (g - y0). */
void dmp_goal_coefficients(DmpFormulation formulation, double k, double coef[3]);

/* The names of the choices ("bio", "classic"; "least_squares", "lwr") into the enums; refused as
 * checks.one_of. */
NativeStatus dmp_formulation_from_name(const char *name, DmpFormulation *formulation, char *why, size_t why_size);
NativeStatus dmp_regression_from_name(const char *name, DmpRegression *regression, char *why, size_t why_size);

/* np.linalg.lstsq(A, B, rcond=None)[0] for A (m x n, column-major: A[i + m j]; overwritten) and
 * nrhs right-hand sides B (m x nrhs, column-major; overwritten) into X (n x nrhs): Householder QR
 * with column pivoting, rank where |R_kk| > eps max(m, n) |R_00|, the minimum-norm solution when
 * rank-deficient. Returns 0 when out of memory. Exposed for the tests. */
int dmp_lstsq(int m, int n, double *A, int nrhs, double *B, double *X);

#endif
