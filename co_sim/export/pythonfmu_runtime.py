"""A work-around for pythonfmu 0.7.0's exit-time clean-up, which writes into freed memory.

A pythonfmu binary keeps a static ``std::shared_ptr<PyState>`` and resets it from an
``__attribute__((destructor))`` function. When the process exits, the C++ runtime destroys the
static first (its block is freed) and the destructor then decrements the use count inside the freed
block. That write into freed heap memory sometimes aborts a process after all its work is done
("corrupted double-linked list"). The library cannot be unloaded earlier: it has STB_GNU_UNIQUE
symbols, so ``dlclose`` keeps it loaded.

The binary exports the destructor's body, ``finalizePythonInterpreter`` (``pyState = nullptr``).
Calling it while the static is alive empties it, so both exit-time steps find nothing to do. In a
Python host the state owns no interpreter (the host's was already running), so this only frees
the object, and the next fmi2Instantiate creates a new one. So:

* :func:`release_runtime` runs when an :class:`~co_sim.simulation.fmu_instance.FmuInstance` is freed;
* :func:`release_loaded_runtimes` runs at interpreter exit (``atexit``, before the C++ exit
  handlers) for every FMU binary still loaded, however it was loaded: an instance never freed,
  fmpy's container (the system FMU) or fmpy's own ``simulate_fmu``.
"""

from __future__ import annotations

import atexit
import ctypes
import os
from pathlib import Path

#: the exported function of a pythonfmu binary that empties its static interpreter state
FINALIZE = "finalizePythonInterpreter"


def release_runtime(library: ctypes.CDLL) -> bool:
    """Empty the static interpreter state of the pythonfmu binary ``library``; False if it is not one."""
    finalize = getattr(library, FINALIZE, None)
    if finalize is None:
        return False
    finalize.restype = None
    finalize()
    return True


def loaded_fmu_binaries(maps: Path = Path("/proc/self/maps")) -> list[str]:
    """Paths of the FMU binaries (``.../binaries/linux64/*.so``) this process has loaded."""
    if not maps.exists():  # not Linux: nothing to do
        return []
    paths = set()
    for line in maps.read_text().splitlines():
        fields = line.split(maxsplit=5)
        if len(fields) == 6 and "/binaries/linux64/" in fields[5]:
            path = fields[5].removesuffix(" (deleted)")  # an unpacked FMU already cleaned up
            if path.endswith(".so"):
                paths.add(path)
    return sorted(paths)


def release_loaded_runtimes() -> int:
    """:func:`release_runtime` on every loaded FMU binary; returns how many were pythonfmu's.

    A loaded library is found again by its name (``RTLD_NOLOAD``: never loads one), even when its
    file has been deleted since.
    """
    released = 0
    for path in loaded_fmu_binaries():
        try:
            library = ctypes.CDLL(path, mode=os.RTLD_NOLOAD | os.RTLD_LAZY)
        except OSError:
            continue
        released += release_runtime(library)
    return released


atexit.register(release_loaded_runtimes)
