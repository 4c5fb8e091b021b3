"""The documentation of an FMU, from its declarations: ``documentation/index.html`` inside it, and
one Markdown page per FMU in the repository (``docs/fmus/<model>.md``).

Both show what the FMU is (its slave's docstring: the equations), the co-simulation convention
and one row per declared variable (name, causality, type, unit, start, description; min and max
when the declarations carry them), in FMI 2.0's form (a vector as the scalars ``x[1]`` ... ``x[n]``) and
in FMI 3.0's (a vector as one array ``x`` of n; :mod:`co_sim.export.fmi3_description`). The Markdown page
gives both lists, the FMU's own page the list of its standard. Regenerate the Markdown pages after changing
a declaration::

    python -m co_sim.export.fmu_docs docs/fmus
"""

from __future__ import annotations

import argparse
import html
import importlib
import importlib.util
import inspect
import platform
import sys
from collections.abc import Iterable
from pathlib import Path

from fmu_sources.interface.declarations import Variable
from fmu_sources.skins.skin import STEP_SIZE

PAPER = (
    "K. Vlachos and Z. Doulgeri, A control scheme with a novel DMP-robot coupling achieving compliance "
    "and tracking accuracy under unknown task dynamics and model uncertainties: a virtual DMP reference "
    "with a -k e coupling term (eq. 9) and sigmoid phase stopping (eq. 8) driving a low-stiffness "
    "impedance-controlled arm (eq. 10)."
)
#: order of the rows, as the skin numbers the value references
CAUSALITY_ORDER = {"input": 0, "output": 1, "parameter": 2}
#: the table's columns; min and max appear when a declaration of the FMU has a bound
COLUMNS = ("name", "causality", "type", "unit", "start", "min", "max", "description")
#: FMI 3.0's name of each declared kind
FMI3_KINDS = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}
GENERATED = "<!-- generated from the declarations by `python -m co_sim.export.fmu_docs docs/fmus`; do not edit -->"


