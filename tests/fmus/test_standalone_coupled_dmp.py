"""The standalone CoupledDmp FMU (fmu_sources/native/fmu_coupled_dmp.c over reference_generator.c) against the
Python core it reproduces (fmu_sources.cores.coupled_dmp.ReferenceGenerator), driven with the same inputs.

Every parameter of the Python flavour: both formulations and clocks, both regressions (the synthetic motion
and a demo_file), both integrators, coupling on and off, goal_input off (g latched, a later change warned
once) and on (g followed online), the gains and the phase stop; the paper's scenarios' reference settings
(co_sim/scenarios/*.toml); bad parameters and bad demonstration files refused at exitInitializationMode with
the Python's message; the FMU state (get/set, serialized) continuing bit for bit; win64 under wine equal to
linux64.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.validation import validate_fmu

from co_sim.export import driver
from co_sim.export.standalone import build_standalone
from co_sim.simulation.scenarios import SCENARIO_DIR, load_scenario
from fmu_sources.cores.controller import controller_defaults
from fmu_sources.cores.coupled_dmp import REFERENCE_DEFAULTS, ReferenceGenerator

pytestmark = pytest.mark.slow  # builds the standalone FMUs
MODEL = "CoupledDmp"
HAS_WINE = any(Path(p).is_file() for p in driver.WINE_CANDIDATES)
OUTPUTS = [f"{name}[{i}]" for name in ("y", "y_dot", "y_ddot", "y_d", "e") for i in (1, 2, 3)] + ["s", "tau_a"]
INPUTS = [f"p[{i}]" for i in (1, 2, 3)] + [f"g[{i}]" for i in (1, 2, 3)]
FMI_WARNING, FMI_ERROR = 1, 3


# ---- fixtures -----------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def fmu(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("standalone_coupled_dmp")
    return build_standalone(out, robots=[], models=[MODEL], platforms=("linux64",), progress=lambda m: None)[MODEL]


@pytest.fixture(scope="module")
def unzipped(fmu, tmp_path_factory):
    folder = extract(str(fmu), str(tmp_path_factory.mktemp("unzipped")))
    return folder, read_model_description(folder)


@pytest.fixture(scope="module")
def demos(tmp_path_factory) -> dict[str, Path]:
    """Demonstration CSVs in every layout from_csv reads, of a curved motion computed here."""
    folder = tmp_path_factory.mktemp("demos")
    t = np.linspace(0.0, 2.0, 401)
    r = t / t[-1]
    shape = 10 * r**3 - 15 * r**4 + 6 * r**5
    start, goal = np.array([0.1, -0.1, 0.3]), np.array([0.5, 0.3, 0.1])
    bend = 0.05 * np.sin(np.pi * r)[:, None] * np.array([1.0, -1.0, 0.5])
    y = start + shape[:, None] * (goal - start) + bend
    yd = np.gradient(y, t, axis=0)
    ydd = np.gradient(yd, t, axis=0)
    angle = 0.4 * shape
    q = np.column_stack([np.cos(angle / 2), np.zeros_like(t), np.zeros_like(t), np.sin(angle / 2)])
    out = {}

    def write(name: str, header: str | None, columns) -> None:
        data = np.column_stack(columns)
        lines = ([header] if header else []) + [",".join(repr(float(x)) for x in row) for row in data]
        (folder / name).write_text("\n".join(lines) + "\n")
        out[name] = folder / name

    write("positions.csv", None, [t, y])
    write("velocities.csv", "t,x,y,z,dx,dy,dz", [t, y, yd])
    write("full.csv", "# a comment line first\nt,x,y,z,dx,dy,dz,ddx,ddy,ddz", [t, y, yd, ydd])
    write("reordered_pose.csv", "x,y,z,t,qw,qx,qy,qz", [y, t, q])
    # bad ones
    write("not_numeric.csv", "t,x,y,z", [t[:3], y[:3]])
    text = (folder / "not_numeric.csv").read_text().splitlines()
    text[2] = text[2].split(",", 1)[0] + ",abc,0.0,0.0"
    (folder / "not_numeric.csv").write_text("\n".join(text) + "\n")
    write("wrong_count.csv", None, [t[:5], y[:5, :2]])
    write("ragged.csv", "t,x,y,z", [t[:4], y[:4]])
    ragged = (folder / "ragged.csv").read_text().splitlines()
    ragged[3] += ",1.0"
    (folder / "ragged.csv").write_text("\n".join(ragged) + "\n")
    write("unknown_column.csv", "t,x,y,z,w", [t[:4], y[:4], t[:4]])
    write("half_velocity.csv", "t,x,y,z,dx,dy", [t[:4], y[:4], yd[:4, :2]])
    write("one_row.csv", "t,x,y,z", [t[:1], y[:1]])
    write("time_back.csv", "t,x,y,z", [t[[0, 2, 1, 3]], y[:4]])
    write("non_finite.csv", "t,x,y,z", [t[:4], np.where(np.arange(12).reshape(4, 3) == 7, np.inf, y[:4])])
    write("zero_quaternion.csv", "t,x,y,z,qw,qx,qy,qz", [t[:4], y[:4], np.zeros((4, 4))])
    (folder / "empty.csv").write_text("# nothing but a comment\n\n")
    out["empty.csv"] = folder / "empty.csv"
    return out


# ---- driving the FMU and the core ----------------------------------------------------------------------
class Instance:
    """One fmpy FMU2Slave of the standalone FMU with a logger that keeps (status, message)."""

    count = 0

    def __init__(self, unzipped) -> None:
        folder, md = unzipped
        Instance.count += 1
        self.md = md
        self.vars = {v.name: v for v in md.modelVariables}
        self.messages: list[tuple[int, str]] = []

        def log(env, instance, status, category, message):
            self.messages.append((status, (message or b"").decode()))

        self._logger = fmi2CallbackLoggerTYPE(log)
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = self._logger
        libc = ctypes.CDLL(None)
        self._callbacks.allocateMemory = ctypes.cast(libc.calloc, type(self._callbacks.allocateMemory))
        self._callbacks.freeMemory = ctypes.cast(libc.free, type(self._callbacks.freeMemory))
        self.f = FMU2Slave(
            guid=md.guid,
            unzipDirectory=folder,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=f"i{Instance.count}",
        )
        self.f.instantiate(callbacks=self._callbacks, loggingOn=True)
        self.in_vrs = [self.vars[n].valueReference for n in INPUTS]
        self.out_vrs = [self.vars[n].valueReference for n in OUTPUTS]

    def set_parameters(self, params: dict) -> None:
        for name, value in params.items():
            v = self.vars[name]
            if v.type == "Real":
                self.f.setReal([v.valueReference], [float(value)])
            elif v.type == "Integer":
                self.f.setInteger([v.valueReference], [int(value)])
            elif v.type == "Boolean":
                self.f.setBoolean([v.valueReference], [bool(value)])
            else:
                self.f.setString([v.valueReference], [str(value)])

    def initialize(self, params: dict, u0) -> None:
        self.f.setupExperiment(startTime=0.0)
        self.set_parameters(params)
        self.f.setReal(self.in_vrs, list(map(float, u0)))
        self.f.enterInitializationMode()
        self.f.exitInitializationMode()

    def run(self, table: np.ndarray, h: float, first: int = 0) -> np.ndarray:
        """At step i: inputs = table[i], read the outputs, doStep(t_i, h). One row of outputs per step."""
        out = np.empty((len(table) - first, len(OUTPUTS)))
        for i in range(first, len(table)):
            self.f.setReal(self.in_vrs, table[i].tolist())
            out[i - first] = self.f.getReal(self.out_vrs)
            self.f.doStep(currentCommunicationPoint=i * h, communicationStepSize=h)
        return out

    def warnings(self) -> list[str]:
        return [m for s, m in self.messages if s == FMI_WARNING]

    def free(self) -> None:
        self.f.freeInstance()


def core_run(params: dict, table: np.ndarray, h: float) -> tuple[np.ndarray, list[str]]:
    """The Python core driven as the Python flavour's skin drives it: one input array, mutated in place."""
    core = ReferenceGenerator(params)
    warned: list[str] = []
    core.warn = warned.append
    u = np.zeros(6)
    y = np.zeros(17)
    out = np.empty((len(table), 17))
    for i, row in enumerate(table):
        u[:] = row
        core.outputs(i * h, u, y)
        out[i] = y
        core.step(i * h, h, u)
    return out, warned


