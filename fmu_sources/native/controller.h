/* The CoupledDmpController_<robot> FMU's core: reference generator + impedance law, joint space.
 *
 * Reproduces fmu_sources/cores/controller.py (ControllerCore; the numpy core is the specification, its
 * docstrings give the equations). Per communication point t (paper Fig. 1):
 *
 *   q, qd --FK (nominal model)--> p, v --> e = p - y --> virtual DMP (9) + phase stop (8)
 *         --> y, y_dot, y_ddot --> impedance law (eq. 10 or Sec. V) --> tau, held over [t, t + h]
 *
 * controller_outputs(t, u) computes tau from (q, qd) at t and the reference at t;
 * controller_step(t, h, u) advances the DMPs over [t, t + h] with p = FK(q(t)) held. The DMP start
 * and the held end-effector orientation R0 are latched together at the first step (before it the
 * outputs act as if the motion started at the current q).
 *
 * The nominal model's rigid-body functions are the generated ones of plant/native/dynamics.h
 * (dyn_frame, dyn_jacobian, dyn_gravity, dyn_nonlinear, dyn_minverse, dyn_bias; DYN_NQ joints) with
 * the payload nominal_payload_mass: this file is compiled once per robot, with its generated
 * <robot>_dynamics.c. On an arm of prismatic joints only (no J_w: no revolute joint) J, g, h, M^-1
 * and Jdot_p qd are computed once at q = qd = 0, as fmu_sources/cores/impedance.py does.
 *
 * Inputs u = [q (n), qd (n), g (3), g_o (4)] (nu = 2n: the goals at the values built with; 2n + 3:
 * no g_o). Outputs (CONTROLLER_OUTPUTS(n)): tau (n), p, v, y, y_d, e (3 each), s, tau_a, q_r (4), e_o (3).
 *
 * Controller is plain old data but for one pointer (ori.work, the scratch of a relearning, set only
 * for the call that needs it): a memcpy of it is a saved state.
 */
#ifndef DMPCOSIM_CONTROLLER_H
#define DMPCOSIM_CONTROLLER_H

#include <stddef.h>

#include "dynamics.h"
#include "impedance.h"
#include "native.h"
#include "orientation_reference.h"
#include "reference_generator.h"

#define CONTROLLER_OUTPUTS(n) ((n) + 24)
/* ControllerCore.get_state: the reference state (26), R0 (9), the orientation reference's (29) under dmp */
#define CONTROLLER_REFERENCE_STATE_SIZE (COUPLED_DMP_STATE_SIZE + 7)
#define CONTROLLER_STATE_SIZE(pose) (CONTROLLER_REFERENCE_STATE_SIZE + 9 + ((pose) ? ORIENTATION_STATE_SIZE : 0))
#define CONTROLLER_WARNING_CHARS 700

/* The parameters (ControllerCore's declarations), the declared checks done. */
typedef struct {
    ReferenceParams reference; /* reference.g: the g input's initial value */
    ImpedanceParams law;       /* law, K_d, D_d, Lambda_d (diagonal), K_p, D_p, K_o, D_o, D_null */
    int orientation_dmp;       /* orientation: 0 "hold", 1 "dmp" */
    double orientation_error_scale;
    double g_o[4];             /* the g_o input's initial value (normalised here) */
    double nominal_payload_mass;
    const char *robot_name;    /* for the message of orientation = dmp on a prismatic-only arm */
} ControllerParams;

/* Warnings of a step, in the order the numpy core gives them (the glue logs each). */
typedef struct {
    int count;
    char text[2][CONTROLLER_WARNING_CHARS];
} ControllerWarnings;

typedef struct {
    int n;           /* DYN_NQ */
    int orientation; /* the arm has a revolute joint: an orientation task */
    int constant;    /* prismatic joints only: J, g, h, M^-1, bias constant */
    int pose;        /* orientation = dmp */
    double payload;  /* nominal_payload_mass */
    ReferenceState ref;
    ImpedanceLaw law;
    ImpedanceState law_state;
    ImpedanceDynamics dyn; /* at the last outputs (p, R, J, qd, g or h, M^-1, bias) */
    OrientationReference ori;
    OrientationReferenceState ori_state;
    int q_seen;              /* outputs ran at q_last and nothing invalidated it */
    double q_last[DYN_NQ];
    int g_o_warned;
} Controller;

/* ControllerCore(robot, params): the reference generator learned, the law on the nominal model, the
 * orientation reference (dmp). Refusals as the numpy core's ValueError (the declared checks aside). */
NativeStatus controller_init(Controller *c, const ControllerParams *p, char *why, size_t why_size);

/* outputs(t, u, y): y[CONTROLLER_OUTPUTS(n)] for u (nu numbers). */
NativeStatus controller_outputs(Controller *c, double t, const double *u, int nu, double *y, char *why,
                                size_t why_size);

/* step(t, h, u): the DMPs over [t, t + h] with p = FK(q(t)) held; warnings (may be NULL) of the step. */
NativeStatus controller_step(Controller *c, double t, double h, const double *u, int nu, ControllerWarnings *warnings,
                             char *why, size_t why_size);

/* get_state: CONTROLLER_STATE_SIZE(c->pose) numbers, the numpy core's list. */
void controller_get_state(const Controller *c, double *state);

/* set_state(state) of a get_state list; refused unless all are finite. */
NativeStatus controller_set_state(Controller *c, const double *state, char *why, size_t why_size);

#endif
