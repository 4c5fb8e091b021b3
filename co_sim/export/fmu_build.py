"""The FMU build recipe behind ``dmp-cosim build``: pythonfmu's slave API, the project's own FMI layer.

For every FMU a tiny script is generated (``class Arm_panda(ArmSlave): robot_name = "panda"``: a
unique module and model name per FMU, so several load in one process) and pythonfmu packs it with
the packages ``fmu_sources`` and ``plant``, the robot's URDF (``resources/robots/<robot>.urdf``, so
the FMU does not need example-robot-data at run time) and its entry (``resources/robots/<robot>.json``:
controlled frame, locked joints, q_home, controller defaults; so the FMU of a robot made from any
URDF, :func:`plant.robots.robot_from_urdf`, runs where nothing registered it), a generated
``documentation/index.html`` and
the FMI cross-check files ``documentation/crosscheck/<model>_in.csv``, ``_ref.csv``, ``_ref.opt``
(:mod:`co_sim.export.crosscheck`; also unpacked beside the FMUs in ``crosscheck/<model>/``).
pythonfmu writes the modelDescription (completed by the skin: units, structure); its binary is then
replaced by the project's FMI 2.0 layer (``co_sim/export/fmi_layer/fmi2_layer.c`` with the Python backend
``backend_python.c``, compiled here once
per build with the C compiler found: ``cc``, ``gcc`` or ``clang``), and the build writes what that
layer reads at fmi2Instantiate, ``resources/dmpcosim_fmi.txt``: the GUID, the slave's module and
class, the variable table (value reference, type, causality, variability, initial, name) and the Python
to embed in a host without one (libpython's path, its home, its version).

Only the platform that is built is listed: ``binaries/linux64``. A stamp (hash of every bundled
file, of the C layer, of the pythonfmu version and of the Python environment) stored next to the
FMUs lets a rebuild skip what is up to date.

Non-Python hosts (Ecos, libcosim, any C/C++ master): the FMI layer loads the recorded libpython
itself (``RTLD_GLOBAL``) and initialises it once, and ``resources/dmpcosim_environment.json`` (the
builder's site-packages) is read by the generated script through
:mod:`fmu_sources.slaves.environment`, which also checks the FMU's packages at instantiation: when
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
from dataclasses import dataclass, field
from pathlib import Path
from xml.etree import ElementTree

import pythonfmu
from pythonfmu import FmuBuilder

from co_sim.export.crosscheck import write_crosscheck
from co_sim.export.fmu_docs import python_runtime, write_documentation
from co_sim.export.warm_up import warm_up
from fmu_sources import catalogue
from fmu_sources.slaves.environment import ENVIRONMENT_FILE, builder_environment
from plant.robots import urdf_path

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_OUT = Path("build") / "fmus"
PACKAGES = ("fmu_sources", "plant")
STAMP_FILE = "stamps.json"
#: held (fcntl.flock) by a build of the folder, so that two builds at once take turns
LOCK_FILE = ".build.lock"
EXPORT_SOURCES = Path(__file__).resolve().parent / "fmi_layer"
#: what fmu_sources.slaves.export_adapter and the C layer read at fmi2Instantiate
FMI_CONFIG = "dmpcosim_fmi.txt"
#: folder of the FMI cross-check files, in the FMU's documentation/ and beside the FMUs
CROSSCHECK = "crosscheck"


def project_metadata() -> dict[str, str]:
    """``author``, ``license`` and ``version`` of dmp-cosim: its pyproject.toml, the one place they are written.

    Read from the source tree's pyproject.toml (the tree the FMUs bundle), else from the installed
    package's metadata (importlib.metadata). Every FMU's modelDescription carries these three.
    """
    import tomllib
    from importlib import metadata

    pyproject = ROOT / "pyproject.toml"
    if pyproject.is_file():
        project = tomllib.loads(pyproject.read_text())["project"]
        license_ = project["license"]
        authors = ", ".join(a["name"] for a in project.get("authors", ()) if "name" in a)
        return {
            "author": authors or project["name"],
            "license": license_["text"] if isinstance(license_, dict) else str(license_),
            "version": project["version"],
        }
    info = metadata.metadata("dmp-cosim")
    return {"author": info.get("Author") or info["Name"], "license": info["License"], "version": info["Version"]}


@dataclass(frozen=True)
class FmuTarget:
    """One FMU to build: its model name, the slave class it specialises and its robot (a catalogue entry)."""

    model_name: str
    module: str  # where the slave base class lives
    base_class: str
    robot: str = ""
    #: Python packages the FMU imports beyond the standard library, checked at instantiation
    requires: tuple[str, ...] = ("numpy",)
    #: the robot's entry (a catalogue one, or one made at run time), None for a robot-independent FMU
    robot_entry: catalogue.Robot | None = field(default=None, compare=False)
    #: the catalogue's entry of the FMU (its core class)
    entry: catalogue.Fmu | None = field(default=None, compare=False)

    @classmethod
    def of(cls, entry: catalogue.Fmu, robot_entry: catalogue.Robot | None = None) -> FmuTarget:
        return cls(
            entry.model_name, entry.slave_module, entry.slave_name, entry.robot, entry.requires, robot_entry, entry
        )

    @property
    def script_name(self) -> str:
        """The slave script's file name for the bundled sources of this checkout (:meth:`script_file`)."""
        return self.script_file(ROOT)

    def script_file(self, sources: Path) -> str:
        """The slave script's file name: its module name is unique to the model and to the bundled
        sources under ``sources`` (:func:`bundle_id`), so FMUs of different kinds or builds never
        share a module in one process."""
        return f"dmpcosim_{self.model_name.lower()}_{bundle_id(sources)}.py"

    def script(self) -> str:
        """The slave script: it imports the FMU's own copy of the bundled packages apart from any
        other copy in the process (:data:`ISOLATED_IMPORT`)."""
        robot = f'        robot_name = "{self.robot}"\n' if self.robot else ""
        imports = (
            "from fmu_sources.slaves.environment import prepare\n"
            "# In any host: find the builder's Python environment again and check the packages this FMU\n"
            "# needs; when one is missing, fmi2Instantiate fails with this message (naming the package).\n"
            f'_PROBLEM = prepare(__file__, "{self.model_name}", {self.requires!r})\n'
            "if _PROBLEM:\n"
            "    raise ImportError(_PROBLEM)\n"
            f"from {self.module} import {self.base_class}\n"
            "from fmu_sources.slaves.export_adapter import instantiate as dmpcosim_instantiate\n"
        )
        body = "".join(f"    {line}\n" for line in imports.splitlines())
        return (
            f'"""FMU {self.model_name} of dmp-cosim (generated by dmp-cosim build; edit {self.module})."""\n\n'
            + ISOLATED_IMPORT.format(packages=PACKAGES, body=body)
            + f"\n\nclass {self.model_name}({self.base_class}):\n"
            f"    __doc__ = {self.base_class}.__doc__\n{robot.replace('        ', '    ')}"
            + "".join(f"    {key} = {value!r}\n" for key, value in project_metadata().items())
        )


