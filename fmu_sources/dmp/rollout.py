"""Whole trajectories from the online stepper: open loop, or closed with a robot callback."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from fmu_sources.dmp.coupled import CoupledDmp
from fmu_sources.dmp.model import DmpModel
from fmu_sources.interface import checks


@dataclass(frozen=True)
class Rollout:
    """Sampled signals of a rollout, each (n, 3) but t (n,) and phase, tau_a (n,)."""

    t: np.ndarray
    y_d: np.ndarray
    y: np.ndarray
    y_dot: np.ndarray
    y_ddot: np.ndarray
    p: np.ndarray
    phase: np.ndarray
    tau_a: np.ndarray


def rollout(
    dmp: CoupledDmp | DmpModel,
    duration: float,
    dt: float = 1e-3,
    robot: Callable[[float, CoupledDmp], np.ndarray] | None = None,
) -> Rollout:
    """Step ``dmp`` from its current state for ``duration`` seconds at ``dt``.

    ``robot(t, dmp)`` returns the measured position p at time t (after ``dmp.evaluate`` of the
    previous p, so it may read ``dmp.y``, ``dmp.y_dot``, ``dmp.y_ddot``); without it the robot
    tracks perfectly (p = y) and the result is the DMP's own motion. A DmpModel is rolled out
    open loop with phase stopping off.
    """
    duration = checks.positive("duration", duration)
    dt = checks.positive("dt", dt)
    if isinstance(dmp, DmpModel):
        dmp = CoupledDmp(dmp, coupling=False, phase_stop=False)
    n = int(round(duration / dt))
    t = np.arange(n + 1) * dt
    out = {name: np.zeros((n + 1, 3)) for name in ("y_d", "y", "y_dot", "y_ddot", "p")}
    phase = np.zeros(n + 1)
    tau_a = np.zeros(n + 1)
    p = dmp.y.copy()
    for i in range(n + 1):
        if robot is not None:
            p = np.asarray(robot(t[i], dmp), dtype=float)
        else:
            p[:] = dmp.y
        dmp.evaluate(p)
        out["y_d"][i] = dmp.y_d
        out["y"][i] = dmp.y
        out["y_dot"][i] = dmp.y_dot
        out["y_ddot"][i] = dmp.y_ddot
        out["p"][i] = p
        phase[i] = dmp.phase
        tau_a[i] = dmp.tau_a
        if i < n:
            dmp.step(p, dt)
    return Rollout(t=t, phase=phase, tau_a=tau_a, **out)
