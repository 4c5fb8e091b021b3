"""Shared fixtures: the paper's Sec. IV demonstration and learned DMPs; a venv of another Python."""

import subprocess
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
