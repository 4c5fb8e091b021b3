"""The FMU build recipe behind ``dmp-cosim build``: pythonfmu's slave API, the project's own FMI layer.

For every FMU a tiny script is generated (``class Arm_panda(ArmSkin): robot_name = "panda"``: a
unique module and model name per FMU, so several load in one process) and pythonfmu packs it with
the packages ``fmu_sources`` and ``plant``, the robot's URDF (``resources/robots/<robot>.urdf``, so
the FMU does not need example-robot-data at run time) and its entry (``resources/robots/<robot>.json``:
controlled frame, locked joints, q_home, controller defaults; so the FMU of a robot made from any
URDF, :func:`plant.robots.robot_from_urdf`, runs where nothing registered it), a generated
``documentation/index.html`` and
the FMI cross-check files ``documentation/crosscheck/<model>_in.csv``, ``_ref.csv``, ``_ref.opt``
(:mod:`co_sim.export.crosscheck`; also unpacked beside the FMUs in ``crosscheck/<model>/``).
pythonfmu writes the modelDescription (completed by the skin: units, structure); its binary is then
replaced by the project's FMI layer (``co_sim/export/fmi_layer/layer.c`` with the standard's entry file
``fmi2_entry.c`` or ``fmi3_entry.c`` and the Python backend ``backend_python.c``, compiled here once
per build with the C compiler found: ``cc``, ``gcc`` or ``clang``), and the build writes what that
layer reads at fmi2Instantiate, ``resources/dmpcosim_fmi.txt``: the GUID, the slave's module and
class, the variable table (value reference, type, causality, variability, initial, name) and the Python
to embed in a host without one (libpython's path, its home, its version).

Only the platform that is built is listed: ``binaries/linux64`` (FMI 3.0, ``fmi_version=3``:
``binaries/x86_64-linux``, the layer's FMI 3.0 entry, the modelDescription made by
:mod:`co_sim.export.fmi3_description`, and ``array`` lines in ``dmpcosim_fmi.txt``). A stamp (hash of every bundled
file, of the C layer, of the pythonfmu version and of the Python environment) stored next to the
FMUs lets a rebuild skip what is up to date.

Non-Python hosts (Ecos, libcosim, any C/C++ master): the FMI layer loads the recorded libpython
itself (``RTLD_GLOBAL``) and initialises it once, and ``resources/dmpcosim_environment.json`` (the
builder's site-packages) is read by the generated script through
:mod:`fmu_sources.skins.environment`, which also checks the FMU's packages at instantiation: when
one is missing, fmi2Instantiate returns NULL with a message naming it. So an FMU runs in any host
on a machine with the Python environment it was built with. A statically linked Python (no shared
libpython) serves Python hosts only; a C host then gets a message, not a crash.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import pythonfmu
from pythonfmu import FmuBuilder

from co_sim.export.crosscheck import write_crosscheck
from co_sim.export.fmi3_description import fmi3_arrays, fmi3_model_description
from co_sim.export.fmu_docs import python_runtime, write_documentation
from co_sim.export.targets import PACKAGES, ROOT, FmuTarget, bundled_files, robot_json, robot_statement, targets
from co_sim.export.warm_up import warm_up
from fmu_sources.interface import catalogue
from fmu_sources.skins.environment import ENVIRONMENT_FILE, builder_environment
from plant.robots import urdf_path

DEFAULT_OUT = Path("build") / "fmus"
STAMP_FILE = "stamps.json"
#: held (fcntl.flock) by a build of the folder, so that two builds at once take turns
LOCK_FILE = ".build.lock"
EXPORT_SOURCES = Path(__file__).resolve().parent / "fmi_layer"
#: the FMI layer's entry file of each standard (the rest of the layer is shared)
ENTRY_FILES = {2: "fmi2_entry.c", 3: "fmi3_entry.c"}
#: the folder of the Linux x86-64 binary, by the standard's name for it
PLATFORM_FOLDERS = {2: "linux64", 3: "x86_64-linux"}
#: where each standard's FMUs of the Python flavour are built by default
DEFAULT_OUTS = {2: DEFAULT_OUT, 3: Path("build") / "fmi3" / "fmus"}
#: what fmu_sources.skins.export_adapter and the C layer read at fmi2Instantiate
FMI_CONFIG = "dmpcosim_fmi.txt"
#: folder of the FMI cross-check files, in the FMU's documentation/ and beside the FMUs
CROSSCHECK = "crosscheck"


def _stamp(target: FmuTarget, sources: Path = ROOT, fmi_version: int = 2) -> str:
    digest = hashlib.sha256()
    digest.update(f"fmi{fmi_version}".encode())
    digest.update(pythonfmu.__version__.encode())
    digest.update(target.script().encode())
    digest.update(json.dumps(builder_environment(), sort_keys=True).encode())  # an FMU is tied to its env
    extra = [urdf_path(target.robot_entry)] if target.robot_entry else []
    if target.robot_entry:
        digest.update(robot_json(target.robot_entry).encode())
    here = Path(__file__).resolve()
    writers = [
        here.with_name(name) for name in ("crosscheck.py", "fmu_docs.py", "fmi3_description.py")
    ]  # what writes files into the FMU
    for path in bundled_files(sources) + export_sources() + writers + extra:
        digest.update(str(path.relative_to(sources) if path.is_relative_to(sources) else path.name).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def build_fmus(
    out_dir: str | Path = DEFAULT_OUT,
    robots: tuple[str | catalogue.Robot, ...] | None = None,
    force: bool = False,
    progress=print,
    sources: Path = ROOT,
    fmi_version: int = 2,
) -> dict[str, Path]:
    """Build the FMUs for ``robots`` (catalogue names or entries made at run time, default: the
    catalogue's default robots) into ``out_dir``, skipping those whose stamp is current.
    ``sources``: the folder whose packages (``PACKAGES``) the FMUs bundle (default: this checkout).
    ``fmi_version``: 2 (FMI 2.0 Co-Simulation) or 3 (FMI 3.0 Co-Simulation, arrays for vectors).

    When it builds a robot's FMUs it states the robot's start posture, goal and controller
    (:func:`robot_statement`) through ``progress``.

    Returns {model name: FMU path}. A failed build leaves the previous FMU in place (the new one
    is written to a temporary name and moved over it only when complete). Builds into one folder
    are safe to run at once: each holds the folder's lock file (``fcntl.flock`` on ``.build.lock``)
    while it builds, so the second one waits and then finds the FMUs up to date (or, with
    ``force``, rebuilds them); a reader meanwhile always opens a complete FMU (``os.replace``).
    """
    if fmi_version not in ENTRY_FILES:
        raise ValueError(f"FMI version {fmi_version!r}: the FMUs are built for FMI 2 or 3")
    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        lock = (out_dir / LOCK_FILE).open("a")
    except OSError as err:
        raise ValueError(f"FMU folder {out_dir} is not writable: {err.strerror or err}") from None
    with lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes, also if this process dies
        return _build_locked(out_dir, robots, force, progress, Path(sources), fmi_version)


def _build_locked(out_dir: Path, robots, force: bool, progress, sources: Path, fmi_version: int) -> dict[str, Path]:
    """:func:`build_fmus` while holding the folder's lock."""
    stamps_path = out_dir / STAMP_FILE
    stamps = json.loads(stamps_path.read_text()) if stamps_path.is_file() else {}
    built: dict[str, Path] = {}
    stated: set[str] = set()
    warm: list = []  # the FMUs built now, whose cores are compiled into the cache at the end
    with tempfile.TemporaryDirectory(prefix="dmpcosim_layer_") as tmp:
        binary = None
        for target in targets(robots):
            fmu = out_dir / f"{target.model_name}.fmu"
            stamp = _stamp(target, sources, fmi_version)
            if not force and fmu.is_file() and stamps.get(target.model_name) == stamp:
                progress(f"up to date  {fmu}")
                built[target.model_name] = fmu
                continue
            progress(f"building    {fmu} ({'--force' if force else 'missing or out of date'})")
            if target.robot_entry and target.robot not in stated:
                stated.add(target.robot)
                progress(robot_statement(target.robot_entry))
            binary = binary or compile_export_layer(Path(tmp) / f"fmi{fmi_version}_python.so", fmi_version)
            _build_one(target, fmu, binary, sources, fmi_version)
            _unpack_crosscheck(fmu, out_dir / CROSSCHECK / target.model_name)
            stamps[target.model_name] = stamp
            _write_json_atomic(stamps_path, stamps)
            progress(f"built       {fmu}")
            built[target.model_name] = fmu
            warm.append((target.entry, target.robot_entry))
    if warm:
        warm_up(warm, progress)
    return built


def _build_one(target: FmuTarget, fmu: Path, binary: Path, sources: Path = ROOT, fmi_version: int = 2) -> None:
    with tempfile.TemporaryDirectory(prefix="dmpcosim_build_") as tmp:
        tmp = Path(tmp)
        script = tmp / "src" / target.script_file(sources)
        script.parent.mkdir()
        script.write_text(target.script())
        project = [sources / package for package in PACKAGES]
        if target.robot_entry:
            robots_dir = tmp / "robots"
            robots_dir.mkdir()
            shutil.copy2(urdf_path(target.robot_entry), robots_dir / f"{target.robot}.urdf")
            (robots_dir / f"{target.robot}.json").write_text(robot_json(target.robot_entry))
            project.append(robots_dir)
        environment = tmp / ENVIRONMENT_FILE
        environment.write_text(json.dumps(builder_environment(), indent=2))
        project.append(environment)
        docs = tmp / "documentation"
        entry = target.robot_entry
        robot = f"{robot_statement(entry)}. {entry.spec.description}." if entry else ""
        runtime = python_runtime(target.requires, PLATFORM_FOLDERS[fmi_version])
        write_documentation(target, script, docs, resources=tmp, robot=robot, runtime=runtime, fmi_version=fmi_version)
        write_crosscheck(target.model_name, docs / CROSSCHECK, target)  # documentation/crosscheck/<model>_*
        partial = fmu.with_name(fmu.name + ".partial")
        package_fmu(
            script, target.model_name, project, partial, binary, documentation=docs, runtime=runtime,
            fmi_version=fmi_version,
        )  # fmt: skip
        os.replace(partial, fmu)


def package_fmu(
    script: Path,
    model_name: str,
    project_files: list[Path],
    dest: Path,
    binary: Path,
    documentation: Path | None = None,
    runtime: str = "",
    fmi_version: int = 2,
) -> Path:
    """pythonfmu packs the slave script ``script`` (class ``model_name``) with ``project_files`` and
    writes its modelDescription; the FMI layer ``binary`` then replaces pythonfmu's binaries (``runtime``:
    what the FMU needs at run time, added to the modelDescription's description)."""
    with tempfile.TemporaryDirectory(prefix="dmpcosim_package_") as tmp:
        try:
            FmuBuilder.build_FMU(
                script,
                dest=Path(tmp),
                project_files=project_files,
                documentation_folder=documentation,
                canGetAndSetFMUstate=True,
                canSerializeFMUstate=True,
            )
        finally:
            if str(script.parent) in sys.path:
                sys.path.remove(str(script.parent))
        shutil.copy2(Path(tmp) / f"{model_name}.fmu", dest)
    install_export_layer(dest, model_name, script.stem, binary, runtime, fmi_version)
    return dest


def _unpack_crosscheck(fmu: Path, folder: Path) -> None:
    """The FMU's cross-check files also beside it: ``<out>/crosscheck/<model>/`` (the cross-check layout)."""
    folder.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(fmu) as z:
        for name in z.namelist():
            if name.startswith(f"documentation/{CROSSCHECK}/"):
                (folder / Path(name).name).write_bytes(z.read(name))


def c_compiler() -> str:
    """The C compiler the FMI layer is built with (``$CC``, ``cc``, ``gcc`` or ``clang``)."""
    for name in (os.environ.get("CC", ""), "cc", "gcc", "clang"):
        path = shutil.which(name) if name else None
        if path:
            return path
    raise ValueError(
        "dmp-cosim build needs a C compiler for the FMUs' FMI layer (co_sim/export/fmi_layer): install gcc or clang"
        " (Debian/Ubuntu: apt-get install gcc), or name one in $CC"
    )


def export_sources() -> list[Path]:
    return sorted(EXPORT_SOURCES.glob("*.[ch]"))


def compile_export_layer(out: Path, fmi_version: int = 2) -> Path:
    """Compile the FMI layer of FMI ``fmi_version`` (2 or 3) with its Python backend
    (``co_sim/export/fmi_layer/layer.c``, ``fmi<version>_entry.c``, ``backend_python.c``) into the shared
    library ``out`` (Linux x86-64)."""
    sources = [str(EXPORT_SOURCES / name) for name in ("layer.c", ENTRY_FILES[fmi_version], "backend_python.c")]
    command = [
        c_compiler(), "-O2", "-shared", "-fPIC", "-fvisibility=hidden", "-std=c11", "-Wall", "-Wextra",
        "-Wno-format-truncation", "-o", str(out), *sources, "-ldl", "-lpthread", "-lm",
    ]  # fmt: skip
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"compiling the FMI layer failed ({' '.join(command)}):\n{done.stderr.strip()}")
    return out


