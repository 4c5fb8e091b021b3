"""No traceback, nothing half-written (issue 13 points 7, 8 and the sweep part of 4).

Each bad input is refused through the CLI with exit 2 and one line naming what was wrong, before
any co-simulation step; a run's outputs are one set (an interrupted run leaves the previous set);
builds into one folder take turns; the commands say where their outputs went.
"""

from __future__ import annotations

import fcntl
import hashlib
import io
import json
import os
import re
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from co_sim.cli import main
from co_sim.simulation import figures
from co_sim.simulation import master as master_module
from co_sim.simulation import outputs as outputs_module
from co_sim.simulation.outputs import MANIFEST, MARKER, STAGING_PREFIX, OutputSet
from co_sim.simulation.progress import Progress
from co_sim.simulation.results import Results
from co_sim.simulation.scenarios import load_scenario
from co_sim.sweep import plan as plan_module
from co_sim.sweep.plan import MAX_CASES
from fmu_sources.cores.controller import controller_defaults
from fmu_sources.interface import catalogue
from tests.fmu_fixtures import FMU_DIR, ROOT, build_all

#: a short run of the paper's Sec. IV system (0.3 s: 300 steps), into which the tests write their lines
SHORT = 'extends = "system-cartesian3"\nstop_time = 0.3\n'


@pytest.fixture(scope="module", autouse=True)
def built():
    return build_all()


def _scenario(folder: Path, text: str, name: str = "short") -> Path:
    path = folder / f"{name}.toml"
    path.write_text(text)
    return path


@pytest.fixture
def no_cosimulation(monkeypatch):
    """Fail the test if a co-simulation starts (the checks must come before any step)."""

    def refuse(*args, **kwargs):
        raise AssertionError("a co-simulation started before the input was refused")

    monkeypatch.setattr(master_module.Master, "run", refuse)


def _error_line(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("dmp-cosim: error: ")
    return lines[0]


def _not_a_zip(folder: Path) -> Path:
    path = folder / "broken.fmu"
    path.write_text("this is not a zip archive\n")
    return path


def _zip_without_description(folder: Path) -> Path:
    path = folder / "empty.fmu"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("resources/readme.txt", "no modelDescription.xml here")
    return path


BAD_SCENARIOS = [
    (
        "components.Arm = 5",
        'extends = "system-cartesian3"\ncomponents.Arm = 5\n',
        r"components\.Arm must be a table, got 5",
    ),
    ("step_size list", SHORT + "step_size = [0.001]\n", r"step_size must be a number of seconds > 0, got \[0\.001\]"),
    (
        "stop_time inf",
        'extends = "system-cartesian3"\nstop_time = inf\n',
        r"stop_time must be a finite number.*got inf",
    ),
    (
        "stop_time nan",
        'extends = "system-cartesian3"\nstop_time = nan\n',
        r"stop_time must be a finite number.*got nan",
    ),
    ("stop_time 0", 'extends = "system-cartesian3"\nstop_time = 0\n', r"stop_time must be a finite number.*> 0, got 0"),
    ("stop_time text", 'extends = "system-cartesian3"\nstop_time = "10"\n', r"stop_time must be a number.*got '10'"),
    (
        "step_size > stop_time",
        'extends = "system-cartesian3"\nstop_time = 0.001\nstep_size = 0.01\n',
        r"step_size = 0\.01 s is longer than stop_time = 0\.001 s",
    ),
    (
        "parameters not a table",
        SHORT + '[components.Disturbance]\nfmu = "Disturbance"\nparameters = 3\n',
        r"components\.Disturbance\.parameters must be a table, got 3",
    ),
]


@pytest.mark.parametrize(("text", "message"), [c[1:] for c in BAD_SCENARIOS], ids=[c[0] for c in BAD_SCENARIOS])
def test_a_bad_scenario_is_one_line_naming_file_and_key(tmp_path, capsys, no_cosimulation, text, message):
    path = _scenario(tmp_path, text)
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--fmu-dir", str(FMU_DIR)]) == 2
    line = _error_line(capsys)
    assert str(path) in line
    assert re.search(message, line), line
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("make", "message"),
    [(_not_a_zip, "is not an FMU: an FMU is a zip archive"), (_zip_without_description, "has no modelDescription.xml")],
    ids=["not a zip", "no modelDescription"],
)
def test_a_component_fmu_that_is_no_fmu_is_refused_before_the_run(tmp_path, capsys, no_cosimulation, make, message):
    fmu = make(tmp_path)
    path = _scenario(tmp_path, SHORT + f'[components.Disturbance]\nfmu = "{fmu.name}"\n')
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--fmu-dir", str(FMU_DIR)]) == 2
    line = _error_line(capsys)
    assert str(fmu) in line and message in line
    assert not list((tmp_path / "out").glob("*.csv"))


