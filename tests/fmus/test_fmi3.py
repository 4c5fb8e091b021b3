"""The FMI 3.0 FMUs as users get them (``dmp-cosim build --fmi 3``, with and without ``--standalone``).

Per FMU of both flavours: ``fmpy validate`` clean; FMI 3.0's platform folders; the FMI 2.0 interface with
vectors as arrays (same names, units, bounds, starts); the FMI 3.0 state machine, arrays and nValues, the
types, FMU states, a discarded step and logging driven from a plain host (``tests/fmus/fmi3_host.py``:
ctypes only, never the project or fmpy; the standalone FMUs from a Python 3.12 venv under an empty
environment); all FMUs in one process. Then the paper's scenarios: the FMI 3.0 runs equal the FMI 2.0 ones
within 1e-12, through the master and through ``dmp-cosim run --fmi 3``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from co_sim.export import driver
from co_sim.export.crosscheck import run_crosscheck
from co_sim.export.fmi_variables import scalar_variables
from co_sim.export.standalone import KIND_SOURCES, build_standalone, kind_of
from co_sim.export.targets import targets
from co_sim.simulation.master import simulate
from co_sim.simulation.scenarios import PAPER_SCENARIOS, load_scenario
from tests.fmu_fixtures import ROOT, build_all, crosscheck_folder

pytestmark = pytest.mark.slow  # builds FMI 3.0 FMUs of both flavours
HOST = Path(__file__).with_name("fmi3_host.py")
PYTHON3 = ROOT / "build" / "fmi3" / "fmus"
STANDALONE3 = ROOT / "build" / "fmi3" / "standalone"
PYTHON_MODELS = [t.model_name for t in targets()]
STANDALONE_MODELS = [t.model_name for t in targets() if kind_of(t) in KIND_SOURCES]
DMP_CLI = Path(sys.executable).with_name("dmp-cosim")


def _cli_build(*extra: str) -> None:
    done = subprocess.run([str(DMP_CLI), "build", "--fmi", "3", *extra], capture_output=True, text=True, timeout=3600)
    assert done.returncode == 0, done.stderr[-3000:]


@pytest.fixture(scope="session")
def fmi3_python() -> dict[str, Path]:
    _cli_build()  # into build/fmi3/fmus
    return {model: PYTHON3 / f"{model}.fmu" for model in PYTHON_MODELS}


@pytest.fixture(scope="session")
def fmi3_standalone() -> dict[str, Path]:
    _cli_build("--standalone")  # into build/fmi3/standalone
    return {model: STANDALONE3 / f"{model}.fmu" for model in STANDALONE_MODELS}


@pytest.fixture(scope="session")
def fmi2_python() -> dict[str, Path]:
    return build_all()


@pytest.fixture(scope="session")
def fmi2_standalone() -> dict[str, Path]:
    return build_standalone(ROOT / "build" / "standalone", progress=lambda message: None)


@pytest.fixture(scope="session")
def unpacked(fmi3_python, fmi3_standalone, tmp_path_factory) -> dict[tuple[str, str], Path]:
    """Every FMI 3.0 FMU unpacked: {(flavour, model): folder}."""
    root = tmp_path_factory.mktemp("fmi3")
    out = {}
    for flavour, fmus in (("python", fmi3_python), ("standalone", fmi3_standalone)):
        for model, fmu in fmus.items():
            folder = root / flavour / model
            with zipfile.ZipFile(fmu) as z:
                z.extractall(folder)
            out[flavour, model] = folder
    return out


def _host(case: str, folders, *args: str, python: str | None = None, env: dict | None = None) -> dict:
    command = [python or sys.executable, "-I", str(HOST), case, *map(str, folders), *args]
    done = subprocess.run(command, capture_output=True, text=True, timeout=600, env=env, cwd=HOST.parent)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.splitlines()[-1])


CASES = [("python", m) for m in PYTHON_MODELS] + [("standalone", m) for m in STANDALONE_MODELS]


@pytest.mark.parametrize("flavour, model", CASES)
def test_the_fmu_validates_and_lists_fmi3_platforms(fmi3_python, fmi3_standalone, flavour, model):
    fmu = (fmi3_python if flavour == "python" else fmi3_standalone)[model]
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    assert md.fmiVersion == "3.0" and md.instantiationToken and md.coSimulation is not None
    with zipfile.ZipFile(fmu) as z:
        platforms = {n.split("/")[1] for n in z.namelist() if n.startswith("binaries/")}
        cosim = ElementTree.fromstring(z.read("modelDescription.xml")).find("CoSimulation").attrib
    assert cosim["canGetAndSetFMUState"] == cosim["canSerializeFMUState"] == "true"
    assert cosim["hasEventMode"] == cosim["providesIntermediateUpdate"] == "false"
    assert platforms == ({"x86_64-linux"} if flavour == "python" else {"x86_64-linux", "x86_64-windows"})
    independent = [v for v in md.modelVariables if v.causality == "independent"]
    assert [(v.name, v.type) for v in independent] == [("time", "Float64")]
    outputs = {v.valueReference for v in md.modelVariables if v.causality == "output"}
    assert {u.variable.valueReference for u in md.outputs} == outputs


@pytest.mark.parametrize("flavour, model", CASES)
def test_the_interface_is_fmi2s_with_vectors_as_arrays(
    fmi3_python, fmi3_standalone, fmi2_python, fmi2_standalone, flavour, model
):
    fmu3 = (fmi3_python if flavour == "python" else fmi3_standalone)[model]
    fmu2 = (fmi2_python if flavour == "python" else fmi2_standalone)[model]
    md3, md2 = read_model_description(str(fmu3)), read_model_description(str(fmu2))
    scalars3, scalars2 = scalar_variables(md3), scalar_variables(md2)
    arrays = [v for v in md3.modelVariables if v.dimensions]
    assert arrays, "every kind has a vector"
    for v in arrays:  # p, not p[1] .. p[3]
        size = int(v.dimensions[0].start)
        assert "[" not in v.name and [f"{v.name}[{i}]" in scalars2 for i in range(1, size + 2)] == [True] * size + [
            False
        ], v.name
    assert list(scalars3) == list(scalars2)
    kinds = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean", "String": "String"}
    for name, v2 in scalars2.items():
        v3 = scalars3[name]
        assert (v3.type, v3.causality, v3.variability) == (v2.type, v2.causality, v2.variability), name
        assert kinds[v3.variable.type] == v2.type
        assert (v3.unit, v3.min, v3.max) == (v2.unit, v2.min, v2.max), name
        if v2.type == "Real":
            assert (v3.start is None) == (v2.start is None) and (
                v3.start is None or float(v3.start) == float(v2.start)
            ), name
        assert v2.description.startswith(v3.description), name


@pytest.mark.parametrize("flavour", ["python", "standalone"])
def test_the_state_machine_refuses_what_fmi3_refuses(unpacked, flavour):
    model = "CoupledDmpController_panda"
    out = _host("states", [unpacked[flavour, model]])
    assert out["get_in_instantiated"] == [3, "fmi3GetFloat64: not allowed in state Instantiated"]
    assert out["step_in_instantiated"] == [3, "fmi3DoStep: not allowed in state Instantiated"]
    assert out["event_mode"] == [3, "fmi3EnterEventMode: not allowed in state Instantiated"]
    assert out["configuration_mode"] == [3, "fmi3EnterConfigurationMode: not allowed in state Instantiated"]
    assert out["enter"] == 0 and out["exit"] == 0
    assert out["set_output"][0] == 3 and "(tau[1]) is an output (state InitializationMode)" in out["set_output"][1]
    assert out["step_mode"] == [0, [False, False, False], 0.001]
    assert out["enter_step_mode"] == [3, "fmi3EnterStepMode: not allowed in state StepMode"]
    assert out["past_stop_time"][0] == 3 and "goes past stopTime 0.002" in out["past_stop_time"][1]
    assert out["after_error_get"] == 0  # an error leaves the instance Terminated: readable,
    assert out["after_error_terminate"] == [3, "fmi3Terminate: not allowed in state Terminated (after an error)"]
    assert out["after_error_reset"] == 0  # and resettable
    assert out["wrong_token"][0] and "instantiationToken 'not-the-token' is not this FMU's" in out["wrong_token"][1]
    assert out["event_mode_used"][0] and "hasEventMode = false" in out["event_mode_used"][1]
    assert out["early_return_allowed"] == [True, [0, [False, False, False], 0.001]]
    assert out["model_exchange"][0] and "Co-Simulation only" in out["model_exchange"][1]


@pytest.mark.parametrize("flavour", ["python", "standalone"])
def test_arrays_n_values_types_and_time(unpacked, flavour):
    out = _host("values", [unpacked[flavour, "CoupledDmpController_panda"]])
    array, size, kind = out["array"]
    assert (array, size, kind) == ("q", 7, "Float64")
    assert out["n_values_wrong"] == [3, "fmi3GetFloat64: nValues is 6, but the value references hold 7 values"]
    assert out["n_values_right"][0] == 0 and len(out["n_values_right"][1]) == 7
    assert out["element_reference"] == [3, "fmi3GetFloat64: value reference 1 does not exist"]
    assert out["unknown_reference"] == [3, "fmi3GetFloat64: value reference 1000000 does not exist"]
    assert out["time"] == [0, [0.5]]  # the start time given to fmi3EnterInitializationMode
    assert out["set_time"][0] == 3 and "the independent variable time, never settable" in out["set_time"][1]
    assert out["Int32"] == [0, [30], "n_kernels"]
    assert out["Boolean"] == [0, [True], "coupling"]
    assert out["String"][0] == 0 and out["String"][2] == "demo_file"
    assert out["wrong_type"][0] == 3 and "is a Float64 variable, not an Int32" in out["wrong_type"][1]


@pytest.mark.parametrize("flavour", ["python", "standalone"])
def test_fmu_states_serialize_restore_and_refuse_foreign_bytes(unpacked, flavour):
    for model in ("CoupledDmp", "Arm_panda"):
        out = _host("fmu_state", [unpacked[flavour, model]])
        assert [out[k] for k in ("get_state", "serialize", "deserialize", "set_state")] == [0, 0, 0, 0], model
        assert out["repeat_max_diff"] == 0.0, model
        assert out["corrupt"] == [3, "fmi3DeserializeFMUState: refused: its checksum does not match"], model


@pytest.mark.parametrize("flavour", ["python", "standalone"])
def test_a_non_finite_input_discards_the_step_and_a_retry_steps(unpacked, flavour):
    out = _host("discard", [unpacked[flavour, "CoupledDmp"]])
    status, flags, last, message = out["nan_step"]
    assert status == 2 and flags == [False, False, False] and last == 0.0
    assert message == "fmi3DoStep at t = 0 refused: input p[1] = nan is not finite"
    assert out["retry"] == [0, 0.001]  # still in Step Mode (FMI 3.0 sec. 2.2.4): the same step, now finite
    arm = _host("discard", [unpacked[flavour, "Arm_panda"]])
    assert arm["nan_step"][0] == 2 and arm["retry"] == [0, 0.001]
    # a step the arm refuses before any change (too many sub-steps) is a discard too: the next step is taken
    assert arm["long_step"][0] == 2 and "more than the 10000 allowed per step" in arm["long_step"][1]
    assert arm["after_long_step"] == 0


@pytest.mark.parametrize("flavour", ["python", "standalone"])
def test_a_bad_parameter_is_refused_at_exit_initialization_naming_it(unpacked, flavour):
    out = _host("bad_parameter", [unpacked[flavour, "CoupledDmp"]], "tau_dmp", "-1")
    assert out["exit"] == [3, "bad parameter: tau_dmp must be a finite number > 0, got -1.0"]


@pytest.mark.parametrize("flavour", ["python", "standalone"])
def test_with_logging_off_the_logger_is_never_called(unpacked, flavour):
    assert _host("silent", [unpacked[flavour, "GoalStep"]]) == {"status": 3, "messages": 0}


def test_every_fmu_of_both_flavours_runs_in_one_plain_host_process(unpacked):
    folders = [unpacked[key] for key in CASES]
    assert all(_host("together", folders).values())


def test_the_standalone_fmus_run_in_another_python_under_an_empty_environment(unpacked, other_python, tmp_path):
    folders = [unpacked["standalone", m] for m in STANDALONE_MODELS]
    env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
    result = _host("together", folders, python=str(other_python), env=env)
    assert set(result) == set(STANDALONE_MODELS) and all(result.values())


def _paper_systems():
    for name in PAPER_SCENARIOS:
        scenario = load_scenario(name)
        for scheme in scenario.schemes:
            yield name, scheme, scenario.scheme_system(scheme, {})


@pytest.mark.parametrize("flavour", ["python", "standalone"])
def test_every_paper_scenario_gives_the_fmi2_results_within_1e_12(
    fmi3_python, fmi3_standalone, fmi2_python, fmi2_standalone, flavour
):
    dirs = {"python": (ROOT / "build" / "fmus", PYTHON3), "standalone": (ROOT / "build" / "standalone", STANDALONE3)}
    fmi2_dir, fmi3_dir = dirs[flavour]
    worst = {}
    for name, scheme, system in _paper_systems():
        a, b = simulate(system, fmi2_dir), simulate(system, fmi3_dir)
        assert a.names == b.names, (name, scheme)
        assert a.data.shape == b.data.shape and len(a.data) > 1000
        worst[f"{name}/{scheme}"] = float(np.max(np.abs(a.data - b.data)))
    assert max(worst.values()) <= 1e-12, worst


def test_dmp_cosim_run_fmi3_gives_the_fmi2_metrics(fmi3_python, fmi2_python, tmp_path):
    outs = {}
    for fmi in ("2", "3"):
        out = tmp_path / f"fmi{fmi}"
        command = [str(DMP_CLI), "run", "paper-collision", "--fmi", fmi, "--out", str(out), "--no-plots"]
        done = subprocess.run(command, capture_output=True, text=True, timeout=1200, env=os.environ)
        assert done.returncode == 0, done.stderr[-3000:]
        outs[fmi] = json.loads((out / "metrics.json").read_text())
    for scheme, metrics in outs["2"]["schemes"].items():
        for key, value in metrics.items():
            other = outs["3"]["schemes"][scheme][key]
            assert other == value or abs(other - value) <= 1e-12 * max(1.0, abs(value)), (scheme, key)


@pytest.mark.parametrize("flavour, model", CASES)
def test_the_shipped_crosscheck_passes_in_fmpy(fmi3_python, fmi3_standalone, flavour, model, tmp_path):
    fmu = (fmi3_python if flavour == "python" else fmi3_standalone)[model]
    report = run_crosscheck(fmu, crosscheck_folder(fmu, tmp_path), "fmpy")
    assert report["passed"], report


@pytest.fixture(scope="session")
def fmi3_linux_tables(fmi3_standalone) -> dict[str, tuple]:
    return {model: driver.run_crosscheck(fmi3_standalone[model], "x86_64-linux") for model in STANDALONE_MODELS}


@pytest.mark.parametrize("model", STANDALONE_MODELS)
def test_the_x86_64_linux_binary_in_a_plain_c_host_reproduces_the_reference(fmi3_linux_tables, model):
    _, table, ref = fmi3_linux_tables[model]
    assert table.shape == ref.shape
    assert (np.abs(table[:, 1:] - ref[:, 1:]) / np.maximum(np.abs(ref[:, 1:]), 1.0)).max() <= 1e-9


@pytest.mark.skipif(not any(Path(p).is_file() for p in driver.WINE_CANDIDATES), reason="needs wine64")
@pytest.mark.parametrize("model", STANDALONE_MODELS)
def test_the_x86_64_windows_binary_under_wine_equals_the_linux_one(fmi3_standalone, fmi3_linux_tables, model):
    _, linux, _ = fmi3_linux_tables[model]
    _, windows, _ = driver.run_crosscheck(fmi3_standalone[model], "x86_64-windows")
    assert windows.shape == linux.shape
    assert (np.abs(windows[:, 1:] - linux[:, 1:]) / np.maximum(np.abs(linux[:, 1:]), 1.0)).max() <= 1e-12


@pytest.mark.parametrize("flavour", ["python", "standalone"])
def test_the_documentation_inside_lists_the_fmi3_variables(fmi3_python, fmi3_standalone, flavour):
    fmu = (fmi3_python if flavour == "python" else fmi3_standalone)["CoupledDmp"]
    with zipfile.ZipFile(fmu) as z:
        page = z.read("documentation/index.html").decode()
    assert "FMI 3.0 Co-Simulation" in page and "fmi3ExitInitializationMode" in page
    assert "<td>y</td><td>output</td><td>Float64[3]</td><td>m</td>" in page


def test_the_cli_refuses_a_platform_of_the_other_standard():
    done = subprocess.run([str(DMP_CLI), "build", "--fmi", "3", "--standalone", "--platform", "win64"],
                          capture_output=True, text=True, timeout=300)  # fmt: skip
    assert done.returncode != 0 and "x86_64-linux, x86_64-windows" in done.stderr


@pytest.mark.parametrize("flavour, model", CASES)
def test_random_calls_never_crash_and_never_give_a_silent_nan(unpacked, flavour, model):
    """Random FMI 3.0 calls in random states with bad arguments (the check-fmu of FMI 2.0 goes further):
    the plain host ends normally and every output read with fmi3OK or fmi3Warning is finite."""
    for seed in range(3):
        result = _host("fuzz", [unpacked[flavour, model]], str(seed), "300")
        assert "silent_nan" not in result, (seed, result)
        assert sum(result["statuses"].values()) > 200


def test_check_fmu_checks_an_fmi3_fmu_from_the_command_line(fmi3_standalone, tmp_path):
    report = tmp_path / "check.json"
    done = subprocess.run([str(DMP_CLI), "check-fmu", str(fmi3_standalone["GoalStep"]), "--fuzz", "5", "--json",
                           str(report)], capture_output=True, text=True, timeout=600)  # fmt: skip
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    assert "PASS" in done.stdout and "fmi3" in report.read_text()


def test_fmpy_simulate_of_one_fmu_with_an_input_csv_of_arrays(fmi3_python, fmi2_python, tmp_path):
    """docs/hosts.md's command line in FMI 3.0: an array input is one CSV column of space-separated elements
    (co_sim/examples/robot-position-fmi3.csv holds robot-position.csv's rows so); the same numbers as FMI 2.0."""
    examples = ROOT / "co_sim" / "examples"
    fmi2_rows = np.genfromtxt(examples / "robot-position.csv", delimiter=",", skip_header=1)
    with open(examples / "robot-position-fmi3.csv") as f:
        assert f.readline().strip() == '"time","p"'
        fmi3_rows = np.array([[float(x) for x in line.replace(",", " ").split()] for line in f])
    assert np.array_equal(fmi3_rows, fmi2_rows)
    out3, out2 = tmp_path / "out3.csv", tmp_path / "out2.csv"

    def simulate(fmu: Path, csv: str, out: Path, *outputs: str) -> None:
        command = [str(Path(sys.executable).parent / "fmpy"), "simulate", str(fmu), "--input-file", str(examples / csv),
                   "--output-interval", "0.001", "--stop-time", "10", "--output-file", str(out),
                   "--output-variables", *outputs]  # fmt: skip
        subprocess.run(command, check=True, capture_output=True, timeout=300)

    simulate(fmi3_python["CoupledDmp"], "robot-position-fmi3.csv", out3, "y", "s")
    simulate(fmi2_python["CoupledDmp"], "robot-position.csv", out2, "y[1]", "y[2]", "y[3]", "s")
    with open(out3) as f:
        next(f)
        y3 = np.array([[float(x) for x in line.replace(",", " ").split()] for line in f])
    y2 = np.genfromtxt(out2, delimiter=",", skip_header=1)
    assert y3.shape == y2.shape == (10001, 5)
    assert np.abs(y3 - y2).max() <= 1e-12


@pytest.mark.parametrize("flavour", ["python", "standalone"])
def test_every_fmi3_fmu_passes_check_fmu(flavour, fmi3_python, fmi3_standalone):
    """check-fmu in FMI 3.0 (its state table, arrays, mandatory refusals): no violation, no robustness finding,
    every case run (fuzz 40 and 12 here, for CI's time; the closing note quotes --fuzz 300 --hosts)."""
    from co_sim.conformance import CheckOptions, check_fmus

    fmus = fmi3_python if flavour == "python" else fmi3_standalone
    options = CheckOptions(fuzz=12 if flavour == "python" else 40, timeout=60.0)
    reports = check_fmus(sorted(fmus.values()), options, progress=False)
    for report in reports:
        bad = [f"{c.description}: {f['detail']}" for c in report.cases for f in c.findings if f["class"] != "liberty"]
        assert report.passed and bad == [], (report.model_identifier, bad[:5])
        assert not any(c.not_run for c in report.cases), report.model_identifier
