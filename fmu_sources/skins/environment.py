"""The FMU's Python environment, found again in any host and checked at instantiation.

An FMU's Python code runs in whatever interpreter the host process has. In a Python host (fmpy in
the builder's virtual environment) that is the builder's environment; in a C/C++ host (Ecos,
libcosim, a container FMU) it is the interpreter the FMI layer embeds (co_sim/export/fmi_layer: the
builder's libpython, loaded with global symbols), which knows only the base installation of
Python: not the virtual environment where numpy, scipy and Pinocchio were installed. So, before
the FMU imports anything beyond the standard library, :func:`prepare` (called by the generated
FMU script):

1. adds the builder's site-packages (``resources/dmpcosim_environment.json``, written at build
   time) to ``sys.path`` right after the FMU's resources, with their ``.pth`` files;
2. imports the packages the FMU needs; every one that fails is named in the returned message, by
   its pip name, with the interpreter that tried and the one command that installs them all (the
   versions the build had).

Only standard-library modules, so that the check itself cannot fail for a missing package.

When something is missing the generated script raises ImportError with the message, and
fmi2Instantiate logs it (and writes it to stderr) and returns NULL.
"""

from __future__ import annotations

import importlib
import json
import os
import site
import sys
import sysconfig

ENVIRONMENT_FILE = "dmpcosim_environment.json"
#: import name -> pip name of the packages an FMU of the Python flavour may import
PIP_NAMES = {"numpy": "numpy", "scipy": "scipy", "numba": "numba", "pinocchio": "pin"}


def pinned_packages() -> dict[str, str]:
    """{import name: ``pip name==version``} of :data:`PIP_NAMES` as installed here (the build)."""
    from importlib import metadata

    pinned = {}
    for name, pip in PIP_NAMES.items():
        try:
            pinned[name] = f"{pip}=={metadata.version(pip)}"
        except metadata.PackageNotFoundError:
            pinned[name] = pip
    return pinned


def builder_environment() -> dict:
    """What the build records: the Python version, executable, site-packages and libpython."""
    paths = sysconfig.get_paths()
    site_packages = []
    for path in [paths["purelib"], paths["platlib"], *site.getsitepackages()]:
        if path not in site_packages and os.path.isdir(path):
            site_packages.append(path)
    return {
        "python": f"{sys.version_info.major}.{sys.version_info.minor}",
        "executable": sys.executable,
        "site_packages": site_packages,
        "libpython": shared_libpython() or "",
        "packages": pinned_packages(),
    }


def shared_libpython() -> str | None:
    """Path of this interpreter's shared libpython, or None for a statically linked Python."""
    if not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        return None
    name = sysconfig.get_config_var("INSTSONAME") or sysconfig.get_config_var("LDLIBRARY")
    path = os.path.join(sysconfig.get_config_var("LIBDIR") or "", name or "")
    return path if name and os.path.isfile(path) else None


def _read_environment(resources: str) -> dict:
    try:
        with open(os.path.join(resources, ENVIRONMENT_FILE), encoding="utf-8") as f:
            doc = json.load(f)
        return doc if isinstance(doc, dict) else {}
    except (OSError, ValueError):
        return {}


def _add_site_packages(resources: str, site_packages: list) -> None:
    """Add the missing site-packages (and what their .pth files add) right after ``resources``."""
    before = list(sys.path)
    for path in site_packages:
        if isinstance(path, str) and path not in sys.path and os.path.isdir(path):
            site.addsitedir(path)
    added = [p for p in sys.path if p not in before]
    if not added:
        return
    for p in added:
        sys.path.remove(p)
    where = sys.path.index(resources) + 1 if resources in sys.path else 0
    sys.path[where:where] = added


def prepare(script_file: str, model: str, requires: tuple[str, ...]) -> str:
    """Make the FMU's packages importable; '' when all of ``requires`` import, else one message naming
    every missing package by its pip name, the interpreter that tried, and the command that installs them."""
    resources = os.path.dirname(os.path.abspath(script_file))
    try:
        env = _read_environment(resources)
        _add_site_packages(resources, env.get("site_packages", []))
        missing = {}
        for name in requires:
            try:
                importlib.import_module(name)
            except Exception as err:  # ImportError, or a broken build of the package
                missing[name] = f"{type(err).__name__}: {err}"
        if missing:
            return missing_message(model, missing, env)
    except Exception as err:  # never let the check itself fail the instantiation
        return f"dmp-cosim FMU {model}: the environment check failed: {type(err).__name__}: {err}"
    return ""


def running_interpreter() -> tuple[str, str]:
    """(what runs this code, its python executable): ``CPython 3.11.7 at <prefix>`` and the prefix's
    ``bin/python3.11``. In a C host the interpreter is embedded, and ``sys.executable`` is only a
    guess from PATH, so the prefix is what is named."""
    version = f"{sys.version_info.major}.{sys.version_info.minor}"
    python = os.path.join(sys.prefix, "bin", f"python{version}")
    if not os.path.isfile(python):
        python = sys.executable or python
    implementation = "CPython" if sys.implementation.name == "cpython" else sys.implementation.name
    return f"{implementation} {sys.version.split()[0]} at {sys.prefix}", python


def missing_message(model: str, missing: dict[str, str], env: dict) -> str:
    """One message for every missing package (``missing``: import name -> the import's error)."""
    pinned = env.get("packages") or {}
    pips = [pinned.get(name, PIP_NAMES.get(name, name)) for name in missing]
    names = ", ".join(
        pip.split("==")[0] + (f" (import {name})" if pip.split("==")[0] != name else "")
        for name, pip in zip(missing, pips)
    )
    running, python = running_interpreter()
    built = env.get("python", "")
    mismatch = (
        f"; the FMU was built with Python {built}"
        if built and built != f"{sys.version_info.major}.{sys.version_info.minor}"
        else ""
    )
    errors = "; ".join(f"{name}: {error}" for name, error in missing.items())
    return (
        f"dmp-cosim FMU {model} needs the Python packages {names}, missing from the interpreter this host runs "
        f"({running}{mismatch}). Install them with: {python} -m pip install {' '.join(pips)} "
        f"(or run the FMU in the Python environment it was built in, {env.get('executable', 'unknown')}). "
        f"Searched {os.pathsep.join(sys.path)}. {errors}"
    )
