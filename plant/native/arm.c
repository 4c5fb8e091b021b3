/* The arm plant core (arm.h): reproduces plant/arm.py (ArmModel with compiled=False) and its RK4,
 * plant/integrator.py (FixedStepRK4, substep_count). The rigid-body functions are the generated
 * dyn_* of dynamics.h; end stops and friction are end_stops.c and friction.c. */
#include "arm.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "end_stops.h"
#include "friction.h"

#define N DYN_NQ

/* ---- messages: Python's repr of floats and lists, so a refusal reads as the numpy ValueError ---- */

/* repr(value) of a Python float: the fewest significant digits that read back to the same double,
 * in fixed notation for decimal exponents -4 .. 15 (with ".0" when integral), else as d.ddde+XX. */
static const char *repr_double(double value, char *buf, size_t size) {
    if (isnan(value)) {
        snprintf(buf, size, "nan");
        return buf;
    }
    if (isinf(value)) {
        snprintf(buf, size, value > 0.0 ? "inf" : "-inf");
        return buf;
    }
    char sci[40];
    int digits;
    for (digits = 1; digits < 17; digits++) {
        snprintf(sci, sizeof sci, "%.*e", digits - 1, value);
        if (strtod(sci, NULL) == value)
            break;
    }
    snprintf(sci, sizeof sci, "%.*e", digits - 1, value);
    int exponent = atoi(strchr(sci, 'e') + 1);
    if (exponent < -4 || exponent >= 16) {
        snprintf(buf, size, "%s", sci); /* C writes e-05, e+16 as Python does */
        return buf;
    }
    int decimals = digits - 1 - exponent;
    snprintf(buf, size, "%.*f", decimals > 0 ? decimals : 0, value);
    if (decimals <= 0 && strlen(buf) + 3 <= size)
        strcat(buf, ".0");
    return buf;
}

/* repr(v.tolist()) of a float array: "[1.0, -0.5]". */
static const char *repr_list(const double *v, size_t n, char *buf, size_t size) {
    size_t used = (size_t)snprintf(buf, size, "[");
    for (size_t i = 0; i < n && used < size; i++) {
        char one[40];
        used += (size_t)snprintf(buf + used, size - used, "%s%s", i ? ", " : "", repr_double(v[i], one, sizeof one));
    }
    if (used < size)
        snprintf(buf + used, size - used, "]");
    return buf;
}

/* ---- the derivative (ArmModel._load_inputs and ArmModel._make_derivative) ---- */

/* The inputs held over a step: tau, the wrench (F_ext, M_ext) and whether it is non-zero. */
typedef struct {
    double tau[N];
    double wrench[6];
    int wrench_on;
} Held;

/* ArmModel._load_inputs: u held over the step. */
static void hold_inputs(const double *u, Held *held) {
    held->wrench_on = 0;
    for (int i = 0; i < N; i++)
        held->tau[i] = u[ARM_U_TAU + i];
    for (int r = 0; r < 6; r++) {
        held->wrench[r] = u[ARM_U_F_EXT + r];
        if (held->wrench[r] != 0.0)
            held->wrench_on = 1;
    }
}

/* ArmModel._stops_on: joint_limits and some limit_stiffness > 0. */
static int stops_on(const ArmParams *p) {
    if (!p->joint_limits)
        return 0;
    for (int i = 0; i < N; i++)
        if (p->limit_stiffness[i] > 0.0)
            return 1;
    return 0;
}

/* ArmModel._make_derivative's closure: dx = (qd, ABA(q, qd, tau_s)) at x = (q, qd), with the stage torque
 * tau_s = tau + J(q)^T (F_ext, M_ext) - b qd - f_c tanh(qd / v_s) + tau_stop(q, qd) (plant/arm.py docstring),
 * each term in the reference's order and only when it is on. */
static void derivative(const ArmParams *p, const Held *held, int stops, const double *x, double *dx) {
    const double *q = x, *qd = x + N;
    double tau[N];
    if (held->wrench_on) { /* + J_p^T F_ext + J_w^T M_ext, J in LOCAL_WORLD_ALIGNED */
        dyn_wrench_torque(q, held->wrench, held->tau, tau);
    } else {
        for (int i = 0; i < N; i++)
            tau[i] = held->tau[i];
    }
    friction_add(N, qd, p->viscous_friction, p->coulomb_friction, p->coulomb_velocity, tau);
    if (stops) { /* + tau_stop, only beyond a limit (plant.end_stops) */
        double e[N], stop[N];
        if (end_stops_penetration(N, q, p->q_min, p->q_max, e)) {
            end_stops_torque(N, e, qd, p->limit_stiffness, p->limit_damping, stop);
            for (int i = 0; i < N; i++)
                tau[i] = tau[i] + stop[i];
        }
    }
    for (int i = 0; i < N; i++)
        dx[i] = qd[i];
    dyn_aba(q, qd, tau, p->payload_mass, dx + N);
}

