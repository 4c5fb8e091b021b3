"""The project's FMI 2.0 layer (co_sim/export/fmi_layer/fmi2_layer.c, backend_python.c) on the built FMUs:
what a host can rely on.

Raw FMI calls through ctypes (no fmpy wrapper that raises), so each answer is seen as the host sees it.
The dynamic conformance checker (``dmp-cosim check-fmu``, tests/hosts/test_conformance.py) runs the same kind
of calls in fresh processes and at random; these tests pin each promise down one by one.
"""

from __future__ import annotations

import ctypes
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2Real, fmi2ValueReference

from co_sim.simulation.fmu_instance import ExtractedFmu, FmuError, FmuInstance
from tests.fmu_fixtures import H, build_all

OK, WARNING, DISCARD, ERROR, FATAL = range(5)


@pytest.fixture(scope="module")
def fmus():
    extracted = {name: ExtractedFmu(path) for name, path in build_all().items()}
    yield extracted
    for fmu in extracted.values():
        fmu.cleanup()


class Raw:
    """One instance driven by raw FMI calls; ``messages`` are (status, text) from its logger."""

    def __init__(self, fmu: ExtractedFmu, name: str = "raw", logging: bool = False, guid: str | None = None,
                 resources: str | None = None) -> None:  # fmt: skip
        self.fmu = fmu
        model = fmu.description.coSimulation.modelIdentifier
        self.lib = ctypes.CDLL(str(Path(fmu.unzipdir) / "binaries" / "linux64" / f"{model}.so"))
        self.messages: list[tuple[int, str]] = []

        def log(env, instance, status, category, message):
            self.messages.append((status, (message or b"").decode()))

        self._logger = fmi2CallbackLoggerTYPE(log)
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = self._logger
        libc = ctypes.CDLL(None)
        self._callbacks.allocateMemory = ctypes.cast(libc.calloc, type(self._callbacks.allocateMemory))
        self._callbacks.freeMemory = ctypes.cast(libc.free, type(self._callbacks.freeMemory))
        self.lib.fmi2Instantiate.restype = ctypes.c_void_p
        self.lib.fmi2Instantiate.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p,
                                             ctypes.c_void_p, ctypes.c_int, ctypes.c_int]  # fmt: skip
        uri = resources if resources is not None else Path(fmu.unzipdir, "resources").as_uri()
        self.c = self.lib.fmi2Instantiate(
            name.encode(), 1, (guid or fmu.description.guid).encode(), uri.encode(),
            ctypes.addressof(self._callbacks), 0, int(logging),
        )  # fmt: skip
        self.vr = {v.name: v.valueReference for v in fmu.description.modelVariables}

    def call(self, function: str, *args) -> int:
        f = getattr(self.lib, function)
        f.restype = ctypes.c_int
        return f(ctypes.c_void_p(self.c), *args)

    def init(self) -> None:
        assert (
            self.call("fmi2SetupExperiment", 0, ctypes.c_double(0.0), ctypes.c_double(0.0), 0, ctypes.c_double(0)) == OK
        )
        assert self.call("fmi2EnterInitializationMode") == OK
        assert self.call("fmi2ExitInitializationMode") == OK

    def set_real(self, names_or_vrs, values) -> int:
        vrs = [self.vr[n] if isinstance(n, str) else n for n in names_or_vrs]
        return self.call("fmi2SetReal", (fmi2ValueReference * len(vrs))(*vrs), ctypes.c_size_t(len(vrs)),
                         (fmi2Real * len(vrs))(*values))  # fmt: skip

    def get_real(self, names_or_vrs) -> tuple[int, list[float]]:
        vrs = [self.vr[n] if isinstance(n, str) else n for n in names_or_vrs]
        out = (fmi2Real * len(vrs))()
        status = self.call("fmi2GetReal", (fmi2ValueReference * len(vrs))(*vrs), ctypes.c_size_t(len(vrs)), out)
        return status, list(out)

    def step(self, t: float, h: float = H) -> int:
        return self.call("fmi2DoStep", ctypes.c_double(t), ctypes.c_double(h), 1)

    def free(self) -> None:
        self.lib.fmi2FreeInstance.argtypes = [ctypes.c_void_p]
        self.lib.fmi2FreeInstance(ctypes.c_void_p(self.c))

    def errors(self) -> list[str]:
        return [text for status, text in self.messages if status >= ERROR]