def load_skin_class(script: Path, class_name: str):
    """Import a generated FMU script under its own module name and return its slave class."""
    spec = importlib.util.spec_from_file_location(script.stem, script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return getattr(module, class_name)


def target_skin_class(target) -> type:
    """The slave class of FMU ``target`` (an ``FmuTarget``) as its generated script defines it."""
    base = getattr(importlib.import_module(target.module), target.base_class)
    attributes = {"__doc__": base.__doc__, "robot_name": target.robot} if target.robot else {"__doc__": base.__doc__}
    return type(target.model_name, (base,), attributes)


def _value(value) -> str:
    """A start or bound as the page shows it: numbers to 6 digits, vectors in parentheses."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, (tuple, list)):
        return "(" + ", ".join(_value(v) for v in value) + ")"
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def _bound(declaration: Variable, which: str) -> str:
    value = getattr(declaration, which, None)
    return "" if value is None else _value(value)


def variable_rows(
    declarations: Iterable[Variable], elements: bool = False, fmi3: bool = False
) -> tuple[tuple[str, ...], list[tuple[str, ...]]]:
    """(columns, rows), inputs, outputs then parameters as the skin orders them: one row per declaration
    (a vector as ``x[1..n]``), or with ``elements`` one per FMI 2.0 scalar variable (``x[1]``, ``x[2]``, ...),
    or with ``fmi3`` one per FMI 3.0 variable (a vector as the array ``x``, type ``Float64[n]``; a vector whose
    elements differ in unit stays scalars, as in :func:`co_sim.export.fmi3_description.fmi3_model_description`)."""
    rows = []
    for d in sorted(declarations, key=lambda d: CAUSALITY_ORDER[d.causality]):
        low, high = _bound(d, "min"), _bound(d, "max")
        if fmi3:
            kind = FMI3_KINDS[d.kind]
            if d.size and len(set(d.element_units())) == 1:
                rows.append((d.name, d.causality, f"{kind}[{d.size}]", d.element_units()[0], _value(d.start), low,
                             high, d.description))  # fmt: skip
                continue
            for name, unit, start in zip(d.element_names(), d.element_units(), d.element_starts()):
                rows.append((name, d.causality, kind, unit, _value(start), low, high, d.description))
            continue
        if elements:
            for name, unit, start in zip(d.element_names(), d.element_units(), d.element_starts()):
                rows.append((name, d.causality, d.kind, unit, _value(start), low, high, d.description))
            continue
        name = f"{d.name}[1..{d.size}]" if d.size else d.name
        units = list(dict.fromkeys(d.element_units()))
        unit = ", ".join(d.element_units()) if len(units) > 1 else units[0]
        rows.append((name, d.causality, d.kind, unit, _value(d.start), low, high, d.description))
    bounded = any(row[5] or row[6] for row in rows)
    keep = [i for i, column in enumerate(COLUMNS) if bounded or column not in ("min", "max")]
    return tuple(COLUMNS[i] for i in keep), [tuple(row[i] for i in keep) for row in rows]


def convention(cls: type, fmi_version: int = 2) -> str:
    """The co-simulation convention of slave class ``cls`` in FMI ``fmi_version``, one paragraph."""
    feedthrough = (
        "Outputs are functions of the state and the current inputs (direct feedthrough: read them after "
        "setting the inputs of the same instant)"
        if cls.feedthrough
        else "Outputs are functions of the state only (no direct feedthrough)"
    )
    tunable = "tunable between steps" if cls.tunable_parameters else "fixed after initialization"
    f = f"fmi{fmi_version}"
    state = "FMUState" if fmi_version == 3 else "FMUstate"
    return (
        f"FMI {fmi_version}.0 Co-Simulation, default communication step {STEP_SIZE * 1e3:g} ms, default stop time "
        f"{cls.default_stop_time:g} s. {feedthrough}; doStep(t, h) holds the inputs over [t, t + h]. "
        f"Parameters are {tunable}. Bad parameters are refused at {f}ExitInitializationMode ({f}Error, the log "
        f"names the variable, its value and what it accepts); a NaN or infinite input makes the doStep that "
        f"would use it return {f}Discard, naming the variable and its value. The FMU state "
        f"({f}Get{state} / Set{state} / serialisation) holds every internal state."
    )


def _title_body(cls: type, model_name: str) -> tuple[str, str]:
    title, _, body = inspect.cleandoc(cls.__doc__ or model_name).partition("\n")
    return title, body.strip()


def _slave(cls: type, resources: Path | None):
    return cls(instance_name="documentation", resources=str(resources) if resources else None)


from fmu_sources.skins.environment import PIP_NAMES  # noqa: E402 (beside its use)


def python_runtime(requires: tuple[str, ...], platform_name: str = "linux64") -> str:
    """What an FMU of the Python flavour needs at run time: this Python's version and ``requires``
    (import names) under their pip names, with the versions it was built with; ``platform_name``: its binary's
    platform in the standard's words (``linux64``, FMI 3.0's ``x86_64-linux``)."""
    from importlib import metadata

    packages = []
    for name in requires:
        pip = PIP_NAMES.get(name, name)
        try:
            packages.append(f"{pip}=={metadata.version(pip)}")
        except metadata.PackageNotFoundError:
            packages.append(pip)
    python = f"{sys.version_info.major}.{sys.version_info.minor}"
    libc, libc_version = platform.libc_ver()
    glibc = f" with {libc} {libc_version} or newer (the builder's)" if libc == "glibc" else ""
    return (
        f"Python flavour (pythonfmu): runs in CPython {python} exactly (the Python it was built with), on"
        f" {platform_name}{glibc}, with the pip packages {' '.join(packages)} installed in the environment it was built"
        f" in (elsewhere: python{python} -m pip install {' '.join(packages)}); the standalone flavour of the same"
        " model (dmp-cosim build --standalone) needs no Python."
    )


def standalone_runtime(platforms: tuple[str, ...]) -> str:
    """What an FMU of the standalone flavour needs at run time: nothing but the C runtime."""
    where = {
        "linux64": "linux64 (glibc 2.17 or later)",
        "win64": "win64",
        "x86_64-linux": "x86_64-linux (glibc 2.17 or later)",
        "x86_64-windows": "x86_64-windows",
    }
    return (
        f"Standalone flavour: plain C99, no Python at run time; binaries for {', '.join(where[p] for p in platforms)},"
        " linking only the C runtime and libm; sources/ rebuilds it with any C99 compiler (CMakeLists.txt,"
        " buildDescription.xml)."
    )


def html_page(
    cls: type, model_name: str, resources: Path | None = None, robot: str = "", runtime: str = "", fmi_version: int = 2
) -> str:
    """``documentation/index.html`` of the FMU of slave class ``cls`` (FMI ``fmi_version``); ``robot``: a paragraph
    on its robot; ``runtime``: what it needs at run time (:func:`python_runtime`, :func:`standalone_runtime`)."""
    title, body = _title_body(cls, model_name)
    declarations = _slave(cls, resources).declarations()
    columns, rows = variable_rows(declarations, elements=fmi_version == 2, fmi3=fmi_version == 3)
    head = "".join(f"<th>{c}</th>" for c in columns)
    table = "\n".join("<tr>" + "".join(f"<td>{html.escape(cell)}</td>" for cell in row) + "</tr>" for row in rows)
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(model_name)}</title>
<style>body{{font-family:sans-serif;max-width:60em;margin:2em auto}} td,th{{border:1px solid #ccc;padding:2px 6px}}
table{{border-collapse:collapse}} pre{{background:#f6f6f6;padding:1em}}</style></head>
<body>
<h1>{html.escape(model_name)}</h1>
<p>{html.escape(title)}</p>
<pre>{html.escape(body)}</pre>
{f"<h2>Robot</h2>{chr(10)}<p>{html.escape(robot)}</p>{chr(10)}" if robot else ""}<h2>Co-simulation convention</h2>
<p>{html.escape(convention(cls, fmi_version))}</p>
<h2>Variables</h2>
<table><tr>{head}</tr>
{table}
</table>
<h2>Reference</h2>
<p>{html.escape(PAPER)}</p>
<h2>Run time</h2>
<p>{html.escape(runtime)}</p>
</body></html>
"""


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _markdown_table(columns, rows) -> list[str]:
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for row in rows:
        cells = [f"`{row[0]}`", *(_cell(cell) for cell in row[1:])]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def markdown_page(cls: type, model_name: str) -> str:
    """``docs/fmus/<model>.md``: the FMU of slave class ``cls`` as a Markdown page, with both variable lists."""
    title, body = _title_body(cls, model_name)
    declarations = _slave(cls, None).declarations()
    columns, rows = variable_rows(declarations)
    columns3, rows3 = variable_rows(declarations, fmi3=True)
    lines = [
        f"# {model_name}",
        "",
        GENERATED,
        "",
        title,
        "",
        "```text",
        body,
        "```",
        "",
        "## Co-simulation convention",
        "",
        convention(cls),
        "",
        "## Variables",
        "",
        "### FMI 2.0 (`dmp-cosim build`)",
        "",
        "Vectors are the scalar variables `x[1]` ... `x[n]`.",
        "",
        *_markdown_table(columns, rows),
        "",
        "### FMI 3.0 (`dmp-cosim build --fmi 3`)",
        "",
        'Vectors are arrays: `x` of n elements (`<Dimension start="n"/>`), set and got whole; the independent'
        " variable `time` comes after the last value reference. The same units, bounds, starts and descriptions.",
        "",
        *_markdown_table(columns3, rows3),
    ]
    lines += ["", "## Reference", "", PAPER, ""]
    return "\n".join(lines)


