"""The C position DMP (fmu_sources/native: kernels, canonical, coupled_dmp, reference_generator)
against its numpy specification.

Each C function is compiled with the FMU build's flags (tests/native_lib.py) and compared with the
readable (numpy) twin on seeded random parameters, states and inputs, to 1e-12 relative (the error
divided by max(|reference|, 1)): the kernel sum of eq. (4) (KernelEvaluator), the canonical systems
(eq. 3 and the linear clock), single evaluate/step calls of the coupled pair (eqs. 8, 9, the phase
stop of eq. 8, the goal filter) against ReadableCoupledDmp for every option, and whole rollouts of
the reference generator against fmu_sources.cores.coupled_dmp.ReferenceGenerator. Refusals must carry the
Python's message. The CSV reader, the minimum-jerk motion and the learning are in
tests/unit/test_native_learning.py.
"""

from __future__ import annotations

import ctypes
import math
import re

import numpy as np
import pytest

from fmu_sources.compiled.phase_stop import MAX_EXPONENT
from fmu_sources.cores.coupled_dmp import ReferenceGenerator
from fmu_sources.dmp.canonical import ExponentialPhase, LinearClock
from fmu_sources.dmp.coupled import rk4_split_polynomials, rk4_stage_polynomials
from fmu_sources.dmp.coupled_readable import ReadableCoupledDmp
from fmu_sources.dmp.kernels import GaussianKernels, KernelEvaluator, kernel_widths, safe_span
from fmu_sources.dmp.model import DmpModel
from tests.native_lib import NATIVE, compile_library, pointer

TOL = 1e-12
MAXK = 1000
#: weights of the size learning gives (a minimum-jerk motion of 0.4 m: bio ~0.5 m, classic ~3000)
WEIGHT_SCALE = {"bio": 0.5, "classic": 3000.0}
SOURCES = ["kernels.c", "canonical.c", "demonstration.c", "dmp_learning.c", "coupled_dmp.c", "reference_generator.c"]
D = ctypes.c_double
DP = ctypes.POINTER(ctypes.c_double)


# ---- the C structs, as ctypes mirrors ------------------------------------------------------------------
class Kernels(ctypes.Structure):
    _fields_ = [
        ("n", ctypes.c_int),
        ("centers", D * MAXK),
        ("widths", D * MAXK),
        ("coef", (D * MAXK) * 3),
        ("safe_lo", D),
        ("safe_hi", D),
    ]


class Canonical(ctypes.Structure):
    _fields_ = [("clock", ctypes.c_int), ("alpha_s", D), ("gating_decay", D)]


class Demo(ctypes.Structure):
    _fields_ = [("n", ctypes.c_int), ("t", DP), ("y", DP), ("yd", DP), ("ydd", DP)]


class Model(ctypes.Structure):
    _fields_ = [
        ("formulation", ctypes.c_int),
        ("canonical", Canonical),
        ("tau", D),
        ("k", D),
        ("d", D),
        ("alpha_s", D),
        ("start", D * 3),
        ("goal", D * 3),
        ("kernels", Kernels),
        ("weights", D * (3 * MAXK)),
    ]


class LearnOptions(ctypes.Structure):
    _fields_ = [
        ("n_kernels", ctypes.c_int),
        ("formulation", ctypes.c_int),
        ("clock", ctypes.c_int),
        ("k", D),
        ("d", D),
        ("alpha_s", D),
        ("tau", DP),
        ("regression", ctypes.c_int),
        ("goal", DP),
    ]


class Coupled(ctypes.Structure):
    _fields_ = [
        ("a_sig", D),
        ("c_sig", D),
        ("coupling", ctypes.c_int),
        ("phase_stop", ctypes.c_int),
        ("integrator", ctypes.c_int),
        ("goal_filter", ctypes.c_int),
        ("alpha_g", D),
        ("span", ctypes.c_int),
        ("stop_error", D),
        ("model", Model),
        ("span_weights", D * (3 * MAXK)),
        ("k_c", D),
        ("k_y", D),
        ("h_fixed", D * 180),
        ("h_goal", D * 180),
        ("drive_weights", D * (3 * MAXK)),
        ("raw_weights", D * (3 * MAXK)),
        ("goal_coef", D * 3),
        ("x", D * 12),
        ("phase", D),
        ("f", D * 3),
        ("g_f", D * 3),
        ("goal_target", D * 3),
        ("e", D * 3),
        ("y_dot", D * 3),
        ("y_ddot", D * 3),
        ("tau_a", D),
        ("error_norm", D),
        ("p_eval", D * 3),
        ("evaluated", ctypes.c_int),
        ("delta", D),
        ("gmat", D * 36),
    ]


class ReferenceParams(ctypes.Structure):
    _fields_ = [
        ("coupling", ctypes.c_int),
        ("phase_stop", ctypes.c_int),
        ("tau_dmp", D),
        ("k", D),
        ("d", D),
        ("alpha_s", D),
        ("a_sig", D),
        ("c_sig", D),
        ("g", D * 3),
        ("demo_file", ctypes.c_char_p),
        ("n_kernels", ctypes.c_int),
        ("formulation", ctypes.c_char_p),
        ("canonical_clock", ctypes.c_char_p),
        ("regression", ctypes.c_char_p),
        ("integrator", ctypes.c_char_p),
        ("goal_input", ctypes.c_int),
        ("alpha_g", D),
    ]


class ReferenceState(ctypes.Structure):
    _fields_ = [
        ("dmp", Coupled),
        ("base", Model),
        ("synthetic", ctypes.c_int),
        ("latched", ctypes.c_int),
        ("warned", ctypes.c_int),
        ("start", D * 3),
        ("goal", D * 3),
    ]


