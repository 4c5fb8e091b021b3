/* Demonstrations: sampled Cartesian motions to learn a DMP from.
 *
 * Reproduces fmu_sources/dmp/demonstration.py: from_arrays (derivatives by numpy.gradient),
 * from_csv (t,x,y,z with optional dx,dy,dz and ddx,ddy,ddz; a header matched by name, or 4, 7 or
 * 10 positional columns; the error messages of the Python) and minimum_jerk.
 *
 * Used once, at initialization: the arrays are allocated (one block) and freed by dmp_demo_free.
 */
#ifndef DMPCOSIM_DEMONSTRATION_H
#define DMPCOSIM_DEMONSTRATION_H

#include <stddef.h>

#include "native.h"

typedef struct {
    int n;       /* number of samples, >= 2 */
    double *t;   /* n times, t[0] = 0 */
    double *y;   /* n x 3 positions, row-major: y[3 i + a] */
    double *yd;  /* n x 3 velocities */
    double *ydd; /* n x 3 accelerations */
} DmpDemonstration;

/* from_arrays(t, y, yd, ydd): checks (>= 2 samples, finite, t strictly increasing), the missing
 * derivatives by numpy.gradient (edge_order 2 from 3 samples), t shifted to start at 0. yd, ydd:
 * NULL for "by finite differences". q: NULL, or n x 4 quaternions that are only checked (a zero
 * one is refused, as orientation_demonstration); the demonstration keeps no orientation. */
NativeStatus dmp_demo_from_arrays(int n, const double *t, const double *y, const double *yd, const double *ydd,
                                  const double *q, DmpDemonstration *demo, char *why, size_t why_size);

/* from_csv(path): the demonstration CSV at path; every refusal names the file and the line or
 * column, as the Python's ValueError. */
NativeStatus dmp_demo_from_csv(const char *path, DmpDemonstration *demo, char *why, size_t why_size);

/* from_csv(path) as dmp_demo_from_csv, and *q its orientation group qw, qx, qy, qz as read (n x 4,
 * row-major, malloc'd: the caller frees it), or NULL when the file has none (Demonstration.q). */
NativeStatus dmp_demo_from_csv_orientation(const char *path, DmpDemonstration *demo, double **q, char *why,
                                           size_t why_size);

/* minimum_jerk(start, goal, duration, samples): y = y0 + (g - y0)(10 r^3 - 15 r^4 + 6 r^5),
 * r = t / T, exact derivatives (Flash & Hogan 1985). */
NativeStatus dmp_minimum_jerk(const double start[3], const double goal[3], double duration, int samples,
                              DmpDemonstration *demo, char *why, size_t why_size);

/* Python's repr() of the str [s, s + len) (single quotes, or double when it holds ' and no "),
 * for messages that quote a file name or a CSV field. */
char *dmp_str_repr(const char *s, size_t len, char *buf, size_t size);

/* Free the arrays of a demonstration (safe on a zeroed or freed one). */
void dmp_demo_free(DmpDemonstration *demo);

/* numpy.gradient(f, t, axis=0, edge_order) of n samples of `columns` values each (row-major, n x
 * columns) into out; edge_order 1 or 2 (2 needs n >= 3); t's steps all equal: the uniform form. */
void dmp_gradient(const double *f, int n, int columns, const double *t, int edge_order, double *out);

#endif
