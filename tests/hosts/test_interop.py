"""Drop-in interop, on the built artifacts: the SSP package (schema, two independent hosts), the
system FMU under ``fmpy simulate``, the FMUs in a C++ host, and the environment check.

Measured on paper-bounded (proposed), 10 s at 1 ms, against the fmpy master (``co_sim.simulation.master``):

* Ecos and libcosim (fixed-step Jacobi masters) agree with the master within 1e-4 m on the arm's
  p (measured 6.0e-5 m) and within 5e-4 m on e (measured 3.7e-4 m Ecos, 1.9e-4 m libcosim); a
  Jacobi master over the same FMUs reproduces each host to its printing precision (Ecos: 6
  decimals, 5e-7; libcosim: 1e-9 relative), so the whole difference is the one-step delay of
  Jacobi in the arm -> controller -> arm loop;
* the system FMU (fmpy's container) equals the master bit for bit (tolerance 1e-12).
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.util import read_csv
from lxml import etree

from co_sim.cli import main
from co_sim.conformance.hosts import (
    ecos_executable,
    jacobi_divergence,
    read_ecos_csv,
    run_ecos,
    run_jacobi,
    run_libcosim,
)
from co_sim.export.targets import targets
from co_sim.simulation.fmu_instance import FmuInstance
from co_sim.simulation.master import Master
from co_sim.simulation.results import Results
from co_sim.simulation.scenarios import load_scenario, run_scheme
from co_sim.system_export.ssp import NS, validate_ssp
from co_sim.system_export.system_fmu import fix_connection_types, platforms_of
from tests.fmu_fixtures import FMU_DIR, ROOT, build_all

SCENARIO = "paper-bounded"
SSP = ROOT / "build" / "ssp" / f"{SCENARIO}.ssp"
SYSTEM_FMU = ROOT / "build" / "system" / f"{SCENARIO}.fmu"
FMPY = str(Path(sys.executable).parent / "fmpy")
#: a sitecustomize that hides the packages named in DMPCOSIM_HIDE, as if they were not installed
HIDE_SHIM = """
import os, sys
_HIDDEN = set(filter(None, os.environ.get("DMPCOSIM_HIDE", "").split(",")))
class _Hide:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in _HIDDEN:
            raise ModuleNotFoundError(f"No module named {name!r} (hidden by the test)", name=name)
sys.meta_path.insert(0, _Hide())
"""


def host_environment(**extra: str) -> dict:
    """The environment of a host started by a user: no virtual environment, no Python variables."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "LD_PRELOAD", "VIRTUAL_ENV")}
    venv_bin = str(Path(sys.executable).parent)
    env["PATH"] = os.pathsep.join(p for p in env.get("PATH", "").split(os.pathsep) if p != venv_bin)
    return {**env, **extra}


@pytest.fixture(scope="module")
def fmu_paths():
    return build_all()


