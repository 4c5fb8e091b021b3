"""The goal source GoalStep (fmu_sources.cores.goal_step): its step on the communication grid, its
checks, the built FMU, and panda-moving-goal through it: run, exported to SSP and to a system FMU.

g = g_start for t < t_switch, g_end from the first communication point t_k >= t_switch (as the
master's [[events]], co_sim.simulation.system.Event.step_index).
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy.util import read_csv

from co_sim.cli import main
from co_sim.simulation.master import Master
from co_sim.simulation.metrics import goal_schedule
from co_sim.simulation.scenarios import load_scenario
from co_sim.simulation.system import Connection, Event
from co_sim.system_export.ssp import validate_ssp
from fmu_sources.cores.goal_step import TIME_TOLERANCE, GoalStep
from tests.fmu_fixtures import FMU_DIR, H, build_all, run_fmu
from tests.fmus.test_goal_input import EVENT_FORM  # panda-moving-goal written with an [[events]] entry

SCENARIO = "panda-moving-goal"
G_START = np.array([0.55, -0.065, 0.56])
G_END = np.array([0.41, -0.013, 0.468])  # p0 + 0.6 (g_start - p0)
FMPY = str(Path(sys.executable).parent / "fmpy")
PARAMS = {"g_start": [0.1, 0.2, 0.3], "g_end": [-0.4, 0.5, 0.6], "g_o_end": [0.6, 0.0, 0.0, 0.8]}


@pytest.fixture(scope="module")
def fmu_paths():
    return build_all()


# ---- the core -----------------------------------------------------------------------------------
def _g(core: GoalStep, t: float) -> np.ndarray:
    y = np.zeros(7)
    core.outputs(t, np.zeros(0), y)
    return y


@pytest.mark.parametrize("h", [1e-3, 2e-3, 0.01])
@pytest.mark.parametrize("t_switch", [0.0, 0.5, 2.0, 2.0005, 0.7 + 1e-12])
def test_the_goal_steps_at_the_first_grid_point_at_or_after_t_switch(h, t_switch):
    """On t_k = k h and on t_k summed step by step (as a host does): g_start for k < K, g_end from
    K on, with K the master's event step index."""
    core = GoalStep({**PARAMS, "t_switch": t_switch})
    switch = Event(t_switch, {}).step_index(h)
    before = np.r_[PARAMS["g_start"], 1.0, 0.0, 0.0, 0.0]
    after = np.r_[PARAMS["g_end"], PARAMS["g_o_end"]]
    summed = 0.0
    for k in range(int(round(3.0 / h)) + 1):
        for t in (k * h, summed):
            expected = after if k >= switch else before
            np.testing.assert_array_equal(_g(core, t), expected)
        core.step(summed, h, np.zeros(0))
        summed += h
    assert core.get_state() == []


def test_the_step_is_exactly_at_t_switch_within_the_tolerance():
    core = GoalStep({**PARAMS, "t_switch": 1.0})
    np.testing.assert_array_equal(_g(core, 1.0 - 2 * TIME_TOLERANCE)[:3], PARAMS["g_start"])
    np.testing.assert_array_equal(_g(core, 1.0 - 0.5 * TIME_TOLERANCE)[:3], PARAMS["g_end"])
    np.testing.assert_array_equal(_g(core, 1.0)[:3], PARAMS["g_end"])
    np.testing.assert_array_equal(core.goal(0.0)[:3], PARAMS["g_start"])


def test_the_goal_orientation_is_normalised():
    core = GoalStep({"g_o_start": [0.0, 0.0, 0.5, 0.0], "g_o_end": [0.5, 0.0, 0.0, 0.5], "t_switch": 1.0})
    np.testing.assert_array_equal(core.goal(0.0)[3:], [0.0, 0.0, 1.0, 0.0])
    np.testing.assert_allclose(core.goal(1.0)[3:], [np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)], rtol=0.0, atol=1e-15)


