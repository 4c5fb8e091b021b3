"""Memory over instantiate/free cycles (issue 22): each FMU of the Python flavour, in a plain fmpy
process (one that never imports the project), 300 cycles of fmi2Instantiate, initialization, one
doStep, fmi2Terminate and fmi2FreeInstance on one loaded binary; the resident memory may grow by at
most 100 kB per 100 cycles after the first ten.

Where it went before (3 MB per 100 cycles for a robot's FMU): the slave's pythonfmu variables refer
back to it, and its core keeps bound methods of itself, so each instance, with its robot's Pinocchio
model (C++ memory the garbage collector does not see), lived until a full collection. The export
adapter now breaks those cycles at fmi2FreeInstance (fmu_sources.skins.export_adapter.Adapter.free).

The rest (110-140 kB per 100 cycles for the controllers) was no leak but two caches of CPython that
fill up: the type attribute cache keeps each attribute name it looks up and is keyed on the name
object's address, so the C layer's names made anew per call (PyObject_CallMethod) filled its 4096
entries (now one kept string per name, backend_python.c name_object); and the tuple free lists
(2000 per size) grew by the tuples an instance makes and frees (now fewer: the slave's variable
layout is made once per class, skin.VariableLayout). A full collection, which empties the free
lists, before each reading: no growth after the first hundred cycles.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.fmu_fixtures import build_all

pytestmark = pytest.mark.slow  # 300 cycles per FMU
CYCLES = 300
LIMIT_KB_PER_100 = 100.0

_HOST = r"""
import sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

def rss_kb():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096 / 1024

path, cycles = sys.argv[1], int(sys.argv[2])
md = read_model_description(path)
slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="memory")
for i in range(cycles):
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    slave.doStep(0.0, 1e-3)
    slave.terminate()
    slave.fmi2FreeInstance(slave.component)  # fmpy's freeInstance would also unload the binary
    if i + 1 == 10:
        after_ten = rss_kb()
print((rss_kb() - after_ten) / (cycles - 10) * 100)
"""

KINDS = [
    "CoupledDmp",
    "Disturbance",
    "GoalStep",
    "Arm_cartesian3",
    "Arm_panda",
    "CoupledDmpController_cartesian3",
    "CoupledDmpController_panda",
]


@pytest.mark.parametrize("model", KINDS)
def test_instantiate_free_cycles_do_not_grow_the_memory(model, tmp_path):
    fmu = build_all()[model]
    done = subprocess.run(
        [sys.executable, "-c", _HOST, str(fmu), str(CYCLES)], capture_output=True, text=True, timeout=600, cwd=tmp_path
    )
    assert done.returncode == 0, done.stderr[-2000:]
    growth = float(done.stdout.strip().splitlines()[-1])
    assert growth < LIMIT_KB_PER_100, f"{model}: {growth:.1f} kB per 100 instantiate/free cycles"