@pytest.fixture(scope="module")
def ssp(fmu_paths):
    """``dmp-cosim export-ssp paper-bounded`` from the repository root (writes build/ssp/)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(ROOT)
        assert main(["export-ssp", SCENARIO]) == 0
    return SSP


@pytest.fixture(scope="module")
def master():
    return run_scheme(load_scenario(SCENARIO), "proposed", FMU_DIR)


@pytest.fixture(scope="module")
def jacobi(fmu_paths):
    return run_jacobi(load_scenario(SCENARIO).scheme_system("proposed"), FMU_DIR)


def max_diff(a: Results, b: Results, name: str) -> float:
    return float(np.abs(a[name] - b[name]).max())


# -- 1. the SSP package -------------------------------------------------------------------------------
def test_export_ssp_writes_a_valid_package_with_parameters_units_and_experiment(ssp):
    assert ssp.is_file()
    assert validate_ssp(ssp) == []
    with zipfile.ZipFile(ssp) as z:
        names = set(z.namelist())
        root = etree.parse(io.BytesIO(z.read("SystemStructure.ssd"))).getroot()
    assert names == {
        "SystemStructure.ssd",
        "resources/Arm_cartesian3.fmu",
        "resources/CoupledDmpController_cartesian3.fmu",
        "resources/Disturbance.fmu",
    }
    assert root.prefix == "ssd" and root.get("version") == "1.0"
    components = {c.get("name"): c for c in root.iter(f"{{{NS['ssd']}}}Component")}
    assert set(components) == {"Arm", "Controller", "Disturbance"}
    assert len(root.findall(".//ssd:Connection", NS)) == 18  # 6 vector connections of 3
    params = {
        (c, p.get("name")): p[0]
        for c, el in components.items()
        for p in el.iterfind(".//ssv:Parameter", NS)
    }  # fmt: skip
    assert params["Arm", "q0[2]"].get("value") == "-0.2" and params["Arm", "q0[2]"].get("unit") == "m"
    assert params["Controller", "K_d[1]"].get("unit") == "N/m"
    assert (
        params["Controller", "coupling"].tag.endswith("Boolean")
        and params["Controller", "coupling"].get("value") == "true"
    )
    assert params["Controller", "law"].get("value") == "inverse_dynamics"
    assert params["Disturbance", "sine_omega"].get("unit") == "rad/s"
    assert {u.get("name") for u in root.iterfind("ssd:Units/ssc:Unit", NS)} >= {"m", "N", "N/m", "rad/s"}
    experiment = root.find("ssd:DefaultExperiment", NS)
    assert float(experiment.get("stopTime")) == 10.0
    assert float(root.find(".//osp:FixedStepAlgorithm", NS).get("baseStepSize")) == 1e-3


def test_validation_finds_schema_and_interface_problems(ssp, tmp_path):
    with zipfile.ZipFile(ssp) as z:
        entries = {n: z.read(n) for n in z.namelist()}
    ssd = entries["SystemStructure.ssd"].decode()
    broken = ssd.replace('version="1.0"', "", 1).replace('endConnector="tau[1]"', 'endConnector="torque[1]"', 1)
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(bad, "w") as z:
        for name, data in entries.items():
            z.writestr(name, broken if name == "SystemStructure.ssd" else data)
    problems = "\n".join(validate_ssp(bad))
    assert "version" in problems  # the schema: the required attribute is missing
    assert "Arm.torque[1] is not an input" in problems  # the FMU has no such connector


def test_export_ssp_names_bad_input(fmu_paths, tmp_path, capsys):
    assert main(["export-ssp", SCENARIO, "--scheme", "nope", "--out", str(tmp_path / "x.ssp")]) == 2
    assert "has no scheme 'nope'" in capsys.readouterr().err
    args = ["export-ssp", SCENARIO, "--set", "Controller.demo_file=demo.csv", "--out", str(tmp_path / "x.ssp")]
    assert main(args) == 2
    assert "Controller.demo_file" in capsys.readouterr().err


def test_export_ssp_warns_when_the_system_fails_under_the_jacobi_algorithm_of_the_hosts(fmu_paths, tmp_path, capsys):
    """experiment-payload at its 2 ms step: stable under the project's Gauss-Seidel master, but the Jacobi
    hosts' extra step of delay makes the Panda's loop diverge (the arm refuses the step); at 1 ms it runs.
    paper-bounded runs under Jacobi: no warning."""
    assert main(["export-ssp", "experiment-payload", "--out", str(tmp_path / "payload.ssp")]) == 0
    err = capsys.readouterr().err
    assert "warning: under the Jacobi algorithm of Ecos and libcosim" in err and "step_size = 0.002 s" in err
    assert "non-finite" in err and (tmp_path / "payload.ssp").is_file()
    system = load_scenario("experiment-payload").scheme_system("proposed", None)
    assert jacobi_divergence(dataclasses.replace(system, step_size=0.001), FMU_DIR) == ""
    assert main(["export-ssp", SCENARIO, "--out", str(tmp_path / "bounded.ssp")]) == 0
    assert "warning" not in capsys.readouterr().err


# -- 2. two independent hosts ----------------------------------------------------------------------
def test_ecos_command_line_runs_the_package_and_agrees_with_the_master(ssp, master, jacobi):
    ecos = run_ecos(ssp)  # ecos simulate --path build/ssp/paper-bounded.ssp --stepSize 0.001 --stopTime 10 ...
    assert np.allclose(ecos.time, master.time, atol=1e-9)
    assert ecos.names == master.names
    assert max_diff(ecos, master, "Arm.p") < 1e-4  # measured 6.0e-5 m
    assert max_diff(ecos, master, "Controller.e") < 5e-4  # measured 3.7e-4 m
    assert max_diff(ecos, master, "Controller.y_d") < 1e-6  # time only: the CSV's 6 decimals
    for name in master.names[1:]:  # Jacobi reproduces Ecos to its printing precision (6 decimals)
        assert max_diff(ecos, jacobi.after_inputs, name) < 1e-6, name


def test_libcosim_runs_the_package_and_agrees_with_the_master(ssp, master, jacobi):
    cosim = run_libcosim(ssp)
    assert np.allclose(cosim.time, master.time, atol=1e-9)
    assert cosim.names == master.names
    assert max_diff(cosim, master, "Arm.p") < 1e-4  # measured 6.0e-5 m
    assert max_diff(cosim, master, "Controller.e") < 5e-4  # measured 1.9e-4 m
    for name in master.names[1:]:  # Jacobi (sampled after the step) reproduces libcosim
        assert np.allclose(cosim[name], jacobi.after_step[name], rtol=1e-9, atol=1e-9), name


def _without_slave_script(ssp: Path, model: str, out: Path) -> Path:
    """A copy of the package whose FMU ``model`` lost its slave script: its fmi2Instantiate fails."""
    with zipfile.ZipFile(ssp) as package, zipfile.ZipFile(out, "w") as copy:
        for item in package.infolist():
            data = package.read(item)
            if item.filename == f"resources/{model}.fmu":
                buffer = io.BytesIO()
                with zipfile.ZipFile(io.BytesIO(data)) as fmu, zipfile.ZipFile(buffer, "w") as broken:
                    for entry in fmu.infolist():
                        if not (entry.filename.startswith("resources/dmpcosim_") and entry.filename.endswith(".py")):
                            broken.writestr(entry, fmu.read(entry))
                data = buffer.getvalue()
            copy.writestr(item, data)
    return out


def test_a_host_run_whose_instance_failed_is_a_failure_with_the_fmus_message(ssp, tmp_path, monkeypatch, capsys):
    """Ecos may go on after a failed fmi2Instantiate (exit 0, a CSV of zeros): the wrapper reports the
    run as failed, with the FMU's message, for Ecos, libcosim and its command line."""
    from co_sim.conformance import hosts

    broken = _without_slave_script(ssp, "Disturbance", tmp_path / "broken.ssp")
    for run in (run_ecos, run_libcosim):
        with pytest.raises(RuntimeError, match="fmi2Instantiate: the Python slave .* could not be made"):
            run(broken, stop_time=0.05)
    assert hosts.main(["ecos", str(broken), "--out", str(tmp_path / "x.csv"), "--stop-time", "0.05"]) == 1
    assert "fmi2Instantiate" in capsys.readouterr().err and not (tmp_path / "x.csv").exists()
    # a host that exits 0 and writes zeros after the FMU's message: still a failure
    fake = tmp_path / "ecos"
    fake.write_text(
        "#!/bin/sh\necho 'dmp-cosim FMU Disturbance.fmu: fmi2Instantiate: no instance' >&2\n"
        "printf 'time, Arm::p[1][REAL]\\n0.0, 0.0\\n0.001, 0.0\\n' > broken.csv\nexit 0\n"
    )
    fake.chmod(0o755)
    monkeypatch.setattr(hosts, "ecos_executable", lambda: fake)
    with pytest.raises(RuntimeError, match="exit code 0.*fmi2Instantiate: no instance"):
        run_ecos(broken, stop_time=0.05)
    assert hosts.fmu_failures("[error] Controller: exitInitializationMode: bad K_d\nsimulated 1 s") == [
        "[error] Controller: exitInitializationMode: bad K_d"
    ]


