"""The disturbance source: each force term against its formula, the hand latch, the CSV table, bad input."""

import math

import numpy as np
import pytest

from fmu_sources.cores.disturbance import DisturbanceSource, ForceTable, load_force_table

P = np.array([0.1, -0.2, 0.3])
V = np.array([0.05, 0.02, -0.1])


def evaluate(src: DisturbanceSource, t: float, p=P, v=V) -> np.ndarray:
    y = np.full(3, np.nan)
    src.outputs(t, np.concatenate([p, v]), y)
    return y


# --- declarations and defaults -------------------------------------------------------------------


def test_declarations_names_units_and_defaults_all_off():
    decls = DisturbanceSource.declarations()
    names = [v.name for v in decls]
    assert names[:4] == ["p", "v", "F", "M"]
    assert [v.causality for v in decls[:4]] == ["input", "input", "output", "output"]
    assert all(v.unit and v.description for v in decls)
    units = {v.name: v.unit for v in decls}
    assert (
        units["F"] == "N" and units["M"] == "N.m" and units["hand_damping"] == "N.s/m" and units["weight_g"] == "m/s2"
    )
    defaults = DisturbanceSource.default_params()
    assert set(defaults) == set(names[4:])
    assert defaults["weight_g"] == 9.81 and defaults["table_file"] == ""
    np.testing.assert_array_equal(defaults["wall_normal"], [0.0, 0.0, 1.0])
    src = DisturbanceSource()
    assert src.enabled_terms == []
    np.testing.assert_array_equal(evaluate(src, 1.0), 0.0)


# --- 1. constant + sinusoid (Fig. 2) -------------------------------------------------------------


def test_constant_plus_sinusoid():
    F0, A, omega, phi = np.array([0.4, 0.4, 1.0]), np.array([0.2, 0.2, 0.8]), 0.785, 0.3
    src = DisturbanceSource({"sine_F0": F0, "sine_A": A, "sine_omega": omega, "sine_phi": phi})
    for t in (0.0, 1.3, 7.9):
        np.testing.assert_allclose(evaluate(src, t), F0 + A * math.sin(omega * t + phi), rtol=0, atol=1e-14)
    # constant only
    src = DisturbanceSource({"sine_F0": [1.0, -2.0, 3.0]})
    np.testing.assert_array_equal(evaluate(src, 5.0), [1.0, -2.0, 3.0])


# --- 2. half-sine pulse (Figs. 6, 13) ------------------------------------------------------------


def test_half_sine_pulse_peak_shape_and_window():
    src = DisturbanceSource({"pulse_F": [0.0, 0.0, -50.0], "pulse_on": 2.0, "pulse_duration": 1.0})
    np.testing.assert_allclose(evaluate(src, 2.5), [0.0, 0.0, -50.0], atol=1e-12)  # peak at mid-window
    np.testing.assert_allclose(evaluate(src, 2.25)[2], -50.0 * math.sin(math.pi / 4), atol=1e-12)
    for t in (0.0, 1.999, 3.0, 3.5):
        np.testing.assert_array_equal(evaluate(src, t), 0.0)
    assert evaluate(src, 2.0)[2] == 0.0  # sin(0) at the start


# --- 3. weight switched on (Fig. 11) -------------------------------------------------------------


def test_weight_switched_on():
    src = DisturbanceSource({"weight_mass": 0.5, "weight_on": 8.0, "weight_g": 9.81})
    np.testing.assert_array_equal(evaluate(src, 7.999), 0.0)
    np.testing.assert_allclose(evaluate(src, 8.0), [0.0, 0.0, -0.5 * 9.81])
    np.testing.assert_allclose(evaluate(src, 20.0), [0.0, 0.0, -0.5 * 9.81])


# --- 4. holding hand (Figs. 11-12) ---------------------------------------------------------------

HAND = {"hand_stiffness": 5000.0, "hand_damping": 200.0, "hand_on": 3.5, "hand_off": 8.0}


