/* The disturbance / contact force source, in plain C: F[1..3] and M[1..3] on the end effector.
 *
 * Reproduces fmu_sources/cores/disturbance/source.py (DisturbanceSource; compiled=False is the numpy
 * specification, fmu_sources/compiled/disturbance.py its numba twin) and the terms of
 * fmu_sources/cores/disturbance/terms.py, added in this order (each off unless set):
 *
 *   F = F0 + A sin(omega t + phi)                              Sinusoid        (paper Fig. 2)
 *     + pulse_F sin(pi (t - t0) / T)      for t0 <= t < t0 + T  HalfSinePulse   (Figs. 6, 13)
 *     + (0, 0, -m g)                      for t >= weight_on    SwitchedWeight  (Fig. 11)
 *     - K_h (p - p_grab) - D_h v          for hand_on <= t < hand_off           HoldingHand (Figs. 11-12)
 *     + max(K_w d - D_w v.n, 0) n         while d = (p_w - p).n > 0             Wall (Figs. 13-15)
 *     + table(t)                          linear, held outside its range        ForceTable (CSV file)
 *   M = M0                          for moment_on <= t < moment_off                 SwitchedMoment
 *
 * Inputs u = (p[3], v[3]) (m, m/s), outputs y = (F[3], M[3]) (N, N.m), world frame. F depends
 * directly on p and v (direct feedthrough), M on t only. p_grab is latched: the position p of the
 * first evaluation (outputs or step) with t >= hand_on; an evaluation at t < hand_on releases it.
 *
 * Three structs: DisturbanceParams (the declared parameters), Disturbance (what disturbance_init
 * derives from them, the force table's samples included: constant afterwards, fixed-size arrays)
 * and DisturbanceState (plain old data, no pointers: the hand's latch and the table's search hint;
 * the FMU state is a memcpy of it). After a tunable parameter changes, build a new Disturbance and
 * keep the DisturbanceState, as the Python skin keeps the core's state.
 */
#ifndef DMPCOSIM_DISTURBANCE_H
#define DMPCOSIM_DISTURBANCE_H

#include <stddef.h>

#include "native.h"

/* Most data rows a force table may have (refused above, naming the file): 10 s sampled at 1 kHz,
 * 400 kB of samples in a Disturbance. A build may set another maximum with -D. */
#ifndef DISTURBANCE_TABLE_MAX_ROWS
#define DISTURBANCE_TABLE_MAX_ROWS 10000
#endif

/* Largest force table file read, in bytes (refused above: a guard on the one malloc of the read). */
#ifndef DISTURBANCE_TABLE_MAX_BYTES
#define DISTURBANCE_TABLE_MAX_BYTES (64L * 1024L * 1024L)
#endif

/* Python's csv module's default field size limit (csv.field_size_limit()), in characters. */
#define DISTURBANCE_CSV_FIELD_LIMIT 131072L

/* source.NEVER: a time far beyond any simulation, the default hand_off and moment_off (s). */
#define DISTURBANCE_NEVER 1.0e9

/* The parameters by their declared names (DisturbanceSource.declarations), already checked
 * against their declarations (finite; sine_omega, weight_mass, weight_g, the stiffnesses and
 * dampings >= 0; pulse_duration > 0). disturbance_init checks the rest: hand_off > hand_on, a
 * non-zero wall_normal when wall_stiffness > 0, moment_off > moment_on and the table_file. */
typedef struct {
    double sine_F0[3], sine_A[3], sine_omega, sine_phi;     /* 1. constant + sinusoid */
    double pulse_F[3], pulse_on, pulse_duration;            /* 2. half-sine pulse */
    double weight_mass, weight_on, weight_g;                /* 3. switched weight */
    double hand_stiffness, hand_damping, hand_on, hand_off; /* 4. holding hand */
    double wall_stiffness, wall_damping, wall_point[3], wall_normal[3]; /* 5. wall */
    const char *table_file;                                 /* 6. CSV file t,Fx,Fy,Fz; NULL, "" or blank: off */
    double moment_M0[3], moment_on, moment_off;             /* 7. switched moment */
} DisturbanceParams;

/* Sinusoid: F0 + A sin(omega t + phi). */
typedef struct {
    int on, oscillates; /* on: F0 or A non-zero; oscillates: A non-zero */
    double F0[3], A[3], omega, phi;
} DisturbanceSinusoid;

