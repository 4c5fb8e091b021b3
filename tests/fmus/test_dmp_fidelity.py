"""DMP fidelity options (issue 12, point 1): the Euler integrator, LWR weights (eq. 15), demonstration
CSVs with velocity and acceleration columns, and the FMU parameters ``regression`` and ``integrator``
against the library for every combination.
"""

from __future__ import annotations

import itertools
import math
import zipfile
from xml.etree import ElementTree

import numpy as np
import pytest

from co_sim.export.crosscheck import q_signal
from co_sim.simulation.fmu_instance import ExtractedFmu, FmuError, FmuInstance
from fmu_sources import dmp
from fmu_sources.cores.coupled_dmp import SYNTHETIC_SAMPLES, ReferenceGenerator
from fmu_sources.dmp.canonical import LINEAR_CLOCK_GATING_DECAY
from tests.conftest import GOAL, P0, TAU
from tests.fmu_fixtures import H, build_all, run_fmu
from tests.unit.test_dmp_coupled import paper_rk4_step

REGRESSIONS = ("least_squares", "lwr")
INTEGRATORS = ("rk4", "euler")
A_SIG, C_SIG = 300.0, 0.13


def wiggly_demo(samples: int = 1501, duration: float = 3.0) -> dmp.Demonstration:
    """Minimum jerk from P0 to GOAL plus a lateral bump, with exact derivatives (not min-jerk: LWR != LS)."""
    base = dmp.minimum_jerk(P0, GOAL, duration, samples)
    r = base.t / duration
    w = 2 * math.pi / duration
    bump = np.array([0.0, 0.05, -0.03])
    shape = np.sin(math.pi * r) ** 2  # zero with zero slope at both ends
    d_shape = math.pi / duration * np.sin(2 * math.pi * r)
    dd_shape = math.pi * w / duration * np.cos(2 * math.pi * r)
    return dmp.from_arrays(
        base.t,
        base.y + shape[:, None] * bump,
        base.yd + d_shape[:, None] * bump,
        base.ydd + dd_shape[:, None] * bump,
    )


# ---- Euler integrator: one step against eqs. (3), (8), (9) written out ---------------------------------


def euler_step_by_hand(ref: dmp.CoupledDmp, p: np.ndarray, dt: float):
    """One explicit Euler step of eqs. (3), (8), (9) (bio) or Ijspeert 2013 (classic), term by term."""
    m = ref.model
    k, d, g, y0 = m.k, m.d, m.goal, m.start
    y_d, y, z_d, z, s = ref.y_d.copy(), ref.y.copy(), ref.z_d.copy(), ref.z.copy(), ref.phase
    e = p - y if ref.coupling else p - y_d
    tau_a = m.tau * (1 + math.exp(A_SIG * (np.linalg.norm(e) - C_SIG)))  # eq. (8), third line
    psi = np.exp(-m.widths * (s - m.centers) ** 2)  # eq. (4) kernels
    phi = (m.weights @ psi) / psi.sum()
    if m.formulation == "bio":
        f = phi * s  # eq. (4)
        tau_dz_d = k * (g - y_d) - d * z_d - k * (g - y0) * s + k * f  # eq. (8)
        tau_dz = k * (g - y) - d * z - k * (g - y0) * s - k * e + k * f  # eq. (9)
        s_next = s + dt / tau_a * (-m.alpha_s * s)  # eq. (3)
    else:
        u = math.exp(-LINEAR_CLOCK_GATING_DECAY * s)
        tau_dz_d = d * (k / d * (g - y_d) - z_d) + u * (g - y0) * phi
        tau_dz = d * (k / d * (g - y) - z) + u * (g - y0) * phi - k * e
        s_next = s + dt / tau_a
    if not ref.coupling:
        tau_dz = tau_dz_d
    return (
        y_d + dt / tau_a * z_d,
        y + dt / tau_a * z,
        z_d + dt / tau_a * tau_dz_d,
        z + dt / tau_a * tau_dz,
        s_next,
    )


