"""The registry of twins (fmu_sources/cores/twins.py, docs/compiled-cores.md): every readable /
compiled pair on the same seeded inputs, and the convention itself: the compiled twin a subclass of
the readable one, one signature, the same refusals.
"""

from __future__ import annotations

import inspect
from pathlib import Path

import numpy as np
import pytest

from fmu_sources.cores.twins import TWINS, Twins
from fmu_sources.dmp import quaternion as quat
from plant.robots import load_robot
from tests.unit.test_compiled_pose import random_model

ROOT = Path(__file__).resolve().parents[2]
TOL = 1e-12
BY_NAME = {t.name: t for t in TWINS}


def _close(a, b, what) -> None:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert np.all(np.abs(a - b) <= TOL * np.maximum(1.0, np.abs(b))), what


def _run_coupled_dmp(cls, rng, model):
    alpha_g = 20.0 if rng.integers(2) else None  # the goal filter on or off, a target given each step
    dmp = cls(model, integrator=str(rng.choice(["rk4", "euler"])), alpha_g=alpha_g)
    out, y = [], np.zeros(17)
    for _ in range(200):
        p = dmp.y + rng.normal(0.0, 0.02, 3)
        dmp.evaluate(p, y)
        out += [dmp.e.copy(), [dmp.tau_a], dmp.y_dot.copy(), dmp.y_ddot.copy(), y.copy()]
        target = model.goal + rng.normal(0.0, 0.01, 3)
        out += [[float(dmp.step(p, 1e-3, target))], dmp.state]
    return out


def _run_quaternion_dmp(cls, rng, _model):
    model = random_model(rng, "exponential")
    dmp = cls(model)
    canonical = model.canonical()
    x, out = float(canonical.start), []
    for _ in range(200):
        q_m = quat.multiply(quat.exp(tuple(rng.normal(0.0, 0.05, 3))), dmp.q_r)
        dmp.measure(q_m)
        dmp.rates(model.tau)
        out += [dmp.q_r, dmp.eta, dmp.omega_r]
        x = canonical.advance(x, 1e-3)
        dmp.step(q_m, 1e-3, x, float(canonical.gating(x)))
        out.append(dmp.state)
    return out


def _run_law(cls, rng, _model):
    robot = load_robot("panda")
    law = cls(robot)
    q0 = robot.q_home
    out = []
    for _ in range(20):
        q = q0 + rng.normal(0.0, 0.1, q0.size)
        law.update(q, rng.normal(0.0, 0.3, q0.size))
        y = rng.normal([0.3, 0.0, 0.5], 0.05)
        out.append(law.torque(y, rng.normal(0.0, 0.1, 3), rng.normal(0.0, 0.1, 3)).copy())
    return out


def _run_arm(cls, rng, _model):
    out = []
    for robot in ("cartesian3", "panda"):
        arm = cls(robot, {"viscous_friction": rng.uniform(0.0, 1.0)})
        n, y = arm.n, np.zeros(3 * arm.n + 7)
        for _ in range(20):
            u = np.concatenate([rng.normal(0.0, 1.0, n), rng.normal(0.0, 5.0, 3), rng.normal(0.0, 0.5, 3)])
            arm.step(0.0, 2e-3, u)
            arm.outputs(0.0, u, y)
            out += [arm.get_state(), y.copy()]
    return out


def _run_disturbance(cls, rng, _model):
    src = cls(
        {
            "sine_F0": rng.normal(0.0, 1.0, 3),
            "sine_A": rng.normal(0.0, 1.0, 3),
            "sine_omega": rng.uniform(0.0, 5.0),
            "pulse_F": rng.normal(0.0, 30.0, 3),
            "pulse_on": 0.2,
            "hand_stiffness": 500.0,
            "hand_on": 0.3,
            "hand_off": 0.7,
            "wall_stiffness": 1000.0,
            "wall_point": [0.0, 0.0, -0.05],
            "moment_M0": rng.normal(0.0, 1.0, 3),
            "moment_on": 0.5,
        }
    )
    y, out = np.zeros(6), []
    for t in np.linspace(0.0, 1.0, 101):
        u = np.concatenate([rng.normal(0.0, 0.05, 3), rng.normal(0.0, 0.1, 3)])
        src.outputs(float(t), u, y)
        src.step(float(t), 0.01, u)
        out += [y.copy(), src.get_state()]
    return out


