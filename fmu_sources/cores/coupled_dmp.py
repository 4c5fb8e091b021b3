"""The CoupledDmp reference generator core: the paper's Fig. 1 left block, robot-agnostic.

It wraps :class:`fmu_sources.dmp.CoupledDmp` — the desired DMP (eq. 8) and the virtual DMP
with the -k e coupling (eq. 9), sharing the phase (eq. 3) and the phase stop tau_a (eq. 8) —
behind the core protocol of ``fmu_sources.interface.declarations``: input p, outputs the reference
(y, y_dot, y_ddot), y_d, e = p - y, the phase s and tau_a.

Learning: the DMP is learned once, at construction —
* ``demo_file`` empty: a synthetic minimum-jerk motion (Flash & Hogan 1985) from the start to g
  lasting tau. It is learned on a unit span per axis (start 0, goal 1); both drives are linear
  in the span g - y0 (``fmu_sources.dmp.learning``), so the weights for the actual start are the
  unit weights times the span (bio) or the unit weights (classic): what ``learn`` gives for
  ``minimum_jerk(start, g, tau)``, up to rounding, without learning again;
* ``demo_file`` a CSV ``t,x,y,z`` with optional velocity and acceleration columns
  (``fmu_sources.dmp.demonstration.from_csv``; a relative path is relative to the working directory):
  learned at its own duration, then spatially scaled to the start and g (``with_start``,
  ``with_goal``: the weights stay) and temporally to tau (``with_tau``).

Start latch: the DMP starts where the robot is. The start y_0 = y_d0 is latched from the input
p at the first :meth:`ReferenceGenerator.step` after construction. Before it, every
:meth:`~ReferenceGenerator.outputs` call computes the outputs as if the motion started at the
current p (at rest there, e = 0, phase at its start), so a host's initialization-mode calls see
a consistent reference whatever p it propagates first. ``get_state`` carries the latch flag and
the start, so a restored state needs no new latch.

Goal input: the goal g[1..3] is an input (its start: the default goal, or the value ``params["g"]``
gives; a host sets it like a parameter before initialization). With ``goal_input`` false (the
default) g is read until the start latch and is then fixed: the motion is placed with it, exactly
as a goal parameter; a later change is ignored, with a warning once (``warn``, which an FMU skin
points at its logger). With ``goal_input`` true the DMPs follow g online through the goal filter
tau_a dg_f/dt = alpha_g (g - g_f) of ``fmu_sources.dmp.coupled``, g_f starting at the latched goal.
The spring k (g_f - y) and, under bio, the -k (g_f - y0) s term move with g_f; the forcing term:
* synthetic motion, bio: its weights are the unit-span weights times g_f - y0, so at every instant
  the DMP is the one learned for the goal g_f (``DmpSource.span_weights``);
* classic: u (g_f - y0) phi scales with g_f - y0 through b (the weights stay);
* demo_file, bio: the learned weights stay, so the forcing term keeps its size (Hoffmann et al.
  2009: a motion independent of the span); a goal moved closer can then be overshot by up to
  about the forcing's share of the motion (docs/dmp-library.md: Goal input).
An input array u without the g entries leaves g at the value the core was built with.

Weights by ``regression`` (least_squares or lwr, ``fmu_sources.dmp.learning``); the synthetic
unit-span scaling holds for both, each being linear in the span.

Sampled-data convention (``fmu_sources.dmp.coupled``): ``step(t, h, u)`` holds p over
[t, t + h] (zero-order hold) and tau_a at its value for the error at t; the DMPs advance by
``integrator`` (rk4, or one explicit Euler step over h).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from fmu_sources.dmp.coupled import INTEGRATORS, STATE_SIZE, CoupledDmp
from fmu_sources.dmp.demonstration import from_csv, minimum_jerk
from fmu_sources.dmp.formulation import FORMULATIONS
from fmu_sources.dmp.learning import REGRESSIONS, learn
from fmu_sources.dmp.model import DmpModel
from fmu_sources.interface import checks
from fmu_sources.interface.declarations import Variable, boolean, integer, real, string, vector

#: Defaults of the paper's Sec. IV simulation.
REFERENCE_DEFAULTS: dict[str, object] = {
    "coupling": True,
    "phase_stop": True,
    "tau_dmp": 4.0,
    "k": 1600.0,
    "d": 80.0,
    "alpha_s": 4.0,
    "a_sig": 300.0,
    "c_sig": 0.13,
    "g": (0.4, 0.2, 0.2),
    "demo_file": "",
    "n_kernels": 30,
    "formulation": "bio",
    "canonical_clock": "auto",
    "regression": "least_squares",
    "integrator": "rk4",
    "goal_input": False,
    "alpha_g": 40.0,
}

CANONICAL_CLOCKS = ("auto", "exponential", "linear")
#: The clock ``canonical_clock = "auto"`` picks for each formulation (bio: eq. 3; classic: linear).
AUTO_CLOCK = {"bio": "exponential", "classic": "linear"}
#: Samples of the synthetic minimum-jerk demonstration (exact derivatives; ~0.1 mm fit, 30 kernels).
SYNTHETIC_SAMPLES = 2001
#: most kernels a reference generator accepts: bounds the learning at initialization (the paper uses 30)
MAX_KERNELS = 1000
#: Length of :meth:`ReferenceGenerator.get_state`: the CoupledDmp state, the latch flag, the start, the goal.
REFERENCE_STATE_SIZE = STATE_SIZE + 1 + 3 + 3
#: the bounds of a strictly positive parameter (fmu_sources.interface.declarations: min = 0 exclusive)
POSITIVE = {"min": 0.0, "min_exclusive": True}


def reference_parameters(defaults: Mapping[str, object] | None = None) -> list[Variable]:
    """The reference generator's parameter declarations, start values from ``defaults``."""
    v = {**REFERENCE_DEFAULTS, **(defaults or {})}
    return [
        boolean(
            "coupling",
            "true: proposed scheme, virtual DMP with the -k e coupling (eq. 9); "
            "false: conventional scheme, reference = desired DMP y_d (eq. 8)",
            bool(v["coupling"]),
        ),
        boolean(
            "phase_stop",
            "true: the phase stops with the tracking error, tau_a = tau (1 + exp(a_sig (|e| - c_sig))) "
            "(eq. 8); false: tau_a = tau for any error (the phase-stop ablation)",
            bool(v["phase_stop"]),
        ),
        real(
            "tau_dmp",
            "parameter",
            "motion duration: the DMP's temporal scaling tau of eqs. (8)-(9)",
            "s",
            v["tau_dmp"],
            **POSITIVE,
            nominal=4.0,
        ),
        real(
            "k",
            "parameter",
            "DMP stiffness k = alpha_z beta_z (eqs. 5, 8, 9), also the coupling gain of eq. (9); "
            "dimensionless because the DMP runs in the scaled time t/tau (natural frequency sqrt(k)/tau in rad/s)",
            "1",
            v["k"],
            **POSITIVE,
            nominal=1600.0,
        ),
        real(
            "d",
            "parameter",
            "DMP damping d = alpha_z (eqs. 5, 8, 9); dimensionless in the scaled time t/tau "
            "(damping ratio d / (2 sqrt(k)))",
            "1",
            v["d"],
            **POSITIVE,
            nominal=80.0,
        ),
        real(
            "alpha_s",
            "parameter",
            "phase decay, tau ds/dt = -alpha_s s (eq. 3); dimensionless in the scaled time t/tau "
            "(not used by the linear clock)",
            "1",
            v["alpha_s"],
            **POSITIVE,
        ),
        real(
            "a_sig",
            "parameter",
            "slope of the phase stop tau_a = tau (1 + exp(a_sig (|e| - c_sig))) (eq. 8)",
            "1/m",
            v["a_sig"],
            min=0.0,
            nominal=300.0,
        ),
        real(
            "c_sig",
            "parameter",
            "centre of the phase stop: the error |e| at which the phase stops (eq. 8)",
            "m",
            v["c_sig"],
            **POSITIVE,
            nominal=0.1,
        ),
        string(
            "demo_file",
            "demonstration CSV with columns t,x,y,z (s, m), optionally dx,dy,dz (m/s) and ddx,ddy,ddz (m/s2), "
            "used as given (else finite differences); with a header line columns are matched by name, "
            "without one there are 4, 7 or 10 in that order; learned once and scaled to the start, g and tau; "
            "empty: a synthetic minimum-jerk motion from the start to g lasting tau",
            str(v["demo_file"]),
        ),
        integer(
            "n_kernels",
            f"number of Gaussian kernels of the forcing term (eq. 4), 2 to {MAX_KERNELS}",
            int(v["n_kernels"]),
            min=2,
            max=MAX_KERNELS,
        ),
        string(
            "formulation",
            "bio: bio-inspired DMP of eq. (5) (Hoffmann 2009); classic: Ijspeert 2013, "
            "tau dz = alpha_z (beta_z (g - y) - z) + u (g - y0) f",
            str(v["formulation"]),
            FORMULATIONS,
        ),
        string(
            "canonical_clock",
            "exponential: phase s of eq. (3); linear: clock x = t/tau with gating exp(-a_u x); "
            "auto: exponential for bio, linear for classic",
            str(v["canonical_clock"]),
            CANONICAL_CLOCKS,
        ),
        string(
            "regression",
            "weight learning: least_squares (all kernels at once) or lwr (per-kernel locally weighted regression "
            "of the forcing target of eq. (15), w_i = sum psi_i s f / sum psi_i s^2, the paper's Sec. II-A, IV)",
            str(v["regression"]),
            REGRESSIONS,
        ),
        string(
            "integrator",
            "DMP integration over a communication step, p and tau_a held: rk4 (classic Runge-Kutta of eqs. 3, 8, 9) "
            "or euler (one explicit Euler step of eqs. 3, 8, 9, as a sampled-data controller runs it, Sec. V)",
            str(v["integrator"]),
            INTEGRATORS,
        ),
        boolean(
            "goal_input",
            "false: the goal input g is read until the start latch, then fixed (later changes ignored, with a "
            "warning); true: the DMPs follow g online through the goal filter tau_a dg_f/dt = alpha_g (g - g_f)",
            bool(v["goal_input"]),
        ),
        real(
            "alpha_g",
            "parameter",
            "rate of the goal filter tau_a dg_f/dt = alpha_g (g - g_f) (Ijspeert et al. 2013; goal_input only); "
            "dimensionless in the scaled time t/tau_a like alpha_s",
            "1",
            v["alpha_g"],
            **POSITIVE,
            nominal=40.0,
        ),
    ]


