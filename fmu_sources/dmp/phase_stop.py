"""Phase stopping by a sigmoid time scaling (paper eq. 8, third line).

    tau_a = tau (1 + exp(a_sig (|e| - c_sig)))

For |e| well below c_sig, tau_a ~ tau; above it tau_a grows so fast that the DMPs stop.
The exponent is capped at ``MAX_EXPONENT`` so tau_a stays finite for any error (for
a_sig = 500 and |e| = 10 m the plain formula overflows to inf): at the cap tau_a is
tau * 1.4e217 and the phase moves by less than 1e-200 per second, i.e. it is frozen.
"""

from __future__ import annotations

import math

from fmu_sources import checks

#: exp(500) = 1.4e217: far beyond any physical stop, far below float overflow.
MAX_EXPONENT = 500.0


def adaptive_tau(tau: float, error_norm: float, a_sig: float, c_sig: float) -> float:
    """tau_a = tau (1 + exp(a_sig (|e| - c_sig))) of eq. (8), finite for any |e|.

    A non-finite ``error_norm`` is not a phase stop but a broken measurement: ValueError.
    """
    if not math.isfinite(error_norm):
        raise ValueError(f"tracking error norm |e| must be finite, got {error_norm!r}")
    return tau * (1.0 + math.exp(min(a_sig * (error_norm - c_sig), MAX_EXPONENT)))


def check_phase_stop(a_sig: float, c_sig: float) -> tuple[float, float]:
    """Validate the sigmoid parameters: a_sig >= 0 (slope), c_sig > 0 (centre, m)."""
    return checks.non_negative("a_sig", a_sig), checks.positive("c_sig", c_sig)
