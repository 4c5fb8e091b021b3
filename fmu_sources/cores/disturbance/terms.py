"""The force and moment terms of the disturbance source, one class per term (pure Python floats, no FMI).

Every term has the same hot-path method ``add(t, pv, f)``: it adds its world-frame force at time
``t`` (s) to ``f`` (a list of 3 floats, N) given ``pv = [px, py, pz, vx, vy, vz]`` (m, m/s); a
moment term (:class:`SwitchedMoment`) adds its moment (N.m) the same way.
Parameters come checked against their declarations (``DisturbanceSource`` builds the terms through
``fmu_sources.interface.checks.checked_parameters``); what is not a bound of one parameter (hand_off > hand_on,
a non-zero wall normal, moment_off > moment_on) is checked here, and everything is precomputed in
``__init__``; ``enabled`` says whether the term contributes at all (zero amplitude / stiffness /
mass / moment or no table: off), so the source can skip it. ``add`` allocates nothing. ``packed()``
gives a term's constants in the layout of the compiled source (:mod:`fmu_sources.compiled.disturbance`),
for which these classes are the reference.
"""

from __future__ import annotations

import csv
import math
import os
from bisect import bisect_right
from pathlib import Path

import numpy as np

from fmu_sources.interface import checks


class Sinusoid:
    """F = F0 + A sin(omega t + phi): the bounded disturbance of the paper's Fig. 2."""

    def __init__(self, F0, A, omega: float, phi: float) -> None:
        self.F0 = np.array(F0, dtype=float).reshape(3)
        self.A = np.array(A, dtype=float).reshape(3)
        self.omega = float(omega)
        self.phi = float(phi)
        self._f0 = self.F0.tolist()
        self._a = self.A.tolist()
        self._oscillates = any(self._a)
        self.enabled = self._oscillates or any(self._f0)

    def add(self, t: float, pv: list[float], f: list[float]) -> None:
        f0 = self._f0
        if self._oscillates:
            s = math.sin(self.omega * t + self.phi)
            a = self._a
            f[0] += f0[0] + a[0] * s
            f[1] += f0[1] + a[1] * s
            f[2] += f0[2] + a[2] * s
        else:
            f[0] += f0[0]
            f[1] += f0[1]
            f[2] += f0[2]

    def packed(self) -> list[float]:
        """[on, oscillates, F0 (3), A (3), omega, phi]."""
        return [float(self.enabled), float(self._oscillates), *self._f0, *self._a, self.omega, self.phi]


class HalfSinePulse:
    """F = F_peak sin(pi (t - t0) / T) for t0 <= t < t0 + T, else 0 (paper Figs. 6 and 13)."""

    def __init__(self, peak, start: float, duration: float) -> None:
        self.peak = np.array(peak, dtype=float).reshape(3)
        self.start = float(start)
        self.duration = float(duration)
        self._peak = self.peak.tolist()
        self._end = self.start + self.duration
        self._rate = math.pi / self.duration
        self.enabled = any(self._peak)

    def add(self, t: float, pv: list[float], f: list[float]) -> None:
        if self.start <= t < self._end:
            s = math.sin(self._rate * (t - self.start))
            peak = self._peak
            f[0] += peak[0] * s
            f[1] += peak[1] * s
            f[2] += peak[2] * s

    def packed(self) -> list[float]:
        """[on, t0, t0 + T, pi / T, F (3)]."""
        return [float(self.enabled), self.start, self._end, self._rate, *self._peak]


class SwitchedWeight:
    """F = (0, 0, -m g) for t >= t_on, else 0: "the weight is put on at 8 s" (paper Fig. 11).

    A force only: the inertia the payload adds to the arm is neglected (give the arm's
    ``payload_mass`` for a payload present from the start).
    """

    def __init__(self, mass: float, on: float, g: float = 9.81) -> None:
        self.mass = float(mass)
        self.on = float(on)
        self.g = float(g)
        self._fz = -self.mass * self.g
        self.enabled = self._fz != 0.0

    def add(self, t: float, pv: list[float], f: list[float]) -> None:
        if t >= self.on:
            f[2] += self._fz

    def packed(self) -> list[float]:
        """[on, t_on, -m g]."""
        return [float(self.enabled), self.on, self._fz]


