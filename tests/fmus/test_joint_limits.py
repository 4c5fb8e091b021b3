"""The arm's end stops (plant.end_stops, plant.arm) and its external moment M_ext, on the core and the FMUs."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from co_sim.export.crosscheck import open_loop_arm_signal
from co_sim.simulation.master import Master
from co_sim.simulation.system import Component, Connection, System
from fmu_sources.interface import catalogue
from plant import robots
from plant.arm import ArmModel, apparent_inertia
from plant.end_stops import (
    PRISMATIC_DAMPING,
    PRISMATIC_STIFFNESS,
    REVOLUTE_DAMPING,
    REVOLUTE_STIFFNESS,
    EndStops,
    default_stop_gains,
    stop_torque,
)
from plant.integrator import FixedStepRK4
from tests.fmu_fixtures import FMU_DIR, build_all, run_fmu

H = 1e-3


@pytest.fixture(scope="module")
def panda() -> robots.RobotModel:
    return robots.load_robot("panda")


@pytest.fixture(scope="module")
def cartesian3() -> robots.RobotModel:
    return robots.load_robot("cartesian3")


def reference_stop(q, qd, lo, hi, k, d) -> float:
    """One joint's stop torque written out case by case (ElastoGap: damper bounded by the spring)."""
    if lo <= q <= hi:
        return 0.0
    e = q - hi if q > hi else q - lo
    spring, damper = k * e, d * qd
    bound = abs(spring)
    return -(spring + min(max(damper, -bound), bound))


# ---- the stop law ------------------------------------------------------------------------------


def test_stop_law_values_and_zero_inside():
    lo, hi, k, d = np.array([-1.0, -1.0]), np.array([1.0, 1.0]), np.array([1e4, 2e4]), np.array([10.0, 30.0])
    # inside (and exactly at a limit): exactly +0.0
    out = stop_torque([0.3, 1.0], [5.0, -5.0], lo, hi, k, d)
    assert out.tolist() == [0.0, 0.0] and not np.signbit(out).any()
    # 0.01 beyond q_max at rest: -k e;  0.02 below q_min at rest: +k e
    np.testing.assert_allclose(stop_torque([1.01, -1.02], [0.0, 0.0], lo, hi, k, d), [-100.0, 400.0], rtol=1e-12)
    # moving further in: spring + damper, -(k e + d qd)
    np.testing.assert_allclose(stop_torque([1.01, -1.02], [2.0, -3.0], lo, hi, k, d), [-120.0, 490.0], rtol=1e-12)
    # moving in fast: the damper is bounded by the spring, so at most -2 k e
    np.testing.assert_allclose(stop_torque([1.01, -1.02], [50.0, -50.0], lo, hi, k, d), [-200.0, 800.0], rtol=1e-12)
    # moving out fast: the damper's pull is cut at the spring's push, the stop never pulls
    assert stop_torque([1.01, -1.02], [-50.0, 50.0], lo, hi, k, d).tolist() == [0.0, 0.0]
    rng = np.random.default_rng(3)
    for _ in range(200):
        q, qd = rng.uniform(-1.2, 1.2, 2), rng.normal(0.0, 20.0, 2)
        tau = stop_torque(q, qd, lo, hi, k, d)
        expected = [reference_stop(q[i], qd[i], lo[i], hi[i], k[i], d[i]) for i in range(2)]
        np.testing.assert_allclose(tau, expected, rtol=1e-12, atol=0.0)
        e = q - np.clip(q, lo, hi)
        assert np.all(tau * e <= 0.0)  # pushes back inside, never pulls


