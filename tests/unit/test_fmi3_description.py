"""The FMI 3.0 modelDescription made from an FMI 2.0 one (co_sim/export/fmi3_description.py): which vectors
become arrays, what each variable keeps, the structure by value reference. The built FMUs' descriptions are
checked in tests/fmus/test_fmi3.py; this covers the cases no default FMU has (a vector of mixed units)."""

from __future__ import annotations

from xml.etree import ElementTree

from co_sim.export.fmi3_description import fmi3_arrays, fmi3_model_description, time_reference

#: (name, value reference, description, causality, variability, initial, the type element)
ROWS = [
    ("q[1]", 0, "joints (q[1])", "input", "continuous", None, '<Real start="0.1" unit="rad"/>'),
    ("q[2]", 1, "joints (q[2])", "input", "continuous", None, '<Real start="0.2" unit="m"/>'),
    ("p[1]", 2, "tip (p[1])", "output", "continuous", "calculated", '<Real unit="m"/>'),
    ("p[2]", 3, "tip (p[2])", "output", "continuous", "calculated", '<Real unit="m"/>'),
    ("k", 4, "gain", "parameter", "fixed", "exact", '<Real start="2" min="0"/>'),
    ("law", 5, "which law", "parameter", "fixed", "exact", '<String start="pd"/>'),
]


def _scalar(name, vr, description, causality, variability, initial, typ) -> str:
    init = f' initial="{initial}"' if initial else ""
    return (
        f'<ScalarVariable name="{name}" valueReference="{vr}" description="{description}" causality="{causality}"'
        f' variability="{variability}"{init}>{typ}</ScalarVariable>'
    )


FMI2 = f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="M" guid="abc" variableNamingConvention="structured">
  <CoSimulation modelIdentifier="M" canGetAndSetFMUstate="true" canSerializeFMUstate="true"
                canHandleVariableCommunicationStepSize="true" needsExecutionTool="false"/>
  <UnitDefinitions><Unit name="m"><BaseUnit m="1"/></Unit><Unit name="rad"><BaseUnit rad="1"/></Unit></UnitDefinitions>
  <ModelVariables>{"".join(_scalar(*row) for row in ROWS)}</ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="3" dependencies="1"/><Unknown index="4" dependencies="2"/></Outputs>
    <InitialUnknowns><Unknown index="3" dependencies="1 2 5"/><Unknown index="4"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
""".encode()


def _root() -> ElementTree.Element:
    return ElementTree.fromstring(fmi3_model_description(FMI2))


def test_a_uniform_vector_is_one_array_a_mixed_one_stays_scalars():
    assert fmi3_arrays(FMI2) == [(2, 2)]  # p (m, m); q has rad and m
    names = [(v.tag, v.get("name"), v.get("valueReference")) for v in _root().find("ModelVariables")]
    assert names == [("Float64", "q[1]", "0"), ("Float64", "q[2]", "1"), ("Float64", "p", "2"),
                     ("Float64", "k", "4"), ("String", "law", "5"), ("Float64", "time", "6")]  # fmt: skip
    assert time_reference(FMI2) == 6
    assert fmi3_arrays(FMI2, arrays=False) == []


def test_each_variable_keeps_its_unit_bounds_start_and_description():
    variables = {v.get("name"): v for v in _root().find("ModelVariables")}
    p = variables["p"]
    assert [d.get("start") for d in p.findall("Dimension")] == ["2"]
    assert (p.get("unit"), p.get("causality"), p.get("initial"), p.get("description")) == (
        "m",
        "output",
        "calculated",
        "tip",
    )
    assert (variables["q[2]"].get("unit"), variables["q[2]"].get("start")) == ("m", "0.2")
    assert (variables["k"].get("min"), variables["k"].get("start")) == ("0", "2")
    assert [s.get("value") for s in variables["law"].findall("Start")] == ["pd"]
    assert variables["time"].get("causality") == "independent" and variables["time"].get("unit") == "s"


def test_the_header_capabilities_and_structure_are_fmi3s():
    root = _root()
    assert (root.get("fmiVersion"), root.get("instantiationToken"), root.get("guid")) == ("3.0", "abc", None)
    cs = root.find("CoSimulation").attrib
    assert cs["canGetAndSetFMUState"] == cs["canSerializeFMUState"] == "true"
    assert cs["hasEventMode"] == cs["providesIntermediateUpdate"] == "false"
    structure = root.find("ModelStructure")
    # the array p once, its elements' dependencies united, by value reference (q[1] is 0, q[2] is 1); an
    # element with no dependencies attribute depends on every known, and so does its array
    assert [(e.tag, e.get("valueReference"), e.get("dependencies")) for e in structure] == [
        ("Output", "2", "0 1"),
        ("InitialUnknown", "2", None),
    ]
    assert any(u.get("name") == "s" for u in root.find("UnitDefinitions"))
