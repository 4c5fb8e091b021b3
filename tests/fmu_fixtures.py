"""Helpers for the tests on the built FMUs: build once per session, drive them through fmpy."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from co_sim.export.fmu_build import build_fmus
from co_sim.simulation.fmu_instance import ExtractedFmu, FmuInstance

ROOT = Path(__file__).resolve().parent.parent
FMU_DIR = ROOT / "build" / "fmus"
H = 1e-3


def crosscheck_folder(fmu: Path, folder: Path) -> Path:
    """The FMU's cross-check files (``documentation/crosscheck/``) unpacked into ``folder``."""
    with zipfile.ZipFile(fmu) as z:
        for name in z.namelist():
            if name.startswith("documentation/crosscheck/"):
                (folder / Path(name).name).write_bytes(z.read(name))
    return folder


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
