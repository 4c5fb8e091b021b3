"""A unit-quaternion DMP for the orientation, desired and virtual, coupled as the paper's eq. (9).

Ude, Nemec, Petric & Morimoto 2014, "Orientation in Cartesian space dynamic movement primitives"
(ICRA), with the same gains k = alpha_z beta_z, d = alpha_z and the same phase x as the position
DMP, so one canonical system (eq. 3) and one tau_a (eq. 8) drive both:

    tau_a deta/dt = k 2 log(g_o * q^-1) - d eta + f(x),        tau_a dq/dt = 1/2 eta * q

with * the quaternion product, eta the scaled angular velocity (world axes, omega = eta / tau_a)
and f(x) = u(x) phi(x), phi the normalised kernel sum of eq. (4) with 3 weight rows (Ude's
scaling D_o = I: the shape is kept when the goal moves, and is the same for start = goal).

Coupling (the paper's eq. 9 on the orientation): the virtual orientation DMP q_r gets -k_c e_o,

    tau_a deta/dt = k 2 log(g_o * q_r^-1) - d eta + f(x) - k_c e_o,    e_o = 2 log(q_m * q_r^-1),

q_m the measured orientation; k_c = k (proposed) or 0 (conventional: q_r = the desired q_d).
At rest, with a constant e_o, 2 log(g_o q_r^-1) = e_o = 2 log(q_m q_r^-1), so q_m = g_o exactly.

Conventions. Quaternions are (w, x, y, z), unit norm. log(q) = atan2(|v|, w) v / |v| (half the
rotation angle about the axis v / |v|), taken on the hemisphere w >= 0, so 2 log(a * b^-1) is the
shortest rotation vector (rad, world axes) from b to a, whichever sign a and b carry. exp(r) =
(cos |r|, sin |r| r / |r|), so exp(dt / 2 omega) * q turns q by omega dt about omega.

Integration over one step of delta = dt / tau_a (q_m and tau_a held, as for the position DMP),
on the sphere: a half step of eta, a full step of q by the exponential map, a half step of eta
(a velocity-Verlet splitting, its damping trapezoidal; second order in delta):

    eta_h = eta + delta/2 F(q, eta, x0),   q1 = exp(delta/2 eta_h) * q,   eta1 = eta_h + delta/2 F(q1, eta1, x1)

with F the right-hand side above (linear in eta: the last equation is solved for eta1) and x0, x1
the phase at the step's start and end. q1 is renormalised, so |q| = 1 to rounding for any number
of steps.

Goal filter (``alpha_g`` given; the orientation analogue of the position DMP's first-order filter
tau_a dg_f/dt = alpha_g (g_in - g_f), Ijspeert et al. 2013, Sec. 3.2): the goal g_f is a state that
follows a target g_in (``goal_target``) along the geodesic in the same scaled time,

    tau_a dg_f/dt = 1/2 (alpha_g 2 log(g_in * g_f^-1)) * g_f,

solved exactly over a step (the angle to g_in decays as exp(-alpha_g delta); :func:`goal_filter_step`):

    g_f1 = exp((1 - exp(-alpha_g delta)) log(g_in * g_f0^-1)) * g_f0.

In the splitting above the first half step of eta evaluates F with g_f0, the second with g_f1 (the
goal at the step's start and end, as F sees the phase x0 and x1; the forcing f(x1) with g_f1).
g_f enters only the spring k 2 log(g_f q^-1) and the forcing term, so q and eta stay continuous when g_in jumps, and the
angular acceleration too (g_f is continuous). ``span_weights`` (weights per radian of rotation, the
same row three times) make the forcing term f = u(x) phi(x) 2 log(g_f * q_0^-1), q_0 the model's
start: the synthetic minimum-jerk slerp of :func:`minimum_jerk_slerp` has f linear in its rotation
vector 2 log(g * q_0^-1), so at every instant the DMP is the one learned for the goal g_f.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from fmu_sources.compiled import pose as kq
from fmu_sources.compiled import quaternion as compiled_quaternion
from fmu_sources.dmp.canonical import CANONICAL_SYSTEMS, make_canonical
from fmu_sources.dmp.kernels import (
    GaussianKernels,
    KernelEvaluator,
    kernel_table,
    kernel_widths,
    safe_span,
    weight_table,
)
from fmu_sources.interface import checks

IDENTITY = (1.0, 0.0, 0.0, 0.0)
#: Layout of :attr:`CoupledQuaternionDmp.state`: q_d (4), eta_d (3), q_r (4), eta (3), f(x) (3).
QUATERNION_STATE_SIZE = 17


# ---- quaternion algebra on 4-tuples of floats (w, x, y, z) -------------------------------------------
def unit_quaternion(name: str, value) -> tuple[float, float, float, float]:
    """``value`` (4 finite numbers w, x, y, z, not all zero) normalised; ValueError naming ``name``."""
    arr = checks.finite_vector(name, value, 4)
    norm = math.sqrt(float(arr.dot(arr)))
    if not norm > 1e-9:
        raise ValueError(f"{name} must be a nonzero quaternion (w, x, y, z), got {arr.tolist()!r}")
    w, x, y, z = (arr / norm).tolist()
    return (w, x, y, z)


def multiply(a, b) -> tuple[float, float, float, float]:
    """Hamilton product a * b."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def conjugate(q) -> tuple[float, float, float, float]:
    """q^-1 of a unit quaternion: (w, -x, -y, -z)."""
    return (q[0], -q[1], -q[2], -q[3])


