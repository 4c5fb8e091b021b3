"""The pose DMP: the unit-quaternion DMP (Ude et al. 2014) with the paper's coupling on the orientation.

Equations (``fmu_sources.dmp.quaternion``): tau_a deta/dt = k 2 log(g_o q^-1) - d eta + f(x) - k_c e_o,
tau_a dq/dt = 1/2 eta * q, e_o = 2 log(q_m q_r^-1) (the orientation analogue of the paper's eq. 9),
the phase of eq. (3) shared with the position DMP, one phase stop tau_a = tau (1 + exp(a_sig
(max(|e|, w_o |e_o|) - c_sig))) (eq. 8).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pinocchio as pin
import pytest

from fmu_sources import dmp
from fmu_sources.cores.controller import ControllerCore
from fmu_sources.cores.orientation_reference import ORIENTATION_STATE_SIZE
from fmu_sources.dmp import quaternion as quat
from fmu_sources.dmp.phase_stop import adaptive_tau
from plant.arm import ArmModel

H = 1e-3
WORLD = pin.LOCAL_WORLD_ALIGNED
HAND_DOWN = (0.0, 1.0, 0.0, 0.0)


def angle(a, b) -> float:
    """|2 log(a b^-1)|: the angle (rad) between two orientations."""
    return float(np.linalg.norm(quat.rotation_vector(a, b)))


def reach_demo(samples: int = 4001) -> quat.OrientationDemonstration:
    """A 1.41 rad minimum-jerk slerp from the hand pointing down, over 4 s."""
    goal = quat.multiply(quat.exp((0.3, -0.4, 0.5)), HAND_DOWN)
    return quat.minimum_jerk_slerp(HAND_DOWN, goal, 4.0, samples)


# ---- the algebra ---------------------------------------------------------------------------------------
def test_log_exp_and_matrices_agree_with_pinocchio():
    """2 log(q) is the rotation vector of q's matrix (pin.log3), exp inverts log, either sign of q."""
    rng = np.random.default_rng(0)
    for _ in range(200):
        q = quat.normalise(tuple(rng.standard_normal(4)))
        R = quat.to_matrix(q)
        expected = pin.log3(R)
        for sign in (1.0, -1.0):
            qs = tuple(sign * c for c in q)
            np.testing.assert_allclose(2.0 * np.array(quat.log(qs)), expected, atol=1e-12)
            assert angle(quat.exp(quat.log(qs)), qs) < 1e-12
        back = quat.from_matrix(R)
        assert back[0] >= 0.0 and angle(back, q) < 1e-12
        np.testing.assert_allclose(quat.to_matrix(back), R, atol=1e-12)
        r = rng.standard_normal(3)
        np.testing.assert_allclose(quat.to_matrix(quat.exp(0.5 * r)), pin.exp3(r), atol=1e-12)  # exp(dt/2 w)


