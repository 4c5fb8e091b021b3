"""The readable twin of the coupled DMP pair (docs/compiled-cores.md): the specification.

:class:`ReadableCoupledDmp` is the online desired + virtual DMP pair of
``fmu_sources.dmp.coupled`` (the equations and the sampled-data convention are in its module
docstring) written in numpy and Python floats, with its RK4 tables; ``fmu_sources.dmp.coupled.CoupledDmp``
is its compiled subclass, the same operations in ``fmu_sources.compiled.dmp``, and
tests/unit/test_compiled_dmp.py and test_twins.py check that the two agree to rounding.
"""

from __future__ import annotations

import math

import numpy as np

from fmu_sources.dmp.formulation import drive_coefficients, goal_coefficients
from fmu_sources.dmp.kernels import KernelEvaluator
from fmu_sources.dmp.model import DmpModel
from fmu_sources.dmp.phase_stop import adaptive_tau, check_phase_stop
from fmu_sources.interface import checks

#: Layout of :attr:`CoupledDmp.state`: y_d, y, z_d, z (3 each), phase x, forcing part f(x) (3)
#: of the drive c(x) = k g + f(x), goal g_f (3; the fixed goal without a goal filter).
STATE_SIZE = 19

#: Integrators of :meth:`CoupledDmp.step`: classic RK4 (default) or one explicit Euler step.
INTEGRATORS = ("rk4", "euler")

#: Rows of the step stack S: the state X (4 rows), f(x0), f(x_mid), f(x1), p, k g.
_X, _F0, _FMID, _F1, _P, _KG = slice(0, 4), 4, 5, 6, 7, 8


def _pair_system(k: float, d: float, k_c: float) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """The powers A0^n (n = 0..4) and the input columns Bc, Bp of the desired + virtual pair (8), (9)
    on one axis, X = (y_d, y, z_d, z): tau_a dX/dt = A0 X + Bc c + Bp k_c p."""
    a0 = np.array(
        [
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [-k, 0.0, -d, 0.0],
            [0.0, -(k - k_c), 0.0, -d],
        ]
    )
    bc = np.array([0.0, 0.0, 1.0, 1.0])
    bp = np.array([0.0, 0.0, 0.0, -k_c])
    return [np.linalg.matrix_power(a0, n) for n in range(5)], bc, bp


def rk4_stage_polynomials(k: float, d: float, k_c: float) -> np.ndarray:
    """H_n (n = 0..4), each 4 x 9, such that RK4 over one step is X1 = (sum delta^n H_n) S.

    X = (y_d, y, z_d, z) stacked as rows; S = (X, f0, f_mid, f1, p, k g) with the drive
    c = k g + f at the stage phases. With dX/dt = (A0 X + Bc c(t) + Bp k_c p) / tau_a and
    N = delta A0, RK4 gives
        X1 = (I + N + N^2/2 + N^3/6 + N^4/24) X
             + delta/6 [(I + N + N^2/2 + N^3/4) Bc c0 + (4I + 2N + N^2/2) Bc c_mid
                        + Bc c1 + (6I + 3N + N^2 + N^3/4) Bp k_c p],
    so the column of k g is the sum of the three drive columns.
    """
    powers, bc, bp = _pair_system(k, d, k_c)
    c0_coef = (1.0, 1.0, 0.5, 0.25)
    cm_coef = (4.0, 2.0, 0.5)
    c1_coef = (1.0,)
    p_coef = (6.0, 3.0, 1.0, 0.25)
    h = np.zeros((5, 4, 9))
    for n in range(5):
        h[n, :, :4] = powers[n] / math.factorial(n)
        if n >= 1:
            j = n - 1
            for col, coef, vec in ((_F0, c0_coef, bc), (_FMID, cm_coef, bc), (_F1, c1_coef, bc), (_P, p_coef, bp)):
                if j < len(coef):
                    h[n, :, col] = coef[j] * (powers[j] @ vec) / 6.0
        h[n, :, _KG] = h[n, :, _F0] + h[n, :, _FMID] + h[n, :, _F1]
    return h


