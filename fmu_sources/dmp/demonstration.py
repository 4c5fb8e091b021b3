"""Demonstrations: sampled Cartesian motions to learn a DMP from.

A demonstration is time t (n,) and position y (n, 3), with velocity and acceleration
given or obtained by second-order finite differences (``numpy.gradient``), and optionally the
hand orientation q (n, 4) as unit quaternions w, x, y, z for the pose DMP
(``fmu_sources.dmp.quaternion``). A CSV file holds t,x,y,z and, optionally, the velocity
dx,dy,dz, the acceleration ddx,ddy,ddz and the orientation qw,qx,qy,qz (:func:`from_csv`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fmu_sources.dmp.quaternion import orientation_demonstration
from fmu_sources.interface import checks


@dataclass(frozen=True)
class Demonstration:
    """A demonstrated motion: t (n,), y, yd, ydd (n, dims), t strictly increasing, all finite.

    ``q``: the demonstrated orientations (n, 4), unit quaternions w, x, y, z made sign-continuous
    (``quaternion.orientation_demonstration``), or None for a position-only demonstration.
    """

    t: np.ndarray
    y: np.ndarray
    yd: np.ndarray
    ydd: np.ndarray
    q: np.ndarray | None = None

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    @property
    def start(self) -> np.ndarray:
        return self.y[0].copy()

    @property
    def goal(self) -> np.ndarray:
        return self.y[-1].copy()


def from_arrays(t, y, yd=None, ydd=None, dims: int = 3, q=None) -> Demonstration:
    """Check and wrap arrays; missing derivatives by finite differences; ``q`` optional orientations (n, 4).

    Raises ValueError naming the array when it has fewer than 2 samples, the wrong number
    of columns, NaN or inf values, or when t is not strictly increasing; a zero quaternion too.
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
    if q is not None:
        q = orientation_demonstration(t, q).q
    return Demonstration(t - t[0], y, yd, ydd, q)


#: Column names of a demonstration CSV: time (s), position (m), velocity (m/s), acceleration (m/s2),
#: orientation (unit quaternion w, x, y, z; by header name only).
CSV_COLUMNS = ("t", "x", "y", "z", "dx", "dy", "dz", "ddx", "ddy", "ddz", "qw", "qx", "qy", "qz")
_POSITION, _VELOCITY, _ACCELERATION = CSV_COLUMNS[:4], CSV_COLUMNS[4:7], CSV_COLUMNS[7:10]
_ORIENTATION = CSV_COLUMNS[10:]


def from_csv(path: str | Path) -> Demonstration:
    """Read a demonstration CSV: ``t,x,y,z``, optionally ``dx,dy,dz``, ``ddx,ddy,ddz``, ``qw,qx,qy,qz``.

    With a header line (its first line that is not blank nor a ``#`` comment, not all numbers),
    columns are matched by name, in any order: t, x, y, z are required, the velocity group
    dx, dy, dz, the acceleration group ddx, ddy, ddz and the orientation group qw, qx, qy, qz
    (a quaternion per row, normalised on reading) are each whole or absent. Without a
    header the columns are positional: 4 (t,x,y,z), 7 (+ dx,dy,dz) or 10 (+ ddx,ddy,ddz).
    Given velocities and accelerations are used as they are; missing ones come from finite
    differences (:func:`from_arrays`). Units: s, m, m/s, m/s2.

    Raises ValueError naming the file and the line or column at fault.
    """
    path = Path(path)
    where = f"demonstration file {str(path)!r}"
    if not path.is_file():
        raise ValueError(f"{where} does not exist")
    rows = [(n, line) for n, line in enumerate(path.read_text().splitlines(), 1)]
    rows = [(n, line) for n, line in rows if line.strip() and not line.lstrip().startswith("#")]
    if rows and not _is_numeric_row(rows[0][1]):
        names = _header_columns(where, rows[0][1])
        rows = rows[1:]
    elif rows:
        names = _positional_columns(where, rows[0][1])
    else:
        names = _POSITION
    data = np.empty((len(rows), len(names)))
    for i, (n, line) in enumerate(rows):
        values = line.split(",")
        if len(values) != len(names):
            raise ValueError(
                f"{where}, line {n}: must have {len(names)} columns {','.join(names)} on every row, got {len(values)}"
            )
        for j, value in enumerate(values):
            try:
                data[i, j] = float(value)
            except ValueError:
                raise ValueError(
                    f"{where} is not a numeric CSV: line {n}, column {names[j]!r} holds {value.strip()!r}"
                ) from None
    bad = np.argwhere(~np.isfinite(data))
    if bad.size:
        i, j = bad[0]
        raise ValueError(f"{where}, line {rows[i][0]}, column {names[j]!r}: non-finite value {float(data[i, j])!r}")
    column = {name: data[:, j] for j, name in enumerate(names)}

    def group(members: tuple[str, ...]) -> np.ndarray | None:
        return np.column_stack([column[m] for m in members]) if members[0] in column else None

    try:
        return from_arrays(
            column["t"], group(_POSITION[1:]), group(_VELOCITY), group(_ACCELERATION), q=group(_ORIENTATION)
        )
    except ValueError as err:
        raise ValueError(f"{where}: {err}") from None


def _header_columns(where: str, line: str) -> tuple[str, ...]:
    """The column names of a header line; ValueError for an unknown, repeated or missing name."""
    names = tuple(name.strip() for name in line.split(","))
    for name in names:
        if name not in CSV_COLUMNS:
            raise ValueError(f"{where}: unknown column {name!r} in the header; known: {', '.join(CSV_COLUMNS)}")
        if names.count(name) > 1:
            raise ValueError(f"{where}: column {name!r} appears {names.count(name)} times in the header")
    for members in (_POSITION, _VELOCITY, _ACCELERATION, _ORIENTATION):
        present = [m for m in members if m in names]
        if (present or members is _POSITION) and len(present) < len(members):
            missing = next(m for m in members if m not in names)
            raise ValueError(f"{where}: the header lacks column {missing!r} (columns {','.join(members)} go together)")
    return names


def _positional_columns(where: str, line: str) -> tuple[str, ...]:
    """The columns of a file without header, from the number of values on its first row."""
    count = len(line.split(","))
    if count not in (4, 7, 10):
        raise ValueError(
            f"{where}: without a header a row has 4 columns t,x,y,z, 7 (+ dx,dy,dz) or 10 (+ ddx,ddy,ddz), got {count}"
        )
    return CSV_COLUMNS[:count]


def to_csv(demo: Demonstration, path: str | Path, derivatives: bool = False) -> None:
    """Write ``t,x,y,z`` (with ``derivatives``: also dx,dy,dz,ddx,ddy,ddz; then qw,qx,qy,qz if any) with a header.

    Values are written with 17 significant digits, so :func:`from_csv` reads back the same floats.
    """
    if demo.y.shape[1] != 3:
        raise ValueError(f"a demonstration CSV holds 3-D motions, got {demo.y.shape[1]} dimensions")
    columns = [demo.t, demo.y, demo.yd, demo.ydd] if derivatives else [demo.t, demo.y]
    names = CSV_COLUMNS[:10] if derivatives else _POSITION
    if demo.q is not None:
        columns, names = [*columns, demo.q], (*names, *_ORIENTATION)
    np.savetxt(path, np.column_stack(columns), delimiter=",", header=",".join(names), comments="", fmt="%.17g")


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
