"""The paper's analysis of a sweep: natural frequencies, the linear RMS prediction, the plot's marks."""

from __future__ import annotations

import math

import numpy as np

from co_sim.paper.error_dynamics import TargetImpedance, VirtualDmpError
from co_sim.simulation.metrics import controller_parameters
from co_sim.simulation.system import System
from co_sim.sweep.plan import Plan
from fmu_sources.cores.controller import task_gains

GRAVITY = 9.81


def natural_frequencies(system: System) -> dict[str, float]:
    """Paper Sec. III-A, eq. (17): omega_n1 = sqrt(K_d / Lambda_d) of the robot's target impedance
    (10) and omega_n2 = sqrt(k) / tau of the virtual DMP's error dynamics e_r = y - y_d (first axis)."""
    c = controller_parameters(system)
    return {
        "omega_n1": TargetImpedance.of_controller(c).omega_n1,
        "omega_n2": VirtualDmpError.of_controller(c).omega_n2,
    }


def linear_rms_prediction(system: System, coupling: bool, omega: float, rms_after: float) -> float:
    """RMS over t > rms_after of |e_t| for F = F0 + A sin(omega t + phi), from the linear analysis.

    Eq. (17): per axis e = G1 F with G1(s) = 1 / (Lambda_d s^2 + D_d s + K_d) (the target
    impedance (10), exact for the inverse-dynamics law with Lambda_d = Lambda_p), and
    e_r = -omega_n2^2 / (s^2 + (d/tau) s + omega_n2^2) e, so the proposed scheme's e_t = e + e_r
    = G1 H F with H(s) = s (s + d/tau) / (s^2 + (d/tau) s + k/tau^2): a constant is rejected
    (H(0) = 0), a sinusoid attenuated by |H(j omega)| < 1 only for omega < omega_n2 / sqrt(2).
    The conventional scheme's e_t = e = G1 F. Steady state, valid while |e| << c_sig (tau_a = tau).
    """
    c = controller_parameters(system)
    d = system.component("Disturbance").parameters
    impedance = TargetImpedance.of_controller(c)
    f0 = np.asarray(d.get("sine_F0", [0.0] * 3), dtype=float)
    a = np.asarray(d.get("sine_A", [0.0] * 3), dtype=float)
    phi = float(d.get("sine_phi", 0.0))
    s = 1j * omega
    g1 = impedance.response(s)
    if coupling:
        g1 = g1 * VirtualDmpError.of_controller(c).coupled_response(s)
        const = np.zeros(3)
    else:
        const = f0 / impedance.K_d
    t = np.arange(0.0, system.stop_time + system.step_size / 2, system.step_size)
    t = t[t > rms_after]
    et = const + (np.abs(g1) * a) * np.sin(omega * t[:, None] + phi + np.angle(g1))
    return float(np.sqrt(np.mean(np.sum(et**2, axis=1))))


def reference_marks(plan: Plan) -> list[tuple[float, str, str]]:
    """Vertical lines the analysis puts on the plot's x axis: (x, label, colour)."""
    x = plan.spec.plot.x
    system = next(iter(plan.base.values()))
    c = system.component("Controller").parameters
    marks = []
    if x == "Disturbance.sine_omega":
        wn = natural_frequencies(system)
        if math.isclose(wn["omega_n1"], wn["omega_n2"]):
            marks.append((wn["omega_n1"], f"ω_n1 = √(K_d/Λ_d) = ω_n2 = √k/τ = {wn['omega_n1']:.3g} rad/s", "k"))
        else:
            marks.append((wn["omega_n1"], f"ω_n1 = √(K_d/Λ_d) = {wn['omega_n1']:.3g} rad/s", "k"))
            marks.append((wn["omega_n2"], f"ω_n2 = √k/τ = {wn['omega_n2']:.3g} rad/s", "0.4"))
        cross = wn["omega_n2"] / math.sqrt(2)
        marks.append((cross, f"ω_n2/√2 = {cross:.3g} rad/s: the coupling stops attenuating", "C1"))
    if x == "Arm.payload_mass":
        stiffness = float(task_gains(c)[0][2])
        m_star = float(c["c_sig"]) * stiffness / GRAVITY
        marks.append((m_star, f"m g / K = c_sig at m = {m_star:.3g} kg: the phase stops", "C1"))
    return marks
