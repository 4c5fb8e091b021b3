"""The goal as an input (docs/dmp-library.md: Goal input): the goal filter, its integration, the
motion when the goal moves, goal_input = false, the built FMU in fmpy, the master's events and
``dmp-cosim run panda-moving-goal`` (its goal moved by the goal source GoalStep, tests/fmus/test_goal_source.py).

The goal filter is tau_a dg_f/dt = alpha_g (g - g_f) (Ijspeert et al. 2013, Sec. 3.2), integrated
with the DMPs (``fmu_sources.dmp.coupled``).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from co_sim.simulation.fmu_instance import FmuInstance
from co_sim.simulation.inprocess import simulate_in_process
from co_sim.simulation.master import Master
from co_sim.simulation.metrics import goal_schedule
from co_sim.simulation.scenario_run import run_scenario
from co_sim.simulation.scenarios import load_scenario, run_scheme
from co_sim.simulation.system import load_system
from fmu_sources.cores.coupled_dmp import ReferenceGenerator
from fmu_sources.dmp.coupled import CoupledDmp
from fmu_sources.dmp.demonstration import minimum_jerk
from fmu_sources.dmp.formulation import drive_coefficients, goal_coefficients
from tests.fmu_fixtures import FMU_DIR, H, build_all

P0 = np.array([0.0, -0.2, -0.2])
G0 = np.array([0.4, 0.2, 0.2])
TAU = 4.0
SCENARIO = "panda-moving-goal"
NEW_GOAL = np.array([0.41, -0.013, 0.468])  # the scenario's goal from t = 2 s: p0 + 0.6 (g - p0)
#: panda-moving-goal written with an [[events]] entry instead of its goal source (the master's events)
EVENT_FORM = """extends = "system-panda.toml"
[[events]]
time = 2.0
set = { "Controller.g" = [0.41, -0.013, 0.468] }
[schemes.moving-goal]
"Controller.goal_input" = true
[schemes.fixed-goal]
"Controller.goal_input" = false
"""


def event_form(tmp_path):
    """The event form of panda-moving-goal, loaded from a file in ``tmp_path``."""
    path = tmp_path / "moving-goal-by-event.toml"
    path.write_text(EVENT_FORM)
    return load_scenario(str(path))


@pytest.fixture(scope="module")
def fmu_paths():
    return build_all()


# ---- the goal in the drive, and the integration of the goal filter ------------------------------
@pytest.mark.parametrize("formulation", ["bio", "classic"])
def test_goal_coefficients_are_the_drive_coefficients_at_any_goal(formulation):
    y0 = np.array([0.1, -0.3, 0.0])
    a_g, b_0, b_g = goal_coefficients(formulation, 1600.0)
    for g in (np.array([0.4, 0.2, 0.2]), np.array([-1.0, 3.0, 0.0])):
        a, b = drive_coefficients(formulation, g, y0, 1600.0)
        np.testing.assert_array_equal(a, a_g * (g - y0))
        np.testing.assert_array_equal(b, b_0 + b_g * (g - y0))


def _reference(formulation: str = "bio", integrator: str = "rk4", **extra) -> ReferenceGenerator:
    params = {"g": G0, "tau_dmp": TAU, "formulation": formulation, "integrator": integrator, "goal_input": True}
    return ReferenceGenerator({**params, **extra})


def _naive(dmp: CoupledDmp, integrator: str):
    """One step of (3), (8), (9) and the goal filter (G), written out stage by stage."""
    m = dmp.model
    canonical, kernels = m.canonical(), m.kernels()
    a_g, b_0, b_g = goal_coefficients(m.formulation, m.k)
    span = dmp.span_weights

    def drive(x: float, g: np.ndarray) -> np.ndarray:
        u = canonical.gating(x)
        s = g - m.start
        phi = kernels.normalized_sum(np.array([x]), m.weights if span is None else span)[0]
        if span is not None:
            phi = phi * s
        return m.k * g + u * a_g * s + (b_0 + b_g * s) * u * phi

    def rates(X, g, x, p, target):
        yd, y, zd, z = X
        c = drive(x, g)
        dX = np.array([zd, z, c - m.k * yd - m.d * zd, c - m.k * y - m.d * z - dmp.k_c * (p - y)])
        return dX, dmp.alpha_g * (target - g)

    def step(X, g, x, p, target, delta):
        if integrator == "euler":
            dX, dg = rates(X, g, x, p, target)
            return X + delta * dX, g + delta * dg, canonical.euler_step(x, delta)[0]
        x_mid, x_end = canonical.advance(x, 0.5 * delta), canonical.advance(x, delta)
        k1, l1 = rates(X, g, x, p, target)
        k2, l2 = rates(X + 0.5 * delta * k1, g + 0.5 * delta * l1, x_mid, p, target)
        k3, l3 = rates(X + 0.5 * delta * k2, g + 0.5 * delta * l2, x_mid, p, target)
        k4, l4 = rates(X + delta * k3, g + delta * l3, x_end, p, target)
        X1 = X + delta / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        return X1, g + delta / 6.0 * (l1 + 2 * l2 + 2 * l3 + l4), x_end

    return step


@pytest.mark.parametrize("integrator", ["rk4", "euler"])
@pytest.mark.parametrize("formulation", ["bio", "classic"])
def test_goal_filter_steps_are_rk4_and_euler_of_the_extended_system(formulation, integrator):
    """The stage-polynomial step with the per-stage drive columns is RK4 (or Euler) of (3), (8), (9), (G)
    with the goal moving, p lagging (coupling on) and the phase stop acting (tau_a from the error)."""
    ref = _reference(formulation, integrator)
    u = np.concatenate([P0, G0])
    y = np.zeros(17)
    ref.outputs(0.0, u, y)
    ref.step(0.0, H, u)  # the latch
    dmp = ref.dmp
    naive = _naive(dmp, integrator)
    X, g, x = dmp.state[:12].reshape(4, 3).copy(), dmp.g_f.copy(), dmp.phase
    target = P0 + 0.7 * (G0 - P0) + np.array([0.0, 0.05, -0.03])
    u[3:6] = target
    worst = 0.0
    for k in range(1, 1500):
        p = X[1] - np.array([0.02, 0.0, 0.01]) * math.sin(k * H)  # a lagging robot
        u[0:3] = p
        ref.outputs(k * H, u, y)
        delta = H / dmp.tau_a
        ref.step(k * H, H, u)
        X, g, x = naive(X, g, x, p, target, delta)
        worst = max(worst, np.abs(dmp.state[:12] - X.reshape(-1)).max(), np.abs(dmp.g_f - g).max())
        assert dmp.phase == pytest.approx(x, rel=1e-13, abs=1e-300)
    assert worst < 1e-11
    assert np.abs(dmp.g_f - G0).max() > 0.05  # the goal moved


@pytest.mark.parametrize("integrator", ["rk4", "euler"])
@pytest.mark.parametrize("formulation", ["bio", "classic"])
def test_a_still_goal_input_gives_the_fixed_goal_motion(formulation, integrator):
    """goal_input = true with g never moving: the fixed-goal motion up to rounding."""
    fixed, moving = _reference(formulation, integrator, goal_input=False), _reference(formulation, integrator)
    u, y1, y2 = np.concatenate([P0, G0]), np.zeros(17), np.zeros(17)
    worst = 0.0
    for k in range(4000):
        fixed.outputs(k * H, u, y1)
        moving.outputs(k * H, u, y2)
        worst = max(worst, np.abs(y1 - y2).max())
        fixed.step(k * H, H, u)
        moving.step(k * H, H, u)
        u[0:3] = y1[0:3] + 1e-3 * math.sin(3 * k * H)
    assert worst < 1e-11


def test_the_goal_filter_converges_at_its_rate_and_holds_while_the_phase_stops():
    """g_f - g = (g_f0 - g) exp(-alpha_g t / tau) with tau_a = tau (no error); with the robot held
    (|e| >> c_sig, tau_a huge) the goal is held with the phase: one scaled time for the whole DMP."""
    ref = _reference(alpha_g=10.0, coupling=False)  # conventional: e = p - y_d, zero for p = y_d
    u, y = np.concatenate([P0, G0]), np.zeros(17)
    ref.outputs(0.0, u, y)
    ref.step(0.0, H, u)
    u[3:6] = NEW = P0 + 0.5 * (G0 - P0)
    for k in range(1, 1001):
        u[0:3] = ref.dmp.y_d
        ref.outputs(k * H, u, y)
        ref.step(k * H, H, u)
    expected = NEW + (G0 - NEW) * math.exp(-10.0 * 1.0 / TAU)
    np.testing.assert_allclose(ref.dmp.g_f, expected, rtol=0.0, atol=1e-12)
    held = ref.dmp.g_f.copy()
    u[0:3] = ref.dmp.y_d + 0.3  # far from the reference: the phase stops
    for k in range(1001, 1501):
        ref.outputs(k * H, u, y)
        ref.step(k * H, H, u)
    assert ref.dmp.tau_a > 1e30
    np.testing.assert_allclose(ref.dmp.g_f, held, rtol=0.0, atol=1e-20)


# ---- the motion when the goal moves (ideal tracking p = y) ----------------------------------------
def _move(fraction: float, at: float, formulation: str = "bio", steps: int = int(3 * TAU / H), **extra):
    """y, y_dot, y_ddot rows of a run with p = y, the goal moved at ``at`` to p0 + fraction (g - p0)."""
    ref = _reference(formulation, **extra)
    u, y = np.concatenate([P0, G0]), np.zeros(17)
    new = P0 + fraction * (G0 - P0)
    rows = np.zeros((steps, 9))
    for k in range(steps):
        if k * H >= at:
            u[3:6] = new
        ref.outputs(k * H, u, y)
        rows[k] = y[0:9]
        u[0:3] = y[0:3]
        ref.step(k * H, H, u)
    return rows, new


def test_y_and_y_dot_stay_continuous_when_the_goal_jumps():
    """At the switch the increments per step of y, y_dot and y_ddot stay those of the steady motion:
    g enters only the acceleration, through the filtered g_f. Without the filter (alpha_g = 4000: one step) the
    acceleration jumps (the check can fail)."""
    still, _ = _move(1.0, math.inf)
    moved, _ = _move(0.6, TAU / 2)
    raw, _ = _move(0.6, TAU / 2, alpha_g=4000.0)  # a filter of one step: practically none
    k = int(TAU / 2 / H)
    window = slice(k - 3, k + 4)
    steady = np.abs(np.diff(still, axis=0)).max(axis=0)  # per column over the whole unmoved run
    jumps = np.abs(np.diff(moved, axis=0))[window].max(axis=0)
    assert np.all(jumps[0:3] <= 1.01 * steady[0:3])  # y: no jump (measured 1.0)
    assert np.all(jumps[3:6] <= 2.0 * steady[3:6])  # y_dot: no jump (measured 1.8, the new deceleration)
    raw_jumps = np.abs(np.diff(raw, axis=0))[window].max(axis=0)
    assert jumps[6:9].max() < 0.05 * raw_jumps[6:9].max()  # the filter keeps y_ddot continuous too (0.016)
    assert raw_jumps[6:9].max() > 100 * steady[6:9].max()  # 410: a jump of the acceleration


@pytest.mark.parametrize("formulation", ["bio", "classic"])
@pytest.mark.parametrize("fraction", [0.6, 0.8])
@pytest.mark.parametrize("at", [0.2 * TAU, 0.5 * TAU])
def test_a_goal_moved_closer_is_reached_without_overshoot(formulation, fraction, at):
    """Moved at mid-motion (and earlier) to 60 % or 80 % of the way: y never crosses the new goal
    (per axis, beyond 1e-4 of the span: the fit of the synthetic motion) and converges to it."""
    rows, new = _move(fraction, at, formulation)
    span = np.abs(new - P0)
    direction = np.sign(new - P0)
    overshoot = ((rows[:, 0:3] - new) * direction).max(axis=0)
    assert np.all(overshoot < 1e-4 * span), overshoot
    np.testing.assert_allclose(rows[-1, 0:3], new, rtol=0.0, atol=1e-5 * span.max())
    assert np.abs(rows[-1, 3:6]).max() < 1e-5


def test_a_demonstration_under_bio_keeps_its_forcing_and_can_overshoot(tmp_path):
    """demo_file under bio: the learned weights stay, the forcing term keeps its size (Hoffmann
    2009), so a goal moved to 60 % at mid-motion is overshot (what docs/dmp-library.md states)."""
    demo = minimum_jerk(np.zeros(3), np.array([0.3, 0.25, 0.1]), 2.0, samples=801)
    path = tmp_path / "demo.csv"
    lines = [f"{t},{x},{y},{z}" for t, (x, y, z) in zip(demo.t.tolist(), demo.y.tolist())]
    path.write_text("t,x,y,z\n" + "\n".join(lines) + "\n")
    rows, new = _move(0.6, TAU / 2, demo_file=str(path))
    overshoot = ((rows[:, 0:3] - new) * np.sign(new - P0)).max(axis=0)
    assert overshoot.max() > 0.01  # m
    np.testing.assert_allclose(rows[-1, 0:3], new, atol=1e-4)  # it still ends at the new goal


# ---- goal_input = false, the state -------------------------------------------------------------------
def test_goal_input_false_reads_g_until_the_latch_then_ignores_it_with_one_warning():
    messages = []
    plain = ReferenceGenerator({"g": G0})
    watched = ReferenceGenerator({"g": np.zeros(3)})  # the goal comes from the input
    watched.warn = messages.append
    y1, y2 = np.zeros(17), np.zeros(17)
    for k in range(3000):
        p = P0 if k == 0 else y1[0:3] + 1e-4
        u = np.concatenate([p, G0 if k < 10 else G0 + 0.1 * k])  # moved after the latch, again and again
        plain.outputs(k * H, p.copy(), y1)
        watched.outputs(k * H, u, y2)
        assert np.array_equal(y1, y2)
        plain.step(k * H, H, p.copy())
        watched.step(k * H, H, u)
    assert len(messages) == 1 and "ignored" in messages[0] and "goal_input" in messages[0]


def test_the_goal_filter_state_round_trips_bit_exactly():
    ref = _reference()
    u, y = np.concatenate([P0, G0]), np.zeros(17)
    for k in range(1500):
        u[3:6] = G0 if k < 1000 else P0 + 0.6 * (G0 - P0)
        ref.outputs(k * H, u, y)
        ref.step(k * H, H, u)
        u[0:3] = y[0:3] + 1e-3
    saved = ref.get_state()

    def run(core):
        rows = np.zeros((300, 17))
        v = u.copy()
        for k in range(300):
            core.outputs(k * H, v, rows[k])
            core.step(k * H, H, v)
        return rows

    first = run(ref)
    again = _reference()
    again.set_state(saved)
    np.testing.assert_array_equal(run(again), first)


# ---- the built FMU in fmpy ------------------------------------------------------------------------
@pytest.mark.parametrize("goal_input", [True, False])
def test_the_coupled_dmp_fmu_follows_its_goal_input_like_the_core(fmu_paths, goal_input):
    """g set through fmpy mid-run: the FMU equals the core; with goal_input false it is ignored
    (the outputs equal a run where g never moved) and the FMU logs one warning."""
    steps, switch = 10000, 2000
    new = P0 + 0.6 * (G0 - P0)
    inst = FmuInstance(fmu_paths["CoupledDmp"], "goal", logging=True)
    core = ReferenceGenerator({"g": G0, "goal_input": goal_input})
    still = ReferenceGenerator({"g": G0})
    try:
        inst.initialize({"g": G0.tolist(), "goal_input": goal_input})
        p_port, g_port = inst.port("p[1..3]"), inst.port("g[1..3]")
        outputs = inst.port("y", "y_dot", "y_ddot", "y_d", "e", "s", "tau_a")
        out, ref, ref_still = np.zeros((steps, 17)), np.zeros((steps, 17)), np.zeros((steps, 17))
        p = P0.copy()
        for k in range(steps):
            goal = G0 if k < switch else new
            if k == switch:
                g_port.set(goal)
            p_port.set(p)
            out[k] = outputs.get()
            u = np.concatenate([p, goal])
            core.outputs(k * H, u, ref[k])
            still.outputs(k * H, p.copy(), ref_still[k])
            inst.step(H)
            core.step(k * H, H, u)
            still.step(k * H, H, p.copy())
            p = out[k, 0:3] + 2e-4
        warnings = [m for m in inst.messages if "ignored" in m]
    finally:
        inst.free()
    assert np.abs(out - ref).max() < 1e-12
    if goal_input:
        np.testing.assert_allclose(out[-1, 9:12], new, atol=1e-5)  # y_d at the moved goal
        assert not warnings
    else:
        np.testing.assert_array_equal(out, ref_still)
        assert len(warnings) == 1


# ---- the master, its events, the scenario and the figure ----------------------------------------------
def test_events_are_checked_strictly(tmp_path):
    base = 'extends = "system-panda.toml"\n'
    cases = {
        'time = 2.0\nset = { "Controller.nope" = 1.0 }': "has no input 'nope'",
        'time = 2.0\nset = { "Controller.q" = 0.0 }': "fed by a connection",
        'time = 2.0\nset = { "Controller.K_p" = 1.0 }': "has no input 'K_p'",
        'time = 99.0\nset = { "Controller.g" = [0.4, 0.0, 0.4] }': "time must be a number of seconds from 0",
        'time = 2.0\nset = { "Controller.g" = [0.4, 0.0] }': "Controller.g",
        'time = 2.0\nset = { "Controller.g" = [0.4, 0.0, "x"] }': "Controller.g",
        'time = 2.0\nwhen = 3\nset = { "Controller.g" = 0.4 }': "unknown key 'when'",
        'set = { "Controller.g" = 0.4 }': "needs both time",
        'time = 2.0\nset = { "Nobody.g" = 0.4 }': "no component 'Nobody'",
    }
    for body, message in cases.items():
        path = tmp_path / "bad.toml"
        path.write_text(base + "[[events]]\n" + body + "\n")
        with pytest.raises(ValueError, match="events\\[0\\]") as err:
            load_scenario(str(path))
        assert message in str(err.value), (body, str(err.value))


def test_the_fixed_goal_scheme_is_the_plain_system_bit_for_bit(fmu_paths):
    """goal_input = false ignores the goal's move: the run equals system-panda's without it, bit for
    bit (in every column of system-panda; the scenario also records its goal source Goal.g)."""
    scenario = load_scenario(SCENARIO)
    short = dataclasses.replace(scenario.scheme_system("fixed-goal"), stop_time=3.0)
    plain = dataclasses.replace(load_system(scenario_path_of("system-panda")), stop_time=3.0)
    with Master(short, FMU_DIR) as master:
        fixed = master.run()
        controller = next(n for n in master.nodes if n.name == "Controller")
        warned = [m for m in controller.instance.messages if "ignored" in m]
    with Master(plain, FMU_DIR) as master:
        reference = master.run()
    assert set(fixed.names) - set(reference.names) == {f"Goal.g[{i}]" for i in (1, 2, 3)} | {
        f"Goal.g_o[{i}]" for i in (1, 2, 3, 4)
    }
    for name in reference.names:
        np.testing.assert_array_equal(fixed[name], reference[name], err_msg=name)
    assert len(warned) == 1


def scenario_path_of(name: str):
    from co_sim.simulation.scenarios import scenario_path

    return scenario_path(name)


def test_the_master_applies_the_event_as_the_in_process_runner_does(fmu_paths, tmp_path):
    system = dataclasses.replace(event_form(tmp_path).scheme_system("moving-goal"), stop_time=3.0)
    with Master(system, FMU_DIR) as master:
        r = master.run()
    ref = simulate_in_process(system)
    assert np.abs(r.data - ref.data).max() < 1e-9
    k = int(round(2.0 / system.step_size))  # the goal moved at t = 2 s: the same until then
    plain = dataclasses.replace(system, events=())
    with Master(plain, FMU_DIR) as master:
        before = master.run()
    np.testing.assert_array_equal(r.data[: k + 1], before.data[: k + 1])
    assert not np.array_equal(r.data[k + 2], before.data[k + 2])


def test_run_panda_moving_goal_reaches_the_moved_goal_and_draws_it(fmu_paths, tmp_path):
    """``dmp-cosim run panda-moving-goal``: the moving-goal scheme ends at the new goal, its desired
    y_d never crosses it, the fixed-goal one ends at the first goal; the goal figure is written."""
    done = run_scenario(SCENARIO, out_dir=tmp_path / "out", fmu_dir=FMU_DIR, progress=False)
    moving, fixed = done["runs"]["moving-goal"], done["runs"]["fixed-goal"]
    p0 = moving["Arm.p"][0]
    assert np.linalg.norm(moving["Arm.p"][-1] - NEW_GOAL) < 1e-4
    first_goal = load_scenario(SCENARIO).system.component("Controller").parameters["g"]
    assert np.linalg.norm(fixed["Arm.p"][-1] - first_goal) < 1e-4
    over = ((moving["Controller.y_d"] - NEW_GOAL) * np.sign(NEW_GOAL - p0)).max(axis=0)
    assert np.all(over < 1e-4 * np.abs(NEW_GOAL - p0))
    assert done["schemes"]["moving-goal"]["final_distance_to_goal_m"] < 1e-4  # measured to the moved goal
    assert (tmp_path / "out" / f"{SCENARIO}-goal.png").is_file()
    times, goals = goal_schedule(load_scenario(SCENARIO).scheme_system("moving-goal"))
    np.testing.assert_array_equal(times, [0.0, 2.0])
    np.testing.assert_array_equal(goals[-1], NEW_GOAL)


def test_a_scenario_still_sets_the_goal_like_a_parameter(fmu_paths, tmp_path):
    """``parameters = { g = [...] }`` on the Controller (a goal other than the default) sets the goal
    input's start: the arm ends there, in the master and in the in-process runner alike."""
    path = tmp_path / "other-goal.toml"
    path.write_text('extends = "system-panda.toml"\n[components.Controller.parameters]\ng = [0.5, 0.0, 0.5]\n')
    scenario = load_scenario(str(path))
    r = run_scheme(scenario, "default", FMU_DIR)
    assert np.linalg.norm(r["Arm.p"][-1] - [0.5, 0.0, 0.5]) < 1e-4
    short = dataclasses.replace(scenario.system, stop_time=1.0)
    with Master(short, FMU_DIR) as master:
        np.testing.assert_allclose(master.run().data, simulate_in_process(short).data, rtol=0.0, atol=1e-9)


