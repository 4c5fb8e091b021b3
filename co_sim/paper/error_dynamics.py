"""The linear error dynamics of the Sec. IV system (paper eqs. 10 and 17), for predictions.

Per axis, with the robot under the target impedance (10) and the virtual DMP at tau_a = tau
(|e| well below c_sig, so the phase stop is inactive):

    Lambda_d e'' + D_d e' + K_d e = F(t)                  (10), e = p - y
    e_r'' + (d / tau) e_r' + (k / tau^2) e_r = -(k / tau^2) e   (17), e_r = y - y_d

The tracking error is e_t = p - y_d = e + e_r with the coupling (proposed), and e_t = e without
it (conventional: y = y_d). F is held over each sample, as the co-simulation holds it.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy.optimize import brentq
from scipy.signal import cont2discrete, lfilter, ss2tf


def tracking_error(
    t: np.ndarray,
    F: np.ndarray,
    K_d,
    D_d,
    Lambda_d,
    k: float,
    d: float,
    tau: float,
    coupling: bool,
) -> np.ndarray:
    """|e_t| of (10) and (17) driven by the samples ``F`` (steps, 3) at the uniform times ``t``.

    Per axis the state is (e, e', e_r, e_r'), discretised exactly for F held over each step (ZOH).
    """
    F = np.asarray(F, dtype=float)
    if F.ndim != 2 or t.size < 2 or F.shape[0] != t.size:
        raise ValueError(f"F must be one row per time sample: F shape {F.shape}, {t.size} times")
    h = float(t[1] - t[0])
    et = np.zeros_like(F, dtype=float)
    w2 = k / tau**2
    for axis in range(F.shape[1]):
        m, c, s = float(Lambda_d[axis]), float(D_d[axis]), float(K_d[axis])
        a = np.array(
            [[0.0, 1.0, 0.0, 0.0], [-s / m, -c / m, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], [-w2, 0.0, -w2, -d / tau]]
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
