"""Running an FMU's binary from a plain C host (``co_sim/export/fmi_layer/fmi2_driver.c``, and
``fmi3_driver.c`` for an FMI 3.0 FMU).

The driver knows nothing of dmp-cosim or Python: it loads one binary, sets start values and inputs,
steps and writes the outputs. It runs the standalone FMUs where no Python is: the linux64 /
x86_64-linux binary (glibc 2.17) natively, the win64 / x86_64-windows binary under wine (Debian's
``wine64``), both cross-compiled with zig; and it times a step called from C (``dmp-cosim bench``, FMI 2.0).
An FMI 3.0 plan names whole arrays (an input covers every element of its arrays); the outputs asked for
are picked from the arrays read.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from co_sim.export.crosscheck import crosscheck_files, read_options, read_table

SOURCE = Path(__file__).resolve().parent / "fmi_layer" / "fmi2_driver.c"
#: the driver of each standard, with the header it includes
SOURCES = {
    2: (SOURCE, SOURCE.parent / "fmi2_types.h"),
    3: (SOURCE.with_name("fmi3_driver.c"), SOURCE.parent / "fmi3_types.h"),
}
#: where Debian's wine64 puts its loader (outside PATH)
WINE_CANDIDATES = ("/usr/lib/wine/wine64", "/usr/bin/wine64", "/usr/bin/wine")
ZIG_TARGETS = {
    "linux64": "x86_64-linux-gnu.2.17",
    "win64": "x86_64-windows-gnu",
    "x86_64-linux": "x86_64-linux-gnu.2.17",
    "x86_64-windows": "x86_64-windows-gnu",
}
SUFFIX = {"linux64": ".so", "win64": ".dll", "x86_64-linux": ".so", "x86_64-windows": ".dll"}
WINDOWS = ("win64", "x86_64-windows")


def cache_folder() -> Path:
    root = os.environ.get("DMP_COSIM_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "dmp-cosim"


def wine() -> str:
    """The wine64 loader; ValueError naming the Debian package when there is none."""
    for candidate in WINE_CANDIDATES:
        if Path(candidate).is_file():
            return candidate
    raise ValueError("running win64 binaries here needs wine: apt-get install wine64")


def compile_driver(platform: str, fmi_version: int = 2) -> Path:
    """The driver of FMI ``fmi_version`` for ``platform`` (cross-compiled with zig), cached by the hash of its
    source."""
    from co_sim.export.standalone import zig_command

    source, header = SOURCES[fmi_version]
    plan = SOURCE.with_name("driver_plan.h")
    digest = hashlib.sha256(source.read_bytes() + header.read_bytes() + plan.read_bytes()).hexdigest()[:16]
    exe = cache_folder() / "driver" / f"{source.stem}-{platform}-{digest}{'.exe' if platform in WINDOWS else ''}"
    if exe.is_file():
        return exe
    exe.parent.mkdir(parents=True, exist_ok=True)
    partial = exe.with_name(exe.name + f".{os.getpid()}.partial")
    with tempfile.TemporaryDirectory(prefix="dmpcosim_driver_") as tmp:
        out = Path(tmp) / exe.name
        command = [
            *zig_command(),
            "cc",
            "-target",
            ZIG_TARGETS[platform],
            "-O2",
            "-std=c99",
            "-o",
            str(out),
            str(source),
        ]
        if platform not in WINDOWS:
            command.append("-ldl")
        done = subprocess.run(command, capture_output=True, text=True, cwd=tmp)
        if done.returncode != 0:
            raise RuntimeError(f"compiling the FMI driver for {platform} failed:\n{done.stderr}")
        shutil.copy2(out, partial)
    os.replace(partial, exe)
    return exe


def _host_path(path: Path, platform: str) -> str:
    """A path as the driver's process sees it (wine maps / to drive Z:)."""
    path = Path(path).resolve()
    return "Z:" + str(path).replace("/", "\\") if platform in WINDOWS else str(path)


def _resource_uri(path: Path, platform: str) -> str:
    path = Path(path).resolve()
    return f"file:///Z:{path.as_posix()}" if platform in WINDOWS else path.as_uri()


