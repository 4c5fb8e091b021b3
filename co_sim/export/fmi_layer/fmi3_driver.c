/* A plain FMI 3.0 Co-Simulation host in C: loads one FMU binary, runs a plan, writes the outputs.
 *
 * The FMI 3.0 sibling of fmi2_driver.c (same use: a standalone FMU's x86_64-windows binary under wine,
 * its x86_64-linux one natively; it knows nothing of dmp-cosim). The plan (driver_plan.h), written by
 * co_sim/export/driver.py from the modelDescription, names whole variables: an array by its value
 * reference with its number of elements (VR:SIZE), a start value line with all of them; resources is the
 * folder's path with its separator at the end.
 *
 * Usage: fmi3_driver BINARY PLAN OUT.csv. OUT.csv gets "time,<vr>[<element>]..." and one line per
 * communication point (%.17g), sampled as fmi2_driver.c samples. Exit status 0 on success, 1 on any call
 * that answered worse than fmi3Warning (printed with its status), 2 on bad usage.
 */
#ifndef _WIN32
#define _POSIX_C_SOURCE 200809L
#endif
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "driver_plan.h"
#include "fmi3_types.h"

typedef fmi3Instance (*Instantiate)(fmi3String, fmi3String, fmi3String, fmi3Boolean, fmi3Boolean, fmi3Boolean,
                                    fmi3Boolean, const fmi3ValueReference *, size_t, fmi3InstanceEnvironment,
                                    fmi3LogMessageCallback, fmi3IntermediateUpdateCallback);
typedef void (*FreeInstance)(fmi3Instance);
typedef fmi3Status (*Enter)(fmi3Instance, fmi3Boolean, fmi3Float64, fmi3Float64, fmi3Boolean, fmi3Float64);
typedef fmi3Status (*Plain)(fmi3Instance);
typedef fmi3Status (*SetF)(fmi3Instance, const fmi3ValueReference *, size_t, const fmi3Float64 *, size_t);
typedef fmi3Status (*GetF)(fmi3Instance, const fmi3ValueReference *, size_t, fmi3Float64 *, size_t);
typedef fmi3Status (*SetI)(fmi3Instance, const fmi3ValueReference *, size_t, const fmi3Int32 *, size_t);
typedef fmi3Status (*SetB)(fmi3Instance, const fmi3ValueReference *, size_t, const fmi3Boolean *, size_t);
typedef fmi3Status (*SetS)(fmi3Instance, const fmi3ValueReference *, size_t, const fmi3String *, size_t);
typedef fmi3Status (*Step)(fmi3Instance, fmi3Float64, fmi3Float64, fmi3Boolean, fmi3Boolean *, fmi3Boolean *,
                           fmi3Boolean *, fmi3Float64 *);

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env;
    fprintf(stderr, "[%s] %d: %s\n", category ? category : "", (int)status, message);
}

#define CHECK(call, what)                                                                      \
    do {                                                                                       \
        fmi3Status s_ = (call);                                                                \
        if (s_ > fmi3Warning) {                                                                \
            fprintf(stderr, "fmi3_driver: %s answered status %d\n", what, (int)s_);            \
            return 1;                                                                          \
        }                                                                                      \
    } while (0)

/* A start value of every element of one variable: "v1 v2 ..." (numbers) or the String. */
static int set_start(void *lib, fmi3Instance c, char type, fmi3ValueReference vr, char *text) {
    if (type == 'S') {
        fmi3String s = text;
        return ((SetS)symbol(lib, "fmi3SetString", "fmi3_driver"))(c, &vr, 1, &s, 1);
    }
    double values[4096];
    size_t n = 0;
    for (char *p = text, *tok; n < 4096 && (tok = next_token(&p));) values[n++] = strtod(tok, NULL);
    if (type == 'R') return ((SetF)symbol(lib, "fmi3SetFloat64", "fmi3_driver"))(c, &vr, 1, values, n);
    if (type == 'I') {
        fmi3Int32 ints[4096];
        for (size_t i = 0; i < n; i++) ints[i] = (fmi3Int32)values[i];
        return ((SetI)symbol(lib, "fmi3SetInt32", "fmi3_driver"))(c, &vr, 1, ints, n);
    }
    fmi3Boolean flags[4096];
    for (size_t i = 0; i < n; i++) flags[i] = values[i] != 0.0;
    return ((SetB)symbol(lib, "fmi3SetBoolean", "fmi3_driver"))(c, &vr, 1, flags, n);
}

