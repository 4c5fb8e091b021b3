"""``dmp-cosim export-fmu``: one scheme of a scenario as one system FMU (fmpy's container FMU).

The system FMU is fmpy 0.3.32's native container (a Rust FMI 2.0 Co-Simulation binary) with the
three component FMUs unpacked under ``resources/``. It exposes

* every output of every component, named ``Component.variable`` (``Arm.p[1]``, ``Controller.e[3]``,
  ``Controller.s``, ``Disturbance.F[1]``, ...): the columns of the fmpy master's results;
* every parameter of every component, named the same way, with the scenario's value (scheme
  overrides applied) as start value: ``fmpy simulate --start-values Controller.K_d[1] 300`` works;
* every input of a component that no connection feeds (the Controller's goal ``g``), as an input
  of the system FMU, its start the scenario's value: a host can drive it.

So ``fmpy simulate build/system/<scenario>.fmu --output-interval 0.001`` reproduces the scenario.

Ordering. After each doStep the container copies the connections one after the other (get the
source, set the target). The export lists the connections from the components without direct
feedthrough (the arm) first, then those of the feedthrough components in topological order, so a
feedthrough output is read after its inputs were set: the same Gauss-Seidel sampling as
``co_sim.simulation.master`` (the container's result equals the master's bit for bit). Before the first step
the container propagates the connections in Initialization Mode, where the FMUs compute their
outputs from the parameters (``fmu_sources.skins.skin``).

fmpy 0.3.32's bug, fixed where it is made. ``fmpy.container_fmu.write_configuration`` copies the
FMI 2 type name of a connection's variables ("Real", "Integer") into ``resources/container.json``,
whose loader knows only the FMI 3 names ("Float64", "Int32"), so instantiation fails ("unknown
variant Real"). The same function already maps the names of the container's own variables; the
export applies that mapping to the connections of the written ``container.json``
(:func:`fix_connection_types`) and nothing else: fmpy itself is left untouched.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import uuid
import zipfile
from pathlib import Path

from fmpy import read_model_description
from fmpy.container_fmu.cli import create_container_fmu
from fmpy.container_fmu.config import Component, Configuration, Connection
from fmpy.model_description import CoSimulation, DefaultExperiment, ModelDescription, ModelVariable, Unknown

from co_sim.simulation.system import System
from co_sim.system_export.ssp import FmuInterface, _literal, prepare_export

DEFAULT_OUT = Path("build") / "system"  # beside build/fmus, not in it: those are the component FMUs
CONTAINER_CONFIG = "resources/container.json"
#: FMI 2 type names -> the container's (FMI 3) names; the mapping fmpy applies to its own variables
FMI3_TYPE = {"Real": "Float64", "Integer": "Int32"}


def fix_connection_types(fmu: str | Path) -> int:
    """Rewrite the FMI 2 type names of the connections in ``resources/container.json`` of a container
    FMU (in place); returns how many were fixed."""
    fmu = Path(fmu)
    with zipfile.ZipFile(fmu) as z:
        entries = [(info, z.read(info.filename)) for info in z.infolist()]
    fixed = 0
    out = []
    for info, data in entries:
        if info.filename == CONTAINER_CONFIG:
            config = json.loads(data)
            for connection in config["connections"]:
                if connection["variableType"] in FMI3_TYPE:
                    connection["variableType"] = FMI3_TYPE[connection["variableType"]]
                    fixed += 1
            data = json.dumps(config, indent=4).encode()
        out.append((info, data))
    if not any(info.filename == CONTAINER_CONFIG for info, _ in entries):
        raise ValueError(f"{fmu} is not a container FMU (no {CONTAINER_CONFIG})")
    partial = fmu.with_name(fmu.name + ".partial")
    with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as z:
        for info, data in out:
            z.writestr(info, data)
    os.replace(partial, fmu)
    return fixed


def _feedthrough(md) -> bool:
    return any(u.dependencies for u in md.outputs)


def gauss_seidel_order(system: System, mds: dict) -> list:
    """The system's connections, sources without feedthrough first, then feedthrough sources in
    topological order (ValueError on an algebraic loop)."""
    names = [c.name for c in system.components]
    sources_of = {n: set() for n in names}
    for c in system.connections:
        (src, _), (dst, _) = c.endpoints()
        sources_of[dst].add(src)
    free = [n for n in names if not _feedthrough(mds[n])]
    pending = [n for n in names if n not in free]
    ordered = list(free)
    while pending:
        ready = [n for n in pending if not (sources_of[n] & set(pending) - {n})]
        if not ready:
            raise ValueError(f"algebraic loop between {', '.join(pending)}")
        ordered += ready
        pending = [n for n in pending if n not in ready]
    rank = {n: i for i, n in enumerate(ordered)}
    return sorted(system.connections, key=lambda c: rank[c.endpoints()[0][0]])


def _copy(var: ModelVariable, name: str, **changes) -> ModelVariable:
    return ModelVariable(
        name=name,
        type=var.type,
        causality=changes.get("causality", var.causality),
        variability=var.variability,
        initial=changes.get("initial", var.initial),
        description=var.description,
        unit=var.unit,
        start=changes.get("start"),
    )


def container_configuration(system: System, fmus: dict[str, Path], model_name: str) -> Configuration:
    """fmpy's container Configuration for ``system``: components, ordered connections, exposed variables."""
    mds = {name: read_model_description(str(path)) for name, path in fmus.items()}
    interfaces = {name: FmuInterface.read(path) for name, path in fmus.items()}
    components = {
        name: Component(name=name, filename=Path(path), modelDescription=mds[name]) for name, path in fmus.items()
    }
    connections = []
    connected: dict[str, set[str]] = {name: set() for name in fmus}
    for c in gauss_seidel_order(system, mds):
        (src, sv), (dst, dv) = c.endpoints()
        src_names, dst_names = interfaces[src].names(sv), interfaces[dst].names(dv)
        connected[dst].update(dst_names)
        if len(src_names) != len(dst_names):
            raise ValueError(f"connection {c.source} -> {c.target}: sizes differ")
        connections.append(
            Connection(
                components[src],
                [interfaces[src].variables[n] for n in src_names],
                components[dst],
                [interfaces[dst].variables[n] for n in dst_names],
            )
        )
    time = ModelVariable(name="time", type="Real", causality="independent", variability="continuous")
    variables = [time]
    mappings: dict = {}
    outputs = []
    for component in system.components:
        for var in mds[component.name].modelVariables:
            if var.causality == "output":
                exposed = _copy(var, f"{component.name}.{var.name}", initial="calculated")
                variables.append(exposed)
                mappings[exposed] = [(components[component.name], var)]
                outputs.append(exposed)
    for component in system.components:
        values = {}
        interface = interfaces[component.name]
        for key, value in component.parameters.items():
            names = interface.names(key)
            items = list(value) if isinstance(value, (list, tuple)) else [value]
            if len(items) != len(names):
                raise ValueError(f"{component.name}.{key}: {len(items)} values for {len(names)} variables")
            values.update(zip(names, items))
        for var in mds[component.name].modelVariables:
            if var.causality == "input" and var.name not in connected[component.name]:
                # an unconnected input (the Controller's goal g): an input of the system, its start the scenario's
                where = f"{component.name}.{var.name}"
                start = _literal(values[var.name], var.type, where) if var.name in values else var.start
                exposed = _copy(var, where, initial=None, start=start)
                variables.append(exposed)
                mappings[exposed] = [(components[component.name], var)]
                continue
            if var.causality != "parameter":
                continue
            where = f"{component.name}.{var.name}"
            start = _literal(values[var.name], var.type, where) if var.name in values else var.start
            exposed = _copy(var, where, initial="exact", start=start)
            variables.append(exposed)
            mappings[exposed] = [(components[component.name], var)]
    units = {}
    for md in mds.values():
        for unit in md.unitDefinitions:
            units.setdefault(unit.name, unit)
    token = str(uuid.uuid5(uuid.NAMESPACE_URL, "dmp-cosim:" + model_name + "".join(md.guid for md in mds.values())))
    md = ModelDescription(
        fmiVersion="2.0",
        modelName=model_name,
        instantiationToken="{" + token + "}",
        description=f"dmp-cosim system FMU {model_name}: {', '.join(fmus)} in fmpy's container",
        generationTool="dmp-cosim (fmpy container_fmu)",
        coSimulation=CoSimulation(modelIdentifier="container_fmu", fixedInternalStepSize=system.step_size),
        defaultExperiment=DefaultExperiment(
            startTime="0.0", stopTime=repr(float(system.stop_time)), stepSize=repr(float(system.step_size))
        ),
        unitDefinitions=list(units.values()),
        modelVariables=variables,
        outputs=[Unknown(variable=v, dependencies=[]) for v in outputs],
        initialUnknowns=[Unknown(variable=v) for v in outputs],
    )
    return Configuration(
        parallelDoStep=False,
        modelDescription=md,
        components=list(components.values()),
        connections=connections,
        variableMappings=mappings,
    )


