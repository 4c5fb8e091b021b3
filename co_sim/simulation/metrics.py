"""Metrics of one co-simulation run, as the paper reports them (Sec. IV and V).

All on the true end-effector position p of the arm and the controller's outputs:

* tracking error e_t = p - y_d (paper Figs. 4, 7, 10, 15): final, max, RMS after a transient;
* apparent stiffness K_a = max |F| / max |e_t| (Sec. IV: "the ratio of maximum exerted force over
  the maximum error"; Sec. V);
* target reaching |p(T) - g|;
* phase stop: time with tau_a > 2 tau, and the relative change of s from the first instant
  |e| > c_sig until a given time (the hand's release);
* phase delay: how far the phase s of a disturbed run lags an undisturbed one (paper Fig. 8: "the
  evolution of y slows down during the external force exertion").
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from co_sim.simulation.results import Results
from co_sim.simulation.system import Event, System

#: the transient (s) after which run_metrics takes the RMS tracking error (the paper's figures settle by then)
TRANSIENT_S = 6.0


def tracking_error(r: Results, arm: str = "Arm", controller: str = "Controller") -> np.ndarray:
    """|e_t| = |p - y_d| at every communication point."""
    return np.linalg.norm(r[f"{arm}.p"] - r[f"{controller}.y_d"], axis=1)


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else float("nan")


def apparent_stiffness(r: Results, disturbance: str = "Disturbance") -> float:
    """K_a = max |F| / max |e_t| (N/m); NaN when the system has no ``disturbance`` force."""
    if f"{disturbance}.F" not in r:
        return float("nan")
    peak_error = tracking_error(r).max()
    return float(np.linalg.norm(r[f"{disturbance}.F"], axis=1).max() / peak_error) if peak_error > 0 else float("inf")


def phase_change_while_stopped(r: Results, c_sig: float, until: float, controller: str = "Controller") -> dict:
    """From the first |e| > c_sig until ``until``: the relative change of s, and when it began."""
    t = r.time
    e = np.linalg.norm(r[f"{controller}.e"], axis=1)
    s = r[f"{controller}.s"]
    above = np.flatnonzero(e > c_sig)
    if above.size == 0:
        return {"stopped_from_s": None, "relative_change": None}
    i = int(above[0])
    j = min(int(np.searchsorted(t, until)), t.size - 1)
    return {"stopped_from_s": float(t[i]), "relative_change": float(abs(s[i] - s[j]) / abs(s[i]))}


def tracking_error_after(r: Results, t0: float) -> np.ndarray:
    """|e_t| at the communication points t > t0 (after the transient)."""
    return tracking_error(r)[r.time > t0]


def phase_delay(r: Results, reference: Results, at: float, controller: str = "Controller") -> float:
    """Delay (s) of the phase s of ``r`` behind the ``reference`` run at time ``at``.

    The time t_ref at which the reference phase had the value s(at) (s decreases, eq. 3), so the
    delay is at - t_ref: zero when the phase never slowed, the stop's length when it stopped.
    """
    t = r.time
    i = min(int(np.searchsorted(t, at)), t.size - 1)
    s_ref = reference[f"{controller}.s"]
    return float(t[i] - np.interp(-r[f"{controller}.s"][i], -s_ref, reference.time))


#: the Disturbance's force, and the metrics that need it
FORCE = "Disturbance.F"
FORCE_METRICS = ("max_force_N", "apparent_stiffness_N_per_m")
#: the components every run's metrics read (the tracking error is Arm.p - Controller.y)
METRIC_COMPONENTS = ("Arm", "Controller")


def run_metrics(r: Results, goal, tau: float, transient: float = TRANSIENT_S) -> dict:
    """The standard metrics of a run (SI units: m, N/m, s); NaN or inf where one is undefined
    (:func:`json_metrics` says why)."""
    t = r.time
    et = tracking_error(r)
    after = et[t > transient]
    tau_a = r["Controller.tau_a"]
    dt = float(t[1] - t[0]) if t.size > 1 else 0.0
    return {
        "final_tracking_error_m": float(et[-1]),
        "max_tracking_error_m": float(et.max()),
        f"rms_tracking_error_after_{transient:g}s_m": rms(after),
        "final_distance_to_goal_m": float(np.linalg.norm(r["Arm.p"][-1] - np.asarray(goal, dtype=float))),
        "max_force_N": float(np.linalg.norm(r[FORCE], axis=1).max()) if FORCE in r else float("nan"),
        "apparent_stiffness_N_per_m": apparent_stiffness(r),
        "phase_stopped_s": float(np.count_nonzero(tau_a > 2.0 * tau) * dt),
        "final_phase": float(r["Controller.s"][-1]),
    }


def controller_parameters(system: System) -> dict[str, object]:
    """The Controller's parameters in ``system``, its FMU's defaults for those left out (e.g. the goal g).

    The defaults are the catalogue robot's; a Controller given as a path to an FMU file is looked up by
    the file's name (a built FMU is named for its model), and one that is not in the catalogue has none.
    """
    from fmu_sources.cores.controller import controller_defaults  # pinocchio: only when asked
    from fmu_sources.interface import catalogue

    controller = system.component("Controller")
    model = Path(controller.fmu).stem if controller.fmu.endswith(".fmu") else controller.fmu
    if model not in {entry.model_name for entry in catalogue.all_fmus()}:
        return dict(controller.parameters)
    return {**controller_defaults(catalogue.fmu(model).robot), **controller.parameters}


def _elements(variable: str, size: int) -> tuple[str, list[int]]:
    """ "g[1..3]" -> ("g", [0, 1, 2]), "g[2]" -> ("g", [1]), "g" -> ("g", [0 .. size - 1])."""
    base, bracket, index = variable.partition("[")
    if not bracket:
        return base, list(range(size))
    first, _, last = index[:-1].partition("..")
    return base, list(range(int(first) - 1, int(last or first)))


def _model_name(fmu: str) -> str:
    return Path(fmu).stem if fmu.endswith(".fmu") else fmu


def _goal_changes(system: System, goal: np.ndarray) -> list[tuple[int, dict[int, float]]]:
    """(step index k, {element of Controller.g: value}) of every change of the goal input: the
    events that set it, and the goal sources (GoalStep) connected to it, whose t = 0 value is also
    written into ``goal``."""
    from fmu_sources.cores.goal_step import GoalStep

    changes: list[tuple[int, dict[int, float]]] = []
    for connection in system.connections:
        (source, output), (target, variable) = connection.endpoints()
        base, elements = _elements(variable, goal.size)
        if target != "Controller" or base != "g":
            continue
        component = system.component(source)
        if _model_name(component.fmu) != "GoalStep":
            continue
        core = GoalStep(component.parameters)
        out_base, outputs = _elements(output, 3)
        if out_base != "g":
            continue
        start, end = np.asarray(core.goal(0.0)), np.asarray(core.goal(core.t_switch))
        goal[elements] = start[outputs]
        k = Event(core.t_switch, {}).step_index(system.step_size)
        if k > 0:
            changes.append((k, dict(zip(elements, end[outputs].tolist()))))
    for event in system.events:
        values: dict[int, float] = {}
        for key, value in event.values.items():
            component, _, variable = key.partition(".")
            base, elements = _elements(variable, goal.size)
            if component == "Controller" and base == "g":
                values.update(zip(elements, np.broadcast_to(np.asarray(value, dtype=float), len(elements)).tolist()))
        if values:
            changes.append((event.step_index(system.step_size), values))
    return sorted(changes, key=lambda change: change[0])


def goal_schedule(system: System) -> tuple[np.ndarray, np.ndarray]:
    """(times, goals): the goal the Controller moves to, from t = 0 and after each change of its
    goal input Controller.g while its goal_input is true: a goal source (the GoalStep FMU, its
    parameters g_start, g_end, t_switch) connected to it, and the system's events that set it (or
    an element g[i]), each from the first communication point t_k >= its time within the run;
    with goal_input false the goal input is read only at the start, so one row."""
    controller = controller_parameters(system)
    goal = np.array(controller["g"], dtype=float)
    changes = _goal_changes(system, goal)
    times, goals = [0.0], [goal.copy()]
    if not controller.get("goal_input", False):
        return np.array(times), np.array(goals)
    for k, values in changes:
        if k > system.steps:
            continue
        for element, value in values.items():
            goal[element] = value
        if not np.array_equal(goal, goals[-1]):
            times.append(k * system.step_size)
            goals.append(goal.copy())
    return np.array(times), np.array(goals)


def system_metrics(r: Results, system: System, transient: float = TRANSIENT_S) -> dict:
    """:func:`run_metrics` of a run of ``system``, with tau of its Controller and the goal it ends
    with (:func:`goal_schedule`: its g, or the last one a goal source or an event set with goal_input)."""
    controller = controller_parameters(system)
    goal = goal_schedule(system)[1][-1]
    return run_metrics(r, goal=goal, tau=float(controller["tau_dmp"]), transient=transient)


def json_metrics(metrics: dict, r: Results, transient: float = TRANSIENT_S) -> tuple[dict, dict[str, str]]:
    """``metrics`` for strict JSON: each NaN or inf is None, and a note {metric: why} says why."""
    clean: dict = {}
    notes: dict[str, str] = {}
    end = float(r.time[-1])
    for name, value in metrics.items():
        if not (isinstance(value, float) and not math.isfinite(value)):
            clean[name] = value
            continue
        clean[name] = None
        if name in FORCE_METRICS and FORCE not in r:
            notes[name] = f"the system has no Disturbance (no {FORCE})"
        elif name.startswith("rms_tracking_error_after_") and end <= transient:
            notes[name] = f"the run ends at t = {end:g} s, not after t = {transient:g} s"
        elif name == "apparent_stiffness_N_per_m" and not np.any(tracking_error(r) > 0):
            notes[name] = "the tracking error is 0 throughout: max |F| / max |e_t| is undefined"
        else:
            notes[name] = f"not a finite number ({value}): the run diverged"
    return clean, notes
