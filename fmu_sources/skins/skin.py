"""The thin FMI skin shared by every FMU of the project: variables, validation, state, modelDescription.

A concrete slave says which core it wraps (``declarations()`` and ``make_core(params)``); the skin
maps the declared variables to FMI scalar variables and forwards the FMI calls:

* value references: inputs first, then outputs, then parameters, in one float64 array (``_real``)
  that the FMI layer (``co_sim/export/fmi_layer``) reads and writes directly: Real inputs are written
  into it, outputs read from it, with no Python call and no allocation;
* the layer calls the ``fmi_*`` methods (through :mod:`fmu_sources.skins.export_adapter`) and
  gets its codes back: ``fmi_refresh`` computes the outputs for the state and the *current*
  inputs (direct feedthrough where the core has it), ``fmi_do_step(t, h)`` advances the core with
  the inputs held over [t, t + h] (discard when the core refused before any change, "step failed"
  when it failed midway), ``fmi_set_values`` stores parameters and, after initialization, checks a
  tunable one at once (refused: error, the old value kept);
* ``exitInitializationMode`` builds the core from the parameters, which checks each against its
  declaration (``fmu_sources.interface.checks.check_value``: kind, size, min/max, choices); a bad one is logged
  with status fmi2Error, naming the variable, its value and what is allowed;
* the modelDescription carries each Real and Integer variable's declared ``min``, ``max`` and
  ``nominal``, so a host can show and check the ranges;
* in Initialization Mode the outputs are already computed (``initial="calculated"``): a provisional
  core is built from the parameters and inputs set so far (silently: a bad parameter is reported
  at ``exitInitializationMode``), so a host that propagates values before leaving Initialization
  Mode (fmpy's container, SSP hosts) sees consistent outputs, not start values;
* ``canGetAndSetFMUstate``: the state is the core's full internal state plus every variable value,
  as JSON-able lists (serialisable with no pickle).

The checks of inputs and outputs (finite, else the step refused or the last outputs kept) are the
FMI layer's, in C, before and after these calls. pythonfmu's slave API (``get_real``, ``do_step``,
...) stays, on the same methods, for a Python host of the slave object itself.
"""

from __future__ import annotations

from pathlib import Path
from xml.etree.ElementTree import Element, SubElement

import numpy as np
from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Initial, Fmi2Status

from fmu_sources.interface.declarations import Variable
from fmu_sources.interface.units import UNITS
from fmu_sources.skins.export_adapter import DISCARD, ERROR, MESSAGES, OK, STEP_FAILED

STEP_SIZE = 1e-3  # DefaultExperiment step: the paper's 1 kHz control loop


class VariableLayout:
    """The FMI scalar variables of a slave class, one per value reference: inputs, then outputs, then
    parameters, each vector declaration ``name`` as ``name[1]`` ... ``name[n]``.

    Made once per concrete slave class from its ``declarations()`` (which do not change for a class:
    a robot slave's robot is the one bundled with its FMU) and shared by its instances, so that an
    fmi2Instantiate does not rebuild and re-sort the declarations (fewer objects made per instance).
    """

    def __init__(self, decls: list[Variable]) -> None:
        order = {"input": 0, "output": 1, "parameter": 2}
        self.decls = tuple(sorted(decls, key=lambda d: order[d.causality]))
        names, kinds, causal, units, starts, descs, owners = [], [], [], [], [], [], []
        for d in self.decls:
            for name, unit, start in zip(d.element_names(), d.element_units(), d.element_starts()):
                names.append(name)
                kinds.append(d.kind)
                causal.append(d.causality)
                units.append(unit)
                starts.append(start)
                descs.append(d.description if d.size == 0 else f"{d.description} ({name})")
                owners.append(d)
        self.names, self.kinds, self.causality, self.units = tuple(names), tuple(kinds), tuple(causal), tuple(units)
        self.starts, self.descriptions, self.owners = tuple(starts), tuple(descs), tuple(owners)
        self.n_in = causal.count("input")
        self.n_out = causal.count("output")
        #: the start values: Real ones by value reference (each instance copies it), the others by vr
        self.real_starts = np.array([float(v) if k == "Real" else 0.0 for k, v in zip(kinds, starts)])
        self.other_starts = {vr: v for vr, (k, v) in enumerate(zip(kinds, starts)) if k != "Real"}

    @staticmethod
    def of_skin(slave: CoreSkin) -> VariableLayout:
        """The layout of ``type(slave)``, made from ``slave.declarations()`` at its first instance."""
        cls = type(slave)
        layout = cls.__dict__.get("_variable_layout")
        if layout is None:
            layout = VariableLayout(slave.declarations())
            cls._variable_layout = layout
        return layout


