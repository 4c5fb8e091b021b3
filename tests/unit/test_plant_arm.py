"""The arm plant core (plant.arm, plant.integrator): physics checks that fail if the math is wrong."""

from __future__ import annotations

import json
import math

import numpy as np
import pinocchio as pin
import pytest

from plant import robots
from plant.arm import ArmModel
from plant.integrator import H_MAX_SLACK, FixedStepRK4, substep_count

H = 1e-3
G = 9.81
# A potential-energy minimum of the Panda (arm hanging down, found by BFGS on V(q), rounded): the
# constant torque g(q0) makes it a *stable* equilibrium, unlike q_home (see test below).
Q_HANG = np.array([0.0, 2.9224, -0.0238, -0.4964, 0.7249, 2.4140, -0.8993])
#: the end stops off: the rigid-body physics alone (Q_HANG, random poses and free falls pass the
#: Panda's joint limits; the stops are tested in test_joint_limits.py)
NO_STOPS = {"joint_limits": False}


@pytest.fixture(scope="module")
def panda() -> robots.RobotModel:
    return robots.load_robot("panda")


@pytest.fixture(scope="module")
def cartesian3() -> robots.RobotModel:
    return robots.load_robot("cartesian3")


def simulate(arm: ArmModel, u, duration: float, h: float = H, each=None) -> np.ndarray:
    """Step ``arm`` with u held for ``duration``; return the final outputs (call each(arm, y))."""
    u = np.asarray(u, dtype=float)
    y = np.zeros(2 * arm.n + 6)
    t = 0.0
    for k in range(int(round(duration / h))):
        arm.step(t, h, u)
        t = (k + 1) * h
        if each is not None:
            arm.outputs(t, u, y)
            each(arm, y)
    arm.outputs(t, u, y)
    return y


def inputs(arm: ArmModel, tau=None, F=(0.0, 0.0, 0.0)) -> np.ndarray:
    tau = np.zeros(arm.n) if tau is None else tau
    return np.concatenate([tau, F])


def gravity_stiffness_rates(model: pin.Model, q: np.ndarray) -> np.ndarray:
    """Eigenvalues of -M^-1 dg/dq: the linearisation of M qdd = g(q0) - g(q) about q0 (> 0: unstable)."""
    data = model.createData()
    dg = pin.computeGeneralizedGravityDerivatives(model, data, q)
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    return np.linalg.eigvals(-np.linalg.solve(M, dg)).real


# ---- declarations -----------------------------------------------------------------------------


def test_declarations_names_units_and_starts(panda, cartesian3):
    decl = {v.name: v for v in ArmModel.declarations(panda)}
    assert list(decl) == [
        "payload_mass",
        "q0",
        "qd0",
        "viscous_friction",
        "coulomb_friction",
        "coulomb_velocity",
        "joint_limits",
        "q_min",
        "q_max",
        "limit_stiffness",
        "limit_damping",
        "h_max",
        "tau",
        "F_ext",
        "M_ext",
        "q",
        "qd",
        "p",
        "v",
        "at_limit",
        "limit_torque",
    ]
    assert all(v.description for v in decl.values())
    assert decl["q0"].element_names()[0] == "q0[1]" and decl["q0"].size == 7
    assert decl["q0"].element_starts() == pytest.approx(list(panda.q_home))
    assert decl["tau"].element_units() == ["N.m"] * 7
    assert decl["viscous_friction"].element_units() == ["N.m.s/rad"] * 7
    assert decl["coulomb_velocity"].element_units() == ["rad/s"] * 7
    assert decl["coulomb_velocity"].element_starts() == [0.01] * 7
    assert decl["h_max"].start == 1e-3 and decl["h_max"].unit == "s"
    assert (decl["F_ext"].size, decl["p"].unit, decl["v"].unit) == (3, "m", "m/s")
    c3 = {v.name: v for v in ArmModel.declarations(cartesian3)}
    assert c3["tau"].element_units() == ["N"] * 3
    assert c3["q"].element_units() == ["m"] * 3
    assert c3["viscous_friction"].element_units() == ["N.s/m"] * 3
    assert c3["coulomb_velocity"].element_units() == ["m/s"] * 3
    assert ArmModel.declarations("cartesian3") == ArmModel.declarations(cartesian3)


