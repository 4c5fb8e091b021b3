/* Reproduces fmu_sources/cores/controller.py (ControllerCore: outputs, _track, step, _step_pose, get_state,
 * set_state) over the C cores reference_generator, orientation_reference and impedance, and the
 * per-cycle outputs of fmu_sources/compiled/impedance.py (_write_outputs, the HOLD / HOLD_HERE / TRACK
 * modes). See controller.h. */
#include "controller.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "demonstration.h"
#include "rotation.h"

/* ---- the nominal model ------------------------------------------------------------------------- */

/* EndEffectorKinematics / the laws' update(q, qd): p, R (and, unless constant, J and g, or bias, h, M^-1). */
static void update(Controller *c, const double *q, const double *qd) {
    ImpedanceDynamics *d = &c->dyn;
    const int n = c->n;
    if (c->constant) {
        dyn_frame(q, d->p, d->R);
    } else if (c->law.law == IMPEDANCE_JACOBIAN_TRANSPOSE) {
        dyn_model_jt(q, c->payload, d->p, d->R, d->J, d->g);
    } else {
        dyn_model_full(q, qd, c->payload, d->p, d->R, d->J, d->bias, d->g, d->Minv);
    }
    for (int j = 0; j < n; j++) d->qd[j] = qd[j];
}

/* ---- init -------------------------------------------------------------------------------------- */

/* AUTO_CLOCK (fmu_sources.cores.coupled_dmp): exponential for bio, linear for classic. */
static DmpClock resolved_clock(const ReferenceParams *p) {
    const char *clock = p->canonical_clock ? p->canonical_clock : "auto";
    if (strcmp(clock, "exponential") == 0) return DMP_CLOCK_EXPONENTIAL;
    if (strcmp(clock, "linear") == 0) return DMP_CLOCK_LINEAR;
    return (p->formulation && strcmp(p->formulation, "classic") == 0) ? DMP_CLOCK_LINEAR : DMP_CLOCK_EXPONENTIAL;
}

/* OrientationReference(g_o, w_o, coupling, tau, k, d, alpha_s, clock, n_kernels, demo_file, alpha_g):
 * the demonstration's qw, qx, qy, qz (from_csv(demo_file).q: normalised, sign-continuous) when it has them. */
static NativeStatus init_orientation(Controller *c, const ControllerParams *p, const double g_o[4], char *why,
                                     size_t why_size) {
    const ReferenceParams *r = &p->reference;
    OrientationReferenceParams o;
    memcpy(o.g_o, g_o, sizeof o.g_o);
    o.error_scale = p->orientation_error_scale;
    o.coupling = r->coupling;
    o.tau = r->tau_dmp, o.k = r->k, o.d = r->d, o.alpha_s = r->alpha_s;
    o.canonical_clock = resolved_clock(r);
    o.n_kernels = r->n_kernels;
    o.goal_input = r->goal_input;
    o.alpha_g = r->alpha_g;
    DmpDemonstration demo = {0, NULL, NULL, NULL, NULL};
    double *q = NULL, *arrays = NULL;
    QuatDemo quat = {0, NULL, NULL, NULL, NULL};
    NativeStatus st = NATIVE_OK;
    if (r->demo_file && r->demo_file[0]) {
        char inner[1024], name[600];
        st = dmp_demo_from_csv_orientation(r->demo_file, &demo, &q, inner, sizeof inner);
        if (st != NATIVE_OK) { /* the reference generator read it first: not reached in practice */
            return native_refuse(why, why_size, st, "demo_file %s: %s",
                                 dmp_str_repr(r->demo_file, strlen(r->demo_file), name, sizeof name), inner);
        }
        if (q) { /* from_arrays: q = orientation_demonstration(t, q).q, on t - t[0] (the same rows) */
            size_t m = (size_t)demo.n;
            arrays = malloc(sizeof(double) * m * 11);
            if (!arrays) st = native_refuse(why, why_size, NATIVE_FAILED, "demo_file: out of memory");
            if (st == NATIVE_OK) {
                quat = (QuatDemo){demo.n, arrays, arrays + m, arrays + 5 * m, arrays + 8 * m};
                st = quat_orientation_demonstration(demo.n, demo.t, q, &quat, why, why_size);
            }
        }
    }
    double *work = NULL;
    if (st == NATIVE_OK) {
        work = malloc(sizeof(double) * (orientation_reference_work_size(o.n_kernels) + 1));
        if (!work) st = native_refuse(why, why_size, NATIVE_FAILED, "orientation reference: out of memory");
    }
    if (st == NATIVE_OK) {
        st = orientation_reference_init(&c->ori, &c->ori_state, &o, quat.count ? &quat : NULL, work, why, why_size);
    }
    c->ori.work = NULL;
    free(work);
    free(arrays);
    free(q);
    dmp_demo_free(&demo);
    return st;
}

