"""FMU skin of the disturbance / contact force source (fmu_sources.cores.disturbance)."""

from __future__ import annotations

from fmu_sources.cores.disturbance import DisturbanceSource
from fmu_sources.skins.skin import CoreSkin


class DisturbanceSkin(CoreSkin):
    """Disturbance and contact forces and moments on the end effector: the sums of the enabled terms.

        F = F0 + A sin(omega t + phi)                             constant + sinusoid (paper Fig. 2)
          + pulse_F sin(pi (t - t0) / T)     for t0 <= t < t0 + T  half-sine force pulse (Figs. 6, 13)
          + (0, 0, -m g)                     for t >= weight_on    payload weight put on (Fig. 11)
          - K_h (p - p_grab) - D_h v         for hand_on <= t < hand_off: a hand holding the robot at
                                                the point p_grab where it grabbed (Figs. 11-12)
          + (K_w d - D_w v.n) n              wall contact while the penetration d > 0 (never pulls)
          + table(t)                         CSV force table t,Fx,Fy,Fz, linear, held outside its range

        M = M0                               for M_on <= t < M_off: a constant moment, world axes

    A term with zero amplitude, stiffness, mass, moment or an empty file name is off. Parameters are
    tunable between steps. Inputs p, v are the end effector's position and velocity (direct
    feedthrough); M depends on t only.
    """

    tunable_parameters = True
    default_stop_time = 20.0

    def declarations(self):
        return DisturbanceSource.declarations()

    def make_core(self, params: dict):
        return DisturbanceSource(params)