def log(q) -> tuple[float, float, float]:
    """log(q) = atan2(|v|, w) v / |v| on the hemisphere w >= 0 (the shorter of q and -q)."""
    w, x, y, z = q
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    n = math.sqrt(x * x + y * y + z * z)
    scale = math.atan2(n, w) / n if n > 1e-300 else 1.0
    return (scale * x, scale * y, scale * z)


def exp(r) -> tuple[float, float, float, float]:
    """exp(r) = (cos |r|, sin |r| r / |r|) for a 3-vector r."""
    rx, ry, rz = r
    n = math.sqrt(rx * rx + ry * ry + rz * rz)
    s = math.sin(n) / n if n > 1e-8 else 1.0 - n * n / 6.0
    return (math.cos(n), s * rx, s * ry, s * rz)


def rotation_vector(a, b) -> tuple[float, float, float]:
    """2 log(a * b^-1): the shortest rotation (rad, world axes) that takes b to a."""
    lx, ly, lz = log(multiply(a, conjugate(b)))
    return (2.0 * lx, 2.0 * ly, 2.0 * lz)


def normalise(q) -> tuple[float, float, float, float]:
    """q / |q| (removes the rounding drift of a product)."""
    w, x, y, z = q
    inv = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    return (w * inv, x * inv, y * inv, z * inv)


def from_matrix(R) -> tuple[float, float, float, float]:
    """The unit quaternion (w >= 0) of a rotation matrix (Shepperd 1978: the largest pivot).

    Compiled (``fmu_sources.compiled.quaternion.from_matrix``) for a 3 x 3 float64 array, else
    :func:`from_matrix_readable`."""
    if type(R) is np.ndarray and R.shape == (3, 3) and R.dtype == np.float64:
        return compiled_quaternion.from_matrix(R)
    return from_matrix_readable(R)


