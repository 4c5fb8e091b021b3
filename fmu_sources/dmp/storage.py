"""Save and load a learned DMP as a small, versioned JSON document (no pickle)."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np

from fmu_sources.dmp.model import DmpModel

FORMAT = "dmp-cosim/dmp"
VERSION = 1
_ARRAYS = ("start", "goal", "centers", "widths", "weights")
_SCALARS = ("tau", "k", "d", "alpha_s")


def to_dict(model: DmpModel) -> dict:
    """The JSON-ready document of ``model``."""
    doc = {"format": FORMAT, "version": VERSION}
    doc["formulation"] = model.formulation
    doc["canonical_clock"] = model.canonical_clock
    doc.update({name: getattr(model, name) for name in _SCALARS})
    doc.update({name: np.asarray(getattr(model, name)).tolist() for name in _ARRAYS})
    return doc


def from_dict(doc: dict) -> DmpModel:
    """A DmpModel from a document written by :func:`to_dict`; ValueError names what is wrong."""
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise ValueError(f"not a DMP document: 'format' must be {FORMAT!r}")
    if doc.get("version") != VERSION:
        raise ValueError(f"unsupported DMP document version {doc.get('version')!r}; this reads {VERSION}")
    missing = [k for k in ("formulation", "canonical_clock", *_SCALARS, *_ARRAYS) if k not in doc]
    if missing:
        raise ValueError(f"DMP document lacks {', '.join(missing)}")
    return DmpModel(
        formulation=doc["formulation"],
        canonical_clock=doc["canonical_clock"],
        **{name: float(doc[name]) for name in _SCALARS},
        **{name: np.array(doc[name], dtype=float) for name in _ARRAYS},
    )


def save(model: DmpModel, path: str | Path) -> None:
    """Write ``model`` to ``path`` atomically (a crash leaves the old file or none, never half)."""
    path = Path(path)
    text = json.dumps(to_dict(model), indent=1)
    fd, tmp = tempfile.mkstemp(dir=path.parent or ".", prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def load(path: str | Path) -> DmpModel:
    """Read a DMP written by :func:`save`."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"DMP file {str(path)!r} does not exist") from None
    except json.JSONDecodeError as err:
        raise ValueError(f"DMP file {str(path)!r} is not JSON: {err}") from None
    try:
        return from_dict(doc)
    except ValueError as err:
        raise ValueError(f"DMP file {str(path)!r}: {err}") from None