def fmi_config(model_description: bytes, model_name: str, module: str) -> str:
    """The text of ``resources/dmpcosim_fmi.txt`` for an FMU with this modelDescription."""
    root = ElementTree.fromstring(model_description)
    env = builder_environment()
    lines = [
        "dmpcosim-fmi 1",
        f"guid {root.get('guid')}",
        f"module {module}",
        f"class {model_name}",
        f"libpython {env['libpython']}",
        f"python_home {sys.base_prefix}",
        f"python_version {env['python']}",
    ]
    variables = root.find("ModelVariables")
    rows = []
    for sv in variables:
        kind = next(child.tag for child in sv if child.tag in ("Real", "Integer", "Boolean", "String", "Enumeration"))
        causality = sv.get("causality", "local")
        variability = sv.get("variability", "continuous" if kind == "Real" else "discrete")
        initial = sv.get("initial") or _default_initial(causality, variability)
        code = {"calculatedParameter": "c", "independent": "n"}.get(causality, causality[0])
        rows.append(
            f"{int(sv.get('valueReference'))} {'I' if kind == 'Enumeration' else kind[0]} {code} "
            f"{'k' if variability == 'constant' else variability[0]} {initial[0] if initial else 'n'} {sv.get('name')}"
        )
    size = max((int(r.split()[0]) for r in rows), default=-1) + 1
    arrays = [f"array {first} {count}" for first, count in fmi3_arrays(model_description)]
    return "\n".join(lines + [f"variables {size}"] + rows + arrays) + "\n"


