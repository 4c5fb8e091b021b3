"""The desired DMP (paper eq. 8) and the virtual DMP with the -k e coupling (eq. 9), online.

Both share one phase x and one adaptive time scaling tau_a (eq. 8, third line):

    tau_a dy_d/dt = z_d,   tau_a dz_d/dt = -k y_d - d z_d + c(x)                      (8)
    tau_a dy/dt   = z,     tau_a dz/dt   = -k y   - d z   + c(x) - k_c (p - y)        (9)

with the drive c(x) of ``fmu_sources.dmp.formulation`` and e = p - y. The proposed scheme
has k_c = k (eq. 9); the conventional scheme has k_c = 0, so the virtual DMP *is* the desired
one (y = y_d) and e = p - y_d: one code path serves both.

Sampled-data convention (used by every runner): a call to :meth:`CoupledDmp.step` holds the
measured position p over the step (zero-order hold); tau_a comes from the error sampled at the
start of the step and is held too, so the phase advances exactly. (y_d, y, z_d, z) are then a
linear system with constant coefficients, integrated by classic RK4 with the drive evaluated
at the stage phases. Because the system is linear, the four RK4 stages collapse into one
matrix G(delta) = sum_n delta^n H_n, delta = dt / tau_a, applied to the stacked state and
stage inputs: exactly RK4's numbers at a fraction of its cost (``rk4_stage_polynomials``).

``integrator="euler"`` instead takes one explicit Euler step of (3), (8), (9) over dt, every
right-hand side at the step's start (p and tau_a held as above, the phase by Euler too:
x += dt/tau_a (-alpha_s x), or x += dt/tau_a for the linear clock): what a sampled-data
controller such as the authors' (500 Hz, Sec. V) computes once per cycle. First order in dt;
stable for dt / tau_a < 2 / d (the virtual DMP's eigenvalues in the scaled time are 0 and -d
with k_c = k): dt < 0.1 s at tau = 4, d = 80.

The drive is kept as its constant part k g plus the forcing part f(x) = u(x)(a + b phi(x)); the
stack S = (X, f0, f_mid, f1, p, k g) holds both, so one product G(delta) S is the whole step;
the drive at the step's end, f1, is the next step's f0.

Goal filter (``alpha_g`` given; Ijspeert et al. 2013, Sec. 3.2): the goal of both DMPs is then a
state g_f that follows a target g_in (``goal_target``, the goal input) by

    tau_a dg_f/dt = alpha_g (g_in - g_f)                                                (G)

in the same scaled time as (3), (8), (9), so a stopped phase holds the goal too. g_f enters
only the accelerations (through the drive c = k g_f + u (a(g_f) + b(g_f) phi), a and b of
``fmu_sources.dmp.formulation.goal_coefficients``; the weights the model's, or ``span_weights``
times g_f - y0): y, y_dot stay
continuous when g_in jumps, and y_ddot too because g_f is continuous. (G) does not depend on
(y_d, y, z_d, z), so RK4 of the extended system has g_f's stage values g_1..g_4 in closed form;
the drive at the four stages (c_1, c_2 and c_3 both at the mid phase, c_4) enters through
``rk4_split_polynomials``, exactly RK4 of (3), (8), (9), (G). The Euler path steps (G) with
the rest. Without ``alpha_g`` the goal is the model's, fixed (today's code path, unchanged).

Compiled: :class:`CoupledDmp` runs :meth:`~CoupledDmp.evaluate` and :meth:`~CoupledDmp.step` as
one call each of ``fmu_sources.compiled.dmp`` on one state array and one parameter array (G(delta)
recomputed only when delta changes). The numpy implementation it reproduces is
``fmu_sources.dmp.coupled_readable.ReadableCoupledDmp``.
"""

from __future__ import annotations

import math

import numpy as np

from fmu_sources.compiled import dmp as kd
from fmu_sources.dmp.canonical import LinearClock
from fmu_sources.dmp.coupled_readable import (  # the specification: the readable twin and its RK4 tables
    INTEGRATORS,
    STATE_SIZE,
    ReadableCoupledDmp,
    rk4_split_polynomials,
    rk4_stage_polynomials,
)
from fmu_sources.dmp.formulation import drive_coefficients, goal_coefficients
from fmu_sources.dmp.kernels import kernel_table, safe_span, weight_table
from fmu_sources.dmp.model import DmpModel

__all__ = ["INTEGRATORS", "STATE_SIZE", "CoupledDmp", "rk4_split_polynomials", "rk4_stage_polynomials"]


