"""The compiled cores' cache (fmu_sources.compiled.jit) as users meet it: built FMUs in a plain fmpy host.

Each run is a new Python process that never imports the project (fmpy only, a clean environment, its
own working folder), with DMP_COSIM_CACHE pointing at a folder of the test. The first run with an
empty folder compiles and writes it; a later run loads it (it writes nothing); a corrupt cache, or
one that cannot be written, falls back to compiling, and every run gives the same numbers.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from fmu_sources.compiled import jit
from tests.fmu_fixtures import build_all

#: FMUs whose cores hold the DMP, impedance-law and arm kernels
FMUS = ("CoupledDmpController_panda", "Arm_panda", "CoupledDmp")

HOST = r"""
import json, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
path, steps = sys.argv[1], int(sys.argv[2])
md = read_model_description(path)
fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName="cache")
outputs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
fmu.instantiate()
fmu.setupExperiment(startTime=0.0)
fmu.enterInitializationMode()
fmu.exitInitializationMode()
for i in range(steps):
    fmu.doStep(i * 1e-3, 1e-3)
print(json.dumps(list(fmu.getReal(outputs))))
fmu.terminate()
fmu.freeInstance()
"""


@pytest.fixture(scope="module")
def fmu_paths():
    return build_all()


def plain_host_run(fmu: Path, cache: Path, cwd: Path, steps: int = 20) -> list[float]:
    """The outputs after ``steps`` steps of ``fmu`` in a new plain fmpy process using ``cache``."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env["DMP_COSIM_CACHE"] = str(cache)
    done = subprocess.run(
        [sys.executable, "-c", HOST, str(fmu), str(steps)],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def cache_files(cache: Path) -> dict[str, tuple[int, int]]:
    """{relative path: (size, mtime_ns)} of every file under ``cache``."""
    return {
        str(p.relative_to(cache)): (p.stat().st_size, p.stat().st_mtime_ns) for p in cache.rglob("*") if p.is_file()
    }


@pytest.mark.parametrize("name", FMUS)
def test_first_run_compiles_into_the_cache_and_a_later_run_loads_it_unchanged(fmu_paths, tmp_path, name):
    cache = tmp_path / "cache"
    first = plain_host_run(fmu_paths[name], cache, tmp_path)
    written = cache_files(cache)
    assert any(path.endswith(".nbc") for path in written), "the first run wrote no compiled code"
    assert all(path.split("/")[0].endswith(jit.sources_digest()) for path in written)  # content-named folders
    later = plain_host_run(fmu_paths[name], cache, tmp_path)
    assert later == first
    assert cache_files(cache) == written, "a later run recompiled instead of loading the cache"


@pytest.mark.parametrize("name", FMUS[:2])
def test_a_corrupt_cache_falls_back_to_compiling(fmu_paths, tmp_path, name):
    cache = tmp_path / "cache"
    reference = plain_host_run(fmu_paths[name], cache, tmp_path)
    for path in cache.rglob("*.nb?"):
        path.write_bytes(b"not a numba cache file" if path.suffix == ".nbi" else path.read_bytes()[:7])
    assert plain_host_run(fmu_paths[name], cache, tmp_path) == reference
    assert plain_host_run(fmu_paths[name], cache, tmp_path) == reference  # rewritten by the run before


@pytest.mark.parametrize("name", FMUS[:2])
def test_a_cache_folder_that_cannot_be_created_means_compiling_in_each_process(fmu_paths, tmp_path, name):
    blocker = tmp_path / "a-file"
    blocker.write_text("a file where the cache folder would go")
    reference = plain_host_run(fmu_paths[name], tmp_path / "cache", tmp_path)
    assert plain_host_run(fmu_paths[name], blocker / "cache", tmp_path) == reference
    assert blocker.is_file()


def test_the_cache_folder_follows_the_kernel_sources(tmp_path):
    copy = tmp_path / "kernels"
    shutil.copytree(jit.KERNELS, copy, ignore=shutil.ignore_patterns("__pycache__"))
    assert jit.sources_digest(copy) == jit.sources_digest()  # an unpacked copy finds the same folder
    module = next(copy.glob("[!_]*.py"))
    module.write_text(module.read_text() + "\n# changed\n")
    assert jit.sources_digest.__wrapped__(copy) != jit.sources_digest()  # a changed kernel: a new folder


def test_cache_root_is_DMP_COSIM_CACHE_else_the_user_cache(monkeypatch, tmp_path):
    monkeypatch.setenv("DMP_COSIM_CACHE", str(tmp_path / "here"))
    assert jit.cache_root() == tmp_path / "here"
    monkeypatch.delenv("DMP_COSIM_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert jit.cache_root() == tmp_path / "xdg" / "dmp-cosim" / "numba"