def markdown_pages(targets) -> dict[str, str]:
    """{file name: text} of the pages of the FMUs ``targets`` and their ``index.md``."""
    pages = {}
    what = ["| FMU | what |", "|---|---|"]
    names = ["| FMU | inputs | outputs | parameters |", "|---|---|---|---|"]
    for target in targets:
        cls = target_skin_class(target)
        pages[f"{target.model_name}.md"] = markdown_page(cls, target.model_name)
        link = f"[{target.model_name}]({target.model_name}.md)"
        what.append(f"| {link} | {_cell(_title_body(cls, '')[0])} |")
        _, rows = variable_rows(_slave(cls, None).declarations())
        by_causality = [", ".join(f"`{r[0]}`" for r in rows if r[1] == c) for c in CAUSALITY_ORDER]
        names.append(f"| {link} | " + " | ".join(by_causality) + " |")
    intro = "One page per FMU, from its declarations: its equations, convention and variables."
    pages["index.md"] = "\n".join(["# The FMUs", "", GENERATED, "", intro, "", *what, "", *names, ""])
    return pages


def write_markdown_pages(out_dir: str | Path, targets) -> list[Path]:
    """Write :func:`markdown_pages` into ``out_dir``; returns the files written."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for name, text in markdown_pages(targets).items():
        (out_dir / name).write_text(text)
        written.append(out_dir / name)
    return written


def write_documentation(
    target, script: Path, folder: Path, resources: Path, robot: str = "", runtime: str = "", fmi_version: int = 2
) -> Path:
    """Write ``folder/index.html`` for FMU ``target`` (FMI ``fmi_version``) built from ``script`` (``robot``: a
    paragraph on its robot; ``runtime``: what it needs at run time)."""
    cls = load_skin_class(script, target.model_name)
    page = html_page(cls, target.model_name, resources, robot, runtime, fmi_version)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "index.html").write_text(page)
    return folder / "index.html"


def main(argv: list[str] | None = None) -> int:
    """``python -m co_sim.export.fmu_docs OUT_DIR``: the Markdown page of every FMU into OUT_DIR."""
    from co_sim.export.targets import targets

    parser = argparse.ArgumentParser(prog="python -m co_sim.export.fmu_docs", description=main.__doc__)
    parser.add_argument("out_dir", help="folder of the pages (the repository's: docs/fmus)")
    args = parser.parse_args(argv)
    for path in write_markdown_pages(args.out_dir, targets()):
        print(f"written {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
