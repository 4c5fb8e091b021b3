"""`dmp-cosim bench sweep`: cases per second of a sweep on a LocalCluster, and a projection."""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from co_sim.sweep.cluster import dask_client, execute
from co_sim.sweep.plan import plan_sweep
from co_sim.sweep.spec import spec_from_dict
from co_sim.sweep.worker import load_fmus


def bench_sweep(
    fmu_dir: str | Path = "build/fmus",
    cases: int = 8,
    scenario: str = "paper-bounded",
    workers: tuple[int, ...] = (1, 2),
    projected_workers: int = 64,
) -> dict:
    """Cases per second of a sweep on a LocalCluster of 1 and of 2 workers, and a projection.

    The cases: ``scenario``'s proposed scheme at ``cases`` disturbance frequencies (10 s simulated
    each for paper-bounded). Timed from submission to the last result, with the FMUs already loaded
    on every worker (loading is once per worker and reported apart). The projection to
    ``projected_workers`` uses the mean cost per case measured on the workers and the parallel
    efficiency measured with 2 workers.
    """
    from co_sim.export.fmu_build import build_fmus
    from co_sim.simulation.scenario_run import robots_of
    from co_sim.simulation.scenarios import load_scenario

    build_fmus(fmu_dir, robots=robots_of(load_scenario(scenario)), progress=lambda message: None)
    spec = spec_from_dict(
        {
            "scenario": scenario,
            "schemes": ["proposed"],
            "axes": {"Disturbance.sine_omega": {"start": 0.5, "stop": 5.0, "num": cases}},
        },
        name="bench",
    )
    plan = plan_sweep(spec, fmu_dir)
    out: dict = {"scenario": scenario, "cases": cases, "simulated_s": plan.base["proposed"].stop_time, "runs": {}}
    for n in workers:
        with dask_client(workers=n) as client:
            loads = client.run(load_fmus, plan.system(plan.cases[0]), str(plan.fmu_dir))
            ours0, busy0 = sum(client.run(time.process_time).values()) + time.process_time(), _machine_busy_s()
            t0 = time.perf_counter()
            results = execute(client, plan, progress=False)
            wall = time.perf_counter() - t0
            ours = sum(client.run(time.process_time).values()) + time.process_time() - ours0
            others = max(0.0, _machine_busy_s() - busy0 - ours)
        bad = [r["error"] for r in results.values() if r["status"] != "ok"]
        if bad:
            raise RuntimeError(f"benchmark case failed: {bad[0]}")
        out["runs"][n] = {
            "wall_s": wall,
            "cases_per_s": cases / wall,
            "cost_per_case_s": float(np.mean([r["wall_s"] for r in results.values()])),
            "fmu_load_s": float(np.mean(list(loads.values()))),
            "sweep_cpu_cores": ours / wall,  # workers, scheduler and client
            "other_cpu_cores": others / wall,  # other processes on this machine meanwhile
        }
    first, last = out["runs"][workers[0]], out["runs"][workers[-1]]
    speedup = last["cases_per_s"] / first["cases_per_s"]
    efficiency = min(1.0, speedup / (workers[-1] / workers[0]))
    cost = first["cost_per_case_s"]  # one worker alone: the cost of a case itself
    out.update(
        speedup=speedup,
        efficiency=efficiency,
        cost_per_case_s=cost,
        projected_workers=projected_workers,
        projected_cases_per_hour=projected_workers * 3600.0 / cost * efficiency,
        ideal_cases_per_hour=projected_workers * 3600.0 / cost,
    )
    return out


def _machine_busy_s() -> float:
    """CPU seconds used on this machine (all cores; time stolen by a hypervisor included), via psutil."""
    import psutil

    t = psutil.cpu_times()
    return float(sum(getattr(t, f, 0.0) for f in ("user", "nice", "system", "irq", "softirq", "steal")))


def bench_lines(r: dict) -> list[str]:
    """The printed lines of ``dmp-cosim bench sweep``."""
    lines = [
        f"sweep of {r['cases']} cases, {r['scenario']} proposed, {r['simulated_s']:g} s simulated per case"
        " (1 ms steps), LocalCluster of worker processes:"
    ]
    runs = list(r["runs"].items())
    for i, (n, run) in enumerate(runs):
        speedup = run["cases_per_s"] / runs[0][1]["cases_per_s"]
        extra = f"   speed-up {speedup:.2f} x (target >= 1.7)" if i else ""
        lines.append(
            f"  {n} worker{'s' if n > 1 else ' '}: {run['cases_per_s']:6.3f} cases/s,"
            f" {run['cost_per_case_s']:.2f} s per case on a worker"
            f" (FMUs loaded once per worker: {run['fmu_load_s']:.2f} s){extra}"
        )
        if "sweep_cpu_cores" in run:
            lines.append(
                f"             CPU: the sweep {run['sweep_cpu_cores']:.2f} cores, other processes on this machine"
                f" {run['other_cpu_cores']:.2f} cores ({os.cpu_count()} cores here)"
            )
    lines.append(
        f"  {r['projected_workers']} workers (projected from {r['cost_per_case_s']:.2f} s per case and the"
        f" {100 * r['efficiency']:.0f} % parallel efficiency measured): {r['projected_cases_per_hour']:,.0f}"
        f" cases per hour (ideal {r['ideal_cases_per_hour']:,.0f})"
    )
    return lines
