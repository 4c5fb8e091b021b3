"""The result table of a sweep: one row per case, written as CSV and JSON (atomically) and read back.

No wall-clock value in a row, so the same spec run twice gives identical files; floats are written
exactly (the shortest text that reads back to the same float).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from pathlib import Path

from co_sim.sweep.plan import Plan
from co_sim.sweep.spec import METRICS


def table_rows(plan: Plan, results: dict[int, dict]) -> list[dict]:
    """One row per case, sorted by case id: ids, axis values, status, metrics, error (nothing timed)."""
    rows = []
    for case in sorted(plan.cases, key=lambda c: c.case):
        result = results[case.case]
        row = {"case": case.case, "point": case.point, "scheme": case.scheme}
        row.update(zip(plan.spec.axis_keys, case.values))
        row["status"] = result["status"]
        row.update({m: result["metrics"].get(m) for m in METRICS})
        row["error"] = result["error"]
        rows.append(row)
    return rows


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)  # the shortest text that reads back to the same float
    if isinstance(value, (list, tuple)):
        return json.dumps(list(value))
    return str(value)


def _atomic_write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".partial")
    tmp.write_text(text)
    os.replace(tmp, path)
    return path


def _json_safe(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value


def write_table(rows: list[dict], columns: list[str], path: Path) -> Path:
    """The table as CSV (floats written exactly; empty cells for missing values), atomically."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        writer.writerow([_cell(row.get(c)) for c in columns])
    return _atomic_write(path, buffer.getvalue())


def read_table(path: str | Path) -> list[dict]:
    """Rows of a ``cases.csv``: numbers as floats (ids as ints), empty cells as None."""
    rows = []
    with Path(path).open(newline="") as f:
        for raw in csv.DictReader(f):
            row: dict = {}
            for key, text in raw.items():
                if key in ("case", "point"):
                    row[key] = int(text)
                elif text == "":
                    row[key] = None
                elif key in ("scheme", "status", "error"):
                    row[key] = text
                else:
                    try:
                        row[key] = json.loads(text) if text.startswith("[") else float(text)
                    except ValueError:
                        row[key] = text
            rows.append(row)
    return rows