class SwitchedMoment:
    """M = M0 for t_on <= t < t_off, else 0: a constant moment on the end effector, world axes.

    A disturbance torque, e.g. about the tool axis (a screwdriver's reaction, a hand twisting the
    tool). On when M0 != 0.
    """

    def __init__(self, M0, on: float, off: float) -> None:
        self.M0 = np.array(M0, dtype=float).reshape(3)
        self.on = float(on)
        self.off = float(off)
        if not self.off > self.on:
            raise ValueError(f"moment_off must be > moment_on = {self.on!r}, got {self.off!r}")
        self._m0 = self.M0.tolist()
        self.enabled = any(self._m0)

    def add(self, t: float, pv: list[float], m: list[float]) -> None:
        if self.on <= t < self.off:
            m0 = self._m0
            m[0] += m0[0]
            m[1] += m0[1]
            m[2] += m0[2]

    def packed(self) -> list[float]:
        """[on, t_on, t_off, M0 (3)]."""
        return [float(self.enabled), self.on, self.off, *self._m0]


class HoldingHand:
    """F = -K (p - p_grab) - D v for t_on <= t < t_off, else 0: a hand holding the robot (Figs. 11-12).

    p_grab is latched: the position p of the first evaluation with t >= t_on. An evaluation at
    t < t_on releases the latch, so a source rolled back to before t_on grabs again. On when
    K > 0 or D > 0. State: ``[latched (0/1), p_grab x, y, z]``.
    """

    STATE_SIZE = 4

    def __init__(self, stiffness: float, damping: float, on: float, off: float) -> None:
        self.stiffness = float(stiffness)
        self.damping = float(damping)
        self.on = float(on)
        self.off = float(off)
        if not self.off > self.on:
            raise ValueError(f"hand_off must be > hand_on = {self.on!r}, got {self.off!r}")
        self.enabled = self.stiffness > 0.0 or self.damping > 0.0
        self.latched = False
        self.grab = [0.0, 0.0, 0.0]

    def observe(self, t: float, pv: list[float]) -> None:
        """Latch p_grab = p at the first t >= t_on; release the latch at t < t_on."""
        if t >= self.on:
            if not self.latched:
                g = self.grab
                g[0] = pv[0]
                g[1] = pv[1]
                g[2] = pv[2]
                self.latched = True
        elif self.latched:
            self.latched = False

    def add(self, t: float, pv: list[float], f: list[float]) -> None:
        self.observe(t, pv)
        if self.on <= t < self.off:
            k = self.stiffness
            d = self.damping
            g = self.grab
            f[0] -= k * (pv[0] - g[0]) + d * pv[3]
            f[1] -= k * (pv[1] - g[1]) + d * pv[4]
            f[2] -= k * (pv[2] - g[2]) + d * pv[5]

    def reset(self) -> None:
        self.latched = False
        self.grab[:] = [0.0, 0.0, 0.0]

    def get_state(self) -> list[float]:
        return [1.0 if self.latched else 0.0, *self.grab]

    def set_state(self, state) -> None:
        state = checks.finite_vector("hand state", state, self.STATE_SIZE).tolist()
        if state[0] not in (0.0, 1.0):
            raise ValueError(f"hand state latched flag must be 0 or 1, got {state[0]!r}")
        self.latched = state[0] == 1.0
        self.grab[:] = state[1:]

    def packed(self) -> list[float]:
        """[on, K, D, t_on, t_off]."""
        return [float(self.enabled), self.stiffness, self.damping, self.on, self.off]


class Wall:
    """Unilateral spring-damper wall: with d = -(p - p_w).n > 0, F = max(K d - D v.n, 0) n, else 0.

    n points out of the wall into free space; the wall pushes the end effector back out and never
    pulls (F.n >= 0). The contact of the paper's Figs. 13-15 as a spatial constraint. Off when K = 0.
    """

    def __init__(self, stiffness: float, damping: float, point, normal) -> None:
        self.stiffness = float(stiffness)
        self.damping = float(damping)
        self.point = np.array(point, dtype=float).reshape(3)
        normal = np.array(normal, dtype=float).reshape(3)
        self.enabled = self.stiffness > 0.0
        norm = float(np.linalg.norm(normal))
        if norm == 0.0:
            if self.enabled:
                raise ValueError(f"wall_normal must be a non-zero vector, got {normal.tolist()!r}")
            norm = 1.0
        self.normal = normal / norm
        self._n = self.normal.tolist()
        self._pn = float(self.point @ self.normal)  # p_w . n

    def add(self, t: float, pv: list[float], f: list[float]) -> None:
        n0, n1, n2 = self._n
        depth = self._pn - (pv[0] * n0 + pv[1] * n1 + pv[2] * n2)
        if depth > 0.0:
            push = self.stiffness * depth - self.damping * (pv[3] * n0 + pv[4] * n1 + pv[5] * n2)
            if push > 0.0:
                f[0] += push * n0
                f[1] += push * n1
                f[2] += push * n2

    def packed(self) -> list[float]:
        """[on, K, D, n (3), p_w . n]."""
        return [float(self.enabled), self.stiffness, self.damping, *self._n, self._pn]


