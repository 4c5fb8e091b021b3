"""The two flavours of every FMU, built by one call: the Python flavour (pythonfmu over the numpy cores,
``co_sim.export.fmu_build``, into ``build/fmus``) and the standalone flavour (plain C, no Python at run time,
``co_sim.export.standalone``, into ``build/standalone``), each in FMI 2.0 or FMI 3.0 (``build/fmi3/fmus``,
``build/fmi3/standalone``). They have the same interface and file names, so a run, an SSP package or a
system FMU takes any of them by its folder."""

from __future__ import annotations

from pathlib import Path

from co_sim.export.fmu_build import DEFAULT_OUT as PYTHON_DIR
from co_sim.export.fmu_build import DEFAULT_OUTS as PYTHON_DIRS
from co_sim.export.fmu_build import build_fmus
from co_sim.export.standalone import DEFAULT_OUT as STANDALONE_DIR
from co_sim.export.standalone import DEFAULT_OUTS as STANDALONE_DIRS
from co_sim.export.standalone import KIND_SOURCES, build_standalone, kind_of
from co_sim.export.targets import targets

__all__ = ["PYTHON_DIR", "STANDALONE_DIR", "build", "default_dir"]


def default_dir(standalone: bool, fmi_version: int = 2) -> Path:
    """Where a flavour's FMUs are built by default: build/standalone or build/fmus (FMI 2.0),
    build/fmi3/standalone or build/fmi3/fmus (FMI 3.0)."""
    if fmi_version not in PYTHON_DIRS:
        raise ValueError(f"FMI version {fmi_version!r}: the FMUs are built for FMI 2 or 3")
    return Path((STANDALONE_DIRS if standalone else PYTHON_DIRS)[fmi_version])


def build(
    fmu_dir: str | Path, robots=None, standalone: bool = False, progress=print, fmi_version: int = 2
) -> dict[str, Path]:
    """Build the FMUs for ``robots`` of one flavour and standard (``fmi_version`` 2 or 3) into ``fmu_dir``
    (what is missing or out of date).

    The standalone flavour needs a C model of every kind: ValueError naming those that have none yet.
    """
    if not standalone:
        return build_fmus(fmu_dir, robots=robots, progress=progress, fmi_version=fmi_version)
    missing = sorted({t.model_name for t in targets(robots) if kind_of(t) not in KIND_SOURCES})
    if missing:
        raise ValueError(f"no standalone (C) model yet of {', '.join(missing)}: run these with the Python flavour")
    return build_standalone(fmu_dir, robots=robots, progress=progress, fmi_version=fmi_version)