class CoreSkin(Fmi2Slave):
    """Base of the project's FMUs: subclasses define ``declarations`` and ``make_core``."""

    # author, license and version: written into each FMU's class by the build, from pyproject.toml
    # (co_sim.export.targets.project_metadata), the one place they are kept; none here.
    #: parameters may change between steps (the core is rebuilt, its state kept)
    tunable_parameters = False
    #: outputs depend on the inputs at the same instant (direct feedthrough)
    feedthrough = True
    #: seconds of the DefaultExperiment
    default_stop_time = 10.0

    # -- what a concrete slave provides ---------------------------------------------------------
    def declarations(self) -> list[Variable]:
        raise NotImplementedError

    def make_core(self, params: dict):
        raise NotImplementedError

    # -- construction ---------------------------------------------------------------------------
    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.description = ((type(self).__doc__ or "").strip().splitlines() or [type(self).__name__])[0]
        layout = VariableLayout.of_skin(self)
        self._decls, self._starts, self._units = layout.decls, layout.starts, layout.units
        self._names, self._kinds, self._causality = layout.names, layout.kinds, layout.causality
        self._owners = layout.owners  # the declaration of each value reference (its bounds)
        self._n_in = layout.n_in
        self._n_out = layout.n_out
        self._real = layout.real_starts.copy()
        self._other: dict[int, object] = dict(layout.other_starts)
        self._inputs = self._real[: self._n_in]
        self._outputs = self._real[self._n_in : self._n_in + self._n_out]
        self._time = 0.0
        self._core = None
        self._failed = ""  # sticky: bad parameters, a failed step
        self._initializing = False  # between enterInitializationMode and exitInitializationMode
        rows = zip(layout.names, layout.kinds, layout.causality, layout.descriptions)
        for vr, (name, kind, causality, description) in enumerate(rows):
            self._register(vr, name, kind, causality, description)

    def _register(self, vr: int, name: str, kind: str, causality: str, description: str) -> None:
        cls = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}[kind]
        if causality == "input":
            extra = dict(causality=Fmi2Causality.input, variability=Fmi2Variability.continuous)
        elif causality == "output":
            extra = dict(
                causality=Fmi2Causality.output, variability=Fmi2Variability.continuous, initial=Fmi2Initial.calculated
            )
        else:
            variability = Fmi2Variability.tunable if self.tunable_parameters else Fmi2Variability.fixed
            extra = dict(causality=Fmi2Causality.parameter, variability=variability, initial=Fmi2Initial.exact)
        if kind == "Real":
            getter = lambda vr=vr: float(self._real[vr])  # noqa: E731
        else:
            getter = lambda vr=vr: self._other[vr]  # noqa: E731
        var = cls(name, description=description, getter=getter, setter=lambda v: None, **extra)
        self.register_variable(var, nested=False)
        assert var.value_reference == vr

    # -- parameters and the core ----------------------------------------------------------------
    def parameters(self) -> dict:
        """{base name: value} of every parameter (vectors as numpy arrays)."""
        params: dict = {}
        vr = self._n_in + self._n_out
        for d in self._decls:
            if d.causality != "parameter":
                continue
            n = max(d.size, 1)
            if d.kind == "Real":
                values = self._real[vr : vr + n].copy()
                params[d.name] = values if d.size else float(values[0])
            else:
                params[d.name] = self._other[vr]
            vr += n
        return params

    def _numpy_warnings_logged(self, where: str) -> np.errstate:
        """numpy's floating-point warnings (overflow, invalid, ...) raised inside the block go to the
        FMU's logger as fmi2Warning, naming ``where``, instead of the host's stderr. Used on the calls
        that build a model or its first outputs (the step loop runs compiled kernels, which give none;
        an errstate there would cost about 2 us a call)."""

        def log(kind: str, flag: int) -> None:
            self.log(f"{where}: numpy floating-point {kind}", Fmi2Status.warning)

        return np.errstate(all="call", call=log)

    def _build_core(self) -> None:
        try:
            with self._numpy_warnings_logged("building the model"):
                self._core = self.make_core(self.parameters())  # checks every parameter (fmu_sources.interface.checks)
            self._failed = ""
        except ValueError as err:
            self._core = None
            self._failed = f"bad parameter: {err}"
            self.log(self._failed, Fmi2Status.error)
        except Exception as err:  # any other failure is reported the same way, naming it
            self._core = None
            self._failed = f"could not build the model: {type(err).__name__}: {err}"
            self.log(self._failed, Fmi2Status.error)

    def _provisional_core(self) -> bool:
        """Initialization Mode: a core from the values set so far, for the outputs only (no log)."""
        try:
            with self._numpy_warnings_logged("building the model"):
                self._core = self.make_core(self.parameters())
        except Exception:  # reported by the real build at exitInitializationMode
            self._core = None
        return self._core is not None

    def _fail(self, message: str) -> None:
        self._failed = message
        self.log(message, Fmi2Status.error)

    def _code(self, code: int) -> int:
        return code | MESSAGES if self.log_queue else code

    def _store(self, kind: str, vrs: list[int], values: list) -> None:
        if kind == "R":
            self._real[vrs] = values
        else:
            convert = {"I": int, "B": bool, "S": str}[kind]
            for vr, value in zip(vrs, values):
                self._other[vr] = convert(value)

    # -- the calls of the FMI export layer (fmu_sources.skins.export_adapter) -----------------------
    def fmi_values(self) -> np.ndarray:
        """The float64 array of every Real value, indexed by value reference (written by the C layer)."""
        return self._real

    def fmi_refresh(self, inputs_changed: int) -> int:
        """Outputs for the current state and inputs, written into the value array.

        The C layer calls this only with finite inputs, and checks the outputs it gets (a NaN is
        replaced by the last finite outputs, and the call answered fmi2Discard).
        """
        core = self._core
        if core is None:
            if not (self._initializing and not self._failed and self._provisional_core()):
                return self._code(OK)  # no model yet (bad parameters, reported at exitInitializationMode)
            core = self._core
        try:
            core.outputs(self._time, self._inputs, self._outputs)
        except Exception as err:
            self.log(f"outputs at t = {self._time}: {type(err).__name__}: {err}", Fmi2Status.error)
            return self._code(DISCARD)
        return MESSAGES if self.log_queue else OK

    def fmi_do_step(self, t: float, h: float, inputs_changed: int) -> int:
        """doStep with finite inputs (the C layer checked them): discard when the core refused the
        step before any change (ValueError), step failed when it failed midway.

        Without direct feedthrough the outputs are computed here, right after the step, so the
        C layer serves the next getReal from the value array.
        """
        core = self._core
        if core is None or self._failed:
            self.log(f"doStep at t = {t} refused: {self._failed or 'not initialized'}", Fmi2Status.error)
            return self._code(DISCARD)
        try:
            core.step(t, h, self._inputs)
        except ValueError as err:  # refused by the core before any change (e.g. too many sub-steps)
            self.log(f"doStep at t = {t} refused: {err}", Fmi2Status.error)
            return self._code(DISCARD)
        except Exception as err:
            self._fail(f"doStep at t = {t} failed: {type(err).__name__}: {err}")
            return self._code(STEP_FAILED)
        self._time = t + h
        if not self.feedthrough:
            try:
                core.outputs(self._time, self._inputs, self._outputs)
            except Exception as err:
                self._fail(f"outputs after the doStep at t = {t}: {type(err).__name__}: {err}")
                return self._code(STEP_FAILED)
        return MESSAGES if self.log_queue else OK

    def fmi_exit_initialization_mode(self) -> int:
        """The model from the start values, and its initial outputs: start values for which they
        cannot be computed are refused here (fmi2Error), with the model's message."""
        self.exit_initialization_mode()
        if not self._failed:
            try:
                with self._numpy_warnings_logged("the initial outputs"):
                    self._core.outputs(self._time, self._inputs, self._outputs)
            except Exception as err:
                self._fail(f"outputs at t = {self._time}: {type(err).__name__}: {err}")
        return self._code(ERROR if self._failed else OK)

    def fmi_set_values(self, kind: str, vrs: list[int], values: list) -> int:
        """Parameters (or non-Real values). Before the model exists they are stored (and checked at
        exitInitializationMode); after, a tunable value is checked at once by rebuilding the core
        with its state: a value the core refuses is answered with error, naming it, and the old
        values are kept."""
        if self._core is None or self._initializing:
            self._store(kind, vrs, values)
            if self._initializing:
                self._core = None  # the provisional core is rebuilt from the new values when read
            return self._code(OK)
        old_real, old_other = self._real.copy(), dict(self._other)
        self._store(kind, vrs, values)
        try:
            with self._numpy_warnings_logged("setting a parameter"):
                core = self.make_core(self.parameters())
            core.set_state(self._core.get_state())
        except Exception as err:
            self._real[:] = old_real
            self._other = old_other
            self.log(f"setReal refused, old value kept: {err}", Fmi2Status.error)
            return self._code(ERROR)
        self._core = core
        return self._code(OK)

    # -- pythonfmu's slave API, on the same mechanism (a Python host of the slave object itself) -----
    def setup_experiment(self, start_time, stop_time, tolerance):
        self._time = float(start_time)

    def enter_initialization_mode(self):
        self._initializing = True

    def exit_initialization_mode(self):
        self._initializing = False
        self._build_core()

    def do_step(self, current_time: float, step_size: float) -> bool:
        return self.fmi_do_step(current_time, step_size, 1) & 0xFF == OK

    def get_real(self, vrs):
        self.fmi_refresh(1)
        real = self._real
        return [float(real[vr]) for vr in vrs]

    def set_real(self, vrs, values):
        if all(vr < self._n_in for vr in vrs):
            self._store("R", list(vrs), list(values))
        else:
            self.fmi_set_values("R", list(vrs), list(values))

    def _get_other(self, vrs, default):
        other = self._other
        return [other.get(vr, default) for vr in vrs]

    def get_integer(self, vrs):
        return [int(v) for v in self._get_other(vrs, 0)]

    def get_boolean(self, vrs):
        return [bool(v) for v in self._get_other(vrs, False)]

    def get_string(self, vrs):
        return [str(v) for v in self._get_other(vrs, "")]

    def set_integer(self, vrs, values):
        self.fmi_set_values("I", list(vrs), list(values))

    def set_boolean(self, vrs, values):
        self.fmi_set_values("B", list(vrs), list(values))

    def set_string(self, vrs, values):
        self.fmi_set_values("S", list(vrs), list(values))

    # -- FMU state ------------------------------------------------------------------------------
    def _get_fmu_state(self) -> dict:
        return {
            "time": self._time,
            "real": self._real.tolist(),
            "other": {str(k): v for k, v in self._other.items()},
            "core": None if self._core is None else list(self._core.get_state()),
            "failed": self._failed,
        }

    def _set_fmu_state(self, state: dict) -> None:
        self._time = float(state["time"])
        self._real[:] = state["real"]
        self._other = {int(k): v for k, v in state["other"].items()}
        self._failed = state["failed"]
        if state["core"] is None:
            self._core = None
        else:
            if self._core is None:
                self._build_core()
            if self._core is not None:
                self._core.set_state(state["core"])

    # -- modelDescription -----------------------------------------------------------------------
    def to_xml(self, model_options=None) -> Element:
        """pythonfmu's modelDescription completed: units, DefaultExperiment, dependencies."""
        root = super().to_xml(model_options or {})
        used = sorted(set(u for u, k in zip(self._units, self._kinds) if k == "Real"))
        unit_defs = Element("UnitDefinitions")
        for name in used:
            unit = SubElement(unit_defs, "Unit", name=name)
            base = UNITS[name]
            if base:
                SubElement(unit, "BaseUnit", {k: str(v) for k, v in base.items()})
        children = list(root)
        cosim_index = [c.tag for c in children].index("CoSimulation")
        root.insert(cosim_index + 1, unit_defs)
        for old in root.findall("DefaultExperiment"):
            root.remove(old)
        experiment = Element(
            "DefaultExperiment", startTime="0.0", stopTime=str(self.default_stop_time), stepSize=str(STEP_SIZE)
        )
        variables_index = [c.tag for c in root].index("ModelVariables")
        root.insert(variables_index, experiment)
        for sv in root.find("ModelVariables"):
            vr = int(sv.get("valueReference"))
            kind = self._kinds[vr]
            if kind == "Real":
                sv.find("Real").set("unit", self._units[vr])
            if kind in ("Real", "Integer"):
                _write_bounds(sv.find(kind), self._owners[vr])
        structure = root.find("ModelStructure")
        for child in list(structure):
            structure.remove(child)
        outputs = SubElement(structure, "Outputs")
        inputs = " ".join(str(vr + 1) for vr in range(self._n_in))
        depends = inputs if self.feedthrough else ""
        for vr in range(self._n_in, self._n_in + self._n_out):
            SubElement(outputs, "Unknown", index=str(vr + 1), dependencies=depends)
        initial = SubElement(structure, "InitialUnknowns")
        for vr in range(self._n_in, self._n_in + self._n_out):
            SubElement(initial, "Unknown", index=str(vr + 1))
        return root

    # -- documentation --------------------------------------------------------------------------
    def variable_table(self) -> list[tuple[str, str, str, str, str]]:
        """(name, causality, type, unit, description) of every variable, for the documentation."""
        rows = []
        for vr, name in enumerate(self._names):
            rows.append((name, self._causality[vr], self._kinds[vr], self._units[vr], self.vars[vr].description))
        return rows


def _write_bounds(element: Element, decl: Variable) -> None:
    """min, max, nominal of a Real or Integer type element from its declaration.

    FMI 2's min and max are inclusive: a strict bound (``min_exclusive``) is written as its
    inclusive limit, and the FMU's own check (``fmu_sources.interface.checks``) refuses the limit itself.
    """
    text = (lambda x: str(int(x))) if decl.kind == "Integer" else (lambda x: repr(float(x)))
    for attribute in ("min", "max", "nominal"):
        value = getattr(decl, attribute)
        if value is not None and not (attribute == "nominal" and decl.kind == "Integer"):
            element.set(attribute, text(value))


def resource_path(resources: str | None, *parts: str) -> Path | None:
    """A file inside the FMU's resources folder, or None when the FMU runs without one."""
    if not resources:
        return None
    path = Path(resources).joinpath(*parts)
    return path if path.exists() else None
