"""Demonstrations: sampled Cartesian motions to learn a DMP from.

A demonstration is time t (n,) and position y (n, 3), with velocity and acceleration
given or obtained by second-order finite differences (``numpy.gradient``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fmu_sources import checks


@dataclass(frozen=True)
class Demonstration:
    """A demonstrated motion: t (n,), y, yd, ydd (n, dims), t strictly increasing, all finite."""

    t: np.ndarray
    y: np.ndarray
    yd: np.ndarray
    ydd: np.ndarray

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    @property
    def start(self) -> np.ndarray:
        return self.y[0].copy()

    @property
    def goal(self) -> np.ndarray:
        return self.y[-1].copy()


def from_arrays(t, y, yd=None, ydd=None, dims: int = 3) -> Demonstration:
    """Check and wrap arrays; missing derivatives by finite differences.

    Raises ValueError naming the array when it has fewer than 2 samples, the wrong number
    of columns, NaN or inf values, or when t is not strictly increasing.
    """
    t = np.array(t, dtype=float).reshape(-1)
    y = np.array(y, dtype=float)
    if t.size < 2:
        raise ValueError(f"a demonstration needs at least 2 samples, got {t.size}")
    if y.ndim != 2 or y.shape[1] != dims:
        raise ValueError(f"demonstration positions y must have {dims} columns, got shape {y.shape}")
    if y.shape[0] != t.size:
        raise ValueError(f"demonstration has {t.size} times but {y.shape[0]} positions")
    for name, arr in (("t", t), ("y", y)):
        if not np.all(np.isfinite(arr)):
            bad = np.argwhere(~np.isfinite(arr))[0]
            raise ValueError(f"demonstration {name} has a non-finite value at index {bad.tolist()}")
    steps = np.diff(t)
    if np.any(steps <= 0):
        i = int(np.argmax(steps <= 0))
        raise ValueError(
            f"demonstration time must be strictly increasing; t[{i}] = {float(t[i])!r}, "
            f"t[{i + 1}] = {float(t[i + 1])!r}"
        )
    edge = 2 if t.size >= 3 else 1
    yd = np.gradient(y, t, axis=0, edge_order=edge) if yd is None else np.array(yd, dtype=float)
    ydd = np.gradient(yd, t, axis=0, edge_order=edge) if ydd is None else np.array(ydd, dtype=float)
    for name, arr in (("yd", yd), ("ydd", ydd)):
        if arr.shape != y.shape:
            raise ValueError(f"demonstration {name} must have shape {y.shape}, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"demonstration {name} has non-finite values")
    return Demonstration(t - t[0], y, yd, ydd)


def from_csv(path: str | Path) -> Demonstration:
    """Read a CSV with columns ``t,x,y,z`` (a header line is optional).

    Raises ValueError naming the file when it is missing or malformed.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"demonstration file {str(path)!r} does not exist")
    lines = path.read_text().splitlines()
    rows = [line for line in lines if line.strip() and not line.lstrip().startswith("#")]
    if rows and not _is_numeric_row(rows[0]):
        rows = rows[1:]
    try:
        data = np.array([[float(v) for v in row.split(",")] for row in rows], dtype=float)
    except ValueError as err:
        raise ValueError(f"demonstration file {str(path)!r} is not a numeric CSV: {err}") from None
    if data.ndim != 2 or data.shape[0] == 0 or data.shape[1] != 4:
        cols = data.shape[1] if data.ndim == 2 and data.size else 0
        raise ValueError(f"demonstration file {str(path)!r} must have 4 columns t,x,y,z on every row, got {cols}")
    try:
        return from_arrays(data[:, 0], data[:, 1:])
    except ValueError as err:
        raise ValueError(f"demonstration file {str(path)!r}: {err}") from None


def to_csv(demo: Demonstration, path: str | Path) -> None:
    """Write ``t,x,y,z`` with a header line."""
    data = np.column_stack([demo.t, demo.y])
    np.savetxt(path, data, delimiter=",", header="t,x,y,z", comments="", fmt="%.12g")


def minimum_jerk(start, goal, duration: float, samples: int = 1001) -> Demonstration:
    """Minimum-jerk point-to-point motion (Flash & Hogan 1985), exact derivatives.

    y(t) = y0 + (g - y0)(10 r^3 - 15 r^4 + 6 r^5), r = t / T.
    """
    start = checks.finite_vector("start", start, None)
    goal = checks.finite_vector("goal", goal, start.size)
    duration = checks.positive("duration", duration)
    checks.at_least("samples", samples, 2)
    t = np.linspace(0.0, duration, samples)
    r = (t / duration)[:, None]
    span = goal - start
    y = start + span * (10 * r**3 - 15 * r**4 + 6 * r**5)
    yd = span * (30 * r**2 - 60 * r**3 + 30 * r**4) / duration
    ydd = span * (60 * r - 180 * r**2 + 120 * r**3) / duration**2
    return Demonstration(t, y, yd, ydd)


def _is_numeric_row(row: str) -> bool:
    try:
        [float(v) for v in row.split(",")]
    except ValueError:
        return False
    return True