def goal_declaration(defaults: Mapping[str, object] | None = None) -> Variable:
    """The goal input g[1..3], start the default goal (from ``defaults``)."""
    v = {**REFERENCE_DEFAULTS, **(defaults or {})}
    return vector(
        "g",
        "input",
        3,
        "goal position of the motion (eqs. 8, 9): read until the start latch, or followed online "
        "through the goal filter when goal_input is true",
        "m",
        start=v["g"],
        unbounded="a position in the world frame: any finite point",
    )


def split_goal(
    params: Mapping[str, object], defaults: Mapping[str, object] | None = None, where: str = ""
) -> tuple[dict, np.ndarray]:
    """(``params`` without "g", the goal): ``params["g"]`` checked against :func:`goal_declaration`,
    else its start. The goal is an input; a core takes its initial value with the parameters."""
    rest = dict(params)
    decl = goal_declaration(defaults)
    goal = rest.pop("g", decl.start)
    return rest, checks.check_value(decl, goal, where)


def reference_outputs() -> list[Variable]:
    """The reference outputs, in the order :meth:`ReferenceGenerator.outputs` writes them."""
    return [
        vector("y", "output", 3, "reference position: virtual DMP (eq. 9), = y_d when coupling is false", "m"),
        vector("y_dot", "output", 3, "reference velocity z / tau_a (eq. 9)", "m/s"),
        vector("y_ddot", "output", 3, "reference acceleration (eq. 9; tau_a held)", "m/s2"),
        vector("y_d", "output", 3, "desired DMP position (eq. 8)", "m"),
        vector("e", "output", 3, "virtual tracking error e = p - y (eq. 9)", "m"),
        real("s", "output", "phase s of eq. (3) (clock x for the linear canonical system)", "1", 1.0),
        real("tau_a", "output", "adaptive time scaling tau_a = tau (1 + exp(a_sig (|e| - c_sig))) (eq. 8)", "s"),
    ]