/* HalfSinePulse: F sin(rate (t - start)) for start <= t < end, rate = pi / T. */
typedef struct {
    int on;
    double start, end, rate, peak[3];
} DisturbancePulse;

/* SwitchedWeight: (0, 0, fz) for t >= t_on, fz = -m g. */
typedef struct {
    int on;
    double t_on, fz;
} DisturbanceWeight;

/* HoldingHand: -K (p - p_grab) - D v for t_on <= t < t_off. */
typedef struct {
    int on;
    double K, D, t_on, t_off;
} DisturbanceHand;

/* Wall: n the unit normal, pn = p_w . n. */
typedef struct {
    int on;
    double K, D, n[3], pn;
} DisturbanceWall;

/* SwitchedMoment: M0 for t_on <= t < t_off. */
typedef struct {
    int on;
    double t_on, t_off, M0[3];
} DisturbanceMoment;

/* ForceTable: rows samples (t strictly increasing), inv_dt[i] = 1 / (t[i+1] - t[i]). rows = 0: off. */
typedef struct {
    int rows;
    double t[DISTURBANCE_TABLE_MAX_ROWS];
    double fx[DISTURBANCE_TABLE_MAX_ROWS], fy[DISTURBANCE_TABLE_MAX_ROWS], fz[DISTURBANCE_TABLE_MAX_ROWS];
    double inv_dt[DISTURBANCE_TABLE_MAX_ROWS];
} DisturbanceTable;

/* What disturbance_init derives from the parameters: constant afterwards (about 400 kB, for the
 * table: allocate it, don't put it on the stack). */
typedef struct {
    DisturbanceSinusoid sinusoid;
    DisturbancePulse pulse;
    DisturbanceWeight weight;
    DisturbanceHand hand;
    DisturbanceWall wall;
    DisturbanceMoment moment;
    DisturbanceTable table;
} Disturbance;

/* The state: plain old data. get_state's list form is [latched, grab x, y, z]; segment is only
 * a search hint (any value gives the same outputs), as the numpy ForceTable's _i. */
typedef struct {
    int latched;    /* 1 once the hand has grabbed (p_grab valid) */
    double grab[3]; /* p_grab (m) */
    int segment;    /* the table segment of the last evaluation */
} DisturbanceState;

/* DisturbanceSource.default_params: every parameter's declared start (all terms off). */
void disturbance_default_params(DisturbanceParams *params);

/* DisturbanceSource.__init__ (and the terms' __init__): the checks beyond the declarations, in the
 * numpy order (hand, wall, table file, moment), then every term's constants and the table's samples
 * (the only file reading and malloc). On refusal *d is unchanged and why names the parameter. */
NativeStatus disturbance_init(Disturbance *d, const DisturbanceParams *params, char *why, size_t why_size);

/* terms.load_force_table + ForceTable.__init__: read the CSV file at path into *table (unchanged on
 * refusal, with the numpy ValueError's message, or one naming DISTURBANCE_TABLE_MAX_ROWS/_BYTES). */
NativeStatus disturbance_load_force_table(DisturbanceTable *table, const char *path, char *why, size_t why_size);

/* DisturbanceSource.reset (and the state before any evaluation): the hand not yet grabbed. */
void disturbance_reset(DisturbanceState *state);

/* DisturbanceSource.outputs: y[0..2] = F(t, p, v), y[3..5] = M(t) with u = (p, v); latches or
 * releases the hand's grab point at t as the numpy code does (hence the state is written). */
void disturbance_outputs(const Disturbance *d, DisturbanceState *state, double t, const double u[6], double y[6]);

/* DisturbanceSource.step: nothing to integrate; the hand's latch observes (t, p), as outputs does. */
void disturbance_step(const Disturbance *d, DisturbanceState *state, double t, double h, const double u[6]);

/* DisturbanceSource.get_state: [latched (0/1), p_grab x, y, z]. */
void disturbance_get_state(const DisturbanceState *state, double values[4]);

/* DisturbanceSource.set_state (HoldingHand.set_state's checks): 4 finite values, the flag 0 or 1. */
NativeStatus disturbance_set_state(DisturbanceState *state, const double *values, size_t n, char *why,
                                   size_t why_size);

#endif
