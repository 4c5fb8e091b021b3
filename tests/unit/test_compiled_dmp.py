"""The compiled CoupledDmp (fmu_sources.compiled.dmp) against its readable (numpy) twin, ReadableCoupledDmp.

Random models (bio and classic, exponential phase and linear clock, 2 to 60 kernels, random gains,
weights, start and goal), every option (coupling, phase stop, rk4 / euler, goal filter with and
without span weights) and random runs: p near y, p past c_sig (the phase stopped), p metres away
(the exponent capped), a moving goal target, varying dt, steps with and without evaluate, phases
far outside the kernels. Every output and the state must agree to 1e-12 (relative, or absolute
on values of order 1) after every call.
"""

import math

import numpy as np
import pytest

from fmu_sources.compiled import dmp as kd
from fmu_sources.compiled.jit import is_compiled
from fmu_sources.cores.coupled_dmp import ReferenceGenerator
from fmu_sources.dmp import phase_stop
from fmu_sources.dmp.canonical import make_canonical
from fmu_sources.dmp.coupled import CoupledDmp
from fmu_sources.dmp.coupled_readable import ReadableCoupledDmp
from fmu_sources.dmp.kernels import KernelEvaluator, kernel_widths
from fmu_sources.dmp.model import DmpModel

TOL = 1e-12
#: weights of the size learning gives (a minimum-jerk motion of 0.4 m: bio ~0.5 m, classic ~3000)
WEIGHT_SCALE = {"bio": 0.5, "classic": 3000.0}


def close(a, b) -> bool:
    """|a - b| <= 1e-12 max(1, |b|) elementwise (equal infinities and both nan agree too)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    with np.errstate(invalid="ignore"):
        ok = (np.abs(a - b) <= TOL * np.maximum(1.0, np.abs(b))) | (a == b) | (np.isnan(a) & np.isnan(b))
    return bool(np.all(ok))


def random_model(rng: np.random.Generator, formulation: str, clock: str) -> DmpModel:
    n = int(rng.integers(2, 61))
    canonical = make_canonical(clock, float(rng.uniform(1.0, 8.0)))
    centers = canonical.kernel_centers(n)
    widths = kernel_widths(centers, float(rng.uniform(0.3, 3.0)))
    k = float(rng.uniform(10.0, 3000.0))
    return DmpModel(
        formulation=formulation,
        canonical_clock=clock,
        tau=float(rng.uniform(0.5, 8.0)),
        k=k,
        d=float(2.0 * math.sqrt(k) * rng.uniform(0.5, 1.5)),
        alpha_s=canonical.alpha_s if clock == "exponential" else 4.0,
        start=rng.uniform(-0.5, 0.5, 3),
        goal=rng.uniform(-0.5, 0.5, 3),
        centers=centers,
        widths=widths,
        weights=rng.normal(0.0, WEIGHT_SCALE[formulation], (3, n)),
    )


def pair(rng: np.random.Generator, case: int):
    """A compiled and a reference CoupledDmp with the same random model and options."""
    formulation = ("bio", "classic")[case % 2]
    clock = ("exponential", "linear")[(case // 2) % 2]
    model = random_model(rng, formulation, clock)
    filtered = case % 3 == 0
    options = dict(
        a_sig=float(rng.choice([0.0, 50.0, 300.0, 600.0])),
        c_sig=float(rng.uniform(0.02, 0.2)),
        coupling=bool(rng.integers(2)),
        phase_stop=bool(case % 5 != 4),
        integrator=("rk4", "euler")[(case // 4) % 2],
        alpha_g=float(rng.uniform(1.0, 60.0)) if filtered else None,
        span_weights=rng.normal(0.0, 1.0, (3, model.n_kernels)) if filtered and case % 2 == 0 else None,
    )
    return CoupledDmp(model, **options), ReadableCoupledDmp(model, **options), options


def forcing_scale(dmp: ReadableCoupledDmp) -> float:
    """The largest summand of the forcing sum of eq. (4), |a + b w_i| (bio k (|w| + |g - y0|) with
    |g - y0| <= 1 here, classic |g - y0| |w|): rounding in f and y_ddot is relative to it, since the
    reference sums in BLAS's order and the kernel in index order."""
    weights = [np.abs(dmp.model.weights).max()]
    if dmp.span_weights is not None:
        weights.append(np.abs(dmp.span_weights).max())
    w = max(weights)
    return dmp.model.k * (w + 1.0) if dmp.model.formulation == "bio" else w


