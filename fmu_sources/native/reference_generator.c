/* Reproduces fmu_sources/cores/coupled_dmp.py: ReferenceGenerator (outputs, step, the start latch, the goal
 * input), DmpSource (learning at initialization, spatial and temporal scaling) and the choices of
 * parse_reference_parameters. */
#include "reference_generator.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "demonstration.h"
#include "dmp_learning.h"

void reference_default_params(ReferenceParams *p) {
    p->coupling = 1;
    p->phase_stop = 1;
    p->tau_dmp = 4.0;
    p->k = 1600.0;
    p->d = 80.0;
    p->alpha_s = 4.0;
    p->a_sig = 300.0;
    p->c_sig = 0.13;
    p->g[0] = 0.4, p->g[1] = 0.2, p->g[2] = 0.2;
    p->demo_file = "";
    p->n_kernels = 30;
    p->formulation = "bio";
    p->canonical_clock = "auto";
    p->regression = "least_squares";
    p->integrator = "rk4";
    p->goal_input = 0;
    p->alpha_g = 40.0;
}

/* The index of name in choices (count of them), or a refusal in the words of checks.check_value. */
static NativeStatus choice(const char *param, const char *name, const char *const *choices, int count, int *index,
                           char *why, size_t why_size) {
    for (int i = 0; i < count; i++) {
        if (name && strcmp(name, choices[i]) == 0) {
            *index = i;
            return NATIVE_OK;
        }
    }
    char list[80] = "", text[256];
    for (int i = 0; i < count; i++) {
        strcat(list, choices[i]);
        if (i + 1 < count) strcat(list, ", ");
    }
    name = name ? name : "";
    return native_refuse(why, why_size, NATIVE_REFUSED, "%s must be one of %s, got %s", param, list,
                         dmp_str_repr(name, strlen(name), text, sizeof text));
}

static NativeStatus finite3(const char *name, const double v[3], char *why, size_t why_size) {
    char text[128];
    for (int a = 0; a < 3; a++) {
        if (!isfinite(v[a])) {
            return native_refuse(why, why_size, NATIVE_REFUSED, "%s must be finite, got %s", name,
                                 dmp_repr_list(v, 3, text, sizeof text));
        }
    }
    return NATIVE_OK;
}

/* DmpSource.model(start, goal) written into the coupled DMP's model, then CoupledDmp.set_model:
 * demo_file: the learned DMP with this start and goal (its weights stay); synthetic: the unit-span
 * DMP with this start and goal, its weights times g - start per axis under bio. */
static void place(ReferenceState *s, const double start[3], const double goal[3]) {
    DmpModel *m = &s->dmp.model;
    memcpy(m, &s->base, sizeof *m);
    memcpy(m->start, start, sizeof m->start);
    memcpy(m->goal, goal, sizeof m->goal);
    if (s->synthetic && m->formulation == DMP_BIO) {
        for (int i = 0; i < m->kernels.n; i++) {
            for (int a = 0; a < 3; a++) m->weights[3 * i + a] = (goal[a] - start[a]) * s->base.weights[3 * i + a];
        }
    }
    coupled_dmp_set_model(&s->dmp, m);
    memcpy(s->start, start, sizeof s->start);
    memcpy(s->goal, goal, sizeof s->goal);
}

/* ReferenceGenerator._moved: p differs from the start, or a given goal from the goal (np.array_equal). */
static int moved(const ReferenceState *s, const double p[3], const double *goal) {
    for (int a = 0; a < 3; a++) {
        if (!(p[a] == s->start[a])) return 1;
        if (goal && !(goal[a] == s->goal[a])) return 1;
    }
    return 0;
}