def test_instantiate_refuses_a_wrong_guid_and_a_missing_resource_folder_with_a_message(fmus):
    fmu = fmus["Disturbance"]
    wrong_guid = Raw(fmu, guid="{not-this-fmu}")
    assert wrong_guid.c is None
    assert any("GUID '{not-this-fmu}' is not this FMU's" in m for m in wrong_guid.errors())
    missing = Raw(fmu, resources="file:///no/such/folder")
    assert missing.c is None
    assert any("resource location 'file:///no/such/folder' is not an existing folder" in m for m in missing.errors())


def test_an_illegal_call_is_an_error_naming_the_call_and_the_state(fmus):
    inst = Raw(fmus["Disturbance"])
    try:
        assert inst.step(0.0) == ERROR  # before initialization
        assert inst.errors()[-1] == "fmi2DoStep: not allowed in state instantiated"
        assert inst.call("fmi2ExitInitializationMode") == ERROR  # now in the error state
        assert inst.errors()[-1] == "fmi2ExitInitializationMode: not allowed in state error"
        assert inst.call("fmi2Reset") == OK  # allowed in the error state: back to instantiated
        inst.init()
        assert inst.call("fmi2EnterInitializationMode") == ERROR
        assert inst.errors()[-1] == "fmi2EnterInitializationMode: not allowed in state stepComplete"
    finally:
        inst.free()


def test_value_references_and_types_are_checked_and_outputs_and_fixed_parameters_not_settable(fmus):
    fmu = fmus["CoupledDmp"]
    n = max(v.valueReference for v in fmu.description.modelVariables) + 1
    for vr, text in ((n, f"value reference {n} does not exist"), (0xFFFFFFFF, "value reference 4294967295 does not")):
        inst = Raw(fmu)
        inst.init()
        assert inst.get_real([vr])[0] == ERROR and text in inst.errors()[-1]
        assert inst.get_real([vr])[0] == ERROR  # again, and again: no crash
        inst.free()
    string_vr = next(v.valueReference for v in fmu.description.modelVariables if v.type == "String")
    for case, status_text in (
        (lambda i: i.set_real([string_vr], [1.0]), "is a String variable, not a Real"),
        (lambda i: i.set_real(["y[1]"], [1.0]), "is an output"),
        (
            lambda i: i.set_real(["tau_dmp"], [2.0]),
            "is a fixed parameter, settable only before fmi2ExitInitializationMode",
        ),
    ):
        inst = Raw(fmu)
        inst.init()
        assert case(inst) == ERROR
        assert status_text in inst.errors()[-1]
        inst.free()


def test_a_bad_tunable_value_is_refused_and_the_old_one_kept(fmus):
    with FmuInstance(fmus["Disturbance"], "tunable") as inst:
        inst.initialize({"sine_F0": [1.0, 2.0, 3.0]})
        with pytest.raises(FMICallException, match="fmi2SetReal"):
            inst.set("pulse_duration", -1.0)
        assert "setReal refused, old value kept: pulse_duration" in inst.messages[-1]
        assert inst.get("pulse_duration")[0] == 1.0  # the old value
        assert np.array_equal(inst.get("F"), [1.0, 2.0, 3.0])


def test_a_tunable_value_that_is_good_changes_the_next_step(fmus):
    with FmuInstance(fmus["Disturbance"], "tunable") as inst:
        inst.initialize({"sine_F0": [1.0, 2.0, 3.0]})
        inst.step(H)
        inst.set("sine_F0", [4.0, 5.0, 6.0])
        assert np.array_equal(inst.get("F"), [4.0, 5.0, 6.0])


@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_a_non_finite_parameter_fails_initialization_naming_it(fmus, value):
    inst = Raw(fmus["CoupledDmp"], logging=False)
    try:
        inst.call("fmi2SetupExperiment", 0, ctypes.c_double(0.0), ctypes.c_double(0.0), 0, ctypes.c_double(0))
        inst.call("fmi2EnterInitializationMode")
        assert inst.set_real(["k"], [value]) == OK
        assert inst.call("fmi2ExitInitializationMode") == ERROR
        assert any(f"k must be a finite number > 0, got {value!r}" in m for m in inst.errors())  # logged anyway
    finally:
        inst.free()


