"""A run's output folder, written as a set: complete, or marked incomplete.

Every file of a run is written first into a hidden staging folder inside the output folder
(``.partial-XXXXXXXX``, made when the run starts: so an unwritable folder is found before any
work). When the run has finished, :meth:`OutputSet.commit` moves the files into place (one
``os.replace`` each), removes the files that the previous run of this folder wrote and this one
did not (they are listed in ``.outputs``) and records the new list. While it moves them, the folder
holds the marker file ``INCOMPLETE``. So a run that fails or is interrupted (Ctrl-C) leaves the
previous outputs as they were (its staging folder is removed), and the folder never mixes the
files of two runs without saying so. Only files this module wrote are ever removed.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

#: present while a set of outputs is being moved into place (left behind only if that was interrupted)
MARKER = "INCOMPLETE"
#: the files of the last complete set, relative to the folder (JSON list)
MANIFEST = ".outputs"
STAGING_PREFIX = ".partial-"


class OutputSet:
    """``with OutputSet(folder) as out:`` write every file at ``out.path(name)``; on leaving the block
    the files replace the previous set (:meth:`commit`), or, on an exception, are discarded."""

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            self.staging = Path(tempfile.mkdtemp(prefix=STAGING_PREFIX, dir=self.folder))
        except OSError as err:
            raise ValueError(f"results folder {self.folder} is not writable: {err.strerror or err}") from None
        self.written: list[Path] = []

    def path(self, name: str) -> Path:
        """Where to write the output ``name`` (a path relative to the folder) during the run."""
        path = self.staging / name
        path.parent.mkdir(parents=True, exist_ok=True)
        return path

    def commit(self) -> list[Path]:
        """Move the staged files into the folder, drop the previous set's others; the final paths."""
        names = sorted(p.relative_to(self.staging).as_posix() for p in self.staging.rglob("*") if p.is_file())
        marker = self.folder / MARKER
        marker.write_text(
            "dmp-cosim was moving a new set of outputs into this folder and was interrupted:"
            " its files are a mix of two runs. Run again.\n"
        )
        for name in sorted(set(self.previous()) - set(names)):
            (self.folder / name).unlink(missing_ok=True)
        for name in names:
            target = self.folder / name
            target.parent.mkdir(parents=True, exist_ok=True)
            os.replace(self.staging / name, target)
        manifest = self.folder / MANIFEST
        tmp = manifest.with_name(manifest.name + ".partial")
        tmp.write_text(json.dumps(names, indent=0) + "\n")
        os.replace(tmp, manifest)
        shutil.rmtree(self.staging, ignore_errors=True)
        marker.unlink()
        self.written = [self.folder / name for name in names]
        return self.written

    def discard(self) -> None:
        """Remove the staged files: the folder keeps its previous set."""
        shutil.rmtree(self.staging, ignore_errors=True)

    def previous(self) -> list[str]:
        """The files of the folder's last complete set (empty when there is none)."""
        try:
            names = json.loads((self.folder / MANIFEST).read_text())
        except (OSError, ValueError):
            return []
        return [n for n in names if isinstance(n, str) and ".." not in Path(n).parts and not Path(n).is_absolute()]

    def __enter__(self) -> OutputSet:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.discard()