def test_a_run_too_large_for_memory_is_refused_naming_both_sizes(tmp_path, capsys, no_cosimulation):
    path = _scenario(tmp_path, 'extends = "system-cartesian3"\nstop_time = 1e9\n')
    started = time.perf_counter()
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--fmu-dir", str(FMU_DIR), "--no-plots"]) == 2
    assert time.perf_counter() - started < 30  # no allocation, no step
    line = _error_line(capsys)
    rows = round(1e9 / 1e-3) + 1
    match = re.search(
        r"\(([\d,]+) rows x (\d+) columns x 8 bytes = ([\d.]+) TiB\) exceed the available memory \(", line
    )
    assert match, line
    assert int(match[1].replace(",", "")) == rows
    assert float(match[3]) == pytest.approx(rows * int(match[2]) * 8 / 2**40, abs=0.05)


def test_a_controller_without_an_explicit_goal_runs_to_its_default_goal(tmp_path, capsys):
    """It failed with KeyError 'g': the metrics read g from the TOML, not the Controller's defaults."""
    system = (ROOT / "co_sim" / "scenarios" / "system-cartesian3.toml").read_text()
    assert ", g = [0.4, 0.2, 0.2]" in system
    path = _scenario(
        tmp_path, system.replace(", g = [0.4, 0.2, 0.2]", "").replace("stop_time = 10.0", "stop_time = 0.3")
    )
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--fmu-dir", str(FMU_DIR), "--no-plots"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())["schemes"]["default"]
    p_end = Results.from_csv(out / "default.csv")["Arm.p"][-1]
    goal = np.asarray(controller_defaults("cartesian3")["g"], dtype=float)
    assert metrics["final_distance_to_goal_m"] == pytest.approx(float(np.linalg.norm(p_end - goal)), rel=1e-6)


def _strict_json(text: str):
    def refuse(constant: str):
        raise ValueError(f"not strict JSON: {constant}")

    return json.loads(text, parse_constant=refuse)


def test_a_run_shorter_than_the_transient_writes_strict_json_with_a_note(tmp_path, capsys):
    path = _scenario(tmp_path, SHORT)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--fmu-dir", str(FMU_DIR), "--no-plots"]) == 0
    doc = _strict_json((out / "metrics.json").read_text())
    key = "rms_tracking_error_after_6s_m"
    assert doc["schemes"]["default"][key] is None
    assert "ends at t = 0.3 s" in doc["notes"]["default"][key]
    assert all(isinstance(v, float) for k, v in doc["schemes"]["default"].items() if k != key)
    with pytest.raises(ValueError, match="not strict JSON"):
        _strict_json('{"x": NaN}')  # the check itself refuses what the old metrics.json held


def test_an_unwritable_results_folder_is_found_before_the_run(tmp_path, capsys, no_cosimulation):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder\n")
    path = _scenario(tmp_path, SHORT)
    assert main(["run", str(path), "--out", str(blocker / "out"), "--fmu-dir", str(FMU_DIR)]) == 2
    line = _error_line(capsys)
    assert f"results folder {blocker / 'out'} is not writable" in line


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a read-only folder")
def test_a_read_only_results_folder_is_found_before_the_run(tmp_path, capsys, no_cosimulation):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        assert main(["run", str(_scenario(tmp_path, SHORT)), "--out", str(folder), "--fmu-dir", str(FMU_DIR)]) == 2
        assert "is not writable" in _error_line(capsys)
    finally:
        folder.chmod(0o700)


