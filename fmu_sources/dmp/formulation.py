"""DMP transformation systems, written as one linear system with a phase-dependent drive.

Both formulations share the linear part and differ only in the drive c(x):

    tau_a dz/dt = -k y - d z + c(x),      tau_a dy/dt = z,      c(x) = k g + u(x) (a + b phi(x))

with u(x) the gating of the canonical system and phi(x) the normalised kernel sum of eq. (4):

* ``bio`` (paper eq. 5, Hoffmann et al. 2009, the default): a = -k (g - y0), b = k, i.e.
  tau dz = k(g - y) - d z - k(g - y0) s + k f(s) with f(s) = phi(s) s;
* ``classic`` (Ijspeert et al. 2013; k = alpha_z beta_z, d = alpha_z): a = 0,
  b = g - y0, i.e. tau dz = alpha_z(beta_z(g - y) - z) + u(x) (g - y0) phi(x).

For a goal that moves during the motion (``fmu_sources.dmp.coupled``, goal filter) the drive is
written as an affine function of the goal, a = a_g (g - y0) and b = b_0 + b_g (g - y0)
(:func:`goal_coefficients`), with the learned weights, hence phi, unchanged.
"""

from __future__ import annotations

import numpy as np

from fmu_sources.interface import checks

FORMULATIONS = ("bio", "classic")


def drive_coefficients(formulation: str, g: np.ndarray, y0: np.ndarray, k: float):
    """Per-axis vectors (a, b) of the drive c = k g + u (a + b phi) for ``formulation``."""
    checks.one_of("formulation", formulation, FORMULATIONS)
    g = np.asarray(g, dtype=float)
    y0 = np.asarray(y0, dtype=float)
    if formulation == "bio":
        return -k * (g - y0), np.full_like(g, k)
    return np.zeros_like(g), g - y0


def drive(formulation: str, u, phi, g: np.ndarray, y0: np.ndarray, k: float) -> np.ndarray:
    """c(x) = k g + u (a + b phi): ``u`` of shape (m,) and ``phi`` (m, dims) give (m, dims)."""
    a, b = drive_coefficients(formulation, g, y0, k)
    u = np.asarray(u, dtype=float).reshape(-1, 1)
    return k * np.asarray(g, dtype=float) + u * (a + b * np.asarray(phi))


def goal_coefficients(formulation: str, k: float) -> tuple[float, float, float]:
    """(a_g, b_0, b_g) with a = a_g (g - y0) and b = b_0 + b_g (g - y0), the (a, b) of
    :func:`drive_coefficients` as functions of the goal g: bio (-k, k, 0), classic (0, 0, 1)."""
    checks.one_of("formulation", formulation, FORMULATIONS)
    if formulation == "bio":
        return -k, k, 0.0
    return 0.0, 0.0, 1.0
