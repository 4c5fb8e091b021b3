"""The plant's solver: classic fourth-order Runge-Kutta in fixed sub-steps of at most ``h_max``.

For dx/dt = f(x, u, t) with the input u held over a communication step [t, t + h], the step is
cut into n = ceil(h / h_max) equal sub-steps of length dt = h / n <= h_max, each one

    k1 = f(x, t),  k2 = f(x + dt/2 k1, t + dt/2),  k3 = f(x + dt/2 k2, t + dt/2),
    k4 = f(x + dt k3, t + dt),  x <- x + dt/6 (k1 + 2 k2 + 2 k3 + k4)

(Hairer, Norsett & Wanner, *Solving ODEs I*, Sec. II.1; global error O(dt^4)). This is the one
place the arm's solver lives; it is generic over any ``der(x, u, t, out)`` that writes dx/dt into
``out`` in place, and it allocates nothing per step. It is also the reference of the arm's compiled
stages (:mod:`fmu_sources.compiled.arm`), which use :func:`substep_count` and
:meth:`FixedStepRK4.substeps` and the same tableau products.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

#: most sub-steps one communication step may take: a doStep's work is bounded (h / h_max <= this)
MAX_SUBSTEPS = 10_000

#: ``der(x, u, t, out)``: write dx/dt at state x, input u, time t into ``out`` (all float arrays).
Derivative = Callable[[np.ndarray, np.ndarray, float, np.ndarray], None]


#: relative slack on h_max: a master's step t_k+1 - t_k on a grid t_k = k h is h give or take an ulp
H_MAX_SLACK = 1e-9


def substep_count(h: float, h_max: float) -> int:
    """The least n >= 1 with h / n <= h_max (1 + H_MAX_SLACK) in floating point.

    The slack keeps one sub-step for a step of 1 ms + 1 ulp at h_max = 1 ms (fmpy and libcosim pass
    t_k+1 - t_k): the same solution whatever the host's time grid, to rounding.
    """
    limit = h_max * (1.0 + H_MAX_SLACK)
    n = max(1, math.ceil(h / limit))
    if n > 10 * MAX_SUBSTEPS:  # far too many: the exact count does not matter (and could take long)
        return n
    while h / n > limit:
        n += 1
    while n > 1 and h / (n - 1) <= limit:  # h / h_max = 3.0000000000000004 must give 3, not 4
        n -= 1
    return n


class FixedStepRK4:
    """Classic RK4 over [t, t + h] in sub-steps of at most ``h_max``, in place on x.

    The stages are kept as the rows of Z = [x; k1; k2; k3; k4], so each stage state and the
    update are one product with a row of the Butcher tableau, e.g. x + dt/2 k1 = [1, dt/2] . Z[:2]
    (the stage rows not yet computed in this sub-step are never read). ``der`` is called as
    ``self.der(x, u, t, out)``; replace the attribute to wrap it (tests do).
    """

    def __init__(self, der: Derivative, size: int, h_max: float) -> None:
        h_max = float(h_max)
        if not (math.isfinite(h_max) and h_max > 0.0):
            raise ValueError(f"h_max must be a finite number > 0, got {h_max!r}")
        self.der = der
        self.size = int(size)
        self.h_max = h_max
        self._z = np.zeros((5, self.size))
        self._x0, self._k1, self._k2, self._k3, self._k4 = self._z
        self._z2, self._z3, self._z4 = self._z[:2], self._z[:3], self._z[:4]
        self._xt = np.zeros(self.size)
        self._a2, self._a3, self._a4, self._b = np.zeros(2), np.zeros(3), np.zeros(4), np.zeros(5)
        self._dt = math.nan
        self._last_h = math.nan
        self._last_n = 1
        #: sub-steps taken and their length in the last :meth:`integrate` call
        self.last_substeps = 0
        self.last_dt = 0.0

    def substeps(self, h: float) -> int:
        """Number of sub-steps for a step of length h (cached for the usual constant h)."""
        if h != self._last_h:
            n = substep_count(h, self.h_max)
            if n > MAX_SUBSTEPS:
                raise ValueError(
                    f"a step of {h!r} s needs {n} sub-steps of at most h_max = {self.h_max!r} s, more than the"
                    f" {MAX_SUBSTEPS} allowed per step: use a shorter communication step or a larger h_max"
                )
            self._last_n = n
            self._last_h = h
        return self._last_n

    def _set_tableau(self, dt: float) -> None:
        """Rows of the RK4 tableau scaled by dt, with the leading 1 that carries x."""
        half = 0.5 * dt
        self._a2[:] = (1.0, half)
        self._a3[:] = (1.0, 0.0, half)
        self._a4[:] = (1.0, 0.0, 0.0, dt)
        self._b[:] = (1.0, dt / 6.0, dt / 3.0, dt / 3.0, dt / 6.0)
        self._dt = dt

    def integrate(self, x: np.ndarray, u: np.ndarray, t: float, h: float) -> None:
        """Advance x (in place) from t to t + h with u held."""
        n = self.substeps(h)
        dt = h / n
        if dt != self._dt:
            self._set_tableau(dt)
        half = 0.5 * dt
        der = self.der
        x0, k1, k2, k3, k4, xt = self._x0, self._k1, self._k2, self._k3, self._k4, self._xt
        z, z2, z3, z4 = self._z, self._z2, self._z3, self._z4
        a2, a3, a4, b = self._a2, self._a3, self._a4, self._b
        for i in range(n):
            ti = t + i * dt
            x0[:] = x
            der(x0, u, ti, k1)
            a2.dot(z2, out=xt)  # x + dt/2 k1
            der(xt, u, ti + half, k2)
            a3.dot(z3, out=xt)  # x + dt/2 k2
            der(xt, u, ti + half, k3)
            a4.dot(z4, out=xt)  # x + dt k3
            der(xt, u, ti + dt, k4)
            b.dot(z, out=x)  # x + dt/6 (k1 + 2 k2 + 2 k3 + k4)
        self.last_substeps = n
        self.last_dt = dt
