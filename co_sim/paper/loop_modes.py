"""The modes of a co-simulated closed loop, predicted and measured: why an arm rings.

Predicted: the sampled-data system advances by a one-step map x_{k+1} = Phi(x_k) over the
communication step h (every core's state; inputs held over the step, as in the co-simulation,
``co_sim.simulation.inprocess``). Its Jacobian A = dPhi/dx, by central differences about the state a run
reaches at time t, has eigenvalues lambda; each maps to a continuous-time pole s = ln(lambda) / h
with damping ratio zeta = -Re(s) / |s| and natural frequency |s| / 2 pi (the pole mapping
z = exp(s h) of sampled systems; Franklin, Powell & Workman, *Digital Control of Dynamic
Systems*, 3rd ed., 1998, Sec. 4.3). About a point of a moving run these are the frozen-time modes.

States linearised: the arm's (q, qd) and the DMP pair's (y_d, y, z_d, z, phase, drive); the
latched start, held orientation and contact latches are constants of the motion and stay put.

Measured: a damped sinusoid plus a line, e(t) = a + b t + A exp(-sigma t) cos(omega_d t + phi),
fitted by least squares (scipy) to one component of a run's tracking error after an event:
zeta = sigma / sqrt(sigma^2 + omega_d^2), frequency sqrt(sigma^2 + omega_d^2) / 2 pi.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import curve_fit

from co_sim.simulation.inprocess import InProcessSystem
from co_sim.simulation.results import Results
from co_sim.simulation.system import System
from fmu_sources.cores.controller import ControllerCore
from fmu_sources.cores.coupled_dmp import ReferenceGenerator
from fmu_sources.dmp.coupled import STATE_SIZE
from plant.arm import ArmModel

#: central-difference step of the linearisation (states are O(0.1-1) rad, m, m/s)
PERTURBATION = 1e-7


@dataclass(frozen=True)
class Mode:
    """One oscillatory mode: damping ratio, natural frequency (Hz), eigenvalue modulus per step."""

    zeta: float
    frequency_hz: float
    modulus: float

    @property
    def time_constant_s(self) -> float:
        """1 / (zeta omega_n): the envelope's time constant."""
        return 1.0 / (self.zeta * 2.0 * math.pi * self.frequency_hz)


def _dynamic_size(core, state: list[float]) -> int:
    """How many leading entries of ``core``'s state are dynamic (linearised)."""
    if isinstance(core, ArmModel):
        return len(state)
    if isinstance(core, ControllerCore | ReferenceGenerator):
        return STATE_SIZE
    return 0


def one_step_jacobian(system: System, at: float | None = None) -> tuple[np.ndarray, float]:
    """(A, h): the Jacobian of the one-step map of ``system`` about its state at time ``at``
    (default: the stop time), by central differences."""
    if at is not None and not (math.isfinite(at) and at >= 0.0):
        raise ValueError(f"the time to linearise at must be a finite number >= 0 s, got {at!r}")
    run = InProcessSystem(system)
    h = system.step_size
    steps = int(round((system.stop_time if at is None else at) / h))
    for k in range(steps):
        run.outputs(k * h)
        run.step(k * h, h)
    t = steps * h
    base = run.get_state()
    sizes = {name: _dynamic_size(run.nodes[name].core, state) for name, state in base.items()}
    x0 = np.concatenate([np.asarray(base[name][:m], dtype=float) for name, m in sizes.items()])

    def advance(x: np.ndarray) -> np.ndarray:
        state, i = {}, 0
        for name, m in sizes.items():
            state[name] = [*x[i : i + m].tolist(), *base[name][m:]]
            i += m
        run.set_state(state)
        run.outputs(t)
        run.step(t, h)
        after = run.get_state()
        return np.concatenate([np.asarray(after[name][:m], dtype=float) for name, m in sizes.items()])

    columns = []
    for e in np.eye(x0.size):
        columns.append((advance(x0 + PERTURBATION * e) - advance(x0 - PERTURBATION * e)) / (2.0 * PERTURBATION))
    run.set_state(base)
    return np.column_stack(columns), h