NativeStatus reference_init(ReferenceState *s, const ReferenceParams *p, char *why, size_t why_size) {
    static const char *const formulations[] = {"bio", "classic"};
    static const char *const clocks[] = {"auto", "exponential", "linear"};
    static const char *const regressions[] = {"least_squares", "lwr"};
    static const char *const integrators[] = {"rk4", "euler"};
    int formulation = 0, clock = 0, regression = 0, integrator = 0;
    NativeStatus status;
    if ((status = choice("formulation", p->formulation, formulations, 2, &formulation, why, why_size))) return status;
    if ((status = choice("canonical_clock", p->canonical_clock, clocks, 3, &clock, why, why_size))) return status;
    if ((status = choice("regression", p->regression, regressions, 2, &regression, why, why_size))) return status;
    if ((status = choice("integrator", p->integrator, integrators, 2, &integrator, why, why_size))) return status;
    if ((status = finite3("g", p->g, why, why_size))) return status;
    memset(s, 0, sizeof *s);
    /* AUTO_CLOCK: exponential for bio, linear for classic */
    DmpClock resolved = clock == 0 ? (formulation == 0 ? DMP_CLOCK_EXPONENTIAL : DMP_CLOCK_LINEAR)
                                   : (clock == 1 ? DMP_CLOCK_EXPONENTIAL : DMP_CLOCK_LINEAR);
    DmpLearnOptions options = {p->n_kernels, (DmpFormulation)formulation, resolved, p->k, p->d, p->alpha_s, NULL,
                               (DmpRegression)regression, NULL};
    DmpDemonstration demo = {0, NULL, NULL, NULL, NULL};
    s->synthetic = p->demo_file == NULL || p->demo_file[0] == '\0';
    if (s->synthetic) { /* learned on a unit span per axis, over tau */
        const double zeros[3] = {0.0, 0.0, 0.0}, ones[3] = {1.0, 1.0, 1.0};
        status = dmp_minimum_jerk(zeros, ones, p->tau_dmp, REFERENCE_SYNTHETIC_SAMPLES, &demo, why, why_size);
        if (status != NATIVE_OK) return status;
        options.tau = &p->tau_dmp;
        status = dmp_learn(&demo, &options, &s->base, why, why_size);
        dmp_demo_free(&demo);
        if (status != NATIVE_OK) return status;
    } else { /* learned at its own duration, then with_tau(tau).with_goal(g) */
        char inner[1024], name[600];
        status = dmp_demo_from_csv(p->demo_file, &demo, inner, sizeof inner);
        if (status != NATIVE_OK) {
            return native_refuse(why, why_size, status, "demo_file %s: %s",
                                 dmp_str_repr(p->demo_file, strlen(p->demo_file), name, sizeof name), inner);
        }
        status = dmp_learn(&demo, &options, &s->base, why, why_size);
        dmp_demo_free(&demo);
        if (status != NATIVE_OK) return status;
        char text[32];
        if (!(isfinite(p->tau_dmp) && p->tau_dmp > 0.0)) {
            return native_refuse(why, why_size, NATIVE_REFUSED, "tau must be a finite number > 0, got %s",
                                 dmp_repr(p->tau_dmp, text, sizeof text));
        }
        s->base.tau = p->tau_dmp;
        memcpy(s->base.goal, p->g, sizeof s->base.goal);
    }
    /* the CoupledDmp of source.model(g) (start = goal = g, provisional); the span weights with the
     * goal filter for the synthetic motion under bio */
    const double *alpha_g = p->goal_input ? &p->alpha_g : NULL;
    const double *span = p->goal_input && s->synthetic && formulation == 0 ? s->base.weights : NULL;
    status = coupled_dmp_init(&s->dmp, &s->base, p->a_sig, p->c_sig, p->coupling, p->phase_stop, (DmpIntegrator)integrator,
                              alpha_g, span, why, why_size);
    if (status != NATIVE_OK) return status;
    place(s, p->g, p->g);
    s->latched = 0;
    s->warned = 0;
    return NATIVE_OK;
}

NativeStatus reference_outputs(ReferenceState *s, double t, const double *u, int nu, double y[REFERENCE_OUTPUTS],
                               char *why, size_t why_size) {
    (void)t;
    const double *p = u, *g = nu >= 6 ? u + 3 : NULL;
    if (!s->latched && moved(s, p, g)) { /* before the latch: at rest at p, towards g */
        NativeStatus status;
        if ((status = finite3("p", p, why, why_size))) return status;
        const double *goal = g ? g : s->goal;
        if ((status = finite3("g", goal, why, why_size))) return status;
        double start[3] = {p[0], p[1], p[2]}, target[3] = {goal[0], goal[1], goal[2]};
        place(s, start, target);
    }
    return coupled_dmp_outputs(&s->dmp, p, y, why, why_size);
}

NativeStatus reference_step(ReferenceState *s, double t, double h, const double *u, int nu, int *warning, char *why,
                            size_t why_size) {
    (void)t;
    char a[128], b[128];
    const double *p = u, *g = nu >= 6 ? u + 3 : NULL;
    if (warning) *warning = 0;
    int place_now = !s->latched && moved(s, p, g);
    NativeStatus status;
    if (place_now) { /* the checks of _place first, so a refusal changes nothing */
        if ((status = finite3("p", p, why, why_size))) return status;
        if ((status = finite3("g", g ? g : s->goal, why, why_size))) return status;
    }
    if (!(h > 0.0)) {
        return native_refuse(why, why_size, NATIVE_REFUSED, "communication step h must be > 0, got %s",
                             dmp_repr(h, a, sizeof a));
    }
    if (place_now) {
        double start[3] = {p[0], p[1], p[2]}, target[3];
        memcpy(target, g ? g : s->goal, sizeof target);
        place(s, start, target);
    }
    int ignored = 0;
    status = coupled_dmp_step(&s->dmp, p, h, g, &ignored, why, why_size);
    if (status != NATIVE_OK) return status;
    s->latched = 1;
    if (ignored && !s->warned) { /* a fixed goal, and g differs from it: warned once */
        s->warned = 1;
        if (warning) *warning = 1;
        native_refuse(why, why_size, NATIVE_OK,
                      "g changed to %s after the start of the motion: ignored, the goal stays %s (set goal_input = true "
                      "to move the goal online)",
                      dmp_repr_list(g, 3, a, sizeof a), dmp_repr_list(s->goal, 3, b, sizeof b));
    }
    return NATIVE_OK;
}
