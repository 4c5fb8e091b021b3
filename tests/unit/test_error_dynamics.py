"""Eqs. (10) and (17) in their one home (co_sim.paper.error_dynamics), against the equations written out."""

from __future__ import annotations

import math

import numpy as np
import pytest

from co_sim.paper.error_dynamics import TargetImpedance, VirtualDmpError, tracking_error

CONTROLLER = {
    "K_d": [100.0, 150.0, 200.0],
    "D_d": 20.0,
    "Lambda_d": [1.0, 2.0, 0.5],
    "k": 1600.0,
    "d": 80.0,
    "tau_dmp": 4.0,
}


def test_the_typed_configuration_reads_a_controller():
    impedance, dmp = TargetImpedance.of_controller(CONTROLLER), VirtualDmpError.of_controller(CONTROLLER)
    assert impedance.D_d.tolist() == [20.0] * 3 and impedance.K_d.tolist() == [100.0, 150.0, 200.0]
    assert (dmp.k, dmp.d, dmp.tau) == (1600.0, 80.0, 4.0)
    assert impedance.omega_n1 == math.sqrt(100.0 / 1.0) and dmp.omega_n2 == math.sqrt(1600.0) / 4.0
    assert dmp.zeta == 80.0 / (2.0 * 40.0)
    stiff = impedance.stiffened(400.0)
    assert stiff.K_d.tolist() == [400.0, 600.0, 800.0] and np.allclose(stiff.D_d, 40.0)
    with pytest.raises(KeyError):
        VirtualDmpError.of_controller({"k": 1.0, "d": 1.0})


@pytest.mark.parametrize("omega", [0.0, 0.5, 3.0, 10.0, 40.0])
def test_the_responses_are_eqs_10_and_17(omega):
    """G1 = 1 / (Lambda s^2 + D s + K) of (10); with the coupling e_t = e + e_r, e_r = -w^2 / (s^2 + b s + w^2) e of
    (17), w^2 = k / tau^2, b = d / tau."""
    impedance, dmp = TargetImpedance.of_controller(CONTROLLER), VirtualDmpError.of_controller(CONTROLLER)
    s = 1j * omega
    assert np.allclose(
        impedance.response(s), 1.0 / (np.array([1.0, 2.0, 0.5]) * s**2 + 20.0 * s + [100.0, 150.0, 200.0])
    )
    w2, b = 1600.0 / 16.0, 80.0 / 4.0
    assert dmp.coupled_response(s) == pytest.approx(1.0 - w2 / (s**2 + b * s + w2), rel=1e-12, abs=1e-15)


def test_the_time_response_settles_to_the_static_gains():
    """A constant F: e -> F / K_d per axis; the coupling rejects it (e_t -> 0, H(0) = 0)."""
    impedance, dmp = TargetImpedance.of_controller(CONTROLLER), VirtualDmpError.of_controller(CONTROLLER)
    t = np.arange(0.0, 20.0, 1e-3)
    F = np.tile([1.0, 0.0, 0.0], (t.size, 1))
    static = tracking_error(t, F, impedance, dmp, coupling=False)[-1]
    assert static == pytest.approx(1.0 / 100.0, rel=1e-4)  # the transfer function form rounds
    assert tracking_error(t, F, impedance, dmp, coupling=True)[-1] < 1e-6