def test_infinite_limits_and_zero_stiffness_mean_no_stop():
    big = np.finfo(float).max
    assert stop_torque([1e6], [3.0], [-math.inf], [math.inf], [1e4], [10.0]).tolist() == [0.0]
    assert stop_torque([1e6], [3.0], [-big], [big], [1e4], [10.0]).tolist() == [0.0]
    assert stop_torque([2.0], [3.0], [-1.0], [1.0], [0.0], [10.0]).tolist() == [0.0]
    stops = EndStops([-1.0], [1.0], [1e4], [10.0])
    assert not stops.penetrating(np.array([0.999])) and not stops.at_limit(np.array([0.999]))
    assert not stops.penetrating(np.array([1.0])) and stops.at_limit(np.array([1.0]))  # at it: no force yet
    assert stops.penetrating(np.array([-1.001])) and stops.at_limit(np.array([-1.001]))


@pytest.mark.parametrize(
    ("k", "d", "inertia", "stable"),
    [
        (REVOLUTE_STIFFNESS, REVOLUTE_DAMPING, 6.5e-3, True),  # the Panda's joint 7
        (REVOLUTE_STIFFNESS, REVOLUTE_DAMPING, 2.4e-3, True),  # just above the stated bound 2.3e-3
        (REVOLUTE_STIFFNESS, REVOLUTE_DAMPING, 2.1e-3, False),
        (PRISMATIC_STIFFNESS, PRISMATIC_DAMPING, 1.0, True),  # cartesian3
        (PRISMATIC_STIFFNESS, PRISMATIC_DAMPING, 0.024, True),  # just above the stated bound 0.023 kg
        (PRISMATIC_STIFFNESS, PRISMATIC_DAMPING, 0.021, False),
    ],
)
def test_stated_rk4_stability_bound_of_the_default_stops(k, d, inertia, stable):
    """I e'' + d e' + k e = 0 under the plant's RK4 at 1 ms: decays above the docstring's bound, grows below."""

    def der(x, u, t, out):
        out[0] = x[1]
        out[1] = -(k * x[0] + d * x[1]) / inertia

    rk4 = FixedStepRK4(der, 2, H)
    x = np.array([1e-3, 0.0])
    for k_step in range(100):
        rk4.integrate(x, np.zeros(0), k_step * H, H)
    assert (abs(x[0]) < 1e-5) == stable and (abs(x[0]) > 1.0) == (not stable)


@pytest.mark.parametrize("name", catalogue.robot_names())
def test_every_arms_default_stops_are_stable_on_its_lightest_joint_and_hold_an_open_loop_spin(name):
    """default_stop_gains: each joint's default stop, at that joint's apparent inertia 1 / (M^-1)_ii,
    is stable under RK4 at h_max = 1 ms (the oscillator of the stability test above: spectral radius of
    its one-step map < 1); and the arm driven
    open loop by the cross-check's torques and moment (joints spin into their stops) stays finite for 5 s."""
    robot = robots.load_robot(name)
    inertia = apparent_inertia(robot)
    stiffness, damping = default_stop_gains(inertia, robot.prismatic)
    for k, d, i in zip(stiffness, damping, inertia, strict=True):
        assert math.sqrt(k / i) * H <= 1.5  # the stated sqrt(k / I) h = 1.47 for a softened stop

        def der(x, u, t, out, k=k, d=d, i=i):
            out[0] = x[1]
            out[1] = -(k * x[0] + d * x[1]) / i

        rk4, columns = FixedStepRK4(der, 2, H), [np.array([1.0, 0.0]), np.array([0.0, 1.0])]
        for x in columns:  # the linear one-step map of RK4, column by column
            rk4.integrate(x, np.zeros(0), 0.0, H)
        assert max(abs(np.linalg.eigvals(np.column_stack(columns)))) < 1.0
    arm, signal = ArmModel(robot), open_loop_arm_signal(name)
    for k_step in range(5000):
        arm.step(k_step * H, H, signal(k_step * H))
    assert np.all(np.isfinite(arm.get_state()))


# ---- the arm against a stop ---------------------------------------------------------------------