@pytest.mark.parametrize("coupled", [True, False])
@pytest.mark.parametrize("formulation,clock", [("bio", "exponential"), ("classic", "linear")])
def test_euler_step_is_eq_9_by_hand(demo, formulation, clock, coupled):
    model = dmp.learn(demo, n_kernels=30, formulation=formulation, canonical_clock=clock)
    ref = dmp.CoupledDmp(model, a_sig=A_SIG, c_sig=C_SIG, coupling=coupled, integrator="euler")
    rng = np.random.default_rng(1)
    dt = 2e-3  # the paper's 500 Hz loop
    stopped = 0
    for i in range(2500):
        p = ref.y + 0.03 * rng.standard_normal(3) + np.array([0.15, 0.0, 0.0]) * (800 <= i < 900)
        expected = euler_step_by_hand(ref, p, dt)
        if i % 2:
            ref.evaluate(p)  # the controller's cycle: tau_a from evaluate, reused by step
        stopped += ref.tau_a > 10 * model.tau
        ref.step(p, dt)
        for ours, theirs in zip((ref.y_d, ref.y, ref.z_d, ref.z), expected[:4]):
            np.testing.assert_allclose(ours, theirs, rtol=1e-12, atol=1e-12)
        assert ref.phase == pytest.approx(expected[4], rel=1e-14, abs=1e-300)
    assert stopped > 10  # the push stopped the phase
    assert ref.phase < 0.5 if clock == "exponential" else ref.phase > 0.5  # and it moved elsewhere


def test_rk4_is_the_default_and_stays_rk4_of_eqs_8_and_9(bio_model):
    default = dmp.CoupledDmp(bio_model, a_sig=A_SIG, c_sig=C_SIG)
    rk4 = dmp.CoupledDmp(bio_model, a_sig=A_SIG, c_sig=C_SIG, integrator="rk4")
    euler = dmp.CoupledDmp(bio_model, a_sig=A_SIG, c_sig=C_SIG, integrator="euler")
    assert default.integrator == "rk4"
    state, s = np.concatenate([P0, np.zeros(3), P0, np.zeros(3)]), 1.0
    for i in range(1500):
        p = rk4.y + np.array([0.12, 0.0, 0.0]) * (500 <= i < 600)
        state, s = paper_rk4_step(state, s, p, 1e-3, bio_model, A_SIG, C_SIG, True)
        for ref in (default, rk4, euler):
            ref.step(p, 1e-3)
        assert np.array_equal(default.state, rk4.state)
        np.testing.assert_allclose(np.concatenate([rk4.y_d, rk4.z_d, rk4.y, rk4.z]), state, rtol=1e-10, atol=1e-12)
    assert np.abs(euler.y - rk4.y).max() > 1e-6  # the other integrator


def test_euler_is_first_order(bio_model):
    """Global error of explicit Euler ~ C h: halving dt halves the distance to the RK4 solution."""

    def run(integrator, dt):
        ref = dmp.CoupledDmp(bio_model, coupling=False, phase_stop=False, integrator=integrator)
        return dmp.rollout(ref, 4.0, dt).y_d

    exact = run("rk4", 1e-4)
    err = {dt: np.abs(run("euler", dt) - exact[:: round(dt / 1e-4)]).max() for dt in (1e-3, 2e-3)}
    assert 1.8 < err[2e-3] / err[1e-3] < 2.2
    assert err[2e-3] < 1e-3  # still sub-millimetre at the paper's 500 Hz


@pytest.mark.parametrize("clock", ["exponential", "linear"])
def test_euler_state_restores_bit_exactly(demo, clock):
    model = dmp.learn(demo, n_kernels=30, canonical_clock=clock)
    ref = dmp.CoupledDmp(model, integrator="euler")
    p = P0 + np.array([0.02, 0.0, 0.01])
    for _ in range(300):
        ref.evaluate(p)
        ref.step(p, 2e-3)
    saved = ref.state
    first = []
    for _ in range(200):
        ref.step(p, 2e-3)
        first.append(ref.state)
    other = dmp.CoupledDmp(model, integrator="euler")
    other.set_state(saved)
    for row in first:
        other.step(p, 2e-3)
        assert np.array_equal(other.state, row)


def test_unknown_integrator_is_refused(bio_model):
    with pytest.raises(ValueError, match="integrator must be one of rk4, euler; got 'rk45'"):
        dmp.CoupledDmp(bio_model, integrator="rk45")


# ---- LWR against eq. (15), per kernel ---------------------------------------------------------------------


