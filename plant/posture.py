"""A start posture, a goal and wrist gains for an arm that has none set by hand: deterministic.

Start posture (:func:`choose_home`): among candidate postures q (the middle of the joint ranges and
:data:`CANDIDATES` points drawn uniformly, with a fixed seed, inside the ranges shrunk by 10 % at
each end; a range wider than (-pi, pi) is cut to it), keep those with the tool pointing down (the
last joint's axis, which is the tool's roll axis on a serial arm, within 30 degrees of -z) and the
controlled point p above the base (z >= 0.1 r, with r the largest |p| over the candidates) and off
the base axis (sqrt(x^2 + y^2) >= 0.25 r, away from the shoulder singularity); of those, the one
with the largest

    score(q) = sigma_min(J(q)) * min(1, m(q) / 0.2),

with J the 6 x n Jacobian of the controlled frame (LOCAL_WORLD_ALIGNED; its 3 x n position rows
when n < 6), sigma_min its smallest singular value (the distance to the nearest singularity:
Klein & Blaho, *Dexterity measures for the design and control of kinematically redundant
manipulators*, IJRR 6(2), 1987) and m(q) the smallest distance of a joint to its limits as a
fraction of its range.

Goal (:func:`choose_goal`): g = p_home + L d for the first direction d of :data:`GOAL_DIRECTIONS`
(the paper's Sec. V displacement (0.35, -0.13, 0.23) m first) with L = 0.25 r, whose straight line
from p_home is tracked by inverse kinematics (orientation held, damped least squares) with every
joint inside its limits and sigma_min(J) >= half its value at home along the whole line.

Wrist gains (:func:`wrist_gains`): the Panda's K_o, D_o, D_null of the Jacobian-transpose law,
scaled down until the sampled loop's fastest damping mode is as far inside the explicit-Euler bound
at h = 2 ms as the Panda's own (:func:`damping_rate`): a light wrist needs it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
#: random candidate postures (seed 0) besides the middle of the joint ranges
CANDIDATES = 4000
#: the fraction of each joint range kept off at each end when drawing candidates
RANGE_MARGIN = 0.1
#: a tool within this angle of straight down counts as pointing down
TOOL_DOWN_DEG = 30.0
#: the directions tried for the goal, in order: the paper's Sec. V displacement, then variants
GOAL_DIRECTIONS: tuple[tuple[float, float, float], ...] = (
    (0.35, -0.13, 0.23),
    (0.35, 0.13, 0.23),
    (-0.35, -0.13, 0.23),
    (0.13, 0.35, 0.23),
    (0.13, -0.35, 0.23),
    (0.35, -0.13, -0.23),
    (0.35, 0.13, -0.23),
    (0.0, 0.0, 0.3),
)
#: the goal lies this fraction of the reach r from p_home
GOAL_FRACTION = 0.25


@dataclass(frozen=True)
class Posture:
    """A posture and what it was chosen for: p, the smallest singular value of J, the margin to the limits."""

    q: tuple[float, ...]
    p: tuple[float, float, float]
    sigma_min: float
    limit_margin: float  # smallest distance to a limit, a fraction of the joint's range


def joint_ranges(model: pin.Model) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) joint limits, each range cut to (-pi, pi) where it is wider."""
    lower = np.maximum(model.lowerPositionLimit, -math.pi)
    upper = np.minimum(model.upperPositionLimit, math.pi)
    return lower, upper


def sigma_min(model: pin.Model, data: pin.Data, frame_id: int, q: np.ndarray) -> float:
    """Smallest singular value of the frame's Jacobian at q (6 x n; its position rows when n < 6)."""
    J = pin.computeFrameJacobian(model, data, q, frame_id, _LWA)
    if model.nv < 6:
        J = J[:3]
    return float(np.linalg.svd(J, compute_uv=False)[-1])


def limit_margin(model: pin.Model, q: np.ndarray) -> float:
    """Smallest distance of a joint to its (URDF) limits as a fraction of its range."""
    lower, upper = model.lowerPositionLimit, model.upperPositionLimit
    span = np.maximum(upper - lower, 1e-12)
    return float(np.min(np.minimum(q - lower, upper - q) / span))


