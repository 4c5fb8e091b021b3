"""The goal orientation as an input (docs/dmp-library.md: Goal input, the orientation): the goal filter on the
sphere, the motion when g_o moves, goal_input = false, the state, the built controller FMU in fmpy, the master.

The filter (``fmu_sources.dmp.quaternion``): tau_a dg_f/dt = 1/2 (alpha_g 2 log(g_in g_f^-1)) * g_f, in the
scaled time of the position's filter tau_a dg_f/dt = alpha_g (g - g_f), solved exactly over a step,
g_f <- exp((1 - exp(-alpha_g delta)) log(g_in g_f^-1)) * g_f, delta = dt / tau_a; g_in = g_o * q_0.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from co_sim.export.crosscheck import q_signal
from fmu_sources.cores.controller import ControllerCore
from fmu_sources.cores.orientation_reference import ORIENTATION_STATE_SIZE, OrientationReference
from fmu_sources.dmp import quaternion as quat
from tests.fmu_fixtures import FMU_DIR, H, build_all

TAU = 4.0
START = quat.normalise((0.2, 0.9, -0.1, 0.3))  # q_0: any orientation
ROTATIONS = {"about z": (0.0, 0.0, 1.0), "skew": (0.8, -1.2, 1.5)}  # rotation vectors from q_0 to the first goal
PANDA_Q0 = [0.1286, -1.2398, 0.153, -2.9475, 0.1461, 1.7099, 0.9437]  # the Sec. V scenarios' start


def angle(a, b) -> float:
    """|2 log(a b^-1)|: the angle (rad) between two orientations."""
    return float(np.linalg.norm(quat.rotation_vector(a, b)))


def turn(rotation, fraction: float = 1.0) -> tuple:
    """g_o = exp(fraction rotation / 2): the rotation by ``fraction`` of the rotation vector ``rotation``."""
    return quat.exp(tuple(0.5 * fraction * r for r in rotation))


def pose_reference(alpha_g: float | None = 40.0, demo_file: str = "") -> OrientationReference:
    return OrientationReference(quat.IDENTITY, 0.1, True, TAU, 1600.0, 80.0, 4.0, "exponential", 30, demo_file, alpha_g)


def move(rotation, fraction: float, at: float, alpha_g: float = 40.0, steps: int = int(3 * TAU / H)):
    """q_r, omega_r, omega_r_dot rows of the pose reference with ideal tracking (q_m = q_r), tau_a = tau and
    the phase of eq. (3), started at q_0 = START towards turn(rotation), g_o moved at ``at`` to turn(rotation,
    fraction)."""
    pose = pose_reference(alpha_g)
    first, new = turn(rotation), turn(rotation, fraction)
    pose.place(START, first)
    ori, x = pose.dmp, 1.0
    rows = np.zeros((steps, 10))
    for k in range(steps):
        pose.follow(first if k * H < at else new)
        ori.measure(ori.q_r)
        ori.rates(TAU)
        rows[k] = (*ori.q_r, *ori.omega_r, *ori.omega_r_dot)
        x *= math.exp(-4.0 * H / TAU)
        ori.step(ori.q_r, H / TAU, x, x)
    return rows, quat.multiply(new, START)


# ---- the goal filter and the forcing term ---------------------------------------------------------------
def test_the_goal_filter_runs_in_the_scaled_time_and_the_forcing_is_the_one_learned_for_g_f():
    """Per step the angle from g_f to the target decays by exp(-alpha_g dt / tau_a) (a stopped phase, tau_a large,
    holds the goal too), g_f stays on the geodesic; the forcing term is u phi 2 log(g_f q_0^-1) with the weights
    per radian: the forcing of the slerp learned anew for g_f (to 1e-9 of its size)."""
    pose = pose_reference(alpha_g=10.0)
    pose.place(START, quat.IDENTITY)
    target_rel = turn(ROTATIONS["skew"])
    pose.follow(target_rel)
    ori = pose.dmp
    target = quat.multiply(target_rel, START)
    total = angle(target, START)
    x = 1.0
    for tau_a in [TAU] * 400 + [1e6 * TAU] * 100:
        before = angle(target, ori.goal)
        x *= math.exp(-4.0 * H / tau_a)
        ori.step(ori.q_r, H / tau_a, x, x)
        assert angle(target, ori.goal) == pytest.approx(before * math.exp(-10.0 * H / tau_a), rel=1e-9)
        assert angle(target, ori.goal) + angle(ori.goal, START) == pytest.approx(total, abs=1e-12)  # geodesic
    assert angle(target, ori.goal) == pytest.approx(total * math.exp(-10.0 * 400 * H / TAU - 10.0 * 100 * H / 4e6))
    g_f_rel = quat.multiply(ori.goal, quat.conjugate(START))
    learned = pose._learn_slerp(g_f_rel)  # the synthetic slerp to g_f, learned at q_0 = identity
    expected = learned.forcing([x])[0]
    np.testing.assert_allclose(ori.f, expected, rtol=0.0, atol=1e-9 * np.abs(expected).max())


def test_one_step_uses_the_goal_at_its_start_then_the_filtered_goal_at_its_end():
    """One velocity-Verlet step of the virtual DMP with the filter, written out: eta_h = eta + delta/2 F(q, eta,
    f0, g_f0), q1 = exp(delta/2 eta_h) q, eta1 = (eta_h + delta/2 (k 2 log(g_f1 q1^-1) + f1 - k e_o(q1))) /
    (1 + delta/2 d), g_f1 the exact filter step, f = u phi 2 log(g_f q_0^-1)."""
    pose = pose_reference(alpha_g=40.0)
    pose.place(START, turn(ROTATIONS["skew"], 0.5))
    ori = pose.dmp
    x = 1.0
    for _ in range(300):  # under way
        x *= math.exp(-4.0 * H / TAU)
        ori.measure(ori.q_r)
        ori.step(ori.q_r, H / TAU, x, x)
    pose.follow(turn(ROTATIONS["skew"]))
    q_m = quat.multiply(quat.exp((0.01, -0.02, 0.005)), ori.q_r)  # the hand off q_r: the coupling acts
    delta, k, d = 0.02, 1600.0, 80.0
    x1 = x * math.exp(-4.0 * delta)
    q, eta, f0, g0, target = ori.q_r, np.array(ori.eta), np.array(ori.f), ori.goal, ori.goal_target
    fraction = 1.0 - math.exp(-40.0 * delta)
    g1 = quat.multiply(quat.exp(tuple(fraction * c for c in quat.log(quat.multiply(target, quat.conjugate(g0))))), g0)
    uphi = ori.span_weights[0] @ pose.dmp.model.kernels().activations(np.array([x1]))[0]
    uphi *= x1 / pose.dmp.model.kernels().activations(np.array([x1]))[0].sum()  # u(x) = x (exponential clock)
    f1 = uphi * np.array(quat.rotation_vector(g1, START))
    rv = lambda a, b: np.array(quat.rotation_vector(a, b))  # noqa: E731
    eta_h = eta + delta / 2 * (k * rv(g0, q) - d * eta + f0 - k * rv(q_m, q))
    q1 = quat.normalise(quat.multiply(quat.exp(tuple(delta / 2 * eta_h)), q))
    eta1 = (eta_h + delta / 2 * (k * rv(g1, q1) + f1 - k * rv(q_m, q1))) / (1.0 + delta / 2 * d)
    ori.step(q_m, delta, x1, x1)
    assert angle(ori.goal, g1) < 1e-13
    np.testing.assert_allclose(ori.f, f1, rtol=0.0, atol=1e-9 * np.abs(f1).max())
    assert angle(ori.q_r, q1) < 1e-12
    np.testing.assert_allclose(ori.eta, eta1, rtol=0.0, atol=1e-9 * np.abs(eta1).max())


# ---- the motion when g_o moves (ideal tracking) -------------------------------------------------------------
def test_q_r_and_its_angular_velocity_stay_continuous_when_the_goal_orientation_jumps():
    """At the switch the increments per step of q_r, omega_r and omega_r_dot stay those of the steady motion: g_o
    enters only the angular acceleration, through the filtered g_f. Without the filter (alpha_g = 4000: one step)
    the angular acceleration jumps (the check can fail)."""
    rotation = ROTATIONS["skew"]
    still, _ = move(rotation, 1.0, math.inf)
    moved, _ = move(rotation, 0.6, TAU / 2)
    raw, _ = move(rotation, 0.6, TAU / 2, alpha_g=4000.0)
    k = int(TAU / 2 / H)
    window = slice(k - 3, k + 4)
    steady = np.abs(np.diff(still, axis=0)).max(axis=0)
    jumps = np.abs(np.diff(moved, axis=0))[window].max(axis=0)
    assert np.all(jumps[0:4] <= 1.01 * steady[0:4])  # q_r: no jump
    assert np.all(jumps[4:7] <= 2.0 * steady[4:7])  # omega_r: no jump (at most the new deceleration's)
    raw_jumps = np.abs(np.diff(raw, axis=0))[window].max(axis=0)
    assert jumps[7:10].max() < 0.05 * raw_jumps[7:10].max()  # the filter keeps omega_r_dot continuous too
    assert raw_jumps[7:10].max() > 100 * steady[7:10].max()  # a jump of the angular acceleration


@pytest.mark.parametrize("rotation", list(ROTATIONS))
@pytest.mark.parametrize(("fraction", "at"), [(0.4, 0.2 * TAU), (0.6, 0.2 * TAU), (0.6, 0.5 * TAU), (0.8, 0.5 * TAU)])
def test_a_goal_rotation_moved_closer_is_reached_without_overshoot(rotation, fraction, at):
    """The goal moved, still ahead of q_r, to 40 %, 60 % or 80 % of the rotation: the angle of q_r from q_0 never
    exceeds the new goal's angle by more than 1e-4 of it (measured 2.2e-5: the fit of the synthetic slerp, the
    same with the goal unmoved) and q_r converges to g_o * q_0 (within 1e-6 rad after 3 tau, at rest)."""
    rows, goal = move(ROTATIONS[rotation], fraction, at)
    new_angle = angle(goal, START)
    angles = np.array([angle(tuple(q), START) for q in rows[:, 0:4]])
    assert angles.max() - new_angle < 1e-4 * new_angle, angles.max() - new_angle
    assert angle(tuple(rows[-1, 0:4]), goal) < 1e-6
    assert np.abs(rows[-1, 4:7]).max() < 1e-6


def test_a_demonstrated_orientation_keeps_its_forcing_and_can_overshoot(tmp_path):
    """demo_file with qw,qx,qy,qz (a 0.5 rad turn): the learned weights stay (D_o = I), so placed to a 1 rad goal
    moved to 40 % early, the forcing term keeps its size and the new goal is overshot (measured 0.13 rad; what
    docs/dmp-library.md states), and still reached."""
    from fmu_sources import dmp

    rotation = ROTATIONS["about z"]
    slerp = quat.minimum_jerk_slerp(quat.IDENTITY, turn(rotation, 0.5), 2.0, 801)
    position = dmp.minimum_jerk([0.0, 0.0, 0.0], [0.1, 0.0, 0.0], 2.0, samples=801)
    path = tmp_path / "pose.csv"
    dmp.to_csv(dmp.from_arrays(position.t, position.y, q=slerp.q), path)
    pose = pose_reference(demo_file=str(path))
    first, new = turn(rotation), turn(rotation, 0.4)
    pose.place(START, first)
    ori, x, worst = pose.dmp, 1.0, 0.0
    for k in range(int(3 * TAU / H)):
        pose.follow(first if k * H < 0.2 * TAU else new)
        ori.measure(ori.q_r)
        worst = max(worst, angle(ori.q_r, START))
        x *= math.exp(-4.0 * H / TAU)
        ori.step(ori.q_r, H / TAU, x, x)
    assert worst - 0.4 > 0.1  # rad
    assert angle(ori.q_r, quat.multiply(new, START)) < 1e-6


# ---- the controller core: goal_input false, hold, the state --------------------------------------------------
def controller_rows(params: dict, goal_o, steps: int, watch: list | None = None, core=None) -> np.ndarray:
    """Outputs of a ControllerCore (panda) driven by the crosscheck's joint signal, the input g_o = goal_o(k)."""
    model, signal = q_signal("panda")
    core = core or ControllerCore(model, params)
    if watch is not None:
        core.reference.warn = watch.append
    g = np.array(core.reference.config.g)
    rows = np.zeros((steps, model.nq + 24))
    for k in range(steps):
        u = np.concatenate([signal(k * H), g, goal_o(k)])
        core.outputs(k * H, u, rows[k])
        core.step(k * H, H, u)
    return rows


