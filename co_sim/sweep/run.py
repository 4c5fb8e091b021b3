"""`dmp-cosim sweep`: run a sweep spec on dask.distributed and write its results.

Results, in the output folder: ``cases.csv`` and ``cases.json`` (one row per case, sorted by case
id: the axis values, the status, the metrics, the error; no wall-clock value, so the same spec run
twice gives identical files), ``run.json`` (workers, wall time, cases per second, per-case wall time
and worker: what does vary between runs; and the settings every case shared: the spec's ``[set]``,
each scheme's resolved overrides, the stop time and the step size) and ``sweep.png``. The files are
one set (:class:`~co_sim.simulation.outputs.OutputSet`): they replace the folder's previous ones
only when all are written.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path

from co_sim.sweep.cluster import dask_client, execute
from co_sim.sweep.plan import Case, Plan, check_case_count, plan_sweep
from co_sim.sweep.plot import plot_sweep
from co_sim.sweep.spec import METRICS, SweepSpec, load_spec
from co_sim.sweep.table import _atomic_write, _json_safe, table_rows, write_table
from co_sim.sweep.worker import STATUSES


def run_sweep(
    spec: SweepSpec | str | Path,
    out_dir: str | Path | None = None,
    scheduler: str | None = None,
    workers: int | None = None,
    fmu_dir: str | Path = "build/fmus",
    progress: bool = True,
    plots: bool = True,
    on_case: Callable[[Case, dict], None] | None = None,
) -> dict:
    """Run a sweep: every case on dask (``scheduler``'s cluster, or a LocalCluster of ``workers``).

    Writes ``cases.csv``, ``cases.json``, ``run.json`` and ``sweep.png`` into ``out_dir`` (default
    ``results/sweeps/<spec name>``); returns the rows and the paths. ``on_case(case, result)`` is
    called on the client as each case completes. The LocalCluster spawns its worker processes: a
    script that calls this needs the ``if __name__ == "__main__":`` guard.
    """
    from co_sim.export.fmu_build import build_fmus
    from co_sim.simulation.outputs import OutputSet
    from co_sim.simulation.scenario_run import build_notice, robots_of
    from co_sim.simulation.scenarios import load_scenario

    spec = spec if isinstance(spec, SweepSpec) else load_spec(spec)
    out = Path(out_dir) if out_dir is not None else Path("results") / "sweeps" / spec.name
    scenario = load_scenario(spec.scenario)
    check_case_count(spec, len(spec.schemes or scenario.schemes))  # before any work
    with OutputSet(out) as outputs:  # an unwritable folder is found here; Ctrl-C leaves the old set
        build_fmus(fmu_dir, robots=robots_of(scenario), progress=build_notice if progress else _quiet)
        plan = plan_sweep(spec, fmu_dir)
        t0 = time.perf_counter()
        with dask_client(scheduler, workers) as client:
            n_workers = len(client.scheduler_info(n_workers=-1)["workers"])
            results = execute(client, plan, progress=progress, on_case=on_case)
        wall = time.perf_counter() - t0
        rows = table_rows(plan, results)
        columns = ["case", "point", "scheme", *spec.axis_keys, "status", *METRICS, "error"]
        write_table(rows, columns, outputs.path("cases.csv"))
        record = {
            "spec": spec.name,
            "title": spec.title,
            "scenario": plan.scenario_name,
            "schemes": list(plan.schemes),
            "axes": list(spec.axis_keys),
            "rms_after_s": plan.rms_after,
            "stop_time_s": next(iter(plan.base.values())).stop_time,
            "spec_toml": spec.doc,
            "columns": columns,
            "cases": rows,
        }
        _atomic_write(outputs.path("cases.json"), json.dumps(_json_safe(record), indent=1, allow_nan=False) + "\n")
        counts = {s: sum(r["status"] == s for r in rows) for s in STATUSES}
        run = {
            "scheduler": scheduler or "LocalCluster",
            "workers": n_workers,
            "wall_s": wall,
            "cases_per_s": len(rows) / wall if wall > 0 else None,
            "status": counts,
            **resolved_settings(plan, scenario.schemes),
            "cases": [
                {"case": c, "wall_s": results[c]["wall_s"], "worker": results[c]["worker"]} for c in sorted(results)
            ],
        }
        _atomic_write(outputs.path("run.json"), json.dumps(_json_safe(run), indent=1, allow_nan=False) + "\n")
        if plots:
            plot_sweep(plan, rows, outputs.path("sweep.png"))
    table, plot = out / "cases.csv", out / "sweep.png"
    return {
        "spec": spec.name,
        "out": str(out),
        "table": str(table),
        "plot": str(plot) if plots else None,
        "cases": len(rows),
        "status": counts,
        "workers": n_workers,
        "wall_s": wall,
        "rows": rows,
    }


def resolved_settings(plan: Plan, scenario_schemes: dict[str, dict]) -> dict:
    """What every case of ``plan`` ran with besides its axis values: the spec's ``[set]`` overrides,
    each scheme's resolved overrides (the scenario scheme's own, then ``[set]``), the stop time and
    the step size (run.json)."""
    fixed = dict(plan.spec.fixed)
    first = next(iter(plan.base.values()))
    return {
        "overrides": fixed,
        "scheme_overrides": {scheme: {**scenario_schemes[scheme], **fixed} for scheme in plan.schemes},
        "stop_time_s": first.stop_time,
        "step_size_s": first.step_size,
    }


def _quiet(message: str) -> None:
    """No build messages."""
