"""`dmp-cosim run`: every scheme of a scenario co-simulated, results as CSV, metrics as JSON, figures."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from co_sim.export.fmu_build import build_fmus
from co_sim.paper import figures
from co_sim.simulation.metrics import run_metrics
from co_sim.simulation.results import Results
from co_sim.simulation.scenarios import Scenario, load_scenario, run_scheme, write_json
from fmu_sources import catalogue
from fmu_sources.controller import controller_defaults

#: axis of the contact force, for the "with and without contact" figure (Fig. 8: z; Fig. 14: x)
CONTACT_AXIS = {"paper-collision": 2, "experiment-contact": 0}


def robots_of(scenario: Scenario) -> tuple[str, ...]:
    """The robots of the scenario's FMUs, from their catalogue entries (a component given as a path to
    a .fmu file aside); ValueError naming an FMU model that is not in the catalogue."""
    entries = [catalogue.fmu(c.fmu) for c in scenario.system.components if not c.fmu.endswith(".fmu")]
    return tuple(sorted({entry.robot for entry in entries if entry.robot}))


def default_out_dir(scenario: str, overrides: dict[str, object] | None) -> Path:
    """results/<scenario>, or, with overrides, results/<scenario>-set-<8 hex digits of their hash>: a run
    with --set never writes over the scenario's own results, and the same overrides find their folder again."""
    if not overrides:
        return Path("results") / scenario
    digest = hashlib.sha256(json.dumps(overrides, sort_keys=True, default=str).encode()).hexdigest()[:8]
    return Path("results") / f"{scenario}-set-{digest}"


def run_scenario(
    name: str,
    out_dir: str | Path | None = None,
    overrides: dict[str, object] | None = None,
    fmu_dir: str | Path = "build/fmus",
    progress: bool = True,
    plots: bool = True,
) -> dict:
    """Run every scheme of scenario ``name``; write ``<scheme>.csv``, ``metrics.json`` and the figures.

    The FMUs the scenario needs are built first when missing or out of date. Returns the metrics
    {scheme: {...}}. Files are written only for complete runs (a failed run raises). metrics.json
    records the ``overrides`` and each scheme's resolved ones (its own, then ``overrides``); the
    default folder is :func:`default_out_dir`.
    """
    scenario = load_scenario(name)
    out = Path(out_dir) if out_dir is not None else default_out_dir(scenario.name, overrides)
    build_fmus(fmu_dir, robots=robots_of(scenario), progress=lambda message: None)
    runs: dict[str, Results] = {}
    metrics: dict[str, dict] = {}
    controllers: dict[str, dict] = {}  # complete Controller parameters of each scheme, for the figures
    robots = robots_of(scenario)
    if plots and len(robots) != 1:
        raise ValueError(f"scenario {scenario.name!r}: the figures need one robot, it has {len(robots)}: {robots}")
    for scheme in scenario.schemes:
        system = scenario.scheme_system(scheme, overrides)
        controller = system.component("Controller").parameters
        r = run_scheme(scenario, scheme, fmu_dir, overrides, progress=progress)
        runs[scheme] = r
        controllers[scheme] = {**controller_defaults(robots[0]), **controller} if plots else controller
        metrics[scheme] = run_metrics(r, goal=controller["g"], tau=float(controller["tau_dmp"]))
    for scheme, r in runs.items():
        r.to_csv(out / f"{scheme}.csv")
    resolved = {scheme: {**scenario.schemes[scheme], **(overrides or {})} for scheme in scenario.schemes}
    record = {
        "scenario": scenario.name,
        "title": scenario.title,
        "overrides": dict(overrides or {}),
        "scheme_overrides": resolved,
        "schemes": metrics,
    }
    write_json(out / "metrics.json", record)
    if plots:
        figures.scenario_figures(
            scenario.name,
            scenario.name,
            runs,
            out,
            CONTACT_AXIS.get(scenario.name),
            robot=robots[0],
            controllers=controllers,
        )
    return {"scenario": scenario.name, "out": str(out), "schemes": metrics, "runs": runs, "controllers": controllers}
