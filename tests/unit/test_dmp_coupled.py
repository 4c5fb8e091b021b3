"""The online desired + virtual DMPs: eqs. (3), (4), (5), (8), (9) and phase stopping."""

import math

import numpy as np
import pytest

from co_sim.paper.ideal_robot import TargetImpedanceRobot
from fmu_sources import dmp
from tests.conftest import GOAL, P0, TAU


def paper_rhs(state, s, p, model, coupled, tau_a):
    """d/dt of (y_d, z_d, y, z) written term by term as in eqs. (4), (8), (9), at phase s."""
    y_d, z_d, y, z = state[0:3], state[3:6], state[6:9], state[9:12]
    k, d, g, y0 = model.k, model.d, model.goal, model.start
    psi = np.exp(-model.widths * (s - model.centers) ** 2)  # eq. (4) kernels
    f = (model.weights @ psi) / psi.sum() * s  # eq. (4)
    e = p - y if coupled else p - y_d
    dz_d = (k * (g - y_d) - d * z_d - k * (g - y0) * s + k * f) / tau_a  # eq. (8)
    coupling = -k * e if coupled else -k * (p - y_d) * 0.0
    dz = (k * (g - y) - d * z - k * (g - y0) * s + coupling + k * f) / tau_a  # eq. (9)
    if not coupled:
        dz = dz_d
    return np.concatenate([z_d / tau_a, dz_d, z / tau_a, dz])


def paper_rk4_step(state, s, p, dt, model, a_sig, c_sig, coupled):
    """Stage-by-stage RK4 with p and tau_a (eq. 8, third line) held over the step.

    The phase follows eq. (3) exactly over the step, s(t) = s0 exp(-alpha_s t / tau_a).
    """
    y = state[6:9] if coupled else state[0:3]
    tau_a = model.tau * (1 + math.exp(a_sig * (np.linalg.norm(p - y) - c_sig)))

    def f(x, t):
        return paper_rhs(x, s * math.exp(-model.alpha_s * t / tau_a), p, model, coupled, tau_a)

    k1 = f(state, 0.0)
    k2 = f(state + 0.5 * dt * k1, 0.5 * dt)
    k3 = f(state + 0.5 * dt * k2, 0.5 * dt)
    k4 = f(state + dt * k3, dt)
    return state + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), s * math.exp(-model.alpha_s * dt / tau_a)


def test_step_after_evaluate_uses_the_error_at_its_own_p(bio_model):
    """step(p) reuses evaluate()'s tau_a (eq. 8) only for the same p and state: after evaluate(p1),
    step(p2) equals a step(p2) with no evaluate, and evaluate(p) + step(p) equals step(p) alone."""
    a_sig, c_sig = 300.0, 0.13
    near, far = P0 + 0.01, P0 + np.array([0.2, 0.0, 0.0])  # far: past c_sig, tau_a much larger
    for first, then in ((near, far), (far, near), (far, far)):
        plain = dmp.CoupledDmp(bio_model, a_sig=a_sig, c_sig=c_sig)
        evaluated = dmp.CoupledDmp(bio_model, a_sig=a_sig, c_sig=c_sig)
        for _ in range(50):
            plain.step(then, 1e-3)
            evaluated.evaluate(first)
            evaluated.step(then, 1e-3)
            assert np.array_equal(evaluated.state, plain.state)


@pytest.mark.parametrize("coupled", [True, False])
def test_online_step_is_rk4_of_eqs_8_and_9(bio_model, coupled):
    a_sig, c_sig = 300.0, 0.13
    ref = dmp.CoupledDmp(bio_model, a_sig=a_sig, c_sig=c_sig, coupling=coupled)
    state, s = np.concatenate([P0, np.zeros(3), P0, np.zeros(3)]), 1.0
    rng = np.random.default_rng(0)
    for i in range(3000):
        p = (ref.y if coupled else ref.y_d) + 0.05 * rng.standard_normal(3) * (i % 7 == 0)
        p = p + np.array([0.12, 0.0, 0.0]) * (1000 <= i < 1200)  # a push past c_sig: phase stop
        state, s = paper_rk4_step(state, s, p, 1e-3, bio_model, a_sig, c_sig, coupled)
        ref.step(p, 1e-3)
        ours = np.concatenate([ref.y_d, ref.z_d, ref.y, ref.z])
        assert np.allclose(ours, state, rtol=1e-10, atol=1e-12), i
        assert ref.phase == pytest.approx(s, rel=1e-13)


