"""The import layers of docs/architecture.md, checked from the sources' imports (issue 23).

Every module of fmu_sources, plant and co_sim belongs to one layer of :data:`LAYERS` (the longest
prefix that names it). A module imports only from its own layer or the layers below, at module
level or inside a function alike, and no modules import each other in a cycle. The imports that
still point upwards are listed in :data:`KNOWN_UPWARD`; the test fails on any other, and on a listed
one that is gone (remove it from the list).
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("fmu_sources", "plant", "co_sim")

#: bottom to top: (layer, the module prefixes in it)
LAYERS: list[tuple[str, tuple[str, ...]]] = [
    ("compiled kernels", ("fmu_sources.kernels",)),
    (
        "declarations, units, checks, catalogue",
        ("fmu_sources.units", "fmu_sources.checks", "fmu_sources.declarations", "fmu_sources.catalogue"),
    ),  # fmt: skip
    ("models: the DMP, the plant", ("fmu_sources.dmp", "plant")),
    ("laws and cores", ("fmu_sources",)),  # reference, controller, impedance, disturbance, goal source
    ("FMU skins", ("fmu_sources.slaves",)),
    ("co-simulation library: running and exporting", ("co_sim.simulation", "co_sim.export")),
    ("analyses and tools", ("co_sim.paper", "co_sim.sweep", "co_sim.conformance", "co_sim.bench", "co_sim.examples")),
    ("commands", ("co_sim",)),
]

#: (importer, imported) pairs that still point upwards: the figures a run writes are the paper's
KNOWN_UPWARD = {
    ("co_sim.simulation.run", "co_sim.paper.figures"),
    ("co_sim.simulation.replay", "co_sim.paper.figures"),
}


def _modules() -> dict[str, Path]:
    found = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            name = ".".join(path.relative_to(ROOT).with_suffix("").parts)
            found[name.removesuffix(".__init__")] = path
    return found


def _layer(module: str) -> int:
    matches = [
        (len(prefix), index)
        for index, (_, prefixes) in enumerate(LAYERS)
        for prefix in prefixes
        if module == prefix or module.startswith(prefix + ".")
    ]
    assert matches, f"{module} is in no layer: add it to LAYERS"
    return max(matches)[1]


def _imports(modules: dict[str, Path]) -> dict[str, set[str]]:
    """{module: the project modules it imports anywhere in its file}."""

    def resolve(name: str) -> str | None:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    edges: dict[str, set[str]] = {}
    for module, path in modules.items():
        package = module if path.name == "__init__.py" else module.rpartition(".")[0]
        targets: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(parts + ([base] if base else []))
                names = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names]
            else:
                continue
            targets |= {found for found in map(resolve, names) if found and found != module}
        edges[module] = targets
    return edges


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(edges.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return found


def test_every_module_imports_only_its_own_layer_or_below():
    edges = _imports(_modules())
    upward = {(a, b) for a, targets in edges.items() for b in targets if _layer(b) > _layer(a)}
    described = {f"{a} ({LAYERS[_layer(a)][0]}) imports {b} ({LAYERS[_layer(b)][0]})" for a, b in upward - KNOWN_UPWARD}
    assert not described, "imports that point upwards:\n" + "\n".join(sorted(described))
    assert not KNOWN_UPWARD - upward, f"gone, remove from KNOWN_UPWARD: {sorted(KNOWN_UPWARD - upward)}"


def test_no_modules_import_each_other_in_a_cycle():
    cycles = _cycles(_imports(_modules()))
    assert not cycles, "import cycles: " + "; ".join(" <-> ".join(c) for c in cycles)


def test_the_checker_sees_an_upward_import_and_a_cycle():
    """The two checks on a made-up graph: a kernel importing a skin, and two modules importing each other."""
    assert _layer("fmu_sources.kernels.dmp") < _layer("fmu_sources.slaves.skin") < _layer("co_sim.cli")
    assert _layer("fmu_sources.checks") < _layer("plant.arm") < _layer("fmu_sources.controller")
    assert _cycles({"a": {"b"}, "b": {"a", "c"}, "c": set()}) == [["a", "b"]]
