"""The standalone FMUs in whole systems, as users run them: the paper's scenarios and table
(``dmp-cosim run / reproduce --standalone``), the SSP package (``export-ssp --standalone``) in Ecos and
libcosim with nothing of the builder around them, and the system FMU (``export-fmu --standalone``).

The standalone flavour must give the Python flavour's numbers: every paper scenario and scheme within
1e-9 m on p, the reproduced table with the same pass / differs / FAIL in every row and its numbers
within 1e-6 (relative).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy.util import read_csv

from co_sim.cli import main
from co_sim.conformance.hosts import ecos_executable, read_ecos_csv, run_jacobi, ssp_experiment
from co_sim.export.standalone import build_standalone
from co_sim.paper.reproduce import PAPER_SCENARIOS
from co_sim.simulation.scenarios import load_scenario, run_scheme
from co_sim.system_export.system_fmu import platforms_of
from tests.fmu_fixtures import FMU_DIR, ROOT, build_all

pytestmark = pytest.mark.slow  # builds the standalone FMUs
STANDALONE_DIR = ROOT / "build" / "standalone"
# the Panda's scenarios step at 2 ms, where the Jacobi algorithm of Ecos and libcosim diverges (export-ssp warns)
SSP_SCENARIOS = ("paper-bounded",)


@pytest.fixture(scope="module")
def standalone() -> dict[str, Path]:
    return build_standalone(STANDALONE_DIR, progress=lambda message: None)


@pytest.fixture(scope="module")
def python_flavour() -> dict[str, Path]:
    return build_all()


def _p_columns(names: list[str]) -> list[int]:
    return [j for j, name in enumerate(names) if ".p[" in name]


@pytest.mark.parametrize("scenario", PAPER_SCENARIOS)
def test_every_paper_scheme_gives_the_python_flavours_p_within_1e_9_m(standalone, python_flavour, scenario):
    loaded = load_scenario(scenario)
    for scheme in loaded.schemes:
        ours = run_scheme(loaded, scheme, STANDALONE_DIR)
        theirs = run_scheme(loaded, scheme, FMU_DIR)
        assert ours.names == theirs.names
        assert np.array_equal(ours.time, theirs.time)
        p = _p_columns(ours.names)
        assert p, ours.names
        worst = float(np.abs(ours.data[:, p] - theirs.data[:, p]).max())
        assert worst <= 1e-9, f"{scenario} / {scheme}: p differs by {worst:.3g} m"
        scale = np.maximum(np.abs(theirs.data), 1.0)
        assert float((np.abs(ours.data - theirs.data) / scale).max()) <= 1e-6, f"{scenario} / {scheme}"


def test_reproduce_standalone_gives_the_python_flavours_table(standalone, python_flavour, tmp_path):
    tables = {}
    for flavour, extra in (("standalone", ["--standalone"]), ("python", ["--fmu-dir", str(FMU_DIR)])):
        out = tmp_path / flavour
        assert main(["reproduce", "--out", str(out), *extra]) == 0
        tables[flavour] = json.loads((out / "summary.json").read_text())
    ours, theirs = tables["standalone"], tables["python"]
    assert [(r["scenario"], r["claim"], r["result"]) for r in ours["claims"]] == [
        (r["scenario"], r["claim"], r["result"]) for r in theirs["claims"]
    ]
    assert "FAIL" not in {r["result"] for r in ours["claims"]}
    for a, b in zip(ours["claims"], theirs["claims"], strict=True):
        assert a["ours"] == pytest.approx(b["ours"], rel=1e-6), a["claim"]
    for metric, search in theirs["gain_searches"].items():
        assert ours["gain_searches"][metric]["gain"] == pytest.approx(search["gain"], rel=1e-6), metric
    assert ours["accepted"] == theirs["accepted"] is True


# -- the SSP package in hosts with nothing of the builder ------------------------------------------------
@pytest.fixture(scope="module")
def ssps(standalone, tmp_path_factory) -> dict[str, Path]:
    """``export-ssp --standalone`` of each of SSP_SCENARIOS, copied into a folder of its own."""
    folder = tmp_path_factory.mktemp("standalone_ssp")
    out = {}
    for scenario in SSP_SCENARIOS:
        out[scenario] = folder / f"{scenario}.ssp"
        assert main(["export-ssp", scenario, "--standalone", "--out", str(out[scenario])]) == 0
        with zipfile.ZipFile(out[scenario]) as z:
            fmus = [n for n in z.namelist() if n.endswith(".fmu")]
            assert fmus
            for name in fmus:  # the package carries the standalone flavour
                with z.open(name) as f, zipfile.ZipFile(f) as inner:
                    assert {n.split("/")[1] for n in inner.namelist() if n.startswith("binaries/")} == {
                        "linux64",
                        "win64",
                    }
    return out


@pytest.fixture(scope="module")
def jacobi(standalone) -> dict:
    """The Ecos / libcosim algorithm (fixed-step Jacobi) on the standalone FMUs through fmpy."""
    return {s: run_jacobi(load_scenario(s).scheme_system("proposed"), STANDALONE_DIR) for s in SSP_SCENARIOS}


@pytest.mark.parametrize("scenario", SSP_SCENARIOS)
def test_ecos_runs_the_standalone_ssp_under_env_i(ssps, jacobi, scenario, tmp_path):
    ssp = shutil.copy2(ssps[scenario], tmp_path / f"{scenario}.ssp")
    ecos = shutil.copy2(ecos_executable(), tmp_path / "ecos")  # out of the venv, too
    experiment = ssp_experiment(ssp)  # the scenario's step, stop time and parameter set, from the package
    command = ["env", "-i", str(ecos), "simulate", "--path", str(ssp), "--stepSize", repr(experiment.step_size),
               "--stopTime", repr(experiment.stop_time + 0.5 * experiment.step_size), "-l", "warn",
               "--parameterSet", experiment.parameter_set]  # fmt: skip
    done = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]
    ecos_results = read_ecos_csv(tmp_path / f"{scenario}.csv", experiment.outputs or None)
    reference = jacobi[scenario].after_inputs
    n = len(reference.time)
    assert len(ecos_results.time) >= n
    for name in reference.names[1:]:  # Ecos prints 6 decimals
        assert float(np.abs(ecos_results[name][:n] - reference[name]).max()) < 1e-6, name


LIBCOSIM_SCRIPT = r"""
import csv, sys
from libcosimpy.CosimEnums import CosimVariableCausality, CosimVariableType
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimObserver import CosimObserver


