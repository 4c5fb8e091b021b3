"""Replay a recorded robot position p(t) through the CoupledDmp FMU (``dmp-cosim replay``).

The recording is a CSV with the header ``t,p1,p2,p3`` and, optionally, the reference the
controller used, ``y1,y2,y3,s`` (all four or none). Its time step must be uniform. The FMU is
run at that step, open loop on the recorded p: the DMPs of eqs. (8)-(9) with the phase (3) and
the phase stop tau_a (eq. 8) react to the recorded error e = p - y exactly as they would in the
loop, so the replayed y and s match the recorded ones when the recording came from the same DMP.

Alignment (sample k at t_k = t_0 + k h, h the recording's step):

* set p(t_k), then read the outputs: row k of ``replayed.csv`` holds y(t_k), y_d(t_k), s(t_k),
  the state at t_k (a function of p(t_0) ... p(t_{k-1}) only), and e(t_k) = p(t_k) - y(t_k),
  tau_a(t_k) from that error;
* then doStep(t_k, h): p(t_k) is held over [t_k, t_{k+1}] (zero-order hold), tau_a too;
* the DMP starts at rest at p(t_0) (the FMU's start latch); no step follows the last row.

So a controller log whose row k holds the p measured at t_k and the y(t_k), s(t_k) computed
before that p was used lines up row by row with ``replayed.csv``.
"""

from __future__ import annotations

import csv
import json
import math
import os
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from co_sim.export.fmu_build import build_fmus
from co_sim.simulation.fmu_instance import ExtractedFmu, FmuError, FmuInstance, expand_names
from co_sim.simulation.progress import Progress
from co_sim.simulation.system import SET, Component, checked_value

#: columns a recording must have, and the optional reference columns (all four or none)
REQUIRED_COLUMNS = ("t", "p1", "p2", "p3")
REFERENCE_COLUMNS = ("y1", "y2", "y3", "s")
#: relative tolerance on each time step against the first one
STEP_RTOL = 1e-6
#: the FMU outputs read at every sample, in the order of OUTPUT_COLUMNS after t
FMU_OUTPUTS = ("y[1..3]", "y_d[1..3]", "e[1..3]", "s", "tau_a")
OUTPUT_COLUMNS = ("t", "y1", "y2", "y3", "y_d1", "y_d2", "y_d3", "e1", "e2", "e3", "s", "tau_a")
MODEL = "CoupledDmp"
#: files a replay writes into its output folder
REPLAYED, COMPARISON, FIGURE = "replayed.csv", "comparison.json", "replay.png"


@dataclass(frozen=True)
class Recording:
    """A recording: times t (n), positions p (n, 3), optionally the recorded y (n, 3) and s (n)."""

    path: Path
    t: np.ndarray
    p: np.ndarray
    y: np.ndarray | None
    s: np.ndarray | None

    @property
    def step(self) -> float:
        """The uniform time step h = (t_{n-1} - t_0) / (n - 1)."""
        return float((self.t[-1] - self.t[0]) / (self.t.size - 1))


def _header(path: Path, line: int, row: list[str]) -> dict[str, int]:
    """Column name -> index; ValueError naming a duplicate, unknown or missing column."""
    names = [name.strip() for name in row]
    known = REQUIRED_COLUMNS + REFERENCE_COLUMNS
    try:
        float(names[0])
    except ValueError:
        pass
    else:
        raise ValueError(f"{path}: line {line}: no header; the first line must name the columns, {','.join(known)}")
    for i, name in enumerate(names):
        if name not in known:
            raise ValueError(
                f"{path}: line {line}, column {i + 1}: unknown column {name!r}; "
                f"a recording has {','.join(REQUIRED_COLUMNS)} and optionally {','.join(REFERENCE_COLUMNS)}"
            )
        if names.index(name) != i:
            raise ValueError(f"{path}: line {line}, column {i + 1}: column {name!r} appears twice")
    missing = [name for name in REQUIRED_COLUMNS if name not in names]
    if missing:
        raise ValueError(f"{path}: line {line}: missing column {missing[0]!r} (header: {','.join(names)})")
    present = [name for name in REFERENCE_COLUMNS if name in names]
    if present and len(present) != len(REFERENCE_COLUMNS):
        absent = [name for name in REFERENCE_COLUMNS if name not in names]
        raise ValueError(
            f"{path}: line {line}: missing column {absent[0]!r}: the recorded reference is "
            f"{','.join(REFERENCE_COLUMNS)}, all four or none (header: {','.join(names)})"
        )
    return {name: i for i, name in enumerate(names)}


