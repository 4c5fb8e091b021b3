"""Shared fixtures (the paper's Sec. IV demonstration and learned DMPs; a venv of another Python) and
the test folders' markers.

The tests are in one folder per layer, each marked by its folder (``pytest -m <marker>``):

* ``tests/unit``: the equations, the cores and their compiled twins (numba, the C kernels and the
  generated dynamics, called directly), the CLI's quick commands: no FMU is built;
* ``tests/fmus`` (``fmu``): the built FMUs of both flavours, in fmpy and the project's master;
* ``tests/hosts`` (``host``): other processes and hosts: a plain fmpy, Ecos, libcosim, another
  Python, the conformance fuzzer (``check-fmu``), memory and isolation;
* ``tests/paper`` (``paper``): the paper's reproduction, its figures and sweeps, and the docs.

Every test outside ``tests/unit`` is also marked ``slow``, so ``pytest -m "not slow"`` is the unit
tests alone. The time each folder took is printed at the end of a run.
"""

import collections
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from fmu_sources import dmp

P0 = np.array([0.0, -0.2, -0.2])
GOAL = np.array([0.4, 0.2, 0.2])
TAU = 4.0


@pytest.fixture(scope="session")
def demo() -> dmp.Demonstration:
    return dmp.minimum_jerk(P0, GOAL, duration=TAU, samples=4001)


@pytest.fixture(scope="session")
def bio_model(demo) -> dmp.DmpModel:
    return dmp.learn(demo, n_kernels=30, formulation="bio", canonical_clock="exponential")


@pytest.fixture(scope="session")
def other_python(tmp_path_factory) -> Path:
    """A venv of Python 3.12 (not the builder's 3.11) with fmpy and libcosimpy and nothing of the project."""
    candidates = [Path("/usr/bin/python3.12"), *sorted(Path.home().glob(".pyenv/versions/3.12*/bin/python3.12"))]
    found = [str(p) for p in candidates if p.is_file()]
    if not found:
        pytest.skip("needs a Python 3.12 on the machine (/usr/bin or pyenv)")
    venv = tmp_path_factory.mktemp("py312") / "venv"
    subprocess.run([found[0], "-m", "venv", str(venv)], check=True, timeout=300)
    packages = ["fmpy>=0.3.32,<0.4", "libcosimpy>=0.0.6"]
    pip = subprocess.run([str(venv / "bin" / "python"), "-m", "pip", "install", "-q", *packages],
                         capture_output=True, text=True, timeout=900)  # fmt: skip
    assert pip.returncode == 0, pip.stderr[-2000:]
    return venv / "bin" / "python"


FOLDER_MARKERS = {"unit": (), "fmus": ("fmu", "slow"), "hosts": ("host", "slow"), "paper": ("paper", "slow")}
_seconds_per_folder: collections.Counter = collections.Counter()


def _folder(path: Path) -> str:
    return path.relative_to(Path(__file__).parent).parts[0]


def pytest_collection_modifyitems(items) -> None:
    for item in items:
        for marker in FOLDER_MARKERS.get(_folder(Path(item.fspath)), ()):
            item.add_marker(marker)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    start = time.perf_counter()
    yield
    _seconds_per_folder[_folder(Path(item.fspath))] += time.perf_counter() - start


def pytest_terminal_summary(terminalreporter) -> None:
    if _seconds_per_folder:
        times = sorted(_seconds_per_folder.items())
        parts = ", ".join(f"tests/{name} {seconds / 60:.1f} min" for name, seconds in times)
        terminalreporter.write_line(f"time per test folder: {parts}")