NativeStatus controller_init(Controller *c, const ControllerParams *p, char *why, size_t why_size) {
    memset(c, 0, sizeof *c);
    c->n = DYN_NQ;
    c->payload = p->nominal_payload_mass;
    double g_o[4]; /* split_orientation_goal: the g_o input's initial value normalised (a zero one refused) */
    NativeStatus st = quat_unit("g_o", p->g_o, g_o, why, why_size);
    if (st != NATIVE_OK) return st;
    st = reference_init(&c->ref, &p->reference, why, why_size);
    if (st != NATIVE_OK) return st;
    if (!(c->payload >= 0.0 && isfinite(c->payload))) { /* nominal_model's add_payload (the declaration checks it first) */
        char text[40];
        return native_refuse(why, why_size, NATIVE_REFUSED, "payload_mass must be a finite number >= 0, got %s",
                             dmp_repr(c->payload, text, sizeof text));
    }
    /* the arm's kind: a revolute joint has a unit J_w column, a prismatic joint a zero one */
    const double zeros[DYN_NQ] = {0.0};
    ImpedanceDynamics *d = &c->dyn;
    dyn_jacobian(zeros, d->J);
    for (int i = 3 * DYN_NQ; i < 6 * DYN_NQ; i++) c->orientation |= d->J[i] != 0.0;
    c->constant = !c->orientation;
    ImpedanceParams law = p->law;
    law.Lambda_d_full = 0;
    st = impedance_init(&law, DYN_NQ, c->orientation, &c->law, &c->law_state, why, why_size);
    if (st != NATIVE_OK) return st;
    if (c->constant) { /* the laws' constant arms: J, g, h, M^-1, bias once, at rest at q = 0 */
        dyn_frame(zeros, d->p, d->R);
        if (c->law.law == IMPEDANCE_JACOBIAN_TRANSPOSE) {
            dyn_gravity(zeros, c->payload, d->g);
        } else {
            dyn_bias(zeros, zeros, d->bias);
            dyn_nonlinear(zeros, zeros, c->payload, d->g);
            dyn_minverse(zeros, c->payload, d->Minv);
        }
    }
    c->pose = p->orientation_dmp;
    if (c->pose) {
        if (!c->orientation) {
            return native_refuse(why, why_size, NATIVE_REFUSED,
                                 "orientation = 'dmp' needs a robot with an orientation (a revolute joint); robot '%s' "
                                 "has prismatic joints only: use orientation = 'hold'",
                                 p->robot_name ? p->robot_name : "");
        }
        st = init_orientation(c, p, g_o, why, why_size);
        if (st != NATIVE_OK) return st;
    }
    return NATIVE_OK;
}

/* ---- the orientation reference's scratch --------------------------------------------------------- */

/* Whether place(q_m, g_o) learns the synthetic slerp again (OrientationReference.model). */
static int relearns(const Controller *c, const double *g_o) {
    const double *target = g_o ? g_o : c->ori_state.g_o;
    return c->ori.synthetic && !c->ori.dmp.span && !quat_equal(target, c->ori_state.learned_for);
}

/* ori.work for a call that may relearn (g_o: the goal it places with): allocated only then (rare: a g_o
 * input other than the one learned for, before the start latch); *work to free after the call. */
static NativeStatus scratch(Controller *c, const double *g_o, double **work, char *why, size_t why_size) {
    *work = NULL;
    c->ori.work = NULL;
    if (!relearns(c, g_o)) return NATIVE_OK;
    *work = malloc(sizeof(double) * (orientation_reference_work_size(c->ori.n_kernels) + 1));
    if (!*work) return native_refuse(why, why_size, NATIVE_FAILED, "orientation reference: out of memory");
    c->ori.work = *work;
    return NATIVE_OK;
}