def load():
    """The C library with argtypes for the functions that take doubles."""
    lib = compile_library([NATIVE / s for s in SOURCES])
    sig = {
        "dmp_kernel_widths": [DP, ctypes.c_int, D, DP],
        "dmp_kernels_outside": [ctypes.c_void_p, D, D],
        "dmp_kernel_sum": [ctypes.c_void_p, DP, D, D, ctypes.c_int, DP],
        "dmp_kernel_activations": [ctypes.c_void_p, D, DP],
        "dmp_canonical_init": [ctypes.c_void_p, ctypes.c_int, D, ctypes.c_char_p, ctypes.c_size_t],
        "dmp_canonical_advance": [ctypes.c_void_p, D, D],
        "dmp_canonical_stage_phases": [ctypes.c_void_p, D, D, DP],
        "dmp_canonical_euler_step": [ctypes.c_void_p, D, D, DP, DP],
        "dmp_canonical_at": [ctypes.c_void_p, D],
        "dmp_canonical_gating": [ctypes.c_void_p, D],
        "dmp_canonical_start": [ctypes.c_void_p],
        "dmp_repr": [D, ctypes.c_char_p, ctypes.c_size_t],
        "dmp_minimum_jerk": [DP, DP, D, ctypes.c_int, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_size_t],
        "coupled_dmp_init": [
            ctypes.c_void_p,
            ctypes.c_void_p,
            D,
            D,
            ctypes.c_int,
            ctypes.c_int,
            ctypes.c_int,
            DP,
            DP,
            ctypes.c_char_p,
            ctypes.c_size_t,
        ],
        "coupled_dmp_step": [
            ctypes.c_void_p,
            DP,
            D,
            DP,
            ctypes.POINTER(ctypes.c_int),
            ctypes.c_char_p,
            ctypes.c_size_t,
        ],
        "reference_outputs": [ctypes.c_void_p, D, DP, ctypes.c_int, DP, ctypes.c_char_p, ctypes.c_size_t],
        "reference_step": [
            ctypes.c_void_p,
            D,
            D,
            DP,
            ctypes.c_int,
            ctypes.POINTER(ctypes.c_int),
            ctypes.c_char_p,
            ctypes.c_size_t,
        ],
    }
    for name, args in sig.items():
        getattr(lib, name).argtypes = args
    for name in ("dmp_canonical_advance", "dmp_canonical_at", "dmp_canonical_gating", "dmp_canonical_start"):
        getattr(lib, name).restype = D
    lib.dmp_repr.restype = ctypes.c_char_p
    return lib


@pytest.fixture(scope="module")
def lib():
    return load()


def why_buffer():
    return ctypes.create_string_buffer(2048)


def rel_err(c, ref) -> float:
    """max |c - ref| / max(max |ref|, 1)."""
    c, ref = np.asarray(c, dtype=float), np.asarray(ref, dtype=float)
    return float(np.max(np.abs(c - ref)) / max(float(np.max(np.abs(ref))), 1.0))


def forcing_scale(model: DmpModel, span_weights) -> float:
    """The largest summand of the forcing sum of eq. (4), |a + b w_i| (bio k (|w| + |g - y0|), classic
    |g - y0| |w|, here with |g - y0| <= 1 and 2): rounding in f and y_ddot is relative to it, as in
    tests/unit/test_compiled_dmp.py (the reference sums the kernels in BLAS's order, the C in index order)."""
    w = float(np.abs(model.weights).max())
    if span_weights is not None:
        w = max(w, float(np.abs(span_weights).max()))
    span = float(np.abs(model.goal - model.start).max())
    return model.k * (w + span) if model.formulation == "bio" else max(span, 1.0) * w


def f_scale(dmp, phase) -> float:
    """The scale of f(x) = u(x) (a + b phi(x)): the forcing scale times the gating u at ``phase``
    (far above 1 for a linear clock run backwards)."""
    return forcing_scale(dmp.model, dmp.span_weights) * max(1.0, abs(dmp.canonical.gating(float(phase))))


def state_error(c_state, ref_state, dmp) -> float:
    """The worst error of a state (y_d, y, z_d, z, phase, f, goal) in units of its scale: relative
    (absolute below 1) elementwise, f relative to its scale (:func:`f_scale`). ``dmp``: the reference."""
    d = np.abs(np.asarray(c_state) - np.asarray(ref_state))
    scale = np.maximum(1.0, np.abs(ref_state))
    scale[13:16] = max(f_scale(dmp, ref_state[12]), 1.0)
    return float(np.max(d / scale))


def output_error(c_out, ref_out, dmp) -> float:
    """The worst error of the 17 outputs (y, y_dot, y_ddot, y_d, e, s, tau_a) in units of their scales:
    relative (absolute below 1) elementwise; e relative to y (e = p - y); y_ddot relative to the terms
    it sums (eq. 9) over tau_a^2; tau_a times the condition number of eq. (8), a_sig |e| (as
    tests/unit/test_compiled_dmp.py). ``dmp``: the reference CoupledDmp(Reference) after its evaluate."""
    c, r = np.asarray(c_out, dtype=float), np.asarray(ref_out, dtype=float)
    scale = np.maximum(1.0, np.abs(r))
    y = r[0:3]
    scale[12:15] = np.maximum(1.0, np.abs(y))
    m = dmp.model
    p = np.abs(r[12:15] + y)
    terms = m.k * np.abs(dmp.goal) + f_scale(dmp, r[15])
    terms = terms + (m.k - dmp.k_c) * np.abs(y) + m.d * np.abs(dmp.z) + dmp.k_c * p
    scale[6:9] = np.maximum(1.0, terms / r[16] / r[16])
    scale[16] = max(1.0, dmp.a_sig * max(dmp.error_norm, dmp.stop_error)) * r[16]
    return float(np.max(np.abs(c - r) / scale))


