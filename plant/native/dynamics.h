/* The arm's rigid-body functions in plain C, generated at build time from the robot's Pinocchio
 * model (plant/native/codegen.py writes <robot>_dynamics.c and <robot>_dynamics_size.h, which
 * defines DYN_NQ). No dependencies but libm; no state: every function is pure.
 *
 * Conventions (Pinocchio's, as the numpy code uses them):
 *   - q, qd, tau: DYN_NQ joint values (the model after locking: nq = nv = DYN_NQ);
 *   - matrices row-major;
 *   - the controlled frame is the robot's end-effector frame (catalogue entry / --ee-frame);
 *   - velocities and Jacobians in LOCAL_WORLD_ALIGNED (the frame's origin, world axes);
 *   - payload_mass: a point mass (kg) at the end-effector frame's origin, added to the inertia of
 *     the frame's parent joint as plant.robots.add_payload does (0: the bare robot).
 */
#ifndef DMPCOSIM_DYNAMICS_H
#define DMPCOSIM_DYNAMICS_H

#include "dynamics_size.h" /* DYN_NQ, generated */

/* Forward dynamics qdd = M(q)^-1 (tau - h(q, qd)) (pin.aba). */
void dyn_aba(const double *q, const double *qd, const double *tau, double payload_mass, double *qdd);
/* The frame's placement: position p[3] (world) and rotation R[9] (row-major, frame to world). */
void dyn_frame(const double *q, double *p, double *R);
/* The frame's Jacobian J[6 * DYN_NQ] (rows v_x, v_y, v_z, w_x, w_y, w_z; pin.computeFrameJacobian, LOCAL_WORLD_ALIGNED). */
void dyn_jacobian(const double *q, double *J);
/* Generalized gravity g(q) (pin.computeGeneralizedGravity). */
void dyn_gravity(const double *q, double payload_mass, double *g);
/* Nonlinear effects h(q, qd) = C(q, qd) qd + g(q) (pin.nonLinearEffects). */
void dyn_nonlinear(const double *q, const double *qd, double payload_mass, double *h);
/* The inverse of the joint-space inertia matrix, full (both triangles), M^-1[DYN_NQ * DYN_NQ] (pin.computeMinverse). */
void dyn_minverse(const double *q, double payload_mass, double *Minv);
/* The frame's classical linear acceleration at qdd = 0, bias[3] = (J_p qd)' (pin.getFrameClassicalAcceleration, LOCAL_WORLD_ALIGNED). */
void dyn_bias(const double *q, const double *qd, double *bias);
/* tau_w = tau + J^T wrench, wrench = (F_ext, M_ext) (world axes), J as dyn_jacobian gives it. */
void dyn_wrench_torque(const double *q, const double *wrench, const double *tau, double *tau_w);
/* dyn_frame and dyn_jacobian in one call. */
void dyn_frame_jacobian(const double *q, double *p, double *R, double *J);
/* dyn_frame, dyn_jacobian and dyn_gravity in one call (their common terms computed once). */
void dyn_model_jt(const double *q, double payload_mass, double *p, double *R, double *J, double *g);
/* dyn_frame, dyn_jacobian, dyn_bias, dyn_nonlinear and dyn_minverse in one call. */
void dyn_model_full(const double *q, const double *qd, double payload_mass, double *p, double *R, double *J,
                    double *bias, double *h, double *Minv);

#endif
