"""``dmp-cosim export-ssp``: one scheme of a scenario as an SSP 1.0 package, and its validation.

The package (a zip, ``build/ssp/<scenario>.ssp``) holds ``SystemStructure.ssd`` and the component
FMUs under ``resources/``. The SSD has

* one ``ssd:Component`` per component, with a connector (kind, type, unit) for every input, output
  and parameter of its FMU;
* one ``ssd:Connection`` per scalar connection (``Arm.q[1..3]`` becomes q[1], q[2], q[3]);
* per component one inline parameter binding (``ssd:ParameterValues`` / ``ssv:ParameterSet`` named
  after the scheme) with the scenario's parameter values, scheme overrides applied, units on Reals;
* ``ssd:Units`` (the FMUs' unit definitions) and ``ssd:DefaultExperiment`` (start, stop; the step
  as the Open Simulation Platform's FixedStepAlgorithm annotation, which libcosim reads).

One scheme per package: hosts apply parameter sets differently (libcosim applies a component's
first binding, Ecos only the set named by ``--parameterSet``), so a package with one set means the
same thing everywhere. Elements carry the literal prefixes ``ssd:``, ``ssc:``, ``ssv:`` (Ecos
and libcosim match names, not namespaces). :func:`validate_ssp` checks a package against the SSP
1.0 schemas that fmpy ships and against the FMUs it contains.
"""

from __future__ import annotations

import io
import os
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

from fmpy import read_model_description
from lxml import etree

from co_sim.simulation.fmu_instance import expand_names
from co_sim.simulation.system import System

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
SSD_FILE = "SystemStructure.ssd"
DEFAULT_OUT = Path("build") / "ssp"
_FILE_PARAMETERS = ("demo_file", "table_file")


def _q(tag: str) -> str:
    prefix, name = tag.split(":")
    return f"{{{NS[prefix]}}}{name}"


def schema_dir() -> Path:
    """The SSP 1.0 XML schemas shipped with fmpy."""
    import fmpy

    return Path(fmpy.__file__).parent / "ssp" / "schema"


@dataclass(frozen=True)
class FmuInterface:
    """What the export needs of one FMU: its variables by name and its unit definitions."""

    path: Path
    variables: dict
    units: list

    @classmethod
    def read(cls, path: str | Path) -> FmuInterface:
        md = read_model_description(str(path))
        return cls(Path(path), {v.name: v for v in md.modelVariables}, list(md.unitDefinitions))

    def names(self, pattern: str) -> list[str]:
        """``p[1..3]`` -> p[1], p[2], p[3]; a bare vector name -> all its elements; ValueError if unknown."""
        return expand_names(pattern, self.variables, self.path.name)


def _literal(value, kind: str, where: str) -> str:
    if kind == "Real":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{where}: a Real needs a number, got {value!r}")
        return repr(float(value))
    if kind == "Integer":
        if isinstance(value, bool) or not isinstance(value, (int, float)) or int(value) != value:
            raise ValueError(f"{where}: an Integer needs a whole number, got {value!r}")
        return str(int(value))
    if kind == "Boolean":
        if not isinstance(value, bool):
            raise ValueError(f"{where}: a Boolean needs true or false, got {value!r}")
        return "true" if value else "false"
    return str(value)


def parameter_values(component: str, fmu: FmuInterface, parameters: dict) -> list[tuple[str, str, str, str]]:
    """(variable, type, literal value, unit) of each scalar parameter set by ``parameters``."""
    out = []
    for name, value in parameters.items():
        where = f"{component}.{name}"
        if name in _FILE_PARAMETERS and value not in ("", None):
            raise ValueError(
                f"{where} = {value!r} names a file: an SSP package cannot carry it (export a scenario without it)"
            )
        names = fmu.names(name)
        values = list(value) if isinstance(value, (list, tuple)) else [value]
        if len(values) != len(names):
            raise ValueError(f"{where}: {len(values)} values for {len(names)} variables")
        for n, v in zip(names, values):
            var = fmu.variables[n]
            if var.causality not in ("parameter", "input"):  # an input: its start value
                raise ValueError(f"{component}.{n} is not a parameter (causality {var.causality})")
            out.append((n, var.type, _literal(v, var.type, f"{component}.{n}"), var.unit or ""))
    return out