def inputs_table(g0, steps: int, h: float, tau: float, g_moves: bool = False, g1=None) -> np.ndarray:
    """p along a slow minimum-jerk path from g0 - 0.4 to g0 (1.6 tau), held still over [0.25 tau, 0.5 tau]
    (an obstacle: the error grows past c_sig and the phase stops); g = g0, or, g_moves, stepped to g1 at
    0.6 tau and ramped back halfway over [0.8 tau, tau]."""
    g0 = np.asarray(g0, dtype=float)
    p0 = g0 - np.array([0.4, 0.4, 0.4])
    g1 = g0 + np.array([0.05, -0.08, 0.03]) if g1 is None else np.asarray(g1, dtype=float)
    rows = np.empty((steps, 6))
    for i in range(steps):
        t = i * h
        held = min(t, 0.25 * tau) + max(0.0, t - 0.5 * tau)
        r = min(held / (1.6 * tau), 1.0)
        rows[i, :3] = p0 + (g0 - p0) * (10 * r**3 - 15 * r**4 + 6 * r**5)
        g = g0
        if g_moves and t >= 0.6 * tau:
            ramp = min(max((t - 0.8 * tau) / (0.2 * tau), 0.0), 1.0)
            g = g1 + 0.5 * ramp * (g0 - g1)
        rows[i, 3:] = g
    return rows


