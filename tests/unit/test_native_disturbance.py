"""The C disturbance source and goal step (fmu_sources/native/disturbance.c, goal_step.c) against numpy.

References: ``ReadableDisturbanceSource(params)`` (fmu_sources/cores/disturbance/source.py, the
terms' own ``add`` of fmu_sources/cores/disturbance/terms.py), ``load_force_table`` / ``ForceTable`` for
the CSV file, and ``GoalStep`` (fmu_sources/cores/goal_step.py). The C gets the parameters as the FMU
glue will: checked against their declarations first (``checks.checked_parameters``). Outputs agree to
1e-12 relative to max(1, |reference|) over seeded random parameters, times and inputs; the table's
samples, the hand's latch, the states and every refusal's message are equal.
"""

from __future__ import annotations

import csv
import ctypes
import math
import os
from pathlib import Path

import numpy as np
import pytest

from fmu_sources.cores.disturbance import DisturbanceSource, ForceTable, ReadableDisturbanceSource, load_force_table
from fmu_sources.cores.goal_step import TIME_TOLERANCE, GoalStep
from fmu_sources.interface import checks
from tests.native_lib import NATIVE, compile_library

RTOL = 1e-12
SOURCES = [NATIVE / name for name in ("disturbance.c", "goal_step.c", "rotation.c", "kernels.c")]
MAX_ROWS = 10000  # DISTURBANCE_TABLE_MAX_ROWS
SMALL = {"DISTURBANCE_TABLE_MAX_ROWS": "8", "DISTURBANCE_TABLE_MAX_BYTES": "4096"}  # the limits, testable

D3, D4, D7 = ctypes.c_double * 3, ctypes.c_double * 4, ctypes.c_double * 7
DOUBLE = ctypes.c_double


class Params(ctypes.Structure):
    """DisturbanceParams."""

    _fields_ = [
        ("sine_F0", D3),
        ("sine_A", D3),
        ("sine_omega", DOUBLE),
        ("sine_phi", DOUBLE),
        ("pulse_F", D3),
        ("pulse_on", DOUBLE),
        ("pulse_duration", DOUBLE),
        ("weight_mass", DOUBLE),
        ("weight_on", DOUBLE),
        ("weight_g", DOUBLE),
        ("hand_stiffness", DOUBLE),
        ("hand_damping", DOUBLE),
        ("hand_on", DOUBLE),
        ("hand_off", DOUBLE),
        ("wall_stiffness", DOUBLE),
        ("wall_damping", DOUBLE),
        ("wall_point", D3),
        ("wall_normal", D3),
        ("table_file", ctypes.c_char_p),
        ("moment_M0", D3),
        ("moment_on", DOUBLE),
        ("moment_off", DOUBLE),
    ]


class State(ctypes.Structure):
    """DisturbanceState."""

    _fields_ = [("latched", ctypes.c_int), ("grab", D3), ("segment", ctypes.c_int)]


def table_struct(rows: int) -> type[ctypes.Structure]:
    """DisturbanceTable for DISTURBANCE_TABLE_MAX_ROWS = rows."""
    column = DOUBLE * rows
    fields = [("rows", ctypes.c_int), ("t", column), ("fx", column), ("fy", column), ("fz", column)]
    return type("Table", (ctypes.Structure,), {"_fields_": [*fields, ("inv_dt", column)]})


class GoalParams(ctypes.Structure):
    """GoalStepParams."""

    _fields_ = [("g_start", D3), ("g_end", D3), ("g_o_start", D4), ("g_o_end", D4), ("t_switch", DOUBLE)]


class Goal(ctypes.Structure):
    """GoalStep."""

    _fields_ = [("before", D7), ("after", D7), ("threshold", DOUBLE)]


def layout_source(structs: dict[str, type[ctypes.Structure]]) -> str:
    """C of a function layout(i) giving sizeof and every offsetof of the mirrored structs, in order."""
    lines = ['#include <stddef.h>\n#include "disturbance.h"\n#include "goal_step.h"', "long layout(int i) {"]
    entries = []
    for name, struct in structs.items():
        entries.append(f"sizeof({name})")
        entries += [f"offsetof({name}, {field})" for field, _ in struct._fields_]
    entries += ["sizeof(Disturbance)", "offsetof(Disturbance, table)"]
    lines.append("    const long values[] = {" + ", ".join(f"(long){e}" for e in entries) + "};")
    lines += ["    return values[i];", "}"]
    return "\n".join(lines) + "\n"


class Library:
    """The C cores in one ctypes library, with a layout check of the mirrored structs."""

    def __init__(self, folder: Path, defines: dict[str, str] | None = None) -> None:
        rows = int((defines or {}).get("DISTURBANCE_TABLE_MAX_ROWS", MAX_ROWS))
        self.Table = table_struct(rows)
        self.structs = {
            "DisturbanceParams": Params,
            "DisturbanceState": State,
            "DisturbanceTable": self.Table,
            "GoalStepParams": GoalParams,
            "GoalStep": Goal,
        }
        shim = folder / f"layout_{rows}.c"
        shim.write_text(layout_source(self.structs))
        self.lib = lib = compile_library([*SOURCES, shim], defines=defines)
        lib.layout.restype = ctypes.c_long
        lib.layout.argtypes = [ctypes.c_int]
        vp, sz, cp = ctypes.c_void_p, ctypes.c_size_t, ctypes.c_char_p
        pd = ctypes.POINTER(DOUBLE)
        for name, args in {
            "disturbance_default_params": [vp],
            "disturbance_init": [vp, vp, cp, sz],
            "disturbance_load_force_table": [vp, cp, cp, sz],
            "disturbance_reset": [vp],
            "disturbance_outputs": [vp, vp, DOUBLE, pd, pd],
            "disturbance_step": [vp, vp, DOUBLE, DOUBLE, pd],
            "disturbance_get_state": [vp, pd],
            "disturbance_set_state": [vp, pd, sz, cp, sz],
            "goal_step_default_params": [vp],
            "goal_step_init": [vp, vp, cp, sz],
            "goal_step_outputs": [vp, DOUBLE, pd],
            "goal_step_step": [vp, DOUBLE, DOUBLE],
            "goal_step_set_state": [pd, sz, cp, sz],
        }.items():
            getattr(lib, name).argtypes = args
        self.disturbance_size = lib.layout(self._count())
        self.table_offset = lib.layout(self._count() + 1)

    def _count(self) -> int:
        return sum(1 + len(s._fields_) for s in self.structs.values())

    def layout(self) -> list[tuple[str, int, int]]:
        """(what, C value, ctypes value) of every size and offset of the mirrored structs."""
        out, i = [], 0
        for name, struct in self.structs.items():
            out.append((f"sizeof({name})", self.lib.layout(i), ctypes.sizeof(struct)))
            i += 1
            for field, _ in struct._fields_:
                out.append((f"offsetof({name}, {field})", self.lib.layout(i), getattr(struct, field).offset))
                i += 1
        return out