static void release(Controller *c, double *work) {
    c->ori.work = NULL;
    free(work);
}

/* ---- outputs ----------------------------------------------------------------------------------- */

/* _orientation_goal: the g_o input as a unit quaternion into unit (NULL without one). */
static NativeStatus orientation_goal(const double *raw, double unit[4], const double **goal, char *why,
                                     size_t why_size) {
    *goal = NULL;
    if (!raw) return NATIVE_OK;
    NativeStatus st = quat_unit("g_o", raw, unit, why, why_size);
    if (st == NATIVE_OK) *goal = unit;
    return st;
}

/* The inputs of the reference generator: [p, g] (nu 6) or [p] (nu 3). */
static int reference_inputs(const double p[3], const double *goal, double u[6]) {
    memcpy(u, p, 3 * sizeof(double));
    if (!goal) return 3;
    memcpy(u + 3, goal, 3 * sizeof(double));
    return 6;
}

/* _track(p, R): e_o, the shared tau_a of max(|e|, w_o |e_o|), the position reference (into ref_y), then
 * the law's orientation reference R_r, w_r (before the latch: as if starting here). */
static NativeStatus track(Controller *c, double t, const double p[3], const double R[9], const double *goal,
                          const double *g_o_raw, double ref_y[REFERENCE_OUTPUTS], char *why, size_t why_size) {
    double q_m[4], unit[4], u[6], stop_error = 0.0, *work = NULL;
    const double *g_o = NULL;
    quat_from_matrix(R, q_m);
    const int latched = c->ref.latched;
    NativeStatus st = NATIVE_OK;
    if (!latched) st = orientation_goal(g_o_raw, unit, &g_o, why, why_size);
    if (st == NATIVE_OK && !latched) st = scratch(c, g_o, &work, why, why_size);
    if (st == NATIVE_OK) {
        st = orientation_reference_measure(&c->ori, &c->ori_state, q_m, g_o, latched, &stop_error, why, why_size);
    }
    release(c, work);
    if (st != NATIVE_OK) return st;
    c->ref.dmp.stop_error = stop_error;
    const int nr = reference_inputs(p, goal, u);
    st = reference_outputs(&c->ref, t, u, nr, ref_y, why, why_size);
    if (st != NATIVE_OK) return st;
    orientation_reference_rates(&c->ori, &c->ori_state, c->ref.dmp.tau_a);
    double R_r[9];
    quat_to_matrix(c->ori_state.dmp.q_r, R_r);
    impedance_track_orientation(&c->law_state, R_r, c->ori_state.dmp.omega_r);
    return NATIVE_OK;
}

/* _write_outputs: [tau, p, v, y, y_d, e, s, tau_a] (q_r, e_o by the caller). */
static void write_outputs(const Controller *c, const ImpedanceOutput *out, const double ref_y[REFERENCE_OUTPUTS],
                          double *y) {
    const int n = c->n;
    for (int j = 0; j < n; j++) y[j] = out->tau[j];
    for (int i = 0; i < 3; i++) {
        y[n + i] = c->dyn.p[i];
        y[n + 3 + i] = out->twist[i];
        y[n + 6 + i] = ref_y[i];
        y[n + 9 + i] = ref_y[9 + i];
        y[n + 12 + i] = ref_y[12 + i];
    }
    y[n + 15] = ref_y[15];
    y[n + 16] = ref_y[16];
}