def describe(model: pin.Model, frame_id: int, q) -> Posture:
    """The :class:`Posture` of q: p, sigma_min(J), the margin to the limits."""
    q = np.asarray(q, dtype=float)
    data = model.createData()
    s = sigma_min(model, data, frame_id, q)
    pin.framesForwardKinematics(model, data, q)
    p = data.oMf[frame_id].translation
    return Posture(tuple(map(float, q)), tuple(map(float, p)), s, limit_margin(model, q))


def _candidates(model: pin.Model) -> np.ndarray:
    """The middle of the joint ranges, then :data:`CANDIDATES` postures drawn inside them (seed 0)."""
    lower, upper = joint_ranges(model)
    span = upper - lower
    rng = np.random.default_rng(0)
    inner = rng.uniform(lower + RANGE_MARGIN * span, upper - RANGE_MARGIN * span, size=(CANDIDATES, model.nq))
    return np.vstack([(lower + upper) / 2.0, inner])


def _points(model: pin.Model, frame_id: int, candidates: np.ndarray) -> np.ndarray:
    data = model.createData()
    points = np.zeros((len(candidates), 3))
    for i, q in enumerate(candidates):
        pin.framesForwardKinematics(model, data, q)
        points[i] = data.oMf[frame_id].translation
    return points


def reach(model: pin.Model, frame_id: int) -> float:
    """r: the largest |p| over the candidate postures."""
    return float(np.max(np.linalg.norm(_points(model, frame_id, _candidates(model)), axis=1)))


def tool_axis(model: pin.Model, data: pin.Data, frame_id: int, q: np.ndarray) -> np.ndarray:
    """The unit axis, in world coordinates, of the last joint before the frame: its column of the
    LOCAL_WORLD_ALIGNED Jacobian (angular part for a revolute joint, linear for a prismatic one)."""
    column = pin.computeFrameJacobian(model, data, q, frame_id, _LWA)[
        :, model.joints[model.frames[frame_id].parentJoint].idx_v
    ]
    axis = column[3:] if np.linalg.norm(column[3:]) > 1e-9 else column[:3]
    return axis / np.linalg.norm(axis)


def choose_home(model: pin.Model, frame_id: int) -> Posture:
    """The start posture of the module docstring; ValueError when no candidate passes the conditions."""
    candidates = _candidates(model)
    points = _points(model, frame_id, candidates)
    r = float(np.max(np.linalg.norm(points, axis=1)))
    data = model.createData()
    best, best_score = None, -1.0
    cos_down = math.cos(math.radians(TOOL_DOWN_DEG))
    for q, p in zip(candidates, points):
        if p[2] < 0.1 * r or math.hypot(p[0], p[1]) < 0.25 * r:
            continue
        if -tool_axis(model, data, frame_id, q)[2] < cos_down:
            continue
        score = sigma_min(model, data, frame_id, q) * min(1.0, limit_margin(model, q) / 0.2)
        if score > best_score:
            best, best_score = q, score
    if best is None:
        raise ValueError(
            f"no start posture found: none of {len(candidates)} candidate postures has the tool pointing down"
            " above the base and off its axis; set q_home by hand"
        )
    return describe(model, frame_id, best)


def track_line(
    model: pin.Model, frame_id: int, q0: np.ndarray, goal: np.ndarray, points: int = 40
) -> tuple[np.ndarray, float] | None:
    """Inverse kinematics along the straight line p(q0) -> goal, orientation held: the joint path
    (points x n) and the smallest sigma_min(J) on it, or None when a point is not reached (1e-5 m,
    1e-4 rad) or a joint leaves its limits. Damped least squares, dq = J^T (J J^T + lambda^2 I)^-1 err
    (Wampler, IEEE SMC 16(1), 1986), lambda = 1e-3, at most 100 iterations per point."""
    data = model.createData()
    q = np.array(q0, dtype=float)
    pin.framesForwardKinematics(model, data, q)
    start = data.oMf[frame_id].translation.copy()
    rotation = data.oMf[frame_id].rotation.copy()
    path, worst = [], math.inf
    for k in range(1, points + 1):
        target = start + (np.asarray(goal) - start) * k / points
        for _ in range(100):
            pin.framesForwardKinematics(model, data, q)
            frame = data.oMf[frame_id]
            err = np.r_[target - frame.translation, pin.log3(rotation @ frame.rotation.T)]
            if model.nv < 6:
                err = err[:3]
            if np.linalg.norm(err[:3]) < 1e-5 and np.linalg.norm(err[3:]) < 1e-4:
                break
            J = pin.computeFrameJacobian(model, data, q, frame_id, _LWA)[: len(err)]
            q = q + J.T @ np.linalg.solve(J @ J.T + 1e-6 * np.eye(len(err)), err)
        else:
            return None
        if np.any(q < model.lowerPositionLimit) or np.any(q > model.upperPositionLimit):
            return None
        worst = min(worst, sigma_min(model, data, frame_id, q))
        path.append(q.copy())
    return np.array(path), worst