@pytest.fixture(scope="module")
def native(tmp_path_factory) -> Library:
    return Library(tmp_path_factory.mktemp("native_disturbance"))


@pytest.fixture(scope="module")
def small(tmp_path_factory) -> Library:
    """Built with DISTURBANCE_TABLE_MAX_ROWS = 8 and DISTURBANCE_TABLE_MAX_BYTES = 4096."""
    return Library(tmp_path_factory.mktemp("native_disturbance_small"), SMALL)


def doubles(values) -> ctypes.Array:
    values = [float(v) for v in values]
    return (DOUBLE * max(len(values), 1))(*values)


def c_params(p: dict) -> Params:
    """DisturbanceParams of checked parameters (the table_file's bytes kept alive by the struct's owner)."""
    c = Params()
    for name, _ in Params._fields_:
        if name == "table_file":
            c.table_file = p[name].encode()
        elif isinstance(p[name], np.ndarray):
            getattr(c, name)[:] = p[name].tolist()
        else:
            setattr(c, name, p[name])
    return c


class NativeSource:
    """The C disturbance source with DisturbanceSource's protocol (outputs, step, get/set_state, reset)."""

    def __init__(self, native: Library, params: dict) -> None:
        p = checks.checked_parameters(DisturbanceSource.declarations(), params)  # the generic check, as the glue's
        c = c_params(p)
        self.native = native
        self.lib = native.lib
        self.d = ctypes.create_string_buffer(native.disturbance_size)
        self.state = State()
        self.lib.disturbance_reset(ctypes.byref(self.state))
        why = ctypes.create_string_buffer(8192)
        self.status = self.lib.disturbance_init(self.d, ctypes.byref(c), why, len(why))
        self.why = why.value.decode()

    def outputs(self, t: float, u) -> np.ndarray:
        y = (DOUBLE * 6)(*[math.nan] * 6)
        self.lib.disturbance_outputs(self.d, ctypes.byref(self.state), t, doubles(u), y)
        return np.array(y[:])

    def step(self, t: float, h: float, u) -> None:
        self.lib.disturbance_step(self.d, ctypes.byref(self.state), t, h, doubles(u))

    def get_state(self) -> list[float]:
        out = (DOUBLE * 4)()
        self.lib.disturbance_get_state(ctypes.byref(self.state), out)
        return out[:]

    def set_state(self, values) -> tuple[int, str]:
        why = ctypes.create_string_buffer(1024)
        status = self.lib.disturbance_set_state(ctypes.byref(self.state), doubles(values), len(values), why, len(why))
        return status, why.value.decode()

    def reset(self) -> None:
        self.lib.disturbance_reset(ctypes.byref(self.state))


def numpy_refusal(build) -> str:
    """The ValueError's message of build(), which must refuse."""
    with pytest.raises(ValueError) as err:
        build()
    return str(err.value)


def assert_close(got, want, what="") -> float:
    """|got - want| <= RTOL max(1, |want|) elementwise; returns the worst scaled error."""
    got, want = np.asarray(got, float), np.asarray(want, float)
    error = np.abs(got - want) / np.maximum(1.0, np.abs(want))
    assert np.all(error <= RTOL), f"{what}: C {got.tolist()} numpy {want.tolist()}"
    return float(error.max(initial=0.0))


def write_table(path: Path, rows: np.ndarray, header: bool = True) -> str:
    path.write_text(("t,Fx,Fy,Fz\n" if header else "") + "".join(",".join(map(repr, r)) + "\n" for r in rows.tolist()))
    return str(path)


def random_params(rng: np.random.Generator, folder: Path, case: int) -> dict:
    """Each term on with probability 1/2 (else its zero or start); every fifth case all off, every
    seventh all on; zero amplitudes, a zero wall normal with the wall off, a table with or without header."""
    on = rng.random(7) < 0.5
    on[:] = False if case % 5 == 0 else True if case % 7 == 0 else on
    params: dict = {}
    if on[0]:
        params |= {"sine_F0": rng.normal(0, 5, 3) * (case % 4 != 1), "sine_A": rng.normal(0, 5, 3) * (case % 3 != 0)}
        params |= {"sine_omega": rng.uniform(0, 10), "sine_phi": rng.uniform(-3, 3)}
    if on[1]:
        params |= {"pulse_F": rng.normal(0, 30, 3), "pulse_on": rng.uniform(-1, 2)}
        params["pulse_duration"] = rng.uniform(0.1, 1)
    if on[2]:
        params |= {"weight_mass": rng.uniform(0, 2), "weight_on": rng.uniform(0, 2), "weight_g": rng.uniform(9, 10)}
    if on[3]:
        hand_on = rng.uniform(0, 2)
        gains = rng.uniform(0, 1e3), rng.uniform(0, 50) * (case % 3 != 2)
        params |= {"hand_stiffness": gains[0] * (case % 4 != 3), "hand_damping": gains[1], "hand_on": hand_on}
        params["hand_off"] = hand_on + rng.uniform(0.1, 2)
    if on[4]:
        params |= {"wall_stiffness": rng.uniform(1, 1e4), "wall_damping": rng.uniform(0, 100)}
        params |= {"wall_point": rng.normal(0, 0.2, 3), "wall_normal": rng.normal(0, 1, 3)}
    elif case % 2:
        params |= {"wall_normal": [0.0, 0.0, 0.0], "wall_point": rng.normal(0, 0.2, 3)}  # off: no normal needed
    if on[5]:
        rows = int(rng.integers(1, 12))
        times = np.cumsum(rng.uniform(0.05, 0.5, rows)) - 0.3
        table = np.column_stack([times, rng.normal(0, 10, (rows, 3))])
        params["table_file"] = write_table(folder / f"table{case}.csv", table, header=case % 2 == 0)
    if on[6]:
        m_on = rng.uniform(0, 2)
        params |= {"moment_M0": rng.normal(0, 2, 3), "moment_on": m_on, "moment_off": m_on + rng.uniform(0.1, 2)}
    return params


