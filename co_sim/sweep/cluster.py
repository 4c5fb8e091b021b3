"""On the client: the Dask cluster of a sweep and the execution of its cases there.

A ``LocalCluster`` of worker processes (one thread each) by default, or an existing cluster given by
its scheduler address. Every case is one task (:func:`~co_sim.sweep.worker.run_case`). A worker that
dies mid-case loses nothing: the scheduler runs its cases again on another worker (up to
``ALLOWED_FAILURES`` deaths per case on the LocalCluster, an existing cluster's
``distributed.scheduler.allowed-failures`` otherwise; then that case is an ``error`` row).

Workers of an existing cluster must import ``co_sim`` (the same version) and see the FMUs at the
same absolute path (``fmu_dir``; a shared file system); :func:`execute` checks this before it
submits. Give them one thread each (``dask worker --nthreads 1 --nworkers N``): a worker process
runs one case at a time.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from co_sim.simulation.progress import Progress
from co_sim.sweep.plan import Case, Plan
from co_sim.sweep.spec import METRICS
from co_sim.sweep.worker import run_case

#: deaths of a worker running the same case after which the scheduler gives that case up
ALLOWED_FAILURES = 3


def missing_files(paths: list[str]) -> list[str]:
    """Which of ``paths`` this process cannot see (run on every worker before a sweep)."""
    return [p for p in paths if not os.path.isfile(p)]


@contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None) -> Iterator:
    """A dask Client: on an existing scheduler, or on a new LocalCluster of worker processes."""
    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        if workers is not None:
            raise ValueError("--workers sizes a LocalCluster; an existing cluster (--scheduler) has its own workers")
        with Client(scheduler) as client:
            yield client
        return
    n = workers or len(os.sched_getaffinity(0))
    if n < 1:
        raise ValueError(f"--workers must be >= 1, got {n}")
    with dask.config.set({"distributed.scheduler.allowed-failures": ALLOWED_FAILURES}):
        cluster = LocalCluster(
            n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
        )
    try:
        with Client(cluster) as client:
            yield client
    finally:
        cluster.close()


def execute(
    client,
    plan: Plan,
    progress: bool = True,
    on_case: Callable[[Case, dict], None] | None = None,
) -> dict[int, dict]:
    """Run every case of ``plan`` on ``client``'s cluster; {case id: result} once all are done."""
    from distributed import as_completed

    fmus = sorted(str(_resolve(plan.fmu_dir, fmu)) for fmu in plan.structure())
    missing = {w: m for w, m in client.run(missing_files, fmus).items() if m}
    if missing:
        worker, files = next(iter(missing.items()))
        raise ValueError(
            f"worker {worker} does not see {files[0]}: the workers need the FMUs at the same path (--fmu-dir)"
        )
    token = uuid.uuid4().hex[:8]
    futures = {}
    for case in plan.cases:
        future = client.submit(
            run_case, plan.system(case), str(plan.fmu_dir), plan.rms_after, key=f"sweep-{token}-{case.case}", pure=False
        )
        futures[future] = case
    bar = Progress(len(futures), label=f"sweep {plan.spec.name}", enabled=progress)
    results: dict[int, dict] = {}
    try:
        for done, future in enumerate(as_completed(futures), start=1):
            case = futures[future]
            try:
                result = future.result()
            except Exception as err:  # e.g. KilledWorker: the case killed ALLOWED_FAILURES workers
                result = {
                    "status": "error",
                    "error": f"{type(err).__name__}: {err}",
                    "metrics": dict.fromkeys(METRICS),
                    "wall_s": None,
                    "worker": "",
                }
            results[case.case] = result
            bar.update(done)
            if on_case is not None:
                on_case(case, result)
    finally:
        bar.close()
        for future in futures:
            future.release()
    return results


def _resolve(fmu_dir: Path, fmu: str) -> Path:
    from co_sim.simulation.master import resolve_fmu

    return resolve_fmu(fmu, fmu_dir).resolve()