def vec(values) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(values, dtype=float))


def c_model(lib, model: DmpModel) -> Model:
    """The C DmpModel of a numpy DmpModel (kernels and canonical system through their C init)."""
    m = Model()
    why = why_buffer()
    m.formulation = 0 if model.formulation == "bio" else 1
    clock = 0 if model.canonical_clock == "exponential" else 1
    assert lib.dmp_canonical_init(ctypes.byref(m.canonical), clock, model.alpha_s, why, len(why)) == 0, why.value
    m.tau, m.k, m.d, m.alpha_s = model.tau, model.k, model.d, model.alpha_s
    m.start[:] = model.start.tolist()
    m.goal[:] = model.goal.tolist()
    n = model.n_kernels
    c, h = vec(model.centers), vec(model.widths)
    assert lib.dmp_kernels_init(ctypes.byref(m.kernels), pointer(c), pointer(h), n, why, len(why)) == 0, why.value
    m.weights[: 3 * n] = model.weights.T.reshape(-1).tolist()
    return m


# ---- kernels (eq. 4) -------------------------------------------------------------------------------------
def random_kernels(rng, n, clock):
    canonical = ExponentialPhase(rng.uniform(1.0, 8.0)) if clock == "exponential" else LinearClock()
    centers = canonical.kernel_centers(n)
    widths = kernel_widths(centers, rng.uniform(0.5, 2.0)) * rng.uniform(0.8, 1.25, n)
    return GaussianKernels(centers, widths)


def test_the_phase_stop_cap_is_the_pythons():
    """DMP_MAX_EXPONENT of the C (eq. 8's cap) is fmu_sources.compiled.phase_stop.MAX_EXPONENT."""
    header = (NATIVE / "coupled_dmp.h").read_text()
    found = re.search(r"#define DMP_MAX_EXPONENT (\S+)", header)
    assert found and float(found.group(1)) == MAX_EXPONENT


@pytest.mark.parametrize("clock", ["exponential", "linear"])
@pytest.mark.parametrize("n", [2, 3, 30, 257, 1000])
def test_kernel_sum(lib, clock, n):
    """gain * phi(x) of eq. (4) (KernelEvaluator: the table exponents inside the safe span, the rescaled
    exact form outside), psi_i(x) (activations), kernel_widths and safe_span."""
    rng = np.random.default_rng(n + (0 if clock == "exponential" else 7))
    kernels = random_kernels(rng, n, clock)
    centers, widths = vec(kernels.centers), vec(kernels.widths)
    overlap = rng.uniform(0.5, 2.0)
    out = np.zeros(n)
    lib.dmp_kernel_widths(pointer(centers), n, overlap, pointer(out))
    assert rel_err(out, kernel_widths(kernels.centers, overlap)) <= TOL
    k = Kernels()
    why = why_buffer()
    assert lib.dmp_kernels_init(ctypes.byref(k), pointer(centers), pointer(widths), n, why, len(why)) == 0
    assert (k.safe_lo, k.safe_hi) == pytest.approx(safe_span(kernels), rel=TOL)
    weights = rng.normal(0.0, rng.uniform(0.1, 1000.0), (3, n))
    w = vec(weights.T.reshape(-1))
    evaluator = KernelEvaluator(kernels, weights, 1)
    ref, got, psi = np.zeros(3), np.zeros(3), np.zeros(n)
    lo, hi = safe_span(kernels)
    xs = np.concatenate([rng.uniform(-0.2, 1.2, 300), rng.uniform(lo - 5.0, lo, 20), rng.uniform(hi, hi + 50.0, 20)])
    worst = 0.0
    for x in xs:
        gain = rng.uniform(-2.0, 2.0)
        evaluator.evaluate_into((x,), (gain,), ref)
        rescale = lib.dmp_kernels_outside(ctypes.byref(k), x, x)
        assert bool(rescale) == (x < lo or x > hi)
        lib.dmp_kernel_sum(ctypes.byref(k), pointer(w), x, gain, rescale, pointer(got))
        worst = max(worst, rel_err(got, ref))
        lib.dmp_kernel_activations(ctypes.byref(k), x, pointer(psi))
        assert rel_err(psi, kernels.activations([x])[0]) <= TOL
    assert worst <= TOL


def test_kernel_refusals(lib):
    """GaussianKernels' checks: n_kernels >= 2 (checks.at_least), widths > 0; at most 1000 kernels (C)."""
    k = Kernels()
    why = why_buffer()
    c, h = vec([0.0, 0.5, 1.0]), vec([1.0, 0.0, 1.0])
    assert lib.dmp_kernels_init(ctypes.byref(k), pointer(c), pointer(h), 1, why, len(why)) == 1
    with pytest.raises(ValueError) as err:
        GaussianKernels(c[:1], h[:1])
    assert why.value.decode() == str(err.value)
    assert lib.dmp_kernels_init(ctypes.byref(k), pointer(c), pointer(h), 3, why, len(why)) == 1
    assert why.value.decode().startswith("kernel widths must be 3 numbers > 0, got ")
    big = vec(np.linspace(0, 1, 1001))
    assert lib.dmp_kernels_init(ctypes.byref(k), pointer(big), pointer(big), 1001, why, len(why)) == 1
    assert why.value.decode() == "n_kernels must be an integer from 2 to 1000, got 1001"


