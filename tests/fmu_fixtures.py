"""Helpers for the tests on the built FMUs: build once per session, drive them through fmpy."""

from __future__ import annotations

import ctypes
import os
import subprocess
from pathlib import Path

import numpy as np

from co_sim.fmu_build import build_fmus
from co_sim.fmu_instance import ExtractedFmu, FmuInstance

ROOT = Path(__file__).resolve().parent.parent
FMU_DIR = ROOT / "build" / "fmus"
H = 1e-3


def build_all() -> dict[str, Path]:
    return build_fmus(FMU_DIR, progress=lambda message: None)


def run_fmu(
    fmu: ExtractedFmu,
    parameters: dict,
    inputs: tuple[str, ...],
    outputs: tuple[str, ...],
    signal,
    steps: int,
    name: str = "run",
) -> np.ndarray:
    """Drive one FMU alone: at step i set inputs = signal(t_i), read the outputs, doStep.

    Returns the outputs read at t_0 ... t_{steps-1}, one row per step.
    """
    inst = FmuInstance(fmu, name, logging=True)
    try:
        inst.initialize(parameters)
        u = inst.port(*inputs)
        y = inst.port(*outputs)
        out = np.zeros((steps, y.size))
        for i in range(steps):
            u.set(signal(i * H))
            out[i] = y.get()
            inst.step(H)
        return out
    finally:
        inst.free()


def pythonfmu_state(binary: Path, library: ctypes.CDLL | None = None) -> tuple[int | None, int | None]:
    """The two pointers of a loaded pythonfmu binary's static ``std::shared_ptr<PyState>``.

    The offsets come from ``nm`` on ``binary`` (a copy of the loaded file does too), the base address
    from the loaded library's exported finalizePythonInterpreter.
    """
    listing = subprocess.run(["nm", "-C", str(binary)], capture_output=True, text=True, check=True).stdout
    offsets = {}
    for line in listing.splitlines():
        fields = line.split(" ", 2)
        if len(fields) == 3 and fields[0]:
            offsets[fields[2]] = int(fields[0], 16)
    library = library or ctypes.CDLL(str(binary), mode=os.RTLD_NOLOAD | os.RTLD_LAZY)
    base = ctypes.cast(library.finalizePythonInterpreter, ctypes.c_void_p).value - offsets["finalizePythonInterpreter"]
    pointers = (ctypes.c_void_p * 2).from_address(base + offsets["(anonymous namespace)::pyState"])
    return pointers[0], pointers[1]
