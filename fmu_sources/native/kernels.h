/* Gaussian kernels and the normalised forcing sum of the paper's eq. (4).
 *
 * Reproduces fmu_sources/dmp/kernels.py (kernel_widths, GaussianKernels, safe_span, kernel_table,
 * KernelEvaluator) and the compiled sum fmu_sources/compiled/dmp.py (kernel_sum).
 *
 *   psi_i(x) = exp(-h_i (x - c_i)^2),   phi(x) = sum_i w_i psi_i(x) / sum_i psi_i(x)     (4)
 *
 * Weights are 3 per kernel, kernel-major: weights[3 i + a] is w_i on axis a (a = 0, 1, 2).
 * Everything is plain old data (fixed arrays of DMP_MAX_KERNELS), so a struct that holds a
 * DmpKernels can be saved and restored by memcpy.
 */
#ifndef DMPCOSIM_KERNELS_H
#define DMPCOSIM_KERNELS_H

#include <stddef.h>

#include "native.h"

/* Largest number of kernels (fmu_sources.cores.coupled_dmp.MAX_KERNELS). */
#define DMP_MAX_KERNELS 1000

/* fmu_sources.dmp.kernels.SAFE_EXPONENT: below it a kernel's activation may underflow. */
#define DMP_SAFE_EXPONENT (-600.0)

/* exp(x) rounds to 0.0 for every x below this (fmu_sources.compiled.dmp.UNDERFLOW). */
#define DMP_UNDERFLOW (-746.0)
/* A kernel whose exponent is this far below the largest one (psi_i < 2e-22 psi_max) is left out of
 * the sums of eq. (4): that changes the normalised sum by less than n 2e-22 max|w|, and skipping
 * its exp() halves the cost of a DMP step at 30 kernels. The readable (numpy) twin sums every kernel;
 * tests/unit/test_native_dmp.py bounds the difference. */
#define DMP_NEGLIGIBLE (-50.0)

typedef struct {
    int n;                               /* number of kernels, 2 .. DMP_MAX_KERNELS */
    double centers[DMP_MAX_KERNELS];     /* c_i */
    double widths[DMP_MAX_KERNELS];      /* inverse widths h_i > 0 */
    double coef[3][DMP_MAX_KERNELS];     /* -h_i, 2 h_i c_i, -h_i c_i^2: exponent = coef0 x^2 + coef1 x + coef2 */
    double safe_lo, safe_hi;             /* outside [safe_lo, safe_hi] the sum is rescaled (safe_span) */
} DmpKernels;

/* kernel_widths: h_i = overlap / (c_{i+1} - c_i)^2, the last copied from its neighbour (n >= 2). */
void dmp_kernel_widths(const double *centers, int n, double overlap, double *widths);

/* GaussianKernels(centers, widths): checks n (2 .. DMP_MAX_KERNELS) and widths > 0, then fills
 * the exponent table (kernel_table) and the safe span (safe_span). */
NativeStatus dmp_kernels_init(DmpKernels *k, const double *centers, const double *widths, int n, char *why,
                              size_t why_size);

/* KernelEvaluator's test: whether phase x0 or x1 lies outside the safe span (rescaled sum needed). */
int dmp_kernels_outside(const DmpKernels *k, double x0, double x1);

/* gain * phi(x) of eq. (4) into out[0..2] (KernelEvaluator.evaluate_into, kernel_sum).
 * rescale = 0: exponents from the table; rescale != 0: -h_i (x - c_i)^2 shifted by its largest. */
void dmp_kernel_sum(const DmpKernels *k, const double *weights, double x, double gain, int rescale, double out[3]);

/* GaussianKernels.activations: psi_i(x) = exp(-h_i (x - c_i)^2) into psi[0..n-1]. */
void dmp_kernel_activations(const DmpKernels *k, double x, double *psi);

/* Python's repr() of a float ("0.1", "1e-05", "nan", "-inf"), for messages in the numpy code's
 * words; writes into buf (at least 32 chars) and returns buf. */
char *dmp_repr(double value, char *buf, size_t size);

/* Python's repr() of a list of floats, "[0.4, 0.2, nan]" (the numpy code's arr.tolist()!r). */
char *dmp_repr_list(const double *values, int count, char *buf, size_t size);

#endif
