"""Shared fixtures: the paper's Sec. IV demonstration and learned DMPs."""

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
