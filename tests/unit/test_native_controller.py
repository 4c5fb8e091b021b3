"""The C controller core (fmu_sources/native/controller.c) against the numpy core fmu_sources.cores.controller.

``ControllerCore`` is the specification: both are driven by the same inputs u = [q, qd, g, g_o], in a
closed loop through the nominal arm's forward dynamics (Pinocchio's ABA, with a payload the controller
may not know), and must give the same outputs (tau, p, v, y, y_d, e, s, tau_a, q_r, e_o), the same
warnings and the same get_state lists, to 1e-12 relative to max(1, |value|), on cartesian3 and panda,
both laws, orientation hold and dmp (panda only; on cartesian3 it is refused with the Python message),
goal_input on and off with the goals moving before and after the start latch, a nominal payload, a
demonstration file with orientation columns. The rigid-body functions are the generated C of
plant.native.codegen for each robot, compiled in.

The C is called through a small shim (compiled with it) that fills ControllerParams from flat arrays.
"""

from __future__ import annotations

import ctypes as C  # noqa: N812
import math

import numpy as np
import pinocchio as pin
import pytest

from fmu_sources.cores.controller import ControllerCore, controller_defaults, nominal_model
from plant.native.codegen import generate
from plant.robots import load_robot
from tests.native_lib import NATIVE, ROOT, compile_library, pointer

CORES = [
    "controller.c",
    "reference_generator.c",
    "coupled_dmp.c",
    "dmp_learning.c",
    "demonstration.c",
    "kernels.c",
    "canonical.c",
    "orientation_reference.c",
    "pose_dmp.c",
    "rotation.c",
    "impedance.c",
]
REALS = 34
SHIM = r"""
#include <string.h>
#include "controller.h"
size_t shim_size(void) { return sizeof(Controller); }
int shim_nq(void) { return DYN_NQ; }
NativeStatus shim_init(Controller *c, const double *r, const int *i, const char **s, char *why, size_t n) {
    ControllerParams p;
    memset(&p, 0, sizeof p);
    ReferenceParams *ref = &p.reference;
    ref->coupling = i[0];
    ref->phase_stop = i[5];
    ref->tau_dmp = r[0], ref->k = r[1], ref->d = r[2], ref->alpha_s = r[3], ref->a_sig = r[4], ref->c_sig = r[5];
    memcpy(ref->g, r + 6, 3 * sizeof(double));
    ref->demo_file = s[0];
    ref->n_kernels = i[1];
    ref->formulation = s[1], ref->canonical_clock = s[2], ref->regression = s[3], ref->integrator = s[4];
    ref->goal_input = i[2];
    ref->alpha_g = r[9];
    p.law.law = (ImpedanceLawKind)i[3];
    memcpy(p.law.K_d, r + 10, 3 * sizeof(double));
    memcpy(p.law.D_d, r + 13, 3 * sizeof(double));
    memcpy(p.law.Lambda_d, r + 16, 3 * sizeof(double));
    memcpy(p.law.K_p, r + 19, 3 * sizeof(double));
    memcpy(p.law.D_p, r + 22, 3 * sizeof(double));
    p.law.K_o = r[25], p.law.D_o = r[26], p.law.D_null = r[27];
    p.orientation_dmp = i[4];
    p.orientation_error_scale = r[28];
    memcpy(p.g_o, r + 29, 4 * sizeof(double));
    p.nominal_payload_mass = r[33];
    p.robot_name = s[5];
    return controller_init(c, &p, why, n);
}
"""


class Warnings(C.Structure):
    _fields_ = [("count", C.c_int), ("text", (C.c_char * 700) * 2)]


@pytest.fixture(scope="module")
def libs(tmp_path_factory):
    """{robot: the C core compiled with the robot's generated dynamics}."""
    folder = tmp_path_factory.mktemp("native_controller")
    shim = folder / "shim.c"
    shim.write_text(SHIM)
    out = {}
    for name in ("cartesian3", "panda"):
        generated = folder / name
        generated.mkdir()
        files = generate(load_robot(name), generated)
        sources = [shim, *(NATIVE / f for f in CORES), *(f for f in files if f.suffix == ".c")]
        lib = compile_library(sources, includes=[generated, ROOT / "plant" / "native"])
        P, S = C.c_void_p, C.c_char_p
        lib.shim_size.restype = C.c_size_t
        lib.shim_init.argtypes = [P, C.POINTER(C.c_double), C.POINTER(C.c_int), C.POINTER(C.c_char_p), S, C.c_size_t]
        DP = C.POINTER(C.c_double)
        lib.controller_outputs.argtypes = [P, C.c_double, DP, C.c_int, DP, S, C.c_size_t]
        lib.controller_step.argtypes = [P, C.c_double, C.c_double, DP, C.c_int, C.POINTER(Warnings), S, C.c_size_t]
        lib.controller_get_state.argtypes = [P, DP]
        lib.controller_set_state.argtypes = [P, DP, S, C.c_size_t]
        out[name] = lib
    return out


