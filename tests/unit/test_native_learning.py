"""The C demonstration reader, minimum-jerk motion and weight learning (fmu_sources/native:
demonstration.c, dmp_learning.c) against fmu_sources.dmp.demonstration and fmu_sources.dmp.learning.

CSV files with 4, 7 and 10 columns (and the orientation group), with and without a header, with
comments, blank lines, CRLF and odd spacing, uniform and non-uniform times (numpy.gradient's two
forms, edge_order 1 and 2): the arrays to 1e-12 relative, every refusal with the Python's message.
The minimum-jerk motion to 1e-12. Learned weights: the regression target of eq. (15), lwr to 1e-12
of max |w|, least squares (numpy: an SVD, lstsq; the C: Householder QR with column pivoting) to
1e-10 of max |w|.
"""

from __future__ import annotations

import ctypes
import math

import numpy as np
import pytest

from fmu_sources.dmp.demonstration import from_arrays, from_csv, minimum_jerk
from fmu_sources.dmp.learning import learn
from tests.native_lib import pointer
from tests.unit.test_native_dmp import Demo, LearnOptions, Model, load, vec, why_buffer

TOL = 1e-12
LSQ_TOL = 1e-10


@pytest.fixture(scope="module")
def lib():
    return load()


def rel_err(c, ref) -> float:
    c, ref = np.asarray(c, dtype=float), np.asarray(ref, dtype=float)
    return float(np.max(np.abs(c - ref)) / max(float(np.max(np.abs(ref))), 1.0))


def arrays(demo: Demo):
    n = demo.n
    t = np.ctypeslib.as_array(demo.t, (n,)).copy()
    return t, *(np.ctypeslib.as_array(getattr(demo, k), (n * 3,)).reshape(n, 3).copy() for k in ("y", "yd", "ydd"))


def c_csv(lib, path):
    """(status, arrays or None, message) of dmp_demo_from_csv."""
    demo, why = Demo(), why_buffer()
    status = lib.dmp_demo_from_csv(str(path).encode(), ctypes.byref(demo), why, len(why))
    result = arrays(demo) if status == 0 else None
    lib.dmp_demo_free(ctypes.byref(demo))
    return status, result, why.value.decode()


def py_csv(path):
    try:
        return from_csv(path), ""
    except ValueError as err:
        return None, str(err)


def assert_same_demo(got, ref):
    t, y, yd, ydd = got
    for a, b in ((t, ref.t), (y, ref.y), (yd, ref.yd), (ydd, ref.ydd)):
        assert a.shape == b.shape
        assert rel_err(a, b) <= TOL


def sample_motion(rng, n, uniform):
    t = np.arange(n) * 0.01 if uniform else np.cumsum(rng.uniform(0.005, 0.02, n))
    t = t + rng.uniform(-1.0, 1.0)  # from_arrays shifts t to start at 0
    y = np.column_stack([np.sin(t * f + ph) for f, ph in zip(rng.uniform(0.5, 3, 3), rng.uniform(0, 3, 3))])
    return t, y


def write(path, header, rows, fmt="%.17g", sep="\n"):
    lines = ([header] if header else []) + [",".join(fmt % v for v in row) for row in rows]
    path.write_bytes((sep.join(lines) + sep).encode())


@pytest.mark.parametrize("uniform", [True, False])
@pytest.mark.parametrize("columns", [4, 7, 10])
@pytest.mark.parametrize("header", [False, True])
@pytest.mark.parametrize("n", [2, 3, 50])
def test_csv_columns(lib, tmp_path, uniform, columns, header, n):
    """from_csv with 4, 7 or 10 columns, positional or by a header in a shuffled order; missing
    derivatives by numpy.gradient (edge_order 2 from 3 samples, uniform or not), given ones as they are."""
    rng = np.random.default_rng(columns * 100 + n + 7 * uniform + 3 * header)
    t, y = sample_motion(rng, n, uniform)
    data = [t[:, None], y]
    if columns >= 7:
        data.append(rng.normal(size=(n, 3)))
    if columns == 10:
        data.append(rng.normal(size=(n, 3)))
    data = np.hstack(data)
    names = ["t", "x", "y", "z", "dx", "dy", "dz", "ddx", "ddy", "ddz"][:columns]
    path = tmp_path / "demo.csv"
    if header:
        order = rng.permutation(columns)
        write(path, " , ".join(names[j] for j in order), data[:, order])
    else:
        write(path, None, data)
    status, got, message = c_csv(lib, path)
    ref, error = py_csv(path)
    assert status == 0 and error == "", (message, error)
    assert_same_demo(got, ref)


