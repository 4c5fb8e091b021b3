"""Compiled outputs of the disturbance source (:class:`fmu_sources.cores.disturbance.DisturbanceSource`).

F(t, p, v) = the sum of the enabled force terms and M(t) that of the moment term, each exactly as
its reference class in :mod:`fmu_sources.cores.disturbance.terms` adds it (the same operations in the
same order, so the same numbers): :class:`~fmu_sources.cores.disturbance.terms.Sinusoid`
F0 + A sin(omega t + phi), :class:`~fmu_sources.cores.disturbance.terms.HalfSinePulse`
F sin(pi (t - t0) / T), :class:`~fmu_sources.cores.disturbance.terms.SwitchedWeight` (0, 0, -m g),
:class:`~fmu_sources.cores.disturbance.terms.HoldingHand` -K (p - p_grab) - D v,
:class:`~fmu_sources.cores.disturbance.terms.Wall` max(K d - D v.n, 0) n and
:class:`~fmu_sources.cores.disturbance.terms.ForceTable` (linear interpolation, held outside);
:class:`~fmu_sources.cores.disturbance.terms.SwitchedMoment` M0 in its window.

One float64 array ``work`` holds the state, [hand latched (0/1), p_grab x, y, z, table segment
hint], then every term's constants (each term's ``packed()``, at the offsets below; a term's first
entry is 1 when it is enabled).
"""

from __future__ import annotations

import math

import numpy as np

from fmu_sources.compiled.jit import jit

#: entries of the state at the start of ``work``: the hand's latch flag and grab point, the table's segment hint
STATE_SIZE = 5
#: offsets of the terms in ``work``: sinusoid [on, oscillates, F0 (3), A (3), omega, phi]
SINUSOID = STATE_SIZE
#: half-sine pulse [on, t0, t0 + T, pi / T, F (3)]
PULSE = SINUSOID + 10
#: weight [on, t_on, -m g]
WEIGHT = PULSE + 7
#: hand [on, K, D, t_on, t_off]
HAND = WEIGHT + 3
#: wall [on, K, D, n (3), p_w . n]
WALL = HAND + 5
#: moment [on, t_on, t_off, M0 (3)]
MOMENT = WALL + 7
#: force table [on, m, t (m), Fx (m), Fy (m), Fz (m), 1 / (t_i+1 - t_i) (m - 1)]
TABLE = MOMENT + 6


@jit
def hand_observe(t: float, work: np.ndarray, pv: np.ndarray) -> None:
    """Latch p_grab = p at the first t >= t_on; release the latch at t < t_on (reference:
    :meth:`~fmu_sources.cores.disturbance.terms.HoldingHand.observe`)."""
    if t >= work[HAND + 3]:
        if work[0] == 0.0:
            work[1] = pv[0]
            work[2] = pv[1]
            work[3] = pv[2]
            work[0] = 1.0
    elif work[0] != 0.0:
        work[0] = 0.0


@jit
def table_force(t: float, work: np.ndarray, f: np.ndarray) -> None:
    """f += F(t) of the force table (reference: :meth:`~fmu_sources.cores.disturbance.terms.ForceTable.add`)."""
    m = int(work[TABLE + 1])
    ts = TABLE + 2
    fx, fy, fz, inv_dt = ts + m, ts + 2 * m, ts + 3 * m, ts + 4 * m
    last = m - 1
    if t <= work[ts]:
        i = 0
        w = 0.0
    elif t >= work[ts + last]:
        i = last
        w = 0.0
    else:
        i = int(work[4])
        if not (work[ts + i] <= t < work[ts + i + 1]):
            i = int(np.searchsorted(work[ts : ts + m], t, side="right")) - 1
            work[4] = i
        w = (t - work[ts + i]) * work[inv_dt + i]
    if w == 0.0:
        f[0] += work[fx + i]
        f[1] += work[fy + i]
        f[2] += work[fz + i]
    else:
        f[0] += work[fx + i] + w * (work[fx + i + 1] - work[fx + i])
        f[1] += work[fy + i] + w * (work[fy + i + 1] - work[fy + i])
        f[2] += work[fz + i] + w * (work[fz + i + 1] - work[fz + i])


@jit
def disturbance_outputs(t: float, work: np.ndarray, pv: np.ndarray, y: np.ndarray) -> None:
    """y[:3] = F(t, p, v) with pv = (p, v), the enabled terms added in the reference's order; y[3:6] =
    M(t) when y has 6 entries (reference: :meth:`fmu_sources.cores.disturbance.DisturbanceSource.outputs`)."""
    f = y[:3]
    f[0] = 0.0
    f[1] = 0.0
    f[2] = 0.0
    if work[SINUSOID] != 0.0:
        if work[SINUSOID + 1] != 0.0:
            s = math.sin(work[SINUSOID + 8] * t + work[SINUSOID + 9])
            for r in range(3):
                f[r] += work[SINUSOID + 2 + r] + work[SINUSOID + 5 + r] * s
        else:
            for r in range(3):
                f[r] += work[SINUSOID + 2 + r]
    if work[PULSE] != 0.0 and work[PULSE + 1] <= t < work[PULSE + 2]:
        s = math.sin(work[PULSE + 3] * (t - work[PULSE + 1]))
        for r in range(3):
            f[r] += work[PULSE + 4 + r] * s
    if work[WEIGHT] != 0.0 and t >= work[WEIGHT + 1]:
        f[2] += work[WEIGHT + 2]
    if work[HAND] != 0.0:
        hand_observe(t, work, pv)
        if work[HAND + 3] <= t < work[HAND + 4]:
            k = work[HAND + 1]
            d = work[HAND + 2]
            for r in range(3):
                f[r] -= k * (pv[r] - work[1 + r]) + d * pv[3 + r]
    if work[WALL] != 0.0:
        n0, n1, n2 = work[WALL + 3], work[WALL + 4], work[WALL + 5]
        depth = work[WALL + 6] - (pv[0] * n0 + pv[1] * n1 + pv[2] * n2)
        if depth > 0.0:
            push = work[WALL + 1] * depth - work[WALL + 2] * (pv[3] * n0 + pv[4] * n1 + pv[5] * n2)
            if push > 0.0:
                f[0] += push * n0
                f[1] += push * n1
                f[2] += push * n2
    if work[TABLE] != 0.0:
        table_force(t, work, f)
    if y.shape[0] > 3:
        y[3] = 0.0
        y[4] = 0.0
        y[5] = 0.0
        if work[MOMENT] != 0.0 and work[MOMENT + 1] <= t < work[MOMENT + 2]:
            for r in range(3):
                y[3 + r] += work[MOMENT + 3 + r]