def test_hand_latches_grab_point_at_t_on_and_acts_only_in_its_window():
    src = DisturbanceSource(HAND)
    p_before, p_grab = np.array([9.0, 9.0, 9.0]), np.array([0.1, 0.2, 0.3])
    np.testing.assert_array_equal(evaluate(src, 3.0, p_before), 0.0)
    assert src.get_state()[0] == 0.0
    np.testing.assert_allclose(evaluate(src, 3.5, p_grab, V), -200.0 * V)  # at the grab point: damping only
    assert src.get_state() == [1.0, 0.1, 0.2, 0.3]
    p = p_grab + np.array([0.01, -0.02, 0.005])
    np.testing.assert_allclose(evaluate(src, 5.0, p, V), -5000.0 * (p - p_grab) - 200.0 * V)
    np.testing.assert_array_equal(evaluate(src, 8.0, p, V), 0.0)  # released at t_off
    assert src.get_state()[1:] == [0.1, 0.2, 0.3]  # the grab point did not move


def test_hand_latch_via_step_and_rollback():
    src = DisturbanceSource(HAND)
    src.step(3.4, 1e-3, np.concatenate([P, V]))
    before = src.get_state()
    assert before[0] == 0.0
    src.step(3.5, 1e-3, np.concatenate([P, V]))  # step is an evaluation too: latches P
    after = src.get_state()
    assert after == [1.0, *P.tolist()]
    # roll back to before t_on: the next evaluation at t >= t_on grabs the new position
    src.set_state(before)
    q = np.array([0.5, 0.5, 0.5])
    evaluate(src, 3.6, q)
    assert src.get_state() == [1.0, 0.5, 0.5, 0.5]
    # restore the latched state: the old grab point is back
    src.set_state(after)
    np.testing.assert_allclose(evaluate(src, 4.0, q, np.zeros(3)), -5000.0 * (q - P))
    # reset: grab again
    src.reset()
    assert src.get_state() == [0.0, 0.0, 0.0, 0.0]
    np.testing.assert_array_equal(evaluate(src, 4.0, q, np.zeros(3)), 0.0)  # grabs q itself


def test_hand_evaluated_before_t_on_releases_latch():
    src = DisturbanceSource(HAND)
    evaluate(src, 4.0, P)
    evaluate(src, 3.0, P)  # a host went back in time without set_state
    assert src.get_state()[0] == 0.0


def test_set_state_rejects_bad_state():
    src = DisturbanceSource(HAND)
    with pytest.raises(ValueError, match="hand state must have 4 entries"):
        src.set_state([1.0, 0.0])
    with pytest.raises(ValueError, match="latched flag must be 0 or 1, got 0.5"):
        src.set_state([0.5, 0.0, 0.0, 0.0])


# --- 5. wall ------------------------------------------------------------------------------------


def test_wall_pushes_only_when_penetrating_and_never_pulls():
    n = np.array([1.0, 1.0, 0.0]) / math.sqrt(2.0)
    src = DisturbanceSource(
        {"wall_stiffness": 1e4, "wall_damping": 50.0, "wall_point": [0.0, 0.0, 0.5], "wall_normal": [2.0, 2.0, 0.0]}
    )
    outside = np.array([0.01, 0.0, 0.0])
    np.testing.assert_array_equal(evaluate(src, 0.0, outside, -5.0 * n), 0.0)  # approaching fast, not touching
    depth = 0.002
    p_in = np.array([0.0, 0.0, 0.5]) - depth * n
    v = np.array([-0.01, 0.0, 0.3])
    expected = (1e4 * depth - 50.0 * (v @ n)) * n
    np.testing.assert_allclose(evaluate(src, 0.0, p_in, v), expected, atol=1e-12)
    # leaving fast: K d - D v.n < 0 would pull; clipped to zero
    np.testing.assert_array_equal(evaluate(src, 0.0, p_in, 1.0 * n), 0.0)
    src0 = DisturbanceSource({"wall_damping": 50.0, "wall_point": [0.0, 0.0, 0.5]})  # zero stiffness: off
    assert src0.enabled_terms == []


