"""documentation/index.html of an FMU: what it is, its equations, its variables with units."""

from __future__ import annotations

import html
import importlib.util
import inspect
from pathlib import Path

PAPER = (
    "A. Vlachos and Z. Doulgeri, coupled DMP with a -k e coupling term and sigmoid phase stopping "
    "driving a low-stiffness impedance-controlled arm (the paper in the project's shared/paper folder)."
)


def load_slave_class(script: Path, class_name: str):
    """Import a generated FMU script under its own module name and return its slave class."""
    spec = importlib.util.spec_from_file_location(script.stem, script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return getattr(module, class_name)


def write_documentation(target, script: Path, folder: Path, resources: Path) -> Path:
    """Write ``folder/index.html`` for FMU ``target`` built from ``script``."""
    cls = load_slave_class(script, target.model_name)
    slave = cls(instance_name="documentation", resources=str(resources))
    doc = inspect.cleandoc(cls.__doc__ or target.model_name)
    title, _, body = doc.partition("\n")
    rows = "\n".join(
        "<tr>" + "".join(f"<td>{html.escape(str(cell))}</td>" for cell in row) + "</tr>"
        for row in slave.variable_table()
    )
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(target.model_name)}</title>
<style>body{{font-family:sans-serif;max-width:60em;margin:2em auto}} td,th{{border:1px solid #ccc;padding:2px 6px}}
table{{border-collapse:collapse}} pre{{background:#f6f6f6;padding:1em}}</style></head>
<body>
<h1>{html.escape(target.model_name)}</h1>
<p>{html.escape(title)}</p>
<pre>{html.escape(body.strip())}</pre>
<h2>Co-simulation convention</h2>
<p>FMI 2.0 Co-Simulation, default communication step 1 ms. Outputs are functions of the state and the
current inputs (read them after setting the inputs of the same instant); doStep(t, h) holds the inputs
over [t, t + h]. Bad parameters are reported at exitInitializationMode (log status error) and make every
doStep return fmi2Discard; a NaN or infinite input makes the doStep that would use it return fmi2Discard;
both name the variable and its value in the log. The FMU state (fmi2GetFMUstate / SetFMUstate /
serialisation) holds every internal state.</p>
<h2>Variables</h2>
<table><tr><th>name</th><th>causality</th><th>type</th><th>unit</th><th>description</th></tr>
{rows}
</table>
<h2>Reference</h2>
<p>{html.escape(PAPER)}</p>
<p>Built with pythonfmu; needs a Python 3 environment with numpy, scipy and pin (Pinocchio).</p>
</body></html>
"""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "index.html").write_text(page)
    return folder / "index.html"
