/* One row of a standalone FMU's variable table (the generated model_variables.c, written by
 * co_sim/export/standalone.py from the declarations of fmu_sources.interface.declarations). */
#ifndef DMPCOSIM_MODEL_TABLE_H
#define DMPCOSIM_MODEL_TABLE_H

typedef struct {
    const char *name;     /* FMI name: x, or x[i] for an element of a vector */
    char type;            /* R I B S */
    char causality;       /* p parameter, i input, o output */
    char variability;     /* f fixed, t tunable, c continuous */
    char initial;         /* e exact, c calculated, n none */
    double start;         /* Real, Integer, Boolean start */
    const char *start_string;
    int slot;             /* String: its index in the String values, else -1 */
    char has_min, has_max, min_exclusive, max_exclusive;
    double min, max;
    const char *allowed;  /* what the declaration accepts, in words (fmu_sources.interface.checks.allowed) */
    const char *choices;  /* a String's allowed values, each ended by '\0', the list by another ("" any) */
} ModelVariable;

#endif