def read_recording(path: str | Path) -> Recording:
    """Read and check a recording CSV (header line first; blank lines and ``#`` comments skipped).

    ValueError naming the file, the line and the column: a missing, unknown or duplicate
    column, a field that is not a finite number, a row of the wrong length, fewer than 2 rows,
    a time that does not increase or a step differing from the first by more than STEP_RTOL.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"recording {str(path)!r} does not exist")
    columns: dict[str, int] = {}
    rows: list[list[float]] = []
    lines: list[int] = []
    with path.open(newline="") as f:
        reader = csv.reader(f)
        for row in reader:
            line = reader.line_num
            if not row or not "".join(row).strip() or row[0].lstrip().startswith("#"):
                continue
            if not columns:
                columns = _header(path, line, row)
                continue
            if len(row) != len(columns):
                raise ValueError(f"{path}: line {line}: {len(row)} fields, the header has {len(columns)}")
            rows.append([_number(path, line, name, row[i]) for name, i in columns.items()])
            lines.append(line)
    if not columns:
        raise ValueError(f"{path}: empty file; the first line must be the header {','.join(REQUIRED_COLUMNS)}")
    if len(rows) < 2:
        raise ValueError(f"{path}: {len(rows)} data row(s); a replay needs at least 2 (one step)")
    data = np.array(rows)
    col = {name: data[:, j] for j, name in enumerate(columns)}
    t = col["t"]
    _check_uniform(path, t, lines)
    has_reference = "s" in col
    return Recording(
        path=path,
        t=t,
        p=np.column_stack([col["p1"], col["p2"], col["p3"]]),
        y=np.column_stack([col["y1"], col["y2"], col["y3"]]) if has_reference else None,
        s=col["s"] if has_reference else None,
    )


def _number(path: Path, line: int, column: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{path}: line {line}, column {column}: not a number: {text.strip()!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"{path}: line {line}, column {column}: {text.strip()!r} is not a finite number")
    return value


def _check_uniform(path: Path, t: np.ndarray, lines: list[int]) -> None:
    """Every step t_{i+1} - t_i equal to the first one h within STEP_RTOL h, h > 0."""
    steps = np.diff(t)
    h = float(steps[0])
    if not h > 0.0:
        raise ValueError(
            f"{path}: line {lines[1]}, column t: time {float(t[1])!r} does not increase (previous {float(t[0])!r})"
        )
    bad = np.flatnonzero(np.abs(steps - h) > STEP_RTOL * h)
    if bad.size:
        i = int(bad[0])
        raise ValueError(
            f"{path}: line {lines[i + 1]}, column t: non-uniform time step: t = {float(t[i + 1])!r} - "
            f"{float(t[i])!r} = {float(steps[i])!r}, the first step is {h!r} (relative tolerance {STEP_RTOL:g}); "
            "a replay runs at one uniform step"
        )


def parse_override(text: str) -> tuple[str, object]:
    """ "tau_dmp=5" -> ("tau_dmp", 5.0); "g=[0.4, 0.2, 0.1]" -> a list; bare words are strings."""
    name, sep, raw = text.partition("=")
    if not sep or not name.strip():
        raise ValueError(f"--set expects NAME=VALUE (a CoupledDmp parameter), got {text!r}")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return name.strip(), value


def fmu_parameters(fmu: ExtractedFmu, demo: Path, overrides: Mapping[str, object]) -> dict[str, object]:
    """{element name: value} for the FMU: demo_file = ``demo``, then ``overrides`` by name.

    A name is any parameter of the FMU's modelDescription (a vector by its bare name, ``g``, or
    ``g[1]``, ``g[1..3]``); one number sets every element named. Each value is checked against the
    parameter's declaration as a ``--set`` value is (``co_sim.simulation.system.checked_value``).
    ValueError naming the parameter: unknown, demo_file (given by ``demo``), a wrong count of values,
    a value of the wrong type or out of its bounds.
    """
    component = Component(MODEL, MODEL)
    variables = {  # the parameters and the goal input g (its start value); p is the recording's
        name: v for name, v in fmu.variables.items() if v.causality == "parameter" or name.startswith("g[")
    }
    bases = sorted({name.split("[")[0] for name in variables} - {"demo_file"})
    parameters: dict[str, object] = {"demo_file": str(demo)}
    for name, value in overrides.items():
        if name == "demo_file":
            raise ValueError("--set demo_file: the demonstration is given by --demo")
        try:
            elements = expand_names(name, variables, MODEL)
        except ValueError:
            raise ValueError(
                f"--set {name}: {MODEL} has no parameter {name!r}; parameters: {', '.join(bases)}"
            ) from None
        values = value if isinstance(value, list) else [value] * len(elements)
        if len(values) != len(elements):
            raise ValueError(f"--set {name}: {len(elements)} value(s) expected, got {value!r}")
        for element, v in zip(elements, values):
            parameters[element] = checked_value(component, element, v, SET)
    return parameters


def run_replay(fmu: ExtractedFmu, recording: Recording, parameters: dict, progress: bool = True) -> np.ndarray:
    """The FMU driven by the recorded p: rows (t_k, y, y_d, e, s, tau_a) in OUTPUT_COLUMNS order.

    At each sample k: set p(t_k), read the outputs, doStep(t_k, h) (none after the last row).
    ValueError when the FMU refuses the parameters or a step (its message attached).
    """
    n, h = recording.t.size, recording.step
    out = np.zeros((n, len(OUTPUT_COLUMNS)))
    out[:, 0] = recording.t
    bar = Progress(n, label="replay", enabled=progress)
    with FmuInstance(fmu, "replay", logging=True) as inst:
        try:
            inst.initialize(parameters, start_time=float(recording.t[0]))
        except FmuError as err:
            raise ValueError(f"{MODEL} refused the parameters: {err}") from None
        p = inst.port("p[1..3]")
        y = inst.port(*FMU_OUTPUTS)
        values, rows = y.values, out[:, 1:]
        for k in range(n):
            p.set(recording.p[k])
            y.get()
            rows[k] = values
            if k < n - 1:
                try:
                    inst.step(h)
                except FmuError as err:
                    raise ValueError(
                        f"{recording.path}: replay stopped at t = {float(recording.t[k])!r}: {err}"
                    ) from None
            bar.update(k + 1)
    bar.close()
    return out


def compare(recording: Recording, replayed: np.ndarray) -> dict[str, object]:
    """max and final |y_FMU - y_rec| (Euclidean, m), per-axis max, and |s_FMU - s_rec|."""
    dy = replayed[:, 1:4] - recording.y
    norm = np.linalg.norm(dy, axis=1)
    ds = np.abs(replayed[:, 10] - recording.s)
    return {
        "y_max_m": float(norm.max()),
        "y_final_m": float(norm[-1]),
        "y_max_per_axis_m": np.abs(dy).max(axis=0).tolist(),
        "t_at_y_max_s": float(recording.t[int(norm.argmax())]),
        "s_max": float(ds.max()),
        "s_final": float(ds[-1]),
        "t_at_s_max_s": float(recording.t[int(ds.argmax())]),
    }


def plot(recording: Recording, replayed: np.ndarray, path: Path) -> Path:
    """Per axis y recorded against replayed, and s (left); replayed - recorded (right)."""
    from co_sim.simulation.figures import AXES, _plt, _save

    plt = _plt()
    fig, axes = plt.subplots(4, 2, figsize=(10, 8), sharex=True)
    t = recording.t
    series = [(f"y_{a} [m]", recording.y[:, i], replayed[:, 1 + i]) for i, a in enumerate(AXES)]
    series.append(("s", recording.s, replayed[:, 10]))
    for (label, rec, rep), (left, right) in zip(series, axes):
        left.plot(t, rec, "k", lw=2.5, alpha=0.35, label="recorded")
        left.plot(t, rep, "C0", lw=1, label="replayed (FMU)")
        left.set(ylabel=label)
        right.plot(t, rep - rec, "C3", lw=1)
        right.set(ylabel=f"diff {label}")
        for ax in (left, right):
            ax.grid(True)
    axes[0, 0].legend(fontsize=8)
    axes[0, 0].set_title(f"Replay of {recording.path.name}")
    axes[0, 1].set_title("diff = replayed - recorded")
    for ax in axes[-1]:
        ax.set(xlabel="t [s]")
    return _save(fig, path)


def _write_all(out_dir: Path, writers: dict[str, Callable[[Path], object]]) -> dict[str, str]:
    """Write each file to a temporary name, then move them all into place (nothing half-written)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    temporary = {name: out_dir / f".{Path(name).stem}.tmp{Path(name).suffix}" for name in writers}
    try:
        for name, write in writers.items():
            write(temporary[name])
        for name in writers:
            os.replace(temporary[name], out_dir / name)
    finally:
        for tmp in temporary.values():
            tmp.unlink(missing_ok=True)
    return {name: str(out_dir / name) for name in writers}


