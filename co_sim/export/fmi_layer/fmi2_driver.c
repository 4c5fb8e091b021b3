/* A plain FMI 2.0 Co-Simulation host in C: loads one FMU binary, runs a plan, writes the outputs.
 *
 * Used to run the standalone FMUs where no Python is (a win64 binary under wine, a C host's cost
 * per step) and to compare platforms: it knows nothing of dmp-cosim. The plan (driver_plan.h) is a text
 * file that co_sim/export/driver.py writes from the modelDescription: the GUID, the resource URI, the
 * start values, the Real inputs (one value reference each) and their rows, the Real outputs.
 *
 * Usage: fmi2_driver BINARY PLAN OUT.csv [REPEAT]. OUT.csv gets "time,<vr>..." and one line per
 * communication point (%.17g): the outputs at t_0, then after each doStep(t_k, h) with the inputs
 * of t_k set before it, the outputs at t_k+1 (as co_sim/export/crosscheck.py's hosts sample). REPEAT > 1 runs the loop that often (timing) and prints
 * "step_ns <best ns per doStep with its set and get>". It prints "start_ns <ns from fmi2Instantiate to the
 * end of the first fmi2DoStep>" of the first run. Exit status 0 on success, 1 on any call that
 * answered worse than fmi2Warning (printed with its status), 2 on bad usage.
 */
#ifndef _WIN32
#define _POSIX_C_SOURCE 200809L
#endif
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "driver_plan.h"
#include "fmi2_types.h"

typedef void *(*Instantiate)(fmi2String, fmi2Type, fmi2String, fmi2String, const fmi2CallbackFunctions *, fmi2Boolean,
                             fmi2Boolean);
typedef void (*FreeInstance)(void *);
typedef fmi2Status (*Setup)(void *, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real);
typedef fmi2Status (*Plain)(void *);
typedef fmi2Status (*SetR)(void *, const fmi2ValueReference *, size_t, const fmi2Real *);
typedef fmi2Status (*GetR)(void *, const fmi2ValueReference *, size_t, fmi2Real *);
typedef fmi2Status (*SetI)(void *, const fmi2ValueReference *, size_t, const fmi2Integer *);
typedef fmi2Status (*SetS)(void *, const fmi2ValueReference *, size_t, const fmi2String *);
typedef fmi2Status (*Step)(void *, fmi2Real, fmi2Real, fmi2Boolean);

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env;
    fprintf(stderr, "[%s] %s %d: %s\n", category, name, (int)status, message);
}

static double now_ns(void) {
#ifdef _WIN32
    LARGE_INTEGER f, c;
    QueryPerformanceFrequency(&f);
    QueryPerformanceCounter(&c);
    return (double)c.QuadPart * 1e9 / (double)f.QuadPart;
#else
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e9 + ts.tv_nsec;
#endif
}

#define CHECK(call, what)                                                                      \
    do {                                                                                       \
        fmi2Status s_ = (call);                                                                \
        if (s_ > fmi2Warning) {                                                                \
            fprintf(stderr, "fmi2_driver: %s answered status %d\n", what, (int)s_);            \
            return 1;                                                                          \
        }                                                                                      \
    } while (0)