def rk4_split_polynomials(k: float, d: float, k_c: float) -> np.ndarray:
    """H_n (n = 0..4), each 4 x 9, with RK4 over one step X1 = (sum delta^n H_n) S for
    S = (X, c_1, c_2, c_3, c_4, p): the drive at each of the four RK4 stages on its own column.

    RK4 of dX/dt = (A0 X + Bc c_j + Bp k_c p) / tau_a at stage j gives, with N = delta A0,
        X1 = (I + N + N^2/2 + N^3/6 + N^4/24) X + delta/6 [(I + N + N^2/2 + N^3/4) Bc c_1
             + (2I + N + N^2/2) Bc c_2 + (2I + N) Bc c_3 + Bc c_4 + (6I + 3N + N^2 + N^3/4) Bp k_c p]
    (c_2 = c_3 gives the c_mid column of ``rk4_stage_polynomials``).
    """
    powers, bc, bp = _pair_system(k, d, k_c)
    columns = (
        (4, (1.0, 1.0, 0.5, 0.25), bc),
        (5, (2.0, 1.0, 0.5), bc),
        (6, (2.0, 1.0), bc),
        (7, (1.0,), bc),
        (8, (6.0, 3.0, 1.0, 0.25), bp),
    )
    h = np.zeros((5, 4, 9))
    for n in range(5):
        h[n, :, :4] = powers[n] / math.factorial(n)
        if n >= 1:
            j = n - 1
            for col, coef, vec in columns:
                if j < len(coef):
                    h[n, :, col] = coef[j] * (powers[j] @ vec) / 6.0
    return h


