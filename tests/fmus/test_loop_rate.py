"""The Sec. V scenarios at the paper's loop rate (2 ms, 500 Hz) against 1 ms, through the master.

Tolerance: the end-effector paths of the two loop rates agree to within 0.5 mm and 2 % of the
run's peak tracking error at every common instant, and they end at the same point to 0.01 mm:
the loop rate changes the zero-order hold's delay (h / 2), not the behaviour.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from co_sim.simulation.metrics import tracking_error
from co_sim.simulation.scenarios import load_scenario, run_scheme
from tests.fmu_fixtures import FMU_DIR, build_all

SEC_V = ("experiment-payload", "experiment-human-stop", "experiment-contact")


@pytest.fixture(scope="module", autouse=True)
def built():
    return build_all()


def test_sec_v_scenarios_run_at_the_papers_500_hz():
    for name in SEC_V:
        assert load_scenario(name).system.step_size == 2e-3, name


@pytest.mark.parametrize("name", SEC_V)
def test_1ms_and_2ms_loops_agree(name):
    scenario = load_scenario(name)
    at_1ms = dataclasses.replace(scenario, system=dataclasses.replace(scenario.system, step_size=1e-3))
    for scheme in scenario.schemes:
        slow, fast = run_scheme(scenario, scheme, FMU_DIR), run_scheme(at_1ms, scheme, FMU_DIR)
        np.testing.assert_allclose(fast.time[::2], slow.time, atol=1e-12)
        gap = np.linalg.norm(fast["Arm.p"][::2] - slow["Arm.p"], axis=1)
        peak = tracking_error(slow).max()
        assert gap.max() < min(0.5e-3, 0.02 * peak), (scheme, gap.max(), peak)
        assert gap[-1] < 1e-5, scheme
