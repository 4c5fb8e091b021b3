"""Compiled hot path of the arm plant (:mod:`plant.arm`): the RK4 stages around Pinocchio's ABA.

One sub-step of classic RK4 over dt (:class:`plant.integrator.FixedStepRK4`, its reference) is,
with Z = [x0; k1; k2; k3; k4] and the stage derivatives k_j = (qd_j, qdd_j),

    x1 = x0, x2 = x0 + dt/2 k1, x3 = x0 + dt/2 k2, x4 = x0 + dt k3,
    x <- x0 + dt/6 (k1 + 2 k2 + 2 k3 + k4),

each stage state a product of a row of the RK4 tableau with the rows of Z computed so far, as in
the reference (the same BLAS call, so the same rounding). At stage state x_j the arm needs the
stage torque (the reference: the derivative closure of ``ArmModel._make_derivative``)

    tau_j = tau + J(q_j)^T (F_ext, M_ext) - b qd_j - f_c tanh(qd_j / v_s) + tau_stop(q_j, qd_j),

tau_stop the end stops' ElastoGap law (reference :class:`plant.end_stops.EndStops`), and then
qdd_j = ABA(q_j, qd_j, tau_j), a Pinocchio call made between two kernels: :func:`arm_stage` writes
k_{j-1} from the previous ABA result, forms x_j and tau_j; :func:`arm_finish` writes k4 and forms
the new state. With a wrench on a robot whose Jacobian depends on q, the Pinocchio Jacobian at
q_j comes between :func:`arm_stage_state` and :func:`arm_stage_torque_wrench` instead.

For a chain of prismatic joints, :func:`prismatic_step` takes the whole step (all sub-steps) in one
call with qdd = M^-1 (tau - g) for the constant M and g of such a chain (:mod:`plant.arm` says why
that is exact), and :func:`prismatic_outputs` the outputs with the affine forward kinematics.

Everything lives in two flat float64 arrays: ``work`` (state and scratch, :func:`work_layout`)
and ``params`` (the constant parameters, :func:`params_layout`).
"""

from __future__ import annotations

import math

import numpy as np

from fmu_sources.kernels.jit import jit

#: the RK4 tableau in ``work``: a2 (2 entries), a3 (3), a4 (4), b (5)
TABLEAU_SIZE = 14


@jit
def work_layout(n: int):
    """Offsets in ``work`` for n joints (m = 2 n): x (m), x_prev (m), stage state xt (m), Z (5 m),
    tableau (14), held torque (n), stage torque (n), wrench (6), penetration e (n); and the size."""
    m = 2 * n
    x = 0
    x_prev = x + m
    xt = x_prev + m
    z = xt + m
    tableau = z + 5 * m
    tau_held = tableau + TABLEAU_SIZE
    tau_stage = tau_held + n
    wrench = tau_stage + n
    penetration = wrench + 6
    size = penetration + n
    return x, x_prev, xt, z, tableau, tau_held, tau_stage, wrench, penetration, size


@jit
def params_layout(n: int):
    """Offsets in ``params`` for n joints: b, f_c, 1 / v_s, q_min, q_max, k, d (n each); the flags
    viscous on, Coulomb on, stops on (1 entry each); for a prismatic chain M^-1 (n x n), g (n),
    J (6 x n, (J_p; J_w)), p(q_ref) (3), q_ref (n); and the size."""
    viscous = 0
    coulomb = viscous + n
    inv_vs = coulomb + n
    q_min = inv_vs + n
    q_max = q_min + n
    stiffness = q_max + n
    damping = stiffness + n
    flags = damping + n
    m_inv = flags + 3
    gravity = m_inv + n * n
    jacobian = gravity + n
    p_ref = jacobian + 6 * n
    q_ref = p_ref + 3
    size = q_ref + n
    return (
        viscous,
        coulomb,
        inv_vs,
        q_min,
        q_max,
        stiffness,
        damping,
        flags,
        m_inv,
        gravity,
        jacobian,
        p_ref,
        q_ref,
        size,
    )


@jit
def set_tableau(work: np.ndarray, n: int, dt: float) -> None:
    """The RK4 tableau rows scaled by dt, with the leading 1 that carries x (reference:
    ``FixedStepRK4._set_tableau``): a2 = (1, dt/2), a3 = (1, 0, dt/2), a4 = (1, 0, 0, dt),
    b = (1, dt/6, dt/3, dt/3, dt/6)."""
    t = work_layout(n)[4]
    half = 0.5 * dt
    work[t : t + TABLEAU_SIZE] = 0.0
    work[t] = 1.0
    work[t + 1] = half
    work[t + 2] = 1.0
    work[t + 4] = half
    work[t + 5] = 1.0
    work[t + 8] = dt
    work[t + 9] = 1.0
    work[t + 10] = dt / 6.0
    work[t + 11] = dt / 3.0
    work[t + 12] = dt / 3.0
    work[t + 13] = dt / 6.0


