"""The C arm plant (plant/native/arm.c, end_stops.c, friction.c) against its readable (numpy) twin.

References: ``plant.end_stops`` (the ElastoGap end-stop law), the friction terms of ``plant.arm``
(tau_f = -b qd - f_c tanh(qd / v_s), with ``plant.friction``'s Panda parameters), and
``plant.arm.ReadableArmModel`` (the equation of motion of the plant/arm.py docstring,
Pinocchio's ABA, RK4 of ``plant.integrator``). Seeded random parameters, states (beyond the limits
too) and inputs; every value to 1e-12 relative to max(|reference|, 1).
"""

from __future__ import annotations

import ctypes

import numpy as np
import pinocchio as pin
import pytest

from fmu_sources.interface import catalogue
from plant import end_stops
from plant.arm import ArmModel, ReadableArmModel, apparent_inertia
from plant.friction import PANDA_PHI1, PANDA_PHI2, panda_friction
from plant.robots import load_robot
from tests.native_lib import ROOT, compile_library, pointer

PLANT = ROOT / "plant" / "native"
TOL = 1e-12
BIG = float(np.finfo(float).max)  # an "infinite" limit (ArmModel's default for a joint without one)


def relative_error(value, reference, scale=1.0) -> float:
    """max |value - reference| / max(|reference|, scale), element-wise (scale 1 unless a value's rounding
    is amplified: see test_steps_and_outputs_match_the_reference)."""
    value, reference = np.asarray(value, dtype=float), np.asarray(reference, dtype=float)
    if value.size == 0:
        return 0.0
    return float(np.max(np.abs(value - reference) / np.maximum(np.abs(reference), scale)))


def assert_close(value, reference, what: str = "", scale=1.0, tol: float = TOL) -> None:
    error = relative_error(value, reference, scale)
    assert error <= tol, f"{what}: relative error {error:.3g} > {tol:g}\n C  {np.asarray(value)}\n py {reference}"


# ---- the end stops and friction alone (no generated dynamics needed) -----------------------------
@pytest.fixture(scope="module")
def laws() -> ctypes.CDLL:
    lib = compile_library([PLANT / "end_stops.c", PLANT / "friction.c"], includes=[PLANT])
    d, size = ctypes.POINTER(ctypes.c_double), ctypes.c_size_t
    lib.end_stops_penetration.argtypes = [size, d, d, d, d]
    lib.end_stops_penetration.restype = ctypes.c_int
    lib.end_stops_torque.argtypes = [size, d, d, d, d, d]
    lib.end_stops_torque.restype = None
    lib.end_stops_at_limit.argtypes = [size, d, d, d]
    lib.end_stops_at_limit.restype = ctypes.c_int
    lib.end_stops_stop_torque.argtypes = [size, d, d, d, d, d, d, d, d]
    lib.end_stops_stop_torque.restype = None
    lib.friction_add.argtypes = [size, d, d, d, d, d]
    lib.friction_add.restype = None
    return lib


def random_stops(rng: np.random.Generator, n: int):
    """Limits (some "infinite", some gains 0), and states inside, beyond and exactly at the limits."""
    q_min = rng.uniform(-3.0, 0.0, n)
    q_max = q_min + rng.uniform(0.1, 3.0, n)
    q_min[rng.random(n) < 0.15] = -BIG
    q_max[rng.random(n) < 0.15] = BIG
    stiffness = rng.uniform(0.0, 1e5, n) * (rng.random(n) > 0.2)
    damping = rng.uniform(0.0, 100.0, n) * (rng.random(n) > 0.2)
    low, high = np.maximum(q_min, -4.0), np.minimum(q_max, 4.0)
    span = high - low
    q = rng.uniform(low - 0.3 * span, high + 0.3 * span)
    at = rng.random(n)
    q = np.where(at < 0.1, np.where(at < 0.05, low, high), q)  # exactly at a limit
    qd = rng.normal(0.0, 2.0, n) * (rng.random(n) > 0.1)
    return q_min, q_max, stiffness, damping, q, qd