def assert_same(ours: CoupledDmp, ref: ReadableCoupledDmp, where) -> None:
    """Every state and output to 1e-12: relative (absolute below 1); the forcing part f and y_ddot
    relative to the size of the terms they sum (:func:`forcing_scale`), tau_a times the condition
    number of eq. (8)."""
    f_scale = forcing_scale(ref)
    a, b = ours.state, ref.state
    assert close(a[:13], b[:13]) and close(a[16:], b[16:]), (where, a - b)
    assert np.all(np.abs(a[13:16] - b[13:16]) <= TOL * f_scale), (where, a[13:16] - b[13:16])
    for name in ("y_dot", "y", "y_d", "z", "z_d"):
        assert close(getattr(ours, name), getattr(ref, name)), (where, name)
    assert close(ours.goal, ref.goal), where  # (the reference's g_f is unused without the goal filter)
    assert np.all(np.abs(ours.e - ref.e) <= TOL * np.maximum(1.0, np.abs(ref.y))), where  # e = p - y
    m = ref.model
    p = np.abs(ref.e + ref.y)
    terms = m.k * np.abs(ref.g_f) + f_scale + (m.k - ref.k_c) * np.abs(ref.y) + m.d * np.abs(ref.z) + ref.k_c * p
    assert np.all(np.abs(ours.y_ddot - ref.y_ddot) <= TOL * np.maximum(1.0, terms / ref.tau_a / ref.tau_a)), where
    for name in ("error_norm", "phase"):
        assert close(getattr(ours, name), getattr(ref, name)), (where, name)
    # tau_a = tau (1 + exp(a_sig (|e| - c_sig))): a relative change of |e| by r changes it by a_sig |e| r
    condition = max(1.0, ref.a_sig * max(ref.error_norm, ref.stop_error))
    assert abs(ours.tau_a - ref.tau_a) <= TOL * condition * ref.tau_a, where
    assert isinstance(ours.y, np.ndarray) and isinstance(ours.phase, float) and isinstance(ours.tau_a, float)


def test_the_kernels_run_compiled():
    assert is_compiled(kd.step) and is_compiled(kd.evaluate) and is_compiled(kd.phi)


@pytest.mark.parametrize("case", range(40))
def test_compiled_runs_equal_the_reference(case):
    """evaluate and step, in every combination, on random models, options and inputs."""
    rng = np.random.default_rng(case)
    ours, ref, options = pair(rng, case)
    assert_same(ours, ref, "start")
    c_sig = options["c_sig"]
    for i in range(300):
        kind = rng.integers(6)
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        if kind == 0:  # past c_sig: the phase stops
            p = ref.y + direction * c_sig * rng.uniform(1.2, 3.0)
        elif kind == 1:  # metres away: the exponent of eq. (8) at its cap
            p = ref.y + direction * rng.uniform(2.0, 20.0)
        else:
            p = ref.y + direction * c_sig * rng.uniform(0.0, 0.8)
        dt = float(rng.choice([1e-3, 1e-3, 2e-3, rng.uniform(1e-4, 5e-3)]))
        if options["alpha_g"] is not None and i % 50 == 0:  # the goal target moves
            ref.goal_target[:] = rng.uniform(-0.5, 0.5, 3)
            ours.goal_target[:] = ref.goal_target
        ours.stop_error = ref.stop_error = float(rng.uniform(0.0, 2 * c_sig)) if i % 7 == 0 else 0.0
        if rng.integers(4):  # the usual cycle: evaluate, then step at the same p
            ours.evaluate(p)
            ref.evaluate(p)
            assert_same(ours, ref, (i, "evaluate"))
            if rng.integers(5) == 0:  # a step at another p recomputes tau_a
                p = p + rng.normal(0.0, 0.05, 3)
        ours.step(p, dt)
        ref.step(p, dt)
        assert_same(ours, ref, (i, "step"))
    assert np.all(np.isfinite(ours.state))


