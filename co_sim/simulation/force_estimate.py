"""External-force estimate of a run: a generalized-momentum observer on the controller's nominal model.

What a real arm's controller shows as its "estimated external force" (the paper's Fig. 9 comes from
the KUKA's estimator; Franka's ``O_F_ext_hat_K`` is computed the same way): the observer of De Luca
& Mattone (ICRA 2003; De Luca, Albu-Schaeffer, Haddadin & Hirzinger, IROS 2006, eq. 6)

    r(t) = K_O ( M(q) qd - integral_0^t (tau + C(q, qd)^T qd - g(q) + r) ds - M(q0) qd0 ),

so dr/dt = K_O (tau_ext - r): r is tau_ext low-passed with bandwidth K_O (1/s), where tau_ext is
every joint torque the model does not explain (external forces, an unknown payload, friction, model
errors), because the momentum p = M qd obeys dp/dt = tau + C^T qd - g + tau_ext. The tip wrench is
W_hat = J^{+T} r with J the 6 x n LOCAL_WORLD_ALIGNED Jacobian of the end-effector frame (its
pseudo-inverse also covers robots without rotation, J_w = 0); F_hat is its translational part.

Sampled data (the master's convention: the torque of row k is held over [t_k, t_k+1]): over a step
the mean of tau_ext is w_k = (p_k+1 - p_k) / h - tau_k - (beta_k + beta_k+1) / 2 with
beta = C^T qd - g (trapezoid), and r_k+1 = a r_k + (1 - a) w_k, a = exp(-K_O h): the exact response
of dr/dt = K_O (w_k - r) over the step. Plain numpy + Pinocchio, no FMI.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from co_sim.simulation.results import Results
from fmu_sources.cores.controller import nominal_model
from plant.robots import RobotModel, load_robot

#: observer gain K_O (1/s): a 20 ms time constant, in the range of De Luca's experiments
DEFAULT_GAIN = 50.0

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def momentum_observer(
    robot: RobotModel, time: np.ndarray, q: np.ndarray, qd: np.ndarray, tau: np.ndarray, gain: float = DEFAULT_GAIN
) -> np.ndarray:
    """r (steps, n): the momentum observer's estimate of tau_ext at each sample, r_0 = 0 (module doc)."""
    time, q, qd, tau = (np.asarray(a, dtype=float) for a in (time, q, qd, tau))
    n = robot.nq
    steps = len(time)
    for name, a in (("q", q), ("qd", qd), ("tau", tau)):
        if a.shape != (steps, n):
            raise ValueError(f"{name} has shape {a.shape}; expected ({steps}, {n}) for {steps} times, {n} joints")
    if not (np.isfinite(gain) and gain > 0.0):
        raise ValueError(f"observer gain must be a finite number > 0 (1/s), got {gain!r}")
    h = np.diff(time)
    if np.any(h <= 0.0):
        raise ValueError("time must increase strictly")
    model, data = robot.model, robot.model.createData()
    momentum = np.empty((steps, n))
    beta = np.empty((steps, n))
    zero = np.zeros(n)
    for k in range(steps):
        g = pin.computeGeneralizedGravity(model, data, q[k])
        np.subtract(pin.rnea(model, data, q[k], zero, qd[k]), g, out=momentum[k])  # M qd = RNEA(q, 0, qd) - g
        C = pin.computeCoriolisMatrix(model, data, q[k], qd[k])
        np.dot(C.T, qd[k], out=beta[k])
        beta[k] -= g
    w = np.diff(momentum, axis=0) / h[:, None] - tau[:-1] - 0.5 * (beta[:-1] + beta[1:])
    a = np.exp(-gain * h)
    r = np.zeros((steps, n))
    for k in range(steps - 1):
        np.multiply(r[k], a[k], out=r[k + 1])
        r[k + 1] += (1.0 - a[k]) * w[k]
    return r


def tip_force(robot: RobotModel, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """F_hat (steps, 3): the translational part of W_hat = J(q)^{+T} r at each sample (world axes)."""
    q, r = np.asarray(q, dtype=float), np.asarray(r, dtype=float)
    model, data = robot.model, robot.model.createData()
    J = np.empty((len(q), 6, robot.nq))
    for k in range(len(q)):
        J[k] = pin.computeFrameJacobian(model, data, q[k], robot.end_effector_id, _LWA)
    wrench = np.linalg.pinv(np.swapaxes(J, 1, 2)) @ r[:, :, None]
    return wrench[:, :3, 0]


def estimated_force(
    results: Results, robot: str | RobotModel, gain: float = DEFAULT_GAIN, nominal_payload_mass: float = 0.0
) -> np.ndarray:
    """F_hat (steps, 3) of a run from its Arm.q, Arm.qd and Controller.tau columns (module doc).

    ``robot`` is a catalogue name (the nominal model is built with ``nominal_payload_mass``) or the
    controller's nominal :class:`~plant.robots.RobotModel` itself.
    """
    missing = [c for c in ("Arm.q", "Arm.qd", "Controller.tau") if c not in results]
    if missing:
        raise ValueError(f"the force estimate needs the result columns {', '.join(missing)}; the run has none")
    model = nominal_model(load_robot(robot), nominal_payload_mass) if isinstance(robot, str) else robot
    q = results["Arm.q"]
    r = momentum_observer(model, results.time, q, results["Arm.qd"], results["Controller.tau"], gain)
    return tip_force(model, q, r)
