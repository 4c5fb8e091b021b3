"""Micro-benchmarks that print numbers (never timed tests)."""

from __future__ import annotations

import time

import numpy as np

from fmu_sources import dmp


def _best_of(repeats: int, fn, *args) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(*args)
        best = min(best, time.perf_counter() - t0)
    return best


def bench_dmp(steps: int = 20000, repeats: int = 5) -> dict:
    """Microseconds per online step (evaluate + step) of the coupled 3-D DMP, and ms per learning."""
    demo = dmp.minimum_jerk([0.0, -0.2, -0.2], [0.4, 0.2, 0.2], duration=4.0, samples=1000)
    model = dmp.learn(demo, n_kernels=30)
    ref = dmp.CoupledDmp(model, coupling=True)
    p = np.array([0.01, -0.19, -0.21])

    def online():
        for _ in range(steps):
            ref.evaluate(p)
            ref.step(p, 1e-3)

    def step_only():
        for _ in range(steps):
            ref.step(p, 1e-3)

    learn_s = _best_of(repeats, lambda: [dmp.learn(demo, n_kernels=30) for _ in range(10)]) / 10
    learn_lwr_s = _best_of(repeats, lambda: [dmp.learn(demo, n_kernels=30, regression="lwr") for _ in range(10)]) / 10
    return {
        "online_step_us": _best_of(repeats, online) / steps * 1e6,
        "step_only_us": _best_of(repeats, step_only) / steps * 1e6,
        "learn_1000_samples_ms": learn_s * 1e3,
        "learn_1000_samples_lwr_ms": learn_lwr_s * 1e3,
    }
