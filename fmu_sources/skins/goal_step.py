"""FMU skin of the goal source (fmu_sources.cores.goal_step)."""

from __future__ import annotations

from fmu_sources.cores.goal_step import GoalStep
from fmu_sources.skins.skin import CoreSkin


class GoalStepSkin(CoreSkin):
    """A goal that steps once: the goal of a controller moved during the motion (connect g to Controller.g).

    The outputs, world frame, each a step at t_switch:

        g   = g_start     for t < t_switch,   g_end     for t >= t_switch    (m)
        g_o = g_o_start   for t < t_switch,   g_o_end   for t >= t_switch    (w, x, y, z, normalised)

    The step is left to the controller's goal filter (goal_input = true: tau_a dg_f/dt =
    alpha_g (g - g_f)) to smooth; with goal_input = false the controller ignores it. No inputs; the
    output at a communication point t_k is the value for t_k: g_end from the first t_k >= t_switch
    (within 1e-9 s), as the master's [[events]]. Parameters are tunable between steps (a host may
    move the goal).
    """

    tunable_parameters = True
    feedthrough = False
    default_stop_time = 10.0

    def declarations(self):
        return GoalStep.declarations()

    def make_core(self, params: dict):
        return GoalStep(params)
