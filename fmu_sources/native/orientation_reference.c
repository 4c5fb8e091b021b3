/* Reproduces fmu_sources/cores/orientation_reference.py (OrientationReference) and the orientation half of
 * fmu_sources/cores/controller.py (ControllerCore._track, _step_pose). See orientation_reference.h.
 *
 * unit_quaternion is applied as often as the numpy code applies it (every QuaternionDmpModel built by
 * with_start, with_goal or with_tau normalises its start and goal again), so the starts and goals are
 * the same numbers. */
#include "orientation_reference.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "rotation.h"

size_t orientation_reference_work_size(int n_kernels) { return quat_learn_work_size(n_kernels); }

/* unit_quaternion applied `times` times (of a unit quaternion: it cannot refuse). */
static void renormalise(double q[4], int times) {
    for (int i = 0; i < times; i++) quat_unit("q", q, q, NULL, 0);
}

/* _learn_slerp(g_o) into r->model: learned on the minimum-jerk slerp from the identity to g_o lasting tau. */
static NativeStatus learn_slerp(OrientationReference *r, const double g_o[4], char *why, size_t why_size) {
    return quat_learn_slerp(QUAT_IDENTITY, g_o, r->tau, ORIENTATION_SYNTHETIC_SAMPLES, r->n_kernels, r->canonical_clock,
                            r->k, r->d, r->alpha_s, &r->tau, r->work, &r->model, why, why_size);
}

/* OrientationReference.__init__ */
NativeStatus orientation_reference_init(OrientationReference *r, OrientationReferenceState *s,
                                        const OrientationReferenceParams *p, QuatDemo *demo, double *work, char *why,
                                        size_t why_size) {
    memset(s, 0, sizeof *s);
    NativeStatus st = quat_unit("g_o", p->g_o, s->g_o, why, why_size);
    if (st != NATIVE_OK) return st;
    if (!(isfinite(p->error_scale) && p->error_scale >= 0.0)) { /* checks.non_negative */
        char text[40];
        return native_refuse(why, why_size, NATIVE_REFUSED, "orientation_error_scale must be a finite number >= 0, got %s",
                             dmp_repr(p->error_scale, text, sizeof text));
    }
    r->error_scale = p->error_scale;
    r->tau = p->tau, r->k = p->k, r->d = p->d, r->alpha_s = p->alpha_s;
    r->canonical_clock = p->canonical_clock;
    r->n_kernels = p->n_kernels;
    r->work = work;
    r->synthetic = demo == NULL || demo->count == 0;
    int span = p->goal_input && r->synthetic;
    if (span) { /* weights per radian: learned on 1 rad about x, its row 0 on every axis */
        double half_radian[3] = {0.5, 0.0, 0.0}, unit_rotation[4]; /* UNIT_ROTATION */
        quat_exp(half_radian, unit_rotation);
        st = learn_slerp(r, unit_rotation, why, why_size);
        if (st != NATIVE_OK) return st;
        for (int i = 0; i < r->n_kernels; i++) {
            for (int a = 0; a < 3; a++) r->dmp.span_weights[3 * i + a] = r->model.weights[3 * i];
        }
    }
    if (r->synthetic) {
        st = learn_slerp(r, s->g_o, why, why_size);
    } else {
        st = quat_orientation_demonstration(demo->count, demo->t, demo->q, demo, why, why_size);
        if (st == NATIVE_OK) {
            st = quat_learn_orientation(demo, r->n_kernels, r->canonical_clock, r->k, r->d, r->alpha_s, NULL, NULL,
                                        work, &r->model, why, why_size);
        }
        if (st == NATIVE_OK) { /* .with_tau(tau) */
            r->model.tau = r->tau;
            st = quat_dmp_model_check(&r->model, why, why_size);
        }
    }
    if (st != NATIVE_OK) return st;
    memcpy(s->learned_for, s->g_o, sizeof s->g_o);
    memcpy(s->start, QUAT_IDENTITY, sizeof s->start);
    /* CoupledQuaternionDmp(base.with_goal(g_o), ...) */
    memcpy(r->model.goal, s->g_o, sizeof s->g_o);
    renormalise(r->model.goal, 1);
    quat_dmp_model_check(&r->model, NULL, 0);
    return quat_dmp_init(&r->dmp, &s->dmp, &r->model, p->coupling, p->goal_input ? &p->alpha_g : NULL,
                         span ? r->dmp.span_weights : NULL, why, why_size);
}

/* place(q_m, g_o), with model(start): the base learned again for a new g_o (synthetic, no span weights),
 * then base.with_start(unit(q_m)).with_goal(g_o * unit(q_m)). */
