"""The public names of the FMUs (docs/CHANGELOG.md): no clash in any built modelDescription.

Walks every built component FMU and one system FMU per robot (``dmp-cosim export-fmu``) and fails on

* a scalar whose name is also the base of an array in the same FMU (``tau`` beside ``tau[1..n]``);
* two components' parameters in a system FMU with the same name and different meanings (a
  different unit or description: ``Controller.g`` the goal beside ``Disturbance.g`` the gravity);

and checks that each impedance law's gains are named for what they are under it (K_d, D_d of
eq. 10 for inverse_dynamics; K_p, D_p of Sec. V for jacobian_transpose): each law reads its own.
"""

from __future__ import annotations

import re
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from co_sim.cli import main
from fmu_sources.cores.controller import TASK_GAINS, ControllerCore
from tests.fmu_fixtures import ROOT, build_all

ELEMENT = re.compile(r"^(?P<base>.+)\[\d+\]$")
#: one scenario per robot: its system FMU holds every component of that robot's systems
SYSTEM_SCENARIOS = ("paper-bounded", "experiment-payload")


def array_clashes(names: list[str]) -> list[str]:
    """Scalar names that are also the base of an array (``x`` and ``x[1]``) in one namespace."""
    bases = {m["base"] for name in names if (m := ELEMENT.match(name))}
    return sorted(name for name in names if name in bases)


def parameter_clashes(variables) -> list[str]:
    """Same parameter name under two components of a system FMU with a different unit or description."""
    meanings: dict[str, set[tuple[str, str]]] = defaultdict(set)
    for v in variables:
        if v.causality != "parameter" or "." not in v.name:
            continue
        component, name = v.name.split(".", 1)
        base = ELEMENT.sub(r"\g<base>", name)
        description = re.sub(r" \([^()]*\[\d+\]\)$", "", v.description or "")  # drop "(name[i])"
        meanings[base].add((component, v.unit or "", description))
    clashes = []
    for base, seen in sorted(meanings.items()):
        components = {c for c, _, _ in seen}
        if len(components) > 1 and len({(u, d) for _, u, d in seen}) > 1:
            clashes.append(f"{base}: {sorted(seen)}")
    return clashes


def test_the_clash_checks_find_the_old_names():
    """The walk would have failed on the names before the rename (so it can fail)."""
    assert array_clashes(["tau", "tau[1]", "tau[2]", "tau_a", "q[1]"]) == ["tau"]

    class V:
        def __init__(self, name, unit, description):
            self.name, self.causality, self.unit, self.description = name, "parameter", unit, description

    old = [V("Controller.g[1]", "m", "goal position (Controller.g[1])"), V("Disturbance.g", "m/s2", "gravity")]
    assert parameter_clashes(old) and not parameter_clashes(old[:1])


@pytest.fixture(scope="module")
def component_descriptions():
    return {name: read_model_description(str(path)) for name, path in build_all().items()}


@pytest.fixture(scope="module")
def system_descriptions(component_descriptions):
    out = {}
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(ROOT)
        for scenario in SYSTEM_SCENARIOS:
            assert main(["export-fmu", scenario]) == 0
            out[scenario] = read_model_description(str(ROOT / "build" / "system" / f"{scenario}.fmu"))
    return out


def test_no_scalar_is_also_an_array_in_any_built_fmu(component_descriptions, system_descriptions):
    walked = {**component_descriptions, **{f"system {s}": md for s, md in system_descriptions.items()}}
    assert len(component_descriptions) == 7  # the default build: 3 robot-independent, 2 per default robot
    for name, md in walked.items():
        names = [v.name for v in md.modelVariables]
        assert len(names) == len(set(names)), name
        assert array_clashes(names) == [], f"{name}: a scalar is also the base of an array"


def test_no_two_components_share_a_parameter_name_with_different_meanings(system_descriptions):
    for scenario, md in system_descriptions.items():
        components = {v.name.split(".", 1)[0] for v in md.modelVariables if "." in v.name}
        assert {"Arm", "Controller", "Disturbance"} <= components, scenario
        assert parameter_clashes(md.modelVariables) == [], scenario


def test_renamed_parameters_are_in_the_built_fmus(component_descriptions):
    """docs/CHANGELOG.md's new names exist and the old ones are gone."""
    names = {model: {v.name for v in md.modelVariables} for model, md in component_descriptions.items()}
    assert "tau_dmp" in names["CoupledDmp"] and "tau" not in names["CoupledDmp"]
    for robot in ("cartesian3", "panda"):
        controller = names[f"CoupledDmpController_{robot}"]
        assert {"tau_dmp", "tau[1]", "K_d[1]", "D_d[1]", "K_p[1]", "D_p[1]"} <= controller and "tau" not in controller
    assert "weight_g" in names["Disturbance"] and "g" not in names["Disturbance"]
    assert "sine_omega" in names["Disturbance"] and "omega" not in names["Disturbance"]


@pytest.mark.parametrize("law", sorted(TASK_GAINS))
def test_each_law_reads_the_gains_named_for_it(law):
    """The torque changes with the law's own stiffness and not with the other law's."""
    own, _ = TASK_GAINS[law]
    other = next(k for k, _ in TASK_GAINS.values() if k != own)

    def torque(params):
        core = ControllerCore("cartesian3", {"law": law, **params})
        n = core.n
        u = np.zeros(2 * n)
        u[:n] = core.robot.q_home
        y = np.zeros(n + 24)
        core.outputs(0.0, u, y)
        core.step(0.0, 1e-3, u)  # latches the start of the motion at q_home
        u[:n] += 0.01  # away from the reference: a spring force
        core.outputs(1e-3, u, y)
        return y[:n].copy()

    base = torque({})
    assert not np.allclose(torque({own: [500.0, 500.0, 500.0]}), base)
    assert np.array_equal(torque({other: [500.0, 500.0, 500.0]}), base)


def test_the_changelog_maps_every_renamed_name():
    text = (Path(ROOT) / "docs" / "CHANGELOG.md").read_text()
    for old, new in (
        ("`tau`", "`tau_dmp`"),
        ("`g`", "`gravity`"),
        ("`K_d", "`K_p"),
        ("`D_d", "`D_p"),
        ("`omega`", "`sine_omega`"),
    ):
        assert old in text and new in text
