"""Disturbance / contact force source: the external force on the end effector (paper Figs. 2, 6, 11-15).

Pure numpy, no FMI. F = sum of the enabled terms: constant + sinusoid (paper Fig. 2), half-sine
pulse (Figs. 6, 13), a weight switched on (Fig. 11), a holding hand (Figs. 11-12), a unilateral
wall and a CSV force table; M = a constant moment switched on and off. Typical use::

    from fmu_sources.cores.disturbance import DisturbanceSource
    src = DisturbanceSource({"pulse_F": [0, 0, -50], "pulse_on": 2.0, "pulse_duration": 1.0})
    src.outputs(t, u, y)  # u = (p, v), y = (F, M), in place
"""

from fmu_sources.cores.disturbance.source import DisturbanceSource, ReadableDisturbanceSource, default_params
from fmu_sources.cores.disturbance.terms import (
    ForceTable,
    HalfSinePulse,
    HoldingHand,
    Sinusoid,
    SwitchedMoment,
    SwitchedWeight,
    Wall,
    load_force_table,
)

__all__ = [
    "DisturbanceSource",
    "ForceTable",
    "HalfSinePulse",
    "HoldingHand",
    "ReadableDisturbanceSource",
    "Sinusoid",
    "SwitchedMoment",
    "SwitchedWeight",
    "Wall",
    "default_params",
    "load_force_table",
]