@dataclass(frozen=True)
class ReferenceConfig:
    """Validated reference parameters (``canonical_clock`` resolved, never "auto")."""

    coupling: bool
    phase_stop: bool
    tau: float
    k: float
    d: float
    alpha_s: float
    a_sig: float
    c_sig: float
    g: np.ndarray
    demo_file: str
    n_kernels: int
    formulation: str
    canonical_clock: str
    regression: str
    integrator: str
    goal_input: bool
    alpha_g: float


def parse_reference_parameters(params: Mapping[str, object], where: str = "") -> ReferenceConfig:
    """The reference parameters checked against their declarations (missing ones take their defaults).

    ``fmu_sources.interface.checks.check_value`` on each: a ValueError names the parameter, its value and what
    is allowed (tau, k, d, alpha_s, c_sig > 0; a_sig >= 0; g 3 finite numbers; n_kernels from 2 to
    MAX_KERNELS; formulation, canonical_clock, regression, integrator one of their choices; demo_file
    a string, its content checked when it is learned; coupling, phase_stop and goal_input Booleans;
    alpha_g > 0); an unknown name too. ``g``, the initial value of the goal input, is accepted with them.
    """
    params, goal = split_goal(params, where=where)
    v = checks.checked_parameters(reference_parameters(), params, where)
    formulation = v["formulation"]
    clock = v["canonical_clock"]
    return ReferenceConfig(
        coupling=v["coupling"],
        phase_stop=v["phase_stop"],
        tau=v["tau_dmp"],
        k=v["k"],
        d=v["d"],
        alpha_s=v["alpha_s"],
        a_sig=v["a_sig"],
        c_sig=v["c_sig"],
        g=goal,
        demo_file=v["demo_file"],
        n_kernels=v["n_kernels"],
        formulation=formulation,
        canonical_clock=AUTO_CLOCK[formulation] if clock == "auto" else clock,
        regression=v["regression"],
        integrator=v["integrator"],
        goal_input=v["goal_input"],
        alpha_g=v["alpha_g"],
    )


