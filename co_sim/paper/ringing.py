"""Why the Panda rings after the push and the release: the study behind the summary's finding.

Each candidate cause the issue names is switched on its own in experiment-contact and the
least-damped mode of the linearised sampled loop (``co_sim.paper.loop_modes``) is computed at rest at
the goal: the DMP coupling loop (proposed vs conventional), the Jacobian-transpose PD without
inertia shaping (against the inverse-dynamics law with Lambda_d = 1 kg), the loop rate (2 ms vs
1 ms) and the plant's joint friction (none vs the Panda's identified friction, plant.friction).
The one-axis model of ``loop_modes.coupled_axis_modes`` on the Panda's heaviest translational
inertia explains the number, and the ringing fitted to the simulated push checks it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from co_sim.paper.error_dynamics import VirtualDmpError
from co_sim.paper.loop_modes import (
    coupled_axis_modes,
    impedance_axis_modes,
    measured_ringing,
    predicted_modes,
    translational_inertia,
)
from co_sim.simulation.inprocess import simulate_in_process
from co_sim.simulation.scenarios import load_scenario
from fmu_sources.cores.controller import task_gains

SCENARIO = "experiment-contact"
#: the plant without joint friction (the scenario's arm before the identified friction was added)
NO_FRICTION = {"Arm.coulomb_friction": 0.0}  # one number for every joint
#: the inverse-dynamics law with the Panda's translational inertia shaped to 1 kg
INERTIA_SHAPING = {"Controller.law": "inverse_dynamics", "Controller.Lambda_d": [1.0, 1.0, 1.0]}
#: the fit window after the push (it ends at 5 s): 0.5 s later, for 6 s
FIT_START, FIT_DURATION = 5.5, 6.0


def ringing_study(scenario_name: str = SCENARIO) -> dict[str, dict[str, float]]:
    """{case: {zeta, frequency_hz}} for every cause switched on its own (module docstring)."""
    scenario = load_scenario(scenario_name)

    def least_damped(scheme: str, overrides: dict, step_size: float | None = None) -> dict[str, float]:
        system = scenario.scheme_system(scheme, overrides)
        if step_size is not None:
            system = dataclasses.replace(system, step_size=step_size)
        mode = predicted_modes(system)[0]
        return {"zeta": mode.zeta, "frequency_hz": mode.frequency_hz}

    study = {
        "proposed, no friction": least_damped("proposed", NO_FRICTION),
        "conventional, no friction": least_damped("conventional", NO_FRICTION),
        "proposed, no friction, 1 ms": least_damped("proposed", NO_FRICTION, step_size=1e-3),
        "proposed, no friction, inverse dynamics": least_damped("proposed", {**NO_FRICTION, **INERTIA_SHAPING}),
        "proposed, identified friction": least_damped("proposed", {}),
        "conventional, identified friction": least_damped("conventional", {}),
    }
    system = scenario.scheme_system("proposed", NO_FRICTION)
    run = simulate_in_process(system)
    guess = study["proposed, no friction"]["frequency_hz"]
    fitted = measured_ringing(run, FIT_START, FIT_DURATION, guess)
    study["proposed, no friction, fitted to the push"] = {"zeta": fitted.zeta, "frequency_hz": fitted.frequency_hz}
    controller = system.component("Controller").parameters
    inertia = float(np.linalg.eigvalsh(translational_inertia("panda", run["Arm.q"][-1]))[-1])
    K_p, D = (float(gain[0]) for gain in task_gains(controller))
    dmp = VirtualDmpError.of_controller(controller)
    axis = coupled_axis_modes(inertia, K_p, D, dmp.tau, dmp.k, dmp.d)
    robot = impedance_axis_modes(inertia, K_p, D)
    study["one axis, coupled"] = {"zeta": axis[0].zeta, "frequency_hz": axis[0].frequency_hz, "inertia_kg": inertia}
    study["one axis, robot alone"] = {"zeta": robot[0].zeta, "frequency_hz": robot[0].frequency_hz}
    study["DMP alone"] = {"zeta": dmp.zeta, "frequency_hz": dmp.omega_n2 / (2.0 * np.pi)}
    return study


def ringing_finding(study: dict[str, dict[str, float]]) -> str:
    """The summary's paragraph on the ringing, every number from ``study``."""

    def z(case: str) -> str:
        return f"ζ = {study[case]['zeta']:.2f} at {study[case]['frequency_hz']:.2f} Hz"

    inertia = study["one axis, coupled"]["inertia_kg"]
    return (
        "**Why the Panda rang after the push and the release** (experiment-contact, least-damped mode of the "
        "linearised sampled loop at rest at the goal, `co_sim/paper/ringing.py`). Without joint friction the proposed "
        f"scheme has {z('proposed, no friction')} (fitted to the simulated push: "
        f"{z('proposed, no friction, fitted to the push')}), the conventional {z('conventional, no friction')}. "
        "The cause is the DMP coupling loop closed around a Jacobian-transpose PD without inertia shaping: with the "
        f"hand's orientation held the Panda moves {inertia:.1f} kg along its heaviest direction, where K_p and D "
        f"alone give {z('one axis, robot alone')}, next to the DMP's own {z('DMP alone')}; the coupling -k e "
        "feeds p back into y, and the one-axis loop (Λ s² + D s + K_p)(τ² s² + d τ s) + k (K_p + D s) = 0 has "
        f"{z('one axis, coupled')}. It is not the loop rate (at 1 ms: {z('proposed, no friction, 1 ms')}); "
        "inertia shaping (inverse-dynamics law, Λ_d = 1 kg) removes it "
        f"({z('proposed, no friction, inverse dynamics')}). "
        "A real arm also has joint friction, which the plant lacked: with the Panda's identified friction "
        "(Gaz et al., IEEE RA-L 2019; `plant/friction.py`), now in the Sec. V scenarios, the proposed scheme has "
        f"{z('proposed, identified friction')} and the conventional {z('conventional, identified friction')}."
    )
