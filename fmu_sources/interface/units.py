"""SI units used by the FMUs, as FMI 2 BaseUnit exponents (modelDescription UnitDefinitions).

Part of the bottom layer (with ``declarations`` and ``checks``) that ``plant`` and the cores share;
the cores, the skins (``fmu_sources.skins``) and ``co_sim`` build on it (see ``fmu_sources``).
"""

from __future__ import annotations

#: unit name -> exponents of the SI base units (kg, m, s, rad); {} for the dimensionless "1"
UNITS: dict[str, dict[str, int]] = {
    "1": {},
    "s": {"s": 1},
    "1/s": {"s": -1},
    "1/s2": {"s": -2},
    "m": {"m": 1},
    "1/m": {"m": -1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "kg": {"kg": 1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N/m": {"kg": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "m/rad": {"m": 1, "rad": -1},
    "N.s": {"kg": 1, "m": 1, "s": -1},
    "J": {"kg": 1, "m": 2, "s": -2},
}