# ---- the derivative against an independent formulation -----------------------------------------


@pytest.mark.parametrize("robot_name", ["panda", "cartesian3"])
def test_der_matches_crba_rnea_with_friction_and_force(request, robot_name):
    """qdd = M^-1 (tau + tau_f + J_p^T F - C qd - g), computed with CRBA + RNEA instead of ABA
    (cartesian3: the fixed J_p of its prismatic chain, held once per step, against J_p(q))."""
    robot = request.getfixturevalue(robot_name)
    n = robot.nq
    rng = np.random.default_rng(1)
    b, fc, vs = rng.uniform(0.1, 1.0, n), rng.uniform(0.1, 2.0, n), 0.05
    arm = ArmModel(
        robot,
        {"viscous_friction": b, "coulomb_friction": fc, "coulomb_velocity": vs, "payload_mass": 0.7, **NO_STOPS},
    )
    model = arm.robot.model
    data = model.createData()
    for _ in range(3):
        q, qd = rng.uniform(-2, 2, n), rng.uniform(-1, 1, n)
        tau, F = rng.normal(0, 5, n), rng.normal(0, 10, 3)
        out = np.zeros(2 * n)
        arm.der(np.concatenate([q, qd]), np.concatenate([tau, F]), 0.0, out)
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        nle = pin.rnea(model, data, q, qd, np.zeros(n))
        pin.computeJointJacobians(model, data, q)
        Jp = pin.getFrameJacobian(model, data, arm.robot.end_effector_id, pin.LOCAL_WORLD_ALIGNED)[:3]
        tau_f = -b * qd - fc * np.tanh(qd / vs)
        expected = np.linalg.solve(M, tau + tau_f + Jp.T @ F - nle)
        np.testing.assert_allclose(out[:n], qd, rtol=0, atol=0)
        np.testing.assert_allclose(out[n:], expected, rtol=1e-9, atol=1e-9)


def test_outputs_are_forward_kinematics_and_its_derivative(panda):
    """p = FK(q) and v = dp/dt (central difference of p along the falling motion)."""
    arm = ArmModel(panda, {"qd0": np.linspace(-0.5, 0.5, 7)})
    u = inputs(arm)
    y0, y1, y2 = np.zeros(20), np.zeros(20), np.zeros(20)
    arm.outputs(0.0, u, y0)
    np.testing.assert_allclose(y0[14:17], arm.robot.end_effector_position(arm.q0), atol=1e-15)
    np.testing.assert_array_equal(y0[:7], arm.q0)
    np.testing.assert_array_equal(y0[7:14], arm.qd0)
    dt = 1e-4
    arm.step(0.0, dt, u)
    arm.outputs(dt, u, y1)
    arm.step(dt, dt, u)
    arm.outputs(2 * dt, u, y2)
    # central difference error ~ dt^2 |p'''| / 6 ~ 1e-9 here
    np.testing.assert_allclose((y2[14:17] - y0[14:17]) / (2 * dt), y1[17:20], atol=1e-6)
    # no direct feedthrough: the outputs do not depend on u
    y3 = np.zeros(20)
    arm.outputs(2 * dt, u + 100.0, y3)
    np.testing.assert_array_equal(y3, y2)


# ---- (1) gravity holds ---------------------------------------------------------------------


def test_panda_held_by_constant_gravity_torque_at_stable_pose(panda):
    """tau = g(q0) held, no friction: the end effector stays put (within 1e-6 m) for 10 s."""
    assert np.all(gravity_stiffness_rates(panda.model, Q_HANG) < 1e-9)  # precondition: stable
    arm = ArmModel(panda, {"q0": Q_HANG, **NO_STOPS})
    p0 = panda.end_effector_position(Q_HANG)
    u = inputs(arm, pin.computeGeneralizedGravity(panda.model, panda.model.createData(), Q_HANG))
    worst = [0.0]
    simulate(arm, u, 10.0, each=lambda a, y: worst.__setitem__(0, max(worst[0], np.abs(y[14:17] - p0).max())))
    assert worst[0] < 1e-6
    np.testing.assert_allclose(arm.q, Q_HANG, atol=1e-9)