def assert_close(got: np.ndarray, ref: np.ndarray, rel: float = 1e-12) -> None:
    worst = float((np.abs(got - ref) / np.maximum(np.abs(ref), 1.0)).max())
    assert worst <= rel, f"worst relative deviation {worst:.3e} > {rel:.0e}"


def compare(unzipped, params: dict, g0=None, h: float = 2e-3, g_moves: bool = False, duration: float = 1.4):
    """The FMU and the core over duration * tau_dmp with the same inputs; the phase stop must have acted."""
    g0 = REFERENCE_DEFAULTS["g"] if g0 is None else g0
    tau = float(params.get("tau_dmp", REFERENCE_DEFAULTS["tau_dmp"]))
    steps = int(round(duration * tau / h))
    table = inputs_table(g0, steps, h, tau, g_moves)
    ref, ref_warnings = core_run(params, table, h)
    inst = Instance(unzipped)
    try:
        inst.initialize(params, table[0])
        got = inst.run(table, h)
        warnings = inst.warnings()
    finally:
        inst.free()
    assert_close(got, ref)
    tau_a = ref[:, 16]
    assert tau_a.max() > 2.0 * tau, "the inputs should make the phase stop act"
    assert warnings == ref_warnings
    return ref, warnings


# ---- the interface and the shipped cross-check -----------------------------------------------------------
def test_validates(fmu):
    assert validate_fmu(str(fmu)) == []


def test_crosscheck_linux64(fmu):
    names, table, ref = driver.run_crosscheck(fmu, "linux64")
    assert table.shape == ref.shape
    assert float((np.abs(table[:, 1:] - ref[:, 1:]) / np.maximum(np.abs(ref[:, 1:]), 1.0)).max()) <= 1e-9


# ---- every option, against the core --------------------------------------------------------------------
OPTION_SETS = {
    "defaults": {},
    "conventional": {"coupling": False},
    "classic": {"formulation": "classic"},
    "classic_exponential": {"formulation": "classic", "canonical_clock": "exponential"},
    "bio_linear": {"canonical_clock": "linear"},
    "bio_exponential_explicit": {"canonical_clock": "exponential", "alpha_s": 6.0},
    "lwr": {"regression": "lwr"},
    "classic_lwr": {"formulation": "classic", "regression": "lwr"},
    "euler": {"integrator": "euler"},
    "euler_classic_conventional": {"integrator": "euler", "formulation": "classic", "coupling": False},
    "gains": {"k": 900.0, "d": 60.0, "tau_dmp": 3.0, "n_kernels": 12},
    "many_kernels": {"n_kernels": 80},
    "two_kernels": {"n_kernels": 2},
    "phase_stop": {"a_sig": 120.0, "c_sig": 0.08},
    "no_phase_stop_slope": {"a_sig": 0.0, "c_sig": 0.05},
    "phase_stop_off": {"phase_stop": False, "c_sig": 0.01},  # on, c_sig = 1 cm would stop the phase at once
}