@jit
def load_inputs(work: np.ndarray, n: int, u: np.ndarray) -> bool:
    """x_prev = x; held torque = tau; wrench = (F_ext, M_ext) from u = [tau, F_ext, M_ext] or
    [tau, F_ext] (M_ext = 0). Whether the wrench is non-zero (reference: ``ArmModel._load_inputs``)."""
    x, x_prev, _, _, _, tau_held, _, wrench, _, _ = work_layout(n)
    for i in range(2 * n):
        work[x_prev + i] = work[x + i]
    for i in range(n):
        work[tau_held + i] = u[i]
    on = False
    for r in range(6):
        value = u[n + r] if n + r < u.shape[0] else 0.0
        work[wrench + r] = value
        on = on or value != 0.0
    return on


@jit
def stop_penetration(q: np.ndarray, q_min: np.ndarray, q_max: np.ndarray, e: np.ndarray) -> bool:
    """e = q - clamp(q, q_min, q_max) into ``e``; whether any joint is beyond a limit (reference:
    :meth:`plant.end_stops.EndStops.penetrating`)."""
    any_in = False
    for i in range(q.shape[0]):
        e[i] = q[i] - np.minimum(np.maximum(q[i], q_min[i]), q_max[i])
        any_in = any_in or e[i] != 0.0
    return any_in


@jit
def stop_torque(e: np.ndarray, qd: np.ndarray, stiffness: np.ndarray, damping: np.ndarray, i: int) -> float:
    """tau_stop_i = -(k e + clamp(d qd, -k |e|, k |e|)) of joint i (reference:
    :meth:`plant.end_stops.EndStops.torque`, the same operations in the same order)."""
    spring = stiffness[i] * e[i]
    bound = abs(spring)
    damper = np.maximum(np.minimum(damping[i] * qd[i], bound), -bound)
    return 0.0 - (spring + damper)


@jit
def add_friction_and_stops(tau: np.ndarray, q: np.ndarray, qd: np.ndarray, params: np.ndarray, e: np.ndarray) -> None:
    """tau <- tau - b qd - f_c tanh(qd / v_s) + tau_stop(q, qd), each term in the reference's order
    and only when on (the derivative closure of ``ArmModel._make_derivative``)."""
    n = q.shape[0]
    viscous, coulomb, inv_vs, q_min, q_max, stiffness, damping, flags = params_layout(n)[:8]
    if params[flags] != 0.0:
        for i in range(n):
            tau[i] = tau[i] - params[viscous + i] * qd[i]
    if params[flags + 1] != 0.0:
        for i in range(n):
            tau[i] = tau[i] - params[coulomb + i] * math.tanh(qd[i] * params[inv_vs + i])
    if params[flags + 2] != 0.0 and stop_penetration(q, params[q_min : q_min + n], params[q_max : q_max + n], e):
        k, d = params[stiffness : stiffness + n], params[damping : damping + n]
        for i in range(n):
            tau[i] = tau[i] + stop_torque(e, qd, k, d, i)


@jit
def arm_stage_state(stage: int, work: np.ndarray, qdd: np.ndarray) -> None:
    """Stage ``stage`` (1..4) of an RK4 sub-step: k_{stage-1} = (qd of the stage state, qdd) (stage >
    1), then the stage state xt = x0 (stage 1, x0 = x) or the tableau row times Z (reference:
    :meth:`plant.integrator.FixedStepRK4.integrate`)."""
    n = qdd.shape[0]
    m = 2 * n
    x, _, xt, z0, tableau = work_layout(n)[:5]
    z = work[z0 : z0 + 5 * m].reshape((5, m))
    state = work[xt : xt + m]
    if stage == 1:
        for i in range(m):
            z[0, i] = work[x + i]
            state[i] = work[x + i]
        return
    k = z[stage - 1]
    for i in range(n):
        k[i] = state[n + i]
        k[n + i] = qdd[i]
    if stage == 2:
        np.dot(work[tableau : tableau + 2], z[:2], state)  # x + dt/2 k1
    elif stage == 3:
        np.dot(work[tableau + 2 : tableau + 5], z[:3], state)  # x + dt/2 k2
    else:
        np.dot(work[tableau + 5 : tableau + 9], z[:4], state)  # x + dt k3


