/* The plan of the plain C FMI hosts (fmi2_driver.c, fmi3_driver.c) and what both do with it: read it, find
 * the inputs of a time, look up a function of the binary. Written by co_sim/export/driver.py:
 *
 *   guid G (FMI 2.0) or token T (FMI 3.0) | resources URI-or-PATH | instance NAME | step H | steps N
 *   start R|I|B|S VR VALUE...   (start values of one variable, set before EnterInitializationMode)
 *   inputs N VR[:SIZE]...       (Real inputs set before each step, from the rows; SIZE: an FMI 3.0 array's)
 *   outputs N VR[:SIZE]...      (Real outputs read at every communication point)
 *   row T V1 ... VM             (the inputs' M values from time T on; the last row holds)
 *
 * Included by one driver each (static functions): each driver is one program of its own.
 */
#ifndef DMPCOSIM_DRIVER_PLAN_H
#define DMPCOSIM_DRIVER_PLAN_H

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef _WIN32
#include <windows.h>
#else
#include <dlfcn.h>
#endif

typedef struct {
    size_t n;        /* variables */
    size_t n_values; /* their values (FMI 3.0: an array's elements) */
    uint32_t *vr;
    size_t *size;
} Port;

typedef struct {
    char token[128], resources[4096], instance[128]; /* token: FMI 2.0's GUID or FMI 3.0's instantiationToken */
    double h;
    long steps;
    Port in, out;
    size_t n_rows;
    double *row_t, *rows; /* n_rows times, n_rows * in.n_values values */
    size_t n_start;
    char *start_type;
    uint32_t *start_vr;
    char **start_value;
} Plan;

static char *next_token(char **p) {
    while (**p == ' ' || **p == '\t') (*p)++;
    if (!**p || **p == '\n') return NULL;
    char *start = *p;
    while (**p && **p != ' ' && **p != '\t' && **p != '\n') (*p)++;
    if (**p) *(*p)++ = 0;
    return start;
}

static void read_port(char **p, Port *port) {
    port->n = strtoul(next_token(p), NULL, 10);
    port->vr = calloc(port->n + 1, sizeof *port->vr);
    port->size = calloc(port->n + 1, sizeof *port->size);
    for (size_t i = 0; i < port->n; i++) {
        char *item = next_token(p), *colon = strchr(item, ':');
        port->vr[i] = (uint32_t)strtoul(item, NULL, 10);
        port->size[i] = colon ? strtoul(colon + 1, NULL, 10) : 1;
        port->n_values += port->size[i];
    }
}

static int read_plan(const char *path, Plan *plan) {
    FILE *f = fopen(path, "r");
    if (!f) return 0;
    memset(plan, 0, sizeof *plan);
    size_t cap_rows = 0, cap_start = 0;
    static char line[1 << 16];
    while (fgets(line, sizeof line, f)) {
        char *p = line, *key = next_token(&p);
        if (!key) continue;
        if (!strcmp(key, "guid") || !strcmp(key, "token")) snprintf(plan->token, sizeof plan->token, "%s", next_token(&p));
        else if (!strcmp(key, "resources")) snprintf(plan->resources, sizeof plan->resources, "%s", next_token(&p));
        else if (!strcmp(key, "instance")) snprintf(plan->instance, sizeof plan->instance, "%s", next_token(&p));
        else if (!strcmp(key, "step")) plan->h = strtod(next_token(&p), NULL);
        else if (!strcmp(key, "steps")) plan->steps = strtol(next_token(&p), NULL, 10);
        else if (!strcmp(key, "inputs")) read_port(&p, &plan->in);
        else if (!strcmp(key, "outputs")) read_port(&p, &plan->out);
        else if (!strcmp(key, "start")) {
            if (plan->n_start == cap_start) {
                cap_start = cap_start ? 2 * cap_start : 16;
                plan->start_type = realloc(plan->start_type, cap_start);
                plan->start_vr = realloc(plan->start_vr, cap_start * sizeof *plan->start_vr);
                plan->start_value = realloc(plan->start_value, cap_start * sizeof *plan->start_value);
            }
            plan->start_type[plan->n_start] = next_token(&p)[0];
            plan->start_vr[plan->n_start] = (uint32_t)strtoul(next_token(&p), NULL, 10);
            char *value = p; /* the rest of the line: the values, or a String with its spaces */
            value[strcspn(value, "\n")] = 0;
            plan->start_value[plan->n_start] = strdup(value);
            plan->n_start++;
        } else if (!strcmp(key, "row")) {
            if (plan->n_rows == cap_rows) {
                cap_rows = cap_rows ? 2 * cap_rows : 1024;
                plan->row_t = realloc(plan->row_t, cap_rows * sizeof(double));
                plan->rows = realloc(plan->rows, cap_rows * (plan->in.n_values + 1) * sizeof(double));
            }
            plan->row_t[plan->n_rows] = strtod(next_token(&p), NULL);
            for (size_t i = 0; i < plan->in.n_values; i++)
                plan->rows[plan->n_rows * plan->in.n_values + i] = strtod(next_token(&p), NULL);
            plan->n_rows++;
        }
    }
    fclose(f);
    return plan->token[0] && plan->h > 0 && plan->steps >= 0;
}

/* The inputs at time t: the last row whose time is <= t (+ a rounding tolerance). */
static const double *inputs_at(const Plan *plan, double t, size_t *cursor) {
    if (!plan->n_rows || !plan->in.n) return NULL;
    while (*cursor + 1 < plan->n_rows && plan->row_t[*cursor + 1] <= t + 1e-9 * plan->h) (*cursor)++;
    return plan->rows + *cursor * plan->in.n_values;
}

static void *load_library(const char *path) {
#ifdef _WIN32
    return (void *)LoadLibraryA(path);
#else
    return dlopen(path, RTLD_NOW | RTLD_LOCAL);
#endif
}

/* Function ``name`` of the binary, or exit 2 saying which is missing (``driver``: the program's name). */
static void *symbol(void *lib, const char *name, const char *driver) {
#ifdef _WIN32
    void *f = (void *)GetProcAddress((HMODULE)lib, name);
#else
    void *f = dlsym(lib, name);
#endif
    if (!f) {
        fprintf(stderr, "%s: the binary has no %s\n", driver, name);
        exit(2);
    }
    return f;
}

#endif