NativeStatus controller_outputs(Controller *c, double t, const double *u, int nu, double *y, char *why,
                                size_t why_size) {
    const int n = c->n;
    const double *q = u, *qd = u + n;
    const double *goal = nu >= 2 * n + 3 ? u + 2 * n : NULL;
    const double *g_o_raw = nu >= 2 * n + 7 ? u + 2 * n + 3 : NULL;
    update(c, q, qd);
    memcpy(c->q_last, q, sizeof(double) * (size_t)n);
    c->q_seen = 1;
    double ref_y[REFERENCE_OUTPUTS];
    ImpedanceOutput out;
    NativeStatus st;
    if (c->pose) {
        st = track(c, t, c->dyn.p, c->dyn.R, goal, g_o_raw, ref_y, why, why_size);
        if (st != NATIVE_OK) return st;
        st = impedance_torque(&c->law, &c->law_state, &c->dyn, ref_y, ref_y + 3, ref_y + 6, &out, why, why_size);
        if (st != NATIVE_OK) return st;
        write_outputs(c, &out, ref_y, y);
        orientation_reference_outputs(&c->ori_state, y + n + 17);
        return NATIVE_OK;
    }
    double ru[6];
    const int nr = reference_inputs(c->dyn.p, goal, ru);
    st = reference_outputs(&c->ref, t, ru, nr, ref_y, why, why_size);
    if (st != NATIVE_OK) return st;
    if (!c->ref.latched) impedance_hold_orientation(&c->law_state, c->dyn.R); /* HOLD_HERE */
    st = impedance_torque(&c->law, &c->law_state, &c->dyn, ref_y, ref_y + 3, ref_y + 6, &out, why, why_size);
    if (st != NATIVE_OK) return st;
    write_outputs(c, &out, ref_y, y);
    double q_r[4], q_m[4]; /* HOLD: q_r = from_elements(R0), e_o = rotation_vector(from_matrix(R), q_r) */
    quat_from_matrix(c->law_state.R0, q_r);
    quat_from_matrix(c->dyn.R, q_m);
    memcpy(y + n + 17, q_r, sizeof q_r);
    quat_rotation_vector(q_m, q_r, y + n + 21);
    return NATIVE_OK;
}

/* ---- step -------------------------------------------------------------------------------------- */

static void warn(ControllerWarnings *w, const char *text) {
    if (!w || w->count >= 2) return;
    snprintf(w->text[w->count++], CONTROLLER_WARNING_CHARS, "%s", text);
}

/* _step_pose: the position DMPs, then the quaternion DMPs on the same delta = h / tau_a and the phase they reached. */
static NativeStatus step_pose(Controller *c, double t, double h, const double p[3], const double R[9], int evaluated,
                              const double *goal, const double *g_o_raw, ControllerWarnings *w, char *why,
                              size_t why_size) {
    NativeStatus st;
    double ref_y[REFERENCE_OUTPUTS], unit[4], u[6], *work = NULL;
    if (!evaluated) { /* e_o and tau_a at this q: what outputs() would have computed */
        st = track(c, t, p, R, goal, g_o_raw, ref_y, why, why_size);
        if (st != NATIVE_OK) return st;
    }
    const double tau_a = c->ref.dmp.tau_a;
    const double *g_o = NULL;
    st = orientation_goal(g_o_raw, unit, &g_o, why, why_size);
    if (st != NATIVE_OK) return st;
    const int latched = c->ref.latched;
    if (!latched) {
        st = scratch(c, g_o, &work, why, why_size);
        if (st != NATIVE_OK) return st;
    }
    /* the position first (its refusals change nothing); the orientation's place or follow does not
     * depend on it, and the numpy core's order of the warnings is kept */
    int g_warned = 0;
    char g_text[CONTROLLER_WARNING_CHARS] = "";
    const int nr = reference_inputs(p, goal, u);
    st = reference_step(&c->ref, t, h, u, nr, &g_warned, g_text, sizeof g_text);
    if (st != NATIVE_OK) {
        release(c, work);
        snprintf(why, why_size, "%s", g_text);
        return st;
    }
    const double x_end = c->ref.dmp.phase;
    const double u_end = dmp_canonical_gating(&c->ref.dmp.model.canonical, x_end);
    int ignored = 0;
    st = orientation_reference_step(&c->ori, &c->ori_state, g_o, latched, h / tau_a, x_end, u_end, &ignored, why,
                                    why_size);
    release(c, work);
    if (st != NATIVE_OK) return st;
    if (ignored && !c->g_o_warned) {
        c->g_o_warned = 1;
        char text[CONTROLLER_WARNING_CHARS];
        warn(w, orientation_reference_goal_warning(&c->ori_state, g_o, text, sizeof text));
    }
    if (g_warned) warn(w, g_text);
    return NATIVE_OK;
}