def _push(arm: ArmModel, tau_extra: np.ndarray, seconds: float, sampled_gravity: bool):
    """Step ``arm`` with tau = g (sampled each step, or held) + tau_extra; return the outputs of each step."""
    n = arm.n
    u = np.zeros(n + 6)
    u[:n] = arm.gravity_torque() + tau_extra
    y = np.zeros(3 * n + 7)
    rows = []
    for k in range(round(seconds / H)):
        if sampled_gravity:
            u[:n] = arm.gravity_torque() + tau_extra
        arm.step(k * H, H, u)
        arm.outputs((k + 1) * H, u, y)
        rows.append(y.copy())
    return np.array(rows)


def test_cartesian3_pushed_into_a_stop_rests_at_tau_over_k(cartesian3):
    """50 N along x into q_max = 0.1 m: it rests at 0.1 + 50 / k, the flag up, the stop torque -50 N."""
    q_max = [0.1, 2.0, 2.0]
    arm = ArmModel(cartesian3, {"q_max": q_max})
    y = _push(arm, np.array([50.0, 0.0, 0.0]), 1.0, sampled_gravity=False)
    n = 3
    at_limit, stop = y[:, 2 * n + 6], y[:, 2 * n + 7 :]
    assert at_limit[0] == 0.0 and at_limit[-1] == 1.0
    np.testing.assert_allclose(arm.q[0], 0.1 + 50.0 / PRISMATIC_STIFFNESS, atol=1e-9)
    assert abs(arm.qd[0]) < 1e-9
    np.testing.assert_allclose(stop[-1], [-50.0, 0.0, 0.0], atol=1e-6)
    assert np.all(stop[at_limit == 0.0] == 0.0)
    peak = y[:, 0].max() - 0.1
    v_hit = math.sqrt(2 * 50.0 * 0.1)  # 1 kg accelerated over 0.1 m
    assert peak < v_hit / math.sqrt(PRISMATIC_STIFFNESS)  # below the undamped overshoot v sqrt(m / k)
    # with the stop off it passes through: x = 0.5 a t^2 with a = 50 m/s2
    free = ArmModel(cartesian3, {"q_max": q_max, "joint_limits": False})
    y = _push(free, np.array([50.0, 0.0, 0.0]), 1.0, sampled_gravity=False)
    np.testing.assert_allclose(free.q[0], 25.0, rtol=1e-9)
    assert y[-1, 2 * n + 6] == 1.0  # at_limit reports it anyway
    assert np.all(y[:, 2 * n + 7 :] == 0.0)


def test_panda_lightest_joint_pushed_into_its_stop_is_stable_at_default_h_max(panda):
    """2 N.m on joint 7 (apparent inertia 6.5e-3 kg m2) into q_max: rests at q_max + 2 / k, no blow-up."""
    q_max = np.array(panda.model.upperPositionLimit)
    q_max[6] = panda.q_home[6] + 0.1
    arm = ArmModel(panda, {"q_max": q_max, "viscous_friction": [2.0] * 7})  # the other joints come to rest
    tau = np.zeros(7)
    tau[6] = 2.0
    y = _push(arm, tau, 1.5, sampled_gravity=True)
    assert np.all(np.isfinite(y))
    np.testing.assert_allclose(arm.q[6] - q_max[6], 2.0 / REVOLUTE_STIFFNESS, rtol=1e-4)
    assert abs(arm.qd[6]) < 1e-6
    assert y[-1, 2 * 7 + 6] == 1.0
    np.testing.assert_allclose(y[-1, 2 * 7 + 7 + 6], -2.0, rtol=1e-4)


def test_inside_the_limits_the_stops_change_nothing_bit_for_bit(panda):
    """A motion that stays inside: the outputs with the stops on equal those with them off exactly."""
    rows = {}
    amplitude = np.array([0.5, 0.5, 0.5, 0.5, 0.02, 0.02, 0.02])  # N.m; the wrist is light
    for on in (True, False):
        arm = ArmModel(panda, {"joint_limits": on, "payload_mass": 0.3})
        n = 7
        u, y = np.zeros(n + 6), np.zeros(3 * n + 7)
        out = []
        for k in range(1000):
            u[:n] = arm.gravity_torque() + amplitude * np.sin(2 * k * H + np.arange(n))
            arm.step(k * H, H, u)
            arm.outputs((k + 1) * H, u, y)
            out.append(y[: 2 * n + 6].copy())
        rows[on] = np.array(out)
        assert np.all(y[2 * n + 6 :] == 0.0)
    assert np.abs(rows[True][-1, :7] - panda.q_home).max() > 1e-3  # it moved
    np.testing.assert_array_equal(rows[True], rows[False])


