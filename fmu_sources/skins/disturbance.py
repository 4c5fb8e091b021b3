"""FMU skin of the disturbance / contact force source (fmu_sources.cores.disturbance)."""

from __future__ import annotations

from fmu_sources.cores.disturbance import DisturbanceSource
from fmu_sources.skins.skin import CoreSkin


class DisturbanceSkin(CoreSkin):
    """Disturbance and contact forces and moments on the end effector: the sums of the enabled terms.

        F = sine_F0 + sine_A sin(sine_omega t + sine_phi)             constant + sinusoid (paper Fig. 2)
          + pulse_F sin(pi (t - pulse_on) / pulse_duration)          half-sine force pulse (Figs. 6, 13)
                                 for pulse_on <= t < pulse_on + pulse_duration
          + (0, 0, -weight_mass weight_g)     for t >= weight_on    payload weight put on (Fig. 11)
          - hand_stiffness (p - p_grab) - hand_damping v
                                 for hand_on <= t < hand_off: a hand holding the robot at the
                                 point p_grab where it grabbed (Figs. 11-12)
          + (wall_stiffness d - wall_damping v.n) n   wall contact while the penetration d > 0
                                 (n = wall_normal, d from wall_point; never pulls)
          + table(t)                         the CSV file table_file (t,Fx,Fy,Fz), linear, held outside

        M = moment_M0                        for moment_on <= t < moment_off: a constant moment, world axes

    Every parameter is named ``<term>_<quantity>``, its switching times ``<term>_on`` and
    ``<term>_off`` (the terms: ``fmu_sources.cores.disturbance.source.TERMS``).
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