def switching_times(params: dict) -> list[float]:
    """Every instant where a term switches (hit exactly), and the table's rows."""
    times = [params.get(k, 0.0) for k in ("pulse_on", "weight_on", "hand_on", "hand_off", "moment_on", "moment_off")]
    if "pulse_on" in params:
        times.append(params["pulse_on"] + params["pulse_duration"])
    if "table_file" in params:
        times += load_force_table(params["table_file"])[0].tolist()
    return times


# ---- the mirrors and the defaults ---------------------------------------------------------------


def test_the_ctypes_mirrors_match_the_c_structs(native, small):
    for library in (native, small):
        for what, c_value, mirror in library.layout():
            assert c_value == mirror, what


def test_default_params_are_the_declared_starts(native):
    """disturbance_default_params and goal_step_default_params: DisturbanceSource's and GoalStep's starts."""
    p = Params()
    native.lib.disturbance_default_params(ctypes.byref(p))
    for name, start in DisturbanceSource.default_params().items():
        value = p.table_file.decode() if name == "table_file" else getattr(p, name)
        assert (list(value) if isinstance(start, np.ndarray) else value) == (
            start.tolist() if isinstance(start, np.ndarray) else start
        ), name
    g = GoalParams()
    native.lib.goal_step_default_params(ctypes.byref(g))
    for var in GoalStep.declarations():
        if var.causality == "parameter":
            assert (list(getattr(g, var.name)) if var.size else getattr(g, var.name)) == (
                list(var.element_starts()) if var.size else var.start
            ), var.name


# ---- the sum of the terms -------------------------------------------------------------------------

WORST: dict[str, float] = {}


@pytest.mark.parametrize("case", range(40))
def test_outputs_equal_the_reference(native, tmp_path, case):
    """F = F0 + A sin(omega t + phi) + F_p sin(pi (t - t0) / T) - m g e_z - K_h (p - p_grab) - D_h v
    + max(K_w d - D_w v.n, 0) n + table(t) and M = M0 (Figs. 2, 6, 11-15), at random times that hit
    every switching instant and table row exactly, go backwards (a rollback before the hand grabs) and
    run past the table's ends, with steps, set_state and reset in between; the state after each step
    equal."""
    rng = np.random.default_rng(2000 + case)
    params = random_params(rng, tmp_path, case)
    c, reference = NativeSource(native, params), ReadableDisturbanceSource(params)
    assert c.status == 0, c.why
    times = np.concatenate([np.sort(rng.uniform(-0.5, 4.5, 40)), switching_times(params), rng.uniform(-0.5, 4.5, 10)])
    saved = None
    for i, t in enumerate(times.tolist()):
        u = np.concatenate([rng.normal(0, 0.3, 3), rng.normal(0, 0.5, 3)])
        want = np.full(6, np.nan)
        reference.outputs(t, u, want)
        worst = assert_close(c.outputs(t, u), want, f"t = {t}, {params}")
        WORST["disturbance"] = max(WORST.get("disturbance", 0.0), worst)
        assert c.get_state() == reference.get_state()
        t_step = t + rng.uniform(-0.01, 0.01) * (i % 3 == 0)  # a step need not follow outputs at the same t
        c.step(t_step, 1e-3, u)
        reference.step(t_step, 1e-3, u)
        assert c.get_state() == reference.get_state()
        if i == 20:
            saved = reference.get_state()
        elif i == 45:
            assert c.set_state(saved) == (0, "")
            reference.set_state(saved)
        elif i == 55:
            c.reset()
            reference.reset()


TERMS = {
    "sinusoid": {"sine_F0": [1.0, -2.0, 0.5], "sine_A": [0.3, 0.0, -4.0], "sine_omega": 3.0, "sine_phi": 0.4},
    "constant": {"sine_F0": [1.0, -2.0, 0.5]},
    "pulse": {"pulse_F": [0.0, 20.0, -5.0], "pulse_on": 0.5, "pulse_duration": 0.7},
    "weight": {"weight_mass": 1.5, "weight_on": 0.8, "weight_g": 9.7},
    "hand": {"hand_stiffness": 500.0, "hand_damping": 20.0, "hand_on": 0.5, "hand_off": 1.5},
    "hand_damping_only": {"hand_damping": 20.0, "hand_on": 0.5},
    "wall": {"wall_stiffness": 2e3, "wall_damping": 50.0, "wall_point": [0.0, 0.0, 0.1], "wall_normal": [0, 1, 2]},
    "table": {"table_file": "TABLE"},
    "moment": {"moment_M0": [0.0, 0.0, 1.5], "moment_on": 0.3, "moment_off": 1.2},
}
OFF = {  # each term's parameters given, its strength zero: off
    "sinusoid": {"sine_F0": [0.0, -0.0, 0.0], "sine_A": [0.0, 0.0, 0.0], "sine_omega": 3.0, "sine_phi": 0.4},
    "pulse": {"pulse_F": [0.0, 0.0, 0.0], "pulse_on": 0.5, "pulse_duration": 0.7},
    "weight": {"weight_mass": 0.0, "weight_on": 0.8},
    "weight_no_gravity": {"weight_mass": 2.0, "weight_g": 0.0},
    "hand": {"hand_stiffness": 0.0, "hand_damping": 0.0, "hand_on": 0.5, "hand_off": 1.5},
    "wall": {"wall_stiffness": 0.0, "wall_damping": 50.0, "wall_normal": [0.0, 0.0, 0.0]},
    "table": {"table_file": " \t "},
    "moment": {"moment_M0": [0.0, -0.0, 0.0], "moment_on": 0.3, "moment_off": 1.2},
}


