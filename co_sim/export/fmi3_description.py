"""The FMI 3.0 modelDescription of an FMU, made from its FMI 2.0 one (either flavour's).

Both flavours write an FMI 2.0 modelDescription from the skin's declarations (pythonfmu's ``to_xml``,
completed with units and structure). The FMI 3.0 one says the same things in FMI 3.0's words
(FMI 3.0 sec. 2.4):

* a vector ``p[1]`` .. ``p[3]`` (consecutive value references, one type, causality, variability,
  initial, unit and bounds) becomes one array variable ``p`` with ``<Dimension start="3"/>``, its value
  reference that of ``p[1]``, its start values a space-separated list, its description without the
  element suffix. A vector whose elements differ in unit or bounds (a robot with revolute and prismatic
  joints) stays scalars, as FMI 3.0 gives an array one unit;
* Real/Integer become Float64/Int32, String's start a ``<Start>`` child;
* the independent variable ``time`` (required, FMI 3.0 sec. 2.4.7.4) takes the value reference after
  the last one (:func:`time_reference`);
* ``<ModelStructure>``: ``<Output>`` and ``<InitialUnknown>`` by value reference, dependencies mapped
  to the arrays' references;
* the GUID becomes the ``instantiationToken``, the capabilities FMI 3.0's attribute names.

:func:`fmi3_arrays` gives the arrays as (first value reference, elements): the FMI layer reads them
(``dmpcosim_fmi.txt``'s ``array`` lines, the standalone table's ``MODEL_ARRAYS``) and expands an array's
value reference into its elements' in every get and set.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from xml.etree import ElementTree
from xml.etree.ElementTree import Element, SubElement

#: FMI 2.0 type element -> FMI 3.0 variable element
TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String", "Enumeration": "Int32"}
#: attributes of the FMI 2.0 type element that FMI 3.0 keeps on the variable
TYPE_ATTRIBUTES = ("declaredType", "quantity", "unit", "displayUnit", "min", "max", "nominal")
ELEMENT = re.compile(r"^(?P<base>.+)\[(?P<index>\d+)\]$")


@dataclass
class Scalar:
    """One FMI 2.0 ScalarVariable, as read."""

    name: str
    vr: int
    index: int  # 1-based position in ModelVariables (FMI 2.0 ModelStructure's references)
    kind: str
    attrib: dict
    type_attrib: dict
    description: str

    def key(self) -> tuple:
        """What the elements of one FMI 3.0 array must share."""
        bounds = tuple(self.type_attrib.get(k) for k in TYPE_ATTRIBUTES)
        return (
            self.kind,
            self.attrib.get("causality"),
            self.attrib.get("variability"),
            self.attrib.get("initial"),
            bounds,
        )


def _scalars(root: Element) -> list[Scalar]:
    out = []
    for index, sv in enumerate(root.find("ModelVariables"), start=1):
        typ = next(child for child in sv if child.tag in TYPES)
        attrib = {k: v for k, v in sv.attrib.items() if k not in ("name", "valueReference", "description")}
        out.append(Scalar(sv.get("name"), int(sv.get("valueReference")), index, typ.tag, attrib, dict(typ.attrib),
                          sv.get("description", "")))  # fmt: skip
    return out


@dataclass
class Group:
    """One FMI 3.0 variable: an array of vector elements, or one scalar."""

    members: list[Scalar]
    array: bool

    @property
    def head(self) -> Scalar:
        return self.members[0]

    @property
    def name(self) -> str:
        return ELEMENT.match(self.head.name).group("base") if self.array else self.head.name

    @property
    def description(self) -> str:
        text = self.head.description
        return text.removesuffix(f" ({self.head.name})") if self.array else text


def _groups(scalars: list[Scalar], arrays: bool = True) -> list[Group]:
    """The FMI 3.0 variables: runs ``x[1]`` .. ``x[n]`` that can be one array, and single scalars
    (``arrays`` False: every element a scalar, named as in FMI 2.0)."""
    groups: list[Group] = []
    i = 0
    while i < len(scalars):
        m = ELEMENT.match(scalars[i].name)
        if not arrays or not m or m.group("index") != "1":
            groups.append(Group([scalars[i]], False))
            i += 1
            continue
        base, run = m.group("base"), [scalars[i]]
        j = i + 1
        while j < len(scalars):
            mj = ELEMENT.match(scalars[j].name)
            if not (mj and mj.group("base") == base and int(mj.group("index")) == len(run) + 1):
                break
            run.append(scalars[j])
            j += 1
        uniform = all(s.key() == run[0].key() and s.vr == run[0].vr + k for k, s in enumerate(run))
        groups.extend([Group(run, True)] if uniform else [Group([s], False) for s in run])
        i = j
    return groups


def fmi3_arrays(fmi2_description: bytes, arrays: bool = True) -> list[tuple[int, int]]:
    """The FMI 3.0 arrays of an FMU: (value reference of the first element, number of elements)."""
    groups = _groups(_scalars(ElementTree.fromstring(fmi2_description)), arrays)
    return [(g.head.vr, len(g.members)) for g in groups if g.array]


def time_reference(fmi2_description: bytes) -> int:
    """The value reference of FMI 3.0's independent variable ``time``: one past the last FMI 2.0 one."""
    return max(s.vr for s in _scalars(ElementTree.fromstring(fmi2_description))) + 1


