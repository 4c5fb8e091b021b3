/* Joint friction (friction.h): reproduces the friction terms of plant/arm.py's derivative closure
 * (ArmModel._make_derivative), the same operations in the same order. */
#include "friction.h"

#include <math.h>

static int any_positive(size_t n, const double *v) {
    for (size_t i = 0; i < n; i++)
        if (v[i] > 0.0)
            return 1;
    return 0;
}

/* ArmModel._make_derivative, friction part: tau_f = -b qd - f_c tanh(qd / v_s) (plant/arm.py docstring). */
void friction_add(size_t n, const double *qd, const double *viscous, const double *coulomb,
                  const double *coulomb_velocity, double *tau) {
    if (any_positive(n, viscous)) /* - b qd */
        for (size_t i = 0; i < n; i++)
            tau[i] = tau[i] - viscous[i] * qd[i];
    if (any_positive(n, coulomb)) /* - f_c tanh(qd * (1 / v_s)): numpy multiplies by the inverse */
        for (size_t i = 0; i < n; i++)
            tau[i] = tau[i] - coulomb[i] * tanh(qd[i] * (1.0 / coulomb_velocity[i]));
}