def test_adaptive_tau_eq8():
    tau, a, c = 4.0, 300.0, 0.13
    assert dmp.adaptive_tau(tau, c, a, c) == pytest.approx(2 * tau)
    assert dmp.adaptive_tau(tau, 0.0, a, c) == pytest.approx(tau * (1 + math.exp(-a * c)))
    assert dmp.adaptive_tau(tau, 0.2, a, c) == pytest.approx(tau * (1 + math.exp(a * 0.07)))


def test_phase_stop_stays_finite_for_any_error(bio_model):
    with np.errstate(over="raise", invalid="raise", divide="raise"):
        tau_a = dmp.adaptive_tau(4.0, 10.0, 500.0, 0.05)
        assert math.isfinite(tau_a) and tau_a > 1e200
        ref = dmp.CoupledDmp(bio_model, a_sig=500.0, c_sig=0.05)
        far = P0 + np.array([10.0, 0.0, 0.0])
        s0 = ref.phase
        for _ in range(1000):
            ref.evaluate(far)
            ref.step(far, 1e-3)
        assert np.all(np.isfinite(ref.state)) and math.isfinite(ref.tau_a)
        assert ref.phase == s0
    with pytest.raises(ValueError, match="finite"):
        ref.step(np.array([np.nan, 0.0, 0.0]), 1e-3)


def test_phase_frozen_while_error_exceeds_c_sig_then_resumes(bio_model):
    ref = dmp.CoupledDmp(bio_model, a_sig=300.0, c_sig=0.13)
    dt = 1e-3
    for _ in range(1000):  # 1 s of perfect tracking
        ref.step(ref.y.copy(), dt)
    held = ref.y + np.array([0.0, 0.0, -(0.13 + 0.1)])  # the robot is held 0.23 m away
    s_before = ref.phase
    for _ in range(3000):
        ref.evaluate(held)
        assert ref.error_norm > 0.13
        ref.step(held, dt)
    assert abs(ref.phase - s_before) / 3.0 < 1e-9  # per second
    for _ in range(int(3 * TAU / dt)):  # released: the robot follows again
        ref.step(ref.y.copy(), dt)
    assert ref.phase < 1e-3
    assert np.linalg.norm(ref.y_d - GOAL) < 1e-4


def test_rollouts_at_1_2_and_5_ms_agree_to_fourth_order(bio_model):
    """RK4's global error ~ C h^4: with omega = sqrt(k)/tau = 10 rad/s, (omega h)^4 = 6e-6 at 5 ms.

    We measured 5e-12 m (2 ms) and 2.4e-10 m (5 ms) against 1 ms; the tolerance 1e-8 m leaves a
    factor 40, and the ratio of the two differences must show the fourth order, (5/2)^4 ~ 39.
    """
    runs = {dt: dmp.rollout(bio_model, 8.0, dt) for dt in (1e-3, 2e-3, 5e-3)}
    diff = {dt: np.abs(runs[dt].y_d - runs[1e-3].y_d[:: round(dt / 1e-3)]).max() for dt in (2e-3, 5e-3)}
    assert diff[5e-3] < 1e-8
    assert 39 / 2 < diff[5e-3] / diff[2e-3] < 39 * 2


def run_section_3a(model, force, coupled, duration=12.0, dt=1e-3, k_d=100.0):
    ref = dmp.CoupledDmp(model, coupling=coupled)
    robot = TargetImpedanceRobot(model.start, d_d=[2 * math.sqrt(k_d)] * 3, k_d=[k_d] * 3)
    n = int(round(duration / dt))
    log = {"t": np.arange(n + 1) * dt, "e": [], "e_r": [], "e_t": []}
    for i in range(n + 1):
        ref.evaluate(robot.p)
        log["e"].append(robot.p - ref.y)
        log["e_r"].append(ref.y - ref.y_d)
        log["e_t"].append(robot.p - ref.y_d)
        y, yd, ydd = ref.y.copy(), ref.y_dot.copy(), ref.y_ddot.copy()
        ref.step(robot.p, dt)
        robot.step(dt, y, yd, ydd, force(i * dt))
    return {k: np.asarray(v) for k, v in log.items()}


def test_constant_input_section_3a(bio_model):
    """e -> K_d^-1 F, e_r -> -K_d^-1 F, so p -> y_d (paper Sec. III-A, constant input)."""
    F = np.array([0.4, 0.4, 1.0])
    log = run_section_3a(bio_model, lambda t: F, coupled=True)
    assert np.allclose(log["e"][-1], F / 100.0, atol=1e-5)
    assert np.allclose(log["e_r"][-1], -F / 100.0, atol=1e-5)
    assert np.linalg.norm(log["e_t"][-1]) < 1e-4