# ---- canonical systems (eq. 3, linear clock) ---------------------------------------------------------
@pytest.mark.parametrize("clock", ["exponential", "linear"])
def test_canonical(lib, clock):
    """advance (exact solution of eq. 3 / x + delta), stage_phases, euler_step, at, gating, start and
    kernel_centers (np.linspace) of ExponentialPhase and LinearClock."""
    rng = np.random.default_rng(3)
    why = why_buffer()
    for _ in range(50):
        alpha_s = rng.uniform(0.5, 10.0)
        ref = ExponentialPhase(alpha_s) if clock == "exponential" else LinearClock()
        c = Canonical()
        assert lib.dmp_canonical_init(ctypes.byref(c), 0 if clock == "exponential" else 1, alpha_s, why, len(why)) == 0
        assert lib.dmp_canonical_start(ctypes.byref(c)) == ref.start
        for _ in range(20):
            x, delta = rng.uniform(-2.0, 3.0), rng.uniform(0.0, 0.1)
            assert rel_err(lib.dmp_canonical_advance(ctypes.byref(c), x, delta), ref.advance(x, delta)) <= TOL
            out = np.zeros(4)
            lib.dmp_canonical_stage_phases(ctypes.byref(c), x, delta, pointer(out))
            assert rel_err(out, ref.stage_phases(x, delta)) <= TOL
            x_end, u_end = D(), D()
            lib.dmp_canonical_euler_step(ctypes.byref(c), x, delta, ctypes.byref(x_end), ctypes.byref(u_end))
            assert rel_err([x_end.value, u_end.value], ref.euler_step(x, delta)) <= TOL
            assert rel_err(lib.dmp_canonical_at(ctypes.byref(c), x), ref.at(np.array([x]))[0]) <= TOL
            assert rel_err(lib.dmp_canonical_gating(ctypes.byref(c), x), ref.gating(x)) <= TOL
        for n in (2, 3, 7, 30, 1000):
            centers = np.zeros(n)
            lib.dmp_canonical_kernel_centers(ctypes.byref(c), n, pointer(centers))
            assert rel_err(centers, ref.kernel_centers(n)) <= TOL


def test_canonical_refusal(lib):
    """ExponentialPhase's checks.positive("alpha_s"); the linear clock ignores alpha_s (make_canonical)."""
    c = Canonical()
    why = why_buffer()
    for bad in (0.0, -1.0, math.nan, math.inf):
        assert lib.dmp_canonical_init(ctypes.byref(c), 0, bad, why, len(why)) == 1
        with pytest.raises(ValueError) as err:
            ExponentialPhase(bad)
        assert why.value.decode() == str(err.value)
        assert lib.dmp_canonical_init(ctypes.byref(c), 1, bad, why, len(why)) == 0


def test_repr(lib):
    """dmp_repr gives Python's repr of a float (the numbers in the messages)."""
    rng = np.random.default_rng(5)
    buf = ctypes.create_string_buffer(64)
    values = [0.0, -0.0, 1.0, 0.1, 1e-5, 1e-4, 1e15, 1e16, 123456789012345678.0, 5e-324, 1.7976931348623157e308]
    values += [math.nan, math.inf, -math.inf, 2.0 / 3.0, 0.13, 300.0]
    values += list(rng.normal(size=200) * 10.0 ** rng.integers(-30, 30, 200))
    for v in values:
        assert lib.dmp_repr(float(v), buf, len(buf)).decode() == repr(float(v))


# ---- the coupled pair (eqs. 8, 9) ----------------------------------------------------------------------
def test_rk4_tables(lib):
    """H_n of rk4_stage_polynomials and rk4_split_polynomials (RK4 over a step as X1 = G(delta) S)."""
    rng = np.random.default_rng(11)
    h = np.zeros(180)
    for _ in range(20):
        k, d = rng.uniform(10.0, 3000.0), rng.uniform(1.0, 150.0)
        for k_c in (k, 0.0):
            lib.dmp_rk4_polynomials(D(k), D(d), D(k_c), 0, pointer(h))
            assert rel_err(h.reshape(5, 4, 9), rk4_stage_polynomials(k, d, k_c)) <= TOL
            lib.dmp_rk4_polynomials(D(k), D(d), D(k_c), 1, pointer(h))
            assert rel_err(h.reshape(5, 4, 9), rk4_split_polynomials(k, d, k_c)) <= TOL


def random_model(rng, formulation, clock, n=None) -> DmpModel:
    n = int(rng.integers(2, 60)) if n is None else n
    alpha_s = rng.uniform(1.0, 8.0)
    canonical = ExponentialPhase(alpha_s) if clock == "exponential" else LinearClock()
    centers = canonical.kernel_centers(n)
    k = rng.uniform(50.0, 3000.0)
    return DmpModel(
        formulation=formulation,
        canonical_clock=clock,
        tau=rng.uniform(0.5, 10.0),
        k=k,
        d=2.0 * math.sqrt(k) * rng.uniform(0.5, 1.5),
        alpha_s=alpha_s,
        start=rng.uniform(-1.0, 1.0, 3),
        goal=rng.uniform(-1.0, 1.0, 3),
        centers=centers,
        widths=kernel_widths(centers),
        weights=rng.normal(0.0, WEIGHT_SCALE[formulation] * rng.uniform(0.1, 3.0), (3, n)),
    )