def test_panda_at_home_constant_gravity_torque_equilibrium_is_unstable(panda):
    """At q_home the constant torque g(q0) gives an *unstable* equilibrium (rate sqrt(34) ~ 5.9/s):
    round-off (ABA vs RNEA residual ~1e-14) grows as exp(5.9 t), so it is held to 1e-6 m for 1 s
    (growth ~ 350) but not for 10 s (growth ~ 1e25): physics, not a plant error."""
    rates = gravity_stiffness_rates(panda.model, panda.q_home)
    assert rates.max() > 20.0
    arm = ArmModel(panda, {})
    p0 = panda.end_effector_position(panda.q_home)
    y = simulate(arm, inputs(arm, arm.gravity_torque()), 1.0)
    assert np.abs(y[14:17] - p0).max() < 1e-6


def test_panda_sampled_gravity_compensation_holds_home_for_10_s(panda):
    """tau = g(q_k) sampled every 1 ms (what the controller does): held within 1e-6 m for 10 s."""
    arm = ArmModel(panda, {})
    p0 = panda.end_effector_position(panda.q_home)
    u, y = inputs(arm), np.zeros(20)
    worst = 0.0
    for k in range(10000):
        u[:7] = arm.gravity_torque()
        arm.step(k * H, H, u)
        arm.outputs((k + 1) * H, u, y)
        worst = max(worst, np.abs(y[14:17] - p0).max())
    assert worst < 1e-6


def test_cartesian3_held_by_gravity_force(cartesian3):
    arm = ArmModel(cartesian3, {})
    g = arm.gravity_torque()
    np.testing.assert_allclose(g, [0.0, 0.0, G * 1.0], rtol=1e-15)
    y = simulate(arm, inputs(arm, g), 10.0)
    np.testing.assert_allclose(y[6:9], cartesian3.q_home, atol=1e-12)  # p = q for cartesian3
    np.testing.assert_allclose(y[9:12], 0.0, atol=1e-12)


# ---- (2) energy conservation ------------------------------------------------------------------


def test_panda_free_fall_conserves_energy(panda):
    """tau = 0, no friction, from q_home: |E(t) - E0| / |E0| < 1e-6 over 2 s (RK4 at 1 ms)."""
    arm = ArmModel(panda, NO_STOPS)
    e0 = arm.total_energy()
    energies = []
    simulate(arm, inputs(arm), 2.0, each=lambda a, y: energies.append(a.total_energy()))
    assert np.abs(arm.qd).max() > 5.0  # it really fell (kinetic energy is not negligible)
    assert np.abs(np.array(energies) - e0).max() / abs(e0) < 1e-6


# ---- (3) external force on the point mass -------------------------------------------------------


@pytest.mark.parametrize("payload", [0.0, 0.5])
def test_cartesian3_constant_force_gives_constant_acceleration(cartesian3, payload):
    """Gravity compensated, F_ext constant: x(t) = x0 + F t^2 / (2 m), m = 1 kg + payload.

    RK4 is exact for a constant acceleration, so the only error is round-off."""
    arm = ArmModel(cartesian3, {"payload_mass": payload})
    F = np.array([2.0, -1.0, 0.5])
    m = 1.0 + payload
    u = inputs(arm, arm.gravity_torque(), F)
    samples = []
    simulate(arm, u, 1.0, each=lambda a, y: samples.append(y.copy()))
    t = H * np.arange(1, 1001)[:, None]
    ys = np.array(samples)
    np.testing.assert_allclose(ys[:, 6:9], cartesian3.q_home + F * t**2 / (2 * m), atol=1e-12)
    np.testing.assert_allclose(ys[:, 9:12], F * t / m, atol=1e-12)