def test_bad_parameters_are_named():
    cases = {
        "t_switch": -1.0,
        "g_start": [0.0, float("nan"), 0.0],
        "g_end": [0.0, 1.0],
        "g_o_start": [0.0, 0.0, 0.0, 0.0],
        "g_o_end": [2.0, 0.0, 0.0, 0.0],  # above max = 1 (normalised after the bound check)
    }
    for name, value in cases.items():
        with pytest.raises(ValueError, match=name):
            GoalStep({name: value})
    with pytest.raises(ValueError, match="unknown parameter 'g'"):
        GoalStep({"g": [0.0, 0.0, 0.0]})
    with pytest.raises(ValueError, match="no state"):
        GoalStep().set_state([1.0])


# ---- the built FMU --------------------------------------------------------------------------------
def test_the_fmu_steps_where_the_core_does(fmu_paths):
    from co_sim.simulation.fmu_instance import ExtractedFmu

    fmu = ExtractedFmu(fmu_paths["GoalStep"])
    try:
        params = {**PARAMS, "t_switch": 0.25}
        out = run_fmu(fmu, params, (), ("g", "g_o"), lambda t: np.zeros(0), 500)
    finally:
        fmu.cleanup()
    core = GoalStep(params)
    np.testing.assert_array_equal(out, [_g(core, i * H) for i in range(500)])
    k = int(round(0.25 / H))
    np.testing.assert_array_equal(out[k - 1, :3], PARAMS["g_start"])
    np.testing.assert_array_equal(out[k, :3], PARAMS["g_end"])


# ---- panda-moving-goal through the goal source ------------------------------------------------------
def test_the_scenario_reads_its_goal_from_the_source(tmp_path):
    """goal_schedule from the goal source's parameters: as from the former event, and a switch off
    the grid (2.001 s at 2 ms steps) at the next grid point, one element connected alone."""
    scenario = load_scenario(SCENARIO)
    assert scenario.system.events == ()
    times, goals = goal_schedule(scenario.scheme_system("moving-goal"))
    np.testing.assert_array_equal(times, [0.0, 2.0])
    np.testing.assert_array_equal(goals, [G_START, G_END])
    times, goals = goal_schedule(scenario.scheme_system("fixed-goal"))
    np.testing.assert_array_equal(times, [0.0])
    np.testing.assert_array_equal(goals, [G_START])
    path = tmp_path / "event-form.toml"
    path.write_text(EVENT_FORM)
    by_event = goal_schedule(load_scenario(str(path)).scheme_system("moving-goal"))
    np.testing.assert_array_equal(by_event[0], [0.0, 2.0])
    np.testing.assert_array_equal(by_event[1], [G_START, G_END])
    system = scenario.scheme_system("moving-goal", {"Goal.t_switch": 2.001, "Goal.g_start": [0.5, 0.0, 0.5]})
    one = dataclasses.replace(
        system, connections=(*system.connections[:-1], Connection("Goal.g[3]", "Controller.g[3]"))
    )
    times, goals = goal_schedule(one)
    np.testing.assert_allclose(times, [0.0, 2.002], rtol=0.0, atol=1e-15)
    np.testing.assert_array_equal(goals, [[*G_START[:2], 0.5], [*G_START[:2], G_END[2]]])


@pytest.mark.parametrize("scheme", ["moving-goal", "fixed-goal"])
def test_the_goal_source_moves_the_goal_as_the_event_did_bit_for_bit(fmu_paths, tmp_path, scheme):
    """The FMU form of the scenario and its former [[events]] form: every column of the event form
    equal, bit for bit (3 s: the goal moved at 2 s)."""
    path = tmp_path / "event-form.toml"
    path.write_text(EVENT_FORM)
    event_form = dataclasses.replace(load_scenario(str(path)).scheme_system(scheme), stop_time=3.0)
    fmu_form = dataclasses.replace(load_scenario(SCENARIO).scheme_system(scheme), stop_time=3.0)
    with Master(event_form, FMU_DIR) as master:
        by_event = master.run()
    with Master(fmu_form, FMU_DIR) as master:
        by_source = master.run()
    assert set(by_event.names) < set(by_source.names)
    for name in by_event.names:
        np.testing.assert_array_equal(by_source.data[:, by_source.names.index(name)], by_event[name], err_msg=name)
    k = int(round(2.0 / fmu_form.step_size))
    np.testing.assert_array_equal(by_source["Goal.g"][k - 1], G_START)
    np.testing.assert_array_equal(by_source["Goal.g"][k], G_END)