def _snapshot(folder: Path) -> dict[str, str]:
    return {
        p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def test_an_interrupted_run_leaves_the_previous_outputs_as_they_were(tmp_path, capsys, monkeypatch):
    path = _scenario(tmp_path, SHORT)
    out = tmp_path / "out"
    argv = ["run", str(path), "--out", str(out), "--fmu-dir", str(FMU_DIR)]
    assert main(argv) == 0
    before = _snapshot(out)
    assert {"default.csv", "metrics.json", MANIFEST} <= set(before)
    assert any(name.endswith(".png") for name in before)

    saved = []
    real_save = figures._save

    def save_then_interrupt(fig, where):
        if saved:
            raise KeyboardInterrupt  # Ctrl-C while the second figure is drawn
        saved.append(real_save(fig, where))
        return saved[-1]

    monkeypatch.setattr(figures, "_save", save_then_interrupt)
    assert main([*argv, "--set", "Disturbance.sine_F0=[1.0, 0.0, 0.0]"]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert saved  # the new CSVs and one new figure were written before the interrupt ...
    assert _snapshot(out) == before  # ... yet the folder holds the previous set, byte for byte
    assert not list(out.glob(f"{STAGING_PREFIX}*")) and not (out / MARKER).exists()

    monkeypatch.setattr(figures, "_save", real_save)
    assert main([*argv, "--set", "Disturbance.sine_F0=[1.0, 0.0, 0.0]", "--no-plots"]) == 0
    after = _snapshot(out)
    assert after["default.csv"] != before["default.csv"]
    assert not any(name.endswith(".png") for name in after)  # no new CSVs beside old figures
    assert json.loads((out / MANIFEST).read_text()) == ["default.csv", "metrics.json"]


def test_a_set_interrupted_while_moving_into_place_is_marked_incomplete(tmp_path, monkeypatch):
    folder = tmp_path / "out"
    with OutputSet(folder) as first:
        for name in ("a.csv", "b.csv"):
            first.path(name).write_text("old\n")
    moves = []
    real_replace = os.replace

    def replace_once(src, dst):
        if moves:
            raise KeyboardInterrupt
        moves.append(dst)
        real_replace(src, dst)

    monkeypatch.setattr(outputs_module.os, "replace", replace_once)
    with pytest.raises(KeyboardInterrupt), OutputSet(folder) as second:
        for name in ("a.csv", "b.csv"):
            second.path(name).write_text("new\n")
    assert (folder / MARKER).is_file()  # a.csv new, b.csv old: said so
    monkeypatch.setattr(outputs_module.os, "replace", real_replace)
    with OutputSet(folder) as third:
        third.path("a.csv").write_text("third\n")
    assert not (folder / MARKER).exists() and not (folder / "b.csv").exists()
    assert (folder / "a.csv").read_text() == "third\n"


def test_an_interrupted_figure_save_leaves_no_png(tmp_path, monkeypatch):
    plt = figures._plt()
    fig = plt.figure()
    target = tmp_path / "f.png"

    def half_written(where, **kwargs):
        Path(where).write_bytes(b"\x89PNG\r\n")
        raise KeyboardInterrupt

    monkeypatch.setattr(fig, "savefig", half_written)
    with pytest.raises(KeyboardInterrupt):
        figures._save(fig, target)
    assert list(tmp_path.iterdir()) == []


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "co_sim.cli", *args]


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT)}


#: what ``dmp-cosim build --robot cartesian3`` writes: the robot-independent FMUs and cartesian3's pair
CARTESIAN3_BUILD = sorted(f"{entry.model_name}.fmu" for entry in catalogue.fmus(["cartesian3"]))


def _check_fmus(folder: Path) -> list[str]:
    names = []
    for fmu in sorted(folder.glob("*.fmu")):
        with zipfile.ZipFile(fmu) as z:
            assert z.testzip() is None and "modelDescription.xml" in z.namelist()
        names.append(fmu.name)
    return names


def test_two_forced_builds_into_one_folder_at_once_both_succeed(tmp_path):
    command = _cli("build", "--out", str(tmp_path), "--robot", "cartesian3", "--force")
    runs = [subprocess.Popen(command, cwd=ROOT, env=_env(), stderr=subprocess.PIPE, text=True) for _ in range(2)]
    results = [(run.wait(timeout=300), run.stderr.read()) for run in runs]
    assert [code for code, _ in results] == [0, 0], results
    assert _check_fmus(tmp_path) == CARTESIAN3_BUILD
    assert not list(tmp_path.glob("*.partial")) and not list(tmp_path.glob("*.layer"))


