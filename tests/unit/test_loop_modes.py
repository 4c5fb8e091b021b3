"""The closed loop's modes (co_sim.paper.loop_modes), why the Panda rang (co_sim.paper.ringing), its friction."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from co_sim.paper.loop_modes import coupled_axis_modes, impedance_axis_modes, measured_ringing, predicted_modes
from co_sim.paper.ringing import ringing_finding, ringing_study
from co_sim.simulation.scenarios import load_scenario
from plant.arm import ArmModel
from plant.friction import PANDA_PHI1, PANDA_PHI2, panda_friction

#: paper-bounded without its disturbance, under the Jacobian-transpose PD: the point mass at the goal
POINT_MASS_JT = {
    "Controller.law": "jacobian_transpose",
    "Disturbance.sine_F0": [0.0, 0.0, 0.0],
    "Disturbance.sine_A": [0.0, 0.0, 0.0],
}


def test_linearised_loop_has_the_one_axis_model_poles_on_the_point_mass():
    """cartesian3 is a 1 kg point mass: the JT-PD loop with the coupled DMP is exactly the
    one-axis model (Lambda s^2 + D s + K_p)(tau^2 s^2 + d tau s) + k (K_p + D s) = 0 per axis."""
    system = load_scenario("paper-bounded").scheme_system("proposed", POINT_MASS_JT)
    predicted = predicted_modes(system)
    model = coupled_axis_modes(1.0, 100.0, 20.0, 4.0, 1600.0, 80.0)
    assert model, "the one-axis model has an oscillatory pair"
    for mode in model:  # each continuous pole appears (three axes), to the 1 ms sampling's accuracy
        closest = min(predicted, key=lambda m: abs(m.frequency_hz - mode.frequency_hz) + abs(m.zeta - mode.zeta))
        assert closest.frequency_hz == pytest.approx(mode.frequency_hz, rel=0.01)
        assert closest.zeta == pytest.approx(mode.zeta, abs=0.01)


def test_conventional_scheme_keeps_the_robots_own_poles():
    """With k_c = 0 the reference does not see p: the loop's poles are Lambda s^2 + D s + K_p = 0
    (here D = 10 so that they are oscillatory: zeta = 10 / (2 sqrt(100)) = 0.5)."""
    overrides = {**POINT_MASS_JT, "Controller.coupling": False, "Controller.D_p": [10.0, 10.0, 10.0]}
    system = load_scenario("paper-bounded").scheme_system("conventional", overrides)
    predicted = predicted_modes(system)[0]
    (robot,) = impedance_axis_modes(1.0, 100.0, 10.0)
    assert robot.zeta == pytest.approx(0.5)
    assert predicted.zeta == pytest.approx(robot.zeta, abs=0.01)
    assert predicted.frequency_hz == pytest.approx(robot.frequency_hz, rel=0.01)


def test_fitted_ringing_recovers_a_known_damped_sinusoid():
    class Run:
        time = np.arange(0.0, 10.0, 2e-3)

        def __getitem__(self, name):
            t = self.time[:, None]
            if name == "Controller.y_d":
                return np.zeros((t.size, 3))
            zeta, omega_n = 0.12, 2 * math.pi * 0.7
            sigma, omega_d = zeta * omega_n, omega_n * math.sqrt(1 - zeta**2)
            ring = 0.02 * np.exp(-sigma * t) * np.cos(omega_d * t + 0.3)
            return np.hstack([0.001 * t, ring, np.zeros_like(t)])

    mode = measured_ringing(Run(), start=0.0, duration=8.0, frequency_guess_hz=0.6)
    assert mode.zeta == pytest.approx(0.12, abs=1e-6)
    assert mode.frequency_hz == pytest.approx(0.7, rel=1e-6)
    with pytest.raises(ValueError, match="fewer than 20 samples"):
        measured_ringing(Run(), start=20.0, duration=1.0, frequency_guess_hz=0.6)


@pytest.fixture(scope="module")
def study():
    return ringing_study()


def test_the_panda_rang_from_the_coupling_loop_on_an_unshaped_inertia(study):
    bare, conventional = study["proposed, no friction"], study["conventional, no friction"]
    assert bare["zeta"] < 0.15 < 0.3 < conventional["zeta"]
    # the prediction is what the simulated push shows
    fitted = study["proposed, no friction, fitted to the push"]
    assert fitted["zeta"] == pytest.approx(bare["zeta"], abs=0.05)
    assert fitted["frequency_hz"] == pytest.approx(bare["frequency_hz"], rel=0.1)
    # and the one-axis model on the heaviest translational inertia explains it
    axis = study["one axis, coupled"]
    assert 8.0 < axis["inertia_kg"] < 20.0
    assert axis["zeta"] == pytest.approx(bare["zeta"], abs=0.05)
    assert study["one axis, robot alone"]["zeta"] > 0.3
    # not the loop rate; inertia shaping and the real arm's friction each damp it
    assert study["proposed, no friction, 1 ms"]["zeta"] == pytest.approx(bare["zeta"], abs=0.01)
    assert study["proposed, no friction, inverse dynamics"]["zeta"] > 0.7
    assert study["proposed, identified friction"]["zeta"] > 0.3
    text = ringing_finding(study)
    assert f"ζ = {bare['zeta']:.2f} at {bare['frequency_hz']:.2f} Hz" in text
    assert f"{axis['inertia_kg']:.1f} kg" in text


def test_the_shipped_panda_scenarios_carry_the_identified_friction():
    arm = load_scenario("experiment-contact").system.component("Arm").parameters
    expected = panda_friction()
    np.testing.assert_allclose(arm["coulomb_friction"], expected["coulomb_friction"], rtol=1e-6)
    np.testing.assert_allclose(arm["coulomb_velocity"], expected["coulomb_velocity"], rtol=1e-5)


def test_friction_mapping_is_gaz_et_al_model_without_its_offset():
    """phi1 / (1 + exp(-phi2 qd)) - phi1 / 2 = f_c tanh(qd / v_s), and the plant exerts it against qd."""
    f = panda_friction()
    qd = np.linspace(-1.0, 1.0, 41)
    for i in range(7):
        gaz = PANDA_PHI1[i] / (1.0 + np.exp(-PANDA_PHI2[i] * qd)) - PANDA_PHI1[i] / 2.0
        ours = f["coulomb_friction"][i] * np.tanh(qd / f["coulomb_velocity"][i])
        np.testing.assert_allclose(ours, gaz, atol=1e-12)
    arm = ArmModel("panda", {"coulomb_friction": f["coulomb_friction"], "coulomb_velocity": f["coulomb_velocity"]})
    free = ArmModel("panda")
    q, qd = free.q0, np.full(7, 0.1)
    x, u = np.concatenate([q, qd]), np.zeros(7 + 3)
    with_friction, without = np.zeros(14), np.zeros(14)
    arm.der(x, u, 0.0, with_friction)
    free.der(x, u, 0.0, without)
    # the friction torque, mapped back through M, opposes the motion: qd . M (qdd_f - qdd_0) < 0
    model = free.robot.model
    mass = pin.crba(model, model.createData(), q)
    mass = np.triu(mass) + np.triu(mass, 1).T
    tau_f = mass @ (with_friction[7:] - without[7:])
    np.testing.assert_allclose(tau_f, -f["coulomb_friction"] * np.tanh(qd / f["coulomb_velocity"]), atol=1e-9)


def test_cli_modes_prints_the_least_damped_mode(study, capsys):
    from co_sim.cli import main

    args = [
        "modes",
        "experiment-contact",
        "--scheme",
        "proposed",
        "--set",
        "Arm.coulomb_friction=[0, 0, 0, 0, 0, 0, 0]",
    ]
    assert main(args) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "at t = 20 s (h = 0.002 s)" in lines[0]
    bare = study["proposed, no friction"]
    assert lines[1].split()[:4] == ["zeta", f"{bare['zeta']:.3f}", f"{bare['frequency_hz']:.3f}", "Hz"]
    assert main(["modes", "experiment-contact", "--at", "-1"]) == 2
    assert "the time to linearise at must be a finite number >= 0 s, got -1.0" in capsys.readouterr().err