# --- 6. CSV force table -------------------------------------------------------------------------


def test_force_table_interpolates_and_holds(tmp_path):
    path = tmp_path / "f.csv"
    path.write_text("t,Fx,Fy,Fz\n0.0,0,0,0\n1.0,10,-2,4\n\n# comment\n3.0,0,2,4\n")
    t, F = load_force_table(path)
    np.testing.assert_array_equal(t, [0.0, 1.0, 3.0])
    src = DisturbanceSource({"table_file": str(path)})
    np.testing.assert_allclose(evaluate(src, 0.25), [2.5, -0.5, 1.0])
    np.testing.assert_allclose(evaluate(src, 2.5), [2.5, 1.0, 4.0])
    np.testing.assert_allclose(evaluate(src, 0.5), [5.0, -1.0, 2.0])  # backwards: the search hint is reset
    np.testing.assert_allclose(evaluate(src, -1.0), [0.0, 0.0, 0.0])  # held before
    np.testing.assert_allclose(evaluate(src, 9.0), [0.0, 2.0, 4.0])  # held after
    np.testing.assert_allclose(evaluate(src, 1.0), [10.0, -2.0, 4.0])
    ts = np.linspace(-1.0, 4.0, 101)
    got = np.array([evaluate(src, x) for x in ts])
    want = np.column_stack([np.interp(ts, t, F[:, j]) for j in range(3)])
    np.testing.assert_allclose(got, want, atol=1e-12)


def test_force_table_without_header_and_single_row(tmp_path):
    path = tmp_path / "one.csv"
    path.write_text("2.0,1,2,3\n")
    table = ForceTable.from_csv(path)
    f = [0.0, 0.0, 0.0]
    table.add(0.0, [], f)
    assert f == [1.0, 2.0, 3.0]


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ("t,Fx,Fy,Fz\n0,0,0\n", r"line 2: expected 4 columns t,Fx,Fy,Fz, got 3"),
        ("0,0,0,0\n1,0,0,0,5\n", r"line 2: expected 4 columns t,Fx,Fy,Fz, got 5"),
        ("t,Fx,Fy,Fz\n0,0,0,0\n1,nan,0,0\n", r"line 3: non-finite value"),
        ("t,Fx,Fy,Fz\n0,0,0,0\n1,0,0,0\n1,0,0,0\n", r"line 4: time 1.0 is not greater than the previous time 1.0"),
        ("0,0,0,0\n2,0,0,0\n1,0,0,0\n", r"line 3: time 1.0 is not greater"),
        ("0,0,0,0\n1,x,0,0\n", r"line 2: not a number"),
        ("t,Fx,Fy,Fz\n", r"no data rows"),
    ],
)
def test_force_table_malformed(tmp_path, text, problem):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ValueError, match=r"table_file '.*bad\.csv'(, |: )" + problem):
        DisturbanceSource({"table_file": str(path)})


def test_force_table_missing_file(tmp_path):
    with pytest.raises(ValueError, match=r"table_file '.*nope\.csv': file does not exist"):
        DisturbanceSource({"table_file": str(tmp_path / "nope.csv")})


# --- 7. constant moment switched on and off -------------------------------------------------------


def evaluate_both(src: DisturbanceSource, t: float, p=P, v=V) -> np.ndarray:
    y = np.full(6, np.nan)
    src.outputs(t, np.concatenate([p, v]), y)
    return y