def term_params(params: dict, folder: Path) -> dict:
    if params.get("table_file") == "TABLE":
        table = np.array([[0.2, 1.0, -2.0, 3.0], [0.9, -4.0, 0.5, 0.0], [1.1, 2.0, 2.0, -1.0]])
        params = params | {"table_file": write_table(folder / "term.csv", table)}
    return params


def trajectory(rng: np.random.Generator, n: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """Times over [-0.2, 2] and inputs p, v that cross the wall z = 0.1 - y / 2."""
    times = np.linspace(-0.2, 2.0, n)
    p = np.column_stack([0.1 * np.sin(times), 0.2 * np.cos(3 * times), 0.05 + 0.1 * np.sin(5 * times)])
    v = np.gradient(p, times, axis=0) + rng.normal(0, 0.01, p.shape)
    return times, np.column_stack([p, v])


@pytest.mark.parametrize("term", sorted(TERMS))
def test_each_term_alone_is_its_equation(native, tmp_path, term):
    """Each term on its own (the others at their starts) over a trajectory: equal to the reference and
    not zero (so the test sees the term)."""
    params = term_params(TERMS[term], tmp_path)
    c, reference = NativeSource(native, params), ReadableDisturbanceSource(params)
    assert c.status == 0, c.why
    times, inputs = trajectory(np.random.default_rng(7))
    seen = 0.0
    for t, u in zip(times.tolist(), inputs):
        want = np.zeros(6)
        reference.outputs(t, u, want)
        assert_close(c.outputs(t, u), want, f"{term} t = {t}")
        c.step(t, 1e-3, u)
        reference.step(t, 1e-3, u)
        seen = max(seen, float(np.abs(want).max()))
    assert seen > 0.1


@pytest.mark.parametrize("term", sorted(OFF))
def test_each_term_off_adds_nothing(native, term):
    """A term with zero amplitude, mass, gravity, gains, moment or a blank file name adds exactly 0."""
    c = NativeSource(native, OFF[term])
    assert c.status == 0, c.why
    times, inputs = trajectory(np.random.default_rng(8), 50)
    for t, u in zip(times.tolist(), inputs):
        assert c.outputs(t, u).tolist() == [0.0] * 6
        c.step(t, 1e-3, u)
    assert c.get_state() == [0.0, 0.0, 0.0, 0.0]


def test_the_wall_never_pulls(native):
    """Barely in the wall, moving out or in: K d - D v.n of either sign; the wall adds only a push."""
    params = {"wall_stiffness": 1e3, "wall_damping": 100.0, "wall_normal": [0.0, 0.0, 1.0]}
    c, reference = NativeSource(native, params), ReadableDisturbanceSource(params)
    pulled = pushed = 0
    for vz in np.linspace(-0.05, 0.05, 41).tolist():
        u = np.array([0.0, 0.0, -0.001, 0.0, 0.0, vz])
        want = np.zeros(6)
        reference.outputs(0.0, u, want)
        assert_close(c.outputs(0.0, u), want)
        pulled += want[2] == 0.0
        pushed += want[2] > 0.0
    assert pulled > 5 and pushed > 5


# ---- the hand's latch -----------------------------------------------------------------------------


def test_the_hand_latches_at_its_first_evaluation_from_hand_on(native):
    """HoldingHand: p_grab = p at the first t >= hand_on, by outputs or by step alike; released by an
    evaluation at t < hand_on (a rollback), grabbed again after; F = -K (p - p_grab) - D v in the window."""
    params = {"hand_stiffness": 100.0, "hand_damping": 2.0, "hand_on": 1.0, "hand_off": 3.0}
    c, reference = NativeSource(native, params), ReadableDisturbanceSource(params)
    sequence = [("step", 0.5, 0.1), ("step", 1.0, 0.2), ("out", 1.5, 0.3), ("out", 0.9, 0.4), ("out", 1.2, 0.5)]
    sequence += [("step", 1.3, 0.6), ("out", 3.0, 0.7), ("step", 0.2, 0.8), ("step", 2.0, 0.9), ("out", 2.5, 1.0)]
    for kind, t, x in sequence:
        u = np.array([x, -x, 2 * x, 0.1, 0.2, -0.3])
        if kind == "step":
            c.step(t, 1e-3, u)
            reference.step(t, 1e-3, u)
        else:
            want = np.zeros(6)
            reference.outputs(t, u, want)
            assert_close(c.outputs(t, u), want, f"t = {t}")
        assert c.get_state() == reference.get_state(), (kind, t)
    assert c.get_state() == [1.0, 0.9, -0.9, 1.8]
    np.testing.assert_array_equal(c.outputs(2.5, [0.9, -0.9, 1.8, 0, 0, 0]), 0.0)  # at the grab point, at rest


@pytest.mark.parametrize(
    "state", [[1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0, 5.0], [], [1.0, math.nan, 0.0, 0.0], [0.5, 0, 0, 0], [2.0, 0, 0, 0]]
)
def test_bad_states_are_refused_alike(native, state):
    """HoldingHand.set_state: 4 finite values, the flag 0 or 1; the state kept on refusal."""
    c, reference = NativeSource(native, TERMS["hand"]), ReadableDisturbanceSource(TERMS["hand"])
    assert c.set_state([1.0, 0.1, 0.2, 0.3]) == (0, "")
    assert c.set_state(state) == (1, numpy_refusal(lambda: reference.set_state(state)))
    assert c.get_state() == [1.0, 0.1, 0.2, 0.3]


# ---- the parameters the constructor checks ------------------------------------------------------------


@pytest.mark.parametrize(
    "params",
    [
        {"hand_on": 8.0, "hand_off": 3.5},
        {"hand_on": 2.0, "hand_off": 2.0},
        {"hand_on": 1e-05, "hand_off": -1.5e16, "hand_stiffness": 3.0},
        {"hand_on": 1e9},  # the default hand_off is NEVER = 1e9: refused even with the hand off
        {"wall_stiffness": 10.0, "wall_normal": [0.0, -0.0, 0.0]},
        {"wall_stiffness": 10.0, "wall_normal": [1e-200, 0.0, 0.0]},  # |n|^2 underflows: zero too
        {"moment_M0": [0.0, 0.0, 1.0], "moment_on": 4.0, "moment_off": 4.0},
        {"moment_on": 0.1, "moment_off": 0.015},
        {
            "hand_on": 3.0,
            "hand_off": 1.0,
            "wall_stiffness": 1.0,
            "wall_normal": [0, 0, 0],
            "moment_off": -1.0,
        },  # hand first
        {"wall_stiffness": 1.0, "wall_normal": [0, 0, 0], "moment_off": -1.0},  # then the wall
        {"table_file": "/nonexistent/table.csv", "moment_off": -1.0},  # then the table, then the moment
    ],
)
def test_bad_parameters_are_refused_alike(native, params):
    """The constructor's own checks, in its order: hand_off > hand_on, a non-zero wall_normal when the wall
    is on, the table file, moment_off > moment_on; the same message, and the Disturbance left as it was."""
    c = NativeSource(native, TERMS["sinusoid"])
    before = c.d.raw
    p = checks.checked_parameters(DisturbanceSource.declarations(), params)
    bad = NativeSource(native, params)
    assert (bad.status, bad.why) == (1, numpy_refusal(lambda: ReadableDisturbanceSource(params)))
    # refused into an existing Disturbance: unchanged
    why = ctypes.create_string_buffer(1024)
    assert native.lib.disturbance_init(c.d, ctypes.byref(c_params(p)), why, len(why)) == 1
    assert c.d.raw == before


def test_the_wall_normal_may_be_zero_with_the_wall_off(native):
    c = NativeSource(native, {"wall_damping": 3.0, "wall_normal": [0.0, 0.0, 0.0]})
    assert (c.status, c.why) == (0, "")
    ReadableDisturbanceSource({"wall_damping": 3.0, "wall_normal": [0.0, 0.0, 0.0]})


# ---- the force table -------------------------------------------------------------------------------------


def load(native: Library, path) -> tuple[int, str, ctypes.Structure]:
    table = native.Table()
    table.rows = -1
    why = ctypes.create_string_buffer(1 << 20)  # room for a row of csv's longest field
    status = native.lib.disturbance_load_force_table(ctypes.byref(table), str(path).encode(), why, len(why))
    return status, why.value.decode(), table


def assert_same_table(native: Library, path) -> tuple[int, str]:
    """The C reads the file at path as load_force_table + ForceTable: the same samples (bit for bit) and
    1 / diff(t), or the same refusal; returns (status, message)."""
    status, why, table = load(native, path)
    try:
        t, F = load_force_table(path)
    except ValueError as err:
        assert (status, why) == (1, str(err))
        assert table.rows == -1  # unchanged
        return status, why
    except csv.Error as err:  # a field beyond csv's size limit: not a ValueError in numpy, refused in C
        assert status == 1 and why.endswith(f": {err}"), why
        return status, why
    assert (status, why) == (0, ""), why
    m = table.rows
    assert m == t.size
    assert table.t[:m] == t.tolist()
    assert [table.fx[:m], table.fy[:m], table.fz[:m]] == F.T.tolist()
    assert table.inv_dt[: m - 1] == ForceTable(t, F)._inv_dt
    return status, why


def test_table_interpolates_and_holds(native, tmp_path):
    """ForceTable: F(t) linear between rows, held before the first and after the last (CombiTimeTable's
    LinearSegments, HoldLastPoint); the search hint reset by a step backwards."""
    path = tmp_path / "f.csv"
    path.write_text("t,Fx,Fy,Fz\n0.0,0,0,0\n1.0,10,-2,4\n\n# comment\n3.0,0,2,4\n")
    c, reference = NativeSource(native, {"table_file": str(path)}), DisturbanceSource({"table_file": str(path)})
    assert c.status == 0, c.why
    u = np.zeros(6)
    for t in [0.25, 2.5, 0.5, -1.0, 9.0, 1.0, 0.0, 3.0, 2.999, 1e-300, -0.0, *np.linspace(-1, 4, 101).tolist()]:
        want = np.zeros(6)
        reference.outputs(t, u, want)
        assert_close(c.outputs(t, u), want, f"t = {t}")
    np.testing.assert_array_equal(c.outputs(0.5, u), [5.0, -1.0, 2.0, 0.0, 0.0, 0.0])
    c.state.segment = 12345  # a hint from another table (a state restored after the table changed): ignored
    np.testing.assert_array_equal(c.outputs(2.0, u), [5.0, 0.0, 4.0, 0.0, 0.0, 0.0])


GOOD_FILES = {
    "header": "t,Fx,Fy,Fz\n0,1,2,3\n1,4,5,6\n",
    "no header": "0,1,2,3\n1,4,5,6\n",
    "single row": "2.0,1,2,3\n",
    "single row, header": "time,a,b,c\n2.0,1,2,3",
    "comments and blanks": "# a table\n\n  \t\nt,Fx,Fy,Fz\n  # indented\n0,1,2,3\n,,,\n , , , \n1,4,5,6\n",
    "crlf": "t,Fx,Fy,Fz\r\n0,1,2,3\r\n1,4,5,6\r\n",
    "cr": "t,Fx,Fy,Fz\r0,1,2,3\r1,4,5,6",
    "other breaks": "0,1,2,3\x0b1,4,5,6\x0c2,0,0,0\x1c3,1,1,1\x1d4,0,0,0\x1e5,1,1,1"
    "\u20286,0,0,0\u20297,1,1,1\x858,0,0,0",
    "no final newline": "0,1,2,3\n1,4,5,6",
    "python floats": "-1e-3,1_000.5,+.5,5.\n0.1, 2 ,\t3\t,4 \n0.2,1E+2,-0.0,1e-320\n"
    "0.3,1e308,2.2250738585072014e-308,0_0\n",
    "unicode spaces": "0,\xa01\u2000,\u30002,3\u205f\n",
    "long digits": "0,0.1000000000000000055511151231257827021181583404541015625,2,3\n1,1" + "0" * 300 + ",0,0\n",
    "quoted": 't,Fx,Fy,Fz\n"0","1",2,"3"\n1,"4"5,6,7\n2,"1e1",0,0\n',
    "unterminated quote at the end": '0,0,0,0\n1,2,3,"4\n\n',  # the last field runs to the end of the file
    "header with a number": "0,Fx,Fy,Fz\n1,2,3,4\n",
    "header of quoted commas": '"a,b,c,d",x,y,z\n1,2,3,4\n',
    "bom, header": "\ufefft,Fx,Fy,Fz\n0,1,2,3\n",
    "bom, no header": "\ufeff0,1,2,3\n1,4,5,6\n",  # the first row is not a number: taken as the header
    "nul in header": "t\x00,a,b,c\n1,2,3,4\n",
    "comment with quotes": '#,"two\nlines",x\n0,1,2,3\n',  # the quoted field runs on: one record, a comment
    "x1f is not a float space": "\x1f0,1,2,3\n1,2,3,4\n",  # \x1f strips in str.strip only: a header
    "non-ascii header": "t [s],F\u2093 [N],F\u1d67,F_z \u00b5\n0,1,2,3\n",
}


@pytest.mark.parametrize("name", sorted(GOOD_FILES))
def test_table_files_read_alike(native, tmp_path, name):
    """load_force_table's reading: an optional header, comments, blank lines, every line break of
    str.splitlines, csv's quoting, Python's float syntax."""
    path = tmp_path / "table.csv"
    path.write_bytes(GOOD_FILES[name].encode())
    assert assert_same_table(native, path)[0] == 0


BAD_FILES = {
    "3 columns": "t,Fx,Fy,Fz\n0,0,0\n",
    "5 columns": "0,0,0,0\n1,0,0,0,5\n",
    "header of 3": "t,Fx,Fy\n0,0,0,0\n",
    "nan": "t,Fx,Fy,Fz\n0,0,0,0\n1,nan,0,0\n",
    "-inf": "0,-Infinity,0,0\n",
    "overflow": "0,1e999,0,0\n",
    "inf time": "inf,0,0,0\n",
    "equal times": "t,Fx,Fy,Fz\n0,0,0,0\n1,0,0,0\n1,0,0,0\n",
    "decreasing": "0,0,0,0\n2,0,0,0\n1,0,0,0\n",
    "decreasing reprs": "1e-05,0,0,0\n1e16,0,0,0\n-0.0,0,0,0\n",
    "not a number": "0,0,0,0\n1,x,0,0\n",
    "hex": "0,0,0,0\n1,0x10,0,0\n",
    "double underscore": "0,0,0,0\n1,1__0,0,0\n",
    "second header": "t,Fx,Fy,Fz\nt,Fx,Fy,Fz\n",
    "quotes in message": '0,0,0,0\n1,"it\'s",0,0\n',
    "both quotes": '0,0,0,0\n1,"a\'""b",0,0\n',
    "escapes in message": "0,0,0,0\n1,a\\b\tc\x01\x7f,0,0\n",
    "non-printables in message": "0,0,0,0\n1,\xa0x\u200b\ufeff\u00e9\u2603,0,0\n",
    "multi-line quoted field": '0,0,0,0\n1,"a\nb",0\n2,x,0,0\n',  # one record of two lines: numbers shift
    "quote inside a number": '0,0,0,0\n2,"1e""",0,0\n',
    "nul": "0,0,0,0\n1,\x00,0,0\n",
    "empty": "",
    "only a header": "t,Fx,Fy,Fz\n",
    "only comments": "# t,Fx,Fy,Fz\n\n",
}


@pytest.mark.parametrize("name", sorted(BAD_FILES))
def test_bad_table_files_are_refused_alike(native, tmp_path, name):
    """load_force_table's ValueErrors: the file, the line (csv's record number), the problem, the row."""
    path = tmp_path / "bad.csv"
    path.write_bytes(BAD_FILES[name].encode())
    assert assert_same_table(native, path)[0] == 1
    c = NativeSource(native, {"table_file": str(path)})
    assert (c.status, c.why) == (1, numpy_refusal(lambda: DisturbanceSource({"table_file": str(path)})))


@pytest.mark.parametrize(
    "data",
    [b"0,0,0,0\n\xff\n", b"\xe2\x82", b"0,1,2,3\r\n\xe0\x80\n", b"ab\xc3", b"\xed\xa0\x80", b"\xf4\x90\x80\x80"]
    + [b"t\r\n\xe2\x82A", b"\xf0\x90\x80", b"\xc0\x80", b"x,y\n0,0,0,0\n1,x,0,0\n\xf8"],  # decoding comes first
)
def test_files_that_are_not_utf8_are_refused_alike(native, tmp_path, data):
    """read_text's UnicodeDecodeError: the byte and its position in the file."""
    path = tmp_path / "bytes.csv"
    path.write_bytes(data)
    assert "codec can't decode" in assert_same_table(native, path)[1]


def test_a_field_beyond_the_csv_limit_is_refused(native, tmp_path):
    """csv's field_size_limit (131072 characters): numpy raises csv.Error, the C refuses with its words."""
    path = tmp_path / "long.csv"
    path.write_text("t,Fx,Fy,Fz\n0,1,2,3\n1," + "\u00e9" * 131072 + ",0,0\n")  # the limit counts characters
    assert assert_same_table(native, path)[0] == 1  # not a number
    path.write_text("t,Fx,Fy,Fz\n0,1,2,3\n1," + "9" * 131073 + ",0,0\n")
    assert assert_same_table(native, path)[1].endswith("line 3: field larger than field limit (131072)")


def test_missing_files_and_folders_are_refused_alike(native, tmp_path):
    """Path(path).is_file(): a missing file, a folder, a file below a file; the path as pathlib prints it."""
    (tmp_path / "sub").mkdir()
    (tmp_path / "f.csv").write_text("0,1,2,3\n")
    here = os.getcwd()
    try:
        os.chdir(tmp_path)
        for path in ["nope.csv", str(tmp_path / "sub"), "f.csv/x.csv", "./sub//", "sub/../nope.csv", "//nope"]:
            assert assert_same_table(native, path) == (1, numpy_refusal(lambda path=path: load_force_table(path))), path
        for path in ["./f.csv", "sub/../f.csv", "f.csv/", ".//f.csv", str(tmp_path) + "//f.csv"]:
            assert assert_same_table(native, path)[0] == 0, path
            assert NativeSource(native, {"table_file": path}).status == 0
    finally:
        os.chdir(here)


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0, reason="root reads every file")
def test_an_unreadable_file_is_refused_alike(native, tmp_path):
    path = tmp_path / "locked.csv"
    path.write_text("0,1,2,3\n")
    path.chmod(0)
    assert "Permission denied" in assert_same_table(native, path)[1]