DRIVERS = {
    "coupled DMP (eqs. 3, 4, 8, 9)": _run_coupled_dmp,
    "quaternion DMP pair (Ude et al. 2014, coupled like eq. 9)": _run_quaternion_dmp,
    "Jacobian-transpose PD (Sec. V)": _run_law,
    "inverse-dynamics impedance (eq. 10)": _run_law,
    "arm: RK4 sub-steps, friction, end stops, ABA": _run_arm,
    "disturbance: the terms' force and moment": _run_disturbance,
}

#: a constructor call each twin refuses, with the message both give
BAD = {
    "coupled DMP (eqs. 3, 4, 8, 9)": (lambda cls, model: cls(model, integrator="heun"), "integrator"),
    "quaternion DMP pair (Ude et al. 2014, coupled like eq. 9)": (
        lambda cls, model: cls(random_model(np.random.default_rng(0), "exponential"), alpha_g=-1.0),
        "alpha_g",
    ),
    "Jacobian-transpose PD (Sec. V)": (lambda cls, model: cls(load_robot("panda"), K_p=[1.0, -2.0, 1.0]), "K_p"),
    "inverse-dynamics impedance (eq. 10)": (lambda cls, model: cls(load_robot("panda"), D_o=-1.0), "D_o"),
    "arm: RK4 sub-steps, friction, end stops, ABA": (lambda cls, model: cls("panda", {"h_max": -1.0}), "h_max"),
    "disturbance: the terms' force and moment": (lambda cls, model: cls({"hand_on": 2.0, "hand_off": 1.0}), "hand_off"),
}


def test_every_twin_has_a_driver_and_a_refusal():
    assert set(DRIVERS) == set(BY_NAME) == set(BAD)


@pytest.mark.parametrize("twins", TWINS, ids=lambda t: t.name)
@pytest.mark.parametrize("seed", range(3))
def test_both_twins_give_the_same_numbers_on_the_same_inputs(twins: Twins, seed, bio_model):
    runs = [
        DRIVERS[twins.name](cls, np.random.default_rng(seed), bio_model) for cls in (twins.readable, twins.compiled)
    ]
    assert len(runs[0]) == len(runs[1]) > 0
    for k, (readable, compiled) in enumerate(zip(*runs)):
        _close(compiled, readable, (twins.name, k))


@pytest.mark.parametrize("twins", TWINS, ids=lambda t: t.name)
def test_the_twins_refuse_the_same_arguments_with_the_same_message(twins: Twins, bio_model):
    build, name = BAD[twins.name]
    messages = []
    for cls in (twins.readable, twins.compiled):
        with pytest.raises(ValueError, match=name) as refused:
            build(cls, bio_model)
        messages.append(str(refused.value))
    assert messages[0] == messages[1]


@pytest.mark.parametrize("twins", TWINS, ids=lambda t: t.name)
def test_the_convention(twins: Twins):
    """The compiled twin subclasses the readable one, keeps its constructor (validation inherited) and
    overrides its per-step methods with the same signatures; the C files exist."""
    readable, compiled = twins.readable, twins.compiled
    assert issubclass(compiled, readable), f"{twins.name}: {compiled.__name__} is a sibling of {readable.__name__}"
    assert "__init__" not in compiled.__dict__, f"{compiled.__name__} has a constructor of its own"
    for method in twins.per_step:
        assert getattr(compiled, method) is not getattr(readable, method), f"{compiled.__name__} keeps {method}"
        ours, spec = inspect.signature(getattr(compiled, method)), inspect.signature(getattr(readable, method))
        assert ours == spec, (twins.name, method, ours, spec)
    test = (ROOT / twins.c_test).read_text()
    for path in twins.c_files:  # the C exists and its test compiles it
        assert (ROOT / path).is_file() and Path(path).name in test, (path, twins.c_test)


def test_the_convention_check_fails_on_a_sibling():
    """Two unrelated classes of one constructor are not twins of the convention."""

    class Spec:
        def __init__(self, a: float) -> None:
            self.a = a

        def step(self, h: float) -> None:
            pass

    class Fast:
        def __init__(self, a: float) -> None:
            self.a = a

        def step(self, h: float) -> None:
            pass

    with pytest.raises(AssertionError, match="is a sibling"):
        test_the_convention(Twins("made up", Spec, Fast, (), ("step",), "tests/unit/test_twins.py"))