# ---- (4) friction -----------------------------------------------------------------------------


def test_viscous_friction_dissipates_exactly_b_qd_squared(panda):
    """dE/dt = -b |qd|^2: E decreases every step and E0 - E(t) = integral of b |qd|^2 dt."""
    b = 0.5
    arm = ArmModel(panda, {"viscous_friction": np.full(7, b), **NO_STOPS})
    energies, power = [arm.total_energy()], [0.0]
    simulate(
        arm,
        inputs(arm),
        2.0,
        each=lambda a, y: (energies.append(a.total_energy()), power.append(b * y[7:14] @ y[7:14])),
    )
    energies, power = np.array(energies), np.array(power)
    assert np.all(np.diff(energies) < 0.0)
    dissipated = np.sum(0.5 * (power[1:] + power[:-1])) * H
    assert energies[0] - energies[-1] > 50.0
    # trapezoid rule error ~ H^2 T max|P''| / 12: about 1e-3 J of the 84.5 J dissipated
    assert abs((energies[0] - energies[-1]) - dissipated) < 2e-3


def test_coulomb_friction_opposes_motion_and_stops_it(cartesian3):
    """f_c = 2 N on 1 kg: deceleration 2 m/s^2 against each velocity until it stops, no reversal."""
    arm = ArmModel(cartesian3, {"qd0": [0.5, -0.3, 0.0], "coulomb_friction": [2.0, 2.0, 2.0]})
    u = inputs(arm, arm.gravity_torque())
    y = simulate(arm, u, 0.1)
    np.testing.assert_allclose(y[9:12], [0.3, -0.1, 0.0], atol=1e-8)  # v0 - 2 t sign(v0)
    np.testing.assert_allclose(y[6:9] - cartesian3.q_home, [0.04, -0.02, 0.0], atol=1e-9)
    signs = []
    y = simulate(arm, u, 0.4, each=lambda a, y: signs.append((y[9] >= -1e-12, y[10] <= 1e-12)))
    assert all(sx and sy for sx, sy in signs)
    np.testing.assert_allclose(y[9:12], 0.0, atol=1e-9)
    # stop distance v0^2 / (2 a), longer by ~v_s-scale creep of the tanh smoothing
    np.testing.assert_allclose(y[6:9] - cartesian3.q_home, [0.0625, -0.0225, 0.0], atol=1e-4)


def test_coulomb_friction_dissipates_energy_on_panda(panda):
    arm = ArmModel(panda, {"coulomb_friction": np.full(7, 1.0), **NO_STOPS})
    energies = [arm.total_energy()]
    simulate(arm, inputs(arm), 0.5, each=lambda a, y: energies.append(a.total_energy()))
    assert np.all(np.diff(energies) <= 1e-12)
    free = ArmModel(panda, NO_STOPS)
    simulate(free, inputs(free), 0.5)
    assert energies[-1] < free.total_energy() - 1.0


# ---- (5) payload ------------------------------------------------------------------------------


def test_payload_adds_m_g_Jp_transpose_ez_to_gravity_torque(panda):
    m = 0.5
    bare, loaded = ArmModel(panda, {}), ArmModel(panda, {"payload_mass": m})
    rng = np.random.default_rng(7)
    for q in [panda.q_home, *rng.uniform(-2.0, 2.0, (3, 7))]:
        Jp = bare.end_effector_jacobian(q)
        expected = m * G * Jp.T @ np.array([0.0, 0.0, 1.0])
        np.testing.assert_allclose(loaded.gravity_torque(q) - bare.gravity_torque(q), expected, atol=1e-12)
    assert np.abs(expected).max() > 0.5
    # the caller's robot model is not modified
    assert robots.load_robot("panda").model.inertias[7].mass == panda.model.inertias[7].mass


# ---- (6) sub-steps ----------------------------------------------------------------------------


def fall(panda: robots.RobotModel, h_max: float, duration: float = 0.1) -> np.ndarray:
    arm = ArmModel(panda, {"h_max": h_max})
    simulate(arm, inputs(arm), duration)
    return np.array(arm.get_state())


