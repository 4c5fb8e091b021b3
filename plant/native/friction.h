/* Joint friction in C: reproduces the friction terms of plant/arm.py (ArmModel._make_derivative), the
 * model whose parameters plant/friction.py gives for the Panda (Gaz et al. 2019, with f_c = phi1 / 2,
 * v_s = 2 / phi2):
 *     tau_f = -b qd - f_c tanh(qd / v_s)
 * viscous friction b and tanh-smoothed Coulomb friction f_c (Siciliano et al. 2009, ch. 7). No state;
 * n and the arrays are the caller's (no DYN_NQ here).
 */
#ifndef DMPCOSIM_FRICTION_H
#define DMPCOSIM_FRICTION_H

#include <stddef.h>

/* tau <- tau - b qd - f_c tanh(qd / v_s), in place, in the reference's order: the viscous term only if
 * some b_i > 0, the Coulomb term only if some f_c_i > 0 (as ArmModel's derivative closure). */
void friction_add(size_t n, const double *qd, const double *viscous, const double *coulomb,
                  const double *coulomb_velocity, double *tau);

#endif
