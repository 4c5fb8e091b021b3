"""Standalone FMUs: the same interface as the Python flavour, in plain C, with no Python at run time.

``dmp-cosim build --standalone`` makes, for every FMU of the Python flavour (``co_sim.export.fmu_build``),
an FMU of the same model whose binaries hold all of its model code:

* **the interface** comes from the same slave class (``fmu_sources/skins``) the Python flavour is
  built from: its declarations give the names, value references, causality, variability, units,
  bounds, start values and descriptions, so the two flavours swap one for the other. The
  modelDescription is the slave's, with a GUID of its own and ``needsExecutionTool="false"``;
* **the model code** is C99: the FMI layer's FMI-facing part (``co_sim/export/fmi_layer/layer.c`` and the
  standard's entry file, shared with the Python flavour) over its native backend (``backend_native.c``), the kind's glue
  (``fmu_sources/native/fmu_<kind>.c``) and the C cores it calls; a robot's rigid-body functions are
  generated at build time from its Pinocchio model (``plant.native.codegen``);
* the table the backend reads (``model_variables.h`` / ``.c``: value references, kinds, start values,
  declared bounds and what each declaration accepts in words) is generated here from the
  declarations, so the native backend checks a parameter with the words of
  ``fmu_sources.interface.checks.check_value``;
* **platforms**: linux64 for glibc 2.17 and win64 (FMI 3.0: x86_64-linux and x86_64-windows, with the
  layer's FMI 3.0 entry and the modelDescription of :mod:`co_sim.export.fmi3_description`), cross-compiled
  with zig (the ``ziglang`` wheel); only the platforms built are listed. ``sources/`` holds every C file with a
  ``buildDescription.xml`` (fmpy's ``build_platform_binary``) and a ``CMakeLists.txt``.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree
from xml.etree.ElementTree import Element, SubElement

from fmu_sources.interface import checks

ROOT = Path(__file__).resolve().parents[2]
LAYER = ROOT / "co_sim" / "export" / "fmi_layer"
NATIVE = ROOT / "fmu_sources" / "native"
PLANT_NATIVE = ROOT / "plant" / "native"
DEFAULT_OUT = Path("build") / "standalone"
STAMP_FILE = "stamps.json"

#: platform folder (FMI 2.0) -> (zig target, binary suffix); linux64 for glibc 2.17 and later
PLATFORMS: dict[str, tuple[str, str]] = {
    "linux64": ("x86_64-linux-gnu.2.17", ".so"),
    "win64": ("x86_64-windows-gnu", ".dll"),
}
#: the same for FMI 3.0's platform tuples (FMI 3.0 sec. 2.5.1)
PLATFORMS_FMI3: dict[str, tuple[str, str]] = {
    "x86_64-linux": ("x86_64-linux-gnu.2.17", ".so"),
    "x86_64-windows": ("x86_64-windows-gnu", ".dll"),
}
#: each standard's platforms, and the FMI 2.0 name of each FMI 3.0 one
PLATFORMS_OF = {2: PLATFORMS, 3: PLATFORMS_FMI3}
FMI2_PLATFORM = {"x86_64-linux": "linux64", "x86_64-windows": "win64"}
#: where each standard's standalone FMUs are built by default
DEFAULT_OUTS = {2: DEFAULT_OUT, 3: Path("build") / "fmi3" / "standalone"}
#: the layer's entry file of each standard, and the header it adds
ENTRY_SOURCES = {2: ("fmi2_entry.c",), 3: ("fmi3_entry.c", "fmi3_types.h")}
#: the flags of every build (tests/native_lib.py uses the same): no fast-math, no fused multiply-add
C_FLAGS = ("-O2", "-std=c99", "-ffp-contract=off", "-Wall", "-Wextra", "-Wno-unused-parameter")

#: the layer's files in every standalone FMU
LAYER_SOURCES = ("layer.c", "backend_native.c")
LAYER_HEADERS = ("layer.h", "fmi2_types.h", "platform.h")
COMMON_NATIVE = ("native.c", "native.h", "model.h", "model_table.h")

#: the reference generator's C (the DMP, its learning, the kernels and the phase): CoupledDmp's and the
#: controllers' model
REFERENCE_SOURCES = (
    "reference_io.c",
    "reference_io.h",
    "reference_generator.c",
    "reference_generator.h",
    "coupled_dmp.c",
    "coupled_dmp.h",
    "dmp_learning.c",
    "dmp_learning.h",
    "demonstration.c",
    "demonstration.h",
    "kernels.c",
    "kernels.h",
    "canonical.c",
    "canonical.h",
)

#: the C of each kind, by the slave class it stands beside: the glue, then the cores (fmu_sources/native,
#: or plant/native for "plant/native/..."); a robot's kinds also get its generated dynamics
KIND_SOURCES: dict[str, tuple[str, ...]] = {
    "GoalStepSkin": (
        "fmu_goal_step.c",
        "goal_step.c",
        "goal_step.h",
        "rotation.c",
        "rotation.h",
        "kernels.c",
        "kernels.h",
    ),
    "ArmSkin": (
        "plant/native/fmu_arm.c",
        "plant/native/arm.c",
        "plant/native/arm.h",
        "plant/native/end_stops.c",
        "plant/native/end_stops.h",
        "plant/native/friction.c",
        "plant/native/friction.h",
        "plant/native/dynamics.h",
    ),  # fmt: skip
    "DisturbanceSkin": ("fmu_disturbance.c", "disturbance.c", "disturbance.h"),
    "CoupledDmpSkin": ("fmu_coupled_dmp.c", *REFERENCE_SOURCES),
    "ControllerSkin": (
        "fmu_controller.c",
        "controller.c",
        "controller.h",
        *REFERENCE_SOURCES,
        "orientation_reference.c",
        "orientation_reference.h",
        "pose_dmp.c",
        "pose_dmp.h",
        "rotation.c",
        "rotation.h",
        "impedance.c",
        "impedance.h",
        "plant/native/dynamics.h",
    ),
}


def _c_string(text: str) -> str:
    """A C string literal of ``text`` (UTF-8; octal escapes, which never run into the next character)."""
    out = []
    for byte in text.encode():
        ch = chr(byte)
        if ch in '"\\':
            out.append("\\" + ch)
        elif 32 <= byte < 127 and ch != "?":
            out.append(ch)
        else:
            out.append(f"\\{byte:03o}")
    return '"' + "".join(out) + '"'


def _c_double(value: float) -> str:
    return repr(float(value))


@dataclass(frozen=True)
class VariableRow:
    """One scalar variable of the interface, as the slave numbers it (its value reference is its index)."""

    name: str
    kind: str
    causality: str
    variability: str
    start: object
    decl: object  # fmu_sources.interface.declarations.Variable


def interface_rows(slave) -> list[VariableRow]:
    """The scalar variables of a project slave (``fmu_sources.skins.skin.CoreSkin``), by value reference."""
    rows = []
    for vr, name in enumerate(slave._names):
        causality = slave._causality[vr]
        if causality == "parameter":
            variability = "tunable" if slave.tunable_parameters else "fixed"
        else:
            variability = "continuous"
        rows.append(VariableRow(name, slave._kinds[vr], causality, variability, slave._starts[vr], slave._owners[vr]))
    return rows


def variables_header(model_name: str, rows: list[VariableRow], feedthrough: bool, arrays: list[tuple[int, int]]) -> str:
    """``model_variables.h``: the size of the table and a value reference per declared variable
    (``VR_<name>``, the first element of a vector, and ``N_<name>``, its size), ``SLOT_<name>`` per String."""
    lines = [
        f"/* The variable table of {model_name} (generated by co_sim/export/standalone.py from the declarations;"
        " do not edit). */",
        "#ifndef DMPCOSIM_MODEL_VARIABLES_H",
        "#define DMPCOSIM_MODEL_VARIABLES_H",
        "",
        '#include "model_table.h"',
        "",
        f"#define MODEL_NAME {_c_string(model_name)}",
        f"#define MODEL_N_VARS {len(rows)}",
        f"#define MODEL_N_STRINGS {max(1, sum(r.kind == 'String' for r in rows))}",
        f"#define MODEL_FEEDTHROUGH {int(feedthrough)}",
        "",
    ]
    seen: dict[str, int] = {}
    slot = 0
    for vr, row in enumerate(rows):
        base = row.decl.name
        if base in seen:
            continue
        seen[base] = vr
        lines.append(f"#define VR_{base} {vr}")
        lines.append(f"#define N_{base} {max(row.decl.size, 1)}")
        if row.kind == "String":
            lines.append(f"#define SLOT_{base} {slot}")
            slot += 1
    lines += [
        "",
        "extern const ModelVariable MODEL_VARIABLES[MODEL_N_VARS];",
        "extern const char MODEL_GUID[];",
        "/* FMI 3.0's arrays: (value reference of the first element, elements) */",
        f"#define MODEL_N_ARRAYS {len(arrays)}",
        "extern const unsigned MODEL_ARRAYS[][2];",
        "",
        "#endif",
        "",
    ]
    return "\n".join(lines)


def variables_source(model_name: str, rows: list[VariableRow], guid: str, arrays: list[tuple[int, int]]) -> str:
    """``model_variables.c``: every scalar variable's row (fmu_sources/native/model_table.h), the GUID and FMI 3.0's
    arrays (:func:`co_sim.export.fmi3_description.fmi3_arrays`)."""
    lines = [
        f"/* The variable table of {model_name} (generated by co_sim/export/standalone.py from the declarations;"
        " do not edit). */",
        '#include "model_variables.h"',
        "",
        f"const char MODEL_GUID[] = {_c_string(guid)};",
        "",
        "const ModelVariable MODEL_VARIABLES[MODEL_N_VARS] = {",
    ]
    slot = 0
    for row in rows:
        decl = row.decl
        kind = row.kind[0]
        causality = row.causality[0]
        variability = row.variability[0]
        initial = {"parameter": "e", "output": "c"}.get(row.causality, "n")
        start, start_string, this_slot = 0.0, "", -1
        if row.kind == "String":
            start_string, this_slot = str(row.start), slot
            slot += 1
        elif row.kind == "Boolean":
            start = 1.0 if row.start else 0.0
        else:
            start = float(row.start)
        bounded = row.kind in ("Real", "Integer")
        has_min = bounded and decl.min is not None
        has_max = bounded and decl.max is not None
        allowed = checks.allowed(decl, element=row.name != decl.name) if row.causality == "parameter" else ""
        choices = "".join(c + "\0" for c in decl.choices)
        lines.append(
            f"    {{{_c_string(row.name)}, '{kind}', '{causality}', '{variability}', '{initial}', {_c_double(start)}, "
            f"{_c_string(start_string)}, {this_slot}, {int(has_min)}, {int(has_max)}, {int(decl.min_exclusive)}, "
            f"{int(decl.max_exclusive)}, {_c_double(decl.min if has_min else 0.0)}, "
            f"{_c_double(decl.max if has_max else 0.0)}, {_c_string(allowed)}, {_c_string(choices)}}},"
        )
    lines += ["};", ""]
    entries = ", ".join(f"{{{first}, {count}}}" for first, count in arrays) or "{0, 0}"
    lines += [f"const unsigned MODEL_ARRAYS[][2] = {{{entries}}};", ""]
    return "\n".join(lines)


# ---- the interface: the slave of the Python flavour --------------------------------------------------
def write_robot_resources(target, resources: Path) -> None:
    """The robot's files of FMU ``target`` into ``resources`` (``robots/<robot>.json``, ``.urdf``), as the
    Python FMU carries them: the slave finds a robot made from a URDF (not in the catalogue) there."""
    from co_sim.export.targets import robot_json
    from plant.robots import urdf_path

    if target.robot_entry:
        robots = resources / "robots"
        robots.mkdir(parents=True, exist_ok=True)
        shutil.copy2(urdf_path(target.robot_entry), robots / f"{target.robot}.urdf")
        (robots / f"{target.robot}.json").write_text(robot_json(target.robot_entry))


def make_slave(target, resources: Path):
    """The Python flavour's slave of FMU ``target`` (an ``FmuTarget``), made as pythonfmu's builder makes it.

    ``resources`` gets the robot's files (``robots/<robot>.json``, ``.urdf``), as in the Python FMU.
    """
    from co_sim.export.fmu_docs import target_skin_class
    from co_sim.export.targets import project_metadata

    write_robot_resources(target, resources)
    cls = target_skin_class(target)
    for key, value in project_metadata().items():
        setattr(cls, key, value)
    return cls(instance_name="standalone", resources=str(resources))


def model_description(slave, guid: str, sources: list[str], runtime: str = "") -> bytes:
    """The slave's modelDescription (the Python flavour's interface) for the standalone binary: its own
    GUID, ``needsExecutionTool="false"``, the C sources listed, ``runtime`` appended to the description."""
    root = slave.to_xml({"needsExecutionTool": False, "canGetAndSetFMUstate": True, "canSerializeFMUstate": True})
    root.set("guid", guid)
    if runtime:
        root.set("description", " ".join(filter(None, [root.get("description", ""), runtime])))
    root.set("generationTool", "dmp-cosim standalone (C99 over the dmp-cosim FMI layer; no Python at run time)")
    cosim = root.find("CoSimulation")
    cosim.set("needsExecutionTool", "false")
    files = SubElement(cosim, "SourceFiles")
    for name in sources:
        if name.endswith(".c"):
            SubElement(files, "File", name=name)
    ElementTree.indent(root, "\t")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ElementTree.tostring(root, encoding="utf-8")


def build_description(model_name: str, sources: list[str]) -> bytes:
    """``sources/buildDescription.xml``: what fmpy's ``build_platform_binary`` (CMake) compiles."""
    root = Element("fmiBuildDescription", fmiVersion="3.0")
    config = SubElement(root, "BuildConfiguration", modelIdentifier=model_name)
    file_set = SubElement(config, "SourceFileSet", language="C99")
    for name in sources:
        if name.endswith(".c"):
            SubElement(file_set, "SourceFile", name=name)
    SubElement(file_set, "PreprocessorDefinition", name="DISABLE_PREFIX")  # after the files (fmi3BuildDescription.xsd)
    SubElement(config, "Library", name="m")
    ElementTree.indent(root, "\t")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ElementTree.tostring(root, encoding="utf-8")