def test_the_table_limits_are_refused_naming_them(small, tmp_path):
    """DISTURBANCE_TABLE_MAX_ROWS and DISTURBANCE_TABLE_MAX_BYTES (here 8 and 4096): a larger valid file
    refused, naming the file and the maximum; a larger invalid file refused with numpy's message."""
    path = tmp_path / "rows.csv"
    rows = np.column_stack([np.arange(9.0), np.ones((9, 3))])
    write_table(path, rows[:8])
    assert assert_same_table(small, path)[0] == 0
    write_table(path, rows)
    status, why, _ = load(small, path)
    assert (status, why) == (
        1,
        f"table_file {str(path)!r}: more than 8 data rows, the most a standalone FMU holds"
        " (DISTURBANCE_TABLE_MAX_ROWS)",
    )
    path.write_text(path.read_text() + "8,0,0,0\n")  # time 8 again: numpy's refusal wins
    assert assert_same_table(small, path)[0] == 1
    path.write_text("# padding\n" * 500 + "0,1,2,3\n")
    status, why, _ = load(small, path)
    assert (status, why) == (
        1,
        f"table_file {str(path)!r}: larger than 4096 bytes, the most a standalone FMU reads"
        " (DISTURBANCE_TABLE_MAX_BYTES)",
    )
    assert NativeSource(small, {"table_file": str(path)}).why == why