class ReadableCoupledDmp:
    """Online desired + virtual DMP pair, stepped once per control cycle from a measured p.

    Attributes updated by :meth:`evaluate` (the outputs at the current state and input p):
    ``e`` (p - y), ``error_norm``, ``tau_a``, ``y_dot``, ``y_ddot`` (the reference for the
    robot). States: ``y_d``, ``y``, ``z_d``, ``z`` (views into the step stack), ``phase``.
    ``integrator``: "rk4" (default) or "euler" (see the module docstring).
    ``alpha_g``: None (default) keeps the model's goal fixed; a number > 0 makes the goal g_f a
    state following ``goal_target`` by the goal filter (G) of the module docstring.
    ``span_weights``: None (the model's weights throughout), or weights per unit span (dims x
    n_kernels) that the goal filter scales by g_f - y0 per axis, weights (g_f - y0) W: the forcing
    term then grows and shrinks with the goal as a motion learned anew for g_f (the synthetic
    minimum-jerk motion of ``fmu_sources.cores.coupled_dmp``, bio).
    """

    def __init__(
        self,
        model: DmpModel,
        a_sig: float = 300.0,
        c_sig: float = 0.13,
        coupling: bool = True,
        phase_stop: bool = True,
        integrator: str = "rk4",
        alpha_g: float | None = None,
        span_weights: np.ndarray | None = None,
    ) -> None:
        self.a_sig, self.c_sig = check_phase_stop(a_sig, c_sig)
        self.alpha_g = None if alpha_g is None else checks.positive("alpha_g", alpha_g)
        self.span_weights = None if span_weights is None else np.array(span_weights, dtype=float)
        self.integrator = checks.one_of("integrator", integrator, INTEGRATORS)
        self.coupling = bool(coupling)
        self.phase_stop = bool(phase_stop)
        self.goal_target = np.zeros(3)  # g_in of (G): written by the caller, read at each step
        #: a second error (m) the phase stop watches besides |e|: tau_a from max(|e|, stop_error); the
        #: pose DMP's weighted orientation error (``fmu_sources.dmp.quaternion``); 0: eq. (8) as it is
        self.stop_error = 0.0
        self.tau_a = model.tau
        self._allocate()
        self.set_model(model)

    def _allocate(self) -> None:
        """The state and the step's work arrays (the compiled twin keeps them in one packed array)."""
        self.g_f = np.zeros(3)  # the goal state of (G) (the model's goal when fixed)
        self._goal_stack = np.zeros((9, 3))  # S = (X, c_1..c_4, p) of _rk4_split_polynomials
        self._goal_x = self._goal_stack[_X]
        self._goal_c = self._goal_stack[4:8].reshape(-1)
        self._goal_p = self._goal_stack[8]
        self._uphi = np.zeros(6)  # u phi(x) at the mid and end phases (goal filter)
        self._stack = np.zeros((9, 3))
        s = self._stack
        self._x_rows = s[_X]
        self._x_flat = self._x_rows.reshape(-1)  # y_d, y, z_d, z as 12 numbers: a view
        self.y_d, self.y, self.z_d, self.z = s[0], s[1], s[2], s[3]
        self._f_now = s[_F0]
        self._f_next = s[_FMID : _F1 + 1].reshape(-1)  # f(x_mid), f(x1): one flat view
        self._p_row = s[_P]
        self._carried = s[_X.start : _F0 + 1]  # X and f(x0): the rows one step product replaces
        self._next = np.zeros((5, 3))
        self._x = 0.0
        self._evaluated = np.zeros(9)  # e, y_dot, y_ddot: one buffer, written by one assignment
        self.e, self.y_dot, self.y_ddot = self._evaluated[0:3], self._evaluated[3:6], self._evaluated[6:9]
        self._error_norm = 0.0
        self._p_evaluated: list[float] | None = None  # p of the last evaluate(), None once the state moved
        self._powers = np.ones(5)
        self._g_flat = np.zeros(45)
        self._g = self._g_flat.reshape(5, 9)

    # ---- configuration -------------------------------------------------------------------
    def set_model(self, model: DmpModel) -> None:
        """Use ``model`` (its goal, start, tau, gains, weights) and reset to its start."""
        if model.dims != 3:
            raise ValueError(f"CoupledDmp needs a 3-D DMP, got {model.dims} dimensions")
        self.model = model
        self.canonical = model.canonical()
        self._gating = self.canonical.gating
        self.k_c = model.k if self.coupling else 0.0
        self._k_minus_kc = model.k - self.k_c
        h = rk4_stage_polynomials(model.k, model.d, self.k_c)
        carry = np.zeros((5, 1, 9))
        carry[0, 0, _F1] = 1.0  # a fifth row of G(delta): f(x1) becomes the next step's f(x0)
        self._h_flat = np.concatenate([h, carry], axis=1).reshape(5, 45)
        if self.alpha_g is not None:
            self._h_goal_flat = rk4_split_polynomials(model.k, model.d, self.k_c).reshape(5, 36)
            self._g_goal_flat = np.zeros(36)
            self._g_goal = self._g_goal_flat.reshape(4, 9)
            self._goal_delta = None
        self.g_f[:] = model.goal
        self.goal_target[:] = model.goal
        self._set_goal_terms()
        self.reset()

    def _set_goal_terms(self) -> None:
        """c(x) = k g + f(x), f(x) = u (a + b phi) = u sum_i psi_i (a + b w_i) / sum_i psi_i."""
        m = self.model
        self._stack[_KG] = m.k * m.goal
        self._kg = self._stack[_KG].tolist()
        a, b = drive_coefficients(m.formulation, m.goal, m.start, m.k)
        drive_weights = a[:, None] + b[:, None] * m.weights
        self._evaluator = KernelEvaluator(m.kernels(), drive_weights, 2)
        self._single = KernelEvaluator(m.kernels(), drive_weights, 1)
        self._cached_delta = None
        if self.alpha_g is not None:  # u phi with the learned weights; a(g_f), b(g_f) per step
            raw = m.weights if self.span_weights is None else self.span_weights
            self._raw = KernelEvaluator(m.kernels(), raw, 2)
            self._raw_single = KernelEvaluator(m.kernels(), raw, 1)
            self._goal_coef = goal_coefficients(m.formulation, m.k)
            self._start_list = m.start.tolist()
            self._kg = (m.k * self.g_f).tolist()

    def set_goal(self, goal) -> None:
        """Move the goal online at once (spatial scaling); the states keep their values.

        With the goal filter, g_f and the target jump to ``goal`` together."""
        self.model = self.model.with_goal(goal)
        if self.alpha_g is not None:
            self.g_f[:] = self.model.goal
            self.goal_target[:] = self.model.goal
        self._set_goal_terms()
        self._refresh_drive()

    def reset(self, start=None) -> None:
        """Back to rest at the model's start (or ``start``), phase at its initial value."""
        if start is not None:
            self.model = self.model.with_start(start)
            self._set_goal_terms()
        if self.alpha_g is not None:
            self.g_f[:] = self.model.goal
            self._kg = (self.model.k * self.g_f).tolist()
        self._x_rows[:] = 0.0
        self.y_d[:] = self.model.start
        self.y[:] = self.model.start
        self._x = float(self.canonical.start)
        self._refresh_drive()
        self.evaluate(self.y)

    def _refresh_drive(self) -> None:
        x = self._x
        if self.alpha_g is None:
            self._single.evaluate_into((x,), (self._gating(x),), self._f_now)
            return
        u = self._gating(x)
        uphi = self._raw_single.evaluate_into((x,), (u,), self._uphi[:3]).tolist()
        self._f_now[:] = self._goal_forcing(u, self.g_f.tolist(), uphi)

    def _goal_forcing(self, u: float, g: list[float], uphi: list[float]) -> list[float]:
        """f = u a(g) + b(g) u phi = u a_g (g - y0) + (b_0 + b_g (g - y0)) u phi, per axis; with
        ``span_weights`` W, phi of the weights (g - y0) W is (g - y0) times the ``uphi`` of W."""
        a_g, b_0, b_g = self._goal_coef
        y0 = self._start_list
        s0, s1, s2 = g[0] - y0[0], g[1] - y0[1], g[2] - y0[2]
        if self.span_weights is not None:
            uphi = [uphi[0] * s0, uphi[1] * s1, uphi[2] * s2]
        return [
            u * a_g * s0 + (b_0 + b_g * s0) * uphi[0],
            u * a_g * s1 + (b_0 + b_g * s1) * uphi[1],
            u * a_g * s2 + (b_0 + b_g * s2) * uphi[2],
        ]

    @property
    def goal(self) -> np.ndarray:
        """The goal the DMPs move to now: g_f of (G) with the goal filter, else the model's (a copy)."""
        return self.g_f.copy() if self.alpha_g is not None else self.model.goal.copy()

    @property
    def state(self) -> np.ndarray:
        """y_d, y, z_d, z, phase x, forcing part f(x) of the drive, goal (``STATE_SIZE`` numbers, a copy)."""
        goal = self.g_f if self.alpha_g is not None else self.model.goal
        return np.concatenate([self._x_rows.reshape(-1), [self._x], self._f_now, goal])

    def set_state(self, state: np.ndarray) -> None:
        """Restore a state saved from :attr:`state` (bit-exact rollback); its goal is g_f with the
        goal filter and ignored without (the model's goal is fixed)."""
        state = self._checked_state(state)
        self._x_rows[:] = state[:12].reshape(4, 3)
        self._x = float(state[12])
        self._f_now[:] = state[13:16]
        if self.alpha_g is not None:
            self.g_f[:] = state[16:19]
            self._kg = (self.model.k * self.g_f).tolist()
        self._p_evaluated = None

    @staticmethod
    def _checked_state(state) -> np.ndarray:
        """``state`` as STATE_SIZE finite floats, else ValueError (both twins' :meth:`set_state`)."""
        state = np.asarray(state, dtype=float)
        if state.shape != (STATE_SIZE,) or not np.all(np.isfinite(state)):
            raise ValueError(f"a CoupledDmp state is {STATE_SIZE} finite numbers, got {state!r}")
        return state

    @property
    def phase(self) -> float:
        """The phase s (exponential canonical system) or clock x (linear)."""
        return self._x

    @property
    def error_norm(self) -> float:
        """|e| of the last :meth:`evaluate`."""
        return self._error_norm

    # ---- the two calls a controller makes every cycle ---------------------------------------
    def evaluate(self, p: np.ndarray, out: np.ndarray | None = None) -> None:
        """Outputs at the current state for the measured position ``p``: e, tau_a, y_dot, y_ddot.

        y_dot = z / tau_a and y_ddot = (tau_a dz/dt) / tau_a^2 from eq. (9), i.e.
        (c - (k - k_c) y - d z - k_c p) / tau_a^2 (the rate of tau_a itself is not
        differentiated, as usual for DMPs with phase stopping). ``out`` (optional, 17 floats):
        also written with y, y_dot, y_ddot, y_d, e, phase, tau_a.
        """
        # 3-vectors in Python floats: cheaper than a numpy call per operation at this size
        p_list = p.tolist()
        p0, p1, p2 = p_list
        y0, y1, y2 = self.y.tolist()
        z0, z1, z2 = self.z.tolist()
        f0, f1, f2 = self._f_now.tolist()
        g0, g1, g2 = self._kg
        e0, e1, e2 = p0 - y0, p1 - y1, p2 - y2
        self._error_norm = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        tau = self.model.tau
        stop = max(self._error_norm, self.stop_error)
        tau_a = adaptive_tau(tau, stop, self.a_sig, self.c_sig) if self.phase_stop else tau
        self.tau_a = tau_a
        self._p_evaluated = p_list
        inv = 1.0 / tau_a
        k_y, d, k_c = self._k_minus_kc, self.model.d, self.k_c
        inv2 = inv * inv
        self._evaluated[:] = (
            e0,
            e1,
            e2,
            z0 * inv,
            z1 * inv,
            z2 * inv,
            ((g0 + f0) - (k_y * y0 + d * z0 + k_c * p0)) * inv2,
            ((g1 + f1) - (k_y * y1 + d * z1 + k_c * p1)) * inv2,
            ((g2 + f2) - (k_y * y2 + d * z2 + k_c * p2)) * inv2,
        )
        if out is not None:
            if np.size(out) != 17:
                raise ValueError(f"CoupledDmp: the target (3 numbers) or out (17) has the wrong size: {out!r}")
            out[0:3] = self.y
            out[3:6] = self.y_dot
            out[6:9] = self.y_ddot
            out[9:12] = self.y_d
            out[12:15] = self.e
            out[15] = self._x
            out[16] = tau_a

    @property
    def y_d_dot(self) -> np.ndarray:
        """Desired velocity z_d / tau_a (eq. 8) at the last evaluated tau_a."""
        return self.z_d / self.tau_a

    def step(self, p: np.ndarray, dt: float, target: np.ndarray | None = None) -> bool:
        """Advance y_d, y, z_d, z and the phase by ``dt`` with ``p`` held (see module doc).

        tau_a is that of :meth:`evaluate` when it ran at this p and state (the usual cycle).
        ``target``: g_in of the goal filter for this step (default ``goal_target``). Returns
        whether ``target`` was ignored: True when the goal is fixed and ``target`` differs from it.
        """
        given = self.goal_target if target is None else np.asarray(target, dtype=float)
        if np.size(p) != 3 or np.size(given) != 3:
            if np.size(p) != 3:
                raise ValueError(f"CoupledDmp: p must be 3 numbers, got {p!r}")
            raise ValueError(f"CoupledDmp: the target (3 numbers) or out (17) has the wrong size: {target!r}")
        target_list = given.tolist()
        self._step(p, dt, target_list)
        return self.alpha_g is None and target_list != self.model.goal.tolist()

    def _step(self, p: np.ndarray, dt: float, target: list[float]) -> None:
        p_list = p.tolist()
        if p_list == self._p_evaluated:
            tau_a = self.tau_a
        else:
            p0, p1, p2 = p_list
            y0, y1, y2 = self.y.tolist()
            e0, e1, e2 = p0 - y0, p1 - y1, p2 - y2
            tau = self.model.tau
            tau_a = (
                adaptive_tau(tau, max(math.sqrt(e0 * e0 + e1 * e1 + e2 * e2), self.stop_error), self.a_sig, self.c_sig)
                if self.phase_stop
                else tau
            )
        self._p_evaluated = None
        delta = dt / tau_a
        if self.integrator == "euler":
            self._euler_step(p_list, delta, target)
            return
        if self.alpha_g is not None:
            self._goal_rk4_step(p_list, delta, target)
            return
        x_mid, x_end, u_mid, u_end = self.canonical.stage_phases(self._x, delta)
        self._evaluator.evaluate_into((x_mid, x_end), (u_mid, u_end), self._f_next)
        self._p_row[:] = p_list
        if delta != self._cached_delta:  # tau_a == tau exactly while |e| is well below c_sig
            pw = self._powers
            pw[1] = delta
            pw[2] = delta * delta
            pw[3] = pw[2] * delta
            pw[4] = pw[3] * delta
            pw.dot(self._h_flat, out=self._g_flat)
            self._cached_delta = delta
        self._g.dot(self._stack, out=self._next)
        self._carried[:] = self._next
        self._x = x_end

    def _euler_step(self, p_list: list[float], delta: float, target: list[float]) -> None:
        """One explicit Euler step of eqs. (8), (9) and the phase over ``delta = dt / tau_a``.

            y_d += delta z_d,   z_d += delta (c(x) - k y_d - d z_d)                        (8)
            y   += delta z,     z   += delta (c(x) - k y - d z - k_c (p - y))               (9)
            x   += delta (-alpha_s x)  (eq. 3),  or  x += delta  (linear clock)

        every right-hand side at the step's start; then f(x) at the new phase for the next step.
        """
        yd0, yd1, yd2, y0, y1, y2, zd0, zd1, zd2, z0, z1, z2 = self._x_flat.tolist()
        f0, f1, f2 = self._f_now.tolist()
        g0, g1, g2 = self._kg
        p0, p1, p2 = p_list
        k, d, k_y, k_c = self.model.k, self.model.d, self._k_minus_kc, self.k_c
        c0, c1, c2 = g0 + f0, g1 + f1, g2 + f2
        self._x_flat[:] = (
            yd0 + delta * zd0,
            yd1 + delta * zd1,
            yd2 + delta * zd2,
            y0 + delta * z0,
            y1 + delta * z1,
            y2 + delta * z2,
            zd0 + delta * (c0 - (k * yd0 + d * zd0)),
            zd1 + delta * (c1 - (k * yd1 + d * zd1)),
            zd2 + delta * (c2 - (k * yd2 + d * zd2)),
            z0 + delta * (c0 - (k_y * y0 + d * z0 + k_c * p0)),
            z1 + delta * (c1 - (k_y * y1 + d * z1 + k_c * p1)),
            z2 + delta * (c2 - (k_y * y2 + d * z2 + k_c * p2)),
        )
        x_end, u_end = self.canonical.euler_step(self._x, delta)
        self._x = x_end
        if self.alpha_g is None:
            self._single.evaluate_into((x_end,), (u_end,), self._f_now)
            return
        a = delta * self.alpha_g  # (G) by Euler: g_f += delta alpha_g (g_in - g_f)
        g = [gi + a * (ti - gi) for gi, ti in zip(self.g_f.tolist(), target)]
        self.g_f[:] = g
        self._kg = [self.model.k * gi for gi in g]
        uphi = self._raw_single.evaluate_into((x_end,), (u_end,), self._uphi[:3]).tolist()
        self._f_now[:] = self._goal_forcing(u_end, g, uphi)

    def _goal_rk4_step(self, p_list: list[float], delta: float, target: list[float]) -> None:
        """RK4 of (3), (8), (9) and the goal filter (G) over ``delta = dt / tau_a``.

        (G)'s RK4 stages, with a = alpha_g delta: g_1 = g_f, g_2 = g_1 + a/2 (g_in - g_1),
        g_3 = g_1 + a/2 (g_in - g_2), g_4 = g_1 + a (g_in - g_3), and
        g_f += a/6 [(g_in - g_1) + 2 (g_in - g_2) + 2 (g_in - g_3) + (g_in - g_4)];
        the drive c_j = k g_j + f(x_j, g_j) at the stage phases x_0, x_mid, x_mid, x_end.
        """
        x_mid, x_end, u_mid, u_end = self.canonical.stage_phases(self._x, delta)
        uphi = self._raw.evaluate_into((x_mid, x_end), (u_mid, u_end), self._uphi).tolist()
        a = delta * self.alpha_g
        k = self.model.k
        g1 = self.g_f.tolist()
        g2 = [gi + 0.5 * a * (ti - gi) for gi, ti in zip(g1, target)]
        g3 = [gi + 0.5 * a * (ti - hi) for gi, ti, hi in zip(g1, target, g2)]
        g4 = [gi + a * (ti - hi) for gi, ti, hi in zip(g1, target, g3)]
        g_new = [
            gi + a / 6.0 * ((ti - gi) + 2.0 * (ti - hi) + 2.0 * (ti - ji) + (ti - li))
            for gi, ti, hi, ji, li in zip(g1, target, g2, g3, g4)
        ]
        f_mid2 = self._goal_forcing(u_mid, g2, uphi[0:3])
        f_mid3 = self._goal_forcing(u_mid, g3, uphi[0:3])
        f_end4 = self._goal_forcing(u_end, g4, uphi[3:6])
        f_now = self._f_now.tolist()
        self._goal_c[:] = (
            *(k * gi + fi for gi, fi in zip(g1, f_now)),
            *(k * gi + fi for gi, fi in zip(g2, f_mid2)),
            *(k * gi + fi for gi, fi in zip(g3, f_mid3)),
            *(k * gi + fi for gi, fi in zip(g4, f_end4)),
        )
        self._goal_x[:] = self._x_rows
        self._goal_p[:] = p_list
        if delta != self._goal_delta:
            pw = self._powers
            pw[1] = delta
            pw[2] = delta * delta
            pw[3] = pw[2] * delta
            pw[4] = pw[3] * delta
            pw.dot(self._h_goal_flat, out=self._g_goal_flat)
            self._goal_delta = delta
        self._g_goal.dot(self._goal_stack, out=self._x_rows)
        self._x = x_end
        self.g_f[:] = g_new
        self._kg = [k * gi for gi in g_new]
        self._f_now[:] = self._goal_forcing(u_end, g_new, uphi[3:6])