def test_run_ends_at_the_moved_goal_and_the_fixed_goal_at_the_first(fmu_paths, tmp_path):
    """``dmp-cosim run panda-moving-goal``: moving-goal ends within 2 mm of g_end, fixed-goal of g_start."""
    from co_sim.simulation.scenario_run import run_scenario

    done = run_scenario(SCENARIO, out_dir=tmp_path / "out", fmu_dir=FMU_DIR, progress=False)
    moving, fixed = done["runs"]["moving-goal"], done["runs"]["fixed-goal"]
    assert np.linalg.norm(moving["Arm.p"][-1] - G_END) < 2e-3
    assert np.linalg.norm(fixed["Arm.p"][-1] - G_START) < 2e-3
    assert done["schemes"]["moving-goal"]["final_distance_to_goal_m"] < 2e-3
    assert (tmp_path / "out" / f"{SCENARIO}-goal.png").is_file()


def test_the_scenario_exports_to_a_valid_ssp_and_a_system_fmu_that_reproduces_the_master(fmu_paths, tmp_path, capsys):
    """export-ssp (validated) and export-fmu of the moving-goal scheme (the default: the first), whose
    suggested command runs as printed without an activated venv; the system FMU in fmpy simulate
    gives the master's run (3 s, across the goal's step), to 1e-12."""
    import os
    import shlex

    ssp, system_fmu = tmp_path / "goal.ssp", tmp_path / "goal.fmu"
    where = [SCENARIO, "--scheme", "moving-goal", "--fmu-dir", str(FMU_DIR)]
    assert main(["export-ssp", *where, "--out", str(ssp)]) == 0
    assert validate_ssp(ssp) == []
    capsys.readouterr()
    assert main(["export-fmu", *where, "--out", str(system_fmu)]) == 0
    suggested = capsys.readouterr().out.split("(run it: ", 1)[1].rsplit(")", 1)[0]
    plain = {**os.environ, "PATH": "/usr/bin:/bin"}
    printed = subprocess.run(
        shlex.split(suggested) + ["--stop-time", "0.01"], env=plain, capture_output=True, timeout=300
    )
    assert printed.returncode == 0, (suggested, printed.stderr[-2000:])
    subprocess.run([FMPY, "validate", str(system_fmu)], check=True, capture_output=True, timeout=120)
    step = "0.002"
    out = tmp_path / "out.csv"
    cmd = [FMPY, "simulate", str(system_fmu), "--output-interval", step, "--stop-time", "3"]
    subprocess.run([*cmd, "--output-file", str(out)], check=True, capture_output=True, timeout=600, cwd=tmp_path)
    rows = read_csv(str(out))
    system = dataclasses.replace(load_scenario(SCENARIO).scheme_system("moving-goal"), stop_time=3.0)
    with Master(system, FMU_DIR) as master:
        reference = master.run()
    assert rows.shape[0] == reference.time.size
    assert np.abs(rows["time"] - reference.time).max() < 1e-12
    for name in reference.names[1:]:
        assert np.abs(rows[name] - reference[name]).max() < 1e-12, name
    assert rows["Goal.g[1]"][-1] == G_END[0]


@pytest.mark.parametrize("scenario", ["ur5-payload", "ur5-pose-disturbance"])
def test_the_ur5_scenarios_export_and_their_system_fmu_validates(fmu_paths, tmp_path, scenario):
    ssp, system_fmu = tmp_path / f"{scenario}.ssp", tmp_path / f"{scenario}.fmu"
    where = [scenario, "--fmu-dir", str(FMU_DIR)]
    assert main(["export-ssp", *where, "--out", str(ssp)]) == 0
    assert validate_ssp(ssp) == []
    assert main(["export-fmu", *where, "--out", str(system_fmu)]) == 0
    subprocess.run([FMPY, "validate", str(system_fmu)], check=True, capture_output=True, timeout=120)
