"""The FMUs of every arm beyond the default two pass what the default FMUs pass: fmpy validate, a
complete modelDescription (units, descriptions), the dynamic conformance check with runs in Ecos and
libcosim, and a run in the Ecos C++ host with the user's plain environment."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest
from fmpy.validation import validate_fmu

from co_sim import conformance
from co_sim.conformance.hosts import ecos_executable, read_ecos_csv
from co_sim.export.fmu_build import build_fmus
from fmu_sources.interface import catalogue
from tests.fmu_fixtures import FMU_DIR
from tests.hosts.test_interop import host_environment

#: the catalogue's arms that a plain ``dmp-cosim build`` does not build
EXTRA_ARMS = tuple(name for name in catalogue.robot_names() if name not in ("cartesian3", "panda"))
EXTRA_FMUS = tuple(f"{family}_{arm}" for arm in EXTRA_ARMS for family in ("CoupledDmpController", "Arm"))


@pytest.fixture(scope="module")
def fmu_paths() -> dict[str, Path]:
    return build_fmus(FMU_DIR, robots=EXTRA_ARMS, progress=lambda message: None)


@pytest.mark.parametrize("name", EXTRA_FMUS)
def test_fmpy_validate_finds_no_problem(fmu_paths, name):
    assert validate_fmu(str(fmu_paths[name])) == []


@pytest.mark.parametrize("name", EXTRA_FMUS)
def test_every_variable_has_a_description_and_a_declared_unit(fmu_paths, name):
    with zipfile.ZipFile(fmu_paths[name]) as z:
        root = ElementTree.fromstring(z.read("modelDescription.xml"))
        docs = z.read("documentation/index.html").decode()
    units = {u.get("name") for u in root.find("UnitDefinitions")}
    for sv in root.find("ModelVariables"):
        assert sv.get("description"), sv.get("name")
        real = sv.find("Real")
        if real is not None:
            assert real.get("unit") in units, sv.get("name")
        assert sv.get("name") in docs
    assert "q_home" in docs  # the chosen start posture is stated


@pytest.mark.parametrize("arm", ["ur5", "xarm7"])
def test_check_fmu_passes_with_fuzz_cases_and_runs_in_ecos_and_libcosim(fmu_paths, arm, tmp_path):
    """0 crashes, hangs, abnormal exits, silent NaNs, illegal calls answered fmi2OK, bad values accepted,
    mismatches; 20 runs in each host (a 6-joint and a 7-joint arm)."""
    names = [f"CoupledDmpController_{arm}", f"Arm_{arm}"]
    for name in names:
        shutil.copyfile(fmu_paths[name], tmp_path / f"{name}.fmu")
    out = tmp_path / "check.json"
    command = [str(Path(sys.executable).with_name("dmp-cosim")), "check-fmu", "--fuzz", "50", "--hosts"]
    command += [str(tmp_path / f"{name}.fmu") for name in names] + ["--json", str(out)]
    done = subprocess.run(command, capture_output=True, text=True, timeout=1200)
    print(done.stdout)
    assert done.returncode == 0, done.stdout[-4000:]
    report = json.loads(out.read_text())
    assert report["passed"] and [entry["model_identifier"] for entry in report["fmus"]] == names
    for entry in report["fmus"]:
        summary = entry["summary"]
        assert all(summary[c] == 0 for c in conformance.CLASSES), summary
        assert summary["hosts"] == {
            "Ecos": {"runs": 20, "abnormal_exits": 0},
            "libcosim": {"runs": 20, "abnormal_exits": 0},
        }


@pytest.mark.parametrize("name", EXTRA_FMUS)
def test_each_fmu_runs_in_the_ecos_cpp_host(fmu_paths, name, tmp_path):
    fmu = fmu_paths[name]
    cmd = [str(ecos_executable()), "simulate", "--path", str(fmu), "--stepSize", "0.002", "--stopTime", "0.041"]
    done = subprocess.run(cmd, cwd=tmp_path, env=host_environment(), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    results = read_ecos_csv(tmp_path / f"{name}.csv")
    assert len(results.time) == 21
    assert np.isfinite(results.data).all()
