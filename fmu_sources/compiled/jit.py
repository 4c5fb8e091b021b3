"""Compiling the hot cores with numba, once per machine: ``@jit`` and its on-disk cache.

``@jit`` is ``numba.njit`` with a cache that any copy of these sources finds: an FMU's sources are
unpacked into a new folder at every instantiation, where numba's own cache (``__pycache__`` next to
the file, or a folder named after the file's path) would never be found again. Here the cache
folder is named after the *content* of the kernel sources instead:

    <cache root>/<module>-<sha256 of every .py file of fmu_sources/compiled, 16 hex digits>/

so the first ``dmp-cosim build`` (or the first instantiation anywhere) compiles and writes it, and
every later process on the machine (fmpy, Ecos, libcosim, a Dask worker, the in-process runner)
loads it. Numba checks each entry itself: its version, the function's bytecode, the signature and
the CPU; a mismatch (a stale entry) compiles again and rewrites it.

The cache root is ``$DMP_COSIM_CACHE`` if set, else ``$XDG_CACHE_HOME/dmp-cosim/numba`` (default
``~/.cache``). A root that cannot be written leaves the functions uncached: they compile in each
process, which costs time but never fails. Without numba (or with ``NUMBA_DISABLE_JIT=1``) the
functions run as plain Python: the same numbers, much slower.

Kernels compiled here call only other kernels of this package (numba's cache does not follow a
call into another file; the folder hash above covers this package's files only).
"""

from __future__ import annotations

import hashlib
import inspect
import os
import sys
from collections.abc import Callable
from functools import cache
from pathlib import Path

try:
    import numba
    from numba.core.caching import CompileResultCacheImpl, FunctionCache, _CacheLocator
except ImportError:  # pragma: no cover - numba is a dependency; a host without it runs plain Python
    numba = None

#: the folder whose sources the cache folders are named after
KERNELS = Path(__file__).resolve().parent


def cache_root() -> Path:
    """$DMP_COSIM_CACHE, else $XDG_CACHE_HOME/dmp-cosim/numba (``~/.cache`` without XDG_CACHE_HOME)."""
    explicit = os.environ.get("DMP_COSIM_CACHE")
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "dmp-cosim" / "numba"


@cache
def sources_digest(folder: Path = KERNELS) -> str:
    """sha256 of the names and contents of every .py file in ``folder`` (16 hex digits)."""
    digest = hashlib.sha256()
    for path in sorted(folder.glob("*.py")):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


#: {name: module} of every module of this copy of the package that defines a kernel (filled by
#: :func:`jit` as each imports): what numba's cache loading looks up by name (_ContentCache)
_KERNEL_MODULES: dict[str, object] = {}

if numba is not None:

    class _ContentLocator(_CacheLocator):
        """Numba cache locator: the folder of :func:`cache_root` named after the kernels' content."""

        def __init__(self, py_func, py_file: str) -> None:
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            folder = Path(py_file).resolve().parent
            module = Path(py_file).stem
            self._path = str(cache_root() / f"{module}-{sources_digest(folder)}")

        def get_cache_path(self) -> str:
            return self._path

        def get_source_stamp(self) -> str:
            return sources_digest(Path(self._py_file).resolve().parent)

        def get_disambiguator(self) -> str:
            return str(self._lineno)

        @classmethod
        def from_function(cls, py_func, py_file):
            self = cls(py_func, py_file)
            try:
                self.ensure_cache_path()
            except OSError:
                return None
            return self

    class _ContentCacheImpl(CompileResultCacheImpl):
        _locator_classes = [_ContentLocator]

    class _ContentCache(FunctionCache):
        """Numba's function cache in the content-named folder; an entry that cannot be read (corrupt,
        truncated, of another numba) or written (disk full, folder gone) means compiling, never an error."""

        _impl_class = _ContentCacheImpl

        def load_overload(self, sig, target_context):
            """The cached overload. numba rebuilds a kernel's environment from ``sys.modules`` by the
            name of the module it was compiled in (importing it when missing): this copy's kernel
            modules are put there meanwhile, so an FMU's kernels bind to the FMU's own copy of the
            package, never to another in the process (an FMU leaves no module of its packages in
            sys.modules: co_sim.export.targets.ISOLATED_IMPORT)."""
            saved = {name: sys.modules.get(name) for name in _KERNEL_MODULES}
            sys.modules.update(_KERNEL_MODULES)
            try:
                return super().load_overload(sig, target_context)
            except Exception:  # whatever a broken cache file raises, compile instead
                return None
            finally:
                for name, module in saved.items():
                    if module is None:
                        sys.modules.pop(name, None)
                    else:
                        sys.modules[name] = module

        def save_overload(self, sig, data):
            try:
                super().save_overload(sig, data)
            except Exception:  # the compiled function works without its cache entry
                pass


def jit(fn: Callable) -> Callable:
    """``numba.njit`` ``fn`` with the content-named cache of this module (module docstring).

    Compiled lazily at the first call for its argument types (from the cache when it holds them).
    When no cache folder can be written the function is compiled in every process; without numba
    it is ``fn`` itself.
    """
    if numba is None:
        return fn
    dispatcher = numba.njit(fn)
    if not isinstance(dispatcher, numba.core.registry.CPUDispatcher):  # NUMBA_DISABLE_JIT=1: fn itself
        return dispatcher
    try:
        dispatcher._cache = _ContentCache(dispatcher.py_func)  # what Dispatcher.enable_caching() does
        if fn.__module__ in sys.modules:  # being imported now: this copy's module
            _KERNEL_MODULES[fn.__module__] = sys.modules[fn.__module__]
    except RuntimeError:  # no locator: the cache root cannot be written; compile in this process
        pass
    return dispatcher


def is_compiled(fn: Callable) -> bool:
    """Whether ``fn`` runs compiled (numba present and not disabled)."""
    return numba is not None and hasattr(fn, "py_func") and not inspect.isfunction(fn)