def _default_initial(causality: str, variability: str) -> str:
    """FMI 2.0 Table 'initial' defaults (sec. 2.2.7) for the cases pythonfmu leaves implicit."""
    if variability == "constant" or causality == "parameter":
        return "exact"
    if causality in ("output", "local"):
        return "calculated"
    return ""  # input, independent: no initial


def append_description(model_description: bytes, text: str) -> bytes:
    """The modelDescription with ``text`` appended to the fmiModelDescription's description attribute."""
    from xml.sax.saxutils import quoteattr

    head, sep, rest = model_description.partition(b' description="')
    if not sep or head.rfind(b"<fmiModelDescription") < 0:
        return model_description.replace(b"<fmiModelDescription ", b"<fmiModelDescription description=" +
                                         quoteattr(text).encode() + b" ", 1)  # fmt: skip
    value, _, tail = rest.partition(b'"')
    joined = quoteattr(text).encode()[1:-1]
    return head + sep + value + (b" " if value else b"") + joined + b'"' + tail


def install_export_layer(
    fmu: Path, model_name: str, module: str, binary: Path, runtime: str = "", fmi_version: int = 2
) -> None:
    """Put the FMI layer in place of pythonfmu's binaries and write its configuration into the FMU; ``runtime``
    is appended to the modelDescription's description. ``fmi_version`` 3: the binary is the layer's FMI 3.0
    entry, the modelDescription FMI 3.0's (:mod:`co_sim.export.fmi3_description`)."""
    member = f"binaries/{PLATFORM_FOLDERS[fmi_version]}/{model_name}.so"
    with zipfile.ZipFile(fmu) as z:
        entries = [
            (info, z.read(info.filename))
            for info in z.infolist()
            if not info.filename.startswith("binaries/") and info.filename != "resources/slavemodule.txt"
        ]
        description = z.read("modelDescription.xml")
    description = description.replace(
        b'generationTool="PythonFMU', b'generationTool="dmp-cosim FMI layer over the slave API of PythonFMU', 1
    )
    if runtime:
        description = append_description(description, runtime)
    config = fmi_config(description, model_name, module)
    if fmi_version == 3:
        description = fmi3_model_description(description)
    rewritten = fmu.with_name(fmu.name + ".layer")
    with zipfile.ZipFile(rewritten, "w", zipfile.ZIP_DEFLATED) as z:
        for info, data in entries:
            z.writestr(info, description if info.filename == "modelDescription.xml" else data)
        z.writestr(f"resources/{FMI_CONFIG}", config)
        z.write(binary, member)
    os.replace(rewritten, fmu)


def _write_json_atomic(path: Path, doc: dict) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=2, sort_keys=True))
    os.replace(tmp, path)
