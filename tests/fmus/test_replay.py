"""``dmp-cosim replay``: a recording of the library's own closed-loop rollout replays through the
CoupledDmp FMU to 1e-9, the alignment is the documented one, bad input is named and writes nothing."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from co_sim.simulation.replay import COMPARISON, FIGURE, OUTPUT_COLUMNS, REPLAYED, replay
from fmu_sources import dmp
from fmu_sources.cores.coupled_dmp import AUTO_CLOCK, REFERENCE_DEFAULTS
from tests.fmu_fixtures import FMU_DIR, ROOT

START = np.array([0.05, -0.2, -0.1])
DEMO_END = np.array([0.35, 0.15, 0.25])
DEMO_S = 3.0
#: the recording's step: not the 1 ms of the other FMU tests, so the replay must take it from the file
STEP = 2e-3
DURATION = 6.0
#: parameters given to the FMU with --set and to the library rollout alike
OVERRIDES = {"tau_dmp": 3.5, "c_sig": 0.1, "g": [0.3, 0.1, 0.25]}
#: the robot: a first-order lag on y, pushed by PUSH along y over [1, 2.5] s
LAG_S = 0.05
PUSH = np.array([0.0, 0.15, 0.0])
TOL = 1e-9


def write_demo(path: Path) -> Path:
    """Minimum jerk START -> DEMO_END with a sine added in x (not what the synthetic demo would be)."""
    base = dmp.minimum_jerk(START, DEMO_END, DEMO_S, samples=301)
    y = base.y.copy()
    y[:, 0] += 0.05 * np.sin(np.pi * base.t / DEMO_S)
    dmp.to_csv(dmp.from_arrays(base.t, y), path)
    return path


def library_dmp(demo_file: Path, regression: str = "least_squares", integrator: str = "rk4") -> dmp.CoupledDmp:
    """The CoupledDmp as the FMU builds it: learned from the CSV, scaled to g and tau, started at START."""
    v = {**REFERENCE_DEFAULTS, **OVERRIDES}
    formulation = str(v["formulation"])
    model = dmp.learn(
        dmp.from_csv(demo_file),
        n_kernels=int(v["n_kernels"]),
        formulation=formulation,
        canonical_clock=AUTO_CLOCK[formulation],
        k=float(v["k"]),
        d=float(v["d"]),
        alpha_s=float(v["alpha_s"]),
        regression=regression,
    )
    model = model.with_tau(float(v["tau_dmp"])).with_goal(v["g"]).with_start(START)
    a_sig, c_sig, coupling = float(v["a_sig"]), float(v["c_sig"]), bool(v["coupling"])
    return dmp.CoupledDmp(model, a_sig=a_sig, c_sig=c_sig, coupling=coupling, integrator=integrator)


class PushedLag:
    """p(t) = q(t) + push(t); q a first-order lag on y held over each step (q(0) = START)."""

    def __init__(self) -> None:
        self.q = START.copy()
        self.y = START.copy()
        self.gain = 1.0 - np.exp(-STEP / LAG_S)

    def __call__(self, t: float, ref: dmp.CoupledDmp) -> np.ndarray:
        self.q += self.gain * (self.y - self.q)
        self.y = ref.y.copy()
        bump = np.sin(np.pi * np.clip((t - 1.0) / 0.3, 0.0, 0.5)) * np.sin(np.pi * np.clip((2.5 - t) / 0.3, 0.0, 0.5))
        return self.q + bump * PUSH


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """(demo CSV, recording CSV t,p,y,s at full precision, the rollout)."""
    folder = tmp_path_factory.mktemp("replay")
    demo = write_demo(folder / "demo.csv")
    run = dmp.rollout(library_dmp(demo), DURATION, STEP, robot=PushedLag())
    recording = folder / "recording.csv"
    data = np.column_stack([run.t, run.p, run.y, run.phase])
    np.savetxt(recording, data, delimiter=",", header="t,p1,p2,p3,y1,y2,y3,s", comments="", fmt="%.17g")
    return demo, recording, run


def cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    command = [sys.executable, "-m", "co_sim.cli", "replay", *map(str, args), "--fmu-dir", str(FMU_DIR)]
    return subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def set_args(overrides: dict) -> list[str]:
    return [a for name, value in overrides.items() for a in ("--set", f"{name}={json.dumps(value)}")]


def test_rollout_recording_replays_to_1e9(recorded, tmp_path):
    demo, recording, run = recorded
    # the recording is a real test of the coupling and the phase stop: e reaches c_sig, the phase stalls
    e = np.linalg.norm(run.p - run.y, axis=1)
    assert e.max() > OVERRIDES["c_sig"] and run.tau_a.max() > 100 * OVERRIDES["tau_dmp"]
    out = tmp_path / "out"
    result = cli(recording, "--demo", demo, *set_args(OVERRIDES), "--out", out, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary == json.loads((out / COMPARISON).read_text())
    assert summary["rows"] == run.t.size and summary["step_s"] == pytest.approx(STEP, rel=1e-12)
    c = summary["comparison"]
    print(f"replay of the rollout: {json.dumps(c)}")
    assert c["y_max_m"] < TOL and c["y_final_m"] < TOL and max(c["y_max_per_axis_m"]) < TOL
    assert c["s_max"] < TOL and c["s_final"] < TOL
    replayed = np.loadtxt(out / REPLAYED, delimiter=",", skiprows=1)
    assert (out / REPLAYED).read_text().splitlines()[0] == ",".join(OUTPUT_COLUMNS)
    np.testing.assert_array_equal(replayed[:, 0], run.t)
    # row k: e = p(t_k) - y(t_k), tau_a from that error, y_d the desired DMP at t_k
    np.testing.assert_allclose(replayed[:, 7:10], run.p - replayed[:, 1:4], rtol=0, atol=1e-15)
    np.testing.assert_allclose(replayed[:, 11], run.tau_a, rtol=1e-9)
    np.testing.assert_allclose(replayed[:, 4:7], run.y_d, rtol=0, atol=TOL)
    assert (out / FIGURE).stat().st_size > 20_000


def test_row_k_is_the_state_before_p_k_and_the_step_holds_p_k(recorded, tmp_path):
    """Changing p at row k alone changes e and tau_a at row k, y and s only from row k + 1 on."""
    demo, recording, _ = recorded
    lines = recording.read_text().splitlines()[:301]
    header, rows = "t,p1,p2,p3", [line.split(",")[:4] for line in lines[1:]]
    k = 200
    runs = []
    for dp in (0.0, 0.05):
        moved = [list(r) for r in rows]
        moved[k][1] = repr(float(moved[k][1]) + dp)
        path = tmp_path / f"rec-{dp}.csv"
        path.write_text("\n".join([header, *(",".join(r) for r in moved)]) + "\n")
        out = tmp_path / f"out-{dp}"
        summary = replay(path, demo, OVERRIDES, out_dir=out, fmu_dir=FMU_DIR, progress=False)
        assert "comparison" not in summary and not (out / COMPARISON).exists() and not (out / FIGURE).exists()
        runs.append(np.loadtxt(out / REPLAYED, delimiter=",", skiprows=1))
    a, b = runs
    y_s = [1, 2, 3, 10]
    np.testing.assert_array_equal(a[: k + 1][:, y_s], b[: k + 1][:, y_s])
    assert b[k, 7] - a[k, 7] == pytest.approx(0.05, rel=1e-9)  # e1 = p1 - y1 at row k
    assert np.all(np.abs(a[k + 1 :, 1] - b[k + 1 :, 1]) > 0)  # the step from t_k held the moved p


def small_recording(path: Path, edit=None, header: str = "t,p1,p2,p3,y1,y2,y3,s") -> Path:
    """Six rows of a resting robot at START at STEP; ``edit(rows)`` changes them first (strings)."""
    rows = [[repr(i * STEP), *map(repr, START.tolist()), *map(repr, START.tolist()), "1.0"] for i in range(6)]
    if edit:
        edit(rows)
    width = len(header.split(","))
    path.write_text("\n".join([header, *(",".join(r[:width]) for r in rows)]) + "\n")
    return path


def _set(rows, i, j, value):
    rows[i][j] = value


BAD_INPUT = {
    # name: (recording edit, header, extra arguments, words the message must contain)
    "non-uniform t": (lambda r: _set(r, 3, 0, repr(3.5 * STEP)), None, [], ["line 5", "column t", "non-uniform"]),
    "NaN": (lambda r: _set(r, 4, 2, "nan"), None, [], ["line 6", "column p2", "not a finite number"]),
    "not a number": (lambda r: _set(r, 1, 3, "0.1x"), None, [], ["line 3", "column p3", "'0.1x'"]),
    "missing column": (None, "t,p1,p2", [], ["missing column 'p3'"]),
    "partial reference": (None, "t,p1,p2,p3,y1,y2,y3", [], ["missing column 's'"]),
    "no header": (None, "0,0,0,0", [], ["line 1", "no header", "t,p1,p2,p3"]),
    "time not increasing": (lambda r: _set(r, 1, 0, "0"), None, [], ["line 3", "column t", "does not increase"]),
    "one row": (lambda r: r.__delitem__(slice(1, None)), None, [], ["1 data row", "at least 2"]),
    "unknown --set name": (None, None, ["--set", "tau_x=2"], ["no parameter 'tau_x'", "tau_dmp", "g"]),
    "--set of a wrong type": (
        None,
        None,
        ["--set", "n_kernels=2.5"],
        ["n_kernels", "an integer", "2.5"],
    ),
    "--set refused by the FMU": (None, None, ["--set", "tau_dmp=-1"], ["tau_dmp", "-1", "a finite number > 0"]),
    "missing demo file": (None, None, ["--demo", "no-such-demo.csv"], ["no-such-demo.csv", "does not exist"]),
}


@pytest.mark.parametrize("case", BAD_INPUT)
def test_bad_input_exits_2_naming_the_problem_and_writes_nothing(case, recorded, tmp_path):
    edit, header, extra, words = BAD_INPUT[case]
    demo = recorded[0]
    recording = small_recording(tmp_path / "bad.csv", edit, header or "t,p1,p2,p3,y1,y2,y3,s")
    args = [recording, *(["--demo", demo] if "--demo" not in extra else []), *extra, "--out", tmp_path / "out"]
    result = cli(*args, cwd=tmp_path)
    assert result.returncode == 2, result.stderr
    message = result.stderr.strip().splitlines()[-1]
    assert message.startswith("dmp-cosim: error:")
    for word in words:
        assert word in message, message
    if case not in ("unknown --set name", "--set of a wrong type", "--set refused by the FMU", "missing demo file"):
        assert str(recording) in message
    assert not (tmp_path / "out").exists()
    assert result.stdout == ""


def test_a_recording_of_the_papers_controller_replays_with_lwr_and_euler(tmp_path):
    """A controller that learns by LWR and steps the DMP by explicit Euler (the paper's, Sec. II-A, V)
    replays to 1e-9 once the FMU is set up the same way; with the defaults (least squares, RK4) it
    would not: the difference is what the options are for."""
    demo = write_demo(tmp_path / "demo.csv")
    options = {"regression": "lwr", "integrator": "euler"}
    paper = library_dmp(demo, **options)
    run = dmp.rollout(paper, DURATION, STEP, robot=PushedLag())
    recording = tmp_path / "recording.csv"
    data = np.column_stack([run.t, run.p, run.y, run.phase])
    np.savetxt(recording, data, delimiter=",", header="t,p1,p2,p3,y1,y2,y3,s", comments="", fmt="%.17g")
    same = replay(recording, demo, {**OVERRIDES, **options}, out_dir=tmp_path / "same", fmu_dir=FMU_DIR, progress=False)
    assert same["comparison"]["y_max_m"] < TOL and same["comparison"]["s_max"] < TOL
    default = replay(recording, demo, OVERRIDES, out_dir=tmp_path / "default", fmu_dir=FMU_DIR, progress=False)
    print(f"paper's controller replayed with the defaults: {json.dumps(default['comparison'])}")
    assert default["comparison"]["y_max_m"] > 10e-3  # the issue saw more than 10 mm
