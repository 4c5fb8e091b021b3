"""The FMI cross-check files of every FMU (co_sim.export.crosscheck), run in fmpy, Ecos and libcosim.

The FMUs are built into build/fmus (a rebuild skips what is up to date) and copied to a temporary
folder first: another build may replace them meanwhile.
"""

from __future__ import annotations

import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from co_sim.export.crosscheck import (
    HOSTS,
    REL_TOL,
    STEP_SIZE,
    STOP_TIME,
    compare,
    crosscheck_files,
    read_options,
    read_table,
    run_crosscheck,
    write_crosscheck,
)
from co_sim.export.targets import targets
from tests.fmu_fixtures import build_all

MODELS = [target.model_name for target in targets()]


@pytest.fixture(scope="session")
def crosscheck_dir(tmp_path_factory) -> Path:
    """<tmp>/<model>.fmu (a copy of the build) and <tmp>/<model>/ with its cross-check files."""
    built = build_all()
    root = tmp_path_factory.mktemp("crosscheck")
    for model in MODELS:
        shutil.copy2(built[model], root / f"{model}.fmu")
        (root / model).mkdir()
        with zipfile.ZipFile(root / f"{model}.fmu") as z:  # the files the FMU ships
            for name in crosscheck_files(model, Path("documentation/crosscheck")).values():
                (root / model / name.name).write_bytes(z.read(str(name)))
    return root


@pytest.mark.parametrize("model", MODELS)
def test_each_fmu_ships_its_crosscheck_files_as_the_library_writes_them(crosscheck_dir, model, tmp_path):
    written = write_crosscheck(model, tmp_path)
    shipped = crosscheck_files(model, crosscheck_dir / model)
    for kind in ("in", "ref", "opt"):
        assert shipped[kind].read_bytes() == written[kind].read_bytes(), kind
    beside = crosscheck_files(model, build_all()[model].parent / "crosscheck" / model)
    assert all(beside[kind].read_bytes() == written[kind].read_bytes() for kind in beside)


@pytest.mark.parametrize("host", HOSTS)
@pytest.mark.parametrize("model", MODELS)
def test_every_output_is_within_tolerance(crosscheck_dir, model, host):
    report = run_crosscheck(crosscheck_dir / f"{model}.fmu", crosscheck_dir / model, host)
    assert report["error"] == ""
    names, _ = read_table(crosscheck_files(model, crosscheck_dir / model)["ref"])
    assert list(report["outputs"]) == names[1:]
    failing = {name: column["scaled"] for name, column in report["outputs"].items() if not column["passed"]}
    assert not failing
    assert report["passed"]


@pytest.mark.parametrize("model", MODELS)
def test_files_name_the_fmus_variables_and_the_experiment(crosscheck_dir, model):
    description = read_model_description(str(crosscheck_dir / f"{model}.fmu"))
    variables = description.modelVariables
    files = crosscheck_files(model, crosscheck_dir / model)
    in_names, u = read_table(files["in"])
    ref_names, ref = read_table(files["ref"])
    assert in_names == ["time"] + [v.name for v in variables if v.causality == "input"]
    assert ref_names == ["time"] + [v.name for v in variables if v.causality == "output"]
    assert read_options(files["opt"]) == {
        "StartTime": 0.0,
        "StopTime": STOP_TIME,
        "StepSize": STEP_SIZE,
        "RelTol": REL_TOL,
    }
    steps = round(STOP_TIME / STEP_SIZE)
    assert u.shape[0] == ref.shape[0] == steps + 1
    assert np.array_equal(u[:, 0], np.arange(steps + 1) * STEP_SIZE)
    assert np.array_equal(ref[:, 0], u[:, 0])
    if u.shape[1] > 1:  # GoalStep has no inputs
        assert np.ptp(u[:, 1:], axis=0).max() > 0.01  # the inputs move
    if model != "Disturbance":  # its default parameters switch every term off: F = 0
        assert np.ptp(ref[:, 1:], axis=0).max() > 1e-3


def test_writing_is_deterministic(tmp_path):
    first = write_crosscheck("CoupledDmpController_panda", tmp_path / "a")
    second = write_crosscheck("CoupledDmpController_panda", tmp_path / "b")
    for kind in ("in", "ref", "opt"):
        assert first[kind].read_bytes() == second[kind].read_bytes()


def test_unknown_model_is_refused(tmp_path):
    with pytest.raises(ValueError, match="Arm_panda"):
        write_crosscheck("Arm_ur99", tmp_path)


def test_comparison_fails_beyond_rel_tol():
    ref = np.column_stack([np.arange(4) * STEP_SIZE, [0.0, 0.5, 2.0, -300.0], [1.0, 2.0, 3.0, 4.0]])
    out = ref.copy()
    out[3, 1] *= 1 + 0.5 * REL_TOL  # a relative error below RelTol (|ref| > 1)
    out[0, 1] += 0.5 * REL_TOL  # an absolute one below RelTol at ref = 0 (the nominal floor)
    assert all(column["passed"] for column in compare(["a", "b"], out, ref, REL_TOL).values())
    out[1, 2] *= 1 + 2 * REL_TOL
    result = compare(["a", "b"], out, ref, REL_TOL)
    assert result["a"]["passed"] and not result["b"]["passed"]
    out[2, 1] = np.nan
    assert not compare(["a", "b"], out, ref, REL_TOL)["a"]["passed"]


def test_a_perturbed_reference_fails_the_check(crosscheck_dir, tmp_path):
    """The check can fail: one reference sample moved by 10 RelTol fails that output, and only it."""
    model = "Arm_cartesian3"
    folder = tmp_path / model
    shutil.copytree(crosscheck_dir / model, folder)
    ref_csv = crosscheck_files(model, folder)["ref"]
    lines = ref_csv.read_text().splitlines()
    names = lines[0].split(",")
    row = lines[500].split(",")
    column = names.index("q[2]")
    value = float(row[column])
    row[column] = repr(value + 10 * REL_TOL * max(abs(value), 1.0))
    lines[500] = ",".join(row)
    ref_csv.write_text("\n".join(lines) + "\n")
    report = run_crosscheck(crosscheck_dir / f"{model}.fmu", folder, "fmpy")
    assert report["error"] == ""
    assert not report["passed"]
    assert [name for name, c in report["outputs"].items() if not c["passed"]] == ["q[2]"]
    assert report["outputs"]["q[2]"]["scaled"] == pytest.approx(10 * REL_TOL, rel=1e-3)


@pytest.mark.parametrize("host", HOSTS)
def test_a_host_process_that_fails_is_a_failure(crosscheck_dir, tmp_path, host):
    """An FMU whose binary is damaged: the host process fails, the check reports it (no exception)."""
    model = "Disturbance"
    damaged = tmp_path / f"{model}.fmu"
    member = f"binaries/linux64/{model}.so"
    with zipfile.ZipFile(crosscheck_dir / f"{model}.fmu") as source, zipfile.ZipFile(damaged, "w") as target:
        for info in source.infolist():
            target.writestr(info, b"not a shared library" if info.filename == member else source.read(info))
    report = run_crosscheck(damaged, crosscheck_dir / model, host, timeout=120)
    assert not report["passed"]
    assert report["error"].startswith(f"{host} exited with code")
