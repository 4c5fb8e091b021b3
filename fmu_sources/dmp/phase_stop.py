"""Phase stopping by a sigmoid time scaling (paper eq. 8, third line).

    tau_a = tau (1 + exp(a_sig (|e| - c_sig)))

For |e| well below c_sig, tau_a ~ tau; above it tau_a grows so fast that the DMPs stop. The
exponent and its cap ``MAX_EXPONENT`` have one home, ``fmu_sources.compiled.phase_stop``, which the
compiled kernels and the figures use too.
"""

from __future__ import annotations

import math

from fmu_sources.compiled.phase_stop import MAX_EXPONENT, stop_exponent
from fmu_sources.interface import checks

__all__ = ["MAX_EXPONENT", "adaptive_tau", "check_phase_stop"]


def adaptive_tau(tau: float, error_norm: float, a_sig: float, c_sig: float) -> float:
    """tau_a = tau (1 + exp(a_sig (|e| - c_sig))) of eq. (8), finite for any |e|.

    A non-finite ``error_norm`` is not a phase stop but a broken measurement: ValueError.
    """
    if not math.isfinite(error_norm):
        raise ValueError(f"tracking error norm |e| must be finite, got {error_norm!r}")
    return tau * (1.0 + math.exp(stop_exponent(float(error_norm), float(a_sig), float(c_sig))))


def check_phase_stop(a_sig: float, c_sig: float) -> tuple[float, float]:
    """Validate the sigmoid parameters: a_sig >= 0 (slope), c_sig > 0 (centre, m)."""
    return checks.non_negative("a_sig", a_sig), checks.positive("c_sig", c_sig)