@pytest.mark.parametrize("case", range(12))
def test_phases_far_outside_the_kernels(case):
    """The rescaled branch of the kernel sum (eq. 4) for phases far beyond the kernels' span,
    restored by set_state, and the steps from there."""
    rng = np.random.default_rng(100 + case)
    ours, ref, _ = pair(rng, case)
    far = (-50.0, -2.0, 1.5, 7.0, 300.0, 1e-9, 0.0)
    if ref.model.canonical_clock == "linear":  # its gating exp(-a_u x) explodes for x << 0
        far = (-2.0, 7.0, 300.0)
    for x in far:
        state = ref.state
        state[12] = x
        ours.set_state(state)
        ref.set_state(state)
        for _ in range(5):
            p = ref.y + rng.normal(0.0, 0.02, 3)
            ours.evaluate(p)
            ref.evaluate(p)
            ours.step(p, 1e-3)
            ref.step(p, 1e-3)
            assert_same(ours, ref, x)


@pytest.mark.parametrize("clock", ["exponential", "linear"])
def test_kernel_sum_equals_the_evaluator(clock):
    """kd.phi = KernelEvaluator.evaluate_into (eq. 4) at phases inside, near and far outside the span."""
    rng = np.random.default_rng(7)
    for _ in range(10):
        ours, _, _ = pair(rng, 0 if clock == "exponential" else 2)
        model = ours.model
        evaluator = KernelEvaluator(model.kernels(), model.weights, 1)
        par = np.zeros(kd.par_length(model.n_kernels))
        par[:] = ours._par
        n = model.n_kernels
        par[kd.PAR_HEAD + 5 * n : kd.PAR_HEAD + 9 * n] = np.hstack([model.weights.T, np.ones((n, 1))]).reshape(-1)
        out = np.zeros(3)
        for x in np.concatenate([rng.uniform(-0.5, 1.5, 50), [-50.0, 0.0, 1.0, 7.0, 300.0, -1e3]]):
            gain = float(rng.uniform(0.1, 2.0))
            evaluator.evaluate_into((x,), (gain,), out)
            far = bool(kd.outside(par, x, x))
            got = kd.phi(par, x, gain, kd.drive_weights(par), far)
            assert close(got, out), x


def test_adaptive_tau_with_its_cap_and_the_non_finite_error():
    """tau_a of eq. (8) as phase_stop.adaptive_tau and as the equation written here, with its cap
    (exp(500)); a non-finite |e| is the same ValueError from both implementations, from evaluate and
    from step."""
    assert math.exp(kd.UNDERFLOW) == 0.0
    rng = np.random.default_rng(3)
    model = random_model(rng, "bio", "exponential")
    ours, ref = CoupledDmp(model, a_sig=500.0, c_sig=0.05), ReadableCoupledDmp(model, a_sig=500.0, c_sig=0.05)
    state, par = ours._state, ours._par
    for error in (0.0, 0.05, 0.1, 0.5, 1.6, 3.0, 1e3, 1e100):
        for stop_error in (0.0, 0.07, 2.0):
            p = ours.y + np.array([error, 0.0, 0.0])
            norm, tau_a = kd.error_tau(state, par, p, stop_error)
            want = phase_stop.adaptive_tau(model.tau, max(norm, stop_error), 500.0, 0.05)
            written = model.tau * (1.0 + math.exp(min(500.0 * (max(norm, stop_error) - 0.05), 500.0)))
            assert close(tau_a, want) and close(tau_a, written) and math.isfinite(tau_a), (error, stop_error)
    assert kd.error_tau(state, par, ours.y + 10.0, 0.0)[1] == model.tau * (1.0 + math.exp(500.0))
    for bad in (np.nan, np.inf, 1e300):  # (1e300 squared overflows: |e| = inf)
        p = ours.y + np.array([bad, 0.0, 0.0])
        for dmp in (ours, ref):
            with pytest.raises(ValueError, match="tracking error norm"):
                dmp.evaluate(p)
            with pytest.raises(ValueError, match="tracking error norm"):
                dmp.step(p, 1e-3)
        assert_same(ours, ref, bad)  # nothing moved
    ours.stop_error = math.inf
    with pytest.raises(ValueError, match="finite, got inf"):
        ours.evaluate(ours.y.copy())
    with pytest.raises(ValueError, match="p must be 3 numbers"):
        ours.step(np.zeros(4), 1e-3)