class CoupledDmp(ReadableCoupledDmp):
    """Online desired + virtual DMP pair, stepped once per control cycle from a measured p.

    Attributes updated by :meth:`evaluate` (the outputs at the current state and input p):
    ``e`` (p - y), ``error_norm``, ``tau_a``, ``y_dot``, ``y_ddot`` (the reference for the
    robot). States: ``y_d``, ``y``, ``z_d``, ``z``, ``g_f`` (numpy views into one state array),
    ``phase``. ``integrator``: "rk4" (default) or "euler" (see the module docstring).
    ``alpha_g``: None (default) keeps the model's goal fixed; a number > 0 makes the goal g_f a
    state following ``goal_target`` by the goal filter (G) of the module docstring.
    ``span_weights``: None (the model's weights throughout), or weights per unit span (dims x
    n_kernels) that the goal filter scales by g_f - y0 per axis, weights (g_f - y0) W: the forcing
    term then grows and shrinks with the goal as a motion learned anew for g_f (the synthetic
    minimum-jerk motion of ``fmu_sources.cores.coupled_dmp``, bio).

    The compiled twin of ``fmu_sources.dmp.coupled_readable.ReadableCoupledDmp`` (docs/compiled-cores.md):
    its constructor and checks are the readable twin's; :meth:`evaluate` and :meth:`step` are one
    compiled call each (``fmu_sources.compiled.dmp``) on the state array and a parameter array built
    by :meth:`set_model`.
    """

    def _allocate(self) -> None:
        """The state in one array, the layout of ``fmu_sources.compiled.dmp`` (the readable twin's
        constructor checked the arguments and calls this before :meth:`set_model`)."""
        self._state = s = np.zeros(kd.STATE_LEN)
        self._x_rows = s[kd.Y_D : kd.Z + 3].reshape(4, 3)  # y_d, y, z_d, z as rows: a view
        self.y_d, self.y, self.z_d, self.z = self._x_rows
        self.g_f = s[kd.G : kd.G + 3]  # the goal state of (G) (the model's goal when fixed)
        self.e, self.y_dot, self.y_ddot = s[kd.E : kd.E + 3], s[kd.Y_DOT : kd.Y_DOT + 3], s[kd.Y_DDOT : kd.Y_DDOT + 3]

    # ---- configuration -------------------------------------------------------------------
    def set_model(self, model: DmpModel) -> None:
        """Use ``model`` (its goal, start, tau, gains, weights) and reset to its start."""
        if model.dims != 3:
            raise ValueError(f"CoupledDmp needs a 3-D DMP, got {model.dims} dimensions")
        self.model = model
        self.canonical = model.canonical()
        self.k_c = model.k if self.coupling else 0.0
        fixed = rk4_stage_polynomials(model.k, model.d, self.k_c)
        goal = rk4_split_polynomials(model.k, model.d, self.k_c) if self.alpha_g is not None else np.zeros((5, 4, 9))
        self._tables = np.concatenate([fixed.reshape(-1), goal.reshape(-1)])
        self.g_f[:] = model.goal
        self.goal_target[:] = model.goal
        self._set_goal_terms()
        self.reset()

    def _set_goal_terms(self) -> None:
        """The parameter array of ``fmu_sources.compiled.dmp`` for the model (its goal and start):
        gains, phase stop, integrator, canonical system, goal filter, RK4 tables, kernels with the
        drive weights a + b w of c(x) = k g + u (a + b phi) and the raw weights of the goal filter."""
        m = self.model
        n = m.n_kernels
        par = np.zeros(kd.par_length(n))
        par[kd.K], par[kd.D], par[kd.K_C], par[kd.K_Y], par[kd.TAU] = m.k, m.d, self.k_c, m.k - self.k_c, m.tau
        par[kd.A_SIG], par[kd.C_SIG], par[kd.PHASE_STOP] = self.a_sig, self.c_sig, float(self.phase_stop)
        par[kd.EULER] = float(self.integrator == "euler")
        if isinstance(self.canonical, LinearClock):
            par[kd.LINEAR], par[kd.DECAY] = 1.0, self.canonical.gating_decay
        else:
            par[kd.ALPHA_S] = self.canonical.alpha_s
        par[kd.START : kd.START + 3] = m.start
        par[kd.N] = n
        par[kd.H : kd.PAR_HEAD] = self._tables
        kernels = m.kernels()
        par[kd.SAFE_LO], par[kd.SAFE_HI] = safe_span(kernels)
        at = kd.PAR_HEAD
        par[at : at + 5 * n] = kernel_table(kernels)
        a, b = drive_coefficients(m.formulation, m.goal, m.start, m.k)
        par[at + 5 * n : at + 9 * n] = weight_table(a[:, None] + b[:, None] * m.weights)
        if self.alpha_g is not None:
            par[kd.FILTER], par[kd.ALPHA_G] = 1.0, self.alpha_g
            par[kd.SPAN] = float(self.span_weights is not None)
            par[kd.A_G], par[kd.B_0], par[kd.B_G] = goal_coefficients(m.formulation, m.k)
            raw = m.weights if self.span_weights is None else self.span_weights
            par[at + 9 * n : at + 13 * n] = weight_table(raw)
        self._par = par
        self._state[kd.DELTA] = math.nan  # no G(delta) cached for these tables

    def set_goal(self, goal) -> None:
        """Move the goal online at once (spatial scaling); the states keep their values.

        With the goal filter, g_f and the target jump to ``goal`` together."""
        self.model = self.model.with_goal(goal)
        self.g_f[:] = self.model.goal
        self.goal_target[:] = self.model.goal
        self._set_goal_terms()
        kd.refresh(self._state, self._par)

    def reset(self, start=None) -> None:
        """Back to rest at the model's start (or ``start``), phase at its initial value."""
        if start is not None:
            self.model = self.model.with_start(start)
            self._set_goal_terms()
        self.g_f[:] = self.model.goal
        self._x_rows[:] = 0.0
        self.y_d[:] = self.model.start
        self.y[:] = self.model.start
        self._state[kd.X] = float(self.canonical.start)
        kd.refresh(self._state, self._par)
        self.evaluate(self.y)

    @property
    def goal(self) -> np.ndarray:
        """The goal the DMPs move to now: g_f of (G) with the goal filter, else the model's (a copy)."""
        return self.g_f.copy()

    @property
    def state(self) -> np.ndarray:
        """y_d, y, z_d, z, phase x, forcing part f(x) of the drive, goal (``STATE_SIZE`` numbers, a copy)."""
        return self._state[:STATE_SIZE].copy()

    def set_state(self, state: np.ndarray) -> None:
        """Restore a state saved from :attr:`state` (bit-exact rollback); its goal is g_f with the
        goal filter and ignored without (the model's goal is fixed)."""
        state = self._checked_state(state)
        self._state[: kd.G] = state[: kd.G]
        if self.alpha_g is not None:
            self.g_f[:] = state[kd.G : STATE_SIZE]
        self._state[kd.EVALUATED] = 0.0

    @property
    def phase(self) -> float:
        """The phase s (exponential canonical system) or clock x (linear)."""
        return self._state.item(kd.X)

    @property
    def error_norm(self) -> float:
        """|e| of the last :meth:`evaluate`."""
        return self._state.item(kd.ERROR)

    # ---- the two calls a controller makes every cycle ---------------------------------------
    def evaluate(self, p: np.ndarray, out: np.ndarray | None = None) -> None:
        """Outputs at the current state for the measured position ``p``: e, tau_a, y_dot, y_ddot.

        y_dot = z / tau_a and y_ddot = (tau_a dz/dt) / tau_a^2 from eq. (9), i.e.
        (c - (k - k_c) y - d z - k_c p) / tau_a^2 (the rate of tau_a itself is not
        differentiated, as usual for DMPs with phase stopping). ``out`` (optional, 17 floats):
        also written with y, y_dot, y_ddot, y_d, e, phase, tau_a (``fmu_sources.cores.coupled_dmp``'s outputs).
        """
        if out is None:
            tau_a = kd.evaluate(self._state, self._par, p, self.stop_error)
        else:
            tau_a = kd.evaluate_outputs(self._state, self._par, p, self.stop_error, out)
        if tau_a < 0.0:
            self._refuse(-int(tau_a), p, out)
        self.tau_a = tau_a

    def step(self, p: np.ndarray, dt: float, target: np.ndarray | None = None) -> bool:
        """Advance y_d, y, z_d, z and the phase by ``dt`` with ``p`` held (see module doc).

        tau_a is that of :meth:`evaluate` when it ran at this p and state (the usual cycle).
        ``target``: g_in of the goal filter for this step (default ``goal_target``). Returns
        whether ``target`` was ignored: True when the goal is fixed and ``target`` differs from it.
        """
        code = kd.step(self._state, self._par, p, self.goal_target if target is None else target, dt, self.stop_error)
        if code & (kd.NON_FINITE | kd.BAD_SIZE):
            self._refuse(code, p, target)
        return code != 0

    def _refuse(self, code: int, p, target) -> None:
        """The ValueError of a kernel's code: p, the target (or out) of a wrong size, or a non-finite |e|
        (the message of ``fmu_sources.dmp.phase_stop.adaptive_tau``)."""
        if code == kd.BAD_SIZE:
            if np.size(p) != 3:
                raise ValueError(f"CoupledDmp: p must be 3 numbers, got {p!r}")
            raise ValueError(f"CoupledDmp: the target (3 numbers) or out (17) has the wrong size: {target!r}")
        e0, e1, e2 = (np.asarray(p, dtype=float) - self.y).tolist()
        stop = max(math.sqrt(e0 * e0 + e1 * e1 + e2 * e2), self.stop_error)
        raise ValueError(f"tracking error norm |e| must be finite, got {stop!r}")