def cmake_lists(model_name: str, sources: list[str]) -> str:
    """``sources/CMakeLists.txt``: the binary built with any C99 compiler
    (``cmake -S sources -B b && cmake --build b``)."""
    c_files = " ".join(name for name in sources if name.endswith(".c"))
    return (
        f"# {model_name}: a dmp-cosim standalone FMU's binary (generated by dmp-cosim build --standalone)\n"
        "cmake_minimum_required(VERSION 3.10)\n"
        f"project({model_name} C)\n"
        "set(CMAKE_C_STANDARD 99)\n"
        f"add_library({model_name} SHARED {c_files})\n"
        f'set_target_properties({model_name} PROPERTIES PREFIX "" C_VISIBILITY_PRESET hidden)\n'
        f"if(NOT WIN32)\n  target_link_libraries({model_name} m)\nendif()\n"
        f'if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")\n'
        f"  target_compile_options({model_name} PRIVATE -ffp-contract=off)\nendif()\n"
    )


# ---- the C sources of one FMU --------------------------------------------------------------------------
def kind_of(target) -> str:
    """The slave class an FMU stands beside (the key of :data:`KIND_SOURCES`)."""
    return target.base_class


def c_sources(target, generated: Path, fmi_version: int = 2) -> list[Path]:
    """Every C file (and header) of FMU ``target``'s binary: the layer, the glue and cores, the generated table
    and, for a robot's FMU, its generated dynamics. ValueError when the kind has no standalone model."""
    kind = kind_of(target)
    if kind not in KIND_SOURCES:
        known = ", ".join(sorted(KIND_SOURCES))
        raise ValueError(f"{target.model_name}: no standalone (C) model of {kind} yet; standalone kinds: {known}")
    files = [LAYER / name for name in LAYER_SOURCES + ENTRY_SOURCES[fmi_version] + LAYER_HEADERS]
    files += [NATIVE / name for name in COMMON_NATIVE]
    for name in KIND_SOURCES[kind]:
        files.append(PLANT_NATIVE / name.removeprefix("plant/native/") if name.startswith("plant/") else NATIVE / name)
    files += sorted(generated.iterdir())
    return files


