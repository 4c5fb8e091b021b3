"""`dmp-cosim run`: every scheme of a scenario co-simulated, results as CSV, metrics as JSON, figures."""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

from co_sim.export import flavour
from co_sim.simulation import figures
from co_sim.simulation.master import check_system
from co_sim.simulation.metrics import (
    METRIC_COMPONENTS,
    controller_parameters,
    goal_schedule,
    json_metrics,
    system_metrics,
)
from co_sim.simulation.orientation import orientation_metrics
from co_sim.simulation.outputs import OutputSet
from co_sim.simulation.results import Results
from co_sim.simulation.scenarios import Scenario, load_scenario, run_scheme, system_robots, write_json

#: axis of the contact force, for the "with and without contact" figure (Fig. 8: z; Fig. 14: x)
CONTACT_AXIS = {"paper-collision": 2, "experiment-contact": 0}


def robots_of(scenario: Scenario) -> tuple[str, ...]:
    """The robots of the scenario's FMUs, from their catalogue entries (a component given as a path to
    a .fmu file aside); ValueError naming an FMU model that is not in the catalogue. ``dmp-cosim run``
    builds these robots' FMUs when missing (any catalogue robot, not only the defaults)."""
    return system_robots(scenario.system)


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
    standalone: bool = False,
    fmi_version: int = 2,
) -> dict:
    """Run every scheme of scenario ``name``; write ``<scheme>.csv``, ``metrics.json`` and the figures.

    ``standalone``: with the standalone (plain C) FMUs built into ``fmu_dir`` instead of the Python flavour;
    ``fmi_version``: FMUs of FMI 2.0 (2) or FMI 3.0 (3).

    Checked before any work: every scheme's system, the output folder's writability and, once the
    FMUs the scenario needs are built (when missing or out of date; said on stderr when
    ``progress``), that each FMU is one and each run's results fit in memory. The outputs are one
    set (:class:`~co_sim.simulation.outputs.OutputSet`): they replace the folder's previous ones
    only when all are written; a failed or interrupted run leaves the folder as it was.
    metrics.json records the ``overrides`` and each scheme's resolved ones (its own, then
    ``overrides``); a metric that is undefined (the RMS after 6 s of a shorter run) is null, with a
    note saying why. The default folder is :func:`default_out_dir`. Returns the metrics
    {scheme: {...}}, the runs, the folder and the files written.
    """
    scenario = load_scenario(name)
    out = Path(out_dir) if out_dir is not None else default_out_dir(scenario.name, overrides)
    robots = robots_of(scenario)
    if plots and len(robots) != 1:
        raise ValueError(f"scenario {scenario.name!r}: the figures need one robot, it has {len(robots)}: {robots}")
    systems = {scheme: scenario.scheme_system(scheme, overrides) for scheme in scenario.schemes}
    for scheme, system in systems.items():
        names = {c.name for c in system.components}
        missing = [name for name in METRIC_COMPONENTS if name not in names]
        if missing:
            raise ValueError(
                f"scenario {scenario.name!r}, scheme {scheme!r}: the metrics need components named "
                f"{' and '.join(METRIC_COMPONENTS)}; it has no {', '.join(missing)} (it has {', '.join(sorted(names))})"
            )
    controllers = {scheme: controller_parameters(system) for scheme, system in systems.items()}
    with OutputSet(out) as outputs:
        flavour.build(
            fmu_dir, robots=robots, standalone=standalone, progress=build_notice if progress else _quiet,
            fmi_version=fmi_version,
        )  # fmt: skip
        for scheme, system in systems.items():
            check_system(system, fmu_dir, where=f"scenario {scenario.name!r}, scheme {scheme!r}")
        runs: dict[str, Results] = {}
        metrics: dict[str, dict] = {}
        notes: dict[str, dict] = {}
        for scheme, system in systems.items():
            r = run_scheme(scenario, scheme, fmu_dir, overrides, progress=progress)
            runs[scheme] = r
            values = system_metrics(r, system)
            if robots and controllers[scheme].get("orientation") == "dmp":
                values.update(orientation_metrics(r, robots[0], controllers[scheme]))
            metrics[scheme], notes[scheme] = json_metrics(values, r)
        for scheme, r in runs.items():
            r.to_csv(outputs.path(f"{scheme}.csv"))
        resolved = {scheme: {**scenario.schemes[scheme], **(overrides or {})} for scheme in scenario.schemes}
        record = {
            "scenario": scenario.name,
            "title": scenario.title,
            "overrides": dict(overrides or {}),
            "scheme_overrides": resolved,
            "schemes": metrics,
        }
        if any(notes.values()):
            record["notes"] = {scheme: n for scheme, n in notes.items() if n}
        write_json(outputs.path("metrics.json"), record)
        if plots:
            figures.scenario_figures(
                scenario.name,
                scenario.name,
                runs,
                outputs.staging,
                CONTACT_AXIS.get(scenario.name),
                robot=robots[0],
                controllers=controllers,
                goals={scheme: goal_schedule(system) for scheme, system in systems.items()},
            )
    files = [str(path) for path in outputs.written]
    return {
        "scenario": scenario.name,
        "out": str(out),
        "files": files,
        "schemes": metrics,
        "runs": runs,
        "controllers": controllers,
    }


def build_notice(message: str) -> None:
    """:func:`~co_sim.export.fmu_build.build_fmus`'s progress on stderr, but only when it builds."""
    if not message.startswith("up to date"):
        print(message, file=sys.stderr, flush=True)


def _quiet(message: str) -> None:
    """No build messages."""