def test_the_hosts_command_line_says_what_it_ran_and_wrote(ssp, tmp_path, capsys):
    from co_sim.conformance import hosts

    out = tmp_path / "host.csv"
    assert hosts.main(["ecos", str(ssp), "--out", str(out), "--stop-time", "0.05"]) == 0
    err = capsys.readouterr().err
    assert f"running {ssp} in ecos: 0.05 s" in err and f"wrote {out}: 51 rows" in err


def test_both_hosts_apply_the_boolean_binding_of_the_conventional_scheme(fmu_paths, tmp_path):
    out = tmp_path / "conventional.ssp"
    assert main(["export-ssp", SCENARIO, "--scheme", "conventional", "--out", str(out)]) == 0
    system = dataclasses.replace(load_scenario(SCENARIO).scheme_system("conventional"), stop_time=2.0)
    reference = run_jacobi(system, FMU_DIR)
    ecos = run_ecos(out, stop_time=2.0)
    cosim = run_libcosim(out, stop_time=2.0)
    assert max_diff(ecos, reference.after_inputs, "Controller.e") < 1e-6
    assert max_diff(cosim, reference.after_step, "Controller.e") < 1e-8
    # conventional: the reference is the desired DMP itself (coupling = false)
    assert np.abs(cosim["Controller.y"] - cosim["Controller.y_d"]).max() < 1e-12