def test_lwr_weights_are_eq_15_per_kernel():
    """w_i = sum_t psi_i s f_target / sum_t psi_i s^2, f_target of eq. (15), each kernel on its own."""
    demo = wiggly_demo()
    model = dmp.learn(demo, n_kernels=30, regression="lwr")
    k, d, tau, alpha_s = model.k, model.d, model.tau, model.alpha_s
    g, y0 = demo.y[-1], demo.y[0]
    assert tau == demo.duration and np.array_equal(model.goal, g)
    s = np.exp(-alpha_s * demo.t / tau)  # eq. (3)
    f_target = (tau**2 * demo.ydd + tau * d * demo.yd - k * (g - demo.y) + k * np.outer(s, g - y0)) / k  # (15)
    for i, (c, h) in enumerate(zip(model.centers, model.widths)):
        psi = np.exp(-h * (s - c) ** 2)
        for axis in range(3):
            w = np.sum(psi * s * f_target[:, axis]) / np.sum(psi * s * s)
            assert model.weights[axis, i] == pytest.approx(w, rel=1e-9, abs=1e-9 * np.abs(model.weights).max())
    ls = dmp.learn(demo, n_kernels=30)
    assert np.abs(ls.weights - model.weights).max() > 1e-3 * np.abs(model.weights).max()  # not least squares


@pytest.mark.parametrize("formulation", ["bio", "classic"])
def test_synthetic_demo_scales_the_lwr_weights_too(formulation):
    """The reference generator's unit-span learning + span scaling is learn(minimum_jerk, lwr) to rounding."""
    ref = ReferenceGenerator({"formulation": formulation, "regression": "lwr"})
    ref.step(0.0, H, P0)
    clock = "exponential" if formulation == "bio" else "linear"
    direct = dmp.learn(
        dmp.minimum_jerk(P0, GOAL, TAU, samples=SYNTHETIC_SAMPLES),
        formulation=formulation,
        canonical_clock=clock,
        regression="lwr",
    )
    ours = ref.dmp.model.weights
    np.testing.assert_allclose(ours, direct.weights, rtol=1e-12, atol=1e-12 * np.abs(direct.weights).max())
    least_squares = ReferenceGenerator({"formulation": formulation})
    least_squares.step(0.0, H, P0)
    assert np.abs(least_squares.dmp.model.weights - ours).max() > 1e-3 * np.abs(ours).max()


# ---- demonstration CSV with velocity and acceleration columns -------------------------------------------


def test_csv_velocities_are_used_as_given(tmp_path):
    """A coarse demo's exact derivatives differ from its finite differences; from the CSV the exact ones
    are learned, as from arrays carrying them, and the weights differ from the finite-difference ones."""
    demo = wiggly_demo(samples=61)
    path = tmp_path / "demo.csv"
    dmp.to_csv(demo, path, derivatives=True)
    back = dmp.from_csv(path)
    for name in ("t", "y", "yd", "ydd"):
        assert np.array_equal(getattr(back, name), getattr(demo, name)), name
    for regression in REGRESSIONS:
        from_file = dmp.learn(back, regression=regression).weights
        from_arrays = dmp.learn(dmp.from_arrays(demo.t, demo.y, demo.yd, demo.ydd), regression=regression).weights
        differenced = dmp.learn(dmp.from_arrays(demo.t, demo.y), regression=regression).weights
        assert np.array_equal(from_file, from_arrays)
        assert np.abs(from_file - differenced).max() > 1e-3 * np.abs(from_file).max()
    positions = tmp_path / "positions.csv"
    dmp.to_csv(demo, positions)
    assert np.array_equal(dmp.from_csv(positions).yd, dmp.from_arrays(demo.t, demo.y).yd)


def test_csv_columns_by_header_name_or_by_count(tmp_path):
    demo = wiggly_demo(samples=41)
    cols = {
        "t": demo.t,
        **{
            f"{p}{a}": arr[:, j]
            for p, arr in (("", demo.y), ("d", demo.yd), ("dd", demo.ydd))
            for j, a in enumerate("xyz")
        },
    }
    order = ["ddz", "y", "dx", "t", "z", "ddx", "dz", "x", "ddy", "dy"]
    shuffled = tmp_path / "shuffled.csv"
    np.savetxt(
        shuffled,
        np.column_stack([cols[c] for c in order]),
        delimiter=",",
        header=" , ".join(order),
        comments="# a demonstration\n",
        fmt="%.17g",
    )
    back = dmp.from_csv(shuffled)
    assert all(np.array_equal(getattr(back, n), getattr(demo, n)) for n in ("y", "yd", "ydd"))
    names = dmp.demonstration.CSV_COLUMNS
    for count, given in ((4, ()), (7, ("yd",)), (10, ("yd", "ydd"))):
        plain = tmp_path / f"plain{count}.csv"
        np.savetxt(plain, np.column_stack([cols[c] for c in names[:count]]), delimiter=",", fmt="%.17g")
        back = dmp.from_csv(plain)
        finite_differences = dmp.from_arrays(demo.t, demo.y, *(getattr(demo, n) for n in given))
        for n in ("y", "yd", "ydd"):
            assert np.array_equal(getattr(back, n), getattr(finite_differences, n)), (count, n)
    accelerations_only = tmp_path / "acc.csv"
    accelerations_only.write_text("t,x,y,z,ddx,ddy,ddz\n0,0,0,0,1,2,3\n1,1,1,1,4,5,6\n")
    back = dmp.from_csv(accelerations_only)
    assert np.array_equal(back.ydd, [[1, 2, 3], [4, 5, 6]]) and np.array_equal(back.yd, np.ones((2, 3)))


