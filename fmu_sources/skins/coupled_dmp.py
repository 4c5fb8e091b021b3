"""FMU skin of the robot-agnostic coupled-DMP reference generator (fmu_sources.cores.coupled_dmp)."""

from __future__ import annotations

from pythonfmu.enums import Fmi2Status

from fmu_sources.cores.coupled_dmp import ReferenceGenerator
from fmu_sources.skins.skin import CoreSkin


class CoupledDmpSkin(CoreSkin):
    """Coupled-DMP reference generator (paper Fig. 1, left block): desired DMP (8), virtual DMP (9).

        tau_a dy_d/dt = z_d,  tau_a dz_d/dt = -k y_d - d z_d + c(s)                    (8)
        tau_a dy/dt   = z,    tau_a dz/dt   = -k y   - d z   + c(s) - k_c (p - y)      (9)
        tau dot(s) = -alpha_s s,  tau_a = tau (1 + exp(a_sig (|e| - c_sig)))           (3), (8)

    e = p - y; the proposed scheme (coupling = true) has k_c = k, the conventional one (coupling =
    false) k_c = 0 so the reference is y = y_d. The drive c(s) comes from a demonstration learned at
    initialisation (demo_file, a CSV t,x,y,z with optional dx,dy,dz and ddx,ddy,ddz used as given;
    empty: a minimum-jerk motion from the start to g lasting tau) by least squares or by the
    per-kernel locally weighted regression of eq. (15) (regression). The DMP starts at the first
    measured p. Input p is sampled at each communication point and held over the step; tau_a is
    computed from the sampled error; the DMPs advance by RK4 or by one explicit Euler step (integrator).
    Input g is the goal: read until the first step (goal_input = false; a later change is ignored
    with a warning), or followed online through the goal filter tau_a dg_f/dt = alpha_g (g - g_f)
    (goal_input = true).
    """

    default_stop_time = 10.0

    def declarations(self):
        return ReferenceGenerator.declarations()

    def make_core(self, params: dict):
        core = ReferenceGenerator(params)
        core.warn = lambda message: self.log(message, Fmi2Status.warning)
        return core