def choose_goal(model: pin.Model, frame_id: int, home: Posture) -> tuple[float, float, float]:
    """The goal of the module docstring (rounded to 0.1 mm); ValueError when no direction passes."""
    length = GOAL_FRACTION * reach(model, frame_id)
    for direction in GOAL_DIRECTIONS:
        d = np.asarray(direction) / np.linalg.norm(direction)
        goal = np.round(np.asarray(home.p) + length * d, 4)
        tracked = track_line(model, frame_id, np.asarray(home.q), goal)
        if tracked is not None and tracked[1] >= 0.5 * home.sigma_min:
            return tuple(float(x) for x in goal)
    raise ValueError("no goal found: no straight line of the tried directions stays well-conditioned; set g by hand")


#: the Panda's Sec. V gains (fmu_sources.interface.catalogue.SEC_V_CONTROLLER), the start of :func:`wrist_gains`
PANDA_GAINS = {"D_p": 40.0, "K_o": 50.0, "D_o": 5.0, "D_null": 1.0}
#: h * the largest eigenvalue of M^-1 B the gains may reach (the Panda's at h = 2 ms is 1.55, stable)
DAMPING_BOUND = 1.6


def damping_rate(model: pin.Model, frame_id: int, q, D_p: float, D_o: float, D_null: float) -> float:
    """The largest eigenvalue of M(q)^-1 B, with the joint damping of the Jacobian-transpose law
    (fmu_sources.cores.impedance.JacobianTransposePd) B = J^T diag(D_p I3, D_o I3) J + D_null (I - J^T J^T+)
    (the null-space term on redundant arms only). A sampled velocity feedback qdd = -M^-1 B qd held
    over h is stable for h * that eigenvalue < 2 (the explicit Euler bound)."""
    q = np.asarray(q, dtype=float)
    data = model.createData()
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    J = pin.computeFrameJacobian(model, data, q, frame_id, _LWA)
    B = J.T @ np.diag([D_p] * 3 + [D_o] * 3) @ J
    if model.nv > 6:
        B = B + D_null * (np.eye(model.nv) - J.T @ np.linalg.pinv(J.T))
    return float(np.max(np.linalg.eigvals(np.linalg.solve(M, B)).real))


def wrist_gains(model: pin.Model, frame_id: int, q, h: float = 0.002) -> dict[str, float]:
    """K_o, D_o, D_null for an arm: the Panda's, scaled down together (K_o / D_o = 10 kept, 2
    significant digits) until h * :func:`damping_rate` <= :data:`DAMPING_BOUND` at q (the Panda's
    own margin at 2 ms). The orientation terms set the bound on arms with light wrists; the position
    gains K_p = 200, D_p = 40 stay (their share of the rate is <= 0.21 / 2 ms on the catalogue arms)."""
    D_p, D_o, D_null = PANDA_GAINS["D_p"], PANDA_GAINS["D_o"], PANDA_GAINS["D_null"]
    rate = damping_rate(model, frame_id, q, D_p, D_o, D_null)
    scale = min(1.0, DAMPING_BOUND / (h * rate))
    while scale < 1.0:
        D_o = float(f"{PANDA_GAINS['D_o'] * scale:.2g}")
        if model.nv > 6:  # the null-space damping acts on redundant arms only
            D_null = float(f"{PANDA_GAINS['D_null'] * scale:.2g}")
        if h * damping_rate(model, frame_id, q, D_p, D_o, D_null) <= DAMPING_BOUND:
            break
        scale *= 0.9
    return {"K_o": float(f"{10.0 * D_o:.2g}"), "D_o": D_o, "D_null": D_null}
