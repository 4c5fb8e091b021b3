/* Reproduces fmu_sources/dmp/kernels.py (and the compiled sum of fmu_sources/compiled/dmp.py):
 * the Gaussian kernels and the normalised forcing sum of eq. (4). See kernels.h. */
#include "kernels.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* kernel_widths: h_i = overlap / |c_{i+1} - c_i|^2, h_{n-1} = h_{n-2}. */
void dmp_kernel_widths(const double *centers, int n, double overlap, double *widths) {
    for (int i = 0; i + 1 < n; i++) {
        double gap = fabs(centers[i + 1] - centers[i]);
        widths[i] = overlap / (gap * gap);
    }
    widths[n - 1] = widths[n - 2];
}

/* GaussianKernels.__init__, kernel_table and safe_span. */
NativeStatus dmp_kernels_init(DmpKernels *k, const double *centers, const double *widths, int n, char *why,
                              size_t why_size) {
    if (n < 2) {
        return native_refuse(why, why_size, NATIVE_REFUSED, "n_kernels must be an integer >= 2, got %d", n);
    }
    if (n > DMP_MAX_KERNELS) {
        return native_refuse(why, why_size, NATIVE_REFUSED, "n_kernels must be an integer from 2 to %d, got %d",
                             DMP_MAX_KERNELS, n);
    }
    for (int i = 0; i < n; i++) {
        if (!(widths[i] > 0.0)) { /* numpy prints the whole array here; the C names the element */
            char text[32];
            return native_refuse(why, why_size, NATIVE_REFUSED, "kernel widths must be %d numbers > 0, got widths[%d] = %s",
                                 n, i, dmp_repr(widths[i], text, sizeof text));
        }
    }
    k->n = n;
    int lo = 0, hi = 0; /* np.argmin / np.argmax: the first extreme */
    for (int i = 0; i < n; i++) {
        double c = centers[i], h = widths[i];
        k->centers[i] = c;
        k->widths[i] = h;
        k->coef[0][i] = -h;             /* kernel_table: -h, 2 h c, -h c^2 */
        k->coef[1][i] = 2.0 * h * c;
        k->coef[2][i] = -h * c * c;
        if (c < centers[lo]) lo = i;
        if (c > centers[hi]) hi = i;
    }
    /* safe_span: c_min - sqrt(600 / h), c_max + sqrt(600 / h) */
    k->safe_lo = centers[lo] - sqrt(-DMP_SAFE_EXPONENT / widths[lo]);
    k->safe_hi = centers[hi] + sqrt(-DMP_SAFE_EXPONENT / widths[hi]);
    return NATIVE_OK;
}

/* KernelEvaluator.evaluate_into's branch test (fmu_sources.compiled.dmp.outside). */
int dmp_kernels_outside(const DmpKernels *k, double x0, double x1) {
    return fmin(x0, x1) < k->safe_lo || fmax(x0, x1) > k->safe_hi;
}

/* KernelEvaluator.evaluate_into for one phase (fmu_sources.compiled.dmp.kernel_sum):
 * gain * sum_i w_i psi_i / sum_i psi_i, eq. (4). */
void dmp_kernel_sum(const DmpKernels *k, const double *weights, double x, double gain, int rescale, double out[3]) {
    const int n = k->n;
    const double xx = x * x;
    double ex[DMP_MAX_KERNELS];
    double peak = -INFINITY;
    for (int i = 0; i < n; i++) {
        if (rescale) {
            double r = x - k->centers[i];
            ex[i] = (r * r) * -k->widths[i];
        } else {
            ex[i] = xx * k->coef[0][i] + x * k->coef[1][i] + k->coef[2][i];
        }
        if (ex[i] > peak) peak = ex[i];
    }
    /* rescale: psi rescaled to peak at 1 (the ratio is unchanged and finite far outside). A kernel
     * below the underflow (psi_i = 0.0) or negligible beside the largest one is skipped. */
    const double shift = rescale ? peak : 0.0;
    const double lowest = fmax(DMP_UNDERFLOW, peak - shift + DMP_NEGLIGIBLE);
    double s0 = 0.0, s1 = 0.0, s2 = 0.0, total = 0.0;
    for (int i = 0; i < n; i++) {
        double e = ex[i] - shift;
        if (e < lowest) continue;
        double psi = exp(e);
        const double *w = weights + 3 * i;
        s0 += psi * w[0];
        s1 += psi * w[1];
        s2 += psi * w[2];
        total += psi;
    }
    double scale = gain / total;
    out[0] = s0 * scale;
    out[1] = s1 * scale;
    out[2] = s2 * scale;
}

/* GaussianKernels.activations: exp(-h_i (x - c_i)^2). */
void dmp_kernel_activations(const DmpKernels *k, double x, double *psi) {
    for (int i = 0; i < k->n; i++) {
        double r = x - k->centers[i];
        psi[i] = exp(-k->widths[i] * (r * r));
    }
}

/* Python's float repr: the shortest digits that read back exactly; fixed notation for decimal
 * exponents -4 .. 15 (with ".0" if integral), else d.ddde+XX. */
char *dmp_repr(double value, char *buf, size_t size) {
    if (isnan(value)) {
        snprintf(buf, size, "nan");
        return buf;
    }
    if (isinf(value)) {
        snprintf(buf, size, value > 0 ? "inf" : "-inf");
        return buf;
    }
    char sci[40];
    int digits = 1;
    for (; digits <= 17; digits++) {
        snprintf(sci, sizeof sci, "%.*e", digits - 1, value);
        if (strtod(sci, NULL) == value) break;
    }
    const char *e = strchr(sci, 'e');
    int exponent = atoi(e + 1);
    if (exponent >= -4 && exponent < 16) {
        int decimals = digits - 1 - exponent;
        if (decimals < 0) decimals = 0;
        snprintf(buf, size, "%.*f", decimals, value);
        if (!strchr(buf, '.')) {
            size_t len = strlen(buf);
            if (len + 2 < size) memcpy(buf + len, ".0", 3);
        }
    } else {
        snprintf(buf, size, "%s", sci); /* C prints e+16, e-05 like Python */
    }
    return buf;
}

/* "[v0, v1, ...]" with dmp_repr for each value (truncated to size). */
char *dmp_repr_list(const double *values, int count, char *buf, size_t size) {
    size_t used = 0;
    if (size == 0) return buf;
    buf[0] = '\0';
    used += (size_t)snprintf(buf, size, "[");
    for (int i = 0; i < count && used < size; i++) {
        char text[32];
        used += (size_t)snprintf(buf + used, size - used, "%s%s", i ? ", " : "", dmp_repr(values[i], text, sizeof text));
    }
    if (used < size) snprintf(buf + used, size - used, "]");
    return buf;
}