@pytest.mark.parametrize("name", list(OPTION_SETS))
def test_options_equal_core(unzipped, name):
    params = OPTION_SETS[name]
    if params.get("a_sig") == 0.0 or params.get("phase_stop") is False:  # tau_a = 2 tau or tau throughout:
        # no stop to look for, just the numbers
        tau = REFERENCE_DEFAULTS["tau_dmp"]
        table = inputs_table(REFERENCE_DEFAULTS["g"], 2000, 2e-3, tau)
        ref, _ = core_run(params, table, 2e-3)
        inst = Instance(unzipped)
        try:
            inst.initialize(params, table[0])
            assert_close(inst.run(table, 2e-3), ref)
        finally:
            inst.free()
        return
    compare(unzipped, params)


def test_one_millisecond_steps(unzipped):
    compare(unzipped, {}, h=1e-3)


@pytest.mark.parametrize("layout", ["positions.csv", "velocities.csv", "full.csv", "reordered_pose.csv"])
@pytest.mark.parametrize("regression", ["least_squares", "lwr"])
def test_demo_file_equal_core(unzipped, demos, layout, regression):
    compare(unzipped, {"demo_file": str(demos[layout]), "regression": regression})


@pytest.mark.parametrize(
    "extra",
    [
        {"formulation": "classic"},
        {"goal_input": True},
        {"formulation": "classic", "goal_input": True, "alpha_g": 15.0, "regression": "lwr"},
        {"integrator": "euler", "coupling": False, "tau_dmp": 2.5},
    ],
    ids=["classic", "goal_input", "classic_goal_input_lwr", "euler_conventional"],
)
def test_demo_file_options(unzipped, demos, extra):
    compare(unzipped, {"demo_file": str(demos["velocities.csv"]), **extra}, g_moves=extra.get("goal_input", False))


@pytest.mark.parametrize("goal_input", [False, True])
def test_demo_file_other_goal(unzipped, demos, goal_input):
    """The g input set before initialization to a goal other than its start (the core is built with the
    declared start, as the Python flavour's, and placed with the input at the first outputs)."""
    compare(unzipped, {"demo_file": str(demos["full.csv"]), "goal_input": goal_input}, g0=(0.55, -0.065, 0.56))


@pytest.mark.parametrize(
    "params", [{}, {"demo_file": "velocities.csv", "formulation": "classic"}], ids=["synthetic", "demo"]
)
def test_initialization_mode_outputs(unzipped, demos, monkeypatch, params):
    """In Initialization Mode the outputs come from a provisional model for the inputs set so far (the
    motion at rest at p), as the Python core gives them before its first step."""
    monkeypatch.chdir(demos["velocities.csv"].parent)
    table = inputs_table((0.3, 0.1, 0.4), 3, 1e-3, 4.0)
    inst = Instance(unzipped)
    try:
        inst.f.setupExperiment(startTime=0.0)
        inst.set_parameters(params)
        inst.f.enterInitializationMode()
        for row in table:
            inst.f.setReal(inst.in_vrs, row.tolist())
            got = np.array(inst.f.getReal(inst.out_vrs))
            core = ReferenceGenerator(params)
            ref = np.zeros(17)
            core.outputs(0.0, row.copy(), ref)
            assert_close(got, ref)
        inst.f.exitInitializationMode()
        assert [m for s, m in inst.messages if s >= FMI_WARNING] == []
    finally:
        inst.free()


def test_initialization_mode_bad_parameter_silent(unzipped):
    """A bad parameter makes no provisional model and no message until exitInitializationMode."""
    inst = Instance(unzipped)
    try:
        inst.f.setupExperiment(startTime=0.0)
        inst.set_parameters({"demo_file": "/no/such/demo.csv"})
        inst.f.enterInitializationMode()
        inst.f.getReal(inst.out_vrs)
        assert [m for s, m in inst.messages if s >= FMI_WARNING] == []
        with pytest.raises(FMICallException):
            inst.f.exitInitializationMode()
        assert (FMI_ERROR, python_message({"demo_file": "/no/such/demo.csv"})) in inst.messages
    finally:
        inst.free()


def test_demo_file_relative_to_working_directory(unzipped, demos, monkeypatch):
    """The Python flavour opens demo_file with pathlib: a relative name is relative to the host's working
    directory (not the FMU's resources); so does the standalone FMU."""
    monkeypatch.chdir(demos["full.csv"].parent)
    compare(unzipped, {"demo_file": "full.csv", "regression": "lwr"})


def test_goal_latched_and_warned_once(unzipped):
    ref, warnings = compare(unzipped, {}, g_moves=True)
    assert len(warnings) == 1 and warnings[0].startswith("g changed to [")


