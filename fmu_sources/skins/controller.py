"""FMU skin of the coupled-DMP controller for one robot (fmu_sources.cores.controller)."""

from __future__ import annotations

from pythonfmu.enums import Fmi2Status

from fmu_sources.cores.controller import ControllerCore
from fmu_sources.skins.robot_skin import RobotCoreSkin


class ControllerSkin(RobotCoreSkin):
    """Coupled-DMP controller: reference generator (8), (9) and an impedance law on a nominal model.

    Each communication point: p, v = FK(q, qd) on the nominal model; the reference y, y_dot, y_ddot of
    the virtual DMP (9) (the desired DMP (8) when coupling = false) with phase stopping (8); then the
    joint torque held over the next step by the selected law:

    inverse_dynamics (realises the target impedance (10) Lambda_d e_t'' + D_d e_t' + K_d e_t = F_ext,
    exact when Lambda_d equals the robot's operational inertia, as for cartesian3):
        a   = y_ddot - Lambda_d^-1 (D_d (v - y_dot) + K_d (p - y))
        tau = J^T Lambda_p (a - Jdot qd) + C(q, qd) qd + g(q)

    jacobian_transpose (Sec. V, the authors' KUKA experiments):
        tau = J_p^T (-K_p (p - y) - D_p (v - y_dot)) + g_nominal(q)
              + J_w^T (K_o log(R0 R^T) - D_o w) + (I - J^T J^T+) (-D_null qd)

    The nominal model carries nominal_payload_mass only: an unknown payload stays unknown. Input g is
    the goal: read until the first step (goal_input = false; a later change is ignored with a
    warning), or followed online through the goal filter tau_a dg_f/dt = alpha_g (g - g_f).

    orientation = hold (default): the moment K_o log(R0 R^T) - D_o w holds the start orientation R0.
    orientation = dmp (robots with an orientation): a unit-quaternion DMP (Ude et al. 2014) on the same phase,
    desired q_d and virtual q_r, the latter coupled as (9) on the orientation (none when coupling = false):
        tau_a eta' = k 2 log(g_o q_r^-1) - d eta + f(s) - k e_o,   tau_a q_r' = 1/2 eta * q_r,   e_o = 2 log(q q_r^-1)
        tau_a = tau (1 + exp(a_sig (max(|e|, w_o |e_o|) - c_sig)))      (one phase stop, w_o = orientation_error_scale)
    and the moment tracks it: K_o log(R_r R^T) - D_o (w - eta / tau_a). Goal g_o * q_0, q_0 the start orientation;
    input g_o is read like g (until the first step, or with goal_input = true followed online through the goal
    filter on the sphere tau_a dg_f/dt = 1/2 (alpha_g 2 log(g_o q_0 g_f^-1)) * g_f); under hold it is unused.
    Outputs q_r (w, x, y, z; the held orientation under hold) and e_o.
    """

    core_class = ControllerCore
    default_stop_time = 20.0

    def make_core(self, params: dict):
        core = super().make_core(params)
        core.reference.warn = lambda message: self.log(message, Fmi2Status.warning)
        return core