def test_zero_quaternion_is_refused():
    with pytest.raises(ValueError, match="g_o must be a nonzero quaternion"):
        quat.unit_quaternion("g_o", (0.0, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="g_o must be a nonzero quaternion"):
        ControllerCore("panda", {"orientation": "dmp", "g_o": (0.0, 0.0, 0.0, 0.0)})
    with pytest.raises(ValueError, match="g_o must be a nonzero quaternion"):
        ControllerCore("panda", {"g_o": (0.0, 0.0, 0.0, 0.0)})


# ---- (a) learning and open-loop reproduction ----------------------------------------------------------
def test_quaternion_dmp_reproduces_its_demonstration_open_loop():
    """Learned as in Ude et al. 2014 (f_target = tau^2 w' + d tau w - k 2 log(g q^-1)), rolled out
    open loop (tau_a = tau) at 1 ms: within 0.5 mrad of a 1.41 rad minimum-jerk slerp (measured 0.26 mrad,
    the fit of 30 kernels), and at the goal to 0.05 mrad at t = tau (measured 0.012 mrad)."""
    demo = reach_demo()
    model = quat.learn_orientation(demo, n_kernels=30)
    rolled = quat.rollout_orientation(model, H, 4.0)
    errors = [angle(a, b) for a, b in zip(rolled, demo.q)]
    assert max(errors) < 5e-4
    assert errors[-1] < 5e-5
    assert angle(demo.q[0], demo.q[-1]) > 1.4


def test_learning_from_sampled_quaternions_with_sign_flips():
    """A curved orientation path (axis turning), sampled as quaternions with random signs (q and -q are the
    same orientation): the demonstration makes them sign-continuous, the rates come from finite differences
    of the log maps, and the DMP reproduces the path open loop to 1 mrad (measured 0.3 mrad)."""
    t = np.linspace(0.0, 3.0, 3001)
    r = t / 3.0
    m = 10 * r**3 - 15 * r**4 + 6 * r**5  # at rest at both ends
    path = [quat.multiply(quat.exp((0.6 * s * s, 0.4 * math.sin(math.pi * s), -0.3 * s)), HAND_DOWN) for s in m]
    signs = np.where(np.random.default_rng(3).random(t.size) < 0.3, -1.0, 1.0)
    demo = quat.orientation_demonstration(t, np.array(path) * signs[:, None])
    assert np.all(np.sum(demo.q[1:] * demo.q[:-1], axis=1) > 0.0)
    model = quat.learn_orientation(demo, n_kernels=40)
    rolled = quat.rollout_orientation(model, H, 3.0)
    assert max(angle(a, b) for a, b in zip(rolled, path)) < 1e-3


def test_orientation_columns_of_a_demonstration_csv(tmp_path):
    """t,x,y,z,qw,qx,qy,qz by header names: read back (normalised, sign-continuous), written by to_csv."""
    demo = reach_demo(401)
    position = dmp.minimum_jerk([0.0, 0.0, 0.0], [0.1, 0.2, 0.3], 4.0, samples=401)
    flipped = demo.q.copy()
    flipped[2::5] *= -2.0  # another scale and sign: the same orientation (the first row sets the sign)
    path = tmp_path / "pose.csv"
    np.savetxt(
        path,
        np.column_stack([position.t, position.y, flipped]),
        delimiter=",",
        header="t,x,y,z,qw,qx,qy,qz",
        comments="",
        fmt="%.17g",
    )
    back = dmp.from_csv(path)
    np.testing.assert_allclose(back.q, demo.q, atol=1e-15)
    dmp.to_csv(back, tmp_path / "again.csv")
    np.testing.assert_allclose(dmp.from_csv(tmp_path / "again.csv").q, back.q, atol=1e-15)  # renormalised
    (tmp_path / "bad.csv").write_text("t,x,y,z,qw,qx,qy\n0,0,0,0,1,0,0\n1,0,0,0,1,0,0\n")
    with pytest.raises(ValueError, match="lacks column 'qz'"):
        dmp.from_csv(tmp_path / "bad.csv")
    (tmp_path / "zero.csv").write_text("t,x,y,z,qw,qx,qy,qz\n0,0,0,0,1,0,0,0\n1,0,0,0,0,0,0,0\n")
    with pytest.raises(ValueError, match="zero.csv.*row 1 is a zero quaternion"):
        dmp.from_csv(tmp_path / "zero.csv")


# ---- the online equations, against an independent integration ----------------------------------------------
def reference_step(R, eta, R_goal, R_m, k, d, k_c, dt_scaled, substeps=100):
    """tau_a deta/dt = k log3(R_g R^T) - d eta - k_c log3(R_m R^T), dR/dt = [eta / tau_a]x R (f = 0), in rotation
    matrices (pin.log3 / pin.exp3), by Heun's method on the rotation group in small steps of the scaled time:
    an independent form of the same equations."""
    h = dt_scaled / substeps

    def accel(R, eta):
        return k * pin.log3(R_goal @ R.T) - d * eta - k_c * pin.log3(R_m @ R.T)

    for _ in range(substeps):
        k1 = accel(R, eta)
        R_pred, eta_pred = pin.exp3(h * eta) @ R, eta + h * k1
        k2 = accel(R_pred, eta_pred)
        R, eta = pin.exp3(0.5 * h * (eta + eta_pred)) @ R, eta + 0.5 * h * (k1 + k2)
    return R, eta


def test_coupled_step_is_the_written_equations():
    """Two seconds of the virtual DMP (coupling -k e_o, q_m held 0.1 rad off the start) and the desired one
    towards a goal 0.3 rad away, tau = 4 s, k = 1600, d = 80, f = 0 (zero weights): the quaternion DMP at 1 ms
    matches an independent rotation-matrix integration of the same equations at 40 us (Heun) to 2e-5 rad
    (second order: 7.9e-6, 2.0e-6, 4.9e-7 rad at 1, 0.5, 0.25 ms over 0.4 s). With q_m held and no robot the
    virtual DMP has no rest point (k 2 log(g q_r^-1) - k e_o = 0 only for q_m = g): it turns on, as eq. (9)'s y
    does for a held p; the rest point q_m = g is the closed loop's (test below)."""
    base = quat.learn_orientation(reach_demo(401), n_kernels=10)
    goal = quat.multiply(quat.exp((0.0, 0.09, 0.12)), HAND_DOWN)
    model = dataclasses.replace(base, tau=4.0, start=HAND_DOWN, goal=goal, weights=0.0 * base.weights)
    q_m = quat.multiply(quat.exp((0.05, 0.0, 0.0)), HAND_DOWN)
    ours = quat.CoupledQuaternionDmp(model, coupling=True)
    R_r = R_d = quat.to_matrix(HAND_DOWN)
    eta_r = eta_d = np.zeros(3)
    R_g, R_m = quat.to_matrix(goal), quat.to_matrix(q_m)
    worst = 0.0
    for _ in range(100):
        for _ in range(20):
            ours.measure(q_m)
            ours.step(q_m, H / model.tau, 1.0, 1.0)
        R_r, eta_r = reference_step(R_r, eta_r, R_g, R_m, 1600.0, 80.0, 1600.0, 20 * H / model.tau, 50)
        R_d, eta_d = reference_step(R_d, eta_d, R_g, R_m, 1600.0, 80.0, 0.0, 20 * H / model.tau, 50)
        worst = max(worst, angle(ours.q_r, quat.from_matrix(R_r)), angle(ours.q_d, quat.from_matrix(R_d)))
    assert worst < 2e-5
    np.testing.assert_allclose(ours.eta, eta_r, atol=1e-4)
    assert angle(ours.q_d, goal) < 1e-7  # 0.3 rad * exp(-20) (1 + 20): critically damped, sqrt(k) / tau = 10 / s


def test_conventional_virtual_is_the_desired_dmp():
    """coupling false: k_c = 0, q_r = q_d exactly whatever q_m (the conventional scheme)."""
    model = quat.learn_orientation(reach_demo(401))
    ori = quat.CoupledQuaternionDmp(model, coupling=False)
    rng = np.random.default_rng(5)
    x = 1.0
    for _ in range(2000):
        q_m = quat.normalise(tuple(np.array(ori.q_r) + 0.1 * rng.standard_normal(4)))
        ori.measure(q_m)
        x *= math.exp(-4.0 * H / 4.0)
        ori.step(q_m, H / 4.0, x, x)
        assert ori.q_r == ori.q_d and ori.eta == ori.eta_d


# ---- (b) unit norm ------------------------------------------------------------------------------------------
def test_quaternions_stay_on_the_unit_sphere_over_1e5_steps():
    """10^5 coupled steps with noise (1 deg rms) on the measured orientation: ||q_r| - 1| and ||q_d| - 1| stay
    below 1e-12 (the exponential-map update, renormalised), and |e_o| <= pi (the shortest rotation)."""
    model = quat.learn_orientation(reach_demo(401), tau=40.0)  # 10^5 steps of 0.4 ms: the whole motion and rest
    ori = quat.CoupledQuaternionDmp(model, coupling=True)
    rng = np.random.default_rng(7)
    x, dt = 1.0, 4e-4
    worst, largest_error = 0.0, 0.0
    for _ in range(100_000):
        noise = tuple(0.5 * math.radians(1.0) * rng.standard_normal(3))
        q_m = quat.multiply(quat.exp(noise), ori.q_r)
        ori.measure(q_m)
        largest_error = max(largest_error, ori.error_norm)
        x *= math.exp(-4.0 * dt / 40.0)
        ori.step(q_m, dt / 40.0, x, x)
        worst = max(worst, abs(math.fsum(c * c for c in ori.q_r) - 1.0), abs(math.fsum(c * c for c in ori.q_d) - 1.0))
    assert worst < 1e-12
    assert largest_error <= math.pi
    assert angle(ori.q_d, model.goal) < 1e-6


# ---- goal filter ---------------------------------------------------------------------------------------------
def test_goal_filter_on_the_sphere():
    """d g_o/dt = 1/2 (alpha_g 2 log(g_t g_o^-1)) * g_o: along the geodesic, the angle decays as exp(-alpha_g t)
    (exact for any dt), unit norm kept; a goal changed online moves the DMP's rest point."""
    start = HAND_DOWN
    target = quat.multiply(quat.exp((0.0, 0.0, 0.6)), start)  # 1.2 rad about z
    alpha_g, dt = 2.0, 1e-3
    g = start
    axis = np.array(quat.log(quat.multiply(target, quat.conjugate(start))))
    axis /= np.linalg.norm(axis)
    for i in range(1, 1001):
        g = quat.goal_filter_step(g, target, alpha_g, dt)
        assert angle(target, g) == pytest.approx(1.2 * math.exp(-alpha_g * i * dt), abs=1e-12)
        r = np.array(quat.log(quat.multiply(g, quat.conjugate(start))))
        np.testing.assert_allclose(np.cross(r, axis), 0.0, atol=1e-12)  # on the geodesic
        assert abs(sum(c * c for c in g) - 1.0) < 1e-15
    coarse = quat.goal_filter_step(start, target, alpha_g, 0.5)  # one large step: exact too
    assert angle(target, coarse) == pytest.approx(1.2 * math.exp(-1.0), abs=1e-12)

    model = quat.learn_orientation(reach_demo(401), n_kernels=10)
    ori = quat.CoupledQuaternionDmp(model.with_goal(start).with_start(start), coupling=True)
    x = 1.0
    for _ in range(8000):
        ori.approach_goal(target, alpha_g, H)
        ori.measure(ori.q_r)
        x *= math.exp(-4.0 * H / model.tau)
        ori.step(ori.q_r, H / model.tau, x, x)
    assert angle(ori.model.goal, target) < 1e-6
    assert angle(ori.q_d, target) < 1e-3


# ---- (d) phase stop on the orientation error alone ---------------------------------------------------------
def test_phase_stops_on_an_orientation_error_alone():
    """Position error zero, orientation error |e_o| = 1 rad > c_sig / w_o = 0.05 / 0.1 = 0.5 rad: tau_a =
    tau (1 + exp(a_sig (w_o |e_o| - c_sig))) = 7e10 tau (eq. 8 on max(|e|, w_o |e_o|)) and the phase freezes;
    the same controller with 0.3 rad (below the centre) runs at tau_a = tau (1 + 4.5e-5)."""
    robot = "panda"
    arm = ArmModel(robot)
    n = arm.n
    ya = np.zeros(2 * n + 6)
    arm.outputs(0.0, np.zeros(n + 3), ya)
    u = ya[: 2 * n].copy()
    results = {}
    for tilt in (1.0, 0.3):
        core = ControllerCore(robot, {"orientation": "dmp", "c_sig": 0.05, "a_sig": 500.0})
        y = np.zeros(n + 24)
        core.outputs(0.0, u, y)
        core.step(0.0, H, u)  # latch start p and q_0 at home
        q_r = core.pose.dmp.q_r
        # the same p, the hand turned about its own x axis: only the orientation error
        turned = quat.multiply(quat.exp((0.5 * tilt, 0.0, 0.0)), q_r)
        core.pose.dmp.measure(turned)
        core.dmp.stop_error = core.pose.error_scale * core.pose.dmp.error_norm
        core.dmp.evaluate(core.dmp.y)
        assert np.array_equal(core.dmp.e, np.zeros(3))
        expected = adaptive_tau(core.dmp.model.tau, 0.1 * tilt, 500.0, 0.05)
        assert core.dmp.tau_a == pytest.approx(expected, rel=1e-12)
        s0 = core.dmp.phase
        for _ in range(500):
            core.dmp.evaluate(core.dmp.y)
            core.reference.advance(core.dmp.y.copy(), H)
        results[tilt] = (core.dmp.tau_a / core.dmp.model.tau, (s0 - core.dmp.phase) / s0)
    ratio, change = results[1.0]
    assert ratio > 1e10 and change < 1e-10  # stopped: 0.5 s * alpha_s / tau_a = 2.8e-12
    ratio, change = results[0.3]
    assert ratio < 1.0 + 1e-4 and change > 0.1  # running


def test_controller_phase_stop_from_a_turned_hand():
    """Through the controller core's outputs: a measured posture whose hand is turned 1 rad about the flange axis
    (joint 7 moved; the position error stays below 1 mm) stops the phase, tau_a > 1e10 tau."""
    core = ControllerCore("panda", {"orientation": "dmp"})
    arm = ArmModel("panda")
    n = arm.n
    q = arm.q.copy()
    y = np.zeros(n + 24)
    u = np.concatenate([q, np.zeros(n)])
    core.outputs(0.0, u, y)
    core.step(0.0, H, u)
    turned = q.copy()
    turned[6] += 1.0  # the Panda's last joint turns the hand about the flange axis
    u = np.concatenate([turned, np.zeros(n)])
    core.outputs(H, u, y)
    assert np.linalg.norm(y[n + 12 : n + 15]) < 1e-3  # |e| (position) stays far below c_sig
    assert np.linalg.norm(y[n + 21 : n + 24]) == pytest.approx(1.0, abs=1e-9)
    assert y[n + 16] > 1e10 * core.dmp.model.tau


# ---- (c) closed loop under a constant disturbance moment ---------------------------------------------------
def run_disturbed(params: dict, moment: float, duration: float) -> tuple[np.ndarray, ControllerCore]:
    """ControllerCore + plant.arm.ArmModel (panda), a constant moment ``moment`` (N.m) about the tool axis applied
    through the joint torque tau_dist = J_w^T M (M = R e_z moment, held over each 1 ms step). Returns the last
    controller outputs and the core."""
    core = ControllerCore("panda", params)
    arm = ArmModel("panda")
    n = arm.n
    model, data, fid = arm.robot.model, arm.robot.model.createData(), arm.robot.end_effector_id
    ua, ya, y = np.zeros(n + 3), np.zeros(2 * n + 6), np.zeros(n + 24)
    for k in range(int(round(duration / H))):
        arm.outputs(k * H, ua, ya)
        u = ya[: 2 * n].copy()
        core.outputs(k * H, u, y)
        core.step(k * H, H, u)
        J = pin.computeFrameJacobian(model, data, u[:n], fid, WORLD)
        tool_axis = data.oMf[fid].rotation[:, 2]
        ua[:n] = y[:n] + J[3:].T @ (moment * tool_axis)
        arm.step(k * H, H, ua)
    return y, core


def hand_quaternion(core: ControllerCore, q: np.ndarray):
    p, R = core.law.kin.pose(q)
    return quat.from_matrix(R)


@pytest.mark.parametrize("law", ["jacobian_transpose", "inverse_dynamics"])
def test_coupled_orientation_rejects_a_constant_moment_the_conventional_keeps_d_over_k(law):
    """M = 2 N.m about the tool axis, K_o = 50 N.m/rad, a 0.3 rad turn about world z (g_o) over tau = 10 s, 14 s:
    conventional (q_r = q_d): at rest the law balances M with K_o |e_o|, an offset D / K_o = 0.04 rad from the goal;
    coupled (-k e_o in the virtual DMP): 2 log(g q_r^-1) = e_o = 2 log(q q_r^-1) at rest, so q -> g (measured
    below 0.1 mrad), with the same |e_o| = D / K_o to the virtual reference q_r."""
    g_o = quat.exp((0.0, 0.0, 0.15))
    base = {"orientation": "dmp", "g_o": g_o, "law": law}
    final = {}
    for coupling in (True, False):
        y, core = run_disturbed({**base, "coupling": coupling}, 2.0, 14.0)
        q_hand = quat.from_matrix(core.law.kin.R)
        final[coupling] = (angle(q_hand, core.pose.dmp.model.goal), float(np.linalg.norm(y[-3:])))
        assert angle(core.pose.dmp.model.goal, quat.multiply(g_o, core.pose.start)) < 1e-12
    to_goal, e_o = final[False]
    assert to_goal == pytest.approx(2.0 / 50.0, rel=0.02)
    to_goal, e_o = final[True]
    assert to_goal < 1e-3
    assert e_o == pytest.approx(2.0 / 50.0, rel=0.02)


def test_hold_keeps_the_offset_and_reports_the_held_orientation():
    """orientation = hold (default): q_r is the held start orientation, e_o = 2 log(q q_r^-1) with |e_o| -> D / K_o."""
    y, core = run_disturbed({}, 2.0, 3.0)
    n = core.n
    assert angle(tuple(y[n + 17 : n + 21]), quat.from_matrix(core.law.R0)) < 1e-12
    assert np.linalg.norm(y[n + 21 : n + 24]) == pytest.approx(2.0 / 50.0, rel=0.02)


# ---- the controller: defaults, cartesian3, state ----------------------------------------------------------
def test_dmp_on_cartesian3_is_an_error():
    with pytest.raises(ValueError, match="orientation = 'dmp' needs a robot with an orientation"):
        ControllerCore("cartesian3", {"orientation": "dmp"})
    core = ControllerCore("cartesian3", {})
    y = np.zeros(3 + 24)
    core.outputs(0.0, np.zeros(6), y)
    assert np.array_equal(y[-7:], [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # hold: identity, no error


def test_without_disturbance_the_pose_dmp_turns_the_hand_to_its_goal():
    """No disturbance, a 0.3 rad turn: the hand ends at g_o * q_0 (within 2 mrad after 14 s), the position
    reaches g as under hold (same position DMP, same phase)."""
    g_o = quat.exp((0.0, 0.0, 0.15))
    y, core = run_disturbed({"orientation": "dmp", "g_o": g_o}, 0.0, 14.0)
    assert angle(quat.from_matrix(core.law.kin.R), core.pose.dmp.model.goal) < 2e-3
    assert np.linalg.norm(y[core.n : core.n + 3] - core.reference.config.g) < 2e-3


def test_state_round_trip_is_bit_exact():
    """get_state / set_state carry the quaternion DMPs, q_0 and the goal: a rollback replays bit for bit."""
    params = {"orientation": "dmp", "g_o": quat.exp((0.0, 0.1, 0.15))}
    core = ControllerCore("panda", params)
    arm = ArmModel("panda")
    n = arm.n
    rng = np.random.default_rng(11)
    qs = [arm.q + 0.01 * rng.standard_normal(n) * min(i, 1) for i in range(300)]
    y = np.zeros(n + 24)
    saved = None
    outs = []
    for i, q in enumerate(qs):
        u = np.concatenate([q, np.zeros(n)])
        if i == 150:
            saved = core.get_state()
        core.outputs(i * H, u, y)
        outs.append(y.copy())
        core.step(i * H, H, u)
    assert len(saved) == len(ControllerCore("panda", {}).get_state()) + ORIENTATION_STATE_SIZE
    other = ControllerCore("panda", params)
    other.set_state(saved)
    for i, q in enumerate(qs[150:], start=150):
        u = np.concatenate([q, np.zeros(n)])
        other.outputs(i * H, u, y)
        assert np.array_equal(y, outs[i]), i
        other.step(i * H, H, u)
    # a rollback on the same instance, then a step at the q of its last outputs(): nothing stale is reused
    fresh = ControllerCore("panda", params)
    fresh.set_state(saved)
    core.set_state(saved)
    u = np.concatenate([qs[-1], np.zeros(n)])
    for c in (core, fresh):
        c.step(150 * H, H, u)
    assert core.get_state() == fresh.get_state()


def test_controller_learns_the_orientation_of_its_demo_file(tmp_path):
    """demo_file with qw,qx,qy,qz: the orientation DMP is learned from those columns at the file's duration and
    scaled to tau (the weights stay); a file without them, or none, gives the synthetic minimum-jerk slerp to g_o."""
    demo = reach_demo(801)
    position = dmp.minimum_jerk([0.3, 0.0, 0.5], [0.5, -0.1, 0.55], 4.0, samples=801)
    with_q = tmp_path / "pose.csv"
    dmp.to_csv(dmp.from_arrays(position.t, position.y, q=demo.q), with_q)
    core = ControllerCore("panda", {"orientation": "dmp", "demo_file": str(with_q)})
    expected = quat.learn_orientation(quat.orientation_demonstration(demo.t, dmp.from_csv(with_q).q), n_kernels=30)
    np.testing.assert_array_equal(core.pose._base.weights, expected.weights)
    assert core.pose._base.tau == 10.0  # the Panda's tau_dmp
    without_q = tmp_path / "position.csv"
    dmp.to_csv(position, without_q)
    g_o = quat.exp((0.0, 0.0, 0.15))
    for demo_file in (str(without_q), ""):
        core = ControllerCore("panda", {"orientation": "dmp", "demo_file": demo_file, "g_o": g_o})
        slerp = quat.minimum_jerk_slerp(quat.IDENTITY, g_o, 10.0, 2001)
        np.testing.assert_array_equal(core.pose._base.weights, quat.learn_orientation(slerp, tau=10.0).weights)


def test_bad_orientation_parameters_are_named():
    with pytest.raises(ValueError, match="orientation"):
        ControllerCore("panda", {"orientation": "track"})
    with pytest.raises(ValueError, match="orientation_error_scale"):
        ControllerCore("panda", {"orientation": "dmp", "orientation_error_scale": -1.0})
    with pytest.raises(ValueError, match="g_o"):
        ControllerCore("panda", {"orientation": "dmp", "g_o": (1.0, 0.0, 0.0)})


# ---- through the built FMUs -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def fmu_paths():
    from tests.fmu_fixtures import build_all

    return build_all()


def test_controller_fmu_with_the_pose_dmp_equals_the_core(fmu_paths):
    """CoupledDmpController_panda with orientation = dmp, driven by a joint signal through fmpy: every output,
    q_r and e_o included, equals the core's to 1e-9."""
    from co_sim.export.crosscheck import q_signal
    from co_sim.simulation.fmu_instance import ExtractedFmu
    from tests.fmu_fixtures import run_fmu

    model, signal = q_signal("panda")
    params = {"orientation": "dmp", "g_o": [0.9887710779360422, 0.0, 0.0, 0.14943813247359922]}
    outputs = ("tau[1..7]", "p", "v", "y", "y_d", "e", "s", "tau_a", "q_r", "e_o")
    fmu = ExtractedFmu(fmu_paths["CoupledDmpController_panda"])
    try:
        out = run_fmu(fmu, params, ("q", "qd"), outputs, signal, 600)
    finally:
        fmu.cleanup()
    core = ControllerCore(model, {**params, "g_o": np.array(params["g_o"])})
    ref = np.zeros((600, model.nq + 24))
    for i in range(600):
        u = signal(i * H)
        core.outputs(i * H, u, ref[i])
        core.step(i * H, H, u)
    assert np.abs(out - ref).max() < 1e-9
    assert np.abs(ref[:, -3:]).max() > 1e-3  # the signal turned the hand away from q_r


PANDA_Q0 = [0.1286, -1.2398, 0.153, -2.9475, 0.1461, 1.7099, 0.9437]  # the Sec. V scenarios' start


def panda_system(controller: dict, stop_time: float):
    from co_sim.simulation.system import Component, Connection, System

    return System(
        components=(
            Component("Arm", "Arm_panda", {"q0": PANDA_Q0}),
            Component("Controller", "CoupledDmpController_panda", controller),
        ),
        connections=(
            Connection("Arm.q[1..7]", "Controller.q[1..7]"),
            Connection("Arm.qd[1..7]", "Controller.qd[1..7]"),
            Connection("Controller.tau[1..7]", "Arm.tau[1..7]"),
        ),
        stop_time=stop_time,
        step_size=0.002,
    )


def test_master_runs_the_pose_dmp_to_its_goal_orientation(fmu_paths):
    """The co-simulation master on the built FMUs (Arm_panda + controller, 500 Hz as Sec. V): with
    orientation = dmp and g_o a 0.3 rad turn about world z, q_r ends at g_o * q_0 and the hand on it (|e_o| below
    1 mrad), q_r stays a unit quaternion, and the position reaches g as under hold."""
    from co_sim.simulation.master import simulate
    from tests.fmu_fixtures import FMU_DIR

    g_o = [math.cos(0.15), 0.0, 0.0, math.sin(0.15)]
    results = simulate(panda_system({"orientation": "dmp", "g_o": g_o}, 14.0), FMU_DIR)
    q_r, e_o = results["Controller.q_r"], results["Controller.e_o"]
    np.testing.assert_allclose(np.linalg.norm(q_r, axis=1), 1.0, atol=1e-12)
    start = tuple(q_r[0])
    assert angle(tuple(q_r[-1]), quat.multiply(tuple(g_o), start)) < 1e-3
    assert np.linalg.norm(e_o[-1]) < 1e-3
    held = simulate(panda_system({}, 14.0), FMU_DIR)
    assert np.linalg.norm(results["Arm.p"][-1] - held["Arm.p"][-1]) < 2e-3
    assert np.abs(held["Controller.q_r"] - held["Controller.q_r"][0]).max() == 0.0  # hold: q_r is the held R0


def test_arm_fmu_moment_input_coupled_converges_conventional_keeps_d_over_k(fmu_paths):
    """Arm_panda's external moment input M_ext (world axes) at 2 N.m about the tool axis of the start posture,
    orientation = dmp with g_o = identity (the hand keeps its start orientation, so the moment stays about the
    tool axis): coupled, the hand returns to q_0 (below 1 mrad); conventional, it keeps D / K_o = 0.04 rad."""
    names = [d.name for d in ArmModel.declarations("panda")]
    if "M_ext" not in names:
        pytest.skip("the Arm FMU has no external moment input M_ext yet")
    from co_sim.simulation.fmu_instance import ExtractedFmu, FmuInstance

    arm_fmu = ExtractedFmu(fmu_paths["Arm_panda"])
    ctrl_fmu = ExtractedFmu(fmu_paths["CoupledDmpController_panda"])
    try:
        final = {}
        for coupling in (True, False):
            arm, ctrl = FmuInstance(arm_fmu, "arm"), FmuInstance(ctrl_fmu, "ctrl")
            try:
                arm.initialize({"q0": PANDA_Q0})
                ctrl.initialize({"orientation": "dmp", "coupling": coupling})
                arm_out, arm_tau, arm_moment = arm.port("q", "qd"), arm.port("tau"), arm.port("M_ext")
                ctrl_in, ctrl_out = ctrl.port("q", "qd"), ctrl.port("tau", "q_r", "e_o")
                start = None
                for _ in range(10000):
                    ctrl_in.set(arm_out.get())
                    values = ctrl_out.get()
                    if start is None:
                        start = tuple(values[7:11])  # q_r = q_0 before the motion
                        arm_moment.set(2.0 * quat.to_matrix(start)[:, 2])
                    arm_tau.set(values[:7])
                    ctrl.step(H)
                    arm.step(H)
                e_o = values[-3:]
                hand = quat.multiply(quat.exp(tuple(0.5 * e_o)), tuple(values[7:11]))  # q = exp(e_o / 2) q_r
                final[coupling] = angle(hand, start), float(np.linalg.norm(e_o))
            finally:
                arm.free()
                ctrl.free()
        assert final[False][0] == pytest.approx(2.0 / 50.0, rel=0.03)  # conventional: the hand off q_0 by D / K_o
        assert final[True][0] < 1e-3  # coupled: back at q_0
        assert final[True][1] == pytest.approx(2.0 / 50.0, rel=0.03)  # |e_o| to the displaced virtual q_r
    finally:
        arm_fmu.cleanup()
        ctrl_fmu.cleanup()