# -- 3. the system FMU -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def system_fmu(fmu_paths):
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(ROOT)
        assert main(["export-fmu", SCENARIO]) == 0
    return SYSTEM_FMU


def test_the_system_fmu_lists_only_the_platforms_of_all_its_parts(system_fmu, fmu_paths):
    parts = set.intersection(*(platforms_of(path) for path in fmu_paths.values()))
    assert platforms_of(system_fmu) == parts == {"linux64"}  # fmpy's container also ships win64, darwin64


def test_fmpy_simulate_of_the_system_fmu_reproduces_the_scenario(system_fmu, master, tmp_path):
    out = tmp_path / "out.csv"
    cmd = [FMPY, "simulate", str(system_fmu), "--output-interval", "0.001", "--output-file", str(out)]
    subprocess.run(cmd, check=True, capture_output=True, timeout=600, cwd=tmp_path)
    rows = read_csv(str(out))
    assert rows.shape[0] == 10001
    assert np.abs(rows["time"] - master.time).max() < 1e-12
    for name in master.names[1:]:  # every output of every component, bit for bit
        assert np.abs(rows[name] - master[name]).max() < 1e-12, name


def test_system_fmu_is_valid_and_its_parameters_are_the_scenarios(system_fmu, tmp_path):
    subprocess.run([FMPY, "validate", str(system_fmu)], check=True, capture_output=True, timeout=120)
    md = read_model_description(str(system_fmu))
    variables = {v.name: v for v in md.modelVariables}
    assert {"Arm.p[1]", "Controller.y_d[3]", "Controller.e[3]", "Controller.s", "Controller.tau_a"} <= set(variables)
    assert variables["Disturbance.F[3]"].causality == "output" and variables["Disturbance.F[3]"].unit == "N"
    assert variables["Controller.K_d[1]"].start == "100.0" and variables["Controller.K_d[1]"].unit == "N/m"
    assert variables["Controller.coupling"].start == "true"
    assert float(md.defaultExperiment.stopTime) == 10.0
    # a parameter changed from the command line reaches the component: the conventional scheme
    out = tmp_path / "conventional.csv"
    cmd = [FMPY, "simulate", str(system_fmu), "--output-interval", "0.001", "--stop-time", "1"]
    cmd += ["--start-values", "Controller.coupling", "false", "--output-file", str(out)]
    subprocess.run(cmd, check=True, capture_output=True, timeout=600, cwd=tmp_path)
    rows = read_csv(str(out))
    system = dataclasses.replace(load_scenario(SCENARIO).scheme_system("conventional"), stop_time=1.0)
    with Master(system, FMU_DIR) as m:
        conventional = m.run()
    assert np.abs(rows["Controller.e[3]"] - conventional["Controller.e[3]"]).max() < 1e-12