class DmpSource:
    """The learned DMP of a :class:`ReferenceConfig`, placed at any start (learned once)."""

    def __init__(self, cfg: ReferenceConfig) -> None:
        self.cfg = cfg
        options = dict(
            n_kernels=cfg.n_kernels,
            formulation=cfg.formulation,
            canonical_clock=cfg.canonical_clock,
            k=cfg.k,
            d=cfg.d,
            alpha_s=cfg.alpha_s,
            regression=cfg.regression,
        )
        self.synthetic = cfg.demo_file == ""
        if self.synthetic:
            unit = minimum_jerk(np.zeros(3), np.ones(3), cfg.tau, samples=SYNTHETIC_SAMPLES)
            self._base = learn(unit, tau=cfg.tau, **options)
        else:
            try:
                demo = from_csv(cfg.demo_file)
            except ValueError as err:
                raise ValueError(f"demo_file {cfg.demo_file!r}: {err}") from None
            self._base = learn(demo, **options).with_tau(cfg.tau).with_goal(cfg.g)

    def span_weights(self) -> np.ndarray | None:
        """The weights per unit span of the synthetic motion under bio (those of ``model`` are them
        times g - start per axis), None otherwise (the weights do not depend on the goal)."""
        return self._base.weights if self.synthetic and self.cfg.formulation == "bio" else None

    def model(self, start: np.ndarray, goal: np.ndarray | None = None) -> DmpModel:
        """The DMP from ``start`` to ``goal`` (default g; see the module docstring for the scaling)."""
        goal = self.cfg.g if goal is None else checks.finite_vector("g", goal, 3)
        if not self.synthetic:
            base = self._base if np.array_equal(goal, self._base.goal) else self._base.with_goal(goal)
            return base.with_start(start)
        start = checks.finite_vector("start", start, 3)
        weights = self._base.weights
        if self.cfg.formulation == "bio":
            with np.errstate(over="ignore", invalid="ignore"):  # refused below, naming the values
                weights = (goal - start)[:, None] * weights
            if not np.all(np.isfinite(weights)):
                raise ValueError(
                    f"g = {goal.tolist()} and start = {start.tolist()}: the weights scaled by g - start overflow"
                )
        return dataclasses.replace(self._base, start=start, goal=goal, weights=weights)