def generate(target, folder: Path, guid: str, runtime: str = "", fmi_version: int = 2) -> tuple[list[Path], bytes]:
    """The generated C of ``target`` into ``folder`` and its modelDescription (of FMI ``fmi_version``):
    (every source, the XML)."""
    from co_sim.export.fmi3_description import fmi3_arrays, fmi3_model_description

    with tempfile.TemporaryDirectory(prefix="dmpcosim_standalone_") as tmp:
        slave = make_slave(target, Path(tmp))
        rows = interface_rows(slave)
        arrays = fmi3_arrays(model_description(slave, guid, [], runtime))
        header = variables_header(target.model_name, rows, slave.feedthrough, arrays)
        (folder / "model_variables.h").write_text(header)
        (folder / "model_variables.c").write_text(variables_source(target.model_name, rows, guid, arrays))
        if target.robot_entry:
            if importlib.util.find_spec("casadi") is None:
                raise ValueError(
                    f"{target.model_name}: dmp-cosim build --standalone generates the arm's dynamics with casadi: "
                    'pip install -e ".[standalone]" (casadi and ziglang, two wheels)'
                )
            from plant.native.codegen import generate as generate_dynamics
            from plant.robots import load_robot

            generate_dynamics(load_robot(target.robot_entry), folder)
        sources = c_sources(target, folder, fmi_version)
        description = model_description(slave, guid, [p.name for p in sources], runtime)
    if fmi_version == 3:
        description = fmi3_model_description(description)
    return sources, description


