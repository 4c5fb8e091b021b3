"""`dmp-cosim sweep`: parameter sweeps of a scenario on dask.distributed.

A sweep spec (TOML, :mod:`co_sim.sweep.spec` has every key) names a scenario, the schemes to
compare and parameter axes. Every case (a point of the axes times a scheme) runs as one task on
dask.distributed: a ``LocalCluster`` of worker processes (one thread each) by default, or an
existing cluster given by its scheduler address (:mod:`~co_sim.sweep.cluster`). Each worker process
keeps one :class:`~co_sim.simulation.master.Master` per system structure (the FMUs are loaded once) and resets
it between cases (fmi2Reset; :mod:`~co_sim.sweep.worker`). A case that fails is a row with status
``error`` or ``diverged``, with its message; the sweep goes on; a worker that dies mid-case loses
nothing. The results (:mod:`~co_sim.sweep.table`, :mod:`~co_sim.sweep.run`): ``cases.csv``,
``cases.json``, ``run.json`` and ``sweep.png`` (:mod:`~co_sim.sweep.plot`, with the paper's analysis
of :mod:`~co_sim.sweep.analysis`).

The modules: ``spec`` (the TOML), ``plan`` (the cases), ``worker`` (a case on a worker's cached
Master), ``cluster`` (the Dask client, the execution), ``table`` (the result files), ``analysis``
(eq. 17), ``plot``, ``bench`` (``dmp-cosim bench sweep``) and ``run`` (:func:`run_sweep`).
"""

from co_sim.sweep.analysis import GRAVITY, linear_rms_prediction, natural_frequencies, reference_marks
from co_sim.sweep.bench import bench_lines, bench_sweep
from co_sim.sweep.cluster import ALLOWED_FAILURES, dask_client, execute, missing_files
from co_sim.sweep.plan import Case, Plan, cases, plan_sweep, points
from co_sim.sweep.plot import METRIC_LABELS, plot_sweep, sweep_figure
from co_sim.sweep.run import run_sweep
from co_sim.sweep.spec import METRICS, SWEEP_DIR, Axis, PlotSpec, SweepSpec, load_spec, spec_from_dict, spec_path
from co_sim.sweep.table import read_table, table_rows, write_table
from co_sim.sweep.worker import (
    MASTERS_PER_WORKER,
    STATUSES,
    WorkerCache,
    case_metrics,
    close_masters,
    load_fmus,
    run_case,
    worker_cache,
    worker_stats,
)

__all__ = [
    "ALLOWED_FAILURES",
    "GRAVITY",
    "MASTERS_PER_WORKER",
    "METRICS",
    "METRIC_LABELS",
    "STATUSES",
    "SWEEP_DIR",
    "Axis",
    "Case",
    "Plan",
    "PlotSpec",
    "SweepSpec",
    "WorkerCache",
    "bench_lines",
    "bench_sweep",
    "case_metrics",
    "cases",
    "close_masters",
    "dask_client",
    "execute",
    "linear_rms_prediction",
    "load_fmus",
    "load_spec",
    "missing_files",
    "natural_frequencies",
    "plan_sweep",
    "plot_sweep",
    "points",
    "read_table",
    "reference_marks",
    "run_case",
    "run_sweep",
    "spec_from_dict",
    "spec_path",
    "sweep_figure",
    "table_rows",
    "worker_cache",
    "worker_stats",
    "write_table",
]