int main(int argc, char **argv) {
    if (argc < 4) {
        fprintf(stderr, "usage: fmi2_driver BINARY PLAN OUT.csv [REPEAT]\n");
        return 2;
    }
    Plan plan;
    if (!read_plan(argv[2], &plan)) {
        fprintf(stderr, "fmi2_driver: cannot read the plan %s\n", argv[2]);
        return 2;
    }
    int repeat = argc > 4 ? atoi(argv[4]) : 1;
    void *lib = load_library(argv[1]);
    if (!lib) {
        fprintf(stderr, "fmi2_driver: cannot load %s\n", argv[1]);
        return 2;
    }
    Instantiate instantiate = (Instantiate)symbol(lib, "fmi2Instantiate", "fmi2_driver");
    FreeInstance free_instance = (FreeInstance)symbol(lib, "fmi2FreeInstance", "fmi2_driver");
    Setup setup = (Setup)symbol(lib, "fmi2SetupExperiment", "fmi2_driver");
    Plain enter = (Plain)symbol(lib, "fmi2EnterInitializationMode", "fmi2_driver");
    Plain exit_init = (Plain)symbol(lib, "fmi2ExitInitializationMode", "fmi2_driver");
    Plain terminate = (Plain)symbol(lib, "fmi2Terminate", "fmi2_driver");
    SetR set_real = (SetR)symbol(lib, "fmi2SetReal", "fmi2_driver");
    GetR get_real = (GetR)symbol(lib, "fmi2GetReal", "fmi2_driver");
    SetI set_integer = (SetI)symbol(lib, "fmi2SetInteger", "fmi2_driver");
    SetI set_boolean = (SetI)symbol(lib, "fmi2SetBoolean", "fmi2_driver");
    SetS set_string = (SetS)symbol(lib, "fmi2SetString", "fmi2_driver");
    Step do_step = (Step)symbol(lib, "fmi2DoStep", "fmi2_driver");
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

    FILE *out = fopen(argv[3], "w");
    if (!out) {
        fprintf(stderr, "fmi2_driver: cannot write %s\n", argv[3]);
        return 2;
    }
    double *y = calloc(plan.out.n + 1, sizeof(double));
    double best = -1.0, first_step_ns = -1.0;
    for (int run = 0; run < (repeat > 0 ? repeat : 1); run++) {
        double instantiated = now_ns();
        void *c = instantiate(plan.instance, fmi2CoSimulation, plan.token, plan.resources, &callbacks, fmi2False, fmi2False);
        if (!c) {
            fprintf(stderr, "fmi2_driver: fmi2Instantiate answered NULL\n");
            return 1;
        }
        for (size_t i = 0; i < plan.n_start; i++) {
            const char *v = plan.start_value[i];
            fmi2ValueReference vr = plan.start_vr[i];
            if (plan.start_type[i] == 'R') {
                double x = strtod(v, NULL);
                CHECK(set_real(c, &vr, 1, &x), "fmi2SetReal (start)");
            } else if (plan.start_type[i] == 'I' || plan.start_type[i] == 'B') {
                int x = atoi(v);
                CHECK((plan.start_type[i] == 'I' ? set_integer : set_boolean)(c, &vr, 1, &x), "fmi2SetInteger/Boolean (start)");
            } else {
                CHECK(set_string(c, &vr, 1, &v), "fmi2SetString (start)");
            }
        }
        size_t cursor = 0;
        const double *u = inputs_at(&plan, 0.0, &cursor);
        CHECK(setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), "fmi2SetupExperiment");
        CHECK(enter(c), "fmi2EnterInitializationMode");
        if (u) CHECK(set_real(c, plan.in.vr, plan.in.n, u), "fmi2SetReal (initial inputs)");
        CHECK(exit_init(c), "fmi2ExitInitializationMode");
        int write = run == 0;
        if (write) {
            fprintf(out, "time");
            for (size_t i = 0; i < plan.out.n; i++) fprintf(out, ",%u", plan.out.vr[i]);
            fprintf(out, "\n");
        }
        double start = now_ns();
        /* as the cross-check hosts sample: the outputs at t_0, then for each step the inputs u_k set,
         * doStep(t_k, h) and the outputs at t_k+1 (for the inputs u_k held) */
        CHECK(get_real(c, plan.out.vr, plan.out.n, y), "fmi2GetReal");
        if (write) {
            fprintf(out, "%.17g", 0.0);
            for (size_t i = 0; i < plan.out.n; i++) fprintf(out, ",%.17g", y[i]);
            fprintf(out, "\n");
        }
        for (long k = 0; k < plan.steps; k++) {
            double t = k * plan.h;
            u = inputs_at(&plan, t, &cursor);
            if (u) CHECK(set_real(c, plan.in.vr, plan.in.n, u), "fmi2SetReal");
            CHECK(do_step(c, t, plan.h, fmi2True), "fmi2DoStep");
            if (run == 0 && k == 0) first_step_ns = now_ns() - instantiated;
            CHECK(get_real(c, plan.out.vr, plan.out.n, y), "fmi2GetReal");
            if (write) {
                fprintf(out, "%.17g", (k + 1) * plan.h);
                for (size_t i = 0; i < plan.out.n; i++) fprintf(out, ",%.17g", y[i]);
                fprintf(out, "\n");
            }
        }
        double elapsed = now_ns() - start;
        if (!write && plan.steps > 0 && (best < 0 || elapsed < best)) best = elapsed;
        CHECK(terminate(c), "fmi2Terminate");
        free_instance(c);
    }
    fclose(out);
    if (repeat > 1) printf("step_ns %.1f\n", best / (double)plan.steps);
    if (first_step_ns >= 0) printf("start_ns %.1f\n", first_step_ns);
    return 0;
}