def write_plan(
    unzipdir: Path,
    platform: str,
    inputs: list[str],
    table: np.ndarray | None,
    outputs: list[str],
    steps: int,
    h: float,
    start_values: dict[str, object] | None = None,
) -> str:
    """The driver's plan for the FMU unpacked in ``unzipdir``: names resolved to value references.

    ``table``: rows (t, inputs...) from which the inputs hold; ``start_values``: {name: value}.
    """
    from fmpy import read_model_description

    md = read_model_description(str(unzipdir))
    if str(md.fmiVersion).startswith("3"):
        return _fmi3_plan(md, unzipdir, platform, inputs, table, outputs, steps, h, start_values)
    variables = {v.name: v for v in md.modelVariables}
    lines = [
        f"guid {md.guid}",
        f"resources {_resource_uri(Path(unzipdir) / 'resources', platform)}",
        "instance driver",
        f"step {h!r}",
        f"steps {steps}",
    ]
    for name, value in (start_values or {}).items():
        v = variables[name]
        if v.type == "Real":
            lines.append(f"start R {v.valueReference} {float(value)!r}")
        elif v.type in ("Integer", "Boolean"):
            lines.append(f"start {v.type[0]} {v.valueReference} {int(value)}")
        else:
            lines.append(f"start S {v.valueReference} {value}")
    lines.append(f"inputs {len(inputs)} " + " ".join(str(variables[n].valueReference) for n in inputs))
    lines.append(f"outputs {len(outputs)} " + " ".join(str(variables[n].valueReference) for n in outputs))
    if table is not None and inputs:
        lines += ["row " + " ".join(map(repr, row)) for row in np.asarray(table, dtype=float).tolist()]
    return "\n".join(lines) + "\n"


def _arrays(variables: dict, names: list[str], where: str) -> list:
    """The FMI 3.0 variables that hold the elements ``names``, in order of first appearance."""
    heads = []
    for name in names:
        if name not in variables:
            raise ValueError(f"{where} has no variable {name!r}")
        variable = variables[name].variable if hasattr(variables[name], "variable") else variables[name]
        if all(h is not variable for h in heads):
            heads.append(variable)
    return heads


def _fmi3_plan(md, unzipdir, platform, inputs, table, outputs, steps, h, start_values) -> str:
    """The FMI 3.0 driver's plan (fmi3_driver.c): whole arrays by value reference and size."""
    from co_sim.export.fmi_variables import array_size, scalar_variables

    variables = scalar_variables(md)
    resources = _host_path(Path(unzipdir) / "resources", platform) + ("\\" if platform in WINDOWS else "/")
    lines = [f"token {md.guid}", f"resources {resources}", "instance driver", f"step {h!r}", f"steps {steps}"]
    for name, value in (start_values or {}).items():
        (variable,) = _arrays(variables, [name], "the FMU")
        values = value if isinstance(value, list | tuple | np.ndarray) else [value]
        code = {"Float64": "R", "Int32": "I", "Boolean": "B", "String": "S"}[variable.type]
        text = str(values[0]) if code == "S" else " ".join(repr(float(v)) for v in values)
        lines.append(f"start {code} {variable.valueReference} {text}")
    in_arrays = _arrays(variables, inputs, "the FMU")
    covered = [f"{a.name}[{i + 1}]" if a.dimensions else a.name for a in in_arrays for i in range(array_size(a))]
    if covered != list(inputs):
        raise ValueError(f"an FMI 3 plan sets whole arrays in order: {covered}, got {list(inputs)}")
    out_arrays = _arrays(variables, outputs, "the FMU")
    lines.append(f"inputs {len(in_arrays)} " + " ".join(f"{a.valueReference}:{array_size(a)}" for a in in_arrays))
    lines.append(f"outputs {len(out_arrays)} " + " ".join(f"{a.valueReference}:{array_size(a)}" for a in out_arrays))
    if table is not None and inputs:
        lines += ["row " + " ".join(map(repr, row)) for row in np.asarray(table, dtype=float).tolist()]
    return "\n".join(lines) + "\n"


def _fmi3_columns(unzipdir: Path, outputs: list[str]) -> list[int]:
    """Where each of ``outputs`` is among the FMI 3.0 driver's columns (after time)."""
    from fmpy import read_model_description

    from co_sim.export.fmi_variables import array_size, scalar_variables

    variables = scalar_variables(read_model_description(str(unzipdir)))
    offsets, offset = {}, 0
    for a in _arrays(variables, outputs, "the FMU"):
        offsets[a.valueReference] = offset
        offset += array_size(a)
    return [offsets[variables[n].valueReference] + getattr(variables[n], "element", 0) for n in outputs]


def run(
    fmu: Path,
    platform: str,
    inputs: list[str],
    table: np.ndarray | None,
    outputs: list[str],
    steps: int,
    h: float,
    start_values: dict[str, object] | None = None,
    repeat: int = 1,
    timeout: float = 600.0,
) -> tuple[np.ndarray, float | None]:
    """Run the ``platform`` binary of ``fmu`` in the C driver: (time and outputs per communication point,
    ns per step of the best of ``repeat`` runs when repeat > 1). RuntimeError with the driver's stderr."""
    data, timing = run_timed(fmu, platform, inputs, table, outputs, steps, h, start_values, repeat, timeout)
    return data, timing.get("step_ns")