def _connector(parent, var) -> None:
    kind = var.causality if var.causality in ("input", "output", "parameter") else "parameter"
    connector = etree.SubElement(parent, _q("ssd:Connector"), name=var.name, kind=kind)
    if var.description:
        connector.set("description", var.description)
    attrs = {"unit": var.unit} if var.type == "Real" and var.unit else {}
    etree.SubElement(connector, _q(f"ssc:{var.type}"), attrs)


def system_structure(system: System, fmus: dict[str, FmuInterface], sources: dict[str, str], name: str, scheme: str):
    """The SSD of ``system`` (an lxml element): components from ``fmus``/``sources``, one parameter set."""
    root = etree.Element(
        _q("ssd:SystemStructureDescription"),
        nsmap={k: NS[k] for k in ("ssd", "ssc", "ssv", "osp")},
        name=name,
        version="1.0",
        generationTool="dmp-cosim",
    )
    sys_el = etree.SubElement(root, _q("ssd:System"), name=name, description=f"scheme {scheme}")
    elements = etree.SubElement(sys_el, _q("ssd:Elements"))
    units: dict[str, object] = {}
    for component in system.components:
        fmu = fmus[component.name]
        el = etree.SubElement(elements, _q("ssd:Component"), name=component.name, source=sources[component.name])
        el.set("type", "application/x-fmu-sharedlibrary")
        connectors = etree.SubElement(el, _q("ssd:Connectors"))
        for var in fmu.variables.values():
            if var.causality in ("input", "output", "parameter"):
                _connector(connectors, var)
        for unit in fmu.units:
            units.setdefault(unit.name, unit)
        values = parameter_values(component.name, fmu, component.parameters)
        if values:
            bindings = etree.SubElement(el, _q("ssd:ParameterBindings"))
            binding = etree.SubElement(bindings, _q("ssd:ParameterBinding"))
            holder = etree.SubElement(binding, _q("ssd:ParameterValues"))
            pset = etree.SubElement(holder, _q("ssv:ParameterSet"), version="1.0", name=scheme)
            params = etree.SubElement(pset, _q("ssv:Parameters"))
            for var_name, kind, literal, unit in values:
                p = etree.SubElement(params, _q("ssv:Parameter"), name=var_name)
                attrs = {"value": literal}
                if kind == "Real" and unit:
                    attrs["unit"] = unit
                etree.SubElement(p, _q(f"ssv:{kind}"), attrs)
    connections = etree.SubElement(sys_el, _q("ssd:Connections"))
    for connection in system.connections:
        (src_c, src_v), (dst_c, dst_v) = connection.endpoints()
        src_names = fmus[src_c].names(src_v)
        dst_names = fmus[dst_c].names(dst_v)
        if len(src_names) != len(dst_names):
            raise ValueError(f"connection {connection.source} -> {connection.target}: sizes differ")
        for s, d in zip(src_names, dst_names):
            if fmus[src_c].variables[s].causality != "output":
                raise ValueError(f"connection {connection.source}: {src_c}.{s} is not an output")
            if fmus[dst_c].variables[d].causality != "input":
                raise ValueError(f"connection {connection.target}: {dst_c}.{d} is not an input")
            etree.SubElement(
                connections,
                _q("ssd:Connection"),
                startElement=src_c,
                startConnector=s,
                endElement=dst_c,
                endConnector=d,
            )
    if units:
        units_el = etree.SubElement(root, _q("ssd:Units"))
        for unit in units.values():
            u = etree.SubElement(units_el, _q("ssc:Unit"), name=unit.name)
            base = unit.baseUnit
            attrs = {}
            if base is not None:
                for key in ("kg", "m", "s", "A", "K", "mol", "cd", "rad"):
                    if getattr(base, key, 0):
                        attrs[key] = str(getattr(base, key))
                if getattr(base, "factor", 1.0) != 1.0:
                    attrs["factor"] = repr(float(base.factor))
                if getattr(base, "offset", 0.0) != 0.0:
                    attrs["offset"] = repr(float(base.offset))
            etree.SubElement(u, _q("ssc:BaseUnit"), attrs)
    experiment = etree.SubElement(
        root, _q("ssd:DefaultExperiment"), startTime="0.0", stopTime=repr(float(system.stop_time))
    )
    annotations = etree.SubElement(experiment, _q("ssd:Annotations"))
    annotation = etree.SubElement(annotations, _q("ssc:Annotation"), type="com.opensimulationplatform")
    algorithm = etree.SubElement(annotation, _q("osp:Algorithm"))
    etree.SubElement(algorithm, _q("osp:FixedStepAlgorithm"), baseStepSize=repr(float(system.step_size)))
    return root