def test_moment_on_in_its_window_only_and_force_unchanged():
    M0 = [0.0, 0.0, 1.5]
    src = DisturbanceSource({"moment_M0": M0, "moment_on": 2.0, "moment_off": 3.0, "sine_F0": [1.0, 2.0, 3.0]})
    assert src.enabled_terms == ["sinusoid", "moment"]
    for t in (0.0, 1.999, 3.0, 3.5):
        np.testing.assert_array_equal(evaluate_both(src, t), [1.0, 2.0, 3.0, 0.0, 0.0, 0.0])
    for t in (2.0, 2.5, 2.999):
        np.testing.assert_array_equal(evaluate_both(src, t), [1.0, 2.0, 3.0, *M0])
        np.testing.assert_array_equal(src.moment_at(t), M0)
    np.testing.assert_array_equal(evaluate(src, 2.5), [1.0, 2.0, 3.0])  # y of 3 entries: F alone
    # defaults: on from t = 0, never off; zero moment: off
    src = DisturbanceSource({"moment_M0": [0.1, -0.2, 0.3]})
    np.testing.assert_array_equal(evaluate_both(src, 1e6)[3:], [0.1, -0.2, 0.3])
    assert DisturbanceSource().enabled_terms == []
    np.testing.assert_array_equal(evaluate_both(DisturbanceSource(), 1.0), 0.0)


def test_moment_bad_parameters():
    with pytest.raises(ValueError, match=r"moment_off must be > moment_on = 4.0, got 4.0"):
        DisturbanceSource({"moment_M0": [0.0, 0.0, 1.0], "moment_on": 4.0, "moment_off": 4.0})
    with pytest.raises(ValueError, match=r"M0\[3\] must be a finite number, got nan"):
        DisturbanceSource({"moment_M0": [0.0, 0.0, math.nan]})
    with pytest.raises(ValueError, match=r"moment_on must be a finite number, got inf"):
        DisturbanceSource({"moment_on": math.inf})


# --- the sum, and bad parameters ----------------------------------------------------------------


def test_terms_add_up():
    params = {"sine_F0": [1.0, 0.0, 0.0], "weight_mass": 2.0, "weight_on": 0.0, **HAND, "hand_on": 0.0}
    src = DisturbanceSource(params)
    evaluate(src, 0.0, np.zeros(3), np.zeros(3))  # grab at the origin
    want = np.array([1.0, 0.0, -2.0 * 9.81]) - 5000.0 * P - 200.0 * V
    np.testing.assert_allclose(evaluate(src, 1.0), want)
    np.testing.assert_allclose(src.force(1.0, P, V), want)


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"pulse_duration": 0.0}, r"pulse_duration must be a finite number > 0, got 0.0"),
        ({"pulse_duration": -1.0}, r"pulse_duration must be a finite number > 0, got -1.0"),
        ({"hand_on": 8.0, "hand_off": 3.5}, r"hand_off must be > hand_on = 8.0, got 3.5"),
        ({"hand_stiffness": -1.0}, r"hand_stiffness must be a finite number >= 0, got -1.0"),
        ({"hand_damping": math.nan}, r"hand_damping must be a finite number >= 0, got nan"),
        ({"wall_stiffness": -5.0}, r"wall_stiffness must be a finite number >= 0, got -5.0"),
        ({"wall_damping": -5.0}, r"wall_damping must be a finite number >= 0, got -5.0"),
        ({"weight_mass": -0.5}, r"weight_mass must be a finite number >= 0, got -0.5"),
        ({"weight_on": math.inf}, r"weight_on must be a finite number, got inf"),
        ({"sine_omega": math.inf}, r"sine_omega must be a finite number >= 0, got inf"),
        ({"sine_F0": [1.0, 2.0]}, r"sine_F0 must be 3 finite numbers .*, got \[1.0, 2.0\]"),
        ({"sine_A": [0.0, math.nan, 0.0]}, r"sine_A\[2\] must be a finite number, got nan"),
        ({"wall_stiffness": 10.0, "wall_normal": [0, 0, 0]}, r"wall_normal must be a non-zero vector"),
        ({"table_file": 3}, r"table_file must be a string, got 3"),
        ({"F_0": [1.0, 0.0, 0.0]}, r"unknown parameter 'F_0'"),
    ],
)
def test_bad_parameters(params, message):
    with pytest.raises(ValueError, match=message):
        DisturbanceSource(params)
