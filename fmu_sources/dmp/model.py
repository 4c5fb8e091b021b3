"""A learned DMP: formulation, canonical clock, gains, start, goal, kernels and weights.

Spatial scaling is a new goal or start (``with_goal``, ``with_start``), temporal scaling a new
tau (``with_tau``); the weights stay as learned (Ijspeert et al. 2013, Sec. 2.1.3).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from fmu_sources.dmp.canonical import CANONICAL_SYSTEMS, make_canonical
from fmu_sources.dmp.formulation import FORMULATIONS, drive
from fmu_sources.dmp.kernels import GaussianKernels
from fmu_sources.interface import checks


@dataclass(frozen=True)
class DmpModel:
    """Everything that defines a DMP's desired motion y_d (paper eqs. 3-5 and 8).

    ``k`` and ``d`` are the stiffness and damping of the transformation system
    (k = alpha_z beta_z, d = alpha_z); ``alpha_s`` the decay of the exponential phase (eq. 3).
    ``weights`` has shape (dims, n_kernels).
    """

    formulation: str
    canonical_clock: str
    tau: float
    k: float
    d: float
    alpha_s: float
    start: np.ndarray
    goal: np.ndarray
    centers: np.ndarray
    widths: np.ndarray
    weights: np.ndarray

    def __post_init__(self) -> None:
        checks.one_of("formulation", self.formulation, FORMULATIONS)
        checks.one_of("canonical_clock", self.canonical_clock, tuple(CANONICAL_SYSTEMS))
        for name in ("tau", "k", "d", "alpha_s"):
            object.__setattr__(self, name, checks.positive(name, getattr(self, name)))
        start = checks.finite_vector("start", self.start, None)
        goal = checks.finite_vector("goal", self.goal, start.size)
        weights = np.array(self.weights, dtype=float)
        kernels = GaussianKernels(self.centers, self.widths)
        if weights.shape != (start.size, kernels.size):
            raise ValueError(
                f"weights must be a finite array of shape {(start.size, kernels.size)}, got shape {weights.shape}"
            )
        if not np.all(np.isfinite(weights)):
            raise ValueError(f"weights must be finite numbers, got a non-finite weight (shape {weights.shape})")
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "goal", goal)
        object.__setattr__(self, "centers", kernels.centers)
        object.__setattr__(self, "widths", kernels.widths)
        object.__setattr__(self, "weights", weights)

    @property
    def dims(self) -> int:
        return self.start.size

    @property
    def n_kernels(self) -> int:
        return self.centers.size

    def canonical(self):
        """The canonical system (phase or clock) of this DMP."""
        return make_canonical(self.canonical_clock, self.alpha_s)

    def kernels(self) -> GaussianKernels:
        return GaussianKernels(self.centers, self.widths)

    def drive(self, x) -> np.ndarray:
        """c(x) = k g + u(x)(a + b phi(x)) for phase values ``x``: array (len(x), dims)."""
        x = np.atleast_1d(np.asarray(x, dtype=float))
        phi = self.kernels().normalized_sum(x, self.weights)
        u = self.canonical().gating(x)
        return drive(self.formulation, u, phi, self.goal, self.start, self.k)

    def with_goal(self, goal) -> DmpModel:
        """The same DMP towards a new goal (spatial scaling)."""
        return dataclasses.replace(self, goal=checks.finite_vector("goal", goal, self.dims))

    def with_start(self, start) -> DmpModel:
        """The same DMP from a new start (spatial scaling)."""
        return dataclasses.replace(self, start=checks.finite_vector("start", start, self.dims))

    def with_tau(self, tau: float) -> DmpModel:
        """The same path at another pace (temporal scaling): duration ~ tau."""
        return dataclasses.replace(self, tau=checks.positive("tau", tau))