NativeStatus orientation_reference_place(OrientationReference *r, OrientationReferenceState *s, const double q_m[4],
                                         const double *g_o, char *why, size_t why_size) {
    double q[4];
    memcpy(q, q_m, sizeof q);
    int moved = g_o != NULL && !quat_equal(g_o, s->g_o);
    if (moved) memmove(s->g_o, g_o, sizeof s->g_o);
    if (!moved && quat_equal(q, s->start)) return NATIVE_OK;
    double start1[4], start[4], goal[4];
    NativeStatus st = quat_unit("start", q, start1, why, why_size);
    if (st != NATIVE_OK) return st;
    const double *weights = s->dmp.weights;
    if (r->synthetic && !r->dmp.span && !quat_equal(s->g_o, s->learned_for)) {
        st = learn_slerp(r, s->g_o, why, why_size);
        if (st != NATIVE_OK) return st;
        weights = r->model.weights;
        memcpy(s->learned_for, s->g_o, sizeof s->g_o);
    }
    memcpy(start, start1, sizeof start);
    renormalise(start, 3); /* with_start: unit, then its model check; with_goal's model check */
    quat_multiply(s->g_o, start1, goal);
    renormalise(goal, 2); /* with_goal: unit, then its model check */
    quat_dmp_set_model(&r->dmp, &s->dmp, start, goal, weights);
    memcpy(s->start, q, sizeof q);
    return NATIVE_OK;
}

/* follow(g_o) */
int orientation_reference_follow(const OrientationReference *r, OrientationReferenceState *s, const double g_o[4]) {
    if (!r->dmp.filter) return !quat_equal(g_o, s->g_o);
    quat_multiply(g_o, s->start, s->dmp.goal_target);
    return 0;
}

/* ControllerCore._track: place before the latch, measure, dmp.stop_error = w_o |e_o|. */
NativeStatus orientation_reference_measure(OrientationReference *r, OrientationReferenceState *s, const double q_m[4],
                                           const double *g_o, int latched, double *stop_error, char *why,
                                           size_t why_size) {
    if (!latched) {
        NativeStatus st = orientation_reference_place(r, s, q_m, g_o, why, why_size);
        if (st != NATIVE_OK) return st;
    }
    quat_dmp_measure(&s->dmp, q_m);
    *stop_error = r->error_scale * s->dmp.error_norm;
    return NATIVE_OK;
}

void orientation_reference_rates(const OrientationReference *r, OrientationReferenceState *s, double tau_a) {
    quat_dmp_rates(&r->dmp, &s->dmp, tau_a);
}

void orientation_reference_outputs(const OrientationReferenceState *s, double y[7]) {
    memcpy(y, s->dmp.q_r, 4 * sizeof(double));
    memcpy(y + 4, s->dmp.e_o, 3 * sizeof(double));
}

/* ControllerCore._step_pose: q_m is the last measured one, taken before place may reset the DMPs. */
NativeStatus orientation_reference_step(OrientationReference *r, OrientationReferenceState *s, const double *g_o,
                                        int latched, double delta, double x_end, double u_end, int *goal_ignored,
                                        char *why, size_t why_size) {
    double q_m[4];
    memcpy(q_m, s->dmp.q_m, sizeof q_m);
    *goal_ignored = 0;
    if (!latched) {
        NativeStatus st = orientation_reference_place(r, s, q_m, g_o, why, why_size);
        if (st != NATIVE_OK) return st;
    } else if (g_o != NULL) {
        *goal_ignored = orientation_reference_follow(r, s, g_o);
    }
    quat_dmp_step(&r->dmp, &s->dmp, q_m, delta, x_end, u_end);
    return NATIVE_OK;
}

void orientation_reference_get_state(const OrientationReferenceState *s, double out[ORIENTATION_STATE_SIZE]) {
    const int n = QUAT_DMP_STATE_SIZE;
    quat_dmp_get_state(&s->dmp, out);
    memcpy(out + n, s->start, 4 * sizeof(double));
    memcpy(out + n + 4, s->dmp.goal, 4 * sizeof(double));
    memcpy(out + n + 8, s->g_o, 4 * sizeof(double));
}

/* set_state: place(q_0, g_o) (saved unit quaternions: not normalised again), set_goal(g_f), then g_f
 * and the DMP state bit for bit. */
NativeStatus orientation_reference_set_state(OrientationReference *r, OrientationReferenceState *s,
                                             const double in[ORIENTATION_STATE_SIZE], char *why, size_t why_size) {
    const int n = QUAT_DMP_STATE_SIZE;
    for (int i = 0; i < ORIENTATION_STATE_SIZE; i++) {
        if (!isfinite(in[i])) {
            char text[1200];
            return native_refuse(why, why_size, NATIVE_REFUSED, "an OrientationReference state is %d finite numbers, got %s",
                                 ORIENTATION_STATE_SIZE, dmp_repr_list(in, ORIENTATION_STATE_SIZE, text, sizeof text));
        }
    }
    NativeStatus st = orientation_reference_place(r, s, in + n, in + n + 8, why, why_size);
    if (st == NATIVE_OK) st = quat_dmp_set_goal(&s->dmp, in + n + 4, why, why_size);
    if (st != NATIVE_OK) return st;
    memcpy(s->dmp.goal, in + n + 4, 4 * sizeof(double));
    memcpy(s->dmp.goal_target, in + n + 4, 4 * sizeof(double));
    return quat_dmp_set_state(&s->dmp, in, why, why_size);
}

char *orientation_reference_goal_warning(const OrientationReferenceState *s, const double g_o[4], char *buf,
                                         size_t size) {
    char now[200], stays[200];
    snprintf(buf, size,
             "g_o changed to %s after the start of the motion: ignored, the goal orientation stays %s "
             "(set goal_input = true to move the goal online)",
             dmp_repr_list(g_o, 4, now, sizeof now), dmp_repr_list(s->g_o, 4, stays, sizeof stays));
    return buf;
}