def make_pair(lib, model, coupling, phase_stop, integrator, goal, rng):
    """The numpy ReadableCoupledDmp and the C CoupledDmp with the same options; goal: 'fixed',
    'filter' (alpha_g) or 'span' (alpha_g and span weights)."""
    a_sig, c_sig = rng.uniform(0.0, 600.0), rng.uniform(0.01, 0.5)
    alpha_g = rng.uniform(1.0, 80.0) if goal != "fixed" else None
    span = rng.normal(0.0, 1.0, (3, model.n_kernels)) if goal == "span" else None
    ref = ReadableCoupledDmp(model, a_sig, c_sig, coupling, phase_stop, integrator, alpha_g, span)
    buf = ctypes.create_string_buffer(ctypes.sizeof(Coupled) + 4096)
    dmp = Coupled.from_buffer(buf)
    why = why_buffer()
    m = c_model(lib, model)
    ag = None if alpha_g is None else ctypes.byref(D(alpha_g))
    sw = None if span is None else pointer(vec(span.T.reshape(-1)))
    status = lib.coupled_dmp_init(
        ctypes.byref(dmp),
        ctypes.byref(m),
        a_sig,
        c_sig,
        int(coupling),
        int(phase_stop),
        0 if integrator == "rk4" else 1,
        ag,
        sw,
        why,
        len(why),
    )
    assert status == 0, why.value
    return ref, dmp, buf


def c_evaluate(lib, dmp, p):
    out, why = np.zeros(17), why_buffer()
    status = lib.coupled_dmp_outputs(ctypes.byref(dmp), pointer(vec(p)), pointer(out), why, len(why))
    return status, out, why.value.decode()


def c_state(lib, dmp):
    s = np.zeros(19)
    lib.coupled_dmp_get_state(ctypes.byref(dmp), pointer(s))
    return s


def ref_outputs(ref):
    return np.concatenate([ref.y, ref.y_dot, ref.y_ddot, ref.y_d, ref.e, [ref.phase, ref.tau_a]])


OPTIONS = [
    (coupling, phase_stop, integrator, goal, formulation, clock)
    for coupling in (True, False)
    for phase_stop in (True, False)
    for integrator in ("rk4", "euler")
    for goal in ("fixed", "filter", "span")
    for formulation, clock in (
        ("bio", "exponential"),
        ("classic", "linear"),
        ("bio", "linear"),
        ("classic", "exponential"),
    )
]


@pytest.mark.parametrize(("coupling", "phase_stop", "integrator", "goal", "formulation", "clock"), OPTIONS)
def test_coupled_single_steps(lib, coupling, phase_stop, integrator, goal, formulation, clock):
    """evaluate (e, tau_a of eq. 8, y_dot = z / tau_a, y_ddot of eq. 9) and one step (RK4 or Euler of
    eqs. 3, 8, 9, with the goal filter (G) and span weights) from random states and inputs, against
    ReadableCoupledDmp; the phase stop saturated (|e| >> c_sig) and phases far outside the kernels
    included; the state after the step (y_d, y, z_d, z, phase, f, g_f) and the outputs compared."""
    seed = OPTIONS.index((coupling, phase_stop, integrator, goal, formulation, clock))
    rng = np.random.default_rng(1000 + seed)
    worst = 0.0
    for trial in range(6):
        model = random_model(rng, formulation, clock)
        ref, dmp, _buf = make_pair(lib, model, coupling, phase_stop, integrator, goal, rng)

        def check(out=None, dmp=dmp, ref=ref):
            errors = [state_error(c_state(lib, dmp), ref.state, ref)]
            if out is not None:
                errors.append(output_error(out, ref_outputs(ref), ref))
            return max(errors)

        # after construction: at rest at the start
        status, out, _ = c_evaluate(lib, dmp, model.start)
        ref.evaluate(model.start)
        worst = max(worst, check(out))
        for _ in range(8):
            state = np.concatenate(
                [
                    rng.uniform(-1.0, 1.0, 6),
                    rng.uniform(-3.0, 3.0, 6),
                    [rng.choice([rng.uniform(0.0, 1.0), rng.uniform(-5.0, 40.0)])],  # inside and far outside
                    rng.normal(0.0, 100.0, 3),
                    rng.uniform(-1.0, 1.0, 3),
                ]
            )
            ref.set_state(state)
            why = why_buffer()
            assert lib.coupled_dmp_set_state(ctypes.byref(dmp), pointer(vec(state)), why, len(why)) == 0
            scale = rng.choice([0.001, 0.1, 1.0, 30.0])  # |e| below, at and far above c_sig
            p = ref.y + rng.normal(0.0, scale, 3)
            target = rng.uniform(-1.0, 1.0, 3)
            ref.goal_target[:] = target
            dt = rng.choice([1e-3, 0.01, rng.uniform(1e-4, 0.05)])
            cached = trial % 2 == 0  # evaluate at p first (tau_a reused), or step straight from p
            if cached:
                status, out, _ = c_evaluate(lib, dmp, p)
                ref.evaluate(p)
                assert status == 0
                worst = max(worst, check(out))
                assert dmp.error_norm == pytest.approx(ref.error_norm, rel=TOL, abs=TOL)
            ignored = ctypes.c_int(-1)
            status = lib.coupled_dmp_step(
                ctypes.byref(dmp), pointer(vec(p)), dt, pointer(vec(target)), ctypes.byref(ignored), why, len(why)
            )
            ref.step(p, dt)
            assert status == 0
            assert ignored.value == (goal == "fixed")
            worst = max(worst, check())
            p2 = ref.y + rng.normal(0.0, scale, 3)
            status, out, _ = c_evaluate(lib, dmp, p2)
            ref.evaluate(p2)
            worst = max(worst, check(out))
            # a second step: the G(delta) cache and the carried f
            lib.coupled_dmp_step(ctypes.byref(dmp), pointer(vec(p2)), dt, pointer(vec(target)), None, why, len(why))
            ref.step(p2, dt)
            worst = max(worst, check())
    assert worst <= TOL


