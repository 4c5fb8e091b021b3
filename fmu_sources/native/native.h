/* What every C core of dmp-cosim shares (the standalone FMUs' model code).
 *
 * Three implementations, one specification. For every core:
 *   - the numpy code (fmu_sources/..., plant/...) is the specification: readable, with the paper's
 *     equations in its docstrings;
 *   - the numba kernels (fmu_sources/compiled/) and this C code (fmu_sources/native/, plant/native/)
 *     reproduce it, and tests compare each with it to 1e-12 (tests/unit/test_native_*.py for the C).
 * Each C file names, at its top, the numpy module it reproduces, and each function its numpy
 * counterpart and equation.
 *
 * Rules: C99 with libc and libm only; no global or static mutable state (const tables are fine);
 * no malloc in the step path (sizes are bounded at compile time, e.g. DMP_MAX_KERNELS); a function
 * that can refuse returns a NativeStatus and writes a message into (why, why_size) that names the
 * parameter or input and its value, in the words of the numpy code's ValueError.
 */
#ifndef DMPCOSIM_NATIVE_H
#define DMPCOSIM_NATIVE_H

#include <stddef.h>

typedef enum {
    NATIVE_OK = 0,
    NATIVE_REFUSED = 1, /* bad parameter or input: refused before any change (FMI: error or discard) */
    NATIVE_FAILED = 2   /* failed midway: the state is no longer valid (FMI: stepFailed) */
} NativeStatus;

/* Write a message into why (printf-style) and return status: `return native_refuse(why, n, NATIVE_REFUSED, ...)`. */
NativeStatus native_refuse(char *why, size_t why_size, NativeStatus status, const char *fmt, ...);

#endif
