"""The phase stop of paper eq. (8), third line, in its one home: the DMP kernels, the readable
reference (``fmu_sources.dmp.phase_stop.adaptive_tau``) and the figures
(``co_sim.simulation.figures.stop_term``) all use these two functions.

    tau_a = tau (1 + exp(min(a_sig (l - c_sig), MAX_EXPONENT))),  l = max(|e|, w_o |e_o|)

``l`` is the length the phase stops on: the position error |e| = |p - y|, or for the pose DMP the
larger of |e| and the orientation error |e_o| turned into a length by w_o
(``orientation_error_scale``, ``fmu_sources.cores.orientation_reference``; w_o |e_o| = 0 otherwise).

The exponent is capped at ``MAX_EXPONENT`` so that tau_a stays finite for any error (for a_sig = 500
and |e| = 10 m the plain formula overflows to inf): at the cap tau_a = tau * 1.4e217 and the phase
moves by less than 1e-200 per second, i.e. it is frozen. The C of the standalone FMUs has the same
constant (``fmu_sources/native/coupled_dmp.h`` DMP_MAX_EXPONENT, checked by tests/unit/test_native_dmp.py).
"""

from __future__ import annotations

from fmu_sources.compiled.jit import jit

#: exp(500) = 1.4e217: far beyond any physical stop, far below float overflow.
MAX_EXPONENT = 500.0


@jit
def stop_length(error_norm, orientation_length):
    """l = max(|e|, w_o |e_o|) of eq. (8) (``orientation_length`` = w_o |e_o|, 0 for a position DMP);
    Python's max(error_norm, orientation_length), NaN in ``error_norm`` kept."""
    return orientation_length if orientation_length > error_norm else error_norm


@jit
def stop_exponent(length, a_sig, c_sig):
    """min(a_sig (l - c_sig), MAX_EXPONENT): the exponent of eq. (8), so tau_a = tau (1 + exp(it));
    Python's min, NaN kept."""
    exponent = a_sig * (length - c_sig)
    return MAX_EXPONENT if MAX_EXPONENT < exponent else exponent
