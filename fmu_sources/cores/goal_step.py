"""A goal that steps once: the goal source of a moving-goal system (robot-independent).

No FMI (numpy only). Outputs the position goal g[1..3] (m) and the goal orientation g_o[1..4]
(w, x, y, z), each a step at t_switch::

    g(t)   = g_start     for t < t_switch,   g_end     for t >= t_switch
    g_o(t) = g_o_start   for t < t_switch,   g_o_end   for t >= t_switch

Connected to a controller's goal input ``Controller.g[1..3]``, it moves the goal during the motion
the way a scenario ``[[events]]`` entry does, but as an FMU, so an SSP package or a system FMU can
carry it. The step is not smoothed here: the controller's goal filter (goal_input = true,
tau_a dg_f/dt = alpha_g (g - g_f), Ijspeert et al. 2013, Sec. 3.2) makes the DMP follow it smoothly;
with goal_input = false the controller reads g until its first step and ignores the switch.

On a communication grid t_k the output at t_k is the value for t_k (no inputs, no direct
feedthrough): g_end from the first t_k >= t_switch, as the master's events (within
:data:`TIME_TOLERANCE`, so a t_switch on the grid is reached although t_k is rounded).
"""

from __future__ import annotations

import numpy as np

from fmu_sources.dmp import quaternion
from fmu_sources.interface import checks
from fmu_sources.interface.declarations import Variable, real, vector

#: s: t counts as t_switch when t >= t_switch - TIME_TOLERANCE (the rounding of t_k = k h)
TIME_TOLERANCE = 1e-9

IDENTITY = (1.0, 0.0, 0.0, 0.0)
#: the defaults, an example a scenario overrides: g steps by 0.1 m along x at t = 0.5 s, g_o stays
DEFAULT_G_END = (0.1, 0.0, 0.0)
DEFAULT_T_SWITCH = 0.5


class GoalStep:
    """g = g_start before t_switch, g_end from t_switch on (g_o likewise); stateless but for t.

    Follows the core protocol of ``fmu_sources.interface.declarations``: no inputs, y = (g, g_o).
    """

    @staticmethod
    def declarations() -> list[Variable]:
        """Outputs g, g_o; parameters g_start, g_end, g_o_start, g_o_end, t_switch."""
        position = "a position in the world frame, any value"
        rotation = "the rotation from the start orientation, w,x,y,z (world axes), normalised"
        return [
            vector("g", "output", 3, "Goal position: g_start before t_switch, g_end from t_switch on", "m"),
            vector("g_o", "output", 4, "Goal orientation (normalised): g_o_start, g_o_end from t_switch on", "1"),
            vector("g_start", "parameter", 3, "Goal position before t_switch, world frame", "m", unbounded=position),
            vector(
                "g_end",
                "parameter",
                3,
                "Goal position from t_switch on, world frame",
                "m",
                DEFAULT_G_END,
                unbounded=position,
            ),
            vector(
                "g_o_start",
                "parameter",
                4,
                f"Goal orientation before t_switch: {rotation} (a controller's g_o)",
                "1",
                IDENTITY,
                min=-1.0,
                max=1.0,
            ),
            vector(
                "g_o_end",
                "parameter",
                4,
                f"Goal orientation from t_switch on: {rotation} (a controller's g_o)",
                "1",
                IDENTITY,
                min=-1.0,
                max=1.0,
            ),
            real(
                "t_switch",
                "parameter",
                "Time the goal steps from the start values to the end values (first communication point t >= it)",
                "s",
                DEFAULT_T_SWITCH,
                min=0.0,
            ),
        ]

    def __init__(self, params: dict | None = None) -> None:
        p = checks.checked_parameters(self.declarations(), params or {})
        self.params = p
        self.t_switch = float(p["t_switch"])
        g_o_start = quaternion.unit_quaternion("g_o_start", p["g_o_start"])
        g_o_end = quaternion.unit_quaternion("g_o_end", p["g_o_end"])
        self._before = tuple(float(x) for x in p["g_start"]) + g_o_start
        self._after = tuple(float(x) for x in p["g_end"]) + g_o_end
        self._threshold = self.t_switch - TIME_TOLERANCE
        self._before_y, self._after_y = np.array(self._before), np.array(self._after)  # copied into y

    def outputs(self, t: float, u, y) -> None:
        """y[:] = (g(t), g_o(t)); ``u`` is empty (no inputs)."""
        y[:] = self._after_y if t >= self._threshold else self._before_y

    def goal(self, t: float) -> tuple[float, ...]:
        """(g, g_o) at t as one 7-tuple (convenience; what outputs() writes)."""
        return self._after if t >= self._threshold else self._before

    def step(self, t: float, h: float, u) -> None:
        """Nothing to integrate: the outputs depend on t only."""

    def get_state(self) -> list[float]:
        """No internal state (the FMU keeps t): []."""
        return []

    def set_state(self, state: list[float]) -> None:
        if len(state) != 0:
            raise ValueError(f"GoalStep has no state: set_state takes [], got {list(state)!r}")