FLOAT_SYNTAX = [
    "1",
    "-2.5",
    "+3.",
    ".5",
    "5.",
    ".",
    "-",
    "+",
    "e5",
    "1e",
    "1e+",
    "1E-2",
    "1e1_0",
    "1_0",
    "_1",
    "1_",
    "1__0",
    "1_.5",
    "1._5",
    "1.5_0",
    "0_0.0_1e-0_1",
    "1.5e-3_0",
    "inf",
    "-InF",
    "+infinity",
    "INFINITY",
    "Infinit",
    "in",
    "nan",
    "-NaN",
    "nan(1)",
    "0x10",
    "1e999",
    "-1e-999",
    " 1 ",
    "\t1 \t",
    "1 2",
    "",
    "  ",
    "\xa01\u3000",
    "\x1f1",
    "\x1c1",
    "1\x00",
    "\ufeff1",
    "\u0661",
    "1,5",
    "1.0.0",
    "--1",
    "+-1",
    "1e++1",
    "4.9e-324",
    "2.4703282292062328e-324",
    "1.7976931348623157e308",
    "1.7976931348623159e308",
    "0.30000000000000004",
    "9007199254740993",
    "123456789012345678901234567890e-30",
    "0." + "0" * 300 + "1",
]


@pytest.mark.parametrize("text", FLOAT_SYNTAX)
def test_numbers_read_as_python_floats(native, tmp_path, text):
    """float() of a field (the second row: not a header): the same number, or the same refusal.
    Known difference: the C takes no non-ASCII decimal digits ("\\u0661", which Python reads as 1)."""
    path = tmp_path / "number.csv"
    path.write_bytes(f"0,0,0,0\n1,{text},0,0\n".encode())
    try:
        float(text)
        python = True
    except ValueError:
        python = False
    if text == "\u0661":
        assert python and load(native, path)[0] == 1
        return
    status, _ = assert_same_table(native, path)
    assert status == 0 or not python or not math.isfinite(float(text))