@pytest.mark.parametrize("orientation", ["dmp", "hold"])
def test_goal_input_false_reads_g_o_until_the_latch_then_ignores_it_with_one_warning(orientation):
    """The g_o input, set before the first step, places the motion as the parameter does (bit for bit); a later
    change is ignored (the outputs equal a run where it never moved), with one warning under dmp; under hold the
    input is read but unused (no warning)."""
    g_o = turn(ROTATIONS["about z"], 0.3)
    params = {"orientation": orientation}
    reference = controller_rows({**params, "g_o": g_o}, lambda k: np.array(g_o), 1500)
    messages: list[str] = []
    moved = controller_rows(
        params, lambda k: np.array(g_o if k < 10 else turn((0.0, 0.4, 0.0), k / 1e3)), 1500, messages
    )
    np.testing.assert_array_equal(moved, reference)
    if orientation == "dmp":
        assert len(messages) == 1 and "g_o" in messages[0] and "goal_input" in messages[0]
    else:
        assert not messages


def test_the_controller_follows_g_o_online_and_its_state_round_trips_bit_exactly():
    """goal_input true: g_o moved after the latch moves q_r (the unmoved run differs only after the change); a
    state saved after the change restores the goal filter (g_f, q_0, g_o) bit for bit."""
    first, new = turn(ROTATIONS["skew"], 0.3), turn(ROTATIONS["skew"], 0.1)
    params = {"orientation": "dmp", "goal_input": True, "g_o": first}
    moved = controller_rows(params, lambda k: np.array(first if k < 300 else new), 600)
    still = controller_rows(params, lambda k: np.array(first), 600)
    np.testing.assert_array_equal(moved[:301], still[:301])
    assert not np.array_equal(moved[302], still[302])
    core = ControllerCore(q_signal("panda")[0], params)
    controller_rows({}, lambda k: np.array(first if k < 300 else new), 400, core=core)
    saved = core.get_state()
    assert len(saved) == len(ControllerCore("panda", {}).get_state()) + ORIENTATION_STATE_SIZE
    model, signal = q_signal("panda")
    g = np.array(core.reference.config.g)

    def run(c):
        rows = np.zeros((200, model.nq + 24))
        for k in range(400, 600):
            u = np.concatenate([signal(k * H), g, new])
            c.outputs(k * H, u, rows[k - 400])
            c.step(k * H, H, u)
        return rows

    again = ControllerCore(model, {"orientation": "dmp", "goal_input": True})  # built with another g_o
    again.set_state(saved)
    np.testing.assert_array_equal(run(again), run(core))