def test_periodic_input_section_3a(bio_model):
    """With omega << omega_n1, omega_n2 the tracking error is a small fraction of conventional.

    From (17): e_t = e + e_r = e (1 - G2(jw)), G2 = wn2^2 / (wn2^2 - w^2 + 2 j wn2 w) (zeta = 1),
    so |e_t| / |e| = |1 - G2| ~ 2 w / wn2 = 0.157 for the paper's w = 0.785, wn2 = 10.
    """
    w, amp = 0.785, np.array([0.2, 0.2, 0.8])
    force = lambda t: amp * np.sin(w * t)  # noqa: E731
    prop = run_section_3a(bio_model, force, coupled=True, duration=30.0)
    conv = run_section_3a(bio_model, force, coupled=False, duration=30.0)
    late = prop["t"] > 15.0
    ratio = np.abs(prop["e_t"][late]).max() / np.abs(conv["e_t"][late]).max()
    wn2 = math.sqrt(bio_model.k) / bio_model.tau
    g2 = wn2**2 / (wn2**2 - w**2 + 2j * wn2 * w)
    assert ratio < 0.25
    assert ratio == pytest.approx(abs(1 - g2), rel=0.1)


def test_target_impedance_robot_realises_eq_10():
    """Step of F on a robot at rest on a fixed reference: e(inf) = F / K_d, critically damped."""
    robot = TargetImpedanceRobot(np.zeros(3))
    F = np.array([1.0, -2.0, 0.5])
    zeros = np.zeros(3)
    t_end = 1.0
    for _ in range(1000):
        robot.step(1e-3, zeros, zeros, zeros, F)
    wn = 10.0  # sqrt(K_d / Lambda_d); D_d = 20 = 2 wn: critical damping
    expected = F / 100.0 * (1 - (1 + wn * t_end) * math.exp(-wn * t_end))
    assert np.allclose(robot.p, expected, atol=1e-10)


def test_online_step_is_rk4_of_the_classic_dmp(demo):
    """tau dz = alpha_z (beta_z (g - y) - z) + u(x) (g - y0) phi(x), linear clock (Ijspeert et al. 2013)."""
    model = dmp.learn(demo, n_kernels=30, formulation="classic", canonical_clock="linear")
    ref = dmp.CoupledDmp(model, coupling=False, phase_stop=False)
    a_u = -math.log(0.05)
    k, d, g, y0, tau = model.k, model.d, model.goal, model.start, model.tau

    def rhs(state, x):
        y, z = state[:3], state[3:]
        psi = np.exp(-model.widths * (x - model.centers) ** 2)
        phi = model.weights @ psi / psi.sum()
        dz = (d * ((k / d) * (g - y) - z) + math.exp(-a_u * x) * (g - y0) * phi) / tau
        return np.concatenate([z / tau, dz])

    state, x, dt = np.concatenate([y0, np.zeros(3)]), 0.0, 2e-3
    for _ in range(3000):
        k1 = rhs(state, x)
        k2 = rhs(state + 0.5 * dt * k1, x + 0.5 * dt / tau)
        k3 = rhs(state + 0.5 * dt * k2, x + 0.5 * dt / tau)
        k4 = rhs(state + dt * k3, x + dt / tau)
        state = state + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        x += dt / tau
        ref.step(ref.y.copy(), dt)
        assert np.allclose(np.concatenate([ref.y_d, ref.z_d]), state, rtol=1e-10, atol=1e-12)
        assert ref.phase == pytest.approx(x, rel=1e-12)


@pytest.mark.parametrize("clock", ["exponential", "linear"])
def test_stage_phases_are_the_exact_phase_solution_and_gating(clock):
    """The phase at the RK4 stages of one step: eq. (3) (or the linear clock) solved exactly, and u(x)."""
    canonical = dmp.make_canonical(clock, alpha_s=4.0)
    rng = np.random.default_rng(3)
    for x, delta in zip(rng.uniform(0.0, 1.2, 50), 10.0 ** rng.uniform(-12, -1, 50)):
        x_mid, x_end, u_mid, u_end = canonical.stage_phases(float(x), float(delta))
        assert (x_mid, x_end) == (canonical.advance(x, 0.5 * delta), canonical.advance(x, delta))
        assert (u_mid, u_end) == (canonical.gating(x_mid), canonical.gating(x_end))
        if clock == "exponential":
            assert x_end == pytest.approx(x * math.exp(-4.0 * delta), rel=1e-15)
        else:
            assert x_end == pytest.approx(x + delta, rel=1e-15)
