"""Named scenarios: a system (TOML, possibly ``extends`` a shared one) and the schemes it runs.

A scenario file adds to a system file a ``title`` and ``[schemes.<name>]`` tables of parameter
overrides ``"Component.parameter" = value`` (e.g. proposed: coupling = true, conventional: false),
and may name its robot, ``robot = "ur5"``: then its arm and controller FMUs must be that robot's
(checked at load). The shipped scenarios live in ``co_sim/scenarios/``; a path to any TOML file works too.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

from co_sim.simulation.master import Master
from co_sim.simulation.progress import Progress
from co_sim.simulation.results import Results
from co_sim.simulation.system import SYSTEM_KEYS, System, check_keys, read_toml, system_from_dict
from fmu_sources.interface import catalogue

SCENARIO_DIR = Path(__file__).parent.parent / "scenarios"
PAPER_SCENARIOS = (
    "paper-bounded",
    "paper-collision",
    "paper-stiff-conventional",
    "experiment-payload",
    "experiment-human-stop",
    "experiment-contact",
)


@dataclass(frozen=True)
class Scenario:
    name: str
    title: str
    system: System
    schemes: dict[str, dict[str, object]]
    robot: str = ""  # the robot the file names ("" when it names none)

    def scheme_system(self, scheme: str, overrides: dict[str, object] | None = None) -> System:
        if scheme not in self.schemes:
            raise ValueError(f"scenario {self.name!r} has no scheme {scheme!r}; schemes: {', '.join(self.schemes)}")
        return self.system.with_parameters({**self.schemes[scheme], **(overrides or {})})


def _merge(base: dict, extra: dict) -> dict:
    out = dict(base)
    for key, value in extra.items():
        out[key] = _merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


#: keys a scenario file adds to those of a system file
SCENARIO_KEYS = {"title", "extends", "schemes", "robot"}


def system_robots(system: System) -> tuple[str, ...]:
    """The robots of the system's FMUs, from their catalogue entries (a component given as a path to
    a .fmu file aside); ValueError naming an FMU model that is not in the catalogue."""
    entries = [catalogue.fmu(c.fmu) for c in system.components if not c.fmu.endswith(".fmu")]
    return tuple(sorted({entry.robot for entry in entries if entry.robot}))


def _base_path(path: Path, parent: str) -> Path:
    """The file ``extends = parent`` names: beside ``path``, else a shipped base by name
    (``system-panda`` or ``system-panda.toml`` in co_sim/scenarios/), so a scenario anywhere can extend it."""
    beside = path.parent / parent
    if beside.is_file():
        return beside
    shipped = SCENARIO_DIR / (parent if parent.endswith(".toml") else f"{parent}.toml")
    if shipped.is_file():
        return shipped
    bases = ", ".join(sorted(p.stem for p in SCENARIO_DIR.glob("*.toml")))
    raise ValueError(f"{path}: extends = {parent!r} is neither a file beside it nor a shipped scenario ({bases})")


def _read_with_extends(path: Path, depth: int = 0) -> dict:
    doc = read_toml(path)
    check_keys(str(path), doc, SYSTEM_KEYS | SCENARIO_KEYS)
    parent = doc.pop("extends", None)
    if parent is None:
        return doc
    if not isinstance(parent, str):
        raise ValueError(f"{path}: extends must be a file name (a string), got {parent!r}")
    if depth > 5:
        raise ValueError(f"{path}: 'extends' nests too deep")
    return _merge(_read_with_extends(_base_path(path, parent), depth + 1), doc)


def scenario_path(name: str) -> Path:
    path = Path(name)
    if path.suffix == ".toml":
        return path
    path = SCENARIO_DIR / f"{name}.toml"
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in SCENARIO_DIR.glob("*.toml") if not p.stem.startswith("system-")))
        raise ValueError(f"unknown scenario {name!r}; shipped scenarios: {known}")
    return path


def load_scenario(name: str) -> Scenario:
    """A shipped scenario by name, or a TOML file by path."""
    path = scenario_path(name)
    doc = _read_with_extends(path)
    schemes = doc.pop("schemes", None) or {"default": {}}
    title = str(doc.pop("title", path.stem))
    robot = doc.pop("robot", "")
    system = system_from_dict(doc, base=path.parent, where=str(path))
    if robot != "":
        if not isinstance(robot, str) or robot not in catalogue.ROBOTS:
            known = ", ".join(catalogue.robot_names())
            raise ValueError(f"{path}: robot = {robot!r} is not a catalogue robot; known robots: {known}")
        used = system_robots(system)
        if used != (robot,):
            raise ValueError(f"{path}: robot = {robot!r}, but its FMUs are those of {', '.join(used) or 'no robot'}")
    for scheme, overrides in schemes.items():
        system.with_parameters(overrides, where=f"{path}: schemes.{scheme}")  # a bad override now, not mid-run
    return Scenario(path.stem, title, system, schemes, robot)


def run_scheme(
    scenario: Scenario,
    scheme: str,
    fmu_dir: str | Path = "build/fmus",
    overrides: dict[str, object] | None = None,
    progress: bool = False,
) -> Results:
    """Co-simulate one scheme of ``scenario`` on the built FMUs."""
    system = scenario.scheme_system(scheme, overrides)
    with Master(system, fmu_dir) as master:
        return master.run(Progress(system.steps, label=f"{scenario.name} {scheme:>12s}", enabled=progress))


def write_json(path: Path, doc: dict) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".partial")
    tmp.write_text(json.dumps(doc, indent=2, sort_keys=True))
    os.replace(tmp, path)
    return path