def run_timed(
    fmu: Path,
    platform: str,
    inputs: list[str],
    table: np.ndarray | None,
    outputs: list[str],
    steps: int,
    h: float,
    start_values: dict[str, object] | None = None,
    repeat: int = 1,
    timeout: float = 600.0,
    env: dict[str, str] | None = None,
    launcher: tuple[str, ...] = (),
) -> tuple[np.ndarray, dict[str, float]]:
    """:func:`run`, with the driver's timings: (the table, {"start_ns": fmi2Instantiate to the end of the
    first doStep, "step_ns": the best run's ns per step when repeat > 1}). ``launcher``: a command that
    runs the driver's command line (e.g. in a namespace where the build's folders are hidden)."""
    model = Path(fmu).stem
    with tempfile.TemporaryDirectory(prefix="dmpcosim_drive_") as tmp:
        unzipdir = Path(tmp) / "fmu"
        with zipfile.ZipFile(fmu) as z:
            z.extractall(unzipdir)
        binary = unzipdir / "binaries" / platform / f"{model}{SUFFIX[platform]}"
        if not binary.is_file():
            raise ValueError(f"{fmu} has no {platform} binary")
        fmi_version = 3 if b'fmiVersion="3.0"' in (unzipdir / "modelDescription.xml").read_bytes() else 2
        if fmi_version == 3 and repeat > 1:
            raise ValueError("the FMI 3 driver runs once: time a step with the FMI 2 FMUs (dmp-cosim bench)")
        plan = Path(tmp) / "plan.txt"
        plan.write_text(write_plan(unzipdir, platform, inputs, table, outputs, steps, h, start_values))
        out = Path(tmp) / "out.csv"
        command = [str(compile_driver(platform, fmi_version)), _host_path(binary, platform), _host_path(plan, platform),
                   _host_path(out, platform), str(repeat)]  # fmt: skip
        env = dict(env) if env is not None else {"PATH": "/usr/bin:/bin", "HOME": str(Path.home())}
        if platform in WINDOWS:
            command.insert(0, wine())
            prefix = cache_folder() / "wine"
            prefix.mkdir(parents=True, exist_ok=True)
            env |= {"WINEPREFIX": str(prefix), "WINEDEBUG": "-all", "WINEDLLOVERRIDES": "mscoree,mshtml="}
        done = subprocess.run([*launcher, *command], capture_output=True, text=True, env=env, timeout=timeout, cwd=tmp)
        if done.returncode != 0 or not out.is_file():
            raise RuntimeError(f"the {platform} driver exited with {done.returncode}: {done.stderr[-3000:]}")
        data = np.loadtxt(out, delimiter=",", skiprows=1, ndmin=2)
        if fmi_version == 3:
            data = data[:, [0] + [1 + k for k in _fmi3_columns(unzipdir, outputs)]]
    timing = {}
    for line in done.stdout.splitlines():
        key, _, value = line.partition(" ")
        if key in ("step_ns", "start_ns"):
            timing[key] = float(value)
    return data, timing


def run_crosscheck(fmu: Path, platform: str) -> tuple[list[str], np.ndarray, np.ndarray]:
    """The FMU's cross-check inputs (``documentation/crosscheck``) through the ``platform`` binary:
    (output names, the driver's table, the shipped reference ``_ref.csv``)."""
    names, table, ref, _ = time_crosscheck(fmu, platform)
    return names, table, ref


def time_crosscheck(
    fmu: Path, platform: str, repeat: int = 1, env: dict[str, str] | None = None, launcher: tuple[str, ...] = ()
) -> tuple[list[str], np.ndarray, np.ndarray, dict[str, float]]:
    """:func:`run_crosscheck` with the driver's timings (``repeat`` runs; ``env``, ``launcher``: :func:`run_timed`)."""
    model = Path(fmu).stem
    with tempfile.TemporaryDirectory(prefix="dmpcosim_xc_") as tmp:
        with zipfile.ZipFile(fmu) as z:
            for name in z.namelist():
                if name.startswith("documentation/crosscheck/"):
                    (Path(tmp) / Path(name).name).write_bytes(z.read(name))
        files = crosscheck_files(model, Path(tmp))
        in_names, u = read_table(files["in"])
        names, ref = read_table(files["ref"])
        opt = read_options(files["opt"])
    steps = len(u) - 1
    table, timing = run_timed(
        fmu, platform, in_names[1:], u, names[1:], steps, opt["StepSize"], None, repeat, env=env, launcher=launcher
    )
    return names[1:], table, ref, timing


if __name__ == "__main__":  # python -m co_sim.export.driver FMU PLATFORM: the cross-check's worst deviation
    names, table, ref = run_crosscheck(Path(sys.argv[1]), sys.argv[2])
    print(float((np.abs(table[:, 1:] - ref[:, 1:]) / np.maximum(np.abs(ref[:, 1:]), 1.0)).max()))
