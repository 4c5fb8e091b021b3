/* Joint end stops (end_stops.h): reproduces plant/end_stops.py, the same operations in the same order. */
#include "end_stops.h"

#include <math.h>

/* numpy's maximum / minimum of two floats: a NaN in either gives NaN (C's fmax / fmin would drop it),
 * and b when they are equal (so max(-0.0, 0.0) = 0.0, as numpy). */
static double np_maximum(double a, double b) {
    return (a > b || a != a) ? a : b;
}

static double np_minimum(double a, double b) {
    return (a < b || a != a) ? a : b;
}

/* EndStops.penetrating: e = q - min(max(q, q_min), q_max); exactly 0 inside the limits (q - q). */
int end_stops_penetration(size_t n, const double *q, const double *q_min, const double *q_max, double *e) {
    int beyond = 0;
    for (size_t i = 0; i < n; i++) {
        e[i] = q[i] - np_minimum(np_maximum(q[i], q_min[i]), q_max[i]);
        if (e[i] != 0.0) /* numpy's count_nonzero: NaN counts */
            beyond = 1;
    }
    return beyond;
}

/* EndStops.torque: tau_stop = -(k e + clamp(d qd, -k |e|, k |e|)) (ElastoGap, plant/end_stops.py docstring). */
void end_stops_torque(size_t n, const double *e, const double *qd, const double *stiffness, const double *damping,
                      double *tau_stop) {
    for (size_t i = 0; i < n; i++) {
        double spring = stiffness[i] * e[i];                  /* k e */
        double bound = fabs(spring);                          /* k |e|: 0 inside the limits, so no damping there */
        double damper = np_minimum(damping[i] * qd[i], bound); /* clamp(d qd, -k |e|, k |e|) */
        damper = np_maximum(damper, -bound);
        tau_stop[i] = 0.0 - (spring + damper); /* +0.0 where no stop acts */
    }
}

/* EndStops.at_limit: any q_i >= q_max_i or q_i <= q_min_i (NaN: not at a limit). */
int end_stops_at_limit(size_t n, const double *q, const double *q_min, const double *q_max) {
    for (size_t i = 0; i < n; i++)
        if (q[i] >= q_max[i] || q[i] <= q_min[i])
            return 1;
    return 0;
}

/* plant.end_stops.stop_torque: zeros, and the law only when some joint penetrates. */
void end_stops_stop_torque(size_t n, const double *q, const double *qd, const double *q_min, const double *q_max,
                           const double *stiffness, const double *damping, double *e, double *tau_stop) {
    if (end_stops_penetration(n, q, q_min, q_max, e)) {
        end_stops_torque(n, e, qd, stiffness, damping, tau_stop);
    } else {
        for (size_t i = 0; i < n; i++)
            tau_stop[i] = 0.0;
    }
}