# ---- compiling ------------------------------------------------------------------------------------------
def zig_command() -> list[str]:
    """``python -m ziglang`` of the ziglang wheel (a C cross-compiler); ValueError naming the wheel when missing."""
    try:
        import ziglang  # noqa: F401
    except ImportError:
        raise ValueError(
            "dmp-cosim build --standalone cross-compiles with zig: "
            'pip install -e ".[standalone]" (casadi and ziglang, two wheels)'
        ) from None
    return [sys.executable, "-m", "ziglang"]


def compile_binary(sources: list[Path], platform: str, model_name: str, out: Path) -> Path:
    """Compile ``sources`` into the shared library of ``platform`` (``linux64``, ``win64``, or FMI 3.0's
    ``x86_64-linux``, ``x86_64-windows``) at ``out``."""
    platform = FMI2_PLATFORM.get(platform, platform)
    target, _ = PLATFORMS[platform]
    c_files = [str(p) for p in sources if p.suffix == ".c"]
    include = sorted({f"-I{p.parent}" for p in sources})
    command = [*zig_command(), "cc", "-target", target, *C_FLAGS, "-shared", "-fvisibility=hidden", *include]
    if platform != "win64":
        command += ["-fPIC"]
    with tempfile.TemporaryDirectory(prefix="dmpcosim_cc_") as tmp:
        binary = Path(tmp) / out.name
        command += ["-o", str(binary), *c_files]
        if platform != "win64":
            command += ["-lm"]
        env = dict(os.environ)
        env.setdefault("ZIG_GLOBAL_CACHE_DIR", str(Path.home() / ".cache" / "dmp-cosim" / "zig"))
        done = subprocess.run(command, capture_output=True, text=True, env=env, cwd=tmp)
        if done.returncode != 0:
            raise RuntimeError(f"compiling {model_name} for {platform} failed ({' '.join(command)}):\n{done.stderr}")
        shutil.copy2(binary, out)
    return out