#: The start of every slave script: its imports, made apart from other FMUs in the process (a
#: notebook, a master with several FMUs, two builds of one FMU). Inside an FMU (the packages beside
#: the script) the modules of ``packages`` already in sys.modules (another FMU's, or the host's
#: own) are set aside, this FMU's are imported from its folder (its objects keep them through their
#: globals), and the others are put back. The C layer calls the script's ``dmpcosim_instantiate``.
#: At build time (no packages beside the script) the imports are plain.
ISOLATED_IMPORT = """import os as _os
import sys as _sys

_HERE = _os.path.dirname(_os.path.abspath(__file__))
_PACKAGES = {packages!r}
_INSIDE = all(_os.path.isdir(_os.path.join(_HERE, name)) for name in _PACKAGES)


def _ours(name):
    return name.split(".")[0] in _PACKAGES


_others = {{name: module for name, module in _sys.modules.items() if _ours(name)}} if _INSIDE else {{}}
for _name in _others:
    del _sys.modules[_name]
if _INSIDE:
    import importlib as _importlib

    _sys.path.insert(0, _HERE)
    _importlib.invalidate_caches()
try:
{body}finally:
    if _INSIDE:
        _sys.path.remove(_HERE)
        for _name in [name for name in _sys.modules if _ours(name)]:
            del _sys.modules[_name]
        _sys.modules.update(_others)
"""