def from_matrix_readable(R) -> tuple[float, float, float, float]:
    """The unit quaternion (w >= 0) of a rotation matrix (Shepperd 1978: the largest pivot), in Python."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = np.asarray(R, dtype=float).tolist()
    trace = m00 + m11 + m22
    if trace >= max(m00, m11, m22):
        s = 2.0 * math.sqrt(1.0 + trace)
        q = (0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s)
    elif m00 >= m11 and m00 >= m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        q = ((m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s)
    elif m11 >= m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        q = ((m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        q = ((m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s)
    q = normalise(q)
    return q if q[0] >= 0.0 else (-q[0], -q[1], -q[2], -q[3])


def to_matrix(q, out: np.ndarray | None = None) -> np.ndarray:
    """The rotation matrix of a unit quaternion (into ``out``, a 3 x 3 array, when given).

    Compiled (``fmu_sources.compiled.quaternion.to_matrix``) for a tuple and a 3 x 3 float64 ``out``,
    else :func:`to_matrix_readable`."""
    if type(q) is tuple and type(out) is np.ndarray and out.shape == (3, 3) and out.dtype == np.float64:
        compiled_quaternion.to_matrix(q, out)
        return out
    return to_matrix_readable(q, out)


def to_matrix_readable(q, out: np.ndarray | None = None) -> np.ndarray:
    """The rotation matrix of a unit quaternion (into ``out``, a 3 x 3 array, when given), in numpy."""
    w, x, y, z = q
    out = np.empty((3, 3)) if out is None else out
    out.flat[:] = (
        1 - 2 * (y * y + z * z),
        2 * (x * y - w * z),
        2 * (x * z + w * y),
        2 * (x * y + w * z),
        1 - 2 * (x * x + z * z),
        2 * (y * z - w * x),
        2 * (x * z - w * y),
        2 * (y * z + w * x),
        1 - 2 * (x * x + y * y),
    )
    return out


def goal_filter_step(goal, target, alpha_g: float, dt: float) -> tuple[float, float, float, float]:
    """One step of the first-order goal filter on the sphere, exact over ``dt``.

    d g_o/dt = 1/2 omega_g * g_o with omega_g = alpha_g 2 log(g_target * g_o^-1): g_o moves along the
    geodesic to the target and the angle between them decays as exp(-alpha_g t), so

        g_o <- exp((1 - exp(-alpha_g dt)) log(g_target * g_o^-1)) * g_o

    (= exp(alpha_g dt log(g_target * g_o^-1)) * g_o to first order in dt; stable for any dt).
    """
    alpha_g = checks.non_negative("alpha_g", alpha_g)
    fraction = 1.0 - math.exp(-alpha_g * dt)
    lx, ly, lz = log(multiply(target, conjugate(goal)))
    return normalise(multiply(exp((fraction * lx, fraction * ly, fraction * lz)), goal))


# ---- demonstrations of orientations ---------------------------------------------------------------------
@dataclass(frozen=True)
class OrientationDemonstration:
    """Demonstrated orientations: t (n,), q (n, 4) unit and sign-continuous, omega, omega_dot (n, 3), world axes."""

    t: np.ndarray
    q: np.ndarray
    omega: np.ndarray
    omega_dot: np.ndarray

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])


def orientation_demonstration(t, q, omega=None, omega_dot=None) -> OrientationDemonstration:
    """Check and wrap demonstrated quaternions (w, x, y, z); missing rates by finite differences.

    Each q is normalised (a zero row is an error) and its sign flipped where needed so that
    consecutive samples lie on the same hemisphere (q and -q are the same orientation). The
    angular velocity comes from the log maps of consecutive samples, omega_{i+1/2} =
    2 log(q_{i+1} q_i^-1) / (t_{i+1} - t_i), averaged to the samples (weights by the intervals),
    one-sided at the ends; omega_dot by ``numpy.gradient`` of omega.
    """
    t = np.array(t, dtype=float).reshape(-1)
    q = np.array(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != 4 or q.shape[0] != t.size:
        raise ValueError(f"demonstration orientations must have shape ({t.size}, 4) (qw,qx,qy,qz), got {q.shape}")
    if t.size < 2 or not np.all(np.diff(t) > 0):
        raise ValueError("demonstration time must hold at least 2 strictly increasing samples")
    if not np.all(np.isfinite(q)):
        raise ValueError(
            f"demonstration orientation has a non-finite value at row {int(np.argwhere(~np.isfinite(q))[0, 0])}"
        )
    norms = np.linalg.norm(q, axis=1)
    if np.any(norms <= 1e-9):
        raise ValueError(f"demonstration orientation at row {int(np.argmax(norms <= 1e-9))} is a zero quaternion")
    q = q / norms[:, None]
    for i in range(1, q.shape[0]):
        if q[i].dot(q[i - 1]) < 0.0:
            q[i] = -q[i]
    if omega is None:
        dt = np.diff(t)
        mid = np.array([rotation_vector(q[i + 1], q[i]) for i in range(t.size - 1)]) / dt[:, None]
        omega = np.empty((t.size, 3))
        omega[0], omega[-1] = mid[0], mid[-1]
        if t.size > 2:
            w_left, w_right = dt[1:, None], dt[:-1, None]  # the nearer interval weighs more
            omega[1:-1] = (w_left * mid[:-1] + w_right * mid[1:]) / (w_left + w_right)
    omega = np.array(omega, dtype=float)
    if omega_dot is None:
        omega_dot = np.gradient(omega, t, axis=0, edge_order=2 if t.size >= 3 else 1)
    omega_dot = np.array(omega_dot, dtype=float)
    for name, arr in (("omega", omega), ("omega_dot", omega_dot)):
        if arr.shape != (t.size, 3) or not np.all(np.isfinite(arr)):
            raise ValueError(f"demonstration {name} must be finite with shape ({t.size}, 3), got {arr.shape}")
    return OrientationDemonstration(t - t[0], q, omega, omega_dot)


def minimum_jerk_slerp(start, goal, duration: float, samples: int = 1001) -> OrientationDemonstration:
    """Minimum-jerk motion along the geodesic from ``start`` to ``goal``, exact rates.

    q(t) = exp(r(t) log(g q0^-1)) q0, r = 10 r^3 - 15 r^4 + 6 r^5 of t / T (Flash & Hogan 1985),
    so omega = r' 2 log(g q0^-1) and omega_dot = r'' 2 log(g q0^-1).
    """
    q0 = unit_quaternion("start", start)
    g = unit_quaternion("goal", goal)
    duration = checks.positive("duration", duration)
    checks.at_least("samples", samples, 2)
    t = np.linspace(0.0, duration, samples)
    r = t / duration
    axis = np.array(log(multiply(g, conjugate(q0))))
    shape = 10 * r**3 - 15 * r**4 + 6 * r**5
    rate = (30 * r**2 - 60 * r**3 + 30 * r**4) / duration
    accel = (60 * r - 180 * r**2 + 120 * r**3) / duration**2
    q = np.array([multiply(exp(tuple(s * axis)), q0) for s in shape])
    return OrientationDemonstration(t, q, 2.0 * rate[:, None] * axis, 2.0 * accel[:, None] * axis)


# ---- the learned model ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class QuaternionDmpModel:
    """Everything that defines the desired orientation q_d: clock, tau, k, d, start, goal, kernels, weights (3, n)."""

    canonical_clock: str
    tau: float
    k: float
    d: float
    alpha_s: float
    start: tuple
    goal: tuple
    centers: np.ndarray
    widths: np.ndarray
    weights: np.ndarray

    def __post_init__(self) -> None:
        checks.one_of("canonical_clock", self.canonical_clock, tuple(CANONICAL_SYSTEMS))
        for name in ("tau", "k", "d", "alpha_s"):
            object.__setattr__(self, name, checks.positive(name, getattr(self, name)))
        object.__setattr__(self, "start", unit_quaternion("start", self.start))
        object.__setattr__(self, "goal", unit_quaternion("goal", self.goal))
        kernels = GaussianKernels(self.centers, self.widths)
        weights = np.array(self.weights, dtype=float)
        if weights.shape != (3, kernels.size) or not np.all(np.isfinite(weights)):
            raise ValueError(f"weights must be a finite array of shape (3, {kernels.size}), got {weights.shape}")
        object.__setattr__(self, "centers", kernels.centers)
        object.__setattr__(self, "widths", kernels.widths)
        object.__setattr__(self, "weights", weights)

    def canonical(self):
        return make_canonical(self.canonical_clock, self.alpha_s)

    def kernels(self) -> GaussianKernels:
        return GaussianKernels(self.centers, self.widths)

    def forcing(self, x) -> np.ndarray:
        """f(x) = u(x) phi(x) (eq. 4 with 3 rows of weights): array (len(x), 3)."""
        x = np.atleast_1d(np.asarray(x, dtype=float))
        return self.canonical().gating(x)[:, None] * self.kernels().normalized_sum(x, self.weights)

    def with_start(self, start) -> QuaternionDmpModel:
        return dataclasses.replace(self, start=unit_quaternion("start", start))

    def with_goal(self, goal) -> QuaternionDmpModel:
        return dataclasses.replace(self, goal=unit_quaternion("goal", goal))

    def with_tau(self, tau: float) -> QuaternionDmpModel:
        return dataclasses.replace(self, tau=checks.positive("tau", tau))


def learn_orientation(
    demo: OrientationDemonstration,
    n_kernels: int = 30,
    canonical_clock: str = "exponential",
    k: float = 1600.0,
    d: float = 80.0,
    alpha_s: float = 4.0,
    tau: float | None = None,
    goal=None,
) -> QuaternionDmpModel:
    """Fit the forcing term of the quaternion DMP to ``demo`` by least squares (the target of Ude et al. 2014):

        f_target(t) = tau^2 omega_dot + d tau omega - k 2 log(g_o * q^-1) = u(x) phi(x),

    all weights at once per axis (the same regression as ``learning.learn``'s least_squares).
    tau defaults to the demonstration's duration, the goal to its last sample.
    """
    checks.at_least("n_kernels", n_kernels, 2)
    k, d = checks.positive("k", k), checks.positive("d", d)
    tau = demo.duration if tau is None else checks.positive("tau", tau)
    canonical = make_canonical(canonical_clock, alpha_s)
    centers = canonical.kernel_centers(n_kernels)
    kernels = GaussianKernels(centers, kernel_widths(centers))
    g = tuple(demo.q[-1]) if goal is None else unit_quaternion("goal", goal)
    to_goal = np.array([rotation_vector(g, qi) for qi in demo.q])
    target = tau**2 * demo.omega_dot + d * tau * demo.omega - k * to_goal
    x = canonical.at(demo.t / tau)
    u = canonical.gating(x)
    psi = kernels.activations(x)
    design = psi / psi.sum(axis=1, keepdims=True) * u[:, None]
    weights = np.linalg.lstsq(design, target, rcond=None)[0].T
    return QuaternionDmpModel(
        canonical_clock, tau, k, d, alpha_s, tuple(demo.q[0]), g, centers, kernels.widths, weights
    )


# ---- the online desired + virtual pair -------------------------------------------------------------------
class ReadableCoupledQuaternionDmp:
    """Desired (q_d, eta_d) and virtual (q_r, eta) orientation DMPs, stepped once per cycle (module docstring),
    in Python: the reference of the compiled :class:`CoupledQuaternionDmp`.

    The phase is not kept here: :meth:`step` receives delta = dt / tau_a and the phase at the step's
    end from the position DMP, so one canonical system drives both. A cycle:
    ``measure(q_m)`` (e_o, error_norm), the position DMP's tau_a from max(|e|, w_o |e_o|),
    ``rates(tau_a)`` (omega_r, omega_r_dot, omega_d), then ``step(q_m, delta, x_end, u_end)``.
    """

    def __init__(
        self,
        model: QuaternionDmpModel,
        coupling: bool = True,
        alpha_g: float | None = None,
        span_weights: np.ndarray | None = None,
    ) -> None:
        self.coupling = bool(coupling)
        self.alpha_g = None if alpha_g is None else checks.positive("alpha_g", alpha_g)
        self.span_weights = None if span_weights is None else np.array(span_weights, dtype=float)
        self.goal = self.goal_target = IDENTITY  # g_f and g_in of the goal filter (the model's goal when fixed)
        self.q_m = IDENTITY
        self.e_o = (0.0, 0.0, 0.0)
        self.error_norm = 0.0
        self.omega_r = self.omega_r_dot = self.omega_d = (0.0, 0.0, 0.0)
        self.set_model(model)

    def set_model(self, model: QuaternionDmpModel) -> None:
        """Use ``model`` and reset to its start (phase at the canonical system's start)."""
        self.model = model
        self.k_c = model.k if self.coupling else 0.0
        weights = model.weights if self.span_weights is None else self.span_weights
        self._evaluator = KernelEvaluator(model.kernels(), weights, 1)
        self._f_buf = np.zeros(3)
        self.goal = self.goal_target = model.goal
        self.reset()

    def set_goal(self, goal) -> None:
        """Move the goal orientation online at once (the filter's target with it); the states keep their values."""
        self.model = self.model.with_goal(goal)
        self.goal = self.goal_target = self.model.goal

    def approach_goal(self, target, alpha_g: float, dt: float) -> None:
        """Move the goal one filter step towards ``target`` (:func:`goal_filter_step`, on the sphere)."""
        self.model = dataclasses.replace(
            self.model, goal=goal_filter_step(self.goal, unit_quaternion("target", target), alpha_g, dt)
        )
        self.goal = self.model.goal

    def reset(self, start=None) -> None:
        """Back to rest at the model's start (or ``start``), the forcing at the initial phase."""
        if start is not None:
            self.model = self.model.with_start(start)
        self.q_d = self.q_r = self.model.start
        self.eta_d = self.eta = (0.0, 0.0, 0.0)
        canonical = self.model.canonical()
        x0 = float(canonical.start)
        self.f = self._forcing(x0, canonical.gating(x0), self.goal)
        self.measure(self.q_r)

    def _forcing(self, x: float, u: float, goal) -> tuple[float, float, float]:
        """f(x) = u(x) phi(x), or u(x) phi(x) 2 log(goal * q_0^-1) with ``span_weights`` (module docstring)."""
        fx, fy, fz = self._evaluator.evaluate_into((x,), (u,), self._f_buf).tolist()
        if self.span_weights is None:
            return (fx, fy, fz)
        rx, ry, rz = rotation_vector(goal, self.model.start)
        return (fx * rx, fy * ry, fz * rz)

    @property
    def state(self) -> np.ndarray:
        """q_d, eta_d, q_r, eta, f(x) (``QUATERNION_STATE_SIZE`` numbers)."""
        return np.array([*self.q_d, *self.eta_d, *self.q_r, *self.eta, *self.f])

    def set_state(self, state) -> None:
        """Restore a state saved from :attr:`state` (bit-exact)."""
        s = np.asarray(state, dtype=float).reshape(-1)
        if s.shape != (QUATERNION_STATE_SIZE,) or not np.all(np.isfinite(s)):
            raise ValueError(f"a CoupledQuaternionDmp state is {QUATERNION_STATE_SIZE} finite numbers, got {state!r}")
        v = s.tolist()
        self.q_d, self.eta_d, self.q_r, self.eta, self.f = (
            tuple(v[0:4]),
            tuple(v[4:7]),
            tuple(v[7:11]),
            tuple(v[11:14]),
            tuple(v[14:17]),
        )

    # ---- one cycle -----------------------------------------------------------------------------------
    def measure(self, q_m) -> None:
        """e_o = 2 log(q_m * q_r^-1) (rad, world axes) and its norm, for the measured orientation ``q_m``."""
        self.q_m = q_m
        self.e_o = ex, ey, ez = rotation_vector(q_m, self.q_r)
        self.error_norm = math.sqrt(ex * ex + ey * ey + ez * ez)

    def _rhs(self, q, eta, f, q_m, k_c, goal) -> tuple[float, float, float]:
        """F = k 2 log(g_o q^-1) - d eta + f - k_c 2 log(q_m q^-1), g_o = ``goal``."""
        k, d = self.model.k, self.model.d
        gx, gy, gz = rotation_vector(goal, q)
        if k_c:
            ex, ey, ez = rotation_vector(q_m, q)
        else:
            ex = ey = ez = 0.0
        return (
            k * gx - d * eta[0] + f[0] - k_c * ex,
            k * gy - d * eta[1] + f[1] - k_c * ey,
            k * gz - d * eta[2] + f[2] - k_c * ez,
        )

    def rates(self, tau_a: float) -> None:
        """omega_r = eta / tau_a, omega_r_dot = F / tau_a^2 (tau_a held), omega_d = eta_d / tau_a."""
        inv = 1.0 / tau_a
        self.omega_r = (self.eta[0] * inv, self.eta[1] * inv, self.eta[2] * inv)
        self.omega_d = (self.eta_d[0] * inv, self.eta_d[1] * inv, self.eta_d[2] * inv)
        fx, fy, fz = self._rhs(self.q_r, self.eta, self.f, self.q_m, self.k_c, self.goal)
        inv2 = inv * inv
        self.omega_r_dot = (fx * inv2, fy * inv2, fz * inv2)

    def _advance(self, q, eta, q_m, k_c, delta, f1, g1):
        """One velocity-Verlet step on the sphere (module docstring), the second half implicit in -d eta;
        the first half with the goal and forcing at the step's start, the second with ``g1``, ``f1`` at its end."""
        h = 0.5 * delta
        fx, fy, fz = self._rhs(q, eta, self.f, q_m, k_c, self.goal)
        eta_h = (eta[0] + h * fx, eta[1] + h * fy, eta[2] + h * fz)
        q1 = normalise(multiply(exp((h * eta_h[0], h * eta_h[1], h * eta_h[2])), q))
        fx, fy, fz = self._rhs(q1, (0.0, 0.0, 0.0), f1, q_m, k_c, g1)  # F without its -d eta term
        inv = 1.0 / (1.0 + h * self.model.d)
        return q1, ((eta_h[0] + h * fx) * inv, (eta_h[1] + h * fy) * inv, (eta_h[2] + h * fz) * inv)

    def _filtered_goal(self, delta: float) -> tuple:
        """g_f at the step's end: the goal filter's exact step over ``delta`` (module docstring), or the goal."""
        goal, target = self.goal, self.goal_target
        if self.alpha_g is None or goal == target:
            return goal
        fraction = 1.0 - math.exp(-self.alpha_g * delta)
        lx, ly, lz = log(multiply(target, conjugate(goal)))
        return normalise(multiply(exp((fraction * lx, fraction * ly, fraction * lz)), goal))

    def step(self, q_m, delta: float, x_end: float, u_end: float) -> None:
        """Advance both DMPs (and the goal filter) by ``delta = dt / tau_a``, ``q_m`` held; x_end, u_end:
        phase and gating at the end."""
        g1 = self._filtered_goal(delta)
        f1 = self._forcing(x_end, u_end, g1)
        self.q_d, self.eta_d = self._advance(self.q_d, self.eta_d, q_m, 0.0, delta, f1, g1)
        if self.k_c:
            self.q_r, self.eta = self._advance(self.q_r, self.eta, q_m, self.k_c, delta, f1, g1)
        else:  # conventional: the virtual DMP is the desired one
            self.q_r, self.eta = self.q_d, self.eta_d
        self.f = f1
        self.goal = g1


class CoupledQuaternionDmp(ReadableCoupledQuaternionDmp):
    """Desired (q_d, eta_d) and virtual (q_r, eta) orientation DMPs, stepped once per cycle (module docstring).

    :class:`ReadableCoupledQuaternionDmp` with its cycle (``measure``, ``rates``, ``step``) and the
    forcing term compiled (``fmu_sources.compiled.pose``): the same operations on the same tuples,
    one call each, on a parameter array built by :meth:`set_model`.
    """

    def set_model(self, model: QuaternionDmpModel) -> None:
        """Use ``model`` and reset to its start (phase at the canonical system's start)."""
        kernels = model.kernels()
        n = kernels.size
        par = np.zeros(kq.par_length(n))
        par[kq.K], par[kq.D], par[kq.K_C] = model.k, model.d, model.k if self.coupling else 0.0
        if self.alpha_g is not None:
            par[kq.FILTER], par[kq.ALPHA_G] = 1.0, self.alpha_g
        par[kq.SPAN] = float(self.span_weights is not None)
        par[kq.START : kq.START + 4] = model.start
        par[kq.N] = n
        par[kq.SAFE_LO], par[kq.SAFE_HI] = safe_span(kernels)
        par[kq.HEAD : kq.HEAD + 5 * n] = kernel_table(kernels)
        par[kq.HEAD + 5 * n :] = weight_table(model.weights if self.span_weights is None else self.span_weights)
        self._par = par
        super().set_model(model)

    def reset(self, start=None) -> None:
        """Back to rest at the model's start (or ``start``), the forcing at the initial phase."""
        if start is not None:
            self.model = self.model.with_start(start)
        self._par[kq.START : kq.START + 4] = self.model.start
        super().reset()

    def _forcing(self, x: float, u: float, goal) -> tuple[float, float, float]:
        return kq.forcing(self._par, float(x), float(u), tuple(goal))

    def measure(self, q_m) -> None:
        """e_o = 2 log(q_m * q_r^-1) (rad, world axes) and its norm, for the measured orientation ``q_m``."""
        if type(q_m) is not tuple:
            q_m = tuple(float(v) for v in q_m)
        self.q_m = q_m
        self.e_o = ex, ey, ez = compiled_quaternion.rotation_vector(q_m, self.q_r)
        self.error_norm = math.sqrt(ex * ex + ey * ey + ez * ez)

    def rates(self, tau_a: float) -> None:
        """omega_r = eta / tau_a, omega_r_dot = F / tau_a^2 (tau_a held), omega_d = eta_d / tau_a."""
        self.omega_r, self.omega_d, self.omega_r_dot = kq.rates(
            self._par, self.q_r, self.eta, self.eta_d, self.f, self.q_m, self.goal, float(tau_a)
        )

    def step(self, q_m, delta: float, x_end: float, u_end: float) -> None:
        """Advance both DMPs (and the goal filter) by ``delta = dt / tau_a``, ``q_m`` held; x_end, u_end:
        phase and gating at the end."""
        if type(q_m) is not tuple:
            q_m = tuple(float(v) for v in q_m)
        self.q_d, self.eta_d, self.q_r, self.eta, self.f, self.goal = kq.step(
            self._par,
            self.q_d,
            self.eta_d,
            self.q_r,
            self.eta,
            self.f,
            self.goal,
            self.goal_target,
            q_m,
            float(delta),
            float(x_end),
            float(u_end),
        )


def rollout_orientation(model: QuaternionDmpModel, dt: float, duration: float | None = None) -> np.ndarray:
    """Open-loop desired orientations q_d at t = 0, dt, ... (tau_a = tau, exact phase): array (m, 4)."""
    duration = model.tau if duration is None else checks.positive("duration", duration)
    dt = checks.positive("dt", dt)
    dmp = CoupledQuaternionDmp(model, coupling=False)
    canonical = model.canonical()
    x = float(canonical.start)
    delta = dt / model.tau
    out = [dmp.q_d]
    for _ in range(int(round(duration / dt))):
        x = canonical.advance(x, delta)
        dmp.step(dmp.q_d, delta, x, float(canonical.gating(x)))
        out.append(dmp.q_d)
    return np.array(out)
