/* The Arm FMU's plant core in plain C: reproduces plant/arm.py (ArmModel, compiled=False: the numpy
 * reference), with plant/integrator.py (FixedStepRK4), plant/end_stops.py (end_stops.h) and the
 * friction of plant/arm.py (friction.h). The numba twin is fmu_sources/compiled/arm.py.
 *
 * States x = (q, qd), inputs u = (tau, F_ext, M_ext), outputs y = (q, qd, p, v, at_limit, limit_torque):
 *     M(q) qdd + C(q, qd) qd + g(q) = tau + tau_f + tau_stop + J_p(q)^T F_ext + J_w(q)^T M_ext
 *     tau_f = -b qd - f_c tanh(qd / v_s)                                (friction.h)
 *     tau_stop = -(k e + clamp(d qd, -k |e|, k |e|)) beyond a limit      (end_stops.h, ElastoGap)
 * (Siciliano et al. 2009, ch. 7), qdd by the generated articulated-body algorithm dyn_aba
 * (dynamics.h; Featherstone 2008, ch. 7) with the payload, J the end-effector frame's Jacobian in
 * LOCAL_WORLD_ALIGNED, and classic RK4 in n = ceil(h / h_max) equal sub-steps per step.
 *
 * Sizes are fixed at compile time by the generated dynamics_size.h (DYN_NQ joints). u and y are flat
 * arrays in declaration order (ArmModel.declarations), indexed by the ARM_U_* / ARM_Y_* offsets below.
 */
#ifndef DMPCOSIM_ARM_H
#define DMPCOSIM_ARM_H

#include <stddef.h>

#include "dynamics.h" /* DYN_NQ and the generated rigid-body functions */
#include "native.h"

#define ARM_NX (2 * DYN_NQ)     /* state x = [q, qd] */
#define ARM_NU (DYN_NQ + 6)     /* u = [tau[1..n], F_ext[1..3], M_ext[1..3]] */
#define ARM_NY (3 * DYN_NQ + 7) /* y = [q, qd, p[3], v[3], at_limit, limit_torque[1..n]] */

#define ARM_U_TAU 0
#define ARM_U_F_EXT DYN_NQ
#define ARM_U_M_EXT (DYN_NQ + 3)

#define ARM_Y_Q 0
#define ARM_Y_QD DYN_NQ
#define ARM_Y_P (2 * DYN_NQ)
#define ARM_Y_V (2 * DYN_NQ + 3)
#define ARM_Y_AT_LIMIT (2 * DYN_NQ + 6)
#define ARM_Y_LIMIT_TORQUE (2 * DYN_NQ + 7)

#define ARM_MAX_SUBSTEPS 10000 /* plant.integrator.MAX_SUBSTEPS: most RK4 sub-steps per step */
#define ARM_H_MAX_SLACK 1e-9   /* plant.integrator.H_MAX_SLACK: relative slack on h_max */
#define ARM_MIN_H_MAX 1e-6     /* plant.arm.MIN_H_MAX: the declared min of h_max (s) */

/* The declared parameters (ArmModel.declarations), checked against their min / max by the generic
 * check before arm_init: payload_mass >= 0, friction >= 0, coulomb_velocity > 0, stop gains >= 0,
 * h_max >= 1e-6, every value finite. */
typedef struct {
    double payload_mass;               /* kg, a point mass at the end-effector frame origin */
    double q0[DYN_NQ];                 /* initial joint positions */
    double qd0[DYN_NQ];                /* initial joint velocities */
    double viscous_friction[DYN_NQ];   /* b */
    double coulomb_friction[DYN_NQ];   /* f_c */
    double coulomb_velocity[DYN_NQ];   /* v_s */
    int joint_limits;                  /* Boolean: 1 the end stops act, 0 none (at_limit still reports) */
    double q_min[DYN_NQ];              /* lower limits, where the stops begin */
    double q_max[DYN_NQ];              /* upper limits */
    double limit_stiffness[DYN_NQ];    /* k */
    double limit_damping[DYN_NQ];      /* d */
    double h_max;                      /* s, the largest RK4 sub-step */
} ArmParams;

/* The plant's whole state (plain old data: an FMU state is a copy of it). */
typedef struct {
    double q[DYN_NQ];
    double qd[DYN_NQ];
} ArmState;

/* ArmModel.__init__: the check beyond the declared bounds (q_min[i] < q_max[i], the numpy message
 * "q_min[i] = .. must be below q_max[i] = .."), then state = (q0, qd0). Refused: state untouched. */
NativeStatus arm_init(const ArmParams *params, ArmState *state, char *why, size_t why_size);

/* ArmModel.outputs: y[ARM_NY] = (q, qd, p, v, at_limit, limit_torque) at the state. No direct
 * feedthrough, so neither t nor u is an argument. */
void arm_outputs(const ArmParams *params, const ArmState *state, double *y);

/* ArmModel.step: advance the state over [t, t + h] with u[ARM_NU] held, RK4 in arm_substep_count(h,
 * h_max) sub-steps. h = 0: nothing. Refused, the state untouched, with the numpy messages: h < 0 or
 * not finite; more than ARM_MAX_SUBSTEPS sub-steps; a state that would become non-finite ("arm state
 * became non-finite over [t, t + h] with tau = .., F_ext = .., M_ext = ..; state left at t = .."). */
NativeStatus arm_step(const ArmParams *params, ArmState *state, double t, double h, const double *u, char *why,
                      size_t why_size);

/* ArmModel.der: dx[ARM_NX] = (qd, qdd) at x[ARM_NX] = (q, qd) with u[ARM_NU],
 * qdd = ABA(q, qd, tau + J^T (F_ext, M_ext) + tau_f + tau_stop). */
void arm_derivative(const ArmParams *params, const double *x, const double *u, double *dx);

/* plant.integrator.substep_count: the least n >= 1 with h / n <= h_max (1 + ARM_H_MAX_SLACK), for a
 * finite h > 0 (an integer, as a double: beyond 10 ARM_MAX_SUBSTEPS it is ceil(h / (h_max (1 + slack)))). */
double arm_substep_count(double h, double h_max);

/* ArmModel.get_state: x[ARM_NX] = [q, qd]. */
void arm_get_state(const ArmState *state, double *x);

/* ArmModel.set_state: state = x[ARM_NX] = [q, qd]; refused if not finite ("arm state must be finite, got [..]"). */
NativeStatus arm_set_state(ArmState *state, const double *x, char *why, size_t why_size);

#endif
