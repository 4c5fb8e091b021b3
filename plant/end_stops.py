"""Joint end stops: a stiff, damped spring-damper that acts only beyond a joint's position limit.

With the penetration e_i = q_i - clamp(q_i, q_min_i, q_max_i) (> 0 above q_max, < 0 below
q_min, exactly 0 inside the limits) the stop exerts on joint i

    tau_stop_i = -(k_i e_i + clamp(d_i qd_i, -k_i |e_i|, k_i |e_i|)),

the contact law of the Modelica Standard Library's ElastoGap (Modelica.Mechanics.Translational.
Components.ElastoGap, linear spring, n = 1): a spring k e and a damper d qd that act only while
the joint penetrates, moving in or out, with the damper's force bounded by the spring's. So the
stop pushes the joint back inside but never pulls it, and its torque is continuous (0 at e = 0)
even when the joint enters with a velocity. k = 0 means no stop. Under a constant torque tau
into the stop the joint comes to rest at e = tau / k.

Stability with the plant's RK4 (:mod:`plant.integrator`): on a joint of apparent inertia I (the
inverse of the diagonal entry of M(q)^-1, the other joints free) the stop is the oscillator
I e'' + d e' + k e = 0 (its damper bounded, so at most this damped), stable under RK4 of step h
when every root s of I s^2 + d s + k has |R(h s)| <= 1, R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24
(undamped: sqrt(k / I) h < 2.8). The defaults below, at h = 1 ms: a revolute joint's stop
(1e4 N.m/rad, 10 N.m.s/rad) is stable for I >= 2.3e-3 kg m2 (the Panda's lightest joint, joint 7,
has I = 6.5e-3 kg m2: sqrt(k / I) h = 1.24, damping ratio 0.62); a prismatic joint's
(1e5 N/m, 100 N.s/m) for a mass >= 0.023 kg (cartesian3: 1 kg, sqrt(k / m) h = 0.32). A lighter
joint gets a softer stop by default (:func:`default_stop_gains`): k and d scaled by
I / REFERENCE_INERTIA when I is below it, twice the bound, so that sqrt(k / I) h = 1.47 and the damping
ratio 0.74 whatever I (the wrists of the xArm7, 1.4e-4 kg m2, and of the UR10, 5.3e-4). A larger
h_max needs a softer stop.
"""

from __future__ import annotations

import numpy as np

#: default stiffness of a revolute joint's stop (N.m/rad) and of a prismatic joint's (N/m)
REVOLUTE_STIFFNESS, PRISMATIC_STIFFNESS = 1.0e4, 1.0e5
#: default damping of a revolute joint's stop (N.m.s/rad) and of a prismatic joint's (N.s/m)
REVOLUTE_DAMPING, PRISMATIC_DAMPING = 10.0, 100.0
#: apparent inertia (kg m2) / mass (kg) below which the default stop is softened: twice the RK4 bound at 1 ms
REVOLUTE_REFERENCE_INERTIA, PRISMATIC_REFERENCE_MASS = 4.6e-3, 0.046


def default_stop_gains(apparent_inertia, prismatic) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(stiffness, damping) of each joint's default stop: the defaults above, scaled by
    r = min(1, I / I_ref) for a joint of apparent inertia (or mass) I below I_ref (module docstring)."""
    stiffness, damping = [], []
    for inertia, is_prismatic in zip(apparent_inertia, prismatic, strict=True):
        k, d, reference = (
            (PRISMATIC_STIFFNESS, PRISMATIC_DAMPING, PRISMATIC_REFERENCE_MASS)
            if is_prismatic
            else (REVOLUTE_STIFFNESS, REVOLUTE_DAMPING, REVOLUTE_REFERENCE_INERTIA)
        )
        r = min(1.0, float(inertia) / reference)
        stiffness.append(k if r == 1.0 else k * r)
        damping.append(d if r == 1.0 else d * r)
    return tuple(stiffness), tuple(damping)


def stop_torque(q, qd, q_min, q_max, stiffness, damping) -> np.ndarray:
    """tau_stop (a new array) at joint positions q and velocities qd: the law of the module docstring."""
    q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
    stops = EndStops(q_min, q_max, stiffness, damping)
    out = np.zeros(q.shape)
    if stops.penetrating(q):
        stops.torque(qd, out)
    return out


class EndStops:
    """The end stops of n joints, evaluated in place (no allocation): :meth:`penetrating` then :meth:`torque`.

    Limits may be infinite (no stop on that side). ``stiffness`` and ``damping`` are per joint.
    """

    def __init__(self, q_min, q_max, stiffness, damping) -> None:
        self.q_min = np.array(q_min, dtype=float).reshape(-1)
        n = self.q_min.size
        self.q_max = np.array(q_max, dtype=float).reshape(n)
        self.stiffness = np.broadcast_to(np.asarray(stiffness, dtype=float), (n,)).copy()
        self.damping = np.broadcast_to(np.asarray(damping, dtype=float), (n,)).copy()
        self.penetration = np.zeros(n)  # e of the last penetrating() call
        self._f, self._tmp = np.zeros(n), np.zeros(n)
        self._above, self._below = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)

    def penetrating(self, q: np.ndarray) -> bool:
        """e = q - clamp(q, q_min, q_max) into :attr:`penetration`; whether any joint is beyond a limit.

        Inside the limits e is exactly 0 (q - q), so the cheap test is a count of non-zero entries.
        """
        e = self.penetration
        np.maximum(q, self.q_min, out=e)
        np.minimum(e, self.q_max, out=e)
        np.subtract(q, e, out=e)
        return np.count_nonzero(e) > 0

    def torque(self, qd: np.ndarray, out: np.ndarray) -> np.ndarray:
        """tau_stop for the penetration of the last :meth:`penetrating` call and velocities qd, into ``out``."""
        e, spring, damper = self.penetration, self._f, self._tmp
        np.multiply(self.stiffness, e, out=spring)  # k e
        np.abs(spring, out=out)  # the damper's bound k |e|: 0 inside the limits, so no damping there
        np.multiply(self.damping, qd, out=damper)
        np.minimum(damper, out, out=damper)
        np.negative(out, out=out)
        np.maximum(damper, out, out=damper)  # clamp(d qd, -k |e|, k |e|)
        np.add(spring, damper, out=out)
        np.subtract(0.0, out, out=out)  # -(k e + ...), +0.0 where no stop acts
        return out

    def at_limit(self, q: np.ndarray) -> bool:
        """Whether any joint is at or beyond a limit: q_i >= q_max_i or q_i <= q_min_i."""
        above, below = self._above, self._below
        np.greater_equal(q, self.q_max, out=above)
        np.less_equal(q, self.q_min, out=below)
        return bool(np.count_nonzero(above) or np.count_nonzero(below))
