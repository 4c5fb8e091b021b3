"""Each Python FMU runs its own code, whatever else the process has loaded (issue 22).

A plain fmpy process (one that never imports the project) holds several FMUs at once, their
instances created, stepped and freed interleaved: each gives the outputs it gives alone in a
process of its own. Two builds of one FMU from different sources (the second's GoalStep core
doubles its outputs) run side by side, each with its own build's code, in either order. The
mechanism: each slave script imports its FMU's copy of the bundled packages apart from the others
(co_sim.export.targets.ISOLATED_IMPORT) under a module name unique to the model and the sources.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from co_sim.export.fmu_build import build_fmus
from co_sim.export.targets import PACKAGES
from tests.fmu_fixtures import ROOT, build_all

STEPS = 40

_HOST = r"""
import json, math, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

paths, steps, free_early = sys.argv[1:-2], int(sys.argv[-2]), sys.argv[-1] == "free_early"
fmus = []
for k, path in enumerate(paths):
    md = read_model_description(path)
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=f"fmu{k}")
    inputs = [v.valueReference for v in md.modelVariables if v.causality == "input"]
    outputs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    fmus.append((slave, inputs, outputs, []))
for slave, *_ in fmus:  # every instance made before any is initialized
    slave.instantiate()
for slave, *_ in fmus:
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
for i in range(steps):
    t = i * 1e-3
    for k, (slave, inputs, outputs, rows) in enumerate(fmus):
        if free_early and k == 0 and i > steps // 2:
            continue
        slave.setReal(inputs, [0.01 * math.sin(10 * t + j) for j in range(len(inputs))])
        rows.append(slave.getReal(outputs))
        slave.doStep(t, 1e-3)
    if free_early and i == steps // 2:  # the first FMU freed while the others step on
        fmus[0][0].terminate()
        fmus[0][0].freeInstance()
for k, (slave, *_) in enumerate(fmus):
    if not (free_early and k == 0):
        slave.terminate()
        slave.freeInstance()
print(json.dumps([rows for *_, rows in fmus]))
"""


def run_together(paths: list[Path], cwd: Path, free_early: bool = False) -> list[np.ndarray]:
    """The outputs of each FMU of ``paths``, all held at once in one plain fmpy process."""
    done = subprocess.run(
        [sys.executable, "-c", _HOST, *map(str, paths), str(STEPS), "free_early" if free_early else "all"],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=cwd,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return [np.array(rows) for rows in json.loads(done.stdout.strip().splitlines()[-1])]


@pytest.mark.slow  # 9 processes, each loading the FMUs
def test_every_fmu_kind_at_once_in_one_process_gives_its_own_outputs(tmp_path):
    fmus = build_all()
    names = sorted(fmus)
    together = run_together([fmus[name] for name in names], tmp_path)
    interleaved_freeing = run_together([fmus[name] for name in reversed(names)], tmp_path, free_early=True)
    for k, name in enumerate(names):
        (alone,) = run_together([fmus[name]], tmp_path)
        assert np.array_equal(together[k], alone), name
        other = interleaved_freeing[len(names) - 1 - k]  # the first of them freed halfway: its first half
        assert len(other) == (STEPS // 2 + 1 if k == len(names) - 1 else STEPS)
        assert np.array_equal(other, alone[: len(other)]), name


@pytest.mark.slow  # builds the robot-independent FMUs from a second copy of the sources
def test_two_builds_of_one_fmu_each_run_their_own_code(tmp_path):
    sources = tmp_path / "other_checkout"
    for package in PACKAGES:
        shutil.copytree(ROOT / package, sources / package, ignore=shutil.ignore_patterns("__pycache__"))
    core = sources / "fmu_sources" / "cores" / "goal_step.py"
    line = "        y[:] = self._after_y if t >= self._threshold else self._before_y\n"
    assert line in core.read_text()
    core.write_text(core.read_text().replace(line, line + "        y *= 2.0  # the second build's change\n"))
    first = build_all()["GoalStep"]
    second = build_fmus(tmp_path / "fmus", robots=(), progress=lambda message: None, sources=sources)["GoalStep"]
    a, b = run_together([first, second], tmp_path)
    b_first, a_second = run_together([second, first], tmp_path)
    (alone,) = run_together([first], tmp_path)
    assert np.any(alone != 0.0)
    for a_run, b_run in ((a, b), (a_second, b_first)):
        assert np.array_equal(a_run, alone)
        assert np.array_equal(b_run, 2.0 * alone)