ssp, out, step, steps = sys.argv[1], sys.argv[2], float(sys.argv[3]), int(sys.argv[4])
step_ns = int(round(step * 1e9))
execution = CosimExecution.from_ssp_file(ssp, step_size=step_ns)
observer = CosimObserver.create_last_value()
execution.add_observer(observer)
outputs = []
for info in execution.slave_infos():
    for var in execution.slave_variables(info.index):
        if var.causality == CosimVariableCausality.OUTPUT.value and var.type == CosimVariableType.REAL.value:
            outputs.append((f"{info.name.decode()}.{var.name.decode()}", info.index, var.reference))
rows = []
for k in range(1, steps + 1):  # the outputs after each step
    if not execution.simulate_until(k * step_ns):
        sys.exit(f"libcosim failed at step {k}: {execution.status()}")
    row = [k * step]
    for _, index, reference in outputs:
        row += observer.last_real_values(index, [reference])
    rows.append(row)
with open(out, "w", newline="") as f:
    writer = csv.writer(f)
    writer.writerow(["time"] + [name for name, _, _ in outputs])
    writer.writerows([[repr(x) for x in row] for row in rows])
"""


def test_libcosim_in_another_python_runs_the_standalone_ssp_under_env_i(ssps, jacobi, other_python, tmp_path):
    scenario = "paper-bounded"
    ssp = shutil.copy2(ssps[scenario], tmp_path / f"{scenario}.ssp")
    system = load_scenario(scenario).scheme_system("proposed")
    steps = 2000  # 2 s of the 10 s: every output compared at every step
    out = tmp_path / "libcosim.csv"
    command = ["env", "-i", f"HOME={tmp_path}", str(other_python), "-c", LIBCOSIM_SCRIPT, str(ssp), str(out),
               repr(system.step_size), str(steps)]  # fmt: skip
    done = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]
    with out.open() as f:
        names = f.readline().strip().split(",")
    table = np.loadtxt(out, delimiter=",", skiprows=1, ndmin=2)
    reference = jacobi[scenario].after_step
    assert set(names[1:]) <= set(reference.names)
    for j, name in enumerate(names[1:], start=1):
        expected = reference[name][1 : steps + 1]
        assert np.allclose(table[:, j], expected, rtol=1e-9, atol=1e-9), name


# -- the system FMU --------------------------------------------------------------------------------------
def test_the_standalone_system_fmu_lists_its_parts_platforms_and_reproduces_the_master(standalone, tmp_path):
    scenario = "paper-bounded"
    out = tmp_path / f"{scenario}.fmu"
    assert main(["export-fmu", scenario, "--standalone", "--out", str(out)]) == 0
    assert platforms_of(out) == {"linux64", "win64"}  # the parts' (fmpy's container also has darwin64)
    master = run_scheme(load_scenario(scenario), "proposed", STANDALONE_DIR)
    csv = tmp_path / "out.csv"
    fmpy = Path(sys.executable).with_name("fmpy")
    command = [str(fmpy), "simulate", str(out), "--output-interval", "0.001", "--output-file", str(csv)]
    subprocess.run(command, check=True, capture_output=True, timeout=600, cwd=tmp_path)
    rows = read_csv(str(csv))
    assert rows.shape[0] == len(master.time)
    assert np.abs(rows["time"] - master.time).max() < 1e-12
    for name in master.names[1:]:  # every output of every component, bit for bit
        assert np.abs(rows[name] - master[name]).max() < 1e-12, name