@jit
def arm_stage_torque(work: np.ndarray, params: np.ndarray, n: int) -> None:
    """Stage torque tau_s = tau - b qd - f_c tanh(qd / v_s) + tau_stop at the stage state."""
    xt, _, _, tau_held, tau_stage, _, penetration = work_layout(n)[2:9]
    tau = work[tau_stage : tau_stage + n]
    for i in range(n):
        tau[i] = work[tau_held + i]
    add_friction_and_stops(
        tau, work[xt : xt + n], work[xt + n : xt + 2 * n], params, work[penetration : penetration + n]
    )


@jit
def arm_stage(stage: int, work: np.ndarray, params: np.ndarray, qdd: np.ndarray) -> None:
    """:func:`arm_stage_state` then :func:`arm_stage_torque`: what precedes the stage's ABA call
    without a wrench (or with a fixed Jacobian, its J^T wrench in the held torque)."""
    arm_stage_state(stage, work, qdd)
    arm_stage_torque(work, params, qdd.shape[0])


@jit
def arm_stage_torque_wrench(work: np.ndarray, params: np.ndarray, jacobian: np.ndarray) -> None:
    """Stage torque tau_s = tau + J(q_s)^T (F_ext, M_ext) - b qd - f_c tanh(qd / v_s) + tau_stop, J the
    6 x n frame Jacobian at the stage state (the same BLAS product as the reference's)."""
    n = jacobian.shape[1]
    xt, _, _, tau_held, tau_stage, wrench, penetration = work_layout(n)[2:9]
    tau = work[tau_stage : tau_stage + n]
    np.dot(work[wrench : wrench + 6], jacobian, tau)
    for i in range(n):
        tau[i] = work[tau_held + i] + tau[i]
    add_friction_and_stops(
        tau, work[xt : xt + n], work[xt + n : xt + 2 * n], params, work[penetration : penetration + n]
    )


@jit
def arm_finish(work: np.ndarray, qdd: np.ndarray) -> bool:
    """k4 = (qd of the stage state, qdd), x = x0 + dt/6 (k1 + 2 k2 + 2 k3 + k4) (one BLAS product,
    as in the reference); whether x . x is finite (the reference's check, done after the step)."""
    n = qdd.shape[0]
    m = 2 * n
    x, _, xt, z0, tableau = work_layout(n)[:5]
    z = work[z0 : z0 + 5 * m].reshape((5, m))
    k = z[4]
    for i in range(n):
        k[i] = work[xt + n + i]
        k[n + i] = qdd[i]
    state = work[x : x + m]
    np.dot(work[tableau + 9 : tableau + 14], z, state)
    return math.isfinite(np.dot(state, state))


@jit
def limit_outputs(work: np.ndarray, params: np.ndarray, n: int, c: np.ndarray) -> None:
    """c[:n] = q, c[n:2n] = qd, c[2n+6] = at_limit (1 while any q_i >= q_max_i or q_i <= q_min_i, reference
    :meth:`~plant.end_stops.EndStops.at_limit`), c[2n+7:] = tau_stop at the state (0 inside the limits or
    with the stops off); c[2n:2n+6] (p, v) is left to the caller."""
    layout = work_layout(n)
    x, penetration = layout[0], layout[8]
    q_min, q_max, stiffness, damping, flags = params_layout(n)[3:8]
    q, qd = work[x : x + n], work[x + n : x + 2 * n]
    at_limit = False
    for i in range(n):
        c[i] = q[i]
        c[n + i] = qd[i]
        at_limit = at_limit or q[i] >= params[q_max + i] or q[i] <= params[q_min + i]
    c[2 * n + 6] = 1.0 if at_limit else 0.0
    stop = c[2 * n + 7 : 3 * n + 7]
    e = work[penetration : penetration + n]
    if (
        at_limit
        and params[flags + 2] != 0.0
        and stop_penetration(q, params[q_min : q_min + n], params[q_max : q_max + n], e)
    ):
        k, d = params[stiffness : stiffness + n], params[damping : damping + n]
        for i in range(n):
            stop[i] = stop_torque(e, qd, k, d, i)
    else:
        stop[:] = 0.0


@jit
def copy_outputs(c: np.ndarray, y: np.ndarray) -> None:
    """y = the leading y.size entries of c."""
    for i in range(y.shape[0]):
        y[i] = c[i]