def test_an_exported_goal_reaches_the_fmu_in_an_ssp_host_and_in_the_system_fmu(fmu_paths, tmp_path):
    """The goal, an input, travels as a start value: the SSP parameter set (libcosim applies it) and
    the system FMU's input Controller.g (fmpy's container), both with a goal other than the default."""
    from fmpy import simulate_fmu

    from co_sim.cli import main
    from tests.hosts.test_interop import run_libcosim

    goal = [0.3, 0.1, 0.25]
    ssp, system_fmu = tmp_path / "goal.ssp", tmp_path / "goal.fmu"
    where = ["paper-bounded", "--set", f"Controller.g={goal}", "--fmu-dir", str(FMU_DIR)]
    assert main(["export-ssp", *where, "--out", str(ssp)]) == 0
    np.testing.assert_allclose(run_libcosim(ssp, stop_time=8.0)["Controller.y_d"][-1], goal, atol=1e-5)
    assert main(["export-fmu", *where, "--out", str(system_fmu)]) == 0
    names = [f"Controller.y_d[{i}]" for i in (1, 2, 3)]
    row = simulate_fmu(str(system_fmu), stop_time=8.0, output_interval=0.01, output=names)[-1]
    np.testing.assert_allclose([row[name] for name in names], goal, atol=1e-5)


def test_a_scenario_with_events_is_not_exported(fmu_paths, tmp_path):
    """[[events]] stay a feature of ``dmp-cosim run``; SSP and a system FMU need the goal source."""
    from co_sim.cli import main

    scenario = tmp_path / "events" / "moving-goal-by-event.toml"
    scenario.parent.mkdir()
    scenario.write_text(EVENT_FORM)
    out = tmp_path / "out"
    assert main(["export-ssp", str(scenario), "--out", str(out / "x.ssp")]) == 2
    assert main(["export-fmu", str(scenario), "--out", str(out / "x.fmu")]) == 2
    assert not out.exists() or not list(out.iterdir())
