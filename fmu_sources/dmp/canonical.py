"""Canonical systems: the phase variable x that drives a DMP, and its gating u(x).

Both are written in the time scaled by the adaptive factor tau_a of the paper's eq. (8),
so ``advance(x, delta)`` moves the phase over ``delta = dt / tau_a`` exactly: with tau_a held
over a step the phase solution is closed-form, and a stopped phase (tau_a huge) stays put.
"""

from __future__ import annotations

import math

import numpy as np

from fmu_sources.interface import checks

#: Gating decay of the linear clock: u(1) = 0.05, i.e. a_u = -ln 0.05 (Ijspeert et al. 2013).
LINEAR_CLOCK_GATING_DECAY = -math.log(0.05)


class ExponentialPhase:
    """tau_a ds/dt = -alpha_s s, s(0) = 1 (paper eq. 3; Ijspeert et al. 2013).

    The gating is the phase itself, u(s) = s, as in the forcing term of eq. (4).
    """

    name = "exponential"
    start = 1.0

    def __init__(self, alpha_s: float = 4.0) -> None:
        self.alpha_s = checks.positive("alpha_s", alpha_s)

    def advance(self, x: float, delta: float) -> float:
        """Exact solution of eq. (3) over ``delta = dt / tau_a``: s exp(-alpha_s delta)."""
        return x * math.exp(-self.alpha_s * delta)

    def stage_phases(self, x: float, delta: float) -> tuple[float, float, float, float]:
        """Phase and gating at the middle and the end of a step of ``delta``: (x_mid, x_end, u_mid, u_end).

        The values of :meth:`advance` (x, delta / 2) and (x, delta) and of :meth:`gating`, in one call.
        """
        x_mid = x * math.exp(-self.alpha_s * (0.5 * delta))
        x_end = x * math.exp(-self.alpha_s * delta)
        return x_mid, x_end, x_mid, x_end

    def euler_step(self, x: float, delta: float) -> tuple[float, float]:
        """One explicit Euler step of eq. (3) over ``delta = dt / tau_a``, and the gating there.

        x_end = x + delta (-alpha_s x), u_end = x_end (what a sampled-data controller computes).
        """
        x_end = x + delta * (-self.alpha_s * x)
        return x_end, x_end

    def at(self, t_over_tau: np.ndarray) -> np.ndarray:
        """Phase at scaled times ``t / tau`` from the start: exp(-alpha_s t / tau)."""
        return np.exp(-self.alpha_s * np.asarray(t_over_tau, dtype=float))

    def gating(self, x):
        """u(s) = s (eq. 4)."""
        return x

    def kernel_centers(self, n: int) -> np.ndarray:
        """Centers equally spaced in time over [0, tau]: c_i = exp(-alpha_s i / (n - 1))."""
        return self.at(np.linspace(0.0, 1.0, n))


class LinearClock:
    """tau_a dx/dt = 1, x(0) = 0, with exponential gating u(x) = exp(-a_u x), a_u = -ln 0.05.

    The clock of the classic DMP the authors ran on their KUKA (Sec. V).
    """

    name = "linear"
    start = 0.0

    def __init__(self, gating_decay: float = LINEAR_CLOCK_GATING_DECAY) -> None:
        self.gating_decay = checks.positive("gating_decay", gating_decay)

    def advance(self, x: float, delta: float) -> float:
        """Exact solution over ``delta = dt / tau_a``: x + delta."""
        return x + delta

    def stage_phases(self, x: float, delta: float) -> tuple[float, float, float, float]:
        """Clock and gating at the middle and the end of a step of ``delta``: (x_mid, x_end, u_mid, u_end)."""
        x_mid = x + 0.5 * delta
        x_end = x + delta
        a_u = self.gating_decay
        return x_mid, x_end, math.exp(-a_u * x_mid), math.exp(-a_u * x_end)

    def euler_step(self, x: float, delta: float) -> tuple[float, float]:
        """One explicit Euler step of tau_a dx/dt = 1 over ``delta``: x + delta (exact), and u(x + delta)."""
        x_end = x + delta
        return x_end, math.exp(-self.gating_decay * x_end)

    def at(self, t_over_tau: np.ndarray) -> np.ndarray:
        """Clock at scaled times: x = t / tau."""
        return np.asarray(t_over_tau, dtype=float).copy()

    def gating(self, x):
        """u(x) = exp(-a_u x)."""
        if isinstance(x, float):
            return math.exp(-self.gating_decay * x)
        return np.exp(-self.gating_decay * np.asarray(x))

    def kernel_centers(self, n: int) -> np.ndarray:
        """Centers linspace(0, 1, n) along the clock."""
        return np.linspace(0.0, 1.0, n)


CANONICAL_SYSTEMS = {"exponential": ExponentialPhase, "linear": LinearClock}


def make_canonical(name: str, alpha_s: float = 4.0) -> ExponentialPhase | LinearClock:
    """The canonical system called ``name`` ('exponential' or 'linear')."""
    checks.one_of("canonical_clock", name, tuple(CANONICAL_SYSTEMS))
    return ExponentialPhase(alpha_s) if name == "exponential" else LinearClock()
