"""The catalogue (fmu_sources.interface.catalogue) is the one list of robots and FMUs: the build, the in-process
runner, the CLI and the scenarios agree with it, a new robot entry reaches all of them, and an unknown
model or robot is an error naming it."""

from __future__ import annotations

import dataclasses
import re
import subprocess
import sys
import zipfile
from types import MappingProxyType

import numpy as np
import pytest
from fmpy import read_model_description

from co_sim.cli import main
from co_sim.export.targets import targets
from co_sim.simulation.inprocess import core_of, simulate_in_process
from co_sim.simulation.scenario_run import robots_of
from co_sim.simulation.scenarios import load_scenario
from fmu_sources.cores.controller import ControllerCore, controller_defaults
from fmu_sources.interface import catalogue
from fmu_sources.skins.skin import CoreSkin
from plant.robots import load_robot
from tests.fmu_fixtures import ROOT, build_all

NEW = "cartesian3_copy"


@pytest.fixture(scope="module")
def fmu_paths():
    return build_all()


@pytest.fixture
def new_robot(monkeypatch) -> catalogue.Robot:
    """A copy of the cartesian3 entry under another name (same URDF), added to the catalogue only."""
    entry = catalogue.robot("cartesian3")
    copy = dataclasses.replace(entry, spec=dataclasses.replace(entry.spec, name=NEW))
    monkeypatch.setattr(catalogue, "ROBOTS", MappingProxyType({**catalogue.ROBOTS, NEW: copy}))
    return copy


def _scenario_on(tmp_path, robot: str):
    """The shipped cartesian3 system with its arm and controller FMUs those of ``robot``."""
    path = tmp_path / f"on-{robot}.toml"
    path.write_text(
        'extends = "system-cartesian3"\n'
        f'[components.Arm]\nfmu = "Arm_{robot}"\n'
        f'[components.Controller]\nfmu = "CoupledDmpController_{robot}"\n'
    )
    return load_scenario(str(path))


# -- the catalogue and what is built --------------------------------------------------------------


def test_every_built_fmu_is_in_the_catalogue_and_every_catalogue_fmu_is_built(fmu_paths):
    entries = {entry.model_name: entry for entry in catalogue.fmus()}
    assert set(fmu_paths) == set(entries)
    for name, path in fmu_paths.items():
        entry = entries[name]
        assert read_model_description(str(path)).coSimulation.modelIdentifier == name
        with zipfile.ZipFile(path) as z:
            (script_name,) = [
                n for n in z.namelist() if re.fullmatch(rf"resources/dmpcosim_{name.lower()}_[0-9a-f]{{12}}\.py", n)
            ]
            script = z.read(script_name).decode()
        assert f"from {entry.skin_module} import {entry.skin_name}" in script
        assert f'robot_name = "{entry.robot}"' in script if entry.robot else "robot_name" not in script
        assert repr(entry.requires) in script


def test_the_build_targets_are_the_catalogue_entries():
    assert [(t.model_name, t.module, t.base_class, t.robot, t.requires) for t in targets()] == [
        (e.model_name, e.skin_module, e.skin_name, e.robot, e.requires) for e in catalogue.fmus()
    ]
    assert [t.model_name for t in targets(("panda",))] == [e.model_name for e in catalogue.fmus(["panda"])]
    assert catalogue.fmus(["panda", "panda"]) == catalogue.fmus(["panda"])
    robot_fmus = [e for e in catalogue.fmus() if e.robot]  # a plain build: the default robots
    assert len(robot_fmus) == len(catalogue.DEFAULT_ROBOTS) * len(catalogue.ROBOT_FAMILIES)
    every = [e for e in catalogue.all_fmus() if e.robot]  # every catalogue robot, buildable by name
    assert len(every) == len(catalogue.ROBOTS) * len(catalogue.ROBOT_FAMILIES)
    assert all(catalogue.fmu(e.model_name) == e for e in catalogue.all_fmus())


@pytest.mark.parametrize("entry", catalogue.fmus(), ids=lambda e: e.model_name)
def test_the_in_process_core_is_the_catalogue_core_with_the_built_fmus_variables(fmu_paths, entry):
    core, declarations, feedthrough = core_of(entry.model_name, {})
    assert type(core) is entry.core_class()
    slave = entry.skin_class()
    assert issubclass(slave, CoreSkin)
    if entry.robot:  # a robot FMU's skin builds the same core (a robot-independent one: make_core)
        assert slave.core_class is entry.core_class()
    md = read_model_description(str(fmu_paths[entry.model_name]))
    for causality in ("parameter", "input", "output"):
        declared = [n for d in declarations if d.causality == causality for n in d.element_names()]
        assert declared == [v.name for v in md.modelVariables if v.causality == causality], causality
    assert feedthrough == any(unknown.dependencies for unknown in md.outputs)