TOKENS = [
    "0",
    "1.5",
    "-2",
    "1e-3",
    "3_0",
    " 4 ",
    ".5",
    "x",
    "",
    "nan",
    '"7"',
    '"1,2"',
    '"a""b"',
    '"',
    "#",
    "\t",
    "\xa0",
]


@pytest.mark.parametrize("seed", range(12))
def test_fuzzed_files_are_read_alike(native, tmp_path, seed):
    """Random files of mostly valid rows with random tokens, quotes, separators, comments and line breaks:
    the same table or the same refusal."""
    rng = np.random.default_rng(seed)
    outcomes = set()
    for k in range(40):
        lines, t = [], float(rng.uniform(-1, 1))
        if rng.random() < 0.5:
            lines.append("t,Fx,Fy,Fz")
        for _ in range(int(rng.integers(0, 8))):
            t += float(rng.uniform(-0.05, 1))
            fields = [repr(t), *map(repr, rng.normal(0, 5, 3).tolist())]
            for _ in range(int(rng.poisson(0.3))):
                fields[int(rng.integers(0, 4))] = TOKENS[int(rng.integers(len(TOKENS)))]
            if rng.random() < 0.1:
                fields.append(TOKENS[int(rng.integers(len(TOKENS)))])
            if rng.random() < 0.05:
                fields.pop()
            lines.append(",".join(fields) if rng.random() > 0.1 else rng.choice(["", "# c", "  ", ",,,", '"#"']))
        breaks = [str(rng.choice(["\n", "\r\n", "\r", "\x0c", "\u2028"], p=[0.6, 0.2, 0.1, 0.05, 0.05])) for _ in lines]
        text = "".join(line + end for line, end in zip(lines, breaks))
        if rng.random() < 0.3:
            text = text.rstrip("\n\r\x0c\u2028")
        path = tmp_path / f"fuzz{k}.csv"
        path.write_bytes(text.encode())
        status, why = assert_same_table(native, path)
        outcomes.add(why.split(": ", 1)[-1].split(" in ")[0] if status else "read")
    assert "read" in outcomes and len(outcomes) > 2  # both outcomes seen