# ---- the built controller FMU in fmpy, the master -------------------------------------------------------------
@pytest.fixture(scope="module")
def fmu_paths():
    return build_all()


@pytest.mark.parametrize("goal_input", [True, False])
def test_the_controller_fmu_follows_its_g_o_input_like_the_core(fmu_paths, goal_input):
    """CoupledDmpController_panda, orientation = dmp, g_o set through fmpy mid-run: the FMU equals the core (to
    1e-9); with goal_input false the change is ignored (the outputs equal an unmoved run) and one warning logged."""
    from co_sim.simulation.fmu_instance import ExtractedFmu, FmuInstance

    model, signal = q_signal("panda")
    first, new = turn(ROTATIONS["about z"], 0.3), turn(ROTATIONS["about z"], 0.15)
    steps, switch = 1500, 500
    params = {"orientation": "dmp", "goal_input": goal_input}
    core = ControllerCore(model, params)
    fmu = ExtractedFmu(fmu_paths["CoupledDmpController_panda"])
    inst = FmuInstance(fmu, "pose-goal", logging=True)
    try:
        inst.initialize({**params, "g_o": list(first)})
        u_port, g_o_port = inst.port("q", "qd"), inst.port("g_o[1..4]")
        outputs = inst.port("tau[1..7]", "p", "v", "y", "y_d", "e", "s", "tau_a", "q_r", "e_o")
        out, ref = np.zeros((steps, model.nq + 24)), np.zeros((steps, model.nq + 24))
        g = np.array(core.reference.config.g)
        for k in range(steps):
            goal = first if k < switch else new
            if k == switch:
                g_o_port.set(np.array(goal))
            u = signal(k * H)
            u_port.set(u)
            out[k] = outputs.get()
            full = np.concatenate([u, g, goal])
            core.outputs(k * H, full, ref[k])
            inst.step(H)
            core.step(k * H, H, full)
        warnings = [m for m in inst.messages if "ignored" in m]
    finally:
        inst.free()
        fmu.cleanup()
    assert np.abs(out - ref).max() < 1e-9
    still = controller_rows(params, lambda k: np.array(first), steps)
    if goal_input:
        assert not warnings
        assert np.abs(out[switch + 2 :] - still[switch + 2 :]).max() > 1e-6
    else:
        assert np.abs(out - still).max() < 1e-9
        assert len(warnings) == 1