def test_set_goal_and_reset_equal_the_reference():
    rng = np.random.default_rng(11)
    for case in range(8):
        ours, ref, _ = pair(rng, case)
        for _ in range(3):
            for _ in range(50):
                p = ref.y + rng.normal(0.0, 0.01, 3)
                ours.evaluate(p)
                ref.evaluate(p)
                ours.step(p, 1e-3)
                ref.step(p, 1e-3)
            goal = rng.uniform(-0.5, 0.5, 3)
            ours.set_goal(goal)
            ref.set_goal(goal)
            assert_same(ours, ref, "set_goal")
        start = rng.uniform(-0.5, 0.5, 3)
        ours.reset(start)
        ref.reset(start)
        assert_same(ours, ref, "reset")


def test_step_reports_an_ignored_target():
    """Without the goal filter a target different from the goal is ignored (and reported), with it
    the target is followed (g_f moves towards it)."""
    rng = np.random.default_rng(5)
    fixed, _, _ = pair(rng, 1)
    assert fixed.step(fixed.y.copy(), 1e-3) is False
    assert fixed.step(fixed.y.copy(), 1e-3, fixed.goal + 0.1) is True
    assert np.array_equal(fixed.goal, fixed.model.goal)
    filtered, _, _ = pair(rng, 3)
    target = filtered.goal + 0.1
    assert filtered.step(filtered.y.copy(), 1e-3, target) is False
    assert 0.0 < np.linalg.norm(filtered.goal - filtered.model.goal) < 0.1 * math.sqrt(3)


@pytest.mark.parametrize("goal_input", [False, True])
def test_reference_generator_outputs_are_its_dmp(goal_input):
    """ReferenceGenerator.outputs writes y, y_dot, y_ddot, y_d, e, s, tau_a of its CoupledDmp, and
    steps equal a ReadableCoupledDmp placed at the latched start (the goal moving with goal_input)."""
    core = ReferenceGenerator({"goal_input": goal_input, "tau_dmp": 2.0})
    u = np.array([0.05, -0.1, 0.1, 0.4, 0.2, 0.2])
    y = np.zeros(17)
    core.outputs(0.0, u, y)
    core.step(0.0, 1e-3, u)
    dmp = core.dmp
    ref = ReadableCoupledDmp(
        dmp.model, a_sig=dmp.a_sig, c_sig=dmp.c_sig, alpha_g=dmp.alpha_g, span_weights=dmp.span_weights
    )
    ref.goal_target[:] = u[3:6]
    ref.step(u[:3].copy(), 1e-3)
    rng = np.random.default_rng(2)
    for i in range(500):
        u[:3] = ref.y + rng.normal(0.0, 0.01, 3)
        if i == 200:
            u[3:6] = (0.3, 0.3, 0.1)
        core.outputs(i * 1e-3, u, y)
        ref.evaluate(u[:3].copy())
        want = [*ref.y, *ref.y_dot, *ref.y_ddot, *ref.y_d, *ref.e, ref.phase, ref.tau_a]
        assert close(y, want), i
        core.step(i * 1e-3, 1e-3, u)
        if goal_input:
            ref.goal_target[:] = u[3:6]
        ref.step(u[:3].copy(), 1e-3)
