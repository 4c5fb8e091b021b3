"""Compile the FMUs' hot cores once, at build time, into the machine's compiled-core cache.

The cores' numba kernels (``fmu_sources.compiled``) compile at their first call and are cached by
content (``fmu_sources.compiled.jit``), so the cache written here from the project's own sources is
the one every unpacked copy of the FMUs loads later, in any host. Warming up = building each FMU's
core in process with its default parameters and stepping it a few times at its declared start
inputs: the paths a default FMU takes. Other paths (a non-default option) compile at their first use.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from fmu_sources.interface import catalogue
from plant.robots import load_robot

#: steps of the warm-up per core: the first outputs and step, and the steps after (which may take other branches)
WARM_UP_STEPS = 3


def default_core(entry: catalogue.Fmu, robot: catalogue.Robot | None = None):
    """(core, u, y): the core of FMU ``entry`` with default parameters (for ``robot``, default its
    catalogue robot), its inputs at their declared starts (one flat array) and an output array."""
    core_class = entry.core_class()
    if entry.robot:
        model = load_robot(robot or entry.robot)
        declarations, core = core_class.declarations(model), core_class(model, {})
    else:
        declarations, core = core_class.declarations(), core_class({})
    inputs = [np.asarray(v.element_starts(), dtype=float) for v in declarations if v.causality == "input"]
    u = np.concatenate(inputs) if inputs else np.zeros(0)
    n_out = sum(len(v.element_names()) for v in declarations if v.causality == "output")
    return core, u, np.zeros(n_out)


def warm_up(fmus: list[tuple[catalogue.Fmu, catalogue.Robot | None]], progress: Callable[[str], None] = print) -> float:
    """Build and step the core of each (FMU, robot entry) WARM_UP_STEPS times at 1 ms: compiles (or loads)
    their kernels. Returns the seconds it took; says so through ``progress``."""
    t0 = time.perf_counter()
    for entry, robot in fmus:
        core, u, y = default_core(entry, robot)
        for i in range(WARM_UP_STEPS):
            core.outputs(i * 1e-3, u, y)
            core.step(i * 1e-3, 1e-3, u)
    seconds = time.perf_counter() - t0
    progress(f"compiled    the hot cores of {len(fmus)} FMUs ({seconds:.1f} s; cached for every later process)")
    return seconds