def test_coupled_goal_and_start(lib):
    """set_goal (spatial scaling online, the goal filter's g_f jumps too) and reset(start) against
    ReadableCoupledDmp, then steps."""
    rng = np.random.default_rng(21)
    for goal_mode in ("fixed", "filter", "span"):
        model = random_model(rng, "bio", "exponential", 30)
        ref, dmp, _buf = make_pair(lib, model, True, True, "rk4", goal_mode, rng)
        why = why_buffer()
        p = model.start + 0.01
        for _ in range(20):
            lib.coupled_dmp_step(ctypes.byref(dmp), pointer(vec(p)), 0.01, None, None, why, len(why))
            ref.step(p, 0.01)
        goal = rng.uniform(-1.0, 1.0, 3)
        assert lib.coupled_dmp_set_goal(ctypes.byref(dmp), pointer(vec(goal)), why, len(why)) == 0
        ref.set_goal(goal)
        assert state_error(c_state(lib, dmp), ref.state, ref) <= TOL
        for _ in range(20):
            lib.coupled_dmp_step(ctypes.byref(dmp), pointer(vec(p)), 0.01, None, None, why, len(why))
            ref.step(p, 0.01)
        assert state_error(c_state(lib, dmp), ref.state, ref) <= TOL
        start = rng.uniform(-1.0, 1.0, 3)
        assert lib.coupled_dmp_reset(ctypes.byref(dmp), pointer(vec(start)), why, len(why)) == 0
        ref.reset(start)
        status, out, _ = c_evaluate(lib, dmp, start)
        ref.evaluate(start)
        assert output_error(out, ref_outputs(ref), ref) <= TOL
        for _ in range(20):
            lib.coupled_dmp_step(ctypes.byref(dmp), pointer(vec(p)), 0.01, None, None, why, len(why))
            ref.step(p, 0.01)
        assert state_error(c_state(lib, dmp), ref.state, ref) <= TOL
        bad = vec([0.0, math.nan, 0.0])
        assert lib.coupled_dmp_set_goal(ctypes.byref(dmp), pointer(bad), why, len(why)) == 1
        with pytest.raises(ValueError) as err:
            ref.set_goal(bad)
        assert why.value.decode() == str(err.value)


def test_coupled_refusals(lib):
    """A non-finite |e| under the phase stop is refused with adaptive_tau's message, in evaluate and in
    step (nothing changed); without the phase stop it passes as in the numpy code; the constructor's
    checks (a_sig >= 0, c_sig > 0, alpha_g > 0) and set_state's."""
    rng = np.random.default_rng(31)
    model = random_model(rng, "bio", "exponential", 10)
    ref, dmp, _buf = make_pair(lib, model, True, True, "rk4", "fixed", rng)
    why = why_buffer()
    for bad in ([math.nan, 0.0, 0.0], [math.inf, 0.0, 0.0], [1e200, 1e200, 0.0]):
        before = c_state(lib, dmp)
        status, _, message = c_evaluate(lib, dmp, bad)
        with pytest.raises(ValueError) as err:
            ref.evaluate(np.array(bad))
        assert status == 1 and message == str(err.value)
        status = lib.coupled_dmp_step(ctypes.byref(dmp), pointer(vec(bad)), 0.01, None, None, why, len(why))
        assert status == 1 and why.value.decode() == str(err.value)
        assert np.array_equal(c_state(lib, dmp), before)
    ref, dmp, _buf = make_pair(lib, model, True, False, "rk4", "fixed", rng)  # no phase stop: no check
    status, out, _ = c_evaluate(lib, dmp, [math.nan, 0.0, 0.0])
    ref.evaluate(np.array([math.nan, 0.0, 0.0]))
    assert status == 0 and np.isnan(out[12]) and np.isnan(ref.e[0])
    m = c_model(lib, model)
    buf = ctypes.create_string_buffer(ctypes.sizeof(Coupled) + 4096)
    for a_sig, c_sig, alpha_g in ((-1.0, 0.1, None), (1.0, 0.0, None), (1.0, math.nan, None), (1.0, 0.1, 0.0)):
        ag = None if alpha_g is None else ctypes.byref(D(alpha_g))
        assert lib.coupled_dmp_init(buf, ctypes.byref(m), a_sig, c_sig, 1, 1, 0, ag, None, why, len(why)) == 1
        with pytest.raises(ValueError) as err:
            ReadableCoupledDmp(model, a_sig, c_sig, alpha_g=alpha_g)
        assert why.value.decode() == str(err.value)
    state = np.zeros(19)
    state[4] = math.nan
    assert lib.coupled_dmp_set_state(buf, pointer(state), why, len(why)) == 1
    assert why.value.decode() == "a CoupledDmp state is 19 finite numbers, got state[4] = nan"


def test_stop_error(lib):
    """The second error of the phase stop: tau_a from max(|e|, stop_error) (eq. 8)."""
    rng = np.random.default_rng(41)
    model = random_model(rng, "bio", "exponential", 20)
    ref, dmp, _buf = make_pair(lib, model, True, True, "rk4", "fixed", rng)
    for stop_error in (0.0, 0.05, 0.2, 3.0):
        ref.stop_error = stop_error
        dmp.stop_error = stop_error
        p = ref.y + 0.01
        status, out, _ = c_evaluate(lib, dmp, p)
        ref.evaluate(p)
        assert output_error(out, ref_outputs(ref), ref) <= TOL


