"""200 runs of the built FMUs in plain fmpy: fresh processes outside the checkout that never import the project.

Each run is one process doing what a user's script does with fmpy's FMU2Slave: a run, fmi2Reset and
the same run again (bit-identical), an FMU state taken and restored, a state serialized and
deserialized into a second instance, and an exit with and without fmi2FreeInstance. Every run must
exit 0 with its report: no crash, no abort at exit, no NaN among the outputs.
"""

from __future__ import annotations

import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import pytest

from tests.fmu_fixtures import build_all

RUNS = 200
PATTERNS = ("reset", "state", "serialize", "exit_without_free")

_RUN = r"""
import json, math, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

path, pattern = sys.argv[1], sys.argv[2]
md = read_model_description(path)
unzipped = extract(path)
inputs = [v for v in md.modelVariables if v.causality == "input"]
outputs = [v.valueReference for v in md.modelVariables if v.causality == "output"]

def instance(name):
    f = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=name)
    f.instantiate()
    return f

def initialize(f):
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.exitInitializationMode()

def run(f, start, steps):
    rows = []
    for k in range(steps):
        t = (start + k) * 1e-3
        f.setReal([v.valueReference for v in inputs], [0.01 * math.sin(10 * t + i) for i, v in enumerate(inputs)])
        rows.append(f.getReal(outputs))
        f.doStep(t, 1e-3)
    return rows

f = instance("first")
initialize(f)
first = run(f, 0, 30)
report = {"finite": all(math.isfinite(x) for row in first for x in row)}
if pattern == "reset":
    f.reset()
    initialize(f)
    report["same"] = run(f, 0, 30) == first
elif pattern == "state":
    state = f.getFMUstate()
    later = run(f, 30, 20)
    f.setFMUstate(state)
    report["same"] = run(f, 30, 20) == later
    f.freeFMUstate(state)
elif pattern == "serialize":
    blob = f.serializeFMUstate(f.getFMUstate())
    later = run(f, 30, 20)
    g = instance("second")
    initialize(g)
    g.setFMUstate(g.deSerializeFMUstate(blob))
    report["same"] = run(g, 30, 20) == later
    g.terminate()
    g.freeInstance()
if pattern != "exit_without_free":
    f.terminate()
    f.freeInstance()
print(json.dumps(report), flush=True)
"""


def _one(fmu: str, pattern: str, cwd: str) -> tuple[int, str, str]:
    done = subprocess.run([sys.executable, "-c", _RUN, fmu, pattern], cwd=cwd, capture_output=True, text=True,
                          timeout=300)  # fmt: skip
    return done.returncode, done.stdout, done.stderr


def test_two_hundred_plain_fmpy_runs_exit_cleanly_and_reproduce(tmp_path):
    fmus = sorted(build_all().items())
    cases = [(str(fmus[i % len(fmus)][1]), PATTERNS[(i // len(fmus)) % len(PATTERNS)]) for i in range(RUNS)]
    with ThreadPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(lambda case: _one(*case, str(tmp_path)), cases))
    failures = []
    for (fmu, pattern), (code, out, err) in zip(cases, results):
        report = json.loads(out.strip().splitlines()[-1]) if code == 0 and out.strip() else {}
        if code != 0 or not report.get("finite") or report.get("same") is False:
            failures.append(f"{fmu} {pattern}: exit {code}, report {report}, stderr {err[-500:]}")
    assert not failures, f"{len(failures)} of {RUNS} runs failed:\n" + "\n".join(failures[:10])
    assert len(cases) == RUNS and {p for _, p in cases} == set(PATTERNS)


@pytest.mark.parametrize("pattern", PATTERNS)
def test_each_pattern_reports_what_it_checks(tmp_path, pattern):
    """The run script itself: a report per pattern, with the comparison where there is one."""
    code, out, err = _one(str(build_all()["Disturbance"]), pattern, str(tmp_path))
    assert code == 0, err
    report = json.loads(out.strip().splitlines()[-1])
    assert report["finite"] is True
    assert ("same" in report) == (pattern in ("reset", "state", "serialize"))
    if "same" in report:
        assert report["same"] is True


_SEQUENCE = r"""
import sys, fmpy
for path in sys.argv[1:]:  # each one simulated, freed and its extraction folder deleted by fmpy
    fmpy.simulate_fmu(path, stop_time=0.02, output_interval=0.001)
    print("ok", path)
"""


def test_different_fmus_simulated_one_after_the_other_in_one_plain_process(tmp_path):
    """A notebook's use: fmpy.simulate_fmu of a controller, then of an arm and a disturbance, in one
    process. The later FMUs import submodules the first did not (fmu_sources.skins.arm), from their own
    folder: the first FMU's folder, where its packages were found, is gone."""
    fmus = build_all()
    names = ["CoupledDmpController_panda", "Arm_panda", "Disturbance", "GoalStep", "CoupledDmp"]
    paths = [str(fmus[name]) for name in names]
    done = subprocess.run([sys.executable, "-c", _SEQUENCE, *paths], cwd=tmp_path, capture_output=True, text=True,
                          timeout=600)  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.split() == [word for path in paths for word in ("ok", path)]