def full_params(robot: str, overrides: dict) -> dict:
    return {**controller_defaults(robot), **overrides}


class CController:
    """The C core, called like ControllerCore (outputs, step, get_state, set_state)."""

    def __init__(self, lib, robot: str, params: dict) -> None:
        self.lib = lib
        self.n = lib.shim_nq()
        self.buf = C.create_string_buffer(lib.shim_size())
        v = full_params(robot, params)

        def three(name):
            return list(np.broadcast_to(np.asarray(v[name], dtype=float), (3,)))

        reals = [v["tau_dmp"], v["k"], v["d"], v["alpha_s"], v["a_sig"], v["c_sig"], *three("g"), v["alpha_g"]]
        reals += [*three("K_d"), *three("D_d"), *three("Lambda_d"), *three("K_p"), *three("D_p")]
        reals += [v["K_o"], v["D_o"], v["D_null"], v["orientation_error_scale"], *map(float, v["g_o"])]
        reals += [v["nominal_payload_mass"]]
        assert len(reals) == REALS
        ints = [int(v["coupling"]), int(v["n_kernels"]), int(v["goal_input"])]
        ints += [0 if v["law"] == "inverse_dynamics" else 1, int(v["orientation"] == "dmp"), int(v["phase_stop"])]
        names = ("demo_file", "formulation", "canonical_clock", "regression", "integrator")
        strings = [str(v[k]).encode() for k in names]
        strings.append(robot.encode())
        self._keep = strings
        self.why = C.create_string_buffer(4096)
        self.status = lib.shim_init(
            self.buf,
            (C.c_double * REALS)(*map(float, reals)),
            (C.c_int * len(ints))(*ints),
            (C.c_char_p * 6)(*strings),
            self.why,
            len(self.why),
        )
        self.pose = v["orientation"] == "dmp"

    @property
    def message(self) -> str:
        return self.why.value.decode()

    def outputs(self, t: float, u: np.ndarray, y: np.ndarray) -> int:
        return self.lib.controller_outputs(self.buf, t, pointer(u), u.size, pointer(y), self.why, len(self.why))

    def step(self, t: float, h: float, u: np.ndarray) -> tuple[int, list[str]]:
        w = Warnings()
        status = self.lib.controller_step(self.buf, t, h, pointer(u), u.size, C.byref(w), self.why, len(self.why))
        return status, [w.text[i].value.decode() for i in range(w.count)]

    def get_state(self) -> np.ndarray:
        out = np.zeros(26 + 9 + (29 if self.pose else 0))
        self.lib.controller_get_state(self.buf, pointer(out))
        return out

    def set_state(self, state) -> int:
        arr = np.ascontiguousarray(state, dtype=float)
        return self.lib.controller_set_state(self.buf, pointer(arr), self.why, len(self.why))


def worst(actual, expected) -> float:
    """max |actual - expected| / max(1, |expected|) over the entries."""
    actual, expected = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
    return float(np.max(np.abs(actual - expected) / np.maximum(1.0, np.abs(expected))))


def rotation(axis, angle) -> tuple:
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    return (math.cos(angle / 2), *(math.sin(angle / 2) * axis))


def demo_file(folder, robot: str) -> str:
    """A demonstration with positions and orientations (qw, qx, qy, qz; not normalised, a sign flip)."""
    model = load_robot(robot)
    data = model.model.createData()
    pin.framesForwardKinematics(model.model, data, model.q_home)
    p0 = data.oMf[model.end_effector_id].translation
    t = np.linspace(0.0, 2.0, 81)
    r = t / t[-1]
    s = 10 * r**3 - 15 * r**4 + 6 * r**5
    y = p0 + np.outer(s, [0.1, -0.05, -0.08]) + np.outer(np.sin(np.pi * r), [0.0, 0.03, 0.0])
    lines = ["t,x,y,z,qw,qx,qy,qz"]
    for i, ti in enumerate(t):
        q = np.array(rotation((0.3, 1.0, -0.2), 0.6 * s[i])) * (1.5 if i % 2 else 1.0) * (-1.0 if i > 60 else 1.0)
        lines.append(",".join(repr(float(x)) for x in (ti + 0.5, *y[i], *q)))
    path = folder / f"demo_{robot}.csv"
    path.write_text("\n".join(lines) + "\n")
    return str(path)


