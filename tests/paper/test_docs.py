"""The docs beside a short README: generated FMU pages, links, no outside citations, one license, --version."""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
import zipfile
from importlib import metadata
from pathlib import Path

import pytest
from fmpy import read_model_description

from co_sim.export.fmu_docs import markdown_pages, target_skin_class, variable_rows
from co_sim.export.targets import targets
from fmu_sources.interface.declarations import real, vector
from fmu_sources.skins.skin import CoreSkin
from tests.fmu_fixtures import ROOT, build_all

DOCS = ROOT / "docs"
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
_LINK = re.compile(r"\]\(([^)\s]+)\)")


def test_the_fmu_pages_are_what_the_generator_writes():
    """docs/fmus/ holds exactly the generator's pages; regenerate: python -m co_sim.export.fmu_docs docs/fmus."""
    expected = markdown_pages(targets())
    committed = {path.name: path.read_text() for path in (DOCS / "fmus").glob("*.md")}
    assert sorted(committed) == sorted(expected)
    stale = [name for name in expected if committed[name] != expected[name]]
    assert not stale, f"{stale} differ from the declarations: run python -m co_sim.export.fmu_docs docs/fmus"


def test_each_fmu_page_lists_every_declared_variable_with_its_unit():
    pages = markdown_pages(targets())
    for target in targets():
        cls = target_skin_class(target)
        page = pages[f"{target.model_name}.md"]
        for d in cls(instance_name="test").declarations():
            name = f"{d.name}[1..{d.size}]" if d.size else d.name
            row = next(line for line in page.splitlines() if line.startswith(f"| `{name}` |"))
            assert f"| {d.causality} | {d.kind} |" in row
            assert all(unit in row for unit in d.element_units()), (target.model_name, name)


def test_min_and_max_columns_appear_once_a_declaration_has_bounds():
    omega = real("omega", "parameter", "angular frequency", "rad/s", 1.0, unbounded="a test without bounds")
    plain = [omega, vector("p", "input", 3, "position", "m")]
    columns, rows = variable_rows(plain)
    assert "min" not in columns and "max" not in columns
    assert [row[0] for row in rows] == ["p[1..3]", "omega"]  # inputs first, as the skin orders them
    bounded = [*plain, real("c_sig", "parameter", "centre", "m", 0.13, min=0.0, max=1.5)]
    columns, rows = variable_rows(bounded)
    cells = dict(zip(columns, rows[-1]))
    assert (cells["min"], cells["max"], cells["start"]) == ("0", "1.5", "0.13")
    assert dict(zip(columns, rows[1]))["min"] == ""  # omega has no bound


def test_the_readme_is_short_and_keeps_the_two_commands():
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) < 200
    for marker, ends in (("<!-- main-command -->", "dmp-cosim reproduce"), ("<!-- test-command -->", "pytest")):
        at = lines.index(marker)
        assert lines[at + 1] == "```" and lines[at + 3] == "```"
        assert lines[at + 2].startswith("python3.11 -m venv .venv && ") and lines[at + 2].endswith(ends)


def test_every_relative_link_of_the_readme_and_the_docs_resolves():
    pages = [ROOT / "README.md", *sorted(DOCS.rglob("*.md"))]
    broken = []
    for page in pages:
        for link in _LINK.findall(page.read_text()):
            target = link.split("#", 1)[0]
            if target and "://" not in target and not (page.parent / target).exists():
                broken.append(f"{page.relative_to(ROOT)}: {link}")
    assert not broken


def test_every_docs_page_is_on_the_map():
    index = (DOCS / "index.md").read_text()
    linked = set(_LINK.findall(index))
    missing = [p.name for p in DOCS.glob("*.md") if p.name != "index.md" and p.name not in linked]
    assert not missing
    assert "fmus/index.md" in linked


def test_no_tracked_file_cites_the_design_notes_outside_the_repository():
    """Comments and docs cite the paper (section, equation), never a file the repository does not hold."""
    done = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True)
    if done.returncode != 0:
        pytest.skip("not a git checkout")
    needles = [("DESIGN" + suffix).encode() for suffix in (" §", ".md")]
    hits = []
    for name in done.stdout.decode().split("\0"):
        path = ROOT / name
        if name and path.is_file():
            data = path.read_bytes()
            hits += [f"{name}: {needle.decode()}" for needle in needles if needle in data]
    assert not hits


def _expected_metadata() -> dict[str, str]:
    license_ = PYPROJECT["license"]
    authors = ", ".join(a["name"] for a in PYPROJECT.get("authors", ()) if "name" in a)
    return {
        "author": authors or PYPROJECT["name"],
        "license": license_["text"] if isinstance(license_, dict) else license_,
        "version": PYPROJECT["version"],
    }


def test_every_model_description_carries_the_license_and_version_of_pyproject():
    """pyproject.toml is the one place: the skin keeps no license, version or author of its own."""
    assert not {"license", "version", "author"} & set(vars(CoreSkin))
    expected = _expected_metadata()
    for name, path in build_all().items():
        description = read_model_description(str(path))
        found = {"author": description.author, "license": description.license, "version": description.version}
        assert found == expected, name


def test_each_fmu_documentation_inside_lists_its_declared_variables():
    built = build_all()
    for target in targets():
        with zipfile.ZipFile(built[target.model_name]) as z:
            page = z.read("documentation/index.html").decode()
        for d in target_skin_class(target)(instance_name="test").declarations():
            for name, unit in zip(d.element_names(), d.element_units()):
                assert f"<tr><td>{name}</td><td>{d.causality}</td><td>{d.kind}</td><td>{unit}</td>" in page, name


def test_version_flag_prints_the_package_version():
    done = subprocess.run(
        [sys.executable, "-m", "co_sim.cli", "--version"], cwd=ROOT, capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout == f"dmp-cosim {metadata.version('dmp-cosim')}\n"
    assert metadata.version("dmp-cosim") == PYPROJECT["version"]


def test_a_change_of_the_documentation_writer_rebuilds_the_fmus(monkeypatch):
    """documentation/index.html inside each FMU is written by co_sim/export/fmu_docs.py: it is in the stamp."""
    from co_sim.export import fmu_build

    target = targets()[0]
    before = fmu_build._stamp(target)
    read_bytes = Path.read_bytes
    edited = lambda path: read_bytes(path) + (b"# edited" if path.name == "fmu_docs.py" else b"")  # noqa: E731
    monkeypatch.setattr(Path, "read_bytes", edited)
    assert fmu_build._stamp(target) != before