@pytest.mark.parametrize(
    "extra",
    [{}, {"alpha_g": 8.0}, {"formulation": "classic"}, {"canonical_clock": "linear", "integrator": "euler"}],
    ids=["bio", "slow_filter", "classic", "linear_euler"],
)
def test_goal_followed_online(unzipped, extra):
    ref, warnings = compare(unzipped, {"goal_input": True, **extra}, g_moves=True)
    assert warnings == []


def scenario_settings() -> dict[str, dict]:
    """The reference parameters the shipped scenarios give (their controller's, with its robot's defaults)."""
    sets: dict[str, dict] = {}
    for path in sorted(SCENARIO_DIR.glob("*.toml")):
        scenario = load_scenario(str(path))
        for scheme in scenario.schemes:
            for component in scenario.scheme_system(scheme).components:
                if not component.fmu.startswith("CoupledDmp"):
                    continue
                robot = component.fmu.removeprefix("CoupledDmpController_") if "_" in component.fmu else ""
                base = controller_defaults(robot) if robot else REFERENCE_DEFAULTS
                values = {k: v for k, v in base.items() if k in REFERENCE_DEFAULTS}
                values.update({k: v for k, v in component.parameters.items() if k in REFERENCE_DEFAULTS})
                settings = {k: v for k, v in values.items() if v != REFERENCE_DEFAULTS[k]}
                key = repr(sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in values.items()))
                sets.setdefault(key, {**settings, "_name": f"{path.stem}:{scheme}", "_g": values["g"]})
    return {s.pop("_name"): s for s in sets.values()}


SCENARIOS = scenario_settings()


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_scenario_settings(unzipped, name):
    settings = dict(SCENARIOS[name])
    g0 = settings.pop("_g")
    settings.pop("g", None)  # an input: its value is set before initialization (inputs_table row 0)
    compare(unzipped, settings, g0=g0, g_moves=bool(settings.get("goal_input")))


def test_scenarios_found():
    assert len(SCENARIOS) >= 3  # the paper's Sec. IV (both schemes), the Panda's, the moving goal


# ---- errors --------------------------------------------------------------------------------------------
def python_message(params: dict) -> str:
    """What the Python flavour's skin logs for params (CoreSkin._build_core)."""
    try:
        ReferenceGenerator(params)
    except ValueError as err:
        return f"bad parameter: {err}"
    raise AssertionError(f"the Python core accepts {params}")


def refused(unzipped, params: dict) -> list[tuple[int, str]]:
    inst = Instance(unzipped)
    try:
        inst.f.setupExperiment(startTime=0.0)
        inst.set_parameters(params)
        inst.f.enterInitializationMode()
        with pytest.raises(FMICallException) as info:
            inst.f.exitInitializationMode()
        assert info.value.status == FMI_ERROR
        return inst.messages
    finally:
        inst.free()


BAD_PARAMETERS = {
    "tau_zero": {"tau_dmp": 0.0},
    "k_negative": {"k": -1.0},
    "d_zero": {"d": 0.0},
    "alpha_s_negative": {"alpha_s": -4.0},
    "a_sig_negative": {"a_sig": -1.0},
    "c_sig_zero": {"c_sig": 0.0},
    "one_kernel": {"n_kernels": 1},
    "too_many_kernels": {"n_kernels": 1001},
    "formulation": {"formulation": "ijspeert"},
    "clock": {"canonical_clock": "fast"},
    "regression": {"regression": "svd"},
    "integrator": {"integrator": "rk45"},
    "alpha_g_zero": {"alpha_g": 0.0},
}


@pytest.mark.parametrize("name", list(BAD_PARAMETERS))
def test_bad_parameter(unzipped, name):
    params = BAD_PARAMETERS[name]
    assert (FMI_ERROR, python_message(params)) in refused(unzipped, params)


BAD_DEMOS = [
    "not_numeric.csv",
    "wrong_count.csv",
    "ragged.csv",
    "unknown_column.csv",
    "half_velocity.csv",
    "one_row.csv",
    "time_back.csv",
    "non_finite.csv",
    "zero_quaternion.csv",
    "empty.csv",
    "missing.csv",
]


@pytest.mark.parametrize("name", BAD_DEMOS)
def test_bad_demo_file(unzipped, demos, name):
    path = demos.get(name, demos["full.csv"].parent / name)
    params = {"demo_file": str(path)}
    assert (FMI_ERROR, python_message(params)) in refused(unzipped, params)