def test_no_doStep_runs_away(fmus):
    """h_max has a floor and a doStep at most 10000 sub-steps: a huge step is refused at once."""
    with FmuInstance(fmus["Arm_panda"], "bounded") as inst:
        with pytest.raises(FmuError, match=r"h_max must be a finite number >= 1e-06"):
            inst.initialize({"h_max": 1e-15})
    inst = Raw(fmus["Arm_panda"])
    try:
        inst.init()
        start = time.perf_counter()
        assert inst.step(0.0, 1e6) == DISCARD
        assert time.perf_counter() - start < 1.0
        assert "more than the 10000 allowed per step" in inst.errors()[-1]
        assert inst.step(0.0, H) == ERROR  # stepFailed (FMI 2.0 sec. 4.2.4): restore a state or reset first
        assert inst.errors()[-1] == "fmi2DoStep: not allowed in state stepFailed"
    finally:
        inst.free()


def test_a_state_of_another_fmu_or_a_damaged_one_is_refused(fmus):
    a, b = FmuInstance(fmus["Disturbance"], "a"), FmuInstance(fmus["CoupledDmp"], "b")
    try:
        a.initialize({})
        b.initialize({})
        state = a.slave.getFMUstate()
        blob = bytearray(a.slave.serializeFMUstate(state))
        assert blob[:8] == b"DMPCOSIM"
        with pytest.raises(FMICallException):
            b.slave.deSerializeFMUstate(bytes(blob))
        assert "belongs to another FMU" in b.messages[-1]
        blob[-1] ^= 1
        with pytest.raises(FMICallException):
            a.slave.deSerializeFMUstate(bytes(blob))
        assert "checksum does not match" in a.messages[-1]
    finally:
        a.free()
        b.free()


_EXIT_WITHOUT_FREE = """
import sys
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
md = read_model_description(sys.argv[1])
fmus = [FMU2Slave(guid=md.guid, unzipDirectory=extract(sys.argv[1]), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=f"i{k}") for k in range(2)]
for f in fmus:
    f.instantiate()
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.exitInitializationMode()
    for k in range(20):
        f.doStep(k * 1e-3, 1e-3)
print("done", flush=True)
"""


@pytest.mark.parametrize("name", ["CoupledDmpController_panda", "Arm_panda"])
def test_a_plain_python_host_exits_cleanly_without_freeing(tmp_path, name):
    fmu = build_all()[name]
    for _ in range(3):
        done = subprocess.run([sys.executable, "-c", _EXIT_WITHOUT_FREE, str(fmu)], cwd=tmp_path,
                              capture_output=True, text=True, timeout=120)  # fmt: skip
        assert done.returncode == 0 and done.stdout.strip() == "done", done.stderr[-2000:]


def test_the_fmu_lists_only_the_platform_it_is_built_and_tested_on(fmus):
    for name, fmu in fmus.items():
        with zipfile.ZipFile(fmu.path) as z:
            binaries = sorted(n for n in z.namelist() if n.startswith("binaries/"))
            config = z.read("resources/dmpcosim_fmi.txt").decode()
        assert binaries == [f"binaries/linux64/{name}.so"], binaries
        assert f"guid {fmu.description.guid}" in config
        assert "dmp-cosim FMI layer" in fmu.description.generationTool


def test_the_variable_table_matches_the_model_description(fmus):
    for fmu in fmus.values():
        with zipfile.ZipFile(fmu.path) as z:
            rows = z.read("resources/dmpcosim_fmi.txt").decode().split("variables ", 1)[1].splitlines()[1:]
        table = {int(r.split()[0]): r.split(maxsplit=5) for r in rows if not r.startswith("array ")}
        for v in fmu.description.modelVariables:
            vr, kind, causality, variability, _, name = table[v.valueReference]
            assert (kind, causality, name) == (v.type[0], v.causality[0], v.name)
            assert variability == v.variability[0]


def test_fmpy_simulate_fmu_raises_on_a_bad_start_value_and_takes_an_input_start_value(fmus):
    import fmpy

    with pytest.raises(FMICallException, match="fmi2ExitInitializationMode"):
        fmpy.simulate_fmu(str(fmus["CoupledDmp"].path), start_values={"tau_dmp": -1.0}, stop_time=0.01)
    rows = fmpy.simulate_fmu(str(fmus["CoupledDmp"].path), start_values={"p[1]": 0.1}, stop_time=0.01,
                             output_interval=1e-3)  # fmt: skip
    assert len(rows) == 11 and np.isfinite(rows["e[1]"]).all()