def platforms_of(fmu: str | Path) -> set[str]:
    """The platform folders of an FMU's ``binaries/`` (``linux64``, ``win64``, ...)."""
    with zipfile.ZipFile(fmu) as z:
        return {name.split("/")[1] for name in z.namelist() if name.startswith("binaries/") and name.count("/") >= 2}


def keep_platforms(fmu: str | Path, platforms: set[str]) -> list[str]:
    """Drop from a container FMU (in place) the binaries of every platform not in ``platforms``: fmpy's
    container ships its binary for win64, linux64 and darwin64, but the system runs only where all of
    its parts do. Returns the platforms dropped."""
    fmu = Path(fmu)
    dropped = sorted(platforms_of(fmu) - platforms)
    if not dropped:
        return []
    with zipfile.ZipFile(fmu) as z:
        entries = [(info, z.read(info.filename)) for info in z.infolist()]
    partial = fmu.with_name(fmu.name + ".partial")
    with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as dst:
        for info, data in entries:
            parts = info.filename.split("/")
            if parts[0] == "binaries" and len(parts) > 2 and parts[1] in dropped:
                continue
            dst.writestr(info, data)
    os.replace(partial, fmu)
    return dropped


def write_system_fmu(system: System, out: str | Path, model_name: str, fmu_dir: str | Path = "build/fmus") -> Path:
    """Write ``system`` as a container FMU at ``out`` (atomically), connection types fixed, with the binaries
    of only the platforms that every component FMU has."""
    from co_sim.simulation.master import resolve_fmu

    out = Path(out)
    fmus = {c.name: resolve_fmu(c.fmu, Path(fmu_dir)) for c in system.components}
    config = container_configuration(system, fmus, model_name)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="dmpcosim_container_") as tmp:
        unzipdir = Path(tmp) / "unzipped"
        unzipdir.mkdir()
        produced = Path(tmp) / "system.fmu"
        create_container_fmu(config, unzipdir, produced)
        fix_connection_types(produced)
        keep_platforms(produced, set.intersection(*(platforms_of(path) for path in fmus.values())))
        partial = out.with_name(out.name + ".partial")
        shutil.copyfile(produced, partial)
        os.replace(partial, out)
    return out


def export_fmu(
    scenario_name: str,
    scheme: str | None = None,
    out: str | Path | None = None,
    fmu_dir: str | Path = "build/fmus",
    overrides: dict[str, object] | None = None,
    standalone: bool = False,
) -> Path:
    """Build what is missing, then write ``build/system/<scenario>.fmu`` (``<scenario>-<scheme>.fmu``
    for a scheme other than the default one); returns its path."""
    _, _, stem, system = prepare_export(scenario_name, scheme, fmu_dir, overrides, standalone)
    out = DEFAULT_OUT / f"{stem}.fmu" if out is None else out
    return write_system_fmu(system, out, stem, fmu_dir)