def test_der_adds_the_stop_torque_through_the_mass_matrix(panda):
    """M(q) (qdd_on - qdd_off) = tau_stop(q, qd) at a state beyond two limits."""
    on, off = ArmModel(panda, {}), ArmModel(panda, {"joint_limits": False})
    q, qd = panda.q_home.copy(), np.linspace(-1.0, 1.0, 7)
    q[3] = -0.05  # 0.0198 rad above q_max[4] = -0.0698
    q[5] = -0.03  # 0.0125 rad below q_min[6] = -0.0175
    x, u = np.concatenate([q, qd]), np.zeros(13)
    a_on, a_off = np.zeros(14), np.zeros(14)
    on.der(x, u, 0.0, a_on)
    off.der(x, u, 0.0, a_off)
    model = on.robot.model
    mass = pin.crba(model, model.createData(), q)
    mass = np.triu(mass) + np.triu(mass, 1).T
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    k, d = REVOLUTE_STIFFNESS, REVOLUTE_DAMPING
    expected = [reference_stop(q[i], qd[i], lo[i], hi[i], k, d) for i in range(7)]
    assert expected[3] < -100.0 and expected[5] > 100.0
    np.testing.assert_allclose(mass @ (a_on[7:] - a_off[7:]), expected, atol=1e-8)


def test_bad_limits_are_refused(cartesian3):
    with pytest.raises(ValueError, match=r"q_min\[2\] = 0.5 must be below q_max\[2\] = 0.5"):
        ArmModel(cartesian3, {"q_min": [-1.0, 0.5, -1.0], "q_max": [1.0, 0.5, 1.0]})
    with pytest.raises(ValueError, match="limit_stiffness"):
        ArmModel(cartesian3, {"limit_stiffness": [1.0, -1.0, 1.0]})
    with pytest.raises(ValueError, match="limit_damping"):
        ArmModel(cartesian3, {"limit_damping": [1.0, 1.0, -1.0]})


def test_declared_limits_are_the_urdf_limits_with_units(panda, cartesian3):
    decl = {v.name: v for v in ArmModel.declarations(panda)}
    assert decl["q_min"].element_starts() == panda.model.lowerPositionLimit.tolist()
    assert decl["q_max"].element_starts() == panda.model.upperPositionLimit.tolist()
    assert decl["limit_stiffness"].element_units() == ["N.m/rad"] * 7
    assert decl["limit_damping"].element_units() == ["N.m.s/rad"] * 7
    assert decl["joint_limits"].kind == "Boolean" and decl["joint_limits"].start is True
    assert decl["M_ext"].unit == "N.m" and decl["M_ext"].causality == "input"
    assert decl["at_limit"].causality == "output" and decl["limit_torque"].element_units() == ["N.m"] * 7
    c3 = {v.name: v for v in ArmModel.declarations(cartesian3)}
    assert c3["q_max"].element_starts() == [2.0, 2.0, 2.0]
    assert c3["limit_stiffness"].element_units() == ["N/m"] * 3
    assert c3["limit_stiffness"].element_starts() == [PRISMATIC_STIFFNESS] * 3


# ---- the external moment -------------------------------------------------------------------------


def _rotation(model: pin.Model, fid: int, q: np.ndarray) -> np.ndarray:
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    return data.oMf[fid].rotation.copy()