_FAULTY_SLAVE = '''from fmu_sources.interface.declarations import real
from fmu_sources.skins.skin import CoreSkin


class _Core:
    def __init__(self):
        self.steps = 0

    def outputs(self, t, u, y):
        y[0] = 2.0 * u[0]

    def step(self, t, h, u):
        self.steps += 1
        if u[0] > 1.0:
            raise RuntimeError("the core broke down at u = %g" % u[0])

    def get_state(self):
        return [self.steps]

    def set_state(self, state):
        self.steps = int(state[0])


class Faulty(CoreSkin):
    """A core that raises from its step when its input exceeds 1 (dmp-cosim's FMI layer tests)."""

    def declarations(self):
        return [real("u", "input", "input"), real("y", "output", "2 u")]

    def make_core(self, params):
        return _Core()
'''


def test_a_python_exception_in_doStep_is_a_discard_with_its_message_and_the_instance_stays_usable(tmp_path):
    from co_sim.export.fmu_build import compile_export_layer, package_fmu
    from co_sim.export.targets import ROOT

    script = tmp_path / "faulty.py"
    script.write_text(_FAULTY_SLAVE)
    binary = compile_export_layer(tmp_path / "layer.so")
    fmu = ExtractedFmu(package_fmu(script, "Faulty", [ROOT / "fmu_sources"], tmp_path / "Faulty.fmu", binary))
    inst = Raw(fmu)
    try:
        inst.init()
        assert inst.set_real(["u"], [0.5]) == OK and inst.step(0.0) == OK
        state = ctypes.c_void_p()
        assert inst.call("fmi2GetFMUstate", ctypes.byref(state)) == OK
        assert inst.set_real(["u"], [2.0]) == OK
        assert inst.step(H) == DISCARD
        assert "RuntimeError: the core broke down at u = 2" in inst.errors()[-1]
        assert inst.step(H) == ERROR  # stepFailed: no further step ...
        assert inst.errors()[-1] == "fmi2DoStep: not allowed in state stepFailed"
        assert inst.get_real(["y"]) == (OK, [4.0])  # ... but the values can be read
        assert inst.call("fmi2SetFMUstate", state) == OK  # and the state before the failure restored
        assert inst.set_real(["u"], [0.25]) == OK and inst.step(H) == OK
        assert inst.get_real(["y"]) == (OK, [0.5])
        assert inst.call("fmi2Reset") == OK
        inst.init()
        assert inst.step(0.0) == OK
    finally:
        inst.free()
        fmu.cleanup()


def test_the_build_without_a_c_compiler_says_what_to_install(monkeypatch):
    import shutil

    from co_sim.export import fmu_build

    monkeypatch.setattr(shutil, "which", lambda name: None)
    with pytest.raises(
        ValueError, match=r"needs a C compiler .* install gcc or clang \(Debian/Ubuntu: apt-get install gcc\)"
    ):
        fmu_build.c_compiler()


def test_numpy_warnings_of_the_model_go_to_the_logger_not_to_the_host(tmp_path):
    """A model whose construction overflows in numpy: the warning is an fmi2Warning message of the FMU
    (naming where), and no RuntimeWarning reaches the host's warnings (its stderr)."""
    import warnings

    from co_sim.export.fmu_build import compile_export_layer, package_fmu
    from co_sim.export.targets import ROOT

    script = tmp_path / "overflowing.py"
    script.write_text(
        _FAULTY_SLAVE.replace("class Faulty(", "class Overflowing(").replace(
            "        return _Core()",
            "        import numpy\n\n        numpy.array([1e308]) * 10.0\n        return _Core()",
        )
    )
    binary = compile_export_layer(tmp_path / "layer.so")
    fmu = ExtractedFmu(package_fmu(script, "Overflowing", [ROOT / "fmu_sources"], tmp_path / "Overflowing.fmu", binary))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        inst = Raw(fmu, logging=True)
        try:
            inst.init()
            assert inst.step(0.0) == OK
        finally:
            inst.free()
    assert not [w for w in caught if issubclass(w.category, RuntimeWarning)], [str(w.message) for w in caught]
    assert (WARNING, "building the model: numpy floating-point overflow") in inst.messages, inst.messages
    fmu.cleanup()
