"""The thin FMI skin shared by every FMU of the project: variables, validation, state, modelDescription.

A concrete slave says which core it wraps (``declarations()`` and ``make_core(params)``); the skin
maps the declared variables to FMI scalar variables and forwards the FMI calls:

* value references: inputs first, then outputs, then parameters, so the inputs and the outputs are
  two contiguous slices of one float array (no lookup by name, no allocation in doStep);
* outputs are a function of the state and the *current* inputs, recomputed lazily by ``getReal``
  after any ``setReal`` or ``doStep`` (direct feedthrough where the core has it);
* ``exitInitializationMode`` builds the core from the parameters; ``doStep(t, h)`` advances it with
  the inputs held over [t, t + h];
* in Initialization Mode the outputs are already computed (``initial="calculated"``): ``getReal``
  builds a provisional core from the parameters and inputs set so far (silently: a bad parameter
  is reported at ``exitInitializationMode``), so a host that propagates values before leaving
  Initialization Mode (fmpy's container, SSP hosts) sees consistent outputs, not start values;
* ``canGetAndSetFMUstate``: the state is the core's full internal state plus every variable value,
  as JSON-able lists (serialisable with no pickle).

Errors. No callback raises: a bad parameter is logged with status fmi2Error at
exitInitializationMode (naming the variable and its value, a non-finite Real among them); a NaN/inf
input is logged at the doStep that would use it, which is refused (the instance is unchanged and
steps again once its inputs are finite); outputs keep their last finite values.

The FMI export layer (``co_sim/fmi_export``, through ``export_adapter``) calls the ``fmi_*`` methods:
it writes Real inputs straight into the value array (``fmi_values``) and answers with the codes
of :mod:`fmu_sources.slaves.export_adapter` (a doStep refused before any change is "discard", one
that failed midway "step failed", a refused tunable value "error" with the old value kept).
"""

from __future__ import annotations

import math
from pathlib import Path
from xml.etree.ElementTree import Element, SubElement

import numpy as np
from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Initial, Fmi2Status

from fmu_sources.declarations import Variable
from fmu_sources.slaves.export_adapter import DISCARD, ERROR, MESSAGES, OK, STEP_FAILED
from fmu_sources.units import UNITS

STEP_SIZE = 1e-3  # DefaultExperiment step: the paper's 1 kHz control loop