def test_substeps_converge_at_fourth_order(panda):
    """Free fall of the Panda for 0.1 s at h = 1 ms, h_max = 1e-3 / 5e-4 / 2.5e-4.

    With a global error C dt^p, x(1e-3) - x(2.5e-4) = C (1 - 4^-p) 1e-3^p and
    x(5e-4) - x(2.5e-4) = C (2^-p - 4^-p) 1e-3^p: their ratio is 17 for RK4 (p = 4), 9 for p = 3,
    33 for p = 5, so 14..20 pins the order. By Richardson, the first difference is (255/256) of
    RK4's own error at 1 ms: 8e-11 rad here (joint speeds up to ~4 rad/s); the bound 1e-9 leaves a
    10x margin and is far above round-off (~1e-13), so the ratio is clean.
    """
    coarse, mid, fine = fall(panda, 1e-3), fall(panda, 5e-4), fall(panda, 2.5e-4)
    d_coarse, d_mid = np.abs(coarse - fine).max(), np.abs(mid - fine).max()
    assert d_coarse < 1e-9
    assert 14.0 < d_coarse / d_mid < 20.0


def test_step_never_uses_a_substep_larger_than_h_max(panda):
    arm = ArmModel(panda, {"h_max": 2.5e-4})
    times = []
    der = arm.integrator.der

    def spy(x, u, t, out):
        times.append(t)
        der(x, u, t, out)

    arm.integrator.der = spy
    arm.step(0.5, H, inputs(arm))
    assert arm.integrator.last_substeps == 4 and arm.integrator.last_dt <= 2.5e-4
    starts = np.array(times[::4])  # 4 stages per sub-step: t_i, t_i + dt/2, t_i + dt/2, t_i + dt
    np.testing.assert_allclose(np.diff(np.append(starts, 0.5 + H)), 2.5e-4, rtol=1e-12)
    assert max(times) == pytest.approx(0.5 + H, abs=1e-15)


@pytest.mark.parametrize(
    ("h", "h_max", "n"), [(1e-3, 1e-3, 1), (3e-3, 1e-3, 3), (1e-3, 3e-4, 4), (1e-3, 2.5e-4, 4), (1e-4, 1e-3, 1)]
)
def test_substep_count(h, h_max, n):
    assert substep_count(h, h_max) == n


def test_substep_count_is_the_least_that_fits():
    rng = np.random.default_rng(3)
    for h, h_max in zip(10 ** rng.uniform(-5, -1, 500), 10 ** rng.uniform(-5, -2, 500), strict=True):
        n = substep_count(h, h_max)
        limit = h_max * (1 + H_MAX_SLACK)
        assert h / n <= limit and (n == 1 or h / (n - 1) > limit)


def test_a_step_one_ulp_over_h_max_takes_one_substep():
    """fmpy and libcosim pass t_k+1 - t_k on the grid k h: h give or take an ulp; the solution must not
    depend on it (two sub-steps instead of one changed Arm_panda by 6e-8)."""
    steps = {(k + 1) * 1e-3 - k * 1e-3 for k in range(1000)}
    assert max(steps) > 1e-3
    assert all(substep_count(h, 1e-3) == 1 for h in steps)


def test_rk4_is_fourth_order_on_harmonic_oscillator():
    def der(x, u, t, out):
        out[0] = x[1]
        out[1] = -x[0]

    errors = []
    for h in (0.02, 0.01):
        rk = FixedStepRK4(der, 2, h)
        x = np.array([1.0, 0.0])
        for k in range(int(round(10 / h))):
            rk.integrate(x, None, k * h, h)
        errors.append(abs(x[0] - math.cos(10.0)))
    assert 15.0 < errors[0] / errors[1] < 17.0  # 2^4 = 16
    assert errors[0] < 1e-8


# ---- (7) rollback -----------------------------------------------------------------------------


