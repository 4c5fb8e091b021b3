"""The ``dmp-cosim`` command line: each subcommand runs and reports what it promises."""

from __future__ import annotations

import json
import re

import pytest

from co_sim.cli import main


def test_demo_writes_plot_and_proposed_beats_conventional(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path)]) == 0
    result = json.loads(capsys.readouterr().out)
    assert (tmp_path / "demo.png").stat().st_size > 10_000
    proposed = result["proposed"]["final_tracking_error_m"]
    conventional = result["conventional"]["final_tracking_error_m"]
    assert proposed < 1e-3 < 15e-3 < conventional


def test_bench_dmp_prints_microseconds_per_step(capsys):
    assert main(["bench", "dmp", "--steps", "200"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"online step .*:\s+[0-9.]+ us", out)
    assert re.search(r"LS:\s+[0-9.]+ ms", out)


def test_bad_argument_exits_with_usage_error(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["bench", "nothing"])
    assert exc.value.code == 2
    assert "invalid choice" in capsys.readouterr().err


_NO_DISTURBANCE = """stop_time = 0.2
step_size = 0.001
connections = [
  ["Arm.q[1..3]", "Controller.q[1..3]"],
  ["Arm.qd[1..3]", "Controller.qd[1..3]"],
  ["Controller.tau[1..3]", "Arm.tau[1..3]"],
]

[components.Arm]
fmu = "Arm_cartesian3"
parameters = { q0 = [0.0, -0.2, -0.2] }

[components.Controller]
fmu = "CoupledDmpController_cartesian3"
parameters = { g = [0.4, 0.2, 0.2] }
"""


def test_run_a_scenario_without_a_disturbance(tmp_path, capsys):
    """A Controller and an Arm alone run; the metrics that need the force are null with a note, the
    figures that need it are left out."""
    scenario = tmp_path / "alone.toml"
    scenario.write_text(_NO_DISTURBANCE)
    out = tmp_path / "out"
    assert main(["run", str(scenario), "--out", str(out)]) == 0
    record = json.loads((out / "metrics.json").read_text())
    metrics, notes = record["schemes"]["default"], record["notes"]["default"]
    assert metrics["max_force_N"] is None and metrics["apparent_stiffness_N_per_m"] is None
    assert notes["max_force_N"] == "the system has no Disturbance (no Disturbance.F)"
    assert 0.0 < metrics["final_tracking_error_m"] < 1e-2
    assert (out / "alone-position.png").is_file() and not (out / "alone-disturbance.png").exists()


def test_run_a_scenario_without_an_arm_is_refused_in_one_line_before_any_work(tmp_path, capsys):
    scenario = tmp_path / "no_arm.toml"
    text = _NO_DISTURBANCE.split("[components.Arm]")[0].replace('  ["Arm.q[1..3]", "Controller.q[1..3]"],\n', "")
    text = text.replace('  ["Arm.qd[1..3]", "Controller.qd[1..3]"],\n', "").replace(
        '  ["Controller.tau[1..3]", "Arm.tau[1..3]"],\n', ""
    )
    scenario.write_text(text + _NO_DISTURBANCE.split("parameters = { q0 = [0.0, -0.2, -0.2] }\n")[1])
    out = tmp_path / "out"
    assert main(["run", str(scenario), "--out", str(out)]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert err[0].endswith("the metrics need components named Arm and Controller; it has no Arm (it has Controller)")
    assert not out.exists()


def test_help_is_plain_text(capsys):
    """``dmp-cosim --help`` prints no reStructuredText markup (issue 24)."""
    with pytest.raises(SystemExit):
        main(["--help"])
    assert "``" not in capsys.readouterr().out


def test_a_suggested_console_script_runs_as_printed(tmp_path, monkeypatch):
    """The command a message suggests (``fmpy ...`` after export-fmu) runs from the current folder as
    printed, also when the venv is not activated (PATH without its bin folder)."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    from co_sim.cli import installed_command

    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("PATH", "/usr/bin:/bin")
    command = installed_command("fmpy")
    assert command != "fmpy" and Path(command).is_file()
    done = subprocess.run([command, "--help"], capture_output=True, text=True, env={**os.environ}, timeout=60)
    assert done.returncode == 0 and "simulate" in done.stdout
    monkeypatch.setenv("PATH", f"{Path(sys.executable).parent}{os.pathsep}/usr/bin:/bin")
    assert installed_command("fmpy") == "fmpy"  # on PATH (an activated venv): the bare name
