"""The standalone (plain C) Disturbance FMU against the Python flavour (fmu_sources/skins/disturbance.py).

The FMU is built once for linux64 (``co_sim.export.standalone.build_standalone``) and run in fmpy
(``simulate_fmu``; ``FMU2Slave`` through ``co_sim.simulation.fmu_instance.FmuInstance`` for the
state, the errors and the retune) and in the plain C driver (``co_sim.export.driver``). Every
reference comes from the Python code run here: the core ``DisturbanceSource`` (compiled) and its
readable twin ``ReadableDisturbanceSource``, sampled as the hosts sample an FMU
(``co_sim.export.crosscheck.reference_run``),
the slave ``DisturbanceSkin`` driven through its own API for a retune, and the ValueErrors the core
raises for the messages. The force table is a path read as the Python flavour reads it (the String
value, absolute or relative to the working folder); the standalone FMU holds at most
DISTURBANCE_TABLE_MAX_ROWS rows and refuses a larger table, naming the limit.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.validation import validate_fmu

from co_sim.export import driver
from co_sim.export.crosscheck import pv_signal, reference_run
from co_sim.export.standalone import build_standalone
from co_sim.simulation.fmu_instance import FmuError, FmuInstance
from fmu_sources.cores.disturbance import DisturbanceSource, ReadableDisturbanceSource
from fmu_sources.skins.disturbance import DisturbanceSkin

pytestmark = pytest.mark.slow  # builds the standalone FMUs
H = 1e-3
STEPS = 1000  # 1 s
RTOL = 1e-12
INPUTS = ["p[1]", "p[2]", "p[3]", "v[1]", "v[2]", "v[3]"]
OUTPUTS = ["F[1]", "F[2]", "F[3]", "M[1]", "M[2]", "M[3]"]
DISTURBANCE_H = Path(__file__).resolve().parents[2] / "fmu_sources" / "native" / "disturbance.h"


def max_rows() -> int:
    """DISTURBANCE_TABLE_MAX_ROWS as disturbance.h defines it (the C build's limit)."""
    return int(re.search(r"#define DISTURBANCE_TABLE_MAX_ROWS (\d+)", DISTURBANCE_H.read_text()).group(1))


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("standalone_disturbance")


@pytest.fixture(scope="module")
def fmu(folder) -> Path:
    built = build_standalone(
        folder / "fmus", robots=[], models=["Disturbance"], platforms=("linux64",), progress=lambda m: None
    )
    return built["Disturbance"]


def write_table(path: Path, rows, header: bool = True, comment: bool = True) -> str:
    lines = (["# a force table", ""] if comment else []) + (["t,Fx,Fy,Fz"] if header else [])
    lines += [",".join(repr(float(x)) for x in row) for row in rows]
    path.write_text("\n".join(lines) + "\n")
    return str(path)


def declared_parameters() -> list:
    return [d for d in DisturbanceSource.declarations() if d.causality == "parameter"]


def start_values(params: dict) -> dict:
    """{FMI name: value} of ``params`` ({base name: value}, vectors as sequences)."""
    values = {}
    for d in declared_parameters():
        if d.name not in params:
            continue
        value = params[d.name]
        if d.size:
            values |= {name: float(x) for name, x in zip(d.element_names(), np.asarray(value, dtype=float))}
        else:
            values[d.name] = value if d.kind == "String" else float(value)
    return values


def case_params(case: str, folder: Path) -> dict:
    """Parameter sets that turn on every term and option (switching times on the 1 ms grid and off it)."""
    k = H  # a grid instant is i * H, as the hosts compute it
    table = [[0.1, 1.0, -2.0, 3.0], [0.15, 4.0, 0.5, -1.0], [250 * k, 0.0, 0.0, 5.0], [0.4, -3.0, 2.0, 0.0]]
    table += [[0.8, 2.5, -1.5, 1.0]]
    cases = {
        "sinusoid": {"sine_F0": [1.0, -2.0, 0.5], "sine_A": [3.0, 0.0, -4.0], "sine_omega": 7.5, "sine_phi": 0.3},
        "constant": {"sine_F0": [0.0, 2.5, -1.0], "sine_omega": 3.0},  # A = 0: F0 alone
        "pulse": {"pulse_F": [0.0, 10.0, -50.0], "pulse_on": 200 * k, "pulse_duration": 0.3},
        "pulse_at_start": {"pulse_F": [5.0, 0.0, 1.0], "pulse_on": -0.25, "pulse_duration": 0.5},
        "weight": {"weight_mass": 2.3, "weight_on": 400 * k, "weight_g": 9.7},
        "hand": {"hand_stiffness": 500.0, "hand_damping": 20.0, "hand_on": 250 * k, "hand_off": 0.7123},
        "hand_damping_only": {"hand_damping": 30.0, "hand_on": 0.3},
        "hand_from_before": {"hand_stiffness": 800.0, "hand_on": -1.0},  # latched at t_0
        "wall": {
            "wall_stiffness": 1.0e4,
            "wall_damping": 50.0,
            "wall_point": [0.0, 0.0, 0.1],
            "wall_normal": [0, 0, -2],
        },
        "wall_never_pulls": {
            "wall_stiffness": 200.0,
            "wall_damping": 400.0,
            "wall_point": [0.05, -0.2, -1.0],
            "wall_normal": [1.0, 0.2, 0.0],
        },
        "table": {"table_file": write_table(folder / "table.csv", table)},
        "blank_table": {"table_file": " \t ", "sine_F0": [0.0, 1.5, 0.0]},  # blank: off (str(table).strip())
        "table_one_row": {"table_file": write_table(folder / "one.csv", [[0.5, 1.0, 2.0, 3.0]], header=False)},
        "moment": {"moment_M0": [0.5, -0.2, 1.5], "moment_on": 300 * k, "moment_off": 0.6},
        "everything": {
            "sine_F0": [0.2, 0.0, -0.1],
            "sine_A": [1.0, 1.0, 1.0],
            "sine_omega": 12.0,
            "sine_phi": -1.0,
            "pulse_F": [-20.0, 0.0, 5.0],
            "pulse_on": 0.05,
            "pulse_duration": 0.2,
            "weight_mass": 1.0,
            "weight_on": 0.5,
            "weight_g": 9.81,
            "hand_stiffness": 300.0,
            "hand_damping": 5.0,
            "hand_on": 0.1,
            "hand_off": 0.9,
            "wall_stiffness": 5.0e3,
            "wall_damping": 10.0,
            "wall_point": [0.0, 0.0, 0.05],
            "wall_normal": [0.0, 0.1, -1.0],
            "table_file": write_table(folder / "everything.csv", table, header=False, comment=False),
            "moment_M0": [0.0, 0.0, -2.0],
            "moment_on": 0.2,
            "moment_off": 0.45,
        },
    }
    return cases[case]


CASES = [
    "sinusoid",
    "constant",
    "pulse",
    "pulse_at_start",
    "weight",
    "hand",
    "hand_damping_only",
    "hand_from_before",
    "wall",
    "wall_never_pulls",
    "table",
    "table_one_row",
    "blank_table",
    "moment",
    "everything",
]


def python_reference(params: dict, compiled: bool = True) -> np.ndarray:
    """(time, F, M) of the Python core for the inputs pv_signal, sampled as an FMU host samples them."""
    core = (DisturbanceSource if compiled else ReadableDisturbanceSource)(params)
    _, y = reference_run(core, pv_signal, len(OUTPUTS), STEPS, H)
    return y


def step_table(signal) -> np.ndarray:
    """fmpy's input: the inputs held over each step (every t_i twice: the held value, then the new one)."""
    times = np.arange(STEPS + 1) * H
    u = np.array([signal(t) for t in times])
    t2 = np.repeat(times, 2)[1:]
    u2 = np.repeat(u, 2, axis=0)[:-1]
    table = np.zeros(len(t2), dtype=[("time", np.float64)] + [(name, np.float64) for name in INPUTS])
    table["time"] = t2
    for j, name in enumerate(INPUTS):
        table[name] = u2[:, j]
    return table


def simulate(fmu: Path, params: dict) -> np.ndarray:
    result = fmpy.simulate_fmu(
        str(fmu),
        start_time=0.0,
        stop_time=STEPS * H,
        output_interval=H,
        fmi_type="CoSimulation",
        start_values=start_values(params),
        input=step_table(pv_signal),
        output=OUTPUTS,
    )
    return np.column_stack([result["time"]] + [result[name] for name in OUTPUTS])


def assert_close(out: np.ndarray, ref: np.ndarray, rtol: float = RTOL) -> None:
    assert out.shape == ref.shape
    scaled = np.abs(out - ref) / np.maximum(np.abs(ref), 1.0)
    assert float(scaled.max()) <= rtol, (
        f"worst scaled deviation {scaled.max():.3g} at {np.unravel_index(scaled.argmax(), scaled.shape)}"
    )


# ---- the FMU as a file ----------------------------------------------------------------------------


def test_fmpy_validates_the_fmu(fmu):
    assert validate_fmu(str(fmu)) == []


def test_the_interface_is_the_python_flavours(fmu):
    """Names, causality, variability and starts of the modelDescription: the slave's declarations."""
    md = fmpy.read_model_description(str(fmu))
    slave = DisturbanceSkin(instance_name="interface", resources=str(fmu.parent))
    assert [v.name for v in md.modelVariables] == list(slave._names)
    assert [v.valueReference for v in md.modelVariables] == list(range(len(slave._names)))
    assert [v.causality for v in md.modelVariables] == list(slave._causality)
    params = [v for v in md.modelVariables if v.causality == "parameter"]
    assert params and all(v.variability == "tunable" for v in params)
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert not md.coSimulation.needsExecutionTool


def test_shipped_crosscheck_in_the_c_driver(fmu):
    names, table, ref = driver.run_crosscheck(fmu, "linux64")
    assert names == OUTPUTS
    assert_close(table, ref, 1e-9)


# ---- the numbers: every term, as the Python core computes them ------------------------------------


@pytest.mark.parametrize("case", CASES)
def test_outputs_equal_the_python_core(fmu, folder, case):
    params = case_params(case, folder)
    ref = python_reference(params)
    assert np.abs(ref[:, 1:]).max() > 0.0  # the case turns something on
    out = simulate(fmu, params)
    assert_close(out, ref)
    assert_close(out, python_reference(params, compiled=False))  # the numpy specification too


def test_every_term_and_option_is_exercised(folder):
    """The cases reach every branch the terms have: each term on and switching inside the run, the
    sinusoid with and without oscillation, the wall in contact and pushing, and pushing nothing."""
    everything = DisturbanceSource(case_params("everything", folder))
    assert everything.enabled_terms == ["sinusoid", "pulse", "weight", "hand", "wall", "table", "moment"]
    times = np.arange(STEPS + 1) * H
    pv = np.array([pv_signal(t) for t in times])
    wall = ReadableDisturbanceSource(case_params("wall_never_pulls", folder)).terms["wall"]
    depth = wall._pn - pv[:, :3] @ wall.normal
    push = wall.stiffness * depth - wall.damping * (pv[:, 3:] @ wall.normal)
    assert np.any((depth > 0) & (push > 0)) and np.any((depth > 0) & (push <= 0)) and np.any(depth <= 0)
    assert not ReadableDisturbanceSource(case_params("constant", folder)).terms["sinusoid"]._oscillates


def test_outputs_in_the_c_driver_equal_the_python_core(fmu, folder):
    """The plain C host, with parameters (the force table's path a String start value)."""
    params = case_params("everything", folder)
    times = np.arange(STEPS + 1) * H
    u = np.column_stack([times, [pv_signal(t) for t in times]])
    table, _ = driver.run(fmu, "linux64", INPUTS, u, OUTPUTS, STEPS, H, start_values(params))
    assert_close(table, python_reference(params))


def test_a_relative_force_table_path_is_read_from_the_working_folder(fmu, folder, monkeypatch):
    """As ForceTable.from_csv(table): the path as given, relative to the process's working folder."""
    params = case_params("table", folder)
    monkeypatch.chdir(Path(params["table_file"]).parent)
    relative = {"table_file": Path(params["table_file"]).name, "sine_F0": [0.0, 0.0, 1.0]}
    ref = python_reference(relative)
    assert_close(ref, python_reference(params | {"sine_F0": [0.0, 0.0, 1.0]}))
    assert_close(simulate(fmu, relative), ref)


def test_the_largest_table_the_standalone_fmu_holds(fmu, folder):
    """DISTURBANCE_TABLE_MAX_ROWS rows: read whole and interpolated as the Python core does."""
    n = max_rows()
    times = np.linspace(-0.1, 1.1, n)
    rng = np.random.default_rng(7)
    path = write_table(folder / "largest.csv", np.column_stack([times, rng.normal(0, 5, (n, 3))]))
    params = {"table_file": path}
    assert_close(simulate(fmu, params), python_reference(params))


# ---- refusals: the Python flavour's messages -------------------------------------------------------


def python_error(params: dict) -> str:
    """The message the Python flavour logs for ``params``: "bad parameter: <the core's ValueError>"."""
    with pytest.raises(ValueError) as err:
        DisturbanceSource(params)
    return f"bad parameter: {err.value}"


def _text(path: Path, text: str | bytes) -> str:
    path.parent.mkdir(exist_ok=True)
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return str(path)


#: bad parameter sets: declared bounds, non-finite values, the terms' own checks, the force table's file
BAD_CASES = {
    "negative stiffness": lambda folder: {"hand_stiffness": -1.0},
    "zero pulse duration (exclusive bound)": lambda folder: {"pulse_duration": 0.0},
    "negative omega": lambda folder: {"sine_omega": -2.0},
    "negative gravity": lambda folder: {"weight_g": -9.81},
    "negative weight mass": lambda folder: {"weight_mass": -0.5},
    "non-finite phase": lambda folder: {"sine_phi": float("nan")},
    "infinite vector element": lambda folder: {"sine_F0": [0.0, float("inf"), 0.0]},
    "hand_off not after hand_on": lambda folder: {"hand_stiffness": 10.0, "hand_on": 2.0, "hand_off": 2.0},
    "zero wall normal": lambda folder: {"wall_stiffness": 1.0, "wall_normal": [0.0, 0.0, 0.0]},
    "moment_off not after moment_on": lambda folder: {
        "moment_M0": [0.0, 0.0, 1.0],
        "moment_on": 1.0,
        "moment_off": 0.5,
    },
    "missing table": lambda folder: {"table_file": str(folder / "bad" / "missing.csv")},
    "table time not increasing": lambda folder: {
        "table_file": _text(folder / "bad" / "order.csv", "0,1,2,3\n0,1,1,1\n")
    },
    "table with 3 columns": lambda folder: {"table_file": _text(folder / "bad" / "cols.csv", "t,Fx,Fy\n0,1,2\n")},
    "table with a word": lambda folder: {
        "table_file": _text(folder / "bad" / "word.csv", "t,Fx,Fy,Fz\n0,1,2,3\n1,x,2,3\n")
    },
    "table with no rows": lambda folder: {"table_file": _text(folder / "bad" / "empty.csv", "t,Fx,Fy,Fz\n# nothing\n")},
    "table with nan": lambda folder: {"table_file": _text(folder / "bad" / "nan.csv", "0,1,2,3\n1,nan,2,3\n")},
    "table not UTF-8": lambda folder: {"table_file": _text(folder / "bad" / "latin.csv", b"# \xe9\n0,1,2,3\n")},
    "first refusal wins": lambda folder: {"hand_on": 1.0, "hand_off": 0.0, "moment_off": -1.0},
}


def initialize_expecting_error(fmu: Path, params: dict) -> list[str]:
    """Set ``params`` in Initialization Mode; exitInitializationMode must return fmi2Error. The errors logged."""
    inst = FmuInstance(fmu, "bad", logging=True)
    try:
        inst.enter_initialization()
        for name, value in start_values(params).items():
            inst.set(name, value)
        with pytest.raises(FmuError, match="exitInitializationMode returned fmi2Error"):
            inst.exit_initialization()
        with pytest.raises(FmuError, match="doStep"):
            inst.step(H)
        return [m for m in inst.messages if m.startswith("[error]")]
    finally:
        inst.free()


@pytest.mark.parametrize("what", list(BAD_CASES))
def test_a_bad_parameter_fails_initialization_with_the_python_message(fmu, folder, what):
    params = BAD_CASES[what](folder)
    expected = python_error(params)
    errors = initialize_expecting_error(fmu, params)
    assert errors and errors[0] == f"[error] bad: {expected}"


def test_a_table_larger_than_the_standalone_limit_is_refused_naming_it(fmu, folder):
    """The Python flavour takes any table; the standalone one refuses more than DISTURBANCE_TABLE_MAX_ROWS."""
    n = max_rows() + 1
    path = write_table(folder / "too_large.csv", np.column_stack([np.arange(n) * 1e-3, np.ones((n, 3))]))
    assert DisturbanceSource({"table_file": path}).terms["table"].t.size == n  # the Python core reads it
    errors = initialize_expecting_error(fmu, {"table_file": path})
    assert errors and errors[0] == (
        f"[error] bad: bad parameter: table_file {path!r}: more than {n - 1} data rows, the most a standalone FMU "
        "holds (DISTURBANCE_TABLE_MAX_ROWS)"
    )


def test_a_force_table_path_longer_than_the_string_limit_is_refused(fmu):
    """The standalone FMU holds a String in STRING_CHARS (model.h) bytes: a longer path is refused at
    setString, naming the limit (the Python flavour has none)."""
    limit = int(re.search(r"#define STRING_CHARS (\d+)", (DISTURBANCE_H.parent / "model.h").read_text()).group(1))
    inst = FmuInstance(fmu, "long", logging=True)
    try:
        inst.enter_initialization()
        inst.set("table_file", "/" + "a" * (limit - 2))  # the longest that fits
        with pytest.raises(Exception, match="fmi2SetString"):
            inst.set("table_file", "/" + "a" * (limit - 1))
        errors = [m for m in inst.messages if m.startswith("[error]")]
        assert errors == [f"[error] long: fmi2SetString: the value of table_file is longer than {limit - 1} characters"]
    finally:
        inst.free()


# ---- FMU state --------------------------------------------------------------------------------------


def drive(inst: FmuInstance, start: int, stop: int, record: bool = True) -> np.ndarray:
    """Steps start..stop-1 with the inputs pv_signal(t_i): the outputs read after each step."""
    u, y = inst.port(*INPUTS), inst.port(*OUTPUTS)
    out = []
    for i in range(start, stop):
        u.set(pv_signal(i * H))
        inst.time = i * H  # t_i and t_i+1 - t_i, as fmpy passes them: t + h is t_i+1 exactly
        inst.step((i + 1) * H - i * H)
        out.append(y.get().copy())  # get() fills one array in place
    return np.array(out)


def test_fmu_state_get_set_and_serialize_reproduce_the_continuation(fmu, folder, tmp_path):
    """A state taken mid-run (the hand latched, the table read) continues bit for bit, set back into
    the instance, deserialized into it, and deserialized into a fresh instance after the file is gone."""
    path = shutil.copy(case_params("table", folder)["table_file"], tmp_path / "state.csv")
    params = case_params("everything", folder) | {"table_file": str(path)}
    inst = FmuInstance(fmu, "state", logging=True)
    try:
        inst.initialize(start_values(params))
        drive(inst, 0, 400)
        state = inst.get_state()
        blob = inst.slave.serializeFMUstate(state)
        first = drive(inst, 400, 1000)
        inst.set_state(state, 400 * H)
        again = drive(inst, 400, 1000)
        inst.set_state(inst.slave.deSerializeFMUstate(blob), 400 * H)
        deserialized = drive(inst, 400, 1000)
        inst.slave.freeFMUstate(state)
    finally:
        inst.free()
    assert np.array_equal(again, first) and np.array_equal(deserialized, first)
    Path(path).unlink()  # the samples are in the state: no file read when it is restored
    fresh = FmuInstance(fmu, "fresh", logging=True)
    try:
        fresh.initialize({})
        fresh.set_state(fresh.slave.deSerializeFMUstate(blob), 400 * H)
        elsewhere = drive(fresh, 400, 1000)
    finally:
        fresh.free()
    assert np.array_equal(elsewhere, first)
    ref = python_reference(case_params("everything", folder))
    assert_close(np.column_stack([ref[401:, 0], first]), ref[401:])


# ---- retune: the Python slave's behaviour -----------------------------------------------------------


def slave_vrs(slave: DisturbanceSkin, names: list[str]) -> list[int]:
    return [slave._names.index(n) for n in names]


class PythonFlavour:
    """DisturbanceSkin driven through its own API, as the FMI layer drives it."""

    def __init__(self, params: dict) -> None:
        self.slave = DisturbanceSkin(instance_name="python", resources="")
        self.slave.setup_experiment(0.0, None, None)
        self.slave.enter_initialization_mode()
        self.set(start_values(params))
        self.slave.exit_initialization_mode()
        assert not self.slave._failed
        self.u, self.y = slave_vrs(self.slave, INPUTS), slave_vrs(self.slave, OUTPUTS)

    def set(self, values: dict) -> list[str]:
        """Set parameters by FMI name; the errors logged."""
        self.slave.log_queue.clear()
        for name, value in values.items():
            vr = self.slave._names.index(name)
            if isinstance(value, str):
                self.slave.set_string([vr], [value])
            else:
                self.slave.set_real([vr], [float(value)])
        return [m.msg for m in self.slave.log_queue]

    def drive(self, start: int, stop: int) -> np.ndarray:
        out = []
        for i in range(start, stop):
            self.slave.set_real(self.u, list(pv_signal(i * H)))
            self.slave.get_real(self.y)  # the outputs the step holds (the FMI layer's refresh)
            assert self.slave.do_step(i * H, (i + 1) * H - i * H)
            out.append(self.slave.get_real(self.y))
        return np.array(out)


def retune_run(fmu: Path, params: dict, change: dict, at: int) -> tuple[np.ndarray, np.ndarray]:
    """Both flavours run to step ``at``, get ``change``, run on: (standalone outputs, Python outputs)."""
    python = PythonFlavour(params)
    inst = FmuInstance(fmu, "retune", logging=True)
    try:
        inst.initialize(start_values(params))
        before = drive(inst, 0, at)
        for name, value in change.items():
            inst.set(name, value)
        out = np.vstack([before, drive(inst, at, STEPS)])
        assert not [m for m in inst.messages if m.startswith("[error]")]
    finally:
        inst.free()
    ref = python.drive(0, at)
    assert python.set(change) == []
    ref = np.vstack([ref, python.drive(at, STEPS)])
    return out, ref


@pytest.mark.parametrize(
    "change",
    [
        {"hand_stiffness": 2000.0, "hand_damping": 1.0},  # the latched grab point kept
        {"sine_A[2]": 9.0, "sine_omega": 20.0, "sine_phi": 1.0},  # the sinusoid changed mid-run
        {"wall_normal[2]": 1.0, "wall_normal[3]": -0.2},
        {"table_file": "OTHER"},  # another file read
        {"table_file": "", "moment_off": 0.8},  # the table off
        {"hand_off": 0.95, "hand_on": 0.9},  # the hand released (an evaluation before hand_on)
    ],
)
def test_retune_mid_run_equals_the_python_flavour(fmu, folder, change):
    params = case_params("everything", folder)
    if change.get("table_file") == "OTHER":
        rows = [[0.3, -4.0, 1.0, 2.0], [0.55, 6.0, -2.0, 0.5], [0.9, 0.0, 3.0, -8.0]]
        change = {"table_file": write_table(folder / "other.csv", rows)}
    out, ref = retune_run(fmu, params, change, 500)
    assert_close(out, ref)
    unchanged = python_reference(params)[1:, 1:]
    assert_close(out[:500], unchanged[:500])
    assert not np.allclose(out[500:], unchanged[500:])  # the change mattered


@pytest.mark.parametrize(
    "change",
    [
        {"hand_off": 0.05},  # HoldingHand's check
        {"pulse_duration": -1.0},  # a declared bound
        {"wall_normal[1]": 0.0, "wall_normal[2]": 0.0, "wall_normal[3]": 0.0},  # Wall's check, at the last element
        {"table_file": "/nonexistent/retune.csv"},
    ],
)
def test_a_refused_retune_keeps_the_old_values_as_the_python_flavour(fmu, folder, change):
    """A retune the core refuses: fmi2Error with the Python flavour's message ("setReal refused, old value
    kept: ..."), the old values kept (the FMI layer then holds the instance in its error state)."""
    params = case_params("everything", folder)
    python = PythonFlavour(params)
    python.drive(0, 500)
    python_errors = python.set(change)
    assert python_errors
    inst = FmuInstance(fmu, "retune", logging=True)
    try:
        inst.initialize(start_values(params))
        drive(inst, 0, 500)
        for name, value in change.items():
            try:
                inst.set(name, value)
            except Exception:  # fmpy raises on fmi2Error
                pass
        errors = [m.removeprefix("[error] retune: ") for m in inst.messages if m.startswith("[error]")]
        assert errors[: len(python_errors)] == python_errors
        for name in change:
            vr = inst.extracted.variables[name].valueReference
            if isinstance(change[name], str):
                assert [s.decode() for s in inst.slave.getString([vr])] == python.slave.get_string([vr])
            else:
                assert inst.slave.getReal([vr]) == python.slave.get_real([vr])
        with pytest.raises(FmuError, match="error"):
            inst.step(H)
    finally:
        inst.free()


# ---- win64 --------------------------------------------------------------------------------------------


def wine_available() -> bool:
    try:
        driver.wine()
        return True
    except ValueError:
        return False


@pytest.mark.skipif(not wine_available(), reason="wine is not installed (apt-get install wine64)")
def test_win64_binary_equals_linux64(folder):
    """One build for linux64 and win64; the win64 binary (under wine) gives the linux64 numbers: the
    shipped cross-check, and every term with a force table read under wine."""
    built = build_standalone(
        folder / "both", robots=[], models=["Disturbance"], platforms=("linux64", "win64"), progress=lambda m: None
    )
    fmu = built["Disturbance"]
    names, linux, _ = driver.run_crosscheck(fmu, "linux64")
    win_names, win, ref = driver.run_crosscheck(fmu, "win64")
    assert win_names == names
    assert_close(win, linux)
    assert_close(win, ref, 1e-9)
    params = case_params("everything", folder)
    times = np.arange(STEPS + 1) * H
    u = np.column_stack([times, [pv_signal(t) for t in times]])
    linux, _ = driver.run(fmu, "linux64", INPUTS, u, OUTPUTS, STEPS, H, start_values(params))
    windows = params | {"table_file": driver._host_path(Path(params["table_file"]), "win64")}
    win, _ = driver.run(fmu, "win64", INPUTS, u, OUTPUTS, STEPS, H, start_values(windows))
    assert_close(win, linux)
    assert_close(win, python_reference(params))