def test_every_robot_has_the_same_controller_defaults_all_declared_by_the_controller():
    keys = {name: set(entry.controller) for name, entry in catalogue.ROBOTS.items()}
    assert len({frozenset(k) for k in keys.values()}) == 1, keys
    for name, own in keys.items():
        # the parameters and the goal g, an input whose start value the catalogue gives
        parameters = {v.name for v in ControllerCore.declarations(name) if v.causality in ("parameter", "input")}
        assert own <= parameters, own - parameters
        assert {k: controller_defaults(name)[k] for k in own} == dict(catalogue.robot(name).controller)
        assert load_robot(name).spec is catalogue.robot(name).spec


def test_the_catalogue_imports_neither_pythonfmu_nor_fmpy_nor_a_core():
    heavy = ("pythonfmu", "fmpy", "pinocchio", "numpy", "plant", "fmu_sources.cores.controller", "fmu_sources.skins")
    code = f"import sys, fmu_sources.interface.catalogue; print([m for m in {heavy!r} if m in sys.modules])"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert done.stdout.strip() == "[]"


# -- a new robot: one entry --------------------------------------------------------------------------


def test_a_new_robot_entry_reaches_the_build_the_in_process_runner_the_cli_and_the_scenarios(
    new_robot, tmp_path, capsys
):
    names = {t.model_name: t for t in targets(catalogue.DEFAULT_ROBOTS + (NEW,))}
    for family in catalogue.ROBOT_FAMILIES:
        assert names[f"{family.prefix}_{NEW}"].robot == NEW
    assert catalogue.fmu(f"Arm_{NEW}").core_class() is catalogue.fmu("Arm_cartesian3").core_class()
    assert controller_defaults(NEW) == controller_defaults("cartesian3")

    with pytest.raises(SystemExit) as exit_info:
        main(["build", "--help"])
    assert exit_info.value.code == 0
    assert NEW in capsys.readouterr().out

    copy, original = _scenario_on(tmp_path, NEW), _scenario_on(tmp_path, "cartesian3")
    assert robots_of(copy) == (NEW,)
    short = {"stop_time": 0.2}
    run = simulate_in_process(dataclasses.replace(copy.system, **short))
    reference = simulate_in_process(dataclasses.replace(original.system, **short))
    assert run.names == reference.names
    assert np.array_equal(run.data, reference.data)


# -- unknown names -------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("call", "named"),
    [
        (lambda: catalogue.fmu("Arm_ur99"), "unknown FMU model 'Arm_ur99'"),
        (lambda: core_of("Arm_ur99", {}), "unknown FMU model 'Arm_ur99'"),
        (lambda: catalogue.robot("ur99"), "unknown robot 'ur99'"),
        (lambda: catalogue.fmus(["cartesian3", "ur99"]), "unknown robot 'ur99'"),
        (lambda: targets(("ur99",)), "unknown robot 'ur99'"),
        (lambda: load_robot("ur99"), "unknown robot 'ur99'"),
        (lambda: controller_defaults("ur99"), "unknown robot 'ur99'"),
    ],
)
def test_an_unknown_model_or_robot_is_an_error_naming_it_and_the_known_ones(call, named):
    with pytest.raises(ValueError, match=named) as err:
        call()
    known = "Arm_panda" if "model" in named else "cartesian3, panda"
    assert known in str(err.value)


def test_a_system_file_naming_an_unknown_fmu_model_fails_through_the_cli_naming_file_component_and_model(
    tmp_path, capsys
):
    path = tmp_path / "ur99.toml"
    path.write_text('extends = "system-cartesian3"\n[components.Arm]\nfmu = "Arm_ur99"\n')
    with pytest.raises(ValueError, match="components.Arm.fmu: unknown FMU model 'Arm_ur99'"):
        load_scenario(str(path))
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--no-plots"]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and "'Arm_ur99'" in err and "Arm_cartesian3" in err
    assert not (tmp_path / "out").exists()