def write_ssp(system: System, out: str | Path, name: str, scheme: str, fmu_dir: str | Path = "build/fmus") -> Path:
    """Write ``system`` as an SSP package at ``out`` (atomically); the FMUs come from ``fmu_dir``."""
    from co_sim.simulation.master import resolve_fmu

    out = Path(out)
    fmus: dict[str, FmuInterface] = {}
    sources: dict[str, str] = {}
    files: dict[str, Path] = {}
    for component in system.components:
        path = resolve_fmu(component.fmu, Path(fmu_dir))
        fmus[component.name] = FmuInterface.read(path)
        entry = f"resources/{path.name}"
        if entry in files and files[entry].resolve() != path.resolve():
            raise ValueError(f"two different FMUs are named {path.name}")
        files[entry] = path
        sources[component.name] = entry
    root = system_structure(system, fmus, sources, name, scheme)
    ssd = etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(out.name + ".partial")
    with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr(SSD_FILE, ssd)
        for entry, path in files.items():
            z.write(path, entry)
    os.replace(partial, out)
    return out


def default_scheme(schemes) -> str:
    """``proposed`` when the scenario has it, else its first scheme."""
    return "proposed" if "proposed" in schemes else next(iter(schemes))


def prepare_export(
    scenario_name: str,
    scheme: str | None,
    fmu_dir: str | Path,
    overrides: dict[str, object] | None,
    standalone: bool = False,
) -> tuple[str, str, str, System]:
    """What an export (SSP package, system FMU) starts from: the scenario's system for ``scheme``
    (default: :func:`default_scheme`) with the FMUs it needs built into ``fmu_dir`` (of the standalone
    flavour with ``standalone``).

    Returns (scenario name, scheme, stem, system); the stem names the export: ``<scenario>``, or
    ``<scenario>-<scheme>`` for a scheme other than the default one.
    """
    from co_sim.export import flavour
    from co_sim.simulation.scenario_run import robots_of
    from co_sim.simulation.scenarios import load_scenario

    scenario = load_scenario(scenario_name)
    default = default_scheme(scenario.schemes)
    scheme = scheme or default
    system = scenario.scheme_system(scheme, overrides)
    if system.events:
        raise ValueError(
            f"scenario {scenario.name!r} has [[events]] (inputs set during the run): an SSP package or a "
            "system FMU cannot carry them; run it with `dmp-cosim run`"
        )
    flavour.build(fmu_dir, robots=robots_of(scenario), standalone=standalone, progress=lambda message: None)
    stem = scenario.name if scheme == default else f"{scenario.name}-{scheme}"
    return scenario.name, scheme, stem, system


