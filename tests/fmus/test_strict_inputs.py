"""Strict inputs everywhere (issue 13, point 3): --set, scenario TOML and sweep specs, through the CLI.

One table: each row is a command line (``dmp-cosim run`` with --set, a scenario TOML written to
tmp_path, ``dmp-cosim sweep --dry-run`` on a spec in tmp_path) and what must happen. A refused row
exits 2 before any co-simulation with one line naming the key, the value and the source (--set or
the file), no traceback and no results folder; an accepted row runs (a 10 ms scenario) or plans
(the sweep), and the value reaches the system as the declaration's type (a bool, an int, a vector).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from co_sim.cli import main
from co_sim.simulation.scenarios import load_scenario
from co_sim.simulation.system import parse_assignment
from tests.fmu_fixtures import FMU_DIR, build_all

#: a 10 ms paper-bounded: accepted rows really run, in a blink
SHORT = 'extends = "paper-bounded"\nstop_time = 0.01\n'


@pytest.fixture(scope="module", autouse=True)
def built():
    return build_all()


def _scenario(tmp_path: Path, extra: str = "") -> Path:
    path = tmp_path / "scenario.toml"
    path.write_text(SHORT + extra)
    return path


def _spec(tmp_path: Path, axes: str) -> Path:
    path = tmp_path / "spec.toml"
    path.write_text(f'scenario = "paper-bounded"\nstop_time = 0.01\n\n[axes]\n{axes}\n')
    return path


# name: (kind, text, expected)
#   kind "set": text is a --set KEY=VALUE on the short scenario
#   kind "toml": text is TOML appended to the short scenario file
#   kind "sweep": text is the [axes] of a sweep spec in tmp_path
#   expected: for a refused row, the words the message must hold besides the source;
#             for an accepted row, ("ok", key, the value the system must hold) (key None: sweep)
ROWS = {
    "Boolean maybe": ("set", "Controller.coupling=maybe", ["Controller.coupling", "'maybe'", "true or false"]),
    "Boolean False": ("set", "Controller.coupling=False", ["Controller.coupling", "'False'", "true or false"]),
    "Boolean TOML string": (
        "toml",
        '[schemes.proposed]\n"Controller.coupling" = "false"\n',
        ["schemes.proposed", "Controller.coupling", "'false'", "true or false"],
    ),
    "Boolean TOML integer": (
        "toml",
        "[components.Controller.parameters]\ncoupling = 1\n",
        ["Controller.coupling", "got 1", "true or false"],
    ),
    "Boolean true": ("set", "Controller.coupling=true", ("ok", "Controller.coupling", True)),
    "Boolean 0": ("set", "Controller.coupling=0", ("ok", "Controller.coupling", False)),
    "Integer 2.9": ("set", "Controller.n_kernels=2.9", ["Controller.n_kernels", "2.9", "an integer from 2 to"]),
    "Integer 2.5 in TOML": (
        "toml",
        "[components.Controller.parameters]\nn_kernels = 2.5\n",
        ["Controller.n_kernels", "2.5", "an integer"],
    ),
    "Integer 3": ("set", "Controller.n_kernels=3", ("ok", "Controller.n_kernels", 3)),
    "Integer 3.0": ("set", "Controller.n_kernels=3.0", ("ok", "Controller.n_kernels", 3)),
    "vector abc": ("set", "Controller.K_d=abc", ["Controller.K_d", "'abc'", "3 finite numbers"]),
    "vector broadcast": ("set", "Controller.K_d=500", ("ok", "Controller.K_d", [500.0, 500.0, 500.0])),
    "vector list": ("set", "Controller.K_d=[1,2,3]", ("ok", "Controller.K_d", [1.0, 2.0, 3.0])),
    "vector too short": ("set", "Controller.K_d=[1,2]", ["Controller.K_d", "[1, 2]", "a list of 3"]),
    "vector element below min": ("set", "Controller.K_d=[1,-2,3]", ["Controller.K_d", "K_d[2]", "-2", ">= 0"]),
    "Real abc": ("set", "Disturbance.sine_omega=abc", ["Disturbance.sine_omega", "'abc'", "a finite number"]),
    "Real below min": ("set", "Arm.payload_mass=-0.5", ["Arm.payload_mass", "-0.5", ">= 0"]),
    "Real on an exclusive min": ("set", "Disturbance.pulse_duration=0", ["Disturbance.pulse_duration", "got 0", "> 0"]),
    "Real below min in TOML": (
        "toml",
        "[components.Disturbance.parameters]\nweight_mass = -1.0\n",
        ["Disturbance.weight_mass", "-1.0", ">= 0"],
    ),
    "String not a choice": ("set", "Controller.law=pd", ["Controller.law", "'pd'", "inverse_dynamics"]),
    "unknown parameter": ("set", "Controller.Kd=1", ["Controller.Kd", "no parameter 'Kd'", "K_d"]),
    "Arm vector broadcast": ("set", "Arm.coulomb_friction=1", ("ok", "Arm.coulomb_friction", [1.0, 1.0, 1.0])),
    "sweep Boolean string": ("sweep", '"Controller.coupling" = ["false", true]', ["Controller.coupling", "'false'"]),
    "sweep Integer": ("sweep", '"Controller.n_kernels" = [10, 2.9]', ["Controller.n_kernels", "2.9", "an integer"]),
    "sweep vector too long": ("sweep", '"Controller.K_d" = [[1, 2, 3, 4]]', ["Controller.K_d", "[1, 2, 3, 4]"]),
    "sweep below min": (
        "sweep",
        '"Disturbance.sine_omega" = { start = -1.0, stop = 2.0, num = 3 }',
        ["Disturbance.sine_omega", "-1.0", ">= 0"],
    ),
    "sweep element below min": ("sweep", '"Controller.K_d[2]" = [1.0, -1.0]', ["Controller.K_d[2]", "-1.0", ">= 0"]),
    "sweep broadcast and lists": (
        "sweep",
        '"Controller.K_d" = [500, [1, 2, 3]]\n"Controller.coupling" = [true, false]',
        ("ok", None, 8),
    ),
}


def _command(kind: str, text: str, tmp_path: Path) -> tuple[list[str], str]:
    """The dmp-cosim arguments of a row and the source its error must name."""
    fmus = ["--fmu-dir", str(FMU_DIR)]
    if kind == "set":
        return ["run", str(_scenario(tmp_path)), "--set", text, "--no-plots", *fmus], "--set"
    if kind == "toml":
        path = _scenario(tmp_path, text)
        return ["run", str(path), "--no-plots", *fmus], str(path)
    path = _spec(tmp_path, text)
    return ["sweep", str(path), "--dry-run", *fmus], str(path)


@pytest.mark.parametrize("row", ROWS)
def test_strict_inputs_through_the_cli(row, tmp_path, monkeypatch, capsys):
    kind, text, expected = ROWS[row]
    monkeypatch.chdir(tmp_path)  # the default results folder is relative: it must not appear
    args, source = _command(kind, text, tmp_path)
    code = main(args)
    out, err = capsys.readouterr()
    if isinstance(expected, tuple):
        assert code == 0, err
        _, key, value = expected
        if kind == "sweep":
            assert json.loads(out)["cases"] == value
            return
        assert json.loads(out)["schemes"], out  # the scenario ran, every scheme
        component, parameter = key.split(".")
        overrides = dict([parse_assignment(text)])
        for scheme in ("proposed", "conventional"):
            system = load_scenario(str(_scenario(tmp_path))).scheme_system(scheme, overrides)
            got = system.component(component).parameters[parameter]
            assert got == value and type(got) is type(value), (scheme, got)
        return
    assert code == 2, (out, err)
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("dmp-cosim: error: "), err
    assert "Traceback" not in err
    for word in [source, *expected]:
        assert word in lines[0], (word, lines[0])
    assert not (tmp_path / "results").exists()


def test_a_refused_value_exits_2_from_the_executable_with_no_traceback(tmp_path):
    """The same through a real process: exit status 2, one line, no Python traceback, no results."""
    command = [sys.executable, "-m", "co_sim.cli", "run", str(_scenario(tmp_path)), "--fmu-dir", str(FMU_DIR)]
    done = subprocess.run(
        [*command, "--set", "Controller.coupling=maybe"], cwd=tmp_path, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 2
    assert done.stderr.startswith("dmp-cosim: error: --set: Controller.coupling: ") and "Traceback" not in done.stderr
    assert "'maybe'" in done.stderr and not (tmp_path / "results").exists()


def test_an_fmu_given_by_its_path_is_checked_from_its_model_description(tmp_path, monkeypatch, capsys):
    """A component FMU named by a .fmu path (any FMU): its modelDescription's types, sizes and bounds."""
    monkeypatch.chdir(tmp_path)
    path = _scenario(tmp_path, f'[components.Arm]\nfmu = "{FMU_DIR / "Arm_cartesian3.fmu"}"\n')
    args = ["run", str(path), "--no-plots", "--fmu-dir", str(FMU_DIR), "--set"]
    assert main([*args, "Arm.payload_mass=-1"]) == 2
    err = capsys.readouterr().err
    assert "--set: Arm.payload_mass: payload_mass must be a finite number >= 0, got -1" in err
    assert not (tmp_path / "results").exists()
    system = load_scenario(str(path)).scheme_system("proposed", {"Arm.coulomb_friction": 1})
    assert system.component("Arm").parameters["coulomb_friction"] == [1.0, 1.0, 1.0]