def test_the_master_sets_g_o_like_a_parameter_with_set_and_by_an_event(fmu_paths, tmp_path):
    """The goal orientation, an input, through the master: a scenario's ``parameters = {g_o = ...}`` (the same
    system as ``--set Controller.g_o=...``) sets its start; an ``[[events]]`` entry sets it at t = 2 s, so with
    goal_input true q_r ends at the moved goal, past it by at most 0.5 % (the run equals the in-process runner's)."""
    from co_sim.simulation.inprocess import simulate_in_process
    from co_sim.simulation.master import Master
    from co_sim.simulation.scenarios import load_scenario
    from co_sim.simulation.system import parse_assignment

    first, new = list(turn((0.0, 0.0, 0.3))), list(turn((0.0, 0.0, 0.15)))
    path = tmp_path / "pose-moving-goal.toml"
    path.write_text(
        'extends = "system-panda.toml"\n'
        "[components.Controller.parameters]\n"
        f'orientation = "dmp"\ngoal_input = true\ng_o = {first}\n'
        f'[[events]]\ntime = 2.0\nset = {{ "Controller.g_o" = {new} }}\n'
    )
    system = dataclasses.replace(load_scenario(str(path)).system, stop_time=14.0)
    key, value = parse_assignment(f"Controller.g_o={first}")
    plain = load_scenario("system-panda").system.with_parameters(
        {"Controller.orientation": "dmp", "Controller.goal_input": True, key: value}
    )
    assert plain.component("Controller") == system.component("Controller")
    with Master(system, FMU_DIR) as master:
        r = master.run()
    q_r = r["Controller.q_r"]
    start = tuple(q_r[0])
    assert angle(tuple(q_r[-1]), quat.multiply(tuple(new), start)) < 2e-3
    angles = np.array([angle(tuple(q), start) for q in q_r])
    assert angles.max() < 0.15 * (1 + 5e-3)  # measured 0.19 %: the coupled q_r follows the hand (-k e_o)
    short = dataclasses.replace(system, stop_time=3.0)
    with Master(short, FMU_DIR) as master:
        np.testing.assert_allclose(master.run().data, simulate_in_process(short).data, rtol=0.0, atol=1e-9)