class CoreSlave(Fmi2Slave):
    """Base of the project's FMUs: subclasses define ``declarations`` and ``make_core``."""

    author = "dmp-cosim"
    license = "MIT"
    version = "0.1.0"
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
        decls = self.declarations()
        order = {"input": 0, "output": 1, "parameter": 2}
        self._decls = sorted(decls, key=lambda d: order[d.causality])
        names, kinds, causal, units, starts, descs, owners = [], [], [], [], [], [], []
        for d in self._decls:
            for name, unit, start in zip(d.element_names(), d.element_units(), d.element_starts()):
                names.append(name)
                kinds.append(d.kind)
                causal.append(d.causality)
                units.append(unit)
                starts.append(start)
                descs.append(d.description if d.size == 0 else f"{d.description} ({name})")
                owners.append(d)
        self._names, self._kinds, self._causality, self._units = names, kinds, causal, units
        self._starts = starts
        self._n_in = causal.count("input")
        self._n_out = causal.count("output")
        self._real = np.zeros(len(names))
        self._other: dict[int, object] = {}
        for vr, (kind, start) in enumerate(zip(kinds, starts)):
            if kind == "Real":
                self._real[vr] = float(start)
            else:
                self._other[vr] = start
        self._inputs = self._real[: self._n_in]
        self._outputs = self._real[self._n_in : self._n_in + self._n_out]
        self._scratch = np.zeros(self._n_out)
        self._input_vrs = list(range(self._n_in))
        self._output_vrs = list(range(self._n_in, self._n_in + self._n_out))
        self._time = 0.0
        self._core = None
        self._failed = ""  # sticky: bad parameters, a failed step
        self._output_problem = ""  # transient: the outputs cannot be computed for the current inputs
        self._stale = True
        self._params_changed = False
        self._inputs_checked = False
        self._initializing = False  # between enterInitializationMode and exitInitializationMode
        self._step_failed = False  # the last doStep failed after changing the state
        for vr, (name, kind, c, desc) in enumerate(zip(names, kinds, causal, descs)):
            self._register(vr, name, kind, c, desc)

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

    def _non_finite_parameter(self) -> str:
        """A message naming the first Real parameter that is NaN or infinite, or ''."""
        first = self._n_in + self._n_out
        params = self._real[first:]
        if math.isfinite(params.dot(params)) or np.isfinite(params).all():
            return ""
        for vr in range(first, len(self._names)):
            if self._kinds[vr] == "Real" and not math.isfinite(self._real[vr]):
                return f"{self._names[vr]} = {float(self._real[vr])!r} is not finite"
        return ""

    def _build_core(self) -> None:
        try:
            problem = self._non_finite_parameter()
            if problem:
                raise ValueError(problem)
            self._core = self.make_core(self.parameters())
            self._failed = ""
        except ValueError as err:
            self._core = None
            self._failed = f"bad parameter: {err}"
            self.log(f"{self._failed}", Fmi2Status.error)
        except Exception as err:  # never let an exception reach pythonfmu (see module docstring)
            self._core = None
            self._failed = f"could not build the model: {type(err).__name__}: {err}"
            self.log(f"{self._failed}", Fmi2Status.error)
        self._stale = True

    def enter_initialization_mode(self):
        self._initializing = True
        self._stale = True

    def _provisional_core(self) -> bool:
        """Initialization Mode: a core from the values set so far, for the outputs only (no log)."""
        try:
            self._core = self.make_core(self.parameters())
        except Exception:  # reported by the real build at exitInitializationMode
            self._core = None
        return self._core is not None

    def exit_initialization_mode(self):
        self._initializing = False
        self._build_core()
        self._params_changed = False
        self._refresh_outputs()

    def _input_problem(self) -> str:
        """A message naming the first non-finite input, or '' when all are finite."""
        u = self._inputs
        if math.isfinite(u.dot(u)) or np.isfinite(u).all():  # the dot product: fast path, no warning
            return ""
        i = int(np.flatnonzero(~np.isfinite(u))[0])
        return f"input {self._names[i]} = {float(u[i])!r} is not finite"

    def _refresh_outputs(self) -> None:
        """Recompute the outputs for the current state and inputs; on a problem keep the last ones."""
        self._stale = False
        self._output_problem = ""
        if self._core is None and not (self._initializing and not self._failed and self._provisional_core()):
            return
        problem = self._input_problem()
        if problem:
            self._output_problem = problem
            return
        self._inputs_checked = True
        try:
            self._core.outputs(self._time, self._inputs, self._scratch)
        except Exception as err:
            self._output_problem = f"outputs cannot be computed at t = {self._time}: {type(err).__name__}: {err}"
            return
        out = self._scratch
        if not (math.isfinite(out.dot(out)) or np.isfinite(out).all()):
            i = int(np.flatnonzero(~np.isfinite(out))[0])
            name = self._names[self._n_in + i]
            self._output_problem = f"output {name} would be {float(out[i])!r} at t = {self._time}"
            return
        self._outputs[:] = out

    def _fail(self, message: str) -> None:
        self._failed = message
        self.log(f"{message}", Fmi2Status.error)

    # -- FMI calls --------------------------------------------------------------------------------
    def setup_experiment(self, start_time, stop_time, tolerance):
        self._time = float(start_time)

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._params_changed:
            self._retune()
        if self._core is None or self._failed:
            self.log(f"doStep at t = {current_time} refused: {self._failed}", Fmi2Status.error)
            return False
        if self._stale:
            self._refresh_outputs()
        if self._output_problem:
            self.log(f"doStep at t = {current_time}: {self._output_problem}", Fmi2Status.error)
            return False
        if not self._inputs_checked:  # inputs set since the outputs were computed (no feedthrough)
            problem = self._input_problem()
            if problem:
                self.log(f"doStep at t = {current_time}: {problem}", Fmi2Status.error)
                return False
            self._inputs_checked = True
        if not (step_size > 0.0 and math.isfinite(step_size)):
            self.log(f"doStep step size {step_size!r} must be > 0", Fmi2Status.error)
            return False
        self._step_failed = True  # until the core returns: an exception leaves it half-stepped
        try:
            self._core.step(current_time, step_size, self._inputs)
        except ValueError as err:  # refused by the core before any change (e.g. too many sub-steps)
            self._step_failed = False
            self.log(f"doStep at t = {current_time} refused: {err}", Fmi2Status.error)
            return False
        except Exception as err:
            self._fail(f"doStep at t = {current_time} failed: {type(err).__name__}: {err}")
            return False
        self._step_failed = False
        self._time = current_time + step_size
        self._stale = True
        return True

    def _retune(self) -> None:
        self._params_changed = False
        if self._core is None:
            return
        state = self._core.get_state()
        self._build_core()
        if self._core is not None:
            self._core.set_state(state)

    def get_real(self, vrs):
        if self._stale:
            self._refresh_outputs()
        if vrs == self._output_vrs:  # the usual batched call: all outputs in order
            return self._outputs.tolist()
        real = self._real
        return [real[vr] for vr in vrs]

    def set_real(self, vrs, values):
        if vrs == self._input_vrs:  # the usual batched call: all inputs in order
            self._inputs[:] = values
            self._inputs_checked = False
            self._stale = self._stale or self.feedthrough
            return
        real = self._real
        first_param = self._n_in + self._n_out
        for vr, value in zip(vrs, values):
            real[vr] = value
            if vr >= first_param:
                self._params_changed = self._core is not None
                if self._initializing:
                    self._core = None  # provisional: rebuilt from the new values when read
        self._inputs_checked = False
        self._stale = True

    def _get_other(self, vrs, default):
        other = self._other
        return [other.get(vr, default) for vr in vrs]

    def _set_other(self, vrs, values) -> None:
        for vr, value in zip(vrs, values):
            self._other[vr] = value
        self._params_changed = self._core is not None
        if self._initializing:
            self._core = None  # provisional: rebuilt from the new values when read
        self._stale = True

    def get_integer(self, vrs):
        return [int(v) for v in self._get_other(vrs, 0)]

    def get_boolean(self, vrs):
        return [bool(v) for v in self._get_other(vrs, False)]

    def get_string(self, vrs):
        return [str(v) for v in self._get_other(vrs, "")]

    def set_integer(self, vrs, values):
        self._set_other(vrs, [int(v) for v in values])

    def set_boolean(self, vrs, values):
        self._set_other(vrs, [bool(v) for v in values])

    def set_string(self, vrs, values):
        self._set_other(vrs, [str(v) for v in values])

    # -- the FMI export layer's calls (fmu_sources.slaves.export_adapter) ------------------------
    def fmi_values(self) -> np.ndarray:
        """The float64 array of every Real value, indexed by value reference (written by the C layer)."""
        return self._real

    def _code(self, code: int) -> int:
        return code | MESSAGES if self.log_queue else code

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
        self._stale = False
        return MESSAGES if self.log_queue else OK

    def fmi_do_step(self, t: float, h: float, inputs_changed: int) -> int:
        """doStep with finite inputs (the C layer checked them): discard when the core refused the
        step before any change (ValueError), step failed when it failed midway.

        Without direct feedthrough the outputs are computed here, right after the step, so the
        C layer serves the next getReal from the value array.
        """
        core = self._core
        if core is None or self._failed or self._params_changed:
            if self.do_step(t, h):  # the general path: retune, or refuse naming the problem
                return self._code(OK)
            return self._code(STEP_FAILED if self._step_failed else DISCARD)
        try:
            core.step(t, h, self._inputs)
        except ValueError as err:  # refused by the core before any change (e.g. too many sub-steps)
            self.log(f"doStep at t = {t} refused: {err}", Fmi2Status.error)
            return self._code(DISCARD)
        except Exception as err:
            self._fail(f"doStep at t = {t} failed: {type(err).__name__}: {err}")
            return self._code(STEP_FAILED)
        self._time = t + h
        self._stale = True
        if not self.feedthrough:
            try:
                core.outputs(self._time, self._inputs, self._outputs)
            except Exception as err:
                self._fail(f"outputs after the doStep at t = {t}: {type(err).__name__}: {err}")
                return self._code(STEP_FAILED)
        return MESSAGES if self.log_queue else OK

    def fmi_exit_initialization_mode(self) -> int:
        self.exit_initialization_mode()
        return self._code(ERROR if self._failed else OK)

    def fmi_set_values(self, kind: str, vrs: list[int], values: list) -> int:
        """Parameters (or non-Real values); after initialization a tunable one is checked at once.

        A value the core refuses is answered with error, naming it, and the old values are kept.
        """
        if self._core is None or self._initializing:
            setter = {"R": self.set_real, "I": self.set_integer, "B": self.set_boolean, "S": self.set_string}[kind]
            setter(vrs, values)
            return self._code(OK)
        old_real, old_other = self._real.copy(), dict(self._other)
        if kind == "R":
            self._real[vrs] = values
        else:
            convert = {"I": int, "B": bool, "S": str}[kind]
            for vr, value in zip(vrs, values):
                self._other[vr] = convert(value)
        state = self._core.get_state()
        problem = self._non_finite_parameter()
        try:
            if problem:
                raise ValueError(problem)
            core = self.make_core(self.parameters())
            core.set_state(state)
        except Exception as err:
            self._real[:] = old_real
            self._other = old_other
            self.log(f"setReal refused, old value kept: {err}", Fmi2Status.error)
            return self._code(ERROR)
        self._core = core
        self._stale = True
        return self._code(OK)

    # -- FMU state ------------------------------------------------------------------------------
    def _get_fmu_state(self) -> dict:
        return {
            "time": self._time,
            "real": self._real.tolist(),
            "other": {str(k): v for k, v in self._other.items()},
            "core": None if self._core is None else list(self._core.get_state()),
            "failed": self._failed,
            "params_changed": self._params_changed,
        }

    def _set_fmu_state(self, state: dict) -> None:
        self._time = float(state["time"])
        self._real[:] = state["real"]
        self._other = {int(k): v for k, v in state["other"].items()}
        self._failed = state["failed"]
        self._params_changed = bool(state["params_changed"])
        if state["core"] is None:
            self._core = None
        else:
            if self._core is None:
                self._build_core()
            if self._core is not None:
                self._core.set_state(state["core"])
        self._stale = True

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
            if self._kinds[vr] == "Real":
                sv.find("Real").set("unit", self._units[vr])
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


def resource_path(resources: str | None, *parts: str) -> Path | None:
    """A file inside the FMU's resources folder, or None when the FMU runs without one."""
    if not resources:
        return None
    path = Path(resources).joinpath(*parts)
    return path if path.exists() else None
