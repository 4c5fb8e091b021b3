"""Compile C cores of the standalone FMUs into a shared library for ctypes, for the tests.

The same flags as the FMU build's (no -ffast-math, no contraction into fused multiply-adds), so a
test sees the numbers the FMU computes.
"""

from __future__ import annotations

import ctypes
import hashlib
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
NATIVE = ROOT / "fmu_sources" / "native"
FLAGS = ["-O2", "-std=c99", "-fPIC", "-shared", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror"]
_CACHE = Path(tempfile.gettempdir()) / "dmpcosim_native_tests"


def compile_library(
    sources: list[Path], includes: list[Path] = (), defines: dict[str, str] | None = None
) -> ctypes.CDLL:
    """``sources`` (plus fmu_sources/native/native.c) built into a shared library and loaded.

    The library is cached under the temporary folder by the hash of its sources and flags.
    """
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        raise RuntimeError("the native tests need a C compiler (cc or gcc)")
    sources = [Path(s) for s in sources] + [NATIVE / "native.c"]
    includes = [NATIVE, *map(Path, includes)]
    flags = FLAGS + [f"-I{i}" for i in includes] + [f"-D{k}={v}" for k, v in (defines or {}).items()]
    digest = hashlib.sha256(" ".join(flags).encode())
    for path in sorted({*sources, *(p for i in includes for p in Path(i).glob("*.h"))}):
        digest.update(path.read_bytes())
    _CACHE.mkdir(exist_ok=True)
    out = _CACHE / f"{digest.hexdigest()[:20]}.so"
    if not out.is_file():
        partial = out.with_suffix(".partial")
        done = subprocess.run(
            [compiler, *flags, "-o", str(partial), *map(str, sources), "-lm"], capture_output=True, text=True
        )
        if done.returncode != 0:
            raise RuntimeError(f"compiling {[s.name for s in sources]} failed:\n{done.stderr}")
        partial.replace(out)
    return ctypes.CDLL(str(out))


def pointer(array: np.ndarray):
    """A ``double *`` to a C-contiguous float64 array (no copy)."""
    assert array.dtype == np.float64 and array.flags.c_contiguous
    return array.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