def replay(
    recording: str | Path,
    demo: str | Path,
    overrides: Mapping[str, object] | None = None,
    out_dir: str | Path = "results/replay",
    fmu_dir: str | Path = "build/fmus",
    progress: bool = True,
) -> dict[str, object]:
    """Replay ``recording`` through the CoupledDmp FMU learned from ``demo``; write the results.

    Writes ``replayed.csv`` (OUTPUT_COLUMNS) into ``out_dir`` and, when the recording holds y
    and s, ``comparison.json`` (see :func:`compare`) and ``replay.png``; a previous run's
    comparison and figure are removed otherwise. Builds the FMU into ``fmu_dir`` if missing
    or out of date. Returns the summary (the content of ``comparison.json`` when written).
    ValueError on bad input, naming it; nothing is written then.
    """
    rec = read_recording(recording)
    demo = Path(demo).resolve()
    if not demo.is_file():
        raise ValueError(f"demonstration file {str(demo)!r} does not exist")
    fmu_path = build_fmus(fmu_dir, robots=(), progress=lambda message: None)[MODEL]
    fmu = ExtractedFmu(fmu_path)
    try:
        parameters = fmu_parameters(fmu, demo, overrides or {})
        replayed = run_replay(fmu, rec, parameters, progress=progress)
    finally:
        fmu.cleanup()
    out_dir = Path(out_dir)
    summary: dict[str, object] = {
        "recording": str(rec.path.resolve()),
        "demo": str(demo),
        "overrides": dict(overrides or {}),
        "rows": int(rec.t.size),
        "step_s": rec.step,
        "fmu": str(Path(fmu_path).resolve()),
    }
    header = ",".join(OUTPUT_COLUMNS)
    writers: dict[str, Callable[[Path], object]] = {
        REPLAYED: lambda path: np.savetxt(path, replayed, delimiter=",", header=header, comments="", fmt="%.17g")
    }
    if rec.y is not None:
        summary["comparison"] = compare(rec, replayed)
        writers[FIGURE] = lambda path: plot(rec, replayed, path)
        writers[COMPARISON] = lambda path: path.write_text(json.dumps(summary, indent=2) + "\n")
    summary["written"] = [str(out_dir / name) for name in writers]
    _write_all(out_dir, writers)
    if rec.y is None:
        for stale in (COMPARISON, FIGURE):
            (out_dir / stale).unlink(missing_ok=True)
    return summary