def export_ssp(
    scenario_name: str,
    scheme: str | None = None,
    out: str | Path | None = None,
    fmu_dir: str | Path = "build/fmus",
    overrides: dict[str, object] | None = None,
    standalone: bool = False,
) -> Path:
    """Build what is missing, then write ``build/ssp/<scenario>.ssp`` (``<scenario>-<scheme>.ssp``
    for a scheme other than the default one) and validate it; returns its path.

    Whether the system also runs under the Jacobi algorithm of Ecos and libcosim is
    :func:`co_sim.conformance.hosts.jacobi_warning` (what ``dmp-cosim export-ssp`` prints)."""
    name, scheme, stem, system = prepare_export(scenario_name, scheme, fmu_dir, overrides, standalone)
    out = DEFAULT_OUT / f"{stem}.ssp" if out is None else out
    path = write_ssp(system, out, name, scheme, fmu_dir)
    problems = validate_ssp(path)
    if problems:
        raise RuntimeError(f"{path} is not valid: " + "; ".join(problems))
    return path


def _schema(name: str) -> etree.XMLSchema:
    return etree.XMLSchema(etree.parse(str(schema_dir() / name)))


def validate_ssp(path: str | Path) -> list[str]:
    """Problems of an SSP package ([] when valid): the SSD against SystemStructureDescription.xsd,
    each inline parameter set against SystemStructureParameterValues.xsd, the literal prefixes,
    and every component, connector and parameter against the FMU it names."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"SSP package not found: {path}")
    problems: list[str] = []
    with zipfile.ZipFile(path) as z:
        names = set(z.namelist())
        if SSD_FILE not in names:
            return [f"no {SSD_FILE} at the root of {path.name}"]
        ssd = etree.parse(io.BytesIO(z.read(SSD_FILE)))
        ssd_schema = _schema("SystemStructureDescription.xsd")
        if not ssd_schema.validate(ssd):
            problems += [f"{SSD_FILE}:{e.line}: {e.message}" for e in ssd_schema.error_log]
        ssv_schema = _schema("SystemStructureParameterValues.xsd")
        for pset in ssd.iter(_q("ssv:ParameterSet")):
            if not ssv_schema.validate(etree.ElementTree(pset)):
                problems += [f"{SSD_FILE}: parameter set: {e.message}" for e in ssv_schema.error_log]
        for el in ssd.iter():
            if isinstance(el.tag, str) and el.prefix not in ("ssd", "ssc", "ssv", "osp"):
                problems.append(f"{SSD_FILE}:{el.sourceline}: element {el.tag} lacks the ssd:/ssc:/ssv: prefix")
        interfaces: dict[str, FmuInterface] = {}
        for comp in ssd.iter(_q("ssd:Component")):
            source = comp.get("source", "")
            if source not in names:
                problems.append(f"component {comp.get('name')}: {source!r} is not in the package")
                continue
            with z.open(source) as f:
                data = f.read()
            with tempfile.TemporaryDirectory(prefix="dmpcosim_ssp_") as tmp:
                fmu_file = Path(tmp) / Path(source).name
                fmu_file.write_bytes(data)
                interfaces[comp.get("name")] = FmuInterface.read(fmu_file)
            fmu = interfaces[comp.get("name")]
            for c in comp.iter(_q("ssd:Connector")):
                var = fmu.variables.get(c.get("name"))
                if var is None or var.causality != c.get("kind"):
                    problems.append(f"component {comp.get('name')}: connector {c.get('name')} not in {source}")
            for p in comp.iter(_q("ssv:Parameter")):
                var = fmu.variables.get(p.get("name"))
                if var is None or var.causality not in ("parameter", "input"):
                    problems.append(f"component {comp.get('name')}: parameter {p.get('name')} not in {source}")
        for c in ssd.iter(_q("ssd:Connection")):
            for end, kind in (("start", "output"), ("end", "input")):
                fmu = interfaces.get(c.get(f"{end}Element"))
                var = fmu.variables.get(c.get(f"{end}Connector")) if fmu else None
                if var is None or var.causality != kind:
                    problems.append(
                        f"connection {c.get('startElement')}.{c.get('startConnector')} -> "
                        f"{c.get('endElement')}.{c.get('endConnector')}: "
                        f"{c.get(f'{end}Element')}.{c.get(f'{end}Connector')} is not an {kind}"
                    )
    return problems