/* ArmModel.der. */
void arm_derivative(const ArmParams *params, const double *x, const double *u, double *dx) {
    Held held;
    hold_inputs(u, &held);
    derivative(params, &held, stops_on(params), x, dx);
}

/* ---- the core protocol ---- */

/* ArmModel.__init__: q_min < q_max for every joint (the declared bounds are checked before). */
NativeStatus arm_init(const ArmParams *params, ArmState *state, char *why, size_t why_size) {
    for (int i = 0; i < N; i++) {
        if (!(params->q_min[i] < params->q_max[i])) {
            char lo[40], hi[40];
            return native_refuse(why, why_size, NATIVE_REFUSED, "q_min[%d] = %s must be below q_max[%d] = %s", i + 1,
                                 repr_double(params->q_min[i], lo, sizeof lo), i + 1,
                                 repr_double(params->q_max[i], hi, sizeof hi));
        }
    }
    if (stops_on(params)) { /* an arm started beyond an end stop would be thrown back by it at once */
        for (int i = 0; i < N; i++) {
            if (!(params->q_min[i] <= params->q0[i] && params->q0[i] <= params->q_max[i])) {
                char q[40], lo[40], hi[40];
                return native_refuse(why, why_size, NATIVE_REFUSED,
                                     "q0[%d] = %s is outside the joint's limits q_min[%d] = %s, q_max[%d] = %s: "
                                     "start the arm inside them, or set joint_limits false",
                                     i + 1, repr_double(params->q0[i], q, sizeof q), i + 1,
                                     repr_double(params->q_min[i], lo, sizeof lo), i + 1,
                                     repr_double(params->q_max[i], hi, sizeof hi));
            }
        }
    }
    for (int i = 0; i < N; i++) {
        state->q[i] = params->q0[i];
        state->qd[i] = params->qd0[i];
    }
    return NATIVE_OK;
}

/* ArmModel._readable_outputs: q, qd; p the frame origin (pin.updateFramePlacement); v = J_p qd, its
 * LOCAL_WORLD_ALIGNED linear velocity (pin.getFrameVelocity); at_limit (EndStops.at_limit); limit_torque
 * tau_stop at the state while a joint is at a limit and the stops are on, else 0. */
void arm_outputs(const ArmParams *params, const ArmState *state, double *y) {
    const double *q = state->q, *qd = state->qd;
    double R[9], J[6 * N];
    for (int i = 0; i < N; i++) {
        y[ARM_Y_Q + i] = q[i];
        y[ARM_Y_QD + i] = qd[i];
    }
    dyn_frame_jacobian(q, y + ARM_Y_P, R, J);
    for (int r = 0; r < 3; r++) {
        double total = 0.0;
        for (int j = 0; j < N; j++)
            total += J[r * N + j] * qd[j];
        y[ARM_Y_V + r] = total;
    }
    int at_limit = end_stops_at_limit(N, q, params->q_min, params->q_max);
    y[ARM_Y_AT_LIMIT] = at_limit ? 1.0 : 0.0;
    double *stop = y + ARM_Y_LIMIT_TORQUE;
    double e[N];
    if (at_limit && stops_on(params) && end_stops_penetration(N, q, params->q_min, params->q_max, e)) {
        end_stops_torque(N, e, qd, params->limit_stiffness, params->limit_damping, stop);
    } else {
        for (int i = 0; i < N; i++)
            stop[i] = 0.0;
    }
}

/* plant.integrator.substep_count (the slack keeps one sub-step for h = h_max + 1 ulp). */
double arm_substep_count(double h, double h_max) {
    double limit = h_max * (1.0 + ARM_H_MAX_SLACK);
    double n = ceil(h / limit);
    if (n < 1.0)
        n = 1.0;
    if (n > 10.0 * ARM_MAX_SUBSTEPS) /* far too many: the exact count does not matter */
        return n;
    while (h / n > limit)
        n += 1.0;
    while (n > 1.0 && h / (n - 1.0) <= limit) /* h / h_max = 3.0000000000000004 gives 3, not 4 */
        n -= 1.0;
    return n;
}