def test_fixed_parameter_refused_after_initialization(unzipped):
    """CoupledDmp's parameters are fixed (CoupledDmpSkin.tunable_parameters is False): setting one after
    initialization is an error, as in the Python flavour (the shared FMI layer's message)."""
    inst = Instance(unzipped)
    try:
        table = inputs_table(REFERENCE_DEFAULTS["g"], 10, 1e-3, 4.0)
        inst.initialize({}, table[0])
        inst.run(table, 1e-3)
        with pytest.raises(FMICallException):
            inst.f.setReal([inst.vars["tau_dmp"].valueReference], [3.0])
        assert any("fixed parameter" in m for s, m in inst.messages if s == FMI_ERROR)
    finally:
        inst.free()


# ---- FMU state -------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "params",
    [{}, {"goal_input": True, "formulation": "classic"}, {"integrator": "euler", "regression": "lwr"}],
    ids=["defaults", "goal_input_classic", "euler_lwr"],
)
def test_fmu_state_continuation(unzipped, params):
    h, tau = 2e-3, 4.0
    table = inputs_table(REFERENCE_DEFAULTS["g"], 2400, h, tau, g_moves=True)
    split = 700
    inst = Instance(unzipped)
    other = Instance(unzipped)
    try:
        inst.initialize(params, table[0])
        start_state = inst.f.getFMUstate()  # before the latch
        head = inst.run(table[:split], h)
        state = inst.f.getFMUstate()
        blob = inst.f.serializeFMUstate(state)
        tail = inst.run(table, h, first=split)
        ref, _ = core_run(params, table, h)
        assert_close(np.vstack([head, tail]), ref)
        # set back: the same continuation, bit for bit
        inst.f.setFMUstate(state)
        assert np.array_equal(inst.run(table, h, first=split), tail)
        inst.f.setFMUstate(start_state)
        assert np.array_equal(inst.run(table[:split], h), head)
        # serialized, into another instance (initialized with the defaults: the state carries the parameters)
        other.initialize({}, table[0])
        restored = other.f.deSerializeFMUstate(blob)
        other.f.setFMUstate(restored)
        assert np.array_equal(other.run(table, h, first=split), tail)
        other.f.freeFMUstate(restored)
        inst.f.freeFMUstate(state)
        inst.f.freeFMUstate(start_state)
    finally:
        inst.free()
        other.free()


# ---- win64 -----------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def both_platforms(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("standalone_coupled_dmp_win64")
    return build_standalone(out, robots=[], models=[MODEL], platforms=("linux64", "win64"), progress=lambda m: None)[
        MODEL
    ]


@pytest.mark.skipif(not HAS_WINE, reason="wine is not installed")
def test_win64_equals_linux64(both_platforms, demos):
    names, win, ref = driver.run_crosscheck(both_platforms, "win64")
    _, linux, _ = driver.run_crosscheck(both_platforms, "linux64")
    assert_close(win[:, 1:], linux[:, 1:])
    assert float((np.abs(win[:, 1:] - ref[:, 1:]) / np.maximum(np.abs(ref[:, 1:]), 1.0)).max()) <= 1e-9
    # a learned demonstration, the goal followed online and the phase stop, in both binaries and in the core
    # sampled as the driver samples (the outputs at t_k+1 for the inputs u_k held)
    h, tau = 2e-3, 4.0
    table = inputs_table(REFERENCE_DEFAULTS["g"], 2000, h, tau, g_moves=True)
    params = {"demo_file": str(demos["full.csv"]), "regression": "lwr", "goal_input": True}
    core = ReferenceGenerator(params)
    u, y = table[0].copy(), np.zeros(17)
    core.outputs(0.0, u, y)
    held = [y.copy()]
    for k in range(len(table) - 1):
        u[:] = table[k]
        core.step(k * h, h, u)
        core.outputs((k + 1) * h, u, y)
        held.append(y.copy())
    runs = {}
    for platform in ("linux64", "win64"):
        starts = {**params, "demo_file": driver._host_path(demos["full.csv"], platform), **dict(zip(INPUTS, table[0]))}
        rows = np.column_stack([np.arange(len(table)) * h, table])
        runs[platform], _ = driver.run(both_platforms, platform, INPUTS, rows, OUTPUTS, len(table) - 1, h, starts)
    assert_close(runs["linux64"][:, 1:], np.array(held))
    assert_close(runs["win64"][:, 1:], runs["linux64"][:, 1:])
