/* The joint-space impedance laws of the controller: paper eq. (10) and Sec. V, in plain C.
 *
 * Reproduces fmu_sources/cores/impedance.py, whose numpy specification is ReadableJacobianTransposePd
 * and ReadableInverseDynamicsImpedance (the numba twins: fmu_sources/compiled/impedance.py):
 *
 *   Jacobian-transpose PD + nominal gravity (Sec. V):
 *     tau = J_p^T (-K_p (p - y) - D (v - y_dot)) + g(q) + J_w^T m_o
 *           + (I - J^T J^T+)(-D_null qd)                    (redundant arm and D_null > 0)
 *   inverse-dynamics impedance (eq. 10, operational-space control):
 *     a   = y_ddot - Lambda_d^-1 (D_d (v - y_dot) + K_d (p - y))
 *     tau = J_p^T Lambda_p (a - Jdot_p qd - J_p M^-1 tau_0) + tau_0 + h,  Lambda_p = (J_p M^-1 J_p^T)^-1
 *     tau_0 = J_w^T m_o - D_null qd  (more than 3 joints; else 0)
 *   orientation moment: m_o = K_o log3(R0 R^T) - D_o (w - w_r)   (w_r = 0 while holding R0)
 *
 * The laws are pure functions of the dynamics quantities, given as plain arrays (ImpedanceDynamics:
 * p, R, J, qd, g or h, M^-1, Jdot_p qd, as the nominal Pinocchio model gives them) and of the held
 * orientation (ImpedanceState). Conventions: J = [J_p; J_w] (6 x nv, row-major, LOCAL_WORLD_ALIGNED:
 * the frame's origin, world axes) maps qd to (v, w); R row-major, frame to world.
 */
#ifndef DMPCOSIM_IMPEDANCE_H
#define DMPCOSIM_IMPEDANCE_H

#include <stddef.h>

#include "native.h"

/* Most joints a law accepts (the catalogue's arms have 3 to 7). */
#define IMPEDANCE_MAX_JOINTS 32

typedef enum {
    IMPEDANCE_INVERSE_DYNAMICS = 0,  /* law = "inverse_dynamics": eq. (10) */
    IMPEDANCE_JACOBIAN_TRANSPOSE = 1 /* law = "jacobian_transpose": Sec. V */
} ImpedanceLawKind;

/* The law's parameters, by the controller's declared names (fmu_sources.cores.controller.declarations),
 * already checked against their bounds: every gain >= 0, Lambda_d > 0. Each law reads only its own:
 * inverse_dynamics K_d, D_d, Lambda_d; jacobian_transpose K_p, D_p; both K_o, D_o, D_null. */
typedef struct {
    ImpedanceLawKind law;
    double K_d[3], D_d[3];     /* target stiffness and damping of eq. (10), diagonal */
    double Lambda_d[3];        /* target inertia of eq. (10), diagonal (used unless Lambda_d_full) */
    int Lambda_d_full;         /* 1: Lambda_d_matrix, a full symmetric positive definite 3 x 3, instead */
    double Lambda_d_matrix[9]; /* row-major; checked by impedance_init (not a declared parameter) */
    double K_p[3], D_p[3];     /* P and D gains of the Sec. V law, diagonal */
    double K_o, D_o;           /* orientation stiffness and damping */
    double D_null;             /* null-space joint damping */
} ImpedanceParams;

/* What impedance_init derives from the parameters and the robot: constant afterwards. */
typedef struct {
    ImpedanceLawKind law;
    int nv;                 /* joints */
    int orientation;        /* 1: an orientation task (the arm has a revolute joint); 0: J_w = 0 */
    int null;               /* jacobian_transpose: redundant and D_null > 0; inverse_dynamics: nv > 3 */
    double stiffness[3];    /* K_d or K_p */
    double damping[3];      /* D_d or D_p */
    double Lambda_inv[9];   /* Lambda_d^-1, row-major (inverse_dynamics) */
    double K_o, D_o, D_null;
} ImpedanceLaw;

/* The law's state (plain old data): the held (or tracked) orientation. */
typedef struct {
    int held;      /* 0 until R0 is set: the next torque latches R0 = R */
    double R0[9];  /* the held orientation or the tracked R_r, row-major */
    double w_r[3]; /* the reference angular velocity (0 while holding) */
} ImpedanceState;

