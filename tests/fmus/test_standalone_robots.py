"""The standalone flavour for every catalogue arm and for a URDF (``dmp-cosim build --standalone --robot``):
each robot's controller and arm build for linux64, pass ``fmpy validate`` and reproduce their shipped
cross-check (the Python core's outputs) in the plain C driver and in fmpy. The default robots
(cartesian3, panda) are tested in depth in tests/fmus/test_standalone*.py; this is the breadth.
"""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy.validation import validate_fmu

from co_sim.export import driver
from co_sim.export.crosscheck import run_crosscheck
from fmu_sources.interface import catalogue
from plant.robots import urdf_path

pytestmark = pytest.mark.slow  # a build per robot
OTHER_ROBOTS = [name for name in catalogue.ROBOTS if name not in catalogue.DEFAULT_ROBOTS]
URDF_ROBOT = "panda_hand_arm"  # the Panda's URDF from example-robot-data, controlled at panda_hand


def _build(robot_args: list[str], out: Path) -> dict[str, Path]:
    exe = Path(sys.executable).with_name("dmp-cosim")
    command = [str(exe), "build", "--standalone", "--platform", "linux64", "--out", str(out), *robot_args]
    done = subprocess.run(command, capture_output=True, text=True, timeout=1800)
    assert done.returncode == 0, done.stderr[-3000:]
    return {p.stem: p for p in out.glob("*.fmu")}


def _check(fmu: Path, folder: Path) -> None:
    assert validate_fmu(str(fmu)) == []
    names, table, ref = driver.run_crosscheck(fmu, "linux64")
    assert table.shape == ref.shape
    worst = float((np.abs(table[:, 1:] - ref[:, 1:]) / np.maximum(np.abs(ref[:, 1:]), 1.0)).max())
    assert worst <= 1e-9, (fmu.stem, worst)
    folder.mkdir()
    with zipfile.ZipFile(fmu) as z:
        for name in z.namelist():
            if name.startswith("documentation/crosscheck/"):
                (folder / Path(name).name).write_bytes(z.read(name))
    report = run_crosscheck(fmu, folder, "fmpy")
    assert report["passed"], report


@pytest.mark.parametrize("robot", OTHER_ROBOTS)
def test_every_catalogue_arm_builds_standalone_and_reproduces_its_crosscheck(robot, tmp_path):
    built = _build(["--robot", robot], tmp_path / "fmus")
    for model in (f"CoupledDmpController_{robot}", f"Arm_{robot}"):
        _check(built[model], tmp_path / model)


def test_a_urdf_builds_standalone_and_reproduces_its_crosscheck(tmp_path):
    robot_args = ["--robot", str(urdf_path("panda")), "--ee-frame", "panda_hand", "--name", URDF_ROBOT]
    built = _build(robot_args, tmp_path / "fmus")
    for model in (f"CoupledDmpController_{URDF_ROBOT}", f"Arm_{URDF_ROBOT}"):
        _check(built[model], tmp_path / model)