int main(int argc, char **argv) {
    if (argc < 4) {
        fprintf(stderr, "usage: fmi3_driver BINARY PLAN OUT.csv\n");
        return 2;
    }
    Plan plan;
    if (!read_plan(argv[2], &plan)) {
        fprintf(stderr, "fmi3_driver: cannot read the plan %s\n", argv[2]);
        return 2;
    }
    void *lib = load_library(argv[1]);
    if (!lib) {
        fprintf(stderr, "fmi3_driver: cannot load %s\n", argv[1]);
        return 2;
    }
    Instantiate instantiate = (Instantiate)symbol(lib, "fmi3InstantiateCoSimulation", "fmi3_driver");
    FreeInstance free_instance = (FreeInstance)symbol(lib, "fmi3FreeInstance", "fmi3_driver");
    Enter enter = (Enter)symbol(lib, "fmi3EnterInitializationMode", "fmi3_driver");
    Plain exit_init = (Plain)symbol(lib, "fmi3ExitInitializationMode", "fmi3_driver");
    Plain terminate = (Plain)symbol(lib, "fmi3Terminate", "fmi3_driver");
    SetF set_float = (SetF)symbol(lib, "fmi3SetFloat64", "fmi3_driver");
    GetF get_float = (GetF)symbol(lib, "fmi3GetFloat64", "fmi3_driver");
    Step do_step = (Step)symbol(lib, "fmi3DoStep", "fmi3_driver");
    FILE *out = fopen(argv[3], "w");
    if (!out) {
        fprintf(stderr, "fmi3_driver: cannot write %s\n", argv[3]);
        return 2;
    }
    fmi3Instance c = instantiate(plan.instance, plan.token, plan.resources, fmi3False, fmi3True, fmi3False, fmi3False,
                                 NULL, 0, NULL, logger, NULL);
    if (!c) {
        fprintf(stderr, "fmi3_driver: fmi3InstantiateCoSimulation answered NULL\n");
        return 1;
    }
    for (size_t i = 0; i < plan.n_start; i++)
        CHECK(set_start(lib, c, plan.start_type[i], plan.start_vr[i], plan.start_value[i]), "a start value");
    size_t cursor = 0;
    const double *u = inputs_at(&plan, 0.0, &cursor);
    CHECK(enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), "fmi3EnterInitializationMode");
    if (u) CHECK(set_float(c, plan.in.vr, plan.in.n, u, plan.in.n_values), "fmi3SetFloat64 (initial inputs)");
    CHECK(exit_init(c), "fmi3ExitInitializationMode");
    double *y = calloc(plan.out.n_values + 1, sizeof(double));
    fprintf(out, "time");
    for (size_t i = 0; i < plan.out.n; i++)
        for (size_t e = 0; e < plan.out.size[i]; e++) fprintf(out, ",%u[%zu]", plan.out.vr[i], e + 1);
    fprintf(out, "\n");
    CHECK(get_float(c, plan.out.vr, plan.out.n, y, plan.out.n_values), "fmi3GetFloat64");
    fprintf(out, "%.17g", 0.0);
    for (size_t i = 0; i < plan.out.n_values; i++) fprintf(out, ",%.17g", y[i]);
    fprintf(out, "\n");
    for (long k = 0; k < plan.steps; k++) {
        double t = k * plan.h, last;
        fmi3Boolean event, stop, early;
        u = inputs_at(&plan, t, &cursor);
        if (u) CHECK(set_float(c, plan.in.vr, plan.in.n, u, plan.in.n_values), "fmi3SetFloat64");
        CHECK(do_step(c, t, plan.h, fmi3True, &event, &stop, &early, &last), "fmi3DoStep");
        CHECK(get_float(c, plan.out.vr, plan.out.n, y, plan.out.n_values), "fmi3GetFloat64");
        fprintf(out, "%.17g", (k + 1) * plan.h);
        for (size_t i = 0; i < plan.out.n_values; i++) fprintf(out, ",%.17g", y[i]);
        fprintf(out, "\n");
    }
    CHECK(terminate(c), "fmi3Terminate");
    free_instance(c);
    fclose(out);
    return 0;
}