/* The dynamics quantities of the nominal model at (q, qd), the law's inputs besides the reference.
 * J and M^-1 are dense with the law's nv (J[6 * nv], Minv[nv * nv]), as plant/native/dynamics.h writes them. */
typedef struct {
    double p[3];                                            /* end-effector position */
    double R[9];                                            /* end-effector rotation, row-major */
    double J[6 * IMPEDANCE_MAX_JOINTS];                     /* frame Jacobian [J_p; J_w], 6 x nv row-major */
    double qd[IMPEDANCE_MAX_JOINTS];                        /* joint velocities */
    double g[IMPEDANCE_MAX_JOINTS];                         /* JT: gravity g(q); ID: h = C(q, qd) qd + g(q) */
    double Minv[IMPEDANCE_MAX_JOINTS * IMPEDANCE_MAX_JOINTS]; /* M(q)^-1, nv x nv row-major (ID only) */
    double bias[3];                                         /* Jdot_p qd, classical, world frame (ID only) */
} ImpedanceDynamics;

/* The law's outputs at one call. */
typedef struct {
    double tau[IMPEDANCE_MAX_JOINTS]; /* joint torque */
    double twist[6];                  /* (v, w) = J qd */
    double a[3];                      /* commanded operational acceleration (ID; 0 under JT) */
} ImpedanceOutput;

/* ReadableJacobianTransposePd / ReadableInverseDynamicsImpedance.__init__ on a robot of nv joints
 * (orientation: it has a revolute joint): the law's constants, Lambda_d^-1 (1 / Lambda_d, or the inverse
 * of Lambda_d_matrix after the numpy check "Lambda_d must be symmetric positive definite"), and a state
 * with no orientation held. Refuses nv outside 1 .. IMPEDANCE_MAX_JOINTS. */
NativeStatus impedance_init(const ImpedanceParams *params, int nv, int orientation, ImpedanceLaw *law,
                            ImpedanceState *state, char *why, size_t why_size);

/* _ReadableLaw.reset: forget the held orientation (the next torque latches R0 = R). */
void impedance_reset(ImpedanceState *state);

/* _ReadableLaw.hold_orientation: hold R0 (row-major), w_r = 0. */
void impedance_hold_orientation(ImpedanceState *state, const double R0[9]);

/* _ReadableLaw.track_orientation: track R_r (row-major) with the angular velocity w_r (world axes). */
void impedance_track_orientation(ImpedanceState *state, const double R_r[9], const double w_r[3]);

/* _ReadableLaw._orientation_moment: m_o = K_o log3(R0 R^T) - D_o (w - w_r), computed as
 * -K_o log3(R R0^T) - ...; latches R0 = R when none is held. w: the angular velocity (world axes). */
void impedance_orientation_moment(const ImpedanceLaw *law, ImpedanceState *state, const double R[9],
                                  const double w[3], double m[3]);

/* The law's torque (ReadableJacobianTransposePd.torque or ReadableInverseDynamicsImpedance.torque)
 * for the reference (y, y_dot, y_ddot; y_ddot unused by JT) at the dynamics dyn; may latch R0 = R first,
 * as the numpy law does. Refuses, with the numpy message "task-space matrix is not positive definite
 * (singular configuration?), Cholesky info <k>", when J J^T (JT) or J_p M^-1 J_p^T (ID) is not. */
NativeStatus impedance_torque(const ImpedanceLaw *law, ImpedanceState *state, const ImpedanceDynamics *dyn,
                              const double y[3], const double y_dot[3], const double y_ddot[3],
                              ImpedanceOutput *out, char *why, size_t why_size);

/* x = A^-1 b for a symmetric positive definite n x n A (n <= 6) by Cholesky, LAPACK dposv semantics
 * (fmu_sources.compiled.impedance.spd_solve): only the upper triangle of A (row-major) is read;
 * returns 0, or k when the leading minor of order k is not positive definite (LAPACK's info). */
int impedance_spd_solve(const double *A, const double *b, int n, double *x);

#endif
