"""The standalone FMUs as users get them (``dmp-cosim build --standalone``): what every kind must do.

Per FMU: the same interface as the Python flavour; ``fmpy validate`` and ``check-fmu --fuzz 300
--hosts`` clean; a binary that links libc and libm only (win64: KERNEL32 and the C runtime), under
2 MB; the shipped cross-check reproduced in fmpy, Ecos and libcosim and in the project's plain C
driver; the win64 binary under wine equal to the linux64 one; ``sources/`` rebuilt with CMake giving
the same outputs; runs with no Python of the builder (a Python 3.12 venv with fmpy and nothing of the
project; the C driver with an empty environment, and with the build venv and the project hidden; Ecos
under ``env -i`` on a copy). The kinds' own parameters are tested in tests/fmus/test_standalone_<kind>.py,
whole systems (SSP, system FMU, the paper's table) in tests/fmus/test_standalone_systems.py.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from co_sim import conformance
from co_sim.conformance.hosts import ecos_executable, read_ecos_csv
from co_sim.export import driver
from co_sim.export.crosscheck import crosscheck_files, read_options, read_table, run_crosscheck
from co_sim.export.standalone import KIND_SOURCES, build_standalone, kind_of
from co_sim.export.targets import targets
from tests.fmu_fixtures import ROOT, build_all, crosscheck_folder

pytestmark = pytest.mark.slow  # builds the standalone FMUs
OUT = ROOT / "build" / "standalone"
MODELS = [t.model_name for t in targets() if kind_of(t) in KIND_SOURCES]
MAX_BYTES = 2 * 1024 * 1024
LINUX_LIBRARIES = {"libc.so.6", "libm.so.6"}
HAS_WINE = any(Path(p).is_file() for p in driver.WINE_CANDIDATES)


@pytest.fixture(scope="session")
def standalone() -> dict[str, Path]:
    return build_standalone(OUT, progress=lambda message: None)


@pytest.fixture(scope="session")
def python_flavour() -> dict[str, Path]:
    return build_all()


def _worst(table: np.ndarray, ref: np.ndarray) -> float:
    return float((np.abs(table[:, 1:] - ref[:, 1:]) / np.maximum(np.abs(ref[:, 1:]), 1.0)).max())


def _interface(md) -> list[tuple]:
    return [
        (
            v.name,
            v.valueReference,
            v.type,
            v.causality,
            v.variability,
            v.initial,
            v.unit,
            v.declaredType and v.declaredType.name,
            v.min,
            v.max,
            v.start,
            v.description,
        )  # fmt: skip
        for v in md.modelVariables
    ]


@pytest.mark.parametrize("model", MODELS)
def test_the_interface_is_the_python_flavours_with_its_own_guid(standalone, python_flavour, model):
    ours = read_model_description(str(standalone[model]))
    theirs = read_model_description(str(python_flavour[model]))
    assert _interface(ours) == _interface(theirs)
    assert [u.name for u in ours.unitDefinitions] == [u.name for u in theirs.unitDefinitions]
    assert [(o.variable.name, [d.name for d in o.dependencies]) for o in ours.outputs] == [
        (o.variable.name, [d.name for d in o.dependencies]) for o in theirs.outputs
    ]
    assert ours.guid != theirs.guid
    assert "Standalone flavour: plain C99, no Python at run time" in ours.description
    python = f"CPython {sys.version_info.major}.{sys.version_info.minor}"
    assert python in theirs.description and "numpy==" in theirs.description
    if any(t.robot for t in targets() if t.model_name == model):
        assert " pin==" in theirs.description  # Pinocchio under its pip name
    with zipfile.ZipFile(standalone[model]) as z:
        assert "no Python at run time" in z.read("documentation/index.html").decode()
    with zipfile.ZipFile(python_flavour[model]) as z:
        assert python in z.read("documentation/index.html").decode()
    assert ours.coSimulation.needsExecutionTool is False
    assert ours.coSimulation.canGetAndSetFMUstate and ours.coSimulation.canSerializeFMUstate
    assert validate_fmu(str(standalone[model])) == []


@pytest.mark.parametrize("model", MODELS)
def test_the_binaries_link_only_the_c_runtime_and_the_fmu_is_small(standalone, model, tmp_path):
    fmu = standalone[model]
    assert fmu.stat().st_size < MAX_BYTES
    with zipfile.ZipFile(fmu) as z:
        z.extractall(tmp_path)
        names = z.namelist()
    assert {n.split("/")[1] for n in names if n.startswith("binaries/")} == {"linux64", "win64"}
    so = tmp_path / "binaries" / "linux64" / f"{model}.so"
    dynamic = subprocess.run(["objdump", "-p", str(so)], capture_output=True, text=True, check=True).stdout
    needed = {line.split()[1] for line in dynamic.splitlines() if line.strip().startswith("NEEDED")}
    assert needed <= LINUX_LIBRARIES, needed
    versions = {word for word in dynamic.split() if word.startswith("GLIBC_")}
    newest = max(tuple(int(x) for x in v.removeprefix("GLIBC_").split(".")) for v in versions)
    assert newest <= (2, 17), versions
    dll = tmp_path / "binaries" / "win64" / f"{model}.dll"
    imports = subprocess.run(["objdump", "-p", str(dll)], capture_output=True, text=True, check=True).stdout
    dlls = {line.split(":", 1)[1].strip() for line in imports.splitlines() if "DLL Name:" in line}
    assert all(d == "KERNEL32.dll" or d.startswith("api-ms-win-crt-") for d in dlls), dlls
    exported = subprocess.run(["objdump", "-T", str(so)], capture_output=True, text=True, check=True).stdout
    assert {w for w in exported.split() if w.startswith("fmi2")} >= {"fmi2Instantiate", "fmi2DoStep"}
    assert not [w for w in exported.split() if w.startswith(("model_", "dyn_", "reference_"))]


@pytest.mark.parametrize("host", ["fmpy", "ecos", "libcosim"])
@pytest.mark.parametrize("model", MODELS)
def test_the_crosscheck_passes_in_every_host(standalone, model, host, tmp_path):
    report = run_crosscheck(standalone[model], crosscheck_folder(standalone[model], tmp_path), host)
    assert report["passed"], report


@pytest.fixture(scope="session")
def linux_tables(standalone) -> dict[str, tuple]:
    return {model: driver.run_crosscheck(standalone[model], "linux64") for model in MODELS}


@pytest.mark.parametrize("model", MODELS)
def test_the_linux64_binary_in_a_plain_c_host_reproduces_the_reference(linux_tables, model):
    names, table, ref = linux_tables[model]
    assert table.shape == ref.shape
    assert _worst(table, ref) <= 1e-9


@pytest.mark.skipif(not HAS_WINE, reason="needs wine64 (apt-get install wine64)")
@pytest.mark.parametrize("model", MODELS)
def test_the_win64_binary_under_wine_equals_the_linux64_one(standalone, linux_tables, model):
    _, linux, _ = linux_tables[model]
    _, windows, _ = driver.run_crosscheck(standalone[model], "win64")
    assert windows.shape == linux.shape
    assert _worst(windows, linux) <= 1e-12


@pytest.mark.skipif(shutil.which("cmake") is None, reason="needs cmake")
@pytest.mark.parametrize("model", MODELS)
def test_the_sources_rebuild_with_cmake_to_the_same_outputs(standalone, linux_tables, model, tmp_path):
    fmu = standalone[model]
    with zipfile.ZipFile(fmu) as z:
        z.extractall(tmp_path / "fmu")
    build = tmp_path / "cmake"
    for command in (["cmake", "-S", str(tmp_path / "fmu" / "sources"), "-B", str(build), "-DCMAKE_BUILD_TYPE=Release"],
                    ["cmake", "--build", str(build)]):  # fmt: skip
        done = subprocess.run(command, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    shutil.copy2(build / f"{model}.so", tmp_path / "fmu" / "binaries" / "linux64" / f"{model}.so")
    rebuilt = tmp_path / f"{model}.fmu"
    with zipfile.ZipFile(rebuilt, "w") as z:
        for path in sorted((tmp_path / "fmu").rglob("*")):
            if path.is_file():
                z.write(path, path.relative_to(tmp_path / "fmu").as_posix())
    _, table, _ = driver.run_crosscheck(rebuilt, "linux64")
    assert _worst(table, linux_tables[model][1]) <= 1e-12


# -- independence: no Python of the builder ---------------------------------------------------------------
OTHER_PYTHON_SCRIPT = r"""
import csv, io, json, sys, zipfile
import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave


def table(z, name):
    rows = list(csv.reader(io.TextIOWrapper(z.open(name))))
    return [h.strip() for h in rows[0]], np.array(rows[1:], dtype=float)

# every FMU instantiated in this one process and stepped in turn: the cross-check inputs, the reference outputs
runs = []
for i, path in enumerate(sys.argv[1:]):
    unzipdir = extract(path)
    md = read_model_description(unzipdir)
    name = md.coSimulation.modelIdentifier
    vr = {v.name: v.valueReference for v in md.modelVariables}
    with zipfile.ZipFile(path) as z:
        in_names, u = table(z, f"documentation/crosscheck/{name}_in.csv")
        out_names, ref = table(z, f"documentation/crosscheck/{name}_ref.csv")
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=name, instanceName=f"i{i}")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    inputs = [vr[n] for n in in_names[1:]]
    if inputs:
        fmu.setReal(inputs, list(u[0, 1:]))
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    runs.append((name, fmu, u, ref, inputs, [vr[n] for n in out_names[1:]]))
worst = {}
h = 1e-3
for k in range(len(runs[0][2])):
    for name, fmu, u, ref, inputs, outputs in runs:
        if k > 0:
            if inputs:
                fmu.setReal(inputs, list(u[k - 1, 1:]))
            fmu.doStep(currentCommunicationPoint=(k - 1) * h, communicationStepSize=h)
        y = np.array(fmu.getReal(outputs))
        r = ref[k, 1:]
        worst[name] = max(worst.get(name, 0.0), float((np.abs(y - r) / np.maximum(np.abs(r), 1.0)).max()))
