"""The reference generator core, the impedance laws (eq. 10, Sec. V) and the controller core.

The plants here are simulated inside the tests (RK4 over pin.aba of the true model, torque held
over each 1 ms step), independent of plant/arm.py.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from fmu_sources import dmp
from fmu_sources.cores.controller import ControllerCore
from fmu_sources.cores.coupled_dmp import SYNTHETIC_SAMPLES, ReferenceGenerator
from fmu_sources.cores.impedance import InverseDynamicsImpedance, JacobianTransposePd, operational_inertia
from plant.robots import load_robot
from tests.conftest import GOAL, P0, TAU

H = 1e-3
WORLD = pin.LOCAL_WORLD_ALIGNED


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


@pytest.fixture(scope="module")
def cartesian3():
    return load_robot("cartesian3")


def rk4_step(model, data, q, qd, tau, h=H):
    """One RK4 step of qdd = ABA(q, qd, tau) with tau held (the sampled-data plant)."""

    def f(q, qd):
        return qd, pin.aba(model, data, q, qd, tau)

    k1 = f(q, qd)
    k2 = f(q + 0.5 * h * k1[0], qd + 0.5 * h * k1[1])
    k3 = f(q + 0.5 * h * k2[0], qd + 0.5 * h * k2[1])
    k4 = f(q + h * k3[0], qd + h * k3[1])
    q = q + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
    qd = qd + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    return q, qd


def run_core(core, robot, duration, q0=None, h=H):
    """Closed loop ControllerCore + true arm; returns the time series of the outputs and states."""
    model, data, n = robot.model, robot.model.createData(), robot.nq
    q = robot.q_home.copy() if q0 is None else np.array(q0, dtype=float)
    qd = np.zeros(n)
    y = np.zeros(n + 24)
    outs, states = [], []
    for k in range(int(round(duration / h))):
        u = np.concatenate([q, qd])
        core.outputs(k * h, u, y)
        outs.append(y.copy())
        states.append(u)
        core.step(k * h, h, u)
        q, qd = rk4_step(model, data, q, qd, y[:n].copy(), h)
    return np.array(outs), np.array(states)


def orientation_error(robot, q, R0):
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return np.linalg.norm(pin.log3(R0 @ data.oMf[robot.end_effector_id].rotation.T))


# ---- reference generator ------------------------------------------------------------------------
def ref_outputs(ref, p):
    y = np.zeros(17)
    ref.outputs(0.0, np.asarray(p, dtype=float), y)
    return y


@pytest.mark.parametrize("coupling", [True, False])
def test_reference_generator_is_coupled_dmp_stepped_directly(coupling):
    ref = ReferenceGenerator({"coupling": coupling})
    ref_outputs(ref, P0)
    ref.step(0.0, H, P0)  # latches the start at P0
    direct = dmp.CoupledDmp(ref.dmp.model, a_sig=300.0, c_sig=0.13, coupling=coupling)
    direct.step(P0, H)
    rng = np.random.default_rng(1)
    for i in range(1, 6000):
        base = direct.y if coupling else direct.y_d
        p = base + 0.01 * rng.standard_normal(3) + np.array([0.0, 0.0, -0.2]) * (2000 <= i < 2400)
        y = ref_outputs(ref, p)
        direct.evaluate(p)
        expected = np.concatenate(
            [direct.y, direct.y_dot, direct.y_ddot, direct.y_d, direct.e, [direct.phase, direct.tau_a]]
        )
        assert np.array_equal(y, expected), i
        ref.step(i * H, H, p)
        direct.step(p, H)
    assert np.array_equal(ref.dmp.state, direct.state)
    if coupling:
        assert np.abs(y[0:3] - y[9:12]).max() > 1e-4  # the coupling moved y away from y_d
    else:
        assert np.array_equal(y[0:3], y[9:12])  # conventional: reference = y_d


def test_synthetic_demo_is_the_documented_minimum_jerk_model():
    """Unit-span learning + span scaling == learn(minimum_jerk(start, g, tau)) to rounding."""
    for formulation in ("bio", "classic"):
        ref = ReferenceGenerator({"formulation": formulation})
        ref.step(0.0, H, P0)
        ours = ref.dmp.model
        clock = "exponential" if formulation == "bio" else "linear"
        assert ours.canonical_clock == clock
        direct = dmp.learn(
            dmp.minimum_jerk(P0, GOAL, TAU, samples=SYNTHETIC_SAMPLES),
            n_kernels=30,
            formulation=formulation,
            canonical_clock=clock,
        )
        assert np.array_equal(ours.start, P0) and np.array_equal(ours.goal, GOAL)
        np.testing.assert_allclose(ours.weights, direct.weights, rtol=1e-12, atol=1e-12 * np.abs(direct.weights).max())
        a, b = dmp.rollout(ours, 8.0), dmp.rollout(direct, 8.0)
        np.testing.assert_allclose(a.y_d, b.y_d, atol=1e-12)
        truth = dmp.minimum_jerk(P0, GOAL, TAU, samples=4001)
        assert np.abs(a.y_d[:4001] - truth.y).max() < 2e-4  # it is the min-jerk motion (~0.1 mm fit)


def test_csv_demo_is_learned_once_then_scaled(tmp_path):
    demo = dmp.minimum_jerk([0.1, 0.0, 0.0], [0.3, -0.1, 0.2], duration=2.0, samples=801)
    path = tmp_path / "demo.csv"
    dmp.to_csv(demo, path)
    ref = ReferenceGenerator({"demo_file": str(path), "tau_dmp": 4.0})
    ref.step(0.0, H, P0)
    expected = dmp.learn(dmp.from_csv(path), n_kernels=30).with_tau(4.0).with_goal(GOAL).with_start(P0)
    ours = ref.dmp.model
    assert np.array_equal(ours.weights, expected.weights) and ours.tau == expected.tau == 4.0
    assert np.array_equal(ours.start, P0) and np.array_equal(ours.goal, GOAL)


def test_start_is_latched_at_the_first_step():
    ref = ReferenceGenerator({})
    p1, p2, p3 = np.array([0.1, 0.0, 0.0]), np.array([0.0, -0.2, -0.2]), np.array([0.05, -0.2, -0.2])
    for p in (p1, p2):  # before the first step: as if starting at the current p
        y = ref_outputs(ref, p)
        assert np.array_equal(y[0:3], p) and np.array_equal(y[9:12], p)
        assert np.array_equal(y[12:15], np.zeros(3)) and y[15] == 1.0 and y[16] == pytest.approx(TAU)
        assert not ref.latched
    ref.step(0.0, H, p2)
    assert ref.latched and np.array_equal(ref.dmp.model.start, p2)
    y = ref_outputs(ref, p3)
    assert np.array_equal(ref.dmp.model.start, p2)
    np.testing.assert_allclose(y[12:15], p3 - ref.dmp.y)


def test_reference_state_round_trip_is_bit_exact():
    ref = ReferenceGenerator({})
    p = P0.copy()
    for i in range(500):
        ref_outputs(ref, p)
        ref.step(i * H, H, p)
        p = ref.dmp.y + np.array([0.001, 0.0, -0.002])
    saved = ref.get_state()
    assert len(saved) == 26 and all(isinstance(x, float) for x in saved)

    def continue_run(r):
        rows = []
        q = p.copy()
        for i in range(300):
            rows.append(ref_outputs(r, q))
            r.step(i * H, H, q)
            q = r.dmp.y + np.array([0.001, 0.0, -0.002])
        return np.array(rows)

    first = continue_run(ref)
    ref.set_state(saved)
    assert np.array_equal(continue_run(ref), first)
    fresh = ReferenceGenerator({})  # never latched, different provisional start
    fresh.set_state(saved)
    assert np.array_equal(continue_run(fresh), first)


# ---- inverse-dynamics impedance (eq. 10) -----------------------------------------------------------
def test_inverse_dynamics_on_cartesian3_is_eq_10_with_unit_mass(cartesian3):
    """M = Lambda_p = I: tau = y_dd - D_d (v - y_dot) - K_d (p - y) + (0, 0, 9.81) exactly."""
    core = ControllerCore("cartesian3", {})
    assert core.law_name == "inverse_dynamics"
    rng = np.random.default_rng(2)
    y = np.zeros(3 + 24)
    q, qd = cartesian3.q_home.copy(), np.zeros(3)
    largest = 0.0
    for i in range(1500):
        u = np.concatenate([q, qd])
        core.outputs(i * H, u, y)
        ref = core.dmp
        p, v = y[3:6], y[6:9]
        np.testing.assert_array_equal(p, q)  # prismatic x, y, z: p = q, v = qd
        np.testing.assert_array_equal(v, qd)
        expected = ref.y_ddot - 20.0 * (v - ref.y_dot) - 100.0 * (p - ref.y) + np.array([0.0, 0.0, 9.81])
        np.testing.assert_allclose(y[:3], expected, rtol=0, atol=1e-12)
        largest = max(largest, np.abs(ref.y_ddot).max())
        core.step(i * H, H, u)
        q, qd = q + 0.01 * rng.standard_normal(3) * 0.1, qd + 0.05 * rng.standard_normal(3)
    assert largest > 0.1  # the check saw an accelerating reference


def _panda_states(panda, law, duration=1.5):
    """Closed-loop states of the panda under ``law`` tracking the coupled DMP towards the default goal."""
    core = ControllerCore("panda", {"law": law, "tau_dmp": 2.0})
    outs, states = run_core(core, panda, duration)
    return core, outs, states


def test_inverse_dynamics_gives_the_commanded_operational_acceleration_on_panda(panda):
    """J_p qdd + Jdot_p qd = a along a closed-loop run (nominal = true model, no F_ext)."""
    model, data = panda.model, panda.model.createData()
    law = InverseDynamicsImpedance(panda, K_d=200.0, D_d=40.0, Lambda_d=(1.0, 2.0, 3.0))
    _, outs, states = _panda_states(panda, "inverse_dynamics")
    rng = np.random.default_rng(3)
    for k in range(0, len(states), 150):
        q, qd = states[k, :7], states[k, 7:] + 0.2 * rng.standard_normal(7)
        y, y_dot, y_ddot = outs[k, 13:16] + 0.01, rng.standard_normal(3) * 0.1, rng.standard_normal(3)
        law.update(q, qd)
        tau = law.torque(y, y_dot, y_ddot).copy()
        qdd = pin.aba(model, data, q, qd, tau)
        pin.forwardKinematics(model, data, q, qd, qdd)
        p_dd = pin.getFrameClassicalAcceleration(model, data, panda.end_effector_id, WORLD).linear
        np.testing.assert_allclose(p_dd, law.a, rtol=0, atol=1e-9 * max(1.0, np.abs(law.a).max()))
        p, v = law.kin.p, law.kin.v
        expected_a = y_ddot - np.array([1.0, 2.0, 3.0]) ** -1 * (40.0 * (v - y_dot) + 200.0 * (p - y))
        np.testing.assert_allclose(law.a, expected_a, rtol=1e-13, atol=1e-12)


def test_inverse_dynamics_realises_eq_10_with_contact_force_when_lambda_d_is_lambda_p(panda):
    """Lambda_d (p_dd - y_dd) + D_d (v - y_dot) + K_d (p - y) = F_ext exactly when Lambda_d = Lambda_p(q)."""
    model, data = panda.model, panda.model.createData()
    _, outs, states = _panda_states(panda, "inverse_dynamics")
    rng = np.random.default_rng(4)
    for k in range(0, len(states), 300):
        q, qd = states[k, :7], states[k, 7:]
        lam = operational_inertia(panda, q)
        law = InverseDynamicsImpedance(panda, K_d=200.0, D_d=40.0, Lambda_d=lam)
        y, y_dot, y_ddot = outs[k, 13:16], rng.standard_normal(3) * 0.1, rng.standard_normal(3)
        f_ext = np.array([10.0, -5.0, 20.0])
        law.update(q, qd)
        tau = law.torque(y, y_dot, y_ddot).copy()
        pin.computeJointJacobians(model, data, q)
        J_p = pin.getFrameJacobian(model, data, panda.end_effector_id, WORLD)[:3]
        qdd = pin.aba(model, data, q, qd, tau + J_p.T @ f_ext)  # the contact force at the hand
        pin.forwardKinematics(model, data, q, qd, qdd)
        p_dd = pin.getFrameClassicalAcceleration(model, data, panda.end_effector_id, WORLD).linear
        lhs = lam @ (p_dd - y_ddot) + 40.0 * (law.kin.v - y_dot) + 200.0 * (law.kin.p - y)
        np.testing.assert_allclose(lhs, f_ext, rtol=0, atol=1e-8)
        # with the paper's diagonal Lambda_d = I instead, the contact force is reshaped by Lambda_p^-1
        diag = InverseDynamicsImpedance(panda, K_d=200.0, D_d=40.0, Lambda_d=1.0)
        diag.update(q, qd)
        qdd = pin.aba(model, data, q, qd, diag.torque(y, y_dot, y_ddot) + J_p.T @ f_ext)
        pin.forwardKinematics(model, data, q, qd, qdd)
        p_dd = pin.getFrameClassicalAcceleration(model, data, panda.end_effector_id, WORLD).linear
        np.testing.assert_allclose(p_dd - diag.a, np.linalg.solve(lam, f_ext), rtol=1e-8, atol=1e-9)


def test_inverse_dynamics_closed_loop_on_panda_tracks_and_holds_orientation(panda):
    core, outs, states = _panda_states(panda, "inverse_dynamics", duration=4.0)
    e = outs[:, 7 + 12 : 7 + 15]
    assert np.abs(e).max() < 1e-3  # nominal = true model: only sampling errors
    assert orientation_error(panda, states[-1, :7], core.law.R0) < 1e-4
    np.testing.assert_allclose(outs[-1, 7:10], outs[-1, 7 + 9 : 7 + 12], atol=2e-4)  # p ~ y_d near the goal


# ---- Jacobian-transpose PD (Sec. V) ----------------------------------------------------------------
@pytest.mark.parametrize("payload", [0.0, 0.5])
def test_jacobian_transpose_at_rest_on_the_reference_is_nominal_gravity(panda, payload):
    nominal = load_robot("panda", payload_mass=payload)
    law = JacobianTransposePd(nominal, K_p=200.0, D_p=40.0)
    q = panda.q_home + np.array([0.1, -0.2, 0.1, 0.3, -0.2, 0.1, 0.4])
    law.update(q, np.zeros(7))
    tau = law.torque(law.kin.p.copy(), np.zeros(3))  # R0 latched = R at the first call
    gravity = pin.computeGeneralizedGravity(nominal.model, nominal.model.createData(), q)
    np.testing.assert_allclose(tau, gravity, rtol=0, atol=1e-12)
    if payload:
        bare = pin.computeGeneralizedGravity(panda.model, panda.model.createData(), q)
        assert np.abs(gravity - bare).max() > 0.1  # the nominal payload is in the model


def test_jacobian_transpose_terms_match_their_equations(panda):
    law = JacobianTransposePd(panda, K_p=(200.0, 150.0, 100.0), D_p=40.0, K_o=50.0, D_o=5.0, D_null=0.0)
    q0 = panda.q_home
    law.update(q0, np.zeros(7))
    law.hold_orientation(law.kin.R)
    R0 = law.kin.R.copy()
    rng = np.random.default_rng(5)
    q, qd = q0 + 0.1 * rng.standard_normal(7), rng.standard_normal(7)
    y, y_dot = law.kin.p + 0.02, 0.1 * rng.standard_normal(3)
    law.update(q, qd)
    tau = law.torque(y, y_dot).copy()
    model, data = panda.model, panda.model.createData()
    J = pin.computeFrameJacobian(model, data, q, panda.end_effector_id, WORLD)
    pin.framesForwardKinematics(model, data, q)
    M = data.oMf[panda.end_effector_id]
    f = -np.array([200.0, 150.0, 100.0]) * (M.translation - y) - 40.0 * (J[:3] @ qd - y_dot)
    m = 50.0 * pin.log3(R0 @ M.rotation.T) - 5.0 * (J[3:] @ qd)
    expected = J[:3].T @ f + J[3:].T @ m + pin.computeGeneralizedGravity(model, data, q)
    np.testing.assert_allclose(tau, expected, rtol=1e-12, atol=1e-11)


def test_null_space_damping_exerts_no_operational_force(panda):
    """tau_null = (I - J^T J^T+)(-D_null qd): J^T+ tau_null = 0, and it is the projected damping."""
    law = JacobianTransposePd(panda, K_p=0.0, D_p=0.0, K_o=0.0, D_o=0.0, D_null=3.0)
    rng = np.random.default_rng(6)
    model, data = panda.model, panda.model.createData()
    for _ in range(5):
        q, qd = panda.q_home + 0.3 * rng.standard_normal(7), rng.standard_normal(7)
        law.update(q, qd)
        tau_null = law.torque(law.kin.p.copy(), np.zeros(3)) - pin.computeGeneralizedGravity(model, data, q)
        J = pin.computeFrameJacobian(model, data, q, panda.end_effector_id, WORLD)
        J_t_pinv = np.linalg.pinv(J.T)
        assert np.linalg.norm(tau_null) > 1e-3
        assert np.linalg.norm(J_t_pinv @ tau_null) < 1e-12 * np.linalg.norm(tau_null) * 1e3
        np.testing.assert_allclose(tau_null, (np.eye(7) - J.T @ J_t_pinv) @ (-3.0 * qd), atol=1e-12)


def _hold(panda, law, q0, target, duration, payload=0.0):
    """Closed loop of a law alone (reference fixed at ``target``, at rest) on the true panda."""
    true = load_robot("panda", payload_mass=payload)
    model, data = true.model, true.model.createData()
    q, qd = np.array(q0, dtype=float), np.zeros(7)
    zero = np.zeros(3)
    for _ in range(int(round(duration / H))):
        law.update(q, qd)
        q, qd = rk4_step(model, data, q, qd, law.torque(target, zero, zero).copy())
    law.update(q, qd)
    return q, qd


def test_jacobian_transpose_orientation_term_restores_a_rotated_wrist(panda):
    law = JacobianTransposePd(panda)  # Sec. V defaults K_p 200, D_p 40, K_o 50, D_o 5, D_null 1
    law.update(panda.q_home, np.zeros(7))
    law.hold_orientation(law.kin.R)
    R0, p0 = law.kin.R.copy(), law.kin.p.copy()
    q_start = panda.q_home + np.array([0.0, 0.0, 0.0, 0.0, 0.25, -0.2, 0.4])  # wrist turned away
    assert orientation_error(panda, q_start, R0) > 0.4
    q, qd = _hold(panda, law, q_start, p0, duration=3.0)
    assert orientation_error(panda, q, R0) < 1e-3
    assert np.linalg.norm(law.kin.p - p0) < 1e-3
    assert np.abs(qd).max() < 1e-2


def test_jacobian_transpose_closed_loop_holding_a_fixed_point_converges(panda):
    law = JacobianTransposePd(panda)
    law.update(panda.q_home, np.zeros(7))
    target = law.kin.p + np.array([0.05, -0.03, 0.04])
    q, qd = _hold(panda, law, panda.q_home, target, duration=4.0)
    assert np.linalg.norm(law.kin.p - target) < 1e-4
    assert np.abs(qd).max() < 5e-3
    # an unknown 0.5 kg payload: the conventional offset m g / K_p along -z (Sec. V)
    law = JacobianTransposePd(panda)
    q, _ = _hold(panda, law, panda.q_home, target, duration=4.0, payload=0.5)
    offset = law.kin.p - target
    assert offset[2] == pytest.approx(-0.5 * 9.81 / 200.0, rel=0.1)


@pytest.mark.parametrize("law_name", ["jacobian_transpose", "inverse_dynamics"])
def test_default_gains_are_stable_at_1ms_sampling(panda, law_name):
    """Spectral radius of the linearised sampled-data closed loop < 1 (but for the neutral self-motion)."""
    core = ControllerCore("panda", {"law": law_name})
    law = core.law
    model, data = panda.model, panda.model.createData()
    q0 = panda.q_home
    law.update(q0, np.zeros(7))
    law.hold_orientation(law.kin.R)
    target, zero = law.kin.p.copy(), np.zeros(3)

    def one_step(x):
        law.update(x[:7], x[7:])
        q, qd = rk4_step(model, data, x[:7], x[7:], law.torque(target, zero, zero).copy())
        return np.concatenate([q, qd])

    x0, eps = np.concatenate([q0, np.zeros(7)]), 1e-7
    A = np.column_stack([(one_step(x0 + eps * e) - one_step(x0 - eps * e)) / (2 * eps) for e in np.eye(14)])
    moduli = np.sort(np.abs(np.linalg.eigvals(A)))[::-1]
    assert moduli[0] == pytest.approx(1.0, abs=1e-6)  # null-space position: damped, no stiffness
    assert moduli[1] < 0.9995


# ---- the controller core -----------------------------------------------------------------------------
def test_declarations_order_units_and_defaults():
    names = [v.name for v in ControllerCore.declarations("panda")]
    assert names == [
        *["coupling", "phase_stop", "tau_dmp", "k", "d", "alpha_s", "a_sig", "c_sig", "demo_file", "n_kernels"],
        *["formulation", "canonical_clock", "regression", "integrator", "goal_input", "alpha_g"],
        *["law", "K_d", "D_d", "Lambda_d", "K_p", "D_p", "K_o", "D_o", "D_null"],
        *["nominal_payload_mass", "orientation", "orientation_error_scale"],
        *["q", "qd", "g", "g_o", "tau", "p", "v", "y", "y_d", "e", "s", "tau_a", "q_r", "e_o"],
    ]
    decl = {v.name: v for v in ControllerCore.declarations("panda")}
    assert decl["q"].size == 7 and decl["q"].element_units() == ["rad"] * 7
    assert decl["tau"].element_units() == ["N.m"] * 7 and decl["tau"].causality == "output"
    assert decl["law"].start == "jacobian_transpose" and decl["K_p"].start == 200.0 and decl["c_sig"].start == 0.05
    c3 = {v.name: v for v in ControllerCore.declarations("cartesian3")}
    assert c3["tau"].element_units() == ["N"] * 3 and c3["qd"].element_units() == ["m/s"] * 3
    assert c3["law"].start == "inverse_dynamics" and c3["K_d"].start == 100.0 and c3["tau"].size == 3
    ref_names = [v.name for v in ReferenceGenerator.declarations()]
    assert ref_names[-9:] == ["p", "g", "y", "y_dot", "y_ddot", "y_d", "e", "s", "tau_a"]
    units = {v.name: v.unit for v in ReferenceGenerator.declarations()}
    assert units["k"] == "1" and units["a_sig"] == "1/m" and units["c_sig"] == "m" and units["tau_dmp"] == "s"


@pytest.mark.parametrize("robot", ["cartesian3", "panda"])
def test_declared_start_values_build_a_core(robot):
    params = {
        v.name: (np.array(v.element_starts()) if v.size else v.start)
        for v in ControllerCore.declarations(robot)
        if v.causality == "parameter"
    }
    core = ControllerCore(robot, params)
    n = core.n
    y = np.zeros(n + 24)
    u = np.concatenate([load_robot(robot).q_home, np.zeros(n)])
    core.outputs(0.0, u, y)
    assert np.all(np.isfinite(y))
    np.testing.assert_allclose(y[n + 12 : n + 15], 0.0)  # the DMP starts at the measured p


def test_controller_state_round_trip(panda):
    core = ControllerCore("panda", {"tau_dmp": 2.0})
    run_core(core, panda, 0.3)
    saved = core.get_state()
    assert len(saved) == 35
    q0 = panda.q_home + 0.01
    first, _ = run_core(core, panda, 0.2, q0=q0)
    again = ControllerCore("panda", {"tau_dmp": 2.0})
    again.set_state(saved)
    second, _ = run_core(again, panda, 0.2, q0=q0)
    np.testing.assert_array_equal(first, second)


def test_panda_controller_reaches_the_goal(panda):
    """Whole loop, Sec. V defaults (JT-PD, coupled DMP, tau 10 s) on the true model: goal within 0.5 mm."""
    core = ControllerCore("panda", {})
    outs, states = run_core(core, panda, 13.0)
    p, g = outs[:, 7:10], np.array(core.reference.config.g)
    assert np.linalg.norm(p[-1] - g) < 5e-4
    assert np.linalg.norm(p - outs[:, 16:19], axis=1).max() < 2e-3  # p follows y_d all along
    assert orientation_error(panda, states[-1, :7], core.law.R0) < 1e-3
    assert np.abs(states[-1, 7:]).max() < 1e-2


BAD = [
    ("tau_dmp", 0.0),
    ("tau_dmp", -1.0),
    ("c_sig", 0.0),
    ("a_sig", -1.0),
    ("k", -5.0),
    ("alpha_s", 0.0),
    ("n_kernels", 1),
    ("g", [0.1, float("nan"), 0.0]),
    ("formulation", "dmp"),
    ("canonical_clock", "cubic"),
    ("coupling", "yes"),
    ("demo_file", "/nonexistent/demo.csv"),
]
BAD_CONTROLLER = [
    ("law", "pid"),
    ("K_d", [100.0, -1.0, 100.0]),
    ("D_d", -20.0),
    ("Lambda_d", 0.0),
    ("K_o", -1.0),
    ("D_o", -5.0),
    ("D_null", -1.0),
    ("nominal_payload_mass", -0.5),
    ("Kd", 100.0),
]


@pytest.mark.parametrize(("name", "value"), BAD)
def test_bad_reference_parameters_raise_naming_them(name, value):
    with pytest.raises(ValueError, match=name):
        ReferenceGenerator({name: value})
    with pytest.raises(ValueError, match=name):
        ControllerCore(load_robot("cartesian3"), {name: value})


@pytest.mark.parametrize(("name", "value"), BAD_CONTROLLER)
def test_bad_controller_parameters_raise_naming_them(name, value):
    with pytest.raises(ValueError, match=name) as info:
        ControllerCore("panda", {name: value})
    shown = str(value[1]) if isinstance(value, list) else str(value)
    assert shown in str(info.value)


def test_malformed_demo_file_raises_naming_it(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("t,x,y\n0,0,0\n1,1,1\n")
    with pytest.raises(ValueError, match="demo_file") as info:
        ReferenceGenerator({"demo_file": str(path)})
    assert "bad.csv" in str(info.value)
    path.write_text("t,x,y,z\n0,0,0,0\n0,1,1,1\n")  # time not increasing
    with pytest.raises(ValueError, match="demo_file"):
        ControllerCore("cartesian3", {"demo_file": str(path)})