NativeStatus controller_step(Controller *c, double t, double h, const double *u, int nu, ControllerWarnings *w,
                             char *why, size_t why_size) {
    const int n = c->n;
    if (w) w->count = 0;
    if (!(h > 0.0)) { /* ReferenceGenerator.advance's refusal, before any change */
        char text[40];
        return native_refuse(why, why_size, NATIVE_REFUSED, "communication step h must be > 0, got %s",
                             dmp_repr(h, text, sizeof text));
    }
    const double *q = u;
    const double *goal = nu >= 2 * n + 3 ? u + 2 * n : NULL;
    const double *g_o_raw = nu >= 2 * n + 7 ? u + 2 * n + 3 : NULL;
    int same = c->q_seen; /* the usual case: the q of the last outputs() call */
    for (int j = 0; same && j < n; j++) same = q[j] == c->q_last[j];
    double p[3], R[9];
    if (same) {
        memcpy(p, c->dyn.p, sizeof p);
        memcpy(R, c->dyn.R, sizeof R);
    } else {
        dyn_frame(q, p, R);
    }
    if (c->pose) return step_pose(c, t, h, p, R, same, goal, g_o_raw, w, why, why_size);
    double ru[6];
    int nr = reference_inputs(p, goal, ru), g_warned = 0;
    char g_text[CONTROLLER_WARNING_CHARS] = "";
    ImpedanceState held = c->law_state;
    if (!c->ref.latched) impedance_hold_orientation(&c->law_state, R);
    NativeStatus st = reference_step(&c->ref, t, h, ru, nr, &g_warned, g_text, sizeof g_text);
    if (st != NATIVE_OK) {
        c->law_state = held; /* refused: nothing changed */
        snprintf(why, why_size, "%s", g_text);
        return st;
    }
    if (g_warned) warn(w, g_text);
    return NATIVE_OK;
}

/* ---- state ------------------------------------------------------------------------------------- */

void controller_get_state(const Controller *c, double *state) {
    const ReferenceState *r = &c->ref;
    coupled_dmp_get_state(&r->dmp, state);
    double *s = state + COUPLED_DMP_STATE_SIZE;
    s[0] = r->latched ? 1.0 : 0.0;
    memcpy(s + 1, r->start, 3 * sizeof(double));
    memcpy(s + 4, r->goal, 3 * sizeof(double));
    s = state + CONTROLLER_REFERENCE_STATE_SIZE;
    for (int i = 0; i < 9; i++) s[i] = c->law_state.held ? c->law_state.R0[i] : (i % 4 == 0 ? 1.0 : 0.0);
    if (c->pose) orientation_reference_get_state(&c->ori_state, s + 9);
}

NativeStatus controller_set_state(Controller *c, const double *state, char *why, size_t why_size) {
    const int size = CONTROLLER_STATE_SIZE(c->pose);
    for (int i = 0; i < size; i++) {
        if (!isfinite(state[i])) {
            char text[64 * CONTROLLER_STATE_SIZE(1)];
            return native_refuse(why, why_size, NATIVE_REFUSED, "a ControllerCore state is %d finite numbers, got %s",
                                 size, dmp_repr_list(state, size, text, sizeof text));
        }
    }
    /* ReferenceGenerator.set_state: placed at its start and goal (when they moved; reference_outputs
     * places an unlatched reference), then the DMP state bit for bit and the latch flag */
    const double *start = state + COUPLED_DMP_STATE_SIZE + 1;
    double u[6], y[REFERENCE_OUTPUTS];
    memcpy(u, start, 6 * sizeof(double));
    c->ref.latched = 0;
    NativeStatus st = reference_outputs(&c->ref, 0.0, u, 6, y, why, why_size);
    if (st == NATIVE_OK) st = coupled_dmp_set_state(&c->ref.dmp, state, why, why_size);
    if (st != NATIVE_OK) return st;
    c->ref.latched = state[COUPLED_DMP_STATE_SIZE] != 0.0;
    impedance_hold_orientation(&c->law_state, state + CONTROLLER_REFERENCE_STATE_SIZE);
    if (c->pose) {
        const double *o = state + CONTROLLER_REFERENCE_STATE_SIZE + 9;
        double *work = NULL;
        st = scratch(c, o + QUAT_DMP_STATE_SIZE + 8, &work, why, why_size);
        if (st == NATIVE_OK) st = orientation_reference_set_state(&c->ori, &c->ori_state, o, why, why_size);
        release(c, work);
        c->q_seen = 0; /* e_o and tau_a of the last outputs() belong to the old state */
    }
    return st;
}
