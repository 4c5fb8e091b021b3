"""The orientation half of a pose reference: the quaternion DMP beside the position reference generator.

With ``orientation = "dmp"`` the controller runs, beside the position DMPs of
``fmu_sources.reference``, the desired and virtual unit-quaternion DMPs of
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
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from fmu_sources import checks
from fmu_sources.declarations import Variable, real, string, vector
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

ORIENTATION_MODES = ("hold", "dmp")

#: Defaults: the held orientation of the paper's Sec. V; w_o = 0.1 m/rad (module docstring).
ORIENTATION_DEFAULTS: dict[str, object] = {
    "orientation": "hold",
    "g_o": IDENTITY,
    "orientation_error_scale": 0.1,
}
#: Samples of the synthetic minimum-jerk slerp (exact rates).
SYNTHETIC_ORIENTATION_SAMPLES = 2001
#: Length of :meth:`OrientationReference.get_state`: the quaternion DMPs' state, the start q_0, the goal.
ORIENTATION_STATE_SIZE = QUATERNION_STATE_SIZE + 4 + 4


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
        vector(
            "g_o",
            "parameter",
            4,
            "goal orientation relative to the start q_0 (orientation = dmp): the rotation w,x,y,z (world axes) "
            "from q_0 to the goal, goal = g_o * q_0; normalised; the identity ends where it started",
            "1",
            start=tuple(float(x) for x in v["g_o"]),
            min=-1.0,
            max=1.0,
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
    ) -> None:
        self.g_o = quaternion.unit_quaternion("g_o", g_o)
        self.error_scale = checks.non_negative("orientation_error_scale", error_scale)
        options = dict(n_kernels=n_kernels, canonical_clock=canonical_clock, k=k, d=d, alpha_s=alpha_s)
        demo = from_csv(demo_file) if demo_file else None
        if demo is not None and demo.q is not None:
            self._base = learn_orientation(orientation_demonstration(demo.t, demo.q), **options).with_tau(tau)
        else:
            unit = minimum_jerk_slerp(IDENTITY, self.g_o, tau, SYNTHETIC_ORIENTATION_SAMPLES)
            self._base = learn_orientation(unit, tau=tau, **options)
        self.start = IDENTITY
        self.dmp = CoupledQuaternionDmp(self._base.with_goal(self.g_o), coupling=coupling)

    def model(self, start) -> QuaternionDmpModel:
        """The orientation DMP from ``start`` to g_o * start."""
        start = quaternion.unit_quaternion("start", start)
        return self._base.with_start(start).with_goal(quaternion.multiply(self.g_o, start))

    def place(self, q_m) -> None:
        """Start at rest at the measured orientation ``q_m`` (the start latch, or its provisional form)."""
        if tuple(q_m) != self.start:
            self.dmp.set_model(self.model(q_m))
            self.start = tuple(q_m)

    def get_state(self) -> list[float]:
        """Quaternion DMP state (q_d, eta_d, q_r, eta, f), the start q_0 (4), the goal (4)."""
        return [*self.dmp.state.tolist(), *self.start, *self.dmp.model.goal]

    def set_state(self, state) -> None:
        """Restore a :meth:`get_state` list (bit-exact)."""
        arr = np.asarray(state, dtype=float).reshape(-1)
        if arr.size != ORIENTATION_STATE_SIZE or not np.all(np.isfinite(arr)):
            raise ValueError(f"an OrientationReference state is {ORIENTATION_STATE_SIZE} finite numbers, got {state!r}")
        values = arr.tolist()
        start = tuple(values[QUATERNION_STATE_SIZE : QUATERNION_STATE_SIZE + 4])
        self.place(start)
        self.dmp.set_goal(values[QUATERNION_STATE_SIZE + 4 :])
        self.dmp.set_state(arr[:QUATERNION_STATE_SIZE])
