"""What ``check-fmu`` reads from an FMU: its model description facts (FMI 2.0 or 3.0), and where it was
unpacked."""

from __future__ import annotations

import math
import shutil
from dataclasses import dataclass
from pathlib import Path


# -- what the model description says ------------------------------------------------------------------------
@dataclass(frozen=True)
class DescribedVariable:
    """A variable. FMI 2.0: ``type`` is Real, Integer (also for Enumeration), Boolean or String, ``size`` 1.
    FMI 3.0: ``type`` is FMI 3.0's (Float64, Int32, ..., Boolean, String, Binary, Clock; Int64 for an
    Enumeration), ``size`` the number of elements of an array (``starts`` their start values)."""

    name: str
    vr: int
    type: str
    causality: str
    variability: str
    initial: str | None
    start: object
    min: float | None = None
    max: float | None = None
    size: int = 1
    starts: tuple = ()

    @property
    def start_values(self) -> list:
        """The start value of each element."""
        return list(self.starts) if len(self.starts) == self.size else [self.start] * self.size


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
    standard: int = 2  # FMI 2.0 or 3.0
    has_event_mode: bool = False  # FMI 3.0
    structural: tuple[str, ...] = ()  # FMI 3.0: the variabilities of its structural parameters

    @property
    def binary(self) -> Path:
        platform = "linux64" if self.standard == 2 else "x86_64-linux"
        return self.unpacked / "binaries" / platform / f"{self.model_identifier}.so"

    @property
    def resource_uri(self) -> str:
        """FMI 2.0's fmuResourceLocation (a URI); FMI 3.0's resourcePath (a path ending in a separator)."""
        resources = self.unpacked / "resources"
        return resources.as_uri() if self.standard == 2 else str(resources) + "/"

    @property
    def prefix(self) -> str:
        """The functions' prefix: fmi2 or fmi3."""
        return f"fmi{self.standard}"

    @property
    def real(self) -> str:
        """The type of the Real variables: Real (FMI 2.0) or Float64 (FMI 3.0)."""
        return "Real" if self.standard == 2 else "Float64"

    @property
    def kinds(self) -> tuple[str, ...]:
        """The variable types the checks get and set: FMI 2.0's four; FMI 3.0's Float64 and every other
        type the FMU has (no Clock: clocks are active only in Event Mode)."""
        if self.standard == 2:
            return ("Real", "Integer", "Boolean", "String")
        present = {v.type for v in self.variables}
        return tuple(t for t in FMI3_TYPES if t == "Float64" or t in present)

    def elements(self, kind: str, vrs: list[int]) -> list[DescribedVariable | None]:
        """The variable of every value of a get or set of ``vrs`` (an array's once per element; None for an
        unknown value reference, counted as one value)."""
        known = self.of_type(kind)
        return [var for vr in vrs for var in ([known[vr]] * known[vr].size if vr in known else [None])]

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
        return self.where(self.real, "input")

    @property
    def outputs(self) -> list[DescribedVariable]:
        return self.where(self.real, "output")

    @property
    def past_last_vr(self) -> int:
        return max((v.vr for v in self.variables), default=-1) + 1


#: FMI 3.0's variable types that fmi3Get/Set{VariableType} take (Clock apart)
FMI3_TYPES = (
    "Float64",
    "Float32",
    "Int8",
    "UInt8",
    "Int16",
    "UInt16",
    "Int32",
    "UInt32",
    "Int64",
    "UInt64",
    "Boolean",
    "String",
    "Binary",
)
FLOAT_TYPES = frozenset({"Real", "Float64", "Float32"})


def _number(text) -> float | None:
    try:
        return None if text is None else float(text)
    except ValueError:
        return None


def _start(kind: str, text):
    """The start value as a Python value of the FMI type (a neutral one when there is none); Binary as
    hex text."""
    if kind in FLOAT_TYPES:
        value = _number(text)
        return 0.0 if value is None or not math.isfinite(value) else value
    if kind == "Boolean":
        return 1 if str(text).lower() in ("true", "1") else 0
    if kind in ("String", "Binary"):
        return "" if text is None else str(text)
    value = _number(text)  # the integer types
    return 0 if value is None else int(value)