/* ArmModel.step with ArmModel._readable_step and FixedStepRK4.integrate: per sub-step of dt = h / n
 *     k1 = f(x), k2 = f(x + dt/2 k1), k3 = f(x + dt/2 k2), k4 = f(x + dt k3),
 *     x <- x + dt/6 k1 + dt/3 k2 + dt/3 k3 + dt/6 k4
 * (Hairer, Norsett & Wanner, Solving ODEs I, Sec. II.1), on a copy of the state committed only if x . x
 * is finite (the reference's check; it restores x and raises otherwise). */
NativeStatus arm_step(const ArmParams *params, ArmState *state, double t, double h, const double *u, char *why,
                      size_t why_size) {
    char a[40], b[40];
    if (!(h > 0.0 && isfinite(h))) {
        if (h == 0.0)
            return NATIVE_OK;
        return native_refuse(why, why_size, NATIVE_REFUSED, "step size h must be a finite number >= 0, got %s",
                             repr_double(h, a, sizeof a));
    }
    double substeps = arm_substep_count(h, params->h_max);
    if (substeps > ARM_MAX_SUBSTEPS)
        return native_refuse(why, why_size, NATIVE_REFUSED,
                             "a step of %s s needs %.0f sub-steps of at most h_max = %s s, more than the %d allowed "
                             "per step: use a shorter communication step or a larger h_max",
                             repr_double(h, a, sizeof a), substeps, repr_double(params->h_max, b, sizeof b),
                             ARM_MAX_SUBSTEPS);
    Held held;
    hold_inputs(u, &held);
    int stops = stops_on(params);
    int count = (int)substeps;
    double dt = h / count;
    double half = 0.5 * dt, b1 = dt / 6.0, b2 = dt / 3.0; /* FixedStepRK4._set_tableau */
    double x[ARM_NX], x0[ARM_NX], xt[ARM_NX], k1[ARM_NX], k2[ARM_NX], k3[ARM_NX], k4[ARM_NX];
    for (int i = 0; i < N; i++) {
        x[i] = state->q[i];
        x[N + i] = state->qd[i];
    }
    for (int s = 0; s < count; s++) {
        memcpy(x0, x, sizeof x);
        derivative(params, &held, stops, x0, k1);
        for (int i = 0; i < ARM_NX; i++)
            xt[i] = x0[i] + half * k1[i];
        derivative(params, &held, stops, xt, k2);
        for (int i = 0; i < ARM_NX; i++)
            xt[i] = x0[i] + half * k2[i];
        derivative(params, &held, stops, xt, k3);
        for (int i = 0; i < ARM_NX; i++)
            xt[i] = x0[i] + dt * k3[i];
        derivative(params, &held, stops, xt, k4);
        for (int i = 0; i < ARM_NX; i++)
            x[i] = x0[i] + b1 * k1[i] + b2 * k2[i] + b2 * k3[i] + b1 * k4[i];
    }
    double total = 0.0;
    for (int i = 0; i < ARM_NX; i++)
        total += x[i] * x[i];
    if (!isfinite(total)) {
        char tau[40 * N + 4], force[128], moment[128], end[40];
        return native_refuse(why, why_size, NATIVE_REFUSED,
                             "arm state became non-finite over [%s, %s] with tau = %s, F_ext = %s, M_ext = %s; "
                             "state left at t = %s",
                             repr_double(t, a, sizeof a), repr_double(t + h, end, sizeof end),
                             repr_list(u + ARM_U_TAU, N, tau, sizeof tau), repr_list(u + ARM_U_F_EXT, 3, force, sizeof force),
                             repr_list(u + ARM_U_M_EXT, 3, moment, sizeof moment), repr_double(t, b, sizeof b));
    }
    for (int i = 0; i < N; i++) {
        state->q[i] = x[i];
        state->qd[i] = x[N + i];
    }
    return NATIVE_OK;
}

/* ArmModel.get_state. */
void arm_get_state(const ArmState *state, double *x) {
    for (int i = 0; i < N; i++) {
        x[i] = state->q[i];
        x[N + i] = state->qd[i];
    }
}

/* ArmModel.set_state (the size is fixed here: ARM_NX). */
NativeStatus arm_set_state(ArmState *state, const double *x, char *why, size_t why_size) {
    for (int i = 0; i < ARM_NX; i++) {
        if (!isfinite(x[i])) {
            char list[40 * ARM_NX + 4];
            return native_refuse(why, why_size, NATIVE_REFUSED, "arm state must be finite, got %s",
                                 repr_list(x, ARM_NX, list, sizeof list));
        }
    }
    for (int i = 0; i < N; i++) {
        state->q[i] = x[i];
        state->qd[i] = x[N + i];
    }
    return NATIVE_OK;
}