def test_an_exported_g_o_reaches_the_ssp_parameter_set_and_the_system_fmu(fmu_paths, tmp_path):
    """g_o, an input, travels as a start value (``--set Controller.g_o=...``): into the SSP parameter set, and the
    system FMU's input Controller.g_o (fmpy's container) turns q_r as the master does. (libcosim itself is not run:
    the Panda system diverges there at t = 0.27 s with any orientation, a limitation of that host's stepping.)"""
    import xml.etree.ElementTree as ET
    import zipfile

    from fmpy import simulate_fmu

    from co_sim.cli import main
    from co_sim.simulation.master import Master
    from co_sim.simulation.scenarios import load_scenario

    g_o = list(turn((0.0, 0.0, 0.3)))
    sets = ["--set", 'Controller.orientation="dmp"', "--set", f"Controller.g_o={g_o}"]
    ssp, system_fmu = tmp_path / "pose-goal.ssp", tmp_path / "pose-goal.fmu"
    assert main(["export-ssp", "system-panda", *sets, "--fmu-dir", str(FMU_DIR), "--out", str(ssp)]) == 0
    assert main(["export-fmu", "system-panda", *sets, "--fmu-dir", str(FMU_DIR), "--out", str(system_fmu)]) == 0
    with zipfile.ZipFile(ssp) as package:
        root = ET.fromstring(package.read("SystemStructure.ssd"))
    values = {}
    for element in root.iter():
        if element.tag.endswith("}Parameter") and element.get("name", "").startswith("g_o["):
            values[element.get("name")] = float(next(iter(element)).get("value"))
    assert [values[f"g_o[{i}]"] for i in (1, 2, 3, 4)] == g_o
    system = load_scenario("system-panda").system.with_parameters(
        {"Controller.orientation": "dmp", "Controller.g_o": g_o}
    )
    with Master(dataclasses.replace(system, stop_time=4.0), FMU_DIR) as master:
        q_r = master.run()["Controller.q_r"]
    turned = angle(tuple(q_r[-1]), tuple(q_r[0]))
    assert turned > 0.05  # rad: on the way to the 0.3 rad turn (none with the default g_o)
    names = [f"Controller.q_r[{i}]" for i in (1, 2, 3, 4)]
    rows = simulate_fmu(str(system_fmu), stop_time=4.0, output_interval=0.01, output=names)
    last = [rows[-1][name] for name in names]
    assert angle(tuple(last), tuple(q_r[-1])) < 1e-3 * turned