def test_csv_format_details(lib, tmp_path):
    """Comments, blank lines, CRLF, whitespace, underscores in numbers (Python's float), the orientation
    columns (by header name; only checked, not kept), a path with ./ and //."""
    rng = np.random.default_rng(2)
    t, y = sample_motion(rng, 20, False)
    q = rng.normal(size=(20, 4))
    lines = ["# a demonstration", "", "  # indented comment", " qw, t ,x,y,z,qx,qy,qz "]
    for i in range(20):
        lines.append(
            ",".join(repr(float(v)) for v in (q[i, 0], t[i], y[i, 0], y[i, 1], y[i, 2], q[i, 1], q[i, 2], q[i, 3]))
        )
        if i == 5:
            lines += ["   ", "#x"]
    path = tmp_path / "odd.csv"
    path.write_bytes("\r\n".join(lines).encode())
    status, got, message = c_csv(lib, path)
    ref, error = py_csv(path)
    assert status == 0 and error == "", (message, error)
    assert_same_demo(got, ref)
    path.write_text("t,x,y,z\n0,1_0,.5,5.\n1e-1,+1_0.0_1,-.5E1,  7 \n0.2,INF_,0,0\n")
    status, got, message = c_csv(lib, path)
    ref, error = py_csv(path)
    assert status == 1 and message == error
    path.write_text("t,x,y,z\n0,1_0,.5,5.\n1e-1,+1_0.0_1,-.5E1,  7 \n0.2,1E+0_1,0,0\n")
    status, got, message = c_csv(lib, path)
    ref, error = py_csv(path)
    assert status == 0 and error == "", (message, error)
    assert_same_demo(got, ref)
    sub = tmp_path / "sub"
    sub.mkdir()
    write(sub / "d.csv", "t,x,y,z", np.column_stack([t, y]))
    for name in (f"{sub}//d.csv", f"{sub}/./d.csv", f"{tmp_path}/sub/../sub/d.csv"):
        status, got, message = c_csv(lib, name)
        ref, error = py_csv(name)
        assert status == 0
        assert_same_demo(got, ref)
        status, _, message = c_csv(lib, name + "x")
        _, error = py_csv(name + "x")
        assert message == error