def _variable(parent: Element, group: Group) -> Element:
    head = group.head
    tag = TYPES[head.kind]
    var = SubElement(parent, tag, name=group.name, valueReference=str(head.vr))
    if group.description:
        var.set("description", group.description)
    for key, value in head.attrib.items():
        var.set(key, value)
    for key in TYPE_ATTRIBUTES:
        if key in head.type_attrib:
            var.set(key, head.type_attrib[key])
    starts = [s.type_attrib.get("start") for s in group.members]
    if all(v is not None for v in starts):
        if tag == "String":
            for v in starts:
                SubElement(var, "Start", value=v)
        else:
            var.set("start", " ".join(starts))
    if group.array:
        SubElement(var, "Dimension", start=str(len(group.members)))
    return var


def fmi3_model_description(fmi2_description: bytes, arrays: bool = True) -> bytes:
    """The FMI 3.0 Co-Simulation modelDescription that says what ``fmi2_description`` says (``arrays`` False:
    vectors stay scalars ``p[1]`` .., for importers that read FMI 3.0 but not its arrays)."""
    root2 = ElementTree.fromstring(fmi2_description)
    scalars = _scalars(root2)
    groups = _groups(scalars, arrays)
    head_of = {}  # FMI 2.0 index -> the FMI 3.0 value reference of its variable
    for group in groups:
        for member in group.members:
            head_of[member.index] = group.head.vr
    time_vr = max(s.vr for s in scalars) + 1

    keep = ("modelName", "description", "author", "version", "copyright", "license", "generationTool",
            "generationDateAndTime", "variableNamingConvention")  # fmt: skip
    root = Element("fmiModelDescription", fmiVersion="3.0")
    for key in keep:
        if root2.get(key) is not None:
            root.set(key, root2.get(key))
    root.set("instantiationToken", root2.get("guid"))

    cs2 = root2.find("CoSimulation")
    cs = SubElement(root, "CoSimulation", modelIdentifier=cs2.get("modelIdentifier"))
    for attribute, fmi3_name in (
        ("needsExecutionTool", "needsExecutionTool"),
        ("canBeInstantiatedOnlyOncePerProcess", "canBeInstantiatedOnlyOncePerProcess"),
        ("canGetAndSetFMUstate", "canGetAndSetFMUState"),
        ("canSerializeFMUstate", "canSerializeFMUState"),
        ("canHandleVariableCommunicationStepSize", "canHandleVariableCommunicationStepSize"),
    ):
        if cs2.get(attribute) is not None:
            cs.set(fmi3_name, cs2.get(attribute))
    cs.set("providesIntermediateUpdate", "false")
    cs.set("canReturnEarlyAfterIntermediateUpdate", "false")
    cs.set("hasEventMode", "false")

    for section in ("UnitDefinitions", "TypeDefinitions", "LogCategories", "DefaultExperiment"):
        element = root2.find(section)
        if element is None:
            continue
        if section == "TypeDefinitions":
            types = SubElement(root, "TypeDefinitions")
            for simple in element:
                typ = next(iter(simple))
                SubElement(types, f"{TYPES[typ.tag]}Type", name=simple.get("name"), **typ.attrib)
        else:
            root.append(element)

    variables = SubElement(root, "ModelVariables")
    for group in groups:
        _variable(variables, group)
    SubElement(variables, "Float64", name="time", valueReference=str(time_vr), causality="independent",
               variability="continuous", description="simulation time", unit="s")  # fmt: skip
    _ensure_unit(root, "s")

    structure = SubElement(root, "ModelStructure")
    structure2 = root2.find("ModelStructure")

    def unknowns(section: str) -> list[tuple[int, str | None]]:
        """(value reference, dependencies) of each FMI 3.0 variable among ``section``'s unknowns: an array once,
        its elements' dependencies united (None, "on every known", when one element gives none)."""
        element = structure2.find(section) if structure2 is not None else None
        listed = list(element) if element is not None else []
        by_head: dict[int, list] = {}
        for unknown in listed:
            by_head.setdefault(head_of[int(unknown.get("index"))], []).append(unknown.get("dependencies"))
        rows = []
        for vr, dependencies in by_head.items():
            if any(d is None for d in dependencies):
                rows.append((vr, None))
                continue
            refs = {head_of[int(i)] for d in dependencies for i in d.split()}
            rows.append((vr, " ".join(str(r) for r in sorted(refs))))
        return rows

    for vr, deps in unknowns("Outputs"):
        out = SubElement(structure, "Output", valueReference=str(vr))
        if deps is not None:
            out.set("dependencies", deps)
    for vr, deps in unknowns("InitialUnknowns"):
        unknown = SubElement(structure, "InitialUnknown", valueReference=str(vr))
        if deps is not None:
            unknown.set("dependencies", deps)
    ElementTree.indent(root, "\t")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ElementTree.tostring(root, encoding="utf-8")


def _ensure_unit(root: Element, name: str) -> None:
    units = root.find("UnitDefinitions")
    if units is None:
        units = Element("UnitDefinitions")
        root.insert(list(root).index(root.find("CoSimulation")) + 1, units)
    if not any(u.get("name") == name for u in units):
        unit = SubElement(units, "Unit", name=name)
        SubElement(unit, "BaseUnit", s="1")