@pytest.mark.parametrize(
    "content,message",
    [
        ("t,x,y,z,vx\n0,0,0,0,0\n1,1,1,1,1\n", "unknown column 'vx'"),
        ("t,x,y,z,dx,dy\n0,0,0,0,0,0\n1,1,1,1,1,1\n", "lacks column 'dz'"),
        ("t,x,y,dx,dy,dz\n0,0,0,0,0,0\n1,1,1,1,1,1\n", "lacks column 'z'"),
        ("t,x,y,z,x\n0,0,0,0,0\n1,1,1,1,1\n", "column 'x' appears 2 times"),
        ("t,x,y,z,dx,dy,dz\n0,0,0,0,0,0,0\n1,1,1,1,1,1\n", "line 3: must have 7 columns"),
        ("t,x,y,z,dx,dy,dz\n0,0,0,0,0,0,0\n\n1,1,1,1,1,nan,1\n", "line 4, column 'dy': non-finite value nan"),
        ("0,0,0,0,0\n1,1,1,1,1\n", "without a header a row has 4 columns"),
        ("t,x,y,z,dx,dy,dz\n0,0,0,0,0,0,0\n1,1,1,1,1,one,1\n", "line 3, column 'dy' holds 'one'"),
        ("# nothing\n", "at least 2 samples"),
    ],
)
def test_malformed_csv_names_file_line_and_column(tmp_path, content, message):
    path = tmp_path / "broken.csv"
    path.write_text(content)
    with pytest.raises(ValueError, match=message) as info:
        dmp.from_csv(path)
    assert "broken.csv" in str(info.value)


# ---- the FMUs against the library, every combination ----------------------------------------------------


@pytest.fixture(scope="module")
def fmu_paths():
    return build_all()


@pytest.fixture(scope="module")
def fmus(fmu_paths):
    extracted = {name: ExtractedFmu(fmu_paths[name]) for name in ("CoupledDmp", "CoupledDmpController_cartesian3")}
    yield extracted
    for fmu in extracted.values():
        fmu.cleanup()


@pytest.fixture(scope="module")
def demo_files(tmp_path_factory):
    """The same demonstration as a t,x,y,z file (derivatives by differences) and with its derivative columns."""
    folder = tmp_path_factory.mktemp("fidelity")
    demo = wiggly_demo(samples=751)
    files = {"positions": folder / "positions.csv", "derivatives": folder / "derivatives.csv"}
    dmp.to_csv(demo, files["positions"])
    dmp.to_csv(demo, files["derivatives"], derivatives=True)
    return files


def library_model(path, regression: str) -> dmp.DmpModel:
    """The DMP the FMU learns from ``path``: learned at the file's duration, then scaled to tau = 4 s and g."""
    return dmp.learn(dmp.from_csv(path), n_kernels=30, regression=regression).with_tau(TAU).with_goal(GOAL)


def library_run(model: dmp.DmpModel, integrator: str, p_rows: np.ndarray) -> np.ndarray:
    """CoupledDmp driven by p_rows: y, y_dot, y_ddot, y_d, e, s, tau_a at each t_i, then a step of H."""
    ref = dmp.CoupledDmp(model.with_start(p_rows[0]), a_sig=A_SIG, c_sig=C_SIG, integrator=integrator)
    out = np.zeros((len(p_rows), 17))
    for i, p in enumerate(p_rows):
        ref.evaluate(p)
        out[i] = [*ref.y, *ref.y_dot, *ref.y_ddot, *ref.y_d, *ref.e, ref.phase, ref.tau_a]
        ref.step(p, H)
    return out


def follow_signal(t: float) -> np.ndarray:
    """A robot near the motion, pushed 0.2 m off it over [0.5, 0.7] s: |e| crosses c_sig, the phase stops."""
    r = min(t / TAU, 1.0)
    return P0 + (GOAL - P0) * (10 * r**3 - 15 * r**4 + 6 * r**5) + np.array([0.2, 0.0, 0.0]) * (0.5 <= t < 0.7)