BAD_FILES = {
    "unknown column": "t,x,y,w\n0,0,0,0\n1,1,1,1\n",
    "repeated column": "t,x,y,z,x\n0,0,0,0,0\n1,1,1,1,1\n",
    "missing position": "t,x,y\n0,0,0\n1,1,1\n",
    "partial velocity": "t,x,y,z,dx\n0,0,0,0,0\n1,1,1,1,1\n",
    "partial acceleration": "t,x,y,z,ddx,ddz,ddy,qx\n0,0,0,0,0,0,0,0\n1,1,1,1,1,1,1,1\n",
    "partial orientation": "t,x,y,z,qw,qx\n0,0,0,0,1,0\n1,1,1,1,1,0\n",
    "positional 5": "0,0,0,0,0\n1,1,1,1,1\n",
    "positional 11": "0,0,0,0,0,0,0,0,0,0,0\n1,1,1,1,1,1,1,1,1,1,1\n",
    "row too short": "t,x,y,z\n0,0,0,0\n1,1,1\n",
    "row too long": "0,0,0,0\n1,1,1,1,1\n",
    "not a number": "t,x,y,z\n0,0,0,0\n1,1,abc ,1\n",
    "quoted": "t,x,y,z\n0,0,0,0\n1,1,'1',1\n",
    "double quoted": 't,x,y,z\n0,0,0,0\n1,1,"it\'s",1\n',
    "empty field": "t,x,y,z\n0,0,0,0\n1,1,,1\n",
    "hex": "t,x,y,z\n0,0,0,0\n1,1,0x1p3,1\n",
    "double underscore": "t,x,y,z\n0,0,0,0\n1,1,1__0,1\n",
    "nan": "t,x,y,z\n0,0,0,0\n1,1,nan,1\n",
    "inf": "t,x,y,z\n0,0,0,0\n1,1,-Infinity,1\n",
    "overflow": "t,x,y,z\n0,0,0,0\n1,1,1e999,1\n",
    "time backwards": "t,x,y,z\n0,0,0,0\n0.5,1,1,1\n0.25,1,1,1\n",
    "time repeated": "0,0,0,0\n0.5,1,1,1\n0.5,1,1,1\n",
    "one sample": "t,x,y,z\n0,0,0,0\n",
    "header only": "t,x,y,z\n",
    "empty": "",
    "comments only": "# nothing\n\n",
    "zero quaternion": "t,x,y,z,qw,qx,qy,qz\n0,0,0,0,1,0,0,0\n1,1,1,1,0,0,0,0\n",
    "velocity overflow": "t,x,y,z\n0,0,0,0\n1e-300,1e300,0,0\n",
    "invalid utf-8": b"t,x,y,z\n0,0,0,0\n1,1,\xff,1\n",
    "truncated utf-8": b"t,x,y,z\n0,0,0,0\n1,1,1,1\xe2\x82",
    "bad continuation": b"t,x,y,z\n0,0,0,0\n1,1,\xe2\x28\xa1,1\n",
    "non-ascii header": "t,x,y,é\n0,0,0,0\n1,1,1,1\n",
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_csv_refusals(lib, tmp_path, case):
    """Every refusal of from_csv (and of from_arrays behind it) with the Python's message."""
    path = tmp_path / "bad.csv"
    content = BAD_FILES[case]
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    status, _, message = c_csv(lib, path)
    try:
        from_csv(path)
        error = ""
    except ValueError as err:  # UnicodeDecodeError is one
        error = str(err)
    assert error and status == 1
    assert message == error


def test_csv_missing(lib, tmp_path):
    """A missing file, a folder, and names that need quoting in the message."""
    for name in (tmp_path / "nope.csv", tmp_path, tmp_path / "it's.csv", tmp_path / 'say "hi".csv', "rel\\dir.csv"):
        status, _, message = c_csv(lib, name)
        _, error = py_csv(name)
        assert status == 1 and message == error


def test_from_arrays(lib):
    """from_arrays: its checks in order (at least 2 samples, finite t and y, t increasing) and the
    derivatives by numpy.gradient when not given."""
    rng = np.random.default_rng(4)
    why = why_buffer()
    for n in (2, 3, 4, 17, 300):
        for uniform in (True, False):
            t, y = sample_motion(rng, n, uniform)
            demo = Demo()
            assert (
                lib.dmp_demo_from_arrays(
                    n, pointer(vec(t)), pointer(vec(y)), None, None, None, ctypes.byref(demo), why, len(why)
                )
                == 0
            )
            assert_same_demo(arrays(demo), from_arrays(t, y))
            lib.dmp_demo_free(ctypes.byref(demo))
            yd = rng.normal(size=(n, 3))
            assert (
                lib.dmp_demo_from_arrays(
                    n, pointer(vec(t)), pointer(vec(y)), pointer(vec(yd)), None, None, ctypes.byref(demo), why, len(why)
                )
                == 0
            )
            assert_same_demo(arrays(demo), from_arrays(t, y, yd))
            lib.dmp_demo_free(ctypes.byref(demo))
    t, y = sample_motion(rng, 5, True)
    for bad_t, bad_y in (
        (t[:1], y[:1]),
        (np.where(np.arange(5) == 2, math.nan, t), y),
        (t, np.where(np.arange(15).reshape(5, 3) == 7, math.inf, y)),
        (t[::-1].copy(), y),
    ):
        demo = Demo()
        n = bad_t.size
        assert (
            lib.dmp_demo_from_arrays(
                n, pointer(vec(bad_t)), pointer(vec(bad_y)), None, None, None, ctypes.byref(demo), why, len(why)
            )
            == 1
        )
        with pytest.raises(ValueError) as err:
            from_arrays(bad_t, bad_y)
        assert why.value.decode() == str(err.value)


def c_minimum_jerk(lib, start, goal, duration, samples):
    demo, why = Demo(), why_buffer()
    status = lib.dmp_minimum_jerk(
        pointer(vec(start)), pointer(vec(goal)), duration, samples, ctypes.byref(demo), why, len(why)
    )
    return status, demo, why.value.decode()


def test_minimum_jerk(lib):
    """y = y0 + (g - y0)(10 r^3 - 15 r^4 + 6 r^5) and its exact derivatives (Flash & Hogan 1985), on
    np.linspace times; the checks of start, goal, duration and samples."""
    rng = np.random.default_rng(6)
    for _ in range(30):
        start, goal = rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)
        duration, samples = rng.uniform(0.1, 20.0), int(rng.integers(2, 3000))
        status, demo, _ = c_minimum_jerk(lib, start, goal, duration, samples)
        assert status == 0
        assert_same_demo(arrays(demo), minimum_jerk(start, goal, duration, samples))
        lib.dmp_demo_free(ctypes.byref(demo))
    for start, goal, duration, samples in (
        ([math.nan, 0, 0], [1, 1, 1], 1.0, 10),
        ([0, 0, 0], [1, math.inf, 1], 1.0, 10),
        ([0, 0, 0], [1, 1, 1], 0.0, 10),
        ([0, 0, 0], [1, 1, 1], math.nan, 10),
        ([0, 0, 0], [1, 1, 1], 1.0, 1),
    ):
        status, _, message = c_minimum_jerk(lib, start, goal, duration, samples)
        with pytest.raises(ValueError) as err:
            minimum_jerk(np.array(start, float), np.array(goal, float), duration, samples)
        assert status == 1 and message == str(err.value)


