"""Eq. (8)'s phase stop in its one home (fmu_sources.compiled.phase_stop), and the figures' use of it.

tau_a = tau (1 + exp(min(a_sig (max(|e|, w_o |e_o|) - c_sig), 500)))
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from co_sim.simulation.figures import stop_term
from fmu_sources.compiled.phase_stop import MAX_EXPONENT, stop_exponent, stop_length
from fmu_sources.cores.coupled_dmp import ReferenceGenerator
from fmu_sources.dmp.phase_stop import adaptive_tau

A_SIG, C_SIG = 500.0, 0.05


@pytest.mark.parametrize("length", [0.0, 0.01, 0.05, 0.0501, 0.5, 1.0, 1e3])
def test_the_exponent_is_eq_8_with_its_cap(length):
    assert MAX_EXPONENT == 500.0
    assert stop_exponent(length, A_SIG, C_SIG) == min(A_SIG * (length - C_SIG), 500.0)
    assert adaptive_tau(2.0, length, A_SIG, C_SIG) == 2.0 * (1.0 + math.exp(min(A_SIG * (length - C_SIG), 500.0)))


def test_the_length_is_the_larger_error():
    assert stop_length(0.02, 0.0) == 0.02
    assert stop_length(0.02, 0.07) == 0.07
    assert math.isnan(stop_length(math.nan, 0.07))  # a broken measurement is not hidden by max


def _run(e: float, e_o: float, samples: int = 4) -> dict:
    return {
        "Controller.e": np.tile([e, 0.0, 0.0], (samples, 1)),
        "Controller.e_o": np.tile([0.0, e_o, 0.0], (samples, 1)),
    }


def test_the_phase_figure_stops_on_the_orientation_error_of_a_pose_dmp():
    """Under orientation = dmp the figure's tau_a / tau - 1 is of max(|e|, w_o |e_o|), as the controller's;
    under hold, of |e| alone."""
    pose = {"a_sig": A_SIG, "c_sig": C_SIG, "orientation": "dmp", "orientation_error_scale": 0.1}
    held = {**pose, "orientation": "hold"}
    run = _run(0.01, 0.6)  # w_o |e_o| = 0.06 m > |e| = 0.01 m
    assert np.allclose(stop_term(run, pose), math.exp(A_SIG * (0.06 - C_SIG)), rtol=1e-12)
    assert np.allclose(stop_term(run, held), math.exp(A_SIG * (0.01 - C_SIG)), rtol=1e-12)
    assert np.allclose(stop_term(_run(0.08, 0.1), pose), math.exp(A_SIG * (0.08 - C_SIG)), rtol=1e-12)


def test_phase_stop_false_holds_tau_a_at_tau():
    """The phase_stop parameter (FMUs CoupledDmp and CoupledDmpController): false gives tau_a = tau for
    any error (the ablation), true tau_a of eq. (8); a non-Boolean is refused by name."""
    p = np.array([0.1, -0.1, 0.0])
    far = p + np.array([0.3, 0.0, 0.0])  # |e| about 0.3 m >> c_sig
    tau_a, error = {}, {}
    for stop in (True, False):
        ref = ReferenceGenerator({"phase_stop": stop, "a_sig": A_SIG, "c_sig": C_SIG, "tau_dmp": 2.0})
        ref.advance(p, 1e-3)  # latches the start at p
        ref.evaluate(far)
        tau_a[stop], error[stop] = ref.dmp.tau_a, float(np.linalg.norm(far - ref.dmp.y))
    assert tau_a[False] == 2.0
    assert tau_a[True] == pytest.approx(2.0 * (1.0 + math.exp(min(A_SIG * (error[True] - C_SIG), 500.0))), rel=1e-12)
    with pytest.raises(ValueError, match="phase_stop"):
        ReferenceGenerator({"phase_stop": "yes"})