@jit
def arm_outputs(
    work: np.ndarray, params: np.ndarray, p: np.ndarray, v: np.ndarray, c: np.ndarray, y: np.ndarray
) -> None:
    """The output cache c = (q, qd, p, v, at_limit, limit_torque) with p, v from Pinocchio's forward
    kinematics (reference: ``ArmModel.outputs``), and y its leading part."""
    n = (c.shape[0] - 7) // 3
    limit_outputs(work, params, n, c)
    for r in range(3):
        c[2 * n + r] = p[r]
        c[2 * n + 3 + r] = v[r]
    copy_outputs(c, y)


@jit
def prismatic_acceleration(params: np.ndarray, tau: np.ndarray, qdd: np.ndarray) -> None:
    """qdd = M^-1 (tau - g) with the constant M^-1 and g of a prismatic chain (reference: pin.aba)."""
    n = tau.shape[0]
    m_inv, gravity = params_layout(n)[8:10]
    for i in range(n):
        total = 0.0
        for j in range(n):
            total += params[m_inv + i * n + j] * (tau[j] - params[gravity + j])
        qdd[i] = total


@jit
def prismatic_derivative(work: np.ndarray, params: np.ndarray, n: int, state: np.ndarray, k: np.ndarray) -> None:
    """k = (qd, M^-1 (tau_held - b qd - f_c tanh(qd / v_s) + tau_stop - g)) at ``state``."""
    _, _, _, _, _, tau_held, tau_stage, _, penetration, _ = work_layout(n)
    tau = work[tau_stage : tau_stage + n]
    for i in range(n):
        tau[i] = work[tau_held + i]
    add_friction_and_stops(tau, state[:n], state[n:], params, work[penetration : penetration + n])
    for i in range(n):
        k[i] = state[n + i]
    prismatic_acceleration(params, tau, k[n:])


@jit
def prismatic_step(n: int, substeps: int, dt: float, work: np.ndarray, params: np.ndarray, u: np.ndarray) -> bool:
    """One communication step of a prismatic chain of n joints: inputs loaded (:func:`load_inputs`),
    the held torque tau + J_p^T F_ext + J_w^T M_ext (J constant), then ``substeps`` RK4 sub-steps of dt
    with :func:`prismatic_derivative` (the reference's tableau); whether x . x is finite after them."""
    m = 2 * n
    load_inputs(work, n, u)
    x, _, xt, z0, _, tau_held, _, wrench = work_layout(n)[:8]
    jacobian = params_layout(n)[10]
    for i in range(n):
        total = 0.0
        for r in range(6):
            total += work[wrench + r] * params[jacobian + r * n + i]
        work[tau_held + i] = work[tau_held + i] + total
    z = work[z0 : z0 + 5 * m].reshape((5, m))
    x0, k1, k2, k3, k4 = z[0], z[1], z[2], z[3], z[4]
    state = work[x : x + m]
    stage = work[xt : xt + m]
    half = 0.5 * dt
    b1, b2 = dt / 6.0, dt / 3.0
    for _ in range(substeps):
        x0[:] = state
        prismatic_derivative(work, params, n, x0, k1)
        for i in range(m):
            stage[i] = x0[i] + half * k1[i]
        prismatic_derivative(work, params, n, stage, k2)
        for i in range(m):
            stage[i] = x0[i] + half * k2[i]
        prismatic_derivative(work, params, n, stage, k3)
        for i in range(m):
            stage[i] = x0[i] + dt * k3[i]
        prismatic_derivative(work, params, n, stage, k4)
        for i in range(m):
            state[i] = x0[i] + b1 * k1[i] + b2 * k2[i] + b2 * k3[i] + b1 * k4[i]
    total = 0.0
    for i in range(m):
        total += state[i] * state[i]
    return math.isfinite(total)


@jit
def prismatic_outputs(work: np.ndarray, params: np.ndarray, c: np.ndarray, y: np.ndarray) -> None:
    """The output cache c with p = p(q_ref) + J_p (q - q_ref), v = J_p qd (exact for a prismatic chain),
    and y its leading part."""
    n = (c.shape[0] - 7) // 3
    limit_outputs(work, params, n, c)
    jacobian, p_ref, q_ref = params_layout(n)[10:13]
    for r in range(3):
        position = 0.0
        velocity = 0.0
        for i in range(n):
            position += params[jacobian + r * n + i] * (c[i] - params[q_ref + i])
            velocity += params[jacobian + r * n + i] * c[n + i]
        c[2 * n + r] = params[p_ref + r] + position
        c[2 * n + 3 + r] = velocity
    copy_outputs(c, y)