def load_force_table(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Read a CSV force table ``t,Fx,Fy,Fz`` (s, N): returns (t of shape (m,), F of shape (m, 3)).

    An optional header row first; blank lines and lines starting with ``#`` are skipped. Time
    must be strictly increasing, every value finite. Raises ValueError naming the file, the
    problem and its line number.
    """
    path = Path(path)
    where = f"table_file {str(path)!r}"
    if not path.is_file():
        raise ValueError(f"{where}: file does not exist")
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as err:
        raise ValueError(f"{where}: cannot be read: {err}") from None
    times: list[float] = []
    forces: list[list[float]] = []
    first = True
    for number, fields in enumerate(csv.reader(text.splitlines()), start=1):
        if not fields or not "".join(fields).strip() or fields[0].lstrip().startswith("#"):
            continue
        if len(fields) != 4:
            raise ValueError(f"{where}, line {number}: expected 4 columns t,Fx,Fy,Fz, got {len(fields)}")
        try:
            values = [float(v) for v in fields]
        except ValueError:
            if first:  # a header row
                first = False
                continue
            raise ValueError(f"{where}, line {number}: not a number in {','.join(fields)!r}") from None
        first = False
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"{where}, line {number}: non-finite value in {','.join(fields)!r}")
        if times and not values[0] > times[-1]:
            raise ValueError(
                f"{where}, line {number}: time {values[0]!r} is not greater than the previous time {times[-1]!r}"
                " (time must be strictly increasing)"
            )
        times.append(values[0])
        forces.append(values[1:])
    if not times:
        raise ValueError(f"{where}: no data rows")
    return np.array(times), np.array(forces).reshape(-1, 3)


class ForceTable:
    """F(t) from a table, linearly interpolated, held constant outside its time range.

    Like Modelica's CombiTimeTable with smoothness = LinearSegments and extrapolation = HoldLastPoint.
    """

    def __init__(self, t, F) -> None:
        t = np.asarray(t, dtype=float)
        F = np.asarray(F, dtype=float).reshape(-1, 3)
        if t.size == 0 or t.size != F.shape[0]:
            raise ValueError(f"force table needs as many times as force rows, got {t.size} and {F.shape[0]}")
        self.t = t
        self.F = F
        self.enabled = True
        self._t = t.tolist()
        self._fx, self._fy, self._fz = (F[:, j].tolist() for j in range(3))
        self._inv_dt = (1.0 / np.diff(t)).tolist() if t.size > 1 else []
        self._last = t.size - 1
        self._i = 0  # cached segment index (a search hint, not state)

    @classmethod
    def from_csv(cls, path: str | os.PathLike) -> ForceTable:
        return cls(*load_force_table(path))

    @classmethod
    def from_file(cls, path: str | os.PathLike) -> ForceTable | None:
        """The table of the ``table_file`` parameter: None (off) for an empty or blank path."""
        return cls.from_csv(path) if str(path).strip() else None

    def add(self, t: float, pv: list[float], f: list[float]) -> None:
        ts = self._t
        if t <= ts[0]:
            i = 0
            w = 0.0
        elif t >= ts[self._last]:
            i = self._last
            w = 0.0
        else:
            i = self._i
            if not ts[i] <= t < ts[i + 1]:
                i = bisect_right(ts, t) - 1
                self._i = i
            w = (t - ts[i]) * self._inv_dt[i]
        if w == 0.0:
            f[0] += self._fx[i]
            f[1] += self._fy[i]
            f[2] += self._fz[i]
        else:
            fx, fy, fz = self._fx, self._fy, self._fz
            f[0] += fx[i] + w * (fx[i + 1] - fx[i])
            f[1] += fy[i] + w * (fy[i + 1] - fy[i])
            f[2] += fz[i] + w * (fz[i + 1] - fz[i])

    def packed(self) -> list[float]:
        """[on, m, t (m), Fx (m), Fy (m), Fz (m), 1 / (t_i+1 - t_i) (m - 1)]."""
        return [1.0, float(len(self._t)), *self._t, *self._fx, *self._fy, *self._fz, *self._inv_dt]
