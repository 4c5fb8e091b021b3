"""Co-simulation results: one numpy array, columns named ``time`` and ``Component.variable``."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np


class Results:
    """``results["Arm.p"]`` is the (steps, 3) block of p[1..3]; ``results["Arm.p[2]"]`` one column."""

    def __init__(self, names: list[str], data: np.ndarray) -> None:
        if data.ndim != 2 or data.shape[1] != len(names):
            raise ValueError(f"{len(names)} names for data of shape {data.shape}")
        self.names = list(names)
        self.data = data
        self._index = {n: i for i, n in enumerate(names)}

    @property
    def time(self) -> np.ndarray:
        return self.data[:, 0]

    def __contains__(self, name: str) -> bool:
        return name in self._index or f"{name}[1]" in self._index

    def __getitem__(self, name: str) -> np.ndarray:
        if name in self._index:
            return self.data[:, self._index[name]]
        cols, i = [], 1
        while f"{name}[{i}]" in self._index:
            cols.append(self._index[f"{name}[{i}]"])
            i += 1
        if not cols:
            raise KeyError(f"no result column {name!r}")
        return self.data[:, cols]

    def to_csv(self, path: str | Path) -> Path:
        """Write all columns (header line of names); atomic: a partial file never replaces a good one."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".partial")
        np.savetxt(tmp, self.data, delimiter=",", header=",".join(self.names), comments="", fmt="%.10g")
        os.replace(tmp, path)
        return path

    @classmethod
    def from_csv(cls, path: str | Path) -> Results:
        path = Path(path)
        with path.open() as f:
            names = f.readline().strip().split(",")
        return cls(names, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2))