def c_end_stops(lib, q_min, q_max, stiffness, damping, q, qd):
    n = q.size
    e, torque, stop, scratch = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
    p = [pointer(np.ascontiguousarray(a)) for a in (q_min, q_max, stiffness, damping, q, qd)]
    q_min_p, q_max_p, k_p, d_p, q_p, qd_p = p
    beyond = lib.end_stops_penetration(n, q_p, q_min_p, q_max_p, pointer(e))
    lib.end_stops_torque(n, pointer(e), qd_p, k_p, d_p, pointer(torque))
    at_limit = lib.end_stops_at_limit(n, q_p, q_min_p, q_max_p)
    lib.end_stops_stop_torque(n, q_p, qd_p, q_min_p, q_max_p, k_p, d_p, pointer(scratch), pointer(stop))
    return bool(beyond), e, torque, bool(at_limit), stop


def test_end_stop_law_matches_end_stops(laws) -> None:
    """The ElastoGap law e = q - clamp(q, q_min, q_max), tau_stop = -(k e + clamp(d qd, -k|e|, k|e|))
    (plant/end_stops.py docstring): penetration, torque, at_limit and stop_torque as EndStops computes them."""
    rng = np.random.default_rng(11)
    for trial in range(300):
        n = int(rng.integers(1, 8))
        q_min, q_max, stiffness, damping, q, qd = random_stops(rng, n)
        stops = end_stops.EndStops(q_min, q_max, stiffness, damping)
        beyond, e, torque, at_limit, stop = c_end_stops(laws, q_min, q_max, stiffness, damping, q, qd)
        assert beyond == stops.penetrating(q), trial
        assert_close(e, stops.penetration, f"penetration, trial {trial}")
        assert_close(torque, stops.torque(qd, np.zeros(n)), f"torque, trial {trial}")
        assert at_limit == stops.at_limit(q), trial
        assert_close(stop, end_stops.stop_torque(q, qd, q_min, q_max, stiffness, damping), f"stop_torque {trial}")


def test_end_stop_law_cases(laws) -> None:
    """The ElastoGap law's cases by hand: inside (0, even moving), a spring k e under a joint at rest,
    the damper bounded by the spring (never pulls), a NaN that propagates like numpy's."""
    q_min, q_max, k, d = np.array([-1.0, -1.0, -1.0, -1.0]), np.ones(4), np.full(4, 100.0), np.full(4, 1e3)
    q, qd = np.array([0.5, 1.1, -1.2, 1.01]), np.array([5.0, 0.0, -0.1, -10.0])
    beyond, e, torque, at_limit, stop = c_end_stops(laws, q_min, q_max, k, d, q, qd)
    assert beyond and at_limit
    # inside: 0 (even moving); beyond at rest: -k e; deeper below q_min: the damper d qd = -100 bounded to
    # -k |e| = -20; back in fast from above q_max: d qd = -1e4 bounded to -k |e| = -1, so 0 (never pulls)
    expected = [0.0, -100.0 * (1.1 - 1.0), -(100.0 * (-1.2 + 1.0) + (-20.0 + 0.0)), -(100.0 * 0.01 - 100.0 * 0.01)]
    assert_close(torque, expected, "by hand")
    assert_close(stop, torque, "stop_torque")
    nan = np.array([np.nan])
    beyond, e, torque, at_limit, stop = c_end_stops(laws, q_min[:1], q_max[:1], k[:1], d[:1], nan, np.zeros(1))
    reference = end_stops.EndStops(q_min[:1], q_max[:1], k[:1], d[:1])
    assert beyond == reference.penetrating(nan) and np.isnan(e[0]) and np.isnan(torque[0])
    assert not at_limit and not reference.at_limit(nan)


def c_friction(lib, qd, b, f_c, v_s, tau):
    out = np.array(tau, dtype=float)
    arrays = [np.ascontiguousarray(a, dtype=float) for a in (qd, b, f_c, v_s)]
    lib.friction_add(qd.size, *map(pointer, arrays), pointer(out))
    return out