# ---- learning ------------------------------------------------------------------------------------
def c_learn(
    lib,
    demo: Demo,
    n_kernels=30,
    formulation="bio",
    canonical_clock="exponential",
    k=1600.0,
    d=80.0,
    alpha_s=4.0,
    tau=None,
    regression="least_squares",
    goal=None,
):
    options = LearnOptions(
        n_kernels,
        {"bio": 0, "classic": 1}.get(formulation, 7),
        {"exponential": 0, "linear": 1}[canonical_clock],
        k,
        d,
        alpha_s,
        None if tau is None else ctypes.pointer(ctypes.c_double(tau)),
        {"least_squares": 0, "lwr": 1}.get(regression, 7),
        None if goal is None else pointer(vec(goal)),
    )
    model, why = Model(), why_buffer()
    status = lib.dmp_learn(ctypes.byref(demo), ctypes.byref(options), ctypes.byref(model), why, len(why))
    return status, model, why.value.decode()


def compare_models(model: Model, ref, tol) -> float:
    """The C model against learn()'s DmpModel; returns the weights' error relative to max |w|."""
    n = ref.n_kernels
    assert model.kernels.n == n
    assert rel_err(model.kernels.centers[:n], ref.centers) <= TOL
    assert rel_err(model.kernels.widths[:n], ref.widths) <= TOL
    assert rel_err(model.start[:], ref.start) <= TOL and rel_err(model.goal[:], ref.goal) <= TOL
    assert model.tau == pytest.approx(ref.tau, rel=TOL)
    w = np.array(model.weights[: 3 * n]).reshape(n, 3).T
    err = float(np.max(np.abs(w - ref.weights)) / max(float(np.max(np.abs(ref.weights))), 1e-300))
    assert err <= tol, err
    return err


LEARN_CASES = [
    (formulation, clock, regression, n)
    for formulation in ("bio", "classic")
    for clock in ("exponential", "linear")
    for regression in ("least_squares", "lwr")
    for n in (2, 5, 30, 100)
]


@pytest.mark.parametrize(("formulation", "clock", "regression", "n"), LEARN_CASES)
def test_learn_minimum_jerk(lib, formulation, clock, regression, n):
    """learn() on a minimum-jerk motion (the reference generator's synthetic one and a placed one):
    target of eq. (15), xi = u b, the regression; kernels, start, goal, tau and weights."""
    rng = np.random.default_rng(LEARN_CASES.index((formulation, clock, regression, n)))
    tol = LSQ_TOL if regression == "least_squares" else TOL
    for start, goal, duration, samples in (
        (np.zeros(3), np.ones(3), 4.0, 2001),
        (rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3), rng.uniform(0.5, 8.0), int(rng.integers(200, 3000))),
    ):
        status, demo, _ = c_minimum_jerk(lib, start, goal, duration, samples)
        k = float(rng.uniform(100.0, 3000.0))
        options = dict(
            n_kernels=n,
            formulation=formulation,
            canonical_clock=clock,
            regression=regression,
            k=k,
            d=2 * math.sqrt(k),
            alpha_s=float(rng.uniform(1.0, 8.0)),
            tau=duration,
        )
        ref = learn(minimum_jerk(start, goal, duration, samples), **options)
        status, model, message = c_learn(lib, demo, **options)
        assert status == 0, message
        compare_models(model, ref, tol)
        lib.dmp_demo_free(ctypes.byref(demo))