def test_a_build_waits_for_the_folder_lock(tmp_path):
    """A build holding the folder's lock (here: the test) makes another one wait until it is released."""
    with (tmp_path / ".build.lock").open("a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        command = _cli("build", "--out", str(tmp_path), "--robot", "cartesian3")
        run = subprocess.Popen(command, cwd=ROOT, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        time.sleep(3.0)
        assert run.poll() is None, run.communicate()
        assert not list(tmp_path.glob("*.fmu"))
    assert run.wait(timeout=300) == 0, run.stderr.read()
    assert _check_fmus(tmp_path) == CARTESIAN3_BUILD


def _sweep_spec(folder: Path, scenario: Path, extra: str) -> Path:
    path = folder / "spec.toml"
    path.write_text(f'scenario = "{scenario}"\n' + extra)
    return path


@pytest.mark.parametrize(
    ("axes", "count"),
    [
        (
            '[axes]\n"Disturbance.sine_omega" = { start = 0.1, stop = 1.0, num = 100000 }\n'
            '"Controller.k" = { start = 100.0, stop = 2000.0, num = 100000 }\n',
            10**10,
        ),
        (
            '[sampling]\nmethod = "random"\nsamples = 10000000000\nseed = 1\n'
            '[axes]\n"Disturbance.sine_omega" = [1.0]\n',
            10**10,
        ),
    ],
    ids=["grid", "random"],
)
def test_a_sweep_of_too_many_cases_is_refused_by_its_size(tmp_path, capsys, monkeypatch, axes, count):
    def never(*args, **kwargs):
        raise AssertionError("the cases were made or the FMUs built before the size was checked")

    monkeypatch.setattr(plan_module, "points", never)
    monkeypatch.setattr("co_sim.export.fmu_build.build_fmus", never)
    spec = _sweep_spec(tmp_path, _scenario(tmp_path, SHORT), axes)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out"), "--fmu-dir", str(FMU_DIR)]) == 2
    line = _error_line(capsys)
    assert f"{count:,} cases" in line and f"({MAX_CASES:,})" in line


def test_a_sweep_too_large_for_memory_is_refused_before_its_cases_run(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr("co_sim.sweep.run.dask_client", lambda *a: pytest.fail("the cluster started"))
    spec = _sweep_spec(
        tmp_path, _scenario(tmp_path, SHORT), 'stop_time = 1e9\n[axes]\n"Disturbance.sine_omega" = [1.0]\n'
    )
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out"), "--fmu-dir", str(FMU_DIR)]) == 2
    assert "exceed the available memory" in _error_line(capsys)


def test_sweep_run_json_records_the_resolved_overrides(tmp_path):
    scenario = _scenario(
        tmp_path,
        SHORT + '[schemes.stiff]\n"Controller.K_d" = [150.0, 150.0, 150.0]\n[schemes.soft]\n"Controller.k" = 900.0\n',
    )
    fixed = [0.5, 0.0, 0.25]
    spec = _sweep_spec(
        tmp_path,
        scenario,
        f'rms_after = 0.1\n[set]\n"Disturbance.sine_F0" = {fixed}\n[axes]\n"Disturbance.sine_omega" = [1.0]\n',
    )
    out = tmp_path / "out"
    command = _cli("sweep", str(spec), "--out", str(out), "--workers", "1", "--fmu-dir", str(FMU_DIR), "--no-plots")
    done = subprocess.run(command, cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    run = _strict_json((out / "run.json").read_text())
    assert run["overrides"] == {"Disturbance.sine_F0": fixed}
    schemes = load_scenario(str(scenario)).schemes
    assert run["scheme_overrides"] == {name: {**own, "Disturbance.sine_F0": fixed} for name, own in schemes.items()}
    assert run["stop_time_s"] == 0.3 and run["step_size_s"] == 1e-3
    assert run["status"]["ok"] == 2


@pytest.mark.parametrize("tty", [False, True])
@pytest.mark.parametrize("total", [10000, 7, 1234])
def test_the_progress_bar_ends_at_100_percent(tty, total):
    class Stream(io.StringIO):
        def isatty(self) -> bool:
            return tty

    stream = Stream()
    bar = Progress(total, label="run", stream=stream)
    for done in range(1, total + 1):
        bar.update(done)
    bar.close()
    last = re.split(r"[\r\n]", stream.getvalue().rstrip("\n"))[-1]
    assert re.search(r"\[#{30}\] 100\.0%", last), last


def test_run_says_where_its_outputs_went_and_that_it_builds_the_fmus(tmp_path, capsys):
    fmu_dir = tmp_path / "fmus"
    path = _scenario(tmp_path, SHORT)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--fmu-dir", str(fmu_dir)]) == 0
    captured = capsys.readouterr()
    for model in ("CoupledDmpController_cartesian3", "Arm_cartesian3", "Disturbance"):
        assert f"building    {fmu_dir / model}.fmu (missing or out of date)" in captured.err
    printed = json.loads(captured.out)
    assert printed["out"] == str(out)
    assert sorted(printed["files"]) == sorted(str(p) for p in out.iterdir() if not p.name.startswith("."))
    assert {Path(f).suffix for f in printed["files"]} == {".csv", ".json", ".png"}
    assert main(["run", str(path), "--out", str(out), "--fmu-dir", str(fmu_dir), "--no-plots"]) == 0
    assert "building" not in capsys.readouterr().err  # up to date: nothing said


def test_reproduce_says_where_the_csvs_and_figures_went():
    from co_sim.paper.reproduce import where_outputs_went

    result = {
        "out": "results/paper",
        "summary": "results/paper/summary.md",
        "scenarios": {
            "paper-bounded": {
                "folder": "results/paper/paper-bounded",
                "files": ["conventional.csv", "metrics.json", "paper-bounded-phase.png", "proposed.csv"],
            }
        },
    }
    text = where_outputs_went(result)
    assert "results in results/paper/" in text
    assert "results/paper/paper-bounded/: conventional.csv, proposed.csv, metrics.json and 1 figures" in text
    assert "summary: results/paper/summary.md" in text
    assert len(text.splitlines()) == 3
