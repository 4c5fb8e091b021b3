"""The linear error dynamics of the Sec. IV system (paper eqs. 10 and 17), for predictions: their one
home, which the claims, the ringing study and the sweeps' analysis read through the typed
:class:`TargetImpedance` and :class:`VirtualDmpError` (made from a Controller's parameters).

Per axis, with the robot under the target impedance (10) and the virtual DMP at tau_a = tau
(|e| well below c_sig, so the phase stop is inactive):

    Lambda_d e'' + D_d e' + K_d e = F(t)                  (10), e = p - y
    e_r'' + (d / tau) e_r' + (k / tau^2) e_r = -(k / tau^2) e   (17), e_r = y - y_d

The tracking error is e_t = p - y_d = e + e_r with the coupling (proposed), and e_t = e without
it (conventional: y = y_d). F is held over each sample, as the co-simulation holds it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import brentq
from scipy.signal import cont2discrete, lfilter, ss2tf


@dataclass(frozen=True)
class TargetImpedance:
    """The robot's target impedance (10) per axis: Lambda_d e'' + D_d e' + K_d e = F (3 numbers each)."""

    K_d: np.ndarray
    D_d: np.ndarray
    Lambda_d: np.ndarray

    @staticmethod
    def of_controller(params: Mapping[str, object]) -> TargetImpedance:
        """From a Controller's parameters (a scalar gain stands for all three axes)."""
        K_d, D_d, Lambda_d = (
            np.broadcast_to(np.asarray(params[key], dtype=float), (3,)).copy() for key in ("K_d", "D_d", "Lambda_d")
        )
        return TargetImpedance(K_d, D_d, Lambda_d)

    def stiffened(self, gain: float) -> TargetImpedance:
        """K_d scaled so that its first axis is ``gain``, D_d by the square root of the scale (the damping
        ratio kept: paper-stiff-conventional's rule)."""
        scale = gain / float(self.K_d[0])
        return replace(self, K_d=scale * self.K_d, D_d=math.sqrt(scale) * self.D_d)

    @property
    def omega_n1(self) -> float:
        """omega_n1 = sqrt(K_d / Lambda_d) of the first axis (rad/s)."""
        return math.sqrt(float(self.K_d[0]) / float(self.Lambda_d[0]))

    def response(self, s: complex) -> np.ndarray:
        """G1(s) = 1 / (Lambda_d s^2 + D_d s + K_d) per axis: e = G1 F."""
        return 1.0 / (self.Lambda_d * s * s + self.D_d * s + self.K_d)


@dataclass(frozen=True)
class VirtualDmpError:
    """The virtual DMP's error dynamics (17): e_r'' + (d / tau) e_r' + (k / tau^2) e_r = -(k / tau^2) e."""

    k: float
    d: float
    tau: float

    @staticmethod
    def of_controller(params: Mapping[str, object]) -> VirtualDmpError:
        """From a Controller's (or a CoupledDmp's) parameters k, d and tau_dmp."""
        return VirtualDmpError(float(params["k"]), float(params["d"]), float(params["tau_dmp"]))

    @property
    def omega_n2(self) -> float:
        """omega_n2 = sqrt(k) / tau (rad/s)."""
        return math.sqrt(self.k) / self.tau

    @property
    def zeta(self) -> float:
        """The damping ratio d / (2 sqrt(k)) of (17)."""
        return self.d / (2.0 * math.sqrt(self.k))

    def coupled_response(self, s: complex) -> complex:
        """H(s) = e_t / e = 1 + e_r / e = s (s + d/tau) / (s^2 + (d/tau) s + k/tau^2) with the coupling:
        H(0) = 0 (a constant error is rejected), |H(j omega)| < 1 only for omega < omega_n2 / sqrt(2)."""
        b, wn2 = self.d / self.tau, self.k / self.tau**2
        return s * (s + b) / (s * s + b * s + wn2)


def tracking_error(
    t: np.ndarray, F: np.ndarray, impedance: TargetImpedance, dmp: VirtualDmpError, coupling: bool
) -> np.ndarray:
    """|e_t| of (10) and (17) driven by the samples ``F`` (steps, 3) at the uniform times ``t``.

    Per axis the state is (e, e', e_r, e_r'), discretised exactly for F held over each step (ZOH).
    """
    F = np.asarray(F, dtype=float)
    if F.ndim != 2 or t.size < 2 or F.shape[0] != t.size:
        raise ValueError(f"F must be one row per time sample: F shape {F.shape}, {t.size} times")
    h = float(t[1] - t[0])
    et = np.zeros_like(F, dtype=float)
    w2 = dmp.k / dmp.tau**2
    for axis in range(F.shape[1]):
        m, c, s = float(impedance.Lambda_d[axis]), float(impedance.D_d[axis]), float(impedance.K_d[axis])
        a = np.array(
            [[0.0, 1.0, 0.0, 0.0], [-s / m, -c / m, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], [-w2, 0.0, -w2, -dmp.d / dmp.tau]]
        )
        b = np.array([[0.0], [1.0 / m], [0.0], [0.0]])
        out = np.array([[1.0, 0.0, 1.0 if coupling else 0.0, 0.0]])
        ad, bd, cd, dd, _ = cont2discrete((a, b, out, np.zeros((1, 1))), h, method="zoh")
        num, den = ss2tf(ad, bd, cd, dd)
        et[:, axis] = lfilter(num[0], den, F[:, axis])
    return np.linalg.norm(et, axis=1)


def needed_gain(
    metric: Callable[[np.ndarray], float],
    target: float,
    error_at_gain: Callable[[float], np.ndarray],
    k_lo: float,
    k_hi: float,
) -> float:
    """The K_d in [k_lo, k_hi] with metric(error_at_gain(K_d)) = target (Brent on log K_d); NaN if none."""

    def gap(log_k: float) -> float:
        return math.log(metric(error_at_gain(math.exp(log_k))) / target)

    lo, hi = math.log(k_lo), math.log(k_hi)
    if gap(lo) * gap(hi) > 0.0:
        return float("nan")
    return math.exp(brentq(gap, lo, hi, xtol=1e-6))