class ReferenceGenerator:
    """The CoupledDmp core: desired DMP (8) + virtual DMP (9) + phase stop, input p.

    Inputs p, g (u = [p, g]; u = [p] leaves g at ``params["g"]``). Outputs (declaration order):
    y, y_dot, y_ddot, y_d, e (3 each), s, tau_a. With ``coupling`` false the virtual DMP has
    k_c = 0, so y = y_d and e = p - y_d. ``warn``: None, or a function taking the message of the
    warning given once when g changes after the latch with ``goal_input`` false.
    """

    def __init__(self, params: Mapping[str, object]) -> None:
        self.config = cfg = parse_reference_parameters(params)
        self.source = DmpSource(cfg)
        self.start = cfg.g.copy()  # provisional: replaced by the first p
        self.goal = cfg.g.copy()  # the goal the motion is placed with: the input g until the latch
        self.dmp = CoupledDmp(
            self.source.model(self.start),
            a_sig=cfg.a_sig,
            c_sig=cfg.c_sig,
            coupling=cfg.coupling,
            phase_stop=cfg.phase_stop,
            integrator=cfg.integrator,
            alpha_g=cfg.alpha_g if cfg.goal_input else None,
            span_weights=self.source.span_weights() if cfg.goal_input else None,
        )
        self.latched = False
        self.warn = None
        self._goal_list = self.goal.tolist()
        self._warned = False
        self._u: np.ndarray | None = None  # the input array of the last call and its p, g views
        self._p_in: np.ndarray = np.zeros(3)
        self._g_in: np.ndarray | None = None

    @staticmethod
    def declarations(defaults: Mapping[str, object] | None = None) -> list[Variable]:
        """Parameters, inputs p and g, outputs y, y_dot, y_ddot, y_d, e, s, tau_a."""
        return [
            *reference_parameters(defaults),
            vector("p", "input", 3, "measured position of the controlled point (robot tip)", "m"),
            goal_declaration(defaults),
            *reference_outputs(),
        ]

    # ---- the two calls of a cycle, on a position p (used by the controller core too) --------------
    def _place(self, p: np.ndarray, goal: np.ndarray) -> None:
        """Start the DMP at rest at ``p`` towards ``goal`` (the start latch, or its provisional form)."""
        start = checks.finite_vector("p", p, 3)
        goal = checks.finite_vector("g", goal, 3)
        self.dmp.set_model(self.source.model(start, goal))
        self.start = start
        self.goal = goal
        self._goal_list = goal.tolist()

    def _moved(self, p: np.ndarray, goal: np.ndarray | None) -> bool:
        return not np.array_equal(p, self.start) or (goal is not None and not np.array_equal(goal, self.goal))

    def evaluate(self, p: np.ndarray, goal: np.ndarray | None = None) -> None:
        """e, tau_a, y_dot, y_ddot at the current state for p (before the latch: as if starting at p
        towards ``goal``, the input g; None: the goal so far)."""
        if not self.latched and self._moved(p, goal):
            self._place(p, self.goal if goal is None else goal)
        self.dmp.evaluate(p)

    def advance(self, p: np.ndarray, h: float, goal: np.ndarray | None = None) -> None:
        """Latch the start (and the goal) at the first call, then CoupledDmp.step(p, h) (p held over
        the step); after the latch ``goal`` is the goal filter's target (goal_input), else ignored."""
        if not self.latched:
            if self._moved(p, goal):
                self._place(p, self.goal if goal is None else goal)
            self.latched = True
        if not h > 0.0:
            raise ValueError(f"communication step h must be > 0, got {h!r}")
        if self.dmp.step(p, h, goal) and not self._warned:  # a fixed goal, and goal differs from it
            self._warned = True
            if self.warn is not None:
                self.warn(
                    f"g changed to {goal.tolist()} after the start of the motion: ignored, the goal stays "
                    f"{self._goal_list} (set goal_input = true to move the goal online)"
                )

    # ---- core protocol ---------------------------------------------------------------------------
    def outputs(self, t: float, u: np.ndarray, y: np.ndarray) -> None:
        """y = [y, y_dot, y_ddot, y_d, e, s, tau_a] at time t for the input u = [p, g]."""
        if u is not self._u:  # a host passes the same array every step: slice it once
            self._bind(u)
        p = self._p_in
        if not self.latched and self._moved(p, self._g_in):  # what evaluate() does before the latch
            self._place(p, self.goal if self._g_in is None else self._g_in)
        self.dmp.evaluate(p, y)  # writes y in the order of reference_outputs()

    def step(self, t: float, h: float, u: np.ndarray) -> None:
        """Advance the DMPs over [t, t + h] with u = [p, g] held."""
        if u is not self._u:
            self._bind(u)
        self.advance(self._p_in, h, self._g_in)

    def _bind(self, u: np.ndarray) -> None:
        self._u = u
        self._p_in = u[0:3]
        self._g_in = u[3:6] if u.size >= 6 else None

    def get_state(self) -> list[float]:
        """CoupledDmp state (y_d, y, z_d, z, phase, drive, goal), latch flag (0/1), start (3), latched goal (3)."""
        return [*self.dmp.state.tolist(), 1.0 if self.latched else 0.0, *self.start.tolist(), *self.goal.tolist()]

    def set_state(self, state) -> None:
        """Restore a :meth:`get_state` list (bit-exact)."""
        arr = np.asarray(state, dtype=float).reshape(-1)
        if arr.size != REFERENCE_STATE_SIZE or not np.all(np.isfinite(arr)):
            raise ValueError(f"a ReferenceGenerator state is {REFERENCE_STATE_SIZE} finite numbers, got {state!r}")
        start, goal = arr[STATE_SIZE + 1 : STATE_SIZE + 4], arr[STATE_SIZE + 4 :]
        if self._moved(start, goal):
            self._place(start, goal)
        self.dmp.set_state(arr[:STATE_SIZE])
        self.latched = bool(arr[STATE_SIZE])