# ---- the reference generator (the CoupledDmp FMU's core) -------------------------------------------------
def c_params(params: dict, keep: list) -> ReferenceParams:
    """ReferenceParams from a ReferenceGenerator params dict (the defaults for the missing ones);
    ``keep`` holds the byte strings alive."""
    from fmu_sources.cores.coupled_dmp import REFERENCE_DEFAULTS

    v = {**REFERENCE_DEFAULTS, **params}
    strings = [v[name].encode() for name in ("demo_file", "formulation", "canonical_clock", "regression", "integrator")]
    keep.extend(strings)
    return ReferenceParams(
        int(v["coupling"]),
        int(v["phase_stop"]),
        v["tau_dmp"],
        v["k"],
        v["d"],
        v["alpha_s"],
        v["a_sig"],
        v["c_sig"],
        (D * 3)(*v["g"]),
        strings[0],
        int(v["n_kernels"]),
        strings[1],
        strings[2],
        strings[3],
        strings[4],
        int(v["goal_input"]),
        v["alpha_g"],
    )


def c_reference(lib, params: dict):
    """(status, ReferenceState, its buffer, message) of reference_init."""
    keep: list = []
    p = c_params(params, keep)
    buf = ctypes.create_string_buffer(ctypes.sizeof(ReferenceState) + 4096)
    state = ReferenceState.from_buffer(buf)
    why = why_buffer()
    status = lib.reference_init(ctypes.byref(state), ctypes.byref(p), why, len(why))
    return status, state, buf, why.value.decode()


def write_demo_csv(path, rng):
    """A demonstration CSV: a wobbly minimum-jerk-like motion, non-uniform times, 4 columns."""
    t = np.cumsum(rng.uniform(0.004, 0.006, 600))
    t -= t[0]
    r = t / t[-1]
    y = np.array([0.1, -0.2, 0.3]) + np.outer(10 * r**3 - 15 * r**4 + 6 * r**5, [0.3, 0.2, -0.25])
    y += 0.01 * np.sin(np.outer(r, [7.0, 11.0, 5.0])) * (r * (1 - r))[:, None]
    np.savetxt(path, np.column_stack([t, y]), delimiter=",", header="t,x,y,z", comments="", fmt="%.17g")


ROLLOUTS = [
    {},
    {"coupling": False},
    {"integrator": "euler"},
    {"goal_input": True},
    {"goal_input": True, "integrator": "euler"},
    {"formulation": "classic"},
    {"formulation": "classic", "goal_input": True},
    {"formulation": "bio", "canonical_clock": "linear", "regression": "lwr"},
    {"formulation": "classic", "canonical_clock": "exponential", "coupling": False, "goal_input": True},
    {"n_kernels": 2, "tau_dmp": 1.5, "a_sig": 0.0},
    {"n_kernels": 120, "alpha_s": 6.0, "k": 900.0, "d": 60.0, "c_sig": 0.05},
    {"phase_stop": False, "c_sig": 0.01},
    {"demo": True},
    {"demo": True, "goal_input": True},
    {"demo": True, "formulation": "classic", "regression": "lwr", "integrator": "euler"},
    {"demo": True, "coupling": False, "goal_input": True, "tau_dmp": 2.0},
]


@pytest.mark.parametrize("case", range(len(ROLLOUTS)))
def test_reference_rollout(lib, tmp_path, case):
    """A whole run of the C reference generator against fmu_sources.cores.coupled_dmp.ReferenceGenerator driven
    with the same inputs: outputs() before the latch at moving p and g (placed at rest there), the
    latch at the first step, a robot that lags (the phase stop of eq. 8 acts), a goal change after the
    latch (ignored with one warning, or followed by the goal filter), every output compared each step."""
    rng = np.random.default_rng(500 + case)
    params = dict(ROLLOUTS[case])
    if params.pop("demo", False):
        path = tmp_path / "demo.csv"
        write_demo_csv(path, rng)
        params["demo_file"] = str(path)
    params["g"] = (0.4, 0.2, 0.2)
    ref = ReferenceGenerator(params)
    messages = []
    ref.warn = messages.append
    status, state, _buf, message = c_reference(lib, params)
    assert status == 0, message
    why = why_buffer()
    y_ref, y_c = np.zeros(17), np.zeros(17)
    p = np.array([0.0, -0.2, -0.2])
    g = np.array(params["g"])
    worst = 0.0
    h = 0.002 if "euler" not in params.get("integrator", "") else 0.001
    # before the latch: outputs at a few p and g
    for _ in range(3):
        p = p + rng.normal(0.0, 0.01, 3)
        g = g + rng.normal(0.0, 0.01, 3)
        u = vec(np.concatenate([p, g]))
        ref.outputs(0.0, u, y_ref)
        assert lib.reference_outputs(ctypes.byref(state), 0.0, pointer(u), 6, pointer(y_c), why, len(why)) == 0
        worst = max(worst, output_error(y_c, y_ref, ref.dmp))
    warnings = 0
    steps = 1500
    for i in range(steps):
        t = i * h
        if i == steps // 2:
            g = g + np.array([0.05, -0.03, 0.02])  # a goal change after the latch
        u = vec(np.concatenate([p, g]))
        ref.outputs(t, u, y_ref)
        assert lib.reference_outputs(ctypes.byref(state), t, pointer(u), 6, pointer(y_c), why, len(why)) == 0, why.value
        worst = max(worst, output_error(y_c, y_ref, ref.dmp))
        ref.step(t, h, u)
        warning = ctypes.c_int(-1)
        assert lib.reference_step(ctypes.byref(state), t, h, pointer(u), 6, ctypes.byref(warning), why, len(why)) == 0
        if warning.value:
            warnings += 1
            assert why.value.decode() == messages[-1]
        # the robot: lags behind the reference, pushed away for a while (the phase stop acts)
        push = np.array([0.0, 0.0, 0.15]) if steps // 5 < i < steps // 3 else 0.0
        p = p + h * (y_ref[3:6] + 20.0 * (y_ref[0:3] + push - p))
    assert warnings == len(messages) == (0 if params.get("goal_input") else 1)
    assert state.latched == 1
    assert worst <= TOL


