"""Learning and reproduction: eqs. (3)-(5), (15), LWR and least squares."""

import numpy as np
import pytest

from fmu_sources import dmp
from tests.conftest import GOAL, P0, TAU

VARIANTS = [("bio", "exponential"), ("classic", "linear")]


def reproduce(model, duration, dt=1e-3):
    return dmp.rollout(model, duration, dt)


@pytest.mark.parametrize("formulation,clock", VARIANTS)
def test_minimum_jerk_reproduced_within_1mm_with_30_kernels(demo, formulation, clock):
    model = dmp.learn(demo, n_kernels=30, formulation=formulation, canonical_clock=clock)
    run = reproduce(model, TAU)
    assert np.abs(run.y_d - demo.y).max() < 1e-3


@pytest.mark.parametrize("formulation,clock", VARIANTS)
def test_converges_to_goal(demo, formulation, clock):
    model = dmp.learn(demo, n_kernels=30, formulation=formulation, canonical_clock=clock)
    run = reproduce(model, 3 * TAU)
    assert np.linalg.norm(run.y_d[-1] - GOAL) < 1e-5
    assert np.linalg.norm(run.y_dot[-1]) < 1e-5


def test_lwr_recovers_a_constant_forcing_exactly(bio_model):
    """Per-kernel LWR of a demo whose phi is constant returns that constant in every kernel."""
    w = np.array([0.3, -0.1, 0.05])
    model = dmp.DmpModel(**{**bio_model.__dict__, "weights": np.repeat(w[:, None], 30, axis=1)})
    run = reproduce(model, TAU, dt=1e-3)
    demo = dmp.from_arrays(run.t, run.y_d, run.y_dot, run.y_ddot)
    learned = dmp.learn(demo, n_kernels=30, regression="lwr", goal=model.goal)
    assert np.allclose(learned.weights, w[:, None], atol=1e-9)


def test_least_squares_recovers_the_weights_of_a_dmp_generated_demo(bio_model):
    run = reproduce(bio_model, TAU, dt=1e-3)
    demo = dmp.from_arrays(run.t, run.y_d, run.y_dot, run.y_ddot)
    learned = dmp.learn(demo, n_kernels=30, goal=bio_model.goal)
    scale = np.abs(bio_model.weights).max()
    assert np.abs(learned.weights - bio_model.weights).max() < 1e-9 * scale


def test_lwr_is_millimetre_accurate_but_not_sub_millimetre(demo):
    """Documents why least squares is the default: LWR's blend of local constants."""
    model = dmp.learn(demo, n_kernels=30, regression="lwr")
    err = np.abs(reproduce(model, TAU).y_d - demo.y).max()
    assert 1e-3 < err < 2e-2


def test_forcing_target_of_eq15_is_what_least_squares_fits(demo, bio_model):
    """The drive of the learned bio DMP matches eq. (15)'s requirement along the demo."""
    x = bio_model.canonical().at(demo.t / TAU)
    tau, k, d = bio_model.tau, bio_model.k, bio_model.d
    # eq. (15): k f(s) = tau^2 ydd + tau d yd - k (g - y) + k (g - y0) s
    kf_target = tau**2 * demo.ydd + tau * d * demo.yd - k * (GOAL - demo.y) + k * (GOAL - P0) * x[:, None]
    phi = bio_model.kernels().normalized_sum(x, bio_model.weights)
    kf_model = k * phi * x[:, None]  # eq. (4): f = phi s
    assert np.abs(kf_model - kf_target).max() < 0.01 * np.abs(kf_target).max()


def test_start_equal_to_goal_along_an_axis():
    """A via-point motion along z that starts and ends at the same height."""
    t = np.linspace(0.0, 4.0, 4001)
    r = t / 4.0
    y = np.column_stack([0.4 * (10 * r**3 - 15 * r**4 + 6 * r**5), 0.1 * r, 0.1 * np.sin(np.pi * r) ** 2])
    demo = dmp.from_arrays(t, y)
    bio = dmp.learn(demo, n_kernels=30, formulation="bio")
    run = reproduce(bio, 4.0)
    assert np.abs(run.y_d - y).max() < 1e-3  # bio encodes the bump although g_z = y0_z
    classic = dmp.learn(demo, n_kernels=30, formulation="classic", canonical_clock="linear")
    assert np.all(classic.weights[2] == 0.0)  # classic cannot scale a zero span: no forcing on z
    run = reproduce(classic, 12.0)
    assert np.all(np.isfinite(run.y_d)) and np.abs(run.y_d[-1] - y[-1]).max() < 1e-4


def test_spatial_scaling_reaches_a_new_goal(bio_model):
    goal = np.array([0.3, 0.35, 0.0])
    run = reproduce(bio_model.with_goal(goal), 3 * TAU)
    assert np.linalg.norm(run.y_d[-1] - goal) < 1e-5


def test_temporal_scaling_stretches_time(bio_model):
    """y with tau' = 2 tau at time 2t equals y with tau at time t (eqs. 2, 3 scaled by tau)."""
    slow = reproduce(bio_model.with_tau(2 * TAU), 2 * TAU, dt=2e-3)
    fast = reproduce(bio_model, TAU, dt=1e-3)
    assert np.abs(slow.y_d - fast.y_d).max() < 1e-12


def test_demonstration_derivatives_by_finite_differences(demo):
    estimated = dmp.from_arrays(demo.t, demo.y)
    assert np.abs(estimated.yd - demo.yd).max() < 1e-5
    assert np.abs(estimated.ydd[5:-5] - demo.ydd[5:-5]).max() < 1e-3


def test_csv_round_trip(tmp_path, demo):
    path = tmp_path / "demo.csv"
    dmp.to_csv(demo, path)
    back = dmp.from_csv(path)
    assert np.allclose(back.y, demo.y, atol=1e-11) and np.allclose(back.t, demo.t)


@pytest.mark.parametrize("formulation,clock", VARIANTS)
def test_online_kernel_sum_equals_eq_4_at_any_phase(demo, formulation, clock):
    """The hot-path evaluator (exponents as a polynomial product, rescaling only far outside the
    kernels) gives u * phi(x) of eq. (4) inside the span, just outside it and far outside it."""
    from fmu_sources.dmp.kernels import KernelEvaluator

    model = dmp.learn(demo, n_kernels=30, formulation=formulation, canonical_clock=clock)
    kernels = model.kernels()
    evaluator = KernelEvaluator(kernels, model.weights, 2)
    out = np.zeros((2, 3))
    xs = np.concatenate([np.linspace(-0.5, 1.5, 401), [-50.0, 1e-9, 0.0, 7.0, 300.0]])
    for x0, x1 in zip(xs, xs[::-1]):
        evaluator.evaluate_into((x0, x1), (0.5, 2.0), out.reshape(-1))
        want = kernels.normalized_sum(np.array([x0, x1]), model.weights) * np.array([[0.5], [2.0]])
        assert np.all(np.isfinite(out))
        assert np.allclose(out, want, rtol=1e-9, atol=1e-12), (x0, x1)