def run(lib, robot: str, params: dict, steps: int, h: float, goal=None, goal_o=None, true_payload=0.2):
    """Drive the numpy and the C core side by side, closed loop; returns the worst deviation seen."""
    py = ControllerCore(robot, params)
    py_warnings: list[str] = []
    py.reference.warn = py_warnings.append
    ours = CController(lib, robot, params)
    assert ours.status == 0, ours.message
    n = ours.n
    plant = nominal_model(load_robot(robot), true_payload)
    data = plant.model.createData()
    q, qd = np.array(plant.q_home, dtype=float), np.zeros(n)
    defaults = full_params(robot, params)
    u = np.zeros(2 * n + 7)
    y_py, y_c = np.zeros(n + 24), np.zeros(n + 24)
    err = 0.0
    rng = np.random.default_rng(7)
    for k in range(steps):
        t = k * h
        u[:n], u[n : 2 * n] = q, qd
        u[2 * n : 2 * n + 3] = defaults["g"] if goal is None else goal(t)
        u[2 * n + 3 :] = defaults["g_o"] if goal_o is None else goal_o(t)
        if k == 0:  # initialization-mode calls at other postures first (the start not latched yet)
            for _ in range(2):
                u[:n] = q + rng.normal(0.0, 0.01, n)
                py.outputs(t, u, y_py)
                assert ours.outputs(t, u, y_c) == 0, ours.message
                err = max(err, worst(y_c, y_py))
            u[:n] = q
        py.outputs(t, u, y_py)
        assert ours.outputs(t, u, y_c) == 0, ours.message
        err = max(err, worst(y_c, y_py))
        tau = y_py[:n].copy()
        if k % 7 == 3:  # a step at a q other than the outputs' (FK again, the orientation tracked again)
            u[:n] = q + 1e-4
        py.step(t, h, u)
        status, warned = ours.step(t, h, u)
        assert status == 0, ours.message
        assert warned == py_warnings, (k, warned, py_warnings)
        py_warnings.clear()
        err = max(err, worst(ours.get_state(), py.get_state()))
        for _ in range(10):  # the plant: semi-implicit Euler in 10 sub-steps, tau held
            qd = qd + 0.1 * h * pin.aba(plant.model, data, q, qd, tau)
            q = q + 0.1 * h * qd
        if k == steps // 2:  # set_state: both restored to the numpy state of an earlier step
            saved = py.get_state()
    py.set_state(saved)
    assert ours.set_state(saved) == 0, ours.message
    err = max(err, worst(ours.get_state(), py.get_state()))
    u[:n] = q
    py.outputs(steps * h, u, y_py)
    assert ours.outputs(steps * h, u, y_c) == 0, ours.message
    err = max(err, worst(y_c, y_py))
    py.step(steps * h, h, u)
    assert ours.step(steps * h, h, u)[0] == 0, ours.message
    err = max(err, worst(ours.get_state(), py.get_state()))
    assert err <= 1e-12, err
    return err, y_py


def moving(before, after, at):
    return lambda t: before if t < at else after


CARTESIAN = {
    "inverse_dynamics, hold, g changed after the latch (ignored, a warning)": (
        {},
        moving((0.4, 0.2, 0.2), (0.3, 0.1, 0.25), 0.3),
        None,
    ),
    "jacobian_transpose, nominal payload, goal_input": (
        {"law": "jacobian_transpose", "nominal_payload_mass": 0.3, "goal_input": True},
        moving((0.35, 0.25, 0.1), (0.2, 0.3, 0.3), 0.6),
        None,
    ),
    "classic, euler, lwr, no coupling, linear clock": (
        {"formulation": "classic", "integrator": "euler", "regression": "lwr", "coupling": False, "n_kernels": 12},
        None,
        None,
    ),
}

