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
    """u * phi(x) for a fixed, small number of phase values without allocating: the hot path.

    Same arithmetic as ``u * GaussianKernels.normalized_sum``, into preallocated buffers. The
    rescaling of psi to peak at 1 is skipped while every x lies within the kernels' span
    (there the largest exponent is at least -overlap / 4, so nothing underflows).
    """

    def __init__(self, kernels: GaussianKernels, weights: np.ndarray, count: int) -> None:
        self.centers = kernels.centers
        self.neg_widths = -kernels.widths
        self._lo = float(self.centers.min())
        self._hi = float(self.centers.max())
        self.weights = np.asarray(weights, dtype=float)
        self._weights_t = np.ascontiguousarray(self.weights.T)
        self.x = np.zeros((count, 1))
        self.gain = np.ones((count, 1))
        self._exponent = np.empty((count, kernels.size))
        self._peak = np.empty((count, 1))
        self._total = np.empty((count, 1))
        self.out = np.empty((count, self.weights.shape[0]))

    def evaluate(self) -> np.ndarray:
        """gain * phi at the phase values in ``self.x``; returns ``self.out`` (count, dims)."""
        ex = self._exponent
        np.subtract(self.x, self.centers, out=ex)
        np.square(ex, out=ex)
        np.multiply(ex, self.neg_widths, out=ex)
        lo, hi = self._lo, self._hi
        if not all(lo <= x <= hi for x in self.x[:, 0]):
            np.maximum.reduce(ex, axis=1, keepdims=True, out=self._peak)
            np.subtract(ex, self._peak, out=ex)
        np.exp(ex, out=ex)
        np.add.reduce(ex, axis=1, keepdims=True, out=self._total)
        np.divide(self.gain, self._total, out=self._total)
        np.dot(ex, self._weights_t, out=self.out)
        np.multiply(self.out, self._total, out=self.out)
        return self.out