def test_reference_no_goal_input(lib):
    """u = [p] only (no g): the goal stays params["g"]; no warning."""
    params = {"g": (0.3, 0.1, 0.0)}
    ref = ReferenceGenerator(params)
    status, state, _buf, _ = c_reference(lib, params)
    assert status == 0
    why = why_buffer()
    y_ref, y_c = np.zeros(17), np.zeros(17)
    p = np.array([0.0, 0.0, 0.0])
    for i in range(300):
        u = vec(p)
        ref.outputs(i * 0.01, u, y_ref)
        lib.reference_outputs(ctypes.byref(state), i * 0.01, pointer(u), 3, pointer(y_c), why, len(why))
        assert output_error(y_c, y_ref, ref.dmp) <= TOL
        ref.step(i * 0.01, 0.01, u)
        warning = ctypes.c_int(-1)
        assert (
            lib.reference_step(ctypes.byref(state), i * 0.01, 0.01, pointer(u), 3, ctypes.byref(warning), why, len(why))
            == 0
        )
        assert warning.value == 0
        p = p + 0.01 * y_ref[3:6]


def test_reference_state_copy(lib):
    """The FMU state is a memcpy of ReferenceState: a copy taken mid-run and restored gives the same run."""
    params = {"goal_input": True}
    status, state, buf, _ = c_reference(lib, params)
    why = why_buffer()
    out = np.zeros(17)

    def run(s, steps, start):
        p = np.array(start)
        for i in range(steps):
            u = vec(np.concatenate([p, [0.4, 0.2, 0.2 + 0.001 * i]]))
            lib.reference_outputs(ctypes.byref(s), 0.0, pointer(u), 6, pointer(out), why, len(why))
            lib.reference_step(ctypes.byref(s), 0.0, 0.01, pointer(u), 6, None, why, len(why))
            p = p + 0.01 * out[3:6]
        return out.copy()

    run(state, 50, [0.0, 0.0, 0.0])
    saved = ctypes.create_string_buffer(buf.raw, len(buf))
    first = run(state, 100, [0.1, 0.0, 0.0])
    ctypes.memmove(buf, saved, len(buf))
    assert np.array_equal(run(state, 100, [0.1, 0.0, 0.0]), first)


def test_reference_refusals(lib, tmp_path):
    """The refusals of ReferenceGenerator in its words: a non-finite p or g before the latch (_place),
    h <= 0, a non-finite |e| after the latch (adaptive_tau), a missing or bad demo_file (from_csv's
    message behind "demo_file '...': "), a bad choice of a String parameter (checks.check_value)."""
    why = why_buffer()
    y = np.zeros(17)
    status, state, _buf, _ = c_reference(lib, {})
    ref = ReferenceGenerator({})
    cases = [
        ("outputs", [math.nan, 0.0, 0.0, 0.4, 0.2, 0.2], 0.01),
        ("outputs", [0.0, 0.0, 0.0, 0.4, math.inf, 0.2], 0.01),
        ("step", [0.0, 0.0, 0.0, 0.4, 0.2, math.nan], 0.01),
        ("step", [0.0, 0.0, 0.0, 0.4, 0.2, 0.2], 0.0),
        ("step", [0.0, 0.0, 0.0, 0.4, 0.2, 0.2], -1.0),
    ]
    for call, u, h in cases:
        u = vec(u)
        if call == "outputs":
            code = lib.reference_outputs(ctypes.byref(state), 0.0, pointer(u), 6, pointer(y), why, len(why))
        else:
            code = lib.reference_step(ctypes.byref(state), 0.0, h, pointer(u), 6, None, why, len(why))
        with pytest.raises(ValueError) as err:
            ref.outputs(0.0, u, y) if call == "outputs" else ref.step(0.0, h, u)
        assert code == 1 and why.value.decode() == str(err.value)
        assert state.latched == 0
    u = vec([0.0, 0.0, 0.0, 0.4, 0.2, 0.2])
    assert lib.reference_step(ctypes.byref(state), 0.0, 0.01, pointer(u), 6, None, why, len(why)) == 0
    ref.step(0.0, 0.01, u)
    bad = vec([math.nan, 0.0, 0.0, 0.4, 0.2, 0.2])
    for call in ("outputs", "step"):
        if call == "outputs":
            code = lib.reference_outputs(ctypes.byref(state), 0.0, pointer(bad), 6, pointer(y), why, len(why))
        else:
            code = lib.reference_step(ctypes.byref(state), 0.0, 0.01, pointer(bad), 6, None, why, len(why))
        with pytest.raises(ValueError) as err:
            ref.outputs(0.0, bad, y) if call == "outputs" else ref.step(0.0, 0.01, bad)
        assert code == 1 and why.value.decode() == str(err.value)
    bad_csv = tmp_path / "bad.csv"
    bad_csv.write_text("t,x,y,z\n0,0,0,0\n0.1,0,abc,0\n")
    for params in (
        {"demo_file": str(tmp_path / "missing.csv")},
        {"demo_file": str(bad_csv)},
        {"formulation": "neural"},
        {"canonical_clock": "sundial"},
        {"regression": "magic"},
        {"integrator": "leapfrog"},
    ):
        status, _state, _b, message = c_reference(lib, params)
        with pytest.raises(ValueError) as err:
            ReferenceGenerator(params)
        assert status == 1 and message == str(err.value)
