"""The compiled quaternion DMP (fmu_sources.compiled.pose) against its Python reference.

CoupledQuaternionDmp against ReadableCoupledQuaternionDmp over random models (exponential phase and
linear clock, 2 to 50 kernels, random gains, weights, start and goal), every option (coupling, goal
filter with a moving target, span weights) and random cycles (measured orientations near q_r and up to
pi away, either sign, phases far outside the kernels); from_matrix and to_matrix against their
references on random rotations and on each branch of Shepperd's method. To 1e-12 after every call.
"""

import dataclasses
import math

import numpy as np
import pytest

from fmu_sources.compiled import pose as kq
from fmu_sources.compiled import quaternion as compiled_quaternion
from fmu_sources.compiled.jit import is_compiled
from fmu_sources.dmp import quaternion as quat
from fmu_sources.dmp.canonical import make_canonical
from fmu_sources.dmp.kernels import kernel_widths

TOL = 1e-12
WEIGHT_SCALE = 500.0  # the size learning gives for a turn of about a radian (k = 1600)
NAMES = ("q_d", "eta_d", "q_r", "eta", "goal", "e_o", "omega_r", "omega_d", "q_m")


def close(a, b, scale: float = 1.0) -> bool:
    """|a - b| <= 1e-12 max(scale, |b|) elementwise."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return bool(np.all(np.abs(a - b) <= TOL * np.maximum(scale, np.abs(b))))


def random_quaternion(rng: np.random.Generator) -> tuple:
    return quat.normalise(tuple(rng.normal(size=4)))


def random_model(rng: np.random.Generator, clock: str) -> quat.QuaternionDmpModel:
    n = int(rng.integers(2, 51))
    canonical = make_canonical(clock, float(rng.uniform(1.0, 8.0)))
    centers = canonical.kernel_centers(n)
    k = float(rng.uniform(10.0, 3000.0))
    return quat.QuaternionDmpModel(
        canonical_clock=clock,
        tau=float(rng.uniform(0.5, 8.0)),
        k=k,
        d=float(2.0 * math.sqrt(k) * rng.uniform(0.5, 1.5)),
        alpha_s=canonical.alpha_s if clock == "exponential" else 4.0,
        start=random_quaternion(rng),
        goal=random_quaternion(rng),
        centers=centers,
        widths=kernel_widths(centers, float(rng.uniform(0.3, 3.0))),
        weights=rng.normal(0.0, WEIGHT_SCALE, (3, n)),
    )


def pair(rng: np.random.Generator, case: int):
    model = random_model(rng, ("exponential", "linear")[case % 2])
    filtered = case % 3 != 2
    options = dict(
        coupling=bool(case % 4 != 3),
        alpha_g=float(rng.uniform(1.0, 60.0)) if filtered else None,
        span_weights=rng.normal(0.0, WEIGHT_SCALE, (3, model.centers.size)) if filtered and case % 2 == 0 else None,
    )
    return quat.CoupledQuaternionDmp(model, **options), quat.ReadableCoupledQuaternionDmp(model, **options)


def assert_same(ours, ref, where, tau_a: float) -> None:
    """Every state and output to 1e-12; f and omega_r_dot relative to the size of their terms."""
    for name in NAMES:
        assert close(getattr(ours, name), getattr(ref, name)), (where, name)
        assert type(getattr(ours, name)) is tuple, name
    f_scale = WEIGHT_SCALE * 4.0  # |u phi| <= max |w| (times |2 log(g q_0^-1)| <= 2 pi with span weights)
    assert close(ours.f, ref.f, f_scale), (where, "f")
    assert close(ours.error_norm, ref.error_norm), where
    m = ref.model
    terms = (m.k * 2 * math.pi + m.d * np.abs(ref.eta) + f_scale + ref.k_c * 2 * math.pi) / tau_a**2
    assert np.all(np.abs(np.subtract(ours.omega_r_dot, ref.omega_r_dot)) <= TOL * np.maximum(1.0, terms)), where
    assert close(ours.state, ref.state, f_scale), where


def test_the_kernels_run_compiled():
    assert is_compiled(kq.step) and is_compiled(kq.rates) and is_compiled(compiled_quaternion.from_matrix)


@pytest.mark.parametrize("case", range(24))
def test_compiled_cycles_equal_the_reference(case):
    """measure, rates and step as the controller calls them, with random measured orientations and tau_a."""
    rng = np.random.default_rng(case)
    ours, ref = pair(rng, case)
    canonical = ours.model.canonical()
    x = float(canonical.start)
    for i in range(300):
        if i % 40 == 0:  # the goal filter's target moves (ignored without the filter)
            target = random_quaternion(rng)
            ours.goal_target = ref.goal_target = target
        if rng.integers(5) == 0:  # anywhere, up to pi away, either sign
            q_m = random_quaternion(rng)
        else:
            q_m = quat.multiply(quat.exp(tuple(rng.normal(0.0, 0.05, 3))), ref.q_r)
            q_m = q_m if rng.integers(2) else tuple(-c for c in q_m)
        ours.measure(q_m)
        ref.measure(q_m)
        tau_a = ours.model.tau * (1.0 + float(rng.choice([0.0, rng.uniform(0.0, 1e3)])))
        ours.rates(tau_a)
        ref.rates(tau_a)
        assert_same(ours, ref, (i, "rates"), tau_a)
        delta = float(rng.uniform(1e-5, 1e-3)) / tau_a * ours.model.tau
        x = canonical.advance(x, delta)
        u = float(canonical.gating(x))
        ours.step(q_m, delta, x, u)
        ref.step(q_m, delta, x, u)
        ours.measure(q_m)
        ref.measure(q_m)
        ours.rates(tau_a)
        ref.rates(tau_a)
        assert_same(ours, ref, (i, "step"), tau_a)


@pytest.mark.parametrize("case", range(6))
def test_phases_far_outside_the_kernels_and_a_new_start(case):
    rng = np.random.default_rng(50 + case)
    ours, ref = pair(rng, case)
    tau = ours.model.tau
    far = (-50.0, -2.0, 1.5, 7.0, 300.0) if ours.model.canonical_clock == "exponential" else (-2.0, 7.0, 300.0)
    for x in far:
        u = float(ours.model.canonical().gating(x))
        for dmp in (ours, ref):
            dmp.measure(dmp.q_r)
            dmp.step(dmp.q_r, 1e-4, x, u)
            dmp.rates(tau)
        assert_same(ours, ref, x, tau)
    start = random_quaternion(rng)
    ours.reset(start)
    ref.reset(start)
    assert_same(ours, ref, "reset", tau)
    model = dataclasses.replace(ours.model, start=random_quaternion(rng))
    ours.set_model(model)
    ref.set_model(model)
    assert_same(ours, ref, "set_model", tau)


def shepperd_branches(rng: np.random.Generator) -> list[np.ndarray]:
    """Rotations near pi about x, y and z (the three pivots other than the trace) and random ones."""
    rotations = []
    for axis in np.eye(3):
        for _ in range(5):
            r = (math.pi - rng.uniform(0.0, 0.3)) * (axis + rng.normal(0.0, 0.05, 3))
            rotations.append(quat.to_matrix_readable(quat.exp(tuple(0.5 * r))))
    rotations += [quat.to_matrix_readable(random_quaternion(rng)) for _ in range(30)]
    return rotations


def test_from_matrix_and_to_matrix_equal_their_references():
    rng = np.random.default_rng(9)
    out = np.zeros((3, 3))
    for R in shepperd_branches(rng):
        q = quat.from_matrix(R)
        assert type(q) is tuple and q == quat.from_matrix_readable(R)
        assert quat.from_matrix(R.tolist()) == q  # not an array: the reference
        assert np.array_equal(quat.to_matrix(q, out=out), quat.to_matrix_readable(q))
        assert np.array_equal(quat.to_matrix(q), quat.to_matrix_readable(q))
    assert {quat.from_matrix(R)[0] >= 0.0 for R in shepperd_branches(rng)} == {True}