def test_the_c_locale_of_the_host_does_not_change_the_numbers(native, tmp_path):
    """A host process with a decimal comma (LC_NUMERIC) reads the same table and prints the same messages."""
    import locale

    path = tmp_path / "table.csv"
    path.write_text("t,Fx,Fy,Fz\n0.5,1.25,2,3\n1.5,4,5,6\n1.5,0,0,0\n")
    old = locale.setlocale(locale.LC_NUMERIC)
    for name in ("de_DE.UTF-8", "de_DE.utf8", "fr_FR.UTF-8", "fr_FR.utf8"):
        try:
            locale.setlocale(locale.LC_NUMERIC, name)
            break
        except locale.Error:
            continue
    else:
        pytest.skip("no locale with a decimal comma installed")
    try:
        assert locale.localeconv()["decimal_point"] == ","
        status, why, _ = load(native, path)
    finally:
        locale.setlocale(locale.LC_NUMERIC, old)
    assert (status, why) == (1, numpy_refusal(lambda: load_force_table(path)))
    path.write_text("t,Fx,Fy,Fz\n0.5,1.25,2,3\n1.5,4,5,6\n")
    locale.setlocale(locale.LC_NUMERIC, name)
    try:
        status, _, table = load(native, path)
    finally:
        locale.setlocale(locale.LC_NUMERIC, old)
    assert status == 0 and table.t[:2] == [0.5, 1.5] and table.fx[:2] == [1.25, 4.0]


# ---- the goal step --------------------------------------------------------------------------------


class NativeGoal:
    def __init__(self, native: Library, params: dict) -> None:
        p = checks.checked_parameters(GoalStep.declarations(), params)
        c = GoalParams()
        for name, _ in GoalParams._fields_:
            if isinstance(p[name], np.ndarray):
                getattr(c, name)[:] = p[name].tolist()
            else:
                setattr(c, name, p[name])
        self.lib = native.lib
        self.goal = Goal()
        why = ctypes.create_string_buffer(1024)
        self.status = self.lib.goal_step_init(ctypes.byref(self.goal), ctypes.byref(c), why, len(why))
        self.why = why.value.decode()

    def outputs(self, t: float) -> np.ndarray:
        y = (DOUBLE * 7)(*[math.nan] * 7)
        self.lib.goal_step_outputs(ctypes.byref(self.goal), t, y)
        return np.array(y[:])


def random_goal(rng: np.random.Generator) -> dict:
    """Positions, quaternions of any norm in (1e-9, 2] within the declared [-1, 1], a switching time."""
    quaternions = [rng.uniform(-1, 1, 4) * 10.0 ** rng.uniform(-8, 0) for _ in range(2)]
    return {
        "g_start": rng.normal(0, 1, 3),
        "g_end": rng.normal(0, 1, 3),
        "g_o_start": quaternions[0],
        "g_o_end": quaternions[1],
        "t_switch": rng.choice([0.0, rng.uniform(0, 10), 0.1 * int(rng.integers(1, 100))]),
    }


@pytest.mark.parametrize("case", range(30))
def test_goal_step_equals_the_reference(native, case):
    """g = g_start, g_o = g_o_start / |g_o_start| for t < t_switch - TIME_TOLERANCE, the end values from it
    on: at the threshold, one ulp either side, t_switch itself, on a grid of k h and at random times."""
    rng = np.random.default_rng(500 + case)
    params = random_goal(rng) if case else {}
    c, reference = NativeGoal(native, params), GoalStep(params)
    assert (c.status, c.why) == (0, "")
    t_switch = reference.t_switch
    threshold = t_switch - TIME_TOLERANCE
    times = [threshold, np.nextafter(threshold, -1), np.nextafter(threshold, 2 * threshold + 1), t_switch]
    times += [t_switch - 2e-9, t_switch - 5e-10, t_switch + 1e-12, 0.0, -1.0, 1e9]
    times += (np.arange(0, 12000) * 1e-3).tolist()[:: 7 if case % 2 else 1] + rng.uniform(-1, 12, 50).tolist()
    for t in times:
        want = np.full(7, np.nan)
        reference.outputs(t, None, want)
        got = c.outputs(float(t))
        worst = assert_close(got, want, f"t = {t}")
        WORST["goal"] = max(WORST.get("goal", 0.0), worst)
        assert (got[:3] == want[:3]).all()
        native.lib.goal_step_step(ctypes.byref(c.goal), float(t), 1e-3)  # nothing


@pytest.mark.parametrize(
    "params",
    [
        {"g_o_start": [0.0, 0.0, 0.0, 0.0]},
        {"g_o_end": [0.0, -0.0, 0.0, 0.0]},
        {"g_o_end": [5e-10, 0.0, 0.0, 5e-10]},
        {"g_o_end": [1e-9, 0.0, 0.0, 0.0]},  # |q| = 1e-9: refused (not > 1e-9)
        {"g_o_start": [0.0, 0.0, 0.0, 0.0], "g_o_end": [0.0, 0.0, 0.0, 0.0]},  # g_o_start first
    ],
)
def test_goal_step_refuses_zero_quaternions_alike(native, params):
    """quaternion.unit_quaternion: a quaternion of norm <= 1e-9 refused, named, with its value; the
    GoalStep left as it was."""
    c = NativeGoal(native, {})
    before = bytes(c.goal)
    bad = NativeGoal(native, params)
    assert (bad.status, bad.why) == (1, numpy_refusal(lambda: GoalStep(params)))
    p = checks.checked_parameters(GoalStep.declarations(), params)
    c_params = GoalParams(*(_values(p[name]) for name, _ in GoalParams._fields_))
    why = ctypes.create_string_buffer(1024)
    assert native.lib.goal_step_init(ctypes.byref(c.goal), ctypes.byref(c_params), why, len(why)) == 1
    assert bytes(c.goal) == before


def _values(value):
    return (DOUBLE * len(value))(*value.tolist()) if isinstance(value, np.ndarray) else value


def test_goal_step_has_no_state(native):
    """GoalStep.get_state is []: set_state takes [] only, else the same refusal."""
    why = ctypes.create_string_buffer(1024)
    assert native.lib.goal_step_set_state(doubles([]), 0, why, len(why)) == 0
    for state in ([1.0], [0.5, -2.0, 1e-05]):
        status = native.lib.goal_step_set_state(doubles(state), len(state), why, len(why))
        assert (status, why.value.decode()) == (1, numpy_refusal(lambda state=state: GoalStep().set_state(state)))