def _starts(kind: str, text, size: int) -> tuple:
    """FMI 3.0: the start values of an array's elements (space-separated; Strings are not split)."""
    if size == 1 or text is None or kind == "String":
        return ()
    parts = str(text).split()
    return tuple(_start(kind, part) for part in parts) if len(parts) == size else ()


def _size(variable, by_vr: dict) -> int:
    """FMI 3.0: the number of elements of ``variable`` (1 for a scalar); a dimension given by a structural
    parameter takes that parameter's start."""
    size = 1
    for dimension in getattr(variable, "dimensions", None) or []:
        if dimension.start is not None:
            size *= int(dimension.start)
        else:
            size *= int(_number(by_vr[int(dimension.valueReference)].start) or 0)
    return size


def read_facts(fmu: str | Path, unpacked: str | Path) -> Facts:
    """Read the model description of ``fmu`` (unpacked in ``unpacked``) with fmpy."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu))
    cs = md.coSimulation
    if cs is None:
        raise ValueError(f"{fmu} is not a Co-Simulation FMU")
    standard = 3 if str(md.fmiVersion).startswith("3") else 2
    types = {t.name: t for t in md.typeDefinitions}
    by_vr = {int(v.valueReference): v for v in md.modelVariables}
    variables = []
    for v in md.modelVariables:
        kind = ("Integer" if standard == 2 else "Int64") if v.type == "Enumeration" else v.type
        size = _size(v, by_vr) if standard == 3 else 1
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
                _start(kind, str(v.start).split()[0] if size > 1 and v.start and kind != "String" else v.start),
                _number(low) if kind in FLOAT_TYPES else None,
                _number(high) if kind in FLOAT_TYPES else None,
                size,
                _starts(kind, v.start, size),
            )
        )
    resources = Path(unpacked) / "resources"
    experiment = md.defaultExperiment
    step = _number(experiment.stepSize) if experiment is not None else None
    return Facts(
        path=Path(fmu),
        unpacked=Path(unpacked),
        model_identifier=cs.modelIdentifier,
        guid=md.guid if standard == 2 else md.instantiationToken,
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
        standard=standard,
        has_event_mode=bool(getattr(cs, "hasEventMode", False)),
        structural=tuple(v.variability or "fixed" for v in md.modelVariables if v.causality == "structuralParameter"),
    )


def unpack(fmu: str | Path, folder: Path) -> Facts:
    """Copy ``fmu`` into ``folder``, unpack it there (a rebuild of the original cannot disturb a run).
    ValueError for an FMU of another standard than FMI 2.0 or 3.0, or without a Linux binary."""
    from fmpy import extract, read_model_description

    fmu = Path(fmu)
    if not fmu.is_file():
        raise ValueError(f"FMU not found: {fmu}")
    md = read_model_description(str(fmu), validate=False)
    version = str(md.fmiVersion)
    if not version.startswith(("2", "3")):
        raise ValueError(f"{fmu} is an FMI {version} FMU: check-fmu checks FMI 2.0 and 3.0 Co-Simulation FMUs")
    if md.coSimulation is None:
        offered = [name for name in ("modelExchange", "scheduledExecution") if getattr(md, name, None) is not None]
        raise ValueError(
            f"{fmu} is not a Co-Simulation FMU (it offers {', '.join(offered) or 'no interface'}): "
            "check-fmu checks Co-Simulation FMUs"
        )
    folder.mkdir(parents=True, exist_ok=True)
    copy = folder / fmu.name
    shutil.copyfile(fmu, copy)
    unpacked = folder / "unpacked"
    extract(str(copy), str(unpacked))
    facts = read_facts(copy, unpacked)
    if not facts.binary.is_file():
        where = facts.binary.relative_to(unpacked)
        raise ValueError(f"{fmu} has no Linux binary {where}")
    return facts
