/* Joint end stops in C: reproduces plant/end_stops.py (class EndStops, function stop_torque).
 *
 * The ElastoGap contact law of the Modelica Standard Library (linear spring, n = 1), per joint i:
 *     e_i        = q_i - clamp(q_i, q_min_i, q_max_i)            (0 inside the limits)
 *     tau_stop_i = -(k_i e_i + clamp(d_i qd_i, -k_i |e_i|, k_i |e_i|))
 * so the stop pushes a joint back inside but never pulls it. No state: n and the arrays are the
 * caller's (no DYN_NQ here, so the law compiles and is tested without the generated dynamics).
 */
#ifndef DMPCOSIM_END_STOPS_H
#define DMPCOSIM_END_STOPS_H

#include <stddef.h>

/* e = q - clamp(q, q_min, q_max) into e[n]; 1 if any joint is beyond a limit (e != 0), else 0.
 * (EndStops.penetrating; NaN propagates as in numpy's maximum / minimum.) */
int end_stops_penetration(size_t n, const double *q, const double *q_min, const double *q_max, double *e);

/* tau_stop[n] for the penetration e and the velocities qd (EndStops.torque): +0.0 where e = 0. */
void end_stops_torque(size_t n, const double *e, const double *qd, const double *stiffness, const double *damping,
                      double *tau_stop);

/* 1 if any joint is at or beyond a limit (q_i >= q_max_i or q_i <= q_min_i), else 0 (EndStops.at_limit). */
int end_stops_at_limit(size_t n, const double *q, const double *q_min, const double *q_max);

/* tau_stop[n] at (q, qd): 0 inside the limits, else the law above (plant.end_stops.stop_torque).
 * e[n] is the caller's scratch (the penetration, written). */
void end_stops_stop_torque(size_t n, const double *q, const double *qd, const double *q_min, const double *q_max,
                           const double *stiffness, const double *damping, double *e, double *tau_stop);

#endif