@pytest.mark.parametrize("regression", ["least_squares", "lwr"])
@pytest.mark.parametrize("formulation", ["bio", "classic"])
def test_learn_csv_demo(lib, tmp_path, regression, formulation):
    """learn() on a demonstration read from a CSV (finite-difference derivatives), with tau and goal
    given or not; an axis without span (classic, start = goal) gets zero weights."""
    rng = np.random.default_rng(9)
    tol = LSQ_TOL if regression == "least_squares" else TOL
    t, y = sample_motion(rng, 400, False)
    y[:, 2] = 0.3 if formulation == "classic" else y[:, 2]  # no span on z
    path = tmp_path / "d.csv"
    write(path, None, np.column_stack([t, y]))
    demo = Demo()
    why = why_buffer()
    assert lib.dmp_demo_from_csv(str(path).encode(), ctypes.byref(demo), why, len(why)) == 0
    for tau, goal in ((None, None), (2.5, None), (None, [0.1, 0.2, 0.3])):
        for clock in ("exponential", "linear"):
            options = dict(formulation=formulation, canonical_clock=clock, regression=regression, tau=tau, goal=goal)
            status, model, message = c_learn(lib, demo, **options)
            if regression == "least_squares" and clock == "linear" and tau is not None and tau < t[-1] - t[0]:
                # the linear phase runs out before the demonstration ends: numpy fails (no basis),
                # the C refuses and says why
                with pytest.raises((np.linalg.LinAlgError, ValueError)):
                    learn(from_csv(path), **options)
                assert status != 0 and message, message
                continue
            ref = learn(from_csv(path), **options)
            assert status == 0, message
            compare_models(model, ref, tol)
    lib.dmp_demo_free(ctypes.byref(demo))


def test_learn_underdetermined(lib):
    """Fewer samples than kernels: np.linalg.lstsq's minimum-norm solution (the C: the minimum-norm
    solution of the pivoted QR's rank-r part)."""
    for samples, n in ((10, 30), (30, 30), (31, 30), (5, 200)):
        status, demo, _ = c_minimum_jerk(lib, [0.0, 0.0, 0.0], [0.4, 0.2, -0.1], 2.0, samples)
        ref = learn(minimum_jerk(np.zeros(3), np.array([0.4, 0.2, -0.1]), 2.0, samples), n_kernels=n)
        status, model, message = c_learn(lib, demo, n_kernels=n)
        assert status == 0, message
        compare_models(model, ref, LSQ_TOL)
        lib.dmp_demo_free(ctypes.byref(demo))


def test_learn_refusals(lib):
    """learn()'s checks in its order: n_kernels >= 2, regression, k, d, tau > 0, alpha_s (the
    exponential phase; for the linear clock DmpModel's), a finite goal."""
    status, demo, _ = c_minimum_jerk(lib, [0.0, 0.0, 0.0], [1.0, 1.0, 1.0], 1.0, 50)
    py_demo = minimum_jerk(np.zeros(3), np.ones(3), 1.0, 50)
    for options in (
        dict(n_kernels=1),
        dict(regression="magic"),
        dict(k=0.0),
        dict(k=math.nan),
        dict(d=-1.0),
        dict(tau=0.0),
        dict(tau=math.inf),
        dict(alpha_s=0.0),
        dict(alpha_s=-2.0, canonical_clock="linear"),
        dict(goal=[0.0, math.nan, 0.0]),
    ):
        status, _, message = c_learn(lib, demo, **options)
        with pytest.raises(ValueError) as err:
            learn(py_demo, **{**options, "goal": None if "goal" not in options else np.array(options["goal"])})
        assert status == 1
        if options.get("regression") == "magic":  # the C takes an enum; the name is refused by the caller
            assert message.startswith("regression must be one of least_squares, lwr")
            continue
        assert message == str(err.value)
    lib.dmp_demo_free(ctypes.byref(demo))