def _stamp(target) -> str:
    """A hash of everything a standalone FMU is made from (the C, the interface's Python, the robot)."""
    from co_sim.export.targets import bundled_files, robot_json

    digest = hashlib.sha256()
    for path in sorted([*LAYER.glob("*.[ch]"), *NATIVE.glob("*.[ch]"), *PLANT_NATIVE.glob("*.[ch]")]) + bundled_files():
        digest.update(str(path.relative_to(ROOT)).encode())
        digest.update(path.read_bytes())
    digest.update(Path(__file__).read_bytes())
    digest.update(repr(target).encode())
    if target.robot_entry:
        digest.update(robot_json(target.robot_entry).encode())
    return digest.hexdigest()


def build_standalone_fmu(
    target, fmu: Path, platforms: tuple[str, ...] = tuple(PLATFORMS), fmi_version: int = 2
) -> Path:
    """One standalone FMU (FMI ``fmi_version``) of ``target`` at ``fmu``, with a binary for each of ``platforms``
    (that standard's names: :data:`PLATFORMS_OF`).

    Written to a temporary name and moved into place when complete.
    """
    from co_sim.export.crosscheck import write_crosscheck
    from co_sim.export.fmu_build import CROSSCHECK
    from co_sim.export.fmu_docs import standalone_runtime, write_documentation
    from co_sim.export.targets import robot_statement

    guid = str(uuid.uuid4())
    with tempfile.TemporaryDirectory(prefix="dmpcosim_standalone_") as tmp:
        tmp = Path(tmp)
        generated = tmp / "generated"
        generated.mkdir()
        runtime = standalone_runtime(platforms)
        sources, description = generate(target, generated, guid, runtime, fmi_version)
        binaries = tmp / "binaries"
        binaries.mkdir()
        built = {}
        for platform in platforms:
            suffix = PLATFORMS_OF[fmi_version][platform][1]
            built[platform] = compile_binary(sources, platform, target.model_name, binaries / f"{platform}{suffix}")
        docs = tmp / "documentation"
        entry = target.robot_entry
        robot = f"{robot_statement(entry)}. {entry.spec.description}." if entry else ""
        script = tmp / "src" / target.script_name
        script.parent.mkdir()
        script.write_text(target.script())
        resources = tmp / "robot_files"  # for the documentation's slave only: the binary needs no files
        write_robot_resources(target, resources)
        write_documentation(
            target, script, docs, resources=resources, robot=robot, runtime=runtime, fmi_version=fmi_version
        )
        write_crosscheck(target.model_name, docs / CROSSCHECK, target)
        partial = fmu.with_name(fmu.name + ".partial")
        names = [p.name for p in sources]
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("modelDescription.xml", description)
            for platform, binary in built.items():
                z.write(binary, f"binaries/{platform}/{target.model_name}{PLATFORMS_OF[fmi_version][platform][1]}")
            for path in sources:
                z.write(path, f"sources/{path.name}")
            z.writestr("sources/buildDescription.xml", build_description(target.model_name, names))
            z.writestr("sources/CMakeLists.txt", cmake_lists(target.model_name, names))
            z.writestr(
                "resources/README.txt",
                f"{target.model_name}: a dmp-cosim standalone FMU (no files needed at run time).\n",
            )
            for path in sorted(docs.rglob("*")):
                if path.is_file():
                    z.write(path, f"documentation/{path.relative_to(docs).as_posix()}")
        os.replace(partial, fmu)
    return fmu