COMBINATIONS = list(itertools.product(REGRESSIONS, INTEGRATORS, ("positions", "derivatives")))


@pytest.mark.parametrize("regression,integrator,demo_kind", COMBINATIONS)
def test_coupled_dmp_fmu_equals_library(fmus, demo_files, regression, integrator, demo_kind):
    steps = 1500
    path = demo_files[demo_kind]
    params = {
        "demo_file": str(path),
        "regression": regression,
        "integrator": integrator,
        "a_sig": A_SIG,
        "c_sig": C_SIG,
        "g": GOAL.tolist(),
        "tau_dmp": TAU,
    }
    outputs = ("y", "y_dot", "y_ddot", "y_d", "e", "s", "tau_a")
    out = run_fmu(fmus["CoupledDmp"], params, ("p",), outputs, follow_signal, steps, name="fidelity")
    p_rows = np.array([follow_signal(i * H) for i in range(steps)])
    ref = library_run(library_model(path, regression), integrator, p_rows)
    assert np.abs(out - ref).max() < 1e-12
    assert out[:, 16].max() > 10 * TAU  # the phase stop acted
    assert np.abs(out[-1, 9:12] - out[0, 9:12]).max() > 0.05  # y_d moved


def test_fmu_options_change_the_motion(fmus, demo_files):
    """Each option matters inside the FMU: y_d differs between the choices (no option silently ignored)."""
    runs = {}
    for regression, integrator, kind in COMBINATIONS:
        params = {"demo_file": str(demo_files[kind]), "regression": regression, "integrator": integrator}
        runs[regression, integrator, kind] = run_fmu(
            fmus["CoupledDmp"], params, ("p",), ("y_d",), lambda t: P0, 1000, name="options"
        )
    for a, b in itertools.combinations(runs, 2):
        assert np.abs(runs[a] - runs[b]).max() > 1e-9, (a, b)


@pytest.mark.parametrize("regression,integrator", list(itertools.product(REGRESSIONS, INTEGRATORS)))
def test_controller_fmu_dmp_equals_library(fmus, demo_files, regression, integrator):
    """The controller's reference (y, y_d, e, s, tau_a) is the library CoupledDmp driven by its own p = FK(q)."""
    _, signal = q_signal("cartesian3")
    steps = 1000
    path = demo_files["derivatives"]
    params = {"demo_file": str(path), "regression": regression, "integrator": integrator}
    outputs = ("p", "y", "y_d", "e", "s", "tau_a")
    out = run_fmu(fmus["CoupledDmpController_cartesian3"], params, ("q", "qd"), outputs, signal, steps, name="ctl")
    ref = library_run(library_model(path, regression), integrator, out[:, 0:3])
    expected = np.column_stack([ref[:, 0:3], ref[:, 9:12], ref[:, 12:15], ref[:, 15:17]])
    assert np.abs(out[:, 3:] - expected).max() < 1e-12
    assert np.abs(out[-1, 6:9] - out[0, 6:9]).max() > 0.01  # y_d moved


@pytest.mark.parametrize("name", ["CoupledDmp", "CoupledDmpController_cartesian3", "CoupledDmpController_panda"])
def test_fmus_declare_regression_and_integrator(fmu_paths, name):
    with zipfile.ZipFile(fmu_paths[name]) as z:
        root = ElementTree.fromstring(z.read("modelDescription.xml"))
    found = {sv.get("name"): sv for sv in root.find("ModelVariables")}
    for parameter, start, equation in (("regression", "least_squares", "(15)"), ("integrator", "rk4", "9")):
        sv = found[parameter]
        assert sv.get("causality") == "parameter" and sv.find("String").get("start") == start
        assert equation in sv.get("description")
    assert "dx,dy,dz" in found["demo_file"].get("description")


@pytest.mark.parametrize("name", ["CoupledDmp", "CoupledDmpController_cartesian3"])
@pytest.mark.parametrize(
    "parameter,value,allowed", [("regression", "ridge", "least_squares, lwr"), ("integrator", "rk45", "rk4, euler")]
)
def test_bad_option_is_refused_naming_parameter_value_and_choices(fmus, name, parameter, value, allowed):
    inst = FmuInstance(fmus[name], "bad_option", logging=False)
    try:
        with pytest.raises(FmuError, match="exitInitializationMode returned fmi2Error"):
            inst.initialize({parameter: value})
        errors = [m for m in inst.messages if m.startswith("[error]")]
        assert errors and f"{parameter} must be one of {allowed}, got {value!r}" in errors[0]
    finally:
        inst.free()