for name, fmu, *_ in runs:
    fmu.terminate()
    fmu.freeInstance()
print(json.dumps({"python": sys.version.split()[0], "worst": worst}))
"""


def test_every_standalone_fmu_runs_in_one_process_of_another_python(standalone, other_python, tmp_path):
    copies = []
    for model in MODELS:  # copies in a folder of their own: nothing of the build is reachable
        copies.append(tmp_path / f"{model}.fmu")
        shutil.copy2(standalone[model], copies[-1])
    env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp_path), "TMPDIR": str(tmp_path)}
    done = subprocess.run([str(other_python), "-c", OTHER_PYTHON_SCRIPT, *map(str, copies)], capture_output=True,
                          text=True, env=env, cwd=tmp_path, timeout=900)  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    result = json.loads(done.stdout.splitlines()[-1])
    assert result["python"].startswith("3.12")
    assert set(result["worst"]) == set(MODELS)
    assert max(result["worst"].values()) <= 1e-9, result


#: runs a command with tmpfs mounted over its first two arguments (in a mount namespace of its own)
HIDE_TWO_FOLDERS = 'mount -t tmpfs none "$0" && mount -t tmpfs none "$1" && shift && exec "$@"'


@pytest.mark.skipif(
    os.geteuid() != 0 or shutil.which("unshare") is None, reason="hiding folders needs root and unshare (util-linux)"
)
def test_a_copy_runs_with_the_build_venv_and_the_project_hidden(standalone, linux_tables, tmp_path):
    """As if the build venv had been moved away: the venv and the project's folder (with build/) are
    replaced by empty ones for the C driver, which runs a copy of each FMU."""
    launcher = ("unshare", "--mount", "sh", "-c", HIDE_TWO_FOLDERS, sys.prefix, str(ROOT))
    hidden = 'test -z "$(ls -A "$0")" && test ! -e "$1"'  # the project's folder empty, the venv's Python gone
    probe = subprocess.run([*launcher, "sh", "-c", hidden, str(ROOT), sys.executable], capture_output=True, text=True)
    assert probe.returncode == 0, probe
    for model in MODELS:
        copy = shutil.copy2(standalone[model], tmp_path / f"{model}.fmu")
        _, table, ref, _ = driver.time_crosscheck(copy, "linux64", launcher=launcher)
        assert table.shape == ref.shape
        assert _worst(table, linux_tables[model][1]) == 0.0, model


@pytest.mark.parametrize("model", MODELS)
def test_ecos_runs_a_copy_under_env_i(standalone, model, tmp_path):
    copy = tmp_path / f"{model}.fmu"
    shutil.copy2(standalone[model], copy)
    folder = crosscheck_folder(copy, tmp_path)
    if len(read_table(crosscheck_files(model, folder)["in"])[0]) > 1:
        pytest.skip("Ecos's command line cannot feed an FMU's inputs: tests/fmus/test_standalone_systems.py runs SSPs")
    _, ref = read_table(crosscheck_files(model, folder)["ref"])
    opt = read_options(crosscheck_files(model, folder)["opt"])
    ecos = shutil.copy2(ecos_executable(), tmp_path / "ecos")  # out of the venv, too
    command = ["env", "-i", str(ecos), "simulate", "--path", str(copy), "--stepSize", repr(opt["StepSize"]),
               "--stopTime", repr(opt["StopTime"] + 0.5 * opt["StepSize"]), "-l", "warn"]  # fmt: skip
    done = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    results = read_ecos_csv(tmp_path / f"{model}.csv")
    assert len(results.time) == len(ref)
    names = read_table(crosscheck_files(model, folder)["ref"])[0][1:]
    for j, name in enumerate(names):  # Ecos prints 6 decimals
        scale = np.maximum(np.abs(ref[:, j + 1]), 1.0)
        assert (np.abs(results[f"instance.{name}"] - ref[:, j + 1]) / scale).max() < 1e-6, name


def test_the_cli_builds_the_standalone_flavour(tmp_path):
    exe = Path(sys.executable).with_name("dmp-cosim")
    out = tmp_path / "sa"
    command = [str(exe), "build", "--standalone", "--platform", "linux64", "--robot", "cartesian3", "--out", str(out)]
    done = subprocess.run(command, capture_output=True, text=True, timeout=1800, env=os.environ)
    assert done.returncode == 0, done.stderr[-2000:]
    built = sorted(p.stem for p in out.glob("*.fmu"))
    assert built == sorted(t.model_name for t in targets(("cartesian3",)) if kind_of(t) in KIND_SOURCES)
    for model in built:
        with zipfile.ZipFile(out / f"{model}.fmu") as z:
            assert {n.split("/")[1] for n in z.namelist() if n.startswith("binaries/")} == {"linux64"}
    again = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0 and again.stdout.count("up to date") == len(built)
    bad = subprocess.run([str(exe), "build", "--standalone", "--platform", "darwin64"], capture_output=True, text=True)
    assert bad.returncode != 0 and "darwin64" in bad.stderr


def test_check_fmu_with_300_fuzz_cases_and_both_hosts_is_clean_on_every_standalone_fmu(standalone, tmp_path):
    """``dmp-cosim check-fmu --fuzz 300 --hosts``: no crash, hang, abnormal exit, silent NaN, illegal call
    answered fmi2OK, bad value accepted or mismatch; 20 runs in each of Ecos and libcosim, on copies."""
    copies = []
    for model in MODELS:
        copies.append(tmp_path / f"{model}.fmu")
        shutil.copy2(standalone[model], copies[-1])
    out = tmp_path / "check.json"
    command = [str(Path(sys.executable).with_name("dmp-cosim")), "check-fmu", "--fuzz", "300", "--hosts"]
    done = subprocess.run([*command, *map(str, copies), "--json", str(out)], capture_output=True, text=True,
                          timeout=2400)  # fmt: skip
    assert done.returncode == 0, done.stdout[-4000:]
    report = json.loads(out.read_text())
    assert report["passed"] and [entry["model_identifier"] for entry in report["fmus"]] == MODELS
    for entry in report["fmus"]:
        summary = entry["summary"]
        assert all(summary[c] == 0 for c in conformance.CLASSES), (entry["model_identifier"], summary)
        assert summary["hosts"] == {
            "Ecos": {"runs": 20, "abnormal_exits": 0},
            "libcosim": {"runs": 20, "abnormal_exits": 0},
        }