PANDA = {
    "jacobian_transpose, hold, goal input before the latch": (
        {},
        moving((0.5, 0.05, 0.5), (0.5, 0.0, 0.45), 0.4),
        None,
    ),
    "inverse_dynamics, nominal payload": (
        {"law": "inverse_dynamics", "nominal_payload_mass": 0.5, "D_null": 2.0},
        None,
        None,
    ),
    "dmp, fixed goals (g_o relearned before the latch, ignored after)": (
        {"orientation": "dmp", "tau_dmp": 3.0},
        None,
        moving(rotation((0, 0, 1), 0.5), rotation((1, 0, 0), 0.3), 0.3),
    ),
    "dmp, goal_input, inverse_dynamics": (
        {"orientation": "dmp", "goal_input": True, "law": "inverse_dynamics", "orientation_error_scale": 0.3},
        moving((0.5, 0.05, 0.5), (0.45, 0.1, 0.55), 0.2),
        moving(rotation((0, 1, 0), 0.4), rotation((1, 1, 0), -0.5), 0.5),
    ),
    "dmp, phase stop off": (
        {"orientation": "dmp", "phase_stop": False, "c_sig": 0.01},
        moving((0.5, 0.05, 0.5), (0.45, 0.0, 0.5), 0.5),
        None,
    ),
    "dmp, no coupling, linear clock, g_o parameter": (
        {"orientation": "dmp", "coupling": False, "canonical_clock": "linear", "g_o": (0.9, 0.0, 0.3, 0.0)},
        None,
        lambda t: (0.9, 0.0, 0.3, 0.0),
    ),
}


@pytest.mark.parametrize("case", list(CARTESIAN))
def test_cartesian3_equals_the_numpy_core(libs, case):
    params, goal, goal_o = CARTESIAN[case]
    run(libs["cartesian3"], "cartesian3", params, 300, 0.005, goal, goal_o)


@pytest.mark.parametrize("case", list(PANDA))
def test_panda_equals_the_numpy_core(libs, case):
    params, goal, goal_o = PANDA[case]
    run(libs["panda"], "panda", params, 800, 0.001, goal, goal_o)


@pytest.mark.parametrize("orientation", ["hold", "dmp"])
def test_a_demonstration_with_orientations(libs, tmp_path, orientation):
    params = {"demo_file": demo_file(tmp_path, "panda"), "orientation": orientation, "tau_dmp": 3.0}
    run(libs["panda"], "panda", params, 600, 0.001, goal_o=lambda t: rotation((0, 0, 1), 0.2))


def python_error(robot, params) -> str:
    with pytest.raises(ValueError) as info:
        ControllerCore(robot, params)
    return str(info.value)


def test_refusals_are_the_python_messages(libs, tmp_path):
    cases = [
        ("cartesian3", {"orientation": "dmp"}),
        ("panda", {"demo_file": str(tmp_path / "missing.csv")}),
        ("panda", {"orientation": "dmp", "g_o": (0.0, 0.0, 0.0, 0.0)}),
        ("cartesian3", {"g_o": (0.0, 0.0, 0.0, 0.0)}),
    ]
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x,y,z,qw,qx,qy,qz\n0,0,0,0,1,0,0,0\n1,1,1,1,0,0,0,0\n")
    cases.append(("panda", {"demo_file": str(bad), "orientation": "dmp"}))
    for robot, params in cases:
        expected = python_error(robot, params)
        ours = CController(libs[robot], robot, params)
        assert ours.status != 0 and ours.message == expected, (params, ours.message, expected)


def test_refusals_of_inputs_and_states(libs):
    """A zero g_o input (dmp, before the latch), h <= 0, a non-finite state: refused as the numpy core refuses."""
    lib, robot = libs["panda"], "panda"
    params = {"orientation": "dmp"}
    py, ours = ControllerCore(robot, params), CController(lib, robot, params)
    n = ours.n
    u = np.zeros(2 * n + 7)
    u[:n] = load_robot(robot).q_home
    u[2 * n : 2 * n + 3] = controller_defaults(robot)["g"]
    y = np.zeros(n + 24)
    with pytest.raises(ValueError) as info:
        py.outputs(0.0, u, y)
    assert ours.outputs(0.0, u, y) != 0 and ours.message == str(info.value)
    u[2 * n + 3] = 1.0
    py.outputs(0.0, u, y)
    assert ours.outputs(0.0, u, y) == 0
    with pytest.raises(ValueError) as info:
        py.step(0.0, 0.0, u)
    assert ours.step(0.0, 0.0, u)[0] != 0 and ours.message == str(info.value)
    state = py.get_state()
    state[3] = math.nan
    with pytest.raises(ValueError) as info:
        py.set_state(state)
    assert ours.set_state(state) != 0 and ours.message == str(info.value)