def test_get_set_state_rollback_is_bit_identical(panda):
    params = {"viscous_friction": np.full(7, 0.1), "coulomb_friction": np.full(7, 0.2)}
    rng = np.random.default_rng(5)
    us = [inputs(ArmModel(panda, params), rng.normal(0, 3, 7), rng.normal(0, 5, 3)) for _ in range(100)]
    y = np.zeros(20)

    def run(a: ArmModel, k0: int, k1: int = 100) -> list[np.ndarray]:
        out = []
        for k in range(k0, k1):
            a.step(k * H, H, us[k])
            a.outputs((k + 1) * H, us[k], y)
            out.append(y.copy())
        return out

    first = run(ArmModel(panda, params), 0)
    arm = ArmModel(panda, params)
    run(arm, 0, 50)
    saved = json.loads(json.dumps(arm.get_state()))  # JSON-able and exact
    later = run(arm, 50)
    arm.set_state(saved)  # roll back 50 steps
    again = run(arm, 50)
    fresh = ArmModel(panda, params)
    fresh.set_state(saved)
    replay = run(fresh, 50)
    for a, b, c, d in zip(first[50:], later, again, replay, strict=True):
        assert np.array_equal(a, b) and np.array_equal(b, c) and np.array_equal(c, d)


def test_non_finite_step_is_undone_and_reported(cartesian3):
    arm = ArmModel(cartesian3, {})
    before = arm.get_state()
    with pytest.raises(ValueError, match=r"non-finite .* tau = \[nan"):
        arm.step(0.0, H, [math.nan, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert arm.get_state() == before
    with pytest.raises(ValueError, match="step size h"):
        arm.step(0.0, -H, inputs(arm))
    arm.step(0.0, 0.0, inputs(arm))
    assert arm.get_state() == before


# ---- (8) bad parameters -----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("params", "match"),
    [
        ({"payload_mass": -0.1}, r"payload_mass must be a finite number >= 0, got -0.1"),
        ({"payload_mass": math.inf}, r"payload_mass .* got inf"),
        ({"payload_mass": "heavy"}, r"payload_mass must be a finite number >= 0, got 'heavy'"),
        ({"q0": [0.0, 0.1]}, r"q0 must be 3 finite numbers .*, got \[0.0, 0.1\]"),
        ({"q0": [0.0, math.nan, 0.0]}, r"q0\[2\] must be a finite number, got nan"),
        ({"qd0": [0.0, 0.0, math.inf]}, r"qd0\[3\] must be a finite number, got inf"),
        ({"viscous_friction": [0.0, -1.0, 0.0]}, r"viscous_friction\[2\] must be a finite number >= 0, got -1.0"),
        ({"coulomb_friction": [-2.0, 0.0, 0.0]}, r"coulomb_friction\[1\] must be a finite number >= 0, got -2.0"),
        ({"coulomb_velocity": 0.0}, r"coulomb_velocity must be 3 finite numbers > 0 .*, got 0.0"),
        ({"coulomb_velocity": [0.1, 0.0, 0.1]}, r"coulomb_velocity\[2\] must be a finite number > 0, got 0.0"),
        ({"h_max": 0.0}, r"h_max must be a finite number >= 1e-06, got 0.0"),
        ({"h_max": -1e-3}, r"h_max .* got -0.001"),
        ({"h_max": math.nan}, r"h_max .* got nan"),
        ({"damping": 1.0}, r"unknown parameter 'damping'"),
    ],
)
def test_bad_parameters_raise_value_error_naming_them(cartesian3, params, match):
    with pytest.raises(ValueError, match=match):
        ArmModel(cartesian3, params)


def test_bad_state_and_robot():
    arm = ArmModel("cartesian3", {})
    with pytest.raises(ValueError, match="arm state must have 6 entries"):
        arm.set_state([0.0] * 5)
    with pytest.raises(ValueError, match="arm state must be finite"):
        arm.set_state([0.0] * 5 + [math.nan])
    with pytest.raises(ValueError, match="unknown robot 'ur99'"):
        ArmModel("ur99", {})
