"""Learning DMP weights from a demonstration.

With the drive c = k g + u (a + b phi) (``fmu_sources.dmp.formulation``), a demonstration
(y, yd, ydd) over duration tau asks, at each sample t, for

    target_t = tau^2 ydd + d tau yd + k y - k g - u a  =  xi_t phi(x_t),     xi = u b

(paper eq. 15 for the bio formulation), phi being the normalised kernel sum of eq. (4).
Two regressions, per axis:

* ``least_squares`` (default): all weights at once, min_w sum_t (target_t - xi_t phi(x_t))^2,
  a linear least-squares problem in w (the basis psi_i / sum psi is fixed). It reproduces a
  minimum-jerk demonstration to ~0.1 mm with 30 kernels.
* ``lwr``: per-kernel locally weighted regression (Schaal & Atkeson 1998; Ijspeert et al.
  2013, eq. 2.14), w_i = sum_t psi_i xi target / sum_t psi_i xi^2: each kernel on its own.
  Simple and local, but with 30 kernels its blend of local constants leaves millimetres of
  error on the paper's 0.57 m motion (see the tests), so it is not the default.

An axis whose xi is zero everywhere (classic formulation with start = goal) gets zero weights.
"""

from __future__ import annotations

import numpy as np

from fmu_sources.dmp.canonical import make_canonical
from fmu_sources.dmp.demonstration import Demonstration
from fmu_sources.dmp.formulation import drive_coefficients
from fmu_sources.dmp.kernels import GaussianKernels, kernel_widths
from fmu_sources.dmp.model import DmpModel
from fmu_sources.interface import checks


def learn(
    demo: Demonstration,
    n_kernels: int = 30,
    formulation: str = "bio",
    canonical_clock: str = "exponential",
    k: float = 1600.0,
    d: float = 80.0,
    alpha_s: float = 4.0,
    tau: float | None = None,
    regression: str = "least_squares",
    goal=None,
) -> DmpModel:
    """Fit a DMP to ``demo``.

    tau defaults to the demonstration's duration, the goal to its last sample (give ``goal``
    when the demonstration stops before it has come to rest there).
    """
    checks.at_least("n_kernels", n_kernels, 2)
    checks.one_of("regression", regression, REGRESSIONS)
    k = checks.positive("k", k)
    d = checks.positive("d", d)
    tau = demo.duration if tau is None else checks.positive("tau", tau)
    canonical = make_canonical(canonical_clock, alpha_s)
    centers = canonical.kernel_centers(n_kernels)
    kernels = GaussianKernels(centers, kernel_widths(centers))

    start = demo.start
    goal = demo.goal if goal is None else checks.finite_vector("goal", goal, start.size)
    x = canonical.at(demo.t / tau)
    u = canonical.gating(x)[:, None]
    a, b = drive_coefficients(formulation, goal, start, k)
    target = tau**2 * demo.ydd + d * tau * demo.yd + k * demo.y - k * goal - u * a
    extent = max(float(np.abs(demo.y - start).max()), 1.0)
    b = np.where(np.abs(b) > 1e-9 * extent, b, 0.0)  # a span of rounding noise is no span
    xi = u * b
    psi = kernels.activations(x)
    fit = _least_squares if regression == "least_squares" else _locally_weighted
    weights = fit(psi, xi, target)
    return DmpModel(
        formulation=formulation,
        canonical_clock=canonical_clock,
        tau=tau,
        k=k,
        d=d,
        alpha_s=alpha_s,
        start=start,
        goal=goal,
        centers=centers,
        widths=kernels.widths,
        weights=weights,
    )


REGRESSIONS = ("least_squares", "lwr")


def _least_squares(psi: np.ndarray, xi: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Weights (dims, n) minimising sum_t (target - xi psi_t w / sum psi_t)^2 per axis."""
    basis = psi / psi.sum(axis=1, keepdims=True)
    weights = np.zeros((target.shape[1], psi.shape[1]))
    for axis in range(target.shape[1]):
        design = basis * xi[:, axis : axis + 1]
        if np.any(design):
            weights[axis] = np.linalg.lstsq(design, target[:, axis], rcond=None)[0]
    return weights


def _locally_weighted(psi: np.ndarray, xi: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Weights (dims, n): w_i = sum_t psi_i xi target / sum_t psi_i xi^2 (Ijspeert 2013, 2.14)."""
    numerator = psi.T @ (xi * target)
    denominator = psi.T @ (xi * xi)
    scale = np.maximum(denominator.max(axis=0, keepdims=True), np.finfo(float).tiny)
    solvable = denominator > 1e-12 * scale
    return np.where(solvable, numerator / np.where(solvable, denominator, 1.0), 0.0).T