def test_outputs_are_computed_in_initialization_mode(fmu_paths):
    """What the container (and other hosts) read before leaving Initialization Mode is what the
    FMUs give after it, not start values."""
    arm = FmuInstance(fmu_paths["Arm_cartesian3"], "arm", logging=True)
    controller = FmuInstance(fmu_paths["CoupledDmpController_cartesian3"], "controller", logging=True)
    try:
        arm.enter_initialization({"q0": [0.1, -0.2, 0.3]})
        controller.enter_initialization({"K_d": [50.0, 60.0, 70.0], "g": [0.4, 0.2, 0.2]})
        controller.set("q", arm.get("q"))
        during = np.concatenate([arm.get("p"), controller.get("tau[1..3]"), controller.get("y[1..3]")])
        arm.exit_initialization()
        controller.exit_initialization()
        after = np.concatenate([arm.get("p"), controller.get("tau[1..3]"), controller.get("y[1..3]")])
    finally:
        arm.free()
        controller.free()
    assert np.array_equal(during, after)
    assert np.allclose(during[:3], [0.1, -0.2, 0.3]) and np.allclose(during[6:], [0.1, -0.2, 0.3])


def test_the_container_bug_is_real_and_fixed_in_the_written_configuration(system_fmu, tmp_path):
    with zipfile.ZipFile(system_fmu) as z:
        config = json.loads(z.read("resources/container.json"))
    assert {c["variableType"] for c in config["connections"]} == {"Float64"}
    # put fmpy's own "Real" back: its loader then refuses to instantiate the container
    unfixed = tmp_path / "unfixed.fmu"
    with zipfile.ZipFile(system_fmu) as src, zipfile.ZipFile(unfixed, "w") as dst:
        for info in src.infolist():
            data = src.read(info.filename)
            if info.filename == "resources/container.json":
                doc = json.loads(data)
                for c in doc["connections"]:
                    c["variableType"] = "Real"
                data = json.dumps(doc).encode()
            dst.writestr(info, data)
    cmd = [FMPY, "simulate", str(unfixed), "--output-interval", "0.001", "--stop-time", "0.01"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert done.returncode != 0 and "Failed to instantiate" in done.stderr
    assert fix_connection_types(unfixed) == len(config["connections"])
    cmd[2] = str(unfixed)
    subprocess.run(cmd, check=True, capture_output=True, timeout=120, cwd=tmp_path)


def test_the_system_fmu_runs_in_the_ecos_cpp_host_like_the_master(system_fmu, tmp_path):
    cmd = [str(ecos_executable()), "simulate", "--path", str(system_fmu), "--stepSize", "0.001"]
    cmd += ["--stopTime", "1.0005"]
    done = subprocess.run(cmd, cwd=tmp_path, env=host_environment(), capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    ecos = read_ecos_csv(tmp_path / f"{system_fmu.stem}.csv")  # one FMU: Ecos names it "instance"
    system = dataclasses.replace(load_scenario(SCENARIO).scheme_system("proposed"), stop_time=1.0)
    with Master(system, FMU_DIR) as m:
        reference = m.run()
    assert len(ecos.time) == 1001
    for name in ("Arm.p", "Controller.e", "Controller.s", "Disturbance.F"):  # the container is Gauss-Seidel
        assert np.abs(ecos[f"instance.{name}"] - reference[name]).max() < 1e-6, name  # Ecos prints 6 decimals


# -- 4. non-Python hosts and the environment check ---------------------------------------------------------
@pytest.mark.parametrize("name", [t.model_name for t in targets()])
def test_each_fmu_runs_in_the_ecos_cpp_host_with_no_environment_line(fmu_paths, name, tmp_path):
    fmu = fmu_paths[name]
    with zipfile.ZipFile(fmu) as z:
        env = json.loads(z.read("resources/dmpcosim_environment.json"))
        z.extract(f"binaries/linux64/{name}.so", tmp_path)
    assert str(Path(sys.executable).parent.parent) in env["site_packages"][0]
    needed = subprocess.run(
        ["ldd", str(tmp_path / "binaries" / "linux64" / f"{name}.so")], capture_output=True, text=True
    )
    assert "libpython" not in needed.stdout  # the FMI layer loads libpython itself, no patched dependency
    cmd = [str(ecos_executable()), "simulate", "--path", str(fmu), "--stepSize", "0.001", "--stopTime", "0.0205"]
    done = subprocess.run(cmd, cwd=tmp_path, env=host_environment(), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    results = read_ecos_csv(tmp_path / f"{name}.csv")
    assert len(results.time) == 21
    assert np.isfinite(results.data).all()


@pytest.mark.parametrize(("name", "hidden"), [("Arm_panda", "pinocchio"), ("Disturbance", "numpy")])
def test_a_missing_package_is_named_in_a_cpp_host(fmu_paths, tmp_path, name, hidden):
    """fmi2Instantiate returns NULL and says why, on the host's logger and on stderr. (Ecos does not
    check for a NULL instance: it then crashes or writes its own zeros; that is Ecos's defect, so
    only the message is asserted here.)"""
    (tmp_path / "shim").mkdir()
    (tmp_path / "shim" / "sitecustomize.py").write_text(HIDE_SHIM)
    env = host_environment(PYTHONPATH=str(tmp_path / "shim"), DMPCOSIM_HIDE=hidden)
    cmd = [str(ecos_executable()), "simulate", "--path", str(fmu_paths[name]), "--stepSize", "0.001"]
    cmd += ["--stopTime", "0.0105"]
    done = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    pip = {"pinocchio": "pin (import pinocchio)"}.get(hidden, hidden)
    assert f"dmp-cosim FMU {name} needs the Python packages {pip}" in done.stderr  # numpy: scipy, numba too
    # the embedded interpreter is the builder's base Python (its prefix), not whatever python3 is on PATH
    base = Path(sys.base_prefix)
    assert f"CPython {sys.version.split()[0]} at {base}" in done.stderr
    version = f"{sys.version_info.major}.{sys.version_info.minor}"
    pinned = "pin==" if hidden == "pinocchio" else "numpy=="
    assert f"Install them with: {base / 'bin' / f'python{version}'} -m pip install {pinned}" in done.stderr


def test_a_missing_package_is_named_in_a_python_host(fmu_paths, tmp_path):
    (tmp_path / "shim").mkdir()
    (tmp_path / "shim" / "sitecustomize.py").write_text(HIDE_SHIM)
    env = {**os.environ, "PYTHONPATH": str(tmp_path / "shim"), "DMPCOSIM_HIDE": "scipy,numba,pinocchio"}
    fmu = fmu_paths["CoupledDmpController_cartesian3"]
    cmd = [FMPY, "simulate", str(fmu), "--output-interval", "0.001", "--stop-time", "0.01", "--debug-logging"]
    cmd += ["--output-file", str(tmp_path / "out.csv")]
    done = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode != 0 and done.returncode > 0  # fmpy reports the failed instantiation; no crash
    message = (  # every missing package in one message, by pip name, with one install command
        "dmp-cosim FMU CoupledDmpController_cartesian3 needs the Python packages scipy, numba, pin (import"
        " pinocchio), missing from the interpreter"
    )
    assert message in done.stdout + done.stderr  # fmi2Instantiate logs it and returns NULL
    assert "Failed to instantiate" in done.stdout + done.stderr
    install = re.search(
        r"Install them with: (\S+) -m pip install (scipy==\S+ numba==\S+ pin==\S+) ", done.stdout + done.stderr
    )
    assert install and Path(install[1]).is_file(), done.stdout + done.stderr
    assert not (tmp_path / "out.csv").exists()  # no made-up outputs


def test_the_required_packages_cover_what_each_fmu_imports():
    """The packages each FMU checks at instantiation are the ones its slave module really imports."""
    watched = {"numpy", "scipy", "pinocchio", "numba"}
    for target in targets():
        code = (
            "import sys; before = set(sys.modules); import " + target.module + "; "
            "print(' '.join(sorted({n.split('.')[0] for n in set(sys.modules) - before})))"
        )
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
        imported = set(done.stdout.split()) & watched
        assert imported == set(target.requires), target.model_name


# -- 5. the docs page ---------------------------------------------------------------------------------
def test_the_hosts_page_shows_the_other_tools():
    page = (ROOT / "docs" / "hosts.md").read_text()
    for text in ("dmp-cosim export-ssp", "dmp-cosim export-fmu", "ecos simulate", "--parameterSet", "libcosimpy"):
        assert text in page, text
