"""What ``check-fmu`` reads from an FMU: its model description facts, and where it was unpacked."""

from __future__ import annotations

import math
import shutil
from dataclasses import dataclass
from pathlib import Path


# -- what the model description says ------------------------------------------------------------------------
@dataclass(frozen=True)
class DescribedVariable:
    """A scalar variable: ``type`` is Real, Integer (also for Enumeration), Boolean or String."""

    name: str
    vr: int
    type: str
    causality: str
    variability: str
    initial: str | None
    start: object
    min: float | None = None
    max: float | None = None


@dataclass(frozen=True)
class Facts:
    """The model description facts the checks need, and where the FMU was unpacked."""

    path: Path
    unpacked: Path
    model_identifier: str
    guid: str
    variables: tuple[DescribedVariable, ...]
    can_get_set: bool = False
    can_serialize: bool = False
    provides_directional_derivative: bool = False
    max_output_derivative_order: int = 0
    has_model_exchange: bool = False
    has_resources: bool = False
    only_one_instance: bool = False  # canBeInstantiatedOnlyOncePerProcess
    step: float = 1e-3
    categories: tuple[str, ...] = ()

    @property
    def binary(self) -> Path:
        return self.unpacked / "binaries" / "linux64" / f"{self.model_identifier}.so"

    @property
    def resource_uri(self) -> str:
        return (self.unpacked / "resources").as_uri()

    def of_type(self, kind: str) -> dict[int, DescribedVariable]:
        return {v.vr: v for v in self.variables if v.type == kind}

    def where(self, kind: str = "Real", causality: str | None = None, variability: str | None = None) -> list:
        return [
            v
            for v in self.variables
            if v.type == kind
            and (causality is None or v.causality == causality)
            and (variability is None or v.variability == variability)
        ]

    @property
    def inputs(self) -> list[DescribedVariable]:
        return self.where("Real", "input")

    @property
    def outputs(self) -> list[DescribedVariable]:
        return self.where("Real", "output")

    @property
    def past_last_vr(self) -> int:
        return max((v.vr for v in self.variables), default=-1) + 1


def _number(text) -> float | None:
    try:
        return None if text is None else float(text)
    except ValueError:
        return None


def _start(kind: str, text):
    """The start value as a Python value of the FMI type (a neutral one when there is none)."""
    if kind == "Real":
        value = _number(text)
        return 0.0 if value is None or not math.isfinite(value) else value
    if kind == "Integer":
        value = _number(text)
        return 0 if value is None else int(value)
    if kind == "Boolean":
        return 1 if str(text).lower() in ("true", "1") else 0
    return "" if text is None else str(text)


def read_facts(fmu: str | Path, unpacked: str | Path) -> Facts:
    """Read the model description of ``fmu`` (unpacked in ``unpacked``) with fmpy."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu))
    cs = md.coSimulation
    if cs is None:
        raise ValueError(f"{fmu} is not a Co-Simulation FMU")
    types = {t.name: t for t in md.typeDefinitions}
    variables = []
    for v in md.modelVariables:
        kind = "Integer" if v.type == "Enumeration" else v.type
        declared = types.get(getattr(v.declaredType, "name", None)) if v.declaredType is not None else None
        low = v.min if v.min is not None else getattr(declared, "min", None)
        high = v.max if v.max is not None else getattr(declared, "max", None)
        variables.append(
            DescribedVariable(
                v.name,
                int(v.valueReference),
                kind,
                v.causality or "local",
                v.variability or "continuous",
                v.initial,
                _start(kind, v.start),
                _number(low) if kind == "Real" else None,
                _number(high) if kind == "Real" else None,
            )
        )
    resources = Path(unpacked) / "resources"
    experiment = md.defaultExperiment
    step = _number(experiment.stepSize) if experiment is not None else None
    return Facts(
        path=Path(fmu),
        unpacked=Path(unpacked),
        model_identifier=cs.modelIdentifier,
        guid=md.guid,
        variables=tuple(variables),
        can_get_set=bool(cs.canGetAndSetFMUstate),
        can_serialize=bool(cs.canSerializeFMUstate) and bool(cs.canGetAndSetFMUstate),
        provides_directional_derivative=bool(cs.providesDirectionalDerivative),
        max_output_derivative_order=int(cs.maxOutputDerivativeOrder or 0),
        has_model_exchange=md.modelExchange is not None,
        has_resources=resources.is_dir() and any(resources.iterdir()),
        only_one_instance=bool(cs.canBeInstantiatedOnlyOncePerProcess),
        step=step if step and step > 0 and math.isfinite(step) else 1e-3,
        categories=tuple(c.name for c in md.logCategories),
    )


def unpack(fmu: str | Path, folder: Path) -> Facts:
    """Copy ``fmu`` into ``folder``, unpack it there (a rebuild of the original cannot disturb a run).
    ValueError for an FMU of another standard than FMI 2.0."""
    from fmpy import extract, read_model_description

    fmu = Path(fmu)
    if not fmu.is_file():
        raise ValueError(f"FMU not found: {fmu}")
    version = str(read_model_description(str(fmu), validate=False).fmiVersion)
    if not version.startswith("2"):
        raise ValueError(
            f"{fmu} is an FMI {version} FMU: check-fmu checks FMI 2.0 Co-Simulation FMUs (the FMI 3.0 FMUs of"
            " dmp-cosim are checked by tests/fmus/test_fmi3.py)"
        )
    folder.mkdir(parents=True, exist_ok=True)
    copy = folder / fmu.name
    shutil.copyfile(fmu, copy)
    unpacked = folder / "unpacked"
    extract(str(copy), str(unpacked))
    facts = read_facts(copy, unpacked)
    if not facts.binary.is_file():
        raise ValueError(f"{fmu} has no Linux binary binaries/linux64/{facts.model_identifier}.so")
    return facts