def test_moment_generalized_force_is_its_virtual_work(panda):
    """M(q) (qdd_M - qdd_0) = Q with Q_i = M_ext . dtheta/dq_i, dtheta the frame's rotation (world axes)
    by central differences of its orientation: log3(R(q + eps e_i) R(q - eps e_i)^T) / (2 eps)."""
    arm = ArmModel(panda, {"joint_limits": False})
    model, fid = arm.robot.model, arm.robot.end_effector_id
    rng = np.random.default_rng(11)
    eps = 1e-6
    for _ in range(3):
        q, qd = rng.uniform(-1.5, 1.5, 7), rng.uniform(-1, 1, 7)
        moment = rng.normal(0.0, 3.0, 3)
        dtheta = np.zeros((3, 7))
        for i in range(7):
            dq = np.zeros(7)
            dq[i] = eps
            rel = _rotation(model, fid, q + dq) @ _rotation(model, fid, q - dq).T
            dtheta[:, i] = pin.log3(rel) / (2 * eps)
        x = np.concatenate([q, qd])
        tau = rng.normal(0.0, 2.0, 7)
        with_m, without = np.zeros(14), np.zeros(14)
        arm.der(x, np.concatenate([tau, np.zeros(3), moment]), 0.0, with_m)
        arm.der(x, np.concatenate([tau, np.zeros(3), np.zeros(3)]), 0.0, without)
        mass = pin.crba(model, model.createData(), q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        np.testing.assert_allclose(mass @ (with_m[7:] - without[7:]), moment @ dtheta, atol=1e-7)
        np.testing.assert_allclose(arm.end_effector_angular_jacobian(q), dtheta, atol=1e-8)
        # a wrench: force and moment add up (J^T (F, M) = J_p^T F + J_w^T M)
        force = rng.normal(0.0, 5.0, 3)
        both, f_only = np.zeros(14), np.zeros(14)
        arm.der(x, np.concatenate([tau, force, moment]), 0.0, both)
        arm.der(x, np.concatenate([tau, force, np.zeros(3)]), 0.0, f_only)
        np.testing.assert_allclose(mass @ (both[7:] - f_only[7:]), moment @ dtheta, atol=1e-7)


def test_moment_input_layouts(panda, cartesian3):
    """u without M_ext is u with M_ext = 0, bit for bit; a moment moves no prismatic joint; a bad size is refused."""
    for robot in (panda, cartesian3):
        n = robot.nq
        arm = ArmModel(robot, {})
        x = np.concatenate([robot.q_home, np.full(n, 0.1)])
        short, full = np.zeros(2 * n), np.zeros(2 * n)
        tau_f = np.r_[np.arange(n, dtype=float), 1.0, -2.0, 0.5]
        arm.der(x, np.r_[tau_f, 0.0, 0.0, 0.0], 0.0, full)
        arm.der(x, tau_f, 0.0, short)
        np.testing.assert_array_equal(short, full)
        with pytest.raises(ValueError, match=f"{n + 6} entries"):
            arm.der(x, np.zeros(n + 4), 0.0, full)
    arm = ArmModel(cartesian3, {})
    moved, still = np.zeros(6), np.zeros(6)
    x = np.r_[cartesian3.q_home, 0.0, 0.0, 0.0]
    arm.der(x, np.r_[0.0, 0.0, 9.81, 0.0, 0.0, 0.0, 5.0, -3.0, 2.0], 0.0, moved)
    arm.der(x, np.r_[0.0, 0.0, 9.81, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], 0.0, still)
    np.testing.assert_array_equal(moved, still)


# ---- through the built FMUs and the co-simulation master ----------------------------------------


@pytest.fixture(scope="module")
def fmus():
    return build_all()


def test_arm_fmu_reports_the_limit_and_stops(fmus):
    """Arm_cartesian3 pushed by 50 N into q_max = 0.1 m, driven through fmpy: at_limit rises, x rests there."""

    def signal(t):
        return np.r_[50.0, 0.0, 9.81]

    params = {"q_max": [0.1, 2.0, 2.0]}
    out = run_fmu(fmus["Arm_cartesian3"], params, ("tau",), ("q", "at_limit", "limit_torque"), signal, 1000)
    assert out[0, 3] == 0.0 and out[-1, 3] == 1.0
    np.testing.assert_allclose(out[-1, 0], 0.1 + 50.0 / PRISMATIC_STIFFNESS, atol=1e-6)
    np.testing.assert_allclose(out[-1, 4], -50.0, atol=1e-3)
    off = run_fmu(fmus["Arm_cartesian3"], params | {"joint_limits": False}, ("tau",), ("q", "at_limit"), signal, 1000)
    assert off[-1, 0] > 20.0 and off[-1, 3] == 1.0  # through the limit, still reported


def test_arm_fmu_moment_input_equals_core(fmus, panda):
    g0 = pin.computeGeneralizedGravity(panda.model, panda.model.createData(), panda.q_home)

    def signal(t):
        return np.r_[g0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5 * math.sin(3 * t)]

    steps = 300
    out = run_fmu(fmus["Arm_panda"], {}, ("tau", "F_ext", "M_ext"), ("q", "qd", "at_limit"), signal, steps)
    core = ArmModel(panda, {})
    ref, y = np.zeros((steps, 15)), np.zeros(3 * 7 + 7)
    for i in range(steps):
        u = signal(i * H)
        core.outputs(i * H, u, y)
        ref[i] = np.r_[y[:14], y[20]]
        core.step(i * H, H, u)
    assert np.abs(out - ref).max() < 1e-12
    assert np.abs(out[-1, 6] - panda.q_home[6]) > 1e-3  # the moment about z turned the wrist


def test_master_records_the_flag_and_the_moment(fmus, tmp_path):
    """Disturbance.M -> Arm.M_ext and a force into a stop, through the master: both in the results CSV."""
    system = System(
        (
            Component("Arm", "Arm_cartesian3", {"q_max": [0.1, 2.0, 2.0]}),
            Component(
                "Dist", "Disturbance", {"sine_F0": [50.0, 0.0, 9.81], "moment_M0": [0.0, 0.0, 2.0], "moment_on": 0.2}
            ),
        ),
        (Connection("Dist.F[1..3]", "Arm.F_ext[1..3]"), Connection("Dist.M[1..3]", "Arm.M_ext[1..3]")),
        stop_time=1.0,
    )
    with Master(system, FMU_DIR) as master:
        r = master.run()
    path = r.to_csv(tmp_path / "run.csv")
    header = path.read_text().splitlines()[0].split(",")
    assert "Arm.at_limit" in header and "Dist.M[3]" in header and "Arm.limit_torque[1]" in header
    assert r["Arm.at_limit"][0] == 0.0 and r["Arm.at_limit"][-1] == 1.0
    np.testing.assert_allclose(r["Arm.q"][-1, 0], 0.1 + 50.0 / PRISMATIC_STIFFNESS, atol=1e-6)
    m = r["Dist.M"][:, 2]
    assert np.all(m[r.time < 0.2 - 1e-9] == 0.0) and np.all(m[r.time >= 0.2] == 2.0)


def test_a_start_beyond_an_end_stop_is_refused_unless_the_stops_are_off(cartesian3):
    """q0 outside [q_min, q_max] with the end stops on: refused at construction (the FMU's
    exitInitializationMode), naming the joint and its limits; with joint_limits false it is a start
    like any other."""
    q0 = [0.0, 1.5, 0.0]
    limits = {"q_min": [-1.0, -1.0, -1.0], "q_max": [1.0, 1.0, 1.0]}
    with pytest.raises(
        ValueError, match=r"q0\[2\] = 1.5 is outside the joint's limits q_min\[2\] = -1.0, q_max\[2\] = 1.0"
    ):
        ArmModel(cartesian3, {"q0": q0, **limits})
    ArmModel(cartesian3, {"q0": [0.0, 1.0, -1.0], **limits})  # on the limits: inside
    arm = ArmModel(cartesian3, {"q0": q0, "joint_limits": False, **limits})
    assert arm.q[1] == 1.5
