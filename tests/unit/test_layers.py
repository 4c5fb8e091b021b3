"""The import layers of docs/architecture.md, checked from the sources' imports (issue 23).

Every module of fmu_sources, plant and co_sim belongs to one layer of :data:`LAYERS` (the longest
prefix that names it: its folder). A module imports only from its own layer or the layers below,
at module level or inside a function alike; no modules import each other in a cycle, and no folders
do either (``fmu_sources/dmp`` and ``plant`` share a layer, and only one may use the other).
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("fmu_sources", "plant", "co_sim")

#: bottom to top: (layer, its folders). A module's layer is that of its folder (the longest prefix).
LAYERS: list[tuple[str, tuple[str, ...]]] = [
    ("compiled kernels", ("fmu_sources.compiled", "fmu_sources")),  # the root package: a docstring only
    ("interface: declarations, units, checks, catalogue", ("fmu_sources.interface",)),
    ("models: the DMP, the plant", ("fmu_sources.dmp", "plant")),
    ("laws and cores", ("fmu_sources.cores",)),
    ("FMU skins", ("fmu_sources.skins",)),
    ("building FMUs: both flavours, their docs and cross-checks", ("co_sim.export",)),
    ("co-simulation: running a system", ("co_sim.simulation",)),
    ("exporting a system: SSP, system FMU", ("co_sim.system_export",)),
    ("analyses and tools", ("co_sim.paper", "co_sim.sweep", "co_sim.conformance", "co_sim.bench", "co_sim.examples")),
    ("commands", ("co_sim",)),
]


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
    described = {f"{a} ({LAYERS[_layer(a)][0]}) imports {b} ({LAYERS[_layer(b)][0]})" for a, b in upward}
    assert not described, "imports that point upwards:\n" + "\n".join(sorted(described))


def test_no_modules_import_each_other_in_a_cycle():
    cycles = _cycles(_imports(_modules()))
    assert not cycles, "import cycles: " + "; ".join(" <-> ".join(c) for c in cycles)


def _folder(module: str, modules: dict[str, Path]) -> str:
    path = modules[module]
    return module if path.name == "__init__.py" else module.rpartition(".")[0]


def test_no_folders_import_each_other_in_a_cycle():
    modules = _modules()
    folders: dict[str, set[str]] = {}
    for a, targets in _imports(modules).items():
        folders.setdefault(_folder(a, modules), set()).update(_folder(b, modules) for b in targets)
    for folder, targets in folders.items():
        targets.discard(folder)
    cycles = _cycles(folders)
    assert not cycles, "folders importing each other: " + "; ".join(" <-> ".join(c) for c in cycles)


def test_the_fmu_sources_root_holds_only_its_docstring():
    """Every module of fmu_sources sits in a layer's folder; the root package imports nothing."""
    loose = sorted(p.name for p in (ROOT / "fmu_sources").glob("*.py") if p.name != "__init__.py")
    assert not loose, f"modules outside the layer folders of fmu_sources: {loose}"
    assert not _imports(_modules())["fmu_sources"]


def test_the_checker_sees_an_upward_import_and_a_cycle():
    """The two checks on a made-up graph: a kernel importing a skin, and two modules importing each other."""
    assert _layer("fmu_sources.compiled.dmp") < _layer("fmu_sources.skins.skin") < _layer("co_sim.cli")
    assert _layer("fmu_sources.interface.checks") < _layer("plant.arm") < _layer("fmu_sources.cores.controller")
    assert _cycles({"a": {"b"}, "b": {"a", "c"}, "c": set()}) == [["a", "b"]]
