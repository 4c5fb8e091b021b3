"""Gaussian basis functions and the normalised forcing sum of the paper's eq. (4)."""

from __future__ import annotations

import numpy as np

from fmu_sources.interface import checks


def kernel_widths(centers: np.ndarray, overlap: float = 1.0) -> np.ndarray:
    """Inverse widths h_i = overlap / (c_{i+1} - c_i)^2, the last one copied from its neighbour.

    With ``overlap = 1`` neighbouring kernels cross at exp(-1/4) ~ 0.78 of their peak.
    """
    gaps = np.abs(np.diff(centers))
    widths = np.empty_like(centers)
    widths[:-1] = overlap / gaps**2
    widths[-1] = widths[-2]
    return widths


class GaussianKernels:
    """psi_i(x) = exp(-h_i (x - c_i)^2) and phi(x) = sum_i w_i psi_i(x) / sum_i psi_i(x) (eq. 4).

    phi is the forcing term of eq. (4) before its gating by the phase; the formulation
    multiplies it by the gating u(x).
    """

    def __init__(self, centers: np.ndarray, widths: np.ndarray) -> None:
        centers = np.asarray(centers, dtype=float)
        widths = np.asarray(widths, dtype=float)
        checks.at_least("n_kernels", centers.size, 2)
        if widths.shape != centers.shape or not np.all(widths > 0):
            raise ValueError(f"kernel widths must be {centers.size} numbers > 0, got {widths!r}")
        self.centers = centers
        self.widths = widths

    @property
    def size(self) -> int:
        return self.centers.size

    def exponents(self, x: np.ndarray) -> np.ndarray:
        """-h_i (x - c_i)^2 for each phase value in ``x``: array (len(x), n)."""
        return -self.widths * (np.asarray(x, dtype=float).reshape(-1, 1) - self.centers) ** 2

    def activations(self, x: np.ndarray) -> np.ndarray:
        """psi_i(x) for each phase value in ``x``: array (len(x), n)."""
        return np.exp(self.exponents(x))

    def normalized_sum(self, x: np.ndarray, weights: np.ndarray) -> np.ndarray:
        """phi(x) = W psi(x) / sum psi(x): array (len(x), dims) for weights of shape (dims, n).

        Each row of psi is rescaled to peak at 1 first (the largest exponent is subtracted):
        the ratio is unchanged and stays finite for a phase far outside the kernels' span.
        """
        exponent = self.exponents(x)
        psi = np.exp(exponent - exponent.max(axis=1, keepdims=True))
        return (psi @ weights.T) / psi.sum(axis=1, keepdims=True)


#: Exponent below which a kernel's activation is treated as possibly underflowing (exp(-600) ~ 1e-261).
SAFE_EXPONENT = -600.0


def safe_span(kernels: GaussianKernels) -> tuple[float, float]:
    """The phases between which the nearest kernel's exponent stays above SAFE_EXPONENT: c_min -
    sqrt(600 / h) and c_max + sqrt(600 / h); outside, the kernel sum rescales psi (KernelEvaluator)."""
    c, h = kernels.centers, kernels.widths
    lo, hi = int(np.argmin(c)), int(np.argmax(c))
    return float(c[lo] - np.sqrt(-SAFE_EXPONENT / h[lo])), float(c[hi] + np.sqrt(-SAFE_EXPONENT / h[hi]))


def kernel_table(kernels: GaussianKernels) -> np.ndarray:
    """The coefficients -h_i, 2 h_i c_i, -h_i c_i^2 of x^2, x, 1 in the exponent (as KernelEvaluator),
    then c_i and -h_i, flat (5 n): the kernels as the compiled sum reads them
    (``fmu_sources.compiled.dmp.kernel_sum``)."""
    c, h = kernels.centers, kernels.widths
    return np.concatenate([-h, 2.0 * h * c, -h * c * c, c, -h])


def weight_table(weights: np.ndarray) -> np.ndarray:
    """Weights (3 x n) as n rows (w_x, w_y, w_z, 1), flat: one pass of the compiled sum gives
    sum_i w_i psi_i and sum_i psi_i."""
    weights = np.asarray(weights, dtype=float)
    return np.hstack([weights.T, np.ones((weights.shape[1], 1))]).reshape(-1)


class KernelEvaluator:
    """gain * phi(x) at a fixed, small number of phase values without allocating: the hot path.

    The same sum as ``gain * GaussianKernels.normalized_sum``, into preallocated buffers, in three
    numpy calls. The exponents -h_i (x - c_i)^2 = -h_i x^2 + 2 h_i c_i x - h_i c_i^2 of all phase
    values come from one product of the rows (x^2, x, 1) with a 3 x n coefficient matrix; one
    more product gives both sums of eq. (4), sum_i w_i psi_i and sum_i psi_i (the weights carry
    a column of ones); the ratio and the gain are applied on Python floats (cheaper than two more
    numpy calls at this size). The rescaling of psi to peak at 1 is needed only where the nearest
    kernel's exponent could underflow, i.e. for x farther than sqrt(600 / h) outside the kernels'
    span; everywhere else it is skipped (the ratio is the same). Weights are 3-D (the CoupledDmp's).
    """

    def __init__(self, kernels: GaussianKernels, weights: np.ndarray, count: int) -> None:
        c = kernels.centers
        h = kernels.widths
        self.weights = np.asarray(weights, dtype=float)
        dims = self.weights.shape[0]
        if dims != 3:
            raise ValueError(f"KernelEvaluator weights must be 3 x {kernels.size}, got {self.weights.shape}")
        self.dims = dims
        self.count = count
        self._coef = kernel_table(kernels)[: 3 * kernels.size].reshape(3, kernels.size)
        self._weights_aug = weight_table(self.weights).reshape(kernels.size, dims + 1)
        self._safe_lo, self._safe_hi = safe_span(kernels)
        self._centers = c
        self._neg_widths = -h
        self._poly = np.ones((count, 3))
        self._poly_flat = self._poly.reshape(-1)
        self._exponent = np.empty((count, kernels.size))
        self._peak = np.empty((count, 1))
        self._sums = np.empty((count, dims + 1))

    def evaluate_into(self, xs, gains, out: np.ndarray) -> np.ndarray:
        """out[3j : 3j + 3] = gains[j] * phi(xs[j]) for the ``count`` phase values ``xs`` (floats).

        ``out`` is a flat array of 3 * count floats (a flat view of a (count, 3) block).
        """
        poly = self._poly_flat
        for j, xj in enumerate(xs):
            poly[3 * j] = xj * xj
            poly[3 * j + 1] = xj
        ex = self._exponent
        if min(xs) < self._safe_lo or max(xs) > self._safe_hi:  # far outside: the exact form, rescaled
            np.subtract(self._poly[:, 1:2], self._centers, out=ex)
            np.square(ex, out=ex)
            np.multiply(ex, self._neg_widths, out=ex)
            np.maximum.reduce(ex, axis=1, keepdims=True, out=self._peak)
            np.subtract(ex, self._peak, out=ex)
        else:
            self._poly.dot(self._coef, out=ex)
        np.exp(ex, out=ex)
        ex.dot(self._weights_aug, out=self._sums)
        values = []
        for (wx, wy, wz, total), gj in zip(self._sums.tolist(), gains):
            scale = gj / total
            values += (wx * scale, wy * scale, wz * scale)
        out[:] = values
        return out
