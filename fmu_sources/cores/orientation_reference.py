"""The orientation half of a pose reference: the quaternion DMP beside the position reference generator.

With ``orientation = "dmp"`` the controller runs, beside the position DMPs of
``fmu_sources.cores.coupled_dmp``, the desired and virtual unit-quaternion DMPs of
``fmu_sources.dmp.quaternion`` (Ude et al. 2014), with the paper's coupling -k e_o,
e_o = 2 log(q_m * q_r^-1), on the virtual one (the orientation analogue of eq. 9; none when
``coupling`` is false: q_r = q_d). Both share the position DMP's phase (eq. 3), gains k, d and
tau; one phase stop serves both (eq. 8 with the larger of the two errors):

    tau_a = tau (1 + exp(a_sig (max(|e|, w_o |e_o|) - c_sig)))

w_o = ``orientation_error_scale`` (m/rad) turns an angle into a length: the displacement of a
point w_o from the wrist turned by |e_o|. Its default 0.1 m/rad (a hand-held tool's lever arm)
stops the phase at |e_o| = c_sig / w_o: 0.5 rad (29 deg) with the Panda's c_sig = 0.05 m.

Demonstration: ``demo_file`` with the columns qw,qx,qy,qz (``fmu_sources.dmp.demonstration``)
gives the orientation DMP's shape, learned at the demonstration's own duration and scaled to tau;
otherwise (no file, or a file without orientation columns) a minimum-jerk slerp from the start
to the goal lasting tau (``quaternion.minimum_jerk_slerp``).

Start and goal. The start q_0 is latched from the measured hand orientation together with the
position's start (first step). The goal is given relative to it, ``g_o`` = the rotation (w, x, y, z,
world axes) from q_0 to the goal, so the goal is g_o * q_0; the default identity ends the motion in
the start orientation (the robot's home orientation need not be known in advance). ``g_o`` is
normalised; a zero quaternion is an error. The DMP equations are invariant to right-multiplying
every orientation by q_0, so the synthetic DMP is learned once at q_0 = identity and placed exactly.

Goal input: ``g_o`` is an input of the controller, like the position goal g (its start: the default
g_o, or the value ``params["g_o"]`` gives; a host sets it like a parameter before initialization).
With ``goal_input`` false (the default) it is read until the start latch, then fixed: the motion is
placed with it exactly as with a parameter (the synthetic slerp learned again for a g_o other than
the one learned for). With ``goal_input`` true the goal follows g_o * q_0 online through the goal
filter on the sphere of ``fmu_sources.dmp.quaternion`` (the same alpha_g, the same scaled time
t / tau_a as the position's filter), g_f starting at the latched goal. The forcing term:
* synthetic slerp: the weights per radian times 2 log(g_f q_0^-1), so at every instant the DMP is
  the one learned for the goal g_f (no overshoot beyond a goal moved closer);
* demo_file with orientation columns: the learned weights stay (Ude's D_o = I), so the forcing
  term keeps its size and a goal moved closer can be overshot by about the forcing's share.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from fmu_sources.dmp import quaternion
from fmu_sources.dmp.demonstration import from_csv
from fmu_sources.dmp.quaternion import (
    IDENTITY,
    QUATERNION_STATE_SIZE,
    CoupledQuaternionDmp,
    QuaternionDmpModel,
    learn_orientation,
    minimum_jerk_slerp,
    orientation_demonstration,
)
from fmu_sources.interface import checks
from fmu_sources.interface.declarations import Variable, real, string, vector

ORIENTATION_MODES = ("hold", "dmp")

#: Defaults: the held orientation of the paper's Sec. V; w_o = 0.1 m/rad (module docstring).
ORIENTATION_DEFAULTS: dict[str, object] = {
    "orientation": "hold",
    "g_o": IDENTITY,
    "orientation_error_scale": 0.1,
}
#: Samples of the synthetic minimum-jerk slerp (exact rates).
SYNTHETIC_ORIENTATION_SAMPLES = 2001
#: Length of :meth:`OrientationReference.get_state`: the quaternion DMPs' state, the start q_0, the goal
#: g_f and the relative goal g_o the motion was placed with.
ORIENTATION_STATE_SIZE = QUATERNION_STATE_SIZE + 4 + 4 + 4
#: The rotation the weights per radian are learned on (goal_input with the synthetic slerp): 1 rad about x.
UNIT_ROTATION = quaternion.exp((0.5, 0.0, 0.0))


def orientation_parameters(defaults: Mapping[str, object] | None = None) -> list[Variable]:
    """The orientation parameters of a controller, start values from ``defaults``."""
    v = {**ORIENTATION_DEFAULTS, **(defaults or {})}
    return [
        string(
            "orientation",
            "hand orientation: hold (keep the orientation at the start, as in the paper's Sec. V) or dmp "
            "(a unit-quaternion DMP, Ude et al. 2014, with the coupling -k e_o of eq. (9) on the orientation when "
            "coupling is true, and one phase stop on max(|e|, orientation_error_scale |e_o|))",
            str(v["orientation"]),
            ORIENTATION_MODES,
        ),
        real(
            "orientation_error_scale",
            "parameter",
            "w_o: the length an orientation error counts for in the phase stop (eq. 8 on max(|e|, w_o |e_o|), "
            "orientation = dmp); the phase stops at |e_o| = c_sig / w_o",
            "m/rad",
            float(v["orientation_error_scale"]),
            min=0.0,
            nominal=0.1,
        ),
    ]


def orientation_goal_declaration(defaults: Mapping[str, object] | None = None) -> Variable:
    """The goal orientation input g_o[1..4], start the default (from ``defaults``)."""
    v = {**ORIENTATION_DEFAULTS, **(defaults or {})}
    return vector(
        "g_o",
        "input",
        4,
        "goal orientation relative to the start q_0 (orientation = dmp): the rotation w,x,y,z (world axes) "
        "from q_0 to the goal, goal = g_o * q_0; normalised; the identity ends where it started; read until "
        "the start latch, or followed online through the goal filter when goal_input is true; read but unused "
        "under orientation = hold",
        "1",
        start=tuple(float(x) for x in v["g_o"]),
        min=-1.0,
        max=1.0,
    )


def split_orientation_goal(
    params: Mapping[str, object], defaults: Mapping[str, object] | None = None, where: str = ""
) -> tuple[dict, tuple]:
    """(``params`` without "g_o", the goal orientation): ``params["g_o"]`` checked against
    :func:`orientation_goal_declaration`, else its start; normalised (a zero quaternion is an error)."""
    rest = dict(params)
    decl = orientation_goal_declaration(defaults)
    g_o = checks.check_value(decl, rest.pop("g_o", decl.start), where)
    return rest, quaternion.unit_quaternion("g_o", g_o)


def orientation_outputs() -> list[Variable]:
    """The orientation outputs of a controller, in the order it writes them."""
    return [
        vector(
            "q_r",
            "output",
            4,
            "orientation reference w,x,y,z: the virtual quaternion DMP (orientation = dmp; the desired one when "
            "coupling is false) or the held start orientation (hold)",
            "1",
            IDENTITY,
        ),
        vector("e_o", "output", 3, "orientation error e_o = 2 log(q * q_r^-1), world axes", "rad"),
    ]


class OrientationReference:
    """The desired + virtual quaternion DMPs of a controller with ``orientation = "dmp"`` (module docstring)."""

    def __init__(
        self,
        g_o,
        error_scale: float,
        coupling: bool,
        tau: float,
        k: float,
        d: float,
        alpha_s: float,
        canonical_clock: str,
        n_kernels: int,
        demo_file: str = "",
        alpha_g: float | None = None,
    ) -> None:
        self.g_o = quaternion.unit_quaternion("g_o", g_o)  # the relative goal the motion is placed with
        self.error_scale = checks.non_negative("orientation_error_scale", error_scale)
        self._tau = tau
        self._options = dict(n_kernels=n_kernels, canonical_clock=canonical_clock, k=k, d=d, alpha_s=alpha_s)
        demo = from_csv(demo_file) if demo_file else None
        self.synthetic = demo is None or demo.q is None
        if self.synthetic:
            self._base = self._learn_slerp(self.g_o)
        else:
            self._base = learn_orientation(orientation_demonstration(demo.t, demo.q), **self._options).with_tau(tau)
        self._learned_for = self.g_o
        span_weights = None
        if alpha_g is not None and self.synthetic:  # weights per radian: 1 rad about x, row 0 on every axis
            span_weights = np.repeat(self._learn_slerp(UNIT_ROTATION).weights[:1], 3, axis=0)
        self.start = IDENTITY
        self.dmp = CoupledQuaternionDmp(
            self._base.with_goal(self.g_o), coupling=coupling, alpha_g=alpha_g, span_weights=span_weights
        )
        self._target_for: tuple | None = None  # the g_o the filter's target was computed for

    def _learn_slerp(self, g_o) -> QuaternionDmpModel:
        """The synthetic DMP: learned on the minimum-jerk slerp from the identity to ``g_o`` lasting tau."""
        unit = minimum_jerk_slerp(IDENTITY, g_o, self._tau, SYNTHETIC_ORIENTATION_SAMPLES)
        return learn_orientation(unit, tau=self._tau, **self._options)

    def model(self, start) -> QuaternionDmpModel:
        """The orientation DMP from ``start`` to g_o * start (the synthetic slerp learned for g_o)."""
        start = quaternion.unit_quaternion("start", start)
        if self.synthetic and self.dmp.span_weights is None and self.g_o != self._learned_for:
            self._base = self._learn_slerp(self.g_o)
            self._learned_for = self.g_o
        return self._base.with_start(start).with_goal(quaternion.multiply(self.g_o, start))

    def place(self, q_m, g_o: tuple | None = None) -> None:
        """Start at rest at the measured orientation ``q_m`` towards ``g_o`` * q_m (a unit quaternion; None:
        the goal so far), the start latch or its provisional form."""
        moved = g_o is not None and g_o != self.g_o
        if moved:
            self.g_o = g_o
        if moved or tuple(q_m) != self.start:
            self.dmp.set_model(self.model(q_m))
            self.start = tuple(q_m)

    def follow(self, g_o: tuple) -> bool:
        """After the latch, the input ``g_o`` (a unit quaternion): with the goal filter its target becomes
        ``g_o`` * q_0 (answer False); without, nothing moves and the answer says whether ``g_o`` differs from
        the latched goal (a change to warn about)."""
        if self.dmp.alpha_g is None:
            return g_o != self.g_o
        if g_o is not self._target_for:
            self.dmp.goal_target = quaternion.multiply(g_o, self.start)
            self._target_for = g_o
        return False

    def get_state(self) -> list[float]:
        """Quaternion DMP state (q_d, eta_d, q_r, eta, f), the start q_0 (4), the goal g_f (4), the latched g_o (4)."""
        return [*self.dmp.state.tolist(), *self.start, *self.dmp.goal, *self.g_o]

    def set_state(self, state) -> None:
        """Restore a :meth:`get_state` list (bit-exact)."""
        arr = np.asarray(state, dtype=float).reshape(-1)
        if arr.size != ORIENTATION_STATE_SIZE or not np.all(np.isfinite(arr)):
            raise ValueError(f"an OrientationReference state is {ORIENTATION_STATE_SIZE} finite numbers, got {state!r}")
        values = arr.tolist()
        n = QUATERNION_STATE_SIZE
        self.place(tuple(values[n : n + 4]), tuple(values[n + 8 : n + 12]))  # saved unit: not normalised again
        self.dmp.set_goal(values[n + 4 : n + 8])
        self.dmp.goal = self.dmp.goal_target = tuple(values[n + 4 : n + 8])  # g_f bit for bit
        self.dmp.set_state(arr[:n])
        self._target_for = None  # the filter's target is computed again from the next input