def predicted_modes(system: System, at: float | None = None, slowest_time_constant: float = 0.1) -> list[Mode]:
    """The oscillatory modes of ``system``'s sampled closed loop about its state at ``at``, least
    damped first; only those whose envelope lasts longer than ``slowest_time_constant`` seconds
    (the ones that ring visibly; the sampled wrist's near-Nyquist mode dies within a few steps)."""
    a, h = one_step_jacobian(system, at)
    modes = []
    for lam in np.linalg.eigvals(a):
        if abs(lam) < 1e-9 or lam.imag <= 0.0:
            continue
        s = np.log(complex(lam)) / h
        mode = Mode(zeta=-s.real / abs(s), frequency_hz=abs(s) / (2.0 * math.pi), modulus=float(abs(lam)))
        if mode.zeta > 0.0 and mode.time_constant_s > slowest_time_constant:
            modes.append(mode)
    return sorted(modes, key=lambda m: m.zeta)


def _damped_sinusoid(t, a, b, amplitude, sigma, omega, phi):
    return a + b * t + amplitude * np.exp(-sigma * t) * np.cos(omega * t + phi)


def measured_ringing(r: Results, start: float, duration: float, frequency_guess_hz: float) -> Mode:
    """The ringing of a run's tracking error e_t = p - y_d over [start, start + duration]: a damped
    sinusoid fitted to the component that oscillates most (module docstring)."""
    keep = (r.time >= start) & (r.time <= start + duration)
    if np.count_nonzero(keep) < 20:
        raise ValueError(f"the window [{start}, {start + duration}] s holds fewer than 20 samples")
    t = r.time[keep] - start
    error = (r["Arm.p"] - r["Controller.y_d"])[keep]
    spread = [np.ptp(error[:, i] - np.polyval(np.polyfit(t, error[:, i], 1), t)) for i in range(3)]
    x = error[:, int(np.argmax(spread))]
    omega = 2.0 * math.pi * frequency_guess_hz
    guess = (float(x.mean()), 0.0, float(np.ptp(x)) / 2.0, 0.5, omega, 0.0)
    best = None
    for phi in np.linspace(0.0, 2.0 * math.pi, 8, endpoint=False):
        try:
            params, _ = curve_fit(_damped_sinusoid, t, x, p0=(*guess[:5], phi), maxfev=20000)
        except RuntimeError:
            continue
        residual = float(np.sum((_damped_sinusoid(t, *params) - x) ** 2))
        if best is None or residual < best[0]:
            best = (residual, params)
    if best is None:
        raise ValueError("no damped sinusoid fits the tracking error in that window")
    _, (_, _, _, sigma, omega_d, _) = best
    omega_n = math.hypot(sigma, omega_d)
    return Mode(zeta=sigma / omega_n, frequency_hz=omega_n / (2.0 * math.pi), modulus=float("nan"))


def translational_inertia(robot_name: str, q: np.ndarray) -> np.ndarray:
    """Lambda_t: the translational block of the operational-space inertia (J M^-1 J^T)^-1 of the
    end effector (6-D J, orientation held), Khatib 1987: the mass a pure translation moves."""
    import pinocchio as pin

    from plant.robots import load_robot

    robot = load_robot(robot_name)
    model, data = robot.model, robot.model.createData()
    mass = pin.crba(model, data, q)
    mass = np.triu(mass) + np.triu(mass, 1).T
    jac = pin.computeFrameJacobian(model, data, q, robot.end_effector_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    return np.linalg.inv(jac @ np.linalg.solve(mass, jac.T))[:3, :3]


def coupled_axis_modes(inertia: float, K_p: float, D: float, tau: float, k: float, d: float) -> list[Mode]:
    """Modes of one Cartesian axis: JT-PD robot Lambda p'' + D p' + K_p p = K_p y + D y' (no inertia
    shaping) with the coupled virtual DMP tau^2 y'' + d tau y' = -k p (eq. 9 with k_c = k about the
    goal): (Lambda s^2 + D s + K_p)(tau^2 s^2 + d tau s) + k (K_p + D s) = 0."""
    poly = np.polyadd(np.polymul([inertia, D, K_p], [tau**2, d * tau, 0.0]), [0.0, 0.0, 0.0, k * D, k * K_p])
    return _continuous_modes(np.roots(poly))


def impedance_axis_modes(inertia: float, K_p: float, D: float) -> list[Mode]:
    """Modes of the conventional scheme's axis: Lambda s^2 + D s + K_p = 0 (y = y_d does not see p)."""
    return _continuous_modes(np.roots([inertia, D, K_p]))


def _continuous_modes(roots: np.ndarray) -> list[Mode]:
    modes = [
        Mode(zeta=-s.real / abs(s), frequency_hz=abs(s) / (2.0 * math.pi), modulus=float("nan"))
        for s in roots
        if s.imag > 0.0
    ]
    return sorted(modes, key=lambda m: m.zeta)
