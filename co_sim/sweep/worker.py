"""On a worker process: one case of a sweep on a cached :class:`~co_sim.simulation.master.Master`.

Each worker process keeps one Master per system structure (the FMUs are loaded once) and resets it
between cases (fmi2Reset). The Masters, the lock that lets one case at a time use them (the FMUs
share the process's interpreter) and the counts of FMU loads and cases are a :class:`WorkerCache`;
:func:`worker_cache` gives the process its one instance. A case that fails is a status (``error``:
a bad parameter, rejected at initialization, anything else unexpected; ``diverged``: a step failed
on a non-finite state, or the metrics are not finite) and a message; :func:`run_case` never raises.
"""

from __future__ import annotations

import atexit
import json
import math
import os
import threading
import time
import warnings
from dataclasses import replace
from functools import lru_cache

from co_sim.simulation.system import Component, System
from co_sim.sweep.spec import METRICS

STATUSES = ("ok", "error", "diverged")
#: Masters a worker process keeps (one per system structure; the oldest is closed beyond this)
MASTERS_PER_WORKER = 4


def _structure_key(system: System, fmu_dir: str) -> str:
    return json.dumps(
        [
            str(fmu_dir),
            [(c.name, c.fmu) for c in system.components],
            [(c.source, c.target) for c in system.connections],
            system.stop_time,
            system.step_size,
        ]
    )


def _close(master) -> None:
    try:
        master.close()
    except Exception:
        pass


class WorkerCache:
    """The Masters of one process, by system structure, at most ``size`` (the oldest closed first).

    ``lock`` is held while a Master runs: a process runs one case at a time. ``fmu_loads`` counts the
    Masters instantiated, ``cases`` the cases run.
    """

    def __init__(self, size: int = MASTERS_PER_WORKER) -> None:
        self.size = size
        self.lock = threading.Lock()
        self.masters: dict[str, object] = {}
        self.fmu_loads = 0
        self.cases = 0

    def master(self, system: System, fmu_dir: str):
        """The Master for the structure of ``system`` (FMUs instantiated on first use); hold ``lock``."""
        from co_sim.simulation.master import Master

        key = _structure_key(system, fmu_dir)
        master = self.masters.get(key)
        if master is None:
            while len(self.masters) >= self.size:
                self.masters.pop(next(iter(self.masters))).close()
            # no parameters in the cached Master: every case sets all of its own
            bare = replace(system, components=tuple(Component(c.name, c.fmu) for c in system.components))
            master = self.masters[key] = Master(bare, fmu_dir)
            self.fmu_loads += 1
        return master

    def drop(self, system: System, fmu_dir: str) -> None:
        """Close and forget the Master for the structure of ``system`` (in an unknown state)."""
        master = self.masters.pop(_structure_key(system, fmu_dir), None)
        if master is not None:
            _close(master)

    def close(self) -> None:
        """Close every Master (their FMU instances)."""
        while self.masters:
            _close(self.masters.popitem()[1])

    def stats(self) -> dict[str, int]:
        return {"fmu_loads": self.fmu_loads, "cases": self.cases}


@lru_cache(maxsize=1)
def worker_cache() -> WorkerCache:
    """This process's :class:`WorkerCache` (made once, closed at exit)."""
    cache = WorkerCache()
    atexit.register(cache.close)
    return cache


# Made at import (under the import lock), so two threads of one worker never make two of them.
worker_cache()


def close_masters() -> None:
    """Free this process's Masters (their FMU instances); at exit, or when done with in-process cases."""
    worker_cache().close()


def worker_stats() -> dict[str, int]:
    """This process's count of FMU loads (Masters instantiated) and of cases run."""
    return worker_cache().stats()


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return f"pid {os.getpid()}"


def case_metrics(r, system: System, rms_after: float) -> dict[str, float]:
    """The table's metrics of one run (m, N/m, N, s)."""
    from co_sim.simulation.metrics import system_metrics

    m = system_metrics(r, system, transient=rms_after)  # the Controller's defaults where the system has none
    m["rms_tracking_error_m"] = m.pop(f"rms_tracking_error_after_{rms_after:g}s_m")
    return {name: float(m[name]) for name in METRICS}


_NO_MESSAGE = "no message (instantiate with logging=True to see them)"


def _fmu_errors(master) -> list[str]:
    """The error messages the FMUs logged in the last run, from every instance of ``master``."""
    if master is None:
        return []
    return [m.removeprefix("[error] ") for n in master.nodes for m in n.instance.messages if m.startswith("[error]")]


def run_case(system: System, fmu_dir: str, rms_after: float) -> dict:
    """Co-simulate one case on this process's Master; never raises: failures are a status and a message."""
    t0 = time.perf_counter()
    out: dict = {"status": "ok", "error": "", "metrics": dict.fromkeys(METRICS)}
    cache = worker_cache()
    master = None
    try:
        with cache.lock, warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # overflow on the way to a divergence: a status
            master = cache.master(system, fmu_dir)
            cache.cases += 1
            try:
                r = master.run(parameters={c.name: dict(c.parameters) for c in system.components})
            except (ValueError, RuntimeError):
                raise
            except Exception:
                cache.drop(system, fmu_dir)  # in an unknown state: the next case loads the FMUs again
                master = None
                raise
        metrics = case_metrics(r, system, rms_after)
        out["metrics"] = metrics
        finite = ("max_tracking_error_m", "final_tracking_error_m", "rms_tracking_error_m")
        if not all(math.isfinite(metrics[k]) for k in finite):
            out.update(status="diverged", error="the tracking error is not finite")
    except ValueError as err:
        log = _fmu_errors(master)
        out.update(status="error", error="; ".join(log) if log else str(err))
    except RuntimeError as err:
        text, log = str(err), _fmu_errors(master)
        if log and _NO_MESSAGE in text:
            text = text.replace(_NO_MESSAGE, log[-1])
        out.update(status="diverged", error=text)
    except Exception as err:
        out.update(status="error", error=f"{type(err).__name__}: {err}")
    out["wall_s"] = time.perf_counter() - t0
    out["worker"] = _worker_name()
    return out


def load_fmus(system: System, fmu_dir: str) -> float:
    """Instantiate this process's Master for ``system`` ahead of the cases; seconds it took."""
    t0 = time.perf_counter()
    cache = worker_cache()
    with cache.lock:
        cache.master(system, fmu_dir)
    return time.perf_counter() - t0