def reference_stage_torques(monkeypatch, robot: str, params: dict, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The torque ReadableArmModel's derivative closure hands to ABA at (x, u): ABA replaced by
    the identity on tau while the closure is built (it binds pin.aba then)."""
    monkeypatch.setattr(pin, "aba", lambda model, data, q, qd, tau: np.array(tau, dtype=float))
    arm = ReadableArmModel(robot, params)
    monkeypatch.undo()
    out = np.zeros(x.size)
    arm.der(x, u, 0.0, out)
    return out[arm.n :]


@pytest.mark.parametrize("robot", ["cartesian3", "panda"])
def test_friction_and_stops_match_the_derivative_closure(laws, monkeypatch, robot) -> None:
    """The stage torque tau - b qd - f_c tanh(qd / v_s) + tau_stop (plant/arm.py docstring, no wrench) as
    ArmModel's derivative closure computes it, each term on and off (friction.c and end_stops.c)."""
    rng = np.random.default_rng(12)
    n = load_robot(robot).nq
    for trial in range(40):
        b = rng.uniform(0.0, 5.0, n) * (rng.random(n) > 0.3) * (trial % 4 != 1)
        f_c = rng.uniform(0.0, 3.0, n) * (rng.random(n) > 0.3) * (trial % 4 != 2)
        v_s = rng.uniform(1e-3, 0.5, n)
        q_min = rng.uniform(-2.0, -0.1, n)
        q_max = rng.uniform(0.1, 2.0, n)
        k, d = rng.uniform(0.0, 1e4, n), rng.uniform(0.0, 50.0, n)
        joint_limits = trial % 4 != 3
        params = dict(viscous_friction=b, coulomb_friction=f_c, coulomb_velocity=v_s, joint_limits=joint_limits)
        params.update(q_min=q_min, q_max=q_max, limit_stiffness=k, limit_damping=d)
        params.update(q0=0.5 * (q_min + q_max))  # a start inside the stops (the state x below is any)
        q, qd = rng.uniform(-2.5, 2.5, n), rng.normal(0.0, 1.0, n)
        tau = rng.normal(0.0, 20.0, n)
        x, u = np.concatenate([q, qd]), np.concatenate([tau, np.zeros(6)])
        expected = reference_stage_torques(monkeypatch, robot, params, x, u)
        got = c_friction(laws, qd, b, f_c, v_s, tau)
        if joint_limits:
            got = got + c_end_stops(laws, q_min, q_max, k, d, q, qd)[4]
        assert_close(got, expected, f"{robot}, trial {trial}")


def test_friction_is_gaz_model_with_panda_parameters(laws) -> None:
    """plant.friction: with f_c = phi1 / 2 and v_s = 2 / phi2 (panda_friction), -f_c tanh(qd / v_s) is
    minus Gaz et al.'s phi1 / (1 + exp(-phi2 qd)) - phi1 / 2 (phi3 left out)."""
    rng = np.random.default_rng(13)
    friction = panda_friction()
    phi1, phi2 = np.array(PANDA_PHI1), np.array(PANDA_PHI2)
    for _ in range(50):
        qd = rng.normal(0.0, 0.5, 7)
        got = c_friction(laws, qd, np.zeros(7), friction["coulomb_friction"], friction["coulomb_velocity"], np.zeros(7))
        gaz = phi1 / (1.0 + np.exp(-phi2 * qd)) - phi1 / 2.0
        assert_close(got, -gaz, "Gaz et al. 2019")


# ---- the plant: arm.c with the generated dynamics against ReadableArmModel ----------------
ARMS = catalogue.robot_names()  # cartesian3, panda, ur3, ur5, ur10, kinova, xarm7, z1
OK, REFUSED = 0, 1  # NativeStatus
MAX_SUBSTEPS = 10_000


class CArm:
    """arm.c for one robot (its generated dynamics compiled in), with ArmModel's interface."""

    def __init__(self, robot: str, folder) -> None:
        from plant.native import codegen

        self.robot = load_robot(robot)
        n = self.n = self.robot.nq
        generated = codegen.generate(self.robot, folder)
        sources = [PLANT / "arm.c", PLANT / "end_stops.c", PLANT / "friction.c"]
        lib = self.lib = compile_library(sources + [p for p in generated if p.suffix == ".c"], [PLANT, folder])
        vector = ctypes.c_double * n

        class Params(ctypes.Structure):  # ArmParams of arm.h
            _fields_ = [
                ("payload_mass", ctypes.c_double),
                ("q0", vector),
                ("qd0", vector),
                ("viscous_friction", vector),
                ("coulomb_friction", vector),
                ("coulomb_velocity", vector),
                ("joint_limits", ctypes.c_int),
                ("q_min", vector),
                ("q_max", vector),
                ("limit_stiffness", vector),
                ("limit_damping", vector),
                ("h_max", ctypes.c_double),
            ]

        class State(ctypes.Structure):  # ArmState of arm.h
            _fields_ = [("q", vector), ("qd", vector)]

        self.Params, self.State = Params, State
        d, why = ctypes.POINTER(ctypes.c_double), [ctypes.c_char_p, ctypes.c_size_t]
        params, state = ctypes.POINTER(Params), ctypes.POINTER(State)
        lib.arm_init.argtypes = [params, state, *why]
        lib.arm_outputs.argtypes = [params, state, d]
        lib.arm_outputs.restype = None
        lib.arm_step.argtypes = [params, state, ctypes.c_double, ctypes.c_double, d, *why]
        lib.arm_derivative.argtypes = [params, d, d, d]
        lib.arm_derivative.restype = None
        lib.arm_substep_count.argtypes = [ctypes.c_double, ctypes.c_double]
        lib.arm_substep_count.restype = ctypes.c_double
        lib.arm_get_state.argtypes = [state, d]
        lib.arm_get_state.restype = None
        lib.arm_set_state.argtypes = [state, d, *why]
        for name in ("arm_init", "arm_step", "arm_set_state"):
            getattr(lib, name).restype = ctypes.c_int

    def params(self, values: dict):
        """ArmParams from every declared parameter's value (ArmModel's checked values)."""
        p = self.Params()
        for name, _ in self.Params._fields_:
            value = values[name]
            if name in ("payload_mass", "h_max"):
                setattr(p, name, float(value))
            elif name == "joint_limits":
                p.joint_limits = int(bool(value))
            else:
                getattr(p, name)[:] = np.asarray(value, dtype=float).tolist()
        return p

    @staticmethod
    def call(function, *args) -> tuple[int, str]:
        why = ctypes.create_string_buffer(1024)
        return function(*args, why, ctypes.sizeof(why)), why.value.decode()

    def init(self, p, state) -> tuple[int, str]:
        return self.call(self.lib.arm_init, ctypes.byref(p), ctypes.byref(state))

    def step(self, p, state, t: float, h: float, u: np.ndarray) -> tuple[int, str]:
        u = np.ascontiguousarray(u, dtype=float)
        return self.call(self.lib.arm_step, ctypes.byref(p), ctypes.byref(state), t, h, pointer(u))

    def outputs(self, p, state) -> np.ndarray:
        y = np.zeros(3 * self.n + 7)
        self.lib.arm_outputs(ctypes.byref(p), ctypes.byref(state), pointer(y))
        return y

    def get_state(self, state) -> np.ndarray:
        x = np.zeros(2 * self.n)
        self.lib.arm_get_state(ctypes.byref(state), pointer(x))
        return x

    def set_state(self, state, x) -> tuple[int, str]:
        x = np.ascontiguousarray(x, dtype=float)
        return self.call(self.lib.arm_set_state, ctypes.byref(state), pointer(x))

    def derivative(self, p, x, u) -> np.ndarray:
        x, u, dx = np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(u, dtype=float), np.zeros(2 * self.n)
        self.lib.arm_derivative(ctypes.byref(p), pointer(x), pointer(u), pointer(dx))
        return dx


@pytest.fixture(scope="module", params=ARMS)
def carm(request, tmp_path_factory) -> CArm:
    pytest.importorskip("plant.native.codegen")
    return CArm(request.param, tmp_path_factory.mktemp(request.param))


def checked(robot, params: dict) -> dict:
    """Every declared parameter's value as ArmModel sees it (its start unless given)."""
    from fmu_sources.interface import checks

    return checks.checked_parameters(ArmModel.declarations(robot), params)


def random_params(rng: np.random.Generator, robot, friction: bool, payload: bool, limits: bool) -> dict:
    """Seeded parameters: friction and payload on or off; with limits, the stops on and q_min / q_max
    narrowed about q0 so that some joints start on them (else the stops off)."""
    n = robot.nq
    defaults = checked(robot, {})
    q0 = np.asarray(robot.q_home) + rng.normal(0.0, 0.2, n)
    params = {"q0": q0, "qd0": rng.normal(0.0, 0.3, n), "h_max": float(rng.choice([1e-3, 4e-4, 7.3e-4]))}
    if friction:  # damping rates b / I and f_c / (v_s I) below 1 / h_max: stable under RK4
        rate = apparent_inertia(robot) / params["h_max"]
        v_s = rng.uniform(0.005, 0.2, n)
        params["viscous_friction"] = np.minimum(rng.uniform(0.0, 2.0, n), rng.uniform(0.0, 1.0, n) * rate)
        params["coulomb_friction"] = np.minimum(rng.uniform(0.0, 2.0, n), rng.uniform(0.0, 1.0, n) * rate * v_s)
        params["viscous_friction"] *= rng.random(n) > 0.2
        params["coulomb_friction"] *= rng.random(n) > 0.2
        params["coulomb_velocity"] = v_s
    if payload:
        params["payload_mass"] = float(rng.uniform(0.1, 3.0))
    params["joint_limits"] = limits
    if limits:
        on_limit = rng.random(n) < 0.4  # these start on a limit (a start beyond one is refused)
        q_min = q0 - rng.uniform(0.05, 0.5, n)
        q_max = q0 + rng.uniform(0.05, 0.5, n)
        above = rng.random(n) < 0.5
        q_max = np.where(on_limit & above, q0, q_max)
        q_min = np.where(on_limit & ~above, q0, q_min)
        params.update(q_min=q_min, q_max=q_max)
        scale = rng.uniform(0.2, 1.0, n)
        params["limit_stiffness"] = np.asarray(defaults["limit_stiffness"]) * scale
        params["limit_damping"] = np.asarray(defaults["limit_damping"]) * scale
    return params


def random_input(rng: np.random.Generator, arm: ArmModel, wrench: bool, scale=1.0) -> np.ndarray:
    """tau about the gravity torque (so the arm does not fall far in a few steps) plus scale times a
    standard normal, and a wrench."""
    n = arm.n
    tau = arm.gravity_torque() * rng.uniform(0.5, 1.5) + rng.normal(0.0, 1.0, n) * scale
    force = rng.normal(0.0, 10.0, 3) * wrench
    moment = rng.normal(0.0, 1.0, 3) * wrench * (rng.random() > 0.3)
    return np.concatenate([tau, force, moment])


#: communication steps: h_max exactly, one ulp more (one sub-step), several sub-steps, h = 0 (nothing)
STEPS = (1e-3, 1e-3 + 2.2e-19, 2.5e-3, 3.3e-3, 1e-4, 0.0)


def stop_torque(values: dict, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """limit_torque as ArmModel's outputs define it, at (q, qd): tau_stop while the stops are on and a joint
    is at a limit (plant.end_stops.stop_torque), else 0."""
    stops = end_stops.EndStops(values["q_min"], values["q_max"], values["limit_stiffness"], values["limit_damping"])
    on = values["joint_limits"] and np.any(values["limit_stiffness"] > 0.0) and stops.at_limit(q)
    args = (values["q_min"], values["q_max"], values["limit_stiffness"], values["limit_damping"])
    return end_stops.stop_torque(q, qd, *args) if on else np.zeros(q.size)


def stop_scale(values: dict, y: np.ndarray) -> np.ndarray:
    """k max(|q|, 1) + d max(|qd|, 1): how much tau_stop = -(k e + ...) moves per unit relative change of
    q and qd. The penetration e = q - q_max is a difference of nearby numbers, so ulps of q come out of a
    stiff stop multiplied by k."""
    n = len(values["q0"])
    q, qd = np.abs(y[:n]), np.abs(y[n : 2 * n])
    return values["limit_stiffness"] * np.maximum(q, 1.0) + values["limit_damping"] * np.maximum(qd, 1.0)


#: the C run from (q0, qd0) against the reference's, 30 steps on: the one-step differences (a few ulps,
#: from the order of the reference's BLAS sums and of Pinocchio's ABA) grow, most in a stiff end stop,
#: where an ulp of q moves qd by k h / I ulps (about 1.5^2 / h, plant.end_stops); measured worst 2e-12
DRIFT_TOL = 1e-10


@pytest.mark.parametrize("case", range(16))
def test_steps_and_outputs_match_the_reference(carm, case) -> None:
    """RK4 (plant.integrator) of M qdd + C qd + g = tau + tau_f + tau_stop + J_p^T F_ext + J_w^T M_ext
    (plant/arm.py docstring), for friction, payload, wrench and end stops each on or off (the 16 cases),
    sub-steps of several lengths, states beyond the limits. After every step: the state of one C step from
    the reference's state before it (set_state) and every output at the reference's state after it to
    1e-12; and a C run carried on from (q0, qd0) alone to DRIFT_TOL, its limit_torque to 1e-12 of the
    law at its own state (limit_torque from states a few ulps apart differs by k ulps: stop_scale)."""
    friction, payload, wrench, limits = (bool(case >> bit & 1) for bit in range(4))
    rng = np.random.default_rng(100 + case)
    params = random_params(rng, carm.robot, friction, payload, limits)
    reference = ReadableArmModel(carm.robot, params)
    scale = np.minimum(1.0, 50.0 * apparent_inertia(carm.robot))  # random torques of <= 50 rad/s^2 (m/s^2)
    values = checked(carm.robot, params)
    p, free, synced = carm.params(values), carm.State(), carm.State()
    assert carm.init(p, free) == (OK, "")
    n, y_ref = carm.n, np.zeros(3 * carm.n + 7)
    stop = 2 * n + 7  # limit_torque in y
    t = 0.0
    for k in range(30):
        if k == 15:  # a new state (beyond the limits for some joints): set_state on both
            x = reference.get_state() + rng.normal(0.0, 0.05, 2 * n)
            reference.set_state(x)
            assert carm.set_state(free, x) == (OK, "")
        assert carm.set_state(synced, reference.get_state()) == (OK, "")
        u = random_input(rng, reference, wrench, scale)
        h = float(rng.choice(STEPS))
        reference.step(t, h, u)
        assert carm.step(p, synced, t, h, u) == (OK, "")
        assert carm.step(p, free, t, h, u) == (OK, "")
        reference.outputs(t + h, u, y_ref)
        x_ref = reference.get_state()
        assert_close(carm.get_state(synced), x_ref, f"state after step {k}")
        assert carm.set_state(synced, x_ref) == (OK, "")
        assert_close(carm.outputs(p, synced), y_ref, f"outputs after step {k}")
        y = carm.outputs(p, free)
        assert_close(carm.get_state(free), x_ref, f"the C run's state after step {k}", tol=DRIFT_TOL)
        assert_close(y[:stop], y_ref[:stop], f"the C run's outputs after step {k}", tol=DRIFT_TOL)
        assert_close(y[stop:], stop_torque(values, y[:n], y[n : 2 * n]), f"the C run's limit_torque, step {k}")
        scale_stop = stop_scale(values, y)
        assert_close(y[stop:], y_ref[stop:], f"the C run's limit_torque, step {k}", scale_stop, DRIFT_TOL)
        t += h


def test_derivative_matches_der(carm) -> None:
    """dx/dt = (qd, ABA(q, qd, tau + J^T (F_ext, M_ext) + tau_f + tau_stop)) (ArmModel.der) at random
    states and inputs, the stops and friction on: the generated ABA and Jacobian against Pinocchio's."""
    rng = np.random.default_rng(7)
    for trial in range(30):
        params = random_params(rng, carm.robot, friction=True, payload=trial % 2 == 0, limits=True)
        reference = ReadableArmModel(carm.robot, params)
        p = carm.params(checked(carm.robot, params))
        x = np.concatenate([params["q0"] + rng.normal(0.0, 0.1, carm.n), rng.normal(0.0, 1.0, carm.n)])
        u = random_input(rng, reference, wrench=trial % 3 != 0)
        expected = np.zeros(2 * carm.n)
        reference.der(x, u, 0.0, expected)
        assert_close(carm.derivative(p, x, u), expected, f"trial {trial}")