def build_standalone(
    out_dir: str | Path = DEFAULT_OUT,
    robots=None,
    force: bool = False,
    platforms: tuple[str, ...] | None = None,
    models: list[str] | None = None,
    progress=print,
    fmi_version: int = 2,
) -> dict[str, Path]:
    """Build the standalone FMUs for ``robots`` (as ``co_sim.export.fmu_build.build_fmus``: catalogue names or
    entries, default the catalogue's default robots) into ``out_dir`` for ``platforms`` (default: all of
    :data:`PLATFORMS`), skipping those whose stamp is current; ``models``: only these model names.

    Returns {model name: FMU path}. Like ``build_fmus`` it holds the folder's lock while it builds, and each
    FMU is written to a temporary name and moved into place when complete. A kind with no C model yet is
    skipped with a line saying so.
    """
    import fcntl

    from co_sim.export.fmu_build import LOCK_FILE
    from co_sim.export.targets import targets

    if fmi_version not in PLATFORMS_OF:
        raise ValueError(f"FMI version {fmi_version!r}: the FMUs are built for FMI 2 or 3")
    known = PLATFORMS_OF[fmi_version]
    platforms = tuple(platforms or known)
    unknown = [p for p in platforms if p not in known]
    if unknown:
        raise ValueError(
            f"unknown platform {unknown[0]!r}: the standalone FMI {fmi_version} FMUs build for {', '.join(known)}"
        )
    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        lock = (out_dir / LOCK_FILE).open("a")
    except OSError as err:
        raise ValueError(f"FMU folder {out_dir} is not writable: {err.strerror or err}") from None
    with lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        stamps_path = out_dir / STAMP_FILE
        stamps = json.loads(stamps_path.read_text()) if stamps_path.is_file() else {}
        built: dict[str, Path] = {}
        for target in targets(robots):
            if models is not None and target.model_name not in models:
                continue
            if kind_of(target) not in KIND_SOURCES:
                progress(f"skipped     {target.model_name}: no standalone (C) model of {kind_of(target)} yet")
                continue
            fmu = out_dir / f"{target.model_name}.fmu"
            stamp = _stamp(target) + ",".join(platforms) + f",fmi{fmi_version}"
            if not force and fmu.is_file() and stamps.get(target.model_name) == stamp:
                progress(f"up to date  {fmu}")
                built[target.model_name] = fmu
                continue
            progress(f"building    {fmu} (standalone, FMI {fmi_version}: {', '.join(platforms)})")
            build_standalone_fmu(target, fmu, platforms, fmi_version)
            stamps[target.model_name] = stamp
            tmp = stamps_path.with_name(stamps_path.name + ".tmp")
            tmp.write_text(json.dumps(stamps, indent=2, sort_keys=True))
            os.replace(tmp, stamps_path)
            progress(f"built       {fmu}")
            built[target.model_name] = fmu
    return built