def bundle_id(sources: Path | None = None) -> str:
    """12 hex digits of sha256 over the bundled packages' files (names and contents) under
    ``sources`` (default: this checkout): the identity of the Python code an FMU carries."""
    root = sources or ROOT
    digest = hashlib.sha256()
    for path in _bundled_files(root):
        digest.update(str(path.relative_to(root)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:12]


def targets(robots: tuple[str | catalogue.Robot, ...] | None = None) -> list[FmuTarget]:
    """The FMUs for ``robots`` (catalogue names or entries made at run time; default: the catalogue's
    :data:`~fmu_sources.catalogue.DEFAULT_ROBOTS`): CoupledDmp, Disturbance and GoalStep, and a controller and
    an arm per robot; ValueError on an unknown robot name."""
    given = catalogue.DEFAULT_ROBOTS if robots is None else tuple(robots)
    entries = {r.name: r for r in given if isinstance(r, catalogue.Robot)}
    return [
        FmuTarget.of(fmu, (entries.get(fmu.robot) or catalogue.robot(fmu.robot)) if fmu.robot else None)
        for fmu in catalogue.fmus(given)
    ]


def build_robots(
    robots: list[str] | tuple[str, ...] | None, ee_frame: str | None = None, name: str | None = None
) -> tuple[str | catalogue.Robot, ...] | None:
    """What ``dmp-cosim build --robot ... [--ee-frame FRAME] [--name NAME]`` builds: each item a
    catalogue name, or the path of a URDF file (a name ending in ``.urdf``; at most one), which with
    the controlled frame ``ee_frame`` becomes a robot named ``name`` (default: the file's stem,
    :func:`plant.robots.robot_from_urdf`). None: the default robots. ValueError naming what is wrong."""
    from plant.robots import robot_from_urdf

    urdfs = [item for item in robots or () if item.endswith(".urdf")]
    if len(urdfs) > 1:
        raise ValueError(f"one URDF file per build (--ee-frame names its frame), got {', '.join(urdfs)}")
    if not urdfs and (ee_frame is not None or name is not None):
        raise ValueError("--ee-frame and --name go with --robot path/to/robot.urdf, and no URDF file is given")
    if urdfs and ee_frame is None:
        raise ValueError(f"--robot {urdfs[0]} needs --ee-frame FRAME: the frame whose origin is the controlled point")
    if not robots:
        return None
    return tuple(
        robot_from_urdf(item, ee_frame, name) if item.endswith(".urdf") else catalogue.robot(item).name
        for item in robots
    )


def robot_listing() -> str:
    """What ``dmp-cosim build --list`` prints: every robot that can be built (name, joints,
    controlled frame, source, start posture, goal, controller) and the FMUs."""
    lines = ["robots (dmp-cosim build --robot NAME; * = built by a plain dmp-cosim build):"]
    for entry in catalogue.ROBOTS.values():
        spec = entry.spec
        source = f"example-robot-data {spec.urdf}" if spec.from_example_robot_data else f"plant/urdf/{spec.urdf}"
        mark = "*" if entry.name in catalogue.DEFAULT_ROBOTS else " "
        lines += [f"{mark} {entry.name:11s} {source}", f"    {robot_statement(entry)}"]
    lines.append("  any serial arm: --robot path/to/robot.urdf --ee-frame FRAME [--name NAME]")
    families = ", ".join(f"{family.prefix}_<robot>" for family in catalogue.ROBOT_FAMILIES)
    independent = ", ".join(entry.model_name for entry in catalogue.ROBOT_INDEPENDENT)
    lines.append(f"FMUs: {independent}, and per robot {families}")
    return "\n".join(lines)


def robot_json(entry: catalogue.Robot) -> str:
    """The text of ``resources/robots/<robot>.json``."""
    return json.dumps(catalogue.robot_to_dict(entry), indent=2) + "\n"


def robot_statement(entry: catalogue.Robot) -> str:
    """One line stating a robot's start posture, goal and controller: what a build of it prints."""
    from plant.posture import describe
    from plant.robots import load_robot

    model = load_robot(entry)
    home = describe(model.model, model.end_effector_id, model.q_home)
    from fmu_sources.controller import TASK_GAINS

    c = entry.controller
    gains = ", ".join(f"{k} = {c[k]:g}" for k in (*TASK_GAINS[str(c["law"])], "K_o", "D_o", "D_null") if k in c)

    def vec(values) -> str:
        return "(" + ", ".join(f"{x:.4g}" for x in values) + ")"

    return (
        f"robot {entry.name}: {model.nq} joints, frame {entry.spec.end_effector}; q_home = {vec(home.q)} "
        f"(p = {vec(home.p)} m, sigma_min(J) = {home.sigma_min:.3f}, limit margin {home.limit_margin:.2f}); "
        f"goal g = {vec(c['g'])} m; law {c['law']}, {gains}"
    )


def _bundled_files(sources: Path | None = None) -> list[Path]:
    files = []
    for package in PACKAGES:
        for path in sorted(((sources or ROOT) / package).rglob("*")):
            if path.is_file() and "__pycache__" not in path.parts and path.suffix in (".py", ".urdf"):
                files.append(path)
    return files


def _stamp(target: FmuTarget, sources: Path = ROOT) -> str:
    digest = hashlib.sha256()
    digest.update(pythonfmu.__version__.encode())
    digest.update(target.script().encode())
    digest.update(json.dumps(builder_environment(), sort_keys=True).encode())  # an FMU is tied to its env
    extra = [urdf_path(target.robot_entry)] if target.robot_entry else []
    if target.robot_entry:
        digest.update(robot_json(target.robot_entry).encode())
    here = Path(__file__).resolve()
    writers = [here.with_name("crosscheck.py"), here.with_name("fmu_docs.py")]  # what writes files into the FMU
    for path in _bundled_files(sources) + export_sources() + writers + extra:
        digest.update(str(path.relative_to(sources) if path.is_relative_to(sources) else path.name).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def build_fmus(
    out_dir: str | Path = DEFAULT_OUT,
    robots: tuple[str | catalogue.Robot, ...] | None = None,
    force: bool = False,
    progress=print,
    sources: Path = ROOT,
) -> dict[str, Path]:
    """Build the FMUs for ``robots`` (catalogue names or entries made at run time, default: the
    catalogue's default robots) into ``out_dir``, skipping those whose stamp is current.
    ``sources``: the folder whose packages (``PACKAGES``) the FMUs bundle (default: this checkout).

    When it builds a robot's FMUs it states the robot's start posture, goal and controller
    (:func:`robot_statement`) through ``progress``.

    Returns {model name: FMU path}. A failed build leaves the previous FMU in place (the new one
    is written to a temporary name and moved over it only when complete). Builds into one folder
    are safe to run at once: each holds the folder's lock file (``fcntl.flock`` on ``.build.lock``)
    while it builds, so the second one waits and then finds the FMUs up to date (or, with
    ``force``, rebuilds them); a reader meanwhile always opens a complete FMU (``os.replace``).
    """
    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        lock = (out_dir / LOCK_FILE).open("a")
    except OSError as err:
        raise ValueError(f"FMU folder {out_dir} is not writable: {err.strerror or err}") from None
    with lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes, also if this process dies
        return _build_locked(out_dir, robots, force, progress, Path(sources))


def _build_locked(out_dir: Path, robots, force: bool, progress, sources: Path) -> dict[str, Path]:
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
            stamp = _stamp(target, sources)
            if not force and fmu.is_file() and stamps.get(target.model_name) == stamp:
                progress(f"up to date  {fmu}")
                built[target.model_name] = fmu
                continue
            progress(f"building    {fmu} ({'--force' if force else 'missing or out of date'})")
            if target.robot_entry and target.robot not in stated:
                stated.add(target.robot)
                progress(robot_statement(target.robot_entry))
            binary = binary or compile_export_layer(Path(tmp) / "fmi2_python.so")
            _build_one(target, fmu, binary, sources)
            _unpack_crosscheck(fmu, out_dir / CROSSCHECK / target.model_name)
            stamps[target.model_name] = stamp
            _write_json_atomic(stamps_path, stamps)
            progress(f"built       {fmu}")
            built[target.model_name] = fmu
            warm.append((target.entry, target.robot_entry))
    if warm:
        warm_up(warm, progress)
    return built


def _build_one(target: FmuTarget, fmu: Path, binary: Path, sources: Path = ROOT) -> None:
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
        runtime = python_runtime(target.requires)
        write_documentation(target, script, docs, resources=tmp, robot=robot, runtime=runtime)
        write_crosscheck(target.model_name, docs / CROSSCHECK, target)  # documentation/crosscheck/<model>_*
        partial = fmu.with_name(fmu.name + ".partial")
        package_fmu(script, target.model_name, project, partial, binary, documentation=docs, runtime=runtime)
        os.replace(partial, fmu)


def package_fmu(
    script: Path,
    model_name: str,
    project_files: list[Path],
    dest: Path,
    binary: Path,
    documentation: Path | None = None,
    runtime: str = "",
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
    install_export_layer(dest, model_name, script.stem, binary, runtime)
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


def compile_export_layer(out: Path) -> Path:
    """Compile the FMI layer with its Python backend (``co_sim/export/fmi_layer/fmi2_layer.c``,
    ``backend_python.c``) into the shared library ``out`` (Linux x86-64)."""
    sources = [str(EXPORT_SOURCES / name) for name in ("fmi2_layer.c", "backend_python.c")]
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
    return "\n".join(lines + [f"variables {size}"] + rows) + "\n"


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


def install_export_layer(fmu: Path, model_name: str, module: str, binary: Path, runtime: str = "") -> None:
    """Put the FMI layer in place of pythonfmu's binaries and write its configuration into the FMU; ``runtime``
    is appended to the modelDescription's description."""
    member = f"binaries/linux64/{model_name}.so"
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
    rewritten = fmu.with_name(fmu.name + ".layer")
    with zipfile.ZipFile(rewritten, "w", zipfile.ZIP_DEFLATED) as z:
        for info, data in entries:
            z.writestr(info, description if info.filename == "modelDescription.xml" else data)
        z.writestr(f"resources/{FMI_CONFIG}", fmi_config(description, model_name, module))
        z.write(binary, member)
    os.replace(rewritten, fmu)


def _write_json_atomic(path: Path, doc: dict) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=2, sort_keys=True))
    os.replace(tmp, path)
