"""Gaussian basis functions and the normalised forcing sum of the paper's eq. (4)."""

from __future__ import annotations

import numpy as np

from fmu_sources import checks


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


class KernelEvaluator:
    """offset + gain * phi(x) at a fixed, small number of phase values without allocating: the hot path.

    The same sum as ``gain * GaussianKernels.normalized_sum`` plus a constant ``offset``, into
    preallocated buffers. One matrix product gives both sums of eq. (4), sum_i w_i psi_i and
    sum_i psi_i (the weights carry a column of ones). The rescaling of psi to peak at 1 is
    skipped while every x lies within the kernels' span (there the largest exponent is at least
    -overlap / 4, so nothing underflows). All element-wise operations act on arrays of one shape
    (broadcasting costs more than the arithmetic at this size).
    """

    def __init__(self, kernels: GaussianKernels, weights: np.ndarray, count: int, offset=None) -> None:
        self.centers = kernels.centers
        self.neg_widths = -kernels.widths
        self._lo = float(self.centers.min())
        self._hi = float(self.centers.max())
        self.weights = np.asarray(weights, dtype=float)
        dims = self.weights.shape[0]
        self.dims = dims
        self._weights_aug = np.ascontiguousarray(np.hstack([self.weights.T, np.ones((kernels.size, 1))]))
        self.offset = np.zeros(dims) if offset is None else np.array(offset, dtype=float)
        self._offset = self.offset.tolist()
        self.count = count
        self._centers = np.tile(self.centers, (count, 1))
        self._neg_widths = np.tile(self.neg_widths, (count, 1))
        self._x = np.zeros((count, kernels.size))
        self._exponent = np.empty((count, kernels.size))
        self._peak = np.empty((count, 1))
        self._sums = np.empty((count, dims + 1))

    def evaluate_into(self, xs, gains, out: np.ndarray) -> np.ndarray:
        """out[j] = offset + gains[j] * phi(xs[j]) for the ``count`` phase values ``xs`` (floats)."""
        x = self._x
        for j, xj in enumerate(xs):
            x[j].fill(xj)
        ex = self._exponent
        np.subtract(x, self._centers, out=ex)
        np.square(ex, out=ex)
        np.multiply(ex, self._neg_widths, out=ex)
        if min(xs) < self._lo or max(xs) > self._hi:
            np.maximum.reduce(ex, axis=1, keepdims=True, out=self._peak)
            np.subtract(ex, self._peak, out=ex)
        np.exp(ex, out=ex)
        sums = self._sums
        np.dot(ex, self._weights_aug, out=sums)
        offset = self._offset
        rows = []
        for row, gj in zip(sums.tolist(), gains):
            scale = gj / row[-1]
            rows.append([o + scale * w for o, w in zip(offset, row)])
        out[:] = rows
        return out
