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
qdd_j = ABA(q_j, qd_j, tau_j), a Pinocchio call made between two kernels: :func:`arm_begin` loads
the inputs and forms x_1 and tau_1; :func:`arm_stage` writes k_{j-1} from the previous ABA result,
forms x_j and tau_j; :func:`arm_finish` writes k4, forms the new state (and x_1, tau_1 of the next
sub-step). With a wrench on a robot whose Jacobian depends on q, the Pinocchio Jacobian at q_j comes
between :func:`arm_stage_state` and :func:`arm_stage_torque_wrench`.

For a chain of prismatic joints, :func:`prismatic_step` takes the whole step (all sub-steps) in one
call with qdd = M^-1 (tau - g) for the constant M and g of such a chain (:mod:`plant.arm` says why
that is exact), and :func:`prismatic_outputs` the outputs with the affine forward kinematics.

Everything lives in two flat float64 arrays: ``work`` (state, scratch and the output cache,
:func:`work_layout`) and ``params`` (the constant parameters, :func:`params_layout`); the kernels
index them by offset (a slice costs reference counting: only the BLAS products take views).
"""

from __future__ import annotations

import math

import numpy as np

from fmu_sources.compiled.jit import jit

#: the RK4 tableau in ``work``: a2 (2 entries), a3 (3), a4 (4), b (5)
TABLEAU_SIZE = 14


@jit
def work_layout(n: int):
    """Offsets in ``work`` for n joints (m = 2 n): x (m), x_prev (m), stage state xt (m), Z (5 m rows
    x0, k1..k4), tableau (14), held torque (n), stage torque (n), wrench (6), penetration e (n), output
    cache y (3 n + 7); and the size."""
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
    y = penetration + n
    size = y + 3 * n + 7
    return x, x_prev, xt, z, tableau, tau_held, tau_stage, wrench, penetration, y, size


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
    x, x_prev, _, _, _, tau_held, _, wrench = work_layout(n)[:8]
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
def stop_penetration(work: np.ndarray, params: np.ndarray, n: int, q_at: int) -> bool:
    """e = q - clamp(q, q_min, q_max) for q = work[q_at : q_at + n] into the penetration scratch;
    whether any joint is beyond a limit (reference: :meth:`plant.end_stops.EndStops.penetrating`)."""
    e_at = work_layout(n)[8]
    q_min, q_max = params_layout(n)[3:5]
    beyond = False
    for i in range(n):
        q = work[q_at + i]
        e = q - np.minimum(np.maximum(q, params[q_min + i]), params[q_max + i])
        work[e_at + i] = e
        beyond = beyond or e != 0.0
    return beyond


@jit
def stop_torque(work: np.ndarray, params: np.ndarray, n: int, qd_at: int, i: int) -> float:
    """tau_stop_i = -(k e + clamp(d qd, -k |e|, k |e|)) of joint i for the penetration of the last
    :func:`stop_penetration` (reference: :meth:`plant.end_stops.EndStops.torque`, the same operations
    in the same order)."""
    e_at = work_layout(n)[8]
    stiffness, damping = params_layout(n)[5:7]
    spring = params[stiffness + i] * work[e_at + i]
    bound = abs(spring)
    damper = np.maximum(np.minimum(params[damping + i] * work[qd_at + i], bound), -bound)
    return 0.0 - (spring + damper)


@jit
def add_friction_and_stops(work: np.ndarray, params: np.ndarray, n: int, q_at: int) -> None:
    """tau_s <- tau_s - b qd - f_c tanh(qd / v_s) + tau_stop(q, qd) at the state (q, qd) =
    work[q_at : q_at + 2 n], each term in the reference's order and only when on (the derivative
    closure of ``ArmModel._make_derivative``)."""
    tau = work_layout(n)[6]
    viscous, coulomb, inv_vs, _, _, _, _, flags = params_layout(n)[:8]
    qd = q_at + n
    if params[flags] != 0.0:
        for i in range(n):
            work[tau + i] = work[tau + i] - params[viscous + i] * work[qd + i]
    if params[flags + 1] != 0.0:
        for i in range(n):
            work[tau + i] = work[tau + i] - params[coulomb + i] * math.tanh(work[qd + i] * params[inv_vs + i])
    if params[flags + 2] != 0.0 and stop_penetration(work, params, n, q_at):
        for i in range(n):
            work[tau + i] = work[tau + i] + stop_torque(work, params, n, qd, i)


@jit
def stage_torque(work: np.ndarray, params: np.ndarray, n: int) -> None:
    """Stage torque tau_s = tau - b qd - f_c tanh(qd / v_s) + tau_stop at the stage state xt."""
    xt, _, _, tau_held, tau_stage = work_layout(n)[2:7]
    for i in range(n):
        work[tau_stage + i] = work[tau_held + i]
    add_friction_and_stops(work, params, n, xt)


@jit
def first_stage(work: np.ndarray, params: np.ndarray, n: int) -> None:
    """Stage 1 of a sub-step: x0 = x, the stage state xt = x0 and its torque (without J^T wrench)."""
    x, _, xt, z = work_layout(n)[:4]
    for i in range(2 * n):
        work[z + i] = work[x + i]
        work[xt + i] = work[x + i]
    stage_torque(work, params, n)


@jit
def arm_begin(n: int, work: np.ndarray, params: np.ndarray, u: np.ndarray) -> bool:
    """:func:`load_inputs`, then stage 1 of the first sub-step (:func:`first_stage`); whether the
    wrench is non-zero (then the caller replaces the stage torque by :func:`arm_stage_torque_wrench`)."""
    wrench = load_inputs(work, n, u)
    first_stage(work, params, n)
    return wrench


@jit
def arm_stage_state(stage: int, work: np.ndarray, qdd: np.ndarray) -> None:
    """Stage ``stage`` (2..4) of an RK4 sub-step: k_{stage-1} = (qd of the previous stage state, qdd),
    then the stage state xt = the tableau row times Z[:stage], one BLAS product as in the reference
    (:meth:`plant.integrator.FixedStepRK4.integrate`)."""
    n = qdd.shape[0]
    m = 2 * n
    xt, z, tableau = work_layout(n)[2:5]
    k = z + (stage - 1) * m
    for i in range(n):
        work[k + i] = work[xt + n + i]
        work[k + n + i] = qdd[i]
    rows = work[z : z + stage * m].reshape((stage, m))
    state = work[xt : xt + m]
    if stage == 2:
        np.dot(work[tableau : tableau + 2], rows, state)  # x + dt/2 k1
    elif stage == 3:
        np.dot(work[tableau + 2 : tableau + 5], rows, state)  # x + dt/2 k2
    else:
        np.dot(work[tableau + 5 : tableau + 9], rows, state)  # x + dt k3


@jit
def arm_stage(stage: int, work: np.ndarray, params: np.ndarray, qdd: np.ndarray) -> None:
    """:func:`arm_stage_state` then :func:`stage_torque`: what precedes the ABA call of stage 2..4
    without a wrench."""
    arm_stage_state(stage, work, qdd)
    stage_torque(work, params, qdd.shape[0])


@jit
def arm_stage_torque_wrench(work: np.ndarray, params: np.ndarray, jacobian: np.ndarray) -> None:
    """Stage torque tau_s = tau + J(q_s)^T (F_ext, M_ext) - b qd - f_c tanh(qd / v_s) + tau_stop, J the
    6 x n frame Jacobian at the stage state (the same BLAS product as the reference's)."""
    n = jacobian.shape[1]
    xt, _, _, tau_held, tau_stage, wrench = work_layout(n)[2:8]
    tau = work[tau_stage : tau_stage + n]
    np.dot(work[wrench : wrench + 6], jacobian, tau)
    for i in range(n):
        tau[i] = work[tau_held + i] + tau[i]
    add_friction_and_stops(work, params, n, xt)


@jit
def arm_finish(work: np.ndarray, params: np.ndarray, qdd: np.ndarray, more: bool) -> bool:
    """k4 = (qd of the stage state, qdd), x = x0 + dt/6 (k1 + 2 k2 + 2 k3 + k4) (one BLAS product, as
    in the reference), and with ``more`` sub-steps to come stage 1 of the next (:func:`first_stage`);
    whether x . x is finite (the reference's check, made after the step)."""
    n = qdd.shape[0]
    m = 2 * n
    x, _, xt, z, tableau = work_layout(n)[:5]
    k = z + 4 * m
    for i in range(n):
        work[k + i] = work[xt + n + i]
        work[k + n + i] = qdd[i]
    state = work[x : x + m]
    np.dot(work[tableau + 9 : tableau + 14], work[z : z + 5 * m].reshape((5, m)), state)
    if more:
        first_stage(work, params, n)
    total = 0.0
    for i in range(m):
        total += work[x + i] * work[x + i]
    return math.isfinite(total)


@jit
def limit_outputs(work: np.ndarray, params: np.ndarray, n: int) -> None:
    """In the output cache: y[:n] = q, y[n:2n] = qd, y[2n+6] = at_limit (1 while any q_i >= q_max_i or
    q_i <= q_min_i, reference :meth:`~plant.end_stops.EndStops.at_limit`), y[2n+7:] = tau_stop at the
    state (0 inside the limits or with the stops off); y[2n:2n+6] (p, v) is left to the caller."""
    layout = work_layout(n)
    x, y = layout[0], layout[9]
    q_min, q_max, _, _, flags = params_layout(n)[3:8]
    at_limit = False
    for i in range(n):
        q = work[x + i]
        work[y + i] = q
        work[y + n + i] = work[x + n + i]
        at_limit = at_limit or q >= params[q_max + i] or q <= params[q_min + i]
    work[y + 2 * n + 6] = 1.0 if at_limit else 0.0
    stop = y + 2 * n + 7
    if at_limit and params[flags + 2] != 0.0 and stop_penetration(work, params, n, x):
        for i in range(n):
            work[stop + i] = stop_torque(work, params, n, x + n, i)
    else:
        for i in range(n):
            work[stop + i] = 0.0


@jit
def copy_outputs(cache: np.ndarray, y: np.ndarray) -> None:
    """y = the leading y.size entries of the output cache (ValueError for a y longer than it)."""
    if y.shape[0] > cache.shape[0]:
        raise ValueError("arm output y has more entries than the arm's outputs (3 n + 7)")
    for i in range(y.shape[0]):
        y[i] = cache[i]


@jit
def arm_outputs(n: int, work: np.ndarray, params: np.ndarray, p: np.ndarray, v: np.ndarray, y: np.ndarray) -> None:
    """The output cache (q, qd, p, v, at_limit, limit_torque) with p, v from Pinocchio's forward
    kinematics (reference: ``ArmModel._readable_outputs``), and y its leading part."""
    limit_outputs(work, params, n)
    cache = work_layout(n)[9]
    for r in range(3):
        work[cache + 2 * n + r] = p[r]
        work[cache + 2 * n + 3 + r] = v[r]
    copy_outputs(work[cache : cache + 3 * n + 7], y)


@jit
def prismatic_derivative(work: np.ndarray, params: np.ndarray, n: int, state: int, k: int) -> None:
    """work[k : k + 2 n] = (qd, M^-1 (tau_held - b qd - f_c tanh(qd / v_s) + tau_stop - g)) at the state
    work[state : state + 2 n] of a prismatic chain (constant M^-1 and g; reference: pin.aba)."""
    tau_held, tau = work_layout(n)[5:7]
    m_inv, gravity = params_layout(n)[8:10]
    for i in range(n):
        work[tau + i] = work[tau_held + i]
    add_friction_and_stops(work, params, n, state)
    for i in range(n):
        work[k + i] = work[state + n + i]
    for i in range(n):
        total = 0.0
        for j in range(n):
            total += params[m_inv + i * n + j] * (work[tau + j] - params[gravity + j])
        work[k + n + i] = total


@jit
def prismatic_step(n: int, substeps: int, dt: float, work: np.ndarray, params: np.ndarray, u: np.ndarray) -> bool:
    """One communication step of a prismatic chain of n joints: inputs loaded (:func:`load_inputs`),
    the held torque tau + J_p^T F_ext + J_w^T M_ext (J constant), then ``substeps`` RK4 sub-steps of dt
    with :func:`prismatic_derivative` (the reference's tableau); whether x . x is finite after them."""
    m = 2 * n
    load_inputs(work, n, u)
    x, _, xt, z, _, tau_held, _, wrench = work_layout(n)[:8]
    jacobian = params_layout(n)[10]
    for i in range(n):
        total = 0.0
        for r in range(6):
            total += work[wrench + r] * params[jacobian + r * n + i]
        work[tau_held + i] = work[tau_held + i] + total
    x0, k1, k2, k3, k4 = z, z + m, z + 2 * m, z + 3 * m, z + 4 * m
    half = 0.5 * dt
    b1, b2 = dt / 6.0, dt / 3.0
    for _ in range(substeps):
        for i in range(m):
            work[x0 + i] = work[x + i]
        prismatic_derivative(work, params, n, x0, k1)
        for i in range(m):
            work[xt + i] = work[x0 + i] + half * work[k1 + i]
        prismatic_derivative(work, params, n, xt, k2)
        for i in range(m):
            work[xt + i] = work[x0 + i] + half * work[k2 + i]
        prismatic_derivative(work, params, n, xt, k3)
        for i in range(m):
            work[xt + i] = work[x0 + i] + dt * work[k3 + i]
        prismatic_derivative(work, params, n, xt, k4)
        for i in range(m):
            work[x + i] = work[x0 + i] + b1 * work[k1 + i] + b2 * work[k2 + i] + b2 * work[k3 + i] + b1 * work[k4 + i]
    total = 0.0
    for i in range(m):
        total += work[x + i] * work[x + i]
    return math.isfinite(total)


@jit
def prismatic_outputs(n: int, work: np.ndarray, params: np.ndarray, y: np.ndarray) -> None:
    """The output cache with p = p(q_ref) + J_p (q - q_ref), v = J_p qd (exact for a prismatic chain,
    ``plant.arm``), and y its leading part."""
    limit_outputs(work, params, n)
    x, cache = work_layout(n)[0], work_layout(n)[9]
    jacobian, p_ref, q_ref = params_layout(n)[10:13]
    for r in range(3):
        position = 0.0
        velocity = 0.0
        for i in range(n):
            position += params[jacobian + r * n + i] * (work[x + i] - params[q_ref + i])
            velocity += params[jacobian + r * n + i] * work[x + n + i]
        work[cache + 2 * n + r] = params[p_ref + r] + position
        work[cache + 2 * n + 3 + r] = velocity
    copy_outputs(work[cache : cache + 3 * n + 7], y)
